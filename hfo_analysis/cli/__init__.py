"""The ``hfo`` command (also ``python -m hfo_analysis``).

Every command takes a problem file (TOML, README's problem file reference) and ``--json`` for one JSON object on
stdout. Bad input gives one line on stderr and exit status 2. Each sub-module of this package
registers one group of sub-commands; only the one a command line needs is imported.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Sequence

from .failures import Terminated, describe_failure, one_line, terminate_on_sigterm

__all__ = ["main", "run", "build_parser", "COMMANDS"]


#: Every sub-command, in the order of ``hfo --help``: the sub-module of this package that registers
#: it and the one-line summary it registers (shown by ``hfo --help`` without importing the module).
COMMANDS: dict[str, tuple[str, str]] = {
    "report": ("report", "the whole analysis as a LaTeX report (constants, hypotheses, verdicts, simulations, design)"),
    "simulate": ("simulate", "simulate H_FO (or H_FO^iota) exactly"),
    "constants": ("analysis", "the constants of Theorems 1 and 2 (H, rho, M, L, q, ell, d_U, r)"),
    "check": ("analysis", "check every hypothesis of the theorems, and the closed-loop verdict"),
    "design": ("design", "pre-feedback gain K making the certified r <= eta (Remark 5 of the paper)"),
    "margin": ("margins", "stability radius of A and the margin mu* along a direction E"),
    "worst-case": ("margins", "worst asymptotic error over norm-bounded A_hat, B_hat, H_hat"),
    "sweep": (
        "sweep",
        "evaluate the problem over a grid of --set values (simulate, constants, check, worst-case), on Dask",
    ),
    "plot": ("plot", "figures: error vs the bounds of Theorems 1-2, hybrid arc, r(rho'), design trade-off"),
    "table": ("table", "a LaTeX booktabs table of the constants, the hypotheses, a design or a sweep"),
    "robustness": (
        "robustness",
        "sampled estimate of the largest perturbation scale delta keeping solutions (tau, eps)-close (Thm. 3)",
    ),
    "new": ("new", "write a commented problem-file template that loads as it is"),
}


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr with exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"hfo: error: {one_line(message)}\n")
        raise SystemExit(2)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``hfo`` argument parser.

    Parameters
    ----------
    argv
        The arguments it will parse. Only the sub-module registering the command they name is
        imported; every other command is listed with its summary (:data:`COMMANDS`) but not
        registered, so ``hfo --help`` imports none of them. ``None``: every sub-command is
        registered.
    """
    from ..version import toolkit_version

    parser = _Parser(prog="hfo", description="Analysis and design of hybrid feedback optimization (H_FO).")
    parser.add_argument("--version", action="version", version=f"hfo {toolkit_version()}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    wanted = COMMANDS if argv is None else [arg for arg in argv[:1] if arg in COMMANDS]
    modules = dict.fromkeys(COMMANDS[name][0] for name in wanted)
    if modules:
        from .common import add_limits

    for module in modules:
        importlib.import_module(f".{module}", __package__).register(commands)
    for name, (module, summary) in COMMANDS.items():
        if module not in modules:
            commands.add_parser(name, help=summary)
        else:
            add_limits(commands.choices[name])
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
        args = build_parser(sys.argv[1:] if argv is None else list(argv)).parse_args(argv)
    except SystemExit as stop:  # --help, --version, or a bad argument (one line on stderr already)
        return int(stop.code or 0)
    from ..budget import check_plant, limits
    from ..errors import HFOError
    from ..outputs import OutputFiles
    from ..problem import load_problem
    from .common import declare_outputs, emit, limits_from_args

    try:
        with terminate_on_sigterm(), warnings.catch_warnings(record=True) as caught, OutputFiles() as outputs:
            warnings.simplefilter("default")
            with limits(limits_from_args(args)):
                declare_outputs(args, outputs)
                problem = None if getattr(args, "writes_problem", False) else load_problem(args.file)
                if problem is not None:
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
