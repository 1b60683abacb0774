"""The one rounding rule (hfo_analysis.rounding) and the plain-text numbers of the ``hfo`` command."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from hfo_analysis.cli.common import format_number, format_vector
from hfo_analysis.rounding import rounded_decimal


@pytest.mark.parametrize("digits", [1, 3, 6])
def test_outward_rounding_keeps_bounds(digits: int) -> None:
    """Rounded up is >= the exact binary value, rounded down <=, both within one unit of the last digit."""
    rng = np.random.default_rng(0)
    for value in np.concatenate([rng.lognormal(0, 8, 200), -rng.lognormal(0, 8, 200)]):
        exact = Fraction(float(value))
        up, down = Fraction(rounded_decimal(value, digits, "up")), Fraction(rounded_decimal(value, digits, "down"))
        unit = Fraction(10) ** (int(np.floor(np.log10(abs(value)))) - digits + 1)
        assert down <= exact <= up
        assert up - down <= unit


def test_format_number_zero_and_non_finite() -> None:
    assert format_number(-0.0) == "0"
    assert format_number(float("inf")) == "inf"
    assert format_number(float("nan")) == "nan"
    assert float(format_number(101.6665013, 6, "up")) >= 101.6665013


def test_format_vector_never_overflows() -> None:
    assert format_vector([3.5625] * 4) == "[3.5625] x 4"
    assert format_vector([1.0, -0.0]) == "[1, 0]"
    long = format_vector(np.arange(500.0))
    assert len(long) < 50 and "500 entries" in long
