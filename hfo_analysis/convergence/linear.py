"""The loop's fixed point and its linearisation: one input period as a linear map.

Between two input changes y_s is held, so the k inner iterations of G1 are an affine map of z
(projection aside) and one input period is a linear recursion in the inputs (see
:mod:`hfo_analysis.convergence`). At an interior optimum the period map is exactly affine near
u_tilde; on the boundary of a polytope with strict complementarity the projection is locally the
orthogonal projection onto the active face; on the sphere of a ball its derivative is used (not
rational: such linearisations are numerical only).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from fractions import Fraction

import cvxpy as cp
import flint
import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from ..certify import (
    as_fmpq,
    as_fmpq_mat,
    exact_dc_gain,
    identity_fmpq_mat,
    is_positive_definite_exact,
    rounded_fmpq_mat,
    sqrt_upper,
)
from ..errors import ProblemError
from ..lti import dc_gain, steady_state
from ..model import HybridFO, Sampling
from ..problem import FOProblem
from ..sets import Ball, Box, Polytope
from ..variational import solve_vi
from .timing import IterationCounts

__all__ = [
    "Linearization",
    "LyapunovCertificate",
    "linearize",
    "period_map",
    "exact_period_maps",
    "exact_step_data",
    "exact_gains",
    "spectral_radius",
    "local_common_lyapunov",
    "ExactFixedPoint",
    "exact_fixed_point",
]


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
    """u_inf with u = Pi_U[u - gamma(Qu u + H_g^T Qy (H_s u + d - yhat))] (nominal: u_tilde), by
    :func:`~hfo_analysis.variational.solve_vi` (the KKT conditions on each active set of a box or polytope,
    the multiplier root of a ball, else the projected iteration)."""
    if not model.perturbed:
        return problem.optimum.u
    H_s = _sample_gain(model)
    matrix = model.Qu + model.H_gradient.T @ model.Qy @ H_s
    offset = model.H_gradient.T @ model.Qy @ (model.d - model.yhat)
    return solve_vi(matrix, offset, model.input_set)


@dataclass(frozen=True, eq=False)
class ExactFixedPoint:
    """The loop's fixed point u* in exact rationals, verified, with v* - u* = -gamma grad (the normal n*).

    u* = Pi_U(v*) with v* = u* - gamma (Qu u* + H_g^T Qy (H_s u* + d - yhat)): -(v* - u*) / gamma
    is the gradient, and v* - u* lies in the normal cone of U at u*.
    """

    u: flint.fmpq_mat
    normal: flint.fmpq_mat


def exact_fixed_point(model: HybridFO, u: NDArray[np.float64]) -> ExactFixedPoint | None:
    """u* exactly from the active set of the float fixed point ``u`` (KKT solved and checked exactly).

    Box and polytope: the active constraints' KKT system solved in rationals, then feasibility and
    the multipliers' signs verified exactly. Ball: only an interior u* (rational). ``None`` when
    the verification fails (degenerate or mis-identified active set, or u* on a sphere).
    """
    H_g, H_s = exact_gains(model)
    Qy = as_fmpq_mat(model.Qy)
    M = as_fmpq_mat(model.Qu) + H_g.transpose() * Qy * H_s
    f = H_g.transpose() * Qy * (as_fmpq_mat(model.d.reshape(-1, 1)) - as_fmpq_mat(model.yhat.reshape(-1, 1)))
    m = M.nrows()
    gamma = as_fmpq(model.gamma)
    input_set = model.input_set
    if isinstance(input_set, Ball):
        if M.det() == 0:
            return None
        u_q = M.solve(-f)
        offset = u_q - as_fmpq_mat(input_set.center.reshape(-1, 1))
        if (offset.transpose() * offset)[0, 0] >= as_fmpq(input_set.radius) ** 2:
            return None
        return ExactFixedPoint(u_q, flint.fmpq_mat(m, 1))
    polytope = input_set.as_polytope() if isinstance(input_set, Box) else input_set
    G, h = as_fmpq_mat(polytope.G), as_fmpq_mat(polytope.h.reshape(-1, 1))
    slack = polytope.h - polytope.G @ u
    active = [i for i in range(slack.size) if slack[i] <= 1e-9 * (1 + abs(polytope.h[i]))]
    size = m + len(active)
    kkt = flint.fmpq_mat(size, size)
    rhs = flint.fmpq_mat(size, 1)
    for i in range(m):
        rhs[i, 0] = -f[i, 0]
        for j in range(m):
            kkt[i, j] = M[i, j]
    for row, a in enumerate(active):
        rhs[m + row, 0] = h[a, 0]
        for j in range(m):
            kkt[m + row, j] = G[a, j]
            kkt[j, m + row] = G[a, j]
    if kkt.det() == 0:
        return None
    solution = kkt.solve(rhs)
    u_q = flint.fmpq_mat([[solution[i, 0]] for i in range(m)])
    if any(solution[m + row, 0] < 0 for row in range(len(active))):
        return None
    residual = h - G * u_q
    if any(residual[i, 0] < 0 for i in range(residual.nrows())):
        return None
    return ExactFixedPoint(u_q, -gamma * (M * u_q + f))


def _sample_gain(model: HybridFO) -> NDArray[np.float64]:
    """The steady-state gain the samples follow: H_s (pre/post) or the plant's own -Psi A^-1 B."""
    if model.sampling is Sampling.MEASURED:
        return dc_gain(model.A, model.B, model.Psi)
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
    x = steady_state(model.A, model.B, u)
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
    if not isinstance(polytope, Polytope):
        raise ProblemError(f"input_set: expected a box, ball or polytope, found {type(input_set).__name__}")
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


def exact_step_data(model: HybridFO) -> tuple[flint.fmpq_mat, flint.fmpq_mat]:
    """(a, C) exactly: a = I - gamma Qu and C = gamma H_g^T Qy H_s (post_jump / pre_jump).

    One gradient step with y_s = H_s u + d held is z -> Pi_U[a z - C u + const].
    """
    gamma = as_fmpq(model.gamma)
    m = model.Qu.shape[0]
    a = identity_fmpq_mat(m) - gamma * as_fmpq_mat(model.Qu)
    H_g, H_s = exact_gains(model)
    return a, gamma * H_g.transpose() * as_fmpq_mat(model.Qy) * H_s


def exact_gains(model: HybridFO) -> tuple[flint.fmpq_mat, flint.fmpq_mat]:
    """(H_g, H_s): the gradient's H and the steady-state gain the samples follow, as rationals.

    Nominal: both are H = -Psi A^{-1} B recomputed exactly from A, B, Psi; under perturbation the
    stored floating-point H and H + H_hat are used as given, except that measured samples follow
    the perturbed plant's own gain -Psi (A + A_hat)^{-1} (B + B_hat), recomputed exactly.
    """
    if model.perturbed:
        sample = (
            exact_dc_gain(model.A, model.B, model.Psi)
            if model.sampling is Sampling.MEASURED
            else as_fmpq_mat(model.H_sample)
        )
        return as_fmpq_mat(model.H_gradient), sample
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


def exact_period_maps(
    model: HybridFO, linearization: Linearization, counts: tuple[int, ...]
) -> dict[int, flint.fmpq_mat] | None:
    """The post_jump / pre_jump period maps of ``counts`` in exact rationals (None if J is irrational)."""
    J = linearization.step_jacobian_exact
    if J is None:
        return None
    a, coupling = exact_step_data(model)
    m = model.Qu.shape[0]
    post_jump = model.sampling is Sampling.POST_JUMP
    zero, eye = flint.fmpq_mat(m, m), identity_fmpq_mat(m)
    first = eye if post_jump else _hstack_q(eye, zero)
    to_state = coupling if post_jump else coupling * _hstack_q(zero, eye)
    maps, Z = {}, first
    for k in range(max(counts) + 1):  # one pass: Z_k for every k up to the largest count
        if k in counts:
            maps[k] = Z if post_jump else _vstack_q(Z, first)
        Z = _iterate(J, a, to_state, Z, 1)
    return maps


def _hstack_q(left: flint.fmpq_mat, right: flint.fmpq_mat) -> flint.fmpq_mat:
    rows = [left.table()[i] + right.table()[i] for i in range(left.nrows())]
    return flint.fmpq_mat(rows)


def _vstack_q(top: flint.fmpq_mat, bottom: flint.fmpq_mat) -> flint.fmpq_mat:
    return flint.fmpq_mat(top.table() + bottom.table())


def spectral_radius(matrix: NDArray[np.float64]) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(matrix))))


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


def local_common_lyapunov(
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

    lower = max(spectral_radius(T) for T in maps)
    if lower >= 1.0 or feasible(1.0 - 1e-9) is None:
        return None
    upper, tolerance = 1.0, 1e-3 * (1.0 - lower) + 1e-9
    while upper - lower > tolerance:
        middle = 0.5 * (lower + upper)
        if feasible(middle) is not None:
            upper = middle
        else:
            lower = middle
    exact_maps = exact_period_maps(model, linearization, counts.all)
    for attempt in range(6):
        c = upper + (1.0 - upper) * (0.02 * 2**attempt if attempt else 0.01)
        c = min(c, 1.0 - 1e-9)
        candidate = feasible(c)
        if candidate is None:
            continue
        if exact_maps is None:
            return LyapunovCertificate(
                c, candidate, False, "SDP (cvxpy + Clarabel), not verified: irrational projection derivative"
            )
        P_q = rounded_fmpq_mat((candidate + candidate.T) / 2)
        c2 = as_fmpq(Fraction(c * c).limit_denominator(2**40))
        if c2 >= 1:
            continue
        if is_positive_definite_exact(P_q) and all(
            is_positive_definite_exact(c2 * P_q - T.transpose() * P_q * T) for T in exact_maps.values()
        ):
            c_bound = sqrt_upper(c2)
            return LyapunovCertificate(
                c_bound, candidate, True, "SDP (cvxpy + Clarabel), verified exactly in rationals (python-flint)"
            )
    return LyapunovCertificate(
        upper, feasible(min(1.0 - 1e-9, upper * 1.001)), False, "SDP (cvxpy + Clarabel), exact verification failed"
    )
