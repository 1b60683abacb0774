"""The ingredients of the worst-case error's norm-bounded upper bound (Section V-B), in floating point and certified.

The norm-bounded analysis of :func:`hfo_analysis.worstcase.error_upper_bound` combines a handful of norms of
matrices built from (A, B, Psi, Qu, Qy, d, yhat, U) (:class:`Ingredients`; the combination is monotone: larger
norms and a smaller sigma_min(A) give a larger bound). :func:`float_ingredients` computes them in floating point
(an estimate); :func:`certified_ingredients` bounds each rigorously, so that the combination evaluated in
exact rationals and rounded up is a certified upper bound:

- H = -Psi A^-1 B, K0 = Qu + H^T Qy H, c = H^T Qy (d - yhat) and T = A^-1 B are enclosed in ball arithmetic
  (python-flint's ``arb_mat``, from the exact binary floats of the data);
- sigma_min(A) >= 1 / ||A^-1|| with a verified bound of the enclosed inverse's norm;
- ||K0^-1/2 F||^2 = lambda_max(K0^-1 F F^T) and ||T K0^-1/2||^2 = lambda_max(K0^-1 T^T T) are bounded by
  a t with t K0 - S > 0 verified (:func:`~hfo_analysis.certify.generalized_eigenvalue_upper`): no square
  root of K0 is formed;
- the face projectors P_S are ball matrices, their products' norms verified;
- the optimum u_tilde (a strongly convex QP over U) is enclosed by the exact KKT conditions on the active set
  of the computed optimum (a ball solve of the KKT system, the multipliers' signs and the inactive faces
  verified on the enclosure; for a ball U, the multiplier is bracketed by the monotone ||u(mu) - c||), or,
  if that fails, only known to lie in U (the caps max over U replace its norms);
- maxima over U are taken at the exact vertices (box, or a polytope's exact rational vertices) or in closed
  form (ball: ||T c|| + R ||T||).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from fractions import Fraction

import flint
import numpy as np
from numpy.typing import NDArray

from .certify import (
    ARB_PRECISION,
    arb_eigenvalue_lower,
    arb_matrix,
    arb_norm_upper,
    arb_split,
    arb_upper,
    as_fmpq_mat,
    float_down,
    float_up,
    generalized_eigenvalue_upper,
    sqrt_upper,
)
from .lti import steady_state
from .model import Sampling
from .problem import FOProblem
from .sets import Ball, Box, InputSet, Polytope
from .variational import max_over_set, polytope_faces

__all__ = [
    "ACTIVE_SET_LIMIT",
    "Certified",
    "Ingredients",
    "face_systems",
    "float_ingredients",
    "certified_ingredients",
    "certified_single_input_bound",
]

#: Largest number of active sets whose face projectors the upper bound enumerates.
ACTIVE_SET_LIMIT = 4096

#: A face is taken as active at the computed optimum when its slack is below this (relative to the scale
#: 1 + |h_j| + ||G_j|| ||u||); the exact KKT check on the enclosure decides whether the guess is right.
ACTIVE_TOLERANCE = 1e-9

#: Relative half-widths tried for the bracket of a ball's multiplier around its float estimate.
MULTIPLIER_WIDTHS = (1e-10, 1e-7, 1e-4)


@dataclass(frozen=True)
class Ingredients:
    """The numbers the norm-bounded analysis combines (:func:`hfo_analysis.worstcase._combine`).

    ``e`` is the gradient's perturbation: H_hat u (pre/post-jump) or z = x - x_u (measured, through Psi).
    Certified ingredients are floats bounding the true quantities (``sigma`` from below, the rest from above).
    """

    sigma: float  # sigma_min(A)
    x_norm: float  # ||x_tilde||
    u_norm: float  # ||u_tilde||
    u_max: float  # max ||u|| over U
    x_max: float  # max ||A^-1 B u|| over U
    d_max: float  # max ||A^-1 B (u - u_tilde)|| over U
    du_per_e: float  # ||u - u_tilde|| <= du_per_e ||e||
    dx_per_e: float  # ||A^-1 B (u - u_tilde)|| <= dx_per_e ||e||
    feedback: float  # measured: ||x - x_tilde|| <= feedback ||s|| / (1 - a / sigma) (inf when not available)

    def exact(self) -> Ingredients:
        """The same numbers as exact rationals (``inf`` kept), for an exactly evaluated combination."""
        values = {name: Fraction(value) if math.isfinite(value) else value for name, value in vars(self).items()}
        return Ingredients(**values)


def face_systems(input_set: InputSet) -> list[NDArray[np.float64]] | None:
    """The rows G_S of every active set whose K0-orthogonal projector the bound enumerates.

    For a polyhedral U the K0-projection is piecewise affine with Jacobians P_S = I - K0^-1 G_S^T
    (G_S K0^-1 G_S^T)^-1 G_S, so Pi(w1) - Pi(w2) = (sum_S theta_S P_S)(w1 - w2), a convex combination (mean
    value theorem along the segment). Box: one per set of fixed coordinates (G = I); polytope: one per set of
    at most m faces with exactly independent rows (the empty set gives P = I). None for a ball or above
    :data:`ACTIVE_SET_LIMIT` sets.
    """
    faces = polytope_faces(input_set)
    if faces is None:
        return None
    G = faces[0] if not isinstance(input_set, Box) else np.eye(input_set.dim)
    m = G.shape[1]
    if sum(math.comb(G.shape[0], size) for size in range(m + 1)) > ACTIVE_SET_LIMIT:
        return None
    systems = []
    for size in range(m + 1):
        for active in itertools.combinations(range(G.shape[0]), size):
            G_s = G[list(active)]
            if size and as_fmpq_mat(G_s).rank() < size:
                continue
            systems.append(G_s)
    return systems


# -- floating point ---------------------------------------------------------------------------------


def _float_projectors(input_set: InputSet, K0: NDArray[np.float64]) -> list[NDArray[np.float64]] | None:
    systems = face_systems(input_set)
    if systems is None:
        return None
    inverse, m = np.linalg.inv(K0), K0.shape[0]
    projectors = []
    for G_s in systems:
        if not G_s.shape[0]:
            projectors.append(np.eye(m))
            continue
        try:  # independent faces whose Gram matrix is singular in floating point: no estimate of that P_S
            projectors.append(np.eye(m) - inverse @ G_s.T @ np.linalg.solve(G_s @ inverse @ G_s.T, G_s))
        except np.linalg.LinAlgError:
            continue
    return projectors


def float_ingredients(problem: FOProblem, sampling: Sampling) -> Ingredients:
    """The ingredients in floating point (an estimate; K0^-1/2 from an eigendecomposition)."""
    plant, objective = problem.plant, problem.objective
    H = problem.H
    T = -steady_state(plant.A, plant.B)
    K0 = objective.Qu + H.T @ objective.Qy @ H
    K0 = (K0 + K0.T) / 2
    eigenvalues, vectors = np.linalg.eigh(K0)
    root_inverse = vectors @ np.diag(eigenvalues**-0.5) @ vectors.T
    feed = H.T @ objective.Qy @ (plant.Psi if sampling is Sampling.MEASURED else np.eye(plant.p))
    coupling = float(np.linalg.norm(root_inverse @ feed, 2))  # ||u - u_tilde||_K0 <= coupling ||e||
    du, dx, feedback = (
        float(eigenvalues[0] ** -0.5) * coupling,
        float(np.linalg.norm(T @ root_inverse, 2)) * coupling,
        math.inf,
    )
    projectors = _float_projectors(problem.input_set, K0)
    if projectors is not None:
        # u - u_tilde = -J K0^-1 feed e with J in the convex hull of the P_S: norms are convex in J
        response = np.linalg.solve(K0, feed)
        du = min(du, max(float(np.linalg.norm(P @ response, 2)) for P in projectors))
        dx = min(dx, max(float(np.linalg.norm(T @ P @ response, 2)) for P in projectors))
        if sampling is Sampling.MEASURED:
            # x - x_tilde = z - T (u - u_tilde) = (I + T J K0^-1 feed) z and z = -(A + A_hat)^-1 s with
            # ||s|| <= a ||x_u|| + b ||u||: ||(I + T J K0^-1 feed) A^-1|| ||s|| / (1 - a / sigma) bounds it
            inverse = np.linalg.inv(plant.A)
            feedback = max(float(np.linalg.norm(inverse + T @ (P @ (response @ inverse)), 2)) for P in projectors)
    x_tilde, u_tilde = problem.optimum.x, problem.optimum.u
    return Ingredients(
        sigma=float(np.linalg.svd(plant.A, compute_uv=False)[-1]),
        x_norm=float(np.linalg.norm(x_tilde)),
        u_norm=float(np.linalg.norm(u_tilde)),
        u_max=max_over_set(problem.input_set, np.eye(plant.m), np.zeros(plant.m)),
        x_max=max_over_set(problem.input_set, T, np.zeros(plant.n)),
        d_max=max_over_set(problem.input_set, T, T @ u_tilde),
        du_per_e=du,
        dx_per_e=dx,
        feedback=feedback,
    )


# -- certified ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Enclosed:
    """Ball matrices of the problem data's derived quantities (true values inside)."""

    inverse: flint.arb_mat  # A^-1
    T: flint.arb_mat  # A^-1 B
    K0: flint.arb_mat  # Qu + H^T Qy H
    c: flint.arb_mat  # H^T Qy (d - yhat)
    feed: flint.arb_mat  # H^T Qy (Psi with the measured sampling)


def _enclose(problem: FOProblem, sampling: Sampling) -> _Enclosed | None:
    plant, objective = problem.plant, problem.objective
    A = arb_matrix(plant.A)
    try:
        inverse, T = A.inv(), A.solve(arb_matrix(plant.B))
    except ZeroDivisionError:
        return None
    H = -(arb_matrix(plant.Psi) * T)
    weighted = H.transpose() * arb_matrix(objective.Qy)
    return _Enclosed(
        inverse=inverse,
        T=T,
        K0=arb_matrix(objective.Qu) + weighted * H,
        c=weighted * (arb_matrix(plant.d) - arb_matrix(objective.yhat)),
        feed=weighted * arb_matrix(plant.Psi) if sampling is Sampling.MEASURED else weighted,
    )


def _kkt_system(
    K0: flint.arb_mat, c: flint.arb_mat, G_s: NDArray[np.float64], h_s: NDArray[np.float64]
) -> tuple[flint.arb_mat, flint.arb_mat]:
    """[[K0, G_S^T], [G_S, 0]] and [-c; h_S] as ball matrices."""
    m, k = K0.nrows(), G_s.shape[0]
    rows = [[K0[i, j] for j in range(m)] + [flint.arb(G_s[r, i]) for r in range(k)] for i in range(m)]
    rows += [[flint.arb(G_s[r, j]) for j in range(m)] + [flint.arb(0)] * k for r in range(k)]
    rhs = [[-c[i, 0]] for i in range(m)] + [[flint.arb(h_s[r])] for r in range(k)]
    return flint.arb_mat(rows), flint.arb_mat(rhs)


def _active_set_optimum(
    G: NDArray[np.float64], h: NDArray[np.float64], K0: flint.arb_mat, c: flint.arb_mat, u_hat: NDArray[np.float64]
) -> flint.arb_mat | None:
    """A ball vector holding the optimum of 1/2 u^T K0 u + c^T u over {G u <= h} (K0 > 0), or None.

    The faces active at the float optimum u_hat name S; the KKT system K0 u + G_S^T lambda = -c, G_S u = h_S
    is solved in ball arithmetic. If every multiplier is verified >= 0 and every other face G_j u <= h_j on the
    enclosure, the system's exact solution satisfies the KKT conditions, so it is the (unique) optimum.
    """
    m = G.shape[1]
    slack = h - G @ u_hat
    scale = 1 + np.abs(h) + np.linalg.norm(G, axis=1) * float(np.linalg.norm(u_hat))
    active = [int(j) for j in np.flatnonzero(slack <= ACTIVE_TOLERANCE * scale)]
    if len(active) > m:
        return None
    system, rhs = _kkt_system(K0, c, G[active], h[active])
    solution = system.solve(rhs)  # ZeroDivisionError when not verified invertible (the caller's None)
    if not all(solution[m + r, 0] >= 0 for r in range(len(active))):
        return None
    u = flint.arb_mat([[solution[i, 0]] for i in range(m)])
    values = arb_matrix(G) * u
    return u if all(values[j, 0] <= h[j] for j in range(G.shape[0]) if j not in active) else None


def _squared_norm(v: flint.arb_mat) -> flint.arb:
    return sum((v[i, 0] ** 2 for i in range(v.nrows())), flint.arb(0))


def _ball_optimum(ball: Ball, K0: flint.arb_mat, c: flint.arb_mat, u_hat: NDArray[np.float64]) -> flint.arb_mat | None:
    """A ball vector holding the optimum over {||u - c0|| <= R} (K0 symmetric > 0), or None.

    Inside: -K0^-1 c, if verified inside. Otherwise u = c0 + w(mu), (K0 + mu I) w = -(c + K0 c0), at the root
    mu > 0 of ||w(mu)|| = R; ||w(mu)||^2 = r^T (K0 + mu I)^-2 r decreases in mu, so a bracket [lo, hi] with
    ||w(lo)|| > R > ||w(hi)|| verified holds the root, and the ball solve over mu in [lo, hi] holds u.
    The bracket is centred on the multiplier of u_hat, mu = -g(u_hat)^T (u_hat - c0) / R^2.
    """
    center, R = arb_matrix(ball.center), flint.arb(ball.radius)
    if ball.radius == 0:
        return center
    inside = -K0.solve(c)
    if _squared_norm(inside - center) < R**2:
        return inside
    residual = c + K0 * center
    K_mid, c_mid = arb_split(K0)[0], arb_split(c)[0][:, 0]
    offset = u_hat - ball.center
    mu_hat = -float((K_mid @ u_hat + c_mid) @ offset) / ball.radius**2
    if not mu_hat > 0:
        return None
    eye = arb_matrix(np.eye(ball.dim))

    def w(mu: flint.arb) -> flint.arb_mat:
        return -(K0 + eye * mu).solve(residual)

    for width in MULTIPLIER_WIDTHS:
        lo, hi = flint.arb(mu_hat * (1 - width)), flint.arb(mu_hat * (1 + width))
        if _squared_norm(w(lo)) > R**2 and _squared_norm(w(hi)) < R**2:
            return center + w(lo + (hi - lo) * flint.arb(0.5, 0.5))  # [0.5 +/- 0.5] = [0, 1]
    return None


def _optimum_enclosure(problem: FOProblem, enclosed: _Enclosed) -> flint.arb_mat | None:
    U, u_hat = problem.input_set, problem.optimum.u
    try:
        if isinstance(U, Ball):
            return _ball_optimum(U, enclosed.K0, enclosed.c, u_hat)
        faces = polytope_faces(U)
        return None if faces is None else _active_set_optimum(*faces, enclosed.K0, enclosed.c, u_hat)
    except ZeroDivisionError:  # a ball solve not verified
        return None


def _exact_points(input_set: InputSet) -> list[flint.arb_mat] | None:
    """The vertices of a box or polytope as ball vectors (exact floats, or exact rationals enclosed), else None."""
    if isinstance(input_set, Box):
        return [arb_matrix(v) for v in input_set.vertices()] if input_set.dim <= 16 else None
    if isinstance(input_set, Polytope):
        vertices = input_set.exact_vertices()
        return None if vertices is None else [flint.arb_mat([[flint.arb(q)] for q in v]) for v in vertices]
    return None


def _exact(value: float) -> Fraction | float:
    """A finite float as an exact rational (``inf`` kept: sums and products with it stay ``inf``)."""
    return Fraction(value) if math.isfinite(value) else math.inf


def _up(value: Fraction | float) -> float:
    """The smallest float >= an exact sum or product of bounds (``inf`` stays ``inf``)."""
    return float_up(value) if isinstance(value, Fraction) else math.inf


def _extents(
    input_set: InputSet, T: flint.arb_mat, optimum: flint.arb_mat | None
) -> tuple[float, float, float, float, float] | None:
    """(u_norm, x_norm, u_max, x_max, d_max) bounded above; without an optimum enclosure u_tilde is only known
    to lie in U, so its norms are the maxima and d_max the largest ||T (v - w)|| over pairs of vertices (a ball:
    2 R ||T||)."""
    if isinstance(input_set, Ball):
        center, R = arb_matrix(input_set.center), Fraction(input_set.radius)
        reach = R * _exact(arb_norm_upper(T))
        u_max, x_max = _up(_exact(arb_norm_upper(center)) + R), _up(_exact(arb_norm_upper(T * center)) + reach)
        if optimum is None:
            return u_max, x_max, u_max, x_max, _up(2 * reach)
        d_max = _up(_exact(arb_norm_upper(T * (center - optimum))) + reach)
    else:
        points = _exact_points(input_set)
        if not points:
            return None
        u_max = max(arb_norm_upper(v) for v in points)
        x_max = max(arb_norm_upper(T * v) for v in points)
        if optimum is None:
            pairs = itertools.combinations(points, 2)
            return u_max, x_max, u_max, x_max, max((arb_norm_upper(T * (v - w)) for v, w in pairs), default=0.0)
        d_max = max(arb_norm_upper(T * (v - optimum)) for v in points)
    return arb_norm_upper(optimum), arb_norm_upper(T * optimum), u_max, x_max, d_max


def _certified_projector_bounds(
    input_set: InputSet, enclosed: _Enclosed, measured: bool
) -> tuple[float, float, float] | None:
    """(max ||P_S R||, max ||T P_S R||, max ||A^-1 + T P_S R A^-1|| or inf) over the face projectors, R = K0^-1
    feed, in ball arithmetic; None when the projectors are not enumerated or a face Gram matrix is not
    verified invertible."""
    systems = face_systems(input_set)
    if systems is None:
        return None
    K0, T, inverse = enclosed.K0, enclosed.T, enclosed.inverse
    try:
        K_inverse = K0.inv()
    except ZeroDivisionError:
        return None
    response = K_inverse * enclosed.feed
    eye = arb_matrix(np.eye(K0.nrows()))
    du = dx = 0.0
    feedback = 0.0 if measured else math.inf
    for G_s in systems:
        if G_s.shape[0] == K0.nrows():  # every direction fixed: P_S = I - K0^-1 G^T G^-T K0 G^-1 G = 0
            P = eye * 0
        elif G_s.shape[0]:
            G = arb_matrix(G_s)
            try:
                P = eye - K_inverse * G.transpose() * (G * K_inverse * G.transpose()).solve(G)
            except ZeroDivisionError:
                return None
        else:
            P = eye
        moved = P * response
        du, dx = max(du, arb_norm_upper(moved)), max(dx, arb_norm_upper(T * moved))
        if measured:
            feedback = max(feedback, arb_norm_upper(inverse + T * (moved * inverse)))
    return du, dx, feedback


@dataclass(frozen=True, eq=False)
class Certified:
    """Rigorous ingredients, a sentence saying how u_tilde was enclosed, and the ball data they came from
    (for :func:`certified_single_input_bound`)."""

    ingredients: Ingredients
    how: str
    enclosed: _Enclosed
    optimum: flint.arb_mat | None


def certified_ingredients(problem: FOProblem, sampling: Sampling) -> Certified | None:
    """Rigorous bounds of the ingredients (module notes); None when a step cannot be verified (A or K0 not
    verified invertible, U's vertices not listed exactly).

    sigma_min(A) >= 1 / ||A^-1||; ||u - u_tilde|| <= ||K0^-1/2|| ||K0^-1/2 F|| ||e|| with ||K0^-1/2||^2 =
    1 / lambda_min(K0) and ||K0^-1/2 F||^2 <= t (t K0 - F F^T > 0 verified), likewise ||T K0^-1/2||; the face
    projectors' bounds where they are smaller (as in the floating-point analysis).
    """
    measured = sampling is Sampling.MEASURED
    with flint.ctx.workprec(ARB_PRECISION):
        enclosed = _enclose(problem, sampling)
        if enclosed is None:
            return None
        K0, T, feed = enclosed.K0, enclosed.T, enclosed.feed
        smallest = arb_eigenvalue_lower(K0)
        if not smallest > 0:
            return None
        coupling = generalized_eigenvalue_upper(feed * feed.transpose(), K0)
        spread = generalized_eigenvalue_upper(T.transpose() * T, K0)
        du, dx, feedback = (
            sqrt_upper(Fraction(coupling) / Fraction(smallest)) if math.isfinite(coupling) else math.inf,
            sqrt_upper(Fraction(coupling) * Fraction(spread)) if math.isfinite(coupling * spread) else math.inf,
            math.inf,
        )
        projected = _certified_projector_bounds(problem.input_set, enclosed, measured)
        if projected is not None:
            du, dx, feedback = min(du, projected[0]), min(dx, projected[1]), projected[2]
        optimum = _optimum_enclosure(problem, enclosed)
        extents = _extents(problem.input_set, T, optimum)
        if extents is None or not math.isfinite(du + dx):
            return None
        inverse_norm = arb_norm_upper(enclosed.inverse)
    u_norm, x_norm, u_max, x_max, d_max = extents
    how = (
        "u_tilde enclosed by its verified KKT conditions"
        if optimum is not None
        else "u_tilde not enclosed (only u_tilde in U used)"
    )
    ingredients = Ingredients(
        sigma=float_down(1 / Fraction(inverse_norm)) if math.isfinite(inverse_norm) else 0.0,
        x_norm=x_norm,
        u_norm=u_norm,
        u_max=u_max,
        x_max=x_max,
        d_max=d_max,
        du_per_e=du,
        dx_per_e=dx,
        feedback=feedback,
    )
    return Certified(ingredients, how, enclosed, optimum)


# -- the single-input bound, certified ----------------------------------------------------------------

#: Sub-intervals of the loop gain's range in the first pass of :func:`certified_single_input_bound`.
KAPPA_INTERVALS = 256

#: The certified single-input bound bisects the sub-intervals whose bound exceeds the largest error at a point
#: by more than this (relative), for at most KAPPA_EVALUATIONS interval evaluations.
KAPPA_TOLERANCE = 1e-7
KAPPA_EVALUATIONS = 4000

#: Sub-intervals narrower than this (relative to the range of kappa) are not bisected.
KAPPA_RESOLUTION = 1e-12


def _interval(low: flint.arb, high: flint.arb) -> flint.arb:
    """A ball holding [low, high] (the ends' balls included)."""
    start, end = low.lower(), high.upper()
    return start + (end - start) * flint.arb(0.5, 0.5)  # [0.5 +/- 0.5] = [0, 1]


def _larger(x: flint.arb, y: flint.arb) -> flint.arb:
    """The larger of two exact points (a ball's ends: compared exactly)."""
    return x if x > y else y


def _smaller(x: flint.arb, y: flint.arb) -> flint.arb:
    return x if x < y else y


def _ball_max(x: flint.arb, y: flint.arb) -> flint.arb:
    """A ball holding max(a, b) for every a, b in the balls."""
    return _interval(_larger(x.lower(), y.lower()), _larger(x.upper(), y.upper()))


def _clip(q: flint.arb, lo: flint.arb, hi: flint.arb) -> flint.arb:
    """A ball holding min(max(q, l), h) for every q, l, h in the balls (monotone in each)."""
    bottom = _smaller(_larger(q.lower(), lo.lower()), hi.lower())
    return _interval(bottom, _smaller(_larger(q.upper(), lo.upper()), hi.upper()))


def _loop_input(w: flint.arb, scale: flint.arb, lo: flint.arb, hi: flint.arb) -> flint.arb:
    """A ball holding u = clip_U(w / s) for every s > 0 in the ball ``scale`` (s = 1 + kappa): for s down to 0,
    w / s runs to +/- inf, so u runs from clip(w / s_max) to the end of U on w's side."""
    if scale > 0:
        return _clip(w / scale, lo, hi)
    edge = _clip(w / scale.upper(), lo, hi) if scale.upper() > 0 else _interval(lo, hi)
    if w > 0:
        return _interval(edge, hi)
    return _interval(lo, edge) if w < 0 else _interval(lo, hi)


def _nonnegative_sqrt(value: flint.arb) -> flint.arb:
    """A ball holding sqrt(max(x, 0)) for every x in the ball."""
    if value > 0:
        return value.sqrt()
    top = value.upper()
    return flint.arb(0) if not top > 0 else _interval(flint.arb(0), top.sqrt())


def _input_interval(input_set: InputSet) -> tuple[flint.arb, flint.arb] | None:
    """U = [lo, hi] for one input, as balls: a box's floats, a polytope's exact vertices, a ball's c -/+ R."""
    if isinstance(input_set, Ball):
        center, radius = flint.arb(float(input_set.center[0])), flint.arb(input_set.radius)
        return center - radius, center + radius
    points = _exact_points(input_set)
    if not points:
        return None
    values = sorted((v[0, 0] for v in points), key=lambda ball: float(ball.mid()))
    return values[0], values[-1]


def certified_single_input_bound(
    problem: FOProblem, sampling: Sampling, certified: Certified, a: float, b: float, h: float
) -> float | None:
    """m = 1: the loop-gain bound of :func:`hfo_analysis.worstcase._single_input_bound` in ball arithmetic.

    The same error(kappa) (u = clip_U(w_tilde / (1 + kappa)), rho = (a ||T|| + b) / (sigma - a) with the
    verified sigma, the hyperplane form for the ``measured`` sampling written in scalars: with d = u - u_tilde,
    t_f = T . f / ||f||, s_perp^2 = ||T||^2 - t_f^2, along = kappa / ||f|| and spare^2 = rho^2 - along^2, the
    parallel part is -d t_f + u along and the orthogonal part |d| s_perp + |u| spare, so error^2 =
    d^2 ||T||^2 + u^2 rho^2 - 2 d u t_f along + 2 |d u| s_perp spare) is evaluated over sub-intervals of kappa
    in (max(-reach, -1), reach] (near kappa = -1, u = clip_U(w_tilde / (1 + kappa)) runs to U's end).
    Sub-intervals whose bound exceeds the largest error evaluated at a point by more than
    :data:`KAPPA_TOLERANCE` (relative) are bisected while :data:`KAPPA_EVALUATIONS` allow; the bound is the
    largest upper end. None without an enclosure of u_tilde or of U.
    """
    if problem.plant.m != 1 or certified.optimum is None:
        return None
    bounds = _input_interval(problem.input_set)
    if bounds is None:
        return None
    lo, hi = bounds
    measured = sampling is Sampling.MEASURED
    enclosed = certified.enclosed
    with flint.ctx.workprec(ARB_PRECISION):
        T = [enclosed.T[i, 0] for i in range(enclosed.T.nrows())]
        K0 = enclosed.K0[0, 0]
        w_tilde, u_tilde = -enclosed.c[0, 0] / K0, certified.optimum[0, 0]
        f = [enclosed.feed[0, j] / K0 for j in range(enclosed.feed.ncols())]
        norm_T2 = sum((t * t for t in T), flint.arb(0))
        norm_T = norm_T2.sqrt()
        gap = flint.arb(certified.ingredients.sigma) - flint.arb(a)
        if not gap > 0:
            return None
        rho = ((flint.arb(a) * norm_T + flint.arb(b)) / gap).upper()
        norm_f = sum((v * v for v in f), flint.arb(0)).sqrt()
        reach = (norm_f * (rho if measured else flint.arb(h))).upper()
        if not reach > 0:
            return arb_upper(abs(u_tilde) * rho)
        if not norm_f > 0:
            return None
        if measured:  # f = F / K0 with F = H^T Qy Psi, a row of n entries like T
            t_f = sum((t * v for t, v in zip(T, f, strict=True)), flint.arb(0)) / norm_f
            s_perp = _nonnegative_sqrt(norm_T2 - t_f * t_f)

        def error(kappa: flint.arb) -> flint.arb:
            u = _loop_input(w_tilde, 1 + kappa, lo, hi)
            d = u - u_tilde
            if not measured:
                return norm_T * abs(d) + abs(u) * rho
            along = kappa / norm_f
            spare = _nonnegative_sqrt(rho * rho - along * along)
            # (-d t_f + u along)^2 + (|d| s_perp + |u| spare)^2 expanded: t_f^2 + s_perp^2 = ||T||^2 and
            # along^2 + spare^2 = max(rho^2, along^2), so u's and along's dependencies mostly cancel
            square = d * d * norm_T2 + u * u * _ball_max(rho * rho, along * along)
            return _nonnegative_sqrt(square - 2 * d * u * t_f * along + 2 * abs(d * u) * s_perp * spare)

        start = _larger(-reach, flint.arb(-1))  # kappa > -1: a unique fixed point
        edges = [start + (reach - start) * flint.arb(i) / KAPPA_INTERVALS for i in range(KAPPA_INTERVALS + 1)]
        pending = [(edges[i], edges[i + 1]) for i in range(KAPPA_INTERVALS)]
        reached = max(float(error(edge).mid()) for edge in edges[1:])  # the error at points: what is attained
        best, evaluations = 0.0, 0
        while pending:
            low, high = pending.pop()
            value = arb_upper(error(_interval(low, high)))
            evaluations += 1
            wide = float(high - low) > KAPPA_RESOLUTION * float(reach - start)
            if value > reached * (1 + KAPPA_TOLERANCE) and wide and evaluations + len(pending) < KAPPA_EVALUATIONS:
                middle = (low + high) / 2
                reached = max(reached, float(error(middle).mid()))
                pending += [(low, middle), (middle, high)]
                continue
            best = max(best, value)
    return best
