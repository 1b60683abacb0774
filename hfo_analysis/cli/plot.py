"""``hfo plot``: the figures of one problem file (error vs the bounds, hybrid arc, r(rho'), design trade-off).

The command computes the data (simulation, constants, rate curve, design) and hands it to the
figure functions of :mod:`hfo_analysis.report.figures`, which ``hfo report`` reuses.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..design import DESIGN_METHODS
from ..errors import ProblemError
from ..problem import FOProblem
from .common import (
    add_json,
    add_output,
    add_problem_command,
    add_semantics,
    add_t_end,
    positive,
    semantics_from_args,
)

if TYPE_CHECKING:
    from ..arc import HybridArc

__all__ = ["register"]

KINDS = ("error", "arc", "bound", "tradeoff")


def _title(problem: FOProblem, args: argparse.Namespace) -> str:
    return problem.name or Path(args.file).stem


def _semantics(args: argparse.Namespace) -> str:
    semantics = semantics_from_args(args)
    return f"sampling={semantics.sampling}, reset={semantics.reset.spec}, case3={semantics.case3}"


def _simulate(problem: FOProblem, args: argparse.Namespace, perturbed: bool) -> HybridArc:
    from ..simulate import simulate

    return simulate(problem, args.t_end, perturbed=perturbed, semantics=semantics_from_args(args))


def _error(args: argparse.Namespace, problem: FOProblem, path: Path) -> dict[str, Any]:
    from ..constants import compute_constants, state_error_bound
    from ..report.figures import plot_error

    constants = compute_constants(problem)
    x_opt = problem.optimum.x
    labels = {False: r"nominal $\mathcal{H}_{FO}$", True: r"perturbed $\mathcal{H}_{FO}^{\iota}$"}
    which = (False, True) if args.both else (args.perturbed,)
    arcs = {perturbed: _simulate(problem, args, perturbed) for perturbed in which}
    plot_error(
        {labels[p]: arc for p, arc in arcs.items()},
        x_opt,
        constants,
        path,
        title=f"{_title(problem, args)}: {_semantics(args)}",
        contraction=args.contraction,
        reference=frozenset({labels[True]}),
    )
    runs = []
    for perturbed, arc in arcs.items():
        error = arc.error(x_opt)
        t = np.array([arc.t_final])
        runs.append(
            {
                "perturbed": perturbed,
                "jumps": arc.jumps,
                "error_initial": float(error[0]),
                "error_final": float(error[-1]),
                "error_min": float(np.min(error)),
                "asymptotic_error": arc.asymptotic_error(x_opt, problem.timing.tau_max),
                "theorem1_bound_final": float(
                    state_error_bound(constants, t, float(error[0]), theorem=1, contraction=args.contraction)[0]
                ),
                "theorem2_bound_final": float(
                    state_error_bound(constants, t, float(error[0]), theorem=2, contraction=args.contraction)[0]
                ),
            }
        )
    return {
        "runs": runs,
        "r": constants.radii.r,
        "r_proof": constants.radii.r_proof,
        "r_global": constants.radii.r_global,
        "rho": constants.rho,
        "rho_used": constants.rho_used,
        "M": constants.M,
        "M_certified": constants.bound.certified,
        "q": constants.steps.q,
        "theorem1_applies": constants.theorem1_applies,
        "contraction": args.contraction,
    }


def _arc(args: argparse.Namespace, problem: FOProblem, path: Path) -> dict[str, Any]:
    from ..report.figures import plot_arc

    arc = _simulate(problem, args, args.perturbed)
    x_opt = problem.optimum.x
    semantics = _semantics(args) + (", perturbed" if args.perturbed else "")
    plot_arc(
        arc,
        x_opt,
        path,
        title=f"{_title(problem, args)}: {semantics}",
        versus=args.versus,
        u_opt=problem.optimum.u,
        input_set=problem.input_set,
    )
    error = arc.error(x_opt)
    return {
        "versus": args.versus,
        "perturbed": args.perturbed,
        "t_end": arc.t_final,
        "jumps": arc.jumps,
        "u_final": arc.u_final,
        "x_final": arc.x_final,
        "error_final": float(error[-1]),
    }


def _bound(args: argparse.Namespace, problem: FOProblem, path: Path) -> dict[str, Any]:
    from ..constants import compute_constants, rate_curve
    from ..report.figures import plot_bound

    constants = compute_constants(problem)
    curve = rate_curve(problem.plant.A, constants)
    plot_bound(curve, constants, path, title=_title(problem, args))
    best = int(np.argmin(curve.r))
    return {
        "rho": constants.rho,
        "defective": constants.spectrum.defective,
        "rho_used": constants.rho_used,
        "rate_ratio": constants.rho_used / constants.rho,
        "M": constants.M,
        "M_certified": constants.bound.certified,
        "r": constants.radii.r,
        "r_certified": constants.radii.certified,
        "grid_points": int(curve.rates.size),
        "grid_best_rate": float(curve.rates[best]),
        "grid_best_r": float(curve.r[best]),
        "grid_best_M": float(curve.M[best]),
        "method": curve.method,
    }


def _tradeoff(args: argparse.Namespace, problem: FOProblem, path: Path) -> dict[str, Any]:
    from ..design import design_prefeedback
    from ..report.figures import plot_tradeoff

    design = design_prefeedback(problem, args.eta, method=args.method)
    plot_tradeoff(design, path, title=_title(problem, args))
    points = design.tradeoff
    screened = [p for p in points if not p.certified and np.isfinite(p.r)]
    return {
        "eta": design.eta,
        "design_method": design.design_method,
        "achieved": design.achieved,
        "r": design.r,
        "r_certified_upper": design.r_certified_upper,
        "r_certified": design.constants.radii.certified,
        "M": design.constants.M,
        "decay_rate": design.constants.rho,
        "r_open_loop": None if design.open_loop is None else design.open_loop.radii.r,
        "points": len(points),
        "screen_evaluations": design.screen_evaluations,
        "certified_points": sum(p.certified for p in points),
        "r_min_screened": min((p.r for p in screened), default=None),
        "M_max_screened": max((p.M for p in screened), default=None),
        "limits": list(design.limits),
    }


COMMANDS = {"error": _error, "arc": _arc, "bound": _bound, "tradeoff": _tradeoff}


def _plot_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    if args.both and args.kind != "error":
        raise ProblemError("--both: only --kind error draws two runs side by side")
    if (args.perturbed or args.both) and args.kind in ("error", "arc") and problem.perturbation is None:
        flag = "--both" if args.both else "--perturbed"
        raise ProblemError(f"{flag}: the problem file has no [perturbation] section (needed for H_FO^iota)")
    staged = args.outputs.staged(args.output)
    result = COMMANDS[args.kind](args, problem, staged)
    simulated = semantics_from_args(args).to_dict() if args.kind in ("error", "arc") else {}
    return {"path": args.output, "kind": args.kind, "size_bytes": staged.stat().st_size, **result, **simulated}


def _plot_human(result: dict[str, Any]) -> str:
    g = "{:.6g}".format
    lines = [f"wrote {result['path']} ({result['kind']}, {result['size_bytes']} bytes)"]
    kind = result["kind"]
    if kind == "error":
        for run in result["runs"]:
            name = "perturbed H_FO^iota" if run["perturbed"] else "nominal H_FO"
            lines.append(
                f"  {name}: ||x - x_opt|| from {g(run['error_initial'])} to {g(run['error_final'])} "
                f"(Theorem 1 bound at the end {g(run['theorem1_bound_final'])})"
            )
        applies = "" if result["theorem1_applies"] else " (Theorem 1's hypotheses fail: the bounds are not proved)"
        lines.append(f"  r = {g(result['r'])}, r_proof = {g(result['r_proof'])}{applies}")
    elif kind == "arc":
        lines.append(
            f"  {result['jumps']} jumps up to t = {g(result['t_end'])}, final error {g(result['error_final'])}"
        )
    elif kind == "bound":
        lines.append(
            f"  rho_used = {g(result['rho_used'])} (rho = {g(result['rho'])}), M = {g(result['M'])}, "
            f"r = {g(result['r'])}; best of the {result['grid_points']} grid rates: "
            f"{g(result['grid_best_rate'])} (r = {g(result['grid_best_r'])})"
        )
    else:
        status = "reached" if result["achieved"] else "NOT reached"
        open_loop = "A not Hurwitz" if result["r_open_loop"] is None else g(result["r_open_loop"])
        lines.append(
            f"  eta = {g(result['eta'])} {status}: best design r = {g(result['r'])} ("
            + ("certified upper bound" if result["r_certified"] else "upper bound, NOT certified:")
            + f" {g(result['r_certified_upper'])}; open loop {open_loop}), "
            f"{result['screen_evaluations']} gains screened (as hfo design counts them), "
            f"{result['certified_points']} points certified"
        )
    return "\n".join(lines)


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``plot``."""
    parser = add_problem_command(commands, "plot")
    parser.add_argument(
        "--kind",
        choices=KINDS,
        required=True,
        help="error: ||x - x_opt|| vs t with the Theorem 1/2 bounds and r (Figure 1); arc: the hybrid arc; "
        "bound: r and M vs the rate rho'; tradeoff: r and M vs the closed-loop decay rate (Remark 5)",
    )
    add_output(parser, "-o", "--output", kind="figure", required=True, help="output file, .png or .pdf")
    add_t_end(parser, "error, arc; ")
    add_semantics(
        parser,
        "value of y_s at an input change (error, arc; default pre_jump, the jump map G2 as written, which ends in "
        "a limit cycle on Section VI; post_jump reproduces the paper's Figure 1)",
    )
    parser.add_argument("--perturbed", action="store_true", help="simulate H_FO^iota with [perturbation]")
    parser.add_argument(
        "--both", action="store_true", help="error: nominal and perturbed runs side by side (Figure 1 of the paper)"
    )
    parser.add_argument(
        "--contraction",
        choices=["paper", "sound"],
        default="paper",
        help="error: per-iteration factor of the bounds, the paper's q^(ell/2) or the sound ||I - gamma Qu||^ell",
    )
    parser.add_argument(
        "--versus", choices=["t", "j"], default="t", help="arc: abscissa, ordinary time t or jump counter j"
    )
    parser.add_argument(
        "--eta", type=positive("target radius"), default=1.0, help="tradeoff: target radius eta (default 1)"
    )
    parser.add_argument("--method", choices=list(DESIGN_METHODS), default="auto", help="tradeoff: design method")
    add_json(parser)
    parser.set_defaults(run=_plot_command, human=_plot_human)
