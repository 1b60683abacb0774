"""Shared fixtures: the Section VI problem, its constants and design (computed once per test run),
and seeded random stable problems."""

from __future__ import annotations

import itertools
import os

# One BLAS thread per test worker: the matrices are small, and pytest-xdist already runs one worker per
# core, so more threads only contend (the suite takes about twice as long). Set before numpy loads; the
# workers inherit it. A value the user exported is kept.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hfo_analysis import (
    Algorithm,
    Ball,
    Box,
    FOProblem,
    HFOConstants,
    InitialCondition,
    InputSet,
    Objective,
    Perturbation,
    Plant,
    Polytope,
    PreFeedbackDesign,
    ProblemError,
    Timing,
    compute_constants,
    design_prefeedback,
    load_problem,
)

ROOT = Path(__file__).resolve().parents[1]
SECTION6 = ROOT / "problems" / "paper_section6.toml"
SHARED_PROBLEMS = Path(__file__).resolve().parents[2] / "shared" / "problems"

#: Timing of the random problems: tau_min = 3 tau_comp and tau_max = 4 tau_comp, so the resets
#: ``min`` and ``max`` make both timers reach zero together (Case (iii)) at every input change.
RANDOM_TIMING = Timing(tau_comp=0.05, tau_min=0.15, tau_max=0.20)


def random_input_set(rng: np.random.Generator, kind: str, m: int) -> InputSet:
    """A random box, ball or (bounded, full-dimensional) polytope in R^m around the origin.

    Parameters
    ----------
    rng
        Seeded generator.
    kind
        ``"box"``, ``"ball"`` or ``"polytope"``.
    m
        Dimension.
    """
    if kind == "box":
        center, half = 0.2 * rng.normal(size=m), rng.uniform(0.5, 1.5, size=m)
        return Box(center - half, center + half)
    if kind == "ball":
        return Ball(0.2 * rng.normal(size=m), float(rng.uniform(0.5, 1.5)))
    while True:
        G = rng.normal(size=(2 * m + 2, m))
        try:
            return Polytope(G, rng.uniform(0.5, 1.5, size=G.shape[0]))
        except ProblemError:
            continue


def random_problem(seed: int, kind: str = "box", *, perturbation: Perturbation | None = None) -> FOProblem:
    """A random problem with a Hurwitz plant (n = 3..6, m = 1..3, p = 2..4) and U of ``kind``.

    The target ``yhat`` is the output of an input well outside U, so the projection is active;
    gamma = 1 / lambda_max(Qu + H^T Qy H); x(0, 0) is random, the rest takes the defaults.
    """
    rng = np.random.default_rng(seed)
    n, m, p = int(rng.integers(3, 7)), int(rng.integers(1, 4)), int(rng.integers(2, 5))
    M = rng.normal(size=(n, n))
    A = M - (np.max(np.linalg.eigvals(M).real) + rng.uniform(0.5, 1.5)) * np.eye(n)
    B, Psi, d = rng.normal(size=(n, m)), rng.normal(size=(p, n)), 0.1 * rng.normal(size=p)
    L_u, L_y = rng.normal(size=(m, m)), rng.normal(size=(p, p))
    Qu, Qy = L_u @ L_u.T + 0.1 * np.eye(m), L_y @ L_y.T + 0.1 * np.eye(p)
    H = -Psi @ np.linalg.solve(A, B)
    yhat = H @ (3.0 * rng.choice([-1.0, 1.0], size=m)) + d
    gamma = 1.0 / float(np.linalg.eigvalsh(Qu + H.T @ Qy @ H)[-1])
    return FOProblem(
        Plant(A, B, Psi, d),
        Objective(Qu, Qy, yhat),
        random_input_set(rng, kind, m),
        RANDOM_TIMING,
        Algorithm(gamma),
        InitialCondition(x=rng.normal(size=n)),
        perturbation,
        f"random-{kind}-{seed}",
    )


def two_input_problem(input_set: InputSet, yhat_scale: float = 1.0, gamma: float = 0.3) -> FOProblem:
    """A 3-state plant with two inputs (the closed-loop verdict's multi-input examples)."""
    A = np.array([[-2.0, 1.0, 0.0], [0.0, -3.0, 1.0], [0.0, 0.0, -1.5]])
    B = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    return FOProblem(
        Plant(A, B, np.eye(3), np.zeros(3)),
        Objective(np.diag([0.5, 0.8]), np.eye(3), yhat_scale * np.array([0.3, -0.2, 0.4])),
        input_set,
        Timing(0.05, 0.15, 0.2),
        Algorithm(gamma),
        InitialCondition(x=np.array([1.0, -1.0, 0.5])),
    )


@pytest.fixture(scope="session")
def section6() -> FOProblem:
    """The nominal example of Section VI (problems/paper_section6.toml)."""
    return load_problem(SECTION6)


@pytest.fixture(scope="session")
def make_random_problem() -> Callable[..., FOProblem]:
    """The factory :func:`random_problem`."""
    return random_problem


@pytest.fixture(scope="session")
def section6_constants(section6: FOProblem) -> HFOConstants:
    """compute_constants of the Section VI example, once per test run."""
    return compute_constants(section6)


@pytest.fixture(scope="session")
def section6_design(section6: FOProblem) -> PreFeedbackDesign:
    """The Section VI pre-feedback design for eta = 1 by pole placement, once per test run (the
    search is the most expensive computation of the suite: share it, do not repeat it)."""
    return design_prefeedback(section6, 1.0, method="place")


def post_jump_steady_state_error(problem: FOProblem, scale: float) -> float:
    """||x_inf - x_tilde|| of H_FO^iota with A_hat = B_hat = H_hat = scale J (Table I), in closed form.

    Independent of the toolkit: numpy on the problem data, for one input and a box U (Section VI).
    With ``post_jump`` sampling y_s = (H + H_hat) u + d at an input change while the gradient uses
    the nominal H, so the loop settles where Qu u + H^T Qy ((H + H_hat) u + d - yhat) = 0, clipped
    to U; the plant then rests at x_inf = -(A + A_hat)^-1 (B + B_hat) u. The optimum x_tilde is the
    same formula with no perturbation.
    """
    plant, objective, box = problem.plant, problem.objective, problem.input_set
    assert plant.B.shape[1] == 1 and isinstance(box, Box), "the closed form is for one input and a box"
    H = -plant.Psi @ np.linalg.solve(plant.A, plant.B)
    ones = np.ones_like

    def rest(s: float) -> np.ndarray:
        gain = H + s * ones(H)
        u = -(H.T @ objective.Qy @ (plant.d - objective.yhat)) / (objective.Qu + H.T @ objective.Qy @ gain)
        u = np.clip(u.ravel(), box.lower, box.upper)
        return -np.linalg.solve(plant.A + s * ones(plant.A), (plant.B + s * ones(plant.B)) @ u)

    return float(np.linalg.norm(rest(scale) - rest(0.0)))


def polyhedral_vi(K: np.ndarray, c: np.ndarray, G: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    """The solution of VI(K u + c, {G u <= h}) by its KKT conditions, K u + c + G_S^T lambda = 0 with lambda >= 0
    on the active faces S, tried on every set of at most m faces (K need not be symmetric)."""
    m = c.shape[0]
    for size in range(m + 1):
        for active in itertools.combinations(range(G.shape[0]), size):
            G_s = G[list(active)]
            system = np.block([[K, G_s.T], [G_s, np.zeros((size, size))]])
            if abs(np.linalg.det(system)) < 1e-12:
                continue
            solution = np.linalg.solve(system, np.concatenate([-c, h[list(active)]]))
            u, multipliers = solution[:m], solution[m:]
            if np.all(multipliers >= -1e-10) and np.all(G @ u <= h + 1e-9):
                return u
    return None
