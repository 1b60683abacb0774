"""The slowest admissible periodic solution: a lower bound of the loop's worst rate per input period.

Every admissible periodic pattern of inner-iteration counts (k_1, ..., k_L) is a solution of
H_FO whose linearised period maps T_k compose to T_{k_L} ... T_{k_1}; near the fixed point (where
the linearisation is exact, :mod:`~hfo_analysis.convergence.linear`) that solution contracts, or
expands, by rho(T_{k_L} ... T_{k_1})^{1/L} per period. The largest such value is a lower bound of
the worst asymptotic rate over all solutions, as in joint-spectral-radius algorithms
(Gripenberg's branch and bound): products are grown one count at a time, level by level, and a
branch is kept only while its norm bound ||product||^{1/L} (in a norm close to extremal, when one
is known) exceeds the best spectral radius found. Branches whose timing is infeasible are cut by
propagating the interval of G1 phases at the input changes; a candidate is accepted only when
:func:`~hfo_analysis.convergence.timing.periodic_pattern` finds its periodic timing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from ..model import SIMULTANEITY_TOLERANCE, Case3Order
from .linear import spectral_radius
from .timing import IterationCounts, PeriodicPattern, periodic_pattern

__all__ = ["PatternWitness", "slowest_pattern", "MAX_PATTERN_LENGTH"]

#: Longest pattern of inner-iteration counts searched.
MAX_PATTERN_LENGTH = 16

#: Products kept per level (the best by their norm bound) when the search is not pruned enough,
#: for maps of dimension up to BEAM_DIMENSION; larger maps keep fewer (down to BEAM_FLOOR).
BEAM_WIDTH = 300
BEAM_DIMENSION = 6
BEAM_FLOOR = 20

#: Periodic-timing LPs solved at most (each accepted candidate needs one).
MAX_TIMING_CHECKS = 120


@dataclass(frozen=True)
class PatternWitness:
    """An admissible periodic solution and the spectral radius per period of its linearisation."""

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
            f"{self.radius_per_period:.6g} per input period"
        )


def _phase_step(counts: IterationCounts) -> Callable[[tuple[float, float], int], tuple[float, float] | None]:
    """Interval of G1 phases (units of tau_comp) at the next input change after a period with k steps."""
    a = counts.period_low / counts.tau_comp * (1 - SIMULTANEITY_TOLERANCE)
    b = counts.period_high / counts.tau_comp * (1 + SIMULTANEITY_TOLERANCE)
    lo, hi = (0.0, 1.0) if counts.order is Case3Order.G1_FIRST else (-1.0, 0.0)

    def step(interval: tuple[float, float], k: int) -> tuple[float, float] | None:
        low, high = max(lo, interval[0] + a - k), min(hi, interval[1] + b - k)
        return (low, high) if low <= high else None

    return step


def _weighted(P: NDArray[np.float64] | None, dim: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(W, W^-1) with ||T||_P = ||W T W^-1||_2, W = P^{1/2} (identity without P)."""
    if P is None:
        return np.eye(dim), np.eye(dim)
    root = np.real(scipy.linalg.sqrtm((P + P.T) / 2))
    return root, np.linalg.inv(root)


def slowest_pattern(
    maps: dict[int, NDArray[np.float64]],
    counts: IterationCounts,
    evaluate: Callable[[PeriodicPattern], float],
    norm: NDArray[np.float64] | None = None,
    max_length: int = MAX_PATTERN_LENGTH,
) -> PatternWitness | None:
    """The admissible periodic pattern with the largest spectral radius per period found.

    Parameters
    ----------
    maps
        Linearised period map T_k for each count k (at a representative period length).
    counts
        The admissible counts and timing.
    evaluate
        Spectral radius per period of a pattern with its admissible timing (measured sampling
        recomputes the maps at the pattern's own period lengths; otherwise the product of ``maps``).
    norm
        A matrix P whose norm ||.||_P is close to extremal for the maps (sharper pruning), or ``None``.
    max_length
        Longest pattern tried.
    """
    dim = next(iter(maps.values())).shape[0]
    beam = max(BEAM_FLOOR, int(BEAM_WIDTH * min(1.0, (BEAM_DIMENSION / dim) ** 2)))
    W, W_inv = _weighted(norm, dim)
    scaled = {k: W @ T @ W_inv for k, T in maps.items()}
    step = _phase_step(counts)
    start = (0.0, 1.0) if counts.order is Case3Order.G1_FIRST else (-1.0, 0.0)
    best: PatternWitness | None = None
    checks = 0

    def consider(pattern: tuple[int, ...], radius: float) -> None:
        """Accept ``pattern`` (of linearised radius ``radius`` per period) if it beats the best and is admissible."""
        nonlocal best, checks
        if (best is not None and radius <= best.radius_per_period * (1 + 1e-12)) or checks >= MAX_TIMING_CHECKS:
            return
        checks += 1
        timing = periodic_pattern(counts, pattern)
        if timing is not None:
            exact = evaluate(timing)
            if best is None or exact > best.radius_per_period:
                best = PatternWitness(timing, exact)

    for k in counts.constant or counts.all:
        consider((k,), spectral_radius(scaled[k]))
    level = []
    for k in counts.all:
        interval = step(start, k)
        if interval is not None:
            level.append(((k,), scaled[k], interval))
    for length in range(2, max_length + 1):
        children = []
        for pattern, product, interval in level:
            for k in counts.all:
                if k > pattern[0]:  # one rotation of each cyclic pattern: the largest count first
                    continue
                following = step(interval, k)
                if following is None:
                    continue
                children.append(((*pattern, k), scaled[k] @ product, following))
        if not children:
            break
        products = np.stack([product for _, product, _ in children])  # batched: one LAPACK call per level
        bounds = np.linalg.norm(products, 2, axis=(1, 2)) ** (1.0 / length)
        radii = np.max(np.abs(np.linalg.eigvals(products)), axis=1) ** (1.0 / length)
        for (pattern, _, _), radius in zip(children, radii, strict=True):
            if len(set(pattern)) > 1:
                consider(pattern, float(radius))
        floor = 0.0 if best is None else best.radius_per_period
        keep = np.flatnonzero(bounds > floor * (1 + 1e-9))
        if keep.size > beam:
            keep = keep[np.argsort(-bounds[keep])[:beam]]
        level = [children[i] for i in keep]
        if not level:
            break
    return best
