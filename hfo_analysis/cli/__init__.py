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
import warnings
from collections.abc import Sequence

from ..budget import check_plant, limits
from ..errors import HFOError
from ..outputs import OutputFiles
from ..problem import load_problem
from .common import add_limits, declare_outputs, emit, limits_from_args
from .failures import Terminated, describe_failure, one_line, terminate_on_sigterm

__all__ = ["main", "run", "build_parser"]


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
]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr with exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"hfo: error: {one_line(message)}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The ``hfo`` argument parser with every sub-command."""
    parser = _Parser(prog="hfo", description="Analysis and design of hybrid feedback optimization (H_FO).")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name in COMMAND_MODULES:
        importlib.import_module(f".{name}", __package__).register(commands)
    for command in commands.choices.values():
        add_limits(command)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hfo``; returns the exit status (0 success, 2 bad input or failed solver).

    Every failure is one line on stderr: an :class:`~hfo_analysis.errors.HFOError` as it is, a
    numerical library's exception (overflow, LinAlgError, a cvxpy SolverError, MemoryError, ...)
    as the command and what failed (:func:`describe_failure`). No output file is left behind on a
    failure (:class:`~hfo_analysis.outputs.OutputFiles`). ``HFO_DEBUG=1`` re-raises unexpected
    exceptions with their traceback.
    """
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # --help, or a bad argument (one line on stderr already)
        return int(stop.code or 0)
    try:
        with terminate_on_sigterm(), warnings.catch_warnings(record=True) as caught, OutputFiles() as outputs:
            warnings.simplefilter("default")
            with limits(limits_from_args(args)):
                declare_outputs(args, outputs)
                problem = load_problem(args.file)
                check_plant(problem)
                result = args.run(args, problem)
            outputs.commit()
        for warning in caught:  # a successful run shows its warnings as before
            warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
        emit(result, args.json, args.human)
    except HFOError as error:
        return _fail(str(error))
    except BrokenPipeError:  # the reader (e.g. `head`) closed stdout: not an error of ours
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - let the interpreter's final flush succeed
    except KeyboardInterrupt:
        return _fail(f"{args.command}: interrupted", status=130)
    except Terminated:
        return _fail(f"{args.command}: terminated (SIGTERM); no output file was written", status=143)
    except Exception as error:  # the last line of defence: one line, never a traceback
        if os.environ.get("HFO_DEBUG"):
            raise
        return _fail(describe_failure(args.command, error))
    return 0


def _fail(message: str, status: int = 2) -> int:
    sys.stderr.write(f"hfo: error: {one_line(message)}\n")
    return status


def run() -> None:
    """The process entry point (``hfo``, ``python -m hfo_analysis``): :func:`main`, then exit.

    A failing run exits at once with ``os._exit`` after flushing its output, so that nothing a
    library left behind (a half-constructed Dask client, say) can print after the one error line
    or keep the process alive.
    """
    status = main()
    if status == 0:
        raise SystemExit(0)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
