"""Lyapunov certificates and their rigorous verification (exact rationals and ball arithmetic).

A number the toolkit calls *certified* has passed one of these checks: the floating-point data are
converted to rationals **exactly** (every binary float is a rational), the certificate (e.g. a
Lyapunov matrix P) is rounded to rationals, and the matrix inequalities are decided exactly by a
rational LDL^T factorisation: a symmetric matrix is positive definite iff every pivot is positive.
Square roots and exponentials of the verified rationals are bounded with python-flint's ball
arithmetic (``arb``) and rounded outward to floats.

The main certificate is the exponential bound of eq. (expNorm), ||e^{At}|| <= M e^{-rho' t}
(Theorem 1 and its proof, eq. (t1bound1)). It comes from a Lyapunov matrix P with

    A^T P + P A + 2 rho' P <= 0,    s I <= P <= kappa I,

because then d/dt x^T P x <= -2 rho' x^T P x along x' = A x, hence
s ||x(t)||^2 <= x(t)^T P x(t) <= e^{-2 rho' t} x(0)^T P x(0) <= kappa e^{-2 rho' t} ||x(0)||^2 and
M = sqrt(kappa / s). :class:`LyapunovSDP` finds P (cvxpy + Clarabel, rho' a DPP parameter),
:func:`verify_lyapunov_certificate` decides the three inequalities exactly and
:func:`certify_exponential_bound` combines both, with small safety margins and fall-backs.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from fractions import Fraction

import cvxpy as cp
import flint
import numpy as np
from numpy.typing import NDArray

from .errors import CertificationError

__all__ = [
    "as_fmpq",
    "as_fmpq_mat",
    "identity_fmpq_mat",
    "rounded_fmpq_mat",
    "is_positive_definite_exact",
    "is_positive_semidefinite_exact",
    "fmpq_to_float",
    "float_up",
    "float_down",
    "arb_upper",
    "sqrt_upper",
    "exact_dc_gain",
    "symmetric_eigenvalue_bounds",
    "spectral_norm_upper",
    "CertifiedBound",
    "LyapunovSolution",
    "LyapunovSDP",
    "LyapunovCheck",
    "ExponentialBound",
    "verify_lyapunov_certificate",
    "certify_exponential_bound",
]

#: Working precision (bits) of the ball arithmetic used for outward-rounded bounds.
ARB_PRECISION = 128

#: Relative rate reductions rho'' = rho' (1 - delta) tried when the exact LMI check fails.
RATE_BACKOFFS = (0.0, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3)

#: Relative margins tried for the eigenvalue bounds s <= lambda_min(P), kappa >= lambda_max(P).
EIGENVALUE_MARGINS = (0.0, 1e-14, 1e-12, 1e-9, 1e-6, 1e-3)

#: Largest relative rate reduction accepted for the trivial certificate P = I (M = 1).
IDENTITY_BACKOFF = 1e-9

#: Bits kept when a floating-point certificate is rounded to a dyadic grid before verification.
CERTIFICATE_BITS = 40


# -- exact rational primitives ---------------------------------------------------------------------


def as_fmpq(value: float | Fraction | flint.fmpq | int) -> flint.fmpq:
    """``value`` as an exact rational (a binary float is converted without rounding)."""
    if isinstance(value, flint.fmpq):
        return value
    fraction = Fraction(value) if isinstance(value, Fraction | int) else Fraction(float(value))
    return flint.fmpq(fraction.numerator, fraction.denominator)


def as_fmpq_mat(matrix: NDArray[np.float64]) -> flint.fmpq_mat:
    """The float matrix as an exact rational matrix (no rounding: binary floats are rationals)."""
    matrix = np.atleast_2d(np.asarray(matrix, dtype=float))
    return flint.fmpq_mat([[as_fmpq(v) for v in row] for row in matrix])


def rounded_fmpq_mat(matrix: NDArray[np.float64], bits: int = 40) -> flint.fmpq_mat:
    """The matrix rounded to rationals with denominator 2**bits (keeps exact arithmetic cheap)."""
    matrix = np.atleast_2d(np.asarray(matrix, dtype=float))
    scale = 2**bits
    return flint.fmpq_mat([[flint.fmpq(int(round(v * scale)), scale) for v in row] for row in matrix])


def is_positive_definite_exact(matrix: flint.fmpq_mat) -> bool:
    """Decide exactly whether a rational matrix is symmetric positive definite.

    A symmetric matrix is positive definite iff it is positive semidefinite and non-singular;
    both are decided exactly (:func:`is_positive_semidefinite_exact`, the exact determinant).
    """
    return is_positive_semidefinite_exact(matrix) and matrix.det() != 0


def is_positive_semidefinite_exact(matrix: flint.fmpq_mat) -> bool:
    """Decide exactly whether a rational matrix is symmetric positive semidefinite.

    Symmetric elimination with diagonal pivoting: a symmetric S is PSD iff no diagonal entry is
    negative and, for a positive pivot S_kk, the Schur complement of S_kk is PSD; if every
    remaining diagonal entry is zero, S is PSD iff the remaining block is zero.
    """
    n = matrix.nrows()
    if matrix.ncols() != n:
        return False
    rows = [[matrix[i, k] for k in range(n)] for i in range(n)]
    if any(rows[i][k] != rows[k][i] for i in range(n) for k in range(i + 1, n)):
        return False
    remaining = list(range(n))
    while remaining:
        if any(rows[i][i] < 0 for i in remaining):
            return False
        pivots = [i for i in remaining if rows[i][i] > 0]
        if not pivots:
            return all(rows[i][k] == 0 for i in remaining for k in remaining)
        k = pivots[0]
        remaining.remove(k)
        pivot, pivot_row = rows[k][k], rows[k]
        for i in remaining:
            factor = rows[i][k] / pivot
            if factor == 0:
                continue
            row = rows[i]
            for col in remaining:
                row[col] -= factor * pivot_row[col]
    return True


def fmpq_to_float(value: flint.fmpq) -> float:
    """Nearest float to a rational (for display; not an outward rounding)."""
    return float(Fraction(int(value.p), int(value.q)))


def _fraction(value: flint.fmpq | Fraction | float | int) -> Fraction:
    if isinstance(value, flint.fmpq):
        return Fraction(int(value.p), int(value.q))
    return Fraction(value)


def float_up(value: flint.fmpq | Fraction | float | int) -> float:
    """The smallest float >= the rational ``value`` (outward rounding upwards)."""
    exact = _fraction(value)
    nearest = float(exact)
    return nearest if Fraction(nearest) >= exact else math.nextafter(nearest, math.inf)


def float_down(value: flint.fmpq | Fraction | float | int) -> float:
    """The largest float <= the rational ``value`` (outward rounding downwards)."""
    exact = _fraction(value)
    nearest = float(exact)
    return nearest if Fraction(nearest) <= exact else math.nextafter(nearest, -math.inf)


def arb_upper(value: flint.arb) -> float:
    """A float >= every point of the ball ``value`` (``inf`` for a non-finite ball)."""
    if not value.is_finite():
        return math.inf
    mantissa, exponent = value.upper().man_exp()
    return float_up(Fraction(int(mantissa)) * Fraction(2) ** int(exponent))


def sqrt_upper(value: flint.fmpq | Fraction | float) -> float:
    """A float >= sqrt(value) for a non-negative rational, by ball arithmetic."""
    exact = _fraction(value)
    if exact < 0:
        raise CertificationError(f"sqrt_upper: negative argument {float(exact):g}")
    with flint.ctx.workprec(ARB_PRECISION):
        return arb_upper(flint.arb(flint.fmpq(exact.numerator, exact.denominator)).sqrt())


def identity_fmpq_mat(n: int) -> flint.fmpq_mat:
    """The n x n identity as a rational matrix."""
    return flint.fmpq_mat([[1 if i == k else 0 for k in range(n)] for i in range(n)])


def exact_dc_gain(A: NDArray[np.float64], B: NDArray[np.float64], Psi: NDArray[np.float64]) -> flint.fmpq_mat:
    """H = -Psi A^{-1} B (Section II-B) in exact rational arithmetic from the float data.

    Raises
    ------
    CertificationError
        If A is exactly singular.
    """
    A_q = as_fmpq_mat(A)
    if A_q.det() == 0:
        raise CertificationError("exact H: A is singular")
    return -(as_fmpq_mat(Psi) * A_q.solve(as_fmpq_mat(B)))


def symmetric_eigenvalue_bounds(matrix: flint.fmpq_mat) -> tuple[flint.fmpq, flint.fmpq]:
    """Rationals (low, high) with low I <= S <= high I, verified exactly, for a symmetric S.

    The float eigenvalues of S give first guesses; each is widened by the relative margins
    :data:`EIGENVALUE_MARGINS` until the exact checks S - low I >= 0 and high I - S >= 0 pass.

    Raises
    ------
    CertificationError
        If S is not symmetric or no margin is verified.
    """
    n = matrix.nrows()
    floats = np.array([[fmpq_to_float(matrix[i, k]) for k in range(n)] for i in range(n)])
    if not np.array_equal(floats, floats.T):
        raise CertificationError("eigenvalue bounds: the matrix is not symmetric")
    eigenvalues = np.linalg.eigvalsh(floats)
    scale = max(float(np.max(np.abs(eigenvalues))), np.finfo(float).tiny)
    eye = identity_fmpq_mat(n)
    low = high = None
    for margin in EIGENVALUE_MARGINS:
        if low is None:
            candidate = as_fmpq(eigenvalues[0] - margin * scale)
            if is_positive_semidefinite_exact(matrix - eye * candidate):
                low = candidate
        if high is None:
            candidate = as_fmpq(eigenvalues[-1] + margin * scale)
            if is_positive_semidefinite_exact(eye * candidate - matrix):
                high = candidate
    if low is None or high is None:
        raise CertificationError("eigenvalue bounds: no verified bound within the margins tried")
    return low, high


@dataclass(frozen=True)
class CertifiedBound:
    """A number and how it was obtained.

    Attributes
    ----------
    value
        The number; a rigorous upper bound of the quantity when ``certified`` is true.
    certified
        True when ``value`` was verified by exact or ball arithmetic.
    method
        One sentence saying how ``value`` was obtained.
    """

    value: float
    certified: bool
    method: str


def spectral_norm_upper(matrix: NDArray[np.float64]) -> CertifiedBound:
    """A verified upper bound of the spectral norm ||B||_2 (used in r, Theorem 1).

    ||B||_2^2 = lambda_max(B^T B); the bound b passes the exact test b^2 I - G >= 0 with G the
    smaller of the Gram matrices B^T B, B B^T, computed exactly in rationals.
    """
    matrix = np.atleast_2d(np.asarray(matrix, dtype=float))
    B_q = as_fmpq_mat(matrix)
    gram = B_q.transpose() * B_q if matrix.shape[1] <= matrix.shape[0] else B_q * B_q.transpose()
    _, high = symmetric_eigenvalue_bounds(gram)
    return CertifiedBound(
        sqrt_upper(high),
        True,
        "sqrt of an exactly verified bound b^2 I >= Gram matrix of B (rationals), rounded up (arb)",
    )


# -- the Lyapunov SDP ------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class LyapunovSolution:
    """A floating-point solution of the Lyapunov SDP of :class:`LyapunovSDP` at one rate.

    Attributes
    ----------
    rate
        The decay rate rho' of the LMI A^T P + P A + 2 rho' P <= 0.
    P
        The Lyapunov matrix (symmetric, P >= I up to solver tolerance); ``None`` if not solved.
    kappa
        The minimised bound P <= kappa I (``inf`` if not solved); sqrt(kappa) estimates M(rho').
    status
        The cvxpy status, or ``"solver_error"``.
    """

    rate: float
    P: NDArray[np.float64] | None
    kappa: float
    status: str

    @property
    def solved(self) -> bool:
        """Whether the solver returned a usable P."""
        return self.P is not None and math.isfinite(self.kappa)


class LyapunovSDP:
    """min kappa s.t. A^T P + P A + 2 rho' P <= 0, I <= P <= kappa I, compiled once for A.

    The rate rho' is a cvxpy ``Parameter``; rho' P is a parameter times a variable, which DPP
    allows, so cvxpy canonicalises the problem once and each :meth:`solve` only updates the
    parameter and calls Clarabel. A is scaled by its spectral norm (P is invariant under a time
    scaling) to keep the conic data of order one.

    Parameters
    ----------
    A
        The (Hurwitz) system matrix.
    """

    def __init__(self, A: NDArray[np.float64]) -> None:
        self.A = np.atleast_2d(np.asarray(A, dtype=float))
        n = self.A.shape[0]
        self.scale = max(float(np.linalg.norm(self.A, 2)), np.finfo(float).tiny)
        scaled = self.A / self.scale
        self._rate = cp.Parameter(nonneg=True, name="rate")
        self._P = cp.Variable((n, n), symmetric=True, name="P")
        self._kappa = cp.Variable(name="kappa")
        decay = scaled.T @ self._P + self._P @ scaled + 2 * self._rate * self._P
        constraints = [
            (decay + decay.T) / 2 << 0,
            self._P >> np.eye(n),
            self._P << self._kappa * np.eye(n),
        ]
        self.problem = cp.Problem(cp.Minimize(self._kappa), constraints)
        if not self.problem.is_dpp():
            raise CertificationError("Lyapunov SDP: expected a DPP problem in the rate")

    def solve(self, rate: float) -> LyapunovSolution:
        """Solve the SDP at decay rate ``rate`` (an unsolved result if Clarabel fails)."""
        self._rate.value = float(rate) / self.scale
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # status is reported instead
                self.problem.solve(solver=cp.CLARABEL)
        except cp.error.SolverError:
            return LyapunovSolution(float(rate), None, math.inf, "solver_error")
        status = str(self.problem.status)
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self._P.value is None:
            return LyapunovSolution(float(rate), None, math.inf, status)
        P = np.asarray(self._P.value, dtype=float)
        P = (P + P.T) / 2
        return LyapunovSolution(float(rate), P, float(self._kappa.value), status)


# -- exact verification ----------------------------------------------------------------------------


@dataclass(frozen=True)
class LyapunovCheck:
    """Outcome of the exact verification of a Lyapunov certificate (P, rate, lower, kappa).

    Attributes
    ----------
    decay
        -(A^T P + P A + 2 rate P) >= 0 holds exactly.
    lower
        P - lower I >= 0 holds exactly.
    upper
        kappa I - P >= 0 holds exactly.
    """

    decay: bool
    lower: bool
    upper: bool

    @property
    def holds(self) -> bool:
        """All three inequalities hold, so ||e^{At}|| <= sqrt(kappa/lower) e^{-rate t}."""
        return self.decay and self.lower and self.upper

    @property
    def detail(self) -> str:
        """Which inequalities failed, in words."""
        if self.holds:
            return "all three inequalities verified exactly"
        failed = [
            name
            for name, ok in (
                ("A^T P + P A + 2 rate P <= 0", self.decay),
                ("P >= lower I", self.lower),
                ("P <= kappa I", self.upper),
            )
            if not ok
        ]
        return "failed: " + ", ".join(failed)


def verify_lyapunov_certificate(
    A: NDArray[np.float64],
    P: NDArray[np.float64] | flint.fmpq_mat,
    rate: float | Fraction,
    kappa: float | Fraction,
    lower: float | Fraction = 1,
) -> LyapunovCheck:
    """Decide exactly whether P certifies ||e^{At}|| <= sqrt(kappa/lower) e^{-rate t}.

    A, and P when given as floats, are converted to rationals exactly; the three inequalities
    -(A^T P + P A + 2 rate P) >= 0, P - lower I >= 0 and kappa I - P >= 0 (semidefinite, which
    suffices for eq. (expNorm), see the module docstring) are decided by exact symmetric
    elimination (:func:`is_positive_semidefinite_exact`).
    """
    A_q = as_fmpq_mat(A)
    P_q = P if isinstance(P, flint.fmpq_mat) else as_fmpq_mat(P)
    n = A_q.nrows()
    eye = identity_fmpq_mat(n)
    decay = -(A_q.transpose() * P_q + P_q * A_q + P_q * (2 * as_fmpq(rate)))
    return LyapunovCheck(
        decay=is_positive_semidefinite_exact(decay),
        lower=is_positive_semidefinite_exact(P_q - eye * as_fmpq(lower)),
        upper=is_positive_semidefinite_exact(eye * as_fmpq(kappa) - P_q),
    )


@dataclass(frozen=True, eq=False)
class ExponentialBound:
    """||e^{At}|| <= M e^{-rate t} for all t >= 0 (eq. (expNorm)), and how it was obtained.

    Attributes
    ----------
    M
        The constant; a rigorous upper bound (rounded up) when ``certified``.
    rate
        The decay rate the bound holds with (a float, used exactly as a rational when verified);
        it may lie slightly below ``requested_rate`` (safety margin of the exact check).
    certified
        True only if the Lyapunov certificate passed :func:`verify_lyapunov_certificate`.
    method
        How M was obtained, and what failed if it is not certified.
    P
        The verified Lyapunov matrix (dyadic rationals stored exactly as floats), or the
        unverified SDP solution, or ``None``.
    lower, kappa
        The verified bounds lower I <= P <= kappa I (M = sqrt(kappa / lower)).
    requested_rate
        The rate that was asked for.
    """

    M: float
    rate: float
    certified: bool
    method: str
    P: NDArray[np.float64] | None
    lower: float
    kappa: float
    requested_rate: float


def _dyadic(P: NDArray[np.float64], bits: int = CERTIFICATE_BITS) -> NDArray[np.float64]:
    """P rounded to a dyadic grid with ``bits`` significant bits of its largest entry.

    The result is exactly representable in floats, so it *is* the rational certificate.
    """
    largest = float(np.max(np.abs(P)))
    exponent = math.frexp(largest)[1] if largest > 0 else 0
    grid = math.ldexp(1.0, bits - exponent)
    return np.round(P * grid) / grid


def _verify_with_margins(
    A: NDArray[np.float64], P: NDArray[np.float64], rate: float
) -> tuple[float, Fraction, Fraction] | None:
    """Find (rate'', lower, kappa) verified for P, trying the backoffs and margins in turn."""
    P_q = as_fmpq_mat(P)
    n = P.shape[0]
    eye = identity_fmpq_mat(n)
    eigenvalues = np.linalg.eigvalsh(P)
    lower = kappa = None
    for margin in EIGENVALUE_MARGINS:
        if lower is None:
            candidate = as_fmpq(eigenvalues[0] * (1 - margin))
            if candidate > 0 and is_positive_semidefinite_exact(P_q - eye * candidate):
                lower = candidate
        if kappa is None:
            candidate = as_fmpq(eigenvalues[-1] * (1 + margin))
            if is_positive_semidefinite_exact(eye * candidate - P_q):
                kappa = candidate
    if lower is None or kappa is None:
        return None
    A_q = as_fmpq_mat(A)
    lyapunov = A_q.transpose() * P_q + P_q * A_q
    for backoff in RATE_BACKOFFS:
        certified_rate = float(rate) * (1 - backoff)
        if is_positive_semidefinite_exact(-(lyapunov + P_q * (2 * as_fmpq(certified_rate)))):
            return certified_rate, _fraction(lower), _fraction(kappa)
    return None


def certify_exponential_bound(A: NDArray[np.float64], rate: float, sdp: LyapunovSDP | None = None) -> ExponentialBound:
    """A verified bound ||e^{At}|| <= M e^{-rate'' t}, rate'' <= rate (eq. (expNorm)).

    Candidates, in order: P = I (M = 1, valid iff A + A^T + 2 rate I <= 0, i.e. the rate is at
    most minus the logarithmic norm of A), then the minimiser of the Lyapunov SDP
    (:class:`LyapunovSDP`) rounded to dyadic rationals. Each candidate is verified exactly
    (:func:`verify_lyapunov_certificate`) with rate'' = rate (1 - delta) for the backoffs
    :data:`RATE_BACKOFFS` and eigenvalue bounds widened by :data:`EIGENVALUE_MARGINS`; the
    first verified one gives M = sqrt(kappa / lower) rounded up by ball arithmetic.

    Parameters
    ----------
    A
        The system matrix (Hurwitz for any rate > 0 to be feasible).
    rate
        Requested decay rate rho' > 0.
    sdp
        A compiled :class:`LyapunovSDP` for A to reuse; built when omitted.

    Returns
    -------
    ExponentialBound
        ``certified`` is false (and M the unverified float sqrt(kappa), or ``inf``) when no
        candidate passes; ``method`` says what failed.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    identity = np.eye(n)
    verified = _verify_with_margins(A, identity, rate)
    if verified is not None and verified[0] >= rate * (1 - IDENTITY_BACKOFF):
        return ExponentialBound(
            1.0,
            verified[0],
            True,
            "P = I: A + A^T + 2 rho' I <= 0 verified exactly (rho' <= -log-norm of A), so M = 1",
            identity,
            1.0,
            1.0,
            float(rate),
        )
    solution = (sdp or LyapunovSDP(A)).solve(rate)
    if not solution.solved:
        return ExponentialBound(
            math.inf,
            float(rate),
            False,
            f"Lyapunov SDP not solved at rho' = {rate:.6g} (status {solution.status}); no bound",
            None,
            math.nan,
            math.nan,
            float(rate),
        )
    P = _dyadic(solution.P)
    checked = _verify_with_margins(A, P, rate)
    if checked is None:
        return ExponentialBound(
            math.sqrt(solution.kappa),
            float(rate),
            False,
            "Lyapunov SDP (cvxpy + Clarabel) gives M = sqrt(kappa), but the exact verification "
            "failed for every safety margin tried: NOT certified",
            solution.P,
            1.0,
            solution.kappa,
            float(rate),
        )
    certified_rate, lower, kappa = checked
    backoff = "" if certified_rate == rate else f" (rate lowered to {certified_rate:.10g})"
    return ExponentialBound(
        sqrt_upper(kappa / lower),
        certified_rate,
        True,
        "Lyapunov SDP (cvxpy + Clarabel), P rounded to dyadic rationals and verified exactly "
        f"(python-flint): A^T P + P A + 2 rho' P <= 0, s I <= P <= kappa I{backoff}; "
        "M = sqrt(kappa/s) rounded up (arb)",
        P,
        float_down(lower),
        float_up(kappa),
        float(rate),
    )
