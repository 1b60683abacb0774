"""Margins and worst-case perturbations (issue 4) against closed forms and independent searches."""

from __future__ import annotations

import functools
import itertools
import json
import math

import numpy as np
import pytest
import scipy.linalg
from conftest import SECTION6, polyhedral_vi

from hfo_analysis import Algorithm, Ball, Box, FOProblem, Objective, Perturbation, Plant, Polytope, ProblemError, Timing
from hfo_analysis.cli import main
from hfo_analysis.margins import complex_stability_radius, directional_margin
from hfo_analysis.model import Sampling
from hfo_analysis.worstcase import error_upper_bound, fixed_point_error, worst_case


def _random_hurwitz(rng: np.random.Generator, n: int) -> np.ndarray:
    M = rng.standard_normal((n, n))
    return M - (np.max(np.linalg.eigvals(M).real) + rng.uniform(0.2, 1.0)) * np.eye(n)


def _grid_radius(A: np.ndarray, omegas: np.ndarray) -> float:
    stack = A[None, :, :] - 1j * omegas[:, None, None] * np.eye(A.shape[0])[None]
    return float(np.min(np.linalg.svd(stack, compute_uv=False)[:, -1]))


def _abscissa_bisection(A: np.ndarray, E: np.ndarray, upper: float) -> float:
    """Independent: scan then bisect on max Re eig(A + mu E)."""
    grid = np.linspace(0, upper, 2001)
    alpha = np.array([np.max(np.linalg.eigvals(A + mu * E).real) for mu in grid])
    i = int(np.argmax(alpha >= 0))
    assert alpha[i] >= 0 and i > 0
    lo, hi = grid[i - 1], grid[i]
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if np.max(np.linalg.eigvals(A + mid * E).real) < 0 else (lo, mid)
    return (lo + hi) / 2


# -- margins ---------------------------------------------------------------------------------------


def test_radius_symmetric_equals_distance_to_axis() -> None:
    rng = np.random.default_rng(1)
    M = rng.standard_normal((5, 5))
    A = -(M @ M.T) - 0.3 * np.eye(5)
    expected = float(np.min(np.abs(np.linalg.eigvalsh(A))))
    assert complex_stability_radius(A).value == pytest.approx(expected, rel=1e-9)


def test_radius_normal_with_complex_pairs() -> None:
    blocks = [np.array([[-0.7, 2.0], [-2.0, -0.7]]), np.array([[-0.4, 5.0], [-5.0, -0.4]]), np.array([[-1.5]])]
    Q, _ = np.linalg.qr(np.random.default_rng(2).standard_normal((5, 5)))
    A = Q @ scipy.linalg.block_diag(*blocks) @ Q.T
    result = complex_stability_radius(A)
    assert result.value == pytest.approx(0.4, rel=1e-9)
    assert result.omega == pytest.approx(5.0, rel=1e-6)


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_radius_against_dense_grid(seed: int) -> None:
    A = _random_hurwitz(np.random.default_rng(seed), 4)
    top = 2 * float(np.max(np.abs(np.linalg.eigvals(A)))) + 2 * float(np.linalg.norm(A, 2))
    grid = _grid_radius(A, np.linspace(0, top, 200001))
    value = complex_stability_radius(A).value
    assert value <= grid + 1e-12
    assert value >= grid - 1e-8


def test_radius_not_hurwitz_is_zero() -> None:
    assert complex_stability_radius(np.array([[0.5, 1.0], [0.0, -1.0]])).value == 0.0


def test_section6_margins(section6) -> None:
    A = section6.plant.A
    ones = np.ones(4)
    closed_form = -1.0 / float(ones @ np.linalg.solve(A, ones))  # determinant lemma: 1 + mu 1^T A^-1 1 = 0
    margin = directional_margin(A, "ones")
    assert closed_form == pytest.approx(0.3, abs=1e-14)
    assert margin.mu_star == pytest.approx(closed_form, abs=1e-12)
    assert margin.mu_star == pytest.approx(_abscissa_bisection(A, np.ones((4, 4)), 1.0), abs=1e-9)
    assert margin.crossing == "real"
    assert margin.structured_radius == pytest.approx(0.3 * 4.0, abs=1e-11)
    # Table I's mu >= mu* leave Assumption 1: the spectral abscissa of A + mu J reaches 0
    abscissa = [float(np.max(np.linalg.eigvals(A + mu * np.ones((4, 4))).real)) for mu in (0.1, 0.3, 0.5, 0.7, 0.9)]
    assert abscissa[0] < 0 and all(value >= -1e-12 for value in abscissa[1:])
    sigma_min = float(np.linalg.svd(A, compute_uv=False)[-1])
    assert complex_stability_radius(A).value <= sigma_min + 1e-12


def test_margin_complex_crossing() -> None:
    A = np.array([[-1.0, 1.0], [-1.0, -1.0]])  # eigenvalues -1 +- i; A + mu I crosses at mu = 1, omega = 1
    margin = directional_margin(A, np.eye(2))
    assert margin.mu_star == pytest.approx(1.0, abs=1e-10)
    assert margin.crossing == "complex"
    assert margin.omega == pytest.approx(1.0, abs=1e-8)


@pytest.mark.parametrize("seed", [6, 7, 9])
def test_margin_random_against_bisection(seed: int) -> None:
    rng = np.random.default_rng(seed)
    A = _random_hurwitz(rng, 4)
    E = rng.standard_normal((4, 4)) + 3 * np.eye(4)  # eigenvalues in the right half-plane: A + mu E must cross
    margin = directional_margin(A, E)
    assert np.isfinite(margin.mu_star)
    assert margin.mu_star == pytest.approx(_abscissa_bisection(A, E, 2 * margin.mu_star + 1e-9), rel=1e-7)


def test_margin_infinite() -> None:
    A = _random_hurwitz(np.random.default_rng(8), 4)
    margin = directional_margin(A, -np.eye(4))  # A - mu I stays Hurwitz for every mu >= 0
    assert margin.mu_star == np.inf and margin.crossing == "none"


@pytest.mark.parametrize("seed", [6, 7, 9])
def test_margin_beyond_the_pencil_limit_agrees_with_the_pencil(seed: int) -> None:
    """With max_states below n^2 the Kronecker pencil is not formed: the scan above r_C(A) / ||E|| finds the
    pencil's mu* (and its crossing), lies above the stability radius's lower bound, and says it is an estimate."""
    from hfo_analysis.budget import Limits, limits

    rng = np.random.default_rng(seed)
    A = _random_hurwitz(rng, 6)
    E = rng.standard_normal((6, 6)) + 3 * np.eye(6)
    exact = directional_margin(A, E)
    with limits(Limits(max_states=30)):
        scanned = directional_margin(A, E)
    assert "estimate" in scanned.method and "Kronecker" in scanned.method
    assert scanned.mu_star == pytest.approx(exact.mu_star, rel=1e-9)
    assert scanned.crossing == exact.crossing
    assert scanned.mu_star * np.linalg.norm(E, 2) >= complex_stability_radius(A).value
    with limits(Limits(max_states=30)):
        never = directional_margin(A, -np.eye(6))
    assert never.mu_star == np.inf and "not proven beyond" in never.method


def test_margin_beyond_the_pencil_limit_finds_section6s_real_crossing(section6) -> None:
    """Section VI's E = J under a limit below n^2 = 16: the scan path gives the determinant lemma's mu* = 0.3
    (1 + mu 1^T A^-1 1 = 0), a real crossing."""
    from hfo_analysis.budget import Limits, limits

    A, ones = section6.plant.A, np.ones(4)
    with limits(Limits(max_states=10)):
        margin = directional_margin(A, "ones")
    assert margin.estimate and margin.crossing == "real"
    assert margin.mu_star == pytest.approx(-1.0 / float(ones @ np.linalg.solve(A, ones)), rel=1e-12)


# -- worst case ------------------------------------------------------------------------------------


def _independent_error(problem, A_hat, B_hat, H_hat) -> tuple[float, np.ndarray]:
    """Projected fixed-point iteration written out here (pre_jump sampling), and the error."""
    H, Qu, Qy = problem.H, problem.objective.Qu, problem.objective.Qy
    K = Qu + H.T @ Qy @ (H + H_hat)
    c = H.T @ Qy @ (problem.plant.d - problem.objective.yhat)
    box = problem.input_set
    u = np.zeros(K.shape[0])
    t = 0.5 / np.linalg.norm(K, 2)
    for _ in range(20000):
        u = np.clip(u - t * (K @ u + c), box.lower, box.upper)
    x = -np.linalg.solve(problem.plant.A + A_hat, (problem.plant.B + B_hat) @ u)
    return float(np.linalg.norm(x - problem.optimum.x)), u


def test_worst_case_section6(section6) -> None:
    a = b = h = 0.1
    result = worst_case(section6, a, b, h)
    assert not result.unbounded
    for matrix, bound in ((result.A_hat, a), (result.B_hat, b), (result.H_hat, h)):
        assert np.linalg.norm(matrix) <= bound * (1 + 1e-12)
    error, u = _independent_error(section6, result.A_hat, result.B_hat, result.H_hat)
    assert error == pytest.approx(result.error, abs=1e-6)
    assert u == pytest.approx(result.u_inf, abs=1e-6)
    # random search on the norm spheres (m = 1: the fixed point is clip(-c / K) for K > 0), vectorised
    rng = np.random.default_rng(11)
    count = 2000

    def sphere(shape, radius):
        s = rng.standard_normal((count, *shape))
        return radius * s / np.linalg.norm(s, axis=(1, 2), keepdims=True)

    dA, dB, dH = sphere((4, 4), a), sphere((4, 1), b), sphere((4, 1), h)
    H, Qu, Qy = section6.H, section6.objective.Qu, section6.objective.Qy
    K = Qu[0, 0] + np.einsum("i,ij,kj->k", H[:, 0], Qy, (H + dH)[:, :, 0])
    c = float(H[:, 0] @ Qy @ (section6.plant.d - section6.objective.yhat))
    assert np.all(K > 0)
    u = np.clip(-c / K, section6.input_set.lower[0], section6.input_set.upper[0])
    x = -np.linalg.solve(section6.plant.A + dA, (section6.plant.B + dB) * u[:, None, None])[:, :, 0]
    random_best = float(np.max(np.linalg.norm(x - section6.optimum.x, axis=1)))
    assert random_best <= result.error + 1e-9
    assert result.error > result.nominal_error
    assert result.perturbed_hurwitz


def test_worst_case_box_constraint_active(section6) -> None:
    """A tight box: the fixed point sits on the bound; the reported u_inf is still the projected fixed point."""
    tight = section6.replace(input_set=type(section6.input_set)(lower=[-1.0], upper=[1.0]))
    result = worst_case(tight, 0.05, 0.05, 0.05, starts=4)
    error, u = _independent_error(tight, result.A_hat, result.B_hat, result.H_hat)
    assert u == pytest.approx([1.0])
    assert error == pytest.approx(result.error, abs=1e-6)


def _random_fixed_points(problem, dH: np.ndarray) -> np.ndarray:
    """Projected fixed-point iterations for a batch of H_hat (pre_jump), vectorised; checks convergence."""
    H, Qu, Qy = problem.H, problem.objective.Qu, problem.objective.Qy
    K = Qu[None] + np.einsum("ij,njk->nik", H.T @ Qy, H[None] + dH)
    c = H.T @ Qy @ (problem.plant.d - problem.objective.yhat)
    sym_min = np.linalg.eigvalsh((K + K.transpose(0, 2, 1)) / 2)[:, 0]
    assert np.all(sym_min > 0)
    t = sym_min / np.linalg.norm(K, 2, axis=(1, 2)) ** 2
    lower, upper = problem.input_set.lower, problem.input_set.upper
    u = np.zeros((K.shape[0], K.shape[1]))
    for _ in range(20000):
        u = np.clip(u - t[:, None] * (np.einsum("nij,nj->ni", K, u) + c), lower, upper)
    residual = np.clip(u - t[:, None] * (np.einsum("nij,nj->ni", K, u) + c), lower, upper) - u
    assert np.max(np.abs(residual)) < 1e-12
    return u


@pytest.mark.parametrize("seed", [0, 5])
def test_worst_case_random_box_problems(make_random_problem, seed: int) -> None:
    """m = 2, 3 with active box constraints: IPOPT's best beats a random search on the norm spheres."""
    problem = make_random_problem(seed, "box")
    plant, H, Qy = problem.plant, problem.H, problem.objective.Qy
    K = problem.objective.Qu + H.T @ Qy @ H
    a = 0.3 * float(np.linalg.svd(plant.A, compute_uv=False)[-1])
    b, h = 0.3, 0.3 * float(np.linalg.eigvalsh(K)[0] / np.linalg.norm(H.T @ Qy, 2))
    result = worst_case(problem, a, b, h, starts=8)
    for matrix, bound in ((result.A_hat, a), (result.B_hat, b), (result.H_hat, h)):
        assert np.linalg.norm(matrix) <= bound * (1 + 1e-12)
    u = _random_fixed_points(problem, result.H_hat[None])[0]
    x = -np.linalg.solve(plant.A + result.A_hat, (plant.B + result.B_hat) @ u)
    assert np.linalg.norm(x - problem.optimum.x) == pytest.approx(result.error, abs=1e-6)
    rng = np.random.default_rng(seed + 100)
    count = 600

    def sphere(shape, radius):
        sample = rng.standard_normal((count, *shape))
        return radius * sample / np.linalg.norm(sample, axis=(1, 2), keepdims=True)

    dA, dB, dH = sphere(plant.A.shape, a), sphere(plant.B.shape, b), sphere(H.shape, h)
    us = _random_fixed_points(problem, dH)
    xs = -np.linalg.solve(plant.A[None] + dA, np.einsum("nij,nj->ni", plant.B[None] + dB, us)[..., None])[..., 0]
    assert float(np.max(np.linalg.norm(xs - problem.optimum.x, axis=1))) <= result.error + 1e-9


def test_worst_case_unbounded(section6) -> None:
    sigma_min = float(np.linalg.svd(section6.plant.A, compute_uv=False)[-1])
    result = worst_case(section6, sigma_min * 1.0001, 0.0, 0.0)
    assert result.unbounded and result.error is None
    assert np.linalg.norm(result.A_hat) <= sigma_min * 1.0001
    assert abs(np.linalg.det(section6.plant.A + result.A_hat)) < 1e-10
    assert not worst_case(section6, sigma_min * 0.5, 0.0, 0.0, starts=2).unbounded


def test_worst_case_zero_bounds_is_nominal(section6) -> None:
    result = worst_case(section6, 0.0, 0.0, 0.0, starts=1)
    assert result.error == pytest.approx(0.0, abs=1e-9)


def test_worst_case_negative_bound(section6) -> None:
    with pytest.raises(ProblemError, match="delta_B"):
        worst_case(section6, 0.1, -0.1, 0.1)


def _oscillator(damping: float) -> FOProblem:
    """x'' + damping x' + x = u: eigenvalues (-damping +- sqrt(damping^2 - 4)) / 2, so +-i exactly undamped."""
    return FOProblem(
        Plant(np.array([[0.0, 1.0], [-1.0, -damping]]), np.array([[0.0], [1.0]])),
        Objective(np.eye(1), np.eye(2), np.array([1.0, 0.0])),
        Box(-np.ones(1), np.ones(1)),
        Timing(tau_comp=0.05, tau_min=0.15, tau_max=0.2),
        Algorithm(0.1),
    )


def test_worst_case_refuses_a_plant_that_is_not_hurwitz(capsys, tmp_path) -> None:
    # undamped, A has eigenvalues +-i (A invertible, so the fixed points exist, but no solution converges)
    undamped = _oscillator(0.0)
    with pytest.raises(ProblemError, match="not Hurwitz.*Assumption 1"):
        worst_case(undamped, 0.01, 0.01, 0.01, starts=1)
    path = tmp_path / "undamped.toml"
    undamped.save(path)
    _one_line_error(
        capsys,
        ["worst-case", str(path), "--delta-A", "0.01", "--delta-B", "0.01", "--delta-H", "0.01"],
        "Assumption 1",
    )
    # damped (eigenvalues -1/4 +- i sqrt(15)/4): answered, the nominal fixed point is the optimum
    assert worst_case(_oscillator(0.5), 0.0, 0.0, 0.0, starts=1).error == pytest.approx(0.0, abs=1e-9)


def test_timer_effect(section6) -> None:
    perturbed = section6.replace(
        perturbation=Perturbation(kappa_c=-1.0, kappa_g=-1.0, theta_comp=0.5, theta_min=0.5, theta_max=0.5)
    )
    result = worst_case(perturbed, 0.0, 0.0, 0.01, starts=1)
    assert result.timer is not None
    assert result.timer.nominal_counts != result.timer.perturbed_counts


def test_scalar_worst_case_and_upper_bound_against_the_closed_form() -> None:
    """n = m = p = 1, b = h = 0: u = u_tilde and x = -B u / (A + a_hat), worst at a_hat = a (towards 0):
    error = |B u_tilde| (1/(|A| - a) - 1/|A|); the norm-bounded bound is tight here (and certified)."""
    problem = FOProblem(
        Plant([[-2.0]], [[1.0]]),
        Objective([[1.0]], [[1.0]], [3.0]),
        Box([-1.0], [1.0]),
        Timing(0.05, 0.15, 0.2),
        Algorithm(0.2),
    )
    a = 0.5
    result = worst_case(problem, a, 0.0, 0.0, starts=2)
    Bu = abs(problem.optimum.u[0])
    expected = Bu * (1 / (2.0 - a) - 1 / 2.0)
    assert result.error == pytest.approx(expected, rel=1e-9)
    assert result.A_hat[0, 0] == pytest.approx(a)
    # certified: above the closed form, by its outward rounding only
    assert result.upper.certified and expected <= result.upper.value == pytest.approx(expected, rel=1e-7)
    assert result.ratio == pytest.approx(1.0, rel=1e-7)


def _measured_errors(problem, dA: np.ndarray, dB: np.ndarray) -> np.ndarray:
    """Errors of the measured-output loop for a batch of (A_hat, B_hat), box U: the gradient sees the perturbed
    plant's DC gain, K = Qu + H^T Qy (-Psi (A + A_hat)^-1 (B + B_hat)); projected iterations written out here,
    NaN where sym K is not positive definite (no unique fixed point guaranteed, as the worst case excludes)."""
    plant, H, Qu, Qy = problem.plant, problem.H, problem.objective.Qu, problem.objective.Qy
    T = np.linalg.solve(plant.A[None] + dA, plant.B[None] + dB)
    K = Qu[None] + np.einsum("ij,njk->nik", H.T @ Qy, -np.einsum("ij,njk->nik", plant.Psi, T))
    c = H.T @ Qy @ (plant.d - problem.objective.yhat)
    sym_min = np.linalg.eigvalsh((K + K.transpose(0, 2, 1)) / 2)[:, 0]
    safe = np.where(sym_min > 0, sym_min, 1.0)
    t = safe / np.linalg.norm(K, 2, axis=(1, 2)) ** 2
    lower, upper = problem.input_set.lower, problem.input_set.upper
    u = np.zeros((K.shape[0], K.shape[1]))
    for _ in range(20000):
        u = np.clip(u - t[:, None] * (np.einsum("nij,nj->ni", K, u) + c), lower, upper)
    errors = np.linalg.norm(-np.einsum("nij,nj->ni", T, u) - problem.optimum.x, axis=1)
    return np.where(sym_min > 0, errors, np.nan)


@pytest.mark.parametrize("seed", [5])
def test_measured_worst_case_and_its_bound_against_random_search(make_random_problem, seed: int) -> None:
    problem = make_random_problem(seed, "box")
    plant = problem.plant
    a, b = 0.3 * float(np.linalg.svd(plant.A, compute_uv=False)[-1]), 0.3
    result = worst_case(problem, a, b, 0.0, sampling="measured", starts=4, verdict=False)
    assert result.converges is None and "skipped" in result.converges_detail
    assert _measured_errors(problem, result.A_hat[None], result.B_hat[None])[0] == pytest.approx(result.error, rel=1e-6)
    rng = np.random.default_rng(seed + 200)
    dA, dB = _sphere_batch(rng, 600, plant.A.shape, a), _sphere_batch(rng, 600, plant.B.shape, b)
    sampled = _measured_errors(problem, dA, dB)
    assert np.nanmax(sampled) <= result.error + 1e-9
    assert result.error <= result.upper.value and np.isfinite(result.upper.value)


def _ball_fixed_points(problem, dH: np.ndarray) -> np.ndarray:
    """Projected iterations onto the ball (closed-form projection), vectorised over a batch of H_hat."""
    H, Qu, Qy = problem.H, problem.objective.Qu, problem.objective.Qy
    K = Qu[None] + np.einsum("ij,njk->nik", H.T @ Qy, H[None] + dH)
    c = H.T @ Qy @ (problem.plant.d - problem.objective.yhat)
    t = np.linalg.eigvalsh((K + K.transpose(0, 2, 1)) / 2)[:, 0] / np.linalg.norm(K, 2, axis=(1, 2)) ** 2
    center, radius = problem.input_set.center, problem.input_set.radius

    def project(v):
        offset = v - center
        norms = np.maximum(np.linalg.norm(offset, axis=1, keepdims=True), radius)
        return center + offset * radius / norms

    u = np.tile(center, (K.shape[0], 1))
    for _ in range(5000):
        u = project(u - t[:, None] * (np.einsum("nij,nj->ni", K, u) + c))
    return u


def _sphere_batch(rng, count: int, shape: tuple[int, int], radius: float) -> np.ndarray:
    sample = rng.standard_normal((count, *shape))
    return radius * sample / np.linalg.norm(sample, axis=(1, 2), keepdims=True)


@pytest.fixture(scope="module")
def ball_case(make_random_problem):
    problem = make_random_problem(2, "ball")
    a = 0.3 * float(np.linalg.svd(problem.plant.A, compute_uv=False)[-1])
    return problem, (a, 0.2, 0.2), worst_case(problem, a, 0.2, 0.2, starts=4)


def test_worst_case_ball_against_random_search_and_its_bound(ball_case) -> None:
    problem, (a, b, h), result = ball_case
    assert isinstance(problem.input_set, Ball)
    plant = problem.plant
    u = _ball_fixed_points(problem, result.H_hat[None])[0]
    x = -np.linalg.solve(plant.A + result.A_hat, (plant.B + result.B_hat) @ u)
    assert np.linalg.norm(x - problem.optimum.x) == pytest.approx(result.error, rel=1e-6)
    rng = np.random.default_rng(7)
    count = 400
    dA, dB, dH = (
        _sphere_batch(rng, count, shape, r)
        for shape, r in ((plant.A.shape, a), (plant.B.shape, b), (problem.H.shape, h))
    )
    us = _ball_fixed_points(problem, dH)
    xs = -np.linalg.solve(plant.A[None] + dA, np.einsum("nij,nj->ni", plant.B[None] + dB, us)[..., None])[..., 0]
    random_best = float(np.max(np.linalg.norm(xs - problem.optimum.x, axis=1)))
    assert random_best <= result.error + 1e-9
    assert result.error <= result.upper.value and result.ratio <= 2


def test_worst_case_polytope_against_an_independent_qp() -> None:
    """delta_H = 0: the fixed point is the minimiser of the (symmetric) nominal QP over U for every A_hat,
    B_hat (cvxpy here); the worst A_hat, B_hat must beat 400 random ones."""
    import cvxpy as cp

    rng = np.random.default_rng(3)
    n, m = 5, 2
    M = rng.standard_normal((n, n))
    A = M - (np.max(np.linalg.eigvals(M).real) + 0.7) * np.eye(n)
    B = rng.standard_normal((n, m))
    G = np.vstack([np.eye(m), -np.eye(m), [[1.0, 1.0]]])
    U = Polytope(G, np.array([1.0, 1.0, 1.0, 1.0, 0.5]))
    yhat = -np.eye(n) @ np.linalg.solve(A, B) @ np.array([3.0, 3.0])
    problem = FOProblem(Plant(A, B), Objective(np.eye(m), np.eye(n), yhat), U, Timing(0.05, 0.15, 0.2), Algorithm(0.1))
    a, b = 0.3 * float(np.linalg.svd(A, compute_uv=False)[-1]), 0.2
    result = worst_case(problem, a, b, 0.0, starts=4)
    u = cp.Variable(m)
    H = problem.H
    cp.Problem(cp.Minimize(0.5 * cp.sum_squares(u) + 0.5 * cp.sum_squares(H @ u - yhat)), [G @ u <= U.h]).solve()
    assert result.u_inf == pytest.approx(u.value, abs=1e-5)
    assert np.sum(G @ u.value >= U.h - 1e-6) >= 1  # a face is active
    x = -np.linalg.solve(A + result.A_hat, (B + result.B_hat) @ u.value)
    assert np.linalg.norm(x - problem.optimum.x) == pytest.approx(result.error, rel=1e-5)
    dA, dB = _sphere_batch(rng, 400, (n, n), a), _sphere_batch(rng, 400, (n, m), b)
    xs = -np.linalg.solve(A[None] + dA, ((B[None] + dB) @ u.value)[..., None])[..., 0]
    assert float(np.max(np.linalg.norm(xs - problem.optimum.x, axis=1))) <= result.error + 1e-9
    assert result.error <= result.upper.value and result.ratio <= 2


def test_cascade_beats_the_rank_one_perturbation_of_the_issue() -> None:
    """Issue 10's non-normal cascade: A_hat = -a u_n v_n^T (A's smallest singular pair) with B_hat, H_hat on their
    bounds reached 2.7x the old answer; the structured starts must do at least as well."""
    n, m = 8, 3
    A = -np.eye(n) + 2.0 * np.eye(n, k=1)
    B = np.zeros((n, m))
    B[[7, 3, 0], [0, 1, 2]] = 1.0
    H = -np.linalg.solve(A, B)
    yhat = H @ np.array([3.0, -3.0, 3.0])
    gamma = 0.5 * 2 / float(np.linalg.eigvalsh(np.eye(m) + H.T @ H)[-1]) ** 2
    problem = FOProblem(
        Plant(A, B),
        Objective(np.eye(m), np.eye(n), yhat),
        Box(-np.ones(m), np.ones(m)),
        Timing(0.05, 0.15, 0.2),
        Algorithm(gamma),
    )
    a, b, h = 0.004, 0.05, 0.05
    result = worst_case(problem, a, b, h, starts=2)
    Us, s, Vt = np.linalg.svd(A)
    u_dir = problem.optimum.u / np.linalg.norm(problem.optimum.u)
    rank_one = (-a * np.outer(Us[:, -1], Vt[-1]), b * np.outer(Us[:, -1], u_dir), np.zeros((n, m)))
    reference = max(_independent_error(problem, rank_one[0], sign * rank_one[1], rank_one[2])[0] for sign in (-1, 1))
    assert result.error >= reference
    assert _independent_error(problem, result.A_hat, result.B_hat, result.H_hat)[0] == pytest.approx(
        result.error, rel=1e-6
    )
    assert result.perturbed_hurwitz and result.ratio <= 2


def test_fixed_point_error_is_zero_without_perturbation(ball_case) -> None:
    problem = ball_case[0]
    n, m, p = problem.plant.n, problem.plant.m, problem.plant.p
    error, u, _ = fixed_point_error(problem, np.zeros((n, n)), np.zeros((n, m)), np.zeros((p, m)))
    assert error == pytest.approx(0.0, abs=1e-9) and u == pytest.approx(problem.optimum.u, abs=1e-9)


# -- CLI -------------------------------------------------------------------------------------------


def _json(capsys, *args: str) -> dict:
    assert main([*args, "--json"]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""
    return json.loads(captured.out)


def test_cli_margin(capsys) -> None:
    result = _json(capsys, "margin", str(SECTION6))
    assert {"complex_stability_radius", "mu_star", "real_structured_radius", "mu_star_method"} <= result.keys()
    assert result["mu_star"] == pytest.approx(0.3)
    assert main(["margin", str(SECTION6)]) == 0
    assert "mu*                     0.3" in capsys.readouterr().out


def test_cli_worst_case(capsys) -> None:
    result = _json(capsys, "worst-case", str(SECTION6), "--delta-A", "0.1", "--delta-B", "0.1", "--delta-H", "0.1")
    keys = {"error", "error_upper", "ratio", "A_hat", "B_hat", "H_hat", "u_inf", "x_inf", "converges", "unbounded"}
    assert keys <= result.keys()
    assert result["unbounded"] is False and result["error"] > 0
    assert 1 <= result["ratio"] == pytest.approx(result["error_upper"] / result["error"])
    certified = result["error_upper_certified_value"]  # m = 1: the single-input estimate may be smaller
    assert certified >= result["error_upper"] and "CERTIFIED" in result["error_upper_certified_method"]
    assert result["error_upper_certified"] == (certified == result["error_upper"])
    assert main(["worst-case", str(SECTION6), "--delta-A", "0.1", "--delta-B", "0.1", "--delta-H", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "upper bound" in out and (result["error_upper_certified"] or "certified upper bound" in out)
    unbounded = _json(capsys, "worst-case", str(SECTION6), "--delta-A", "5", "--delta-B", "0", "--delta-H", "0")
    assert unbounded["unbounded"] is True and unbounded["error"] is None


def _one_line_error(capsys, args: list[str], fragment: str) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("hfo: error:") and fragment in err[0]


def test_cli_errors(capsys, tmp_path) -> None:
    worst = ["worst-case", str(SECTION6), "--delta-B", "0.1", "--delta-H", "0.1"]
    _one_line_error(capsys, [*worst, "--delta-A", "-0.1"], "delta_A")
    _one_line_error(capsys, ["margin", str(SECTION6), "--direction", str(tmp_path / "missing.npy")], "--direction")
    bad = tmp_path / "bad.npy"
    np.save(bad, np.ones((3, 3)))
    _one_line_error(capsys, ["margin", str(SECTION6), "--direction", str(bad)], "direction: expected 4 rows")


def test_single_input_bounds_hold_against_random_search(section6) -> None:
    """m = 1 (the scalar loop-gain bound): above every sampled error, for both samplings."""
    plant = section6.plant
    a, b, h = 0.3 * float(np.linalg.svd(plant.A, compute_uv=False)[-1]), 0.3, 0.3
    rng = np.random.default_rng(11)
    dA, dB = _sphere_batch(rng, 400, plant.A.shape, a), _sphere_batch(rng, 400, plant.B.shape, b)
    measured = error_upper_bound(section6, a, b, 0.0, Sampling.MEASURED).value
    assert np.nanmax(_measured_errors(section6, dA, dB)) <= measured
    dH = _sphere_batch(rng, 400, section6.H.shape, h)
    us = _random_fixed_points(section6, dH)
    xs = -np.linalg.solve(plant.A[None] + dA, np.einsum("nij,nj->ni", plant.B[None] + dB, us)[..., None])[..., 0]
    sampled = float(np.max(np.linalg.norm(xs - section6.optimum.x, axis=1)))
    assert sampled <= error_upper_bound(section6, a, b, h, Sampling.PRE_JUMP).value


# -- the measured sampling: branch-and-bound bound and the full-matrix search ----------------------


def _box_vi_by_patterns(K: np.ndarray, c: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The solution of VI(K u + c, box) for a batch of K (and of c, or one c) by brute force over the 3^m patterns
    (each input at its lower bound, its upper bound or free): the pattern whose u is in the box with multipliers
    of the right sign."""
    count, m = K.shape[0], K.shape[1]
    u_out = np.full((count, m), np.nan)
    for pattern in itertools.product((-1, 0, 1), repeat=m):
        state = np.array(pattern)
        free = state == 0
        u = np.where(state < 0, lower, upper)[None].repeat(count, 0).astype(float)
        if free.any():
            rhs = -(c[..., free] + np.einsum("nij,nj->ni", K[:, free][:, :, ~free], u[:, ~free]))
            u[:, free] = np.linalg.solve(K[:, free][:, :, free], rhs[..., None])[..., 0]
        g = np.einsum("nij,nj->ni", K, u) + c
        scale = 1e-9 * (1 + np.abs(g).max(axis=1, keepdims=True))
        ok = np.all((u >= lower - 1e-12) & (u <= upper + 1e-12), axis=1)
        ok &= np.all(np.where(state < 0, g >= -scale, True) & np.where(state > 0, g <= scale, True), axis=1)
        u_out[ok] = u[ok]
    return u_out


def _ball_vi_by_multiplier(K: np.ndarray, c: np.ndarray, ball: Ball) -> np.ndarray:
    """The solution of VI(K u + c, {||u - u0|| <= R}) for a batch of K with sym K > 0 (and of c, or one c) by its
    KKT conditions: u = -K^-1 c if it lies in the ball, else u - u0 = -(K + mu I)^-1 (K u0 + c) at the root
    mu > 0 of ||(K + mu I)^-1 (K u0 + c)|| = R (unique: the VI's solution is), bracketed on a log grid, then
    bisected."""
    count, m = K.shape[0], K.shape[1]
    eye = np.eye(m)[None]
    rhs = np.einsum("nij,j->ni", K, ball.center) + c

    def gap(mu: np.ndarray) -> np.ndarray:
        shifted = np.linalg.solve(K + mu[:, None, None] * eye, rhs[..., None])[..., 0]
        return np.linalg.norm(shifted, axis=1) - ball.radius

    interior = -np.linalg.solve(K, np.broadcast_to(c, (count, m))[..., None])[..., 0]
    grid = np.concatenate([[0.0], np.geomspace(1e-10, 1e12, 500)])
    gaps = np.stack([gap(np.full(count, mu)) for mu in grid], axis=1)
    first = np.argmax(gaps <= 0, axis=1)  # the first grid point inside the ball
    low, high = grid[np.maximum(first - 1, 0)], grid[first]
    for _ in range(80):
        middle = (low + high) / 2
        inside = gap(middle) <= 0
        low, high = np.where(inside, low, middle), np.where(inside, middle, high)
    on_sphere = ball.center - np.linalg.solve(K + high[:, None, None] * eye, rhs[..., None])[..., 0]
    return np.where((np.linalg.norm(interior - ball.center, axis=1) <= ball.radius)[:, None], interior, on_sphere)


def _measured_errors_any(problem, dA: np.ndarray, dB: np.ndarray) -> np.ndarray:
    """The measured loop's errors for a batch of (A_hat, B_hat), box U (:func:`_box_vi_by_patterns`) or ball U
    (:func:`_ball_vi_by_multiplier`); NaN where sym K is not positive definite."""
    plant, H, Qu, Qy = problem.plant, problem.H, problem.objective.Qu, problem.objective.Qy
    T = np.linalg.solve(plant.A[None] + dA, plant.B[None] + dB)
    K = Qu[None] - np.einsum("ij,njk->nik", H.T @ Qy @ plant.Psi, T)
    c = H.T @ Qy @ (plant.d - problem.objective.yhat)
    sym_min = np.linalg.eigvalsh((K + K.transpose(0, 2, 1)) / 2)[:, 0]
    U = problem.input_set
    if isinstance(U, Ball):
        u = _ball_vi_by_multiplier(np.where((sym_min > 0)[:, None, None], K, np.eye(K.shape[1])), c, U)
    else:
        u = _box_vi_by_patterns(K, c, U.lower, U.upper)
    errors = np.linalg.norm(-np.einsum("nij,nj->ni", T, u) - problem.optimum.x, axis=1)
    return np.where(sym_min > 0, errors, np.nan)


def _rank_one_batch(rng, plant, count: int, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    """Rank-one A_hat along A's singular pairs (random signs and mixtures) and B_hat on its sphere."""
    U, _, Vt = np.linalg.svd(plant.A)
    n = plant.A.shape[0]
    mix = rng.standard_normal((count, n, 2)) * np.array([1.0, 0.2])[None, None, :] ** np.arange(n)[None, ::-1, None]
    left = np.einsum("ij,nj->ni", U, mix[..., 0])
    right = np.einsum("ij,nj->ni", Vt.T, mix[..., 1])
    dA = np.einsum("ni,nj->nij", left, right)
    dA *= a / np.linalg.norm(dA, axis=(1, 2), keepdims=True)
    return dA, _sphere_batch(rng, count, plant.B.shape, b)


@pytest.mark.parametrize(("seed", "kind"), [(4, "box"), (8, "box"), (2, "ball")])
def test_measured_bound_is_above_dense_sampling(make_random_problem, seed: int, kind: str) -> None:
    """The branch-and-bound bound over s = F z is above every sampled error (spheres, inner points, rank-one)."""
    from hfo_analysis.worstcase_measured import measured_upper_bound

    problem = make_random_problem(seed, kind)
    plant = problem.plant
    a, b = 0.3 * float(np.linalg.svd(plant.A, compute_uv=False)[-1]), 0.2
    rng = np.random.default_rng(seed + 300)
    dA, dB = _sphere_batch(rng, 600, plant.A.shape, a), _sphere_batch(rng, 600, plant.B.shape, b)
    inner = rng.random((600, 1, 1)) ** 0.5
    rA, rB = _rank_one_batch(rng, plant, 600, a, b)
    sampled = _measured_errors_any(problem, np.concatenate([dA, inner * dA, rA]), np.concatenate([dB, dB, rB]))
    bound = measured_upper_bound(problem, a, b, budget=30).value
    assert np.nanmax(sampled) <= bound


def test_measured_active_sets_cover_the_brute_force_solution(make_random_problem) -> None:
    """In every cell, the VI solution at random s (brute force here) is u_S + L_S (s - s_c) for one of the
    active sets the branch-and-bound keeps; a single kept set holds on the whole cell."""
    from hfo_analysis.variational import solve_vi
    from hfo_analysis.worstcase_measured import _active_sets, _column_sum, _data

    problem = make_random_problem(5, "box")
    data = _data(problem, 0.1, 0.1)
    box, K0, c = problem.input_set, data.K0, data.c
    rng = np.random.default_rng(9)
    kinds = set()
    S = data.S  # the cells are boxes of w, s = S w
    for _ in range(30):
        center, half = 3 * rng.standard_normal(S.shape[1]), rng.random(S.shape[1])
        u_c = solve_vi(K0, c + S @ center, box)
        candidates = _active_sets(data, u_c, center, half, _column_sum(data.spread_K, half))
        assert candidates
        kinds.add(len(candidates) == 1)
        for w in center + half * rng.uniform(-1, 1, size=(4, center.size)):
            s = S @ w
            u = _box_vi_by_patterns(K0[None], c + s, box.lower, box.upper)[0]
            gaps = [np.max(np.abs(u_S + L @ (s - S @ center) - u)) for _, L, u_S in candidates]
            assert min(gaps) <= 1e-8
    assert kinds == {True, False}


def test_measured_worst_case_keeps_a_unique_fixed_point() -> None:
    """A non-normal cascade (n = 4, m = 2, box U): the maximiser has sym K > 0 (checked here), its error
    re-evaluated by the brute-force VI solution written out here, above a dense random search, below the bound."""
    n = 4
    A = -np.eye(n) + 2.0 * np.eye(n, k=1)
    B = np.zeros((n, 2))
    B[-1, 0] = B[0, 1] = 1.0
    H = -np.linalg.solve(A, B)
    problem = FOProblem(
        Plant(A, B, np.eye(n), np.zeros(n)),
        Objective(np.eye(2), np.eye(n), H @ np.array([3.0, -3.0])),
        Box(-np.ones(2), np.ones(2)),
        Timing(tau_comp=0.05, tau_min=0.15, tau_max=0.2),
        Algorithm(0.05),
    )
    a, b = 0.3 * float(np.linalg.svd(A, compute_uv=False)[-1]), 0.1 * float(np.linalg.norm(B))
    result = worst_case(problem, a, b, 0.0, sampling="measured", starts=4, verdict=False)
    Tp = -np.linalg.solve(A + result.A_hat, B + result.B_hat)
    K = np.eye(2) + H.T @ Tp
    assert np.linalg.eigvalsh((K + K.T) / 2)[0] > 0
    assert np.linalg.norm(result.A_hat) <= a * (1 + 1e-12) and np.linalg.norm(result.B_hat) <= b * (1 + 1e-12)
    assert _measured_errors_any(problem, result.A_hat[None], result.B_hat[None])[0] == pytest.approx(result.error)
    rng = np.random.default_rng(3)
    dA, dB = _rank_one_batch(rng, problem.plant, 3000, a, b)
    assert np.nanmax(_measured_errors_any(problem, dA, dB)) <= result.error * (1 + 1e-9)
    assert result.error <= result.upper.value and not result.upper.certified


@pytest.mark.parametrize("stretch", [1.0, 4.0])
def test_measured_ball_spread_against_the_projected_iteration(make_random_problem, stretch: float) -> None:
    """For a ball U, every VI solution u(s) of (K0 u + c + s, U) over a cell (a box of w, s = S w with cell axes
    S = I or a rotation stretched up to 4x) lies within the multiplier-based radius of u(s_c) (``_ball_spread``;
    random K0 > 0 of condition ~10), checked by projected iterations with the closed-form ball projection; the
    radius is below half the plain strong-monotonicity one ||S|| ||eps|| / lambda_min on most cells (not
    vacuous), and attained within a factor 3 on some."""
    from dataclasses import replace

    from hfo_analysis.worstcase_measured import _ball_spread, _data

    problem = make_random_problem(4, "ball")
    ball, m = problem.input_set, problem.plant.m
    assert m == 3
    rng = np.random.default_rng(11)
    Q = np.linalg.qr(rng.standard_normal((m, m)))[0]
    K0 = Q @ np.diag(np.linspace(1.0, 10.0, m)) @ Q.T
    axes = np.eye(m) if stretch == 1.0 else np.linalg.qr(rng.standard_normal((m, m)))[0] * np.geomspace(1, stretch, m)
    data = replace(_data(problem, 0.1, 0.1), K0=K0, c=rng.standard_normal(m), k0_range=(1.0, 10.0), S=axes)
    step = 1.0 / 10.0**2
    tighter = attained = 0
    for _ in range(20):
        center, half = 40 * rng.standard_normal(m) / stretch, 5 * rng.random(m) / stretch
        corners = center + half * np.sign(rng.standard_normal((8, m)))
        s = np.vstack([center, center + half * rng.uniform(-1, 1, size=(40, m)), corners]) @ axes.T
        u = np.tile(ball.center, (s.shape[0], 1))
        for _ in range(3000):
            v = u - step * (u @ K0 + data.c + s) - ball.center
            u = ball.center + v * ball.radius / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), ball.radius)
        radius, moved = _ball_spread(data, (center, half)), float(np.max(np.linalg.norm(u - u[0], axis=1)))
        assert moved <= radius * (1 + 1e-9) + 1e-12
        tighter += radius < 0.5 * np.linalg.norm(axes, 2) * np.linalg.norm(half)
        attained += moved > radius / 3
    assert tighter >= 10 and attained >= 1


def _dual_minimum_by_cvxpy(dual) -> float:
    """min over lambda > lambda_low, nu of a per-cell Lagrangian dual of ``worstcase_measured`` (its module notes:
    lambda kappa - nu^T s_c + |nu|^T eps + ||q||^2 + sum_i p_i^2 / D_i), by Clarabel (-inf when unbounded below)."""
    import cvxpy as cp

    lam, nu = cp.Variable(), cp.Variable(dual.center.shape[0])
    p = dual.P0 + lam * dual.P1 + dual.rows @ nu / 2
    D = lam * dual.slope - dual.basis.sigma2
    terms = cp.hstack([cp.quad_over_lin(p[i], D[i]) for i in range(p.shape[0])])
    objective = lam * dual.kappa - nu @ dual.center + dual.half @ cp.abs(nu) + dual.q2 + cp.sum(terms)
    problem = cp.Problem(cp.Minimize(objective), [D >= 1e-12])
    problem.solve(solver="CLARABEL")
    return float(problem.value)


@pytest.mark.parametrize("seed", [3, 8])
def test_measured_curvature_cut_keeps_every_point_with_sym_K_positive(make_random_problem, seed: int) -> None:
    """sym K > 0's cut on an affine piece (``_curvature_cut``) against sampling: on random cells and affine maps
    u = u_S + L S (w - w_c) + e (||e|| <= the remainder), every sampled w (interior and corners) with
    u^T (K0 u + s) >= 0 satisfies g^T (w - w_c) <= beta, and the cut is tighter than the box on some cells."""
    from hfo_analysis.worstcase_measured import _curvature_cut, _data, _root_half_widths

    problem = make_random_problem(seed, "box")
    sigma = float(np.linalg.svd(problem.plant.A, compute_uv=False)[-1])
    data = _data(problem, 0.3 * sigma, 0.2)
    root = _root_half_widths(data)
    rng = np.random.default_rng(seed)
    m, r = data.K0.shape[0], root.shape[0]
    tighter, kept = 0, 0
    for _ in range(24):
        center, half = root * rng.uniform(-1, 1, r), root * rng.uniform(0.01, 1.0, r)
        L = -data.inverse * rng.uniform(0.2, 3.0) + 0.3 * np.linalg.norm(data.inverse, 2) * rng.standard_normal((m, m))
        u_S = rng.uniform(-1, 1, m) * rng.uniform(0.01, 1.0)
        remainder = float(rng.choice([0.0, 0.05]))
        g, beta = _curvature_cut(data, L, u_S, (center, half), remainder)
        tighter += beta < np.abs(g) @ half
        corners = np.array(list(itertools.product((-1.0, 1.0), repeat=r)))
        for d in np.vstack([half * rng.uniform(-1, 1, (300, r)), half * corners]):
            e = rng.standard_normal(m)
            u = u_S + L @ data.S @ d + e * remainder * rng.random() / np.linalg.norm(e)
            if u @ (data.K0 @ u + data.S @ (center + d)) >= 0:
                kept += 1
                assert g @ d <= beta + 1e-9 * (1 + abs(beta))
    assert tighter >= 3 and kept >= 1000


def _pinned_slack(
    y: np.ndarray, *, G: np.ndarray, E: np.ndarray, x0: np.ndarray, cell: tuple, a: float, beta: float, X: float
) -> np.ndarray:
    """The slacks of ||y|| <= a ||G y + x0|| + beta, ||G y + x0|| <= X and |E y - w_c| <= eps (>= 0 inside)."""
    x = G @ y + x0
    return np.concatenate(
        [[a * np.linalg.norm(x) + beta - np.linalg.norm(y), X - np.linalg.norm(x)], cell[1] - np.abs(E @ y - cell[0])]
    )


def _negative_error(y: np.ndarray, *, G: np.ndarray, q: np.ndarray) -> float:
    return -float(np.linalg.norm(G @ y + q))


@pytest.mark.parametrize("seed", [4, 9])
def test_measured_pinned_bound_holds_every_point_of_small_cells(make_random_problem, seed: int) -> None:
    """The pinned bound (``_pinned_bound``) against points of the relaxation it bounds: on small random cells,
    points y = E^+ w + tau N d (w in the box, d a random direction of null(E)) pushed by bisection to the edge of
    ||y|| <= a ||G y + x0|| + beta, ||G y + x0|| <= X, then moved uphill by SLSQP within those constraints, never
    exceed it and come within 10 % of it on some cell; and it is below the full dual's bound (``_maximise``) on
    some cells, where the box pins y."""
    from scipy.optimize import minimize

    from hfo_analysis.worstcase_measured import _basis, _cell_rows, _data, _maximise, _pinned_bound, _root_half_widths

    problem = make_random_problem(seed, "box")
    plant = problem.plant
    sigma = float(np.linalg.svd(plant.A, compute_uv=False)[-1])
    a = 0.3 * sigma
    data = _data(problem, a, 0.2)
    N, pinverse, _ = data.pinning
    E = data.S_left @ data.F @ np.linalg.inv(plant.A)
    basis = _basis(data, ("ball",), None)
    G = np.linalg.inv(plant.A)
    root = _root_half_widths(data)
    rng = np.random.default_rng(seed)
    tighter, closest = 0, 0.0
    for _ in range(12):
        cell = (root * rng.uniform(-0.05, 0.05, root.shape), root * rng.uniform(1e-3, 5e-2, root.shape))
        x0 = data.T @ rng.uniform(-1, 1, plant.m)
        q = x0 - data.x_tilde
        bounds = (a * rng.random() + 0.2, 2 * data.x_cap, a)
        full = _maximise(data, basis, q, x0, bounds, _cell_rows(cell), ({}, {}, "error"))[0]
        pinned = _pinned_bound(data, basis, q, x0, bounds, cell, ({}, {}, "error"), math.inf)
        tighter += pinned < full
        beta, X, _ = bounds
        slack = functools.partial(_pinned_slack, G=G, E=E, x0=x0, cell=cell, a=a, beta=beta, X=X)
        for _ in range(6):
            base = pinverse @ (cell[0] + cell[1] * rng.uniform(-1, 1, root.shape))
            if slack(base)[0] < 0:
                continue
            d = N @ rng.standard_normal(N.shape[1])
            low, high = 0.0, 1.0
            while min(slack(base + high * d)[:2]) >= 0:
                high *= 2
            for _ in range(50):
                middle = (low + high) / 2
                low, high = (middle, high) if min(slack(base + middle * d)[:2]) >= 0 else (low, middle)
            y = base + low * d
            error = functools.partial(_negative_error, G=G, q=q)
            moved = minimize(error, y, method="SLSQP", constraints=[{"type": "ineq", "fun": slack}])
            for point in (y, moved.x):
                if np.min(slack(point)) >= -1e-9:
                    assert np.linalg.norm(G @ point + q) <= pinned * (1 + 1e-9) + 1e-9
                    closest = max(closest, np.linalg.norm(G @ point + q) / pinned)
    assert tighter >= 2 and closest >= 0.9


@pytest.mark.parametrize("seed", [5, 10])
def test_measured_dual_bound_against_cvxpy(make_random_problem, seed: int) -> None:
    """The per-cell dual bound (Newton steps, the emptiness tests) against the dual's minimum by cvxpy on
    random cells, in both forms of the constraint (the cap X, and 2 a beta ||x|| <= a beta (||x||^2 / R + R) at a
    random R): never below it, -inf (the cell holds no point) only where cvxpy's minimum is negative or
    unbounded below, and within 1e-3 of it on most cells."""
    from hfo_analysis.worstcase_measured import _basis, _cell_rows, _data, _dual_of, _root_half_widths, _solve_dual

    problem = make_random_problem(seed, "box")
    plant = problem.plant
    sigma = float(np.linalg.svd(plant.A, compute_uv=False)[-1])
    a = 0.3 * sigma
    data = _data(problem, a, 0.2)
    root = _root_half_widths(data)
    basis = _basis(data, ("ball",), None)
    rng = np.random.default_rng(seed)
    excess, empty = [], 0
    for _ in range(16):
        # centres across the whole root box of w = Q^T s: the outer cells hold no point
        cell = (root * rng.uniform(-1.0, 1.0, root.shape), root * rng.uniform(0.01, 0.5, root.shape))
        x0 = data.T @ rng.uniform(-1, 1, plant.m)
        bounds = (a * rng.random() + 0.2, data.x_cap * rng.uniform(0.5, 1), a)
        rows = _cell_rows(cell)
        for reference in (0.0, bounds[1] * rng.uniform(0.2, 1.0)):
            dual = _dual_of(basis, x0 - data.x_tilde, x0, bounds, rows, (0.0, 0.0, reference))
            value = _solve_dual(dual, None, "error")[0]
            minimum = _dual_minimum_by_cvxpy(dual)
            if minimum == -np.inf or value == -np.inf:
                empty += 1
                assert value == -np.inf and minimum < 1e-9
                continue
            assert value >= max(minimum, 0.0) * (1 - 1e-6) - 1e-9
            excess.append((value - max(minimum, 0.0)) / max(minimum, 1e-9))
    assert empty >= 1 and np.median(excess) <= 1e-3


def test_measured_bound_with_fewer_sensors_than_inputs() -> None:
    """A 3 x 3 heat grid with 3 heaters and 2 sensors (p < m, box U): s = F z spans only range(F) (2 of 3
    dimensions: the cell axes S and their left inverse checked here), the bound is above a dense random search
    and the achieved error (re-evaluated by the brute-force VI solution written out here), and within 2 of it
    (9.5 when the cells were boxes of s in R^3)."""
    from hfo_analysis.worstcase_measured import _data

    side, n = 3, 9
    L = np.zeros((n, n))
    for k in range(n):
        for neighbour in ([k + 1] if k % side + 1 < side else []) + ([k + side] if k + side < n else []):
            L[[k, neighbour], [k, neighbour]] += 1.0
            L[k, neighbour] = L[neighbour, k] = -1.0
    A = -L - np.diag(0.05 * (1 + np.arange(n) / 10))
    B = np.zeros((n, 3))
    B[0, 0] = B[n - 1, 1] = B[5, 2] = 1.0
    problem = FOProblem(
        Plant(A, B, np.eye(n)[[4, 3]], np.zeros(2)),
        Objective(np.eye(3), np.eye(2), np.ones(2)),
        Box(-np.ones(3), np.ones(3)),
        Timing(tau_comp=0.05, tau_min=0.15, tau_max=0.2),
        Algorithm(0.01),
    )
    a, b = 0.3 * float(np.linalg.svd(A, compute_uv=False)[-1]), 0.1 * float(np.linalg.norm(B))
    data = _data(problem, a, b)
    assert data.S.shape == (3, 2)
    np.testing.assert_allclose(data.S_left @ data.S, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(data.S @ (data.S_left @ data.F), data.F, atol=1e-12 * np.linalg.norm(data.F))
    result = worst_case(problem, a, b, 0.0, sampling="measured", starts=4, verdict=False)
    assert _measured_errors_any(problem, result.A_hat[None], result.B_hat[None])[0] == pytest.approx(result.error)
    rng = np.random.default_rng(4)
    dA, dB = _rank_one_batch(rng, problem.plant, 1500, a, b)
    sA, sB = _sphere_batch(rng, 1500, A.shape, a), _sphere_batch(rng, 1500, B.shape, b)
    sampled = _measured_errors_any(problem, np.concatenate([dA, sA]), np.concatenate([dB, sB]))
    assert np.nanmax(sampled) <= result.error * (1 + 1e-9) and result.error <= result.upper.value
    assert result.upper.value <= 2 * result.error


@pytest.mark.parametrize("condition", [None, 1e4])
def test_measured_sphere_piece_against_the_multiplier_root(make_random_problem, condition: float | None) -> None:
    """For a ball U, ``_sphere_piece`` on random cells of s (the problem's K0, and a K0 of condition 1e4 with
    cells as boxes of s around free minimisers up to 1.6 R from the centre): at random s of the cell the VI
    solution u(s) and its multiplier mu(s), found here by the multiplier root, satisfy mu(s) in the cell's
    range, ||u(s) - u_S - L (s - s_c)|| <= r and ||T (...)|| <= D; cells inside U (r = 0) are exact, cells on
    the sphere appear too, and r is below the plain enclosure ||s - s_c|| / lambda_min(K0) on most cells (not
    vacuous)."""
    from dataclasses import replace

    from hfo_analysis.worstcase_measured import _data, _multiplier_range, _sphere_piece

    problem = make_random_problem(2, "ball")
    ball, m = problem.input_set, problem.plant.m
    data = _data(problem, 0.1, 0.1)
    rng = np.random.default_rng(12)
    if condition is not None:
        Q = np.linalg.qr(rng.standard_normal((m, m)))[0]
        eigenvalues = np.geomspace(1.0, condition, m)
        K0 = Q @ np.diag(eigenvalues) @ Q.T
        data = replace(data, K0=K0, k0_eigen=(eigenvalues, Q), inverse=np.linalg.inv(K0), S=np.eye(m))
    K0, c, S, T = data.K0, data.c, data.S, data.T
    kinds, tighter = set(), 0
    for _ in range(40):
        center, half = 3 * rng.standard_normal(S.shape[1]), 0.3 * rng.random(S.shape[1])
        if condition is not None:  # s = -(K0 v + c): the free minimiser v up to 1.6 R from u0
            direction = rng.standard_normal(m)
            v = ball.center + ball.radius * rng.uniform(0, 1.6) * direction / np.linalg.norm(direction)
            center, half = -(K0 @ v + c), 0.1 * ball.radius * rng.random(m) * np.linalg.norm(K0, axis=1)
        key, L, u_S, remainder, spread = _sphere_piece(data, center, half)
        low, high = _multiplier_range(data, center, half)
        kinds.add(remainder == 0)
        w = center + half * rng.uniform(-1, 1, size=(12, center.size))
        s = w @ S.T
        u = _ball_vi_by_multiplier(np.repeat(K0[None], s.shape[0], axis=0), c + s, ball)
        mu = np.maximum(-np.einsum("ni,ni->n", u - ball.center, u @ K0 + c + s) / ball.radius**2, 0.0)
        assert np.all(mu >= low * (1 - 1e-9) - 1e-9) and np.all(mu <= high * (1 + 1e-9) + 1e-9)
        gap = u - u_S - (s - S @ center) @ L.T
        assert np.max(np.linalg.norm(gap, axis=1)) <= remainder * (1 + 1e-9) + 1e-9
        assert np.max(np.linalg.norm(gap @ T.T, axis=1)) <= spread * (1 + 1e-9) + 1e-9
        assert (key == ()) == (remainder == 0)
        tighter += remainder < np.linalg.norm(S @ half) / np.linalg.eigvalsh(K0)[0]
    assert kinds == {True, False} and tighter >= 20


@pytest.mark.parametrize("kind", ["box", "ball"])
def test_measured_feedback_enclosure_against_the_vi_solutions(make_random_problem, kind: str) -> None:
    """The second enclosure of ``_enclosed``: at random s of random cells, the VI solutions u(s) (brute force over
    the box's patterns, or the ball's multiplier root, written out here) satisfy ||T (u(s) - u_c) + T K0^-1
    (s - s_c)|| <= ||T K0^-1/2|| r_c (I - P is nonexpansive in the K0-norm), and the spread is attained within a
    factor 4 on some cell (not vacuous)."""
    from hfo_analysis.worstcase_measured import _column_sum, _data

    problem = make_random_problem(3 if kind == "box" else 2, kind)
    data = _data(problem, 0.1, 0.1)
    K0, c, S, T, U = data.K0, data.c, data.S, data.T, problem.input_set
    rng = np.random.default_rng(21)
    attained = 0
    for _ in range(30):
        center, half = 3 * rng.standard_normal(S.shape[1]), rng.random(S.shape[1])
        w = np.vstack([center, center + half * rng.uniform(-1, 1, size=(30, center.size))])
        s = w @ S.T
        Ks = np.repeat(K0[None], s.shape[0], axis=0)
        u = _box_vi_by_patterns(Ks, c + s, U.lower, U.upper) if kind == "box" else _ball_vi_by_multiplier(Ks, c + s, U)
        moved = np.linalg.norm((u - u[0]) @ T.T + (s - s[0]) @ np.linalg.solve(K0, T.T), axis=1)
        spread = data.t_K * _column_sum(data.spread_K, half)
        assert np.max(moved) <= spread * (1 + 1e-9) + 1e-12
        attained += np.max(moved) > spread / 4
    assert attained >= 1


def _block_cascade(blocks: int, m: int) -> FOProblem:
    """A chain of non-normal 2 x 2 blocks [[-s, w], [0, -s]] coupled forward (cond(Qu + H^T Qy H) grows with the chain),
    inputs at the chain's ends, five states measured, yhat = 1 (the optimum inside the ball U)."""
    n = 2 * blocks
    A = np.zeros((n, n))
    for k, (s, w) in enumerate(zip(np.linspace(0.8, 1.5, blocks), np.linspace(3.5, 1.5, blocks), strict=True)):
        A[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[-s, w], [0.0, -s]]
        if k + 1 < blocks:
            A[2 * k + 1, 2 * k + 2] = 1.0
    B = np.zeros((n, m))
    B[np.linspace(n - 1, 0, m).astype(int), np.arange(m)] = 1.0
    Psi = np.eye(n)[np.linspace(0, n - 1, 5).astype(int)]
    return FOProblem(
        Plant(A, B, Psi, np.zeros(5)),
        Objective(np.eye(m), np.eye(5), np.ones(5)),
        Ball(np.full(m, 0.05), 1.2),
        Timing(tau_comp=0.05, tau_min=0.15, tau_max=0.2),
        Algorithm(1e-4),
    )


def test_measured_bound_on_a_stiff_non_normal_cascade() -> None:
    """A 6-state block cascade (cond(K0) = 48, ball U, the optimum inside U): the branch-and-bound bound is above
    the achieved error (re-evaluated by the brute-force projected iteration written out here) and above rank-one
    and sphere samples at radii down to 1e-3 b (most larger B_hat break sym K > 0), and within 2 of the error
    (1.03). With cells that were boxes of s and no interior piece for a ball it was 18 times the error."""
    problem = _block_cascade(3, 2)
    plant = problem.plant
    a, b = 0.3 * float(np.linalg.svd(plant.A, compute_uv=False)[-1]), 0.1 * float(np.linalg.norm(plant.B))
    result = worst_case(problem, a, b, 0.0, sampling="measured", starts=4, verdict=False)
    assert _measured_errors_any(problem, result.A_hat[None], result.B_hat[None])[0] == pytest.approx(result.error)
    rng = np.random.default_rng(6)
    dA, dB = _rank_one_batch(rng, plant, 600, a, b)
    radii = (10.0 ** rng.uniform(-3, 0, 600))[:, None, None]
    sampled = _measured_errors_any(problem, np.concatenate([dA, radii * dA]), np.concatenate([dB, radii * dB]))
    assert np.sum(np.isfinite(sampled)) >= 100
    assert np.nanmax(sampled) <= result.error * (1 + 1e-9) <= result.upper.value
    assert result.upper.value <= 2 * result.error


def test_accuracy_notes_flag_an_ill_conditioned_gain_and_an_error_above_the_certified_bound() -> None:
    """Two inputs into a plant whose DC gains differ by 1e7: cond(Qu + H^T Qy H) ~ 1e14 (numpy's cond, computed
    here independently) is named, and an error above a certified bound is called a rounding artefact."""
    from hfo_analysis.worstcase import UpperBound, _accuracy_notes

    A = np.diag([-1e-7, -1.0])
    problem = FOProblem(
        Plant(A, np.eye(2), np.eye(2), np.zeros(2)),
        Objective(np.eye(2), np.eye(2), np.ones(2)),
        Box(-np.ones(2), np.ones(2)),
        Timing(0.05, 0.15, 0.2),
        Algorithm(1e-15),
    )
    H = problem.H
    condition = np.linalg.cond(np.eye(2) + H.T @ H)
    assert condition > 1e13
    notes = _accuracy_notes(problem, 2.0, UpperBound(1.5, True, "test", certified_value=1.5))
    assert len(notes) == 2 and f"{condition:.3g}" in notes[0] and "exceeds the certified upper bound" in notes[1]
    assert _accuracy_notes(problem, 1.0, UpperBound(1.5, True, "test", certified_value=1.5))[1:] == ()


def test_vi_on_a_box_with_a_gain_of_condition_1e9() -> None:
    """VI(K u + c, box) with cond(K) ~ 1e9 and |c| ~ 1e10 (a 16-state cascade's branch-and-bound cell under hard
    bounds): the solution built here in closed form (a vertex u* with multipliers mu > 0 on its faces, c =
    -K u* - mu, and a point inside one face for a second c) is found: the vertex exactly, where the saddle-point
    solve put it 2e-7 off its faces and the projected iteration, the old fallback, did not converge."""
    from hfo_analysis.variational import solve_vi

    rng = np.random.default_rng(16)
    Q = np.linalg.qr(rng.standard_normal((3, 3)))[0]
    K = Q @ np.diag([1.25, 1.33, 1.43e9]) @ Q.T
    box = Box(-np.ones(3), np.ones(3))
    vertex, multipliers = np.array([1.0, 1.0, -1.0]), np.array([1.2e10, 4.6e7, 2.7e5])
    np.testing.assert_array_equal(solve_vi(K, -K @ vertex - multipliers * vertex, box), vertex)
    on_face = np.array([1.0, 0.3, -0.2])  # only u_1 <= 1 active, multiplier 1e9
    u = solve_vi(K, -K @ on_face - np.array([1e9, 0.0, 0.0]), box)
    np.testing.assert_allclose(u, on_face, atol=1e-6)


def test_pre_jump_worst_case_with_a_large_delta_H_keeps_the_fixed_point_unique() -> None:
    """A 6-state block cascade, ball U, pre_jump with delta_H 30 times the uniqueness scale: the worst case is
    above a 20,000-point random search written out here (H_hat uniform in its ball, B_hat on its bound along A's
    weakest left singular vector times u, A_hat zero or rank one on its bound: the fixed point by the multiplier
    root, sym K > 0 kept) and below its bound. The rank-one H_hat of the reduced NLP broke sym K > 0 there: the
    search stopped at 5.94 against the random search's 8.78."""
    problem = _block_cascade(3, 2)
    plant, H, Qu, Qy = problem.plant, problem.H, problem.objective.Qu, problem.objective.Qy
    A, B = plant.A, plant.B
    n, m = B.shape
    left, singular, right = np.linalg.svd(A)
    a, b = 0.3 * singular[-1], 0.1 * float(np.linalg.norm(B))
    h = 30 * float(np.linalg.eigvalsh(Qu + H.T @ Qy @ H)[0]) / float(np.linalg.norm(H.T @ Qy, 2))
    rng = np.random.default_rng(0)
    dH = rng.standard_normal((20000, *H.shape))
    dH *= h * rng.random((20000, 1, 1)) ** 0.5 / np.linalg.norm(dH, axis=(1, 2), keepdims=True)
    K = Qu[None] + np.einsum("ij,njk->nik", H.T @ Qy, H[None] + dH)
    unique = np.linalg.eigvalsh((K + K.transpose(0, 2, 1)) / 2)[:, 0] > 0
    c = H.T @ Qy @ (plant.d - problem.objective.yhat)
    u = _ball_vi_by_multiplier(np.where(unique[:, None, None], K, np.eye(m)), c, problem.input_set)
    sampled = 0.0
    for sign, A_hat in itertools.product((1.0, -1.0), (0.0, a, -a)):
        B_hat = sign * b * np.einsum("i,nj->nij", left[:, -1], u / np.linalg.norm(u, axis=1, keepdims=True))
        inverse = np.linalg.inv(A + A_hat * np.outer(left[:, -1], right[-1]))
        x = -np.einsum("ij,nj->ni", inverse, np.einsum("nij,nj->ni", B[None] + B_hat, u))
        sampled = max(sampled, float(np.max(np.where(unique, np.linalg.norm(x - problem.optimum.x, axis=1), 0.0))))
    result = worst_case(problem, a, b, h, sampling="pre_jump", verdict=False)
    assert sampled > 8.7
    assert sampled <= result.error <= result.upper.value


def _box_vi_by_enumeration(K: np.ndarray, c: np.ndarray, box: Box) -> np.ndarray | None:
    """The solution of VI(K u + c, box) by its KKT conditions on every pattern of lower / free / upper coordinates
    (K need not be symmetric; None when no pattern holds)."""
    m = c.shape[0]
    for pattern in itertools.product((-1, 0, 1), repeat=m):
        fixed = np.array(pattern) != 0
        u = np.where(np.array(pattern) < 0, box.lower, box.upper).astype(float)
        free = ~fixed
        if free.any():
            u[free] = np.linalg.solve(K[np.ix_(free, free)], -(c[free] + K[np.ix_(free, fixed)] @ u[fixed]))
        g = K @ u + c
        inside = np.all(u >= box.lower - 1e-9) and np.all(u <= box.upper + 1e-9)
        signs = np.all(g[np.array(pattern) < 0] >= -1e-9) and np.all(g[np.array(pattern) > 0] <= 1e-9)
        if inside and signs:
            return u
    return None


def test_pre_jump_bound_by_branch_and_bound_where_the_norm_bounded_one_is_loose(make_random_problem) -> None:
    """A random 3-input plant, box U, pre_jump with delta_H ten times the uniqueness scale: the norm-bounded
    bound is above twice the worst error found; the branch-and-bound over cells of u then takes its
    place, at most twice the error and above it, and above a 3,000-point random search written out here (H_hat
    uniform in its ball with sym K > 0, B_hat on its bound and A_hat zero or rank one on its bound along A's
    weakest singular pair, the fixed point by enumerating the box's KKT patterns)."""
    problem = make_random_problem(10, "box")
    plant, H, Qu, Qy = problem.plant, problem.H, problem.objective.Qu, problem.objective.Qy
    A, B = plant.A, plant.B
    left, singular, right = np.linalg.svd(A)
    a, b = 0.3 * singular[-1], 0.1 * float(np.linalg.norm(B))
    h = 10 * float(np.linalg.eigvalsh(Qu + H.T @ Qy @ H)[0]) / float(np.linalg.norm(H.T @ Qy, 2))
    result = worst_case(problem, a, b, h, sampling="pre_jump", verdict=False)
    norm_bounded = error_upper_bound(problem, a, b, h, Sampling.PRE_JUMP).value
    assert norm_bounded > 2 * result.error
    assert "branch-and-bound over cells of u" in result.upper.method
    assert result.error <= result.upper.value <= 2 * result.error * (1 + 1e-9)
    rng = np.random.default_rng(1)
    c = H.T @ Qy @ (plant.d - problem.objective.yhat)
    sampled = 0.0
    for _ in range(3000):
        H_hat = rng.standard_normal(H.shape)
        H_hat *= h * rng.random() ** (1 / H_hat.size) / np.linalg.norm(H_hat)
        K = Qu + H.T @ Qy @ (H + H_hat)
        if np.linalg.eigvalsh((K + K.T) / 2)[0] <= 0:
            continue
        u = _box_vi_by_enumeration(K, c, problem.input_set)
        for sign, A_hat in itertools.product((1.0, -1.0), (0.0, a, -a)):
            B_hat = sign * b * np.outer(left[:, -1], u / max(np.linalg.norm(u), 1e-300))
            x = -np.linalg.solve(A + A_hat * np.outer(left[:, -1], right[-1]), (B + B_hat) @ u)
            sampled = max(sampled, float(np.linalg.norm(x - problem.optimum.x)))
    assert 0.9 * result.error < sampled <= result.upper.value


def test_vi_on_polytopes_with_opposite_faces_against_the_vertex_inequalities() -> None:
    """VI(K u + c, U) on polytopes [I; -I; random rows] (m = 4, the corpus's kind: opposite faces u_i <= h_i,
    -u_i <= h_j), random K with sym K > 0: ``solve_vi``'s u lies in U and satisfies the VI at every vertex v of
    U, (K u + c)^T (v - u) >= 0 (the vertices by brute force over m-subsets of faces, written out here), which
    makes it the unique solution. An active set holding two opposite faces has a singular KKT matrix that LU
    solves without raising; its output (multipliers ~1e31) passed the sign test relative to themselves, and a
    worst case reported an error 2.44 above its certified bound 2.41 from such a point."""
    from hfo_analysis.variational import solve_vi

    rng = np.random.default_rng(9)
    m = 4
    for _ in range(40):
        G = np.vstack([np.eye(m), -np.eye(m), rng.standard_normal((m + 1, m))])
        h = rng.uniform(0.5, 1.5, G.shape[0])
        vertices = []
        for rows in itertools.combinations(range(G.shape[0]), m):
            if abs(np.linalg.det(G[list(rows)])) > 1e-9:
                v = np.linalg.solve(G[list(rows)], h[list(rows)])
                if np.all(G @ v <= h + 1e-9):
                    vertices.append(v)
        K = np.eye(m) + 0.3 * rng.standard_normal((m, m))
        K = K @ K.T / 2 + 0.2 * (K - K.T)
        c = 3 * rng.standard_normal(m)
        u = solve_vi(K, c, Polytope(G, h))
        assert np.all(G @ u <= h + 1e-9)
        assert min((K @ u + c) @ (v - u) for v in vertices) >= -1e-8 * (1 + np.linalg.norm(K @ u + c))


@pytest.mark.parametrize("kind", ["polytope", "box"])
def test_vi_by_lemke_against_the_enumeration_of_every_active_set(kind: str) -> None:
    """VI(K u + c, U) with five inputs, U a polytope of 16 faces (a box's and six random ones) or a box, K random
    with sym K > 0 and a large skew part: ``solve_vi`` (Lemke's method on the KKT conditions' LCP, then the KKT
    solve on its active set) returns the solution found by trying every set of at most m faces (conftest's
    ``polyhedral_vi``), and Lemke's active set passes its test every time. The enumeration alone took 0.2 s a
    call on such a polytope (6885 sets), 23 s of a 24-state plant's worst case."""
    import hfo_analysis.variational as variational

    rng = np.random.default_rng(11)
    m = 5
    calls = []
    original = variational.lemke_fixed_point

    def counted(*args):
        calls.append(original(*args) is not None)
        return original(*args)

    for _ in range(10):
        if kind == "box":
            U = Box(-rng.uniform(0.5, 1.5, m), rng.uniform(0.5, 1.5, m))
        else:
            G = np.vstack([np.eye(m), -np.eye(m), rng.standard_normal((6, m))])
            U = Polytope(G / np.linalg.norm(G, axis=1, keepdims=True), rng.uniform(0.5, 1.5, 16))
        G, h = variational.polytope_faces(U)
        K = np.eye(m) + 0.5 * rng.standard_normal((m, m))
        K = K @ K.T / 2 + 0.8 * (K - K.T)
        c = 5 * rng.standard_normal(m)
        expected = polyhedral_vi(K, c, G, h)
        variational.lemke_fixed_point = counted
        try:
            u = variational.solve_vi(K, c, U)
        finally:
            variational.lemke_fixed_point = original
        assert expected is not None
        np.testing.assert_allclose(u, expected, atol=1e-9)
    assert all(calls) and len(calls) == 10


def test_vi_beyond_the_enumeration_limit_by_lemke() -> None:
    """A polytope of 30 faces in R^4 (above ENUMERATION_FACES = 24, where the active sets are not enumerated):
    ``exact_fixed_point`` still solves the VI exactly, on Lemke's active set, and equals conftest's brute-force
    ``polyhedral_vi`` (31931 sets); before, ``solve_vi`` ran the projected iteration there."""
    from hfo_analysis.variational import ENUMERATION_FACES, exact_fixed_point

    rng = np.random.default_rng(12)
    m = 4
    for _ in range(3):
        G = np.vstack([np.eye(m), -np.eye(m), rng.standard_normal((22, m))])
        G /= np.linalg.norm(G, axis=1, keepdims=True)
        U = Polytope(G, rng.uniform(0.5, 1.5, 30))
        assert G.shape[0] > ENUMERATION_FACES
        K = np.eye(m) + 0.5 * rng.standard_normal((m, m))
        K = K @ K.T / 2 + 0.8 * (K - K.T)
        c = 5 * rng.standard_normal(m)
        u = exact_fixed_point(K, c, U)
        assert u is not None
        np.testing.assert_allclose(u, polyhedral_vi(K, c, G, U.h), atol=1e-9)
