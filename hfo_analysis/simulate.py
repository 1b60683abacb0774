"""Exact event-driven simulation of H_FO and H_FO^iota.

The timers decrease linearly, so the next jump time is known in closed form:
h = min(tau_c / rate_c, tau_g / rate_g). Flows in between have a constant input and are integrated
exactly (:class:`~hfo_analysis.flow.LinearFlow`). There is no zero-crossing search and no step
size: the only approximations are floating-point rounding and, for polytopes, the QP tolerance of
the projection (polished on its active set).

Neither the timers nor the reset values of tau_c (a policy stream) depend on (x, u, y_s, z), so
the event schedule is computed from the timers alone, one *input period* at a time: the rows from
a Case (ii) jump (or the start) up to the next one (:class:`_Period`). A period is fixed by the two
timers at its start, and with constant resets a few periods repeat over and over. Its state work
is batched: u and y_s are held over it, so its x rows are e^{A o_i} x + Gamma(o_i) u at the offsets
o_i of its flow ends (Lemma 1) and, while no projection is active, its G1 iterates are affine in
(z, y_s) (:func:`~hfo_analysis.kernels.gradient_steps_matrix`); with the G2 jump closing it (the
jump map G2), the whole period is then one affine map of the state w = (x, u, y_s, z, 1) opening
it (the propagators are the kernels of :mod:`hfo_analysis.kernels`). A period met again is fused
into that matrix (:class:`FusedPeriod`, one product per period); any period of a large plant is
propagated map by map (:class:`SteppedPeriod`); a period met once (random resets make every period
new) takes its flows in the eigenbasis of A when that basis is well conditioned
(:class:`ModalPeriod`, no matrix exponential per new flow length), else map by map. When an
iterate leaves U the G1 steps are taken one by one with the projection, the exact semantics.

The timer arithmetic rounds: when the reset phase differs from the initial one, the timers that
open a period drift by about one unit in the last place per period, and no period would repeat.
Timers that agree to :data:`TIMER_DIGITS` significant digits therefore open the same period, planned
from the first of them: the timers stay periodic, as in exact arithmetic, instead of drifting away
(by about 1e-17 per period); the jump times differ from the drifting ones only by the rounding of
their accumulation t + h (about 1e-14 relative).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from .arc import HybridArc
from .budget import check_simulation
from .errors import ProblemError
from .flow import LinearFlow
from .kernels import Carry, FusedPeriod, ModalPeriod, PeriodMaps, Propagator, SteppedPeriod
from .model import SIMULTANEITY_TOLERANCE, Case3Order, HybridFO, HybridState, ResetPolicy, Sampling, Semantics
from .problem import FOProblem
from .semantics import DEFAULT_T_END, parse_semantics

__all__ = ["simulate", "initial_hybrid_state", "DEFAULT_T_END"]

#: Floats of cached exponentials (per-length pairs and the propagators of planned periods) that one
#: simulation keeps: bounds the memory when flow lengths never repeat (random resets).
CACHE_FLOATS = 2**22

#: Timers opening a period that agree to this many significant digits open the same period.
TIMER_DIGITS = 15

#: Plants with at most this many states fuse each repeated period into one matrix
#: (:class:`FusedPeriod`); larger ones propagate it map by map (:class:`SteppedPeriod`), which
#: is faster for them (measured crossover on one core: about 100 states).
FUSED_STATES = 64


def initial_hybrid_state(problem: FOProblem, model: HybridFO) -> HybridState:
    """phi(0, 0) from the problem's ``[initial]`` table; it must lie in C (or C_iota).

    Raises
    ------
    ProblemError
        If a timer lies outside its interval of C, or u, z lie outside U.
    """
    values = problem.initial_state()
    state = HybridState(
        values["x"], values["u"], values["ys"], values["z"], float(values["tau_c"]), float(values["tau_g"])
    )
    for name, high in (("tau_c", model.tau_c_high), ("tau_g", model.tau_comp)):
        value = getattr(state, name)
        if not 0.0 <= value <= high:
            raise ProblemError(f"initial.{name}: expected a value in [0, {high:g}] (the flow set C), found {value:g}")
    for name in ("u", "z"):
        if not problem.input_set.contains(getattr(state, name), tol=1e-9):
            raise ProblemError(f"initial.{name}: expected a point of the input set U")
    return state


def simulate(
    problem: FOProblem,
    t_end: float = DEFAULT_T_END,
    j_max: int | None = None,
    sampling: Sampling | str | None = None,
    reset: str | Sequence[float] | ResetPolicy | None = None,
    seed: int | None = None,
    case3: Case3Order | str | None = None,
    perturbed: bool = False,
    *,
    semantics: Semantics | None = None,
) -> HybridArc:
    """Simulate one solution of H_FO (H_FO's definition) or H_FO^iota (H_FO^iota's definition) exactly.

    Parameters
    ----------
    problem
        The problem; its ``[initial]`` table gives phi(0, 0).
    t_end
        Final ordinary time (default :data:`DEFAULT_T_END`). The arc ends when a flow reaches
        ``t_end``; jumps due exactly at ``t_end`` are not taken.
    j_max
        Optional maximum number of jumps; the arc is the solution on j <= ``j_max``: after jump
        ``j_max`` it flows until jump ``j_max + 1`` is due (or ``t_end``), like
        :meth:`HybridArc.restrict_j`.
    sampling, reset, seed, case3
        Fields of the semantics replacing those of ``semantics``
        (:func:`~hfo_analysis.semantics.parse_semantics`): the value of y_s at a Case (ii) jump
        (``"pre_jump"``, the jump map G2 as written, ``"post_jump"`` or ``"measured"``), the value
        tau_c is reset to in G2 (``"min"``, ``"max"``, ``"mid"``, ``"random"`` or explicit values,
        used cyclically), the seed of ``"random"``, and the order of G1 and G2 when both timers
        are zero (Case (iii), ``"g1_first"`` or ``"g2_first"``; timers reaching zero within
        ``1e-9 * tau_comp`` of each other are simultaneous).
    perturbed
        Simulate H_FO^iota with the problem's ``[perturbation]`` data.
    semantics
        The semantics (default :data:`~hfo_analysis.semantics.DEFAULT_SEMANTICS`: pre_jump,
        g1_first, mid, seed 0).

    Returns
    -------
    HybridArc
        Rows at the start, at every flow end and after every jump.

    Examples
    --------
    >>> from hfo_analysis import load_problem, simulate
    >>> arc = simulate(load_problem("problems/paper_section6.toml"), 20.0, sampling="post_jump")
    >>> bool(arc.error(load_problem("problems/paper_section6.toml").optimum.x)[-1] < 1e-10)
    True
    """
    if not np.isfinite(t_end) or t_end < 0:
        raise ProblemError(f"t_end: expected a non-negative finite time, found {t_end}")
    if j_max is not None and j_max < 0:
        raise ProblemError(f"j_max: expected a non-negative integer, found {j_max}")
    chosen = parse_semantics(semantics, sampling=sampling, case3=case3, reset=reset, seed=seed)
    check_simulation(problem, float(t_end), j_max, perturbed)
    model = HybridFO.from_problem(problem, perturbed=perturbed, sampling=chosen.sampling)
    resets = chosen.reset.chooser(model.tau_c_low, model.tau_c_high)
    state = initial_hybrid_state(problem, model)
    return _run(model, state, float(t_end), j_max, chosen.g1_first, resets)


@dataclass(frozen=True, eq=False)
class _Shape:
    """Where the jumps of a period are, and the row indices that follow from it.

    Attributes
    ----------
    jumps
        1 for a row after a jump, else 0 (a flow); row 0 counts as one (the G2 jump opening the
        period, or the start of the arc).
    closed
        Whether the period ends with its G2 jump (false for the last period of an arc, cut at
        t_end or j_max).
    x_rows, z_rows
        Flows completed, G1 jumps taken, up to each row: the row of the period's x block and of
        its z iterates.
    kinds
        Kinds of the jumps taken in the period: its G1 jumps, then its G2 jump if closed.
    indices
        (jump flag, x row, z row) at each row, as an array.
    """

    jumps: tuple[int, ...]
    closed: bool
    x_rows: tuple[int, ...]
    z_rows: tuple[int, ...]
    kinds: tuple[str, ...]
    indices: NDArray[np.int64]

    @property
    def g1_steps(self) -> int:
        """Number of G1 jumps in the period."""
        return self.z_rows[-1]


@lru_cache(maxsize=1024)
def _shape(jumps: tuple[int, ...], closed: bool) -> _Shape:
    """The :class:`_Shape` of a period with these ``jumps`` (shared by all periods alike)."""
    x_rows = tuple(itertools.accumulate((1 - jump for jump in jumps[1:]), initial=0))
    z_rows = tuple(itertools.accumulate(jumps[1:], initial=0))
    kinds = ("G1",) * z_rows[-1] + (("G2",) if closed else ())
    return _Shape(jumps, closed, x_rows, z_rows, kinds, np.array([jumps, x_rows, z_rows], dtype=np.int64).T)


@dataclass(frozen=True, eq=False)
class _Period:
    """The schedule of one input period: its rows, from the row after a G2 jump (or the first row
    of the arc) up to the next G2 jump, exclusive.

    Attributes
    ----------
    tau_c, tau_g
        Timers at each row; row 0 opens the period.
    steps
        Ordinary time from the previous row to each row after row 0: a flow length, or 0.0 after a
        G1 jump.
    flows
        Lengths of the flows, in order.
    shape
        Where the jumps are (:class:`_Shape`).
    """

    tau_c: tuple[float, ...]
    tau_g: tuple[float, ...]
    steps: tuple[float, ...]
    flows: tuple[float, ...]
    shape: _Shape

    def head(self, rows: int) -> _Period:
        """The first ``rows`` rows, not closed."""
        shape = _shape(self.shape.jumps[:rows], False)
        return _Period(
            self.tau_c[:rows], self.tau_g[:rows], self.steps[: rows - 1], self.flows[: shape.x_rows[-1]], shape
        )

    def then_flow(self, step: float, tau_c: float, tau_g: float) -> _Period:
        """This period followed by a flow of length ``step`` ending with timers (tau_c, tau_g)."""
        return _Period(
            (*self.tau_c, tau_c),
            (*self.tau_g, tau_g),
            (*self.steps, step),
            (*self.flows, step),
            _shape((*self.shape.jumps, 0), self.shape.closed),
        )


@dataclass(frozen=True)
class _Clock:
    """The timers of H_FO: tau_c, tau_g decrease at rate_c, rate_g (the flow map F); G1 resets tau_g
    to tau_comp (the jump map G1); both reaching zero within ``tolerance`` of each other is Case (iii)."""

    tau_comp: float
    rate_c: float
    rate_g: float
    tolerance: float
    g1_first: bool

    def period(self, tau_c: float, tau_g: float) -> _Period:
        """The input period opened with timers (tau_c, tau_g): flows and G1 jumps until G2 is due."""
        tau_comp, rate_c, rate_g, tolerance = self.tau_comp, self.rate_c, self.rate_g, self.tolerance
        tcs, tgs, steps, flows, jumps = [tau_c], [tau_g], [], [], [1]
        while True:
            if tau_c == 0.0 or tau_g == 0.0:
                if not (tau_g == 0.0 and (tau_c != 0.0 or self.g1_first)):
                    break  # G2 is due: it closes the period
                tau_g = tau_comp
                steps.append(0.0)
                jumps.append(1)
            else:
                to_c, to_g = tau_c / rate_c, tau_g / rate_g
                step = to_c if to_c < to_g else to_g
                simultaneous = abs(to_c - to_g) <= tolerance
                tau_c = 0.0 if (to_c <= to_g or simultaneous) else tau_c - rate_c * step
                tau_g = 0.0 if (to_g <= to_c or simultaneous) else tau_g - rate_g * step
                steps.append(step)
                flows.append(step)
                jumps.append(0)
            tcs.append(tau_c)
            tgs.append(tau_g)
        return _Period(tuple(tcs), tuple(tgs), tuple(steps), tuple(flows), _shape(tuple(jumps), True))

    def cut(self, period: _Period, times: list[float], t_end: float, jumps_left: float) -> _Cut:
        """The part of ``period`` (whose rows are at ``times``) on which the arc is defined.

        Rows are taken while t < t_end; a jump only while ``jumps_left`` allows it (after jump
        j_max the arc flows until the next jump is due); a flow reaching t_end stops there.
        """
        jumps = period.shape.jumps
        for row in range(1, len(times)):
            if times[row - 1] >= t_end:
                return _Cut(period.head(row), times[:row], 0.0, "t_end")
            if jumps[row]:
                if jumps_left <= 0:
                    return _Cut(period.head(row), times[:row], 0.0, "j_max")
                jumps_left -= 1
            elif times[row] >= t_end:
                step = t_end - times[row - 1]
                tau_c, tau_g = period.tau_c[row - 1] - self.rate_c * step, period.tau_g[row - 1] - self.rate_g * step
                return _Cut(period.head(row).then_flow(step, tau_c, tau_g), [*times[:row], t_end], step, "t_end")
        return _Cut(period.head(len(times)), times, 0.0, "t_end" if times[-1] >= t_end else "j_max")


@dataclass(frozen=True)
class _Cut:
    """The last period of an arc: its rows and their times, the length of a last flow stopped at
    t_end (0.0 if none) and why the arc ends."""

    period: _Period
    times: list[float]
    stopped_flow: float
    termination: str


_Plan = tuple[_Period, Propagator]


def _rounded(timers: tuple[float, float]) -> tuple[float, float]:
    """``timers`` to :data:`TIMER_DIGITS` significant digits."""
    return float(f"{timers[0]:.{TIMER_DIGITS - 1}e}"), float(f"{timers[1]:.{TIMER_DIGITS - 1}e}")


class _Plans:
    """The periods met so far and their propagators, keyed by the timers opening them.

    :attr:`known` maps exact timers to plans; :meth:`plan` is asked on a miss. Timers met for the
    first time (up to :data:`TIMER_DIGITS` digits) get a period and a propagator cheap to build:
    a :class:`ModalPeriod` if A has a well-conditioned eigenbasis, else a :class:`SteppedPeriod`
    (one exponential per new flow length); met again, the period enters :attr:`known`, fused
    (:class:`FusedPeriod`) if the plant has at most :data:`FUSED_STATES` states. At most
    :data:`CACHE_FLOATS` floats of propagators are kept.
    """

    def __init__(self, clock: _Clock, maps: PeriodMaps) -> None:
        self.clock, self.maps = clock, maps
        self.preferred = FusedPeriod if maps.carry.n <= FUSED_STATES else SteppedPeriod
        self.known: dict[tuple[float, float], _Plan] = {}
        self._met: dict[tuple[float, float], _Plan] = {}
        self._stored = 0

    def plan(self, timers: tuple[float, float]) -> _Plan:
        """The plan of the period opened with ``timers`` = (tau_c, tau_g)."""
        key = _rounded(timers)
        met = self._met.get(key)
        if met is None:
            period = self.clock.period(*timers)
            first = ModalPeriod if self.maps.flow.modal is not None else SteppedPeriod
            return self._remember(key, (period, first(self.maps, period.flows, period.shape.g1_steps)))
        period, propagator = met
        if not isinstance(propagator, self.preferred):
            met = self._remember(key, (period, self.preferred(self.maps, period.flows, period.shape.g1_steps)))
        self.known[timers] = met
        return met

    def _remember(self, key: tuple[float, float], plan: _Plan) -> _Plan:
        replaced = self._met.get(key)
        self._stored += plan[1].size - (replaced[1].size if replaced else 0)
        if self._stored > CACHE_FLOATS:
            self.known.clear()
            self._met.clear()
            self._stored = plan[1].size
        self._met[key] = plan
        return plan


class _Rows:
    """The recorded rows of an arc, period by period, assembled into a :class:`HybridArc` at the end.

    A period contributes its schedule, the times of its rows, its x block (x after 0, 1, ... flows),
    its z iterates, and its carry (u and y_s are held over the period).
    """

    def __init__(self) -> None:
        self.shapes: list[_Shape] = []
        self.times: list[float] = []
        self.tau_c: list[float] = []
        self.tau_g: list[float] = []
        self.x_blocks: list[NDArray[np.float64]] = []
        self.z_blocks: list[NDArray[np.float64]] = []
        self.carries: list[NDArray[np.float64]] = []

    def add(
        self,
        period: _Period,
        times: list[float],
        x_block: NDArray[np.float64],
        z_block: NDArray[np.float64],
        w: NDArray[np.float64],
    ) -> None:
        """Record the rows of ``period``, opened with the carry ``w``."""
        self.shapes.append(period.shape)
        self.times.extend(times)
        self.tau_c.extend(period.tau_c)
        self.tau_g.extend(period.tau_g)
        self.x_blocks.append(x_block)
        self.z_blocks.append(z_block)
        self.carries.append(w)

    def arc(self, model: HybridFO, carry: Carry, termination: str) -> HybridArc:
        """The arc of the recorded rows."""
        shapes = self.shapes
        counts = np.array([len(shape.jumps) for shape in shapes])
        jumps, x_rows, z_rows = np.concatenate([shape.indices for shape in shapes]).T
        held = np.repeat(np.array(self.carries), counts, axis=0)

        def floats(values: list[float]) -> NDArray[np.float64]:
            return np.fromiter(values, float, len(values))

        return HybridArc(
            t=floats(self.times),
            j=np.cumsum(jumps) - 1,
            x=_gather(self.x_blocks, x_rows, counts),
            u=held[:, carry.u].copy(),
            ys=held[:, carry.ys].copy(),
            z=_gather(self.z_blocks, z_rows, counts),
            tau_c=floats(self.tau_c),
            tau_g=floats(self.tau_g),
            jump_kinds=tuple(itertools.chain.from_iterable(shape.kinds for shape in shapes)),
            termination=termination,
            A_flow=model.A,
            B_flow=model.B,
            rate_c=model.rate_c,
            rate_g=model.rate_g,
        )


def _gather(
    blocks: list[NDArray[np.float64]], rows: NDArray[np.int64], counts: NDArray[np.int64]
) -> NDArray[np.float64]:
    """Row ``rows[r]`` of the block of the period of each recorded row r (``counts`` rows per period)."""
    sizes = np.array([len(block) for block in blocks])
    starts = np.cumsum(sizes) - sizes
    return np.concatenate(blocks)[np.repeat(starts, counts) + rows]


def _run(
    model: HybridFO, state: HybridState, t_end: float, j_max: int | None, g1_first: bool, resets: Iterator[float]
) -> HybridArc:
    """The event loop, one input period at a time (see the module docstring).

    The maps are the model's own (:func:`~hfo_analysis.kernels.gradient_iterator`, :meth:`HybridFO.sample_values`
    and the matrices behind them, :meth:`HybridFO.check_reset`). The last period is computed whole,
    then cut (:meth:`_Clock.cut`): an arc cut at j_max is then exactly the restriction of a longer one.
    """
    n, m = model.B.shape
    flow = LinearFlow(model.A, model.B, cache_size=min(4096, max(16, CACHE_FLOATS // (n * (n + m)))))
    carry = Carry(n, m, model.d.size)
    maps = PeriodMaps(model, flow, carry)
    clock = _Clock(model.tau_comp, model.rate_c, model.rate_g, SIMULTANEITY_TOLERANCE * model.tau_comp, g1_first)
    plans, rows = _Plans(clock, maps), _Rows()
    known = plans.known
    w = carry.pack(state.x, state.u, state.ys, state.z)
    timers, t = (state.tau_c, state.tau_g), 0.0
    jumps_left = math.inf if j_max is None else j_max
    while True:
        period, propagator = known.get(timers) or plans.plan(timers)
        g1_steps = period.shape.g1_steps
        times = list(itertools.accumulate(period.steps, initial=t))
        x_block, z_block, after = propagator(w)
        if times[-1] >= t_end or g1_steps >= jumps_left:
            cut = clock.cut(period, times, t_end, jumps_left)
            x_block = x_block[: cut.period.shape.x_rows[-1] + 1]
            if cut.stopped_flow:  # the last flow stops at t_end: its row replaces the whole flow's
                x_block = np.vstack([x_block[:-1], flow.step(x_block[-2], w[carry.u], cut.stopped_flow)])
            rows.add(cut.period, cut.times, x_block, z_block[: cut.period.shape.g1_steps + 1], w)
            return rows.arc(model, carry, cut.termination)
        rows.add(period, times, x_block, z_block, w)
        w = after
        timers, t = (model.check_reset(next(resets)), period.tau_g[-1]), times[-1]
        jumps_left -= g1_steps + 1
