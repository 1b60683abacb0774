"""Exact flows of x' = A x + B u (LinearFlow) against solve_ivp and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from scipy.integrate import solve_ivp

from hfo_analysis.flow import LinearFlow


def integrate(A: np.ndarray, B: np.ndarray, x0: np.ndarray, u: np.ndarray, h: float) -> np.ndarray:
    """x(h) of x' = A x + B u by DOP853 with tight tolerances."""
    solution = solve_ivp(lambda _, x: A @ x + B @ u, (0.0, h), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    return solution.y[:, -1]


@pytest.mark.parametrize("seed", range(4))
def test_step_against_solve_ivp_and_the_closed_form(seed):
    rng = np.random.default_rng(seed)
    n, m = 5, 2
    A = rng.normal(size=(n, n)) - 2.0 * np.eye(n)
    B, x0, u = rng.normal(size=(n, m)), rng.normal(size=n), rng.normal(size=m)
    flow = LinearFlow(A, B)
    for h in (1e-3, 0.05, 0.7, 2.0):
        x = flow.step(x0, u, h)
        np.testing.assert_allclose(x, integrate(A, B, x0, u, h), rtol=0, atol=1e-9)
        # x(h) - x_inf = e^{Ah} (x0 - x_inf), x_inf = -A^{-1} B u
        x_inf = -np.linalg.solve(A, B @ u)
        transition, gain = flow.matrices(h)
        np.testing.assert_allclose(x - x_inf, transition @ (x0 - x_inf), rtol=0, atol=1e-11)
        np.testing.assert_allclose(gain, np.linalg.solve(A, (transition - np.eye(n)) @ B), rtol=0, atol=1e-11)


def test_singular_A_double_integrator():
    flow = LinearFlow(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]))
    x = flow.step(np.array([1.0, 2.0]), np.array([3.0]), 0.5)
    np.testing.assert_allclose(x, [1.0 + 2.0 * 0.5 + 3.0 * 0.5**2 / 2, 2.0 + 3.0 * 0.5], rtol=0, atol=1e-14)


def test_zero_length_and_cache():
    flow = LinearFlow(-np.eye(2), np.eye(2), cache_size=2)
    x0 = np.array([1.0, 2.0])
    x = flow.step(x0, np.zeros(2), 0.0)
    np.testing.assert_array_equal(x, x0)
    assert x is not x0
    flow.step(x0, np.zeros(2), 0.1)
    flow.step(x0, np.zeros(2), 0.1 * (1 + 1e-15))  # same 13 significant digits: a hit
    assert (flow.hits, flow.misses) == (1, 1)
    flow.step(x0, np.zeros(2), 0.2)
    flow.step(x0, np.zeros(2), 0.3)  # evicts 0.1 (least recently used)
    flow.step(x0, np.zeros(2), 0.1)
    assert (flow.hits, flow.misses) == (1, 4)
    np.testing.assert_allclose(flow.step(x0, np.zeros(2), 0.3), np.exp(-0.3) * x0, rtol=1e-14)


# -- flows of any length in the eigenbasis (ModalFlow) -----------------------------------------------


def _expm_rows(A: np.ndarray, B: np.ndarray, x0: np.ndarray, u: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """x after each flow by one scipy expm of the augmented matrix per flow (independent of the module)."""
    n, m = B.shape
    generator = np.zeros((n + m, n + m))
    generator[:n, :n], generator[:n, n:] = A, B
    rows = [x0]
    for h in lengths:
        block = scipy.linalg.expm(generator * h)
        rows.append(block[:n, :n] @ rows[-1] + block[:n, n:] @ u)
    return np.array(rows)


@pytest.mark.parametrize("kind", ["symmetric", "nonnormal", "oscillatory"])
def test_modal_flow_matches_expm_to_1e12(kind: str) -> None:
    rng = np.random.default_rng(3)
    n, m = 40, 2
    if kind == "symmetric":
        A = 50.0 * (np.diag(-2.0 * np.ones(n)) + np.diag(np.ones(n - 1), 1) + np.diag(np.ones(n - 1), -1))
    elif kind == "nonnormal":
        A = -np.diag(rng.uniform(1.0, 3.0, size=n)) + 0.3 * np.diag(rng.normal(size=n - 1), 1)
    else:
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        A = Q @ (-np.eye(n) + 3.0 * (np.eye(n, k=1) - np.eye(n, k=-1))) @ Q.T  # normal, complex spectrum
    B, x0, u = rng.normal(size=(n, m)), rng.normal(size=n), rng.normal(size=m)
    modal = LinearFlow(A, B).modal
    assert modal is not None
    lengths = rng.uniform(0.0, 0.05, size=30)
    expected = _expm_rows(A, B, x0, u, lengths)
    rows = modal.rows(x0, u, lengths)
    scale = np.linalg.norm(expected, axis=1, keepdims=True)
    assert np.max(np.abs(rows - expected) / scale) < 1e-12


def test_modal_flow_refuses_an_ill_conditioned_basis() -> None:
    jordan = np.array([[-3.0, 0, 0], [3, -3, 0], [0, 3, -3]])
    assert LinearFlow(jordan, np.ones((3, 1))).modal is None
