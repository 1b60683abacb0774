"""Theorem 1's inequality: false as stated on some problems, the corrected one against simulations."""

from __future__ import annotations

import numpy as np
import pytest

from hfo_analysis import (
    Algorithm,
    Box,
    FOProblem,
    InitialCondition,
    Objective,
    Plant,
    Timing,
    check_hypotheses,
    simulate,
)
from hfo_analysis.constants import compute_constants, step_size_analysis, theorem1_bound, theorem1_constant


def _problem(seed: int, q_fraction: float, x0_scale: float, spread: float = 1.5) -> FOProblem:
    """A small random problem that satisfies every hypothesis of Theorem 1 (symmetric A: M = 1)."""
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 5)), int(rng.integers(1, 3))
    basis, _ = np.linalg.qr(rng.standard_normal((n, n)))
    A = -basis @ np.diag(rng.uniform(0.5, 3.0, n)) @ basis.T
    B = rng.standard_normal((n, m))
    H = -np.linalg.solve(A, B)
    Qu, Qy = np.diag(rng.uniform(0.5, 2.0, m)), np.eye(n)
    gamma = q_fraction * step_size_analysis(Qu, Qy, H, 1.0).gamma_max_q
    tau_comp = float(rng.uniform(0.03, 0.1))
    tau_min = tau_comp * float(rng.uniform(1.0, 3.0))
    return FOProblem(
        Plant(A, B, np.eye(n), np.zeros(n)),
        Objective(Qu, Qy, rng.standard_normal(n)),
        Box(-np.ones(m), np.ones(m)),
        Timing(tau_comp, tau_min, tau_min * float(rng.uniform(1.0, spread))),
        Algorithm(float(gamma)),
        InitialCondition(x=x0_scale * rng.standard_normal(n)),
    )


def _distance_to_A(problem: FOProblem, arc, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, ||phi(t, j)||_A) at five points of every flow interval, from the simulated arc."""
    times, distances = [], []
    for j in range(arc.jumps + 1):
        t, states = arc.dense_interval(j, 5)
        x = states[:, : problem.plant.n]
        times.append(t)
        distances.append(np.maximum(0.0, np.linalg.norm(x - problem.optimum.x, axis=1) - radius))
    return np.concatenate(times), np.concatenate(distances)


def test_paper_inequality_fails_where_its_constant_term_is_negative():
    # q close to 1 (small gamma) and M = 1: the constant term is negative, so the paper's
    # inequality already fails at t = 0 for a solution that starts inside A
    problem = _problem(3, 1e-3, 0.0, spread=1.0)
    constants = compute_constants(problem)
    assert constants.theorem1_applies and constants.M == pytest.approx(1.0)
    constant = theorem1_constant(constants)
    assert constant < 0
    check = check_hypotheses(problem, constants=constants)["theorem1_inequality"]
    assert check.holds is False and "false" in check.detail
    arc = simulate(problem, 2.0)
    t, distance = _distance_to_A(problem, arc, constants.radii.r_proof)
    paper = theorem1_bound(constants, t, float(distance[0]))
    assert np.any(distance > paper + 1e-9)  # the paper's right-hand side is violated
    corrected = theorem1_bound(constants, t, float(distance[0]), corrected=True)
    assert np.all(distance <= corrected + 1e-9)
    late = t >= problem.timing.tau_min
    assert np.allclose(np.maximum(paper[late], 0.0), corrected[late])


@pytest.mark.parametrize("seed", range(6))
def test_corrected_inequality_holds_on_random_problems(seed):
    problem = _problem(seed, [0.05, 0.5, 0.9][seed % 3], 0.0)
    constants = compute_constants(problem)
    assert constants.theorem1_applies
    if seed % 2:  # start outside A: ||phi(0, 0)||_A = r_proof
        direction = np.linspace(1.0, -1.0, problem.plant.n) / np.linalg.norm(np.linspace(1.0, -1.0, problem.plant.n))
        x0 = problem.optimum.x + 2 * constants.radii.r_proof * direction
        problem = problem.replace(initial=InitialCondition(x=x0))
    for reset in ("min", "max", "random"):
        arc = simulate(problem, 4.0, reset=reset, seed=seed)
        t, distance = _distance_to_A(problem, arc, constants.radii.r_proof)
        bound = theorem1_bound(constants, t, float(distance[0]), corrected=True)
        assert np.all(distance <= bound + 1e-9), reset
        assert seed % 2 == 0 or distance[0] == pytest.approx(constants.radii.r_proof)


def test_inequality_is_not_applicable_where_a_hypothesis_fails():
    """q >= 1 (gamma above Lemma 3's limit): Theorem 1 makes no claim, so its inequality is not listed as failing."""
    from hfo_analysis.cli.analysis import _check_human
    from hfo_analysis.convergence import Verdict

    problem = _problem(3, 1.5, 0.0)
    report = check_hypotheses(problem)
    assert report["q_unit_interval"].holds is False
    check = report["theorem1_inequality"]
    assert check.holds is None and check.status is Verdict.NOT_APPLICABLE
    listing = _check_human(report.to_dict()).splitlines()[-1]
    assert "q_unit_interval" in listing and "theorem1_inequality" not in listing
