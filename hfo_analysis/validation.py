"""The single validator for matrices, vectors and scalars used by every entry point.

Messages name the key, the expected shape or property, and what was found, e.g.
``plant.B: expected 4 rows instead of 3``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ProblemError

__all__ = ["as_matrix", "as_vector", "as_scalar", "check_symmetric_positive_definite"]


def _as_float_array(value: Any, name: str) -> NDArray[np.float64]:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"{name}: expected numbers, found {value!r}") from None
    if not np.all(np.isfinite(array)):
        raise ProblemError(f"{name}: contains non-finite numbers (inf or nan)")
    return array


def as_matrix(value: Any, name: str, rows: int | None = None, cols: int | None = None) -> NDArray[np.float64]:
    """Return ``value`` as a finite 2-D float array, checking its shape.

    Parameters
    ----------
    value
        Nested lists, an array or a scalar (a scalar is a 1x1 matrix).
    name
        Key used in error messages, e.g. ``"plant.A"``.
    rows, cols
        Expected shape; ``None`` accepts any size.

    Raises
    ------
    ProblemError
        If the value is not numeric, not finite, ragged or of the wrong shape.
    """
    try:
        raw = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"{name}: expected a matrix of numbers (rows of equal length)") from None
    if raw.ndim == 0:
        raw = raw.reshape(1, 1)
    if raw.ndim != 2:
        raise ProblemError(f"{name}: expected a matrix (list of rows), found {raw.ndim} dimensions")
    matrix = _as_float_array(raw, name)
    if rows is not None and matrix.shape[0] != rows:
        raise ProblemError(f"{name}: expected {rows} rows instead of {matrix.shape[0]}")
    if cols is not None and matrix.shape[1] != cols:
        raise ProblemError(f"{name}: expected {cols} columns instead of {matrix.shape[1]}")
    if matrix.size == 0:
        raise ProblemError(f"{name}: is empty")
    return matrix


def as_vector(value: Any, name: str, size: int | None = None) -> NDArray[np.float64]:
    """Return ``value`` as a finite 1-D float array of the expected ``size``.

    A scalar is a vector of length one; a column or row matrix is flattened.
    """
    try:
        raw = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ProblemError(f"{name}: expected a vector of numbers") from None
    if raw.ndim == 2 and 1 in raw.shape:
        raw = raw.reshape(-1)
    if raw.ndim == 0:
        raw = raw.reshape(1)
    if raw.ndim != 1:
        raise ProblemError(f"{name}: expected a vector, found shape {raw.shape}")
    vector = _as_float_array(raw, name)
    if size is not None and vector.size != size:
        raise ProblemError(f"{name}: expected {size} entries instead of {vector.size}")
    if vector.size == 0:
        raise ProblemError(f"{name}: is empty")
    return vector


def as_scalar(
    value: Any,
    name: str,
    *,
    positive: bool = False,
    lower: float | None = None,
    upper: float | None = None,
) -> float:
    """Return ``value`` as a finite float, optionally checking ``> 0`` or ``lower < value < upper``."""
    if isinstance(value, bool):
        raise ProblemError(f"{name}: expected a number, found {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ProblemError(f"{name}: expected a number, found {value!r}") from None
    if not np.isfinite(number):
        raise ProblemError(f"{name}: expected a finite number, found {number}")
    if positive and number <= 0:
        raise ProblemError(f"{name}: expected a positive number, found {number:g}")
    if lower is not None and number <= lower:
        raise ProblemError(f"{name}: expected a number greater than {lower:g}, found {number:g}")
    if upper is not None and number >= upper:
        raise ProblemError(f"{name}: expected a number less than {upper:g}, found {number:g}")
    return number


def check_symmetric_positive_definite(matrix: NDArray[np.float64], name: str) -> None:
    """Raise :class:`ProblemError` unless ``matrix`` is square, symmetric and positive definite."""
    if matrix.shape[0] != matrix.shape[1]:
        raise ProblemError(f"{name}: expected a square matrix, found shape {matrix.shape}")
    scale = max(1.0, float(np.max(np.abs(matrix))))
    asymmetry = float(np.max(np.abs(matrix - matrix.T)))
    if asymmetry > 1e-12 * scale:
        raise ProblemError(f"{name}: expected a symmetric matrix (max |M - M^T| = {asymmetry:.3g})")
    smallest = float(np.linalg.eigvalsh(matrix)[0])
    if smallest <= 0:
        raise ProblemError(f"{name}: expected a positive definite matrix (smallest eigenvalue {smallest:.3g})")
