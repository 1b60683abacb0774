"""The one serialiser (hfo_analysis.serialise) against hand-written JSON."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path

import numpy as np

from hfo_analysis.serialise import INLINE, NOT_IN_JSON, json_key, restore_nonfinite, to_json


class _Colour(Enum):
    RED = "red"


@dataclass(frozen=True)
class _Result:
    value: float
    epsilon: float = field(metadata=json_key("eps"))
    poles: np.ndarray
    cache: object = field(default=None, metadata=NOT_IN_JSON)
    colour: _Colour = _Colour.RED
    where: Path = Path("out/x.tex")
    counts: tuple[int, ...] = (np.int64(2), 3)


def test_a_dataclass_is_written_field_by_field_under_its_declared_keys():
    result = _Result(np.float64(-math.inf), 0.5, np.array([-1 + 2j, -3.0]), cache=object())
    assert to_json(result) == {
        "value": None,
        "value_nonfinite": "-inf",
        "eps": 0.5,
        "poles": [[-1.0, 2.0], [-3.0, 0.0]],
        "colour": "red",
        "where": "out/x.tex",
        "counts": [2, 3],
    }


@dataclass(frozen=True)
class _Summary:
    """A result whose JSON holds computed values between its fields and one inlined part."""

    __json_attributes__ = ("best", "total", "values", "count")

    best: _Result = field(metadata=INLINE)
    values: tuple[float, ...]
    hidden: str = "not written: not named in __json_attributes__"

    @property
    def total(self) -> float:
        return sum(self.values)

    @property
    def count(self) -> int:
        return len(self.values)


def test_declared_attributes_are_written_in_their_order_and_an_inline_part_is_merged():
    best = _Result(1.0, 0.5, np.array([-2.0]))
    written = to_json(_Summary(best, (1.0, math.inf)))
    assert list(written) == ["value", "eps", "poles", "colour", "where", "counts", "total", "total_nonfinite"] + [
        "values",
        "count",
    ]
    assert written["total"] is None and written["total_nonfinite"] == "inf"
    assert written["values"] == [1.0, None] and written["count"] == 2 and written["eps"] == 0.5


def test_output_is_strict_json_and_nonfinite_numbers_are_never_strings():
    value = {"r": np.nan, "x": np.array([[1.0, np.inf]]), "flag": np.bool_(True), "n": np.int32(4)}
    text = json.dumps(to_json(value), allow_nan=False)
    assert json.loads(text) == {"r": None, "r_nonfinite": "nan", "x": [[1.0, None]], "flag": True, "n": 4}


def test_serialising_twice_changes_nothing_and_restore_gives_the_numbers_back():
    value = {"r": math.inf, "inner": {"M": -math.inf, "ok": 1.5}}
    once = to_json(value)
    assert to_json(once) == once
    restored = restore_nonfinite(once)
    assert restored["r"] == math.inf and restored["inner"]["M"] == -math.inf and restored["inner"]["ok"] == 1.5


def test_zero_dimensional_arrays_sets_and_non_string_keys_become_json() -> None:
    """Written by hand: what json.dumps(allow_nan=False) accepts, the non-finite reason kept."""
    data = to_json({"a": np.array(np.inf), np.int64(3): 1, "b": {2, 1}})
    assert json.loads(json.dumps(data, allow_nan=False)) == {"a": None, "a_nonfinite": "inf", "3": 1, "b": [1, 2]}
