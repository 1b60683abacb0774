"""``hfo report``: the whole analysis of a problem file as a compiled LaTeX report (the main job)."""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..model import Sampling
from ..problem import FOProblem
from ..semantics import DEFAULT_SEMANTICS, DEFAULT_T_END
from .common import add_json, add_output, add_problem_command, positive
from .progress import progress

if TYPE_CHECKING:
    from ..report.analysis import ReportOptions

__all__ = ["register"]


def _samplings(first: str) -> tuple[Sampling, ...]:
    """Every sampling semantics, ``first`` first (its hypothesis table and arc go in the report)."""
    main = Sampling(first)
    return (main, *[s for s in Sampling if s is not main])


def _report_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    from ..report.analysis import ReportOptions, analyse_problem
    from ..report.document import write_report

    t_end = args.t_end if args.t_end is not None else (10.0 if args.quick else DEFAULT_T_END)
    options = ReportOptions(
        t_end=t_end, reset=args.reset, samplings=_samplings(args.sampling), eta=args.eta, quick=args.quick
    )
    staged = args.outputs.staged(args.output)
    with progress("hfo report", args.json) as step:
        analysis = analyse_problem(problem, options, progress=step)
        step("writing the tables and figures" + ("" if args.no_pdf else ", pdflatex"))
        files = write_report(analysis, staged, compile_pdf=not args.no_pdf, command=_command_line(args, options))
    return {**analysis.to_dict(), "files": _relocated(files.to_dict(), staged, Path(args.output))}


def _relocated(value: Any, staged: Path, target: Path) -> Any:
    """``value`` with the staged directory's paths (relative or absolute) replaced by the target's."""
    if isinstance(value, dict):
        return {key: _relocated(item, staged, target) for key, item in value.items()}
    if isinstance(value, list):
        return [_relocated(item, staged, target) for item in value]
    if isinstance(value, str):
        for old, new in ((staged.resolve(), target.resolve()), (staged, target)):
            if value == str(old) or value.startswith(f"{old}/"):
                return str(new) + value[len(str(old)) :]
    return value


def _command_line(args: argparse.Namespace, options: ReportOptions) -> str:
    """The ``hfo report`` command that reproduces this report, every option spelled out."""
    words = ["hfo", "report", args.file, "-o", args.output, "--sampling", args.sampling]
    words += ["--t-end", f"{options.t_end:g}", "--reset", options.reset]
    words += ["--eta", f"{args.eta:g}"] if args.eta is not None else []
    words += ["--quick"] if args.quick else []
    words += ["--no-pdf"] if args.no_pdf else []
    return shlex.join(words)


def _report_human(result: dict[str, Any]) -> str:
    files = result["files"]
    head, *summary = result["summary"]
    lines = [f"hfo report: {head}", *[f"  - {line}" for line in summary]]
    lines.append(f"wrote {files['tex']} ({len(files['tables'])} tables, {len(files['figures'])} figures)")
    lines.append(f"compiled {files['pdf']}" if files["pdf"] else "no PDF: pdflatex is not installed (or --no-pdf)")
    return "\n".join(lines)


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``report``."""
    parser = add_problem_command(commands, "report")
    add_output(parser, "-o", "--output", kind="directory", required=True, help="output directory (created if missing)")
    parser.add_argument("--quick", action="store_true", help="skip the pre-feedback design; simulate to t = 10")
    parser.add_argument(
        "--sampling",
        choices=[s.value for s in Sampling],
        default="pre_jump",
        help="semantics of the detailed hypothesis table and arc (every semantics is analysed; default pre_jump)",
    )
    parser.add_argument(
        "--t-end",
        type=positive("time"),
        default=None,
        help="final time of the simulations (default 20; 10 with --quick)",
    )
    reset = DEFAULT_SEMANTICS.reset.spec
    parser.add_argument("--reset", default=reset, help=f"tau_c reset policy of the simulations (default {reset})")
    parser.add_argument(
        "--eta", type=positive("target radius"), default=None, help="target radius of the design (default r / 2)"
    )
    parser.add_argument("--no-pdf", action="store_true", help="write the LaTeX only, do not run pdflatex")
    add_json(parser)
    parser.set_defaults(run=_report_command, human=_report_human)
