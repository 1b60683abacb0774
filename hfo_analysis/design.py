"""Pre-feedback design (Remark "tunerho"): a gain K that makes the certified radius r small.

With (A, B) controllable, the pre-feedback u = K x + v turns the plant into (A + B K, B, Psi, d)
and the controller optimises over v in U with the same objective. Remark tunerho claims that pole
placement makes the radius r of Theorem 1,

    r = M ||B|| d_U / rho' (2 - e^{-rho' tau_min} + q^{ell/2}),

at most any eta > 0. It does not in general: M depends on K (transient peaking of
e^{(A + B K) t}), and so do H_K = -Psi (A + B K)^{-1} B, L and q. Moving the poles left raises
rho' but can raise M faster, so r may have a positive minimum over all gains. :func:`design_prefeedback`
searches for the best certified r instead of promising eta:

1. a sweep of a decay-rate parameter s (pole shapes scaled by s for ``place``; the degree of
   stability alpha of an LQR on A + alpha I for ``lqr``), each candidate *screened* by a cheap
   estimate of r (:func:`screening_radius`: a handful of Lyapunov SDPs, one compiled cvxpy problem
   with A and the rate as parameters, re-solved for every candidate);
2. a derivative-free local refinement (scipy Nelder-Mead) of the best candidate's parameters;
3. the exact computation :func:`~hfo_analysis.constants.compute_constants` of the pre-fed problem
   (M certified in exact rationals, r bounded in ball arithmetic) for the best few candidates and
   for K = 0 (the open loop, when A is Hurwitz), of which the smallest certified r is reported.
"""

from __future__ import annotations

import contextlib
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import control
import cvxpy as cp
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize, minimize_scalar

from .budget import check_sdp, check_timescales
from .constants import HFOConstants, compute_constants, radius_formula, step_size_analysis, timescale_ell
from .convergence import ConvergenceVerdict, closed_loop_verdict
from .errors import HFOError, ProblemError
from .model import Case3Order, Sampling
from .problem import Algorithm, FOProblem, Plant, Timing

__all__ = [
    "DesignMethod",
    "TradeoffPoint",
    "PreFeedbackDesign",
    "ParametricLyapunovSDP",
    "ScreeningEstimate",
    "controllable_subspace",
    "screening_radius",
    "design_prefeedback",
    "GammaPoint",
    "GammaTuning",
    "tune_gamma",
]

DesignMethod = Literal["place", "lqr"]

#: Ratios rho'/rho(A + B K) at which the screening estimate evaluates M(rho').
SCREEN_RATIOS = (0.15, 0.3, 0.5, 0.7, 0.85, 0.95)

#: Decay-rate parameters of the sweep, relative to the plant's natural rate (see :func:`_reference_rate`).
SWEEP_FACTORS = tuple(float(f) for f in np.geomspace(0.2, 30.0, 16))

#: Number of screened candidates whose certified r is computed exactly.
CERTIFIED_CANDIDATES = 3

#: Gains with ||K|| above this times the plant's natural rate are rejected (numerically meaningless).
MAX_GAIN_RATIO = 1e6

#: The refinement stops improving r below this fraction of eta.
TARGET_FRACTION = 0.5

#: Function evaluations of the Nelder-Mead refinement.
REFINE_EVALUATIONS = 120


# -- results -----------------------------------------------------------------------------------------


#: design solves its Lyapunov SDP for dozens of candidates: its state limit is --max-sdp-states divided
#: by this (measured: 20 s at n = 8, 72 s at n = 12 on 2 shared cores).
DESIGN_SDP_SHARE = 3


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
        The pole shape (``place``), the LQR input weight (``lqr``) or ``"open_loop"``.
    parameter
        The sweep parameter s (pole scale, or LQR degree of stability alpha); nan after refinement.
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
        return {
            "decay_rate": self.decay_rate,
            "r": self.r,
            "M": self.M,
            "rho_used": self.rho_used,
            "certified": self.certified,
            "stage": self.stage,
            "shape": self.shape,
            "parameter": self.parameter,
        }


@dataclass(frozen=True, eq=False)
class PreFeedbackDesign:
    """A pre-feedback gain K (u = K x + v, Remark tunerho) and the certified constants it gives.

    Attributes
    ----------
    K
        The gain (m x n); the pre-fed plant is (A + B K, B, Psi, d).
    poles
        eig(A + B K).
    eta
        The target radius.
    achieved
        True iff the certified upper bound of r (Theorem 1's radius of the pre-fed problem) is
        at most eta.
    constants
        :func:`compute_constants` of the pre-fed problem (its own H_K, L, q, M, rho').
    open_loop
        :func:`compute_constants` of the original problem (``None`` if A is not Hurwitz).
    problem
        The pre-fed problem.
    tradeoff
        Every design explored (sweep, refinement, certified), in the order explored.
    limits
        Sentences saying what limits r (peaking of M, the floor M ||B|| d_U / rho', ...).
    method
        How K was found.
    certified
        True iff r, M and rho' of ``constants`` are certified.
    screen_evaluations, certified_evaluations
        Numbers of screening estimates and of exact :func:`compute_constants` calls.
    """

    K: NDArray[np.float64]
    poles: NDArray[np.complex128]
    eta: float
    achieved: bool
    constants: HFOConstants
    open_loop: HFOConstants | None
    problem: FOProblem
    tradeoff: tuple[TradeoffPoint, ...]
    limits: tuple[str, ...]
    method: str
    certified: bool
    screen_evaluations: int
    certified_evaluations: int
    design_method: DesignMethod = "place"
    uncontrollable_modes: NDArray[np.complex128] = field(default_factory=lambda: np.zeros(0, dtype=complex))

    @property
    def r(self) -> float:
        """Theorem 1's radius of the pre-fed problem (float evaluation of its formula)."""
        return self.constants.radii.r

    @property
    def r_certified_upper(self) -> float:
        """The rigorous upper bound of r (ball arithmetic)."""
        return self.constants.radii.upper["r"]

    def to_dict(self) -> dict[str, Any]:
        """The design as the JSON object of ``hfo design --json``."""
        c, ol = self.constants, self.open_loop
        return {
            "eta": self.eta,
            "design_method": self.design_method,
            "K": self.K,
            "poles": [[float(p.real), float(p.imag)] for p in self.poles],
            "r": c.radii.r,
            "r_certified_upper": c.radii.upper["r"],
            "r_certified": c.radii.certified,
            "achieved": self.achieved,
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
            "theorem1_applies": c.theorem1_applies,
            "H": c.H,
            "u_opt": c.u_opt,
            "x_opt": c.x_opt,
            "H_open_loop": None if ol is None else ol.H,
            "u_opt_open_loop": None if ol is None else ol.u_opt,
            "x_opt_open_loop": None if ol is None else ol.x_opt,
            "r_open_loop": None if ol is None else ol.radii.r,
            "r_open_loop_certified_upper": None if ol is None else ol.radii.upper["r"],
            "uncontrollable_modes": [[float(p.real), float(p.imag)] for p in self.uncontrollable_modes],
            "tradeoff": [point.to_dict() for point in self.tradeoff],
            "limits": list(self.limits),
            "notes": list(c.notes),
            "screen_evaluations": self.screen_evaluations,
            "certified_evaluations": self.certified_evaluations,
            "method": self.method,
            "certified": self.certified,
        }


# -- screening estimate --------------------------------------------------------------------------------


class ParametricLyapunovSDP:
    """min kappa s.t. A^T P + P A + 2 rho' P <= 0, I <= P <= kappa I, with A *and* rho' parameters.

    The same SDP as :class:`~hfo_analysis.certify.LyapunovSDP`, compiled once for every closed
    loop A + B K of a design (A enters as a cvxpy ``Parameter`` times the variable P, which DPP
    allows). Used for screening only: its M = sqrt(kappa) is not verified.
    """

    def __init__(self, n: int) -> None:
        self._A = cp.Parameter((n, n), name="A")
        self._rate = cp.Parameter(nonneg=True, name="rate")
        self._P = cp.Variable((n, n), symmetric=True, name="P")
        self._kappa = cp.Variable(name="kappa")
        decay = self._A.T @ self._P + self._P @ self._A + 2 * self._rate * self._P
        constraints = [(decay + decay.T) / 2 << 0, self._P >> np.eye(n), self._P << self._kappa * np.eye(n)]
        self.problem = cp.Problem(cp.Minimize(self._kappa), constraints)
        self.evaluations = 0

    def M(self, A: NDArray[np.float64], rate: float) -> float:
        """sqrt(kappa(rate)) for ||e^{At}|| <= M e^{-rate t} (``inf`` if the solver fails)."""
        scale = max(float(np.linalg.norm(A, 2)), np.finfo(float).tiny)
        self._A.value = A / scale
        self._rate.value = rate / scale
        self.evaluations += 1
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError:
            return math.inf
        if self.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self._kappa.value is None:
            return math.inf
        return math.sqrt(max(float(self._kappa.value), 1.0))


@dataclass(frozen=True)
class ScreeningEstimate:
    """The cheap estimate of r used to rank candidate gains (never reported as a design's r).

    Attributes
    ----------
    r
        min over the rates of :data:`SCREEN_RATIOS` of the radius formula (``inf`` if A + B K is
        not Hurwitz).
    M, rate
        The unverified M(rho') and the rate rho' of that minimum.
    decay_rate
        rho(A + B K).
    certified
        Always False: M comes from an unverified floating-point SDP solution.
    """

    r: float
    M: float
    rate: float
    decay_rate: float
    certified: bool = False


def _closed_loop(problem: FOProblem, K: NDArray[np.float64]) -> NDArray[np.float64]:
    plant = problem.plant
    return plant.A + plant.B @ K


def screening_radius(problem: FOProblem, K: NDArray[np.float64], sdp: ParametricLyapunovSDP) -> ScreeningEstimate:
    """A cheap estimate of the radius r of the pre-fed problem (A + B K, B, Psi, d).

    H_K = -Psi (A + B K)^{-1} B, L and q are computed as in :func:`compute_constants`; M(rho') comes
    from the (unverified) Lyapunov SDP, or is 1 below the logarithmic norm, at the rates
    :data:`SCREEN_RATIOS` times rho(A + B K); the smallest r over these rates is returned (``inf``
    when A + B K is not Hurwitz). It ranks candidates; the reported r is recomputed exactly.
    """
    A_cl = _closed_loop(problem, K)
    eigenvalues = np.linalg.eigvals(A_cl)
    decay = float(-np.max(eigenvalues.real))
    if not np.all(np.isfinite(A_cl)) or decay <= 1e-9 * max(1.0, float(np.linalg.norm(A_cl, 2))):
        return ScreeningEstimate(math.inf, math.inf, math.nan, decay)
    plant, objective = problem.plant, problem.objective
    try:
        H = -plant.Psi @ np.linalg.solve(A_cl, plant.B)
    except np.linalg.LinAlgError:
        return ScreeningEstimate(math.inf, math.inf, math.nan, decay)
    steps = step_size_analysis(objective.Qu, objective.Qy, H, problem.algorithm.gamma)
    factor = steps.sqrt_q ** timescale_ell(problem.timing)
    norm_B = float(np.linalg.norm(plant.B, 2))
    d_U = problem.input_set.diameter().value
    log_norm = float(np.linalg.eigvalsh((A_cl + A_cl.T) / 2)[-1])
    best = ScreeningEstimate(math.inf, math.inf, math.nan, decay)
    for ratio in SCREEN_RATIOS:
        rate = ratio * decay
        M = 1.0 if rate <= -log_norm else sdp.M(A_cl, rate)
        r = float(radius_formula(M, norm_B, d_U, rate, problem.timing.tau_min, factor, math.exp))
        if r < best.r:
            best = ScreeningEstimate(r, M, rate, decay)
    return best


# -- controllability --------------------------------------------------------------------------------


def controllable_subspace(
    A: NDArray[np.float64], B: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    """An orthonormal basis T1 of the controllable subspace and the uncontrollable modes.

    Kalman decomposition with the left singular vectors of the controllability matrix
    (python-control ``ctrb``): with T = [T1 T2] orthogonal, T^T A T is block upper triangular and
    the eigenvalues of T2^T A T2 are the modes no pre-feedback can move.
    """
    matrix = control.ctrb(A, B)
    left, singular, _ = np.linalg.svd(matrix)
    rank = int(np.sum(singular > singular[0] * max(matrix.shape) * np.finfo(float).eps)) if singular.size else 0
    T1, T2 = left[:, :rank], left[:, rank:]
    return T1, np.linalg.eigvals(T2.T @ A @ T2) if rank < A.shape[0] else np.zeros(0, dtype=complex)


# -- parameterisations ------------------------------------------------------------------------------


def _reference_rate(A: NDArray[np.float64]) -> float:
    """The natural time scale of the plant: max |lambda(A)| (or ||A||, or 1)."""
    magnitude = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
    return magnitude if magnitude > 0 else max(float(np.linalg.norm(A, 2)), 1.0)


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
    """K with eig(A + B K) = poles (python-control ``place`` returns K' for A - B K')."""
    try:
        return -np.asarray(control.place(A, B, poles), dtype=float)
    except (ValueError, np.linalg.LinAlgError):
        if B.shape[1] == 1:
            return -np.asarray(control.acker(A, B, poles), dtype=float).reshape(1, -1)
        raise


def _lqr_gain(A: NDArray[np.float64], B: NDArray[np.float64], alpha: float, weight: float) -> NDArray[np.float64]:
    """K = -K_lqr for A + alpha I, Q = I, R = weight I: eig(A + B K) has real parts < -alpha."""
    n, m = B.shape
    gain, _, _ = control.lqr(A + alpha * np.eye(n), B, np.eye(n), weight * np.eye(m))
    return -np.asarray(gain, dtype=float)


@dataclass(frozen=True)
class _Candidate:
    K: NDArray[np.float64]
    screen: ScreeningEstimate
    shape: str
    parameter: float
    theta: NDArray[np.float64]
    n_real: int = 0


# -- the design --------------------------------------------------------------------------------------


def _validate_eta(eta: float) -> float:
    eta = float(eta)
    if not math.isfinite(eta) or eta <= 0:
        raise ProblemError(f"eta: expected a finite target radius > 0, found {eta!r}")
    return eta


def _check_controllability(
    problem: FOProblem,
) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    A, B = problem.plant.A, problem.plant.B
    T1, modes = controllable_subspace(A, B)
    if modes.size and np.max(modes.real) >= -1e-9 * max(1.0, float(np.linalg.norm(A, 2))):
        worst = modes[int(np.argmax(modes.real))]
        raise ProblemError(
            f"plant: (A, B) is not controllable (rank {T1.shape[1]} < n = {A.shape[0]}) and the uncontrollable "
            f"mode {worst.real:.6g}{worst.imag:+.6g}j is not stable: no pre-feedback u = K x + v can make A + B K "
            "Hurwitz (Remark tunerho needs (A, B) controllable)"
        )
    if T1.shape[1] == 0:
        raise ProblemError("plant.B: zero controllability matrix, so there is no pre-feedback to design")
    return T1, modes


def _search(
    problem: FOProblem, method: DesignMethod, T1: NDArray[np.float64], sdp: ParametricLyapunovSDP, floor: float
) -> tuple[list[_Candidate], list[TradeoffPoint]]:
    """The sweep and the Nelder-Mead refinement; returns candidates sorted by screened r.

    The refinement minimises max(screened r, ``floor``): once a design is comfortably below eta
    it stops pushing the poles (and the gain) further left.
    """
    A, B = problem.plant.A, problem.plant.B
    A1, B1 = T1.T @ A @ T1, T1.T @ B
    n1 = A1.shape[0]
    reference = _reference_rate(A1)
    candidates: list[_Candidate] = []
    points: list[TradeoffPoint] = []

    def evaluate(gain1: NDArray[np.float64], shape: str, parameter: float, theta, n_real: int, stage: str):
        K = gain1 @ T1.T
        if not np.all(np.isfinite(K)) or np.linalg.norm(K, 2) > MAX_GAIN_RATIO * max(reference, 1.0):
            return math.inf
        screen = screening_radius(problem, K, sdp)
        candidates.append(_Candidate(K, screen, shape, parameter, np.asarray(theta, dtype=float), n_real))
        if math.isfinite(screen.r):
            points.append(
                TradeoffPoint(screen.decay_rate, screen.r, screen.M, screen.rate, False, stage, shape, parameter)
            )
        return screen.r

    if method == "place":
        shapes = ["real", "spread"] + (["butterworth"] if n1 >= 2 else [])
        for shape in shapes:
            for factor in SWEEP_FACTORS:
                poles = _shape_poles(shape, n1, factor * reference)
                theta, n_real = _encode_poles(poles)
                with contextlib.suppress(ValueError, np.linalg.LinAlgError):
                    evaluate(_place_gain(A1, B1, poles), shape, factor * reference, theta, n_real, "sweep")
        start = min(candidates, key=lambda c: c.screen.r, default=None)

        def objective(theta: NDArray[np.float64]) -> float:
            poles = _decode_poles(theta, start.n_real)
            try:
                gain = _place_gain(A1, B1, poles)
            except (ValueError, np.linalg.LinAlgError):
                return math.inf
            return evaluate(gain, start.shape, math.nan, theta, start.n_real, "refine")
    else:
        weights = {"R=0.01": 0.01, "R=1": 1.0, "R=100": 100.0}
        for label, weight in weights.items():
            for factor in SWEEP_FACTORS:
                alpha = factor * reference
                theta = np.log([alpha, weight])
                with contextlib.suppress(ValueError, np.linalg.LinAlgError, control.ControlArgument):
                    evaluate(_lqr_gain(A1, B1, alpha, weight), label, alpha, theta, 0, "sweep")
        start = min(candidates, key=lambda c: c.screen.r, default=None)

        def objective(theta: NDArray[np.float64]) -> float:
            alpha, weight = np.exp(theta)
            try:
                gain = _lqr_gain(A1, B1, float(alpha), float(weight))
            except (ValueError, np.linalg.LinAlgError, control.ControlArgument):
                return math.inf
            return evaluate(gain, start.shape, math.nan, theta, 0, "refine")

    if start is not None and math.isfinite(start.screen.r):
        minimize(
            lambda theta: max(objective(theta), floor),
            start.theta,
            method="Nelder-Mead",
            options={"maxfev": REFINE_EVALUATIONS, "xatol": 1e-3, "fatol": 1e-6 * start.screen.r},
        )
    return sorted(candidates, key=lambda c: (max(c.screen.r, floor), float(np.linalg.norm(c.K, 2)))), points


def _close(a: _Candidate, b: _Candidate) -> bool:
    same_r = abs(a.screen.r - b.screen.r) <= 1e-3 * b.screen.r
    return same_r and abs(np.linalg.norm(a.K, 2) - np.linalg.norm(b.K, 2)) <= 1e-3 * np.linalg.norm(b.K, 2)


def _distinct(candidates: Sequence[_Candidate], count: int) -> list[_Candidate]:
    """The first ``count`` finite candidates whose screened r or gain differ by more than 0.1 %."""
    chosen: list[_Candidate] = []
    for candidate in candidates:
        if not math.isfinite(candidate.screen.r):
            continue
        if all(not _close(candidate, c) for c in chosen):
            chosen.append(candidate)
        if len(chosen) == count:
            break
    return chosen


def _prefed(problem: FOProblem, K: NDArray[np.float64]) -> FOProblem:
    plant = problem.plant
    return problem.replace(plant=Plant(plant.A + plant.B @ K, plant.B, plant.Psi, plant.d))


def _rank_key(K: NDArray[np.float64], constants: HFOConstants, eta: float) -> tuple[bool, float, float]:
    """Certified designs first; among those reaching eta the smallest gain, else the smallest certified r."""
    r = constants.radii.upper["r"]
    return (not constants.radii.certified, max(r, eta), float(np.linalg.norm(K, 2)) if r <= eta else r)


def _limits(design_r: float, eta: float, constants: HFOConstants, points: Sequence[TradeoffPoint]) -> list[str]:
    """Sentences on what limits r when eta is not reached (and on q)."""
    radii, steps = constants.radii, constants.steps
    sentences = []
    if design_r > eta:
        sentences.append(
            f"eta = {eta:.6g} is not reached: the best certified r = {design_r:.6g}; r >= r_any_input = "
            f"M ||B|| d_U / rho' = {radii.r_any_input:.6g} (M = {constants.M:.6g}, rho' = {constants.rho_used:.6g}), "
            "the bound any input sequence in U gives"
        )
        finite = sorted((p for p in points if math.isfinite(p.r) and p.stage == "sweep"), key=lambda p: p.decay_rate)
        if len(finite) >= 2:
            fast = finite[-1]
            best = min(finite, key=lambda p: p.r)
            if fast.r > best.r:
                sentences.append(
                    f"peaking of M limits r: along the sweep the fastest design (decay rate {fast.decay_rate:.4g}) has "
                    f"M ~ {fast.M:.4g} and r ~ {fast.r:.4g}, against M ~ {best.M:.4g}, r ~ {best.r:.4g} at decay "
                    f"rate {best.decay_rate:.4g}: M grows faster than rho', so over the gains explored r has a "
                    "positive minimum and moving the poles further left does not help (Remark tunerho's claim "
                    "that any eta is reachable does not hold here)"
                )
    if not steps.q_in_unit_interval:
        sentences.append(
            f"the pre-fed q = {steps.q:.6g} is not in (0, 1): Theorem 1 does not apply to the pre-fed problem; "
            "r is reported from its formula"
        )
    return sentences


def design_prefeedback(
    problem: FOProblem,
    eta: float,
    *,
    method: DesignMethod = "place",
    progress: Callable[[str], None] | None = None,
) -> PreFeedbackDesign:
    """Find a pre-feedback gain K minimising the certified radius r of Theorem 1 (Remark tunerho).

    The pre-fed problem is ``problem`` with the plant (A + B K, B, Psi, d); its r, M, rho', H_K, L
    and q are those of :func:`~hfo_analysis.constants.compute_constants` on it. The search (module
    docstring) sweeps a decay-rate parameter, refines the best screened candidate with
    Nelder-Mead, and computes the certified r of the best :data:`CERTIFIED_CANDIDATES` candidates
    and of K = 0 (if A is Hurwitz); the smallest certified r is returned, whether or not it
    reaches eta (``achieved`` says it; ``limits`` says why not).

    Parameters
    ----------
    problem
        The problem; A need not be Hurwitz, (A, B) must be stabilisable.
    eta
        Target radius, > 0.
    method
        ``"place"``: pole shapes (real, spread, Butterworth) scaled by s, placed with
        python-control ``place`` (``acker`` for repeated single-input poles), refined over the pole
        locations. ``"lqr"``: K = -lqr(A + alpha I, B, I, R I), eig(A + B K) left of -alpha,
        refined over (alpha, R).
    progress
        Called with a short message at each stage.

    Raises
    ------
    ProblemError
        If eta <= 0, or (A, B) has an uncontrollable mode that is not stable (no K makes A + B K
        Hurwitz).

    Examples
    --------
    >>> design = design_prefeedback(problem, 1.0)  # doctest: +SKIP
    >>> design.achieved, design.r, design.K  # doctest: +SKIP
    """
    eta = _validate_eta(eta)
    if method not in ("place", "lqr"):
        raise ProblemError(f"method: expected 'place' or 'lqr', found {method!r}")
    check_timescales(problem)
    check_sdp(problem.plant.n, "design: the Lyapunov SDP screening each candidate gain", solves=DESIGN_SDP_SHARE)
    T1, modes = _check_controllability(problem)
    report = progress or (lambda message: None)
    sdp = ParametricLyapunovSDP(problem.plant.n)
    report(f"sweep and refinement ({method})")
    candidates, points = _search(problem, method, T1, sdp, TARGET_FRACTION * eta)
    try:
        open_loop = compute_constants(problem)
    except ProblemError:
        open_loop = None
    finals: list[tuple[NDArray[np.float64], HFOConstants]] = []
    if open_loop is not None:
        finals.append((np.zeros((problem.plant.m, problem.plant.n)), open_loop))
        points.append(
            TradeoffPoint(
                open_loop.rho,
                open_loop.radii.r,
                open_loop.M,
                open_loop.rho_used,
                open_loop.radii.certified,
                "certified",
                "open_loop",
                0.0,
            )
        )
    for candidate in _distinct(candidates, CERTIFIED_CANDIDATES):
        report(f"certifying a candidate with screened r = {candidate.screen.r:.6g}")
        try:
            constants = compute_constants(_prefed(problem, candidate.K))
        except HFOError:
            continue
        finals.append((candidate.K, constants))
        points.append(
            TradeoffPoint(
                constants.rho,
                constants.radii.r,
                constants.M,
                constants.rho_used,
                constants.radii.certified,
                "certified",
                candidate.shape,
                candidate.parameter,
            )
        )
    if not finals:
        raise ProblemError("design: no candidate gain gave a Hurwitz A + B K with computable constants")
    K, constants = min(finals, key=lambda item: _rank_key(item[0], item[1], eta))
    radii = constants.radii
    achieved = bool(radii.certified and radii.upper["r"] <= eta)
    screened = len(candidates)
    how = (
        f"{method}: sweep of {len(SWEEP_FACTORS)} decay-rate parameters per shape, Nelder-Mead refinement (scipy), "
        f"{screened} candidates screened with the unverified Lyapunov SDP (cvxpy + Clarabel, A and rho' parameters); "
        f"best {len(finals)} certified by compute_constants (M verified in exact rationals, r in ball arithmetic)"
    )
    return PreFeedbackDesign(
        K=K,
        poles=np.linalg.eigvals(_closed_loop(problem, K)),
        eta=eta,
        achieved=achieved,
        constants=constants,
        open_loop=open_loop,
        problem=_prefed(problem, K),
        tradeoff=tuple(points),
        limits=tuple(_limits(radii.upper["r"], eta, constants, points)),
        method=how,
        certified=bool(radii.certified and constants.bound.certified),
        screen_evaluations=screened,
        certified_evaluations=len(finals),
        design_method=method,
        uncontrollable_modes=modes,
    )


# -- tuning of gamma -----------------------------------------------------------------------------------

#: Number of step sizes of the coarse grid of :func:`tune_gamma`.
GAMMA_GRID_POINTS = 24


@dataclass(frozen=True)
class GammaPoint:
    """The sharp closed-loop verdict at one step size gamma.

    Attributes
    ----------
    gamma
        Step size of eq. (g1def).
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
        return {"gamma": self.gamma, "holds": self.holds, "contraction": self.contraction, "certified": self.certified}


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
        return {
            "gamma": self.gamma,
            "holds": self.holds,
            "contraction": self.contraction,
            "certified": self.certified,
            "detail": self.detail,
            "curve": [point.to_dict() for point in self.curve],
            "method": self.method,
            "r": self.r,
            "q": self.q,
            "theorem1_applies": self.theorem1_applies,
        }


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
    problem: FOProblem, sampling: Sampling | str = Sampling.PRE_JUMP, case3: Case3Order | str = Case3Order.G1_FIRST
) -> GammaTuning:
    """Choose gamma so that the sharp closed-loop verdict holds with the fastest contraction.

    gamma is scanned on a geometric grid of :data:`GAMMA_GRID_POINTS` values in
    (0, 2 / lambda_max(Qu)) (beyond it the inner iteration with y_s held, eq. (g1def), no longer
    contracts), each judged by :func:`~hfo_analysis.convergence.closed_loop_verdict`; the best one
    (certified global convergence first, then the smallest contraction per input period) is refined
    by bounded scalar minimisation (scipy) between its grid neighbours. Unlike the paper's interval
    (0, 2/(mu_u + L)) of Theorems 1-2, this uses the sharp verdict, not q.

    Parameters
    ----------
    problem
        The problem (e.g. the pre-fed problem of :func:`design_prefeedback`).
    sampling, case3
        The semantics of the verdict.
    """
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
        return dict(self.__dict__)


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
        The interval with the fastest guaranteed decay (global certificates first).
    widest
        The widest interval whose verdict holds (every solution converges), or ``None``: the most
        tolerance to timing indeterminacy the loop admits.
    curve
        Every interval evaluated.
    detail
        The verdict's explanation for ``best``.
    method
        How the intervals were chosen.
    """

    best: TimingPoint
    widest: TimingPoint | None
    curve: tuple[TimingPoint, ...]
    detail: str
    method: str

    def to_dict(self) -> dict[str, Any]:
        """The tuning as a JSON-ready dict (key ``tuning`` of ``hfo design --tune timing``)."""
        return {
            **self.best.to_dict(),
            "detail": self.detail,
            "widest": None if self.widest is None else self.widest.to_dict(),
            "curve": [point.to_dict() for point in self.curve],
            "method": self.method,
        }


def tune_timing(
    problem: FOProblem,
    sampling: Sampling | str = Sampling.PRE_JUMP,
    case3: Case3Order | str = Case3Order.G1_FIRST,
    max_iterations: int = MAX_TIMING_ITERATIONS,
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
    sampling, case3
        The semantics of the verdict.
    max_iterations
        Largest k_max considered.
    """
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
