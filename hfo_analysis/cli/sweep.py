"""``hfo sweep``: evaluate a problem over the Cartesian product of ``--set`` axes, on Dask."""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path
from typing import IO, Any

from ..budget import check_simulation
from ..problem import FOProblem
from ..sweep import ROW_FIELDS, WHATS, SweepInterrupted, parse_set, run_sweep
from .common import (
    add_command,
    add_json,
    add_output,
    add_semantics,
    add_t_end,
    emit,
    non_negative,
    semantics_from_args,
)

__all__ = ["register"]


def _columns(rows: list[dict[str, Any]], keys: list[str]) -> list[str]:
    """Swept keys, the fixed row fields, then every other field in order of appearance."""
    columns = [*keys, *(field for field in ROW_FIELDS if field not in keys)]
    for row in rows:
        columns += [name for name in row if name not in columns]
    return columns


def _csv_value(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return value


def _csv_row(row: dict[str, Any]) -> dict[str, Any]:
    return {key: _csv_value(value) for key, value in row.items()}


class _CsvStream:
    """Rows appended to ``path`` as they finish (flushed), rewritten in point order at the end.

    The file is created at the first row, so a sweep rejected before it starts writes nothing. A row
    with a column the header lacks (the first ok row after failed ones, say) rewrites the file with
    every row so far, so that a partial file never drops a column.
    """

    def __init__(self, path: Path, keys: list[str]) -> None:
        self.path, self.keys = Path(path), keys
        self.rows: list[dict[str, Any]] = []
        self.columns: list[str] = []
        self.handle: IO[str] | None = None
        self.writer: csv.DictWriter | None = None

    def _rewrite(self, rows: list[dict[str, Any]]) -> None:
        self.close()
        self.columns = _columns(rows, self.keys)
        self.handle = self.path.open("w", newline="")
        self.writer = csv.DictWriter(self.handle, fieldnames=self.columns)
        self.writer.writeheader()
        self.writer.writerows(_csv_row(row) for row in rows)
        self.handle.flush()

    def add(self, row: dict[str, Any]) -> None:
        self.rows.append(row)
        if self.writer is None or any(name not in self.columns for name in row):
            self._rewrite(self.rows)
        else:
            self.writer.writerow(_csv_row(row))
            self.handle.flush()

    def finish(self, rows: list[dict[str, Any]]) -> None:
        """Rewrite the file with ``rows`` (point order) and close it."""
        self._rewrite(rows)
        self.close()

    def close(self) -> None:
        if self.handle is not None:
            self.handle.close()
            self.handle, self.writer = None, None


def _write_latex(path: Path, rows: list[dict[str, Any]], keys: list[str]) -> None:
    from ..report.latex import sweep_table

    path.write_text(sweep_table(rows, keys))


def _sweep_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    from tqdm import tqdm  # here, not at import: every hfo command imports this module

    axes = [parse_set(spec) for spec in args.set]
    if args.what == "simulate":  # refused for the base problem: refused up front, not point by point
        check_simulation(problem, args.t_end, perturbed=problem.perturbation is not None and not args.nominal)
    keys = [key for axis in axes for key in axis.keys]
    points = math.prod(len(axis.values) for axis in axes)
    stream = _CsvStream(args.outputs.staged(args.csv), keys) if args.csv else None
    enabled = args.progress or sys.stderr.isatty()
    progress = tqdm(total=points, file=sys.stderr, unit="point", desc="hfo sweep", leave=False, disable=not enabled)

    def on_row(row: dict[str, Any]) -> None:
        if stream is not None:
            stream.add(row)
        progress.update(1)

    semantics = semantics_from_args(args).to_dict()
    options = {
        **semantics,
        "t_end": args.t_end,
        "nominal": args.nominal,
        "delta_A": args.delta_A,
        "delta_B": args.delta_B,
        "delta_H": args.delta_H,
    }
    interrupted = False
    try:
        rows = run_sweep(
            problem,
            args.set,
            what=args.what,
            scheduler=args.scheduler,
            on_row=on_row,
            **options,
        )
    except SweepInterrupted as stop:
        rows, interrupted = stop.rows, True
    finally:
        progress.close()
        if stream is not None:
            stream.close()
    if stream is not None:
        stream.finish(rows)
    if args.latex:
        _write_latex(args.outputs.staged(args.latex), rows, keys)
    result = {
        "rows": rows,
        "keys": keys,
        "what": args.what,
        "scheduler": args.scheduler,
        "points": points,
        "finished": len(rows),
        "failed": sum(row["status"] == "failed" for row in rows),
        "interrupted": interrupted,
        **semantics,
        "perturbed": problem.perturbation is not None and not args.nominal,
        "t_end": args.t_end if args.what == "simulate" else None,
    }
    if interrupted:
        written = [f"--{name} {getattr(args, name)}" for name in ("csv", "latex") if getattr(args, name)]
        where = f", written to {' and '.join(written)}" if written else ""
        args.outputs.commit()  # the finished rows are kept
        sys.stderr.write(f"hfo: sweep interrupted: {len(rows)} of {points} points finished{where}\n")
        emit(result, args.json, _sweep_human)
        raise SystemExit(130)
    return result


def _format(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _cell(row: dict[str, Any], column: str) -> str:
    """A table cell; a negative abscissa of a matrix that is not Hurwitz is zero within the tolerance."""
    value = row.get(column)
    if column == "spectral_abscissa" and row.get("hurwitz") is False and isinstance(value, float) and value < 0:
        return f"0 (within tol., {value:.2g})"
    return _format(value)


def _sweep_human(result: dict[str, Any]) -> str:
    rows, keys, what = result["rows"], result["keys"], result["what"]
    columns = ["index", *keys]
    if what == "simulate":
        columns += ["asymptotic_error", "error_final"]
    if what == "worst-case":
        columns.append("fixed_point_error")
    columns += ["r", "hurwitz", "spectral_abscissa", "closed_loop_convergence"]
    if what == "check":
        columns.append("all_hold")
    columns.append("status")
    headers = {
        "index": "#",
        "asymptotic_error": "asymptotic error",
        "fixed_point_error": "worst error",
        "error_final": "error at t_end",
        "spectral_abscissa": "abscissa",
        "closed_loop_convergence": "converges",
    }
    table = [[headers.get(column, column) for column in columns]]
    table += [[_cell(row, column) for column in columns] for row in rows]
    widths = [max(len(line[i]) for line in table) for i in range(len(columns))]
    model = "H_FO^iota (perturbed)" if result["perturbed"] else "H_FO (nominal)"
    horizon = f", t_end = {result['t_end']:g}" if result["t_end"] is not None else ""
    lines = [
        f"sweep of {result['finished']} of {result['points']} points, what={what}, model {model}, "
        f"sampling={result['sampling']}{horizon}, scheduler={result['scheduler']}"
        + (f"; {result['failed']} failed" if result["failed"] else "")
    ]
    lines += ["  " + "  ".join(cell.rjust(width) for cell, width in zip(line, widths, strict=True)) for line in table]
    notes = [(row["index"], row["message"]) for row in rows if row.get("message")]
    if notes:
        lines.append("messages:")
        lines += [f"  #{index}: {message}" for index, message in notes]
    return "\n".join(lines)


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``sweep``."""
    parser = add_command(
        commands,
        "sweep",
        description=(
            "Evaluate the problem at every point of the Cartesian product of the --set axes. The perturbed model "
            "H_FO^iota is simulated and checked when the problem has a [perturbation] section (unless --nominal); "
            "errors are measured against the nominal optimum x_tilde."
        ),
    )
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument(
        "--set",
        action="append",
        required=True,
        metavar="KEY=v1,v2,...",
        help="a sweep axis: a dotted problem-file key (perturbation.scale, timing.tau_max, ...) and its values; "
        "K1+K2=v1,... ties keys to one value list; repeat for a Cartesian product",
    )
    parser.add_argument("--what", choices=WHATS, default="simulate", help="what to evaluate (default: simulate)")
    parser.add_argument(
        "--scheduler",
        default="local",
        help="local (in-process Dask, default), processes (a local Dask cluster, one worker per core) "
        "or the address tcp://host:port of a running Dask scheduler",
    )
    add_semantics(parser)
    add_t_end(parser, "--what simulate; ")
    parser.add_argument("--nominal", action="store_true", help="simulate and check H_FO even with a [perturbation]")
    for name in ("A", "B", "H"):
        parser.add_argument(
            f"--delta-{name}",
            dest=f"delta_{name}",
            type=non_negative("bound"),
            default=0.1,
            help=f"--what worst-case: bound on ||{name}_hat||_F (default 0.1; sweep it with --set delta_{name}=...)",
        )
    parser.add_argument("--progress", action="store_true", help="progress bar on stderr even when it is not a TTY")
    add_output(
        parser,
        "--csv",
        metavar="OUT",
        help="write the rows to a CSV file (streamed to a hidden file beside it as points finish, renamed at the end)",
    )
    add_output(parser, "--latex", metavar="OUT", help="write the rows as a booktabs LaTeX table")
    add_json(parser)
    parser.set_defaults(run=_sweep_command, human=_sweep_human)
