"""Helpers shared by the ``hfo`` sub-commands: JSON conversion, output and common options."""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from typing import Any

import numpy as np

from ..model import Case3Order, Sampling
from ..rounding import Rounding, rounded_decimal

__all__ = ["jsonable", "emit", "format_number", "format_vector", "add_sampling", "add_case3", "add_reset", "add_json"]


def jsonable(value: Any) -> Any:
    """Convert numpy values (recursively) into JSON-serialisable Python values."""
    if isinstance(value, dict):
        return {key: jsonable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(item) for item in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        number = float(value)
        return number if np.isfinite(number) else str(number)
    return value


def emit(result: dict[str, Any], as_json: bool, human: Callable[[dict[str, Any]], str]) -> None:
    print(json.dumps(jsonable(result)) if as_json else human(result))


def format_number(value: float, digits: int = 6, rounding: Rounding = "nearest") -> str:
    """``value`` with ``digits`` significant digits, rounded as :func:`~hfo_analysis.rounding.rounded_decimal`.

    A certified upper bound is printed with ``rounding="up"``, so the printed number is still an
    upper bound; zero (also a negative zero) prints as ``0``, non-finite numbers as ``inf``/``nan``.
    """
    number = float(value)
    if number == 0 or not np.isfinite(number):
        return f"{abs(number) if number == 0 else number:g}"
    return f"{float(rounded_decimal(number, digits, rounding)):.{digits}g}"


def format_vector(values: Any, most: int = 4) -> str:
    """A vector in one short line: its entries when at most ``most``, else a summary.

    A constant vector prints as ``[v] x n``; a longer one as its first entries, its length and its
    2-norm, so that a column of aligned output never overflows.
    """
    entries = np.ravel(np.asarray(values, dtype=float))
    if entries.size > 1 and np.all(entries == entries[0]):
        return f"[{format_number(entries[0])}] x {entries.size}"
    if entries.size <= most:
        return "[" + ", ".join(format_number(v) for v in entries) + "]"
    head = ", ".join(format_number(v, 4) for v in entries[:2])
    return f"[{head}, ...] ({entries.size} entries, norm {format_number(np.linalg.norm(entries), 4)})"


def add_sampling(
    parser: argparse.ArgumentParser,
    help: str = "value of y_s at an input change (default: pre_jump, the jump map G2 as written)",
) -> None:
    parser.add_argument("--sampling", choices=[s.value for s in Sampling], default="pre_jump", help=help)


def add_case3(
    parser: argparse.ArgumentParser, help: str = "order of G1 and G2 when both timers are zero (default g1_first)"
) -> None:
    parser.add_argument("--case3", choices=[c.value for c in Case3Order], default="g1_first", help=help)


def add_reset(parser: argparse.ArgumentParser, default: str = "min") -> None:
    """``--reset`` (the set-valued reset of tau_c, DESIGN.md) and ``--seed`` of its ``random`` policy."""
    parser.add_argument(
        "--reset",
        default=default,
        help=f"tau_c reset: min, max, mid, random, or comma-separated values (default {default})",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of --reset random (default 0)")


def add_json(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")
