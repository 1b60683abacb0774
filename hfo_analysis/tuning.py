"""Tuning of the step size gamma and of the reset interval [tau_min, tau_max] by the sharp verdict.

:func:`tune_gamma` and :func:`tune_timing` choose the parameter for which
:func:`~hfo_analysis.convergence.closed_loop_verdict` proves convergence with the fastest
contraction (typically on the pre-fed problem of :func:`~hfo_analysis.design.design_prefeedback`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from .constants import compute_constants
from .convergence import ConvergenceVerdict, closed_loop_verdict
from .model import Case3Order, Sampling, Semantics, parse_semantics
from .problem import Algorithm, FOProblem, Timing
from .serialise import INLINE, to_json

__all__ = ["GammaPoint", "GammaTuning", "tune_gamma", "TimingPoint", "TimingTuning", "tune_timing"]

# -- tuning of gamma -----------------------------------------------------------------------------------

#: Number of step sizes of the coarse grid of :func:`tune_gamma`.
GAMMA_GRID_POINTS = 24


@dataclass(frozen=True)
class GammaPoint:
    """The sharp closed-loop verdict at one step size gamma.

    Attributes
    ----------
    gamma
        Step size of the jump map G1.
    holds
        :func:`~hfo_analysis.convergence.closed_loop_verdict` ``holds`` (True, False or None).
    contraction
        The contraction per input period the verdict proves: the exact global ratio when
        ``holds`` is True, else the common-Lyapunov contraction of the linearised loop (local), or
        ``nan``.
    certified
        Whether ``contraction`` is exactly verified.
    """

    gamma: float
    holds: bool | None
    contraction: float
    certified: bool

    def to_dict(self) -> dict[str, Any]:
        """The point as a JSON-ready dict."""
        return to_json(self)


@dataclass(frozen=True)
class GammaTuning:
    """The step size gamma with the fastest certified closed-loop contraction.

    Attributes
    ----------
    gamma
        The chosen step size.
    holds
        The verdict at ``gamma``: True means every solution converges (certified globally).
    contraction
        Its contraction factor per input period (see :class:`GammaPoint`).
    certified
        True iff ``holds`` is True and the contraction is exactly verified.
    detail
        The verdict's explanation at ``gamma``.
    curve
        Every step size evaluated.
    method
        How gamma was chosen.
    r, q, theorem1_applies
        Theorem 1's radius, the paper's q and whether the theorem applies, at the chosen gamma
        (:func:`~hfo_analysis.constants.compute_constants`).
    """

    gamma: float
    holds: bool | None
    contraction: float
    certified: bool
    detail: str
    curve: tuple[GammaPoint, ...]
    method: str
    r: float
    q: float
    theorem1_applies: bool

    def to_dict(self) -> dict[str, Any]:
        """The tuning as a JSON-ready dict (key ``tuning`` of ``hfo design --tune gamma``)."""
        return to_json(self)


def _proven_contraction(verdict: ConvergenceVerdict) -> tuple[float, bool]:
    """(contraction per input period, certified) that a verdict proves: the exact global ratio when
    it holds, else the common-Lyapunov contraction of the linearised loop (local), else nan."""
    if verdict.holds is True and verdict.global_contraction is not None:
        return verdict.global_contraction, True
    if verdict.holds is not False and verdict.certificate is not None:
        return verdict.certificate.contraction, verdict.certificate.certified
    return math.nan, False


def _gamma_point(
    problem: FOProblem, gamma: float, sampling: Sampling | str, case3: Case3Order | str
) -> tuple[GammaPoint, str]:
    verdict = closed_loop_verdict(problem.replace(algorithm=Algorithm(gamma)), sampling, case3)
    return GammaPoint(gamma, verdict.holds, *_proven_contraction(verdict)), verdict.detail


def _gamma_key(point: GammaPoint) -> tuple[int, float]:
    """Global certificates first, then local (Lyapunov) ones, then the rest; faster contraction first."""
    rank = 0 if point.holds is True else (1 if math.isfinite(point.contraction) else 2)
    return (rank, point.contraction if math.isfinite(point.contraction) else math.inf)


def tune_gamma(
    problem: FOProblem,
    sampling: Sampling | str | None = None,
    case3: Case3Order | str | None = None,
    *,
    semantics: Semantics | None = None,
) -> GammaTuning:
    """Choose gamma so that the sharp closed-loop verdict holds with the fastest contraction.

    gamma is scanned on a geometric grid of :data:`GAMMA_GRID_POINTS` values in
    (0, 2 / lambda_max(Qu)) (beyond it the inner iteration with y_s held, the jump map G1, no longer
    contracts), each judged by :func:`~hfo_analysis.convergence.closed_loop_verdict`; the best one
    (certified global convergence first, then the smallest contraction per input period) is refined
    by bounded scalar minimisation (scipy) between its grid neighbours. Unlike the paper's interval
    (0, 2/(mu_u + L)) of Theorems 1-2, this uses the sharp verdict, not q.

    Parameters
    ----------
    problem
        The problem (e.g. the pre-fed problem of :func:`design_prefeedback`).
    sampling, case3, semantics
        The semantics of the verdict (:func:`~hfo_analysis.semantics.parse_semantics`).
    """
    semantics = parse_semantics(semantics, sampling=sampling, case3=case3)
    sampling, case3 = semantics.sampling, semantics.case3
    gamma_max = 2 / float(np.linalg.eigvalsh(problem.objective.Qu)[-1])
    grid = gamma_max * np.geomspace(1e-3, 0.999, GAMMA_GRID_POINTS)
    evaluated: dict[float, tuple[GammaPoint, str]] = {}

    def point(gamma: float) -> GammaPoint:
        if gamma not in evaluated:
            evaluated[gamma] = _gamma_point(problem, float(gamma), sampling, case3)
        return evaluated[gamma][0]

    points = [point(float(g)) for g in grid]
    best = min(range(len(points)), key=lambda i: _gamma_key(points[i]))
    if math.isfinite(points[best].contraction):
        rank = _gamma_key(points[best])[0]
        low, high = grid[max(best - 1, 0)], grid[min(best + 1, len(grid) - 1)]

        def objective(log_gamma: float) -> float:
            candidate = point(float(math.exp(log_gamma)))
            key = _gamma_key(candidate)
            return key[1] if key[0] <= rank else 2.0 + key[0]

        minimize_scalar(objective, bounds=(math.log(low), math.log(high)), method="bounded", options={"maxiter": 12})
    chosen, detail = min(evaluated.values(), key=lambda item: _gamma_key(item[0]))
    constants = compute_constants(problem.replace(algorithm=Algorithm(chosen.gamma)))
    return GammaTuning(
        gamma=chosen.gamma,
        holds=chosen.holds,
        contraction=chosen.contraction,
        certified=bool(chosen.holds is True and chosen.certified),
        detail=detail,
        curve=tuple(sorted((item[0] for item in evaluated.values()), key=lambda p: p.gamma)),
        method=(
            f"closed_loop_verdict at {len(evaluated)} step sizes: geometric grid of {GAMMA_GRID_POINTS} in "
            f"(0, 2/lambda_max(Qu) = {gamma_max:.6g}) then bounded scalar refinement (scipy); global certificates "
            "first, then local common-Lyapunov ones, smallest contraction per input period"
        ),
        r=constants.radii.r,
        q=constants.steps.q,
        theorem1_applies=constants.theorem1_applies,
    )


# -- tuning of the timing ------------------------------------------------------------------------------

#: Largest number of inner iterations per input period that :func:`tune_timing` considers.
MAX_TIMING_ITERATIONS = 8


@dataclass(frozen=True)
class TimingPoint:
    """The sharp closed-loop verdict for one reset interval [tau_min, tau_max] = [k_min, k_max] tau_comp.

    ``rate`` = -ln(contraction) / tau_max is the decay per second the verdict guarantees: every
    input period contracts by ``contraction`` and lasts at most tau_max (``nan`` without a proof).
    """

    tau_min: float
    tau_max: float
    k_min: int
    k_max: int
    holds: bool | None
    contraction: float
    certified: bool
    rate: float

    def to_dict(self) -> dict[str, Any]:
        """The point as a JSON-ready dict."""
        return to_json(self)


def _timing_key(point: TimingPoint) -> tuple[int, float]:
    """Global certificates first, then local (Lyapunov) ones, then the rest; fastest decay first."""
    rank = 0 if point.holds is True else (1 if math.isfinite(point.rate) else 2)
    return (rank, -point.rate if math.isfinite(point.rate) else math.inf)


@dataclass(frozen=True)
class TimingTuning:
    """The reset interval of tau_c (tau_comp given) with the fastest certified closed-loop decay.

    Attributes
    ----------
    best
        The interval with the fastest guaranteed decay (global certificates first); its keys are
        the top-level keys of the JSON object.
    detail
        The verdict's explanation for ``best``.
    widest
        The widest interval whose verdict holds (every solution converges), or ``None``: the most
        tolerance to timing indeterminacy the loop admits.
    curve
        Every interval evaluated.
    method
        How the intervals were chosen.
    """

    best: TimingPoint = field(metadata=INLINE)
    detail: str
    widest: TimingPoint | None
    curve: tuple[TimingPoint, ...]
    method: str

    def to_dict(self) -> dict[str, Any]:
        """The tuning as a JSON-ready dict (key ``tuning`` of ``hfo design --tune timing``)."""
        return to_json(self)


def tune_timing(
    problem: FOProblem,
    sampling: Sampling | str | None = None,
    case3: Case3Order | str | None = None,
    max_iterations: int = MAX_TIMING_ITERATIONS,
    *,
    semantics: Semantics | None = None,
) -> TimingTuning:
    """Choose [tau_min, tau_max], tau_comp given, so the sharp verdict holds with the fastest decay.

    The verdict depends on the interval only through the admissible inner-iteration counts
    k_min = floor(tau_min / tau_comp) .. k_max = ceil(tau_max / tau_comp) (and, for ``measured``
    sampling, the period lengths), so the candidates are the intervals [k_min, k_max] tau_comp with
    1 <= k_min <= k_max <= ``max_iterations`` (Assumption 2 holds with ell = k_min). A wider interval
    admits every solution of a narrower one, so once an interval diverges the wider ones with the
    same k_min are skipped.

    Parameters
    ----------
    problem
        The problem (e.g. the pre-fed problem of :func:`design_prefeedback`); its tau_comp is kept.
    sampling, case3, semantics
        The semantics of the verdict (:func:`~hfo_analysis.semantics.parse_semantics`).
    max_iterations
        Largest k_max considered.
    """
    semantics = parse_semantics(semantics, sampling=sampling, case3=case3)
    sampling, case3 = semantics.sampling, semantics.case3
    tau = problem.timing.tau_comp
    points, details = [], {}
    for k_min in range(1, max_iterations + 1):
        for k_max in range(k_min, max_iterations + 1):
            timing = Timing(tau, k_min * tau, k_max * tau)
            verdict = closed_loop_verdict(problem.replace(timing=timing), sampling, case3)
            contraction, certified = _proven_contraction(verdict)
            rate = -math.log(contraction) / timing.tau_max if 0 < contraction < 1 else math.nan
            point = TimingPoint(
                timing.tau_min, timing.tau_max, k_min, k_max, verdict.holds, contraction, certified, rate
            )
            points.append(point)
            details[(k_min, k_max)] = verdict.detail
            if verdict.holds is False:
                break
    best = min(points, key=_timing_key)
    converging = [point for point in points if point.holds is True]
    widest = max(converging, key=lambda p: (p.k_max - p.k_min, p.rate), default=None)
    return TimingTuning(
        best=best,
        widest=widest,
        curve=tuple(points),
        detail=details[(best.k_min, best.k_max)],
        method=(
            f"closed_loop_verdict on {len(points)} reset intervals [k_min, k_max] tau_comp (tau_comp = {tau:.6g}, "
            f"1 <= k_min <= k_max <= {max_iterations}); ranked by proof (global, then local) and decay per second "
            "-ln(contraction) / tau_max"
        ),
    )
