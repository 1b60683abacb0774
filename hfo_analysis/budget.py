"""Up-front estimates of the work of a command, and the limits it must stay within.

Every entry point that can run for long or allocate much estimates its work before it starts and
refuses, with one :class:`~hfo_analysis.errors.ProblemError` naming the estimate and the option
that lifts the limit, instead of running silently for minutes, filling the memory, or letting a
C or Rust solver abort the process:

=========================  ========================================================  ===================
estimate                   where                                                     limit (CLI option)
=========================  ========================================================  ===================
gradient steps per period  tau_max / tau_comp (Assumption 2's time-scale ratio)      ``--max-jumps``
jumps of a simulation      t_end (rate_g / tau_comp + rate_c / tau_min), or j_max    ``--max-jumps``
memory of a simulation     its rows (x, u, y_s, z, timers) and the flow propagators  ``--max-memory``
Lyapunov SDP               n (n + 1) / 2 unknowns; Clarabel's KKT matrix ~ n^4       ``--max-sdp-states``
exact rational checks      k x k rational LDL^T, O(k^3) (k = m for the step sizes)   ``--max-sdp-states``
closed-loop verdict        K admissible inner-iteration counts per input period      ``--max-counts``
sweep                      points of the Cartesian product of the ``--set`` axes     ``--max-points``
dense linear algebra       the plant's n (eig, expm of A); n^2 for margin's pencil   ``--max-states``
=========================  ========================================================  ===================

Numbers beyond the range of double precision are refused too, with what causes them: Theorem 1's
factor q^(ell/2) (:func:`check_constants`) and the growth of the gradient steps of three input
periods (:func:`check_verdict`).

The limits in force are a :class:`Limits` held in a context variable: the CLI sets them from its
options with :func:`limits`; library callers may do the same::

    with limits(Limits(max_jumps=10**8)):
        arc = simulate(problem, 1e4)
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

import numpy as np

from .errors import ProblemError

if TYPE_CHECKING:
    from .convergence.timing import IterationCounts
    from .problem import FOProblem

__all__ = [
    "Limits",
    "LimitError",
    "LIMIT_OPTIONS",
    "limits",
    "current_limits",
    "lift_hint",
    "default_max_memory",
    "check_dense",
    "check_file_entries",
    "check_plant",
    "check_timescales",
    "check_simulation",
    "check_sdp",
    "check_exact",
    "check_constants",
    "check_verdict",
    "check_points",
    "simulation_jumps",
    "simulation_bytes",
    "sdp_bytes",
    "parse_memory",
]

#: The option of ``hfo`` lifting each limit (a refusal names it beside the :class:`Limits` field).
LIMIT_OPTIONS = {
    "max_jumps": "--max-jumps",
    "max_memory": "--max-memory",
    "max_sdp_states": "--max-sdp-states",
    "max_counts": "--max-counts",
    "max_points": "--max-points",
    "max_states": "--max-states",
}

#: Floats of flow propagators a simulation keeps at most (simulate.CACHE_FLOATS), in bytes.
_CACHE_BYTES = 8 * 2**22


def default_max_memory() -> int:
    """Half the memory available now (Linux ``MemAvailable``), at most 8 GiB; 4 GiB if unknown."""
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return min(8 * 2**30, int(line.split()[1]) * 1024 // 2)
    except (OSError, ValueError, IndexError):
        pass
    return 4 * 2**30


@dataclass(frozen=True)
class Limits:
    """The limits of one command (see the module table).

    Attributes
    ----------
    max_jumps
        Jumps of one simulation, and gradient steps G1 in one input period.
    max_memory
        Bytes one computation may allocate (estimated).
    max_sdp_states
        Largest state dimension of a Lyapunov SDP (the design's SDP over the gains, one solve per
        decay rate). Measured on this 2-core machine: ``hfo design`` takes about 30 s at n = 30 and
        7 min at n = 50. The ``measured`` closed-loop certificate (P on n + m states) is not
        attempted beyond it (n = 20, m = 3: 15 to 60 s on a loaded machine; n = 30: over 3 min).
    max_counts
        Admissible inner-iteration counts per input period the closed-loop verdict analyses:
        its period maps, pattern search and certificates grow linearly in them (measured: about
        0.13 s per count, 32 s for 251 counts of up to 1000 inner iterations).
    max_points
        Points of a sweep.
    max_states
        Largest dense matrix decomposed: the plant's n (every command computes eigenvalues and
        matrix exponentials of A, about 25 s at n = 3000 on this machine), or n^2 for the
        Kronecker sums of ``margin``.
    """

    max_jumps: int = 2_000_000
    max_memory: int = field(default_factory=default_max_memory)
    max_sdp_states: int = 30
    max_counts: int = 250
    max_points: int = 10_000
    max_states: int = 1000

    def __post_init__(self) -> None:
        for item in fields(self):
            value = getattr(self, item.name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ProblemError(f"{item.name}: expected a positive integer, found {value!r}")


_LIMITS: ContextVar[Limits | None] = ContextVar("hfo_limits", default=None)


def current_limits() -> Limits:
    """The limits in force (the defaults unless :func:`limits` set others)."""
    return _LIMITS.get() or Limits()


@contextmanager
def limits(new: Limits) -> Iterator[Limits]:
    """Put ``new`` in force for the body of the ``with`` statement."""
    token = _LIMITS.set(new)
    try:
        yield new
    finally:
        _LIMITS.reset(token)


class LimitError(ProblemError):
    """A computation was refused because its estimated work exceeds a :class:`Limits` field."""


def lift_hint(name: str) -> str:
    """How to raise the limit ``name`` (a field of :class:`Limits`), in parentheses."""
    return f"(raise it to run anyway: Limits({name}=...) in Python, the option {LIMIT_OPTIONS[name]} of hfo)"


def _refuse(what: str, estimate: str, name: str, limit: float, unit: str = "") -> LimitError:
    shown = _bytes(limit) if name == "max_memory" else f"{limit}{unit}"
    return LimitError(f"{what}: {estimate}, beyond the limit {name} = {shown} {lift_hint(name)}")


def _bytes(count: float) -> str:
    for unit, size in (("TB", 2**40), ("GB", 2**30), ("MB", 2**20)):
        if count >= size:
            return f"{count / size:.3g} {unit}"
    return f"{count / 2**10:.3g} KB"


@dataclass(frozen=True)
class _Rates:
    """Timer constants of the simulated model (nominal, or perturbed as in H_FO^iota)."""

    tau_comp: float
    tau_low: float
    tau_high: float
    rate_c: float
    rate_g: float

    @classmethod
    def of(cls, problem: FOProblem, perturbed: bool) -> _Rates:
        timing, pert = problem.timing, problem.perturbation
        if not perturbed or pert is None:
            return cls(timing.tau_comp, timing.tau_min, timing.tau_max, 1.0, 1.0)
        return cls(
            timing.tau_comp + pert.theta_comp,
            timing.tau_min + pert.theta_min,
            timing.tau_max + pert.theta_max,
            1.0 - pert.kappa_c,
            1.0 - pert.kappa_g,
        )

    @property
    def steps_per_period(self) -> float:
        """Largest number of G1 jumps in one input period."""
        return (self.tau_high / self.rate_c) / (self.tau_comp / self.rate_g) + 1.0

    @property
    def jumps_per_second(self) -> float:
        """G1 and G2 jumps per second of ordinary time, at most."""
        return self.rate_g / self.tau_comp + self.rate_c / self.tau_low


def check_dense(dimension: int, purpose: str, copies: int = 16) -> None:
    """Refuse a dense decomposition of a ``dimension`` x ``dimension`` matrix beyond the limits.

    ``copies`` is the number of such matrices held at once (the matrix, its factors, workspace).
    """
    limit = current_limits()
    memory = copies * 8.0 * dimension**2
    if dimension > limit.max_states:
        raise _refuse(purpose, f"dimension {dimension} (dense O(n^3) linear algebra)", "max_states", limit.max_states)
    if memory > limit.max_memory:
        estimate = f"about {_bytes(memory)} of dense matrices of dimension {dimension}"
        raise _refuse(purpose, estimate, "max_memory", limit.max_memory)


def check_file_entries(separators: int, path: str) -> None:
    """Refuse to parse a problem file with more array entries than a plant within ``max_states`` needs.

    ``separators`` (the commas of the file) bound its array entries from above. Parsing TOML costs
    about 5 us and 200 bytes per number (measured: 9e6 numbers, 52 s and 2 GB), so the entries of
    three dense matrices of the largest dimension allowed (A, Psi, Qy) plus 1e5 are accepted.
    """
    limit = current_limits().max_states
    allowed = 3 * limit**2 + 100_000
    if separators > allowed:
        estimate = f"about {separators:.3g} array entries to parse (the largest plant accepted needs {allowed:.3g})"
        raise _refuse(str(path), estimate, "max_states", limit)


def check_plant(problem: FOProblem) -> None:
    """Refuse a plant whose dense linear algebra exceeds the limits (:func:`check_dense` on A)."""
    check_dense(problem.plant.n, f"plant with {problem.plant.n} states")


def check_timescales(problem: FOProblem, perturbed: bool = False) -> None:
    """Refuse a time-scale ratio tau_max / tau_comp beyond ``max_jumps`` gradient steps per period.

    Raises
    ------
    ProblemError
        E.g. ``timing.tau_comp = 1e-300 s gives 2e+299 gradient steps per input period ...``.
    """
    rates = _Rates.of(problem, perturbed)
    steps = rates.steps_per_period
    limit = current_limits().max_jumps
    if steps > limit:
        which = "H_FO^iota's timers give" if perturbed else f"timing.tau_comp = {problem.timing.tau_comp:.3g} s gives"
        raise _refuse(
            "timing",
            f"{which} {steps:.3g} gradient steps per input period (tau_max / tau_comp = "
            f"{rates.tau_high:.3g} / {rates.tau_comp:.3g})",
            "max_jumps",
            limit,
        )


#: Largest natural logarithm of a growth factor that double precision represents (e^709 ~ 8e307).
_LOG_FLOAT_MAX = 709.0


def check_constants(problem: FOProblem) -> None:
    """Refuse constants whose work or range exceeds the limits: time scales, exact m x m checks, q^(ell/2).

    The Lyapunov SDP is only used up to :data:`~hfo_analysis.certify.EXACT_STATES` states (larger
    plants are certified without it), so the SDP size is not a limit of the constants.

    Raises
    ------
    ProblemError
        As :func:`check_timescales` and :func:`check_exact`, or when Theorem 1's factor q^(ell/2)
        overflows double precision (q > 1 and many gradient steps per input period).
    """
    from .constants import step_size_analysis, timescale_ell

    check_timescales(problem)
    check_exact(problem.plant.m, "constants: the exact rational bounds on the eigenvalues of Qu + H^T Qy H (m x m)")
    try:
        H = problem.H
    except ProblemError:
        return  # the constants report the singular A themselves
    steps = step_size_analysis(problem.objective.Qu, problem.objective.Qy, H, problem.algorithm.gamma)
    ell = timescale_ell(problem.timing)
    if steps.sqrt_q > 1 and ell * math.log(steps.sqrt_q) > _LOG_FLOAT_MAX:
        raise ProblemError(
            f"constants: Theorem 1's factor q^(ell/2) = {steps.sqrt_q:.6g}^{ell} overflows double precision "
            f"(q = {steps.q:.4g} > 1, ell = {ell} gradient steps per input period from tau_min / tau_comp); "
            f"q < 1 needs gamma < 2 mu_u / L^2 = {steps.gamma_max_q:.4g}"
        )


def simulation_jumps(problem: FOProblem, t_end: float, j_max: int | None = None, perturbed: bool = False) -> float:
    """An upper estimate of the jumps of a simulation up to ``t_end`` (and ``j_max``)."""
    rates = _Rates.of(problem, perturbed)
    jumps = t_end * rates.jumps_per_second + rates.steps_per_period + 2.0
    return jumps if j_max is None else min(jumps, j_max + rates.steps_per_period + 1.0)


def simulation_bytes(problem: FOProblem, jumps: float) -> float:
    """Estimated peak memory of a simulation with ``jumps`` jumps: its rows, copies, propagators."""
    plant = problem.plant
    n, m, p = plant.n, plant.m, plant.p
    rows = 2.0 * jumps + 2.0
    row_bytes = 8.0 * (n + 2 * m + p + 5) + 8.0  # the floats of a row, its jump kind
    return 3.0 * rows * row_bytes + 16 * 8.0 * (n + m + 1) ** 2 + _CACHE_BYTES


def check_simulation(problem: FOProblem, t_end: float, j_max: int | None = None, perturbed: bool = False) -> None:
    """Refuse a simulation whose estimated jumps or memory exceed the limits in force.

    Raises
    ------
    ProblemError
        Naming the estimate (jumps, bytes), what causes it, and ``--max-jumps`` / ``--max-memory``.
    """
    check_timescales(problem, perturbed)
    rates = _Rates.of(problem, perturbed)
    limit = current_limits()
    jumps = simulation_jumps(problem, t_end, j_max, perturbed)
    if jumps > limit.max_jumps:
        cause = (
            f"{rates.rate_g / rates.tau_comp:.3g} gradient steps and {rates.rate_c / rates.tau_low:.3g} input "
            "changes per second"
        )
        raise _refuse(
            "simulate",
            f"about {jumps:.3g} jumps up to t = {t_end:.6g} ({cause}; j_max or a shorter t_end bounds them)",
            "max_jumps",
            limit.max_jumps,
        )
    memory = simulation_bytes(problem, jumps)
    if memory > limit.max_memory:
        raise _refuse(
            "simulate",
            f"about {_bytes(memory)} of memory for {jumps:.3g} jumps of a {problem.plant.n}-state plant",
            "max_memory",
            limit.max_memory,
        )


def sdp_bytes(states: int) -> float:
    """Estimated memory of Clarabel's KKT factorisation for a Lyapunov SDP in ``states`` states."""
    unknowns = states * (states + 1) / 2
    return 12.0 * unknowns**2


def check_sdp(states: int, purpose: str) -> None:
    """Refuse a Lyapunov SDP in ``states`` states beyond ``max_sdp_states`` or the memory limit.

    Parameters
    ----------
    states
        Dimension of the SDP's matrix variable P.
    purpose
        What the SDP computes, for the message (e.g. ``"design: the Lyapunov SDP over the gains"``).
    """
    limit = current_limits()
    unknowns = states * (states + 1) // 2
    memory = sdp_bytes(states)
    estimate = f"{states} states, {unknowns} unknowns, about {_bytes(memory)} for the solver"
    if states > limit.max_sdp_states:
        raise _refuse(purpose, estimate, "max_sdp_states", limit.max_sdp_states, " states")
    if memory > limit.max_memory:
        raise _refuse(purpose, estimate, "max_memory", limit.max_memory)


#: Exact rational checks (O(k^3) Python operations on rationals) are refused beyond this many times
#: ``max_sdp_states`` rows: measured, m = 50 takes 0.3 s, m = 500 more than 90 s.
EXACT_SHARE = 5


def check_exact(size: int, purpose: str) -> None:
    """Refuse an exact rational check (an LDL^T factorisation in python-flint) of a ``size`` x ``size`` matrix."""
    limit = current_limits().max_sdp_states
    if size > EXACT_SHARE * limit:
        raise _refuse(
            purpose, f"{size} rows", "max_sdp_states", limit, f" x {EXACT_SHARE} = {EXACT_SHARE * limit} rows"
        )


def check_verdict(problem: FOProblem, counts: IterationCounts, perturbed: bool = False) -> None:
    """Refuse a closed-loop verdict over more than ``max_counts`` admissible inner-iteration counts.

    The verdict (:func:`~hfo_analysis.convergence.closed_loop_verdict`) builds a period map per
    admissible count k (``counts``, from :func:`~hfo_analysis.convergence.iteration_counts`),
    searches count patterns over them and certifies every count: its work grows linearly in their
    number K (and in k through the period maps).
    """
    check_timescales(problem, perturbed)
    k_min, k_max = counts.k_min, counts.k_max
    number = len(counts.all)
    _check_period_growth(problem, 3 * k_max)
    check_sdp(2 * problem.plant.m, "check: the closed-loop verdict's common Lyapunov SDP (2 m states)")
    limit = current_limits().max_counts
    if number > limit:
        raise _refuse(
            "check: the closed-loop verdict",
            f"{k_min}..{k_max} inner iterations per input period (tau_comp = {counts.tau_comp:.3g} s) give "
            f"{number} admissible counts to analyse (about {number * 0.13:.0f} s)",
            "max_counts",
            limit,
        )


def _check_period_growth(problem: FOProblem, steps: int) -> None:
    """Refuse when ``steps`` gradient steps can amplify an error beyond double precision.

    One step of the held-output gradient iteration maps an error e to (I - gamma K) e with
    K = Qu + H^T Qy H, the Hessian of u -> Phi(u, H u + d).
    """
    try:
        H = problem.H
    except ProblemError:
        return
    objective, gamma = problem.objective, problem.algorithm.gamma
    hessian = objective.Qu + H.T @ objective.Qy @ H
    growth = float(np.linalg.norm(np.eye(problem.plant.m) - gamma * hessian, 2))
    if growth > 1 and steps * math.log(growth) > _LOG_FLOAT_MAX:
        raise ProblemError(
            f"check: the closed-loop verdict: one gradient step can amplify an error by ||I - gamma K|| = "
            f"{growth:.3g} (algorithm.gamma = {gamma:.3g}, K = Qu + H^T Qy H), {steps} steps (three input periods) "
            f"by {growth:.3g}^{steps}, beyond double precision"
        )


def check_points(points: int) -> None:
    """Refuse a sweep of more than ``max_points`` points."""
    limit = current_limits().max_points
    if points > limit:
        raise _refuse("sweep", f"{points} points (the product of the sweep axes)", "max_points", limit)


def parse_memory(text: str) -> int:
    """Bytes of a memory size such as ``2G``, ``500M``, ``1.5e9`` (the ``--max-memory`` option of ``hfo``).

    Raises
    ------
    ProblemError
        If the text is not a positive size.
    """
    units = {"K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}
    value = text.strip().upper().removesuffix("B")
    factor = units.get(value[-1:], 1)
    number = value[:-1] if value[-1:] in units else value
    try:
        size = float(number) * factor
    except ValueError:
        raise ProblemError(f"max_memory: expected a size such as 4G or 500M, found {text!r}") from None
    if not math.isfinite(size) or size < 1:
        raise ProblemError(f"max_memory: expected a positive size, found {text!r}")
    return int(size)
