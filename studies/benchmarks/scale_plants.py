"""The plant families of the scale benchmark (issue 11), shared by bench_scale.py and quick checks."""

from __future__ import annotations

import numpy as np

from hfo_analysis import Algorithm, Box, FOProblem, Objective, Plant, Timing


def banded_plant(n: int, seed: int = 0) -> FOProblem:
    """A = -diag(U(1, 3)) + three random super-diagonals N(0, 1); B, Psi random / sqrt(n); m = 2,
    p = 3; box U = [-1, 1]^2; Section VI timing; gamma = 1 / L."""
    rng = np.random.default_rng(seed)
    A = -np.diag(rng.uniform(1.0, 3.0, size=n))
    for k in (1, 2, 3):
        A += np.diag(rng.normal(size=n - k), k)
    B, Psi = rng.normal(size=(n, 2)) / np.sqrt(n), rng.normal(size=(3, n)) / np.sqrt(n)
    return _problem(A, B, Psi, Timing(0.05, 0.15, 0.2), f"banded-{n}")


def chain_plant(n: int, scale: float | None = None) -> FOProblem:
    """The diffusion chain A = scale tridiag(1, -2, 1) (scale n/4 by default), inputs at states 0
    and n/2, 5 evenly spaced outputs; tau_comp = 0.01, [tau_min, tau_max] = [0.03, 0.04]."""
    scale = n / 4 if scale is None else scale
    A = scale * (np.diag(-2.0 * np.ones(n)) + np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1))
    B = np.zeros((n, 2))
    B[0, 0] = B[n // 2, 1] = 1.0
    Psi = np.zeros((5, n))
    Psi[np.arange(5), np.linspace(0, n - 1, 5).astype(int)] = 1.0
    return _problem(A, B, Psi, Timing(0.01, 0.03, 0.04), f"chain-{n}", gamma=0.2)


def _problem(
    A: np.ndarray, B: np.ndarray, Psi: np.ndarray, timing: Timing, name: str, gamma: float | None = None
) -> FOProblem:
    p, m = Psi.shape[0], B.shape[1]
    H = -Psi @ np.linalg.solve(A, B)
    yhat = H @ np.full(m, 3.0)
    if gamma is None:
        gamma = 1.0 / float(np.linalg.eigvalsh(np.eye(m) + H.T @ H)[-1])
    return FOProblem(
        Plant(A, B, Psi, np.zeros(p)),
        Objective(np.eye(m), np.eye(p), yhat),
        Box(-np.ones(m), np.ones(m)),
        timing,
        Algorithm(gamma),
        name=name,
    )
