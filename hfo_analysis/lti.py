"""Plant-level rules: controllability and stabilisability of (A, B) by the PBH test, as margins.

The rank of the controllability matrix [B, A B, ..., A^{n-1} B] is numerically meaningless beyond a
few states (its columns span twenty orders of magnitude on a 24-node heat rod, so "rank 12"
appears where only two modes are hard to move). The Popov-Belevitch-Hautus test asks, per
eigenvalue lambda of A, how far [A - lambda I, B] is from losing rank: its smallest singular value
sigma(lambda). sigma(lambda) = 0 iff the mode lambda is uncontrollable, and a pre-feedback gain
K needs ||K|| of order |shift| / sigma(lambda) to move that mode by |shift|. :func:`pbh_controllability`
reports sigma for every distinct eigenvalue, relative to the plant's scale max(||A||, ||B||); a mode
whose relative margin is at most :data:`PBH_TOLERANCE` is *nearly uncontrollable* and is named with
its eigenvalue and margin. (A, B) is stabilisable iff every nearly uncontrollable mode is stable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from .serialise import to_json

__all__ = [
    "PBH_TOLERANCE",
    "PBH_EXACT_STATES",
    "ModeMargin",
    "Controllability",
    "pbh_controllability",
    "controllable_subspace",
    "format_eigenvalue",
]

#: A mode is nearly uncontrollable when sigma_min([A - lambda I, B]) <= this times max(||A||, ||B||).
PBH_TOLERANCE = 1e-6

#: Up to this many states every mode gets its exact PBH singular value; above, only the modes whose
#: modal input gain ||w^H B|| (w the unit left eigenvector, an upper bound of sigma) is small.
PBH_EXACT_STATES = 120

#: Modes whose modal input gain is below this times the scale get the exact PBH singular value (n large).
MODAL_SCREEN = 1e-2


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
        data = {
            "eigenvalue": complex(self.eigenvalue),
            "multiplicity": self.multiplicity,
            "singular_value": self.singular_value,
            "relative": self.relative,
            "nearly_uncontrollable": self.nearly_uncontrollable,
            "exact": self.exact,
        }
        return to_json(data)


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
        A mode with Re lambda >= -stability_tolerance counts as not stable.
    basis
        Orthonormal real basis (n x k) of the nearly uncontrollable left directions (the left
        singular vectors of [A - lambda I, B] below the tolerance): W^T B ~ 0 and W^T A ~ Lambda W^T.
    """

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
        data = {
            "controllable": self.controllable,
            "stabilisable": self.stabilisable,
            "margin": self.margin,
            "tolerance": self.tolerance,
            "scale": self.scale,
            "nearly_uncontrollable": [mode.to_dict() for mode in self.nearly_uncontrollable],
            "description": self.describe(),
            "smallest_margins": [mode.to_dict() for mode in self.modes[:5]],
            "method": self.method,
        }
        return to_json(data)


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
    """sigma_min([A - value I, B]) and the left singular vectors with singular values <= threshold."""
    n = A.shape[0]
    left, singular, _ = np.linalg.svd(np.hstack([A - value * np.eye(n), B.astype(complex)]))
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
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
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
    basis = _orthonormal_columns(stacked)
    how = (
        "PBH test: sigma_min([A - lambda I, B]) by SVD for each distinct eigenvalue"
        if exact_all
        else f"PBH test: modal input gains ||w^H B|| for all modes, exact SVD where below {MODAL_SCREEN:g} x scale"
    )
    return Controllability(
        modes=tuple(sorted(modes, key=lambda mode: mode.relative)),
        scale=scale,
        tolerance=tolerance,
        stability_tolerance=1e-9 * max(1.0, float(np.linalg.norm(A, 2))),
        basis=basis,
        method=f"{how}; nearly uncontrollable below {tolerance:g} x max(||A||, ||B||) = {threshold:.3g}",
    )


def _orthonormal_columns(matrix: NDArray[np.float64], tolerance: float = 1e-8) -> NDArray[np.float64]:
    """An orthonormal basis of the column space of ``matrix`` (SVD, relative rank tolerance)."""
    if matrix.shape[1] == 0:
        return matrix
    left, singular, _ = np.linalg.svd(matrix, full_matrices=False)
    return left[:, singular > tolerance * max(singular[0], np.finfo(float).tiny)]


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
    n = A.shape[0]
    if W.shape[1] == 0:
        T1 = np.eye(n)
    else:
        full, _, _ = np.linalg.svd(W, full_matrices=True)
        T1 = full[:, W.shape[1] :]
    modes = [mode.eigenvalue for mode in report.nearly_uncontrollable]
    conjugates = [value.conjugate() for value in modes if value.imag != 0]
    return T1, np.asarray(modes + conjugates, dtype=complex)
