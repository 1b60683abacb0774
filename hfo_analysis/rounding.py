"""One rounding rule for every printed number: significant digits, to nearest or outward.

A certified upper bound is printed rounded up and a certified lower bound rounded down, so the
printed number is still a bound; everything else is rounded to nearest. The LaTeX tables
(:func:`hfo_analysis.report.latex.math_number`) and the ``hfo`` command's plain output
(:func:`hfo_analysis.cli.common.format_number`) both round through :func:`rounded_decimal`.
"""

from __future__ import annotations

from decimal import ROUND_CEILING, ROUND_FLOOR, ROUND_HALF_EVEN, Decimal
from typing import Literal

__all__ = ["Rounding", "rounded_decimal"]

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
