"""The ``hfo`` command (also ``python -m hfo_analysis``).

Every command takes a problem file (TOML, DESIGN.md) and ``--json`` for one JSON object on
stdout. Bad input gives one line on stderr and exit status 2. Each sub-module of this package
registers one group of sub-commands; only the one a command line needs is imported.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

__all__ = ["main", "build_parser", "COMMANDS"]


#: Every sub-command, in the order of ``hfo --help``: the sub-module of this package that registers
#: it and the one-line summary it registers (shown by ``hfo --help`` without importing the module).
COMMANDS: dict[str, tuple[str, str]] = {
    "report": ("report", "the whole analysis as a LaTeX report (constants, hypotheses, verdicts, simulations, design)"),
    "simulate": ("analysis", "simulate H_FO (or H_FO^iota) exactly"),
    "constants": ("analysis", "the constants of Theorems 1 and 2 (H, rho, M, L, q, ell, d_U, r)"),
    "check": ("analysis", "check every hypothesis of the theorems, and the closed-loop verdict"),
    "design": ("design", "pre-feedback gain K making the certified r <= eta (Remark 4 of the paper)"),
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
        sys.stderr.write(f"hfo: error: {message}\n")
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
    for module in modules:
        importlib.import_module(f".{module}", __package__).register(commands)
    for name, (module, summary) in COMMANDS.items():
        if module not in modules:
            commands.add_parser(name, help=summary)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hfo``; returns the exit status (0 success, 2 bad input or failed solver)."""
    args = build_parser(sys.argv[1:] if argv is None else list(argv)).parse_args(argv)
    from ..errors import HFOError
    from ..problem import load_problem
    from .common import emit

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
