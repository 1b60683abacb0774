"""Global certificates: every solution converges, for every sequence of inner-iteration counts.

Incremental form. Let u* be the loop's fixed point, e_p = u_p - u* and x_p the period state
(e_p for ``post_jump``, (e_p, e_{p-1}) for ``pre_jump``). Inside one input period the G1
iterates z_i (z_0 = u_p) give w_i = z_i - u* with

    w_{i+1} = Delta_i = Pi_U(v_i) - Pi_U(v*),    delta_i = v_i - v* = a w_i - C e_s,

a = I - gamma Qu, C = gamma H^T Qy H and e_s the input y_s was sampled from (e_p for
``post_jump``, e_{p-1} for ``pre_jump``). The same projection acts at every step, and any two
points it maps satisfy firm nonexpansiveness,

    <Pi_U(v) - Pi_U(v'), v - v'> >= ||Pi_U(v) - Pi_U(v')||^2,

for every closed convex U, and componentwise for a box (the projection is then a clamp of each
coordinate). Written for every pair of steps of a period and for each step against the fixed
point, these are quadratic constraints g_l(zeta) >= 0 on zeta = (x_p, Delta_0, ..., Delta_{k-1}),
of which every period's data are a solution (an integral quadratic constraint argument in the
style of Lessard, Recht and Packard; the pairwise terms are the interpolation conditions of the
projection between steps). A certificate is P > 0 and multipliers lambda_l >= 0 with

    ||x_{p+1}||_P^2 - c^2 ||x_p||_P^2 + sum_l lambda_{k,l} g_l(zeta) <= 0   for all zeta,

one linear matrix inequality per admissible count k (S-procedure). Then ||x_{p+1}||_P <= c ||x_p||_P
for every period whatever its count, hence for every admissible sequence of counts: with c < 1 every
solution converges to u* geometrically (after the first input change; before it the held sample is
arbitrary but the first period is finite).

The inequalities are solved as an SDP (cvxpy + Clarabel, c^2 a parameter: compiled once and
bisected) and then verified exactly in rationals (python-flint): the certificate is rounded to
dyadic rationals, the data (a, C with H = -Psi A^{-1} B recomputed exactly) are exact, and every
inequality is decided by an exact LDL^T test.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, replace

import cvxpy as cp
import flint
import numpy as np
from numpy.typing import NDArray

from ..certify import (
    SDP_SOLVER_OPTIONS,
    as_fmpq,
    as_fmpq_mat,
    fmpq_to_float,
    rounded_fmpq_mat,
    sqrt_upper,
)
from ..errors import ProblemError
from ..model import HybridFO, Sampling
from ..sets import Ball, Box, InputSet, Polytope
from .linear import exact_fixed_point, exact_step_data
from .timing import IterationCounts

__all__ = [
    "IncrementalCertificate",
    "PeriodLifting",
    "PeriodInequality",
    "CertificateSDP",
    "incremental_certificate",
    "held_sample_lifting",
    "period_inequality",
    "componentwise_projection",
    "ProjectionFacts",
    "projection_facts",
    "exact_interval_bounds",
    "preconditioned",
    "blocks",
    "bisect_contraction",
    "ContractionSearch",
    "certify",
    "verify_certificate",
    "is_negative_semidefinite",
    "congruence",
    "multiplier_map",
    "multiplier_term",
    "rounded_multipliers",
    "inequality_matrix",
    "inequality_form",
    "form_coefficients",
    "solved",
    "verified_norm",
    "to_float",
]

#: Steps j paired with step i in the constraints between steps: |i - j| <= MAX_LAG.
MAX_LAG = 4

#: Margin (relative to P >= I) asked of every strict inequality, so that rounding keeps them.
MARGIN = 1e-7


@dataclass(frozen=True)
class ContractionSearch:
    """Which contractions c the SDP is solved at (:func:`bisect_contraction`).

    Attributes
    ----------
    fractions
        Contractions tried, as fractions of the gap between the lower bound and 1, until one fails.
    refine_steps
        Bisection steps between the last contraction that failed and the best one found.
    growth_bounds
        Contractions >= 1 tried when none below 1 is feasible (a bound of the growth per period).
    """

    fractions: tuple[float, ...] = (0.999, 0.3, 0.1, 0.03, 0.01, 1e-3)
    refine_steps: int = 3
    growth_bounds: tuple[float, ...] = (1.0 + 1e-9, 1.5, 4.0)


#: The search of the held-sample certificates (small SDPs).
THOROUGH = ContractionSearch()

#: Contractions tried above the bisection's best value when the exact verification fails.
BACKOFFS = (1e-4, 1e-3, 1e-2)

#: Multipliers below this are set to zero before the exact verification.
TINY_MULTIPLIER = 1e-10

#: Bits of the dyadic rounding before the exact semidefiniteness test.
CHECK_BITS = 64

#: Bits kept when the floating-point certificate is rounded to dyadic rationals.
ROUNDING_BITS = 40


@dataclass(frozen=True, eq=False)
class IncrementalCertificate:
    """A global contraction ||x_{p+1}||_P <= c ||x_p||_P over every period (module notes).

    Attributes
    ----------
    contraction
        c: a rigorous upper bound when ``certified``; the solver's value otherwise.
    P
        The norm on the period state: e_p (post_jump), (e_p, e_{p-1}) (pre_jump) or (xi_p, e_p)
        (measured).
    certified
        True when every inequality was verified exactly in rationals.
    method
        One sentence: which property of the projection and how it was verified.
    """

    contraction: float
    P: NDArray[np.float64]
    certified: bool
    method: str


def componentwise_projection(model: HybridFO) -> bool:
    """Whether Pi_U acts on each coordinate alone: a box, or any U in one dimension (an interval)."""
    return isinstance(model.input_set, Box) or model.Qu.shape[0] == 1


# -- the inequalities, described once for the SDP and for the exact check ---------------------------


@dataclass(frozen=True)
class PeriodLifting:
    """One period as a function of zeta = (x, Delta_0, ..., Delta_{k-1}), in exact rationals.

    Attributes
    ----------
    a, coupling
        delta_i = a w_i - coupling x, with w_0 = start x and w_{i+1} = Delta_i.
    start
        w_0 = start x (the input at the period's start).
    keep, new_input
        x+ = keep x + new_input w_k.
    inputs
        Maps from x to the inputs it holds (each in U - u*).
    """

    a: flint.fmpq_mat
    coupling: flint.fmpq_mat
    start: flint.fmpq_mat
    keep: flint.fmpq_mat
    new_input: flint.fmpq_mat
    inputs: tuple[flint.fmpq_mat, ...]

    @property
    def m(self) -> int:
        return self.a.nrows()

    @property
    def state_dim(self) -> int:
        return self.start.ncols()


def blocks(rows: list[list[flint.fmpq_mat | int]], row_dims: list[int], col_dims: list[int]) -> flint.fmpq_mat:
    """A rational block matrix; an entry 0 or 1 is the zero or identity block of the right size."""
    table = []
    for block_row, height in zip(rows, row_dims, strict=True):
        for i in range(height):
            row: list = []
            for block, width in zip(block_row, col_dims, strict=True):
                if isinstance(block, int):
                    row += [flint.fmpq(block if i == j else 0) for j in range(width)]
                else:
                    row += [block[i, j] for j in range(width)]
            table.append(row)
    return flint.fmpq_mat(table)


def held_sample_lifting(model: HybridFO) -> PeriodLifting:
    """The lifting of ``post_jump`` (x = e_p) or ``pre_jump`` (x = (e_p, e_{p-1}))."""
    a, C = exact_step_data(model)
    m = a.nrows()
    if model.sampling is Sampling.POST_JUMP:
        one = blocks([[1]], [m], [m])
        return PeriodLifting(a, C, one, blocks([[0]], [m], [m]), one, (one,))
    return PeriodLifting(
        a,
        blocks([[0, C]], [m], [m, m]),
        blocks([[1, 0]], [m], [m, m]),
        blocks([[0, 0], [1, 0]], [m, m], [m, m]),
        blocks([[1], [0]], [m, m], [m]),
        (blocks([[1, 0]], [m], [m, m]), blocks([[0, 1]], [m], [m, m])),
    )


@dataclass(frozen=True)
class PeriodInequality:
    """||x+||_P^2 - c^2 ||x||_P^2 + sum_l lambda_l g_l(zeta) <= 0, one count k.

    ``new_state`` and ``state`` map zeta to x+ and x; with a ``remainder`` w > 0 the inequality reads
    growth ||x+||_P^2 + w p ||x||^2 - c^2 ||x||_P^2 + ... <= 0 with p >= lambda_max(P) one more
    unknown (a term added to x+ bounded by Young's inequality, :mod:`.measured`). Each constraint g_l(zeta) >= 0 is
    sum_{r in l} (p_r zeta)(q_r zeta) over rows r of ``left`` and ``right`` whose ``groups`` entry
    is l. ``balances`` are linear conditions sum lambda[incoming] <= sum lambda[outgoing] under which
    a family of the constraints may be used (module notes).
    """

    count: int
    new_state: flint.fmpq_mat
    state: flint.fmpq_mat
    left: flint.fmpq_mat
    right: flint.fmpq_mat
    groups: tuple[int, ...]
    balances: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...] = ()
    growth: flint.fmpq = flint.fmpq(1)
    remainder: flint.fmpq = flint.fmpq(0)

    @property
    def dim(self) -> int:
        return self.state.ncols()

    @property
    def multipliers(self) -> int:
        return max(self.groups, default=-1) + 1


@dataclass(frozen=True, eq=False)
class ProjectionFacts:
    """What every increment through Pi_U satisfies, as data of homogeneous quadratic constraints.

    Attributes
    ----------
    componentwise
        The projection acts on each coordinate alone (a box, or one input): every fact holds per
        coordinate.
    sector
        Per coordinate (componentwise) or one number: sigma with Delta = s delta, s in [sigma, 1]
        (0 without more knowledge; positive for a coordinate of u* strictly inside a box, as the
        increments delta are bounded over U).
    free
        Per coordinate (or one flag): the normal n* = v* - u* vanishes there, so the variational
        inequality <v_i - Pi(v_i), y - Pi(v_i)> <= 0 holds with y - u* any other iterate or input
        as a homogeneous constraint.
    cone
        Rows g with g . (y - u*) <= 0 for every y in U (the constraints active at u*), or ``None``.
    """

    componentwise: bool
    fixed_point_known: bool
    sector: tuple[flint.fmpq, ...]
    free: tuple[bool, ...]
    cone: flint.fmpq_mat | None = None


def projection_facts(model: HybridFO, lift: PeriodLifting, u: NDArray[np.float64]) -> ProjectionFacts:
    """The facts of :class:`ProjectionFacts` for the model's U and its fixed point (float ``u``).

    The fixed point is taken exactly (:func:`~hfo_analysis.convergence.linear.exact_fixed_point`);
    without it only the sector [0, 1] and the pairwise firm nonexpansiveness (which need neither
    u* nor n*) are used. The sector bound of an interior box coordinate c is
    sigma_c = min(u*_c - l_c, h_c - u*_c) / D_c with D_c >= |delta_c| over U, from
    |delta_c| <= sum_j |a_cj| r_j + sum_j |C'_cj| r_j, r_j the largest |u_j - u*_j| over U.
    """
    componentwise = componentwise_projection(model)
    m = lift.m
    fixed = exact_fixed_point(model, u)
    bounded_samples = model.sampling is not Sampling.MEASURED  # the plant state is not in U
    if fixed is None:
        count = m if componentwise else 1
        return ProjectionFacts(componentwise, False, (flint.fmpq(0),) * count, (False,) * count)
    normal = [fixed.normal[c, 0] for c in range(m)]
    if not componentwise:
        cone = None
        if isinstance(model.input_set, Polytope):
            G = as_fmpq_mat(model.input_set.G)
            residual = as_fmpq_mat(model.input_set.h.reshape(-1, 1)) - G * fixed.u
            active = [r for r in range(G.nrows()) if residual[r, 0] == 0]
            cone = flint.fmpq_mat(_rows(G, active)) if active else None
        return ProjectionFacts(False, True, (flint.fmpq(0),), (all(v == 0 for v in normal),), cone)
    bounds = exact_interval_bounds(model.input_set)
    lower = [low - fixed.u[c, 0] for c, (low, _) in enumerate(bounds)]
    upper = [high - fixed.u[c, 0] for c, (_, high) in enumerate(bounds)]
    reach = [max(-lo, hi) for lo, hi in zip(lower, upper, strict=True)]
    sectors = []
    for c in range(m):
        bound = sum((abs(lift.a[c, j]) * reach[j] for j in range(m)), flint.fmpq(0))
        bound += sum((abs(lift.coupling[c, j]) * reach[j % m] for j in range(lift.coupling.ncols())), flint.fmpq(0))
        margin = min(-lower[c], upper[c])
        if normal[c] != 0 or margin <= 0 or bound == 0 or not bounded_samples:
            sectors.append(flint.fmpq(0))
            continue
        scale = 2**ROUNDING_BITS
        ratio = margin / bound
        sectors.append(flint.fmpq(int(ratio.p * scale // ratio.q), scale))  # rounded down
    cone_rows = [[flint.fmpq(1 if j == c else 0) for j in range(m)] for c in range(m) if upper[c] == 0]
    cone_rows += [[flint.fmpq(-1 if j == c else 0) for j in range(m)] for c in range(m) if lower[c] == 0]
    cone = flint.fmpq_mat(cone_rows) if cone_rows else None
    return ProjectionFacts(True, True, tuple(sectors), tuple(v == 0 for v in normal), cone)


def exact_interval_bounds(input_set: InputSet) -> list[tuple[flint.fmpq, flint.fmpq]]:
    """Per coordinate (l_c, h_c) of a box, or of U in one dimension, in exact rationals."""
    if isinstance(input_set, Box):
        return [(as_fmpq(lo), as_fmpq(hi)) for lo, hi in zip(input_set.lower, input_set.upper, strict=True)]
    if isinstance(input_set, Ball):
        center, radius = as_fmpq(input_set.center[0]), as_fmpq(input_set.radius)
        return [(center - radius, center + radius)]
    if not (isinstance(input_set, Polytope) and input_set.dim == 1):
        raise ProblemError(f"input_set: expected a box, or an interval in one dimension, found {input_set!r}")
    ratios = [(as_fmpq(h) / as_fmpq(g), g) for g, h in zip(input_set.G[:, 0], input_set.h, strict=True)]
    return [(max(r for r, g in ratios if g < 0), min(r for r, g in ratios if g > 0))]


def _rows(matrix: flint.fmpq_mat, rows: list[int]) -> list[list[flint.fmpq]]:
    return [[matrix[r, c] for c in range(matrix.ncols())] for r in rows]


def _row_matrix(matrix: flint.fmpq_mat, row: int) -> flint.fmpq_mat:
    return flint.fmpq_mat(_rows(matrix, [row]))


def period_inequality(lift: PeriodLifting, k: int, facts: ProjectionFacts, lag: int = MAX_LAG) -> PeriodInequality:
    """The inequality of one count k on zeta = (x, Delta_0, ..., Delta_{k-1}) (module notes).

    With delta_i the increment of the point projected at step i and Delta_i that of its
    projection, the constraints are (per coordinate for a box): the sector
    (Delta_i - sigma delta_i) . (delta_i - Delta_i) >= 0 and the variational inequalities
    (delta_i - Delta_i) . (Delta_j - Delta_i) <= -n* . (Delta_j - Delta_i) between steps. Where
    n* = 0 these are homogeneous, and inputs held in x serve as Delta_j too. Where n* != 0, the
    right-hand sides add up to sum_b n* . Delta_b (in_b - out_b) with in_b (out_b) the multipliers of
    the inequalities in which Delta_b is the other (own) point; since n* . Delta_b <= 0 (u* + Delta_b
    lies in U), a combination with in_b <= out_b for every b is a valid homogeneous constraint (the
    sector at step b, whose right-hand side is -n* . Delta_b, counts as outgoing).
    The constraints active at u* (``facts.cone``, g . y <= 0 on U - u*) give the products
    (g_a . y)(g_b . y') >= 0 for iterates and inputs y, y'. Without the exact fixed point only the
    sector [0, 1] and pairwise firm nonexpansiveness are used.
    """
    m, N = lift.m, lift.state_dim
    dims = [N] + [m] * k
    width = sum(dims)
    state = blocks([[1] + [0] * k], [N], dims)
    outs = [blocks([[0] + [1 if j == i else 0 for j in range(k)]], [m], dims) for i in range(k)]
    ws = [lift.start * state, *outs]
    ins = [lift.a * ws[i] - lift.coupling * state for i in range(k)]
    inputs = [selector * state for selector in lift.inputs]
    new_state = lift.keep * state + lift.new_input * ws[k]
    selections = [[c] for c in range(m)] if facts.componentwise else [list(range(m))]
    left: list[list[flint.fmpq]] = []
    right: list[list[flint.fmpq]] = []
    groups: list[int] = []
    balances = []

    def add(p: flint.fmpq_mat, q: flint.fmpq_mat, rows: list[int]) -> int:
        """The constraint sum_{r in rows} (p_r zeta)(q_r zeta) >= 0; returns its multiplier's index."""
        index = len(set(groups))
        left.extend(_rows(p, rows))
        right.extend(_rows(q, rows))
        groups.extend([index] * len(rows))
        return index

    exact = facts.fixed_point_known
    for group, rows in enumerate(selections):
        incoming: dict[int, list[int]] = {i: [] for i in range(k)}
        outgoing: dict[int, list[int]] = {i: [] for i in range(k)}
        for i in range(k):
            residual = ins[i] - outs[i]
            outgoing[i].append(add(outs[i] - facts.sector[group] * ins[i], residual, rows))
            for j in range(max(0, i - lag), min(k, i + lag + 1)):
                if j == i:
                    continue
                if not exact:
                    if j < i:
                        add(outs[i] - outs[j], (ins[i] - ins[j]) - (outs[i] - outs[j]), rows)
                    continue
                index = add(residual, outs[i] - outs[j], rows)
                outgoing[i].append(index)
                incoming[j].append(index)
            if exact and facts.free[group]:
                for y in inputs:
                    add(residual, outs[i] - y, rows)
        if exact and not facts.free[group]:
            balances += [(tuple(incoming[b]), tuple(outgoing[b])) for b in range(k)]
    if facts.cone is not None:
        rows = facts.cone.nrows()
        points = [(i, facts.cone * outs[i]) for i in range(k)] + [(None, facts.cone * y) for y in inputs]
        for first, (i, y) in enumerate(points):
            for j, y_other in points[first:]:
                if i is not None and j is not None and abs(i - j) > lag:
                    continue
                same = y is y_other
                for a in range(rows):
                    for b in range(a + 1 if same else 0, rows):
                        add(_row_matrix(y, a), _row_matrix(y_other, b), [0])
    return PeriodInequality(
        k,
        new_state,
        state,
        flint.fmpq_mat(left) if left else flint.fmpq_mat(0, width),
        flint.fmpq_mat(right) if right else flint.fmpq_mat(0, width),
        tuple(groups),
        tuple(balances),
    )


def preconditioned(ineq: PeriodInequality, lift: PeriodLifting, rate: float) -> PeriodInequality:
    """The same inequality after the congruence zeta = T zeta' that makes slow loops well scaled.

    zeta' = (x', eta_0, ..., eta_{k-1}) with x = s x' and Delta_i = s Phi_i x' + eta_i, Phi_i the
    unprojected i + 1 step map (Delta_i = Phi_i x when no projection acts) and s^2 = 1 / (1 - rate^2)
    for the lower bound ``rate`` of c: T is invertible, so M <= 0 iff T^T M T <= 0; in the new
    coordinates the data no longer cancel to O(1 - c^2) in floating point (the cancellation is done
    here, exactly), and the margins of the SDP scale with 1 - c^2.
    """
    m, N, k = lift.m, lift.state_dim, ineq.count
    gap = 1.0 - min(max(rate, 0.0), 1.0 - 1e-12) ** 2
    scale = as_fmpq(float(2.0 ** round(-0.5 * math.log2(gap))))
    w = lift.start
    columns = [blocks([[1]], [N], [N]) * scale]
    for _ in range(k):
        w = lift.a * w - lift.coupling
        columns.append(w * scale)
    dims = [N] + [m] * k
    T = blocks(
        [[columns[0], *([0] * k)]] + [[columns[i + 1]] + [1 if j == i else 0 for j in range(k)] for i in range(k)],
        dims,
        dims,
    )
    return replace(
        ineq,
        new_state=ineq.new_state * T,
        state=ineq.state * T,
        left=ineq.left * T if ineq.groups else ineq.left,
        right=ineq.right * T if ineq.groups else ineq.right,
    )


def to_float(matrix: flint.fmpq_mat) -> NDArray[np.float64]:
    """A rational matrix rounded to the nearest floats (Python's int division is correctly rounded)."""
    return np.array([int(v.p) / int(v.q) for v in matrix.entries()], dtype=float).reshape(
        matrix.nrows(), matrix.ncols()
    )


class CertificateSDP:
    """Find P >= I and multipliers for every inequality; c^2 a parameter (compiled once)."""

    def __init__(self, inequalities: list[PeriodInequality], state_dim: int) -> None:
        self.inequalities = inequalities
        self.c2 = cp.Parameter(nonneg=True)
        self.P = cp.Variable((state_dim, state_dim), symmetric=True)
        self.lam = [cp.Variable(max(ineq.multipliers, 1), nonneg=True) for ineq in inequalities]
        self.p = cp.Variable(nonneg=True)  # >= lambda_max(P), where an inequality has a remainder
        constraints = [self.P >> np.eye(state_dim)]
        if any(ineq.remainder > 0 for ineq in inequalities):
            constraints.append(self.P << self.p * np.eye(state_dim))
        P_vec = cp.vec(self.P, order="F")
        old_maps: dict[int, tuple] = {}  # one map per state matrix (the vertices of a count share it)
        for ineq, lam in zip(inequalities, self.lam, strict=True):
            dim = ineq.dim
            if id(ineq.state) not in old_maps:
                old = to_float(ineq.state)
                old_maps[id(ineq.state)] = (old, congruence(old) @ P_vec)
            total = inequality_form(ineq, P_vec, self.c2, self.p, old_maps[id(ineq.state)])
            if ineq.groups:
                total = total + multiplier_map(ineq.left, ineq.right, ineq.groups, ineq.multipliers) @ lam
            # cvxpy's PSD constraint reads the symmetric part of the matrix (every term is symmetric here)
            constraints.append(cp.reshape(total, (dim, dim), order="F") << -MARGIN * np.eye(dim))
            for incoming, outgoing in ineq.balances:
                if incoming:
                    constraints.append(cp.sum(lam[list(incoming)]) <= cp.sum(lam[list(outgoing)]))
        self.problem = cp.Problem(cp.Minimize(0), constraints)

    def solve(self, c: float) -> tuple[NDArray[np.float64], list[NDArray[np.float64]], float] | None:
        """(P, multipliers, p) at contraction ``c``, or ``None`` when the solver finds none."""
        self.c2.value = c * c
        if not solved(self.problem) or self.P.value is None:
            return None
        multipliers = [np.zeros(lam.shape) if lam.value is None else np.maximum(lam.value, 0.0) for lam in self.lam]
        return self.P.value, multipliers, 0.0 if self.p.value is None else float(self.p.value)

    def verify(self, solution, c2: flint.fmpq) -> bool:
        """:func:`verify_certificate` of these inequalities."""
        return verify_certificate(self.inequalities, solution, c2)


def inequality_form(ineq: PeriodInequality, P_vec, c2, p, old: tuple | None = None):
    """vec(growth new^T P new - c^2 old^T P old + remainder p old^T old), a cvxpy expression in
    vec(P) and p; ``old`` = (the float state map, its congruence(old) @ P_vec) where the caller shares it."""
    if old is None:
        state = to_float(ineq.state)
        old = (state, congruence(state) @ P_vec)
    state, old_form = old
    new, remainder = form_coefficients(ineq, state)
    total = new @ P_vec - c2 * old_form
    if remainder is not None:
        total = total + remainder * p
    return total


def form_coefficients(
    ineq: PeriodInequality, state: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """(the matrix of vec(P) -> vec(growth new^T P new), vec(remainder old^T old) or ``None`` without a
    remainder) in floating point, ``state`` the float state map: the terms of :func:`inequality_form`
    other than c^2 old^T P old."""
    new = fmpq_to_float(ineq.growth) * congruence(to_float(ineq.new_state))
    if ineq.remainder <= 0:
        return new, None
    return new, fmpq_to_float(ineq.remainder) * (state.T @ state).ravel(order="F")


def solved(problem: cp.Problem, **options) -> bool:
    """Solve a certificate SDP with Clarabel (SDP_SOLVER_OPTIONS and ``options``): whether it is OPTIMAL
    (a solver error or an inaccurate status counts as infeasible)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver=cp.CLARABEL, **SDP_SOLVER_OPTIONS, **options)
    except cp.SolverError:
        return False
    return problem.status == cp.OPTIMAL


def congruence(X: NDArray[np.float64]) -> NDArray[np.float64]:
    """The matrix of P -> X^T P X on column-major vectors: vec(X^T P X) = (X^T kron X^T) vec(P).

    One constant matrix per inequality compiles far faster in cvxpy than the product of expressions."""
    return np.kron(X.T, X.T)


def multiplier_map(
    left: flint.fmpq_mat, right: flint.fmpq_mat, groups: tuple[int, ...], count: int
) -> NDArray[np.float64]:
    """The matrix of lambda -> vec(sym(sum_r lambda_{group(r)} left_r^T right_r)) (column-major, ``count``
    multipliers), in floating point."""
    left, right = to_float(left), to_float(right)
    dim = left.shape[1]
    outer = np.einsum("ri,rj->rij", left, right)
    outer = 0.5 * (outer + outer.transpose(0, 2, 1))
    grouped = np.zeros((count, dim, dim))
    np.add.at(grouped, np.asarray(groups), outer)
    return grouped.transpose(0, 2, 1).reshape(count, dim * dim).T


def _dyadic(value: float) -> flint.fmpq:
    """A non-negative ``value`` rounded to a dyadic rational (tiny values to zero)."""
    scale = 2**ROUNDING_BITS
    return flint.fmpq(int(round(value * scale)) if value > TINY_MULTIPLIER else 0, scale)


def is_negative_semidefinite(matrix: flint.fmpq_mat) -> bool:
    """Decide rigorously that a symmetric rational matrix S is <= 0 (sufficient test).

    S is rounded to a symmetric dyadic matrix S~ (denominator 2^CHECK_BITS, each entry within
    2^-(CHECK_BITS+1)), so ||S - S~||_2 <= n 2^-(CHECK_BITS+1) and S <= S~ + n 2^-(CHECK_BITS+1) I =: T.
    T <= 0 is decided exactly: the characteristic polynomial det(t I - T) of the symmetric T has
    only real roots, all <= 0 iff its coefficients are all >= 0 (Descartes' rule of signs),
    computed exactly over the integers by FLINT. Exact entries with huge denominators thus cost no more than short
    ones.
    """
    n = matrix.nrows()
    scale = 2**CHECK_BITS
    rows = [[0] * n for _ in range(n)]
    for i in range(n):
        for j in range(i, n):
            value = matrix[i, j]
            if value != matrix[j, i]:
                return False
            rows[i][j] = rows[j][i] = (int(value.p) * scale * 2 + int(value.q)) // (2 * int(value.q))
    shift = (n + 1) // 2 + 1  # n 2^-(CHECK_BITS+1) <= shift 2^-CHECK_BITS
    for i in range(n):
        rows[i][i] += shift
    return all(coefficient >= 0 for coefficient in flint.fmpz_mat(rows).charpoly().coeffs())


def rounded_multipliers(
    multipliers: NDArray[np.float64], balances: tuple[tuple[tuple[int, ...], tuple[int, ...]], ...]
) -> list[flint.fmpq]:
    """The multipliers rounded to dyadics, each balance restored exactly where rounding broke it (the
    sector multiplier, outgoing[0] with no incoming part, takes up the deficit)."""
    lam = [_dyadic(value) for value in multipliers]
    for incoming, outgoing in balances:
        deficit = sum((lam[i] for i in incoming), flint.fmpq(0)) - sum((lam[i] for i in outgoing), flint.fmpq(0))
        if deficit > 0:
            lam[outgoing[0]] += deficit
    return lam


def multiplier_term(
    left: flint.fmpq_mat, right: flint.fmpq_mat, groups: tuple[int, ...], lam: list[flint.fmpq]
) -> flint.fmpq_mat:
    """sym(sum_r lam_{group(r)} left_r^T right_r) in exact rationals."""
    if not groups:
        return flint.fmpq_mat(left.ncols(), left.ncols())
    scaled = flint.fmpq_mat([[lam[group] * v for v in row] for group, row in zip(groups, right.table(), strict=True)])
    cross = left.transpose() * scaled
    return (cross + cross.transpose()) * flint.fmpq(1, 2)


def inequality_matrix(
    ineq: PeriodInequality, P: flint.fmpq_mat, lam: list[flint.fmpq], c2: flint.fmpq, p: flint.fmpq
) -> flint.fmpq_mat:
    """The matrix of the inequality for rational P, p >= lambda_max(P) and multipliers (exact)."""
    state, new_state = ineq.state, ineq.new_state
    total = ineq.growth * (new_state.transpose() * P * new_state) - c2 * (state.transpose() * P * state)
    if ineq.remainder > 0:
        total += ineq.remainder * p * (state.transpose() * state)
    return total + multiplier_term(ineq.left, ineq.right, ineq.groups, lam)


def verify_inequality(
    ineq: PeriodInequality, P: flint.fmpq_mat, multipliers: NDArray[np.float64], c2: flint.fmpq, p: flint.fmpq
) -> bool:
    """Decide one inequality exactly for rational P, p >= lambda_max(P) and the multipliers rounded to dyadics."""
    return is_negative_semidefinite(inequality_matrix(ineq, P, rounded_multipliers(multipliers, ineq.balances), c2, p))


def verified_norm(
    P_float: NDArray[np.float64], p_float: float, bounds_p: bool
) -> tuple[flint.fmpq_mat, flint.fmpq] | None:
    """(P, p): the solver's P rounded to dyadic rationals and p >= its p, with P > 0 and, where an
    inequality uses p (``bounds_p``), p I - P >= 0 decided exactly; ``None`` if a check fails."""
    P = rounded_fmpq_mat((P_float + P_float.T) / 2, ROUNDING_BITS)
    if not is_negative_semidefinite(-P) or P.det() == 0:
        return None
    p = as_fmpq(p_float * (1 + 1e-9))
    if bounds_p and not is_negative_semidefinite(P - p * blocks([[1]], [P.nrows()], [P.nrows()])):
        return None
    return P, p


def verify_certificate(inequalities: list[PeriodInequality], solution, c2: flint.fmpq) -> bool:
    """Decide exactly that P > 0, p I - P >= 0 (where a remainder uses p) and every inequality holds."""
    P_float, multipliers, p_float = solution
    norm = verified_norm(P_float, p_float, any(ineq.remainder > 0 for ineq in inequalities))
    if norm is None:
        return False
    P, p = norm
    return all(verify_inequality(ineq, P, lam, c2, p) for ineq, lam in zip(inequalities, multipliers, strict=True))


def bisect_contraction(
    feasible: Callable[[float], object | None], low: float, search: ContractionSearch = THOROUGH
) -> tuple[float, object] | None:
    """A small c with ``feasible(c)``, searched above the lower bound ``low`` of every such c.

    Below 1 the gap to ``low`` is shrunk geometrically (``search.fractions``) until infeasible;
    without a certificate below 1, the growth bounds are tried; either way ``search.refine_steps``
    bisection steps follow. ``None`` if there is none up to the largest growth bound.
    """
    low = min(max(low, 0.0), 1.0)
    best, below = None, low
    if low < 1.0:
        for fraction in search.fractions:
            c = low + fraction * (1.0 - low)
            solution = feasible(c)
            if solution is None:
                below = c
                break
            best = (c, solution)
        if best is not None:
            return _refine(feasible, below, best, search.refine_steps)
    below = 1.0
    for c in search.growth_bounds:
        solution = feasible(c)
        if solution is not None:
            best = (c, solution)
            break
        below = c
    return None if best is None else _refine(feasible, below, best, search.refine_steps)


def _refine(feasible: Callable[[float], object | None], below: float, best: tuple[float, object], steps: int):
    """``steps`` bisection steps between an infeasible ``below`` and the feasible ``best``."""
    for _ in range(steps):
        if best[0] - below <= 1e-6 * best[0]:
            break
        middle = 0.5 * (below + best[0])
        solution = feasible(middle)
        if solution is not None:
            best = (middle, solution)
        else:
            below = middle
    return best


def incremental_certificate(
    model: HybridFO, counts: IterationCounts, u: NDArray[np.float64], rate_lower: float = 0.0
) -> IncrementalCertificate | None:
    """The smallest global contraction c found (bisection above ``rate_lower``), exactly verified.

    ``post_jump`` and ``pre_jump`` only (``measured``: :mod:`.measured`). ``None`` when no
    certificate exists below the contractions tried (c <= 4). A certificate with c >= 1 still
    bounds the growth per period; only c < 1 proves convergence.
    """
    if model.sampling is Sampling.MEASURED:
        return None
    lift = held_sample_lifting(model)
    facts = projection_facts(model, lift, u)
    componentwise = facts.componentwise
    inequalities = [preconditioned(period_inequality(lift, k, facts), lift, rate_lower) for k in counts.all]
    method = ("coordinatewise " if componentwise else "") + (
        "sector, firm nonexpansiveness and variational inequalities of the projection between steps"
        if any(facts.free)
        else "sector and firm nonexpansiveness of the projection between steps"
    )
    return certify(CertificateSDP(inequalities, lift.state_dim), rate_lower, method)


def certify(sdp, rate_lower: float, method: str, search: ContractionSearch = THOROUGH) -> IncrementalCertificate | None:
    """Solve ``sdp`` (smallest c found, :func:`bisect_contraction`) and verify the solution exactly.

    ``sdp`` has ``solve(c)`` (a solution with P first, or ``None``) and ``verify(solution, c^2)``
    (:class:`CertificateSDP`, :class:`~.chain.ChainSDP`). The solution at the best c is verified
    first, then re-solved at the contractions BACKOFFS above it; a certificate that fails every
    verification is returned with ``certified=False``.
    """
    found = bisect_contraction(sdp.solve, rate_lower, search)
    if found is None:
        return None
    high, solution = found
    for backoff in (0.0, *BACKOFFS):
        c = high * (1 + backoff)
        attempt = solution if backoff == 0.0 else sdp.solve(c)
        if attempt is None:
            continue
        c2 = as_fmpq(c * c)
        if sdp.verify(attempt, c2):
            return IncrementalCertificate(
                sqrt_upper(c2), attempt[0], True, method + " (S-procedure SDP, verified exactly in rationals)"
            )
    return IncrementalCertificate(high, solution[0], False, method + " (S-procedure SDP; exact verification failed)")
