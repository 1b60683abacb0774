"""Rigorous verification of matrix certificates (exact rational arithmetic with python-flint).

A number the toolkit calls *certified* has passed one of these checks: the floating-point data are
converted to rationals **exactly** (every binary float is a rational), the certificate (e.g. a
Lyapunov matrix P) is rounded to rationals, and the matrix inequalities are decided exactly by a
rational LDL^T factorisation: a symmetric matrix is positive definite iff every pivot is positive.
"""

from __future__ import annotations

from fractions import Fraction

import flint
import numpy as np
from numpy.typing import NDArray

__all__ = ["as_fmpq_mat", "rounded_fmpq_mat", "is_positive_definite_exact", "fmpq_to_float"]


def _fmpq(value: float) -> flint.fmpq:
    fraction = Fraction(float(value))
    return flint.fmpq(fraction.numerator, fraction.denominator)


def as_fmpq_mat(matrix: NDArray[np.float64]) -> flint.fmpq_mat:
    """The float matrix as an exact rational matrix (no rounding: binary floats are rationals)."""
    matrix = np.atleast_2d(np.asarray(matrix, dtype=float))
    return flint.fmpq_mat([[_fmpq(v) for v in row] for row in matrix])


def rounded_fmpq_mat(matrix: NDArray[np.float64], bits: int = 40) -> flint.fmpq_mat:
    """The matrix rounded to rationals with denominator 2**bits (keeps exact arithmetic cheap)."""
    matrix = np.atleast_2d(np.asarray(matrix, dtype=float))
    scale = 2**bits
    return flint.fmpq_mat([[flint.fmpq(int(round(v * scale)), scale) for v in row] for row in matrix])


def is_positive_definite_exact(matrix: flint.fmpq_mat) -> bool:
    """Decide exactly whether a rational matrix is symmetric positive definite.

    Gaussian elimination without pivoting on a symmetric matrix computes the pivots of its
    LDL^T factorisation; the matrix is positive definite iff it is symmetric and every pivot is
    positive (Sylvester's criterion in factorised form).
    """
    n = matrix.nrows()
    if matrix.ncols() != n:
        return False
    rows = [[matrix[i, k] for k in range(n)] for i in range(n)]
    if any(rows[i][k] != rows[k][i] for i in range(n) for k in range(i + 1, n)):
        return False
    for pivot_index in range(n):
        pivot = rows[pivot_index][pivot_index]
        if pivot <= 0:
            return False
        pivot_row = rows[pivot_index]
        for i in range(pivot_index + 1, n):
            factor = rows[i][pivot_index] / pivot
            if factor == 0:
                continue
            row = rows[i]
            for k in range(pivot_index + 1, n):
                row[k] -= factor * pivot_row[k]
    return True


def fmpq_to_float(value: flint.fmpq) -> float:
    """Nearest float to a rational (for display; not an outward rounding)."""
    return float(Fraction(int(value.p), int(value.q)))
