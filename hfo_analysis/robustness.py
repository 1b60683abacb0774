"""Sampled robustness margins of H_FO in the sense of Theorem 3 (th:robust) and Definition def:teclose.

Theorem 3 says: for every tau, epsilon > 0 there is delta > 0 such that every solution of
H_FO^{delta iota} (H_FO^iota's definition, with iota of the definition of iota) is (tau, epsilon)-close to *some*
solution of H_FO. :func:`robustness_margin` estimates, along one perturbation direction iota, the
largest delta for which this holds on a *sample* of solutions:

1. the direction (:class:`PerturbationDirection`) is the problem's ``[perturbation]`` section (or
   a part of it, or A_hat = B_hat = H_hat = J); delta scales all of it:
   A + delta s A_hat, B + delta s B_hat, H + delta s H_hat (s = ``perturbation.scale``),
   timer rates -1 + delta kappa, resets tau_comp + delta theta_comp and
   [tau_min + delta theta_min, tau_max + delta theta_max]. delta = 1 is the file's perturbation;
   with ``"ones"``, delta is the mu of Table I;
2. for each delta, several admissible solutions of H_FO^{delta iota} are simulated exactly
   (:func:`~hfo_analysis.simulate.simulate`): reset policies min, max, mid and a few seeded
   random ones;
3. for each of them, nominal solutions of H_FO with matching set-valued choices are simulated: the
   reset values of tau_c are chosen so that the nominal input changes happen as close as possible
   to the perturbed ones *with the same number of gradient steps in between* (``"matched"``) and,
   when that nominal solution still jumps differently (G1/G2) within the horizon, the perturbed
   reset values clipped to [tau_min, tau_max] (``"clipped"``); same sampling and Case (iii) order;
4. eps(delta) = max over the sampled perturbed solutions of min over their nominal candidates of
   :func:`~hfo_analysis.arc.closeness` (hybrid-time horizon t + j <= tau);
5. delta_max = the largest evaluated delta below which every evaluated delta has eps <= the target,
   refined by (geometric) bisection between it and the first failing delta.

This is a sampled estimate, not a certificate (``certified = False``). The true eps(delta) is a
sup over every solution of H_FO^{delta iota} of an inf over every solution of H_FO; the sampled one
errs in both directions, so it is neither a lower nor an upper bound:

* optimistic (the sampled eps can only be smaller, delta_max larger):

  - finitely many perturbed solutions, all from phi(0, 0) itself and with one Case (iii) order:
    the sup over every solution (every reset sequence, both orders) can only be larger;
  - one direction iota: a perturbation result of the kind Theorem 3's proof invokes
    ([hybridfeedcntrl, Prop. 6.34]) is usually stated for every perturbation of size at most
    delta (and initial conditions within delta of phi(0, 0)); one direction samples that set;

* pessimistic (the sampled eps can only be larger, delta_max smaller):

  - at most two nominal candidates per perturbed solution, from the same phi(0, 0) and with the
    same Case (iii) order; the resets are matched greedily, period by period, and the first
    period (fixed by phi(0, 0)) is not matched at all: the best nominal solution can only be
    closer;

* either way:

  - closeness on a grid (``points`` per flow interval, :func:`~hfo_analysis.arc.closeness`):
    the sup over the grid of (t, j) can only be smaller than the sup over dom, the inf over the
    grid of s only larger. The jumps are always on the grid, and on Section VI the sup sits at
    jumps (4 to 40 points give the same eps), hence the small default;
  - a finite grid of delta: eps(delta) need not be monotone, and the threshold is only bracketed;

and, as in Theorem 3 itself, a finite horizon tau.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .arc import HybridArc, closeness
from .errors import ProblemError
from .lti import is_hurwitz
from .model import SIMULTANEITY_TOLERANCE, Case3Order, Sampling, Semantics, parse_semantics
from .problem import FOProblem, Perturbation
from .serialise import json_key, to_json
from .simulate import simulate
from .validation import as_choice, as_scalar

__all__ = [
    "DIRECTIONS",
    "PerturbationDirection",
    "SampledSolution",
    "RobustnessPoint",
    "RobustnessResult",
    "perturbation_direction",
    "robustness_margin",
]

#: Names accepted by :func:`perturbation_direction`.
DIRECTIONS = ("problem", "model", "timers", "ones")

_TIMERS = ("kappa_c", "kappa_g", "theta_comp", "theta_min", "theta_max")

_METHOD = (
    "sampled estimate (Theorem 3, Definition of (tau, epsilon)-closeness): eps(delta) = max over sampled "
    "solutions of H_FO^(delta iota) (reset policies, seeded random resets) of min over nominal solutions "
    "with matched resets of the grid closeness; delta_max by a geometric grid and bisection; not a certificate"
)


# -- the direction iota -------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PerturbationDirection:
    """A perturbation direction iota of H_FO^iota (Section V-B); delta scales every entry.

    Attributes
    ----------
    name
        ``"problem"``, ``"model"``, ``"timers"`` or ``"ones"`` (:func:`perturbation_direction`).
    A_hat, B_hat, H_hat
        The model errors at delta = 1 (the file's ``scale`` included).
    kappa_c, kappa_g, theta_comp, theta_min, theta_max
        The timer errors at delta = 1 (C_iota and the rates of F_iota).
    """

    name: str
    A_hat: NDArray[np.float64]
    B_hat: NDArray[np.float64]
    H_hat: NDArray[np.float64]
    kappa_c: float = 0.0
    kappa_g: float = 0.0
    theta_comp: float = 0.0
    theta_min: float = 0.0
    theta_max: float = 0.0

    @property
    def has_model(self) -> bool:
        """Whether A_hat, B_hat or H_hat is non-zero."""
        return any(np.any(matrix != 0) for matrix in (self.A_hat, self.B_hat, self.H_hat))

    @property
    def has_timers(self) -> bool:
        """Whether a kappa or a theta is non-zero."""
        return any(getattr(self, name) != 0 for name in _TIMERS)

    def at(self, delta: float) -> Perturbation:
        """The perturbation delta iota (``scale`` = delta, the timer errors multiplied by delta)."""

        def matrix(value: NDArray[np.float64]) -> NDArray[np.float64] | None:
            return value if np.any(value != 0) else None

        return Perturbation(
            A_hat=matrix(self.A_hat),
            B_hat=matrix(self.B_hat),
            H_hat=matrix(self.H_hat),
            scale=delta,
            **{name: delta * getattr(self, name) for name in _TIMERS},
        )

    def admissible_limit(self, problem: FOProblem) -> tuple[float, str, bool]:
        """The sup of the delta >= 0 for which delta iota is admissible, the constraint that binds, and
        whether the sup itself is admissible.

        Admissible: kappa delta < 1 (timers count down), theta delta > -tau for tau_comp, tau_min,
        tau_max (C_iota), tau_min + delta theta_min <= tau_max + delta theta_max (a non-empty
        reset interval, G_{2,iota}) and phi(0, 0) in C_iota. ``(inf, "", True)`` if every delta is.
        """
        timing, start = problem.timing, problem.initial_state()
        limits = [(math.inf, "", True)]
        for name in ("kappa_c", "kappa_g"):
            if getattr(self, name) > 0:
                limits.append((1.0 / getattr(self, name), f"{name} delta < 1 (the timer must count down)", False))
        for name, tau, label in (
            ("theta_comp", timing.tau_comp, "tau_comp"),
            ("theta_min", timing.tau_min, "tau_min"),
            ("theta_max", timing.tau_max, "tau_max"),
        ):
            if getattr(self, name) < 0:
                limits.append((tau / -getattr(self, name), f"{label} + {name} delta > 0", False))
        if self.theta_min > self.theta_max:
            limits.append(
                (
                    (timing.tau_max - timing.tau_min) / (self.theta_min - self.theta_max),
                    "a non-empty reset interval tau_min + theta_min delta <= tau_max + theta_max delta",
                    True,
                )
            )
        for name, low, theta, label in (
            ("tau_c", timing.tau_max, self.theta_max, "tau_max + theta_max delta"),
            ("tau_g", timing.tau_comp, self.theta_comp, "tau_comp + theta_comp delta"),
        ):
            if theta < 0:
                bound = (low - float(start[name])) / -theta
                limits.append((bound, f"initial.{name} <= {label} (phi(0,0) in C_iota)", True))
        return min(limits, key=lambda item: item[0])

    def to_dict(self) -> dict[str, Any]:
        """The direction at delta = 1, JSON-ready."""
        return to_json(self)


def perturbation_direction(problem: FOProblem, kind: str | None = None) -> PerturbationDirection:
    """The direction iota that delta scales, from the problem's ``[perturbation]`` section.

    Parameters
    ----------
    problem
        The problem; its ``perturbation`` (if any) defines ``"problem"``, ``"model"``, ``"timers"``.
    kind
        ``"problem"``: the whole section (model matrices times its ``scale``, and timer errors);
        ``"model"``: only A_hat, B_hat, H_hat; ``"timers"``: only kappa, theta; ``"ones"``:
        A_hat = B_hat = H_hat = J (all ones, Section VI) and no timer error, so that delta is the mu
        of Table I. ``None``: ``"problem"`` if the problem has a perturbation, else ``"ones"``.

    Raises
    ------
    ProblemError
        If ``kind`` is unknown, or names a part of the perturbation that is absent or zero.
    """
    if kind is None:
        kind = "problem" if problem.perturbation is not None else "ones"
    kind = as_choice(kind, DIRECTIONS, "direction")
    plant = problem.plant
    if kind == "ones":
        return PerturbationDirection(
            "ones", np.ones((plant.n, plant.n)), np.ones((plant.n, plant.m)), np.ones((plant.p, plant.m))
        )
    if problem.perturbation is None:
        raise ProblemError(
            f"direction {kind!r}: the problem has no [perturbation] section (direction 'ones' needs none)"
        )
    pert = problem.perturbation
    A_hat, B_hat, H_hat = problem.perturbation_matrices()
    timers = {name: getattr(pert, name) for name in _TIMERS}
    if kind == "model":
        timers = dict.fromkeys(_TIMERS, 0.0)
    if kind == "timers":
        A_hat, B_hat, H_hat = np.zeros_like(A_hat), np.zeros_like(B_hat), np.zeros_like(H_hat)
    direction = PerturbationDirection(kind, A_hat, B_hat, H_hat, **timers)
    if not (direction.has_model or direction.has_timers):
        what = {"problem": "perturbation", "model": "model perturbation (A_hat, B_hat, H_hat)"}
        missing = what.get(kind, "timer perturbation (kappa, theta)")
        raise ProblemError(f"direction {kind!r}: the [perturbation] section has no {missing} (every entry is zero)")
    return direction


# -- results --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SampledSolution:
    """One sampled solution of H_FO^{delta iota}: its reset policy (and seed) and Case (iii) order."""

    __json_attributes__ = ("label", "reset", "seed", "case3")

    reset: str
    seed: int | None
    case3: str

    @property
    def label(self) -> str:
        """``min``, ``max``, ``mid`` or ``random(seed)``."""
        return self.reset if self.seed is None else f"{self.reset}({self.seed})"


@dataclass(frozen=True)
class RobustnessPoint:
    """eps(delta) and how it was reached.

    Attributes
    ----------
    delta
        The scale of the direction.
    epsilon
        Max over the sampled solutions of their closeness to the best nominal candidate.
    per_solution
        That closeness for each sampled solution (order of :attr:`RobustnessResult.solutions`).
    nominal
        Which nominal candidate was closest for each solution: ``"matched"`` or ``"clipped"``.
    patterns_match
        Whether, for each solution, the closest nominal solution has the same sequence of jump kinds
        (G1/G2) up to the horizon; when not, (tau, epsilon)-closeness compares different jumps at
        the same j and epsilon is large.
    hurwitz
        Whether A + delta s A_hat is Hurwitz (Assumption 1 read for the perturbed plant; Theorem 3
        does not need it).
    """

    delta: float
    epsilon: float = field(metadata=json_key("eps"))
    per_solution: tuple[float, ...] = field(metadata=json_key("eps_per_solution"))
    nominal: tuple[str, ...] = field(metadata=json_key("nominal_candidate"))
    patterns_match: tuple[bool, ...] = field(metadata=json_key("jump_patterns_match"))
    hurwitz: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return to_json(self)


@dataclass(frozen=True, eq=False)
class RobustnessResult:
    """A sampled robustness margin along one direction (Theorem 3); see :func:`robustness_margin`.

    Attributes
    ----------
    delta_max
        Largest evaluated delta such that every evaluated delta <= it has eps(delta) <= ``eps``
        (0.0 if none does).
    delta_fail
        Smallest evaluated delta above ``delta_max`` with eps > ``eps`` (``None``: none failed).
    tau, eps
        Hybrid-time horizon (t + j <= tau) and the target epsilon.
    curve
        Every evaluated point, by increasing delta.
    solutions
        The sampled solutions of H_FO^{delta iota} (the same at every delta).
    direction
        The direction iota; ``delta_admissible`` is the sup of the admissible delta along it.
    points_per_interval
        Closeness grid points per flow interval.
    monotone
        Whether eps(delta) is non-decreasing over the curve (up to 1e-9 relative).
    method, certified, notes
        How the numbers were obtained; ``certified`` is always false.
    """

    __json_attributes__ = (
        "delta_max",
        "delta_fail",
        "eps_at_delta_max",
        "tau",
        "eps",
        "curve",
        "deltas",
        "eps_curve",
        "solutions",
        "direction",
        "delta_admissible",
        "sampling",
        "case3",
        "points_per_interval",
        "monotone",
        "method",
        "certified",
        "notes",
    )

    delta_max: float
    delta_fail: float | None
    tau: float
    eps: float
    curve: tuple[RobustnessPoint, ...]
    solutions: tuple[SampledSolution, ...]
    direction: PerturbationDirection
    delta_admissible: float
    sampling: str
    case3: str
    points_per_interval: int
    monotone: bool
    method: str
    notes: tuple[str, ...]
    certified: bool = False

    @property
    def eps_at_delta_max(self) -> float:
        """eps(delta_max) (0.0 when delta_max = 0)."""
        return next((p.epsilon for p in self.curve if p.delta == self.delta_max), 0.0)

    @property
    def deltas(self) -> list[float]:
        """The evaluated deltas, increasing."""
        return [point.delta for point in self.curve]

    @property
    def eps_curve(self) -> list[float]:
        """eps(delta) at :attr:`deltas`."""
        return [point.epsilon for point in self.curve]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (keys of ``hfo robustness --json``)."""
        return to_json(self)


# -- nominal solutions with matched choices --------------------------------------------------------------


class _Nominal:
    """The nominal problem, its timer data, and the nominal arcs already simulated (by reset sequence)."""

    def __init__(self, problem: FOProblem, sampling: str, case3: str, t_end: float, j_max: int) -> None:
        self.problem = problem.replace(perturbation=None)
        timing, start = problem.timing, problem.initial_state()
        self.tau_comp, self.low, self.high = timing.tau_comp, timing.tau_min, timing.tau_max
        self.tau_c0, self.tau_g0 = float(start["tau_c"]), float(start["tau_g"])
        self.sampling, self.case3, self.t_end, self.j_max = sampling, case3, t_end, j_max
        self.g1_first = parse_semantics(case3=case3).g1_first
        self.tol = SIMULTANEITY_TOLERANCE * self.tau_comp
        self._arcs: dict[tuple[float, ...], HybridArc] = {}

    def arc(self, resets: Sequence[float]) -> HybridArc:
        """The nominal arc with these tau_c reset values (used in order, then the last one repeated)."""
        values = [*resets, *([resets[-1]] * max(0, self.j_max + 1 - len(resets)))] if resets else [self.low]
        key = tuple(values)
        arc = self._arcs.get(key)
        if arc is None:
            arc = self._arcs[key] = simulate(
                self.problem, self.t_end, self.j_max, self.sampling, values, case3=self.case3
            )
        return arc

    def clipped(self, arc: HybridArc) -> list[float]:
        """The perturbed arc's reset values of tau_c, clipped to [tau_min, tau_max]."""
        after_jumps = arc.tau_c[arc.jump_rows]
        return list(np.clip(after_jumps[np.array(arc.jump_kinds) == "G2"], self.low, self.high))

    def matched(self, arc: HybridArc) -> list[float]:
        """Reset values putting each nominal input change as close as possible to the perturbed one.

        The nominal G1 jumps happen at tau_g(0,0) + i tau_comp (G2 leaves tau_g alone). For each
        perturbed input period (between consecutive G2 jumps, with k G1 jumps in between), the
        reset r is taken in the sub-interval of [tau_min, tau_max] giving the nominal period the
        same k (Case (iii) counted by the order), closest to the perturbed G2 time; when no r gives
        k, the closest r in [tau_min, tau_max]. The reset after the last perturbed G2 jump is the
        clipped one (:meth:`clipped`).
        """
        kinds = np.array(arc.jump_kinds)
        g2 = np.flatnonzero(kinds == "G2")
        targets, counts = arc.jump_times[g2], np.diff(g2) - 1
        inset, T, resets = 1e3 * self.tol, self.tau_c0, []
        for target, k in zip(targets[1:], counts, strict=True):
            wanted = target - T
            if self.g1_first:  # G1 jumps at times in (T, T + r] belong to the period
                first = max(0, math.floor((T + self.tol - self.tau_g0) / self.tau_comp) + 1)
                lower = self.tau_g0 + (first + k - 1) * self.tau_comp - T if k > 0 else 0.0
                upper = self.tau_g0 + (first + k) * self.tau_comp - T - inset
            else:  # G1 jumps at times in [T, T + r)
                first = max(0, math.ceil((T - self.tol - self.tau_g0) / self.tau_comp))
                lower = (self.tau_g0 + (first + k - 1) * self.tau_comp - T if k > 0 else 0.0) + inset
                upper = self.tau_g0 + (first + k) * self.tau_comp - T
            lo, hi = max(self.low, lower), min(self.high, upper)
            r = float(np.clip(wanted, lo, hi)) if lo <= hi else float(np.clip(wanted, self.low, self.high))
            resets.append(r)
            T += r
        return resets + self.clipped(arc)[len(resets) :]

    def closest(self, perturbed: HybridArc, tau: float, points: int) -> tuple[float, str, bool]:
        """The closeness of ``perturbed`` to its closest nominal candidate, that candidate's name, and
        whether it jumps like ``perturbed`` (same kinds, G1/G2, for t + j <= ``tau``).

        The ``"matched"`` candidate (:meth:`matched`) first; the ``"clipped"`` one (:meth:`clipped`)
        only when the matched one jumps differently and the two differ.
        """
        kinds = _horizon_kinds(perturbed, tau)
        matched, clipped = self.matched(perturbed), self.clipped(perturbed)
        arc = self.arc(matched)
        best = (closeness(perturbed, arc, tau, points).epsilon, "matched", _horizon_kinds(arc, tau) == kinds)
        if not best[2] and not np.allclose(clipped, matched, rtol=0, atol=1e-12):
            arc = self.arc(clipped)
            value = closeness(perturbed, arc, tau, points).epsilon
            if value < best[0]:
                best = (value, "clipped", _horizon_kinds(arc, tau) == kinds)
        return best


def _horizon_kinds(arc: HybridArc, tau: float) -> tuple[str, ...]:
    """The jump kinds of the jumps j with (t_j, j) in dom, t_j + j <= tau."""
    times = arc.jump_times
    keep = times + np.arange(1, times.size + 1) <= tau
    return tuple(np.array(arc.jump_kinds)[keep])


# -- the estimate -------------------------------------------------------------------------------------------


class _Evaluator:
    """eps(delta) for a fixed problem, direction, horizon and set of sampled solutions."""

    def __init__(
        self,
        problem: FOProblem,
        direction: PerturbationDirection,
        tau: float,
        solutions: tuple[SampledSolution, ...],
        sampling: str,
        points: int,
        nominal: _Nominal,
    ) -> None:
        self.problem, self.direction, self.tau, self.solutions = problem, direction, tau, solutions
        self.sampling, self.points, self.nominal = sampling, points, nominal
        self.cache: dict[float, RobustnessPoint] = {}

    def __call__(self, delta: float) -> RobustnessPoint:
        point = self.cache.get(delta)
        if point is None:
            point = self.cache[delta] = self._evaluate(delta)
        return point

    def _evaluate(self, delta: float) -> RobustnessPoint:
        problem = self.problem.replace(perturbation=self.direction.at(delta))
        nominal, best = self.nominal, []
        with np.errstate(all="ignore"):  # a perturbed plant that is not Hurwitz may overflow: eps = inf
            for solution in self.solutions:
                perturbed = simulate(
                    problem,
                    nominal.t_end,
                    nominal.j_max,
                    self.sampling,
                    solution.reset,
                    solution.seed or 0,
                    solution.case3,
                    perturbed=True,
                )
                best.append(nominal.closest(perturbed, self.tau, self.points))
        values, names, patterns = zip(*best, strict=True)
        A = self.problem.plant.A + delta * self.direction.A_hat
        return RobustnessPoint(delta, max(values), values, names, patterns, is_hurwitz(A, name="A + delta A_hat").holds)


def robustness_margin(
    problem: FOProblem,
    tau: float,
    eps: float,
    direction: str | PerturbationDirection | None = None,
    *,
    sampling: Sampling | str | None = None,
    case3: Case3Order | str | None = None,
    deltas: Sequence[float] | None = None,
    delta_range: tuple[float, float] = (1e-4, 1.0),
    grid: int = 9,
    refine: bool = True,
    rtol: float = 0.02,
    max_refinements: int = 12,
    resets: Sequence[str] = ("min", "max", "mid"),
    random_solutions: int = 3,
    seed: int = 0,
    points: int = 5,
    semantics: Semantics | None = None,
) -> RobustnessResult:
    """Estimate the largest delta with sampled solutions of H_FO^{delta iota} (tau, eps)-close to H_FO.

    A sampled estimate of the delta of Theorem 3 along one direction iota, with the
    (tau, epsilon)-closeness of the paper computed by
    :func:`~hfo_analysis.arc.closeness`; see the module docstring for the method and its limits.
    It is not a certificate (``certified = False``).

    Parameters
    ----------
    problem
        The problem; its ``[initial]`` table gives phi(0, 0) for both systems.
    tau
        Hybrid-time horizon: points with t + j <= tau are compared.
    eps
        Target epsilon.
    direction
        ``"problem"``, ``"model"``, ``"timers"``, ``"ones"`` (:func:`perturbation_direction`), a
        :class:`PerturbationDirection`, or ``None`` (``"problem"`` if the problem has a
        perturbation, else ``"ones"``). delta multiplies the whole direction: model matrices and
        the timer errors kappa, theta alike (delta = 1 is the file's perturbation).
    sampling, case3, semantics
        Semantics of both systems (:func:`~hfo_analysis.semantics.parse_semantics`; the reset
        policies are those sampled, ``resets`` and ``random_solutions``).
    deltas
        Explicit values of delta (>= 0) instead of the automatic grid.
    delta_range, grid
        The automatic grid: ``grid`` geometrically spaced values over ``delta_range``, the top cut
        to the admissible deltas; extended by decades when the target fails at the bottom or holds
        at the top (up to three decades up, then bisection downwards).
    refine, rtol, max_refinements
        Bisect (geometrically) between delta_max and the first failing delta until their ratio is
        at most 1 + ``rtol``, at most ``max_refinements`` times.
    resets, random_solutions, seed
        The sampled solutions: one per reset policy in ``resets`` and ``random_solutions`` random
        ones with seeds ``seed``, ``seed + 1``, ...
    points
        Points per flow interval of the closeness grid.

    Returns
    -------
    RobustnessResult

    Raises
    ------
    ProblemError
        For tau <= 0, eps <= 0, an unknown direction or policy, a delta that is negative or makes
        the perturbation inadmissible (e.g. an empty reset interval), or a direction for which every
        delta > 0 is inadmissible.

    Examples
    --------
    >>> from hfo_analysis import load_problem
    >>> problem = load_problem("problems/paper_section6.toml")
    >>> result = robustness_margin(problem, 20.0, 0.1, "ones", deltas=[1e-3, 1e-2], refine=False)
    >>> result.delta_max, result.delta_fail, result.certified
    (0.001, 0.01, False)
    """
    # Long only by its signature and docstring (17 documented parameters); the body is the steps in order.
    tau, eps = as_scalar(tau, "tau", positive=True), as_scalar(eps, "eps", positive=True)
    _check_sampling(points, random_solutions, resets)
    semantics = parse_semantics(semantics, sampling=sampling, case3=case3)  # its reset policies are sampled here
    sampling, case3 = semantics.sampling.value, semantics.case3.value
    if not isinstance(direction, PerturbationDirection):
        direction = perturbation_direction(problem, direction)
    limit, binding, inclusive = direction.admissible_limit(problem)
    if limit <= 0:
        raise ProblemError(f"direction {direction.name!r}: every delta > 0 violates {binding}")
    solutions = _sampled_solutions(resets, random_solutions, seed, case3)
    nominal = _Nominal(problem, sampling, case3, tau + 1.0, math.floor(tau) + 1)
    evaluate = _Evaluator(problem, direction, tau, solutions, sampling, points, nominal)
    notes: list[str] = []
    grid_values = _grid(deltas, delta_range, grid, (limit, binding, inclusive), notes)
    lo, hi = _search(
        evaluate, grid_values, eps, 0.999 * limit if deltas is None else None, refine, rtol, max_refinements
    )
    curve = tuple(sorted(evaluate.cache.values(), key=lambda p: p.delta))
    monotone = all(b.epsilon >= a.epsilon * (1 - 1e-9) for a, b in itertools.pairwise(curve))
    notes += _notes(curve, lo, hi, eps, monotone, refine, rtol)
    return RobustnessResult(
        delta_max=lo,
        delta_fail=hi,
        tau=tau,
        eps=eps,
        curve=curve,
        solutions=solutions,
        direction=direction,
        delta_admissible=limit,
        sampling=sampling,
        case3=case3,
        points_per_interval=points,
        monotone=monotone,
        method=_METHOD,
        notes=tuple(notes),
    )


def _check_sampling(points: int, random_solutions: int, resets: Sequence[str]) -> None:
    """Raise :class:`ProblemError` unless the sampling options of :func:`robustness_margin` are valid."""
    if not isinstance(points, int) or points < 2:
        raise ProblemError(f"points: expected an integer >= 2, found {points!r}")
    if not isinstance(random_solutions, int) or random_solutions < 0:
        raise ProblemError(f"random_solutions: expected a non-negative integer, found {random_solutions!r}")
    for policy in resets:
        if policy not in ("min", "max", "mid"):
            raise ProblemError(f"resets: expected min, max or mid, found {policy!r}")


def _sampled_solutions(
    resets: Sequence[str], random_solutions: int, seed: int, case3: str
) -> tuple[SampledSolution, ...]:
    """One solution per reset policy, then ``random_solutions`` random ones with seeds seed, seed + 1, ..."""
    solutions = tuple(SampledSolution(policy, None, case3) for policy in resets) + tuple(
        SampledSolution("random", seed + i, case3) for i in range(random_solutions)
    )
    if not solutions:
        raise ProblemError("solutions: expected at least one reset policy or random solution")
    return solutions


def _grid(
    deltas: Sequence[float] | None,
    delta_range: tuple[float, float],
    grid: int,
    admissibility: tuple[float, str, bool],
    notes: list[str],
) -> list[float]:
    """The first deltas to evaluate: ``deltas`` checked, or ``grid`` geometric values over ``delta_range``
    cut to the admissible deltas (``admissibility`` from :meth:`PerturbationDirection.admissible_limit`;
    a cut is recorded in ``notes``)."""
    limit, binding, inclusive = admissibility
    if deltas is not None:
        values = sorted({_delta(value) for value in deltas})
        if not values:
            raise ProblemError("deltas: expected at least one value")
        for value in values:
            if value > limit or (value == limit and not inclusive):
                bound = "<=" if inclusive else "<"
                raise ProblemError(
                    f"delta = {value:g}: inadmissible perturbation, needs {binding} (delta {bound} {limit:g})"
                )
        return values
    low, high = (as_scalar(value, "delta_range", positive=True) for value in delta_range)
    if high < low:
        raise ProblemError(f"delta_range: expected low <= high, found ({low:g}, {high:g})")
    if not isinstance(grid, int) or grid < 2:
        raise ProblemError(f"grid: expected an integer >= 2, found {grid!r}")
    if high >= limit:
        high = 0.999 * limit
        notes.append(f"grid cut at delta = {high:.4g}: admissibility needs {binding} (delta < {limit:.4g})")
        low = min(low, high / 10)
    return list(np.geomspace(low, high, grid))


def _search(
    evaluate: _Evaluator,
    grid_values: list[float],
    eps: float,
    ceiling: float | None,
    refine: bool,
    rtol: float,
    max_refinements: int,
) -> tuple[float, float | None]:
    """(delta_max, delta_fail) after evaluating ``grid_values``, extending them by up to three decades
    (at most to ``ceiling``; ``None``: no extension) while no delta fails, and bisecting geometrically."""

    def bracket() -> tuple[float, float | None]:
        lo = 0.0
        for point in sorted(evaluate.cache.values(), key=lambda p: p.delta):
            if point.epsilon > eps:
                return lo, point.delta
            lo = point.delta
        return lo, None

    for value in grid_values:
        evaluate(value)
    lo, hi = bracket()
    top = grid_values[-1]
    for _ in range(3 if ceiling is not None else 0):
        if hi is not None:
            break
        top = min(10 * top, ceiling)
        if top in evaluate.cache:
            break
        evaluate(top)
        lo, hi = bracket()
    refinements = 0
    while refine and hi is not None and (lo == 0 or hi / lo > 1 + rtol) and refinements < max_refinements:
        evaluate(math.sqrt(lo * hi) if lo > 0 else hi / 10)
        lo, hi = bracket()
        refinements += 1
    return lo, hi


def _delta(value: float) -> float:
    number = as_scalar(value, "deltas")
    if number < 0:
        raise ProblemError(f"deltas: expected non-negative numbers, found {number:g}")
    return number


def _notes(
    curve: tuple[RobustnessPoint, ...],
    lo: float,
    hi: float | None,
    eps: float,
    monotone: bool,
    refine: bool,
    rtol: float,
) -> list[str]:
    """What the reader of a :class:`RobustnessResult` must know about its numbers."""
    notes = [
        "sampled estimate, not a certificate, and neither a lower nor an upper bound of the true eps(delta): "
        "finitely many perturbed solutions along one direction (the sup over all of them can only be larger: "
        "delta_max may be optimistic), each against at most two nominal candidates (the best nominal solution can "
        "only be closer: eps may be pessimistic)",
        "closeness is evaluated on a grid of points per flow interval (arc.closeness; errs either way); the "
        "horizon tau is finite",
    ]
    if hi is None:
        notes.append(f"eps <= {eps:g} at every evaluated delta: delta_max = {lo:g} is the largest delta tried")
    elif lo == 0:
        notes.append(f"eps > {eps:g} already at the smallest evaluated delta = {hi:g}: delta_max = 0")
    elif hi / lo > 1 + rtol:
        why = "refinement budget exhausted" if refine else "no refinement"
        notes.append(f"threshold only bracketed in [{lo:g}, {hi:g}] ({why})")
    if not monotone:
        notes.append("eps(delta) is not monotone on the evaluated deltas: delta_max is the first crossing")
    if any(not all(point.patterns_match) for point in curve if hi is None or point.delta <= hi):
        notes.append(
            "at some delta a perturbed solution has a different sequence of jumps (G1/G2) than every nominal "
            "candidate: (tau, eps)-closeness then compares different jumps at the same j, and eps jumps up"
        )
    if any(not point.hurwitz for point in curve):
        first = min(point.delta for point in curve if not point.hurwitz)
        notes.append(
            f"the perturbed plant A + delta A_hat is not Hurwitz from delta = {first:g} on the curve (Theorem 3 "
            "assumes Assumption 1 for the nominal plant only; its solutions then diverge from the nominal ones)"
        )
    return notes
