"""The sharp closed-loop verdict, cross-checked against long simulations and brute force."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import two_input_problem

from hfo_analysis import (
    Box,
    FOProblem,
    InitialCondition,
    Objective,
    Perturbation,
    Polytope,
    Timing,
    simulate,
)
from hfo_analysis.convergence import (
    Verdict,
    closed_loop_verdict,
    iteration_counts,
    linearize,
    period_map,
    periodic_pattern,
)
from hfo_analysis.model import HybridFO


def _late_error(problem: FOProblem, arc, window: float = 2.0) -> float:
    """Largest ||x - x_tilde|| over the last ``window`` seconds of the arc."""
    error = arc.error(problem.optimum.x)
    return float(np.max(error[arc.t >= arc.t_final - window]))


def _counts_between_input_changes(arc) -> list[int]:
    """Number of G1 jumps between consecutive G2 jumps, read off a simulated arc."""
    positions = [i for i, kind in enumerate(arc.jump_kinds) if kind == "G2"]
    return [b - a - 1 for a, b in zip(positions, positions[1:], strict=False)]


def _brute_period_map(problem: FOProblem, sampling: str, k: int, e: float = 1e-6) -> np.ndarray:
    """Finite-difference Jacobian of the period map, from a plain numpy re-implementation."""
    A, B, Psi, d = problem.plant.A, problem.plant.B, problem.plant.Psi, problem.plant.d
    H = -Psi @ np.linalg.solve(A, B)
    Qu, Qy, yhat, gamma = problem.objective.Qu, problem.objective.Qy, problem.objective.yhat, problem.algorithm.gamma
    u_star = problem.optimum.u
    m = u_star.size

    def period(u_now, u_old):
        ys = H @ (u_now if sampling == "post_jump" else u_old) + d
        z = u_now.copy()
        for _ in range(k):
            z = z - gamma * (Qu @ z + H.T @ Qy @ (ys - yhat))
        return z

    if sampling == "post_jump":
        return np.column_stack(
            [(period(u_star + e * v, u_star) - period(u_star - e * v, u_star)) / (2 * e) for v in np.eye(m)]
        )
    columns = []
    for v in np.eye(2 * m):
        plus = period(u_star + e * v[:m], u_star + e * v[m:])
        minus = period(u_star - e * v[:m], u_star - e * v[m:])
        columns.append(np.concatenate([(plus - minus) / (2 * e), v[:m]]))
    return np.column_stack(columns)


def test_section6_verdicts_match_the_issue(section6):
    assert closed_loop_verdict(section6, "pre_jump").status is Verdict.DIVERGES
    assert closed_loop_verdict(section6, "post_jump").status is Verdict.CONVERGES
    assert closed_loop_verdict(section6, "measured").status is Verdict.DIVERGES
    slow = section6.replace(timing=Timing(0.05, 0.15, 0.25))
    assert closed_loop_verdict(slow, "post_jump").status is Verdict.DIVERGES


def test_pre_jump_spectral_radius_is_the_companion_root(section6):
    # scalar pre_jump recursion u+ = a^k u - (1 - a^k) beta u_old: |lambda|^2 = (1 - a^k) beta
    a, beta = 1 - 0.35 * 0.08, 1.2 / 0.08
    verdict = closed_loop_verdict(section6, "pre_jump")
    model = HybridFO.from_problem(section6, sampling="pre_jump")
    radius_3 = np.max(np.abs(np.linalg.eigvals(period_map(model, verdict.linearization, 3))))
    assert radius_3 == pytest.approx(np.sqrt((1 - a**3) * beta), rel=1e-12)
    assert radius_3 == pytest.approx(1.1068, abs=1e-4)
    # the slowest pattern found is at least as slow as the slowest constant count (k = 4)
    assert verdict.rate_lower >= np.sqrt((1 - a**4) * beta) * (1 - 1e-12)


@pytest.mark.parametrize("sampling", ["post_jump", "pre_jump"])
@pytest.mark.parametrize("k", [1, 3, 4])
def test_period_map_matches_finite_differences(section6, sampling, k):
    model = HybridFO.from_problem(section6, sampling=sampling)
    exact = period_map(model, linearize(section6, model), k)
    assert np.allclose(exact, _brute_period_map(section6, sampling, k), atol=1e-7)


def test_divergent_verdicts_are_confirmed_by_long_simulations(section6):
    for sampling in ("pre_jump", "measured"):
        verdict = closed_loop_verdict(section6, sampling)
        arc = simulate(section6, 60.0, sampling=sampling, reset=list(verdict.witness.periods))
        assert _late_error(section6, arc) > 0.1, sampling
    slow = section6.replace(timing=Timing(0.05, 0.15, 0.25))
    arc = simulate(slow, 60.0, sampling="post_jump", reset="max")
    assert _late_error(slow, arc) > 0.1


@pytest.mark.parametrize("reset", ["min", "max", "mid", "random"])
@pytest.mark.parametrize("case3", ["g1_first", "g2_first"])
def test_convergent_verdict_is_confirmed_by_long_simulations(section6, reset, case3):
    assert closed_loop_verdict(section6, "post_jump", case3=case3).status is Verdict.CONVERGES
    arc = simulate(section6, 40.0, sampling="post_jump", reset=reset, case3=case3, seed=3)
    assert _late_error(section6, arc) < 1e-10


def test_global_contraction_against_brute_force(section6):
    verdict = closed_loop_verdict(section6, "post_jump")
    u_star = section6.optimum.u[0]
    H = section6.H
    Qu, Qy, yhat, gamma = (
        section6.objective.Qu,
        section6.objective.Qy,
        section6.objective.yhat,
        section6.algorithm.gamma,
    )
    d = section6.plant.d
    worst = 0.0
    for u in np.linspace(-5.0, 5.0, 4001):
        if abs(u - u_star) < 1e-6:
            continue
        ys = H[:, 0] * u + d
        for k in verdict.counts.all:
            z = u
            for _ in range(k):
                z = float(np.clip(z - gamma * (Qu[0, 0] * z + H[:, 0] @ Qy @ (ys - yhat)), -5.0, 5.0))
            worst = max(worst, abs(z - u_star) / abs(u - u_star))
    assert worst <= verdict.global_contraction + 1e-12
    assert worst == pytest.approx(verdict.global_contraction, abs=1e-3)


def test_iteration_counts_cover_what_simulations_show(section6):
    model = HybridFO.from_problem(section6)
    counts = iteration_counts(model)
    assert (counts.k_min, counts.k_max, counts.constant) == (3, 4, (3, 4))
    for reset, expected in (("min", {3}), ("max", {4})):
        observed = set(_counts_between_input_changes(simulate(section6, 10.0, reset=reset)))
        assert observed == expected
    observed = set(_counts_between_input_changes(simulate(section6, 30.0, reset="random", seed=1)))
    assert observed <= set(counts.all) and observed == {3, 4}
    odd = section6.replace(timing=Timing(0.05, 0.12, 0.23))
    counts = iteration_counts(HybridFO.from_problem(odd))
    assert (counts.k_min, counts.k_max, counts.constant) == (2, 5, (3, 4))
    observed = set(_counts_between_input_changes(simulate(odd, 60.0, reset="random", seed=2)))
    assert observed <= set(counts.all) and len(observed) >= 3


def test_periodic_patterns_are_realised_by_the_simulator(section6):
    odd = section6.replace(timing=Timing(0.05, 0.12, 0.23))
    counts = iteration_counts(HybridFO.from_problem(odd))
    assert periodic_pattern(counts, (5,)) is None  # 5 tau_comp = 0.25 > tau_max
    assert periodic_pattern(counts, (2,)) is None  # 2 tau_comp = 0.10 < tau_min
    for order in ("g1_first", "g2_first"):
        counts = iteration_counts(HybridFO.from_problem(odd), order)
        for pattern in ((5, 3), (2, 4, 4), (3,)):
            timing = periodic_pattern(counts, pattern)
            assert timing is not None
            assert all(0.12 - 1e-12 <= r <= 0.23 + 1e-12 for r in timing.periods)
            start = odd.replace(initial=InitialCondition(tau_c=timing.periods[0], tau_g=timing.tau_g_at_change))
            arc = simulate(start, 3.0, reset=list(timing.periods[1:] + timing.periods[:1]), case3=order)
            observed = _counts_between_input_changes(arc)  # from the second period on
            expected = [pattern[(i + 1) % len(pattern)] for i in range(len(observed))]
            assert observed == expected and len(observed) > 10


def test_boundary_optimum_of_a_box_is_linearised_on_the_face(section6):
    far = section6.replace(objective=Objective(section6.objective.Qu, section6.objective.Qy, np.full(4, 9.0)))
    assert far.optimum.u[0] == pytest.approx(5.0)
    verdict = closed_loop_verdict(far, "post_jump")
    assert "face" in verdict.linearization.scope
    assert np.allclose(verdict.linearization.step_jacobian, 0.0)
    assert verdict.status is Verdict.CONVERGES
    arc = simulate(far, 20.0, sampling="post_jump", reset="random")
    assert _late_error(far, arc) < 1e-10


def test_common_lyapunov_certificate_for_two_inputs_is_verified_independently():
    problem = two_input_problem(Box(-np.ones(2), np.ones(2)))
    verdict = closed_loop_verdict(problem, "post_jump")
    assert verdict.linearization.interior
    certificate = verdict.certificate
    assert certificate is not None and certificate.certified and certificate.contraction < 1
    model = HybridFO.from_problem(problem, sampling="post_jump")
    P = certificate.P
    for k in verdict.counts.all:
        T = period_map(model, verdict.linearization, k)
        assert np.linalg.eigvalsh(certificate.contraction**2 * P - T.T @ P @ T)[0] > -1e-9
    assert verdict.status is Verdict.CONVERGES and verdict.rate_lower <= verdict.rate_upper < 1
    arc = simulate(problem, 30.0, sampling="post_jump", reset="random")
    assert _late_error(problem, arc) < 1e-9


def test_polytope_face_projector_is_exact():
    triangle = Polytope(np.array([[1.0, 1.0], [-1.0, 0.0], [0.0, -1.0]]), np.array([0.2, 1.0, 1.0]))
    problem = two_input_problem(triangle, 8.0)
    lin = linearize(problem, HybridFO.from_problem(problem, sampling="post_jump"))
    assert not lin.interior and "face" in lin.scope
    normal = np.array([1.0, 1.0]) / np.sqrt(2)
    assert np.allclose(lin.step_jacobian, np.eye(2) - np.outer(normal, normal))
    assert lin.step_jacobian_exact is not None


def test_perturbed_scalar_loop_gets_the_exact_global_verdict(section6):
    # Table I's model errors at mu = 0.1 (timers nominal): the loop's fixed point moves to the
    # solution of Qu u + H^T Qy ((H + H_hat) u + d - yhat) = 0, i.e. u = 4.56 / 1.4 (H_hat = 0.1 J)
    perturbed = section6.replace(perturbation=Perturbation(A_hat="ones", B_hat="ones", H_hat="ones", scale=0.1))
    verdict = closed_loop_verdict(perturbed, "post_jump", perturbed=True)
    assert verdict.linearization.u[0] == pytest.approx(4.56 / 1.4)
    assert verdict.status is Verdict.CONVERGES and verdict.global_contraction < 1
    arc = simulate(perturbed, 40.0, sampling="post_jump", reset="random", perturbed=True)
    assert abs(arc.u_final[0] - 4.56 / 1.4) < 1e-10


def test_a_single_point_input_set_converges_under_every_sampling(section6):
    """U = {2}: every input is 2, so x -> x_tilde = -A^-1 B 2 (closed form), also in simulation."""
    point = section6.replace(input_set=Box([2.0], [2.0]), initial=InitialCondition(x=np.zeros(4), u=[2.0], z=[2.0]))
    x_tilde = -np.linalg.solve(point.plant.A, point.plant.B @ [2.0])
    np.testing.assert_allclose(point.optimum.x, x_tilde, atol=1e-9)
    for sampling in ("pre_jump", "post_jump", "measured"):
        verdict = closed_loop_verdict(point, sampling)
        assert verdict.status is Verdict.CONVERGES and verdict.rate_upper == 0.0, verdict.detail
        arc = simulate(point, 30.0, sampling=sampling, reset="random")
        assert _late_error(point, arc) < 1e-8


def test_verdict_members_map_to_the_json_contract():
    """true / false / null for the check's holds; only a certified convergence is certified."""
    assert [member.holds for member in Verdict] == [True, False, None, None, None]
    assert [member for member in Verdict if member.certified] == [Verdict.CONVERGES]
