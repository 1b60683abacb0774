"""Helpers shared by the ``hfo`` sub-commands: JSON conversion, output and common options."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Callable
from dataclasses import fields
from typing import Any

import numpy as np

from ..budget import LIMIT_OPTIONS, Limits, default_max_memory, parse_memory
from ..errors import ProblemError
from ..model import Case3Order, Sampling
from ..outputs import OutputFiles
from ..rounding import format_number
from ..semantics import DEFAULT_SEMANTICS, DEFAULT_T_END, Semantics, parse_semantics
from ..serialise import restore_nonfinite
from ..serialise import to_json as jsonable

__all__ = [
    "add_command",
    "jsonable",
    "emit",
    "format_number",
    "format_vector",
    "add_sampling",
    "add_case3",
    "add_reset",
    "add_t_end",
    "add_semantics",
    "semantics_from_args",
    "add_json",
    "add_output",
    "declare_outputs",
    "add_limits",
    "limits_from_args",
    "positive",
    "non_negative",
    "count",
]

#: Output options of a sub-command: (argument dest, option name, kind, suffixes); kind is "file",
#: "figure" (.png or .pdf) or "directory". :func:`declare_outputs` checks and stages them
#: before any work (:class:`~hfo_analysis.outputs.OutputFiles`).
OUTPUTS_DEFAULT = "output_options"


def emit(result: dict[str, Any], as_json: bool, human: Callable[[dict[str, Any]], str]) -> None:
    print(json.dumps(jsonable(result), allow_nan=False) if as_json else human(restore_nonfinite(result)))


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


def add_command(commands: argparse._SubParsersAction, name: str, **options: Any) -> argparse.ArgumentParser:
    """Add the sub-command ``name`` with the one-line summary of :data:`hfo_analysis.cli.COMMANDS`."""
    from . import COMMANDS

    return commands.add_parser(name, help=COMMANDS[name][1], **options)


def add_problem_command(commands: argparse._SubParsersAction, name: str) -> argparse.ArgumentParser:
    """:func:`add_command` for a sub-command that reads one problem file, its positional ``file``."""
    parser = add_command(commands, name)
    parser.add_argument("file", help="problem file (TOML)")
    return parser


def add_sampling(
    parser: argparse.ArgumentParser,
    help: str = "value of y_s at an input change (default: pre_jump, the jump map G2 as written)",
) -> None:
    """``--sampling``, default that of :data:`~hfo_analysis.semantics.DEFAULT_SEMANTICS`."""
    default = DEFAULT_SEMANTICS.sampling.value
    parser.add_argument("--sampling", choices=[s.value for s in Sampling], default=default, help=help)


def add_case3(
    parser: argparse.ArgumentParser, help: str = "order of G1 and G2 when both timers are zero (default g1_first)"
) -> None:
    """``--case3``, default that of :data:`~hfo_analysis.semantics.DEFAULT_SEMANTICS`."""
    default = DEFAULT_SEMANTICS.case3.value
    parser.add_argument("--case3", choices=[c.value for c in Case3Order], default=default, help=help)


def add_reset(parser: argparse.ArgumentParser) -> None:
    """``--reset`` (the set-valued reset of tau_c of the jump map G2) and ``--seed`` of its ``random`` policy."""
    default = DEFAULT_SEMANTICS.reset.spec
    parser.add_argument(
        "--reset",
        default=default,
        help=f"tau_c reset: min, max, mid, random, or comma-separated values (default {default})",
    )
    parser.add_argument(
        "--seed", type=count(0), default=DEFAULT_SEMANTICS.seed, help="seed of --reset random (default 0)"
    )


def add_t_end(parser: argparse.ArgumentParser, scope: str = "") -> None:
    """``--t-end``, the final time of the simulation (default :data:`~hfo_analysis.semantics.DEFAULT_T_END`)."""
    parser.add_argument(
        "--t-end",
        type=positive("finite time"),
        default=DEFAULT_T_END,
        help=f"final ordinary time of the simulation ({scope}default {DEFAULT_T_END:g})",
    )


def add_semantics(parser: argparse.ArgumentParser, sampling_help: str | None = None) -> None:
    """``--sampling``, ``--reset``, ``--seed`` and ``--case3``: every field of the semantics of a simulation."""
    add_sampling(parser, *(() if sampling_help is None else (sampling_help,)))
    add_reset(parser)
    add_case3(parser)


def semantics_from_args(args: argparse.Namespace) -> Semantics:
    """The :class:`~hfo_analysis.semantics.Semantics` of the options :func:`add_sampling`,
    :func:`add_case3` and :func:`add_reset` added (the defaults for those a command lacks)."""
    given = {name: getattr(args, name, None) for name in ("sampling", "case3", "reset", "seed")}
    return parse_semantics(**given)


def add_json(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, found {text!r}") from None


def positive(noun: str = "number") -> Callable[[str], float]:
    """An argparse type: a finite number > 0 (``noun`` names it in the message)."""

    def parse(text: str) -> float:
        value = _number(text)
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"expected a positive {noun}, found {text}")
        return value

    return parse


def non_negative(noun: str = "number") -> Callable[[str], float]:
    """An argparse type: a finite number >= 0."""

    def parse(text: str) -> float:
        value = _number(text)
        if not (math.isfinite(value) and value >= 0):
            raise argparse.ArgumentTypeError(f"expected a non-negative finite {noun}, found {text}")
        return value

    return parse


def count(lowest: int = 1, highest: int | None = None) -> Callable[[str], int]:
    """An argparse type: an integer >= ``lowest`` and <= ``highest`` (``1e6`` is accepted as 1000000)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            number = _number(text)
            if not (math.isfinite(number) and number == int(number)):
                raise argparse.ArgumentTypeError(f"expected an integer, found {text!r}") from None
            value = int(number)
        if value < lowest:
            raise argparse.ArgumentTypeError(f"expected an integer >= {lowest}, found {text}")
        if highest is not None and value > highest:
            raise argparse.ArgumentTypeError(f"expected an integer <= {highest}, found {text}")
        return value

    return parse


def add_output(
    parser: argparse.ArgumentParser, *flags: str, kind: str = "file", suffixes: tuple[str, ...] = (), **options: Any
) -> None:
    """Add an output option, declared so that its target is checked and staged before any work."""
    action = parser.add_argument(*flags, **options)
    declared = parser.get_default(OUTPUTS_DEFAULT) or ()
    parser.set_defaults(**{OUTPUTS_DEFAULT: (*declared, (action.dest, action.option_strings[0], kind, suffixes))})


def _memory(text: str) -> int:
    try:
        return parse_memory(text)
    except ProblemError as error:
        raise argparse.ArgumentTypeError(str(error).removeprefix("max_memory: ")) from None


def add_limits(parser: argparse.ArgumentParser) -> None:
    """The options lifting the work limits of :mod:`hfo_analysis.budget`."""
    group = parser.add_argument_group(
        "work limits (the command refuses, naming the limit, when its estimate exceeds one)"
    )
    default = {item.name: item.default for item in fields(Limits)}
    helps = {
        "max_jumps": f"jumps of one simulation and gradient steps per input period (default {default['max_jumps']})",
        "max_sdp_states": f"states of a Lyapunov SDP (default {default['max_sdp_states']})",
        "max_counts": f"inner-iteration counts the closed-loop verdict analyses (default {default['max_counts']})",
        "max_points": f"points of a sweep (default {default['max_points']})",
        "max_states": f"largest dense matrix: the plant's n, n^2 for margin (default {default['max_states']})",
    }
    for name, help in helps.items():
        group.add_argument(LIMIT_OPTIONS[name], dest=name, type=count(1), default=None, help=help)
    group.add_argument(
        LIMIT_OPTIONS["max_memory"],
        dest="max_memory",
        type=_memory,
        default=None,
        help="estimated memory of one computation, e.g. 4G (default: half the available memory, at most 8G)",
    )


def limits_from_args(args: argparse.Namespace) -> Limits:
    """The :class:`~hfo_analysis.budget.Limits` of the parsed work-limit options."""
    given = {name: getattr(args, name, None) for name in LIMIT_OPTIONS}
    if given["max_memory"] is None:
        given["max_memory"] = default_max_memory()
    return Limits(**{name: value for name, value in given.items() if value is not None})


def declare_outputs(args: argparse.Namespace, outputs: OutputFiles) -> None:
    """Check and stage every output option of the command (:func:`add_output`) before any work.

    The commands write into ``args.outputs.staged(target)``.
    """
    for dest, option, kind, suffixes in getattr(args, OUTPUTS_DEFAULT, ()):
        value = getattr(args, dest)
        if value is None:
            continue
        if kind == "directory":
            outputs.directory(value, option)
            continue
        if kind == "figure":
            from ..report.figures import check_figure_path

            check_figure_path(value)
        outputs.file(value, option, suffixes)
    args.outputs = outputs
