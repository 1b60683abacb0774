"""Upper bound of the worst asymptotic error under the ``measured`` sampling: a branch-and-bound over s = F z.

The reduction (Section V-B, ``measured``)
    With T = -A^-1 B, K0 = Qu + H^T Qy H, F = H^T Qy Psi and c = H^T Qy (d - yhat), a fixed point
    (u, x) of the perturbed loop has x = T u + z with A z = -(A_hat x + B_hat u), so
    ||A z|| <= a ||x|| + b ||u||, and the gradient is K0 u + c + F z: u = P(s) is the K0-projection of
    -K0^-1 (c + s) onto U (the VI (K0 u + c + s, U)) with s = F z in R^m. Every fixed point lies in
    {(z, u = P(F z)) : ||A z|| <= a ||T u + z|| + b ||u||}; sym K > 0 (K = K0 + F Delta, Delta u = z),
    which the worst case asks for, adds u^T (K0 u + s) > 0. The error is ||T u + z - x_tilde||.
A cell of s
    S_c is a box (centre s_c, half-widths eps), u_c = P(s_c). If the active set of U at u_c stays
    optimal over the whole cell (its multipliers stay >= 0, the other faces stay satisfied: checked
    on the cell by the affine KKT map), u = u_c + L (s - s_c) exactly, so x = C z + x0 with
    C = I + T L F; otherwise P is 1-Lipschitz from the K0^-1- to the K0-norm, u lies within
    r_c = sum_i eps_i ||K0^-1/2 e_i|| of u_c, and x = T u_c + z up to D_c = ||T (u - u_c)|| (capped over U).
    With ||x|| <= X_c and ||u|| <= U_c the constraint becomes ||y|| <= rho_c = a X_c + a D_c + b U_c
    (y = A z), and max ||G y + q||^2 (G = C A^-1) over that ball and F A^-1 y in S_c is bounded by the
    Lagrangian dual lambda rho_c^2 - nu^T s_c + |nu|^T eps + ||q||^2 + p^T (lambda I - G^T G)^-1 p,
    p = G^T q + A^-T F^T nu / 2, valid for EVERY lambda > ||G||^2 and nu (weak duality; exact for
    eps = 0, one quadratic constraint). The multipliers are optimised by L-BFGS-B. X_c starts at a
    global cap and is lowered :data:`X_ROUNDS` times to the same dual bound of max ||x||.
The search
    Best-first: the cell with the largest bound is split in two along the coordinate that moves u
    most, until the bound is at most ``target`` or ``budget`` cells are spent; the bound is the
    largest over the leaves. Floating point (an SVD per active set, the VI solves): an estimate of an
    upper bound, not certified.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize

from .errors import SolverError
from .lti import steady_state
from .problem import FOProblem
from .variational import extreme_points, max_over_set, polytope_faces, solve_vi

__all__ = ["CELL_BUDGET", "MeasuredBound", "measured_upper_bound"]

#: Largest number of cells of s evaluated by the branch-and-bound.
CELL_BUDGET = 200

#: Rounds of the tightening of X_c (the bound of ||x|| in rho_c, inherited from the parent cell) by the same dual.
X_ROUNDS = 1

#: Relative tolerance of "a face is active at u_c".
ACTIVE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class _Basis:
    """G = C A^-1 = U diag(sigma) W^T with W^T A^-T F^T, for one affine map of the cell (C = I + T L F)."""

    sigma2: NDArray[np.float64]
    US: NDArray[np.float64]  # (U diag(sigma))^T: q -> diag(sigma) U^T q
    WE: NDArray[np.float64]  # W^T A^-T F^T
    W: NDArray[np.float64]
    C: NDArray[np.float64]


@dataclass
class _Data:
    """The plant quantities every cell uses (module notes) and the cache of bases per active set."""

    problem: FOProblem
    a: float
    b: float
    T: NDArray[np.float64]
    F: NDArray[np.float64]
    K0: NDArray[np.float64]
    c: NDArray[np.float64]
    x_tilde: NDArray[np.float64]
    root_inverse: NDArray[np.float64]  # K0^-1/2
    t_K: float  # ||T K0^-1/2||
    k_K: float  # ||K0^-1/2||
    x_cap: float  # max ||x|| over every fixed point
    u_max: float  # max ||u|| over U
    vertices: NDArray[np.float64] | None
    bases: dict[tuple, _Basis] = field(default_factory=dict)


@dataclass(frozen=True)
class MeasuredBound:
    """The branch-and-bound's bound, the cells it spent and the maximiser (u, x) of its best cell."""

    value: float
    cells: int
    u: NDArray[np.float64]
    x: NDArray[np.float64]


def _data(problem: FOProblem, a: float, b: float) -> _Data:
    plant, objective = problem.plant, problem.objective
    H = problem.H
    T = steady_state(plant.A, plant.B)
    K0 = objective.Qu + H.T @ objective.Qy @ H
    K0 = (K0 + K0.T) / 2
    eigenvalues, vectors = np.linalg.eigh(K0)
    root_inverse = vectors @ np.diag(eigenvalues**-0.5) @ vectors.T
    sigma = float(np.linalg.svd(plant.A, compute_uv=False)[-1])
    U = problem.input_set
    u_max = max_over_set(U, np.eye(plant.m), np.zeros(plant.m))
    x_max = max_over_set(U, T, np.zeros(plant.n))
    return _Data(
        problem=problem,
        a=a,
        b=b,
        T=T,
        F=H.T @ objective.Qy @ plant.Psi,
        K0=K0,
        c=H.T @ objective.Qy @ (plant.d - objective.yhat),
        x_tilde=problem.optimum.x,
        root_inverse=root_inverse,
        t_K=float(np.linalg.norm(T @ root_inverse, 2)),
        k_K=float(np.linalg.norm(root_inverse, 2)),
        x_cap=x_max + (a * x_max + b * u_max) / (sigma - a),
        u_max=u_max,
        vertices=extreme_points(U),
    )


def _basis(data: _Data, key: tuple, L: NDArray[np.float64] | None) -> _Basis:
    """The SVD of G = (I + T L F) A^-1 (L = None: C = I), cached by the active set ``key``."""
    if key not in data.bases:
        A = data.problem.plant.A
        n = A.shape[0]
        C = np.eye(n) if L is None else np.eye(n) + data.T @ L @ data.F
        Ug, sigma, Wt = np.linalg.svd(np.linalg.solve(A.T, C.T).T)
        E = np.linalg.solve(A.T, data.F.T)
        data.bases[key] = _Basis(sigma**2, (Ug * sigma).T, Wt @ E, Wt.T, C)
    return data.bases[key]


#: Most active sets a cell may hold before it falls back to the K0-ball enclosure of u.
ACTIVE_SET_CANDIDATES = 16


def _active_sets(
    data: _Data, u_c: NDArray[np.float64], center: NDArray[np.float64], half: NDArray[np.float64], r_c: float
) -> list[tuple[tuple, NDArray[np.float64], NDArray[np.float64]]] | None:
    """Every active set S whose region may meet the cell, as (S, L_S = du/ds, u_S(s_c)); None for a ball
    or above :data:`ACTIVE_SET_CANDIDATES` sets.

    On S (independent faces G_S u = h_S) the KKT system [K0 G_S^T; G_S 0] [u; lambda] = [-c - s; h_S] is
    affine in s, and at each s of the cell u(s) = u_S(s) for the S of its positive multipliers. Only faces
    within ||G_i K0^-1/2|| r_c of u_c can be active in the cell; S is kept unless its multipliers or the
    other faces fail at every s of the cell (interval test at the worst corner, |slope| eps): a superset.
    If one S passes the same test for every s of the cell, it is the only one.
    """
    faces = polytope_faces(data.problem.input_set)
    if faces is None:
        return None
    G, h = faces
    m = u_c.shape[0]
    slack = h - G @ u_c
    tolerance = ACTIVE_TOLERANCE * (1 + np.abs(h))
    reach = np.linalg.norm(G @ data.root_inverse, axis=1) * r_c + tolerance
    near = np.flatnonzero(slack <= reach)
    subsets = [S for size in range(min(m, near.size) + 1) for S in itertools.combinations(near.tolist(), size)]
    if len(subsets) > ACTIVE_SET_CANDIDATES * 4:
        return None
    candidates = []
    for S in subsets:
        G_s = G[list(S)]
        if S and np.linalg.matrix_rank(G_s) < len(S):
            continue
        inverse = np.linalg.inv(np.block([[data.K0, G_s.T], [G_s, np.zeros((len(S), len(S)))]]))
        solution = inverse @ np.concatenate([-data.c - center, h[list(S)]])
        L, u_S = -inverse[:m, :m], solution[:m]
        spread_lambda, spread_faces = np.abs(inverse[m:, :m]) @ half, np.abs(G @ L) @ half
        if np.any(solution[m:] + spread_lambda < 0) or np.any(G @ u_S - spread_faces > h + tolerance):
            continue
        others = np.setdiff1d(np.arange(G.shape[0]), S)
        if np.all(solution[m:] - spread_lambda >= 0) and np.all((G @ u_S + spread_faces)[others] <= h[others]):
            return [(S, L, u_S)]  # S is optimal on the whole cell: u = u_S(s) everywhere
        candidates.append((S, L, u_S))
    return candidates if len(candidates) <= ACTIVE_SET_CANDIDATES else None


def _dual(multipliers: NDArray[np.float64], basis: _Basis, parts: tuple) -> tuple[float, NDArray[np.float64]]:
    """The dual function (module notes) and its gradient in (lambda, nu+, nu-), nu = nu+ - nu-."""
    P0, P1, q2, kappa, alpha, center, half = parts
    m = center.shape[0]
    lam, nu = multipliers[0], multipliers[1 : m + 1] - multipliers[m + 1 :]
    p = P0 + lam * P1 + basis.WE @ nu / 2
    slope = 1 - alpha * basis.sigma2
    ratio = p / (lam * slope - basis.sigma2)
    value = lam * kappa - nu @ center + multipliers[1:] @ np.concatenate([half, half]) + q2 + p @ ratio
    d_lam = kappa + 2 * ratio @ P1 - (ratio**2) @ slope
    d_nu = -center + basis.WE.T @ ratio
    return float(value), np.concatenate([[d_lam], d_nu + half, -d_nu + half])


def _maximise(
    data: _Data,
    basis: _Basis,
    q: NDArray[np.float64],
    x0: NDArray[np.float64],
    bounds: tuple[float, float, float],
    cell: tuple[NDArray[np.float64], NDArray[np.float64]],
) -> tuple[float, NDArray[np.float64]]:
    """(dual bound of max ||G y + q||, the inner maximiser y) over the cell's fixed points.

    ``bounds`` = (beta, X, a): ||y|| <= a ||G y + x0|| + beta with ||G y + x0|| <= X, squared as
    ||y||^2 - a^2 ||G y + x0||^2 <= 2 a beta X + beta^2 when a ||G|| < 1, else ||y|| <= a X + beta.
    """
    beta, x_top, a = bounds
    center, half = cell
    m = center.shape[0]
    if a**2 * basis.sigma2[0] < 1 - 1e-9:
        alpha, kappa = a**2, 2 * a * beta * x_top + beta**2 + a**2 * float(x0 @ x0)
    else:
        alpha, kappa = 0.0, (a * x_top + beta) ** 2
    parts = (basis.US @ q, alpha * (basis.US @ x0), float(q @ q), kappa, alpha, center, half)
    low = float(np.max(basis.sigma2 / (1 - alpha * basis.sigma2))) * (1 + 1e-9) + 1e-300
    result = minimize(
        _dual,
        np.concatenate([[2 * low + 1e-12], np.zeros(2 * m)]),
        args=(basis, parts),
        jac=True,
        method="L-BFGS-B",
        bounds=[(low, None)] + [(0.0, None)] * (2 * m),
        options={"maxiter": 60, "ftol": 1e-7},
    )
    value, _ = _dual(result.x, basis, parts)  # any feasible multipliers give a valid bound
    lam, nu = result.x[0], result.x[1 : m + 1] - result.x[m + 1 :]
    p = parts[0] + lam * parts[1] + basis.WE @ nu / 2
    y = basis.W @ (p / (lam * (1 - alpha * basis.sigma2) - basis.sigma2))
    return math.sqrt(max(value, 0.0)), y


def _column_sum(M: NDArray[np.float64], half: NDArray[np.float64]) -> float:
    """max ||M e|| over |e_i| <= half_i, bounded by sum_i half_i ||M_i|| (triangle inequality)."""
    return float(np.linalg.norm(M, axis=0) @ half)


def _enclosure(data: _Data, u_c: NDArray[np.float64], r_c: float) -> tuple[float, float]:
    """(D_c, U_c): max ||T (u - u_c)|| and max ||u|| over ||u - u_c||_K0 <= r_c within U (at U's vertices
    when they are listed, else over the bounding ball of :func:`max_over_set`)."""
    offset = data.T @ u_c
    if data.vertices is not None:
        over_U = float(np.max(np.linalg.norm(data.vertices @ data.T.T - offset, axis=1)))
    else:
        over_U = max_over_set(data.problem.input_set, data.T, offset)
    return min(data.t_K * r_c, over_U), min(float(np.linalg.norm(u_c)) + data.k_K * r_c, data.u_max)


def _cell(
    data: _Data, center: NDArray[np.float64], half: NDArray[np.float64], x_bound: float
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
    """(bound, u_c, the maximiser x of the dual, a bound of ||x||) of one cell of s (module notes).

    ``x_bound`` bounds ||x|| over the cell's fixed points (the parent's, or the global cap).
    """
    u_c = solve_vi(data.K0, data.c + center, data.problem.input_set)
    r_c = _column_sum(data.root_inverse, half)
    if _curvature_upper(data, u_c, center, r_c, half) < 0:
        return 0.0, u_c, data.T @ u_c, 0.0
    candidates = _active_sets(data, u_c, center, half, r_c)
    if candidates is not None and len(candidates) == 1:
        return _affine_piece(data, candidates[0], center, half, x_bound, u_c)
    spread, u_top = _enclosure(data, u_c, r_c)
    ball = _piece(data, (_basis(data, ("ball",), None), data.T @ u_c, spread, u_top), (center, half), x_bound)
    if candidates is None:
        return ball[0], u_c, ball[2], ball[3]
    if not candidates:
        return 0.0, u_c, data.T @ u_c, 0.0
    best, x_top = (-math.inf, u_c, data.T @ u_c, 0.0), 0.0
    for candidate in candidates:
        result = _affine_piece(data, candidate, center, half, x_bound, u_c)
        x_top = max(x_top, result[3])
        best = max(best, result, key=lambda item: item[0])
        if best[0] >= ball[0]:  # the enclosure's bound is the smaller one
            return ball[0], u_c, ball[2], ball[3]
    return best[0], u_c, best[2], min(x_top, ball[3])


def _affine_piece(
    data: _Data, candidate: tuple, center: NDArray[np.float64], half: NDArray[np.float64], x_bound: float, u_c
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
    """:func:`_piece` for the active set ``candidate`` = (S, L_S, u_S(s_c)): x = (I + T L_S F) z + x0, no spread."""
    key, L, u_S = candidate
    u_top = min(float(np.linalg.norm(u_S)) + _column_sum(L, half), data.u_max)
    result = _piece(data, (_basis(data, key, L), data.T @ (u_S - L @ center), 0.0, u_top), (center, half), x_bound)
    return result[0], u_c, result[2], result[3]


def _piece(
    data: _Data, piece: tuple, cell: tuple[NDArray[np.float64], NDArray[np.float64]], x_bound: float
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
    """The bound of one affine piece x = C z + x0 (``piece`` = (basis, x0, spread D_c, U_c)) over the cell."""
    basis, x0, spread, u_top = piece
    a, b = data.a, data.b
    beta = a * spread + b * u_top
    x_top = x_bound + spread
    for _ in range(X_ROUNDS):
        x_top = min(x_top, _maximise(data, basis, x0, x0, (beta, x_top, a), cell)[0])
    value, y = _maximise(data, basis, x0 - data.x_tilde, x0, (beta, x_top, a), cell)
    z = np.linalg.solve(data.problem.plant.A, y)
    return value + spread, x0, basis.C @ z + x0, x_top + spread


def _curvature_upper(
    data: _Data, u_c: NDArray[np.float64], center: NDArray[np.float64], r_c: float, half: NDArray[np.float64]
) -> float:
    """An upper bound of u^T (K0 u + s) over the cell (u = u_c + delta, ||delta||_K0 <= r_c, s in the box).

    sym K > 0 needs u^T K u = u^T (K0 u + s) > 0, so a cell where this bound is negative holds no
    admissible fixed point; |delta^T y| <= r_c ||y||_K0^-1 bounds every cross term (||s - s_c||_K0^-1 <= r_c too).
    """
    K0u = data.K0 @ u_c
    dual_norm = float(np.linalg.norm(data.root_inverse @ center))
    return (
        float(u_c @ K0u + u_c @ center)
        + r_c * (2 * math.sqrt(max(float(u_c @ K0u), 0.0)) + r_c + dual_norm + r_c)
        + float(np.abs(u_c) @ half)
    )


def _root_half_widths(data: _Data, sigma: float) -> NDArray[np.float64]:
    """|s_i| over every fixed point: s = F A^-1 (A z), ||z|| <= Z0, ||A z|| <= a (x_max + Z0) + b u_max."""
    plant = data.problem.plant
    a, b = data.a, data.b
    x_max = max_over_set(data.problem.input_set, data.T, np.zeros(plant.n))
    z_max = (a * x_max + b * data.u_max) / (sigma - a)
    image = a * (x_max + z_max) + b * data.u_max
    through_A = np.linalg.norm(np.linalg.solve(plant.A.T, data.F.T), axis=0) * image
    return np.minimum(through_A, np.linalg.norm(data.F, axis=1) * z_max)


def measured_upper_bound(
    problem: FOProblem, a: float, b: float, target: float = 0.0, budget: int = CELL_BUDGET
) -> MeasuredBound:
    """The branch-and-bound bound of the worst ``measured`` error (module notes), floating point.

    The search stops when the bound is at most ``target`` (e.g. a multiple of the achieved error) or
    after ``budget`` cells.

    Raises
    ------
    SolverError
        If a < sigma_min(A) fails (no bound) or a VI solve fails.
    """
    sigma = float(np.linalg.svd(problem.plant.A, compute_uv=False)[-1])
    if a >= sigma:
        raise SolverError("measured bound: delta_A >= sigma_min(A), no bound")
    data = _data(problem, a, b)
    half = _root_half_widths(data, sigma)
    weights = np.linalg.norm(data.root_inverse, axis=0)
    center = np.zeros_like(half)
    bound, u_c, x_c, x_bound = _cell(data, center, half, data.x_cap)
    heap = [(-bound, 0, center, half, u_c, x_c, x_bound)]
    cells = 1
    while cells < budget and -heap[0][0] > target:
        parent, _, center, half, _, _, x_bound = heapq.heappop(heap)
        parent = -parent
        axis = int(np.argmax(half * weights))
        for sign in (-1.0, 1.0):
            child_half = half.copy()
            child_half[axis] /= 2
            child_center = center.copy()
            child_center[axis] += sign * child_half[axis]
            bound, u_c, x_c, child_x = _cell(data, child_center, child_half, x_bound)
            bound = min(bound, parent)  # the parent's bound covers the child's cell
            cells += 1
            heapq.heappush(heap, (-bound, cells, child_center, child_half, u_c, x_c, min(child_x, x_bound)))
    top = heap[0]
    return MeasuredBound(-top[0], cells, top[4], top[5])
