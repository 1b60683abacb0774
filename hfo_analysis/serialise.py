"""The one serialiser of results: every JSON object the toolkit writes goes through :func:`to_json`.

A result dataclass is written field by field (:func:`dataclasses.fields`), under the field's name
or the key declared once in its metadata (:func:`json_key`); fields marked :data:`NOT_IN_JSON`
are left out, and the JSON object of a field marked :data:`INLINE` is merged into its parent's.
A class whose JSON holds computed values (properties) declares, once, the attributes written,
fields and properties alike, in their order: ``__json_attributes__ = ("checks", "all_hold", ...)``;
its fields not named there are left out. numpy arrays become (nested) lists, numpy scalars
Python numbers, a complex number the pair ``[real, imag]``, an enum its value and a path its string.

JSON has no infinity or NaN: a non-finite number becomes ``null``; in an object the key
``KEY_nonfinite`` beside it says which (``"inf"``, ``"-inf"`` or ``"nan"``), never a string in
place of the number.

Examples
--------
>>> import numpy as np
>>> to_json({"r": float("inf"), "x": np.array([1.0, np.nan]), "ok": np.float64(2.5)})
{'r': None, 'r_nonfinite': 'inf', 'x': [1.0, None], 'ok': 2.5}
>>> to_json(np.array([1 - 2j]))
[[1.0, -2.0]]
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from enum import Enum
from pathlib import PurePath
from typing import Any

import numpy as np

__all__ = ["INLINE", "NOT_IN_JSON", "json_key", "restore_nonfinite", "to_json"]

#: Field metadata of a field that is not part of the JSON object (``field(metadata=NOT_IN_JSON)``).
NOT_IN_JSON: Mapping[str, Any] = {"json": False}

#: Field metadata of a field whose JSON object is merged into its parent's (``field(metadata=INLINE)``).
INLINE: Mapping[str, Any] = {"json_inline": True}


def json_key(key: str) -> dict[str, Any]:
    """Field metadata declaring the JSON key of a field whose name differs from it."""
    return {"json_key": key}


def to_json(value: Any) -> Any:
    """``value`` as JSON-ready Python values (dict, list, str, int, float, bool, None), recursively."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _json_object(_dataclass_items(value))
    if isinstance(value, Mapping):
        return _json_object(value.items())
    if isinstance(value, Enum):
        return to_json(value.value)
    if isinstance(value, np.ndarray):
        return to_json(value.tolist())
    if isinstance(value, list | tuple):
        return [to_json(item) for item in value]
    if isinstance(value, set | frozenset):
        return [to_json(item) for item in sorted(value, key=repr)]
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    if isinstance(value, complex | np.complexfloating):
        return [to_json(value.real), to_json(value.imag)]
    if isinstance(value, PurePath):
        return str(value)
    return value


def _dataclass_items(value: Any) -> Iterable[tuple[str, Any]]:
    """(key, value) of a dataclass: its ``__json_attributes__`` if declared, else its fields."""
    fields = {field.name: field for field in dataclasses.fields(value)}
    names = getattr(value, "__json_attributes__", None)
    if names is None:
        names = [name for name, field in fields.items() if field.metadata.get("json", True)]
    for name in names:
        metadata = fields[name].metadata if name in fields else {}
        if metadata.get("json_inline", False):
            yield from to_json(getattr(value, name)).items()
        else:
            yield metadata.get("json_key", name), getattr(value, name)


def _json_object(items: Iterable[tuple[str, Any]]) -> dict[str, Any]:
    converted: dict[str, Any] = {}
    for key, item in items:
        key = str(to_json(key))  # JSON keys are strings (an enum, a numpy integer as a key)
        if isinstance(item, np.ndarray) and item.ndim == 0:
            item = item[()]
        converted[key] = to_json(item)
        if isinstance(item, float | np.floating) and not math.isfinite(item):
            converted[f"{key}_nonfinite"] = str(float(item))
    return converted


def restore_nonfinite(value: Any) -> Any:
    """The inverse of :func:`to_json` for non-finite numbers: ``null`` with ``KEY_nonfinite`` beside it
    becomes the float it stands for again (for printers that show ``inf``), recursively.

    Examples
    --------
    >>> restore_nonfinite({"r": None, "r_nonfinite": "inf", "s": None})
    {'r': inf, 'r_nonfinite': 'inf', 's': None}
    """
    if isinstance(value, Mapping):
        return {
            key: float(value[f"{key}_nonfinite"])
            if item is None and f"{key}_nonfinite" in value
            else restore_nonfinite(item)
            for key, item in value.items()
        }
    if isinstance(value, list):
        return [restore_nonfinite(item) for item in value]
    return value
