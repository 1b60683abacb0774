"""Plant-level rules, each defined once: Assumption 1 (Hurwitz), the steady state and DC gain, the
loop's projected fixed point, and controllability of (A, B) by the PBH test.

Assumption 1. :func:`is_hurwitz` is the one Hurwitz decision of the package: A is Hurwitz iff its
spectral abscissa max Re lambda(A) is below -:data:`HURWITZ_TOLERANCE` ||A||_2. An eigenvalue
closer to the imaginary axis than that, relative to the plant's scale, is within the rounding of
the eigenvalue computation and counts as on the axis: Section VI perturbed by mu = 0.3 along the
all-ones direction of Table I makes A + 0.3 J singular, and its computed abscissa -8.9e-16 is
"not Hurwitz" everywhere (checks, constants, margins, robustness, worst case, sweeps).

Steady state. For a Hurwitz (invertible) A the input u holds the state at x = -A^-1 B u
(:func:`steady_state`) and the output at H u + d with the DC gain H = -Psi A^-1 B
(:func:`dc_gain`, Section II-B).

Fixed point. :func:`projected_fixed_point` solves u = Pi_U[u - t (K u + c)] for a K with positive
definite symmetric part: the loop's equilibrium (K = Qu + H^T Qy H_s, c = H^T Qy (d - yhat)).

Controllability. The rank of the controllability matrix [B, A B, ..., A^{n-1} B] is numerically
meaningless beyond a few states (its columns span twenty orders of magnitude on a 24-node heat rod,
so "rank 12" appears where only two modes are hard to move). The Popov-Belevitch-Hautus test asks,
per eigenvalue lambda of A, how far [A - lambda I, B] is from losing rank: its smallest singular
value sigma(lambda). sigma(lambda) = 0 iff the mode lambda is uncontrollable, and a pre-feedback
gain K needs ||K|| of order |shift| / sigma(lambda) to move that mode by |shift|.
:func:`pbh_controllability` reports sigma for every distinct eigenvalue, relative to the plant's
scale max(||A||, ||B||); a mode whose relative margin is at most :data:`PBH_TOLERANCE` is *nearly
uncontrollable* and is named with its eigenvalue and margin. (A, B) is stabilisable iff every
nearly uncontrollable mode is stable (by the Hurwitz tolerance above).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .errors import ProblemError, SolverError
from .serialise import to_json
from .validation import as_matrix

__all__ = [
    "HURWITZ_TOLERANCE",
    "HurwitzTest",
    "is_hurwitz",
    "spectral_abscissa",
    "dc_gain",
    "steady_state",
    "FIXED_POINT_TOLERANCE",
    "projected_fixed_point",
    "projected_iteration",
    "PBH_TOLERANCE",
    "PBH_EXACT_STATES",
    "ModeMargin",
    "Controllability",
    "pbh_controllability",
    "controllable_subspace",
    "format_eigenvalue",
]

#: A is Hurwitz iff max Re lambda(A) < -HURWITZ_TOLERANCE ||A||_2 (Assumption 1, module notes).
HURWITZ_TOLERANCE = 1e-12

#: The projected iteration has converged when a step moves u by at most this times 1 + ||u||.
FIXED_POINT_TOLERANCE = 1e-14

#: A mode is nearly uncontrollable when sigma_min([A - lambda I, B]) <= this times max(||A||, ||B||).
PBH_TOLERANCE = 1e-6

#: Up to this many states every mode gets its exact PBH singular value; above, only the modes whose
#: modal input gain ||w^H B|| (w the unit left eigenvector, an upper bound of sigma) is small.
PBH_EXACT_STATES = 120

#: Modes whose modal input gain is below this times the scale get the exact PBH singular value (n large).
MODAL_SCREEN = 1e-2


@dataclass(frozen=True)
class HurwitzTest:
    """Assumption 1 for one matrix (:func:`is_hurwitz`).

    Attributes
    ----------
    holds
        Whether the matrix is Hurwitz: ``abscissa < -tolerance``.
    abscissa
        The spectral abscissa max Re lambda.
    slowest
        An eigenvalue with the largest real part.
    tolerance
        :data:`HURWITZ_TOLERANCE` times the matrix's spectral norm.
    """

    holds: bool
    abscissa: float
    slowest: complex
    tolerance: float

    @property
    def reason(self) -> str:
        """Why the matrix is not Hurwitz: its slowest eigenvalue and where that real part lies."""
        where = ">= 0" if self.abscissa >= 0 else f"within {self.tolerance:.1e} of 0 (numerically not negative)"
        return f"eigenvalue {self.slowest.real:.6g}{self.slowest.imag:+.6g}j has real part {where}"


def spectral_abscissa(M: NDArray[np.float64]) -> float:
    """max Re lambda(M), a continuous function of M (for root finding; the decision is :func:`is_hurwitz`)."""
    return float(np.max(np.linalg.eigvals(M).real))


def is_hurwitz(
    A: NDArray[np.float64], eigenvalues: NDArray[np.complex128] | None = None, name: str = "A"
) -> HurwitzTest:
    """Assumption 1: every eigenvalue of ``A`` has real part below -:data:`HURWITZ_TOLERANCE` ||A||_2.

    Parameters
    ----------
    A
        A square matrix (validated; ``name`` names it in errors).
    eigenvalues
        The eigenvalues of A when the caller has them already.

    Examples
    --------
    >>> is_hurwitz(np.diag([-1.0, -2.0])).holds, is_hurwitz(np.array([[0.0, 1.0], [0.0, -1.0]])).holds
    (True, False)
    """
    A = as_matrix(A, name, square=True)
    values = np.linalg.eigvals(A) if eigenvalues is None else np.asarray(eigenvalues)
    slowest = complex(values[int(np.argmax(values.real))])
    tolerance = HURWITZ_TOLERANCE * float(np.linalg.norm(A, 2))
    return HurwitzTest(bool(slowest.real < -tolerance), float(slowest.real), slowest, tolerance)


def steady_state(
    A: NDArray[np.float64], B: NDArray[np.float64], u: NDArray[np.float64] | None = None, name: str = "A"
) -> NDArray[np.float64]:
    """The state x = -A^-1 B u at which the input u holds the plant (-A^-1 B when ``u`` is ``None``).

    Raises
    ------
    ProblemError
        Naming ``name``, if A is not square or exactly singular (no steady state), or B has not n rows.
    """
    A = as_matrix(A, name, square=True)
    B = as_matrix(B, "B", rows=A.shape[0])
    try:
        return -np.linalg.solve(A, B if u is None else B @ u)
    except np.linalg.LinAlgError:
        raise ProblemError(f"{name}: singular, so there is no steady state x = -A^-1 B u") from None


def dc_gain(
    A: NDArray[np.float64], B: NDArray[np.float64], Psi: NDArray[np.float64] | None = None, name: str = "A"
) -> NDArray[np.float64]:
    """The DC gain H = -Psi A^-1 B (Section II-B; Psi = I when ``None``): :func:`steady_state` per unit input,
    seen through Psi. Raises :class:`~hfo_analysis.errors.ProblemError` naming ``name`` if A is singular
    or the gain is not finite."""
    x = steady_state(A, B, name=name)
    gain = x if Psi is None else Psi @ x
    if not np.all(np.isfinite(gain)):
        raise ProblemError(f"{name}: the DC gain H = -Psi A^-1 B is not finite")
    return gain


def projected_iteration(
    K: NDArray[np.float64],
    c: NDArray[np.float64],
    project: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    start: NDArray[np.float64],
    step: float,
    max_iter: int,
    tolerance: float = FIXED_POINT_TOLERANCE,
) -> tuple[NDArray[np.float64], bool]:
    """u <- Pi_U[u - step (K u + c)] from ``start`` for at most ``max_iter`` steps, and whether a step
    moved u by at most ``tolerance`` (1 + ||u||) (converged; 0 runs until u is a floating-point fixed point)."""
    u = start
    for _ in range(max_iter):
        new = project(u - step * (K @ u + c))
        if np.linalg.norm(new - u) <= tolerance * (1 + np.linalg.norm(u)):
            return new, True
        u = new
    return u, False


def projected_fixed_point(
    K: NDArray[np.float64],
    c: NDArray[np.float64],
    project: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    what: str,
    matrix: str,
    max_iter: int = 200000,
) -> NDArray[np.float64]:
    """The u with u = Pi_U[u - t (K u + c)]: the loop's fixed point (module notes).

    With t = lambda_min(sym K) / ||K||_2^2 the step is a contraction (||I - t K||^2 <= 1 - t
    lambda_min(sym K)) and Pi_U is non-expansive, so the iteration from Pi_U(0) converges to the
    unique fixed point.

    Raises
    ------
    SolverError
        Prefixed by ``what`` (e.g. ``"loop fixed point"``), if sym K (named ``matrix`` in the
        message) is not positive definite (no unique fixed point) or the iteration does not converge.
    """
    smallest = float(np.linalg.eigvalsh((K + K.T) / 2)[0])
    if smallest <= 0:
        raise SolverError(f"{what}: {matrix} is not positive definite; no unique fixed point")
    step = smallest / float(np.linalg.norm(K, 2)) ** 2
    u, converged = projected_iteration(K, c, project, project(np.zeros(K.shape[0])), step, max_iter)
    if not converged:
        raise SolverError(f"{what}: the projected iteration did not converge")
    return u


@dataclass(frozen=True)
class ModeMargin:
    """The PBH margin of one distinct eigenvalue of A.

    Attributes
    ----------
    eigenvalue
        The eigenvalue lambda (one per complex-conjugate pair, Im >= 0).
    multiplicity
        How many computed eigenvalues of A cluster at lambda.
    singular_value
        sigma_min([A - lambda I, B]) (exact SVD), or the modal input gain ||w^H B|| (an upper bound)
        when ``exact`` is False.
    relative
        ``singular_value`` / max(||A||_2, ||B||_2).
    uncontrollable_dimension
        Number of singular values of [A - lambda I, B] at most the tolerance: the dimension of the
        nearly uncontrollable part at lambda (0 for a movable mode).
    exact
        Whether ``singular_value`` is the PBH singular value.
    """

    __json_attributes__ = ("eigenvalue", "multiplicity", "singular_value", "relative", "nearly_uncontrollable", "exact")

    eigenvalue: complex
    multiplicity: int
    singular_value: float
    relative: float
    uncontrollable_dimension: int
    exact: bool

    @property
    def nearly_uncontrollable(self) -> bool:
        """True iff no gain of moderate size can move this mode."""
        return self.uncontrollable_dimension > 0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields."""
        return to_json(self)


@dataclass(frozen=True, eq=False)
class Controllability:
    """PBH margins of every distinct mode of (A, B), smallest margin first.

    Attributes
    ----------
    modes
        One :class:`ModeMargin` per distinct eigenvalue (conjugate pairs once), smallest relative margin first.
    scale
        max(||A||_2, ||B||_2), the scale of the relative margins.
    tolerance
        The relative tolerance (:data:`PBH_TOLERANCE`).
    stability_tolerance
        A mode with Re lambda >= -stability_tolerance counts as not stable (the tolerance of
        :func:`is_hurwitz`).
    basis
        Orthonormal real basis (n x k) of the nearly uncontrollable left directions (the left
        singular vectors of [A - lambda I, B] below the tolerance): W^T B ~ 0 and W^T A ~ Lambda W^T.
    """

    __json_attributes__ = (
        "controllable",
        "stabilisable",
        "margin",
        "tolerance",
        "scale",
        "nearly_uncontrollable",
        "description",
        "smallest_margins",
        "method",
    )

    modes: tuple[ModeMargin, ...]
    scale: float
    tolerance: float
    stability_tolerance: float
    basis: NDArray[np.float64]
    method: str

    @property
    def nearly_uncontrollable(self) -> tuple[ModeMargin, ...]:
        """The modes no pre-feedback gain of moderate size can move."""
        return tuple(mode for mode in self.modes if mode.nearly_uncontrollable)

    @property
    def unstable_uncontrollable(self) -> tuple[ModeMargin, ...]:
        """The nearly uncontrollable modes that are not stable: no gain makes A + B K Hurwitz."""
        return tuple(mode for mode in self.nearly_uncontrollable if mode.eigenvalue.real >= -self.stability_tolerance)

    @property
    def controllable(self) -> bool:
        """True iff every mode has a PBH margin above the tolerance."""
        return not self.nearly_uncontrollable

    @property
    def stabilisable(self) -> bool:
        """True iff every nearly uncontrollable mode is stable."""
        return not self.unstable_uncontrollable

    @property
    def margin(self) -> float:
        """The smallest relative PBH margin over all modes (inf without modes)."""
        return self.modes[0].relative if self.modes else math.inf

    @property
    def smallest_margins(self) -> tuple[ModeMargin, ...]:
        """The five modes with the smallest relative margins."""
        return self.modes[:5]

    @property
    def description(self) -> str:
        """The nearly uncontrollable modes in words (:meth:`describe`)."""
        return self.describe()

    def describe(self, modes: tuple[ModeMargin, ...] | None = None) -> str:
        """The named modes as 'lambda (sigma = s)' items, joined by commas."""
        chosen = self.nearly_uncontrollable if modes is None else modes
        return ", ".join(
            f"{format_eigenvalue(mode.eigenvalue)} (sigma_min[A - lambda I, B] = {mode.singular_value:.3g}, "
            f"relative {mode.relative:.3g})"
            for mode in chosen
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready fields (the ``value`` of the ``controllable`` check)."""
        return to_json(self)


def format_eigenvalue(value: complex) -> str:
    """An eigenvalue as -1.5 or -1.5+2j (6 significant digits)."""
    return f"{value.real:.6g}" if value.imag == 0 else f"{value.real:.6g}{value.imag:+.6g}j"


def _clusters(eigenvalues: NDArray[np.complex128], tolerance: float) -> list[NDArray[np.complex128]]:
    """Eigenvalues with Im >= 0 grouped when closer than ``tolerance`` (in sorted order)."""
    upper = np.sort_complex(eigenvalues[eigenvalues.imag >= -tolerance])
    groups: list[list[complex]] = []
    for value in upper:
        if groups and abs(value - groups[-1][-1]) <= tolerance:
            groups[-1].append(value)
        else:
            groups.append([value])
    return [np.asarray(group) for group in groups]


def _pbh(
    A: NDArray[np.float64], B: NDArray[np.float64], value: complex, threshold: float
) -> tuple[float, NDArray[np.complex128]]:
    """sigma_min([A - value I, B]) and the left singular vectors with singular values <= threshold (the singular
    values alone first: the vectors, which cost about as much again, only where some value is that small)."""
    n = A.shape[0]
    pencil = np.hstack([A - value * np.eye(n), B.astype(complex)])
    singular = np.linalg.svd(pencil, compute_uv=False)
    if singular[-1] > threshold:
        return float(singular[-1]), np.zeros((n, 0), dtype=complex)
    left, singular, _ = np.linalg.svd(pencil)
    return float(singular[-1]), left[:, singular <= threshold]


def pbh_controllability(
    A: NDArray[np.float64], B: NDArray[np.float64], tolerance: float = PBH_TOLERANCE
) -> Controllability:
    """PBH margins sigma_min([A - lambda I, B]) of every distinct eigenvalue of A (module notes).

    Parameters
    ----------
    A, B
        The plant (n x n, n x m).
    tolerance
        Relative tolerance: a mode with sigma <= tolerance max(||A||, ||B||) is nearly uncontrollable.

    Examples
    --------
    >>> c = pbh_controllability(np.diag([-1.0, -2.0]), np.array([[1.0], [0.0]]))
    >>> [complex(m.eigenvalue) for m in c.nearly_uncontrollable], c.stabilisable
    ([(-2+0j)], True)
    """
    A = as_matrix(A, "A", square=True)
    B = as_matrix(B, "B", rows=A.shape[0])
    n = A.shape[0]
    scale = max(float(np.linalg.norm(A, 2)), float(np.linalg.norm(B, 2)), np.finfo(float).tiny)
    threshold = tolerance * scale
    eigenvalues, left = scipy.linalg.eig(A, left=True, right=False)
    exact_all = n <= PBH_EXACT_STATES
    modes, directions = [], []
    for group in _clusters(eigenvalues, 1e-9 * scale):
        value = complex(np.mean(group))
        if abs(value.imag) <= 1e-9 * scale:
            value = complex(value.real, 0.0)
        index = int(np.argmin(np.abs(eigenvalues - value)))
        w = left[:, index] / np.linalg.norm(left[:, index])
        modal_gain = float(np.linalg.norm(w.conj() @ B))
        exact = exact_all or modal_gain <= MODAL_SCREEN * scale
        if exact:
            sigma, near = _pbh(A, B, value, threshold)
        else:
            sigma, near = modal_gain, np.zeros((n, 0), dtype=complex)
        modes.append(ModeMargin(value, len(group), sigma, sigma / scale, near.shape[1], exact))
        directions.append(near)
    stacked = np.hstack([np.hstack([d.real, d.imag]) for d in directions]) if directions else np.zeros((n, 0))
    # orthonormal basis of their span (SVD, relative rank tolerance 1e-8)
    basis = scipy.linalg.orth(stacked, rcond=1e-8) if stacked.shape[1] else stacked
    how = (
        "PBH test: sigma_min([A - lambda I, B]) by SVD for each distinct eigenvalue"
        if exact_all
        else f"PBH test: modal input gains ||w^H B|| for all modes, exact SVD where below {MODAL_SCREEN:g} x scale"
    )
    return Controllability(
        modes=tuple(sorted(modes, key=lambda mode: mode.relative)),
        scale=scale,
        tolerance=tolerance,
        stability_tolerance=HURWITZ_TOLERANCE * float(np.linalg.norm(A, 2)),
        basis=basis,
        method=f"{how}; nearly uncontrollable below {tolerance:g} x max(||A||, ||B||) = {threshold:.3g}",
    )


def controllable_subspace(
    A: NDArray[np.float64], B: NDArray[np.float64], controllability: Controllability | None = None
) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    """An orthonormal basis T1 of the movable part of the state space and the nearly uncontrollable modes.

    With W the basis of the nearly uncontrollable left directions (:class:`Controllability`),
    T1 spans W^perp, which A maps into itself up to the PBH tolerance (w^T A = lambda w^T on W), and
    B lies in it up to the tolerance: a gain K = K1 T1^T designed for (T1^T A T1, T1^T B) moves
    every other mode and leaves the nearly uncontrollable ones where they are.
    """
    report = controllability or pbh_controllability(A, B)
    W = report.basis
    n = W.shape[0]
    if W.shape[1] == 0:
        T1 = np.eye(n)
    else:
        full, _, _ = np.linalg.svd(W, full_matrices=True)
        T1 = full[:, W.shape[1] :]
    modes = [mode.eigenvalue for mode in report.nearly_uncontrollable]
    conjugates = [value.conjugate() for value in modes if value.imag != 0]
    return T1, np.asarray(modes + conjugates, dtype=complex)
