"""``hfo table``: a LaTeX (booktabs) table of the constants, the hypotheses, a design or a sweep."""

from __future__ import annotations

import argparse
from typing import Any

from ..design import DESIGN_METHODS
from ..errors import ProblemError
from ..problem import FOProblem
from ..report.latex import check_table, constants_table, design_table, sweep_table
from .common import add_case3, add_command, add_json, add_output, add_sampling, count, positive

__all__ = ["register"]

KINDS = ("constants", "check", "sweep", "design")

#: Options that only one kind takes (their default is None, so a misplaced one is detected).
_KIND_OF_OPTION = {"eta": "design", "method": "design", "set": "sweep", "what": "sweep"}


def _table_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    for option, kind in _KIND_OF_OPTION.items():
        if getattr(args, option) is not None and args.kind != kind:
            raise ProblemError(f"table: --{option} applies only to --kind {kind}, not --kind {args.kind}")
    style = {"caption": args.caption, "label": args.label, "floating": args.float}
    if args.kind == "constants":
        from ..constants import compute_constants

        data: dict[str, Any] = compute_constants(problem).to_dict()
        latex = constants_table(data, digits=args.digits, **style)
    elif args.kind == "check":
        from ..hypotheses import check_hypotheses

        data = check_hypotheses(problem, sampling=args.sampling, case3=args.case3).to_dict()
        latex = check_table(data, **style)
    elif args.kind == "design":
        from ..design import design_prefeedback

        if args.eta is None:
            raise ProblemError("table --kind design: --eta is required (the target radius eta > 0)")
        data = design_prefeedback(problem, args.eta, method=args.method or "auto").to_dict()
        latex = design_table(data, digits=args.digits, **style)
    else:
        from ..sweep import parse_set, run_sweep

        if not args.set:
            raise ProblemError("table --kind sweep: give at least one --set KEY=v1,v2,...")
        keys = [key for spec in args.set for key in parse_set(spec).keys]
        options = {} if args.what is None else {"what": args.what}
        rows = run_sweep(problem, args.set, sampling=args.sampling, scheduler="local", case3=args.case3, **options)
        data = {"keys": keys, "rows": rows}
        latex = sweep_table(rows, keys, digits=args.digits, **style)
    path = None
    if args.output:
        args.outputs.staged(args.output).write_text(latex)
        path = args.output
    return {"kind": args.kind, "path": path, "latex": latex, "data": data}


def _table_human(result: dict[str, Any]) -> str:
    if result["path"] is None:
        return result["latex"].rstrip("\n")
    lines = result["latex"].count("\n")
    return f"wrote the {result['kind']} table ({lines} lines of LaTeX) to {result['path']}"


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``table``."""
    parser = add_command(
        commands,
        "table",
        description="Print (or write with -o) a booktabs tabular; it needs \\usepackage{booktabs,array,amsmath}. "
        "Certified numbers carry a dagger and are rounded outward; sampled estimates an asterisk. Without "
        "--float, --caption and --label become '% caption:' / '% label:' comment lines.",
    )
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument("--kind", choices=KINDS, required=True, help="which table")
    add_output(parser, "-o", "--output", metavar="OUT.tex", help="write the table to this file")
    parser.add_argument("--float", action="store_true", help="wrap the tabular in a table float")
    parser.add_argument("--caption", help="caption (LaTeX source, used verbatim)")
    parser.add_argument("--label", help="label (LaTeX \\label key)")
    parser.add_argument("--digits", type=count(1, 17), default=4, help="significant figures (default 4, at most 17)")
    add_sampling(parser, "value of y_s at an input change, for --kind check and sweep (default: pre_jump)")
    add_case3(parser, "order of G1 and G2 when both timers are zero, for --kind check and sweep (default g1_first)")
    parser.add_argument(
        "--eta", type=positive("target radius"), help="target radius eta > 0 (--kind design, required there)"
    )
    parser.add_argument("--method", choices=list(DESIGN_METHODS), help="design method for --kind design (default auto)")
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=v1,v2",
        help="a swept key and its values (--kind sweep, repeatable; K1+K2=... sweeps two keys together)",
    )
    parser.add_argument("--what", help="what each sweep point computes (--kind sweep; default: run_sweep's)")
    add_json(parser)
    parser.set_defaults(run=_table_command, human=_table_human)
