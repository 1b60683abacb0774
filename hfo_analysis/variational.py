"""The variational inequality VI(K u + c, U) of a loop's fixed point u = Pi_U[u - t (K u + c)].

Its solution is unique when sym K > 0; it is found exactly by the KKT conditions on the active set of
Lemke's method, else on every active set (boxes and polytopes with few faces), by a scalar root in the
multiplier (balls), else by the projected iteration, a contraction.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from .errors import ProblemError, SolverError
from .lti import projected_fixed_point
from .sets import Ball, Box, InputSet, Polytope

__all__ = [
    "ENUMERATION_FACES",
    "ball_fixed_point",
    "enumerated_fixed_point",
    "exact_fixed_point",
    "extreme_points",
    "independent_face_sets",
    "lemke_fixed_point",
    "max_over_set",
    "polytope_faces",
    "solve_vi",
]

#: Largest number of polytope faces for which the fixed point is found by active-set enumeration.
ENUMERATION_FACES = 24


def polytope_faces(input_set: InputSet) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """(G, h) of a polytope or a box, else None."""
    if isinstance(input_set, Box):
        m = input_set.dim
        return np.vstack([np.eye(m), -np.eye(m)]), np.concatenate([input_set.upper, -input_set.lower])
    if isinstance(input_set, Polytope):
        return input_set.G, input_set.h
    return None


def _kkt_point(
    K: NDArray[np.float64], c: NDArray[np.float64], G: NDArray[np.float64], h: NDArray[np.float64], active: tuple
) -> tuple[NDArray[np.float64], NDArray[np.float64], float, float] | None:
    """(u, multipliers, relative primal and dual violations) of the VI's KKT system K u + c + G_S^T lambda = 0,
    G_S u = h_S on the faces S = ``active``; None if the system is singular."""
    m, size = K.shape[0], len(active)
    Ga = G[list(active)]
    system = np.zeros((m + size, m + size))
    system[:m, :m], system[:m, m:], system[m:, :m] = K, Ga.T, Ga
    try:
        solution = np.linalg.solve(system, np.concatenate([-c, h[list(active)]]))
    except np.linalg.LinAlgError:
        return None
    u, multipliers = solution[:m], solution[m:]
    primal = float(np.max(G @ u - h, initial=0.0)) / (1 + float(np.max(np.abs(h))))
    gradient_scale = 1 + float(np.linalg.norm(K, 2)) * (1 + float(np.linalg.norm(c)))
    return u, multipliers, primal, float(np.max(-multipliers, initial=0.0)) / gradient_scale


def _kkt_holds(multipliers: NDArray[np.float64], primal: float) -> bool:
    """The KKT test: every face satisfied and no negative multiplier, to tight tolerances."""
    return primal <= 1e-9 and bool(np.all(multipliers >= -1e-12 * (1 + np.abs(multipliers).max(initial=0))))


def enumerated_fixed_point(
    K: NDArray[np.float64],
    c: NDArray[np.float64],
    G: NDArray[np.float64],
    h: NDArray[np.float64],
    project: Callable[[NDArray[np.float64]], NDArray[np.float64]],
) -> NDArray[np.float64] | None:
    """The solution of the VI (K u + c, {G u <= h}) by its KKT conditions on every active set of at
    most m independent faces (unique when sym K > 0); None if no active set satisfies them.

    The first active set passing the KKT test with tight tolerances is returned. Failing that (an
    ill-conditioned K blurs the signs, and the saddle-point solve leaves u off its faces by cond(K) eps), the
    sets whose relative violations are below :data:`NEAR_VIOLATION` are solved again by the null-space method
    (u on its faces to rounding, :func:`_null_space_point`), in increasing order of violation, and the first
    whose point, projected onto U (``project`` = Pi_U), is a fixed point of
    u -> Pi_U[u - (K u + c) / ||K||] to 1e-9 + cond(K) eps (the accuracy K allows; at most
    :data:`NEAR_VIOLATION`) is returned.
    """
    near: list[tuple[float, int, tuple[int, ...]]] = []
    for active in independent_face_sets(G, K.shape[0]):
        found = _kkt_point(K, c, G, h, active)
        if found is None:
            continue
        u, multipliers, primal, dual = found
        if _kkt_holds(multipliers, primal):
            return u
        if max(primal, dual) <= NEAR_VIOLATION:
            near.append((max(primal, dual), len(near), active))
    tolerance = min(1e-9 + float(np.linalg.cond(K)) * np.finfo(float).eps, NEAR_VIOLATION) if near else 0.0
    for _, _, active in sorted(near):
        u = project(_null_space_point(K, c, G[list(active)], h[list(active)]))
        residual = float(np.linalg.norm(u - project(u - (K @ u + c) / float(np.linalg.norm(K, 2)))))
        if residual <= tolerance * (1 + float(np.linalg.norm(u))):
            return u
    return None


#: Pivots of Lemke's method (:func:`_lemke`) per face before it gives up.
LEMKE_PIVOTS = 10

#: Largest number of polytope faces for which :func:`exact_fixed_point` tries Lemke's method (a pivot costs
#: O(faces^2)).
LEMKE_FACES = 200


def _lemke(M: NDArray[np.float64], q: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """A solution lambda of the LCP lambda >= 0, w = M lambda + q >= 0, lambda^T w = 0 by Lemke's complementary
    pivoting (covering vector 1; it ends at a solution for a positive semidefinite M whenever the LCP is
    feasible), or None on a ray or after :data:`LEMKE_PIVOTS` pivots per row."""
    count = q.shape[0]
    if np.all(q >= 0):
        return np.zeros(count)
    # tableau rows: w - M lambda - z0 1 = q; columns: w (count), lambda (count), z0
    tableau = np.hstack([np.eye(count), -M, -np.ones((count, 1)), q[:, None]])
    basis = list(range(count))
    entering, row = 2 * count, int(np.argmin(q))
    for _ in range(LEMKE_PIVOTS * count):
        tableau[row] /= tableau[row, entering]
        others = np.arange(count) != row
        tableau[others] -= np.outer(tableau[others, entering], tableau[row])
        leaving, basis[row] = basis[row], entering
        if leaving == 2 * count:  # z0 left the basis: a complementary solution
            solution = np.zeros(2 * count + 1)
            solution[basis] = tableau[:, -1]
            return np.maximum(solution[count : 2 * count], 0.0)
        entering = leaving + count if leaving < count else leaving - count  # the complement enters
        column = tableau[:, entering]
        rows = np.flatnonzero(column > 1e-12)
        if rows.size == 0:
            return None  # a ray
        ratios = tableau[rows, -1] / column[rows]
        row = int(rows[np.argmin(ratios)])
    return None


def lemke_fixed_point(
    K: NDArray[np.float64], c: NDArray[np.float64], G: NDArray[np.float64], h: NDArray[np.float64]
) -> NDArray[np.float64] | None:
    """The solution of the VI (K u + c, {G u <= h}) from the active set of Lemke's method (:func:`_lemke`) on
    its KKT conditions' LCP in the multipliers (u = -K^-1 (c + G^T lambda): M = G K^-1 G^T, q = h + G K^-1 c,
    monotone when sym K > 0), solved again on that set (at most m independent faces) and kept when it passes
    the KKT test of :func:`enumerated_fixed_point`; None otherwise. A few dozen pivots, whatever the number of
    faces, where the enumeration may take thousands of KKT solves (16 faces and 5 inputs: 6885 sets)."""
    try:
        inverse_c, inverse_G = np.linalg.solve(K, c), np.linalg.solve(K, G.T)
    except np.linalg.LinAlgError:
        return None
    multipliers = _lemke(G @ inverse_G, h + G @ inverse_c)
    if multipliers is None:
        return None
    active = tuple(np.flatnonzero(multipliers > 1e-12 * (1 + float(np.max(multipliers)))).tolist())
    if len(active) > K.shape[0] or (active and np.linalg.matrix_rank(G[list(active)]) < len(active)):
        return None
    found = _kkt_point(K, c, G, h, active)
    if found is None or not _kkt_holds(found[1], found[2]):
        return None
    return found[0]


def independent_face_sets(G: NDArray[np.float64], largest: int) -> tuple[tuple[int, ...], ...]:
    """The sets of at most ``largest`` linearly independent rows of G, by size (the empty set first): the only
    active sets a KKT solve may take. A set of dependent faces (u_i <= 1 with -u_i <= 1, say) has a singular
    KKT matrix, whose LU solution is rounding noise that can pass the KKT test. Cached per G."""
    faces = np.ascontiguousarray(G, dtype=float)
    return _independent_sets(faces.tobytes(), faces.shape, min(largest, faces.shape[0]))


@functools.lru_cache(maxsize=64)
def _independent_sets(rows: bytes, shape: tuple[int, int], largest: int) -> tuple[tuple[int, ...], ...]:
    """:func:`independent_face_sets` of G given by its bytes ``rows`` (the cache key)."""
    G = np.frombuffer(rows).reshape(shape)
    return tuple(
        S
        for size in range(largest + 1)
        for S in itertools.combinations(range(shape[0]), size)
        if not S or np.linalg.matrix_rank(G[list(S)]) == size
    )


#: Relative KKT violation below which an active set is solved again by the null-space method.
NEAR_VIOLATION = 1e-6


def _null_space_point(
    K: NDArray[np.float64], c: NDArray[np.float64], G_a: NDArray[np.float64], h_a: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The stationary point of the VI's KKT system on the faces G_a u = h_a (independent rows) by the
    null-space method: u = u_p + N w with G_a u_p = h_a (the SVD's least-norm point), N an orthonormal basis
    of null(G_a) and (N^T K N) w = -N^T (c + K u_p)."""
    size = G_a.shape[0]
    if size == 0:
        return np.linalg.solve(K, -c)
    left, singular, right = np.linalg.svd(G_a)
    particular = right[:size].T @ ((left.T @ h_a) / singular)
    N = right[size:].T
    if N.shape[1] == 0:
        return particular
    return particular + N @ np.linalg.solve(N.T @ K @ N, -N.T @ (c + K @ particular))


def ball_fixed_point(K: NDArray[np.float64], c: NDArray[np.float64], ball: Ball) -> NDArray[np.float64] | None:
    """The solution of the VI (K u + c, ball) by its KKT conditions: u = -K^-1 c if it lies in the ball, else
    u = c0 + w(mu) with (K + mu I) w = -(c + K c0) and ||w(mu)|| = R, the one root mu > 0 (unique when
    sym K > 0; bracketed by mu <= ||K|| + ||c + K c0|| / R, found by Brent's method to the accuracy that
    lambda_min(sym K) asks for). None if not found."""
    inside = -np.linalg.solve(K, c)
    if ball.contains(inside, tol=0.0):
        return inside
    residual, eye = c + K @ ball.center, np.eye(K.shape[0])
    if ball.radius == 0:
        return ball.center.copy()

    def gap(mu: float) -> float:
        return float(np.linalg.norm(np.linalg.solve(K + mu * eye, residual))) - ball.radius

    high = float(np.linalg.norm(K, 2)) + float(np.linalg.norm(residual)) / ball.radius
    # u moves with mu at the rate ||u - c0|| / (lambda_min(sym K) + mu): mu to that scale, not ||K||'s
    floor = float(np.linalg.eigvalsh((K + K.T) / 2)[0])
    try:
        mu = brentq(gap, 0.0, high, xtol=1e-15 * max(floor, 1e-300), rtol=4 * np.finfo(float).eps)
    except (ValueError, RuntimeError):  # no sign change, or Brent's method out of iterations
        return None
    return ball.center - np.linalg.solve(K + mu * eye, residual)


def exact_fixed_point(
    K: NDArray[np.float64], c: NDArray[np.float64], input_set: InputSet, max_sets: int | None = None
) -> NDArray[np.float64] | None:
    """The solution of the VI (K u + c, U) from its KKT conditions, without iterating: for a polytope (or box)
    Lemke's active set (:func:`lemke_fixed_point`, at most :data:`LEMKE_FACES` faces), else active-set
    enumeration with at most :data:`ENUMERATION_FACES` faces (and at most ``max_sets`` active sets of at most
    m faces, if given); the multiplier root for a ball (accurate however ill-conditioned K is, unlike the
    projected iteration); None otherwise or if not found."""
    faces = polytope_faces(input_set)
    count = faces[0].shape[0] if faces is not None else 0
    sets = sum(math.comb(count, size) for size in range(min(K.shape[0], count) + 1))
    if faces is not None:
        u = lemke_fixed_point(K, c, *faces) if count <= LEMKE_FACES else None
        if u is None and count <= ENUMERATION_FACES and (max_sets is None or sets <= max_sets):
            u = enumerated_fixed_point(K, c, *faces, input_set.project)
        if u is not None:
            return u
    if isinstance(input_set, Ball):
        return ball_fixed_point(K, c, input_set)
    return None


def solve_vi(
    K: NDArray[np.float64], c: NDArray[np.float64], input_set: InputSet, max_iter: int = 200000
) -> NDArray[np.float64]:
    """The solution of the VI (K u + c, U): u = Pi_U[u - t (K u + c)], unique when sym K > 0.

    The KKT conditions are solved exactly where :func:`exact_fixed_point` can (a polytope or box on Lemke's
    active set or, with at most :data:`ENUMERATION_FACES` faces, on each active set; a ball by a scalar root in
    the multiplier, :func:`ball_fixed_point`); otherwise the projected iteration with
    t = lambda_min(sym K) / ||K||^2, a contraction, is run.

    Raises
    ------
    SolverError
        If sym K is not positive definite (no unique solution guaranteed) or no convergence.
    """
    smallest = float(np.linalg.eigvalsh((K + K.T) / 2)[0])
    if smallest <= 0:
        raise SolverError("perturbed fixed point: Qu + H^T Qy H_s is not positive definite; no unique fixed point")
    u = exact_fixed_point(K, c, input_set)
    if u is not None:
        return u
    return projected_fixed_point(K, c, input_set.project, "perturbed fixed point", "Qu + H^T Qy H_s", max_iter)


def extreme_points(input_set: InputSet) -> NDArray[np.float64] | None:
    """The vertices of a box or polytope when they can be listed (a convex function's max over U is at one)."""
    if isinstance(input_set, Ball):
        return None
    try:
        return input_set.vertices()
    except ProblemError:
        return None


def max_over_set(input_set: InputSet, T: NDArray[np.float64], offset: NDArray[np.float64]) -> float:
    """max ||T u - offset|| over U: at a vertex (box, polytope), ||T c - offset|| + R ||T|| on a ball, else
    ||T c - offset|| + ||T|| max ||u - c|| over U's bounding box (c its centre)."""
    vertices = extreme_points(input_set)
    if vertices is not None:
        return float(np.max(np.linalg.norm(vertices @ T.T - offset, axis=1)))
    if isinstance(input_set, Ball):
        center, radius = input_set.center, input_set.radius
    else:
        box = input_set.bounding_box()
        center, radius = (box.lower + box.upper) / 2, float(np.linalg.norm(box.upper - box.lower)) / 2
    return float(np.linalg.norm(T @ center - offset)) + float(np.linalg.norm(T, 2)) * radius
