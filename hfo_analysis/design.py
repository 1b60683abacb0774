"""Pre-feedback design (Remark 5): a gain K that makes the certified radius r small.

With (A, B) stabilisable, the pre-feedback u = K x + v turns the plant into (A + B K, B, Psi, d)
and the controller optimises over v in U with the same objective. Remark 5 claims that pole
placement makes the radius r of Theorem 1,

    r = M ||B|| d_U / rho' (2 - e^{-rho' tau_min} + q^{ell/2}),

at most any eta > 0. It does not in general: M depends on K (transient peaking of
e^{(A + B K) t}), and so do H_K = -Psi (A + B K)^{-1} B, L and q. :func:`design_prefeedback`
searches for the smallest certified r instead of promising eta.

The Lyapunov family (the search's backbone)
    For a fixed rate rho', the smallest Lyapunov M over *all* gains is a convex problem: with
    Q = P^{-1}, (A + B K)^T P + P (A + B K) + 2 rho' P <= 0 reads A Q + Q A^T + B Y + Y^T B^T +
    2 rho' Q <= 0 (Y = K Q), and cond(Q) = cond(P). Eliminating Y (Finsler's lemma) leaves
    N^T (A Q + Q A^T + 2 rho' Q) N <= 0 with N a basis of ker B^T, and every gain
    K = -sigma B^T Q^{-1} with sigma >= sigma_min is certified by the same Q: M(rho') = sqrt(cond Q)
    for the whole ray. :class:`~hfo_analysis.certify.LyapunovSDP` with B solves min cond(Q) (one
    cvxpy problem compiled once, rho' a DPP parameter); the search scans rho' upwards, skipping
    the rates at which even M = 1, q = 0 cannot beat the best structured gain (no SDP there) and
    stopping two rates past the minimum (M(rho') only grows with rho'), then refines rho' by
    bounded scalar minimisation and, on each ray, chooses sigma to minimise q (so Theorem 1
    applies where it can). This settles the M / rho' trade-off optimally among quadratic
    Lyapunov certificates; the rest of r (q) is optimised along the ray. Above the budget's
    ``max_sdp_states`` (:mod:`~hfo_analysis.budget`) the ``auto`` search goes without it.
Structured families
    K = -kappa B^T; LQR with Q = q I or Q = Psi^T Qy Psi + eps I and R = rho I (output-aware);
    pole placement over pole shapes (real, spread, Butterworth) scaled by s with a Nelder-Mead
    refinement of the pole locations. Each gain is screened by a cheap upper estimate of r (M = 1
    below the logarithmic norm, else sqrt(cond P) of a Lyapunov equation).
Shifted LQR
    Above :data:`~hfo_analysis.certify.EXACT_STATES` states, K = -B^T P / w with P of the Riccati
    equation of (A + rho' I, B, I, w I) over a grid of (rho', w), ranked by r with the sampled
    peak as M; its best gain is certified beside the finalists.
Local search
    Last (after the NLP), since compute_constants certifies M close to the sampled peak (the grid
    bound, within about 0.2 % of it): a (1 + lambda) search over K itself around each of the best
    few certified gains (adaptive relative step), ranked by r with the sampled peak as M; the best
    few gains it finds are certified.
BFGS polish
    Then the best certified gain is polished by BFGS over (K, rho'/rho(A + B K)) on r with the
    sampled peak as M and its exact gradient (:func:`~hfo_analysis.design_local.polish_gain`:
    Danskin's theorem at the peak time, the Frechet derivative of expm), and certified.
NLP refinement
    Up to :data:`~hfo_analysis.design_nlp.NLP_MAX_STATES` states, a CasADi NLP over (K, P, rho') from
    the best certified gain (:func:`~hfo_analysis.design_nlp.refine_gain`: the bilinear Lyapunov
    inequality, M = sqrt(cond P) and H_K, L, q of the pre-fed problem, r as objective, IPOPT with
    capped iterations and time).
Certification
    :func:`~hfo_analysis.constants.compute_constants` of the pre-fed problem (M certified in exact
    rationals, r in ball arithmetic) for the best candidates of each family, the local search's,
    the polish's and the NLP's gains and K = 0. The
    reported design is the best certified one for which every hypothesis of Theorem 1 holds;
    ``achieved`` says whether its certified r is at most eta.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import control
import numpy as np
import scipy.linalg
import scipy.signal
from numpy.typing import NDArray
from scipy.optimize import minimize, minimize_scalar

from .budget import check_sdp, check_timescales, current_limits
from .certify import EXACT_STATES, LyapunovSDP, LyapunovSolution
from .constants import (
    HFOConstants,
    RadiusScale,
    compute_constants,
    contraction_factor,
    identity_certifies,
    radius_formula,
    spectral_info,
    step_size_analysis,
)
from .design_local import polish_gain, sampled_peaks
from .design_nlp import NLP_MAX_STATES, NLPRefinement, refine_gain
from .errors import HFOError, ProblemError
from .hypotheses import THEOREM1_HYPOTHESES, check_hypotheses
from .lti import Controllability, controllable_subspace, dc_gain, is_hurwitz, pbh_controllability
from .problem import FOProblem, Plant
from .serialise import to_json

__all__ = [
    "DesignMethod",
    "DESIGN_METHODS",
    "TradeoffPoint",
    "PreFeedbackDesign",
    "sigma_min",
    "design_prefeedback",
]

DesignMethod = Literal["auto", "lyapunov", "place", "lqr"]

#: The design methods: ``auto`` runs every family; the others one family only.
DESIGN_METHODS = ("auto", "lyapunov", "place", "lqr")

#: Rates rho' of the Lyapunov family's scan, relative to the plant's natural rate.
RATE_FACTORS = tuple(float(f) for f in np.geomspace(1e-3, 10.0, 13))

#: Extra rates (each 3x the last) while r still falls at the fastest rate and is above TARGET_FRACTION eta.
RATE_EXTENSIONS = 8

#: The rate scan stops extending once the screened r is below this fraction of eta.
TARGET_FRACTION = 0.5

#: The Lyapunov SDP is solved at (1 + RATE_MARGIN) rho' so that a finite sigma certifies rho'.
RATE_MARGIN = 1e-2

#: Multiples of sigma_min tried on each Lyapunov ray (the certificate holds for all of them).
SIGMA_FACTORS = tuple(float(f) for f in np.geomspace(1.0, 1e3, 10))

#: On a ray, the smallest sigma whose screened r is within this fraction of the ray's best is chosen.
SIGMA_TOLERANCE = 5e-3

#: Decay-rate parameters of the structured sweeps, relative to the plant's natural rate.
SWEEP_FACTORS = tuple(float(f) for f in np.geomspace(0.05, 30.0, 14))

#: Ratios rho'/rho(A + B K) at which the quick screen evaluates M(rho').
SCREEN_RATIOS = (0.2, 0.4, 0.6, 0.8, 0.9, 0.97)

#: Gains with ||K|| above this times the plant's natural rate are rejected (numerically meaningless).
MAX_GAIN_RATIO = 1e7

#: Candidates whose screened r is within this factor of the best screened r are certified ...
FINALIST_RATIO = 1.3

#: ... at most this many (compute_constants is the expensive step).
CERTIFIED_CANDIDATES = 2

#: Function evaluations of the Nelder-Mead refinement of the pole locations.
REFINE_EVALUATIONS = 80

#: ``auto`` places poles up to this many states (``place`` at any size): scipy's KNV0 costs 0.04 s a placement
#: at 50 states, 0.36 s at 120 and 1.6 s at 200 (m = 3), and the sweep and its refinement take up to 120
#: placements; on the benchmark plants above 6 states the placed gains never won.
AUTO_PLACE_STATES = 60

#: Rates rho' (times the plant's natural rate) and weights w of the shifted-LQR family ...
SHIFT_FACTORS = tuple(float(f) for f in np.geomspace(0.01, 1.0, 9))
SHIFT_WEIGHTS = tuple(float(w) for w in np.geomspace(1e-4, 1e2, 7))

#: Starts of the local search: the best certified gains for which
#: Theorem 1 applies, at most this many ...
LOCAL_STARTS = 2

#: ... each improved over LOCAL_ROUNDS rounds of LOCAL_GAINS gains K (1 + s N) (N standard normal
#: entries, seeded) ...
LOCAL_ROUNDS = 4
LOCAL_GAINS = 10

#: ... with the relative step s starting at LOCAL_STEP, grown by LOCAL_GROWTH after a round that
#: improves its start and halved after one that does not ...
LOCAL_STEP = 0.3
LOCAL_GROWTH = 1.5

#: ... and the best LOCAL_CERTIFIED gains found (by the sampled r), apart from the starts, certified.
LOCAL_CERTIFIED = 2

#: The finite stand-in for an infeasible point in scipy's scalar and simplex searches.
_PENALTY = 1e300

#: Function evaluations of the bounded refinement of rho' in the Lyapunov family ...
RATE_REFINEMENTS = 8

#: ... above :data:`~hfo_analysis.certify.EXACT_STATES` states, where each SDP costs about 0.5 s at 30
#: states and the BFGS polish refines the rate of the best gain afterwards.
RATE_REFINEMENTS_LARGE = 4

#: ... and its tolerance in log rho'.
RATE_TOLERANCE = 1e-3

#: The refinement runs only where the scan's best r is within this factor of the best r known (the
#: refinement between grid neighbours lowered the scan's best by at most 8 % on the benchmark corpus).
RATE_REFINEMENT_REACH = 1.25


# -- results -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TradeoffPoint:
    """One explored design: its closed-loop decay rate and its radius.

    Attributes
    ----------
    decay_rate
        rho(A + B K) = min |Re lambda(A + B K)|.
    r
        The radius: the screening estimate, or the certified r of the pre-fed problem.
    M
        The M that goes with r (at rate ``rho_used``).
    rho_used
        The rate rho' of r.
    certified
        True iff r comes from :func:`compute_constants` with a certified M and radius.
    stage
        ``"sweep"``, ``"refine"`` or ``"certified"``.
    shape
        The family: ``lyapunov``, ``gradient``, ``lqr-qI``, ``lqr-output``, a pole shape, or
        ``open_loop``; ``<family>+local`` for the local search's gain around the best of ``<family>``,
        ``<family>+nlp`` for the NLP refinement's.
    parameter
        The family's parameter (rho', kappa, the LQR weight, the pole scale); nan after refinement.
    """

    decay_rate: float
    r: float
    M: float
    rho_used: float
    certified: bool
    stage: str
    shape: str
    parameter: float

    def to_dict(self) -> dict[str, Any]:
        """The point as a JSON-ready dict."""
        return to_json(self)


@dataclass(frozen=True, eq=False)
class PreFeedbackDesign:
    """A pre-feedback gain K (u = K x + v, Remark 5) and the certified constants it gives.

    Attributes
    ----------
    K
        The gain (m x n); the pre-fed plant is (A + B K, B, Psi, d).
    poles
        eig(A + B K).
    eta
        The target radius.
    achieved
        True iff r <= eta is certified *and* every hypothesis of Theorem 1 holds for the pre-fed
        problem (otherwise r is only a formula there).
    failing_hypotheses
        Ids (:data:`~hfo_analysis.hypotheses.THEOREM1_HYPOTHESES`) of Theorem 1's hypotheses
        that do not hold for the pre-fed problem.
    constants
        :func:`compute_constants` of the pre-fed problem (its own H_K, L, q, M, rho').
    open_loop
        :func:`compute_constants` of the original problem (``None`` if A is not Hurwitz).
    problem
        The pre-fed problem.
    tradeoff
        Every design explored (screened and certified), in the order explored.
    limits
        Sentences saying what limits r (peaking of M, the floor M ||B|| d_U / rho', q, ...).
    method
        How K was found.
    certified
        True iff r, M and rho' of ``constants`` are certified.
    screen_evaluations, certified_evaluations
        Numbers of screened gains and of exact :func:`compute_constants` calls.
    design_method
        The ``method`` argument.
    controllability
        The PBH margins of (A, B) (:func:`~hfo_analysis.lti.pbh_controllability`).
    family
        The family of the chosen gain (``<family>+local`` or ``<family>+nlp`` if the local search or
        the NLP refinement improved it).
    """

    K: NDArray[np.float64]
    poles: NDArray[np.complex128]
    eta: float
    achieved: bool
    failing_hypotheses: tuple[str, ...]
    constants: HFOConstants
    open_loop: HFOConstants | None
    problem: FOProblem
    tradeoff: tuple[TradeoffPoint, ...]
    limits: tuple[str, ...]
    method: str
    certified: bool
    screen_evaluations: int
    certified_evaluations: int
    design_method: DesignMethod
    controllability: Controllability
    family: str = ""
    uncontrollable_modes: NDArray[np.complex128] = field(default_factory=lambda: np.zeros(0, dtype=complex))

    @property
    def r(self) -> float:
        """Theorem 1's radius of the pre-fed problem (float evaluation of its formula)."""
        return self.constants.radii.r

    @property
    def r_certified_upper(self) -> float:
        """The rigorous upper bound of r (ball arithmetic)."""
        return self.constants.radii.upper["r"]

    @property
    def theorem1_holds(self) -> bool:
        """True iff every hypothesis of Theorem 1 holds for the pre-fed problem."""
        return not self.failing_hypotheses

    def to_dict(self) -> dict[str, Any]:
        """The design as the JSON object of ``hfo design --json``."""
        c, ol = self.constants, self.open_loop
        data = {
            "eta": self.eta,
            "design_method": self.design_method,
            "family": self.family,
            "K": self.K,
            "poles": self.poles.astype(complex),
            "r": c.radii.r,
            "r_certified_upper": c.radii.upper["r"],
            "r_certified": c.radii.certified,
            "achieved": self.achieved,
            "failing_hypotheses": list(self.failing_hypotheses),
            "rho": c.rho,
            "rho_used": c.rho_used,
            "M": c.M,
            "M_certified": c.bound.certified,
            "M_sampled": c.peak.value,
            "norm_B": c.norm_B,
            "d_U": c.diameter.value,
            "L": c.steps.L,
            "q": c.steps.q,
            "q_in_unit_interval": c.steps.q_in_unit_interval,
            "ell": c.ell,
            "r_any_input": c.radii.r_any_input,
            "r_proof": c.radii.r_proof,
            "r_sound": c.radii.r_sound,
            "theorem1_applies": self.theorem1_holds,
            "H": c.H,
            "u_opt": c.u_opt,
            "x_opt": c.x_opt,
            "H_open_loop": None if ol is None else ol.H,
            "u_opt_open_loop": None if ol is None else ol.u_opt,
            "x_opt_open_loop": None if ol is None else ol.x_opt,
            "r_open_loop": None if ol is None else ol.radii.r,
            "r_open_loop_certified_upper": None if ol is None else ol.radii.upper["r"],
            "controllability": self.controllability.to_dict(),
            "uncontrollable_modes": self.uncontrollable_modes.astype(complex),
            "tradeoff": self.tradeoff,
            "limits": self.limits,
            "notes": c.notes,
            "screen_evaluations": self.screen_evaluations,
            "certified_evaluations": self.certified_evaluations,
            "method": self.method,
            "certified": self.certified,
        }
        return to_json(data)


# -- screening -------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Screen:
    """A cheap estimate of r for one gain (never reported as a design's r)."""

    r: float
    M: float
    rate: float
    decay_rate: float
    theorem1: bool


_NOT_HURWITZ = _Screen(math.inf, math.inf, math.nan, math.nan, False)


class _Screener:
    """The parts of r that do not depend on K, and the r estimate of a gain or a certified ray."""

    def __init__(self, problem: FOProblem) -> None:
        self.problem = problem
        self.scale = RadiusScale.of(problem)
        self.evaluations = 0

    def radius(self, M: float, rate: float, factor: float) -> float:
        scale = self.scale
        return float(radius_formula(M, scale.norm_B, scale.d_U, rate, scale.tau, factor, math.exp))

    def factor(self, A_cl: NDArray[np.float64]) -> tuple[float, bool] | None:
        """(q^{ell/2}, theorem 1 applies) for the pre-fed plant, or None if A_cl is singular."""
        plant, objective = self.problem.plant, self.problem.objective
        try:
            H = dc_gain(A_cl, plant.B, plant.Psi)
        except ProblemError:
            return None
        steps = step_size_analysis(objective.Qu, objective.Qy, H, self.problem.algorithm.gamma)
        ell = self.scale.ell
        return contraction_factor(steps, ell), bool(steps.q_in_unit_interval and ell >= 1)

    def gain(self, K: NDArray[np.float64]) -> _Screen:
        """M = 1 below the logarithmic norm, else sqrt(cond P) with (A_K + rate I)^T P + P (A_K + rate I) = -I."""
        self.evaluations += 1
        A_cl = self.problem.plant.A + self.problem.plant.B @ K
        if not np.all(np.isfinite(A_cl)):
            return _NOT_HURWITZ
        hurwitz = is_hurwitz(A_cl)
        if not hurwitz.holds:
            return _NOT_HURWITZ
        decay = -hurwitz.abscissa
        factor = self.factor(A_cl)
        if factor is None:
            return _NOT_HURWITZ
        log_norm = float(np.linalg.eigvalsh((A_cl + A_cl.T) / 2)[-1])
        best = _NOT_HURWITZ
        n = A_cl.shape[0]
        for ratio in SCREEN_RATIOS:
            rate = ratio * decay
            if identity_certifies(rate, log_norm):
                M = 1.0
            else:
                try:
                    P = scipy.linalg.solve_continuous_lyapunov((A_cl + rate * np.eye(n)).T, -np.eye(n))
                    eigenvalues = np.linalg.eigvalsh((P + P.T) / 2)
                except (np.linalg.LinAlgError, ValueError):
                    continue
                if eigenvalues[0] <= 0:
                    continue
                M = math.sqrt(eigenvalues[-1] / eigenvalues[0])
            r = self.radius(M, rate, factor[0])
            if r < best.r:
                best = _Screen(r, M, rate, decay, factor[1])
        return best


@dataclass(frozen=True)
class _Candidate:
    K: NDArray[np.float64]
    screen: _Screen
    family: str
    parameter: float


def _key(candidate: _Candidate) -> tuple[bool, float]:
    """Gains for which Theorem 1 applies first, then the smallest screened r."""
    return (not candidate.screen.theorem1, candidate.screen.r)


# -- families --------------------------------------------------------------------------------------------


def _reference_rate(A: NDArray[np.float64]) -> float:
    """The natural time scale of the plant: max |lambda(A)| (or ||A||, or 1)."""
    magnitude = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    return magnitude if magnitude > 0 else max(float(np.linalg.norm(A, 2)), 1.0)


def sigma_min(A: NDArray[np.float64], B: NDArray[np.float64], Q: NDArray[np.float64], rate: float) -> float:
    """The smallest sigma with A Q + Q A^T + 2 rate Q - 2 sigma B B^T <= 0 (bisection; inf if none).

    For Q of the Lyapunov-gain SDP (:class:`~hfo_analysis.certify.LyapunovSDP` with B), every
    K = -sigma B^T Q^{-1} with sigma at least this certifies the rate with M = sqrt(cond Q).
    """
    S = A @ Q + Q @ A.T + 2 * rate * Q
    BB = B @ B.T
    tolerance = 1e-12 * float(np.linalg.norm(S, 2))

    def feasible(sigma: float) -> bool:
        return float(np.linalg.eigvalsh(S - 2 * sigma * BB)[-1]) <= tolerance

    if feasible(0.0):
        return 0.0
    high = 1.0
    while not feasible(high):
        high *= 4
        if high > 1e16:
            return math.inf
    low = 0.0
    for _ in range(60):
        mid = 0.5 * (low + high)
        low, high = (low, mid) if feasible(mid) else (mid, high)
        if high - low <= 1e-6 * high:
            break
    return high


def _ray(problem: FOProblem, screener: _Screener, solution: LyapunovSolution, reference: float) -> list[_Candidate]:
    """The gains K = sigma B^T Q^{-1} of one solved Lyapunov-gain SDP, sigma = the multiples
    :data:`SIGMA_FACTORS` of sigma_min, each screened with M = sqrt(kappa) and its own q."""
    A, B = problem.plant.A, problem.plant.B
    rate, M = solution.rate / (1 + RATE_MARGIN), math.sqrt(solution.kappa)
    sigma0 = sigma_min(A, B, solution.P, rate)
    if not math.isfinite(sigma0):
        return []
    direction = -B.T @ np.linalg.inv(solution.P)
    floor = max(sigma0, 1e-9 * reference / max(float(np.linalg.norm(direction, 2)), 1e-300))
    candidates = []
    for factor in SIGMA_FACTORS:
        K = factor * floor * direction
        A_cl = A + B @ K
        screened = screener.factor(A_cl)
        if screened is None or np.linalg.norm(K, 2) > MAX_GAIN_RATIO * reference:
            continue
        decay = float(-np.max(np.linalg.eigvals(A_cl).real))
        r = screener.radius(M, rate, screened[0])
        candidates.append(_Candidate(K, _Screen(r, M, rate, decay, screened[1]), "lyapunov", rate))
    return candidates


def _ray_choice(ray: Sequence[_Candidate]) -> _Candidate:
    """The smallest gain on the ray within :data:`SIGMA_TOLERANCE` of its best screened r (larger
    gains only stiffen A + B K)."""
    top = min(ray, key=_key)
    return next(
        c
        for c in ray
        if c.screen.theorem1 == top.screen.theorem1 and c.screen.r <= (1 + SIGMA_TOLERANCE) * top.screen.r
    )


def _objective(candidate: _Candidate | None) -> float:
    """The value a rate search minimises: r, times 1e6 where Theorem 1 does not apply; inf if none."""
    if candidate is None:
        return math.inf
    return candidate.screen.r if candidate.screen.theorem1 else 1e6 * candidate.screen.r


def _floor(screener: _Screener, rate: float) -> float:
    """A lower bound of the screened r of every Lyapunov ray at ``rate`` (M >= 1, q^{ell/2} >= 0)."""
    return screener.radius(1.0, rate, 0.0)


class _RateSearch:
    """The Lyapunov rays over rho': one compiled SDP, a screened ray per solved rate."""

    def __init__(self, problem: FOProblem, screener: _Screener, reference: float, known: float) -> None:
        self.problem, self.screener, self.reference = problem, screener, reference
        self.sdp = LyapunovSDP(problem.plant.A, problem.plant.B, max_states=None)
        self.refinements = RATE_REFINEMENTS if problem.plant.n <= EXACT_STATES else RATE_REFINEMENTS_LARGE
        self.best = known
        self.chosen: list[_Candidate] = []
        self.values: dict[float, float] = {}

    def value(self, rate: float) -> float:
        """The screened r of the ray at ``rate`` (inf if none), without an SDP where the floor
        M = 1, q = 0 already exceeds the best r known (:data:`_PENALTY` then)."""
        if rate in self.values:
            return self.values[rate]
        if _floor(self.screener, rate) >= self.best:
            return _PENALTY
        solution = self.sdp.solve((1 + RATE_MARGIN) * rate)
        ray = _ray(self.problem, self.screener, solution, self.reference) if solution.solved else []
        value = math.inf
        if ray:
            choice = _ray_choice(ray)
            self.chosen.append(choice)
            value = _objective(choice)
            self.best = min(self.best, value)
        self.values[rate] = value
        return value

    def scan(self, rates: list[float], ceiling: float, target: float) -> list[float]:
        """The rates scanned in increasing order: stops at the first unsolved rate after a solved
        one and two rates past the minimum (M(rho') only grows with rho'); extended by factors of 3
        (at most :data:`RATE_EXTENSIONS`) while r still falls at the fastest rate and is above ``target``."""
        scanned: list[float] = []
        for rate in rates:
            value = self.value(rate)
            if value == _PENALTY:
                continue
            scanned.append(rate)
            values = [self.values[r] for r in scanned]
            solved = any(math.isfinite(v) for v in values[:-1])
            if (solved and not math.isfinite(value)) or len(values) - int(np.argmin(values)) > 2:
                return scanned
        for _ in range(RATE_EXTENSIONS):
            values = [self.values[r] for r in scanned]
            if not values or int(np.argmin(values)) != len(values) - 1 or min(values) <= target:
                break
            if 3 * scanned[-1] >= ceiling:
                break
            scanned.append(3 * scanned[-1])
            self.value(scanned[-1])
        return scanned

    def refine(self, rates: list[float], ceiling: float) -> None:
        """Bounded scalar minimisation of log rho' between the grid neighbours of the best rate
        (``rates``: the scan's grid and its extensions, skipped rates included)."""
        solved = [rate for rate in rates if math.isfinite(self.values.get(rate, math.inf))]
        if not solved:
            return
        best = rates.index(min(solved, key=self.values.__getitem__))
        low = rates[best - 1] if best > 0 else rates[0] / 4
        high = rates[best + 1] if best + 1 < len(rates) else min(4 * rates[best], ceiling)
        minimize_scalar(
            lambda log_rate: min(self.value(math.exp(log_rate)), _PENALTY),
            bounds=(math.log(low), math.log(high)),
            method="bounded",
            options={"maxiter": self.refinements, "xatol": RATE_TOLERANCE},
        )


def _lyapunov_family(
    problem: FOProblem,
    screener: _Screener,
    reference: float,
    ceiling: float,
    target: float,
    known: float,
    report: Callable[[str], None],
) -> tuple[list[_Candidate], int]:
    """The Lyapunov rays K = -sigma B^T Q^{-1} over a scan of rho' then a bounded refinement (where
    the scan comes within :data:`RATE_REFINEMENT_REACH` of ``known``); ``known`` is the best screened r
    found so far (rates that cannot beat it take no SDP)."""
    search = _RateSearch(problem, screener, reference, known)
    rates = [f * reference for f in RATE_FACTORS if f * reference < ceiling]
    scanned = search.scan(rates, ceiling, target)
    report(f"Lyapunov family: {search.sdp.evaluations} SDP solves on the rate scan")
    if min(search.values.values(), default=math.inf) <= RATE_REFINEMENT_REACH * known:
        search.refine(sorted({*rates, *scanned}), ceiling)
    return search.chosen, search.sdp.evaluations


def _shape_poles(shape: str, n: int, s: float) -> NDArray[np.complex128]:
    """Poles of the named shape scaled by s: ``real`` -s (1 + k/(2n)), ``spread`` -s (1 + k/2),
    ``butterworth`` s e^{i pi (2k + n + 1)/(2n)}."""
    k = np.arange(n)
    if shape == "real":
        return -s * (1 + k / (2 * n)) + 0j
    if shape == "spread":
        return -s * (1 + k / 2) + 0j
    return s * np.exp(1j * np.pi * (2 * k + n + 1) / (2 * n))


def _encode_poles(poles: NDArray[np.complex128]) -> tuple[NDArray[np.float64], int]:
    """log |Re| of the real poles, then log |Re|, log |Im| of each upper-half-plane pair."""
    real = np.sort(poles[np.abs(poles.imag) <= 1e-12 * np.abs(poles)].real)
    pairs = poles[poles.imag > 1e-12 * np.abs(poles)]
    theta = np.concatenate([np.log(-real), np.log(-pairs.real), np.log(pairs.imag)])
    return theta, real.size


def _decode_poles(theta: NDArray[np.float64], n_real: int) -> NDArray[np.complex128]:
    real = -np.exp(theta[:n_real])
    count = (theta.size - n_real) // 2
    re, im = -np.exp(theta[n_real : n_real + count]), np.exp(theta[n_real + count :])
    return np.concatenate([real + 0j, re + 1j * im, re - 1j * im])


def _place_gain(A: NDArray[np.float64], B: NDArray[np.float64], poles: NDArray[np.complex128]) -> NDArray[np.float64]:
    """K with eig(A + B K) ~ poles: scipy ``place_poles`` (KNV0, 3 sweeps), ``acker`` for repeated
    single-input poles. Ill-conditioned placements land elsewhere; the screen uses the actual A + B K."""
    try:
        return -np.asarray(scipy.signal.place_poles(A, B, poles, method="KNV0", maxiter=3).gain_matrix, dtype=float)
    except (ValueError, np.linalg.LinAlgError):
        if B.shape[1] == 1:
            return -np.asarray(control.acker(A, B, poles), dtype=float).reshape(1, -1)
        raise


def _lqr_gain(
    A: NDArray[np.float64], B: NDArray[np.float64], Q: NDArray[np.float64], weight: float
) -> NDArray[np.float64]:
    """K = -K_lqr for (A, B, Q, weight I)."""
    gain, _, _ = control.lqr(A, B, Q, weight * np.eye(B.shape[1]))
    return -np.asarray(gain, dtype=float)


def _structured_families(
    problem: FOProblem, method: DesignMethod, T1: NDArray[np.float64], screener: _Screener, reference: float
) -> list[_Candidate]:
    """-kappa B^T, LQR weight sweeps and pole placement, with a Nelder-Mead refinement of the best pole
    shape where its screened r is within :data:`RATE_REFINEMENT_REACH` of the best screened r of the other
    families (or they have none): on 7 of 10 plants of 16 to 30 states the best shape was 3 to 700 times
    worse, and the refinement cost 60 % of this screen."""
    A, B, Psi, Qy = problem.plant.A, problem.plant.B, problem.plant.Psi, problem.objective.Qy
    A1, B1 = T1.T @ A @ T1, T1.T @ B
    n1 = A1.shape[0]
    candidates: list[_Candidate] = []

    def add(gain1: NDArray[np.float64], family: str, parameter: float) -> float:
        K = gain1 @ T1.T
        if not np.all(np.isfinite(K)) or np.linalg.norm(K, 2) > MAX_GAIN_RATIO * max(reference, 1.0):
            return math.inf
        candidate = _Candidate(K, screener.gain(K), family, parameter)
        candidates.append(candidate)
        return candidate.screen.r if candidate.screen.theorem1 else 1e6 * candidate.screen.r

    norm_B2 = max(float(np.linalg.norm(B, 2)) ** 2, np.finfo(float).tiny)
    if method == "auto":
        for factor in SWEEP_FACTORS:
            add(-(factor * reference / norm_B2) * B1.T, "gradient", factor * reference / norm_B2)
    if method in ("auto", "lqr"):
        output_weight = T1.T @ (Psi.T @ Qy @ Psi) @ T1
        eps = 1e-3 * max(float(np.linalg.norm(output_weight, 2)), 1.0)
        weights = {"lqr-qI": np.eye(n1), "lqr-output": output_weight + eps * np.eye(n1)}
        for family, Q in weights.items():
            for factor in SWEEP_FACTORS:
                weight = norm_B2 / (factor * reference) ** 2 * float(np.linalg.norm(Q, 2))
                with contextlib.suppress(ValueError, np.linalg.LinAlgError, control.ControlArgument):
                    add(_lqr_gain(A1, B1, Q, weight), family, weight)
    if method == "place" or (method == "auto" and n1 <= AUTO_PLACE_STATES):
        shapes = ["real", "spread"] + (["butterworth"] if n1 >= 2 else [])
        start: tuple[float, NDArray[np.float64], int, str] | None = None
        for shape in shapes:
            for factor in SWEEP_FACTORS:
                poles = _shape_poles(shape, n1, factor * reference)
                with contextlib.suppress(ValueError, np.linalg.LinAlgError):
                    value = add(_place_gain(A1, B1, poles), shape, factor * reference)
                    if start is None or value < start[0]:
                        start = (value, *_encode_poles(poles), shape)
        others = min((c.screen.r for c in candidates if c.family not in shapes and c.screen.theorem1), default=math.inf)
        if start is not None and math.isfinite(start[0]) and start[0] <= RATE_REFINEMENT_REACH * others:
            _, theta0, n_real, shape = start

            def objective(theta: NDArray[np.float64]) -> float:
                try:
                    gain = _place_gain(A1, B1, _decode_poles(theta, n_real))
                except (ValueError, np.linalg.LinAlgError):
                    return math.inf
                return min(add(gain, shape, math.nan), _PENALTY)

            minimize(objective, theta0, method="Nelder-Mead", options={"maxfev": REFINE_EVALUATIONS, "xatol": 1e-3})
    return candidates


def _shifted_lqr(
    problem: FOProblem, T1: NDArray[np.float64], screener: _Screener, reference: float
) -> list[_Candidate]:
    """The best gain K = -B^T P / w with P of the Riccati equation of (A + rho' I, B, I, w I)
    (:data:`SHIFT_FACTORS`, :data:`SHIFT_WEIGHTS`), ranked by :func:`_sampled_radius`.

    A + B K + rho' I is Hurwitz with (A + B K + rho' I)^T P + P (A + B K + rho' I) <= -I, so the
    gain certifies rho' with M <= sqrt(cond P): the -kappa B^T P family of a Lyapunov P. Used above
    EXACT_STATES states, where it stands in for the Lyapunov-gain SDP."""
    A1, B1 = T1.T @ problem.plant.A @ T1, T1.T @ problem.plant.B
    eye, inputs = np.eye(A1.shape[0]), np.eye(B1.shape[1])
    best: _Candidate | None = None
    for rate in (factor * reference for factor in SHIFT_FACTORS):
        for weight in SHIFT_WEIGHTS:
            with contextlib.suppress(ValueError, np.linalg.LinAlgError):
                P = scipy.linalg.solve_continuous_are(A1 + rate * eye, B1, eye, weight * inputs)
                K = -(B1.T @ P / weight) @ T1.T
                r = _sampled_radius(problem, screener, K, math.inf if best is None else best.screen.r)
                if math.isfinite(r) and (best is None or r < best.screen.r):
                    decay = float(-np.max(np.linalg.eigvals(problem.plant.A + problem.plant.B @ K).real))
                    best = _Candidate(K, _Screen(r, math.nan, rate, decay, True), "lqr-shifted", rate)
    return [] if best is None else [best]


# -- the design --------------------------------------------------------------------------------------


def _validate_eta(eta: float) -> float:
    eta = float(eta)
    if not math.isfinite(eta) or eta <= 0:
        raise ProblemError(f"eta: expected a finite target radius > 0, found {eta!r}")
    return eta


def _check_stabilisable(problem: FOProblem) -> Controllability:
    A, B = problem.plant.A, problem.plant.B
    report = pbh_controllability(A, B)
    if not report.stabilisable:
        raise ProblemError(
            f"plant: (A, B) is not stabilisable: the nearly uncontrollable mode(s) "
            f"{report.describe(report.unstable_uncontrollable)} are not stable (PBH test), so no pre-feedback "
            "u = K x + v makes A + B K Hurwitz (Remark 5 needs (A, B) controllable)"
        )
    if float(np.linalg.norm(B, 2)) == 0:
        raise ProblemError("plant.B: zero input matrix, so there is no pre-feedback to design")
    return report


def _prefed(problem: FOProblem, K: NDArray[np.float64]) -> FOProblem:
    plant = problem.plant
    return problem.replace(plant=Plant(plant.A + plant.B @ K, plant.B, plant.Psi, plant.d))


def _failing(problem: FOProblem, constants: HFOConstants) -> tuple[str, ...]:
    """Ids of Theorem 1's hypotheses that do not hold for ``problem`` (undecided counts as failing)."""
    report = check_hypotheses(problem, constants=constants, ids=THEOREM1_HYPOTHESES)
    return tuple(check.id for check in report.checks if check.holds is not True)


def _distinct(candidates: Sequence[_Candidate]) -> list[_Candidate]:
    """The finite candidates, best first (:func:`_key`), whose gains differ by more than 1 %."""
    chosen: list[_Candidate] = []
    for candidate in sorted(candidates, key=_key):
        if not math.isfinite(candidate.screen.r):
            continue
        if all(np.linalg.norm(candidate.K - c.K) > 1e-2 * max(np.linalg.norm(c.K), 1e-300) for c in chosen):
            chosen.append(candidate)
    return chosen


def _finalists(candidates: Sequence[_Candidate]) -> list[_Candidate]:
    """The best Lyapunov ray and the best gain of each other family, best first: those within
    :data:`FINALIST_RATIO` of the best screened r, at most :data:`CERTIFIED_CANDIDATES`."""
    best = {}
    for candidate in _distinct(candidates):
        best.setdefault(candidate.family, candidate)
    ranked = sorted(best.values(), key=_key)
    if not ranked:
        return []
    top = ranked[0].screen
    close = [c for c in ranked if c.screen.theorem1 == top.theorem1 and c.screen.r <= FINALIST_RATIO * top.r]
    return close[:CERTIFIED_CANDIDATES]


@dataclass(frozen=True)
class _Final:
    K: NDArray[np.float64]
    constants: HFOConstants
    failing: tuple[str, ...]
    family: str
    prefed: FOProblem

    @property
    def key(self) -> tuple[bool, bool, float]:
        """Theorem 1 applies first, then certified, then the certified upper bound of r."""
        radii = self.constants.radii
        return (bool(self.failing), not radii.certified, radii.upper["r"] if radii.certified else radii.r)


def _limits(final: _Final, eta: float, points: Sequence[TradeoffPoint]) -> list[str]:
    """Sentences on what limits r when eta is not reached, and on the failing hypotheses."""
    constants = final.constants
    radii, steps = constants.radii, constants.steps
    design_r = radii.upper["r"]
    sentences = []
    if final.failing:
        sentences.append(
            "Theorem 1 does not apply to the pre-fed problem (failing: " + ", ".join(final.failing) + "): r is "
            "only its formula there, no design is 'achieved'"
        )
    if design_r > eta:
        sentences.append(
            f"eta = {eta:.6g} is not reached: the best certified r = {design_r:.6g}; r >= r_any_input = "
            f"M ||B|| d_U / rho' = {radii.r_any_input:.6g} (M = {constants.M:.6g}, rho' = {constants.rho_used:.6g}), "
            "the bound any input sequence in U gives"
        )
        lyapunov = sorted((p for p in points if p.shape == "lyapunov" and math.isfinite(p.r)), key=lambda p: p.M)
        if len(lyapunov) >= 2 and lyapunov[-1].r > min(p.r for p in lyapunov):
            best = min(lyapunov, key=lambda p: p.r)
            fast = max(lyapunov, key=lambda p: p.rho_used)
            if fast.rho_used > best.rho_used and fast.r > best.r:
                sentences.append(
                    f"peaking of M limits r: the smallest Lyapunov M over all gains grows from {best.M:.4g} at "
                    f"rho' = {best.rho_used:.4g} to {fast.M:.4g} at rho' = {fast.rho_used:.4g} (r ~ {fast.r:.4g}): M "
                    "grows faster than rho', so r has a positive minimum over the gains and moving the poles further "
                    "left does not help (Remark 5's claim that any eta is reachable does not hold here)"
                )
    if not steps.q_in_unit_interval:
        sentences.append(
            f"the pre-fed q = {steps.q:.6g} is not in (0, 1): Theorem 1 does not apply to the pre-fed problem"
        )
    return sentences


def _sampled_radius(problem: FOProblem, screener: _Screener, K: NDArray[np.float64], cap: float = math.inf) -> float:
    """min over the rates of :func:`~hfo_analysis.design_local.sampled_peaks` of r with M the sampled peak of
    ||e^{(A + B K) t}|| e^{rho' t}: what compute_constants certifies within about 0.2 % (the grid
    bound). inf where A + B K is not Hurwitz or Theorem 1's q fails, or where r would exceed ``cap``
    at every rate (the samples stop as soon as they show it)."""
    A_cl = problem.plant.A + problem.plant.B @ K
    factor = screener.factor(A_cl) if np.all(np.isfinite(A_cl)) else None
    if factor is None or not factor[1]:
        return math.inf
    try:
        spectrum = spectral_info(A_cl)
    except HFOError:
        return math.inf
    per_M = (lambda rate: cap / screener.radius(1.0, rate, factor[0])) if math.isfinite(cap) else None
    peaks = sampled_peaks(A_cl, spectrum.rho, spectrum.log_norm, per_M)
    return min((screener.radius(M, rate, factor[0]) for rate, M in peaks), default=math.inf)


def _local_search(
    problem: FOProblem, screener: _Screener, starts: Sequence[NDArray[np.float64]]
) -> list[NDArray[np.float64]]:
    """A (1 + lambda) search over K itself from each of ``starts``: :data:`LOCAL_ROUNDS` rounds of
    :data:`LOCAL_GAINS` gains K (1 + s N) around the best gain of that start so far, ranked by
    :func:`_sampled_radius`, s adapted (:data:`LOCAL_STEP`, :data:`LOCAL_GROWTH`); the best
    :data:`LOCAL_CERTIFIED` distinct gains found that beat the sampled r of every start, best first."""
    rng = np.random.default_rng(0)
    values = [_sampled_radius(problem, screener, K) for K in starts]
    floor = min(values, default=math.inf)
    found: list[tuple[float, NDArray[np.float64]]] = []
    for best, value in zip(starts, values, strict=True):
        step = LOCAL_STEP
        for _ in range(LOCAL_ROUNDS):
            trials = [best * (1 + step * rng.standard_normal(best.shape)) for _ in range(LOCAL_GAINS)]
            # only a trial below max(floor, value) matters (found, or the round's move)
            trial_values = [_sampled_radius(problem, screener, K, max(floor, value)) for K in trials]
            found += [(v, K) for v, K in zip(trial_values, trials, strict=True) if v < floor]
            index = int(np.argmin(trial_values))
            if trial_values[index] < value:
                best, value, step = trials[index], trial_values[index], step * LOCAL_GROWTH
            else:
                step /= 2
    chosen: list[NDArray[np.float64]] = []
    for _, K in sorted(found, key=lambda item: item[0]):
        if len(chosen) == LOCAL_CERTIFIED:
            break
        if all(np.linalg.norm(K - c) > 1e-2 * np.linalg.norm(c) for c in chosen):
            chosen.append(K)
    return chosen


def _point(constants: HFOConstants, family: str, parameter: float) -> TradeoffPoint:
    radii = constants.radii
    return TradeoffPoint(
        constants.rho, radii.r, constants.M, constants.rho_used, radii.certified, "certified", family, parameter
    )


def design_prefeedback(
    problem: FOProblem,
    eta: float,
    *,
    method: DesignMethod = "auto",
    progress: Callable[[str], None] | None = None,
) -> PreFeedbackDesign:
    """Find a pre-feedback gain K minimising the certified radius r of Theorem 1 (Remark 5).

    The pre-fed problem is ``problem`` with the plant (A + B K, B, Psi, d); its r, M, rho', H_K, L
    and q are those of :func:`~hfo_analysis.constants.compute_constants` on it. The search
    (module notes) screens the Lyapunov family and the structured families, certifies the best
    candidates of each and K = 0 (if A is Hurwitz), and returns the best certified design for
    which Theorem 1 applies, whether or not it reaches eta (``achieved`` says it; ``limits`` says
    why not).

    Parameters
    ----------
    problem
        The problem; A need not be Hurwitz, (A, B) must be stabilisable (PBH test).
    eta
        Target radius, > 0.
    method
        ``"auto"`` (every family, the default), ``"lyapunov"`` (the Lyapunov rays only),
        ``"place"`` (pole shapes, python-control ``place``) or ``"lqr"`` (LQR weight sweeps).
    progress
        Called with a short message at each stage.

    Raises
    ------
    ProblemError
        If eta <= 0, the method is unknown, or (A, B) has a nearly uncontrollable mode that is
        not stable (no K makes A + B K Hurwitz).

    Examples
    --------
    >>> from hfo_analysis import load_problem
    >>> design = design_prefeedback(load_problem("problems/paper_section6.toml"), 1.0)
    >>> design.achieved, round(design.r, 2), design.family  # Section VI: eta = 1 is out of reach
    (False, 38.63, 'lyapunov+nlp+local+bfgs')
    """
    eta = _validate_eta(eta)
    if method not in DESIGN_METHODS:
        raise ProblemError(f"method: expected one of {', '.join(repr(m) for m in DESIGN_METHODS)}, found {method!r}")
    check_timescales(problem)
    with_sdp = method == "lyapunov" or (method == "auto" and problem.plant.n <= current_limits().max_sdp_states)
    if with_sdp:
        check_sdp(problem.plant.n, "design: the Lyapunov SDP over the gains, one per decay rate")
    controllability = _check_stabilisable(problem)
    report = progress or (lambda message: None)
    search = _search(problem, method, controllability, with_sdp, TARGET_FRACTION * eta, report)
    try:
        open_loop = compute_constants(problem)
    except ProblemError:
        open_loop = None
    finals, points, searched, refinement = _certify(problem, search, open_loop, report)
    best = min(finals, key=lambda final: final.key)
    radii = best.constants.radii
    return PreFeedbackDesign(
        K=best.K,
        poles=np.linalg.eigvals(best.prefed.plant.A),
        eta=eta,
        achieved=bool(radii.certified and radii.upper["r"] <= eta and not best.failing),
        failing_hypotheses=best.failing,
        constants=best.constants,
        open_loop=open_loop,
        problem=best.prefed,
        tradeoff=tuple(points),
        limits=tuple(_limits(best, eta, points)),
        method=_how(method, search, len(finals), with_sdp, searched, refinement, problem.plant.n),
        certified=bool(radii.certified and best.constants.bound.certified),
        screen_evaluations=len(search.candidates),
        certified_evaluations=len(finals),
        design_method=method,
        controllability=controllability,
        family=best.family,
        uncontrollable_modes=search.modes,
    )


@dataclass(frozen=True)
class _Search:
    """The screened candidates of every family, and how many gains and SDPs that took."""

    candidates: list[_Candidate]
    sdp_solves: int
    screened: int
    modes: NDArray[np.complex128]
    screener: _Screener
    extra: list[_Candidate]


def _search(
    problem: FOProblem,
    method: DesignMethod,
    controllability: Controllability,
    with_sdp: bool,
    target: float,
    report: Callable[[str], None],
) -> _Search:
    """Screen the structured families, then the Lyapunov rays (whose rates that cannot beat the
    best structured gain take no SDP)."""
    T1, modes = controllable_subspace(problem.plant.A, problem.plant.B, controllability)
    large = problem.plant.n > EXACT_STATES
    screener = _Screener(problem)
    reference = _reference_rate(T1.T @ problem.plant.A @ T1)
    ceiling = min((-mode.real for mode in modes), default=math.inf)
    candidates: list[_Candidate] = []
    if method != "lyapunov":
        report(f"structured families ({method})")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # python-control place: "convergence was not reached"
            candidates += _structured_families(problem, method, T1, screener, reference)
    screened, sdp_solves = screener.evaluations, 0
    shifted = _shifted_lqr(problem, T1, screener, reference) if large and method in ("auto", "lqr") else []
    if with_sdp:
        known = min((_objective(c) for c in [*candidates, *shifted]), default=math.inf)
        found, sdp_solves = _lyapunov_family(problem, screener, reference, ceiling, target, known, report)
        candidates += found
    return _Search(candidates, sdp_solves, screened, modes, screener, shifted)


def _certify(
    problem: FOProblem,
    search: _Search,
    open_loop: HFOConstants | None,
    report: Callable[[str], None],
) -> tuple[list[_Final], list[TradeoffPoint], bool, NLPRefinement | None]:
    """compute_constants of K = 0 (if A is Hurwitz), of the finalists and of a refinement of the
    best of them (for which Theorem 1 applies): up to NLP_MAX_STATES states the NLP over (K, P, rho')
    (:func:`~hfo_analysis.design_nlp.refine_gain`), then the local search; with the trade-off
    points, whether the local search ran and the NLP's outcome (None if it did not run)."""
    candidates, screener = search.candidates, search.screener
    points = [
        TradeoffPoint(c.screen.decay_rate, c.screen.r, c.screen.M, c.screen.rate, False, "sweep", c.family, c.parameter)
        for c in [*candidates, *search.extra]
        if math.isfinite(c.screen.r)
    ]
    finals: list[_Final] = []
    if open_loop is not None:
        K = np.zeros((problem.plant.m, problem.plant.n))
        finals.append(_Final(K, open_loop, _failing(problem, open_loop), "open_loop", problem))
        points.append(_point(open_loop, "open_loop", 0.0))
    for candidate in _finalists(candidates) + search.extra:
        report(f"certifying a {candidate.family} gain with screened r = {candidate.screen.r:.6g}")
        final = _certified_final(problem, candidate.K, candidate.family)
        if final is not None:
            finals.append(final)
            points.append(_point(final.constants, candidate.family, candidate.parameter))
    if not finals:
        raise ProblemError("design: no candidate gain gave a Hurwitz A + B K with computable constants")
    top = min(finals, key=lambda final: final.key)
    refinement = None
    if problem.plant.n <= NLP_MAX_STATES and not top.failing:
        report("NLP refinement over (K, P, rho') from the best certified gain (CasADi + IPOPT)")
        refinement = refine_gain(problem, top.K, top.constants.bound, scale=screener.scale)
        refined = _refined_final(problem, top, refinement)
        if refined is not None:
            finals.append(refined)
            points.append(_point(refined.constants, refined.family, math.nan))
    searched = top.family != "open_loop" and not top.failing
    if searched:
        report("local search over K around the best certified gains")
        for local in _local_finals(problem, screener, finals):
            finals.append(local)
            points.append(_point(local.constants, local.family, math.nan))
        report("BFGS polish of the best certified gain over (K, rho')")
        polished = _polished_final(problem, screener, min(finals, key=lambda final: final.key))
        if polished is not None:
            finals.append(polished)
            points.append(_point(polished.constants, polished.family, math.nan))
    return finals, points, searched, refinement


def _polished_final(problem: FOProblem, screener: _Screener, best: _Final) -> _Final | None:
    """The certified BFGS polish of ``best`` (:func:`~hfo_analysis.design_local.polish_gain`, family
    ``<family>+bfgs``), if the polish moved and compute_constants accepts the gain."""
    polish = polish_gain(problem, best.K, best.constants.rho_used, screener.scale)
    if polish is None or polish.iterations == 0:
        return None
    return _certified_final(problem, polish.K, f"{best.family}+bfgs")


def _certified_final(problem: FOProblem, K: NDArray[np.float64], family: str) -> _Final | None:
    """The gain K certified by compute_constants on the pre-fed problem (``None`` if that fails)."""
    prefed = _prefed(problem, K)
    try:
        constants = compute_constants(prefed)
    except HFOError:
        return None
    return _Final(K, constants, _failing(prefed, constants), family, prefed)


def _refined_final(problem: FOProblem, top: _Final, refinement: NLPRefinement) -> _Final | None:
    """The certified NLP gain (family ``<family>+nlp``), if the NLP returned a gain with A + B K Hurwitz."""
    if refinement.K is None or not is_hurwitz(problem.plant.A + problem.plant.B @ refinement.K).holds:
        return None
    return _certified_final(problem, refinement.K, f"{top.family}+nlp")


def _local_finals(problem: FOProblem, screener: _Screener, finals: Sequence[_Final]) -> list[_Final]:
    """The certified local-search gains (:func:`_local_search`) from the best :data:`LOCAL_STARTS`
    certified gains of ``finals`` for which Theorem 1 applies (family ``<family>+local``, the family
    of the best start)."""
    starts = sorted((f for f in finals if f.family != "open_loop" and not f.failing), key=lambda f: f.key)
    starts = starts[:LOCAL_STARTS]
    found = (
        _certified_final(problem, K, f"{starts[0].family}+local")
        for K in _local_search(problem, screener, [start.K for start in starts])
    )
    return [final for final in found if final is not None]


def _how(
    method: DesignMethod,
    search: _Search,
    certified: int,
    with_sdp: bool,
    local: bool,
    refinement: NLPRefinement | None,
    states: int,
) -> str:
    """The design's ``method`` sentence."""
    if with_sdp:
        lyapunov = (
            f"{search.sdp_solves} Lyapunov-gain SDP solves (cvxpy + Clarabel, min cond(Q) over all gains at each "
            "rate rho', K = -sigma B^T Q^-1; rates whose floor M = 1 cannot beat the best gain skipped)"
        )
    elif method == "auto":
        lyapunov = "no Lyapunov-gain SDP (n above the budget's max_sdp_states)"
    else:
        lyapunov = "no Lyapunov-gain SDP"
    return (
        f"{method}: {lyapunov}, {search.screened} structured gains screened "
        f"(M = 1 below the logarithmic norm, else a Lyapunov equation); "
        + (
            f"a local search over K from the best {LOCAL_STARTS} certified gains ({LOCAL_ROUNDS} x {LOCAL_GAINS} "
            f"gains each, adaptive step, r with the sampled peak, the best {LOCAL_CERTIFIED} certified), then "
            "a BFGS polish of the best certified gain over (K, rho') (exact gradient of r with the sampled peak "
            "as M, Danskin's theorem and the Frechet derivative of expm); "
            if local
            else ""
        )
        + _nlp_sentence(states, refinement)
        + f"{certified} certified by compute_constants "
        "(M verified in exact rationals, r in ball arithmetic); the best certified design for which Theorem 1 applies"
    )


def _nlp_sentence(n: int, refinement: NLPRefinement | None) -> str:
    """What the NLP refinement did (or why it did not run), for the ``method`` sentence."""
    if refinement is None:
        if n > NLP_MAX_STATES:
            return (
                f"no NLP refinement over K (n above {NLP_MAX_STATES} states: compute_constants bounds M by a grid "
                "there, not by the Lyapunov matrix the NLP optimises); "
            )
        return "no NLP refinement over K (Theorem 1 does not apply to the best certified design); "
    outcome = f"NLP r = {refinement.r:.6g}" + ("" if refinement.feasible else " at an infeasible iterate")
    return (
        f"an NLP refinement over (K, P, rho') from the best certified gain (CasADi + IPOPT, {refinement.iterations} "
        f"iterations, {refinement.status}: {outcome}, re-certified, kept only if the certified r is smaller); "
    )
