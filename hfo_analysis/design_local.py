"""Local refinement of a pre-feedback gain by its sampled r: the samples, and a BFGS polish.

The design (:mod:`~hfo_analysis.design`) ranks gains near the best certified ones by Theorem 1's
radius r with M the sampled transient peak max_t ||e^{(A + B K) t}|| e^{rho' t}, which
:func:`~hfo_analysis.constants.compute_constants` certifies within about 0.2 % (the grid bound).
:func:`transient_samples` takes those samples on a geometric schedule (the spacing doubles after every
:data:`LOCAL_LEVEL` samples), so that a stiff loop's fast non-normal peak and the slow tail of a rate
close to rho are both resolved.

:func:`polish_gain` then minimises, by BFGS,

    J(K, s) = log r(M(K, rho'), rho', q(K)),   rho' = rho(A_K) / (1 + e^{-s}),   A_K = A + B K,

with the paper's q = 1 - 2 gamma mu_u + gamma^2 L^2 (Lemma 3) of the pre-fed H_K = -Psi A_K^{-1} B;
the logistic keeps rho' inside (0, rho(A_K)) for every K (the best rho' often lies next to rho(A_K)).
Its gradient is exact at the peak time t* (Danskin's theorem: t* maximises, so dM/dt = 0 there):

* dM/dA_K = e^{rho' t*} t* L(A_K^T t*, u v^T), with u, v the top singular pair of e^{A_K t*} and L the
  Frechet derivative of the matrix exponential (its adjoint is L at the transpose), dM/dK = B^T dM/dA_K,
  dM/drho' = t* M;
* dL/dK = 2 c a^T, with w the top eigenvector of Qu + H_K^T Qy H_K, a = A_K^{-1} B w and
  c = B^T A_K^{-T} Psi^T Qy H_K w;
* d rho(A_K)/dK = -Re(B^T conj(y) x^T) / (y^H x), with x, y the right and left eigenvectors of the
  slowest eigenvalue.

J is not smooth where the peak time jumps or the top singular value, eigenvalue or slowest
eigenvalue is multiple; BFGS with a weak Wolfe line search still makes steady progress on such
spectral functions (Lewis and Overton, "Nonsmooth optimization via quasi-Newton methods", Math.
Program. 141, 2013; the method of HIFOO). Points where A + B K is not Hurwitz or q is not in (0, 1) are
infinite and rejected by the line search, so every iterate is a gain for which Theorem 1 applies. On
the design corpus the polish lowers the certified r by 2-13 %, more than scipy's Powell method from
the same gains. The polished gain is an estimate until the design certifies it with compute_constants.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from .certify import EXACT_STATES, ExponentialSamples
from .constants import RadiusScale, identity_certifies, lemma3_q, lemma3_q_in_unit_interval, radius_formula, sample_step
from .problem import FOProblem

#: Ratios rho'/rho(A + B K) of the local search's sampled r.
LOCAL_RATIOS = (0.3, 0.5, 0.65, 0.8, 0.9)

#: The samples of ||e^{A_K t}||: LOCAL_LEVEL samples at the constants' spacing
#: (:func:`~hfo_analysis.constants.sample_step`), then LOCAL_LEVEL at twice that spacing, and so on,
#: at most LOCAL_SAMPLES in all: every time scale from a stiff loop's fast non-normal modes to the slow
#: tail of a rate close to rho is resolved to 1/LOCAL_LEVEL.
LOCAL_LEVEL = 64
LOCAL_SAMPLES = 3000

#: Iterations and evaluations of J of the BFGS polish; it stops early once J = log r fell by less than
#: POLISH_TOLERANCE over the last POLISH_STALL iterations.
POLISH_ITERATIONS = 150
POLISH_EVALUATIONS = 300
POLISH_STALL = 10
POLISH_TOLERANCE = 1e-4

#: The evaluations of J above :data:`~hfo_analysis.certify.EXACT_STATES` states (each costs
#: about n^3 per sample: at 30 states the polish gains most of its decrease in its first 60).
POLISH_EVALUATIONS_LARGE = 80

#: Local maxima of the sampled transient within this (relative) of the largest are refined, the
#: largest PEAK_CANDIDATES of them.
PEAK_TOLERANCE = 0.02
PEAK_CANDIDATES = 4

#: Largest ||A + B K|| of the polish, relative to that of its start (or of A if larger): the sampled r
#: keeps falling as fast modes grow stiffer, the certified grid bound of such a loop runs out of steps.
POLISH_STIFFNESS = 10.0

#: Largest ratio rho'/rho(A_K) of the polish: next to rho the weighted norm decays so slowly that the
#: certified grid bound runs out of steps (and r gains less than 1 % beyond it).
POLISH_MAX_RATIO = 0.99

#: Trials of one line search, and its Armijo and Wolfe constants.
LINE_SEARCH_HALVINGS = 20
ARMIJO = 1e-4
WOLFE = 0.9

#: Length of the first BFGS step, relative to ||K||.
FIRST_STEP = 0.05


def transient_samples(A_cl: NDArray[np.float64], rho: float, log_norm: float) -> ExponentialSamples:
    """The samples of ||e^{A_cl t}|| (:data:`LOCAL_LEVEL`, :data:`LOCAL_SAMPLES`) of the Hurwitz A_cl
    with decay rate ``rho`` and log-norm ``log_norm``."""
    return ExponentialSamples(A_cl, sample_step(rho, log_norm), LOCAL_SAMPLES, level=LOCAL_LEVEL)


@dataclass(frozen=True)
class _Point:
    """J and its gradient at x = (vec K, s)."""

    value: float
    gradient: NDArray[np.float64]


_INFEASIBLE = _Point(math.inf, np.zeros(0))


@dataclass(frozen=True)
class _Decay:
    """rho(A_K), lambda_max((A_K + A_K^T)/2) and d rho / d K (the slowest eigenvalue taken simple)."""

    rho: float
    log_norm: float
    gradient: NDArray[np.float64]


def _decay(A_cl: NDArray[np.float64], B: NDArray[np.float64]) -> _Decay | None:
    """:class:`_Decay` of A_K = A_cl, ``None`` unless A_cl is finite and Hurwitz. With x, y the right
    and left eigenvectors of the slowest eigenvalue lambda, d lambda = y^H B dK x / (y^H x), so
    d rho / d K = -Re((B^T conj(y)) x^T) / (y^H x)."""
    if not np.all(np.isfinite(A_cl)):
        return None
    eigenvalues, left, right = scipy.linalg.eig(A_cl, left=True, right=True)
    slowest = int(np.argmax(eigenvalues.real))
    rho = -float(eigenvalues[slowest].real)
    if not rho > 0:
        return None
    y, x = left[:, slowest], right[:, slowest]
    gradient = -np.real(np.outer(y.conj() @ B, x) / (y.conj() @ x))
    return _Decay(rho, float(np.linalg.eigvalsh((A_cl + A_cl.T) / 2)[-1]), gradient)


def _local_maxima(samples: ExponentialSamples, rate: float, floor: float) -> list[tuple[float, float]]:
    """(time, distance between its neighbours) of every local maximum of the stored weighted samples
    ||e^{A t_k}|| e^{rate t_k} that reaches ``floor``, the largest first."""
    times, weighted = samples.weighted(rate)
    padded = np.concatenate([[-np.inf], weighted, [-np.inf]])
    peaks = np.flatnonzero((weighted >= padded[:-2]) & (weighted >= padded[2:]) & (weighted >= floor))
    peaks = peaks[np.argsort(-weighted[peaks], kind="stable")]
    return [(float(times[k]), float(times[min(k + 1, times.size - 1)] - times[max(k - 1, 0)])) for k in peaks]


def _refined_peak(A_cl: NDArray[np.float64], rate: float, samples: ExponentialSamples) -> tuple[float, float] | None:
    """The sampled peak (M, t*) refined: the local maxima of the samples within
    :data:`PEAK_TOLERANCE` of the largest (at most :data:`PEAK_CANDIDATES`) are refined by a bounded
    scalar maximisation within their neighbours, and the largest refined value kept (refining only
    the sampled maximum would make J jump where two local peaks of the transient are nearly equal)."""
    peak = samples.peak(rate)
    if peak is None:
        return None
    candidates = _local_maxima(samples, rate, (1 - PEAK_TOLERANCE) * peak[0])[:PEAK_CANDIDATES]

    def negative(time: float) -> float:
        return -float(np.linalg.norm(scipy.linalg.expm(A_cl * time), 2)) * math.exp(rate * time)

    best = peak
    for t, width in candidates:
        if t == 0.0:
            continue
        result = minimize_scalar(
            negative, bounds=(max(t - width, 0.0), t + width), method="bounded", options={"xatol": width * 1e-4}
        )
        if -result.fun > best[0]:
            best = (-float(result.fun), float(result.x))
    return best


class _Objective:
    """J(x) and its gradient for one problem (module notes)."""

    def __init__(self, problem: FOProblem, scale: RadiusScale, stiffness: float = math.inf) -> None:
        self.scale, self.stiffness = scale, stiffness
        plant, objective = problem.plant, problem.objective
        self.A, self.B, self.Psi, self.Qu, self.Qy = plant.A, plant.B, plant.Psi, objective.Qu, objective.Qy
        self.gamma = problem.algorithm.gamma
        self.mu = float(np.linalg.eigvalsh(self.Qu)[0])
        self.evaluations = 0

    def __call__(self, x: NDArray[np.float64]) -> _Point:
        self.evaluations += 1
        m, n = self.B.shape[1], self.A.shape[0]
        K, ratio = x[:-1].reshape(m, n), _ratio(x[-1])
        A_cl = self.A + self.B @ K
        decay = _decay(A_cl, self.B)
        if decay is None or not 0.0 < ratio < 1.0 or _norm(A_cl) > self.stiffness:
            return _INFEASIBLE
        steps = self._q(A_cl)
        if steps is None:
            return _INFEASIBLE
        rate = ratio * decay.rho
        if identity_certifies(rate, decay.log_norm):  # M = 1 at t = 0, as compute_constants certifies
            return self._point(A_cl, ratio, decay, steps, (1.0, 0.0))
        peak = _refined_peak(A_cl, rate, transient_samples(A_cl, decay.rho, decay.log_norm))
        if peak is None or not math.isfinite(peak[0]):
            return _INFEASIBLE
        return self._point(A_cl, ratio, decay, steps, peak)

    def _q(self, A_cl: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]] | None:
        """(q, dq/dK) of the pre-fed plant, ``None`` where q is not in (0, 1)."""
        try:
            lu = scipy.linalg.lu_factor(A_cl)
        except (ValueError, np.linalg.LinAlgError):
            return None
        inverse_B = scipy.linalg.lu_solve(lu, self.B)
        H = -self.Psi @ inverse_B
        eigenvalues, vectors = np.linalg.eigh(self.Qu + H.T @ self.Qy @ H)
        L, w = float(eigenvalues[-1]), vectors[:, -1]
        if not lemma3_q_in_unit_interval(self.gamma, self.mu, L):
            return None
        q = float(lemma3_q(self.gamma, self.mu, L))
        a = inverse_B @ w
        c = self.B.T @ scipy.linalg.lu_solve(lu, self.Psi.T @ (self.Qy @ (H @ w)), trans=1)
        return q, 2 * self.gamma**2 * L * 2 * np.outer(c, a)

    def _point(
        self,
        A_cl: NDArray[np.float64],
        ratio: float,
        decay: _Decay,
        steps: tuple[float, NDArray[np.float64]],
        peak: tuple[float, float],
    ) -> _Point:
        """J and its gradient from the peak (M, t*), the decay rate and q (module notes)."""
        scale, ell = self.scale, self.scale.ell
        (q, dq_dK), (M, t), rate = steps, peak, ratio * decay.rho
        factor = q ** (ell / 2)
        bracket = 2 - math.exp(-rate * scale.tau) + factor
        r = float(radius_formula(M, scale.norm_B, scale.d_U, rate, scale.tau, factor, math.exp))
        dM_dK = np.zeros_like(dq_dK)
        if t > 0.0:
            U, singular_values, Vt = np.linalg.svd(scipy.linalg.expm(A_cl * t))
            frechet = scipy.linalg.expm_frechet(A_cl.T * t, np.outer(U[:, 0], Vt[0]), compute_expm=False)
            dM_dK = M / singular_values[0] * t * (self.B.T @ frechet)
        dfactor_dK = (ell / 2) * q ** (ell / 2 - 1) * dq_dK
        dJ_drate = t - 1 / rate + scale.tau * math.exp(-rate * scale.tau) / bracket
        gradient_K = dM_dK / M + dfactor_dK / bracket + dJ_drate * ratio * decay.gradient
        dJ_ds = dJ_drate * decay.rho * ratio * (1 - ratio / POLISH_MAX_RATIO)
        return _Point(math.log(r), np.concatenate([gradient_K.ravel(), [dJ_ds]]))


def sampled_peaks(
    A_cl: NDArray[np.float64], rho: float, log_norm: float, cap: Callable[[float], float] | None = None
) -> list[tuple[float, float]]:
    """(rho', sampled sup_t ||e^{A_cl t}|| e^{rho' t}) for rho' = :data:`LOCAL_RATIOS` rho whose
    samples reach the tail (one :func:`transient_samples`, shared by the rates). With ``cap``, a peak
    above cap(rho') is left out as soon as the samples show it (no samples are added for its tail)."""
    samples = transient_samples(A_cl, rho, log_norm)
    found = []
    for rate in (ratio * rho for ratio in LOCAL_RATIOS):
        limit = math.inf if cap is None else cap(rate)
        peak = samples.peak(rate, limit)
        if peak is not None and peak[0] <= limit:
            found.append((rate, peak[0]))
    return found


@dataclass(frozen=True)
class Polish:
    """The outcome of :func:`polish_gain`: the gain, its rate rho', the estimated r (sampled M),
    the BFGS iterations and the evaluations of J."""

    K: NDArray[np.float64]
    rate: float
    r: float
    iterations: int
    evaluations: int


def polish_gain(problem: FOProblem, K: NDArray[np.float64], rate: float, scale: RadiusScale) -> Polish | None:
    """BFGS on J(K, s) from (K, rho' = ``rate``) (module notes); ``None`` if J is infinite there.

    Every accepted step lowers J by the Armijo condition (:func:`_line_search`); the inverse Hessian
    is updated where the curvature s^T y is positive (skipped otherwise) and reset after a failed
    line search (a second failure ends the polish). ||A + B K|| stays within :data:`POLISH_STIFFNESS`
    of its start. At most :data:`POLISH_ITERATIONS` iterations and
    :data:`POLISH_EVALUATIONS` (above EXACT_STATES states :data:`POLISH_EVALUATIONS_LARGE`)
    evaluations of J."""
    if scale.ell < 1:  # Theorem 1 needs ell >= 1: no gain makes it apply
        return None
    start = problem.plant.A + problem.plant.B @ K
    objective = _Objective(problem, scale, POLISH_STIFFNESS * max(_norm(start), _norm(problem.plant.A)))
    decay = _decay(start, problem.plant.B)
    if decay is None:
        return None
    x = np.concatenate([np.asarray(K, dtype=float).ravel(), [_variable(rate / decay.rho)]])
    point = objective(x)
    if not math.isfinite(point.value):
        return None
    first = FIRST_STEP * max(float(np.linalg.norm(K)), 1.0) / max(float(np.linalg.norm(point.gradient)), 1e-300)
    inverse_hessian = first * np.eye(x.size)
    history, iterations, reset = [point.value], 0, False
    budget = POLISH_EVALUATIONS if problem.plant.n <= EXACT_STATES else POLISH_EVALUATIONS_LARGE
    while iterations < POLISH_ITERATIONS and objective.evaluations < budget:
        direction = -inverse_hessian @ point.gradient
        step = _line_search(objective, x, point, direction)
        if step is None:
            if reset:
                break
            inverse_hessian, reset = first * np.eye(x.size), True
            continue
        x_new, new = step
        s, y = x_new - x, new.gradient - point.gradient
        curvature = float(s @ y)
        if curvature > 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)):
            rho = 1.0 / curvature
            V = np.eye(x.size) - rho * np.outer(s, y)
            inverse_hessian = V @ inverse_hessian @ V.T + rho * np.outer(s, s)
        x, point, reset, iterations = x_new, new, False, iterations + 1
        history.append(point.value)
        if len(history) > POLISH_STALL and history[-POLISH_STALL - 1] - point.value < POLISH_TOLERANCE:
            break
    m, n = problem.plant.m, problem.plant.n
    K = x[:-1].reshape(m, n)
    rate = _ratio(x[-1]) * _decay(problem.plant.A + problem.plant.B @ K, problem.plant.B).rho
    return Polish(K, rate, math.exp(point.value), iterations, objective.evaluations)


def _norm(A: NDArray[np.float64]) -> float:
    """||A||_2."""
    return float(np.linalg.norm(A, 2))


def _ratio(s: float) -> float:
    """:data:`POLISH_MAX_RATIO` / (1 + e^{-s}), the ratio rho'/rho(A_K) of the polish's variable s."""
    return POLISH_MAX_RATIO / (1.0 + math.exp(-s)) if s > -700 else 0.0


def _variable(ratio: float) -> float:
    """The s of :func:`_ratio` for a ratio, clipped inside (0, POLISH_MAX_RATIO)."""
    ratio = min(max(ratio, 1e-6), POLISH_MAX_RATIO * (1 - 1e-6))
    return math.log(ratio / (POLISH_MAX_RATIO - ratio))


def _line_search(
    objective: _Objective, x: NDArray[np.float64], point: _Point, direction: NDArray[np.float64]
) -> tuple[NDArray[np.float64], _Point] | None:
    """A weak Wolfe line search by bracketing (Lewis and Overton's, for non-smooth J): the step
    doubles while the slope is still steep and halves the bracket where J rises above the Armijo
    line; after :data:`LINE_SEARCH_HALVINGS` trials the last Armijo point if any (``None`` if none,
    or if the direction does not descend)."""
    slope = float(point.gradient @ direction)
    if not slope < 0:
        return None
    low, high, alpha, accepted = 0.0, math.inf, 1.0, None
    for _ in range(LINE_SEARCH_HALVINGS):
        candidate = x + alpha * direction
        new = objective(candidate)
        if not new.value <= point.value + ARMIJO * alpha * slope:
            high = alpha
        else:
            accepted = candidate, new
            if float(new.gradient @ direction) >= WOLFE * slope:
                return accepted
            low = alpha
        alpha = (low + high) / 2 if math.isfinite(high) else 2 * alpha
    return accepted
