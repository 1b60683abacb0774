"""Stability margins of A: how far A + A_hat stays Hurwitz (Assumption 1).

* :func:`complex_stability_radius`: min over omega of sigma_min(A - i omega I), the smallest complex
  perturbation (spectral norm) that moves an eigenvalue onto the imaginary axis. Computed by the
  Boyd-Balakrishnan level-set iteration on the Hamiltonian [[A, -g I], [g I, -A^T]] (its
  imaginary eigenvalues i omega are the frequencies where a singular value of A - i omega I equals
  g) and refined by a bounded local minimisation over omega.
* :func:`directional_margin`: mu* = the smallest mu >= 0 with A + mu E not Hurwitz. A crossing of
  the imaginary axis means two eigenvalues with lambda_i + lambda_j = 0, i.e. the Kronecker sum
  (A + mu E) (+) (A + mu E) is singular: mu* is among the real positive eigenvalues of the pencil
  (A (+) A, -(E (+) E)) (this includes the real crossing det(A + mu E) = 0, generalised eigenvalues
  of (A, -E)); each candidate is confirmed on the spectrum of A + mu E and the result is checked
  against bisection on the spectral abscissa. Section VI: E = J gives mu* = 0.3 by the matrix
  determinant lemma (1 + mu 1^T A^-1 1 = 0). Where the pencil (n^2 states) is beyond the limits
  (:mod:`~hfo_analysis.budget`, from 32 states by default), mu* is the first sign change of the spectral
  abscissa on a geometric grid above r_C(A) / ||E||_2 (below it A + mu E is Hurwitz by the complex
  stability radius), refined by bisection: an estimate.

The worst-case perturbations themselves are in :mod:`hfo_analysis.worstcase`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar

from .budget import LimitError, check_dense
from .errors import ProblemError
from .lti import is_hurwitz, spectral_abscissa
from .validation import as_matrix

__all__ = [
    "StabilityRadius",
    "DirectionalMargin",
    "complex_stability_radius",
    "directional_margin",
    "direction_matrix",
]


# -- complex stability radius -----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StabilityRadius:
    """Complex stability radius r_C(A) = min_omega sigma_min(A - i omega I) (0 if A is not Hurwitz)."""

    value: float
    omega: float
    method: str


def _sigma_min(A: NDArray[np.float64], omega: float) -> float:
    return float(np.linalg.svd(A - 1j * omega * np.eye(A.shape[0]), compute_uv=False)[-1])


def _imaginary_frequencies(A: NDArray[np.float64], level: float) -> NDArray[np.float64]:
    """Non-negative omega with i omega an eigenvalue of the Hamiltonian [[A, -level I], [level I, -A^T]]."""
    n = A.shape[0]
    hamiltonian = np.block([[A, -level * np.eye(n)], [level * np.eye(n), -A.T]])
    eigenvalues = np.linalg.eigvals(hamiltonian)
    scale = max(1.0, float(np.linalg.norm(hamiltonian, 2)))
    on_axis = eigenvalues[np.abs(eigenvalues.real) <= 1e-8 * scale]
    return np.unique(np.round(np.abs(on_axis.imag), 14))


def complex_stability_radius(A: NDArray[np.float64], tol: float = 1e-10) -> StabilityRadius:
    """The complex stability radius of A (Assumption 1 margin, spectral norm).

    Boyd-Balakrishnan: start from the level g = min sigma_min at omega = 0 and |Im lambda(A)|;
    the Hamiltonian at level (1 - 2 tol) g has imaginary eigenvalues i omega_k bounding the
    intervals where sigma_min < g; the next level is the minimum at their midpoints. Stops when
    no such interval remains, then polishes omega by a bounded scalar minimisation.

    Examples
    --------
    >>> complex_stability_radius(np.diag([-1.0, -2.0])).value  # doctest: +ELLIPSIS
    1.0...
    """
    A = as_matrix(A, "A", square=True)
    eigenvalues = np.linalg.eigvals(A)
    hurwitz = is_hurwitz(A, eigenvalues)
    if not hurwitz.holds:
        return StabilityRadius(0.0, abs(hurwitz.slowest.imag), "A is not Hurwitz: radius 0")
    candidates = np.unique(np.concatenate([[0.0], np.abs(eigenvalues.imag)]))
    values = [_sigma_min(A, w) for w in candidates]
    best = int(np.argmin(values))
    level, omega = values[best], float(candidates[best])
    for _ in range(100):
        frequencies = _imaginary_frequencies(A, level * (1 - 2 * tol))
        if frequencies.size < 2:
            break
        mids = np.concatenate([[0.0], 0.5 * (frequencies[:-1] + frequencies[1:])])
        trial = [_sigma_min(A, w) for w in mids]
        k = int(np.argmin(trial))
        if trial[k] >= level * (1 - tol):
            break
        level, omega = trial[k], float(mids[k])
    width = max(1e-3, 1e-2 * max(1.0, abs(omega)))
    polish = minimize_scalar(
        lambda w: _sigma_min(A, w),
        bounds=(max(0.0, omega - width), omega + width),
        method="bounded",
        options={"xatol": 1e-12},
    )
    if polish.fun < level:
        level, omega = float(polish.fun), float(polish.x)
    return StabilityRadius(
        float(level), omega, "Boyd-Balakrishnan level-set iteration (Hamiltonian eigenvalues) + bounded local polish"
    )


@dataclass(frozen=True)
class DirectionalMargin:
    """mu* = min{mu >= 0 : A + mu E not Hurwitz} for a direction E, and how it was found.

    Attributes
    ----------
    mu_star
        The margin (``inf`` if A + mu E is Hurwitz for every mu >= 0).
    crossing
        ``"real"`` (eigenvalue 0: det(A + mu E) = 0), ``"complex"`` (pair +- i omega) or ``"none"``.
    omega
        Frequency of the crossing eigenvalue.
    structured_radius
        mu* ||E||_2: the real structured stability radius along E.
    mu_bisection
        mu* from the independent bisection on the spectral abscissa (``None`` if not bracketed).
    estimate
        Whether mu* comes from the scan alone (the Kronecker pencil beyond the limits).
    """

    mu_star: float
    crossing: str
    omega: float
    structured_radius: float
    norm_E: float
    mu_bisection: float | None
    method: str
    estimate: bool = False


def direction_matrix(spec: str | NDArray[np.float64], n: int) -> NDArray[np.float64]:
    """The direction E: ``"ones"`` (all-ones J of Section VI) or an n x n matrix (validated)."""
    if isinstance(spec, str):
        if spec != "ones":
            raise ProblemError(f'direction: expected "ones" or an {n} x {n} matrix, found {spec!r}')
        return np.ones((n, n))
    return as_matrix(spec, "direction", rows=n, cols=n)


def _crossing_candidates(A: NDArray[np.float64], E: NDArray[np.float64]) -> NDArray[np.float64]:
    """Real positive mu with (A + mu E) (+) (A + mu E) singular: eigenvalues of (A (+) A, -(E (+) E))."""
    n = A.shape[0]
    check_dense(n * n, "margin: the Kronecker sums A (+) A, E (+) E of the crossing test", copies=6)
    eye = np.eye(n)
    kron_A = np.kron(A, eye) + np.kron(eye, A)
    kron_E = np.kron(E, eye) + np.kron(eye, E)
    with np.errstate(all="ignore"):
        mus = scipy.linalg.eigvals(kron_A, -kron_E)
    mus = mus[np.isfinite(mus)]
    real = mus[np.abs(mus.imag) <= 1e-7 * np.maximum(1.0, np.abs(mus))].real
    return np.unique(np.concatenate([real[real > 0], _real_crossings(A, E)]))


def _real_crossings(A: NDArray[np.float64], E: NDArray[np.float64]) -> NDArray[np.float64]:
    """Real positive mu with det(A + mu E) = 0 (an eigenvalue at 0): generalised eigenvalues of (A, -E)."""
    with np.errstate(all="ignore"):
        direct = scipy.linalg.eigvals(A, -E)
    direct = direct[np.isfinite(direct)]
    direct = direct[np.abs(direct.imag) <= 1e-7 * np.maximum(1.0, np.abs(direct))].real
    return direct[direct > 0]


#: Points of the scan of the spectral abscissa that checks (and, beyond the pencil's limits, finds) mu*.
SCAN_POINTS = 401

#: The scan reaches mu ||E||_2 = SCAN_REACH max(1, ||A||_2) when no crossing bounds it.
SCAN_REACH = 10.0


def _first_crossing(A: NDArray[np.float64], E: NDArray[np.float64], grid: NDArray[np.float64]) -> float | None:
    """The first mu of the increasing ``grid`` (A + grid[0] E Hurwitz) where the spectral abscissa of A + mu E
    reaches 0, refined by bisection between its grid neighbours; None if it stays negative."""
    index = next((i for i, mu in enumerate(grid) if spectral_abscissa(A + mu * E) >= 0), None)
    if index is None or index == 0:
        return None
    lo, hi = grid[index - 1], grid[index]
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if spectral_abscissa(A + mid * E) < 0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * max(1.0, hi):
            break
    return float(0.5 * (lo + hi))


def _crossing_kind(A: NDArray[np.float64], E: NDArray[np.float64], mu: float, scale: float) -> tuple[str, float]:
    """("real" or "complex", omega) of the rightmost eigenvalue of A + mu E."""
    eigenvalues = np.linalg.eigvals(A + mu * E)
    omega = float(abs(eigenvalues[int(np.argmax(eigenvalues.real))].imag))
    return ("real", 0.0) if omega <= 1e-6 * scale else ("complex", omega)


def _scanned_margin(
    A: NDArray[np.float64], E: NDArray[np.float64], norm_E: float, scale: float, radius: StabilityRadius, why: str
) -> DirectionalMargin:
    """mu* without the Kronecker pencil (``why``: the limit it exceeds): A + mu E is Hurwitz for mu ||E||_2 below
    the complex stability radius r_C(A); above it, the first sign change of the spectral abscissa on
    :data:`SCAN_POINTS` geometric points up to SCAN_REACH max(1, ||A||) / ||E||, then bisection (an estimate:
    a crossing that returns within one grid step would be missed), or the first real crossing det(A + mu E) = 0
    (:func:`_real_crossings`, O(n^3)) if that comes first."""
    low, upper = radius.value / norm_E, SCAN_REACH * scale / norm_E
    grid = np.concatenate([[0.0], np.geomspace(min(low, upper), upper, SCAN_POINTS)])
    scanned = _first_crossing(A, E, grid)
    real = _real_crossings(A, E)
    mu = min([float(value) for value in (scanned, *real) if value is not None], default=None)
    where = (
        f"A + mu E is Hurwitz for mu < r_C(A) / ||E||_2 = {low:.6g} (complex stability radius, floating point); "
        f"first sign change of the spectral abscissa on {SCAN_POINTS} geometric points of [{low:.3g}, {upper:.3g}], "
        f"then bisection, and the real crossings det(A + mu E) = 0 (eig(A, -E)): an estimate ({why})"
    )
    if mu is None:
        method = f"no crossing found up to mu = {upper:.3g}, not proven beyond: {where}"
        return DirectionalMargin(np.inf, "none", 0.0, np.inf, norm_E, None, method, True)
    crossing, omega = _crossing_kind(A, E, mu, scale)
    return DirectionalMargin(mu, crossing, omega, mu * norm_E, norm_E, scanned, where, True)


def directional_margin(
    A: NDArray[np.float64], E: NDArray[np.float64], radius: StabilityRadius | None = None
) -> DirectionalMargin:
    """mu* for A + mu E (see the module notes); A must be Hurwitz. ``radius``, :func:`complex_stability_radius`
    of A when the caller has it, is used where the Kronecker pencil is beyond the limits.

    Examples
    --------
    Section VI: A = 3(N - I) (N the shift), E = J; 1^T A^-1 1 = -10/3, so mu* = 0.3.
    """
    A = as_matrix(A, "A", square=True)
    E = direction_matrix(E, A.shape[0])
    if not is_hurwitz(A).holds:
        raise ProblemError("A: expected a Hurwitz matrix for a stability margin (Assumption 1 fails already)")
    norm_E = float(np.linalg.norm(E, 2))
    scale = max(1.0, float(np.linalg.norm(A, 2)))
    try:
        candidates = _crossing_candidates(A, E)
    except LimitError:
        why = (
            f"the Kronecker-sum pencil of n^2 = {A.shape[0] ** 2} states is beyond the limits: --max-states and "
            "--max-memory lift them"
        )
        return _scanned_margin(A, E, norm_E, scale, radius or complex_stability_radius(A), why)
    mu_star, crossing, omega = np.inf, "none", 0.0
    for mu in candidates:
        eigenvalues = np.linalg.eigvals(A + mu * E)
        on_axis = eigenvalues[np.abs(eigenvalues.real) <= 1e-6 * scale * max(1.0, mu * norm_E)]
        if on_axis.size:
            mu_star = float(mu)
            w = float(np.max(np.abs(on_axis.imag)))
            crossing = "real" if w <= 1e-6 * scale else "complex"
            omega = 0.0 if crossing == "real" else w
            break
    method = "Kronecker-sum pencil (A(+)A, -(E(+)E)) and det(A + mu E) = 0 via eig(A, -E), confirmed on eig(A + mu E)"
    upper = 2 * mu_star if np.isfinite(mu_star) else SCAN_REACH * scale / max(norm_E, 1e-300)
    mu_bisection = _first_crossing(A, E, np.linspace(0.0, upper, SCAN_POINTS))
    if mu_bisection is not None and mu_bisection < mu_star * (1 - 1e-6):
        mu_star, method = mu_bisection, "bisection on the spectral abscissa (pencil candidates missed the crossing)"
        crossing, omega = _crossing_kind(A, E, mu_star, scale)
    return DirectionalMargin(mu_star, crossing, omega, mu_star * norm_E, norm_E, mu_bisection, method)
