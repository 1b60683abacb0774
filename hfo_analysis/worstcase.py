"""Worst-case model perturbations of H_FO^iota (Section V-B): the largest asymptotic error, bracketed.

Over ||A_hat||_F <= a, ||B_hat||_F <= b, ||H_hat||_F <= h, maximise ||x_inf - x_tilde|| where
u_inf is the fixed point of the perturbed loop u = Pi_U[u - gamma (Qu u + H^T Qy (y_s - yhat))]
(y_s = (H + H_hat) u + d, or Psi x + d with the ``measured`` sampling; the gradient keeps the
nominal H, G_{1,iota}) and x_inf = -(A + A_hat)^-1 (B + B_hat) u_inf.

The reduction
    Only the vectors A_hat x, B_hat u and H_hat u matter, and over a Frobenius ball they range
    over Euclidean balls: {A_hat x : ||A_hat||_F <= a} = {v : ||v|| <= a ||x||} (rank-one
    A_hat = v x^T / ||x||^2 attains every v). So the worst case is the NLP in (x, u, v, w, e, lambda)

        max ||x - x_tilde||^2  s.t.  A x + B u + v + w = 0 (v = A_hat x, w = B_hat u),
        ||v|| <= a ||x||,  ||w|| <= b ||u||,  ||e|| <= h ||u|| (e = H_hat u),
        u solves the variational inequality of g(u) = Qu u + H^T Qy (y_s - yhat) over U,
        y_s = H u + e + d (or Psi x + d),

    with n + m + n + n + p variables plus the multipliers of U's KKT conditions (polytope: g + G^T
    lambda = 0, lambda >= 0, lambda^T (h - G u) <= 0; ball: g + mu (u - c) = 0, mu >= 0,
    mu (R^2 - ||u - c||^2) <= 0; a box is a polytope). It is built once in CasADi and solved by
    IPOPT from structured starts (A_hat = -/+ a u_n v_n^T along the smallest singular pairs of A,
    B_hat and H_hat on their bounds along the directions that move x and u most, both signs)
    and seeded random starts. Every IPOPT point is turned back into matrices and re-evaluated
    independently (:func:`fixed_point_error`: the fixed point by an exact active-set KKT solve for
    boxes and polytopes, a root in the multiplier for balls, else the projected iteration).
Uniqueness of the fixed point
    The reduced NLP ignores whether the fixed point is unique (sym K > 0, K = Qu + H^T Qy of the
    perturbed gain: the plant's under ``measured``, H + H_hat under the pre/post-jump samplings), which
    decides the measured worst case and, when delta_H is large, the pre/post-jump one: its best points are
    polished by the full-matrix NLP that keeps sym K >= eps I (:mod:`hfo_analysis.worstcase_unique`), from
    the best points found and the best starts (a 6-state block cascade with a ball U and a large delta_H:
    5.94 without, 11.36 with, above a 20,000-point random search's 8.78); under ``measured`` the
    branch-and-bound of the bound runs first and its best cell is one more start.
The upper bound
    :func:`error_upper_bound`: with K0 = Qu + H^T Qy H, the fixed point is the K0-projection of
    -K0^{-1}(c + H^T Qy e) onto U (e = H_hat u, or Psi z with the ``measured`` sampling), so
    ||u - u_tilde||_K0 <= ||K0^{-1/2} H^T Qy e||, sharpened for a box or polytope by the Jacobians of
    the projection (K0-orthogonal projectors onto the faces' directions); with z = x - x_u
    (x_u = -A^{-1} B u), (A + A_hat) z = -(A_hat x_u + B_hat u) gives ||z|| <= (a ||x_u|| + b ||u||) /
    (sigma_min(A) - a); every norm is capped by its maximum over U, and a single input gets a scalar
    maximisation over the loop gain (:func:`_single_input_bound`). With the ``measured`` sampling the
    branch-and-bound over s = F z of :mod:`hfo_analysis.worstcase_measured` (exact affine pieces of the
    fixed point per cell, a Lagrangian dual bound per piece) replaces it when smaller. Under the pre/post-jump
    samplings, where the norm-bounded bound stays above 1.1 times the error found, the branch-and-bound over
    cells of u of :mod:`hfo_analysis.worstcase_jump` (a semidefinite test per cell that some H_hat with
    sym K >= 0 makes a point of the cell the fixed point, the same dual bound per cell) replaces it when smaller
    (:func:`refined_upper_bound`, stopped at 1.1 times the error; left to converge on a 20-state swing network
    with a box U and delta_H thirty times the uniqueness scale: 16.70 -> 4.0646 after 1600 cells, against an
    error of 4.0646).
Certification
    The norm-bounded analysis is CERTIFIED where its ingredients can be verified
    (:func:`~hfo_analysis.worstcase_bound.certified_ingredients`: the data's derived matrices in ball
    arithmetic, sigma_min(A) >= 1 / ||A^-1||, the K0^-1/2 norms as verified generalised eigenvalue bounds,
    u_tilde enclosed by its verified KKT conditions, maxima over U's exact vertices), combined in exact
    rationals and rounded up, and so is the single-input bound (the loop gain's sub-intervals in ball
    arithmetic, :func:`~hfo_analysis.worstcase_bound.certified_single_input_bound`); ``certified`` is then
    True and the method says CERTIFIED. The branch-and-bound bound of the ``measured`` sampling is a
    floating-point ESTIMATE of an upper bound (its method says so); when it is the smallest, the smallest
    certified bound is still reported (``certified_value``, JSON ``error_upper_certified_value``).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from fractions import Fraction
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from .certify import float_up
from .constants import require_hurwitz
from .convergence import closed_loop_verdict, iteration_counts
from .errors import ProblemError, SolverError
from .lti import dc_gain, is_hurwitz, steady_state
from .margins import complex_stability_radius
from .model import HybridFO, Sampling, Semantics, parse_semantics
from .problem import FOProblem, Perturbation
from .serialise import json_key, to_json
from .variational import solve_vi
from .worstcase_bound import Ingredients, certified_ingredients, certified_single_input_bound, float_ingredients
from .worstcase_jump import JumpBranchAndBound, cell_budget
from .worstcase_measured import BranchAndBound
from .worstcase_unique import UniqueNLP, set_kkt

__all__ = [
    "WorstCase",
    "TimerEffect",
    "UpperBound",
    "perturbed_fixed_point",
    "fixed_point_error",
    "error_upper_bound",
    "worst_case",
]

#: Relaxation of the complementarity constraint in the first IPOPT solve of each start (scaled).
COMPLEMENTARITY_RELAXATION = 1e-6


# -- the perturbed fixed point -----------------------------------------------------------------------


def _gradient_data(
    problem: FOProblem,
    A_hat: NDArray[np.float64],
    B_hat: NDArray[np.float64],
    H_hat: NDArray[np.float64],
    sampling: Sampling,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(K, c) with the perturbed gradient g(u) = K u + c at the steady state of input u."""
    plant, objective = problem.plant, problem.objective
    H = problem.H
    if sampling is Sampling.MEASURED:
        gain = dc_gain(plant.A + A_hat, plant.B + B_hat, plant.Psi, "A + A_hat")
    else:
        gain = H + H_hat
    K = objective.Qu + H.T @ objective.Qy @ gain
    c = H.T @ objective.Qy @ (plant.d - objective.yhat)
    return K, c


def perturbed_fixed_point(
    problem: FOProblem,
    A_hat: NDArray[np.float64],
    B_hat: NDArray[np.float64],
    H_hat: NDArray[np.float64],
    sampling: Sampling | str = Sampling.PRE_JUMP,
    max_iter: int = 200000,
) -> NDArray[np.float64]:
    """u_inf = Pi_U[u_inf - t (K u_inf + c)], the fixed point of the perturbed loop.

    K = Qu + H^T Qy H_s with H_s = H + H_hat (or the perturbed plant's DC gain for ``measured``),
    c = H^T Qy (d - yhat), solved by :func:`~hfo_analysis.variational.solve_vi`.

    Raises
    ------
    SolverError
        If sym K is not positive definite (no unique fixed point guaranteed) or no convergence.
    """
    sampling = parse_semantics(sampling=sampling).sampling
    K, c = _gradient_data(problem, A_hat, B_hat, H_hat, sampling)
    return solve_vi(K, c, problem.input_set, max_iter)


def fixed_point_error(
    problem: FOProblem,
    A_hat: NDArray[np.float64],
    B_hat: NDArray[np.float64],
    H_hat: NDArray[np.float64],
    sampling: Sampling | str = Sampling.PRE_JUMP,
) -> tuple[float, NDArray[np.float64], NDArray[np.float64]]:
    """(||x_inf - x_tilde||, u_inf, x_inf) with x_inf = -(A + A_hat)^-1 (B + B_hat) u_inf."""
    u = perturbed_fixed_point(problem, A_hat, B_hat, H_hat, sampling)
    x = steady_state(problem.plant.A + A_hat, problem.plant.B + B_hat, u, "A + A_hat")
    return float(np.linalg.norm(x - problem.optimum.x)), u, x


# -- the upper bound ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class UpperBound:
    """An upper bound of the worst asymptotic error (``inf`` when the analysis gives none); ``point`` is the
    (u, x) where the measured branch-and-bound's best cell peaks (a start for the search), else None, and
    ``search`` that branch-and-bound (resumable: :func:`refined_upper_bound`) when its bound is the value.
    ``certified`` is True when ``value`` is verified rigorously; ``certified_value`` is the smallest certified
    bound (``value`` itself when certified, else a larger one or None) and ``certified_method`` says how."""

    value: float
    certified: bool
    method: str
    point: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    search: BranchAndBound | None = None
    certified_value: float | None = None
    certified_method: str = ""


def _combine(k: Ingredients, a: float, b: float, h: float, sampling: Sampling) -> float:
    """The bound from the ingredients, with every cap that U gives.

    u - u_tilde is the K0-projection's displacement, so ||u - u_tilde|| <= du ||e|| and
    ||A^-1 B (u - u_tilde)|| <= D = min(dx ||e||, d_max); z = x - x_u (x_u = -A^-1 B u) solves
    (A + A_hat) z = -(A_hat x_u + B_hat u), so ||z|| <= (a ||x_u|| + b ||u||) / (sigma - a) with
    ||x_u|| <= min(x_max, ||x_tilde|| + D). Pre/post-jump: ||e|| <= h ||u||, error <= D + ||z||.
    Measured: e = z (through Psi), ||z|| solved from the linear inequality, error <= min(D + ||z||,
    feedback sigma ||z||) (``feedback`` bounds the error per unit ||s|| / (1 - a / sigma) = ||z|| sigma).
    """
    gap = k.sigma - a
    if sampling is not Sampling.MEASURED:
        U = min(k.u_max, k.u_norm / (1 - k.du_per_e * h)) if k.du_per_e * h < 1 else k.u_max
        D = min(k.dx_per_e * h * U, k.d_max)
        return D + (a * min(k.x_max, k.x_norm + D) + b * U) / gap
    candidates = [(a * k.x_max + b * k.u_max) / gap]
    for x_loop, u_loop in itertools.product((False, True), repeat=2):
        slope = a * k.dx_per_e * x_loop + b * k.du_per_e * u_loop
        if (x_loop or u_loop) and slope < gap:
            constant = a * (k.x_norm if x_loop else k.x_max) + b * (k.u_norm if u_loop else k.u_max)
            candidates.append(constant / (gap - slope))
    z = min(candidates)
    bound = min(k.dx_per_e * z, k.d_max) + z
    return min(bound, k.feedback * k.sigma * z) if k.feedback < math.inf else bound


#: Grid of the loop gain kappa in the single-input bound (refined around the best point).
KAPPA_GRID = 4001


def _single_input_bound(problem: FOProblem, k: Ingredients, a: float, b: float, h: float, sampling: Sampling) -> float:
    """m = 1: the bound as a scalar maximisation over the loop gain.

    With x_u = -T u, z = x - x_u = u q where q = (A + A_hat)^-1 (A_hat T - B_hat), ||q|| <= rho =
    (a ||T|| + b) / (sigma - a). The perturbed gradient is K0 u + c + K0 kappa u with kappa = f . eta,
    eta = H_hat's column (||eta|| <= h, pre/post-jump) or eta = q (measured), f = H^T Qy (Psi) / K0; the
    fixed point is unique iff 1 + kappa > 0 and then u = clip_U(w_tilde / (1 + kappa)) (w_tilde = -c / K0).
    The error is ||-T (u - u_tilde) + u q||; for each kappa its maximum over the q allowed is closed form
    (pre/post-jump: q in the whole ball, ||T|| |u - u_tilde| + |u| rho; measured: q in the ball on the
    hyperplane f . q = kappa). The maximum over kappa is taken on a grid of :data:`KAPPA_GRID` points and
    refined by a bounded scalar search (floating point: an estimate, like the rest of the bound).
    """
    plant, objective = problem.plant, problem.objective
    H = problem.H
    T = -steady_state(plant.A, plant.B)[:, 0]
    K0 = float((objective.Qu + H.T @ objective.Qy @ H)[0, 0])
    box = problem.input_set.bounding_box()
    lo, hi = float(box.lower[0]), float(box.upper[0])
    w_tilde = -float((H.T @ objective.Qy @ (plant.d - objective.yhat))[0]) / K0
    u_tilde, norm_T = float(problem.optimum.u[0]), float(np.linalg.norm(T))
    rho = (a * norm_T + b) / (k.sigma - a)
    measured = sampling is Sampling.MEASURED
    f = (H.T @ objective.Qy @ (plant.Psi if measured else np.eye(plant.p)))[0] / K0
    norm_f = float(np.linalg.norm(f))
    reach = norm_f * (rho if measured else h)
    if norm_f == 0 or reach == 0:
        return abs(u_tilde) * rho  # u = u_tilde: the error is ||u_tilde q||
    f_unit = f / norm_f

    def error(kappa: float) -> float:
        u = min(max(w_tilde / (1.0 + kappa), lo), hi)
        v = -T * (u - u_tilde)
        if not measured:
            return norm_T * abs(u - u_tilde) + abs(u) * rho
        along = kappa / norm_f  # q = along f_unit + d, d orthogonal to f, ||d|| <= sqrt(rho^2 - along^2)
        spare = math.sqrt(max(rho**2 - along**2, 0.0))
        w = v + u * along * f_unit
        parallel = float(w @ f_unit)
        orthogonal = math.sqrt(max(float(w @ w) - parallel**2, 0.0))
        return math.sqrt(parallel**2 + (orthogonal + abs(u) * spare) ** 2)

    low = max(-reach, -1.0 + 1e-12)
    grid = np.linspace(low, reach, KAPPA_GRID)
    values = [error(kappa) for kappa in grid]
    best = int(np.argmax(values))
    step = grid[1] - grid[0]
    polish = minimize_scalar(
        lambda kappa: -error(kappa),
        bounds=(max(low, grid[best] - step), min(reach, grid[best] + step)),
        method="bounded",
        options={"xatol": 1e-14 * max(1.0, reach)},
    )
    return max(values[best], -float(polish.fun))


def error_upper_bound(
    problem: FOProblem, a: float, b: float, h: float, sampling: Sampling, target: float = 0.0
) -> UpperBound:
    """An upper bound of the worst asymptotic error: the norm-bounded analysis (module notes,
    :func:`_combine`), for a single input the smaller of it and the loop-gain maximisation
    (:func:`_single_input_bound`), and with the ``measured`` sampling the smaller of it and the
    branch-and-bound over s = F z (:func:`~hfo_analysis.worstcase_measured.measured_upper_bound`, stopped at
    ``target``).

    The first two are evaluated in floating point (estimates) and with rigorous ingredients
    (:func:`~hfo_analysis.worstcase_bound.certified_ingredients`: the norm-bounded analysis combined in exact
    rationals, the loop-gain maximisation over sub-intervals in ball arithmetic,
    :func:`~hfo_analysis.worstcase_bound.certified_single_input_bound`). The smallest certified value
    replaces the smallest estimate when it is within :data:`ROUNDING_SLACK` of it (the same bounds, rounding
    apart); otherwise (u_tilde not enclosed, say) both are kept. ``value`` is the smallest bound,
    ``certified`` says whether it is a certified one, and ``certified_value`` is the smallest certified bound
    whichever is smallest (None when none is verified). The branch-and-bound bound is an estimate.
    """
    estimate = float_ingredients(problem, sampling)
    if a >= estimate.sigma:
        return UpperBound(math.inf, False, "no bound: delta_A >= sigma_min(A)")
    estimates = [(_combine(estimate, a, b, h, sampling), NORM_BOUNDED)]
    if problem.plant.m == 1:
        estimates.append(
            (_single_input_bound(problem, estimate, a, b, h, sampling), f"{SINGLE_INPUT} on a grid, refined")
        )
    value, method = min(estimates)
    certified = min(_certified_bounds(problem, a, b, h, sampling), default=(None, ""))
    if certified[0] is not None and certified[0] <= value * (1 + ROUNDING_SLACK):
        bound = UpperBound(certified[0], True, certified[1], None, None, *certified)
    else:
        bound = UpperBound(value, False, method + ESTIMATE, None, None, *certified)
    if sampling is Sampling.MEASURED:
        search = BranchAndBound(problem, a, b)
        searched = search.run(target)
        bound = replace(bound, point=(searched.u, searched.x))
        if searched.value < bound.value:
            method = _branch_and_bound_method(searched.cells)
            return replace(bound, value=searched.value, certified=False, method=method, search=search)
    return bound


#: A certified bound replaces the smallest floating-point estimate when at most this much larger (relative):
#: both evaluate the same bound, and rounding (and the outward rounding) moves it by far less.
ROUNDING_SLACK = 1e-6

NORM_BOUNDED = "norm-bounded analysis (K0-projection of the fixed point, ||A z|| <= a ||x|| + b ||u||, capped by U)"

SINGLE_INPUT = "single-input bound: the error maximised over the loop gain kappa"

#: The text every floating-point bound's method ends with.
ESTIMATE = "; floating-point arithmetic: an ESTIMATE of an upper bound, not certified"


def _certified_bounds(problem: FOProblem, a: float, b: float, h: float, sampling: Sampling) -> list[tuple[float, str]]:
    """The certified bounds and their methods: the norm-bounded analysis with rigorous ingredients, combined
    in exact rationals and rounded up, and for a single input the loop-gain bound in ball arithmetic; none when
    an ingredient is not verified or a >= the verified lower bound of sigma_min(A)."""
    found = certified_ingredients(problem, sampling)
    if found is None or not a < found.ingredients.sigma:
        return []
    value = _combine(found.ingredients.exact(), Fraction(a), Fraction(b), Fraction(h), sampling)
    ingredients = (
        "CERTIFIED: H, K0, A^-1 B and A^-1 enclosed in ball arithmetic (arb), sigma_min(A) >= 1/||A^-1||, "
        "||K0^-1/2 F|| and ||A^-1 B K0^-1/2|| by verified t K0 - S > 0, face projectors and maxima over U's "
        f"exact vertices in ball arithmetic, {found.how}"
    )
    bounds = []
    if isinstance(value, Fraction):
        bounds.append((float_up(value), f"{NORM_BOUNDED}; {ingredients}, combined in exact rationals and rounded up"))
    single = certified_single_input_bound(problem, sampling, found, a, b, h)
    if single is not None:
        method = f"{SINGLE_INPUT}; {ingredients}, the error over sub-intervals of kappa in ball arithmetic"
        bounds.append((single, method))
    return bounds


def _branch_and_bound_method(cells: int, sampling: Sampling = Sampling.MEASURED) -> str:
    if sampling is Sampling.MEASURED:
        how = (
            f"branch-and-bound over s = F z ({cells} cells: the fixed point u = P(s), an affine map on each cell "
            "with a fixed active set, and a Lagrangian dual bound of ||x - x_tilde|| per cell)"
        )
    else:
        how = (
            f"branch-and-bound over cells of u ({cells} cells: a semidefinite test that some H_hat with "
            "||H_hat||_F <= delta_H and sym K >= 0 makes a point of the cell the fixed point, and a Lagrangian "
            "dual bound of ||x - x_tilde|| per cell)"
        )
    return how + ESTIMATE


#: The measured branch-and-bound is resumed after the search while its bound exceeds REFINE_RATIO times the
#: achieved error, for at most REFINE_CELLS more cells (with delta_A = 0.9 sigma_min(A), three block cascades of
#: 12-20 states needed 631, 679 and about 950 cells in all for a bound within twice the error; the cells after
#: the first few hundred are cheap: 1.5 s for cells 800-1000 where the first 200 took 8.7 s).
REFINE_RATIO = 2.0
REFINE_CELLS = 800

#: The pre/post-jump branch-and-bound runs while the bound exceeds TIGHT_RATIO times the error; below
#: REFINE_RATIO times the error, for TIGHT_SHARE of its cell budget (1000 cells with m <= 3, about 1.5 s).
TIGHT_RATIO = 1.1
TIGHT_SHARE = 1 / 6


def refined_upper_bound(
    upper: UpperBound, error: float, problem: FOProblem, bounds: tuple[float, float, float], sampling: Sampling
) -> UpperBound:
    """``upper`` refined where it is loose. Its ``measured`` branch-and-bound (if any) is resumed while above
    :data:`REFINE_RATIO` ``error``, for at most :data:`REFINE_CELLS` more cells (not stopped where it stalls: the
    bound is known to be loose). Under the pre/post-jump samplings the branch-and-bound over cells of u that keeps
    sym K >= 0 (:class:`~hfo_analysis.worstcase_jump.JumpBranchAndBound`) runs while above :data:`TIGHT_RATIO`
    ``error``: for its whole :func:`~hfo_analysis.worstcase_jump.cell_budget` where ``upper`` exceeds
    REFINE_RATIO ``error``, else for a :data:`TIGHT_SHARE` of it (a tighter bracket for about a second); its bound
    is kept where smaller and not below ``error`` (which would show a cell dropped by rounding). The search is
    dropped from the result."""
    search = upper.search
    if upper.value <= REFINE_RATIO * error and (sampling is Sampling.MEASURED or upper.value <= TIGHT_RATIO * error):
        return replace(upper, search=None)
    if search is not None:
        searched = search.run(REFINE_RATIO * error, search.cells + REFINE_CELLS, stall=False)
        return replace(upper, value=searched.value, method=_branch_and_bound_method(searched.cells), search=None)
    if sampling is Sampling.MEASURED:
        return upper
    budget = cell_budget(problem.plant.m)
    if upper.value <= REFINE_RATIO * error:
        budget = max(int(TIGHT_SHARE * budget), 1)
    try:
        searched = JumpBranchAndBound(problem, *bounds).run(TIGHT_RATIO * error, budget)
    except SolverError:  # no bound (delta_A >= sigma_min(A)): the norm-bounded bound stands
        return upper
    if not error <= searched.value < upper.value:  # below the error achieved: rounding emptied a cell; keep upper
        return upper
    method = _branch_and_bound_method(searched.cells, sampling)
    return replace(upper, value=searched.value, certified=False, method=method, point=(searched.u, searched.x))


# -- results -----------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class TimerEffect:
    """Effect of the problem's timer perturbations (kappa, theta) alone on H_FO^iota."""

    nominal_counts: tuple[int, ...] = field(metadata=json_key("nominal_iteration_counts"))
    perturbed_counts: tuple[int, ...] = field(metadata=json_key("perturbed_iteration_counts"))
    nominal_converges: bool | None
    perturbed_converges: bool | None
    detail: str


@dataclass(frozen=True, eq=False)
class WorstCase:
    """The worst asymptotic error over the Frobenius-norm balls of A_hat, B_hat, H_hat, bracketed.

    ``error`` is the achieved value (re-evaluated independently at the maximiser ``A_hat``,
    ``B_hat``, ``H_hat``), ``upper`` an upper bound of the true worst case; ``error`` is ``None``
    when ``unbounded`` (then ``A_hat`` is a destabilising perturbation). ``converges`` is the sharp
    verdict (:func:`closed_loop_verdict`) for the maximiser.
    """

    bounds: tuple[float, float, float]
    unbounded: bool
    error: float | None
    A_hat: NDArray[np.float64]
    B_hat: NDArray[np.float64]
    H_hat: NDArray[np.float64]
    u_inf: NDArray[np.float64] | None
    x_inf: NDArray[np.float64] | None
    nominal_error: float
    converges: bool | None
    converges_detail: str
    perturbed_hurwitz: bool
    starts: int
    solves: int
    successful_solves: int
    sampling: Sampling
    method: str
    upper: UpperBound = field(default_factory=lambda: UpperBound(math.inf, False, "not computed"))
    best_start: str = ""
    timer: TimerEffect | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def ratio(self) -> float | None:
        """upper / error (>= 1), or None without a finite bound or a positive error."""
        if self.error is None or self.error <= 0 or not math.isfinite(self.upper.value):
            return None
        return self.upper.value / self.error

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (the keys of issue 4, plus the bracket of issue 10)."""
        # a view, not a field walk: the JSON contract flattens the bounds triple and the bracket `upper`
        a, b, h = self.bounds
        data = {
            "delta_A": a,
            "delta_B": b,
            "delta_H": h,
            "unbounded": self.unbounded,
            "error": self.error,
            "error_upper": self.upper.value,
            "error_upper_certified": self.upper.certified,
            "error_upper_method": self.upper.method,
            "error_upper_certified_value": self.upper.certified_value,
            "error_upper_certified_method": self.upper.certified_method,
            "ratio": self.ratio,
            "nominal_error": self.nominal_error,
            "A_hat": self.A_hat,
            "B_hat": self.B_hat,
            "H_hat": self.H_hat,
            "norms_F": [float(np.linalg.norm(m)) for m in (self.A_hat, self.B_hat, self.H_hat)],
            "u_inf": self.u_inf,
            "x_inf": self.x_inf,
            "converges": self.converges,
            "converges_detail": self.converges_detail,
            "perturbed_hurwitz": self.perturbed_hurwitz,
            "starts": self.starts,
            "solves": self.solves,
            "successful_solves": self.successful_solves,
            "best_start": self.best_start,
            "sampling": self.sampling,
            "timer": self.timer,
            "method": self.method,
            "notes": self.notes,
        }
        return to_json(data)


# -- the NLP -----------------------------------------------------------------------------------------


class _ReducedNLP:
    """The reduced worst-case NLP (module notes), built once; :meth:`solve` from one start."""

    def __init__(self, problem: FOProblem, sampling: Sampling, bounds: tuple[float, float, float]) -> None:
        plant, objective = problem.plant, problem.objective
        n, m, p = plant.n, plant.m, plant.p
        H = problem.H
        self.n, self.m, self.p = n, m, p
        self.problem, self.sampling = problem, sampling
        a, b, h = bounds
        x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
        v, w, e = ca.SX.sym("v", n), ca.SX.sym("w", n), ca.SX.sym("e", p)
        relax = ca.SX.sym("relax")
        if sampling is Sampling.MEASURED:
            ys = ca.mtimes(plant.Psi, x) + plant.d
        else:
            ys = ca.mtimes(H, u) + e + plant.d
        g = ca.mtimes(objective.Qu, u) + ca.mtimes(H.T @ objective.Qy, ys - objective.yhat)
        scale_x = 1 + float(np.linalg.norm(problem.optimum.x))
        set_constraints, kinds, multiplier = set_kkt(problem, u, g, relax)
        self.k = multiplier.shape[0]
        constraints = [
            ca.mtimes(plant.A, x) + ca.mtimes(plant.B, u) + v + w,  # (A + A_hat) x + (B + B_hat) u = 0
            ca.sumsqr(v) - a**2 * ca.sumsqr(x),
            ca.sumsqr(w) - b**2 * ca.sumsqr(u),
            ca.sumsqr(e) - h**2 * ca.sumsqr(u),
            *set_constraints,
        ]
        kinds = [("eq", n), ("le", 1), ("le", 1), ("le", 1), *kinds]
        big = 1e20
        self.lbg = np.concatenate([np.zeros(k) if kind != "le" else -big * np.ones(k) for kind, k in kinds])
        self.ubg = np.concatenate([np.zeros(k) if kind != "ge" else big * np.ones(k) for kind, k in kinds])
        variables = ca.vertcat(x, u, v, w, e, multiplier)
        self.lbx = np.concatenate([-big * np.ones(3 * n + m + p), np.zeros(self.k)])
        self.ubx = big * np.ones(3 * n + m + p + self.k)
        if sampling is Sampling.MEASURED or h == 0:
            self.lbx[3 * n + m : 3 * n + m + p] = self.ubx[3 * n + m : 3 * n + m + p] = 0.0
        error = (x - problem.optimum.x) / scale_x
        nlp = {"x": variables, "p": relax, "f": -ca.sumsqr(error), "g": ca.vertcat(*constraints)}
        options = {
            "ipopt.print_level": 0,
            "print_time": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": 500,
            "ipopt.tol": 1e-10,
            "ipopt.mu_strategy": "adaptive",
        }
        self.solver = ca.nlpsol("worst_case", "ipopt", nlp, options)
        self.relaxation = COMPLEMENTARITY_RELAXATION * (1 + float(np.linalg.norm(problem.H.T @ objective.Qy, 2)))

    def start(
        self, mats: tuple[NDArray[np.float64], ...], u: NDArray[np.float64], x: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """The NLP point of the matrices (A_hat, B_hat, H_hat) and their fixed point (u, x)."""
        A_hat, B_hat, H_hat = mats
        e = H_hat @ u if self.sampling is not Sampling.MEASURED else np.zeros(self.p)
        return np.concatenate([x, u, A_hat @ x, B_hat @ u, e, np.zeros(self.k)])

    def solve(self, w0: NDArray[np.float64]) -> tuple[NDArray[np.float64] | None, bool]:
        """Relaxed complementarity first, then (warm) the tight one; (point, IPOPT success)."""
        w, success = w0, False
        for relax in (self.relaxation, 0.0):
            solution = self.solver(x0=w, p=relax, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
            success = bool(self.solver.stats()["success"])
            w = np.asarray(solution["x"], dtype=float).ravel()
        return (w if np.all(np.isfinite(w)) else None), success

    def matrices(self, w: NDArray[np.float64], bounds: tuple[float, float, float]) -> tuple[NDArray[np.float64], ...]:
        """A_hat = v x^T/||x||^2, B_hat = w u^T/||u||^2, H_hat = e u^T/||u||^2, scaled into the balls."""
        n, m, p = self.n, self.m, self.p
        x, u = w[:n], w[n : n + m]
        v, wb, e = w[n + m : 2 * n + m], w[2 * n + m : 3 * n + m], w[3 * n + m : 3 * n + m + p]
        xx, uu = max(float(x @ x), 1e-300), max(float(u @ u), 1e-300)
        mats = (np.outer(v, x) / xx, np.outer(wb, u) / uu, np.outer(e, u) / uu)
        return tuple(_into_ball(M, r) for M, r in zip(mats, bounds, strict=True))


def _into_ball(M: NDArray[np.float64], radius: float) -> NDArray[np.float64]:
    norm = float(np.linalg.norm(M))
    return M * min(1.0, radius / norm) if norm > 0 else M


def _sphere_point(rng: np.random.Generator, shape: tuple[int, int], radius: float) -> NDArray[np.float64]:
    if radius == 0:
        return np.zeros(shape)
    sample = rng.standard_normal(shape)
    return radius * sample / np.linalg.norm(sample)


def _structured_starts(
    problem: FOProblem, bounds: tuple[float, float, float], svd_A: tuple[NDArray[np.float64], ...]
) -> list[tuple[str, tuple]]:
    """Rank-one starts along the smallest singular pairs of A (both signs; ``svd_A`` = (U, s, V^T)),
    with B_hat on its bound and H_hat on its bound or zero along the directions that move x and u most (both
    signs): with a large delta_H, H_hat's start moves u far from where B_hat's amplified error peaks (a 24-state
    block cascade: 1.16 from the starts with H_hat on its bound, 185.7 from one with H_hat = 0)."""
    plant, objective = problem.plant, problem.objective
    a, b, h = bounds
    n, m, p = plant.n, plant.m, plant.p
    U, s, Vt = svd_A
    u_tilde = problem.optimum.u
    u_dir = u_tilde / np.linalg.norm(u_tilde) if np.linalg.norm(u_tilde) > 0 else np.eye(m)[0]
    K0 = objective.Qu + problem.H.T @ objective.Qy @ problem.H
    sensitivity = -steady_state(plant.A, plant.B) @ np.linalg.solve(K0, problem.H.T @ objective.Qy)
    _, _, Wt = np.linalg.svd(sensitivity)
    e_dir = Wt[0]
    starts = []
    for pair in range(min(2, n)):
        for sign_a, sign_b, sign_h in itertools.product((-1.0, 1.0), (-1.0, 1.0), (-1.0, 0.0, 1.0)):
            A_hat = sign_a * a * np.outer(U[:, -1 - pair], Vt[-1 - pair])
            B_hat = sign_b * b * np.outer(U[:, -1 - pair], u_dir)
            H_hat = sign_h * h * np.outer(e_dir, u_dir) if p else np.zeros((p, m))
            label = f"rank-one along singular pair {n - pair} of A, signs {sign_a:+.0f}{sign_b:+.0f}{sign_h:+.0f}"
            starts.append((label, (A_hat, B_hat, H_hat)))
    return starts


def _point_matrices(
    problem: FOProblem, bounds: tuple[float, float, float], u: NDArray[np.float64], x: NDArray[np.float64]
) -> tuple[NDArray[np.float64], ...]:
    """Rank-one (A_hat, B_hat, 0) with (A + A_hat) x + (B + B_hat) u = 0, the residual split in proportion to
    a ||x|| and b ||u||, scaled into the balls (a start: its fixed point need not be (u, x))."""
    plant = problem.plant
    a, b, _ = bounds
    residual = -(plant.A @ x + plant.B @ u)
    xx, uu = max(float(x @ x), 1e-300), max(float(u @ u), 1e-300)
    share = a * math.sqrt(xx) / max(a * math.sqrt(xx) + b * math.sqrt(uu), 1e-300)
    mats = (np.outer(share * residual, x) / xx, np.outer((1 - share) * residual, u) / uu)
    return (*(_into_ball(M, r) for M, r in zip(mats, bounds[:2], strict=True)), np.zeros((plant.p, plant.m)))


def _timer_effect(problem: FOProblem, sampling: Sampling) -> TimerEffect | None:
    pert = problem.perturbation
    if pert is None:
        return None
    timers_only = problem.replace(
        perturbation=Perturbation(
            kappa_c=pert.kappa_c,
            kappa_g=pert.kappa_g,
            theta_comp=pert.theta_comp,
            theta_min=pert.theta_min,
            theta_max=pert.theta_max,
        )
    )
    nominal = iteration_counts(HybridFO.from_problem(problem, sampling=sampling))
    perturbed = iteration_counts(HybridFO.from_problem(timers_only, perturbed=True, sampling=sampling))
    v_nom = closed_loop_verdict(problem, sampling, perturbed=False)
    v_pert = closed_loop_verdict(timers_only, sampling, perturbed=True)
    detail = (
        f"inner iterations per input period: nominal {nominal.k_min}..{nominal.k_max}, with the timer "
        f"perturbations {perturbed.k_min}..{perturbed.k_max}; verdict nominal {v_nom.holds}, perturbed timers "
        f"{v_pert.holds} ({v_pert.detail})"
    )
    return TimerEffect(nominal.all, perturbed.all, v_nom.holds, v_pert.holds, detail)


def _verdict_for(
    problem: FOProblem,
    sampling: Sampling,
    A_hat: NDArray[np.float64],
    B_hat: NDArray[np.float64],
    H_hat: NDArray[np.float64],
) -> tuple[bool | None, str, bool]:
    timers = problem.perturbation or Perturbation()
    perturbed = problem.replace(perturbation=replace(timers, A_hat=A_hat, B_hat=B_hat, H_hat=H_hat, scale=1.0))
    if not is_hurwitz(problem.plant.A + A_hat, name="A + A_hat").holds:
        return False, "x does not converge: A + A_hat is not Hurwitz (Assumption 1 fails)", False
    try:
        verdict = closed_loop_verdict(perturbed, sampling, perturbed=True)
    except (SolverError, ProblemError) as error:
        return None, f"could not decide: {error}", True
    return verdict.holds, verdict.detail, True


def _validate_bounds(delta_A: float, delta_B: float, delta_H: float) -> tuple[float, float, float]:
    bounds = []
    for name, value in (("delta_A", delta_A), ("delta_B", delta_B), ("delta_H", delta_H)):
        number = float(value)
        if not np.isfinite(number) or number < 0:
            raise ProblemError(f"{name}: expected a non-negative number, found {value!r}")
        bounds.append(number)
    return bounds[0], bounds[1], bounds[2]


def _unbounded(
    problem: FOProblem, bounds: tuple[float, float, float], svd_A: tuple, common: dict[str, Any]
) -> WorstCase:
    """a >= sigma_min(A): the rank-one A_hat = -sigma_min u v^T makes A + A_hat singular."""
    U, s, Vt = svd_A
    plant = problem.plant
    detail = (
        f"unbounded: ||A_hat||_F = {bounds[0]:g} >= sigma_min(A) = {s[-1]:.6g}, so A + A_hat can be singular "
        "(A_hat = -sigma_min u v^T); no steady state"
    )
    return WorstCase(
        bounds=bounds,
        unbounded=True,
        error=None,
        A_hat=-s[-1] * np.outer(U[:, -1], Vt[-1]),
        B_hat=np.zeros((plant.n, plant.m)),
        H_hat=np.zeros((plant.p, plant.m)),
        u_inf=None,
        x_inf=None,
        converges=False,
        converges_detail=detail,
        perturbed_hurwitz=False,
        starts=0,
        solves=0,
        successful_solves=0,
        method="closed form: rank-one singularising perturbation (a >= sigma_min(A))",
        upper=UpperBound(math.inf, False, "unbounded"),
        **common,
    )


@dataclass
class _Search:
    """The best point found so far: (error, matrices, u_inf, x_inf, label) and the solve counts."""

    best: tuple[float, tuple, NDArray[np.float64], NDArray[np.float64], str] | None = None
    runs: int = 0
    successes: int = 0

    def offer(self, result: tuple[float, NDArray[np.float64], NDArray[np.float64]], mats: tuple, label: str) -> None:
        if self.best is None or result[0] > self.best[0]:
            self.best = (result[0], mats, result[1], result[2], label)


#: Random points on the norm spheres screened (one fixed-point evaluation each) for the random starts.
SCREENED_SAMPLES = 200

#: IPOPT is re-run from this many of the best points it reached, for at most this many rounds.
RESTARTS = 4
RESTART_ROUNDS = 4

#: The full-matrix NLP keeping sym K > 0 (``measured`` sampling) runs from this many of the best points.
POLISH_STARTS = 3
POLISH_SEEDS = 2

#: Bisection steps towards the start (or zero) from a point whose fixed point is not well defined.
BACKOFF_STEPS = 12


def _evaluator(problem: FOProblem, sampling: Sampling) -> Callable[[tuple, tuple], tuple[tuple | None, tuple]]:
    """evaluate_back(mats, anchor): (fixed_point_error at mats, mats), or, without a well-defined fixed point
    there, the best of :data:`BACKOFF_STEPS` bisection steps on the segment anchor -> mats."""

    def evaluate(mats) -> tuple[float, NDArray[np.float64], NDArray[np.float64]] | None:
        try:
            return fixed_point_error(problem, *mats, sampling=sampling)
        except (SolverError, ProblemError, np.linalg.LinAlgError):
            return None

    def evaluate_back(mats, anchor) -> tuple[tuple | None, tuple]:
        result = evaluate(mats)
        if result is not None:
            return result, mats
        low, high, best = 0.0, 1.0, (None, mats)
        for _ in range(BACKOFF_STEPS):
            middle = (low + high) / 2
            trial = tuple(o + middle * (m - o) for m, o in zip(mats, anchor, strict=True))
            checked = evaluate(trial)
            if checked is None:
                high = middle
                continue
            low = middle
            if best[0] is None or checked[0] > best[0][0]:
                best = (checked, trial)
        return best

    return evaluate_back


def _search(
    problem: FOProblem, sampling: Sampling, bounds: tuple[float, float, float], seeds: list[tuple[str, tuple]]
) -> _Search:
    """Evaluate every start, run IPOPT from it, re-evaluate the IPOPT point independently; keep the best.

    A start or IPOPT point without a well-defined fixed point (sym K not positive definite, which the
    ``measured`` sampling meets often: the DC gain itself moves) is pulled back towards the start (IPOPT
    point) or towards zero (start) by :data:`BACKOFF_STEPS` bisection steps, the best evaluated point kept.
    IPOPT is then restarted from the best points in rounds while they improve, and (with the ``measured``
    sampling, or delta_H > 0) the full-matrix NLP that keeps sym K > 0 (:func:`_polish_unique`) runs from
    the best ones.
    """
    nlp = _ReducedNLP(problem, sampling, bounds)
    evaluate_back = _evaluator(problem, sampling)
    search = _Search()
    zero = tuple(np.zeros_like(m) for m in seeds[0][1])
    found = []
    for label, mats in seeds:
        result, mats = evaluate_back(mats, zero)
        if result is None:
            continue
        search.offer(result, mats, label)
        found.append((result, mats, label))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            w, success = nlp.solve(nlp.start(mats, result[1], result[2]))
        search.runs += 1
        if w is None:
            continue
        checked, candidate = evaluate_back(nlp.matrices(w, bounds), mats)
        if checked is None:
            continue
        search.successes += success
        search.offer(checked, candidate, f"IPOPT from {label}")
        found.append((checked, candidate, f"IPOPT from {label}"))
    pool = list(found)
    for _ in range(RESTART_ROUNDS):
        found = _restart(nlp, bounds, evaluate_back, search, found)
        pool += found
        if not found:
            break
    if sampling is Sampling.MEASURED or bounds[2] > 0:
        _polish_unique(problem, sampling, bounds, nlp.relaxation, evaluate_back, search, pool)
    return search


def _restart(nlp: _ReducedNLP, bounds: tuple, evaluate_back: Callable, search: _Search, found: list) -> list:
    """IPOPT again from the :data:`RESTARTS` best points it reached (after a back-off they are not its KKT
    points); the ones that improved."""
    improved = []
    for checked, mats, label in sorted(found, key=lambda item: -item[0][0])[:RESTARTS]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            w, success = nlp.solve(nlp.start(mats, checked[1], checked[2]))
        search.runs += 1
        again, candidate = (None, mats) if w is None else evaluate_back(nlp.matrices(w, bounds), mats)
        if again is not None and again[0] > checked[0] * (1 + 1e-9):
            search.successes += success
            search.offer(again, candidate, f"IPOPT restarted from {label}")
            improved.append((again, candidate, label))
    return improved


def _distinct(items: list, count: int) -> list:
    """The first ``count`` items of ``items`` whose errors differ (relative 1e-6)."""
    chosen: list = []
    for item in items:
        if len(chosen) == count:
            break
        if all(abs(item[0][0] - other[0][0]) > 1e-6 * max(other[0][0], 1e-300) for other in chosen):
            chosen.append(item)
    return chosen


def _polish_unique(
    problem: FOProblem,
    sampling: Sampling,
    bounds: tuple,
    relaxation: float,
    evaluate_back: Callable,
    search: _Search,
    pool: list,
) -> None:
    """The full-matrix NLP with sym K >= eps I (:class:`~hfo_analysis.worstcase_unique.UniqueNLP`) from the
    :data:`POLISH_STARTS` best distinct points of ``pool`` and the :data:`POLISH_SEEDS` best of its starts (before
    the reduced NLP), each result re-evaluated independently."""
    nlp = UniqueNLP(problem, bounds, relaxation, sampling)
    ranked = sorted(pool, key=lambda item: -item[0][0])
    starts = [item for item in ranked if not item[2].startswith("IPOPT")]
    for checked, mats, label in _distinct(ranked, POLISH_STARTS) + _distinct(starts, POLISH_SEEDS):
        start = nlp.start(mats, checked[1])
        if start is None:
            continue
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            solved = nlp.solve(start)
        search.runs += 1
        if solved is None:
            continue
        A_hat, B_hat, H_hat = solved
        candidate = tuple(
            _into_ball(M, r) for M, r in zip((A_hat, B_hat, mats[2] if H_hat is None else H_hat), bounds, strict=True)
        )
        again, candidate = evaluate_back(candidate, mats)
        if again is not None:
            search.successes += 1
            search.offer(again, candidate, f"full-matrix NLP (sym K > 0 kept) from {label}")


def _random_starts(
    problem: FOProblem, sampling: Sampling, bounds: tuple[float, float, float], starts: int, seed: int
) -> list[tuple[str, tuple]]:
    """The ``starts`` best of :data:`SCREENED_SAMPLES` random points on the norm spheres (by their error)."""
    plant = problem.plant
    n, m, p = plant.n, plant.m, plant.p
    a, b, h = bounds
    rng = np.random.default_rng(seed)
    scored = []
    for index in range(max(starts, SCREENED_SAMPLES)):
        mats = (_sphere_point(rng, (n, n), a), _sphere_point(rng, (n, m), b), _sphere_point(rng, (p, m), h))
        try:
            value = fixed_point_error(problem, *mats, sampling=sampling)[0]
        except (SolverError, np.linalg.LinAlgError):
            value = -math.inf
        scored.append((value, index, mats))
    scored.sort(key=lambda item: (-item[0], item[1]))
    return [
        (f"random start {index} (best {rank + 1} of {len(scored)})", mats)
        for rank, (_, index, mats) in enumerate(scored[:starts])
    ]


def _assumption1_note(A: NDArray[np.float64], a: float) -> str:
    r_C = complex_stability_radius(A).value
    if a < r_C:
        return (
            f"delta_A = {a:g} < the complex stability radius {r_C:.6g} of A (<= ||A_hat||_2 <= ||A_hat||_F): "
            "A + A_hat is Hurwitz for every admissible A_hat, so Assumption 1 holds on the whole ball"
        )
    return (
        f"delta_A = {a:g} >= the complex stability radius {r_C:.6g} of A: some real perturbations of that size "
        "may make A + A_hat non-Hurwitz (the NLP does not exclude them); the maximiser's own spectrum is checked"
    )


def worst_case(
    problem: FOProblem,
    delta_A: float,
    delta_B: float,
    delta_H: float,
    *,
    sampling: Sampling | str | None = None,
    starts: int = 12,
    seed: int = 0,
    semantics: Semantics | None = None,
    verdict: bool = True,
) -> WorstCase:
    """Worst asymptotic error ||x_inf - x_tilde|| over ||A_hat||_F <= a, ||B_hat||_F <= b, ||H_hat||_F <= h.

    If a >= sigma_min(A), A + A_hat can be made singular (A_hat = -sigma_min u v^T) and the worst
    case is unbounded. Otherwise the reduced NLP (module notes) is solved by IPOPT from the
    structured starts and the ``starts`` best of :data:`SCREENED_SAMPLES` random points on the norm
    spheres; every result is
    re-evaluated by :func:`fixed_point_error` and the largest is reported with the upper bound of
    :func:`error_upper_bound`. Box, ball and polytope U are supported. ``verdict=False`` skips the
    closed-loop verdict at the maximiser (``converges`` is then None), which can cost far more than the
    search (an SDP per contraction level with the ``measured`` sampling).

    Raises
    ------
    ProblemError
        Negative bounds, or a nominal A that is not Hurwitz (Assumption 1, which Theorem 2 assumes: the
        nominal loop has no asymptotic error to perturb).
    SolverError
        If no start gives a well-defined fixed point.
    """
    sampling = parse_semantics(semantics, sampling=sampling).sampling
    a, b, h = bounds = _validate_bounds(delta_A, delta_B, delta_H)
    plant = problem.plant
    require_hurwitz(plant.A)
    n, m, p = plant.n, plant.m, plant.p
    zeros = (np.zeros((n, n)), np.zeros((n, m)), np.zeros((p, m)))
    common = {
        "nominal_error": fixed_point_error(problem, *zeros, sampling=sampling)[0],
        "sampling": sampling,
        "timer": _timer_effect(problem, sampling),
    }
    svd_A = np.linalg.svd(plant.A)
    if a >= svd_A[1][-1]:
        return _unbounded(problem, bounds, svd_A, common)
    upper = error_upper_bound(problem, a, b, h, sampling)
    seeds = _structured_starts(problem, bounds, svd_A) + _random_starts(problem, sampling, bounds, starts, seed)
    if upper.point is not None:
        seeds.append(("the branch-and-bound's best cell", _point_matrices(problem, bounds, *upper.point)))
    search = _search(problem, sampling, bounds, seeds)
    if search.best is None:
        raise SolverError(
            "worst case: no start gave a well-defined fixed point (Qu + H^T Qy (H + H_hat) is not positive "
            "definite for them: with delta_H >= lambda_min(Qu + H^T Qy H) / ||H^T Qy|| the perturbed loop may have "
            "no unique fixed point)"
        )
    error, mats, u_inf, x_inf, best_start = search.best
    upper = refined_upper_bound(upper, error, problem, bounds, sampling)
    if verdict:
        converges, detail, hurwitz = _verdict_for(problem, sampling, *mats)
    else:
        converges, detail = None, "not decided: the closed-loop verdict was skipped (verdict=False)"
        hurwitz = is_hurwitz(plant.A + mats[0], name="A + A_hat").holds
    method = (
        f"reduced NLP in (x, u, A_hat x, B_hat u, H_hat u, KKT multipliers of U) solved by IPOPT (CasADi, built "
        f"once) from {len(seeds) - starts} structured and the {starts} best of {max(starts, SCREENED_SAMPLES)} random "
        f"starts ({search.runs} solves); every "
        "result re-evaluated independently (active-set KKT for boxes and polytopes, the multiplier root for balls)"
    )
    return WorstCase(
        bounds=bounds,
        unbounded=False,
        error=float(error),
        A_hat=mats[0],
        B_hat=mats[1],
        H_hat=mats[2],
        u_inf=u_inf,
        x_inf=x_inf,
        converges=converges,
        converges_detail=detail,
        perturbed_hurwitz=hurwitz,
        starts=len(seeds),
        solves=search.runs,
        successful_solves=search.successes,
        method=method,
        upper=upper,
        best_start=best_start,
        notes=(_assumption1_note(plant.A, a), *_accuracy_notes(problem, float(error), upper)),
        **common,
    )


#: Condition number of K0 = Qu + H^T Qy H above which the fixed points are computed to a few digits at most.
ILL_CONDITIONED_GAIN = 1e12


def _accuracy_notes(problem: FOProblem, error: float, upper: UpperBound) -> tuple[str, ...]:
    """Warnings that ``error`` is inaccurate: K0 = Qu + H^T Qy H so ill-conditioned that double precision loses
    most digits of the fixed point (cond(K0) > :data:`ILL_CONDITIONED_GAIN`), and an achieved error above the
    certified upper bound (a rounding artefact of its floating-point evaluation, never a true error)."""
    objective, H = problem.objective, problem.H
    K0 = objective.Qu + H.T @ objective.Qy @ H
    condition = float(np.linalg.cond((K0 + K0.T) / 2))
    notes = []
    if not condition <= ILL_CONDITIONED_GAIN:
        digits = max(0.0, -math.log10(condition * np.finfo(float).eps))
        notes.append(
            f"cond(Qu + H^T Qy H) = {condition:.3g}: in double precision the fixed points (and so error) keep about "
            f"{digits:.0f} significant digits; error is a floating-point estimate"
        )
    certified = upper.certified_value
    if certified is not None and error > certified:
        notes.append(
            f"the achieved error {error:.10g} exceeds the certified upper bound {certified:.10g}: its floating-point "
            "evaluation is inaccurate here (not a true error); the certified bound holds"
        )
    return tuple(notes)
