"""A seeded corpus of random stable problems for the closed-loop verdict (issue 9).

n in 2..8 states, m in 1..3 inputs; A random, symmetric or Jordan-type (made Hurwitz); U a box, a
ball or a polytope (a box cut by random half-planes); gamma half of the time small enough for
q < 1 (Lemma 3), otherwise up to the largest step that keeps I - gamma Qu a contraction.
"""

from __future__ import annotations

import numpy as np

from hfo_analysis import Algorithm, Ball, Box, FOProblem, InitialCondition, Objective, Plant, Polytope, Timing
from hfo_analysis.constants import step_size_analysis

KINDS_A = ("random", "symmetric", "jordan")
KINDS_U = ("box", "ball", "polytope")


def _system_matrix(rng: np.random.Generator, n: int, kind: str) -> np.ndarray:
    if kind == "symmetric":
        basis, _ = np.linalg.qr(rng.standard_normal((n, n)))
        return -basis @ np.diag(rng.uniform(0.3, 4.0, n)) @ basis.T
    if kind == "jordan":
        block = -rng.uniform(0.3, 3.0) * np.eye(n) + np.diag(rng.uniform(0.5, 2.0, n - 1), 1)
        similarity = np.eye(n) + 0.3 * rng.standard_normal((n, n))
        return similarity @ block @ np.linalg.inv(similarity)
    matrix = rng.standard_normal((n, n)) / np.sqrt(n)
    shift = np.max(np.linalg.eigvals(matrix).real) + rng.uniform(0.2, 2.0)
    return matrix - shift * np.eye(n)


def _input_set(rng: np.random.Generator, m: int, kind: str):
    if kind == "box":
        half = rng.uniform(0.5, 3.0, m)
        center = rng.uniform(-0.5, 0.5, m)
        return Box(center - half, center + half)
    if kind == "ball":
        return Ball(rng.uniform(-0.5, 0.5, m), float(rng.uniform(0.5, 3.0)))
    half = rng.uniform(0.5, 3.0, m)
    cuts = rng.standard_normal((2, m))
    cuts /= np.linalg.norm(cuts, axis=1, keepdims=True)
    G = np.vstack([np.eye(m), -np.eye(m), cuts])
    h = np.concatenate([half, half, rng.uniform(0.3, 1.0, 2) * (np.abs(cuts) @ half)])
    return Polytope(G, h)


def random_problem(seed: int, kind_A: str, kind_U: str, m: int, n: int | None = None) -> FOProblem:
    """One problem of the corpus, reproducible from its arguments (n drawn in 2..8 unless given)."""
    rng = np.random.default_rng(seed)
    drawn = int(rng.integers(max(2, m), 9))
    n = drawn if n is None else n
    A = _system_matrix(rng, n, kind_A)
    B = rng.standard_normal((n, m))
    p = int(rng.integers(1, n + 1))
    Psi = rng.standard_normal((p, n))
    d = 0.2 * rng.standard_normal(p)
    H = -Psi @ np.linalg.solve(A, B)
    Qu = np.diag(rng.uniform(0.2, 2.0, m))
    Qy = np.diag(rng.uniform(0.2, 2.0, p))
    yhat = rng.uniform(0.5, 4.0) * rng.standard_normal(p)
    steps = step_size_analysis(Qu, Qy, H, 1.0)
    if rng.random() < 0.5:
        gamma = rng.uniform(0.2, 0.95) * steps.gamma_max_q
    else:
        gamma = rng.uniform(0.2, 0.95) * steps.gamma_max_contraction
    tau_comp = float(rng.uniform(0.01, 0.1))
    tau_min = tau_comp * float(rng.uniform(1.0, 6.0))
    tau_max = tau_min * float(rng.uniform(1.0, 2.0))
    return FOProblem(
        Plant(A, B, Psi, d),
        Objective(Qu, Qy, yhat),
        _input_set(rng, m, kind_U),
        Timing(tau_comp, tau_min, tau_max),
        Algorithm(float(gamma)),
        InitialCondition(x=rng.standard_normal(n)),
    )


def corpus(count: int, seed: int = 0) -> list[tuple[dict, FOProblem]]:
    """``count`` problems cycling through m x A kind x U kind, each with its description."""
    items = []
    for index in range(count):
        m = 1 + index % 3
        kind_U = KINDS_U[(index // 3) % 3]
        kind_A = KINDS_A[(index // 9) % 3]
        items.append(
            (
                {"index": index, "m": m, "U": kind_U, "A": kind_A},
                random_problem(seed * 100003 + index, kind_A, kind_U, m),
            )
        )
    return items
