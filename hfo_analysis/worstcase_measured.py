"""Upper bound of the worst asymptotic error: a branch-and-bound over s = F z (measured), and its dual per cell.

The reduction (Section V-B, ``measured``)
    With T = -A^-1 B, K0 = Qu + H^T Qy H, F = H^T Qy Psi and c = H^T Qy (d - yhat), a fixed point
    (u, x) of the perturbed loop has x = T u + z with A z = -(A_hat x + B_hat u), so
    ||A z|| <= a ||x|| + b ||u||, and the gradient is K0 u + c + F z: u = P(s) is the K0-projection of
    -K0^-1 (c + s) onto U (the VI (K0 u + c + s, U)) with s = F z in R^m. Every fixed point lies in
    {(z, u = P(F z)) : ||A z|| <= a ||T u + z|| + b ||u||}; sym K > 0 (K = K0 + F Delta, Delta u = z),
    which the worst case asks for, adds u^T (K0 u + s) > 0. The error is ||T u + z - x_tilde||.
A cell of s
    s = F z = F A^-1 y (y = A z in a ball) lies in the ellipsoid K0^1/2 N {||y|| <= rho}, N = K0^-1/2 F A^-1 =
    V Sigma W^T. The cells are boxes of w = V^T K0^-1/2 s (:func:`_cell_axes`: s = S w, S = K0^1/2 V, its
    left inverse S^+ = V^T K0^-1/2; rank(N) coordinates, fewer than m with fewer sensors than inputs), centre
    w_c, half-widths eps, s_c = S w_c: the ellipsoid's principal axes in the K0^-1-metric that moves u, so
    a box of w is at most sqrt(rank) wider than the ellipsoid, however ill-conditioned K0 or A (boxes of s
    itself were 1e4 times wider on a stiff cascade with cond K0 = 3e8). u_c = P(s_c).
    If the active set of U at u_c stays optimal over the whole cell (its multipliers stay >= 0, the other
    faces stay satisfied: checked on the cell by the affine KKT map), u = u_c + L (s - s_c) exactly, so
    x = C z + x0 with C = I + T L F (for no active face and Qu > 0, C A^-1 = (A - B Qu^-1 F)^-1: the
    feedback keeps it small where A^-1 is large). For a ball U, u = u_S + L (s - s_c) up to a remainder
    sized by the range of the sphere's multiplier over the cell (:func:`_sphere_piece`, exact inside U).
    Otherwise P is 1-Lipschitz from the K0^-1- to the K0-norm, u lies within r_c = ||eps|| (K0^-1/2 S = V)
    of u_c, and x = T u_c + z up to D_c = ||T (u - u_c)|| (capped over U; for a ball U the sphere's
    multiplier is bounded below on the cell, :func:`_ball_spread`), or x = C_0 z + x0 up to a spread of the
    same order with the correction of no active face kept (:func:`_enclosed`).
    With ||x|| <= X_c and ||u|| <= U_c the constraint becomes ||y|| <= rho_c = a X_c + a D_c + b U_c
    (y = A z), and max ||G y + q||^2 (G = C A^-1) over that ball and S^+ F A^-1 y in the cell's box is bounded by
    the Lagrangian dual lambda rho_c^2 - nu^T w_c + |nu|^T eps + ||q||^2 + p^T (lambda I - G^T G)^-1 p,
    p = G^T q + A^-T F^T S^+T nu / 2, valid for EVERY lambda > ||G||^2 and nu (weak duality). The dual is
    convex; it is minimised by orthant-wise Newton steps in (log(lambda - lambda_low), nu)
    (:func:`_orthant_newton`), started from the parent cell's multipliers of the same piece; a negative value
    or a dual unbounded below shows the piece empty. On an affine piece sym K > 0's cut u^T (K0 u + s) >= 0 is
    one more slab of w (:func:`_curvature_cut`). X_c starts at a global cap and is lowered :data:`X_ROUNDS`
    times to the same dual bound of max ||x||.
Small cells
    However small the box, lambda must exceed G's squared singular values in the directions of y that the box
    pins (range(E^T), w = E y), so the dual stalls above the maximum on stiff or ill-conditioned plants
    (a random 16-state plant: 5.68 on cells of width 1e-3, against 2.52). :func:`_pinned_bound` writes
    y = E^+ w + N t (N spanning null(E)) and bounds the single quadratic constraint in t, whose dual needs
    lambda above G N's singular values only, plus the box's spread through G E^+.
The pre/post-jump samplings
    There u does not depend on z (x = T u + z with ||A z|| <= a ||x|| + b ||u||), and the branch-and-bound runs
    over cells of u (:mod:`hfo_analysis.worstcase_jump`); :func:`jump_bound` is its cell's bound, the same dual
    without rows (nothing constrains y) with u's move over the cell a spread.
The search
    Best-first: the cell with the largest bound is split in two along the coordinate that moves u most
    (in the K0-norm and the Euclidean norm at alternate depths, :meth:`BranchAndBound.weights`; across the
    sphere for a ball U's cells that straddle it, :func:`_split_axis`), until the bound
    is at most ``target``, ``budget`` cells are spent or the bound stalls (:data:`STALL_CELLS`); the bound
    is the largest over the leaves. The search can be resumed (:class:`BranchAndBound`). Floating point
    (an SVD per active set, the VI solves): an estimate of an
    upper bound, not certified.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from .errors import SolverError
from .lti import steady_state
from .problem import FOProblem
from .sets import Ball
from .variational import extreme_points, independent_face_sets, max_over_set, polytope_faces, solve_vi

__all__ = ["CELL_BUDGET", "BranchAndBound", "MeasuredBound", "measured_upper_bound"]

#: Largest number of cells of s evaluated by the branch-and-bound.
CELL_BUDGET = 200

#: The search stops when the last STALL_CELLS cells lowered the bound by less than STALL_FRACTION (relative).
STALL_CELLS = 50
STALL_FRACTION = 1e-3

#: Rounds of the tightening of X_c (the bound of ||x|| in rho_c, inherited from the parent cell) by the same dual.
X_ROUNDS = 1

#: Relative tolerance of "a face is active at u_c".
ACTIVE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class _Basis:
    """G = C A^-1 = U diag(sigma) W^T with W^T A^-T F^T S^+T, for one affine map of the cell (C = I + T L F)."""

    key: tuple  # the active set (or "ball")
    sigma2: NDArray[np.float64]
    US: NDArray[np.float64]  # (U diag(sigma))^T: q -> diag(sigma) U^T q
    WE: NDArray[np.float64]  # W^T A^-T F^T S^+T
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
    S: NDArray[np.float64]  # the cell axes: s = S w, the cells are boxes of w (:func:`_cell_axes`)
    S_left: NDArray[np.float64]  # w = S^+ s on range(F)
    K0: NDArray[np.float64]
    c: NDArray[np.float64]
    x_tilde: NDArray[np.float64]
    root_inverse: NDArray[np.float64]  # K0^-1/2
    inverse: NDArray[np.float64]  # K0^-1
    feedback_S: NDArray[np.float64]  # T K0^-1 S: how the free minimiser's T u moves with w
    spread_K: NDArray[np.float64]  # K0^-1/2 S: ||u - u_c||_K0 <= max ||K0^-1/2 S e|| over |e| <= eps
    t_K: float  # ||T K0^-1/2||
    k_K: float  # ||K0^-1/2||
    t_2: float  # ||T||
    k0_range: tuple[float, float]  # lambda_min(K0), lambda_max(K0)
    k0_eigen: tuple[NDArray[np.float64], NDArray[np.float64]]  # K0's eigenvalues and eigenvectors
    x_cap: float  # max ||x|| over every fixed point
    u_max: float  # max ||u|| over U
    sigma: float  # sigma_min(A), above delta_A (:func:`_data`)
    vertices: NDArray[np.float64] | None
    pinning: tuple[NDArray[np.float64], NDArray[np.float64], float]  # (N, E^+, ||E||): w = E y (:func:`_pinning`)
    gains: NDArray[np.float64]  # ||(S^+ F)_i||: how far w_i moves per unit of z
    bases: dict[tuple, _Basis] = field(default_factory=dict)
    pinned: dict[tuple, tuple[_Basis, NDArray[np.float64]] | None] = field(default_factory=dict)
    jump: bool = False  # the pre/post-jump samplings' data (:func:`jump_data`): y = A z does not move the cells


@dataclass(frozen=True)
class MeasuredBound:
    """The branch-and-bound's bound, the cells it spent and the maximiser (u, x) of its best cell."""

    value: float
    cells: int
    u: NDArray[np.float64]
    x: NDArray[np.float64]


def _data(problem: FOProblem, a: float, b: float, jump: bool = False) -> _Data:
    """The plant quantities of the branch-and-bound; with ``jump`` those of the pre/post-jump samplings, where
    y = A z does not move the gradient (x = T u + z, F = H^T Qy).

    Raises
    ------
    SolverError
        If a < sigma_min(A) fails (no bound).
    """
    plant, objective = problem.plant, problem.objective
    H = problem.H
    T = steady_state(plant.A, plant.B)
    K0 = objective.Qu + H.T @ objective.Qy @ H
    K0 = (K0 + K0.T) / 2
    eigenvalues, vectors = np.linalg.eigh(K0)
    root_inverse = vectors @ np.diag(eigenvalues**-0.5) @ vectors.T
    sigma = float(np.linalg.svd(plant.A, compute_uv=False)[-1])
    if a >= sigma:
        raise SolverError("branch-and-bound: delta_A >= sigma_min(A), no bound")
    U = problem.input_set
    u_max = max_over_set(U, np.eye(plant.m), np.zeros(plant.m))
    x_max = max_over_set(U, T, np.zeros(plant.n))
    if not jump:
        F = H.T @ objective.Qy @ plant.Psi
        S, S_left = _cell_axes(F, plant.A, eigenvalues, vectors)
        pinning = _pinning(S_left @ F, plant.A)
    else:  # the cells are of u (:mod:`hfo_analysis.worstcase_jump`): no axes of s, nothing pinned
        F = H.T @ objective.Qy
        S, S_left = np.zeros((plant.m, 0)), np.zeros((0, plant.m))
        pinning = (np.zeros((plant.n, 0)), np.zeros((plant.n, 0)), 0.0)
    return _Data(
        problem=problem,
        a=a,
        b=b,
        T=T,
        F=F,
        S=S,
        S_left=S_left,
        K0=K0,
        c=H.T @ objective.Qy @ (plant.d - objective.yhat),
        x_tilde=problem.optimum.x,
        root_inverse=root_inverse,
        inverse=root_inverse @ root_inverse,
        feedback_S=T @ root_inverse @ root_inverse @ S,
        spread_K=root_inverse @ S,
        t_K=float(np.linalg.norm(T @ root_inverse, 2)),
        k_K=float(np.linalg.norm(root_inverse, 2)),
        t_2=float(np.linalg.norm(T, 2)),
        k0_range=(float(eigenvalues[0]), float(eigenvalues[-1])),
        k0_eigen=(eigenvalues, vectors),
        x_cap=x_max + (a * x_max + b * u_max) / (sigma - a),
        u_max=u_max,
        sigma=sigma,
        vertices=extreme_points(U),
        pinning=pinning,
        gains=np.linalg.norm(S_left @ F, axis=1),
        jump=jump,
    )


def _pinning(
    F_w: NDArray[np.float64], A: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """(N, E^+, ||E||) for E = S^+ F A^-1 (w = E y, y = A z; ``F_w`` = S^+ F): N an orthonormal basis of null(E),
    E^+ its pseudo-inverse (E has full row rank by :func:`_cell_axes`)."""
    E = np.linalg.solve(A.T, F_w.T).T
    U, singular, Vt = np.linalg.svd(E)
    k = E.shape[0]
    return Vt[k:].T, Vt[:k].T @ (U / singular).T, float(singular[0]) if singular.size else 0.0


def _cell_axes(
    F: NDArray[np.float64], A: NDArray[np.float64], eigenvalues: NDArray[np.float64], vectors: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The cell axes (S, S^+): S = K0^1/2 V and S^+ = V^T K0^-1/2 with V the left singular vectors of
    N = K0^-1/2 F A^-1 above m eps sigma_max(N) (module notes; K0 = vectors diag(eigenvalues) vectors^T).

    Every s = F z = F A^-1 (A z) is S w with w = S^+ s = Sigma W^T (A z): the box |w_i| <= sigma_i ||A z||
    holds the ellipsoid of s, and the K0^-1-norm of s - s_c (which bounds how far u moves in the K0-norm) is
    ||w - w_c||. With N = 0 (F = 0), S = K0^1/2 (V = I).
    """
    m = F.shape[0]
    root, root_inverse = (vectors * eigenvalues**0.5) @ vectors.T, (vectors * eigenvalues**-0.5) @ vectors.T
    V, singular, _ = np.linalg.svd(root_inverse @ np.linalg.solve(A.T, F.T).T, full_matrices=False)
    rank = int(np.sum(singular > m * np.finfo(float).eps * singular[0])) if singular.size and singular[0] > 0 else 0
    V = V[:, :rank] if rank else np.eye(m)
    return root @ V, V.T @ root_inverse


def _basis(data: _Data, key: tuple, L: NDArray[np.float64] | None) -> _Basis:
    """The SVD of G = (I + T L F) A^-1 (L = None: C = I), cached by the active set ``key``."""
    if key not in data.bases:
        A = data.problem.plant.A
        n = A.shape[0]
        C = np.eye(n) if L is None else np.eye(n) + data.T @ L @ data.F
        Ug, sigma, Wt = np.linalg.svd(np.linalg.solve(A.T, C.T).T)
        if not data.jump:
            WE = Wt @ np.linalg.solve(A.T, (data.S_left @ data.F).T)
        else:  # the pre/post-jump samplings: y does not move the cell
            WE = np.zeros((n, 0))
        data.bases[key] = _Basis(key, sigma**2, (Ug * sigma).T, WE, Wt.T, C)
    return data.bases[key]


#: Most active sets a cell may hold before it falls back to the K0-ball enclosure of u.
ACTIVE_SET_CANDIDATES = 16


def _active_sets(
    data: _Data, u_c: NDArray[np.float64], center: NDArray[np.float64], half: NDArray[np.float64], r_c: float
) -> list[tuple[tuple, NDArray[np.float64], NDArray[np.float64]]] | None:
    """Every active set S whose region may meet the cell, as (S, L_S = du/ds, u_S(s_c)); None for a ball or
    above :data:`ACTIVE_SET_CANDIDATES` sets.

    On S (independent faces G_S u = h_S) the KKT system [K0 G_S^T; G_S 0] [u; lambda] = [-c - s; h_S] is
    affine in s, and at each s of the cell u(s) = u_S(s) for the S of its positive multipliers
    (:func:`_on_cell`). The sets of faces active at u_c are tried first: one optimal on the whole cell is the
    only one (far cells, where many faces are near u_c but one vertex or face holds throughout). Otherwise
    only faces within ||G_i K0^-1/2|| r_c of u_c can be active in the cell, and every set of them is kept
    unless it fails at every s of the cell: a superset.
    """
    faces = polytope_faces(data.problem.input_set)
    if faces is None:
        return None
    G, h = faces
    m = u_c.shape[0]
    independent = frozenset(independent_face_sets(G, m))
    slack = h - G @ u_c
    tolerance = ACTIVE_TOLERANCE * (1 + np.abs(h))
    active = np.flatnonzero(slack <= tolerance)
    for size in range(min(m, active.size), -1, -1):
        for S in itertools.combinations(active.tolist(), size):
            if S not in independent:
                continue
            verdict, piece = _on_cell(data, (G, h, tolerance), S, center, half)
            if verdict == "everywhere":
                return [piece]
    reach = np.linalg.norm(G @ data.root_inverse, axis=1) * r_c + tolerance
    near = np.flatnonzero(slack <= reach)
    subsets = [S for size in range(min(m, near.size) + 1) for S in itertools.combinations(near.tolist(), size)]
    if len(subsets) > ACTIVE_SET_CANDIDATES * 4:
        return None
    candidates = []
    for S in subsets:
        if S not in independent:
            continue
        verdict, piece = _on_cell(data, (G, h, tolerance), S, center, half)
        if verdict == "everywhere":
            return [piece]
        if verdict == "somewhere":
            candidates.append(piece)
    return candidates if len(candidates) <= ACTIVE_SET_CANDIDATES else None


def _on_cell(
    data: _Data, faces: tuple, S: tuple[int, ...], center: NDArray[np.float64], half: NDArray[np.float64]
) -> tuple[str, tuple | None]:
    """Whether the active set S (independent faces) is optimal "everywhere" on the cell, "somewhere" (not
    excluded) or "nowhere", and its piece (S, L_S, u_S(s_c)): the multipliers and the other faces' slacks are
    affine in s, tested at the cell's worst corner (|slope| eps)."""
    G, h, tolerance = faces
    m = data.K0.shape[0]
    G_s = G[list(S)]
    inverse = np.linalg.inv(np.block([[data.K0, G_s.T], [G_s, np.zeros((len(S), len(S)))]]))
    solution = inverse @ np.concatenate([-data.c - data.S @ center, h[list(S)]])
    L, u_S = -inverse[:m, :m], solution[:m]
    spread_lambda, spread_faces = np.abs(inverse[m:, :m] @ data.S) @ half, np.abs(G @ L @ data.S) @ half
    if np.any(solution[m:] + spread_lambda < 0) or np.any(G @ u_S - spread_faces > h + tolerance):
        return "nowhere", None
    others = np.setdiff1d(np.arange(G.shape[0]), S)
    if np.all(solution[m:] - spread_lambda >= 0) and np.all((G @ u_S + spread_faces)[others] <= h[others]):
        return "everywhere", (S, L, u_S)
    return "somewhere", (S, L, u_S)


def _sphere_piece(
    data: _Data, center: NDArray[np.float64], half: NDArray[np.float64]
) -> tuple[tuple, NDArray[np.float64], NDArray[np.float64], float, float]:
    """For a ball U = {||u - u0|| <= R}: (key, L, u_S, r, D) with u(s) = u_S + L (s - s_c) + e(s),
    ||e(s)|| <= r and ||T e(s)|| <= D on the cell, for a reference multiplier mu_c in the cell's range
    [mu_lo, mu_hi] (:func:`_multiplier_range`).

    From the KKT conditions, u - u0 = -W v(s) - (mu(s) - mu_c) W (u - u0) with W = (K0 + mu_c I)^-1: the
    first term is affine in s (L = -W), and the second, with ||u - u0|| <= R, is at most
    max|mu - mu_c| R ||W|| (||T W|| after T). A cell inside U has mu_lo = mu_hi = 0: the exact piece of no
    active face (key ()). mu_c is rounded to :data:`MULTIPLIER_GRID` points per decade when that stays in
    the range, so that cells share the SVD of their map.
    """
    ball = data.problem.input_set
    low, high = _multiplier_range(data, center, half)
    key, reference = (), 0.0
    if high > 0:
        middle = (low + high) / 2
        level = round(MULTIPLIER_GRID * math.log10(middle))
        rounded = 10.0 ** (level / MULTIPLIER_GRID)
        key, reference = (("sphere", level), rounded) if low <= rounded <= high else (("sphere", middle), middle)
    W = _shifted_inverse(data, reference)
    u_S = ball.center - W @ _sphere_residual(data, center)
    reach = max(high - reference, reference - low) * ball.radius
    lowest = float(data.k0_eigen[0][0])
    return key, -W, u_S, reach / (lowest + reference), reach * float(np.linalg.norm(data.T @ W, 2))


def _sphere_residual(data: _Data, center: NDArray[np.float64]) -> NDArray[np.float64]:
    """v(s_c) = K0 u0 + c + s_c for a ball U = {||u - u0|| <= R}: its KKT conditions read
    (K0 + mu I)(u - u0) = -v(s)."""
    return data.K0 @ data.problem.input_set.center + data.c + data.S @ center


def _shifted_inverse(data: _Data, mu: float) -> NDArray[np.float64]:
    """(K0 + mu I)^-1 from K0's eigendecomposition."""
    eigenvalues, vectors = data.k0_eigen
    return (vectors / (eigenvalues + mu)) @ vectors.T


#: Multipliers of a ball U's sphere are bisected to this relative width (the range over a cell).
MULTIPLIER_BISECTIONS = 32

#: Reference multipliers are rounded to this many points per decade, so that cells share the SVD of their map.
MULTIPLIER_GRID = 16


def _multiplier_range(data: _Data, center: NDArray[np.float64], half: NDArray[np.float64]) -> tuple[float, float]:
    """[mu_lo, mu_hi] holding the sphere's multiplier mu(s) (0 inside U) at every s of the cell, ball U.

    The KKT conditions (K0 + mu I)(u - u0) = -v(s), v = K0 u0 + c + s, put mu(s) where
    phi_s(mu) = ||W_mu v(s)|| (W_mu = (K0 + mu I)^-1, decreasing in mu) crosses R, or at 0 if phi_s(0) <= R.
    With a = W_mu v_c, n = a / ||a|| and b = W_mu (s - s_c): ||a|| + n^T b <= ||a + b|| <= ||a|| + n^T b +
    ||b||^2 / (2 (||a|| + n^T b)), n^T b bounded by sum_i eps_i |n^T W_mu S e_i| and ||b|| by the column
    sums (or ||a|| + ||b||). One mu where the upper bound is <= R gives mu(s) <= mu; one where the lower
    bound is > R gives mu(s) > mu (phi_s decreasing): each end is bisected (:data:`MULTIPLIER_BISECTIONS`
    steps) keeping that property, so the range holds whatever the bounds' shape in mu.
    """
    ball = data.problem.input_set
    eigenvalues, vectors = data.k0_eigen
    v_c = vectors.T @ _sphere_residual(data, center)
    axes = vectors.T @ data.S

    def bounds(mu: float) -> tuple[float, float]:
        scale = 1.0 / (eigenvalues + mu)
        a, columns = scale * v_c, scale[:, None] * axes
        length = float(np.linalg.norm(a))
        along = float(np.abs((a / max(length, 1e-300)) @ columns) @ half)
        norms = np.linalg.norm(columns, axis=0)  # ||b|| <= min(sum_i eps_i ||col_i||, ||M||_F ||eps||)
        spread = min(float(norms @ half), float(np.linalg.norm(norms) * np.linalg.norm(half)))
        low = length - along
        high = length + spread if low <= 0 else min(length + spread, length + along + spread**2 / (2 * low))
        return low, high

    def bisect(inside: int, low: float, high: float) -> tuple[float, float]:
        """(low, high) with bounds(low)[inside] > R >= bounds(high)[inside], narrowed."""
        for _ in range(MULTIPLIER_BISECTIONS):
            middle = (low + high) / 2
            low, high = (middle, high) if bounds(middle)[inside] > ball.radius else (low, middle)
        return low, high

    if bounds(0.0)[1] <= ball.radius:
        return 0.0, 0.0
    top = 1.0
    while bounds(top)[1] > ball.radius:
        top *= 2
    upper = bisect(1, 0.0, top)[1]
    lower = 0.0 if bounds(0.0)[0] <= ball.radius else bisect(0, 0.0, upper)[0]
    return lower, upper


#: Newton steps of the dual minimisation per piece of a cell, and its stopping tolerance (Newton decrement).
DUAL_STEPS = 15
DUAL_TOLERANCE = 1e-10

#: A start has START_GAP lambda_low <= lambda - lambda_low <= e^WARM_SPAN lambda_low (the Newton steps leave
#: the boundary slowly; the cap keeps e^t finite along a chain of warm starts where the dual is unbounded).
START_GAP = 0.1
WARM_SPAN = 30.0

#: Largest step of t = log(lambda - lambda_low) per Newton step.
LOG_STEP = 2.0


@dataclass(frozen=True)
class _Dual:
    """The dual function of one piece on one cell (module notes) in (t, nu), lambda = lambda_low + e^t:
    f = lambda kappa - nu^T s_c + |nu|^T eps + ||q||^2 + p^T D^-1 p, D = lambda (1 - alpha sigma^2) - sigma^2.

    t keeps lambda above lambda_low (where D > 0) and scales the Newton steps of the terms p_i^2 / D_i,
    which blow up there. Every (t, nu) gives a valid bound (weak duality).
    """

    basis: _Basis
    P0: NDArray[np.float64]
    P1: NDArray[np.float64]
    q2: float
    kappa: float
    slope: NDArray[np.float64]  # 1 - alpha sigma^2
    low: float
    center: NDArray[np.float64]
    half: NDArray[np.float64]
    rows: NDArray[np.float64]  # the images W^T A^-T F^T S^+T r_k of the cell's rows r_k (its box's, the cut's)
    smooth: ClassVar[int] = 1  # t, outside |nu|^T eps

    def value(self, x: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """(f(x), D^-1 p) at x = (t, nu)."""
        lam, nu = self.low + math.exp(x[0]), x[1:]
        p = self.P0 + lam * self.P1 + self.rows @ nu / 2
        ratio = p / (lam * self.slope - self.basis.sigma2)
        return float(lam * self.kappa - nu @ self.center + self.half @ np.abs(nu) + self.q2 + p @ ratio), ratio

    def derivatives(
        self, x: NDArray[np.float64], ratio: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Gradient and Hessian of f - |nu|^T eps at x = (t, nu): in (lambda, nu) the Hessian is 2 J^T D^-1 J,
        J = [P1 - (1 - alpha sigma^2) D^-1 p, W^T A^-T F^T S^+T / 2] (f is convex), then the chain rule for t."""
        shift = math.exp(x[0])
        lam = self.low + shift
        J = np.empty((ratio.shape[0], 1 + self.rows.shape[1]))
        J[:, 0] = self.P1 - self.slope * ratio
        J[:, 1:] = self.rows / 2
        gradient = np.concatenate(
            [[self.kappa + 2 * ratio @ self.P1 - (ratio**2) @ self.slope], self.rows.T @ ratio - self.center]
        )
        hessian = 2 * J.T @ (J / (lam * self.slope - self.basis.sigma2)[:, None])
        hessian[0, 0] = shift**2 * hessian[0, 0] + shift * gradient[0]
        hessian[0, 1:] *= shift
        hessian[1:, 0] *= shift
        gradient[0] *= shift
        return gradient, hessian


def _orthant(
    nu: NDArray[np.float64], gradient: NDArray[np.float64], half: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(orthant signs, pseudo-gradient in nu) of g + |nu|^T eps: a zero nu_i moves only where |dg/dnu_i| > eps_i."""
    signs = np.sign(nu)
    at_zero = signs == 0
    signs[at_zero] = -np.sign(gradient[at_zero]) * (np.abs(gradient[at_zero]) > half[at_zero])
    return signs, np.where(signs == 0, 0.0, gradient + half * signs)


def _newton_step(
    hessian: NDArray[np.float64], pseudo: NDArray[np.float64], free: NDArray[np.bool_]
) -> NDArray[np.float64]:
    """The Newton step on the free coordinates (diagonally scaled, eigenvalues floored: a descent direction);
    zero where it is not finite (a coordinate without curvature overflows it), which ends the minimisation."""
    step = np.zeros_like(pseudo)
    every = free.all()
    H = hessian if every else hessian[free][:, free]
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
        scale = np.sqrt(np.maximum(np.abs(H.diagonal()), 1e-300))
        scaled = H / (scale[:, None] * scale)
        if not np.isfinite(scaled).all():
            return step
        eigenvalues, vectors = np.linalg.eigh(scaled)
        eigenvalues = np.maximum(eigenvalues, 1e-8 * max(eigenvalues[-1], 1e-300))
        moved = -(vectors @ ((vectors.T @ ((pseudo if every else pseudo[free]) / scale)) / eigenvalues)) / scale
    if every:
        step = moved
    else:
        step[free] = moved
    return step if np.isfinite(step).all() else np.zeros_like(pseudo)


@dataclass(frozen=True)
class _Recession:
    """The dual's recession function h(w) = kappa - w^T s_c + |w|^T eps + r^T diag(1 - alpha sigma^2)^-1 r,
    r = P1 + W^T A^-T F^T S^+T w / 2: along lambda -> inf, nu = lambda w the dual is lambda h(w) + O(1), so one w
    with h(w) < 0 shows the dual unbounded below (the cell's relaxation holds no point: the bound is 0)."""

    dual: _Dual
    smooth: ClassVar[int] = 0  # no coordinate outside |w|^T eps

    @property
    def half(self) -> NDArray[np.float64]:
        return self.dual.half

    def value(self, w: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """(h(w), r)."""
        d = self.dual
        r = d.P1 + d.rows @ w / 2
        return float(d.kappa - w @ d.center + d.half @ np.abs(w) + r @ (r / d.slope)), r

    def derivatives(
        self, w: NDArray[np.float64], r: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Gradient and (constant) Hessian of h - |w|^T eps."""
        WE, slope = self.dual.rows, self.dual.slope
        return WE.T @ (r / slope) - self.dual.center, WE.T @ (WE / slope[:, None]) / 2


def _orthant_newton(
    problem: _Dual | _Recession, x: NDArray[np.float64], stop: float = -math.inf
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """(value, its by-product, x) after orthant-wise Newton steps from ``x`` on a convex g(x) + |x_k:|^T eps
    (k = ``problem.smooth`` leading coordinates without the l1 term, each moved by at most :data:`LOG_STEP`):
    |x_k:|^T eps is linear on an orthant, a step stops where a coordinate reaches 0, then a backtracking
    (Armijo) line search; it ends early once the value is below ``stop``."""
    k = problem.smooth
    value, aux = problem.value(x)
    for _ in range(DUAL_STEPS):
        gradient, hessian = problem.derivatives(x, aux)
        signs, pseudo_l1 = _orthant(x[k:], gradient[k:], problem.half)
        pseudo = np.concatenate([gradient[:k], pseudo_l1])
        free = np.concatenate([np.ones(k, dtype=bool), signs != 0])
        if not free.any():
            break
        step = _newton_step(hessian, pseudo, free)
        step[k:][(x[k:] == 0) & (step[k:] * signs < 0)] = 0.0
        with np.errstate(over="ignore", invalid="ignore"):
            decrement = -float(step @ pseudo)
        if not decrement > DUAL_TOLERANCE * (1 + abs(value)) or value < stop:
            break
        length = min(1.0, LOG_STEP / max(float(np.max(np.abs(step[:k]), initial=0.0)), 1e-300))
        crossing = (x[k:] != 0) & (step[k:] * signs < 0)
        if crossing.any():
            length = min(length, float(np.min(-x[k:][crossing] / step[k:][crossing])))
        while length > 1e-10:
            trial = x + length * step
            trial[k:] = np.where(trial[k:] * signs > 1e-12 * np.abs(x[k:]), trial[k:], 0.0)
            trial_value, trial_aux = problem.value(trial)
            if trial_value <= value + 1e-4 * pseudo @ (trial - x):
                break
            length /= 2
        else:
            break
        x, value, aux = trial, trial_value, trial_aux
    return value, aux, x


def _dual_of(
    basis: _Basis,
    q: NDArray[np.float64],
    x0: NDArray[np.float64],
    bounds: tuple[float, float, float],
    rows: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    offsets: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> _Dual:
    """The dual of max ||G y + q|| over the cell's fixed points (``bounds`` as in :func:`_maximise`, ``rows`` as
    in :func:`_cell_rows`); ``offsets`` = (delta, pinned, R): ||x|| <= ||G y + x0|| + delta and ||y||^2 + pinned^2
    on the left of the constraint (the pinned form of :func:`_pinned_bound`; 0, 0 otherwise), and R > 0 for the
    form 2 a beta ||x|| <= a beta (||x||^2 / R + R) in place of 2 a beta X (:func:`_solve_forms`)."""
    beta, x_top, a = bounds
    delta, pinned, reference = offsets
    alpha = a**2 + (a * beta / reference if reference > 0 else 0.0)
    if alpha * basis.sigma2[0] < 1 - 1e-9:
        cross = a * beta * reference if reference > 0 else 2 * a * beta * x_top
        kappa = cross + beta**2 + alpha * (float(x0 @ x0) + 2 * (x_top + delta) * delta + delta**2) - pinned**2
    else:
        alpha, kappa = 0.0, (a * x_top + beta) ** 2 - pinned**2
    slope = 1 - alpha * basis.sigma2
    low = float(np.max(basis.sigma2 / slope)) * (1 + 1e-9) + 1e-300
    center, half, directions = rows
    image = basis.WE @ directions
    return _Dual(basis, basis.US @ q, alpha * (basis.US @ x0), float(q @ q), kappa, slope, low, center, half, image)


#: A dual without slabs (:func:`_cell_rows`' format): the pinned bound's, and the pre/post-jump samplings'.
NO_ROWS = (np.zeros(0), np.zeros(0), np.zeros((0, 0)))


def _cell_rows(
    cell: tuple[NDArray[np.float64], NDArray[np.float64]], cut: tuple[NDArray[np.float64], float] | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]] | None:
    """The cell as slabs |r_k^T w - c_k| <= e_k: (c, e, R = [r_k]), the box's rows (R = I) and, for a
    ``cut`` = (g, beta) (g^T (w - w_c) <= beta on the cell's fixed points, :func:`_curvature_cut`), its slab
    between beta and g^T (w - w_c)'s least value -|g|^T eps over the box, unless the box implies it; None when
    the cut leaves no point of the box."""
    center, half = cell
    identity = np.eye(center.shape[0])
    if cut is None:
        return center, half, identity
    g, beta = cut
    least = -float(np.abs(g) @ half)
    if beta < least:
        return None
    if beta >= -least:
        return center, half, identity
    middle = float(g @ center) + (beta + least) / 2
    return (
        np.append(center, middle),
        np.append(half, (beta - least) / 2),
        np.column_stack([identity, g]),
    )


def _maximise(
    data: _Data,
    basis: _Basis,
    q: NDArray[np.float64],
    x0: NDArray[np.float64],
    bounds: tuple[float, float, float],
    rows: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]],
    duals: tuple[dict, dict, str],
) -> tuple[float, NDArray[np.float64]]:
    """(dual bound of max ||G y + q||, the inner maximiser y) over the cell's fixed points (``rows``: the cell's
    slabs, :func:`_cell_rows`).

    ``bounds`` = (beta, X, a): ||y|| <= a ||G y + x0|| + beta with ||G y + x0|| <= X, squared as
    ||y||^2 - a^2 ||G y + x0||^2 <= 2 a beta X + beta^2 when a ||G|| < 1, else ||y|| <= a X + beta.
    ``duals`` = (the parent cell's multipliers, this cell's, the role): the Newton steps start from the
    parent's multipliers of the same piece and role, and this cell's are stored for its children. The test that
    the piece holds no point (the recession function, as costly as the dual) runs for the error's bound only:
    the ``"x"`` role's bound only caps X_c, and a larger cap is still a valid one.
    """
    value, ratio = _solve_forms(basis, q, x0, bounds, rows, (0.0, 0.0), duals)
    return _root(value), basis.W @ ratio


def _root(value: float) -> float:
    """The bound sqrt(value) of a norm from the dual value of its square; -inf (the piece is empty) kept."""
    return math.sqrt(max(value, 0.0)) if value > -math.inf else value


def _solve_forms(
    basis: _Basis,
    q: NDArray[np.float64],
    x0: NDArray[np.float64],
    bounds: tuple[float, float, float],
    rows: tuple,
    offsets: tuple[float, float],
    duals: tuple[dict, dict, str],
) -> tuple[float, NDArray[np.float64]]:
    """(value, D^-1 p) of :func:`_solve_dual` of the X-cap form of :func:`_dual_of`, then, for the error's bound
    when the maximiser's ||x|| = ||G y + x0|| + delta is below :data:`REFERENCE_FRACTION` X, of the form at R =
    that ||x|| (any R > 0 gives a valid relaxation, exact where ||x|| = R): the lower of the two. ``duals`` as in
    :func:`_maximise`: the parent's multipliers of this piece and role start the Newton steps, and the
    multipliers found are stored for the children."""
    starts, solved, role = duals
    found = _solve_dual(_dual_of(basis, q, x0, bounds, rows, (*offsets, 0.0)), starts.get((basis.key, role)), role)
    beta, x_top, a = bounds
    if role != "x" and found[0] > 0 and a * beta != 0:
        reference = float(np.linalg.norm(basis.US.T @ found[1] + x0)) + offsets[0]
        if a**2 * basis.sigma2[0] < 1 - 1e-6:  # alpha sigma_max^2 < 1 needs R above a beta / (1 / sigma^2 - a^2)
            reference = max(reference, a * beta / ((1 - 1e-6) / basis.sigma2[0] - a**2))
        if reference < REFERENCE_FRACTION * x_top:
            again = _solve_dual(_dual_of(basis, q, x0, bounds, rows, (*offsets, reference)), found[2], role)
            found = min(found, again, key=lambda item: item[0])
    value, ratio, solved[basis.key, role] = found
    return value, ratio


#: The form at R = the maximiser's ||x|| is tried when R < REFERENCE_FRACTION X (:func:`_solve_forms`).
REFERENCE_FRACTION = 0.9


#: A dual value below -EMPTY_TOLERANCE (1 + ||q||^2) shows a piece empty (:func:`_solve_dual`; rounding apart).
EMPTY_TOLERANCE = 1e-12


def _solve_dual(
    dual: _Dual, warm: NDArray[np.float64] | None, role: str
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """(value, D^-1 p, multipliers) of the dual minimised from its default start or ``warm`` (the parent's
    multipliers, padded or cut to this cell's rows), whichever is lower; value -inf when it shows the piece
    empty (role ``"error"`` only): a negative value (weak duality: no point has ||G y + q||^2 < 0), or the
    recession function negative somewhere."""
    center, half, low = dual.center, dual.half, dual.low
    start = np.concatenate([[math.log(START_GAP * low)], np.zeros(center.shape[0])])
    if warm is not None:
        t = min(max(warm[0], math.log(START_GAP * low)), math.log(low) + WARM_SPAN)
        size = center.shape[0]
        warm = np.concatenate([[t], warm[1 : 1 + size], np.zeros(max(size + 1 - warm.shape[0], 0))])
        if dual.value(warm)[0] < dual.value(start)[0]:
            start = warm
    value, ratio, x = _orthant_newton(dual, start)
    if role != "x" and (
        value < -EMPTY_TOLERANCE * (1 + dual.q2)
        or _orthant_newton(_Recession(dual), np.zeros_like(half), stop=0.0)[0] < 0
    ):
        value = -math.inf  # a negative bound of a squared norm, or a dual unbounded below: the piece holds no point
    return value, ratio, x


def _column_sum(M: NDArray[np.float64], half: NDArray[np.float64]) -> float:
    """max ||M e|| over |e_i| <= half_i, bounded by sum_i half_i ||M_i|| (triangle inequality) and by
    ||M|| ||half|| (the spectral norm; ||half|| when M has orthonormal columns)."""
    return min(float(np.linalg.norm(M, axis=0) @ half), float(np.linalg.norm(M, 2) * np.linalg.norm(half)))


def _enclosure(
    data: _Data, u_c: NDArray[np.float64], r_c: float, cell: tuple[NDArray[np.float64], NDArray[np.float64]]
) -> tuple[float, float]:
    """(D_c, U_c): max ||T (u - u_c)|| and max ||u|| over ||u - u_c||_K0 <= r_c within U (at U's vertices
    when they are listed, else over the bounding ball of :func:`max_over_set`), and for a ball U over
    ||u - u_c|| <= :func:`_ball_spread`."""
    offset = data.T @ u_c
    if data.vertices is not None:
        over_U = float(np.max(np.linalg.norm(data.vertices @ data.T.T - offset, axis=1)))
    else:
        over_U = max_over_set(data.problem.input_set, data.T, offset)
    spread, u_norm = data.t_K * r_c, float(np.linalg.norm(u_c))
    u_top = u_norm + data.k_K * r_c
    if isinstance(data.problem.input_set, Ball):
        radius = _ball_spread(data, cell)
        spread, u_top = min(spread, data.t_2 * radius), min(u_top, u_norm + radius)
    return min(spread, over_U), min(u_top, data.u_max)


def _ball_spread(data: _Data, cell: tuple[NDArray[np.float64], NDArray[np.float64]]) -> float:
    """max ||u(s) - u(s_c)|| over the cell for a ball U = {||u - u0|| <= R}: max ||s - s_c|| / (lambda_min(K0) +
    mu0), max ||s - s_c|| = max ||S (w - w_c)|| by :func:`_column_sum`.

    The KKT conditions K0 u + c + s + mu (u - u0) = 0 give ||v|| = ||(K0 + mu I)(u - u0)|| <= (lambda_max(K0)
    + mu) R with v = K0 u0 + c + s, so mu >= mu0 = max(0, min_cell ||v|| / R - lambda_max(K0)) on the whole
    cell; there u(s) also solves the VI of (K0 + mu0 I) u + c + s - mu0 u0 (multiplier mu - mu0 >= 0), which
    is strongly monotone with modulus lambda_min(K0) + mu0: ||u(s) - u(s')|| <= ||s - s'|| / (lambda_min + mu0).
    """
    center, half = cell
    ball = data.problem.input_set
    low, high = data.k0_range
    moved = _column_sum(data.S, half)  # max ||s - s_c|| over the cell
    v_min = float(np.linalg.norm(_sphere_residual(data, center))) - moved
    mu0 = max(0.0, v_min / ball.radius - high)
    return moved / (low + mu0)


def _cell(
    data: _Data,
    center: NDArray[np.float64],
    half: NDArray[np.float64],
    x_bound: float,
    duals: tuple[dict, dict],
    ceiling: float = math.inf,
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
    """(bound, u_c, the maximiser x of the dual, a bound of ||x||) of one cell of s (module notes).

    ``x_bound`` bounds ||x|| over the cell's fixed points (the parent's, or the global cap); ``duals`` =
    (the parent's dual multipliers, a dict receiving this cell's) as in :func:`_maximise`. A cell with one
    active set whose bound is not below ``ceiling`` (the parent's bound) also takes the enclosure's
    (:func:`_enclosed`): a vertex's map x = T u + z keeps A^-1 whole, where the enclosure's feedback
    correction may give the smaller bound (a 30-state swing network: children at 13.1 and 18.4 under a
    parent's 10.1, for as long as the search ran).
    """
    u_c = solve_vi(data.K0, data.c + data.S @ center, data.problem.input_set)
    r_c = _column_sum(data.spread_K, half)
    if _curvature_upper(data, u_c, center, r_c, half) < 0:
        return 0.0, u_c, data.T @ u_c, 0.0
    if isinstance(data.problem.input_set, Ball):
        *candidate, remainder, spread = _sphere_piece(data, center, half)
        sphere = _affine_piece(data, tuple(candidate), (center, half), x_bound, duals, u_c, remainder, spread)
        if spread == 0:
            return sphere
        return _tighter(u_c, sphere, _enclosed(data, u_c, r_c, (center, half), x_bound, duals, plain=False))
    candidates = _active_sets(data, u_c, center, half, r_c)
    if candidates is not None and len(candidates) == 1:
        piece = _affine_piece(data, candidates[0], (center, half), x_bound, duals, u_c)
        if piece[0] < ceiling:
            return piece
        return _tighter(u_c, piece, _enclosed(data, u_c, r_c, (center, half), x_bound, duals))
    ball = _enclosed(data, u_c, r_c, (center, half), x_bound, duals)
    if candidates is None:
        return ball
    if not candidates:
        return 0.0, u_c, data.T @ u_c, 0.0
    best, x_top = (-math.inf, u_c, data.T @ u_c, 0.0), 0.0
    for candidate in candidates:
        result = _affine_piece(data, candidate, (center, half), x_bound, duals, u_c)
        x_top = max(x_top, result[3])
        best = max(best, result, key=lambda item: item[0])
        if best[0] >= ball[0]:  # the enclosure's bound is the smaller one
            return ball
    return best[0], u_c, best[2], min(x_top, ball[3])


def _tighter(
    u_c: NDArray[np.float64], *results: tuple[float, NDArray[np.float64], NDArray[np.float64], float]
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
    """The cell's result from several bounds of the same fixed points (each (bound, _, x, bound of ||x||)): the
    smallest bound with its maximiser x, and the smallest bound of ||x||."""
    best = min(results, key=lambda item: item[0])
    return best[0], u_c, best[2], min(result[3] for result in results)


def _enclosed(
    data: _Data,
    u_c: NDArray[np.float64],
    r_c: float,
    cell: tuple,
    x_bound: float,
    duals: tuple[dict, dict],
    plain: bool = True,
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
    """The smaller :func:`_piece` bound of two enclosures of every fixed point of the cell, whatever its
    active set: x = T u_c + z up to D_c (C = I, :func:`_enclosure`), and the identity
    x = C_0 z + T u_c + T K0^-1 s_c + [T (u - u_c) + T K0^-1 (s - s_c)] with C_0 = I - T K0^-1 F (the map of
    no active face), whose bracket is -T ((I - P)(v) - (I - P)(v_c)) for the free minimiser v = -K0^-1 (c + s)
    and u = P(v) its K0-projection onto U: at most ||T K0^-1/2|| r_c (I - P is nonexpansive in the K0-norm)
    and at most D_c + max ||T K0^-1 (s - s_c)||. The second keeps the feedback's correction -T K0^-1 F z,
    which cancels the directions A^-1 amplifies and F sees (a ball U's cells on its sphere, stiff cascades).
    Without ``plain`` only the second (a ball U's cells, where :func:`_sphere_piece` takes the first's place: on
    six ball plants of 8-25 states the first decided 12 of 200 cells and no bound by more than 0.08 %, at a
    third of the time)."""
    spread, u_top = _enclosure(data, u_c, r_c, cell)
    center, half = cell
    pieces = []
    corrected = min(data.t_K * r_c, spread + _column_sum(data.feedback_S, half))
    x0 = data.T @ (u_c + data.inverse @ (data.S @ center))
    pieces.append(_piece(data, (_basis(data, (), -data.inverse), x0, corrected, u_top), cell, x_bound, duals))
    if plain:
        pieces.append(_piece(data, (_basis(data, ("ball",), None), data.T @ u_c, spread, u_top), cell, x_bound, duals))
    return _tighter(u_c, *pieces)


def _affine_piece(
    data: _Data,
    candidate: tuple,
    cell: tuple,
    x_bound: float,
    duals: tuple[dict, dict],
    u_c: NDArray[np.float64],
    remainder: float = 0.0,
    spread: float = 0.0,
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
    """:func:`_piece` for the active set ``candidate`` = (S, L_S, u_S(s_c)): x = (I + T L_S F) z + x0, up to
    ``spread`` when u = u_S + L_S (s - s_c) holds up to ``remainder`` (:func:`_sphere_piece`), else exactly."""
    key, L, u_S = candidate
    center, half = cell
    u_top = min(float(np.linalg.norm(u_S)) + _column_sum(L @ data.S, half) + remainder, data.u_max)
    cut = _curvature_cut(data, L, u_S, cell, remainder)
    basis, x0 = _basis(data, key, L), data.T @ (u_S - L @ (data.S @ center))
    result = _piece(data, (basis, x0, spread, u_top), cell, x_bound, duals, cut)
    return result[0], u_c, result[2], result[3]


def _curvature_cut(
    data: _Data,
    L: NDArray[np.float64],
    u_S: NDArray[np.float64],
    cell: tuple[NDArray[np.float64], NDArray[np.float64]],
    remainder: float = 0.0,
) -> tuple[NDArray[np.float64], float]:
    """sym K > 0's cut u^T (K0 u + s) > 0 (:func:`_curvature_upper`) on an affine piece, as the half-space
    g^T (w - w_c) <= beta of w that holds it.

    With u = u_S + M d + e (d = w - w_c, M = L S, ||e|| <= ``remainder``) and s = s_c + S d,
    u^T (K0 u + s) = q0 - g^T d + d^T Q d + rest, q0 = u_S^T (K0 u_S + s_c), g = -(M^T (2 K0 u_S + s_c) + S^T u_S),
    Q = M^T (K0 M + S); d^T Q d <= min(sum_ij |Q_ij| eps_i eps_j, max(lambda_max(sym Q), 0) ||eps||^2) on the box,
    and the remainder's terms are at most ||e|| (2 ||K0 u_lin|| + ||s||) + lambda_max(K0) ||e||^2 with u_lin =
    u_S + M d. A fixed point of the cell has u^T (K0 u + s) = u^T K u >= 0, so g^T d <= q0 + those maxima = beta.
    """
    center, half = cell
    S = data.S
    M = L @ S
    s_c = S @ center
    K0u = data.K0 @ u_S
    g = -(M.T @ (2 * K0u + s_c) + S.T @ u_S)
    Q = M.T @ (data.K0 @ M + S)
    Q = (Q + Q.T) / 2
    quadratic = min(float(half @ np.abs(Q) @ half), max(float(np.linalg.eigvalsh(Q)[-1]), 0.0) * float(half @ half))
    beta = float(u_S @ (K0u + s_c)) + quadratic
    if remainder > 0:
        linear = float(np.linalg.norm(K0u)) + _column_sum(data.K0 @ M, half)
        moved = float(np.linalg.norm(s_c)) + _column_sum(S, half)
        beta += remainder * (2 * linear + moved) + data.k0_range[1] * remainder**2
    return g, beta


def _piece(
    data: _Data,
    piece: tuple,
    cell: tuple[NDArray[np.float64], NDArray[np.float64]] | None,
    x_bound: float,
    duals: tuple,
    cut: tuple[NDArray[np.float64], float] | None = None,
) -> tuple[float, NDArray[np.float64], NDArray[np.float64], float]:
    """The bound of one affine piece x = C z + x0 (``piece`` = (basis, x0, spread D_c, U_c)) over the cell, within
    the ``cut`` of sym K > 0 when given (:func:`_curvature_cut`); ``cell`` None: no rows (a cell of u,
    :func:`jump_bound`)."""
    basis, x0, spread, u_top = piece
    rows = _cell_rows(cell, cut) if cell is not None else NO_ROWS
    if rows is None:
        return 0.0, x0, x0, 0.0
    a, b = data.a, data.b
    beta = a * spread + b * u_top
    x_top = x_bound + spread
    for _ in range(X_ROUNDS):
        x_top = min(x_top, _maximise(data, basis, x0, x0, (beta, x_top, a), rows, (*duals, "x"))[0])
    value, y = _maximise(data, basis, x0 - data.x_tilde, x0, (beta, x_top, a), rows, (*duals, "error"))
    if value > 0 and cell is not None:
        pinned = _pinned_bound(data, basis, x0 - data.x_tilde, x0, (beta, x_top, a), cell, (*duals, "error"), value)
        value = min(value, pinned)
    if value == -math.inf:  # no fixed point of the cell in this piece, whatever its spread
        return 0.0, x0, x0, 0.0
    z = np.linalg.solve(data.problem.plant.A, y)
    return value + spread, x0, basis.C @ z + x0, x_top + spread


#: The pinned bound (:func:`_pinned_bound`) is tried when its additive delta is below this share of the bound to beat.
PINNED_SHARE = 0.5


def _pinned_basis(data: _Data, basis: _Basis) -> tuple[_Basis, NDArray[np.float64]] | None:
    """(the SVD of G N as a basis without rows, G E^+) for :func:`_pinned_bound`, cached per piece; None when
    null(E) is trivial."""
    if basis.key not in data.pinned:
        N, pinverse, _ = data.pinning
        if N.shape[1] == 0:
            data.pinned[basis.key] = None
        else:
            G = basis.US.T @ basis.W.T
            U, sigma, Wt = np.linalg.svd(G @ N, full_matrices=False)
            sub = _Basis((basis.key, "pinned"), sigma**2, (U * sigma).T, np.zeros((sigma.shape[0], 0)), Wt.T, basis.C)
            data.pinned[basis.key] = (sub, G @ pinverse)
    return data.pinned[basis.key]


def _pinned_bound(
    data: _Data,
    basis: _Basis,
    q: NDArray[np.float64],
    x0: NDArray[np.float64],
    bounds: tuple[float, float, float],
    cell: tuple[NDArray[np.float64], NDArray[np.float64]],
    duals: tuple[dict, dict, str],
    above: float,
) -> float:
    """A second bound of max ||G y + q|| over the cell's fixed points (as :func:`_maximise`, -inf when it shows the
    piece empty), for small cells, where the box pins y's component E^+ w (w = E y) and the full dual must still
    take lambda above G's largest singular values in those directions.

    y = E^+ w + N t with t free and w in the box (E^+ w is orthogonal to null(E) = range(N)), so ||y||^2 =
    ||t||^2 + ||E^+ w||^2 >= ||t||^2 + pinned^2 (pinned: the larger of ||E^+ w_c|| - max ||E^+ (w - w_c)|| and
    min ||w|| / ||E|| over the box) and ||G y + v|| <= ||G N t + G E^+ w_c + v|| + delta, delta = max ||G E^+ (w -
    w_c)||: one quadratic constraint in t, whose dual (:func:`_dual_of` on the SVD of G N, no rows) bounds the
    maximum, plus delta. Skipped (inf) when delta reaches :data:`PINNED_SHARE` of ``above``, the bound to beat.
    """
    pinned_basis = _pinned_basis(data, basis)
    if pinned_basis is None:
        return math.inf
    sub, image = pinned_basis
    center, half = cell
    delta = _column_sum(image, half)
    if delta >= PINNED_SHARE * above:
        return math.inf
    _, pinverse, norm_E = data.pinning
    nearest = float(np.linalg.norm(_nearest_to_origin(center, half)))  # min ||w|| over the box
    pinned = max(float(np.linalg.norm(pinverse @ center)) - _column_sum(pinverse, half), nearest / norm_E, 0.0)
    shift = image @ center
    value, _ = _solve_forms(sub, q + shift, x0 + shift, bounds, NO_ROWS, (delta, pinned), duals)
    return _root(value) + delta


def _nearest_to_origin(center: NDArray[np.float64], half: NDArray[np.float64]) -> NDArray[np.float64]:
    """|w| at the point of the box |w - center| <= half nearest the origin, coordinate by coordinate."""
    return np.maximum(np.abs(center) - half, 0.0)


def _curvature_upper(
    data: _Data, u_c: NDArray[np.float64], center: NDArray[np.float64], r_c: float, half: NDArray[np.float64]
) -> float:
    """An upper bound of u^T (K0 u + s) over the cell (u = u_c + delta, ||delta||_K0 <= r_c, s in the box).

    sym K > 0 needs u^T K u = u^T (K0 u + s) > 0, so a cell where this bound is negative holds no
    admissible fixed point; |delta^T y| <= r_c ||y||_K0^-1 bounds every cross term (||s - s_c||_K0^-1 <= r_c too).
    """
    K0u, s_c = data.K0 @ u_c, data.S @ center
    dual_norm = float(np.linalg.norm(data.root_inverse @ s_c))
    return (
        float(u_c @ K0u + u_c @ s_c)
        + r_c * (2 * math.sqrt(max(float(u_c @ K0u), 0.0)) + r_c + dual_norm + r_c)
        + float(np.abs(data.S.T @ u_c) @ half)
    )


def _root_half_widths(data: _Data) -> NDArray[np.float64]:
    """|w_i| over every fixed point: w = S^+ F A^-1 (A z), ||z|| <= Z0, ||A z|| <= a (x_max + Z0) + b u_max."""
    plant = data.problem.plant
    a, b = data.a, data.b
    x_max = max_over_set(data.problem.input_set, data.T, np.zeros(plant.n))
    z_max = (a * x_max + b * data.u_max) / (data.sigma - a)
    image = a * (x_max + z_max) + b * data.u_max
    F_w = data.S_left @ data.F
    through_A = np.linalg.norm(np.linalg.solve(plant.A.T, F_w.T), axis=0) * image
    return np.minimum(through_A, data.gains * z_max)


def _split_axis(
    data: _Data, center: NDArray[np.float64], half: NDArray[np.float64], weights: NDArray[np.float64]
) -> int:
    """The coordinate of w along which a cell is halved: the widest, weighted by how far it moves u per unit of
    w_i (``weights``, :meth:`BranchAndBound.weights`); for a ball U's cell that straddles the sphere (mu_lo = 0 <
    mu_hi, :func:`_multiplier_range`), the one along which phi_c moves most, eps_i |n^T W S e_i| (mu at the
    range's middle): the sphere's normal, so the children's multiplier ranges, which size the remainder of
    :func:`_sphere_piece`, shrink."""
    ball = data.problem.input_set
    if isinstance(ball, Ball):
        low, high = _multiplier_range(data, center, half)
        if low == 0 < high:
            W = _shifted_inverse(data, high / 2)
            a = W @ _sphere_residual(data, center)
            return int(np.argmax(np.abs((a / max(float(np.linalg.norm(a)), 1e-300)) @ W @ data.S) * half))
    return int(np.argmax(half * weights))


class BranchAndBound:
    """The best-first branch-and-bound over s = F z (module notes), resumable: :meth:`run` splits cells until the
    bound is at most a target, a cell budget is spent or the bound stalls; :attr:`value` is the bound.

    Raises
    ------
    SolverError
        If a < sigma_min(A) fails (no bound) or a VI solve fails.
    """

    def __init__(self, problem: FOProblem, a: float, b: float) -> None:
        self.data = _data(problem, a, b)
        half = _root_half_widths(self.data)
        self.root_half = half
        self.moves = np.linalg.norm(self.data.spread_K, axis=0), np.linalg.norm(self.data.inverse @ self.data.S, axis=0)
        center = np.zeros_like(half)
        solved: dict = {}
        bound, u_c, x_c, x_bound = _cell(self.data, center, half, self.data.x_cap, ({}, solved))
        self.heap = [(-bound, 0, center, half, u_c, x_c, x_bound, solved)]
        self.history = [bound]  # the bound after each cell

    def weights(self, half: NDArray[np.float64]) -> NDArray[np.float64]:
        """How far u moves per unit of each w_i, in the K0-norm at even depths of the cell (``half``) and in the
        Euclidean norm at odd ones. Either alone leaves axes unsplit that matter: the K0-norm keeps splitting a
        stiff direction of K0 along which u barely moves (4,000 wide on a 20-state block cascade, whose bound
        then stays at 2.8 times the error), the Euclidean norm ends 45 % above it on a random 30-state plant
        after 200 cells."""
        widths = half > 0
        depth = int(round(float(np.sum(np.log2(self.root_half[widths] / half[widths])))))
        return self.moves[depth % 2]

    @property
    def cells(self) -> int:
        """Cells evaluated so far."""
        return len(self.history)

    @property
    def value(self) -> float:
        """The bound: the largest over the leaves."""
        return -self.heap[0][0]

    def stalled(self) -> bool:
        """Whether the last :data:`STALL_CELLS` cells lowered the bound by less than :data:`STALL_FRACTION`."""
        return self.cells > STALL_CELLS and self.value >= (1 - STALL_FRACTION) * self.history[-1 - STALL_CELLS]

    def run(self, target: float = 0.0, budget: int = CELL_BUDGET, stall: bool = True) -> MeasuredBound:
        """Split the cell with the largest bound in two, along the coordinate that moves u most, until the
        bound is at most ``target``, ``budget`` cells are spent in all or, with ``stall``, the bound stalls
        (:meth:`stalled`; a plateau can last more than its 50 cells before the bound drops)."""
        data = self.data
        while self.cells < budget and self.value > target and not (stall and self.stalled()):
            parent, _, center, half, _, _, x_bound, starts = heapq.heappop(self.heap)
            axis = _split_axis(data, center, half, self.weights(half))
            for sign in (-1.0, 1.0):
                child_half = half.copy()
                child_half[axis] /= 2
                child_center = center.copy()
                child_center[axis] += sign * child_half[axis]
                solved: dict = {}
                bound, u_c, x_c, child_x = _cell(data, child_center, child_half, x_bound, (starts, solved), -parent)
                bound = min(bound, -parent)  # the parent's bound covers the child's cell
                entry = (-bound, self.cells, child_center, child_half, u_c, x_c, min(child_x, x_bound))
                heapq.heappush(self.heap, (*entry, {**starts, **solved}))
                self.history.append(self.value)
        top = self.heap[0]
        return MeasuredBound(self.value, self.cells, top[4], top[5])


def jump_data(problem: FOProblem, a: float, b: float) -> _Data:
    """The plant quantities of a pre/post-jump bound for :func:`jump_bound`.

    Raises
    ------
    SolverError
        If a < sigma_min(A) fails (no bound).
    """
    return _data(problem, a, b, jump=True)


def jump_bound(
    data: _Data, x0: NDArray[np.float64], spread: float, u_top: float, x_bound: float, duals: tuple[dict, dict]
) -> tuple[float, NDArray[np.float64], float]:
    """(bound, its maximiser x, a bound of ||x||) of max ||T u + z - x_tilde|| over the u with ||T u - x0|| <=
    ``spread`` and ||u|| <= ``u_top`` and the z with ||A z|| <= a ||x|| + b ||u||, ||x|| <= ``x_bound``: the
    pre/post-jump piece's dual bound (module notes; ``data`` from :func:`jump_data`, ``duals`` as in
    :func:`_maximise`)."""
    value, _, x, x_top = _piece(data, (_basis(data, ("ball",), None), x0, spread, u_top), None, x_bound, duals)
    return value, x, x_top


def measured_upper_bound(
    problem: FOProblem, a: float, b: float, target: float = 0.0, budget: int = CELL_BUDGET
) -> MeasuredBound:
    """The branch-and-bound bound of the worst ``measured`` error (module notes, :class:`BranchAndBound`),
    floating point, stopped at ``target``, after ``budget`` cells or when it stalls.

    Raises
    ------
    SolverError
        If a < sigma_min(A) fails (no bound) or a VI solve fails.
    """
    return BranchAndBound(problem, a, b).run(target, budget)
