"""One rounding rule for every printed number: significant digits, to nearest or outward.

A certified upper bound is printed rounded up and a certified lower bound rounded down, so the
printed number is still a bound; everything else is rounded to nearest. The LaTeX tables
(:func:`hfo_analysis.report.latex.math_number`) and the ``hfo`` command's plain output
and the report's plain-text summary (:func:`format_number`) both round through :func:`rounded_decimal`.
"""

from __future__ import annotations

import math
from decimal import ROUND_CEILING, ROUND_FLOOR, ROUND_HALF_EVEN, Decimal
from typing import Literal

__all__ = ["Rounding", "rounded_decimal", "format_number"]

#: Direction of rounding: ``"up"`` for upper bounds, ``"down"`` for lower bounds.
Rounding = Literal["nearest", "up", "down"]

_ROUNDINGS = {"nearest": ROUND_HALF_EVEN, "up": ROUND_CEILING, "down": ROUND_FLOOR}


def rounded_decimal(number: float, digits: int, rounding: Rounding = "nearest") -> Decimal:
    """``number`` (finite, non-zero) rounded to ``digits`` significant digits in the given direction.

    Examples
    --------
    >>> str(rounded_decimal(101.6665013, 4, "up")), str(rounded_decimal(0.98254, 4, "down"))
    ('101.7', '0.9825')
    """
    exact = Decimal(number)
    quantum = Decimal(1).scaleb(exact.adjusted() - digits + 1)
    return exact.quantize(quantum, rounding=_ROUNDINGS[rounding])


def format_number(value: float, digits: int = 6, rounding: Rounding = "nearest") -> str:
    """``value`` as plain text with ``digits`` significant digits, rounded as :func:`rounded_decimal`.

    A certified upper bound is printed with ``rounding="up"``, so the printed number is still an
    upper bound; zero (also a negative zero) prints as ``0``, non-finite numbers as ``inf``/``nan``.

    Examples
    --------
    >>> format_number(22678596.298481, 4, "up"), format_number(0.98254, 4, "down")
    ('2.268e+07', '0.9825')
    """
    number = float(value)
    if number == 0 or not math.isfinite(number):
        return f"{abs(number) if number == 0 else number:g}"
    return f"{float(rounded_decimal(number, digits, rounding)):.{digits}g}"
