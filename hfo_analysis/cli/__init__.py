"""The ``hfo`` command (also ``python -m hfo_analysis``).

Every command takes a problem file (TOML, DESIGN.md) and ``--json`` for one JSON object on
stdout. Bad input gives one line on stderr and exit status 2. Each sub-module of this package
registers one group of sub-commands.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from ..errors import HFOError
from ..problem import load_problem
from .common import emit

__all__ = ["main", "build_parser"]


#: Names of the sub-modules registering sub-commands, in the order of ``hfo --help``.
COMMAND_MODULES = [
    "report",
    "analysis",
    "design",
    "margins",
    "sweep",
    "plot",
    "table",
    "robustness",
    "new",
]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr with exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"hfo: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The ``hfo`` argument parser with every sub-command."""
    from ..version import toolkit_version

    parser = _Parser(prog="hfo", description="Analysis and design of hybrid feedback optimization (H_FO).")
    parser.add_argument("--version", action="version", version=f"hfo {toolkit_version()}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(f".{name}", __package__).register(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hfo``; returns the exit status (0 success, 2 bad input or failed solver)."""
    args = build_parser().parse_args(argv)
    try:
        problem = None if getattr(args, "writes_problem", False) else load_problem(args.file)
        result = args.run(args, problem)
        emit(result, args.json, args.human)
    except HFOError as error:
        sys.stderr.write(f"hfo: error: {error}\n")
        return 2
    except BrokenPipeError:  # the reader (e.g. `head`) closed stdout: not an error of ours
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - let the interpreter's final flush succeed
    return 0
