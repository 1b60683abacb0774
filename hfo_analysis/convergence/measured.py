"""Global certificates for ``measured`` sampling over the whole interval of period lengths.

With y_s = Psi x + d sampled at each input change, the period state is (xi_p, e_p) with
xi = x - x* and e = u - u*; over a period of length r the inner iterations use
delta_i = a w_i - gamma H^T Qy Psi xi_p, and

    xi_{p+1} = E(r) xi_p + Gamma(r) e_p,    e_{p+1} = w_k,

with E(r) = e^{A r} and Gamma(r) = int_0^r e^{A s} ds B (the top block row of the exponential of
[[A, B], [0, 0]] r). The reset interval [r_low, r_high] is cut into cells of centre r_j and half
width h_j. In a cell, [E(r), Gamma(r)] = F_j + (r - r_j) F'_j + D with F_j the floating-point
exponential at r_j (a rational), F'_j = E_j [A, B] (d/dr [E, Gamma] = E(r) [A, B]) and
||D||_2 <= delta_j, where delta_j adds

* the rounding of F_j and F'_j, bounded with ball arithmetic (python-flint ``arb_mat.exp``), and
* the Taylor remainder h_j^2 / 2 ||A|| ||[A, B]|| e^{mu (r_j + h_j)} with
  mu = max(0, lambda_max((A + A^T)/2)) (||e^{A s}|| <= e^{mu s}), all bounds verified exactly.

The first-order part spans the segment between F_j - h_j F'_j and F_j + h_j F'_j, and each
inequality is convex in the map, so both ends are imposed. The remainder enters as one more
unknown of the S-procedure: xi_{p+1} = F x + rho with ||rho|| <= delta_j ||x||, i.e. the constraint
delta_j^2 ||x||^2 - ||rho||^2 >= 0 with its own multiplier, in each inequality of :mod:`.incremental`
for every count a period of the cell can hold.
"""

from __future__ import annotations

import math
from dataclasses import replace

import flint
import numpy as np
import scipy.linalg

from ..certify import (
    ARB_PRECISION,
    arb_upper,
    as_fmpq,
    as_fmpq_mat,
    spectral_norm_upper,
    symmetric_eigenvalue_bounds,
)
from ..model import SIMULTANEITY_TOLERANCE, HybridFO
from .incremental import (
    ContractionSearch,
    IncrementalCertificate,
    PeriodInequality,
    PeriodLifting,
    ProjectionFacts,
    blocks,
    certify,
    period_inequality,
    preconditioned,
    projection_facts,
)
from .linear import exact_gains
from .timing import IterationCounts

__all__ = ["measured_certificate", "measured_lifting"]

#: Cells per tau_comp of the reset interval, and most cells, of each cover tried in turn (a finer
#: cover only when the coarser one proves no contraction below 1).
COVERS = ((1, 3), (4, 8))

#: Contractions tried: one SDP solve, just below 1, decides (the SDPs are large; no growth bound above 1).
MEASURED_SEARCH = ContractionSearch(fractions=(0.999,), refine_steps=0, growth_bounds=())

#: Largest lifted dimension n + m (k_max + 1) certified (beyond it the SDP takes too long).
MAX_LIFTED_DIMENSION = 48

#: Steps paired in the constraints between steps (fewer than for held samples: more inequalities).
MEASURED_LAG = 2


def measured_lifting(model: HybridFO) -> PeriodLifting:
    """The lifting of ``measured`` sampling without the plant's flow (``keep`` = 0: each cell adds its own)."""
    n, m = model.A.shape[0], model.Qu.shape[0]
    gamma = as_fmpq(model.gamma)
    H_g, _ = exact_gains(model)
    a = blocks([[1]], [m], [m]) - gamma * as_fmpq_mat(model.Qu)
    coupling = gamma * H_g.transpose() * as_fmpq_mat(model.Qy) * as_fmpq_mat(model.Psi)
    return PeriodLifting(
        a,
        blocks([[coupling, 0]], [m], [n, m]),
        blocks([[0, 1]], [m], [n, m]),
        blocks([[0, 0], [0, 0]], [n, m], [n, m]),
        blocks([[0], [1]], [n, m], [m]),
        (blocks([[0, 1]], [m], [n, m]),),
    )


def _cells(counts: IterationCounts, per_step: int, most: int) -> list[tuple[float, float]]:
    """(centre, half width) of cells covering [period_low, period_high]: ``per_step`` per tau_comp, at most ``most``."""
    low, high = counts.period_low, counts.period_high
    if high <= low:
        return [(low, 0.0)]
    number = min(most, max(1, math.ceil(per_step * (high - low) / counts.tau_comp)))
    width = (high - low) / number
    return [(low + (i + 0.5) * width, 0.5 * width * (1 + 1e-12)) for i in range(number)]


def _cell_counts(counts: IterationCounts, centre: float, half: float) -> list[int]:
    """Counts a period of length in [centre - half, centre + half] can hold: a window of length r
    holds floor(r / tau_comp) or ceil(r / tau_comp) G1 events (within the simultaneity tolerance)."""
    tolerance = SIMULTANEITY_TOLERANCE
    first = math.floor((centre - half) / counts.tau_comp + tolerance)
    last = math.ceil((centre + half) / counts.tau_comp - tolerance)
    return [k for k in counts.all if first <= k <= last]


class _Exponentials:
    """F(r) = [E(r), Gamma(r)] at cell centres, with rigorous bounds of their error over the cell."""

    def __init__(self, model: HybridFO) -> None:
        self.A, self.B = model.A, model.B
        n, m = model.B.shape
        self.n, self.m = n, m
        self.augmented = np.block([[model.A, model.B], [np.zeros((m, n + m))]])
        A_q = as_fmpq_mat(model.A)
        _, mu = symmetric_eigenvalue_bounds((A_q + A_q.transpose()) * flint.fmpq(1, 2))
        self.mu = max(mu, flint.fmpq(0))
        self.norm_AB = spectral_norm_upper(np.hstack([model.A, model.B])).value
        self.norm_A = spectral_norm_upper(model.A).value

    def centre(self, r: float) -> tuple[flint.fmpq_mat, flint.fmpq_mat, float]:
        """(F~, F~', eps): F~ the float exponential as a rational, F~' = E~ [A, B] (E~ its first n
        columns) and ||F(r) - F~||_2 <= eps, ||F'(r) - F~'||_2 <= eps ||[A, B]||_2 (ball arithmetic)."""
        top = scipy.linalg.expm(self.augmented * r)[: self.n]
        F = as_fmpq_mat(top)
        derivative = as_fmpq_mat(top[:, : self.n]) * as_fmpq_mat(np.hstack([self.A, self.B]))
        with flint.ctx.workprec(ARB_PRECISION):
            exact = flint.arb_mat([[flint.arb(as_fmpq(v * r)) for v in row] for row in self.augmented]).exp()
            total = flint.arb(0)
            for i in range(self.n):
                for j in range(self.n + self.m):
                    total += (exact[i, j] - flint.arb(F[i, j])) ** 2
            return F, derivative, arb_upper(total.sqrt())

    def remainder(self, r: float, half: float, rounding: float) -> float:
        """A bound of ||F(s) - F~ - (s - r) F~'||_2 for |s - r| <= half.

        Taylor: F(s) - F(r) - (s - r) F'(r) has norm <= half^2 / 2 sup ||F''||, F'' = E(s) A [A, B]
        with ||E(s)|| <= e^{mu s}; plus the rounding of F~ and of F~' (times half).
        """
        with flint.ctx.workprec(ARB_PRECISION):
            h = flint.arb(as_fmpq(half))
            growth = (flint.arb(self.mu) * flint.arb(as_fmpq(r + half))).exp()
            second = h * h / 2 * flint.arb(as_fmpq(self.norm_A)) * flint.arb(as_fmpq(self.norm_AB)) * growth
            first = flint.arb(as_fmpq(rounding)) * (1 + h * flint.arb(as_fmpq(self.norm_AB)))
            return arb_upper(second + first)


def with_remainder(ineq: PeriodInequality, n: int, radius: flint.fmpq) -> PeriodInequality:
    """``ineq`` on (zeta, rho) with xi+ increased by rho and the constraint radius^2 ||x||^2 - ||rho||^2 >= 0."""
    width, N = ineq.dim, ineq.state.nrows()
    dims = [width, n]
    rho = blocks([[0, 1]], [n], dims)
    state = blocks([[ineq.state, 0]], [N], dims)
    new_state = blocks([[ineq.new_state, 0]], [N], dims) + blocks([[0, 1], [0, 0]], [n, N - n], [width, n])
    extended = [blocks([[rows, 0]], [rows.nrows()], dims) for rows in (ineq.left, ineq.right)]
    group = ineq.multipliers
    return replace(
        ineq,
        new_state=new_state,
        state=state,
        left=flint.fmpq_mat(extended[0].table() + (radius * state).table() + rho.table()),
        right=flint.fmpq_mat(extended[1].table() + (radius * state).table() + (-rho).table()),
        groups=ineq.groups + (group,) * (N + n),
    )


def _cell_inequalities(
    exponentials: _Exponentials,
    cells: list[tuple[float, float]],
    counts: IterationCounts,
    lift: PeriodLifting,
    facts: ProjectionFacts,
    rate: float,
) -> list[PeriodInequality]:
    """Per cell, per count it can hold, and per end of the cell's first-order segment F~ +- h F~'.

    The inequality of a count is built once (on the lifting without the flow, whose new state
    is linear in ``keep``); each end adds its flow ``end`` x to the new state.
    """
    n, m = exponentials.n, exponentials.m
    base = {k: preconditioned(period_inequality(lift, k, facts, MEASURED_LAG), lift, rate) for k in counts.all}
    inequalities: list[PeriodInequality] = []
    for centre, half in cells:
        F, derivative, rounding = exponentials.centre(centre)
        radius = as_fmpq(exponentials.remainder(centre, half, rounding))
        ends = [F] if half == 0 else [F + as_fmpq(half) * derivative, F - as_fmpq(half) * derivative]
        for end in ends:
            keep = blocks([[end], [0]], [n, m], [n + m])
            for k in _cell_counts(counts, centre, half):
                ineq = replace(base[k], new_state=base[k].new_state + keep * base[k].state)
                inequalities.append(with_remainder(ineq, n, radius))
    return inequalities


def measured_certificate(
    model: HybridFO, counts: IterationCounts, u: np.ndarray, rate_lower: float = 0.0
) -> IncrementalCertificate | None:
    """The smallest contraction c found on (xi, e) over every period length and count, verified.

    As :func:`~hfo_analysis.convergence.incremental.incremental_certificate`, with the norm-bounded
    cover of the period maps of the module notes, on the covers of COVERS in turn (the first that
    certifies c < 1, otherwise the last); ``None`` (not attempted) when the lifted dimension
    n + m (k_max + 1) exceeds MAX_LIFTED_DIMENSION, or when no c < 1 is feasible.
    """
    if model.A.shape[0] + model.Qu.shape[0] * (counts.k_max + 1) > MAX_LIFTED_DIMENSION:
        return None
    lift = measured_lifting(model)
    facts = projection_facts(model, lift, u)
    exponentials = _Exponentials(model)
    certificate = None
    for per_step, most in COVERS:
        cells = _cells(counts, per_step, most)
        inequalities = _cell_inequalities(exponentials, cells, counts, lift, facts, rate_lower)
        method = (
            f"measured samples over every period length ({len(cells)} cells with rigorous exponential bounds) and "
            "the projection inequalities between steps"
        )
        certificate = certify(inequalities, lift.state_dim, rate_lower, method, MEASURED_SEARCH)
        if certificate is not None and certificate.certified and certificate.contraction < 1:
            return certificate
    return certificate
