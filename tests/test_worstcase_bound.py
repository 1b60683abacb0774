"""The certified norm-bounded upper bound of the worst-case error (worstcase_bound) against exact rationals,
numpy's SVD and brute-force sampling of perturbations."""

from __future__ import annotations

import itertools
from fractions import Fraction

import flint
import numpy as np
import pytest
import scipy.linalg
from conftest import two_input_problem
from test_worstcase import (
    _ball_fixed_points,
    _measured_errors_any,
    _random_fixed_points,
    _rank_one_batch,
    _sphere_batch,
)

from hfo_analysis import Algorithm, Ball, Box, FOProblem, Objective, Plant, Polytope, Timing
from hfo_analysis.certify import as_fmpq_mat, identity_fmpq_mat, is_positive_semidefinite_exact
from hfo_analysis.model import Sampling
from hfo_analysis.worstcase import _single_input_bound, error_upper_bound
from hfo_analysis.worstcase_bound import certified_ingredients, certified_single_input_bound, float_ingredients

# -- independent references: exact rationals (flint's fmpq_mat) and numpy ----------------------------


def _exact_data(problem: FOProblem) -> tuple[flint.fmpq_mat, flint.fmpq_mat, flint.fmpq_mat]:
    """(T = A^-1 B, K0 = Qu + H^T Qy H, c = H^T Qy (d - yhat)) exactly, H = -Psi T."""
    plant, objective = problem.plant, problem.objective
    T = as_fmpq_mat(plant.A).solve(as_fmpq_mat(plant.B))
    H = -(as_fmpq_mat(plant.Psi) * T)
    weighted = H.transpose() * as_fmpq_mat(objective.Qy)
    offset = _column(plant.d) - _column(objective.yhat)
    return T, as_fmpq_mat(objective.Qu) + weighted * H, weighted * offset


def _column(v: np.ndarray) -> flint.fmpq_mat:
    return as_fmpq_mat(np.asarray(v, dtype=float)[:, None])


def _squared(v: flint.fmpq_mat) -> Fraction:
    return sum((Fraction(int(v[i, 0].p), int(v[i, 0].q)) ** 2 for i in range(v.nrows())), Fraction(0))


def _exact_polytope_optimum(K0, c, G: np.ndarray, h: np.ndarray) -> flint.fmpq_mat:
    """The QP optimum over {G u <= h} by brute force over every active set of at most m faces, exactly."""
    m = G.shape[1]
    G_q, h_q = as_fmpq_mat(G), _column(h)
    for size in range(m + 1):
        for active in itertools.combinations(range(G.shape[0]), size):
            rows = [[K0[i, j] for j in range(m)] + [G_q[r, i] for r in active] for i in range(m)]
            rows += [[G_q[r, j] for j in range(m)] + [0] * size for r in active]
            rhs = flint.fmpq_mat([[-c[i, 0]] for i in range(m)] + [[h_q[r, 0]] for r in active])
            try:
                z = flint.fmpq_mat(rows).solve(rhs)
            except ZeroDivisionError:
                continue
            u = flint.fmpq_mat([[z[i, 0]] for i in range(m)])
            slack = h_q - G_q * u
            if all(z[m + r, 0] >= 0 for r in range(size)) and all(slack[j, 0] >= 0 for j in range(G.shape[0])):
                return u
    raise AssertionError("no active set satisfies the KKT conditions")


def _exact_ball_optimum(K0, c, center: np.ndarray, radius: float) -> flint.fmpq_mat:
    """The QP optimum over a ball: inside, or at the root of ||(K0 + mu I)^-1 (c + K0 c0)|| = R found by
    bisection in exact rationals (bracket width below 2^-90 of its upper end)."""
    m = K0.nrows()
    c0, eye, R2 = _column(center), identity_fmpq_mat(m), Fraction(radius) ** 2
    inside = -K0.solve(c)
    if _squared(inside - c0) <= R2:
        return inside
    residual = c + K0 * c0
    low, high = Fraction(0), Fraction(1)
    while _squared((K0 + eye * flint.fmpq(high.numerator, high.denominator)).solve(residual)) > R2:
        high *= 2
    for _ in range(90):
        middle = (low + high) / 2
        w = (K0 + eye * flint.fmpq(middle.numerator, middle.denominator)).solve(residual)
        low, high = (middle, high) if _squared(w) > R2 else (low, middle)
    return c0 - (K0 + eye * flint.fmpq(high.numerator, high.denominator)).solve(residual)


def _reference_norms(problem: FOProblem, sampling: Sampling) -> tuple[float, float, float]:
    """(du, dx, feedback) in numpy: K0^-1/2 by scipy's sqrtm, the face projectors written out (box: one per set
    of fixed coordinates; inf when they are not used)."""
    plant, objective = problem.plant, problem.objective
    T = np.linalg.solve(plant.A, plant.B)
    H = -plant.Psi @ T
    K0 = objective.Qu + H.T @ objective.Qy @ H
    F = H.T @ objective.Qy @ (plant.Psi if sampling is Sampling.MEASURED else np.eye(plant.p))
    root = np.real(scipy.linalg.sqrtm(np.linalg.inv(K0)))
    coupling = np.linalg.norm(root @ F, 2)
    du, dx = np.linalg.norm(root, 2) * coupling, np.linalg.norm(T @ root, 2) * coupling
    if isinstance(problem.input_set, Ball):
        return du, dx, np.inf
    m = plant.m
    G = np.eye(m) if isinstance(problem.input_set, Box) else problem.input_set.G
    K_inv, response = np.linalg.inv(K0), np.linalg.solve(K0, F)
    moved = []
    for size in range(m + 1):
        for active in itertools.combinations(range(G.shape[0]), size):
            G_s = G[list(active)]
            if size and np.linalg.matrix_rank(G_s) < size:
                continue
            P = np.eye(m) - (K_inv @ G_s.T @ np.linalg.inv(G_s @ K_inv @ G_s.T) @ G_s if size else 0)
            moved.append(P @ response)
    du = min(du, max(np.linalg.norm(M, 2) for M in moved))
    dx = min(dx, max(np.linalg.norm(T @ M, 2) for M in moved))
    if sampling is not Sampling.MEASURED:
        return du, dx, np.inf
    A_inv = np.linalg.inv(plant.A)
    return du, dx, max(np.linalg.norm(A_inv + T @ M @ A_inv, 2) for M in moved)


def _sigma_is_verified(A: np.ndarray, sigma: float) -> bool:
    """sigma^2 I <= A^T A decided exactly: sigma <= sigma_min(A)."""
    A_q = as_fmpq_mat(A)
    s = Fraction(sigma) ** 2
    return is_positive_semidefinite_exact(
        A_q.transpose() * A_q - identity_fmpq_mat(A.shape[0]) * flint.fmpq(s.numerator, s.denominator)
    )


# -- the ingredients --------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "kind"), [(4, "box"), (5, "box"), (3, "polytope"), (4, "ball"), (2, "ball")])
@pytest.mark.parametrize("sampling", [Sampling.PRE_JUMP, Sampling.MEASURED])
def test_certified_ingredients_bound_the_exact_values(make_random_problem, seed: int, kind: str, sampling) -> None:
    """Every ingredient against an independent computation: sigma_min(A) (exact Gram check, numpy's SVD),
    ||u_tilde||, ||x_tilde|| and max over U of ||T (u - u_tilde)|| (the exact optimum: active-set brute force or
    exact bisection of the ball's multiplier), the maxima over U (vertices / closed form) and the projector
    norms (numpy): each bound is above the value and within 1e-6 of it."""
    problem = make_random_problem(seed, kind)
    found = certified_ingredients(problem, sampling)
    assert found is not None and "enclosed by its verified KKT" in found.how
    k = found.ingredients
    plant, U = problem.plant, problem.input_set
    assert _sigma_is_verified(plant.A, k.sigma)
    assert k.sigma == pytest.approx(np.linalg.svd(plant.A, compute_uv=False)[-1], rel=1e-6)
    T, K0, c = _exact_data(problem)
    if isinstance(U, Ball):
        u = _exact_ball_optimum(K0, c, U.center, U.radius)
    else:
        G, h = (
            (np.vstack([np.eye(U.dim), -np.eye(U.dim)]), np.concatenate([U.upper, -U.lower]))
            if isinstance(U, Box)
            else (U.G, U.h)
        )
        u = _exact_polytope_optimum(K0, c, G, h)
    slack = Fraction(1) - Fraction(1, 10**20)  # the ball's optimum is known to about 2^-90 only
    exact = {"u_norm": _squared(u), "x_norm": _squared(T * u)}
    for name, value in exact.items():
        assert Fraction(getattr(k, name)) ** 2 >= value * slack, name
        assert getattr(k, name) == pytest.approx(float(value) ** 0.5, rel=1e-6), name
    T_float = np.linalg.solve(plant.A, plant.B)
    u_float = np.array([float(Fraction(int(u[i, 0].p), int(u[i, 0].q))) for i in range(plant.m)])
    if isinstance(U, Ball):
        unit = np.linalg.norm(T_float, 2)
        maxima = (np.linalg.norm(U.center) + U.radius, np.linalg.norm(T_float @ U.center) + U.radius * unit)
        d_max = np.linalg.norm(T_float @ (U.center - u_float)) + U.radius * unit
    else:
        vertices = U.vertices()
        maxima = (np.max(np.linalg.norm(vertices, axis=1)), np.max(np.linalg.norm(vertices @ T_float.T, axis=1)))
        d_max = np.max(np.linalg.norm((vertices - u_float) @ T_float.T, axis=1))
    for name, value in zip(("u_max", "x_max", "d_max"), (*maxima, d_max), strict=True):
        assert value * (1 - 1e-12) <= getattr(k, name) <= value * (1 + 1e-6), name
    for name, value in zip(("du_per_e", "dx_per_e", "feedback"), _reference_norms(problem, sampling), strict=True):
        if np.isinf(value):
            assert np.isinf(getattr(k, name)), name
        else:
            assert value * (1 - 1e-12) <= getattr(k, name) <= value * (1 + 1e-6), name


def _plant_problem(A: np.ndarray, input_set=None, B: np.ndarray | None = None) -> FOProblem:
    n = A.shape[0]
    rng = np.random.default_rng(n)
    B, Psi = rng.normal(size=(n, 2)) if B is None else B, rng.normal(size=(3, n))
    return FOProblem(
        Plant(A, B, Psi, np.zeros(3)),
        Objective(np.eye(2), np.eye(3), np.array([1.0, -2.0, 0.5])),
        input_set or Box(-np.ones(2), np.ones(2)),
        Timing(0.05, 0.15, 0.2),
        Algorithm(0.1),
    )


@pytest.mark.parametrize("smallest", [0.3, 1e-9])
def test_sigma_lower_bound_on_a_nearly_singular_plant(smallest: float) -> None:
    """A = -Q diag(smallest, ...) Q^T (B away from the weak direction, so that H stays moderate): the verified
    sigma is below sigma_min(A) (exact Gram check), within 1e-6 of it, and (1 + 1e-6) sigma is not below it
    (exact check); the whole bound stays certified for a = sigma / 2."""
    rng = np.random.default_rng(3)
    Q, _ = np.linalg.qr(rng.normal(size=(5, 5)))
    A = -Q @ np.diag([smallest, 0.5, 1.0, 2.0, 3.0]) @ Q.T
    problem = _plant_problem(A, B=Q[:, 1:] @ rng.normal(size=(4, 2)))
    k = certified_ingredients(problem, Sampling.PRE_JUMP).ingredients
    assert _sigma_is_verified(A, k.sigma) and not _sigma_is_verified(A, k.sigma * (1 + 1e-6))
    assert k.sigma == pytest.approx(smallest, rel=1e-6)
    bound = error_upper_bound(problem, 0.5 * k.sigma, 0.1, 0.0, Sampling.PRE_JUMP)
    assert bound.certified and bound.certified_value == bound.value and "CERTIFIED" in bound.method


def test_an_undecided_optimum_falls_back_to_the_caps() -> None:
    """A box with a fixed coordinate (both of its faces active: the KKT system is singular): u_tilde is only
    known to lie in U, the certified bound uses the maxima over U and stays above the float estimate."""
    problem = two_input_problem(Box(np.array([0.0, -1.0]), np.array([0.0, 1.0])))
    found = certified_ingredients(problem, Sampling.PRE_JUMP)
    assert found is not None and "not enclosed" in found.how
    k = found.ingredients
    assert (k.u_norm, k.x_norm) == (k.u_max, k.x_max)
    bound = error_upper_bound(problem, 0.2, 0.1, 0.1, Sampling.PRE_JUMP)
    assert bound.certified_value is not None and bound.certified_value >= bound.value
    assert bound.certified == (bound.certified_value == bound.value)


# -- the bound against brute-force sampling -------------------------------------------------------------


def _pre_jump_errors(problem, dA, dB, dH) -> np.ndarray:
    plant = problem.plant
    us = _ball_fixed_points(problem, dH) if isinstance(problem.input_set, Ball) else _random_fixed_points(problem, dH)
    xs = -np.linalg.solve(plant.A[None] + dA, np.einsum("nij,nj->ni", plant.B[None] + dB, us)[..., None])[..., 0]
    return np.linalg.norm(xs - problem.optimum.x, axis=1)


@pytest.mark.parametrize(("seed", "kind"), [(4, "box"), (2, "ball")])
@pytest.mark.parametrize("sampling", [Sampling.PRE_JUMP, Sampling.MEASURED])
def test_certified_bound_is_above_sampled_errors(make_random_problem, seed: int, kind: str, sampling) -> None:
    """Random perturbations on the norm spheres, inside the balls and rank-one along A's singular pairs: no
    achieved error (fixed points solved by the tests' own iterations) exceeds the certified bound."""
    problem = make_random_problem(seed, kind)
    plant = problem.plant
    a, b = 0.3 * float(np.linalg.svd(plant.A, compute_uv=False)[-1]), 0.2
    h = 0.0 if sampling is Sampling.MEASURED else 0.2
    bound = error_upper_bound(problem, a, b, h, sampling, target=np.inf)  # the branch-and-bound stops at once
    assert bound.certified_value is not None and bound.certified_value >= bound.value
    rng = np.random.default_rng(seed + 500)
    count = 300
    dA, dB = _sphere_batch(rng, count, plant.A.shape, a), _sphere_batch(rng, count, plant.B.shape, b)
    rA, rB = _rank_one_batch(rng, plant, count, a, b)
    inner = rng.random((count, 1, 1)) ** 0.5
    dA, dB = np.concatenate([dA, inner * dA, rA]), np.concatenate([dB, dB, rB])
    if sampling is Sampling.MEASURED:
        sampled = _measured_errors_any(problem, dA, dB)
    else:
        dH = _sphere_batch(rng, 3 * count, problem.H.shape, h)
        sampled = _pre_jump_errors(problem, dA, dB, dH)
    assert np.nanmax(sampled) <= bound.certified_value


def test_polytope_bound_is_certified_and_matches_the_estimate() -> None:
    """A triangle U: the certified value replaces the float estimate (equal up to rounding)."""
    problem = _plant_problem(
        -np.diag([1.0, 2.0, 3.0]), Polytope([[1.0, 1.0], [-1.0, 0.0], [0.0, -1.0]], [1.0, 1.0, 1.0])
    )
    bound = error_upper_bound(problem, 0.3, 0.1, 0.05, Sampling.PRE_JUMP)
    assert bound.certified and bound.value == bound.certified_value
    assert "CERTIFIED" in bound.method and "enclosed by its verified KKT" in bound.certified_method


@pytest.mark.parametrize("sampling", [Sampling.PRE_JUMP, Sampling.MEASURED])
def test_certified_single_input_bound(section6, sampling) -> None:
    """m = 1 (Section VI): the loop-gain bound in ball arithmetic is above the float grid maximisation, within
    1e-6 of it, above every sampled error (random and rank-one perturbations), and it is the reported,
    certified value."""
    plant = section6.plant
    a, b = 0.3 * float(np.linalg.svd(plant.A, compute_uv=False)[-1]), 0.3
    h = 0.0 if sampling is Sampling.MEASURED else 0.3
    single = certified_single_input_bound(section6, sampling, certified_ingredients(section6, sampling), a, b, h)
    estimate = _single_input_bound(section6, float_ingredients(section6, sampling), a, b, h, sampling)
    assert estimate <= single <= estimate * (1 + 1e-6)
    rng = np.random.default_rng(13)
    dA, dB = _sphere_batch(rng, 400, plant.A.shape, a), _sphere_batch(rng, 400, plant.B.shape, b)
    rA, rB = _rank_one_batch(rng, plant, 400, a, b)
    dA, dB = np.concatenate([dA, rA]), np.concatenate([dB, rB])
    if sampling is Sampling.MEASURED:
        sampled = _measured_errors_any(section6, dA, dB)
    else:
        sampled = _pre_jump_errors(section6, dA, dB, _sphere_batch(rng, 800, section6.H.shape, h))
    assert np.nanmax(sampled) <= single
    bound = error_upper_bound(section6, a, b, h, sampling, target=np.inf)
    if bound.search is None:  # the branch-and-bound (an estimate) may be smaller with the measured sampling
        assert bound.certified and bound.value == single and "single-input" in bound.method
    assert bound.certified_value == single
