"""The ``hfo`` command (also ``python -m hfo_analysis``).

Every command takes a problem file (TOML, DESIGN.md) and ``--json`` for one JSON object on
stdout. Bad input gives one line on stderr and exit status 2. Each sub-module of this package
registers one group of sub-commands.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
import warnings
from collections.abc import Sequence

from ..budget import check_plant, limits
from ..errors import HFOError
from ..outputs import OutputFiles
from ..problem import load_problem
from .common import OUTPUTS_DEFAULT, add_limits, emit, limits_from_args

__all__ = ["main", "run", "build_parser", "describe_failure", "one_line"]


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
    previous = _on_sigterm()
    try:
        with warnings.catch_warnings(record=True) as caught, OutputFiles() as outputs:
            warnings.simplefilter("default")
            with limits(limits_from_args(args)):
                _declare_outputs(args, outputs)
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
    except _Terminated:
        return _fail(f"{args.command}: terminated (SIGTERM); no output file was written", status=143)
    except Exception as error:  # the last line of defence: one line, never a traceback
        if os.environ.get("HFO_DEBUG"):
            raise
        return _fail(describe_failure(args.command, error))
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
    return 0


class _Terminated(BaseException):
    """SIGTERM arrived (a timeout, a scheduler): unwind, removing the staged output files."""


def _raise_terminated(signum: int, frame: object) -> None:
    raise _Terminated


def _on_sigterm() -> signal.Handlers | None:
    """Turn SIGTERM into :class:`_Terminated` (main thread only); returns the previous handler."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _raise_terminated)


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


def _declare_outputs(args: argparse.Namespace, outputs: OutputFiles) -> None:
    """Check and stage every output option of the command before any work."""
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


def _fail(message: str, status: int = 2) -> int:
    sys.stderr.write(f"hfo: error: {one_line(message)}\n")
    return status


def one_line(message: str) -> str:
    """``message`` on one line: control characters (a newline in a TOML key, say) escaped, long text cut."""
    text = "".join(char if char.isprintable() else repr(char)[1:-1] for char in message)
    return text if len(text) <= 2000 else text[:1997] + "..."


#: Exceptions of numerical libraries and of the interpreter, and what they mean for the user.
_FAILURES = (
    ("OverflowError", "a number overflowed double precision"),
    ("FloatingPointError", "a floating-point operation failed"),
    ("ZeroDivisionError", "a division by zero"),
    ("LinAlgError", "a linear-algebra routine failed"),
    ("SolverError", "an optimisation solver failed"),
    ("MemoryError", "out of memory (lower the problem size, or see --max-memory)"),
    ("RecursionError", "the input is nested too deeply"),
    ("OSError", "a file or system operation failed"),
)


def describe_failure(command: str, error: BaseException) -> str:
    """One line saying which command failed, in what, and why (for exceptions that are not an HFOError)."""
    names = {cls.__name__ for cls in type(error).__mro__}
    library = type(error).__module__.split(".")[0]
    detail = one_line(str(error))[:300] or type(error).__name__
    for name, meaning in _FAILURES:
        if name in names:
            origin = f" in {library}" if library not in ("builtins", "hfo_analysis") else ""
            return (
                f"{command}: {meaning}{origin} ({type(error).__name__}: {detail}); the problem's numbers are "
                "probably out of the range this computation handles"
            )
    return f"{command}: internal error ({type(error).__name__}: {detail}); please report it (HFO_DEBUG=1 shows where)"
