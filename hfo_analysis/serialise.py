"""The one serialiser of results: every JSON object the toolkit writes goes through :func:`to_json`.

A result dataclass is written field by field (:func:`dataclasses.fields`), under the field's name
or the key declared once in its metadata (:func:`json_key`); fields marked :data:`NOT_IN_JSON`
are left out. numpy arrays become (nested) lists, numpy scalars Python numbers, a complex number
the pair ``[real, imag]``, an enum its value and a path its string.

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

__all__ = ["NOT_IN_JSON", "json_key", "restore_nonfinite", "to_json"]

#: Field metadata of a field that is not part of the JSON object (``field(metadata=NOT_IN_JSON)``).
NOT_IN_JSON: Mapping[str, Any] = {"json": False}


def json_key(key: str) -> dict[str, Any]:
    """Field metadata declaring the JSON key of a field whose name differs from it."""
    return {"json_key": key}


def to_json(value: Any) -> Any:
    """``value`` as JSON-ready Python values (dict, list, str, int, float, bool, None), recursively."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _json_object(
            (field.metadata.get("json_key", field.name), getattr(value, field.name))
            for field in dataclasses.fields(value)
            if field.metadata.get("json", True)
        )
    if isinstance(value, Mapping):
        return _json_object(value.items())
    if isinstance(value, Enum):
        return to_json(value.value)
    if isinstance(value, np.ndarray):
        return to_json(value.tolist())
    if isinstance(value, list | tuple):
        return [to_json(item) for item in value]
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


def _json_object(items: Iterable[tuple[str, Any]]) -> dict[str, Any]:
    converted: dict[str, Any] = {}
    for key, item in items:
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
