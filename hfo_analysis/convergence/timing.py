"""Admissible timing of H_FO's input periods: inner-iteration counts and periodic patterns.

G1 events lie on a lattice of spacing tau_comp that input changes do not reset, so a period of
length r in the reset interval holds floor or ceil of r / tau_comp of them (Case (iii) order
deciding coincident events).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from ..model import SIMULTANEITY_TOLERANCE, Case3Order, HybridFO, parse_semantics

__all__ = ["IterationCounts", "iteration_counts", "PeriodicPattern", "periodic_pattern"]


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
    order = parse_semantics(case3=order).case3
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
    an LP in T_0 .. T_{L-1}; among its solutions the one farthest from the window ends (largest
    common slack) is returned, so that the timing survives the simulator's floating-point timers.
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
    # variables T_0 .. T_{L-1} and a slack s that keeps every input change away from the G1 lattice
    rows, rhs = [], []
    for i in range(length):
        row = np.zeros(length + 1)
        row[i] -= 1.0
        offset = 0.0
        if i + 1 < length:
            row[i + 1] += 1.0
        else:
            row[0] += 1.0
            offset = partial[length]
        rows += [row, -row]
        rhs += [b - offset, -(a - offset)]
        window = np.zeros(length + 1)
        window[i], window[length] = 1.0, 1.0
        rows.append(window)  # T_i + s <= upper bound of its window
        rhs.append(bounds[i][1])
        window = np.zeros(length + 1)
        window[i], window[length] = -1.0, 1.0
        rows.append(window)  # T_i - s >= lower bound
        rhs.append(-bounds[i][0])
    objective = np.zeros(length + 1)
    objective[length] = -1.0  # the most robust timing: largest s
    result = linprog(
        objective,
        A_ub=np.array(rows),
        b_ub=np.array(rhs),
        bounds=[(None, None)] * length + [(0.0, 0.5)],
        method="highs",
    )
    if result.status != 0:
        return None
    result.x = result.x[:length]
    times = np.append(result.x, result.x[0] + partial[length])
    start = result.x[0]
    next_event = (1.0 - start) if counts.order is Case3Order.G1_FIRST else -start
    # the LP allowed the simulator's simultaneity tolerance; the periods themselves stay in range
    periods = tuple(float(r) for r in np.clip(np.diff(times) * counts.tau_comp, counts.period_low, counts.period_high))
    return PeriodicPattern(tuple(pattern), periods, float(next_event * counts.tau_comp))
