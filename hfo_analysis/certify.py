"""Lyapunov certificates and their rigorous verification (exact rationals and ball arithmetic).

A number the toolkit calls *certified* has passed one of these checks: the floating-point data are
converted to rationals **exactly** (every binary float is a rational), the certificate (e.g. a
Lyapunov matrix P) is rounded to rationals, and the matrix inequalities are decided exactly by a
rational LDL^T factorisation: a symmetric matrix is positive definite iff every pivot is positive.
Square roots and exponentials of the verified rationals are bounded with python-flint's ball
arithmetic (``arb``) and rounded outward to floats.

The main certificate is the exponential bound of Theorem 1's exponential bound, ||e^{At}|| <= M e^{-rho' t}
(Theorem 1 and its proof, the proof of Theorem 1). It comes from a Lyapunov matrix P with

    A^T P + P A + 2 rho' P <= 0,    s I <= P <= kappa I,

because then d/dt x^T P x <= -2 rho' x^T P x along x' = A x, hence
s ||x(t)||^2 <= x(t)^T P x(t) <= e^{-2 rho' t} x(0)^T P x(0) <= kappa e^{-2 rho' t} ||x(0)||^2 and
M = sqrt(kappa / s). :class:`LyapunovSDP` finds P (cvxpy + Clarabel, rho' a DPP parameter),
:func:`verify_lyapunov_certificate` decides the three inequalities exactly and
:func:`certify_lyapunov_bound` combines both, with small safety margins and fall-backs.

Exact elimination and the SDP (about n^4 conic entries) stop scaling at a few dozen states. Above
:data:`EXACT_STATES` states, :func:`certify_exponential_bound` uses instead rigorous floating-point
checks (a Cholesky factorisation with Rump's error bound, :func:`is_positive_definite_float`) and
the grid bound :func:`grid_exponential_bound` of sup_t ||e^{At}|| e^{rho' t}: a ball-arithmetic
enclosure of one exponential e^{Ah}, products with rounding-error bounds, verified norms near the
peak, and a chord bound (or the logarithmic norm) between grid points. It is certified and within
about 0.2 % of the sampled peak, where a Lyapunov matrix P gives only sqrt(cond P)
(:func:`lyapunov_equation_bound`, kept as a fall-back); :func:`certify_exponential_bound` uses it
at every size.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass, replace
from fractions import Fraction

import flint
import numpy as np
import scipy.linalg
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
    "certify_lyapunov_bound",
    "certify_exponential_bound",
    "is_positive_definite_float",
    "symmetric_bounds_float",
    "spectral_norm_bound",
    "log_norm_upper",
    "exponential_enclosure",
    "lyapunov_equation_bound",
    "ExponentialSamples",
    "grid_exponential_bound",
    "dc_gain_enclosure",
    "arb_matrix",
    "arb_split",
    "arb_norm_upper",
    "arb_symmetric_split",
    "arb_exact_split",
    "arb_psd_exact",
    "arb_eigenvalue_lower",
    "generalized_eigenvalue_upper",
]

#: Working precision (bits) of the ball arithmetic used for outward-rounded bounds.
ARB_PRECISION = 128

#: Relative rate reductions rho'' = rho' (1 - delta) tried when the exact LMI check fails.
RATE_BACKOFFS = (0.0, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3)

#: Relative margins tried for the eigenvalue bounds s <= lambda_min(P), kappa >= lambda_max(P).
EIGENVALUE_MARGINS = (0.0, 1e-14, 1e-12, 1e-9, 1e-6, 1e-3)

#: Largest relative rate reduction accepted for the trivial certificate P = I (M = 1).
IDENTITY_BACKOFF = 1e-9

#: Clarabel's options for every Lyapunov SDP: the supernodal ``faer`` factorisation on one thread
#: (measured 4-6x faster than the default ``qdldl`` at 30-40 states; more threads only contend).
SDP_SOLVER_OPTIONS = {"direct_solve_method": "faer", "max_threads": 1}

#: Bits kept when a floating-point certificate is rounded to a dyadic grid before verification.
CERTIFICATE_BITS = 40

#: Largest number of states for which the Lyapunov SDP is built (its conic form has about n^4
#: entries) and certificates are decided in exact rationals; larger plants use the grid bound.
EXACT_STATES = 12

#: Largest relative rate reduction accepted for P = I verified in floating point (large plants).
FLOAT_IDENTITY_BACKOFF = 1e-4

#: Working precision (bits) of the ball-arithmetic enclosure of e^{A h}.
ENCLOSURE_PRECISION = 64

#: (log-norm + rho') h of the grid bound: its smallest step's excess is e^{this}; the chord bound
#: keeps the excess of longer steps below GRID_TARGET_SLACK times this (relative).
GRID_TOLERANCE = 0.001

#: The grid bound takes the longest step whose bound stays this multiple of its tolerance
#: (relative) above the estimate.
GRID_TARGET_SLACK = 2.5

#: Steps h, 2h, 4h, ... of the grid bound by repeated squaring ...
LADDER_LEVELS = 16

#: ... and longer ones, up to 2^(LONG_LEVELS - 1) h, each enclosed directly by ball arithmetic when first
#: taken (a stiff loop: h ~ 1 / ||A|| while its slow tail needs t ~ 1 / rho) ...
LONG_LEVELS = 48

#: ... up to this many states (python-flint's exp of an arb matrix: 4-8 ms at 24 states). There a squared
#: level whose error bound exceeds SQUARING_LOSS times that of e^{A h} is replaced by its direct enclosure
#: (squaring multiplies the error by about 2 ||e^{A 2^j h}|| per level: 1e-5 after 15 levels of a stiff
#: loop whose transient peaks at 9, against 1.5e-15 directly).
DIRECT_ENCLOSURE_STATES = 60
SQUARING_LOSS = 100.0

#: Where the weighted norm lies below the bound proved so far (the peak), the grid bound's step may be as long
#: as keeps the chord bound's excess below this share of the headroom (peak - norm) instead of the fixed slack,
#: if the step's bound then stays below the peak (else it is taken again at the fixed slack's length): on a
#: slow, oscillating tail (a lightly damped network) the steps grow with the headroom, and the bound is never
#: raised by them (a 30-state swing network: the same M in 459 products instead of 2717).
GRID_HEADROOM_SHARE = 0.5

#: Largest number of matrix products of one grid bound.
GRID_STEPS = 5000

#: The grid bound checks its pace every GRID_PACE_STEPS products and, from the second check on, gives up
#: once the sampled settling time lies beyond GRID_PACE_MARGIN times the time it would reach in all its
#: products at the pace of the last GRID_PACE_STEPS (the first, near the peak, are usually the shortest).
GRID_PACE_STEPS = 1000
GRID_PACE_MARGIN = 1.5

#: Plants up to this many states take :class:`ExponentialSamples` in batches of SAMPLE_BATCH, with
#: batched exact norms.
SAMPLE_BATCH_STATES = 40

#: Above MODAL_STATES states, :class:`ExponentialSamples` evaluates e^{At} in A's real modal form when its
#: basis has at most MODAL_CONDITION as condition number (the norms' relative error is about its product with
#: the roundoff): each sample costs matrix-vector products instead of a matrix product. Measured per sample on
#: swing networks: 0.39 ms against 0.34 ms at 160 states, 0.43 against 0.52 at 200, 1.0 against 3.7 at 400.
MODAL_STATES = 180
MODAL_CONDITION = 1e6

#: Samples added at once by a small plant's :class:`ExponentialSamples`.
SAMPLE_BATCH = 64

#: Largest x with e^x finite in double precision (to the nearest unit below).
LOG_FLOAT_MAX = 709.0

#: Spacing, in steps h, of the samples of :class:`ExponentialSamples` beyond its first max_steps.
SAMPLE_TAIL_FACTOR = 16

#: Largest number of samples of :class:`ExponentialSamples` at spacing h (as many again follow at the
#: tail's spacing).
SAMPLE_STEPS = 4000

#: :class:`ExponentialSamples` stops once the weighted norm is this far below 1 (its norms are
#: estimates, so it does not stop at the first one below 1).
SAMPLE_TAIL = 0.5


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
    """H = -Psi A^{-1} B (Section II-B) in exact rational arithmetic from the float data (a fresh copy of the
    last :data:`EXACT_GAIN_CACHE` plants' results: the closed-loop analysis asks for the same H several times,
    about 2 s each at 400 states).

    Raises
    ------
    CertificationError
        If A is exactly singular.
    """
    matrices = [np.ascontiguousarray(M, dtype=float) for M in (A, B, Psi)]
    key = tuple((M.shape, M.tobytes()) for M in matrices)
    return flint.fmpq_mat(_exact_dc_gain(key))


#: Plants whose exact H :func:`exact_dc_gain` keeps.
EXACT_GAIN_CACHE = 8


@functools.lru_cache(maxsize=EXACT_GAIN_CACHE)
def _exact_dc_gain(key: tuple[tuple[tuple[int, ...], bytes], ...]) -> flint.fmpq_mat:
    """:func:`exact_dc_gain` of the matrices (shape, bytes) in ``key``."""
    A, B, Psi = (np.frombuffer(data, dtype=float).reshape(shape) for shape, data in key)
    try:
        solved = as_fmpq_mat(A).solve(as_fmpq_mat(B))
    except ZeroDivisionError:
        raise CertificationError("exact H: A is singular") from None
    return -(as_fmpq_mat(Psi) * solved)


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
        The SDP's matrix X (symmetric, X >= I up to solver tolerance): the Lyapunov matrix P of
        A, or Q of the design's gains; ``None`` if not solved.
    kappa
        The minimised bound X <= kappa I (at least 1) (``inf`` if not solved); sqrt(kappa) estimates M(rho').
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
    """min kappa s.t. N^T (F X + X F^T + 2 rho' X) N <= 0, I <= X <= kappa I, compiled once.

    The one Lyapunov SDP of the package, in two uses:

    * the exponential bound of A (``B`` omitted): F = A^T, N = I and X = P, so
      A^T P + P A + 2 rho' P <= 0 and ||e^{At}|| <= sqrt(kappa) e^{-rho' t} (module notes);
    * the best gain of the pre-feedback design (``B`` given, :mod:`~hfo_analysis.design`):
      F = A, X = Q and N a basis of ker B^T; by Finsler's lemma some K = -sigma B^T Q^{-1}
      satisfies (A + B K) Q + Q (A + B K)^T + 2 rho' Q <= 0, so sqrt(kappa) is the smallest
      Lyapunov M(rho') over all gains.

    The rate rho' is a cvxpy ``Parameter``; rho' X is a parameter times a variable, which DPP
    allows, so cvxpy canonicalises the problem once and each :meth:`solve` only updates the
    parameter and calls Clarabel (its supernodal ``faer`` factorisation, one thread: about 5x
    faster than the default at 30 states). A is scaled by its spectral norm (X is invariant under
    a time scaling) to keep the conic data of order one.

    Parameters
    ----------
    A
        The system matrix (Hurwitz for the exponential bound).
    B
        The input matrix for the design's SDP over the gains; ``None`` for the exponential bound.
    max_states
        Largest n accepted (the conic form has about n^4 entries); ``None``: no limit (the caller
        checked the budget, :func:`~hfo_analysis.budget.check_sdp`).
    """

    def __init__(
        self, A: NDArray[np.float64], B: NDArray[np.float64] | None = None, *, max_states: int | None = EXACT_STATES
    ) -> None:
        import cvxpy as cp

        self.A = np.atleast_2d(np.asarray(A, dtype=float))
        n = self.A.shape[0]
        if max_states is not None and n > max_states:
            raise CertificationError(
                f"Lyapunov SDP: {n} states exceed max_states = {max_states} (EXACT_STATES by default; its conic "
                "form grows like n^4); "
                "use certify_exponential_bound, which switches to the grid bound"
            )
        self.scale = max(float(np.linalg.norm(self.A, 2)), np.finfo(float).tiny)
        F = self.A.T / self.scale if B is None else self.A / self.scale
        N = np.eye(n) if B is None else scipy.linalg.null_space(np.atleast_2d(B).T)
        self._rate = cp.Parameter(nonneg=True, name="rate")
        self._X = cp.Variable((n, n), symmetric=True, name="X")
        self._kappa = cp.Variable(name="kappa")
        constraints = [self._X >> np.eye(n), self._X << self._kappa * np.eye(n)]
        if N.shape[1]:
            decay = N.T @ (F @ self._X + self._X @ F.T + 2 * self._rate * self._X) @ N
            constraints.append((decay + decay.T) / 2 << 0)
        self.problem = cp.Problem(cp.Minimize(self._kappa), constraints)
        if not self.problem.is_dpp():
            raise CertificationError("Lyapunov SDP: expected a DPP problem in the rate")
        self.evaluations = 0

    def solve(self, rate: float) -> LyapunovSolution:
        """Solve the SDP at decay rate ``rate`` (an unsolved result if Clarabel fails)."""
        import cvxpy as cp

        self._rate.value = float(rate) / self.scale
        self.evaluations += 1
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # status is reported instead
                self.problem.solve(solver=cp.CLARABEL, **SDP_SOLVER_OPTIONS)
        except cp.error.SolverError:
            return LyapunovSolution(float(rate), None, math.inf, "solver_error")
        status = str(self.problem.status)
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self._X.value is None:
            return LyapunovSolution(float(rate), None, math.inf, status)
        X = np.asarray(self._X.value, dtype=float)
        return LyapunovSolution(float(rate), (X + X.T) / 2, max(float(self._kappa.value), 1.0), status)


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
    suffices for Theorem 1's exponential bound, see the module docstring) are decided by exact symmetric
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
    """||e^{At}|| <= M e^{-rate t} for all t >= 0 (Theorem 1's exponential bound), and how it was obtained.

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
    exhausted_at
        The time where the grid bound :func:`grid_exponential_bound` ran out of products, its weighted
        norm still above 1 (a slower tail is out of its reach); NaN when it did not run out.
    """

    M: float
    rate: float
    certified: bool
    method: str
    P: NDArray[np.float64] | None
    lower: float
    kappa: float
    requested_rate: float
    exhausted_at: float = math.nan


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


def _identity_bound(A: NDArray[np.float64], rate: float) -> ExponentialBound | None:
    """M = 1 (P = I) when A + A^T + 2 rate'' I <= 0 is verified exactly with rate'' within
    IDENTITY_BACKOFF of ``rate``; ``None`` otherwise."""
    identity = np.eye(A.shape[0])
    verified = _verify_with_margins(A, identity, rate)
    if verified is None or verified[0] < rate * (1 - IDENTITY_BACKOFF):
        return None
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


def certify_lyapunov_bound(A: NDArray[np.float64], rate: float, sdp: LyapunovSDP | None = None) -> ExponentialBound:
    """A verified Lyapunov bound ||e^{At}|| <= M e^{-rate'' t}, rate'' <= rate (Theorem 1), small plants.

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
    identity = _identity_bound(A, rate)
    if identity is not None:
        return identity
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


# -- rigorous floating-point tests (large matrices) ------------------------------------------------
#
# Exact rational elimination costs far more than O(n^3) once the entries' denominators grow, so
# for n beyond a few dozen the checks below work in floating point with rigorous error bounds
# (Higham, "Accuracy and Stability of Numerical Algorithms", Section 3.5; Rump, "Verification of
# positive definiteness", BIT 46, 2006): |fl(X Y) - X Y| <= gamma_k |X| |Y| for inner products of
# length k, and a floating-point Cholesky factorisation that runs to completion proves positive
# definiteness once the matrix is shifted by a computable multiple of its trace. Every bound is
# computed in floating point and then multiplied by :data:`SAFETY`, which exceeds the relative
# rounding error of computing it (sums of at most 10^8 terms); no rounding mode is changed.

#: Unit roundoff of IEEE binary64.
UNIT_ROUNDOFF = 2.0**-53

#: A grid bound within this (relative) of the sampled peak skips the Lyapunov SDP of a small plant:
#: its sqrt(kappa) is at least the supremum, hence at least the sampled peak.
LYAPUNOV_WORTHWHILE = 0.005

#: Relative inflation applied to every floating-point bound (covers the bound's own rounding).
SAFETY = 1.0 + 2.0**-26


def rounding_gamma(k: int) -> float:
    """gamma_k = k u / (1 - k u) (Higham, Lemma 3.1): the relative error bound of a length-k sum."""
    ku = k * UNIT_ROUNDOFF
    return ku / (1.0 - ku) * SAFETY


def frobenius_upper(X: NDArray[np.float64]) -> float:
    """A float >= ||X||_F (>= ||X||_2)."""
    return math.sqrt(float(np.einsum("ij,ij->", X, X))) * SAFETY


def product_error(X: NDArray[np.float64], Y: NDArray[np.float64]) -> float:
    """A float >= ||fl(X Y) - X Y||_2: gamma_k || |X| ||_F || |Y| ||_F with k the inner dimension."""
    return rounding_gamma(X.shape[1]) * frobenius_upper(X) * frobenius_upper(Y) * SAFETY


def is_positive_definite_float(S: NDArray[np.float64], radius: float = 0.0) -> bool:
    """Whether every symmetric matrix within spectral distance ``radius`` of S is positive definite.

    Rigorous (no false positive): S is scaled by a power of two (exact) to a largest diagonal entry
    in [1/2, 1), shifted to S - c I with c = 2 (alpha tr(S) + radius + 2u (1 + radius)),
    alpha = gamma_{n+1} / (1 - 2 gamma_{n+1}), and factorised by floating-point Cholesky (LAPACK).
    If the factorisation completes, R^T R = fl(S - c I) + E with ||E|| <= alpha tr(S) (Demmel;
    Rump, BIT 2006, Lemma 2.1), so S >= (c - alpha tr(S) - u (1 + c)) I > radius I. The test
    rejects matrices whose smallest eigenvalue is below about 2 alpha tr(S) + 2 radius.

    Parameters
    ----------
    S
        A symmetric float matrix (exactly symmetric: asymmetric input is rejected).
    radius
        A bound on ||S_true - S||_2 for the matrix S_true the caller means.
    """
    S = np.atleast_2d(np.asarray(S, dtype=float))
    n = S.shape[0]
    if S.shape != (n, n) or not np.all(np.isfinite(S)) or not np.array_equal(S, S.T) or not math.isfinite(radius):
        return False
    diagonal = np.diag(S)
    if np.any(diagonal <= 0):
        return False
    exponent = math.frexp(float(diagonal.max()))[1]
    if exponent < -1000:  # a (sub)normal diagonal this small cannot be scaled to one: undecided
        return False
    scale = math.ldexp(1.0, -exponent)
    scaled, radius = S * scale, radius * scale
    gamma = rounding_gamma(n + 1)
    alpha = gamma / (1.0 - 2.0 * gamma)
    trace = float(np.sum(np.diag(scaled))) * SAFETY
    shift = 2.0 * (alpha * trace + radius + 2.0 * UNIT_ROUNDOFF * (1.0 + radius)) + 1e-290
    if not np.all(np.isfinite(scaled)):
        return False
    try:
        factor = np.linalg.cholesky(scaled - shift * np.eye(n))
    except np.linalg.LinAlgError:
        return False
    return bool(np.all(np.isfinite(factor)))


def _definiteness_margin(n: int, trace: float, radius: float) -> float:
    """The smallest eigenvalue :func:`is_positive_definite_float` needs, with room to spare."""
    alpha = rounding_gamma(n + 1) * 1.01
    return 4.0 * (alpha * abs(trace) + radius + 4.0 * UNIT_ROUNDOFF * (1.0 + radius)) + 1e-280


def symmetric_bounds_float(S: NDArray[np.float64], radius: float = 0.0, *, need: str = "both") -> tuple[float, float]:
    """Floats (low, high) with low I <= S_true <= high I for every S_true within ``radius`` of S.

    Starts from the float eigenvalues and widens each by multiples of the resolution of
    :func:`is_positive_definite_float` until it passes; ``-inf`` / ``inf`` if none does. ``need``
    is ``"low"``, ``"high"`` or ``"both"``.
    """
    S = np.atleast_2d(np.asarray(S, dtype=float))
    n = S.shape[0]
    eigenvalues = np.linalg.eigvalsh(S)
    spread = float(np.max(np.abs(eigenvalues)))
    eye = np.eye(n)
    low, high = -math.inf, math.inf
    for widen in (1.0, 4.0, 64.0, 2.0**12, 2.0**20):
        if need in ("low", "both") and low == -math.inf:
            candidate = float(eigenvalues[0]) - widen * _definiteness_margin(n, spread * n, radius)
            shifted = S - candidate * eye
            error = UNIT_ROUNDOFF * (abs(candidate) + spread) * SAFETY
            if is_positive_definite_float(shifted, radius + error):
                low = candidate
        if need in ("high", "both") and high == math.inf:
            candidate = float(eigenvalues[-1]) + widen * _definiteness_margin(n, spread * n, radius)
            shifted = candidate * eye - S
            error = UNIT_ROUNDOFF * (abs(candidate) + spread) * SAFETY
            if is_positive_definite_float(shifted, radius + error):
                high = candidate
    return low, high


def log_norm_upper(A: NDArray[np.float64]) -> float:
    """A float >= the logarithmic norm lambda_max((A + A^T)/2), verified (``inf`` if not)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    symmetric = (A + A.T) / 2
    return symmetric_bounds_float(symmetric, UNIT_ROUNDOFF * frobenius_upper(A), need="high")[1]


def spectral_norm_bound(X: NDArray[np.float64], estimate: float | None = None) -> float:
    """A float >= ||X||_2, close to it when ``estimate`` (a float estimate of ||X||_2) is given.

    Without an estimate, or when the check fails, the Frobenius norm. With one, s slightly above
    the estimate is verified by s^2 I - X^T X > 0 (:func:`is_positive_definite_float`, with the
    rounding error of fl(X^T X) as radius).
    """
    frobenius = frobenius_upper(X)
    if estimate is None or not estimate > 0:
        return frobenius
    gram = X.T @ X
    gram = (gram + gram.T) / 2
    radius = (product_error(X.T, X) + UNIT_ROUNDOFF * frobenius_upper(gram)) * SAFETY
    eye = np.eye(gram.shape[0])
    largest_diagonal = float(np.max(np.abs(np.diag(gram))))
    for trial in (estimate, None):
        if trial is None:  # the estimate was too low (clustered singular values): use the SVD
            trial = float(np.linalg.norm(X, 2))
        for inflation in (1e-9, 1e-6, 1e-3):
            candidate = trial * (1.0 + inflation)
            if candidate >= frobenius:
                return frobenius
            square = candidate * candidate
            error = UNIT_ROUNDOFF * (2.0 * square + largest_diagonal) * SAFETY
            if is_positive_definite_float(square * eye - gram, radius + error):
                return candidate * SAFETY
    return frobenius


def power_norm_estimate(
    X: NDArray[np.float64], start: NDArray[np.float64], *, tolerance: float = 1e-4, iterations: int = 30
) -> tuple[float, NDArray[np.float64]]:
    """A float estimate (a lower bound up to rounding) of ||X||_2 by power iteration on X^T X.

    Iterates from ``start`` until the estimate changes by less than ``tolerance`` (relative), at
    most ``iterations`` times; returns it and the last right singular vector estimate (to
    warm-start the next, nearby matrix). Lengths are sqrt(x^T x), what ``np.linalg.norm`` computes for a
    real vector, without its dispatch (a few microseconds, most of the time of a small X).
    """
    norm = _length(start)
    if norm == 0.0:
        return 0.0, start
    v, value = start / norm, 0.0
    with np.errstate(over="ignore", invalid="ignore"):  # a huge X: the non-finite length ends the loop
        for _ in range(iterations):
            w = X @ v
            previous, value = value, _length(w)
            if value == 0.0:
                return 0.0, start
            v = X.T @ w
            length = _length(v)
            if not 0.0 < length < math.inf:
                return value, start
            v /= length
            if abs(value - previous) <= tolerance * value:
                break
        return _length(X @ v), v


def _length(x: NDArray[np.float64]) -> float:
    """||x||_2 of a real vector as ``np.linalg.norm`` computes it, sqrt(x^T x)."""
    return math.sqrt(float(x @ x))


def norm_estimate(
    X: NDArray[np.float64], start: NDArray[np.float64], *, tolerance: float = 1e-4
) -> tuple[float, NDArray[np.float64]]:
    """A float estimate of ||X||_2 and a vector to warm-start the next: up to :data:`SAMPLE_BATCH_STATES`
    states the exact norm (:func:`_batched_norms`: LAPACK is faster there than the power iteration's
    Python loop, and exact where clustered singular values stall it), above the power iteration
    :func:`power_norm_estimate` from ``start`` (returned unchanged for a small X)."""
    if X.shape[1] <= SAMPLE_BATCH_STATES:
        with np.errstate(over="ignore", invalid="ignore"):
            if not np.all(np.isfinite(X)):
                return math.inf, start
            return float(_batched_norms(X[None])[0]), start
    return power_norm_estimate(X, start, tolerance=tolerance)


def exponential_enclosure(A: NDArray[np.float64], h: float) -> tuple[NDArray[np.float64], float]:
    """A float matrix E and a float delta >= ||e^{A h} - E||_2, by ball arithmetic (arb_mat.exp)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    with flint.ctx.workprec(ENCLOSURE_PRECISION):
        middle, deviation = arb_split((arb_matrix(A) * flint.arb(h)).exp())
    if not (np.all(np.isfinite(middle)) and np.all(np.isfinite(deviation))):
        return middle, math.inf
    return middle, frobenius_upper(deviation) * SAFETY


# -- ball-arithmetic matrices ----------------------------------------------------------------------


def arb_matrix(matrix: NDArray[np.float64]) -> flint.arb_mat:
    """The float matrix (a vector as a column) as a ball matrix with zero radii (binary floats are exact)."""
    matrix = np.asarray(matrix, dtype=float)
    matrix = matrix[:, None] if matrix.ndim == 1 else np.atleast_2d(matrix)
    return flint.arb_mat(matrix.shape[0], matrix.shape[1], matrix.ravel().tolist())


def arb_split(ball: flint.arb_mat) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Float matrices (middle, deviation) with |x - middle| <= deviation entrywise for every x in the ball matrix.

    middle is the nearest float to each ball's centre, so |x - middle| <= rad + u |middle| (+ the rounding of
    rad itself); non-finite balls give non-finite entries.
    """
    entries = ball.entries()
    shape = (ball.nrows(), ball.ncols())
    middle = np.array([float(entry.mid()) for entry in entries]).reshape(shape)
    radii = np.array([float(entry.rad()) for entry in entries]).reshape(shape)
    return middle, radii * (1 + 4 * UNIT_ROUNDOFF) + UNIT_ROUNDOFF * np.abs(middle) + 2 * math.ulp(0.0)


def arb_norm_upper(ball: flint.arb_mat) -> float:
    """A float >= ||x||_2 for every matrix x in the ball matrix (the Euclidean norm for a column).

    ||x|| <= ||middle|| + ||x - middle||_F: :func:`spectral_norm_bound` of the middle (verified near its SVD
    norm) plus the Frobenius norm of the deviations of :func:`arb_split`; ``inf`` for a non-finite ball.
    """
    middle, deviation = arb_split(ball)
    if not (np.all(np.isfinite(middle)) and np.all(np.isfinite(deviation))):
        return math.inf
    estimate = float(np.linalg.norm(middle, 2)) if min(middle.shape) > 1 else None
    return (spectral_norm_bound(middle, estimate) + frobenius_upper(deviation)) * SAFETY


def arb_symmetric_split(ball: flint.arb_mat) -> tuple[NDArray[np.float64], float]:
    """(S, radius): an exactly symmetric float S and a float radius >= ||x - S||_2 for every symmetric x in the
    square ball matrix (the upper triangle's balls, mirrored: a symmetric x has x_ji = x_ij)."""
    middle, deviation = arb_split(ball)
    mirror = np.triu(middle) + np.triu(middle, 1).T, np.triu(deviation) + np.triu(deviation, 1).T
    return mirror[0], frobenius_upper(mirror[1]) if np.all(np.isfinite(mirror[1])) else math.inf


def _exact(value: flint.arb) -> flint.fmpq:
    """An exact ball's value (a centre or a radius) as a rational."""
    mantissa, exponent = value.man_exp()
    return flint.fmpq(int(mantissa)) * flint.fmpq(2) ** int(exponent)


def arb_exact_split(ball: flint.arb_mat) -> tuple[flint.fmpq_mat, flint.fmpq] | None:
    """(S, r): the exact rational centres of a square ball matrix's upper triangle, mirrored, and a rational r >=
    ||x - S||_2 for every symmetric x in the ball (the sum of the radii bounds the Frobenius norm); None if a ball
    is not finite."""
    n = ball.nrows()
    if not all(entry.is_finite() for entry in ball.entries()):
        return None
    pairs = {(i, k): ball[min(i, k), max(i, k)] for i in range(n) for k in range(n)}
    middle = flint.fmpq_mat([[_exact(pairs[i, k].mid()) for k in range(n)] for i in range(n)])
    return middle, sum((_exact(entry.rad()) for entry in pairs.values()), flint.fmpq(0))


def arb_psd_exact(ball: flint.arb_mat, shift: flint.fmpq | float = 0) -> bool:
    """Whether x - shift I >= 0 for every symmetric x in the square ball matrix, decided in exact rationals:
    S - (shift + r) I >= 0 with (S, r) of :func:`arb_exact_split` (then x >= S - r I by Weyl's inequality)."""
    split = arb_exact_split(ball)
    if split is None:
        return False
    middle, radius = split
    return is_positive_semidefinite_exact(middle - identity_fmpq_mat(ball.nrows()) * (as_fmpq(shift) + radius))


#: Relative margins tried below (above) a float estimate by the verified eigenvalue bounds of ball matrices.
BALL_MARGINS = (1e-12, 1e-10, 1e-7, 1e-4, 1e-1)


def arb_eigenvalue_lower(ball: flint.arb_mat) -> float:
    """A float <= lambda_min(x) for every symmetric x in the square ball matrix; ``-inf`` if none is verified.

    Up to :data:`EXACT_STATES` rows the estimate 1 / lambda_max(S^-1) (the exact inverse rounded to floats:
    accurate also when S is ill-conditioned) is lowered by the margins :data:`BALL_MARGINS` until
    :func:`arb_psd_exact` verifies it; larger matrices take :func:`symmetric_bounds_float`.
    """
    n = ball.nrows()
    if n > EXACT_STATES:
        S, radius = arb_symmetric_split(ball)
        finite = math.isfinite(radius) and np.all(np.isfinite(S))
        return symmetric_bounds_float(S, radius, need="low")[0] if finite else -math.inf
    split = arb_exact_split(ball)
    if split is None:
        return -math.inf
    try:
        inverse = split[0].inv()
    except ZeroDivisionError:
        return -math.inf
    floats = np.array([[fmpq_to_float(inverse[i, k]) for k in range(n)] for i in range(n)])
    largest = float(np.linalg.eigvalsh(floats)[-1])
    if not (np.all(np.isfinite(floats)) and largest > 0):
        return -math.inf
    for margin in BALL_MARGINS:
        candidate = (1.0 - margin) / largest
        if arb_psd_exact(ball, candidate):
            return candidate
    return -math.inf


def _generalized_estimate(S: flint.fmpq_mat, K: flint.fmpq_mat) -> float | None:
    """lambda_max(K^-1 S) estimated from the exact congruence K = L D L^T: the float eigenvalues of
    D^-1/2 (L^-1 S L^-T) D^-1/2, symmetric and rounded entrywise, so accurate even for an ill-conditioned K;
    None if K is not positive definite."""
    n = K.nrows()
    rows = [[K[i, k] for k in range(n)] for i in range(n)]
    lower, pivots = identity_fmpq_mat(n), []
    for j in range(n):
        if rows[j][j] <= 0:
            return None
        pivots.append(rows[j][j])
        for i in range(j + 1, n):
            lower[i, j] = rows[i][j] / rows[j][j]
            for k in range(j + 1, n):
                rows[i][k] -= lower[i, j] * rows[j][k]
    reduced = lower.solve(lower.solve(S).transpose())
    scale = np.sqrt([fmpq_to_float(pivot) for pivot in pivots])
    floats = np.array([[fmpq_to_float(reduced[i, k]) for k in range(n)] for i in range(n)]) / np.outer(scale, scale)
    if not np.all(np.isfinite(floats)):
        return None
    return max(float(np.linalg.eigvalsh((floats + floats.T) / 2)[-1]), 0.0)


def generalized_eigenvalue_upper(S: flint.arb_mat, K: flint.arb_mat) -> float:
    """A float t >= lambda_max(K^-1 S) for every symmetric S and symmetric positive definite K in the balls.

    t slightly above an estimate (:func:`_generalized_estimate` up to :data:`EXACT_STATES` rows, else
    ``scipy.linalg.eigh(S, K)``) is verified by t K - S >= 0 for every matrix in the
    balls (:func:`arb_psd_exact`; above :data:`EXACT_STATES` rows :func:`is_positive_definite_float`): then
    x^T S x <= t x^T K x for every x, so every eigenvalue of K^-1 S (real: K^-1/2 S K^-1/2 is symmetric) is at
    most t. So ||K^-1/2 F||^2 <= t for S = F F^T without the square root of K. ``inf`` if none is verified.
    """
    n = S.nrows()
    S_mid, _ = arb_symmetric_split(S)
    K_mid, _ = arb_symmetric_split(K)
    if not (np.all(np.isfinite(S_mid)) and np.all(np.isfinite(K_mid))):
        return math.inf
    try:
        estimate = max(float(scipy.linalg.eigh(S_mid, K_mid, eigvals_only=True)[-1]), 0.0)
    except (np.linalg.LinAlgError, ValueError):
        estimate = math.nan
    if n <= EXACT_STATES:
        exact = _generalized_estimate(arb_exact_split(S)[0], arb_exact_split(K)[0])
        estimate = estimate if exact is None else exact
    if not math.isfinite(estimate):
        return math.inf
    floor = float(np.max(np.abs(S_mid))) / max(float(np.max(np.abs(K_mid))), math.ulp(0.0)) + math.ulp(0.0)
    for margin in BALL_MARGINS:
        t = (estimate + margin * floor) * (1 + margin)
        with flint.ctx.workprec(ARB_PRECISION):
            shifted = K * flint.arb(t) - S
        if n <= EXACT_STATES:
            if arb_psd_exact(shifted):
                return t
            continue
        middle, radius = arb_symmetric_split(shifted)
        if math.isfinite(radius) and is_positive_definite_float(middle, radius):
            return t
    return math.inf


def lyapunov_equation_bound(A: NDArray[np.float64], rate: float) -> CertifiedBound:
    """M = sqrt(cond P) with (A + rate I)^T P + P (A + rate I) = -I, verified in floating point.

    P comes from the Lyapunov equation (Bartels-Stewart, ``scipy.linalg.solve_continuous_lyapunov``,
    O(n^3)); then -(A^T P + P A + 2 rate P) >= 0 and s I <= P <= kappa I are verified by
    :func:`is_positive_definite_float` with the rounding errors of the products as radius, so
    d/dt x^T P x <= -2 rate x^T P x and ||e^{At}|| <= sqrt(kappa/s) e^{-rate t}. Certified but
    usually well above the true peak sup_t ||e^{At}|| e^{rate t} (P is not optimised).
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    shifted = A + rate * np.eye(n)
    try:
        P = scipy.linalg.solve_continuous_lyapunov(shifted.T, -np.eye(n))
    except (np.linalg.LinAlgError, ValueError):
        return CertifiedBound(math.inf, False, "Lyapunov equation: no solution")
    P = (P + P.T) / 2
    if not np.all(np.isfinite(P)):
        return CertifiedBound(math.inf, False, "Lyapunov equation: non-finite solution")
    AtP = A.T @ P
    decay = -(AtP + AtP.T + (2.0 * rate) * P)
    decay = (decay + decay.T) / 2
    radius = (
        2 * product_error(A.T, P)
        + 4 * UNIT_ROUNDOFF * (2 * frobenius_upper(AtP) + 2 * abs(rate) * frobenius_upper(P))
        + UNIT_ROUNDOFF * frobenius_upper(decay)
    ) * SAFETY
    low, high = symmetric_bounds_float(P)
    if not (low > 0 and high < math.inf) or not is_positive_definite_float(decay, radius):
        if low > 0 and high < math.inf:
            what = "A^T P + P A + 2 rho' P <= 0 not verified"
        else:
            what = "eigenvalue bounds of P not verified"
        return CertifiedBound(math.sqrt(max(high / max(low, 1e-300), 1.0)), False, f"Lyapunov equation: {what}")
    value = math.sqrt(high / low) * SAFETY * (1 + 4 * UNIT_ROUNDOFF)
    return CertifiedBound(
        value,
        True,
        "Lyapunov equation (A + rho' I)^T P + P (A + rho' I) = -I (Bartels-Stewart), its decay inequality "
        "and s I <= P <= kappa I verified by floating-point Cholesky with rigorous error bounds; M = sqrt(kappa/s)",
    )


class ExponentialSamples:
    """Float samples of ||e^{A t}||_2 at times t_k, for the rate search (every plant size).

    One matrix exponential e^{A h} and repeated products give e^{A t_k}; the norms are power
    iteration estimates warm-started from the previous sample (lower bounds of the norms), or exact
    norms in batches up to SAMPLE_BATCH_STATES states (:func:`_batched_norms`). Since
    ||e^{At}|| e^{rho' t} = ||e^{(A + rho' I) t}||, the same samples serve every rate rho': the
    sampled peak of a rate is a maximum over stored numbers. Samples are added lazily, in levels of
    equal spacing, until the weighted norm of the rate asked for is back at or below 1, after which
    it never exceeds its maximum so far (e^{(A + rho' I) t} = e^{(A + rho' I) s} e^{(A + rho' I) T}^q).
    By default ``max_steps`` samples at spacing h, then ``max_steps`` more at spacing
    :data:`SAMPLE_TAIL_FACTOR` h (a slow tail after a fast transient: rates close to rho need long
    horizons); with ``level``, the spacing doubles after every ``level`` samples, up to ``max_steps``
    in all (relative resolution 1/``level`` from the fastest to the slowest time scale).

    Parameters
    ----------
    A
        Hurwitz system matrix.
    step
        Spacing h of the first samples.
    max_steps
        Samples per level by default; in all with ``level``.
    level
        Samples per spacing of a geometric schedule (``None``: the default two levels).

    Attributes
    ----------
    modal
        The :class:`RealModalForm` the norms are evaluated in (above :data:`MODAL_STATES` states), or None.
    """

    def __init__(
        self, A: NDArray[np.float64], step: float, max_steps: int = SAMPLE_STEPS, level: int | None = None
    ) -> None:
        self.A = np.atleast_2d(np.asarray(A, dtype=float))
        self.step, self.max_steps = float(step), int(max_steps)
        self._level = self.max_steps if level is None else int(level)
        self._growth = SAMPLE_TAIL_FACTOR if level is None else 2
        self._limit = 2 * self.max_steps if level is None else self.max_steps
        self.modal = RealModalForm.of(self.A) if self.A.shape[0] > MODAL_STATES else None
        self._propagator = scipy.linalg.expm(self.A * self.step) if self.modal is None else None
        self._current = np.eye(self.A.shape[0])
        self._vector = np.random.default_rng(0).normal(size=self.A.shape[0])
        self._spacing, self._left = self.step, self._level
        self.norms: list[float] = [1.0]
        self.times: list[float] = [0.0]

    def _extend(self) -> bool:
        """Add one sample (power iteration), or up to SAMPLE_BATCH of them with batched exact norms
        for a small plant (a few microseconds each instead of a power iteration's Python loop), at
        the spacing of the current level."""
        if len(self.norms) > self._limit:
            return False
        if self._left == 0:
            self._spacing *= self._growth
            if self._propagator is not None:
                self._propagator = np.linalg.matrix_power(self._propagator, self._growth)
            self._left = self._level
        if self.modal is not None:
            operator = self.modal.exponential(self.times[-1] + self._spacing)
            value, self._vector = power_norm_estimate(operator, self._vector)
            self.norms.append(value)
            self.times.append(self.times[-1] + self._spacing)
            self._left -= 1
            return True
        if self.A.shape[0] > SAMPLE_BATCH_STATES:
            self._current = self._propagator @ self._current
            value, self._vector = power_norm_estimate(self._current, self._vector)
            self.norms.append(value)
            self.times.append(self.times[-1] + self._spacing)
            self._left -= 1
            return True
        count = min(SAMPLE_BATCH, self._left)
        powers = []
        with np.errstate(over="ignore", invalid="ignore"):  # a huge transient: its norms become inf
            for _ in range(count):
                self._current = self._propagator @ self._current
                powers.append(self._current)
            stacked = np.array(powers)
            finite = np.all(np.isfinite(stacked), axis=(1, 2))
            norms = np.full(count, np.inf)
            if np.any(finite):
                norms[finite] = _batched_norms(stacked[finite])
        self.norms.extend(float(v) for v in norms)
        self.times.extend((self.times[-1] + self._spacing * np.arange(1, count + 1)).tolist())
        self._left -= count
        return True

    def weighted(
        self, rate: float, start: int = 0, stop: int | None = None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(t_k, ||e^{A t_k}|| e^{rate t_k}) of the stored samples start <= k < stop, ``inf`` where
        the product exceeds double precision (:func:`_times_exp`'s rule, vectorised)."""
        times = np.asarray(self.times[start:stop])
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            exponents = np.log(np.asarray(self.norms[start:stop])) + rate * times
            return times, np.where(exponents < LOG_FLOAT_MAX, np.exp(exponents), np.inf)

    def peak(self, rate: float, cap: float = math.inf) -> tuple[float, float] | None:
        """(max_k ||e^{A t_k}|| e^{rate t_k}, its time) over the samples up to the first k >= 1 whose
        weighted norm is <= :data:`SAMPLE_TAIL`; ``None`` if that does not happen within the samples
        allowed, or a weighted norm overflows. Once the maximum exceeds ``cap`` it is returned at once
        (then only a lower bound of the sampled peak), without adding the samples the rest would need.
        The stored samples are scanned in numpy blocks; samples are added SAMPLE_BATCH at a time."""
        scanned = self._scan(rate, cap, SAMPLE_TAIL)
        return None if scanned is None else scanned[:2]

    def settling_time(self, rate: float) -> float:
        """The first sample time t_k > 0 with ||e^{A t_k}|| e^{rate t_k} <= 1 (an estimate of the horizon
        the grid bound needs at this rate), ``inf`` beyond the samples."""
        scanned = self._scan(rate, math.inf, 1.0)
        return math.inf if scanned is None else scanned[2]

    def _scan(self, rate: float, cap: float, tail: float) -> tuple[float, float, float] | None:
        """:meth:`peak` with the scan stopped at weighted norm ``tail``, and the time it stopped (``inf``
        when stopped by ``cap``)."""
        best, where, k = 1.0, 0.0, 1
        while best <= cap:
            if k >= len(self.norms):
                if not self._extend():
                    return None
                while len(self.norms) - k < SAMPLE_BATCH and self._extend():
                    pass
            times, weighted = self.weighted(rate, k)
            stops = np.flatnonzero(~np.isfinite(weighted) | (weighted <= tail) | (weighted > cap))
            end = int(stops[0]) + 1 if stops.size else weighted.size
            top = int(np.argmax(weighted[:end]))
            if not np.isfinite(weighted[end - 1]):
                return None
            if weighted[top] > best:
                best, where = float(weighted[top]), float(times[top])
            if stops.size and weighted[end - 1] <= tail:
                return best, where, float(times[end - 1])
            k += end
        return best, where, math.inf


@dataclass(frozen=True)
class RealModalForm:
    """A = V C V^{-1} with C real block diagonal: a real eigenvalue a is a 1 x 1 block, a pair a +- i b (b > 0,
    eigenvector p + i q) the block [[a, b], [-b, a]] on the coordinates of p and q, so that
    e^{At} = V e^{Ct} V^{-1} with e^{Ct} = e^{at} [[cos bt, sin bt], [-sin bt, cos bt]] on each pair. The columns
    of V are the real eigenvectors, then every p, then every q.

    Only for estimates (the samples of :class:`ExponentialSamples`): the eigenvectors are floating-point,
    accurate where V is well conditioned (:meth:`of` declines it otherwise).
    """

    basis: NDArray[np.float64]
    inverse: NDArray[np.float64]
    real_rates: NDArray[np.float64]
    pair_rates: NDArray[np.float64]  # a of each pair
    frequencies: NDArray[np.float64]  # b of each pair

    @classmethod
    def of(cls, A: NDArray[np.float64]) -> RealModalForm | None:
        """The real modal form of A, or None if A is not diagonalisable with a basis of condition number at
        most :data:`MODAL_CONDITION` (numpy eig: a real matrix's complex eigenvalues come in conjugate pairs)."""
        try:
            eigenvalues, vectors = np.linalg.eig(A)
        except np.linalg.LinAlgError:  # the QR algorithm did not converge
            return None
        if not np.all(np.isfinite(vectors)):
            return None
        real, upper = np.flatnonzero(eigenvalues.imag == 0), np.flatnonzero(eigenvalues.imag > 0)
        if real.size + 2 * upper.size != A.shape[0]:
            return None
        basis = np.hstack([vectors[:, real].real, vectors[:, upper].real, vectors[:, upper].imag])
        with np.errstate(divide="ignore", invalid="ignore"):  # a singular basis: cond is inf
            if not np.linalg.cond(basis) <= MODAL_CONDITION:
                return None
        pairs = eigenvalues[upper]
        return cls(basis, np.linalg.inv(basis), eigenvalues[real].real, pairs.real, pairs.imag)

    def exponential(self, time: float) -> ModalExponential:
        """e^{A t} as an operator (O(n^2) per product)."""
        decay = np.exp(self.pair_rates * time)
        return ModalExponential(
            self,
            np.exp(self.real_rates * time),
            decay * np.cos(self.frequencies * time),
            decay * np.sin(self.frequencies * time),
        )


@dataclass(frozen=True)
class ModalExponential:
    """e^{At} (``sign`` 1) or its transpose (-1) in a :class:`RealModalForm`: ``X @ v`` and ``X.T``, all that
    :func:`power_norm_estimate` asks of a matrix."""

    form: RealModalForm
    real: NDArray[np.float64]  # e^{a t} of the real eigenvalues
    cosine: NDArray[np.float64]  # e^{a t} cos bt of the pairs
    sine: NDArray[np.float64]  # e^{a t} sin bt of the pairs
    sign: float = 1.0

    @property
    def T(self) -> ModalExponential:
        return replace(self, sign=-self.sign)

    def __matmul__(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        form = self.form
        z = form.inverse @ v if self.sign > 0 else form.basis.T @ v
        k, count = self.real.size, self.cosine.size
        first, second = z[k : k + count], z[k + count :]
        y = np.concatenate(
            [
                self.real * z[:k],
                self.cosine * first + self.sign * self.sine * second,
                self.cosine * second - self.sign * self.sine * first,
            ]
        )
        return form.basis @ y if self.sign > 0 else form.inverse.T @ y


def _batched_norms(stacked: NDArray[np.float64]) -> NDArray[np.float64]:
    """||X_k||_2 of a stack of square matrices: the square root of the largest eigenvalue of the Gram
    matrix X_k^T X_k (LAPACK syevd, batched; about 25 % faster than a batched SVD at 30 states, and
    accurate to a few units of roundoff relative to ||X_k||, which is all that is used)."""
    gram = np.matmul(stacked.transpose(0, 2, 1), stacked)
    return np.sqrt(np.maximum(np.linalg.eigvalsh(gram)[:, -1], 0.0))


def _times_exp(factor: float, exponent: float) -> float:
    """factor e^exponent for factor >= 0, ``inf`` (still an upper bound) where it exceeds double precision."""
    if factor == 0.0:
        return 0.0
    logarithm = math.log(factor) + exponent
    return math.exp(logarithm) if logarithm < LOG_FLOAT_MAX else math.inf


def _ladder(
    transition: NDArray[np.float64], error: float, rate: float, h: float, start: NDArray[np.float64], tolerance: float
) -> tuple[dict[int, tuple[NDArray[np.float64], float]], list[float]]:
    """The grid bound's steps: (E_j, delta_j) with ||e^{A 2^j h} - E_j|| <= delta_j by repeated
    squaring of the enclosure (E_0, delta_0) of e^{A h} (replaced when taken by :func:`_ladder_step`), and
    sups[j] >= sup_{s <= 2^j h} ||e^{A_s s}|| (sups[0] = e^{tolerance}, tolerance = (log-norm + rate) h)."""
    ladder = {0: (transition, error)}
    sups = [math.exp(tolerance) * SAFETY]
    for level in range(LADDER_LEVELS - 1):
        F, delta = ladder[level]
        norm_F = spectral_norm_bound(F, norm_estimate(F, start, tolerance=1e-8)[0])
        norm = norm_F + delta
        sups.append(sups[-1] * max(1.0, _times_exp(norm, rate * h * 2**level)) * SAFETY)
        ladder[level + 1] = (F @ F, (delta * (norm_F + norm) + product_error(F, F)) * SAFETY)
    return ladder, sups


def _ladder_step(
    ladder: dict[int, tuple[NDArray[np.float64], float]],
    checked: set[int],
    level: int,
    A: NDArray[np.float64],
    h: float,
    loss: float,
) -> tuple[NDArray[np.float64], float]:
    """The step (E, delta) of ``level``: enclosed directly by ball arithmetic (the smaller error kept, the
    level then ``checked``) when it is a long step not yet computed or its squared error exceeds ``loss``
    (inf: never)."""
    entry = ladder.get(level)
    if entry is not None and (level in checked or entry[1] <= loss):
        return entry
    enclosed = exponential_enclosure(A, 2**level * h)
    if entry is not None and entry[1] < enclosed[1]:
        enclosed = entry
    ladder[level] = enclosed
    checked.add(level)
    return enclosed


def _grid_bound(
    M: float, rate: float, certified: bool, method: str, exhausted_at: float = math.nan
) -> ExponentialBound:
    """An :class:`ExponentialBound` of the grid bound (no Lyapunov matrix, no kappa)."""
    return ExponentialBound(M, float(rate), certified, method, None, math.nan, math.nan, float(rate), exhausted_at)


def _shift_square(A: NDArray[np.float64], rate: float, norm_shift: float) -> tuple[NDArray[np.float64], float]:
    """A float S and a float e >= ||S - (A + rate I)^2||_2, given ``norm_shift`` >= ||A + rate I||: S = fl(F F)
    with F = fl(A + rate I), whose diagonal error D satisfies ||D|| <= u max |F_ii| (|fl(x) - x| <= u |x|), so
    ||F^2 - (A + rate I)^2|| <= (2 ||A + rate I|| + ||D||) ||D||, plus the product's rounding
    (:func:`product_error`)."""
    shift = A + rate * np.eye(A.shape[0])
    diagonal = UNIT_ROUNDOFF * float(np.max(np.abs(np.diag(shift)))) * SAFETY
    square = shift @ shift
    return square, (product_error(shift, shift) + (2 * norm_shift + diagonal) * diagonal) * SAFETY


def _second_derivative_bound(
    square: NDArray[np.float64],
    square_error: float,
    norm_shift: float,
    current: NDArray[np.float64],
    weight: float,
    drift: float,
) -> float:
    """A float >= ||(A + rate I)^2 X|| for the weighted product X = e^{(A + rate I) t} (the true one),
    given its computed ``current`` (X ~ weight current, within ``drift``), ``square`` within ``square_error``
    of (A + rate I)^2 (:func:`_shift_square`) and ``norm_shift`` >= ||A + rate I||: one product, its
    rounding bounded by :func:`product_error`."""
    computed = frobenius_upper(square @ current) + product_error(square, current)
    return ((computed + square_error * frobenius_upper(current)) * weight + norm_shift**2 * drift) * SAFETY


def _step_sups(sups: list[float], peak: float, units: int, levels: int) -> list[float]:
    """Bounds of sup_{s <= 2^j h} ||e^{A_s s}|| for j < ``levels`` at t = ``units`` h: the ladder's ``sups``,
    and ``peak`` (proved on [0, t]) wherever 2^j h <= t; inf for a long step not yet covered (the caller
    stops ``levels`` at the first of those: no longer step can be taken)."""
    return [min(sups[j] if j < len(sups) else math.inf, peak if 2**j <= units else math.inf) for j in range(levels)]


def _grid_level(here: float, sups: list[float], excesses: list[float], target: float, allowance: float) -> int:
    """The grid bound's next step 2^level h: the longest whose bound here * sups[level] stays below
    ``target`` or whose chord bound's excess stays below ``allowance``."""
    level = 0
    while level + 1 < len(sups) and (here * sups[level + 1] <= target or excesses[level + 1] <= allowance):
        level += 1
    return level


def _pace_reach(steps: int, now: float, before: float, max_steps: int) -> float:
    """The time the grid bound reaches in ``max_steps`` products at the pace of its last GRID_PACE_STEPS
    (from t = ``before`` to t = ``now`` after ``steps``)."""
    return now + (max_steps - steps) * (now - before) / GRID_PACE_STEPS


def grid_exponential_bound(
    A: NDArray[np.float64],
    rate: float,
    *,
    estimate: float | None = None,
    max_steps: int = GRID_STEPS,
    log_norm: float | None = None,
    tolerance: float = GRID_TOLERANCE,
    settling: float | None = None,
) -> ExponentialBound:
    """A certified M with ||e^{At}|| <= M e^{-rate t} for all t >= 0, close to the true supremum.

    With A_s = A + rate I, sup_t ||e^{A_s t}|| is bounded on consecutive intervals [t, t + H] by
    the smaller of ||e^{A_s t}|| sup_{s <= H} ||e^{A_s s}|| and the chord bound
    max(||X||, ||e^{A_s H} X||) + H^2 / 8 sup_{s <= H} ||e^{A_s s}|| ||A_s^2 X|| (X = e^{A_s t}:
    f(s) = e^{A_s s} X is within H^2 / 8 sup ||f''|| of its chord, whose norm is at most that of its
    ends by convexity, and f'' = e^{A_s s} A_s^2 X), until a time T with ||e^{A_s T}|| <= 1, after which
    the norm never exceeds its maximum on [0, T] (e^{A_s t} = e^{A_s s} (e^{A_s T})^q). The chord bound
    lets the steps near the peak be long, about sqrt(8 tolerance / ||A_s^2 X||), where the first needs
    tolerance / (log-norm + rate). Rigour:

    * e^{A h} is enclosed by ball arithmetic (:func:`exponential_enclosure`), with h chosen so that
      sup_{s <= h} ||e^{A_s s}|| <= e^{(mu + rate) h} = e^{tolerance}, mu a verified upper bound
      of the logarithmic norm (:func:`log_norm_upper`); squaring gives e^{A 2^j h} with propagated
      error bounds and sup_{s <= 2^{j+1} h} <= sup_{s <= 2^j h} max(1, ||e^{A_s 2^j h}||);
    * the products E_{k+1} = fl(e^{A H_k} E_k) carry local errors rho_i bounded by rounding_gamma
      and the enclosure; they propagate as e^{A (t_k - t_{i+1})} rho_i, whose weighted norm is at
      most (the bound so far) e^{rate t_{i+1}} ||rho_i||, since t_k - t_{i+1} lies in the interval
      [0, t_k] already bounded;
    * ||E_k|| is bounded by its Frobenius norm or, near the peak, by the verified
      :func:`spectral_norm_bound` of a float estimate (:func:`norm_estimate`).

    The interval length H = 2^j h is the largest whose bound stays below ``estimate`` (GRID_TARGET_SLACK
    tolerances above it), so the steps are fine only near the peak; where the norm lies below the bound proved
    so far, the chord bound may take :data:`GRID_HEADROOM_SHARE` of the headroom, if the bound then stays below
    it (else the step is taken again at the fine length). Once H <= t, sup_{s <= H} ||e^{A_s s}||
    is at most the bound already proved on [0, t], which lets the steps grow to the slow time scale
    (:data:`LONG_LEVELS`; the long steps' e^{A H} are enclosed directly by ball arithmetic).

    Parameters
    ----------
    A
        Hurwitz system matrix.
    rate
        Decay rate rho' > 0.
    estimate
        A float estimate of the peak (e.g. :meth:`ExponentialSamples.peak`), to size the steps.
    max_steps
        Largest number of products before giving up (``certified`` false).
    log_norm
        :func:`log_norm_upper` of A when the caller has it (computed otherwise).
    tolerance
        (log-norm + rate) h; the bound's relative excess over the supremum is about
        GRID_TARGET_SLACK tolerance (0.07 % to 0.2 % on the banded plants of 50 to 500 states, the
        Section VI chain and its pre-fed loops).
    settling
        An estimate of the time where the weighted norm falls to 1
        (:meth:`ExponentialSamples.settling_time`): the bound gives up early, with ``exhausted_at`` the
        time it would reach in ``max_steps`` products at its recent pace, once ``settling`` lies beyond
        :data:`GRID_PACE_MARGIN` times that time (checked every :data:`GRID_PACE_STEPS` products).
    """
    # The loop below is one rigorous induction over the products (bound so far, propagated error,
    # current product): its state stays together in one function.
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]

    def failed(why: str, exhausted_at: float = math.nan) -> ExponentialBound:
        return _grid_bound(math.inf, rate, False, f"grid bound of sup ||e^(At)|| e^(rho' t): {why}", exhausted_at)

    growth = (log_norm_upper(A) if log_norm is None else log_norm) + rate
    if not math.isfinite(growth):
        return failed("the logarithmic norm of A is not verified")
    if growth <= 0:
        return _grid_bound(1.0, rate, True, "verified log-norm(A) + rho' <= 0, so M = 1")
    h = tolerance / growth
    transition, error = exponential_enclosure(A, h)
    if not math.isfinite(error):
        return failed("the enclosure of e^(A h) is not finite")
    start = np.random.default_rng(0).normal(size=n)
    ladder, sups = _ladder(transition, error, rate, h, start, tolerance)
    direct, checked = n <= DIRECT_ENCLOSURE_STATES, set[int]()
    levels, loss = (LONG_LEVELS, SQUARING_LOSS * max(error, UNIT_ROUNDOFF)) if direct else (LADDER_LEVELS, math.inf)
    target = max(1.0, (estimate or 1.0) * (1 + GRID_TARGET_SLACK * tolerance))
    norm_shift = (spectral_norm_bound(A, norm_estimate(A, start)[0]) + rate) * SAFETY
    square, square_error = _shift_square(A, rate, norm_shift)
    current, vector, checkpoint = np.eye(n), start, 0.0
    here, peak, units, errors, tight, weight, drift = 1.0, 1.0, 0, 0.0, 0, 1.0, 0.0
    for steps in range(1, max_steps + 1):
        curvature = _second_derivative_bound(square, square_error, norm_shift, current, weight, drift)
        known = _step_sups(sups, peak, units, min(levels, max(LADDER_LEVELS, units.bit_length())))
        excesses = [(2**j * h) ** 2 / 8 * sup * curvature * SAFETY for j, sup in enumerate(known)]
        slack = GRID_TARGET_SLACK * tolerance * target
        fine = _grid_level(here, known, excesses, target, slack)
        # below the peak the chord's excess may take a share of the headroom; a step whose bound would then
        # exceed the peak is taken again at the fine level
        level = _grid_level(here, known, excesses, target, max(slack, GRID_HEADROOM_SHARE * (peak - here)))
        previous = here
        while True:
            coarse = here * known[level]  # a bound of the step's interval
            covered = max(peak, coarse)  # a bound up to the next point
            F, delta = _ladder_step(ladder, checked, level, A, h, loss)
            local = delta * frobenius_upper(current) + product_error(F, current)
            step_units = units + 2**level
            step_weight = _times_exp(1.0, rate * step_units * h) * SAFETY
            step_errors = errors + step_weight * local * SAFETY
            step_drift = covered * step_errors * SAFETY  # every error propagated over a time bounded by covered
            product = F @ current
            next_here, next_vector, verified = _weighted_norm_bound(
                product, vector, step_weight, step_drift, target / sups[0]
            )
            tight += verified
            if level == fine or max(previous, next_here) + excesses[level] <= peak:
                break
            level = fine
        current, units, weight, errors, drift = product, step_units, step_weight, step_errors, step_drift
        here, vector = next_here, next_vector
        if not math.isfinite(here):
            return failed("a bound is not finite")
        if settling is not None and steps % GRID_PACE_STEPS == 0:
            reach, checkpoint = _pace_reach(steps, units * h, checkpoint, max_steps), units * h
            if steps > GRID_PACE_STEPS and settling > GRID_PACE_MARGIN * reach:
                why = (
                    f"at its pace the sampled settling time t = {settling:.4g} is out of reach ({steps} products "
                    f"to t = {units * h:.4g}, at most {max_steps})"
                )
                return failed(why, reach)
        peak = max(peak, min(coarse, max(previous, here) + excesses[level]))
        target = max(target, peak)
        if here <= 1.0:
            return _grid_bound(
                peak * SAFETY,
                rate,
                True,
                f"grid bound of sup ||e^(At)|| e^(rho' t) up to t = {units * h:.4g} where it is <= 1 ({steps} "
                f"products, {tight} verified norms): {GRID_RIGOUR}; certified",
            )
    return failed(f"the weighted norm is still above 1 after {max_steps} products (t = {units * h:.4g})", units * h)


#: How the grid bound is verified (its method's text).
GRID_RIGOUR = (
    "e^(A h) enclosed by ball arithmetic (python-flint), products and norms with rigorous floating-point error "
    "bounds, between grid points the chord bound or e^((log-norm + rho') h)"
)


def _weighted_norm_bound(
    current: NDArray[np.float64], vector: NDArray[np.float64], weight: float, drift: float, limit: float
) -> tuple[float, NDArray[np.float64], bool]:
    """A float >= ||X|| (X the true weighted product, ``weight`` ``current`` within ``drift``): the Frobenius
    bound, or where it exceeds 1 and the norm matters (the bound above ``limit``, or the norm's estimate
    below 1) the verified :func:`spectral_norm_bound`; with the warm start for the next estimate and
    whether a spectral norm was verified."""
    here = frobenius_upper(current) * weight + drift
    if here <= 1.0:
        return here, vector, False
    estimate, vector = norm_estimate(current, vector, tolerance=1e-8)
    if here > limit or estimate * weight < 1.0:
        return min(here, spectral_norm_bound(current, estimate) * weight + drift), vector, True
    return here, vector, False


def certify_exponential_bound(
    A: NDArray[np.float64],
    rate: float,
    sdp: LyapunovSDP | None = None,
    *,
    estimate: float | None = None,
    settling: float | None = None,
) -> ExponentialBound:
    """A verified bound ||e^{At}|| <= M e^{-rate'' t} for all t >= 0, rate'' <= rate (Theorem 1's exponential bound).

    M = 1 when P = I proves it (decided exactly up to :data:`EXACT_STATES` states, by floating-point
    Cholesky with rigorous error bounds above, the rate lowered by at most
    :data:`FLOAT_IDENTITY_BACKOFF`). Otherwise the grid bound :func:`grid_exponential_bound`, close
    to the true supremum sup_t ||e^{At}|| e^{rate t}; up to :data:`EXACT_STATES` states also the
    Lyapunov SDP's sqrt(kappa) verified exactly (:func:`certify_lyapunov_bound`; not solved when the
    grid bound is within LYAPUNOV_WORTHWHILE of ``estimate``), and the smaller certified M of the
    two is kept (any quadratic Lyapunov function overestimates the transient
    of a non-normal A: on Section VI's Jordan chain at rho' = 0.98, sqrt(kappa) = 1.410 against a
    dense sampled peak of 1.2455 and a grid bound of 1.2477). Above EXACT_STATES, the Lyapunov-equation bound
    :func:`lyapunov_equation_bound` is the fall-back; no SDP, nothing of size n^4.

    ``A``, ``rate`` and ``sdp`` (small plants only) are those of :func:`certify_lyapunov_bound`;
    ``estimate``, a float estimate of sup_t ||e^{At}|| e^{rate t}, sizes the grid steps; ``settling``
    (:meth:`ExponentialSamples.settling_time`) lets the grid bound give up early on a tail it cannot reach.
    """
    A = np.atleast_2d(np.asarray(A, dtype=float))
    if A.shape[0] <= EXACT_STATES:
        identity = _identity_bound(A, rate)
        if identity is not None:
            return identity
        grid = grid_exponential_bound(A, rate, estimate=estimate, settling=settling)
        if grid.certified and estimate is not None and grid.M <= estimate * (1 + LYAPUNOV_WORTHWHILE):
            return grid  # sqrt(kappa) >= sup_t ||e^{At}|| e^{rate t} >= estimate: no SDP can win more
        lyapunov = certify_lyapunov_bound(A, rate, sdp)
        certified = [bound for bound in (grid, lyapunov) if bound.certified]
        if certified:
            return replace(min(certified, key=lambda bound: bound.M), exhausted_at=grid.exhausted_at)
        return replace(lyapunov, method=f"{lyapunov.method}; {grid.method}", exhausted_at=grid.exhausted_at)
    log_norm = log_norm_upper(A)
    identity_rate = -log_norm
    if identity_rate >= rate * (1 - FLOAT_IDENTITY_BACKOFF):
        certified_rate = min(float(rate), identity_rate)
        return ExponentialBound(
            1.0,
            certified_rate,
            True,
            "P = I: A + A^T + 2 rho' I <= 0 verified by floating-point Cholesky with rigorous error bounds "
            "(rho' <= -log-norm of A), so M = 1",
            None,
            1.0,
            1.0,
            float(rate),
        )
    bound = grid_exponential_bound(A, rate, estimate=estimate, log_norm=log_norm, settling=settling)
    if bound.certified:
        return bound
    fallback = lyapunov_equation_bound(A, rate)
    if fallback.certified:
        return ExponentialBound(
            fallback.value,
            float(rate),
            True,
            fallback.method,
            None,
            math.nan,
            math.nan,
            float(rate),
            bound.exhausted_at,
        )
    return replace(bound, method=f"{bound.method}; {fallback.method}")


def dc_gain_enclosure(
    A: NDArray[np.float64], B: NDArray[np.float64], Psi: NDArray[np.float64]
) -> tuple[NDArray[np.float64], float]:
    """A float H_hat and a float e >= ||H - H_hat||_2 for H = -Psi A^{-1} B (Section II-B).

    X = A^{-1} B is solved in floating point; with an approximate inverse Y,
    ||A^{-1}|| <= ||Y|| / (1 - ||I - Y A||) (Neumann series) and ||A^{-1} B - X|| <=
    ||A^{-1}|| ||B - A X||, every product with its rounding error bound. The large-plant
    counterpart of :func:`exact_dc_gain`.

    Raises
    ------
    CertificationError
        If ||I - Y A|| < 1 is not verified (A numerically singular).
    """
    A, B, Psi = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, Psi))
    n = A.shape[0]
    try:
        Y = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        raise CertificationError("H enclosure: A is singular") from None
    YA = Y @ A
    defect = np.eye(n) - YA
    contraction = (
        frobenius_upper(defect) + product_error(Y, A) + UNIT_ROUNDOFF * (math.sqrt(n) + frobenius_upper(YA))
    ) * SAFETY
    if not contraction < 1:
        raise CertificationError(f"H enclosure: ||I - inv(A) A|| <= {contraction:.3g} is not below 1")
    inverse_norm = frobenius_upper(Y) / (1 - contraction) * SAFETY
    X = Y @ B
    AX = A @ X
    residual = (
        frobenius_upper(B - AX) + product_error(A, X) + UNIT_ROUNDOFF * (frobenius_upper(B) + frobenius_upper(AX))
    ) * SAFETY
    H = -(Psi @ X)
    error = (frobenius_upper(Psi) * inverse_norm * residual + product_error(Psi, X)) * SAFETY
    return H, error
