"""The single validator for matrices, vectors and scalars used by every entry point.

Messages name the key, the expected shape or property, and what was found, e.g.
``plant.B: expected 4 rows instead of 3``.

Values are type-checked before they are converted: only real numbers (Python or numpy integers
and floats, never booleans or strings) and lists of them are accepted, so that ``gamma = "0.35"``
or ``Qu = [[true]]`` in a problem file is an error, not a silent conversion. Every number must be
finite and at most :data:`MAX_MAGNITUDE` in absolute value: the analysis multiplies up to four
problem numbers together (gamma^2 L^2 with L = lambda_max(Qu + H^T Qy H), say), so larger ones
overflow double precision.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from enum import Enum
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from .errors import ProblemError

__all__ = ["MAX_MAGNITUDE", "as_choice", "as_matrix", "as_vector", "as_scalar", "check_symmetric_positive_definite"]

E = TypeVar("E", bound=Enum)

#: Largest absolute value of a problem number: products of four such numbers stay finite in doubles.
MAX_MAGNITUDE = 1e75

#: Largest finite double; a Python integer beyond it cannot be converted to float.
_FLOAT_MAX = float(np.finfo(float).max)


def _describe(value: Any) -> str:
    """A short description of a value that is not a number, for error messages."""
    if isinstance(value, bool | np.bool_):
        return f"the boolean {str(bool(value)).lower()}"
    if isinstance(value, str):
        shown = value if len(value) <= 24 else value[:21] + "..."
        return f"the string {shown!r}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list | tuple):
        return "a list"
    return f"a value of type {type(value).__name__}"


def _is_real(value: Any) -> bool:
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool | np.bool_)


def _position(index: tuple[int, ...]) -> str:
    return "".join(f"[{i}]" for i in index)


def _check_magnitude(array: NDArray[np.float64], name: str) -> None:
    """Raise unless every entry of ``array`` is finite and at most :data:`MAX_MAGNITUDE` in size."""
    finite = np.isfinite(array)
    if not np.all(finite):
        where = _position(np.unravel_index(int(np.argmin(finite)), array.shape)) if array.ndim else ""
        raise ProblemError(f"{name}{where}: expected a finite number, found {array[~finite].flat[0]}")
    magnitude = np.abs(array)
    if array.size and float(np.max(magnitude)) > MAX_MAGNITUDE:
        flat = int(np.argmax(magnitude))
        where = _position(np.unravel_index(flat, array.shape)) if array.ndim else ""
        raise ProblemError(
            f"{name}{where}: {array.flat[flat]:.3g} is out of range: numbers up to {MAX_MAGNITUDE:.0e} in absolute "
            "value are accepted (the products of the analysis would overflow double precision)"
        )


def as_numbers(value: Any, name: str, max_ndim: int) -> NDArray[np.float64]:
    """``value`` (a number or lists of numbers, at most ``max_ndim`` deep) as a float array.

    Raises
    ------
    ProblemError
        Naming the entry, if a leaf is not a real number (a boolean, a string, a table), a
        Python integer is beyond the range of a double, the lists are nested too deep or are
        ragged, or a number is not finite or larger than :data:`MAX_MAGNITUDE`.
    """
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "iuf":
            raise ProblemError(f"{name}: expected numbers, found an array of {value.dtype}")
        if value.ndim > max_ndim:
            raise ProblemError(f"{name}: expected at most {max_ndim} dimensions, found {value.ndim}")
        array = value.astype(float)
    else:
        pending: deque[tuple[Any, tuple[int, ...]]] = deque([(value, ())])
        while pending:  # breadth first, without recursion: a hostile file may nest lists 50,000 deep
            item, index = pending.popleft()
            if isinstance(item, list | tuple):
                if len(index) >= max_ndim:
                    found = "a list" if max_ndim == 0 else f"lists nested more than {max_ndim} deep"
                    raise ProblemError(f"{name}{_position(index)}: expected a number, found {found}")
                pending.extend((child, (*index, i)) for i, child in enumerate(item))
            elif not _is_real(item):
                raise ProblemError(f"{name}{_position(index)}: expected a number, found {_describe(item)}")
            elif isinstance(item, int) and abs(item) > _FLOAT_MAX:
                digits = int(item.bit_length() * 0.30103) + 1
                raise ProblemError(
                    f"{name}{_position(index)}: an integer of about {digits} digits is beyond the range of a double"
                )
        try:
            array = np.array(value, dtype=float)
        except ValueError:
            raise ProblemError(f"{name}: expected a matrix of numbers (rows of equal length)") from None
    _check_magnitude(array, name)
    return array


def as_matrix(
    value: Any, name: str, rows: int | None = None, cols: int | None = None, *, square: bool = False
) -> NDArray[np.float64]:
    """Return ``value`` as a finite 2-D float array, checking its shape.

    Parameters
    ----------
    value
        Nested lists, an array or a scalar (a scalar is a 1x1 matrix).
    name
        Key used in error messages, e.g. ``"plant.A"``.
    rows, cols
        Expected shape; ``None`` accepts any size.
    square
        Whether the matrix must be square (a system matrix A).

    Raises
    ------
    ProblemError
        If the value is not numeric, not finite, out of range, ragged or of the wrong shape.

    Examples
    --------
    >>> as_matrix([[1, 2], [3, 4]], "A", square=True)
    array([[1., 2.],
           [3., 4.]])
    >>> as_matrix([[1, 2, 3]], "A", square=True)
    Traceback (most recent call last):
    ...
    hfo_analysis.errors.ProblemError: A: expected a square matrix, found shape (1, 3)
    """
    matrix = as_numbers(value, name, max_ndim=2)
    if matrix.ndim == 0:
        matrix = matrix.reshape(1, 1)
    if matrix.ndim != 2:
        raise ProblemError(f"{name}: expected a matrix (a list of rows), found a vector")
    if square and matrix.shape[0] != matrix.shape[1]:
        raise ProblemError(f"{name}: expected a square matrix, found shape {matrix.shape}")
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
    raw = as_numbers(value, name, max_ndim=2)
    if raw.ndim == 2 and 1 in raw.shape:
        raw = raw.reshape(-1)
    if raw.ndim == 0:
        raw = raw.reshape(1)
    if raw.ndim != 1:
        raise ProblemError(f"{name}: expected a vector, found shape {raw.shape}")
    if size is not None and raw.size != size:
        raise ProblemError(f"{name}: expected {size} entries instead of {raw.size}")
    if raw.size == 0:
        raise ProblemError(f"{name}: is empty")
    return raw


def as_scalar(
    value: Any,
    name: str,
    *,
    positive: bool = False,
    lower: float | None = None,
    upper: float | None = None,
) -> float:
    """Return ``value`` as a finite float, optionally checking ``> 0`` or ``lower < value < upper``."""
    number = float(as_numbers(value, name, max_ndim=0))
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


def as_choice(value: Any, choices: type[E] | Sequence[str], name: str) -> E | str:
    """``value`` as one of ``choices``: a member of an enum (given the member or its value), or one
    of a sequence of names.

    Raises
    ------
    ProblemError
        Naming ``name``, the accepted values and what was found.

    Examples
    --------
    >>> from hfo_analysis.model import Sampling
    >>> as_choice("post_jump", Sampling, "sampling")
    <Sampling.POST_JUMP: 'post_jump'>
    >>> as_choice("bad", Sampling, "sampling")
    Traceback (most recent call last):
    ...
    hfo_analysis.errors.ProblemError: sampling: expected one of pre_jump, post_jump, measured, found 'bad'
    >>> as_choice("ball", ("box", "ball", "polytope"), "input_set.kind")
    'ball'
    """
    if isinstance(choices, type) and issubclass(choices, Enum):
        try:
            return choices(value)
        except ValueError:
            accepted = [str(member.value) for member in choices]
    elif isinstance(value, str) and value in choices:
        return value
    else:
        accepted = list(choices)
    raise ProblemError(f"{name}: expected one of {', '.join(accepted)}, found {value!r}")
