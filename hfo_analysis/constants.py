"""The constants of Theorems 1 and 2: H, rho, M, L, q, ell, d_U and the radius r.

Everything the bound of Theorem 1 needs, computed for one :class:`FOProblem`, each number
with how it was obtained (``method``) and whether it is verified (``certified``):

* rho of rho's definition (Theorem 1), the slowest decay rate of A, and whether the eigenvalues on that real part
  are semisimple. If they are not (the Section VI matrix is one Jordan block), no finite M
  satisfies ||e^{At}|| <= M e^{-rho t}: a rate rho' < rho with its own M(rho') is used instead.
* M(rho') from a certificate (:func:`~hfo_analysis.certify.certify_exponential_bound`): P = I, or
  the grid bound of sup_t ||e^{At}|| e^{rho' t} (close to the supremum), or, up to
  :data:`~hfo_analysis.certify.EXACT_STATES` states, a Lyapunov SDP verified in exact rational
  arithmetic, whichever is smaller; beside it the sampled supremum of ||e^{At}|| e^{rho' t} (an
  estimate, a lower bound of the best M). rho' minimises r with the sampled supremum as M(rho').
* L of the definition of L before Lemma 3, mu_u = lambda_min(Qu), the paper's q of Lemma 3, and a sound
  contraction factor ||I - gamma Qu||_2 of the inner iteration, which holds y_s constant.
* ell of Assumption 2, d_U, and the radii: r as defined above Theorem 1 (e^{-rho tau_min}),
  r_proof as the proof supports it (the proof of Theorem 1, e^{-rho tau_max}), r_global of Theorem 2
  (e^{-2 rho tau_max}), plus r_sound and r_any_input (see :class:`Radii`), each with a rigorous
  upper bound evaluated in ball arithmetic.

:func:`theorem1_bound`, :func:`theorem2_bound` and :func:`state_error_bound` return the right-hand
sides of the bounds as vectorised functions of t, for plotting against simulations.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from typing import TYPE_CHECKING, Any, Literal

import flint
import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize_scalar

from .budget import check_constants
from .certify import (
    ARB_PRECISION,
    EXACT_STATES,
    CertifiedBound,
    ExponentialBound,
    ExponentialSamples,
    LyapunovSDP,
    arb_upper,
    as_fmpq,
    as_fmpq_mat,
    certify_exponential_bound,
    dc_gain_enclosure,
    exact_dc_gain,
    spectral_norm_upper,
    sqrt_upper,
    symmetric_eigenvalue_bounds,
)
from .errors import CertificationError, ProblemError
from .lti import is_hurwitz
from .model import SIMULTANEITY_TOLERANCE
from .problem import FOProblem, Timing
from .provenance import CONSTANTS_PROVENANCE, FLOATING_POINT, Provenance
from .serialise import to_json
from .sets import Ball, Box, Diameter, InputSet, Polytope
from .validation import as_matrix

if TYPE_CHECKING:
    import casadi as ca

__all__ = [
    "SpectralInfo",
    "SampledPeak",
    "StepSizeAnalysis",
    "RateChoice",
    "Radii",
    "RadiusScale",
    "RadiusVariant",
    "RADIUS_VARIANTS",
    "RateCurve",
    "HFOConstants",
    "require_hurwitz",
    "spectral_info",
    "sampled_exponential_peak",
    "step_size_analysis",
    "timescale_ell",
    "radius_formula",
    "radius_function",
    "contraction_factor",
    "identity_certifies",
    "rate_curve",
    "choose_rate",
    "compute_constants",
    "theorem1_bound",
    "theorem1_constant",
    "theorem2_bound",
    "state_error_bound",
]

#: Eigenvalue condition numbers above this make an eigenvalue "numerically defective".
DEFECTIVE_CONDITION = 1e8

#: Eigenvector-basis condition numbers above this are reported as strong non-normality.
NONNORMAL_CONDITION = 1e3

#: Factors of the chosen rate at which M is certified in turn while the certificate fails or is loose ...
RATE_SHRINKS = (1.0, 0.99, 0.95, 0.9, 0.75, 0.5)

#: ... loose: more than this (relative) above the sampled peak (at most LOOSE_RETRIES more rates are
#: tried after a loose certificate).
LOOSE_CERTIFICATE = 0.05
LOOSE_RETRIES = 2

#: ... each at most this fraction of the rate of the best certificate so far.
LOOSE_STEP = 0.96

#: Coarse grid of rho'/rho on which M(rho') is computed before the local refinement.
RATE_GRID = (0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.98, 0.995, 1.0)

#: Relative slack of the search's test rho' <= -log-norm(A) for M = 1 (rounding of the float
#: log-norm of a normal A, which equals -rho in exact arithmetic); the certificate decides.
IDENTITY_TOLERANCE = 1e-9

#: (log-norm + rho) h of the samples of ||e^{At}|| that choose the rate of a large plant.
SAMPLE_RESOLUTION = 0.2


# -- spectrum: rho and defectiveness ----------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SpectralInfo:
    """The slowest decay rate rho of rho's definition (Theorem 1) and the structure of A on that real part.

    Attributes
    ----------
    eigenvalues
        All eigenvalues of A.
    rho
        min_i |Re lambda_i(A)| (A Hurwitz), rho's definition (Theorem 1).
    slow_eigenvalues
        The eigenvalues whose real part is -rho (up to ``tolerance``).
    algebraic_multiplicity, geometric_multiplicity
        Number of slow eigenvalues, and the summed dimension of the eigenspaces of the distinct
        slow eigenvalues (clusters within ``tolerance``); they differ iff A is defective there.
    slow_condition
        Largest eigenvalue condition number 1/|y^H x| (unit left/right eigenvectors) over the
        slow eigenvalues; ``inf`` or huge when they are (nearly) defective.
    eigenvector_condition
        Condition number of the eigenvector basis V; for a diagonalisable A,
        ||e^{At}|| <= cond(V) e^{-rho t}.
    defective
        True if the slow eigenvalues are not semisimple (geometric < algebraic multiplicity) or
        are numerically defective (``slow_condition`` > :data:`DEFECTIVE_CONDITION`): then no
        finite M satisfies ||e^{At}|| <= M e^{-rho t} (or only a huge one).
    strongly_nonnormal
        ``eigenvector_condition`` > :data:`NONNORMAL_CONDITION`: expect transient peaking.
    log_norm
        lambda_max((A + A^T)/2); M = 1 works for every rate rho' <= -log_norm.
    tolerance
        Distance under which eigenvalues are treated as equal.
    method
        How the numbers were obtained.
    """

    eigenvalues: NDArray[np.complex128]
    rho: float
    slow_eigenvalues: NDArray[np.complex128]
    algebraic_multiplicity: int
    geometric_multiplicity: int
    slow_condition: float
    eigenvector_condition: float
    defective: bool
    strongly_nonnormal: bool
    log_norm: float
    tolerance: float
    method: str


def require_hurwitz(A: NDArray[np.float64], eigenvalues: NDArray[np.complex128] | None = None) -> None:
    """Raise ProblemError unless every eigenvalue of the plant's A has a real part < 0 (Assumption 1), which
    Theorems 1 and 2 assume (:func:`~hfo_analysis.lti.is_hurwitz` decides it)."""
    test = is_hurwitz(A, eigenvalues, "plant.A")
    if test.holds:
        return
    singular = ""
    if abs(test.slowest) <= test.tolerance:
        singular = " (A is numerically singular, so H = -Psi A^-1 B does not exist either)"
    raise ProblemError(
        f"plant.A: not Hurwitz, {test.reason}"
        f"{singular}; Assumption 1 fails, so there is no decay rate rho (rho's definition (Theorem 1)) and "
        "Theorems 1 and 2 do not apply"
    )


def _clusters(values: NDArray[np.complex128], tolerance: float) -> list[list[int]]:
    """Group indices of values closer than ``tolerance`` (single linkage)."""
    groups: list[list[int]] = []
    for index, value in enumerate(values):
        near = [g for g in groups if any(abs(values[i] - value) <= tolerance for i in g)]
        merged = [index] + [i for g in near for i in g]
        groups = [g for g in groups if g not in near] + [sorted(merged)]
    return groups


def spectral_info(A: NDArray[np.float64]) -> SpectralInfo:
    """rho of rho's definition (Theorem 1) and whether A is defective or strongly non-normal on its slowest part.

    Raises
    ------
    ProblemError
        If A is not Hurwitz (Assumption 1 fails: there is no decay rate).
    """
    A = as_matrix(A, "A", square=True)
    n = A.shape[0]
    eigenvalues, left, right = scipy.linalg.eig(A, left=True, right=True)
    require_hurwitz(A, eigenvalues)
    norm = float(np.linalg.norm(A, 2))
    tolerance = math.sqrt(np.finfo(float).eps) * norm
    rho = float(-np.max(eigenvalues.real))
    slow = np.flatnonzero(eigenvalues.real >= -rho - tolerance)
    overlaps = np.abs(np.sum(left.conj() * right, axis=0))
    with np.errstate(divide="ignore"):
        conditions = np.where(overlaps > 0, 1.0 / overlaps, np.inf)
    slow_condition = float(np.max(conditions[slow]))
    geometric = 0
    for cluster in _clusters(eigenvalues[slow], tolerance):
        center = np.mean(eigenvalues[slow][cluster])
        singular_values = np.linalg.svd(A - center * np.eye(n), compute_uv=False)
        geometric += min(len(cluster), int(np.sum(singular_values <= max(tolerance, 1e-300))))
    eigenvector_condition = float(np.linalg.cond(right))
    if not np.isfinite(eigenvector_condition):
        eigenvector_condition = math.inf
    structural = geometric < slow.size
    return SpectralInfo(
        eigenvalues=eigenvalues,
        rho=rho,
        slow_eigenvalues=eigenvalues[slow],
        algebraic_multiplicity=int(slow.size),
        geometric_multiplicity=int(geometric),
        slow_condition=slow_condition,
        eigenvector_condition=eigenvector_condition,
        defective=bool(structural or slow_condition > DEFECTIVE_CONDITION),
        strongly_nonnormal=bool(eigenvector_condition > NONNORMAL_CONDITION),
        log_norm=float(np.linalg.eigvalsh((A + A.T) / 2)[-1]),
        tolerance=tolerance,
        method=(
            "LAPACK eigenvalues (scipy); eigenvalues within sqrt(eps)*||A|| are one cluster, its "
            "geometric multiplicity is n - rank(A - lambda I) (SVD); eigenvalue condition numbers "
            "from left/right eigenvectors"
        ),
    )


# -- sampled supremum of ||e^{At}|| e^{rho' t} -------------------------------------------------------


@dataclass(frozen=True)
class SampledPeak:
    """max over sampled t >= 0 of ||e^{At}||_2 e^{rate t}: an estimate of the best M(rate).

    It is a *lower* bound of the best constant M in ||e^{At}|| <= M e^{-rate t} (every sample is
    attained), not a certificate.
    """

    value: float
    t: float
    rate: float
    method: str


def _weighted_norms(A: NDArray[np.float64], rate: float, times: NDArray[np.float64]) -> NDArray[np.float64]:
    """||e^{At}|| e^{rate t} = ||e^{(A + rate I) t}|| at each time (no overflow of e^{rate t})."""
    shifted = A + rate * np.eye(A.shape[0])
    return np.linalg.norm(scipy.linalg.expm(shifted[None, :, :] * times[:, None, None]), 2, axis=(1, 2))


def _uniform_weighted_norms(A: NDArray[np.float64], rate: float, step: float, count: int) -> NDArray[np.float64]:
    """||e^{(A + rate I) k step}|| for k = 0 .. count-1, by repeated multiplication (one expm)."""
    propagator = scipy.linalg.expm((A + rate * np.eye(A.shape[0])) * step)
    powers = np.empty((count, *A.shape))
    powers[0] = np.eye(A.shape[0])
    for k in range(1, count):
        powers[k] = propagator @ powers[k - 1]
    return np.linalg.norm(powers, 2, axis=(1, 2))


def sampled_exponential_peak(
    A: NDArray[np.float64], rate: float, *, points: int = 2000, t_max: float | None = None
) -> SampledPeak:
    """Sample sup_{t >= 0} ||e^{At}|| e^{rate t} on a grid and refine its maximum.

    The grid has ``points`` uniform samples of [0, t_max] (powers of one matrix exponential) and
    ``points // 10`` geometric samples of (0, 10 h] (h the uniform spacing) that resolve fast
    transients; the best sample is refined by bounded scalar maximisation between its neighbours
    (scipy ``minimize_scalar``, direct ``expm``). The supremum may be at t = 0, where it is 1.

    Parameters
    ----------
    A
        Hurwitz system matrix.
    rate
        Decay rate rho' (at most rho).
    points
        Number of uniform samples.
    t_max
        Horizon; by default (2n + 20) / max(rho - rate, 0.02 rho), beyond which the polynomial
        factors of e^{At} e^{rate t} have decayed.
    """
    A = as_matrix(A, "A", square=True)
    rho = float(-np.max(np.linalg.eigvals(A).real))
    if t_max is None:
        t_max = (2 * A.shape[0] + 20) / max(rho - rate, 0.02 * rho)
    step = t_max / (points - 1)
    early = np.geomspace(step * 1e-4, 10 * step, max(points // 10, 2))
    times = np.concatenate([np.arange(points) * step, early])
    values = np.concatenate([_uniform_weighted_norms(A, rate, step, points), _weighted_norms(A, rate, early)])
    order = np.argsort(times, kind="stable")
    times, values = times[order], values[order]
    best = int(np.argmax(values))
    value, where = float(values[best]), float(times[best])
    if 0 < best:
        upper = times[min(best + 1, times.size - 1)]
        result = minimize_scalar(
            lambda t: -_weighted_norms(A, rate, np.array([t]))[0],
            bounds=(times[best - 1], upper),
            method="bounded",
            options={"xatol": 1e-12 * t_max},
        )
        if -result.fun > value:
            value, where = float(-result.fun), float(result.x)
    return SampledPeak(
        value,
        where,
        float(rate),
        f"max of ||expm(A t)|| e^(rho' t) over {times.size} samples of [0, {t_max:.3g}] refined by "
        "bounded scalar maximisation: an estimate (lower bound of the best M), not certified",
    )


# -- step size: L, mu_u, q and the sound contraction factor ------------------------------------------


@dataclass(frozen=True)
class StepSizeAnalysis:
    """The step-size constants of Lemma 3 and a sound replacement of sqrt(q).

    Attributes
    ----------
    gamma
        Step size of the jump map G1.
    L
        lambda_max(Qu + H^T Qy H), the definition of L before Lemma 3.
    mu_u, lambda_max_Qu
        Extreme eigenvalues of Qu.
    q
        The paper's q = 1 - 2 gamma mu_u + gamma^2 L^2 (always >= 0).
    q_in_unit_interval
        Whether 0 < q < 1, the hypothesis of Lemma 3 and Theorems 1 and 2.
    contraction
        ||I - gamma Qu||_2 = max_i |1 - gamma lambda_i(Qu)|: between input changes y_s is held, so
        z -> Pi_U[z - gamma (Qu z + H^T Qy (y_s - yhat))] has Jacobian I - gamma Qu off the
        projection, and non-expansiveness of Pi_U gives
        ||z_{k+1} - z*|| <= ||I - gamma Qu||_2 ||z_k - z*|| (sharp for the unconstrained part).
        It never exceeds sqrt(q) (since mu_u <= lambda_i(Qu) <= L).
    gamma_max_paper
        2 / (mu_u + L), the paper's step-size interval (it does not imply q < 1).
    gamma_max_q
        2 mu_u / L^2: q < 1 iff gamma < gamma_max_q.
    gamma_max_contraction
        2 / lambda_max(Qu): the contraction factor is < 1 iff gamma < gamma_max_contraction.
    """

    gamma: float
    L: float
    mu_u: float
    lambda_max_Qu: float
    q: float
    q_in_unit_interval: bool
    contraction: float
    gamma_max_paper: float
    gamma_max_q: float
    gamma_max_contraction: float

    @property
    def sqrt_q(self) -> float:
        """The paper's per-iteration factor sqrt(q) (the proof of Theorem 1)."""
        return math.sqrt(self.q)

    @property
    def one_minus_q(self) -> float:
        """1 - q = gamma (2 mu_u - gamma L^2), accurate where q rounds to 1 (a tiny gamma L^2)."""
        return self.gamma * (2 * self.mu_u - self.gamma * self.L**2)

    @property
    def gamma_in_paper_interval(self) -> bool:
        """Whether gamma lies in (0, 2/(mu_u + L)) as Theorems 1 and 2 require."""
        return 0 < self.gamma < self.gamma_max_paper


def step_size_analysis(
    Qu: NDArray[np.float64], Qy: NDArray[np.float64], H: NDArray[np.float64], gamma: float
) -> StepSizeAnalysis:
    """L (the definition of L before Lemma 3), mu_u, the paper's q (Lemma 3) and the sound contraction factor."""
    qu_eigenvalues = np.linalg.eigvalsh(Qu)
    mu_u, lambda_max_Qu = float(qu_eigenvalues[0]), float(qu_eigenvalues[-1])
    L = float(np.linalg.eigvalsh(Qu + H.T @ Qy @ H)[-1])
    q = lemma3_q(gamma, mu_u, L)
    return StepSizeAnalysis(
        gamma=float(gamma),
        L=L,
        mu_u=mu_u,
        lambda_max_Qu=lambda_max_Qu,
        q=float(q),
        q_in_unit_interval=lemma3_q_in_unit_interval(float(gamma), mu_u, L),
        contraction=float(np.max(np.abs(1 - gamma * qu_eigenvalues))),
        gamma_max_paper=2 / (mu_u + L),
        gamma_max_q=2 * mu_u / L**2,
        gamma_max_contraction=2 / lambda_max_Qu,
    )


def timescale_ell(timing: Timing, tolerance: float = SIMULTANEITY_TOLERANCE) -> int:
    """The largest integer ell with ell tau_comp <= tau_min (Assumption 2); 0 if there is none.

    Products within ``tolerance`` tau_comp of tau_min count as equal, as the simulator treats
    timers reaching zero that close as simultaneous: 3 * 0.05 <= 0.15 although in binary floats
    3 * 0.05 > 0.15.
    """
    return int(math.floor(timing.tau_min / timing.tau_comp + tolerance))


# -- the radius r -----------------------------------------------------------------------------------


def radius_formula(
    M: Any, norm_B: Any, d_U: Any, rate: Any, tau: Any, factor: Any, exp: Callable[[Any], Any] = np.exp
) -> Any:
    """M ||B|| d_U / rate * (2 - exp(-rate tau) + factor): the radius of Theorems 1 and 2.

    One formula for every variant and every arithmetic (numpy arrays, CasADi symbols, arb balls):

    * r (above Theorem 1): tau = tau_min, factor = q^{ell/2};
    * r_proof (the proof of Theorem 1): tau = tau_max, factor = q^{ell/2};
    * r_global (Theorem 2, the proof of Theorem 2): tau = 2 tau_max, factor = q^{ell/2};
    * r_sound: tau = tau_max, factor = min(1, ||I - gamma Qu||)^ell.
    """
    return M * norm_B * d_U / rate * (2 - exp(-rate * tau) + factor)


def lemma3_q(gamma: Any, mu_u: Any, L: Any) -> Any:
    """The paper's q = 1 - 2 gamma mu_u + gamma^2 L^2 (Lemma 3), in any arithmetic (floats, CasADi, rationals)."""
    return 1 - 2 * gamma * mu_u + gamma**2 * L**2


def lemma3_q_in_unit_interval(gamma: float, mu_u: float, L: float) -> bool:
    """Whether q in (0, 1) (Lemma 3), decided without forming 1 - q: q < 1 iff gamma L^2 < 2 mu_u (gamma > 0),
    q > 0 iff (1 - gamma mu_u)^2 + gamma^2 (L^2 - mu_u^2) > 0 (the same q as a sum of nonnegative terms,
    L >= mu_u). ``0 < q < 1`` on the float q says no where gamma L^2 is below the rounding of 1 (a cascade
    whose DC gain is 2^15, with gamma = 1 / L^2)."""
    positive = (1 - gamma * mu_u) ** 2 + gamma**2 * (L - mu_u) * (L + mu_u) > 0
    return gamma > 0 and gamma * L**2 < 2 * mu_u and positive


def paper_factor(q: Any, ell: Any, sqrt: Callable[[Any], Any] = math.sqrt) -> Any:
    """Theorem 1's factor q^{ell/2} = sqrt(q)^ell, in the arithmetic of ``sqrt`` (math, CasADi, arb)."""
    return sqrt(q) ** ell


Contraction = Literal["paper", "sound"]


def contraction_factor(steps: StepSizeAnalysis, ell: int, contraction: Contraction = "paper") -> float:
    """The factor of the radius: the paper's q^{ell/2}, or the sound min(1, ||I - gamma Qu||)^ell."""
    if contraction == "paper":
        return paper_factor(steps.q, ell)
    return min(1.0, steps.contraction) ** ell


@dataclass(frozen=True)
class RadiusVariant:
    """One radius of Theorems 1 and 2 (:func:`radius_formula`): which tau and which factor.

    Attributes
    ----------
    name
        The key in :class:`Radii` and in the JSON (``r``, ``r_proof``, ``r_global``, ``r_sound``).
    tau
        ``"tau_min"`` or ``"tau_max"``, multiplied by ``tau_multiple``.
    tau_multiple
        1, or 2 for Theorem 2's e^{-2 rho' tau_max}.
    contraction
        The factor (:func:`contraction_factor`).
    """

    name: str
    tau: Literal["tau_min", "tau_max"]
    tau_multiple: int
    contraction: Contraction

    def tau_of(self, timing: Timing) -> float:
        """The tau of this radius for ``timing``."""
        return self.tau_multiple * getattr(timing, self.tau)


#: The radii, declared once: r (above Theorem 1), r_proof (the proof of Theorem 1, the set A of
#: its inequality), r_global (Theorem 2) and r_sound (the proof's chain with the sound factor).
RADIUS_VARIANTS = {
    variant.name: variant
    for variant in (
        RadiusVariant("r", "tau_min", 1, "paper"),
        RadiusVariant("r_proof", "tau_max", 1, "paper"),
        RadiusVariant("r_global", "tau_max", 2, "paper"),
        RadiusVariant("r_sound", "tau_max", 1, "sound"),
    )
}


@dataclass(frozen=True)
class RadiusScale:
    """The parts of the radius r above Theorem 1 that a pre-feedback gain K does not change.

    ||B|| (u = K x + v leaves B as it is), d_U, ell and the tau of r (tau_min); the screen of the
    design and its NLP refinement evaluate r of many gains with them.
    """

    norm_B: float
    d_U: float
    ell: int
    tau: float

    @classmethod
    def of(cls, problem: FOProblem) -> RadiusScale:
        return cls(
            norm_B=float(np.linalg.norm(problem.plant.B, 2)),
            d_U=problem.input_set.diameter().value,
            ell=timescale_ell(problem.timing),
            tau=RADIUS_VARIANTS["r"].tau_of(problem.timing),
        )


def identity_certifies(rate: float, log_norm: float) -> bool:
    """Whether M = 1 (P = I) bounds ||e^{At}|| e^{rho' t}: rho' <= -log_norm(A) (up to
    :data:`IDENTITY_TOLERANCE`); the rule of the rate choice, the rate curve and the design's screen.
    Elsewhere M comes from the Lyapunov SDP, the sampled or the grid bound."""
    return rate <= -log_norm * (1 + IDENTITY_TOLERANCE)


#: Inputs of :func:`radius_function`, in order.
RADIUS_INPUTS = ("rate", "M", "norm_B", "d_U", "gamma", "mu_u", "L", "ell", "tau")


@functools.cache
def radius_function() -> ca.Function:
    """CasADi function (rate, M, norm_B, d_U, gamma, mu_u, L, ell, tau) -> (r, gradient).

    r = M ||B|| d_U / rate (2 - e^{-rate tau} + q^{ell/2}) with the paper's
    q = 1 - 2 gamma mu_u + gamma^2 L^2; ``gradient`` is dr/d(inputs) in the order of
    :data:`RADIUS_INPUTS` (M held fixed when the rate varies). Built once and reused, for the
    sensitivities reported by :func:`compute_constants` and for design problems that optimise r.
    CasADi is imported on first use only.
    """
    import casadi as ca

    symbols = [ca.SX.sym(name) for name in RADIUS_INPUTS]
    rate, M, norm_B, d_U, gamma, mu_u, L, ell, tau = symbols
    r = radius_formula(M, norm_B, d_U, rate, tau, paper_factor(lemma3_q(gamma, mu_u, L), ell, ca.sqrt), exp=ca.exp)
    gradient = ca.gradient(r, ca.vertcat(*symbols))
    return ca.Function("radius", symbols, [r, gradient], list(RADIUS_INPUTS), ["r", "gradient"])


@dataclass(frozen=True, eq=False)
class RateChoice:
    """The decay rate rho' chosen to minimise r, and the search that found it.

    Attributes
    ----------
    rate
        The chosen rho' (before the certificate's safety margin).
    ratio
        rho' / rho.
    kappa
        M(rho')^2 of the search (floating point): the squared sampled peak.
    objective
        sqrt(kappa)/rho' (2 - e^{-rho' tau_min} + factor), proportional to r.
    evaluations
        Number of sampled peaks of the search.
    method
        How the rate was chosen.
    """

    rate: float
    ratio: float
    kappa: float
    objective: float
    evaluations: int
    method: str


def sample_step(rho: float, log_norm: float) -> float:
    """The spacing :data:`SAMPLE_RESOLUTION` / (max(log-norm, 0) + rho) of the samples of ||e^{At}||:
    fine enough for the initial growth (the log-norm of A) and the decay (rho of A)."""
    return SAMPLE_RESOLUTION / (max(log_norm, 0.0) + rho)


def exponential_samples(A: NDArray[np.float64], spectrum: SpectralInfo) -> ExponentialSamples:
    """The samples of ||e^{At}|| that choose the rate (spacing :func:`sample_step`)."""
    return ExponentialSamples(A, sample_step(spectrum.rho, spectrum.log_norm))


def choose_rate(
    A: NDArray[np.float64],
    spectrum: SpectralInfo,
    tau: float,
    factor: float,
    samples: ExponentialSamples | None = None,
) -> RateChoice:
    """Choose rho' in (0, rho] minimising r(rho') = M(rho') ||B|| d_U / rho' (2 - e^{-rho' tau} + f).

    M(rho') is 1 when rho' <= -log_norm(A), else the sampled peak sup_t ||e^{At}|| e^{rho' t} of
    one set of samples of ||e^{At}|| (:class:`~hfo_analysis.certify.ExponentialSamples`, shared by
    every rate: no matrix work per rate), which the certified grid bound follows within about
    0.2 %; ratios whose peak the samples do not reach are skipped. The ratio rho'/rho is
    scanned on :data:`RATE_GRID` (without 1 if A is defective, where M(rho) is infinite), in
    increasing order and stopped once no larger ratio can win (M is non-decreasing in rho' and
    (2 - e^{-x tau} + f)/x decreasing in x; a sampled peak stops as soon as it shows its ratio
    cannot win), then refined by bounded scalar minimisation between the neighbours of the best
    grid point.
    """
    rho = spectrum.rho
    cache: dict[float, float] = {}
    samples = samples or exponential_samples(A, spectrum)

    def weight(ratio: float) -> float:
        return radius_formula(1.0, 1.0, 1.0, ratio * rho, tau, factor, math.exp)

    def kappa(ratio: float, cap: float = math.inf) -> float:
        if identity_certifies(ratio * rho, spectrum.log_norm):
            return 1.0
        if ratio not in cache:
            cache[ratio] = _sampled_estimate(samples, ratio * rho, spectrum, cap) ** 2
        return cache[ratio]

    def objective(ratio: float, cap: float = math.inf) -> float:
        return radius_formula(math.sqrt(kappa(ratio, cap)), 1.0, 1.0, ratio * rho, tau, factor, math.exp)

    grid: list[float] = []
    values: list[float] = []
    for ratio in (s for s in RATE_GRID if s < 1 or not spectrum.defective):
        best_so_far = min(values, default=math.inf)
        grid.append(ratio)
        # an M above best / weight loses: the samples may stop there (M is then a lower bound)
        values.append(objective(ratio, best_so_far / weight(ratio)))
        floor = math.sqrt(kappa(ratio)) * weight(1.0)
        if not math.isfinite(values[-1]) or floor >= min(values):
            break
    ratio, value = _refine_ratio(objective, grid, values)
    source = f"the sampled peak of ||e^(At)|| e^(rho' t) ({len(samples.norms)} samples, power iteration)"
    return RateChoice(
        rate=ratio * rho,
        ratio=ratio,
        kappa=kappa(ratio),
        objective=value,
        evaluations=len(cache),
        method=(
            f"minimises r over rho'/rho: grid of {len(grid)} ratios then bounded scalar "
            f"minimisation (scipy); M(rho') from {source}"
        ),
    )


def _refine_ratio(objective: Callable[[float], float], grid: list[float], values: list[float]) -> tuple[float, float]:
    """The best grid ratio, refined by bounded scalar minimisation between its grid neighbours."""
    best = int(np.argmin(values))
    ratio, value = grid[best], values[best]
    if math.isfinite(value):
        low = grid[best - 1] if best > 0 else grid[0] / 2
        high = grid[best + 1] if best + 1 < len(grid) else grid[best]
        result = minimize_scalar(  # capped: an inf (M not sampled to its tail) would make the step nan
            lambda ratio: min(objective(ratio), 1e300), bounds=(low, high), method="bounded", options={"xatol": 1e-3}
        )
        if result.fun < value:
            ratio, value = float(result.x), float(result.fun)
    return ratio, value


def _certify_choice(
    A: NDArray[np.float64], choice: RateChoice, samples: ExponentialSamples, tau: float, factor: float
) -> tuple[ExponentialBound, list[str]]:
    """Certify M at the chosen rate; if that fails or is loose, also at slightly smaller rates.

    The sampled peak at each rate sizes the grid bound's steps; one Lyapunov SDP (small plants) is
    compiled once for every rate tried. A certified M more than :data:`LOOSE_CERTIFICATE` above the
    sampled peak (the grid bound ran out of steps on a slow tail and a Lyapunov bound took over)
    does not end the search: smaller rates are tried until a tight one (at most :data:`LOOSE_RETRIES`
    more certificates), and the certified bound with the smallest r (tau, factor: those of r) is kept.
    The next rate is :func:`_next_rate`'s."""
    attempts: list[str] = []
    sdp = LyapunovSDP(A) if A.shape[0] <= EXACT_STATES and choice.kappa != 1.0 else None
    best: tuple[float, ExponentialBound] | None = None
    certified, rate, first = 0, choice.rate, None
    for _ in RATE_SHRINKS:
        if choice.kappa == 1.0:  # M = 1 expected: no samples needed
            bound, estimate = certify_exponential_bound(A, rate, sdp), 1.0
        else:
            peak = samples.peak(rate)
            estimate = None if peak is None else peak[0]
            # samples that never fall to the tail: the grid bound gives up at its second pace check
            settling = samples.settling_time(rate) if estimate is not None else math.inf
            bound = certify_exponential_bound(A, rate, sdp, estimate=estimate, settling=settling)
        if first is None:
            first = bound
        if bound.certified:
            value = float(radius_formula(bound.M, 1.0, 1.0, bound.rate, tau, factor, math.exp))
            if best is None or value < best[0]:
                best = (value, bound)
            certified += 1
            if estimate is not None and bound.M <= (1 + LOOSE_CERTIFICATE) * estimate or certified > LOOSE_RETRIES:
                break
            against = "an unsampled peak" if estimate is None else f"the sampled {estimate:.6g}"
            attempts.append(f"rho' = {rate:.6g}: certified M = {bound.M:.6g} may be loose against {against}")
        else:
            attempts.append(f"rho' = {rate:.6g}: {bound.method}")
        following = _next_rate(choice.rate, rate, bound, samples, best is not None)
        if following is None:
            break
        rate = following
    if best is None:
        return first, attempts
    return best[1], attempts


#: After the grid bound ran out of products at a time T, the next rate's sampled settling time must be
#: at most REACH_FRACTION T (the grid's steps are about as long at nearby rates).
REACH_FRACTION = 0.9


def _next_rate(
    chosen: float, rate: float, bound: ExponentialBound, samples: ExponentialSamples, any_certified: bool
) -> float | None:
    """The rate after an uncertified or loose certificate at ``rate``, or None when none is left.

    If the grid bound ran out of products at a time T, the largest rate <= :data:`LOOSE_STEP` ``rate``
    whose sampled settling time (:meth:`~hfo_analysis.certify.ExponentialSamples.settling_time`) fits
    :data:`REACH_FRACTION` T (bisection: the settling time does not decrease with the rate), so the next
    attempt reaches its tail (None if even RATE_SHRINKS[-1] ``chosen`` does not fit); otherwise the next
    of :data:`RATE_SHRINKS` ``chosen`` below ``rate``, at most LOOSE_STEP ``rate`` once a certificate
    exists (a slightly smaller rate would run out of grid steps again).
    """
    ceiling = LOOSE_STEP * rate if any_certified else rate * (1 - 1e-12)
    lowest = RATE_SHRINKS[-1] * chosen
    if math.isfinite(bound.exhausted_at):
        reach = REACH_FRACTION * bound.exhausted_at
        high = LOOSE_STEP * rate
        if samples.settling_time(high) <= reach:
            return high
        if high <= lowest or samples.settling_time(lowest) > reach:
            return None  # no smaller rate is within the grid's reach either
        low = lowest
        for _ in range(REACH_BISECTIONS):
            middle = math.sqrt(low * high)
            low, high = (middle, high) if samples.settling_time(middle) <= reach else (low, middle)
        return low
    smaller = [shrink * chosen for shrink in RATE_SHRINKS if shrink * chosen <= ceiling]
    return max(smaller) if smaller else None


#: Bisection steps of :func:`_next_rate` (relative resolution 2^-10 of log(high / low)).
REACH_BISECTIONS = 10


def sampled_peak_from(samples: ExponentialSamples, bound: ExponentialBound) -> SampledPeak:
    """The sampled peak of a large plant at the certified rate: the best of ``samples`` refined by
    bounded scalar maximisation of ||expm(A t)||_2 e^{rate t} (SVD norms) between its neighbours;
    exactly 1 (at t = 0) when the certificate is M = 1."""
    A, step, rate = samples.A, samples.step, bound.rate
    if bound.certified and bound.M == 1.0:
        return SampledPeak(1.0, 0.0, float(rate), "1 at t = 0, and M = 1 is certified: the exact supremum")
    found = samples.peak(rate)
    if found is None or found[1] == 0.0:
        return SampledPeak(1.0, 0.0, float(rate), "sup at t = 0 among the samples of ||e^(At)||: an estimate")

    def weighted(t: float) -> float:
        return float(_weighted_norms(A, rate, np.array([t]))[0])

    where = found[1]
    result = minimize_scalar(
        lambda t: -weighted(t),
        bounds=(max(0.0, where - step), where + step),
        method="bounded",
        options={"xatol": 1e-6 * step, "maxiter": 12},
    )
    value, t = max((weighted(where), where), (-float(result.fun), float(result.x)))
    return SampledPeak(
        value,
        t,
        float(rate),
        f"max of ||e^(At)|| e^(rho' t) over {len(samples.norms)} samples (power iteration, step {step:.3g}) "
        "refined by bounded scalar maximisation with SVD norms: an estimate (lower bound of the best M), "
        "not certified",
    )


# -- r and M against the rate rho' ---------------------------------------------------------------------

#: Default grid of rho'/rho of :func:`rate_curve` (M(rho') blows up as rho' -> rho).
RATE_RATIOS = tuple(float(s) for s in np.concatenate([np.linspace(0.01, 0.97, 49), [0.98, 0.99, 0.995]]))


@dataclass(frozen=True, eq=False)
class RateCurve:
    """The radius r and the constant M as functions of the decay rate rho' (why rho_used was chosen).

    Attributes
    ----------
    rates
        The rates rho' (increasing, in (0, rho]).
    M
        M(rho'): 1 where rho' <= -log_norm(A), else the sampled sup_t ||e^{At}|| e^{rho' t} of
        :class:`~hfo_analysis.certify.ExponentialSamples` (an estimate: a lower bound of the best
        M(rho'), which the certified grid bound follows within about 0.2 %); ``inf`` where the
        samples do not reach the peak.
    r
        The radius above Theorem 1 with M(rho'): M ||B|| d_U / rho' (2 - e^{-rho' tau_min} + q^{ell/2}),
        the objective :func:`~hfo_analysis.constants.choose_rate` minimises; no certificate of
        ||e^{At}|| <= M e^{-rho' t} gives a smaller r at rho'.
    r_proof
        The same with e^{-rho' tau_max} (the limit of the bound of Theorem 1).
    method
        How the curves were computed.
    """

    rates: NDArray[np.float64]
    M: NDArray[np.float64]
    r: NDArray[np.float64]
    r_proof: NDArray[np.float64]
    method: str


def rate_curve(A: NDArray[np.float64], constants: HFOConstants, ratios: ArrayLike | None = None) -> RateCurve:
    """r(rho') and M(rho') on a grid of rho'/rho, with the same samples and formula as :func:`choose_rate`
    (the curve of the report's rate figure).

    Parameters
    ----------
    A
        The system matrix the constants were computed for.
    constants
        :func:`~hfo_analysis.constants.compute_constants` of the problem (rho, ||B||, d_U, q, ell, timing).
    ratios
        Values of rho'/rho in (0, 1]; by default :data:`RATE_RATIOS` (plus 1 when A is not
        defective) plus the chosen ratio ``constants.choice.ratio``.
    """
    spectrum = constants.spectrum
    if ratios is None:
        extra = [constants.choice.ratio] + ([] if spectrum.defective else [1.0])
        ratios = np.union1d(RATE_RATIOS, extra)
    ratios = np.asarray(ratios, dtype=float)
    if ratios.ndim != 1 or ratios.size == 0 or np.any(ratios <= 0) or np.any(ratios > 1):
        raise ProblemError("ratios: expected a non-empty vector of values in (0, 1]")
    rates = np.sort(ratios) * spectrum.rho
    samples = exponential_samples(A, spectrum)
    M = np.array([_sampled_estimate(samples, rate, spectrum) for rate in rates])
    timing, factor = constants.timing, contraction_factor(constants.steps, constants.ell)
    scale = (constants.norm_B, constants.diameter.value)

    def radius(m: NDArray[np.float64], variant: str) -> NDArray[np.float64]:
        return radius_formula(m, *scale, rates, RADIUS_VARIANTS[variant].tau_of(timing), factor)

    return RateCurve(
        rates=rates,
        M=M,
        r=radius(M, "r"),
        r_proof=radius(M, "r_proof"),
        method=f"{rates.size} rates; M = the sampled peak of ExponentialSamples (not verified); r from radius_formula",
    )


def _sampled_estimate(samples: ExponentialSamples, rate: float, spectrum: SpectralInfo, cap: float = math.inf) -> float:
    """M(rho'): 1 where :func:`identity_certifies`, else the sampled peak (inf if not reached; a lower
    bound of it once above ``cap``, :meth:`~hfo_analysis.certify.ExponentialSamples.peak`)."""
    if identity_certifies(rate, spectrum.log_norm):
        return 1.0
    peak = samples.peak(rate, cap)
    return math.inf if peak is None else peak[0]


# -- certified ingredients and radii -----------------------------------------------------------------


def _diameter_upper(input_set: InputSet, diameter: Diameter) -> CertifiedBound:
    """A verified upper bound of d_U where the set allows it (box, ball, polytope)."""
    if isinstance(input_set, Box):
        exact = sum((Fraction(u) - Fraction(lo)) ** 2 for lo, u in zip(input_set.lower, input_set.upper, strict=True))
        return CertifiedBound(sqrt_upper(exact), True, "sqrt of the exact sum of squared box widths, rounded up (arb)")
    if isinstance(input_set, Ball):
        return CertifiedBound(2.0 * input_set.radius, True, "2 * radius (exact in floats)")
    if isinstance(input_set, Polytope) and (bracket := input_set.certified_diameter()).certified:
        return CertifiedBound(bracket.upper, True, bracket.method)
    return CertifiedBound(diameter.value, False, f"not verified: {diameter.method}")


@dataclass(frozen=True)
class _ExactStepBounds:
    q_upper: flint.fmpq
    contraction_upper: flint.fmpq
    method: str


def _step_bounds_exact(problem: FOProblem) -> _ExactStepBounds:
    """Rigorous upper bounds of q and of ||I - gamma Qu|| from exact rationals.

    H = -Psi A^{-1} B (exactly up to :data:`~hfo_analysis.certify.EXACT_STATES` states, else a
    float enclosure whose error enters L_up) and K = Qu + H^T Qy H are formed exactly; rational
    bounds mu_low <= lambda(Qu) <= Lambda_up and lambda_max(K) <= L_up are verified exactly; then
    q <= 1 - 2 gamma mu_low + gamma^2 L_up^2 and ||I - gamma Qu|| <= max(|1 - gamma mu_low|,
    |1 - gamma Lambda_up|) (|1 - gamma lambda| is convex in lambda).
    """
    plant, objective = problem.plant, problem.objective
    Qu, Qy = as_fmpq_mat(objective.Qu), as_fmpq_mat(objective.Qy)
    if plant.n <= EXACT_STATES:
        H = exact_dc_gain(plant.A, plant.B, plant.Psi)
        _, L_up = symmetric_eigenvalue_bounds(Qu + H.transpose() * Qy * H)
        how = "exact rational H"
    else:
        H_float, error = dc_gain_enclosure(plant.A, plant.B, plant.Psi)
        H = as_fmpq_mat(H_float)
        _, L_up = symmetric_eigenvalue_bounds(Qu + H.transpose() * Qy * H)
        _, Qy_up = symmetric_eigenvalue_bounds(Qy)
        H_up, e = as_fmpq(spectral_norm_upper(H_float).value), as_fmpq(error)
        L_up += Qy_up * e * (2 * H_up + e)  # ||H^T Qy H - H_hat^T Qy H_hat|| <= ||Qy|| e (2 ||H_hat|| + e)
        how = "H enclosed in floating point with rigorous error bounds (dc_gain_enclosure)"
    mu_low, Lambda_up = symmetric_eigenvalue_bounds(Qu)
    gamma = flint.fmpq(*Fraction(problem.algorithm.gamma).as_integer_ratio())
    q_up = lemma3_q(gamma, mu_low, L_up)
    contraction_up = max(abs(1 - gamma * mu_low), abs(1 - gamma * Lambda_up))
    return _ExactStepBounds(
        q_up,
        contraction_up,
        f"{how}, Qu + H^T Qy H and eigenvalue bounds verified by exact elimination",
    )


@dataclass(frozen=True)
class Radii:
    """The radii of Theorems 1 and 2 at the rate rho' actually used, with rigorous upper bounds.

    Attributes
    ----------
    r
        As defined above Theorem 1: M ||B|| d_U / rho' (2 - e^{-rho' tau_min} + q^{ell/2}).
    r_proof
        What the proof supports (the proof of Theorem 1): tau_max in place of tau_min. The bound
        (t1end) holds for the set A built with r_proof, not with r.
    r_global
        Theorem 2 (the proof of Theorem 2): e^{-2 rho' tau_max}.
    r_sound
        The proof's chain with the sound factor min(1, ||I - gamma Qu||)^ell in place of
        q^{ell/2}; it needs no hypothesis on q.
    r_any_input
        M ||B|| d_U / rho': ||x(t) - x_tilde|| <= M e^{-rho' t} ||x(0) - x_tilde|| + r_any_input
        for *every* input signal with values in U; all radii above exceed it.
    upper
        Rigorous upper bounds (arb, outward rounding) of each radius, by name.
    certified
        True iff every ingredient of ``upper`` (M, ||B||, d_U, q, the contraction factor) is
        verified, so that ``upper`` are certified bounds.
    method
        How the upper bounds were obtained, and what is not verified.
    """

    r: float
    r_proof: float
    r_global: float
    r_sound: float
    r_any_input: float
    upper: Mapping[str, float]
    certified: bool
    method: str


def _radii(
    problem: FOProblem,
    bound: ExponentialBound,
    norm_B: CertifiedBound,
    diameter: CertifiedBound,
    steps: StepSizeAnalysis,
    ell: int,
) -> Radii:
    """The radii at (rho_used, M) from the float ||B||, d_U, and their rigorous upper bounds.

    ``norm_B`` and ``diameter`` are the verified upper bounds used by the ball-arithmetic part.
    """
    M, rate = bound.M, bound.rate
    norm, width = float(np.linalg.norm(problem.plant.B, 2)), problem.input_set.diameter().value
    values = {
        name: float(
            radius_formula(
                M, norm, width, rate, v.tau_of(problem.timing), contraction_factor(steps, ell, v.contraction), math.exp
            )
        )
        for name, v in RADIUS_VARIANTS.items()
    }
    values["r_any_input"] = M * norm * width / rate
    upper, certified, method = _radii_upper(problem, bound, norm_B, diameter, steps, ell)
    return Radii(**values, upper=upper, certified=certified, method=method)


def _radii_upper(
    problem: FOProblem,
    bound: ExponentialBound,
    norm_B: CertifiedBound,
    diameter: CertifiedBound,
    steps: StepSizeAnalysis,
    ell: int,
) -> tuple[dict[str, float], bool, str]:
    """Evaluate every radius in ball arithmetic from verified upper bounds of its ingredients."""
    missing = [name for name, ok in (("M", bound.certified), ("d_U", diameter.certified)) if not ok]
    try:
        exact = _step_bounds_exact(problem)
        q_up, c_up = exact.q_upper, min(exact.contraction_upper, flint.fmpq(1))
    except CertificationError as error:
        missing.append(f"q ({error})")
        q_up = flint.fmpq(*Fraction(steps.q).as_integer_ratio())
        c_up = flint.fmpq(*Fraction(min(1.0, steps.contraction)).as_integer_ratio())
    with flint.ctx.workprec(ARB_PRECISION):
        arb = flint.arb
        M, B, D = arb(bound.M), arb(norm_B.value), arb(diameter.value)
        rate = arb(bound.rate)
        factors = {"paper": paper_factor(arb(q_up), ell, arb.sqrt), "sound": arb(c_up) ** ell}
        upper = {}
        for name, variant in RADIUS_VARIANTS.items():
            tau = arb(variant.tau_of(problem.timing))
            upper[name] = arb_upper(radius_formula(M, B, D, rate, tau, factors[variant.contraction], lambda x: x.exp()))
        upper["r_any_input"] = arb_upper(M * B * D / rate)
    certified = not missing and math.isfinite(bound.M)
    method = (
        "ball arithmetic (python-flint arb, outward rounding) on verified upper bounds of M, ||B|| "
        "(exact Gram-matrix test), d_U and q (exact rationals), at the certified rational rate"
    )
    if missing:
        method += "; NOT certified, unverified: " + ", ".join(missing)
    return upper, certified, method


# -- the whole set of constants --------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class HFOConstants:
    """Every constant of Theorems 1 and 2 for one problem (see :func:`compute_constants`)."""

    H: NDArray[np.float64]
    u_opt: NDArray[np.float64]
    x_opt: NDArray[np.float64]
    spectrum: SpectralInfo
    choice: RateChoice
    bound: ExponentialBound
    peak: SampledPeak
    steps: StepSizeAnalysis
    ell: int
    timing: Timing
    diameter: Diameter
    diameter_upper: CertifiedBound
    norm_B: float
    norm_B_upper: CertifiedBound
    radii: Radii
    gradient: Mapping[str, float]
    notes: tuple[str, ...]
    provenance: Mapping[str, Provenance] = field(default_factory=dict)

    @property
    def rho(self) -> float:
        """min |Re lambda(A)|, rho's definition (Theorem 1)."""
        return self.spectrum.rho

    @property
    def rho_used(self) -> float:
        """The decay rate the bound uses (the certificate's rate)."""
        return self.bound.rate

    @property
    def M(self) -> float:
        """M with ||e^{At}|| <= M e^{-rho_used t} (certified iff ``bound.certified``)."""
        return self.bound.M

    @property
    def theorem1_applies(self) -> bool:
        """The hypotheses of Theorem 1 hold: Assumption 1 (checked on construction), Assumption 2
        (ell >= 1) and 0 < q < 1. (q < 1 implies gamma < 2 mu_u / L^2 <= 2/(mu_u + L), so the
        theorem's step-size interval then holds too; the converse is false.)"""
        return self.ell >= 1 and self.steps.q_in_unit_interval

    def to_dict(self) -> dict[str, Any]:
        """The constants as the JSON object of ``hfo constants --json`` (the README's JSON contract)."""
        # a view, not a field walk: the contract is one flat object over the nested parts, keys renamed
        spectrum, steps, radii = self.spectrum, self.steps, self.radii
        data = {
            "H": self.H,
            "u_opt": self.u_opt,
            "x_opt": self.x_opt,
            "eigenvalues": spectrum.eigenvalues.astype(complex),
            "rho": spectrum.rho,
            "defective": spectrum.defective,
            "slow_eigenvalues": spectrum.slow_eigenvalues.astype(complex),
            "algebraic_multiplicity": spectrum.algebraic_multiplicity,
            "geometric_multiplicity": spectrum.geometric_multiplicity,
            "slow_eigenvalue_condition": spectrum.slow_condition,
            "eigenvector_condition": spectrum.eigenvector_condition,
            "strongly_nonnormal": spectrum.strongly_nonnormal,
            "log_norm": spectrum.log_norm,
            "rho_used": self.rho_used,
            "rate_ratio": self.rho_used / spectrum.rho,
            "M": self.M,
            "M_certified": self.bound.certified,
            "M_sampled": self.peak.value,
            "M_sampled_t": self.peak.t,
            "norm_B": self.norm_B,
            "L": steps.L,
            "mu_u": steps.mu_u,
            "lambda_max_Qu": steps.lambda_max_Qu,
            "gamma": steps.gamma,
            "q": steps.q,
            "q_in_unit_interval": steps.q_in_unit_interval,
            "sqrt_q": steps.sqrt_q,
            "contraction_factor": steps.contraction,
            "contraction_inequality": (
                "||Pi_U[z - gamma grad_u Phi(z, y_s)] - Pi_U[z' - gamma grad_u Phi(z', y_s)]|| <= "
                "||I - gamma Qu||_2 ||z - z'|| (y_s held between input changes; Pi_U non-expansive)"
            ),
            "gamma_max_paper": steps.gamma_max_paper,
            "gamma_max_q": steps.gamma_max_q,
            "gamma_max_contraction": steps.gamma_max_contraction,
            "gamma_in_paper_interval": steps.gamma_in_paper_interval,
            "ell": self.ell,
            "assumption2_holds": self.ell >= 1,
            "tau_comp": self.timing.tau_comp,
            "tau_min": self.timing.tau_min,
            "tau_max": self.timing.tau_max,
            "d_U": self.diameter.value,
            "d_U_exact": self.diameter.exact,
            "d_U_certified_upper": self.diameter_upper.value,
            "norm_B_certified_upper": self.norm_B_upper.value,
            "r": radii.r,
            "r_proof": radii.r_proof,
            "r_global": radii.r_global,
            "r_sound": radii.r_sound,
            "r_any_input": radii.r_any_input,
            "r_certified": radii.certified,
            "r_certified_upper": radii.upper["r"],
            "r_proof_certified_upper": radii.upper["r_proof"],
            "r_global_certified_upper": radii.upper["r_global"],
            "r_sound_certified_upper": radii.upper["r_sound"],
            "r_any_input_certified_upper": radii.upper["r_any_input"],
            "r_gradient": self.gradient,
            "theorem1_applies": self.theorem1_applies,
            "notes": self.notes,
            "provenance": self.provenance,
        }
        return to_json(data)


def _gradient(
    bound: ExponentialBound, norm_B: float, d_U: float, steps: StepSizeAnalysis, ell: int, tau: float
) -> dict[str, float]:
    """dr/d(input) from :func:`radius_function` at the reported values (M fixed for the rate)."""
    values = (bound.rate, bound.M, norm_B, d_U, steps.gamma, steps.mu_u, steps.L, ell, tau)
    _, gradient = radius_function()(*values)
    gradient = np.asarray(gradient, dtype=float).ravel()
    names = {"rate": "rho_used", "tau": "tau_min"}
    return {names.get(name, name): float(g) for name, g in zip(RADIUS_INPUTS, gradient, strict=True) if name != "ell"}


def _notes(
    spectrum: SpectralInfo, steps: StepSizeAnalysis, bound: ExponentialBound, radii: Radii, ell: int
) -> list[str]:
    """Sentences on the hypotheses that fail and on the paper's pitfalls met by this problem."""
    notes = []
    slow = spectrum.slow_eigenvalues[0]
    if spectrum.defective:
        notes.append(
            f"A is defective on its slowest real part (eigenvalue {slow.real:.6g}{slow.imag:+.3g}j, "
            f"algebraic multiplicity {spectrum.algebraic_multiplicity}, geometric "
            f"{spectrum.geometric_multiplicity}, eigenvalue condition {spectrum.slow_condition:.3g}): "
            f"no finite M satisfies ||e^(At)|| <= M e^(-rho t); rho' = {bound.rate:.6g} < rho = "
            f"{spectrum.rho:.6g} is used, chosen to minimise r"
        )
    elif spectrum.strongly_nonnormal:
        notes.append(
            f"A is strongly non-normal (eigenvector basis condition number "
            f"{spectrum.eigenvector_condition:.3g}): expect transient peaking and a large M"
        )
    if not steps.q_in_unit_interval:
        notes.append(
            f"q = {steps.q:.6g} is not in (0, 1): the hypothesis of Lemma 3 and Theorems 1-2 fails "
            f"(q < 1 iff gamma < 2 mu_u / L^2 = {steps.gamma_max_q:.6g}; gamma = {steps.gamma:.6g}"
            + (
                f" although gamma < 2/(mu_u + L) = {steps.gamma_max_paper:.6g} as the paper asks"
                if steps.gamma_in_paper_interval
                else ""
            )
            + "); r is reported from its formula but the theorem does not apply"
        )
    if steps.contraction < 1:
        notes.append(
            f"sound contraction factor ||I - gamma Qu|| = {steps.contraction:.6g} < 1 (y_s is held "
            f"between input changes), sqrt(q) = {steps.sqrt_q:.6g}: r_sound = {radii.r_sound:.6g}"
        )
    if ell == 0:
        notes.append("Assumption 2 fails: tau_comp > tau_min, so no ell >= 1 with ell tau_comp <= tau_min")
    notes.append(
        f"r uses e^(-rho' tau_min) as defined above Theorem 1; the proof (the proof of Theorem 1) "
        f"supports r_proof = {radii.r_proof:.6g} (e^(-rho' tau_max)) >= r = {radii.r:.6g}"
    )
    notes.append(
        f"every input signal in U gives ||x - x_tilde|| <= M e^(-rho' t) ||x(0) - x_tilde|| + "
        f"r_any_input with r_any_input = M ||B|| d_U / rho' = {radii.r_any_input:.6g} < r"
    )
    if not bound.certified:
        notes.append(f"M is NOT certified: {bound.method}")
    if not radii.certified:
        notes.append(f"r is NOT certified: {radii.method}")
    return notes


def compute_constants(problem: FOProblem) -> HFOConstants:
    """Compute every constant of Theorems 1 and 2 for ``problem``, with provenance.

    Raises
    ------
    ProblemError
        If A is not Hurwitz (Assumption 1 fails) or singular, or the work exceeds the limits
        in force (:mod:`hfo_analysis.budget`).
    """
    check_constants(problem)
    plant, objective = problem.plant, problem.objective
    spectrum = spectral_info(plant.A)
    H = plant.H
    optimum = problem.optimum
    steps = step_size_analysis(objective.Qu, objective.Qy, H, problem.algorithm.gamma)
    ell = timescale_ell(problem.timing)
    diameter = problem.input_set.diameter()
    norm_B = float(np.linalg.norm(plant.B, 2))
    factor = contraction_factor(steps, ell)
    samples = exponential_samples(plant.A, spectrum)
    choice = choose_rate(plant.A, spectrum, problem.timing.tau_min, factor, samples)
    bound, attempts = _certify_choice(plant.A, choice, samples, problem.timing.tau_min, factor)
    peak = sampled_peak_from(samples, bound)
    norm_B_upper = spectral_norm_upper(plant.B)
    diameter_upper = _diameter_upper(problem.input_set, diameter)
    radii = _radii(problem, bound, norm_B_upper, diameter_upper, steps, ell)
    notes = _notes(spectrum, steps, bound, radii, ell) + [f"certification retry after failure at {a}" for a in attempts]
    provenance = _provenance(
        spectrum, choice, bound, peak, diameter, radii, optimum.method, diameter_upper, norm_B_upper
    )
    return HFOConstants(
        H=H,
        u_opt=optimum.u,
        x_opt=optimum.x,
        spectrum=spectrum,
        choice=choice,
        bound=bound,
        peak=peak,
        steps=steps,
        ell=ell,
        timing=problem.timing,
        diameter=diameter,
        diameter_upper=diameter_upper,
        norm_B=norm_B,
        norm_B_upper=norm_B_upper,
        radii=radii,
        gradient=_gradient(bound, norm_B, diameter.value, steps, ell, problem.timing.tau_min),
        notes=tuple(notes),
        provenance=provenance,
    )


def _provenance(
    spectrum: SpectralInfo,
    choice: RateChoice,
    bound: ExponentialBound,
    peak: SampledPeak,
    diameter: Diameter,
    radii: Radii,
    optimum_method: str,
    diameter_upper: CertifiedBound,
    norm_B_upper: CertifiedBound,
) -> dict[str, Provenance]:
    """Every number's :data:`~hfo_analysis.provenance.CONSTANTS_PROVENANCE` text, then how this
    problem's value was obtained, and whether it is certified."""
    names = tuple(radii.upper)
    floating = ("H", "x_opt", "eigenvector_condition", "slow_eigenvalue_condition", "log_norm", "norm_B", "L", "mu_u")
    details = {
        **dict.fromkeys((*floating, "lambda_max_Qu", "q", "contraction_factor"), (FLOATING_POINT, False)),
        "u_opt": (optimum_method, False),
        **dict.fromkeys(
            ("eigenvalues", "rho", "defective", "slow_eigenvalues", "algebraic_multiplicity", "geometric_multiplicity"),
            (spectrum.method, False),
        ),
        "rho_used": (f"{choice.method}; the certificate's rate ({bound.method})", bound.certified),
        "M": (bound.method, bound.certified),
        "M_sampled": (peak.method, False),
        "ell": (f"relative tolerance {SIMULTANEITY_TOLERANCE:g} of tau_comp (the simulator's)", False),
        "d_U": (diameter.method + (" (exact)" if diameter.exact else " (upper bound)"), False),
        "d_U_certified_upper": (diameter_upper.method, diameter_upper.certified),
        "norm_B_certified_upper": (norm_B_upper.method, norm_B_upper.certified),
        **dict.fromkeys(("gamma", "tau_comp", "tau_min", "tau_max"), ("exact (the problem file)", True)),
        **dict.fromkeys(names, (f"its rigorous upper bound is the matching *_certified_upper ({radii.method})", False)),
        **dict.fromkeys((f"{name}_certified_upper" for name in names), (radii.method, radii.certified)),
    }
    provenance = {}
    for key, how in CONSTANTS_PROVENANCE.items():
        detail, certified = details.get(key, ("", False))
        provenance[key] = Provenance(f"{how}; {detail}" if detail else how, certified)
    return provenance


# -- the right-hand sides of the bounds as functions of t ------------------------------------------


def _bound_rhs(
    constants: HFOConstants,
    t: ArrayLike,
    distance0: float,
    tau_last: float,
    contraction: Contraction,
    corrected: bool,
) -> NDArray[np.float64]:
    t = np.asarray(t, dtype=float)
    M, rho, f = constants.M, constants.rho_used, contraction_factor(constants.steps, constants.ell, contraction)
    K = constants.norm_B * constants.diameter.value / rho
    decay = np.exp(-rho * t)
    settling = np.exp(rho * (constants.timing.tau_min - t))
    if corrected:
        settling = np.minimum(1.0, settling)
    value = (
        M * decay * distance0 + (M**2 * K * (2 - math.exp(-rho * tau_last) + f) - M * K) * decay - M * K * f * settling
    )
    return np.maximum(0.0, value) if corrected else value


def theorem1_constant(constants: HFOConstants, *, contraction: Contraction = "paper") -> float:
    """The constant term of Theorem 1's inequality at t = 0 (the paper's form):
    M^2 K (2 - e^{-rho tau_max} + q^{ell/2}) - M K (1 + q^{ell/2} e^{rho tau_min}), K = ||B|| d_U / rho.

    When it is negative the paper's inequality is false at t = 0 for every solution that starts in
    the set A (it promises ||phi(0, 0)||_A <= M ||phi(0, 0)||_A + this < ||phi(0, 0)||_A when
    ||phi(0, 0)||_A < -this / (M - 1)).
    """
    return float(theorem1_bound(constants, 0.0, 0.0, contraction=contraction))


def theorem1_bound(
    constants: HFOConstants,
    t: ArrayLike,
    distance0: float,
    *,
    contraction: Contraction = "paper",
    corrected: bool = False,
) -> NDArray[np.float64]:
    """Right-hand side of Theorem 1, the inequality of Theorem 1 = (t1end), at times ``t``.

    M e^{-rho t} d0 + M^2 ||B|| d_U/rho (2 - e^{-rho tau_max} + q^{ell/2}) e^{-rho t}
    - M ||B|| d_U/rho (1 + q^{ell/2} e^{rho tau_min}) e^{-rho t}, with rho = rho_used.

    It bounds ||phi(t, j)||_A = max(0, ||x(t, j) - x_tilde|| - r_A) where the radius of the set A
    is ``constants.radii.r_proof``: with the paper's r (tau_min) the proof's bound in terms of the set A leaves the
    positive constant M ||B|| d_U/rho (e^{-rho tau_min} - e^{-rho tau_max}) that (t1end) drops.
    Valid only when the theorem applies (``constants.theorem1_applies``); with
    ``contraction="sound"`` q^{ell/2} is replaced by min(1, ||I - gamma Qu||)^ell.

    The paper's form is false as stated (see :func:`theorem1_constant`): the proof's bound on
    ||x - x_tilde|| has the settling term after the first input change as q^{ell/2}
    [1 - e^{rho tau_min} e^{-rho t}], negative for t < tau_min, where the term is an integral over
    an empty interval (zero); and the step to ||phi||_A drops the max(0, .) of
    ||phi||_A <= max(0, ||x - x_tilde|| - r) although what it bounds can be negative.
    ``corrected=True`` returns the inequality the proof supports,

    max(0, M e^{-rho t} d0 + (M r_proof - M ||B|| d_U/rho) e^{-rho t}
    - M ||B|| d_U q^{ell/2}/rho min(1, e^{rho (tau_min - t)})),

    equal to the paper's where that is non-negative and t >= tau_min, and never below
    ||phi(0, 0)||_A at t = 0.

    Parameters
    ----------
    constants
        From :func:`compute_constants`.
    t
        Ordinary times (array).
    distance0
        ||phi(0, 0)||_A.
    """
    tau_last = RADIUS_VARIANTS["r_proof"].tau_of(constants.timing)
    return _bound_rhs(constants, t, distance0, tau_last, contraction, corrected)


def theorem2_bound(
    constants: HFOConstants,
    t: ArrayLike,
    distance0: float,
    *,
    contraction: Contraction = "paper",
    corrected: bool = False,
) -> NDArray[np.float64]:
    """Right-hand side of Theorem 2 ("GCHC"): as :func:`theorem1_bound` with e^{-2 rho tau_max}.

    The set A has radius ``constants.radii.r_global``; valid from every initial condition.
    """
    tau_last = RADIUS_VARIANTS["r_global"].tau_of(constants.timing)
    return _bound_rhs(constants, t, distance0, tau_last, contraction, corrected)


def state_error_bound(
    constants: HFOConstants,
    t: ArrayLike,
    error0: float,
    *,
    theorem: Literal[1, 2] = 1,
    contraction: Contraction = "paper",
) -> NDArray[np.float64]:
    """Bound on ||x(t, j) - x_tilde|| of the proof of Theorem 1 (theorem=1) or of Theorem 2 (theorem=2).

    M e^{-rho t} e0 + M ||B|| d_U/rho [1 - e^{-rho t}] + M ||B|| d_U q^{ell/2}/rho
    max(0, 1 - e^{rho tau_min} e^{-rho t}) + M ||B|| d_U/rho [1 - e^{-rho tau_max}] (tau_max doubled
    for Theorem 2). The max(0, .) is the integral over [t_1, t] being empty for t < t_1 (the
    first input change, t_1 >= tau_min). Directly comparable with a simulated ||x - x_tilde||;
    it tends to r_proof (r_global).
    """
    t = np.asarray(t, dtype=float)
    M, rho, f = constants.M, constants.rho_used, contraction_factor(constants.steps, constants.ell, contraction)
    K = M * constants.norm_B * constants.diameter.value / rho
    tau_last = RADIUS_VARIANTS["r_proof" if theorem == 1 else "r_global"].tau_of(constants.timing)
    decay = np.exp(-rho * t)
    settling = np.maximum(0.0, 1 - math.exp(rho * constants.timing.tau_min) * decay)
    return M * decay * error0 + K * (1 - decay) + K * f * settling + K * (1 - math.exp(-rho * tau_last))
