"""``hfo simulate``: one exact simulation of H_FO (or H_FO^iota), its arc saved or plotted."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from ..problem import FOProblem
from ..simulate import simulate
from .common import (
    add_json,
    add_output,
    add_problem_command,
    add_semantics,
    add_t_end,
    count,
    format_vector,
    semantics_from_args,
)

__all__ = ["register"]

#: Formats of ``simulate --save``.
SAVE_SUFFIXES = (".npz", ".csv", ".mat")


def _simulate_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    semantics = semantics_from_args(args)
    arc = simulate(problem, args.t_end, j_max=args.j_max, perturbed=args.perturbed, semantics=semantics)
    x_opt = problem.optimum.x
    error = arc.error(x_opt)
    saved = None
    if args.save:
        _save_arc(arc, args.outputs.staged(args.save))
        saved = args.save
    if args.plot:
        from ..report.figures import plot_arc

        text = f"sampling={semantics.sampling}, reset={semantics.reset.spec}"
        text += ", perturbed" if args.perturbed else ""
        title = f"{problem.name or args.file}: {text}"
        plot_arc(
            arc,
            x_opt,
            args.outputs.staged(args.plot),
            title=title,
            u_opt=problem.optimum.u,
            input_set=problem.input_set,
        )
    kinds = np.array(arc.jump_kinds)
    return {
        "t_end": arc.t_final,
        "jumps": arc.jumps,
        "jumps_g1": int(np.sum(kinds == "G1")),
        "jumps_g2": int(np.sum(kinds == "G2")),
        "termination": arc.termination,
        "x_final": arc.x_final,
        "u_final": arc.u_final,
        "z_final": arc.z[-1],
        "x_opt": x_opt,
        "u_opt": problem.optimum.u,
        "error_final": float(error[-1]),
        "asymptotic_error": arc.asymptotic_error(x_opt, problem.timing.tau_max),
        **semantics.to_dict(),
        "perturbed": args.perturbed,
        "saved": saved,
        "plot": args.plot,
        "method": "exact event-driven simulation (closed-form event times, matrix-exponential flows)",
    }


def _save_arc(arc, path: Path) -> None:
    """Write the arc to ``path`` by its suffix (one layout: HybridArc's export methods)."""
    {".npz": arc.to_npz, ".csv": arc.to_csv, ".mat": arc.to_mat}[path.suffix.lower()](path)


def _simulate_human(result: dict[str, Any]) -> str:
    lines = [
        f"simulated H_FO{'^iota (perturbed)' if result['perturbed'] else ''} up to t = {result['t_end']:g}: "
        f"{result['jumps']} jumps ({result['jumps_g1']} gradient steps G1, {result['jumps_g2']} input changes G2)",
        f"  semantics: sampling={result['sampling']}, reset={result['reset']}, case3={result['case3']}",
        f"  x_final = {format_vector(result['x_final'])}",
        f"  u_final = {format_vector(result['u_final'])}   (u_opt = {format_vector(result['u_opt'])})",
        f"  ||x - x_opt|| at the end: {result['error_final']:.3e}"
        f" (asymptotic error, the largest over the last tau_max: {result['asymptotic_error']:.3e})",
    ]
    if result["saved"]:
        lines.append(
            f"wrote the arc to {result['saved']} (t, integer j, plant state x, u, ys, z, tau_c, tau_g, hybrid state "
            "zeta; HybridArc.from_npz/from_csv/from_mat read it back)"
        )
    if result["plot"]:
        lines.append(f"wrote the figure of the arc to {result['plot']}")
    return "\n".join(lines)


def _add_simulate(commands: argparse._SubParsersAction) -> None:
    parser = add_problem_command(commands, "simulate")
    add_t_end(parser)
    parser.add_argument("--j-max", type=count(0), default=None, help="maximum number of jumps")
    add_semantics(parser)
    parser.add_argument("--perturbed", action="store_true", help="simulate H_FO^iota with [perturbation]")
    add_output(
        parser,
        "--save",
        suffixes=SAVE_SUFFIXES,
        help="write the arc to .npz, .csv or .mat (t, j, plant state x, ..., hybrid state zeta)",
    )
    add_output(parser, "--plot", kind="figure", help="draw the arc and ||x - x_opt|| to a .png or .pdf")
    add_json(parser)
    parser.set_defaults(run=_simulate_command, human=_simulate_human)


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``simulate``."""
    _add_simulate(commands)
