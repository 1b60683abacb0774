"""The sharp closed-loop verdict: does every solution of H_FO converge to the optimum?

Theorem 1 bounds ||x - x_tilde|| by a radius r that never falls below M ||B|| d_U / rho and says
nothing about whether the loop actually converges. This module decides it from the structure of
H_FO itself. Between two input changes (Case (ii) jumps) y_s is held, so the k inner iterations
of G1 (eq. (g1def)) are an affine map of z (projection aside); over one input period the
composition is a linear recursion in the inputs:

* ``post_jump`` (y_s = H u_p + d): order one, e_{p+1} = T_k e_p;
* ``pre_jump`` (y_s = H u_{p-1} + d, eq. (g2def) as written): order two, on (e_p, e_{p-1});
* ``measured`` (y_s = Psi x + d): the plant state enters, on (x_p, e_p), and the map also
  depends on the period length r.

The admissible numbers k of inner iterations per period follow from tau_comp, the reset interval
[tau_min, tau_max] (both scaled by the timer rates under perturbation), the free-running compute
timer and the Case (iii) order: G1 events lie on a lattice of spacing tau_comp that input changes
do not reset, so a period of length r holds floor or ceil of r / tau_comp of them.

The verdict is

* ``False`` when an admissible periodic solution (found by a small LP on the input-change times)
  has a period map with spectral radius > 1: the optimum is unstable for it;
* ``True`` when a certificate covers every solution: for one input and an interval U, the period
  maps are computed exactly in rational arithmetic as piecewise-linear maps of U (projection
  included) and shown to be contractions towards u_tilde for every k;
* ``None`` otherwise, with what was proven: typically a common quadratic Lyapunov function
  (SDP, exactly verified) for the linearisation at u_tilde, i.e. local exponential convergence
  for every admissible sequence of iteration counts.

Linearisation and the projection: at an interior optimum the period map is exactly affine near
u_tilde. On the boundary of a polytope with strict complementarity the projection is locally the
orthogonal projection onto the active face, which is inserted into every step. On the sphere of a
ball the projection's derivative is used (not rational: such certificates are numerical only).
"""

from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field
from fractions import Fraction

import cvxpy as cp
import flint
import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.optimize import linprog

from .budget import check_verdict
from .certify import (
    as_fmpq,
    as_fmpq_mat,
    exact_dc_gain,
    fmpq_to_float,
    identity_fmpq_mat,
    is_positive_definite_exact,
    rounded_fmpq_mat,
    sqrt_upper,
)
from .errors import SolverError
from .model import SIMULTANEITY_TOLERANCE, Case3Order, HybridFO, Sampling
from .problem import FOProblem
from .sets import Ball, Box, Polytope

__all__ = [
    "IterationCounts",
    "Linearization",
    "ConvergenceVerdict",
    "iteration_counts",
    "PeriodicPattern",
    "periodic_pattern",
    "linearize",
    "period_map",
    "closed_loop_verdict",
]

#: Longest periodic pattern of iteration counts searched for a divergent admissible solution.
MAX_PATTERN_LENGTH = 3


@dataclass(frozen=True)
class IterationCounts:
    """Admissible numbers of G1 jumps between two consecutive G2 jumps.

    Attributes
    ----------
    k_min, k_max
        Every period holds between k_min and k_max inner iterations.
    constant
        Counts k that a solution can repeat forever (k tau_comp in the reset interval).
    tau_comp, period_low, period_high
        Spacing of the G1 events and the range of period lengths, in seconds of ordinary time.
    order
        The Case (iii) order used to count coincident events.
    """

    k_min: int
    k_max: int
    constant: tuple[int, ...]
    tau_comp: float
    period_low: float
    period_high: float
    order: Case3Order

    @property
    def all(self) -> tuple[int, ...]:
        """Every count between k_min and k_max."""
        return tuple(range(self.k_min, self.k_max + 1))


def iteration_counts(model: HybridFO, order: Case3Order | str = Case3Order.G1_FIRST) -> IterationCounts:
    """Admissible inner-iteration counts per input period (Assumption 2 gives k_min >= ell).

    G1 events are spaced tau_comp / rate_g apart and are not reset by G2; an input period lasts
    r in [tau_min, tau_max] / rate_c. A half-open window of length r holds floor(r / tau_comp)
    or ceil(r / tau_comp) lattice points, so k_min = floor(tau_min / tau_comp) and
    k_max = ceil(tau_max / tau_comp) (ratios within 1e-9 of an integer count as that integer,
    as coincident timers do in the simulator).
    """
    order = Case3Order(order)
    spacing = model.tau_comp / model.rate_g
    low, high = model.tau_c_low / model.rate_c, model.tau_c_high / model.rate_c
    tol = SIMULTANEITY_TOLERANCE
    k_min = math.floor(low / spacing + tol)
    k_max = math.ceil(high / spacing - tol)
    constant = tuple(k for k in range(k_min, k_max + 1) if low * (1 - tol) <= k * spacing <= high * (1 + tol))
    return IterationCounts(k_min, k_max, constant, spacing, low, high, order)


@dataclass(frozen=True)
class PeriodicPattern:
    """An admissible periodic solution's timing: inner-iteration counts and period lengths.

    Starting right after an input change with the compute timer at ``tau_g_at_change`` and
    resetting tau_c to ``periods`` cyclically reproduces ``counts`` cyclically.
    """

    counts: tuple[int, ...]
    periods: tuple[float, ...]
    tau_g_at_change: float


def periodic_pattern(counts: IterationCounts, pattern: tuple[int, ...]) -> PeriodicPattern | None:
    """The timing of a periodic solution with inner-iteration ``pattern``, or ``None`` if none is admissible.

    In units of tau_comp, with G1 events at the integers, the input-change times T_i must satisfy
    K_i <= T_i < K_i + 1 (G1 first: a coincident event counts for the period it ends) or
    K_i - 1 < T_i <= K_i (G2 first), with K_i the partial sums of ``pattern``, period lengths
    T_{i+1} - T_i in the reset interval, and T_L = T_0 + K_L so that the pattern repeats. This is
    an LP feasibility problem in T_0 .. T_{L-1}.
    """
    length = len(pattern)
    partial = np.concatenate([[0], np.cumsum(pattern)])
    a = counts.period_low / counts.tau_comp * (1 - SIMULTANEITY_TOLERANCE)
    b = counts.period_high / counts.tau_comp * (1 + SIMULTANEITY_TOLERANCE)
    margin = 1e-7
    if counts.order is Case3Order.G1_FIRST:
        bounds = [(partial[i], partial[i] + 1 - margin) for i in range(length)]
    else:
        bounds = [(partial[i] - 1 + margin, partial[i]) for i in range(length)]
    rows, rhs = [], []
    for i in range(length):
        row = np.zeros(length)
        row[i] -= 1.0
        offset = 0.0
        if i + 1 < length:
            row[i + 1] += 1.0
        else:
            row[0] += 1.0
            offset = partial[length]
        rows += [row, -row]
        rhs += [b - offset, -(a - offset)]
    result = linprog(np.zeros(length), A_ub=np.array(rows), b_ub=np.array(rhs), bounds=bounds, method="highs")
    if result.status != 0:
        return None
    times = np.append(result.x, result.x[0] + partial[length])
    start = result.x[0]
    next_event = (1.0 - start) if counts.order is Case3Order.G1_FIRST else -start
    # the LP allowed the simulator's simultaneity tolerance; the periods themselves stay in range
    periods = tuple(float(r) for r in np.clip(np.diff(times) * counts.tau_comp, counts.period_low, counts.period_high))
    return PeriodicPattern(tuple(pattern), periods, float(next_event * counts.tau_comp))


@dataclass(frozen=True, eq=False)
class Linearization:
    """The loop's fixed point and the derivative of one projected-gradient step there.

    Attributes
    ----------
    u, ys, x
        Fixed point: input, sampled output and plant state.
    step_jacobian
        Derivative J of z -> Pi_U[z - gamma grad] at the fixed point with respect to the point
        projected (identity for an interior optimum).
    step_jacobian_exact
        The same as a rational matrix when it is rational (interior, box or polytope face).
    scope
        What the linearisation covers, in one sentence.
    degenerate
        True when a constraint is weakly active (zero multiplier): the projection is not
        differentiable there and the linearisation is only one of its one-sided derivatives.
    """

    u: NDArray[np.float64]
    ys: NDArray[np.float64]
    x: NDArray[np.float64]
    step_jacobian: NDArray[np.float64]
    step_jacobian_exact: flint.fmpq_mat | None
    scope: str
    interior: bool
    degenerate: bool


def _fixed_point(problem: FOProblem, model: HybridFO) -> NDArray[np.float64]:
    """u_inf with u = Pi_U[u - gamma(Qu u + H_g^T Qy (H_s u + d - yhat))] (nominal: u_tilde)."""
    H_s = _sample_gain(model)
    if not model.perturbed:
        return problem.optimum.u
    matrix = model.Qu + model.H_gradient.T @ model.Qy @ H_s
    offset = model.H_gradient.T @ model.Qy @ (model.d - model.yhat)
    step = 1.0 / np.linalg.norm(matrix, 2) ** 2 * float(np.min(np.linalg.eigvalsh((matrix + matrix.T) / 2)))
    if step <= 0:
        raise SolverError("loop fixed point: Qu + H^T Qy (H + H_hat) is not positive definite; no unique fixed point")
    u = model.input_set.project(np.zeros(matrix.shape[0]))
    for _ in range(200000):
        new = model.input_set.project(u - step * (matrix @ u + offset))
        if np.linalg.norm(new - u) <= 1e-14 * (1 + np.linalg.norm(u)):
            return new
        u = new
    raise SolverError("loop fixed point: projected iteration did not converge")


def _sample_gain(model: HybridFO) -> NDArray[np.float64]:
    """The steady-state gain the samples follow: H_s (pre/post) or the plant's own -Psi A^-1 B."""
    if model.sampling is Sampling.MEASURED:
        return -model.Psi @ np.linalg.solve(model.A, model.B)
    return model.H_sample


def _exact_projector(rows: NDArray[np.float64]) -> flint.fmpq_mat | None:
    """I - G^T (G G^T)^-1 G exactly, or ``None`` when the rows are dependent."""
    G = as_fmpq_mat(rows)
    gram = G * G.transpose()
    if gram.rank() < rows.shape[0]:
        return None
    m = rows.shape[1]
    return identity_fmpq_mat(m) - G.transpose() * gram.inv() * G


def linearize(problem: FOProblem, model: HybridFO) -> Linearization:
    """Fixed point of the loop and the derivative of one G1 step there (see module notes)."""
    u = _fixed_point(problem, model)
    ys = _sample_gain(model) @ u + model.d
    x = -np.linalg.solve(model.A, model.B @ u)
    v = u - model.gamma * model.gradient(u, ys)
    m = u.size
    input_set = model.input_set
    tol = 1e-9 * (1 + np.linalg.norm(u))
    if isinstance(input_set, Ball):
        offset = v - input_set.center
        distance = float(np.linalg.norm(offset))
        if np.linalg.norm(u - input_set.center) < input_set.radius - tol:
            return Linearization(u, ys, x, np.eye(m), identity_fmpq_mat(m), "interior optimum", True, False)
        if distance <= input_set.radius + tol:
            return Linearization(u, ys, x, np.eye(m), None, "optimum on the sphere with zero gradient", False, True)
        normal = offset / distance
        jacobian = input_set.radius / distance * (np.eye(m) - np.outer(normal, normal))
        return Linearization(
            u, ys, x, jacobian, None, "optimum on the sphere: derivative of the projection", False, False
        )
    polytope = input_set.as_polytope() if isinstance(input_set, Box) else input_set
    assert isinstance(polytope, Polytope)
    slack = polytope.h - polytope.G @ u
    active = slack <= tol * (1 + np.abs(polytope.h))
    if not np.any(active):
        return Linearization(u, ys, x, np.eye(m), identity_fmpq_mat(m), "interior optimum", True, False)
    G_a = polytope.G[active]
    multipliers, *_ = np.linalg.lstsq(G_a.T, v - u, rcond=None)
    strong = multipliers > 1e-9 * (1 + np.max(np.abs(multipliers)))
    degenerate = bool(np.any(~strong))
    G_s = G_a[strong]
    if G_s.shape[0] == 0:
        return Linearization(
            u, ys, x, np.eye(m), identity_fmpq_mat(m), "optimum on the boundary with zero multipliers", False, True
        )
    basis = scipy.linalg.null_space(G_s)
    jacobian = basis @ basis.T
    scope = f"optimum on a face of U ({G_s.shape[0]} strongly active constraint(s)): projection onto the face"
    return Linearization(u, ys, x, jacobian, _exact_projector(G_s), scope, False, degenerate)


def _exact_data(model: HybridFO, linearization: Linearization):
    """(a, B_coupling, J) exactly: a = I - gamma Qu, B = gamma H_g^T Qy H_s, J the step Jacobian.

    Nominal H is recomputed exactly from A, B, Psi; under perturbation the stored floating-point
    H and H + H_hat are used as given.
    """
    gamma = as_fmpq(model.gamma)
    m = model.Qu.shape[0]
    a = identity_fmpq_mat(m) - gamma * as_fmpq_mat(model.Qu)
    H_g, H_s = _exact_gains(model)
    coupling = gamma * H_g.transpose() * as_fmpq_mat(model.Qy) * H_s
    return a, coupling, linearization.step_jacobian_exact


def _exact_gains(model: HybridFO) -> tuple[flint.fmpq_mat, flint.fmpq_mat]:
    """(H_g, H_s): the gradient's H and the samples' H as rationals (post_jump / pre_jump).

    Nominal: both are H = -Psi A^{-1} B recomputed exactly from A, B, Psi; under perturbation the
    stored floating-point H and H + H_hat are used as given.
    """
    if model.perturbed:
        return as_fmpq_mat(model.H_gradient), as_fmpq_mat(model.H_sample)
    H = exact_dc_gain(model.A, model.B, model.Psi)
    return H, H


def _iterate(step_jacobian, a, coupling_to_state, start, k):
    """Z_k with Z_0 = start and Z_{i+1} = J (a Z_i - coupling_to_state) (works for floats and rationals)."""
    Z = start
    for _ in range(k):
        Z = (
            step_jacobian * (a * Z - coupling_to_state)
            if isinstance(Z, flint.fmpq_mat)
            else step_jacobian @ (a @ Z - coupling_to_state)
        )
    return Z


def period_map(
    model: HybridFO, linearization: Linearization, k: int, period: float | None = None
) -> NDArray[np.float64]:
    """Linearised map of one input period with ``k`` inner iterations (floating point).

    post_jump: e_{p+1} = T_k e_p on e = u - u*; pre_jump: on (e_p, e_{p-1});
    measured: on (x_p - x*, e_p), which needs the period length ``period``.
    """
    m = model.Qu.shape[0]
    a = np.eye(m) - model.gamma * model.Qu
    J = linearization.step_jacobian
    gradient_gain = model.gamma * model.H_gradient.T @ model.Qy
    if model.sampling is Sampling.POST_JUMP:
        return _iterate(J, a, gradient_gain @ model.H_sample, np.eye(m), k)
    if model.sampling is Sampling.PRE_JUMP:
        old = np.hstack([np.zeros((m, m)), np.eye(m)])
        new_input = _iterate(J, a, gradient_gain @ model.H_sample @ old, np.hstack([np.eye(m), np.zeros((m, m))]), k)
        return np.vstack([new_input, np.hstack([np.eye(m), np.zeros((m, m))])])
    if period is None:
        raise ValueError("period_map: measured sampling needs the period length")
    n = model.A.shape[0]
    block = scipy.linalg.expm(np.block([[model.A, model.B], [np.zeros((m, n + m))]]) * period)
    state = np.hstack([np.eye(n), np.zeros((n, m))])
    new_input = _iterate(J, a, gradient_gain @ model.Psi @ state, np.hstack([np.zeros((m, n)), np.eye(m)]), k)
    return np.vstack([block[:n, :], new_input])


def _exact_period_map(model: HybridFO, linearization: Linearization, k: int) -> flint.fmpq_mat | None:
    """The post_jump / pre_jump period map in exact rational arithmetic (None if J is irrational)."""
    a, coupling, J = _exact_data(model, linearization)
    if J is None:
        return None
    m = model.Qu.shape[0]
    if model.sampling is Sampling.POST_JUMP:
        return _iterate(J, a, coupling, identity_fmpq_mat(m), k)
    zero = flint.fmpq_mat(m, m)
    eye = identity_fmpq_mat(m)
    first = _hstack_q(eye, zero)
    new_input = _iterate(J, a, coupling * _hstack_q(zero, eye), first, k)
    return _vstack_q(new_input, first)


def _hstack_q(left: flint.fmpq_mat, right: flint.fmpq_mat) -> flint.fmpq_mat:
    rows = [left.table()[i] + right.table()[i] for i in range(left.nrows())]
    return flint.fmpq_mat(rows)


def _vstack_q(top: flint.fmpq_mat, bottom: flint.fmpq_mat) -> flint.fmpq_mat:
    return flint.fmpq_mat(top.table() + bottom.table())


def _spectral_radius(matrix: NDArray[np.float64]) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


@dataclass(frozen=True)
class DivergenceWitness:
    """An admissible periodic solution whose linearised period map has spectral radius > 1."""

    pattern: PeriodicPattern
    radius_per_period: float

    @property
    def counts(self) -> tuple[int, ...]:
        return self.pattern.counts

    @property
    def periods(self) -> tuple[float, ...]:
        return self.pattern.periods

    def describe(self) -> str:
        periods = ", ".join(f"{r:.4g}" for r in self.periods)
        counts = ", ".join(str(k) for k in self.counts)
        kind = "constant period" if len(self.counts) == 1 else "periodic pattern of periods"
        return (
            f"{kind} {periods} s with {counts} inner iteration(s): spectral radius "
            f"{self.radius_per_period:.4g} per input period > 1"
        )


def _search_divergence(model: HybridFO, linearization: Linearization, counts: IterationCounts):
    """The worst admissible periodic pattern (largest spectral radius per period) up to length 3."""
    best: DivergenceWitness | None = None
    for length in range(1, MAX_PATTERN_LENGTH + 1):
        for pattern in itertools.product(counts.all, repeat=length):
            if length > 1 and len(set(pattern)) == 1:
                continue
            timing = periodic_pattern(counts, pattern)
            if timing is None:
                continue
            maps = [period_map(model, linearization, k, r) for k, r in zip(pattern, timing.periods, strict=True)]
            product = maps[0]
            for step in maps[1:]:
                product = step @ product
            radius = _spectral_radius(product) ** (1.0 / length)
            if best is None or radius > best.radius_per_period:
                best = DivergenceWitness(timing, radius)
    return best


@dataclass(frozen=True, eq=False)
class LyapunovCertificate:
    """A common quadratic Lyapunov function V(e) = e^T P e for all period maps T_k.

    ``T_k^T P T_k <= c^2 P`` for every k: ||e_{p+1}||_P <= c ||e_p||_P for every sequence of
    counts; ``certified`` when the inequalities were verified exactly in rationals.
    """

    contraction: float
    P: NDArray[np.float64]
    certified: bool
    method: str


def _common_lyapunov(
    model: HybridFO, linearization: Linearization, counts: IterationCounts
) -> LyapunovCertificate | None:
    """Smallest c < 1 with a common P (SDP bisection, Clarabel), then exact verification."""
    maps = [period_map(model, linearization, k) for k in counts.all]
    dim = maps[0].shape[0]
    P = cp.Variable((dim, dim), symmetric=True)
    rate = cp.Parameter(nonneg=True)
    constraints = [P >> np.eye(dim)] + [rate * P - T.T @ P @ T >> 0 for T in maps]
    problem = cp.Problem(cp.Minimize(0), constraints)

    def feasible(c: float) -> NDArray[np.float64] | None:
        rate.value = c * c
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # an inaccurate status counts as infeasible
                problem.solve(solver=cp.CLARABEL)
        except cp.SolverError:
            return None
        return P.value if problem.status == cp.OPTIMAL else None

    lower = max(_spectral_radius(T) for T in maps)
    if lower >= 1.0 or feasible(1.0 - 1e-9) is None:
        return None
    upper = 1.0
    for _ in range(30):
        middle = 0.5 * (lower + upper)
        if feasible(middle) is not None:
            upper = middle
        else:
            lower = middle
        if upper - lower < 1e-6:
            break
    exact_maps = [_exact_period_map(model, linearization, k) for k in counts.all]
    for attempt in range(6):
        c = upper + (1.0 - upper) * (0.02 * 2**attempt if attempt else 0.01)
        c = min(c, 1.0 - 1e-9)
        candidate = feasible(c)
        if candidate is None:
            continue
        if any(T is None for T in exact_maps):
            return LyapunovCertificate(
                c, candidate, False, "SDP (cvxpy + Clarabel), not verified: irrational projection derivative"
            )
        P_q = rounded_fmpq_mat((candidate + candidate.T) / 2)
        c2 = as_fmpq(Fraction(c * c).limit_denominator(2**40))
        if c2 >= 1:
            continue
        if is_positive_definite_exact(P_q) and all(
            is_positive_definite_exact(c2 * P_q - T.transpose() * P_q * T) for T in exact_maps
        ):
            c_bound = sqrt_upper(c2)
            return LyapunovCertificate(
                c_bound, candidate, True, "SDP (cvxpy + Clarabel), verified exactly in rationals (python-flint)"
            )
    return LyapunovCertificate(
        upper, feasible(min(1.0 - 1e-9, upper * 1.001)), False, "SDP (cvxpy + Clarabel), exact verification failed"
    )


# -- exact global argument for one input and an interval U ----------------------------------------


def _clamp_affine(points: list[flint.fmpq], values: list[flint.fmpq], slope_z, coupling, shift, lo, hi):
    """Piecewise-linear g(u) = clamp(slope_z f(u) - coupling u + shift, lo, hi) from f on ``points``."""
    new_points, new_values = [], []
    for index in range(len(points)):
        u = points[index]
        w = slope_z * values[index] - coupling * u + shift
        if index > 0:
            u0 = points[index - 1]
            w0 = slope_z * values[index - 1] - coupling * u0 + shift
            for bound in (lo, hi):
                if (w0 - bound) * (w - bound) < 0:
                    crossing = u0 + (bound - w0) * (u - u0) / (w - w0)
                    new_points.append(crossing)
                    new_values.append(bound)
        new_points.append(u)
        new_values.append(min(max(w, lo), hi))
    order = sorted(range(len(new_points)), key=lambda i: new_points[i])
    return [new_points[i] for i in order], [new_values[i] for i in order]


def _global_scalar_contraction(model: HybridFO, counts: IterationCounts) -> flint.fmpq | None:
    """max over k and u in U of |F_k(u) - u*| / |u - u*|, exactly (post_jump, m = 1, interval U).

    F_k is the period map with the projection, a continuous piecewise-linear map of U computed in
    rational arithmetic; on each linear piece the ratio is monotone, so its maximum is attained at
    a breakpoint or as the slope at u*. Under perturbation u* is the loop's own fixed point
    (gradient with H, samples with H + H_hat); ``None`` if Qu + H^T Qy (H + H_hat) <= 0.
    """
    input_set = model.input_set
    if model.sampling is not Sampling.POST_JUMP or isinstance(input_set, Ball):
        return None
    polytope = input_set.as_polytope() if isinstance(input_set, Box) else input_set
    q = as_fmpq
    ratios = [q(h) / q(g) for g, h in zip(polytope.G[:, 0], polytope.h, strict=True)]
    lo = max(r for r, g in zip(ratios, polytope.G[:, 0], strict=True) if g < 0)
    hi = min(r for r, g in zip(ratios, polytope.G[:, 0], strict=True) if g > 0)
    gamma = q(model.gamma)
    H_g, H_s = _exact_gains(model)
    Qy = as_fmpq_mat(model.Qy)
    d = as_fmpq_mat(model.d.reshape(-1, 1))
    yhat = as_fmpq_mat(model.yhat.reshape(-1, 1))
    qu = q(model.Qu[0, 0])
    hqh = (H_g.transpose() * Qy * H_s)[0, 0]
    hqc = (H_g.transpose() * Qy * (d - yhat))[0, 0]
    if qu + hqh <= 0:
        return None
    unconstrained = -hqc / (qu + hqh)
    star = min(max(unconstrained, lo), hi)
    slope_z, coupling, shift = 1 - gamma * qu, gamma * hqh, -gamma * hqc
    worst = flint.fmpq(0)
    for k in counts.all:
        points = [lo, hi] + ([star] if lo < star < hi else [])
        points.sort()
        values = list(points)
        for _ in range(k):
            points, values = _clamp_affine(points, values, slope_z, coupling, shift, lo, hi)
        for index, u in enumerate(points):
            if u != star:
                worst = max(worst, abs(values[index] - star) / abs(u - star))
            for neighbour in (index - 1, index + 1):
                if u == star and 0 <= neighbour < len(points):
                    worst = max(worst, abs((values[neighbour] - values[index]) / (points[neighbour] - u)))
    return worst


@dataclass(frozen=True, eq=False)
class ConvergenceVerdict:
    """Whether every solution of H_FO converges to the optimum, and why.

    Attributes
    ----------
    holds
        True (certificate for every solution), False (divergent admissible solution) or None.
    detail
        One or two sentences a control engineer understands.
    counts
        Admissible inner-iteration counts.
    witness
        The divergent admissible periodic solution, when found.
    certificate
        The common quadratic Lyapunov function of the linearisation, when found.
    global_contraction
        Exact worst ratio |F_k(u) - u*| / |u - u*| over U (one input, interval U, post_jump).
    linearization
        Fixed point and step derivative.
    """

    holds: bool | None
    detail: str
    sampling: Sampling
    counts: IterationCounts
    linearization: Linearization
    max_constant_radius: float
    witness: DivergenceWitness | None = None
    certificate: LyapunovCertificate | None = None
    global_contraction: float | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict:
        """JSON-ready summary (the ``value`` of the ``closed_loop_convergence`` check)."""
        return {
            "sampling": self.sampling.value,
            "iteration_counts": list(self.counts.all),
            "constant_counts": list(self.counts.constant),
            "max_spectral_radius_constant_counts": self.max_constant_radius,
            "witness": None
            if self.witness is None
            else {
                "counts": list(self.witness.counts),
                "periods": list(self.witness.periods),
                "tau_g_at_input_change": self.witness.pattern.tau_g_at_change,
                "spectral_radius_per_period": self.witness.radius_per_period,
            },
            "lyapunov_contraction": None if self.certificate is None else self.certificate.contraction,
            "lyapunov_certified": None if self.certificate is None else self.certificate.certified,
            "global_contraction": self.global_contraction,
            "fixed_point_u": self.linearization.u.tolist(),
            "linearization_scope": self.linearization.scope,
        }


def closed_loop_verdict(
    problem: FOProblem,
    sampling: Sampling | str = Sampling.PRE_JUMP,
    case3: Case3Order | str = Case3Order.G1_FIRST,
    perturbed: bool = False,
) -> ConvergenceVerdict:
    """Decide whether every solution of H_FO (or H_FO^iota) converges (see the module notes).

    Parameters
    ----------
    problem
        The problem; A must be Hurwitz and invertible.
    sampling, case3, perturbed
        The semantics, as in :func:`~hfo_analysis.simulate.simulate`.
    """
    check_verdict(problem, perturbed)
    model = HybridFO.from_problem(problem, perturbed=perturbed, sampling=sampling)
    counts = iteration_counts(model, case3)
    lin = linearize(problem, model)
    constant_radii = [
        _spectral_radius(period_map(model, lin, k, k * counts.tau_comp)) for k in (counts.constant or counts.all)
    ]
    max_constant = max(constant_radii)
    witness = _search_divergence(model, lin, counts)
    common = {"sampling": model.sampling, "counts": counts, "linearization": lin, "max_constant_radius": max_constant}
    if witness is not None and witness.radius_per_period > 1 + 1e-9:
        detail = (
            f"diverges: an admissible solution, {witness.describe()}, moves away from the optimum u* = {_fmt(lin.u)}"
        )
        if lin.degenerate:
            detail += " (degenerate active set: the linearisation is one-sided)"
        return ConvergenceVerdict(False, detail, witness=witness, **common)
    counts_text = f"{counts.k_min}..{counts.k_max} inner iterations per input period"
    if model.sampling is Sampling.MEASURED:
        radius = witness.radius_per_period if witness else max_constant
        detail = (
            f"undecided: no divergent admissible periodic solution found (largest spectral radius {radius:.4g}), "
            "and the measured-output loop depends on the period length, so no certificate is attempted"
        )
        return ConvergenceVerdict(None, detail, witness=witness, **common)
    certificate = _common_lyapunov(model, lin, counts)
    global_ratio = None
    if problem.plant.m == 1:
        exact = _global_scalar_contraction(model, counts)
        global_ratio = None if exact is None else fmpq_to_float(exact)
    if global_ratio is not None and global_ratio < 1:
        detail = (
            f"converges for every solution: with {counts_text}, each period map (projection included, exact "
            f"rational arithmetic) contracts towards u* = {_fmt(lin.u)} by at least {global_ratio:.4g} on all of U"
        )
        return ConvergenceVerdict(
            True, detail, certificate=certificate, global_contraction=global_ratio, witness=witness, **common
        )
    if certificate is not None and certificate.contraction < 1:
        status = "exactly verified" if certificate.certified else "numerical, not verified"
        detail = (
            f"undecided globally; locally exponentially stable: a common quadratic Lyapunov function ({status}) "
            f"contracts the linearised loop by {certificate.contraction:.4g} per input period for every sequence of "
            f"{counts_text} ({lin.scope}); convergence from far away (projection active) is not certified"
        )
        if global_ratio is not None:
            detail += f"; the exact global ratio on U is {global_ratio:.4g} >= 1"
        return ConvergenceVerdict(
            None, detail, certificate=certificate, global_contraction=global_ratio, witness=witness, **common
        )
    radius = witness.radius_per_period if witness else max_constant
    detail = (
        f"undecided: every admissible periodic solution searched has spectral radius <= 1 (largest {radius:.4g}), "
        f"but no common quadratic Lyapunov function exists for {counts_text}"
    )
    return ConvergenceVerdict(None, detail, witness=witness, global_contraction=global_ratio, **common)


def _fmt(values: NDArray[np.float64]) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in np.ravel(values)) + "]"
