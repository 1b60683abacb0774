"""Global certificates for ``measured`` sampling over the whole interval of period lengths.

With y_s = Psi x + d sampled at each input change, the period state is (xi_p, e_p) with
xi = x - x* and e = u - u*; over a period of length r the inner iterations use
delta_i = a w_i - gamma H^T Qy Psi xi_p, and

    xi_{p+1} = E(r) xi_p + Gamma(r) e_p,    e_{p+1} = w_k,

with E(r) = e^{A r} and Gamma(r) = int_0^r e^{A s} ds B (the top block row of the exponential of
[[A, B], [0, 0]] r). The reset interval [r_low, r_high] is cut at vertices r_0 < ... < r_J into
cells [r_j, r_{j+1}] of half width h_j. In a cell, F(r) = [E(r), Gamma(r)] is the chord
theta F~_j + (1 - theta) F~_{j+1} (theta in [0, 1]) plus D with F~_j the floating-point exponential
at r_j (a rational) and ||D||_2 <= delta_j, where delta_j adds

* the rounding of F~_j and F~_{j+1}, bounded with ball arithmetic (python-flint ``arb_mat.exp``), and
* the interpolation remainder h_j^2 / 2 sup ||F''|| <= h_j^2 / 2 ||A|| ||[A, B]|| e^{mu r_{j+1}}
  (F'' = E(r) A [A, B]; mu = max(0, lambda_max((A + A^T)/2)), ||e^{A s}|| <= e^{mu s}), all bounds
  verified exactly.

Each inequality is convex in the map, so it is imposed at the vertices only: a vertex serves both
cells it ends (with the larger delta of those that hold the count), J + 1 maps per count instead
of the 2 J ends of tangent segments. The remainder enters as one more unknown of the S-procedure:
xi_{p+1} = F x + rho with ||rho|| <= delta_j ||x||, i.e. the constraint
delta_j^2 ||x||^2 - ||rho||^2 >= 0 with its own multiplier, in each inequality of :mod:`.incremental`
for every count a period of the cell can hold.

Each count's inequalities are solved as a chain (:mod:`.chain`): links of dimension r + (L + 1) m
(r <= 2 m) shared by the count's vertices, and per vertex a closure on (x, last step, rho) of
dimension n + 2 m + n, whatever the count (the lifted form had n + m (k + 1) + n). Sharing the
links and multipliers among a count's vertices is a restriction (on some loops it loses the
certificate); :func:`measured_certificate` then retries with one chain per count and vertex, which
is exactly the lifted inequality of each vertex. The remainder enlarges the closure by n;
Clarabel's cost grows like the sixth power of the block dimension, so beyond MAX_BLOCK_DIMENSION
the remainder is bounded instead by Young's inequality,
||x~ + (rho, 0)||_P^2 <= (1 + eps) ||x~||_P^2 + (1 + 1/eps) p delta_j^2 ||x||^2 for any eps > 0 and
p >= lambda_max(P) (one more unknown, with P <= p I): the inequality holds with ``growth`` 1 + eps and
``remainder`` (1 + 1/eps) delta_j^2, and its block keeps the dimension n + 2 m. With
eps = YOUNG_RATIO delta_j the loss is O(delta_j) as with the multiplier, but with a larger constant.
"""

from __future__ import annotations

import math
from dataclasses import replace

import flint
import numpy as np
import scipy.linalg

from ..budget import current_limits, lift_hint
from ..certify import (
    ARB_PRECISION,
    arb_upper,
    as_fmpq,
    as_fmpq_mat,
    spectral_norm_upper,
    symmetric_eigenvalue_bounds,
)
from ..model import SIMULTANEITY_TOLERANCE, HybridFO
from .chain import INFEASIBLE, ChainSDP, CountChain, count_chain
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
from .separated import separated_certificate
from .timing import IterationCounts

__all__ = ["measured_certificate", "measured_lifting", "cells_not_attempted", "sample_map"]

#: Cells per tau_comp of the reset interval and most cells of the cover.
CELLS = (4, 8)

#: The closures (count, vertex) whose block of the shared chains' infeasibility certificate is at
#: least this fraction of the largest make up the relaxation tried before the unshared chains.
PROBE_WEIGHT = 0.5

#: Contractions tried: one SDP solve, just below 1, decides (the SDPs are large; no growth bound above 1).
MEASURED_SEARCH = ContractionSearch(fractions=(0.999,), refine_steps=0, growth_bounds=())

#: Steps paired in the constraints between steps (fewer than for held samples: more inequalities).
#: 1 instead of 2 certified the same corpus loops (175 of 300) with links of r + 3 m instead of
#: r + 4 m, 10-15 % faster on the slowest.
MEASURED_LAG = 1

#: Largest closure block with the remainder as an S-procedure unknown (beyond it: Young's inequality).
#: The closure holds n + 2 m + n; at n = 20, m = 3 (46) Young's inequality certified the same c two to
#: three times faster (16 s instead of 35 to 74 s on a loaded machine).
MAX_BLOCK_DIMENSION = 32

#: eps / delta_j in Young's inequality (module notes; about sqrt(p) balances its two terms).
YOUNG_RATIO = 4


def sample_map(model: HybridFO) -> flint.fmpq_mat:
    """K = gamma H_g^T Qy Psi: the sampled state's effect on the inner iterations (exact)."""
    H_g, _ = exact_gains(model)
    return as_fmpq(model.gamma) * H_g.transpose() * as_fmpq_mat(model.Qy) * as_fmpq_mat(model.Psi)


def measured_lifting(model: HybridFO) -> PeriodLifting:
    """The lifting of ``measured`` sampling without the plant's flow (``keep`` = 0: each cell adds its own)."""
    n, m = model.A.shape[0], model.Qu.shape[0]
    a = blocks([[1]], [m], [m]) - as_fmpq(model.gamma) * as_fmpq_mat(model.Qu)
    return PeriodLifting(
        a,
        blocks([[sample_map(model), 0]], [m], [n, m]),
        blocks([[0, 1]], [m], [n, m]),
        blocks([[0, 0], [0, 0]], [n, m], [n, m]),
        blocks([[0], [1]], [n, m], [m]),
        (blocks([[0, 1]], [m], [n, m]),),
    )


def _vertices(counts: IterationCounts, per_step: int, most: int) -> list[float]:
    """Vertices r_0 = period_low < ... < r_J = period_high of cells: ``per_step`` per tau_comp, at most ``most``."""
    low, high = counts.period_low, counts.period_high
    if high <= low:
        return [low]
    number = min(most, max(1, math.ceil(per_step * (high - low) / counts.tau_comp)))
    width = (high - low) / number
    return [low + i * width for i in range(number)] + [high]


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
        self._vertices: dict[float, tuple[flint.fmpq_mat, float]] = {}

    def vertex(self, r: float) -> tuple[flint.fmpq_mat, float]:
        """(F~, eps): F~ the float exponential at r as a rational and ||F(r) - F~||_2 <= eps (ball
        arithmetic); computed once per r."""
        if r not in self._vertices:
            self._vertices[r] = self._vertex(r)
        return self._vertices[r]

    def _vertex(self, r: float) -> tuple[flint.fmpq_mat, float]:
        top = scipy.linalg.expm(self.augmented * r)[: self.n]
        F = as_fmpq_mat(top)
        with flint.ctx.workprec(ARB_PRECISION):
            length = flint.arb(as_fmpq(r))
            exact = flint.arb_mat([[flint.arb(as_fmpq(v)) * length for v in row] for row in self.augmented]).exp()
            total = flint.arb(0)
            for i in range(self.n):
                for j in range(self.n + self.m):
                    total += (exact[i, j] - flint.arb(F[i, j])) ** 2
            return F, arb_upper(total.sqrt())

    def remainder(self, low: float, high: float, rounding: float) -> float:
        """A bound of ||F(s) - theta F~(low) - (1 - theta) F~(high)||_2 for s in [low, high], given
        the rounding bound of both vertices: h^2 / 2 sup ||F''|| (h = (high - low) / 2, the linear
        interpolation error), F'' = E(s) A [A, B] with ||E(s)|| <= e^{mu s}, plus ``rounding``."""
        with flint.ctx.workprec(ARB_PRECISION):
            h = (flint.arb(as_fmpq(high)) - flint.arb(as_fmpq(low))) / 2
            growth = (flint.arb(self.mu) * flint.arb(as_fmpq(high))).exp()
            second = h * h / 2 * flint.arb(as_fmpq(self.norm_A)) * flint.arb(as_fmpq(self.norm_AB)) * growth
            return arb_upper(second + flint.arb(as_fmpq(rounding)))


def with_remainder(ineq: PeriodInequality, n: int, radius: flint.fmpq, group: int) -> PeriodInequality:
    """``ineq`` with xi+ increased by rho, ||rho|| <= radius ||x||: on (zeta, rho) with the constraint
    radius^2 ||x||^2 - ||rho||^2 >= 0 (multiplier ``group``), or beyond MAX_BLOCK_DIMENSION through
    Young's inequality."""
    width, N = ineq.dim, ineq.state.nrows()
    if width + n > MAX_BLOCK_DIMENSION:
        if radius == 0:
            return ineq
        eps = YOUNG_RATIO * radius
        return replace(ineq, growth=1 + eps, remainder=(1 + 1 / eps) * radius * radius)
    dims = [width, n]
    rho = blocks([[0, 1]], [n], dims)
    state = blocks([[ineq.state, 0]], [N], dims)
    new_state = blocks([[ineq.new_state, 0]], [N], dims) + blocks([[0, 1], [0, 0]], [n, N - n], [width, n])
    extended = [blocks([[rows, 0]], [rows.nrows()], dims) for rows in (ineq.left, ineq.right)]
    return replace(
        ineq,
        new_state=new_state,
        state=state,
        left=flint.fmpq_mat(extended[0].table() + (radius * state).table() + rho.table()),
        right=flint.fmpq_mat(extended[1].table() + (radius * state).table() + (-rho).table()),
        groups=ineq.groups + (group,) * (N + n),
    )


def _remainders(exponentials: _Exponentials, vertices: list[float], counts: IterationCounts) -> dict:
    """(count, vertex) -> the largest remainder bound of the cells at the vertex that can hold the count."""
    roundings = [exponentials.vertex(r)[1] for r in vertices]
    radius: dict[tuple[int, int], flint.fmpq] = {}
    if len(vertices) == 1:
        radius = {(k, 0): as_fmpq(roundings[0]) for k in _cell_counts(counts, vertices[0], 0.0)}
    for j, (low, high) in enumerate(zip(vertices[:-1], vertices[1:], strict=True)):
        bound = as_fmpq(exponentials.remainder(low, high, max(roundings[j], roundings[j + 1])))
        for k in _cell_counts(counts, 0.5 * (low + high), 0.5 * (high - low) * (1 + 1e-12)):
            for vertex in (j, j + 1):
                radius[k, vertex] = max(radius.get((k, vertex), bound), bound)
    return radius


def _count_chains(
    exponentials: _Exponentials,
    vertices: list[float],
    counts: IterationCounts,
    lift: PeriodLifting,
    facts: ProjectionFacts,
    rate: float,
) -> list[CountChain]:
    """Per count, its chain (:mod:`.chain`) with one closure per vertex of a cell that can hold it,
    with the largest remainder of those cells (:func:`_unshared` splits it per vertex).

    The constraints of a count are built once (on the lifting without the flow, whose new state
    is linear in ``keep``); each vertex adds its flow F~ x to the new state.
    """
    n, m = exponentials.n, exponentials.m
    maps = [exponentials.vertex(r)[0] for r in vertices]
    radius = _remainders(exponentials, vertices, counts)
    chains = []
    for k in sorted({k for k, _ in radius}):
        base = preconditioned(period_inequality(lift, k, facts, MEASURED_LAG), lift, rate)
        ends = [vertex for count, vertex in sorted(radius) if count == k]
        empty = flint.fmpq_mat(0, base.dim)
        objectives = []
        for vertex in ends:
            keep = blocks([[maps[vertex]], [0]], [n, m], [n + m])
            objectives.append(
                replace(
                    base, new_state=base.new_state + keep * base.state, left=empty, right=empty, groups=(), balances=()
                )
            )
        chain = count_chain(base, objectives, lift.state_dim, m)
        closures = tuple(
            with_remainder(end, n, radius[k, vertex], chain.multipliers + i)
            for i, (end, vertex) in enumerate(zip(chain.closures, ends, strict=True))
        )
        chains.append(replace(chain, closures=closures, multipliers=chain.multipliers + len(closures)))
    return chains


def _unshared(chains: list[CountChain]) -> list[CountChain]:
    """One chain per count and vertex (its own multipliers and storages: exactly the lifted
    inequality of the vertex), in the order of the closures of ``chains``."""
    return [replace(chain, closures=(end,)) for chain in chains for end in chain.closures]


def _proves(certificate: IncrementalCertificate | None) -> bool:
    """Whether ``certificate`` is verified with a contraction below 1."""
    return certificate is not None and certificate.certified and certificate.contraction < 1


def _relaxation_infeasible(shared: ChainSDP, single: list[CountChain], state_dim: int) -> bool:
    """Whether the unshared chains ``single`` are found infeasible (the solver's certificate of
    infeasibility, possibly at its reduced accuracy) at the contraction the ``shared`` SDP last
    failed at, through a relaxation (a subset of the chains): those of the closures the shared SDP's
    infeasibility certificate weighs at least PROBE_WEIGHT of the largest, or without such a
    certificate the chain of each count's shortest period. ``False`` when the subset is every chain
    (the relaxation is the problem itself)."""
    if shared.contraction is None:
        return False
    weights = shared.closure_weights
    if weights is None:
        picked = [chain for i, chain in enumerate(single) if i == 0 or single[i - 1].count != chain.count]
    else:
        picked = [chain for chain, weight in zip(single, weights, strict=True) if weight >= PROBE_WEIGHT]
    if len(picked) == len(single):
        return False
    probe = ChainSDP(picked, state_dim)
    return probe.solve(shared.contraction) is None and probe.status in INFEASIBLE


def cells_not_attempted(model: HybridFO) -> str | None:
    """Why the certificate over cells is not attempted (n + m above ``max_sdp_states``, and how to
    raise it), or ``None`` when it is."""
    states, limit = model.A.shape[0] + model.Qu.shape[0], current_limits().max_sdp_states
    if states <= limit:
        return None
    return (
        f"the measured certificate over cells of the period lengths was not attempted: n + m = {states} "
        f"states, beyond the limit max_sdp_states = {limit} {lift_hint('max_sdp_states')}"
    )


def measured_certificate(
    model: HybridFO, counts: IterationCounts, u: np.ndarray, rate_lower: float = 0.0
) -> IncrementalCertificate | None:
    """The smallest contraction c found on (xi, e) over every period length and count, verified.

    When n + m is at most the ``max_sdp_states`` of :class:`~hfo_analysis.budget.Limits` (every
    closure holds the whole Lyapunov matrix P: a 30-state plant with 3 inputs took over 3 minutes;
    raise the limit to try larger plants): as
    :func:`~hfo_analysis.convergence.incremental.incremental_certificate` with the norm-bounded
    cover of the period maps of the module notes (CELLS), each count's inequalities as a chain
    (:mod:`.chain`) shared by the count's vertices. Then (and alone above the limit) the certificate
    of :mod:`.separated` (the plant's transient in one norm: small LMIs whatever n; tried second
    because it fails on most loops, and costs up to 0.7 s on the slowest of the corpus of
    studies/benchmarks). Then one chain per count and vertex (the lifted form), unless a relaxation
    of it is already infeasible (:func:`_relaxation_infeasible`; on that corpus the unshared
    chains succeed on 4 loops, all where the shared ones stopped on a numerical error, and their
    relaxations were feasible there). The first certificate with c < 1, or the last one tried;
    ``None`` when no c < 1 is feasible.
    """
    if cells_not_attempted(model) is not None:
        return separated_certificate(model, counts, u, rate_lower, sample_map(model), MEASURED_LAG, MEASURED_SEARCH)
    lift = measured_lifting(model)
    facts = projection_facts(model, lift, u)
    vertices = _vertices(counts, *CELLS)
    method = (
        f"measured samples over every period length ({max(1, len(vertices) - 1)} cells with rigorous "
        "exponential bounds) and the projection inequalities between steps"
    )
    chains = _count_chains(_Exponentials(model), vertices, counts, lift, facts, rate_lower)
    shared = ChainSDP(chains, lift.state_dim)
    certificate = certify(shared, rate_lower, method, MEASURED_SEARCH)
    if _proves(certificate):
        return certificate
    separated = separated_certificate(model, counts, u, rate_lower, sample_map(model), MEASURED_LAG, MEASURED_SEARCH)
    if _proves(separated):
        return separated
    single = _unshared(chains)
    if _relaxation_infeasible(shared, single, lift.state_dim):
        return certificate
    return certify(ChainSDP(single, lift.state_dim), rate_lower, method, MEASURED_SEARCH)
