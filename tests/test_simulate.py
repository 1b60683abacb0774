"""hfo_analysis.simulate against the independent solve_ivp reference simulator."""

from __future__ import annotations

import importlib
import itertools

import numpy as np
import pytest
import scipy.linalg
from reference_simulator import ReferenceArc, simulate_reference

from hfo_analysis import (
    Algorithm,
    Box,
    FOProblem,
    HybridArc,
    InitialCondition,
    Objective,
    Perturbation,
    Plant,
    ProblemError,
    Timing,
    load_problem,
    simulate,
)
from hfo_analysis.flow import LinearFlow

#: The module (``hfo_analysis.simulate`` is also the name of the function).
SIMULATE = importlib.import_module("hfo_analysis.simulate")

SAMPLINGS = ("pre_jump", "post_jump", "measured")
CASE3 = ("g1_first", "g2_first")
#: Every reset policy; the explicit sequence lies in the reset interval [0.15, 0.2] of both the
#: Section VI example and the random problems.
RESETS = ("min", "max", "mid", "random", (0.15, 0.2, 0.1625, 0.19))
KINDS = ("box", "ball", "polytope")


def assert_matches_reference(problem: FOProblem, t_end: float, **options) -> tuple[HybridArc, ReferenceArc]:
    """Simulate with both simulators; same jumps (kinds, times to 1e-9), same final state to 1e-8.

    Parameters
    ----------
    problem
        The problem to simulate.
    t_end
        Final time, chosen off the event grid.
    **options
        Passed to both simulators (sampling, reset, seed, case3, perturbed).
    """
    arc = simulate(problem, t_end, **options)
    reference = simulate_reference(problem, t_end, **options)
    assert arc.jump_kinds == reference.jump_kinds
    np.testing.assert_allclose(arc.jump_times, reference.jump_times, rtol=0, atol=1e-9)
    np.testing.assert_allclose(arc.state_matrix()[-1], reference.final_vector(), rtol=0, atol=1e-8)
    assert arc.t_final == t_end
    assert arc.termination == "t_end"
    return arc, reference


def simultaneous_jumps(arc: HybridArc) -> int:
    """Number of Case (iii) events: consecutive G1/G2 jumps at the same time."""
    times, kinds = arc.jump_times, arc.jump_kinds
    return sum(
        1 for i in range(len(kinds) - 1) if times[i] == times[i + 1] and {kinds[i], kinds[i + 1]} == {"G1", "G2"}
    )


# -- nominal H_FO ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("sampling", "reset", "case3"), list(itertools.product(SAMPLINGS, RESETS, CASE3)))
def test_section6_matches_reference(section6, sampling, reset, case3):
    arc, _ = assert_matches_reference(section6, 3.013, sampling=sampling, reset=reset, seed=3, case3=case3)
    assert arc.jumps > 70


@pytest.mark.parametrize(
    ("kind", "sampling", "reset", "case3"), list(itertools.product(KINDS, SAMPLINGS, RESETS, CASE3))
)
def test_random_plant_matches_reference(make_random_problem, kind, sampling, reset, case3):
    seed = 100 * KINDS.index(kind) + 10 * SAMPLINGS.index(sampling) + RESETS.index(reset)
    problem = make_random_problem(seed, kind)
    arc, _ = assert_matches_reference(problem, 2.0137, sampling=sampling, reset=reset, seed=seed, case3=case3)
    if reset in ("min", "max"):
        # tau_min and tau_max are multiples of tau_comp: every input change is a Case (iii) jump.
        assert simultaneous_jumps(arc) == arc.jump_kinds.count("G2")


@pytest.mark.parametrize("kind", KINDS)
def test_post_jump_iterates_converge_to_the_constrained_optimum(make_random_problem, kind):
    # post_jump samples y_s = H z + d, so G1 is projected gradient on the true cost (step 1/L):
    # z converges to u_tilde, which lies on the boundary of U (the unconstrained optimum is outside).
    problem = make_random_problem(4, kind)
    objective, H = problem.objective, problem.H
    u_free = np.linalg.solve(
        objective.Qu + H.T @ objective.Qy @ H, H.T @ objective.Qy @ (objective.yhat - problem.plant.d)
    )
    assert not problem.input_set.contains(u_free)
    arc = simulate(problem, 20.0, sampling="post_jump", reset="mid")
    np.testing.assert_allclose(arc.z[-1], problem.optimum.u, rtol=0, atol=1e-9)
    np.testing.assert_allclose(arc.x[-1], problem.optimum.x, rtol=0, atol=1e-9)


def test_case3_order_changes_the_solution(make_random_problem):
    problem = make_random_problem(5, "box")
    first, _ = assert_matches_reference(problem, 1.0137, reset="min", case3="g1_first")
    second, _ = assert_matches_reference(problem, 1.0137, reset="min", case3="g2_first")
    assert first.jump_kinds != second.jump_kinds
    assert np.linalg.norm(first.x[-1] - second.x[-1]) > 1e-6


@pytest.mark.parametrize("kind", KINDS)
def test_map_by_map_propagation_matches_reference(monkeypatch, make_random_problem, kind):
    # Large plants propagate every period map by map instead of fusing it into one matrix.
    problem = make_random_problem(30 + KINDS.index(kind), kind)
    stacked = simulate(problem, 2.0137, reset="mid", sampling="measured")
    monkeypatch.setattr(SIMULATE, "FUSED_STATES", 0)
    chained, _ = assert_matches_reference(problem, 2.0137, reset="mid", sampling="measured")
    np.testing.assert_allclose(chained.state_matrix(), stacked.state_matrix(), rtol=0, atol=1e-12)
    assert chained.jump_kinds == stacked.jump_kinds


def _chain(n: int) -> FOProblem:
    """A 50 tridiag(1, -2, 1) diffusion chain with inputs at states 0 and n/2 and 5 outputs."""
    A = 50.0 * (np.diag(-2.0 * np.ones(n)) + np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1))
    B = np.zeros((n, 2))
    B[0, 0] = B[n // 2, 1] = 1.0
    Psi = np.zeros((5, n))
    Psi[np.arange(5), np.linspace(0, n - 1, 5).astype(int)] = 1.0
    return FOProblem(
        Plant(A, B, Psi, np.zeros(5)),
        Objective(np.eye(2), np.eye(5), np.ones(5)),
        Box(-np.ones(2), np.ones(2)),
        Timing(0.01, 0.03, 0.04),
        Algorithm(0.2),
        InitialCondition(x=np.linspace(-1.0, 1.0, n)),
    )


@pytest.mark.parametrize("reset", ["random", "mid"])
def test_modal_flows_match_the_exponential_per_flow_path(monkeypatch, reset):
    # Periods met once take their flows in the eigenbasis of A; without it, one expm per new length.
    problem = _chain(30)
    modal = simulate(problem, 3.0, reset=reset, seed=3, sampling="measured")
    monkeypatch.setattr(LinearFlow, "modal", None)
    exponential = simulate(problem, 3.0, reset=reset, seed=3, sampling="measured")
    assert modal.jump_kinds == exponential.jump_kinds and len(modal.jump_kinds) > 300
    np.testing.assert_array_equal(modal.t, exponential.t)
    scale = np.max(np.abs(exponential.state_matrix()))
    np.testing.assert_allclose(modal.state_matrix(), exponential.state_matrix(), rtol=0, atol=1e-10 * scale)


def test_cache_budget_smaller_than_one_period(monkeypatch, section6):
    monkeypatch.setattr(SIMULATE, "CACHE_FLOATS", 1)  # every new period empties the caches
    assert_matches_reference(section6, 3.013, sampling="post_jump", reset="random", seed=5)
    assert_matches_reference(section6, 3.013, sampling="measured", reset="mid")


@pytest.mark.parametrize("case3", CASE3)
def test_many_gradient_steps_per_input_period(make_random_problem, case3):
    # tau_comp = 0.01: 15 to 20 G1 jumps between input changes, more than the 8 powers stacked at first.
    problem = make_random_problem(9, "polytope").replace(timing=Timing(tau_comp=0.01, tau_min=0.15, tau_max=0.2))
    arc, _ = assert_matches_reference(problem, 1.0137, sampling="post_jump", reset="random", seed=2, case3=case3)
    assert arc.jump_kinds.count("G1") > 15 * arc.jump_kinds.count("G2")


def test_timers_stay_periodic_when_the_reset_phase_differs_from_the_start(section6):
    # tau_c(0, 0) = 0.175, reset to 0.15: tau_g at each input change is 0.025 in exact arithmetic.
    # Rounding of the timer arithmetic would let it drift by about 1e-17 per period; timers that
    # agree to 15 digits open the same period, so it stays put.
    arc = simulate(section6, 60.0, reset="min")
    after_g2 = (np.flatnonzero(np.diff(arc.j) == 1) + 1)[np.array(arc.jump_kinds) == "G2"]
    values = arc.tau_g[after_g2[1:]]
    assert values.size > 390 and np.all(values == values[0]) and abs(values[0] - 0.025) < 1e-16
    g2_times = arc.t[after_g2]
    np.testing.assert_allclose(g2_times, 0.175 + 0.15 * np.arange(g2_times.size), rtol=0, atol=1e-11)
    assert_matches_reference(section6, 6.0137, reset="min")


# -- perturbed H_FO^iota --------------------------------------------------------------------------

TABLE1 = Perturbation(
    A_hat="ones",
    B_hat="ones",
    H_hat="ones",
    scale=0.3,
    kappa_c=-1.0,
    kappa_g=-1.0,
    theta_comp=0.5,
    theta_min=0.5,
    theta_max=0.5,
)


@pytest.mark.parametrize("sampling", SAMPLINGS)
@pytest.mark.parametrize("reset", ["min", "random"])
def test_section6_table1_perturbation_matches_reference(section6, sampling, reset):
    problem = section6.replace(perturbation=TABLE1)
    arc, _ = assert_matches_reference(problem, 4.017, sampling=sampling, reset=reset, perturbed=True)
    nominal = simulate(section6, 4.017, sampling=sampling, reset=reset)
    assert arc.jumps != nominal.jumps


def test_perturbation_section_of_a_problem_file_matches_reference(tmp_path, section6):
    path = tmp_path / "perturbed.toml"
    section6.replace(perturbation=TABLE1).save(path)
    assert "[perturbation]" in path.read_text()
    problem = load_problem(path)
    for sampling in SAMPLINGS:
        assert_matches_reference(problem, 3.0173, sampling=sampling, reset="mid", case3="g2_first", perturbed=True)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize(
    ("sampling", "reset", "case3"),
    [
        ("pre_jump", "mid", "g1_first"),
        ("post_jump", "random", "g2_first"),
        ("measured", (0.16, 0.21), "g1_first"),
    ],
)
def test_random_perturbed_plant_matches_reference(make_random_problem, kind, sampling, reset, case3):
    rng = np.random.default_rng(17)
    plain = make_random_problem(21, kind)
    n, m, p = plain.plant.n, plain.plant.m, plain.plant.p
    perturbation = Perturbation(
        A_hat=rng.normal(size=(n, n)),
        B_hat="ones",
        H_hat=rng.normal(size=(p, m)),
        scale=0.1,
        kappa_c=0.3,
        kappa_g=-0.2,
        theta_comp=-0.01,
        theta_min=-0.02,
        theta_max=0.03,
    )
    problem = plain.replace(
        perturbation=perturbation, initial=InitialCondition(x=plain.initial.x, tau_c=0.2, tau_g=0.04)
    )
    arc, _ = assert_matches_reference(problem, 2.0137, sampling=sampling, reset=reset, case3=case3, perturbed=True)
    resets = arc.tau_c[1:][np.diff(arc.j) == 1][np.array(arc.jump_kinds) == "G2"]
    assert np.all((resets >= 0.13 - 1e-12) & (resets <= 0.23 + 1e-12))
    assert np.all(arc.tau_g[1:][np.diff(arc.j) == 1][np.array(arc.jump_kinds) == "G1"] == pytest.approx(0.04))


# -- Section VI: which sampling converges ---------------------------------------------------------


def test_section6_post_jump_converges(section6):
    arc = simulate(section6, 20.0, sampling="post_jump", reset="mid")
    assert np.linalg.norm(arc.x_final - section6.optimum.x) < 1e-10
    np.testing.assert_allclose(arc.u_final, [3.5625], rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "options", [{}, {"reset": "mid"}, {"sampling": "measured"}, {"sampling": "measured", "reset": "mid"}]
)
def test_section6_pre_jump_and_measured_do_not_converge(section6, options):
    arc = simulate(section6, 20.0, **options)
    error = arc.error(section6.optimum.x)
    last_second = error[arc.t >= 19.0]
    assert error[-1] > 0.1
    assert last_second.max() > 0.1
    assert last_second.max() - last_second.min() > 0.1  # still oscillating, not settled


# -- arc structure and termination ----------------------------------------------------------------


def test_arc_rows_and_jump_structure(section6):
    arc = simulate(section6, 1.013, reset="mid")
    jumps = np.flatnonzero(np.diff(arc.j) == 1)
    assert np.all(np.diff(arc.j) >= 0) and np.all(np.diff(arc.j) <= 1)
    assert np.all(arc.t[jumps] == arc.t[jumps + 1])
    assert np.all(np.diff(arc.t)[np.diff(arc.j) == 0] > 0)
    np.testing.assert_array_equal(arc.x[jumps], arc.x[jumps + 1])
    assert arc.jumps == arc.j[-1] == len(arc.jump_kinds)


def test_jump_due_exactly_at_t_end_is_not_taken(section6):
    # tau_g(0, 0) = tau_comp = 0.05: G1 at t = 0.05 and again at 0.1 = t_end (not taken).
    arc = simulate(section6, 0.1)
    assert arc.jump_kinds == ("G1",)
    assert arc.tau_g[-1] == pytest.approx(0.0, abs=1e-15)
    init = section6.initial
    A, B = section6.plant.A, section6.plant.B
    x_expected = scipy.linalg.expm(0.1 * A) @ init.x + np.linalg.solve(
        A, (scipy.linalg.expm(0.1 * A) - np.eye(4)) @ B @ init.u
    )
    np.testing.assert_allclose(arc.x_final, x_expected, rtol=0, atol=1e-12)


def test_zero_horizon_takes_no_jump(section6):
    problem = section6.replace(initial=InitialCondition(x=[0, 5, 10, 15], u=[0], z=[0], tau_c=0.1, tau_g=0.0))
    arc = simulate(problem, 0.0)
    assert arc.jumps == 0 and arc.t.size == 1
    assert simulate(problem, 0.01).jump_kinds == ("G1",)


def test_j_max_stops_after_that_jump(section6):
    full = simulate(section6, 3.013, reset="mid")
    arc = simulate(section6, 3.013, j_max=10, reset="mid")
    assert arc.termination == "j_max" and arc.jumps == 10
    assert arc.jump_kinds == full.jump_kinds[:10]
    np.testing.assert_allclose(arc.state_matrix()[-1], full.restrict_j(10).state_matrix()[-1], rtol=0, atol=0)
    # The arc is the solution on j <= j_max: it flows in I^{j_max} until jump j_max + 1 is due.
    assert arc.t_final == full.jump_times[10]


def test_defaults_of_the_initial_state(make_random_problem):
    problem = make_random_problem(2, "ball")
    arc = simulate(problem, 0.0)
    u0 = problem.input_set.project(np.zeros(problem.plant.m))
    np.testing.assert_allclose(arc.u[0], u0)
    np.testing.assert_allclose(arc.z[0], u0)
    np.testing.assert_allclose(
        arc.ys[0], -problem.plant.Psi @ np.linalg.solve(problem.plant.A, problem.plant.B @ u0) + problem.plant.d
    )
    assert (arc.tau_c[0], arc.tau_g[0]) == (0.2, 0.05)


# -- validation -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "options", "message"),
    [
        ({}, {"t_end": -1.0}, "t_end: expected a non-negative finite time"),
        ({}, {"t_end": float("inf")}, "t_end: expected a non-negative finite time"),
        ({}, {"j_max": -1}, "j_max: expected a non-negative integer"),
        ({}, {"case3": "both"}, "case3: expected one of g1_first, g2_first, found 'both'"),
        ({}, {"sampling": "later"}, "sampling: expected one of pre_jump, post_jump, measured"),
        ({}, {"reset": "median"}, "reset: expected one of min, max, mid, random or a list of numbers"),
        ({}, {"reset": [0.1]}, r"reset: sequence value 0.1 lies outside the reset interval \[0.15, 0.2\]"),
        ({}, {"reset": []}, "reset: an explicit sequence needs at least one value"),
        ({}, {"perturbed": True}, r"perturbed: the problem has no \[perturbation\] section"),
        ({"initial": InitialCondition(tau_c=0.3)}, {}, r"initial.tau_c: expected a value in \[0, 0.2\]"),
        ({"initial": InitialCondition(tau_g=0.06)}, {}, r"initial.tau_g: expected a value in \[0, 0.05\]"),
        ({"initial": InitialCondition(u=[6.0])}, {}, "initial.u: expected a point of the input set U"),
        ({"initial": InitialCondition(z=[-5.1])}, {}, "initial.z: expected a point of the input set U"),
    ],
)
def test_simulate_rejects_bad_options(section6, changes, options, message):
    options = {"t_end": 1.0, **options}
    with pytest.raises(ProblemError, match=message):  # u outside U is refused when the problem is built
        simulate(section6.replace(**changes), **options)
