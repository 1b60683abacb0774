"""``hfo simulate``, ``hfo constants`` and ``hfo check``: the analysis of one problem file."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from ..constants import compute_constants
from ..hypotheses import check_hypotheses
from ..problem import FOProblem
from ..simulate import simulate
from .common import (
    add_case3,
    add_command,
    add_json,
    add_output,
    add_reset,
    add_sampling,
    count,
    format_number,
    format_vector,
)

__all__ = ["register"]

#: Formats of ``simulate --save``.
SAVE_SUFFIXES = (".npz", ".csv", ".mat")


# -- simulate --------------------------------------------------------------------------------------


def _simulate_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    arc = simulate(
        problem,
        args.t_end,
        j_max=args.j_max,
        sampling=args.sampling,
        reset=args.reset,
        seed=args.seed,
        case3=args.case3,
        perturbed=args.perturbed,
    )
    x_opt = problem.optimum.x
    error = arc.error(x_opt)
    saved = None
    if args.save:
        _save_arc(arc, args.outputs.staged(args.save))
        saved = args.save
    if args.plot:
        from ..report.figures import plot_arc

        semantics = f"sampling={args.sampling}, reset={args.reset}" + (", perturbed" if args.perturbed else "")
        title = f"{problem.name or args.file}: {semantics}"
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
        "error_max_last_period": arc.late_error(x_opt, problem.timing.tau_max)[1],
        "sampling": args.sampling,
        "reset": args.reset,
        "seed": args.seed,
        "case3": args.case3,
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
        f" (largest over the last tau_max: {result['error_max_last_period']:.3e})",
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
    parser = add_command(commands, "simulate")
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument("--t-end", type=float, required=True, help="final ordinary time")
    parser.add_argument("--j-max", type=count(0), default=None, help="maximum number of jumps")
    add_sampling(parser)
    add_reset(parser)
    add_case3(parser)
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


# -- constants -------------------------------------------------------------------------------------


def _constants_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    return compute_constants(problem).to_dict()


def _status(certified: bool) -> str:
    return "[certified]" if certified else "[estimate]"


def _first_clause(method: str) -> str:
    """The first clause of a provenance text (the whole text is in ``--json``)."""
    return method.split("; ")[0].split(": ")[0]


def _constants_human(result: dict[str, Any]) -> str:
    def line(name: str, value: str, status: str, how: str) -> str:
        return f"  {name:<13} {value:<18} {status:<14} {how}"

    g = format_number
    provenance = result["provenance"]
    lines = [
        "constants of Theorems 1 and 2 (hfo constants; add --json for every field and its provenance)",
        line("H", format_vector(result["H"]), "[float]", "-Psi A^-1 B (LU solve)"),
        line("u_opt", format_vector(result["u_opt"]), "[float]", "problem (4), QP with cvxpy + Clarabel"),
        line("x_opt", format_vector(result["x_opt"]), "[float]", "x_tilde = -A^-1 B u_tilde"),
        line("rho", g(result["rho"]), "[float]", "min |Re lambda(A)| (the rate rho of Theorem 1)"),
        line(
            "defective",
            "yes" if result["defective"] else "no",
            "[numerical]",
            f"slowest eigenvalues: algebraic multiplicity {result['algebraic_multiplicity']}, geometric "
            f"{result['geometric_multiplicity']}; eigenvector basis condition {g(result['eigenvector_condition'])}",
        ),
        line(
            "rho_used",
            g(result["rho_used"], rounding="down"),
            _status(result["M_certified"]),
            f"rho'/rho = {g(result['rate_ratio'], 4)}, chosen to minimise r",
        ),
        line(
            "M",
            g(result["M"], rounding="up"),
            _status(result["M_certified"]),
            _first_clause(provenance["M"]["method"]),
        ),
        line(
            "M_sampled",
            g(result["M_sampled"]),
            "[estimate]",
            f"sup of ||e^(At)|| e^(rho' t) sampled (max at t = {g(result['M_sampled_t'], 4)}); lower bound of best M",
        ),
        line("||B||", g(result["norm_B"]), "[float]", "spectral norm"),
        line("L", g(result["L"]), "[float]", "lambda_max(Qu + H^T Qy H) (L of Theorem 1)"),
        line("mu_u", g(result["mu_u"]), "[float]", "lambda_min(Qu)"),
        line(
            "q",
            g(result["q"]),
            "[float]",
            f"1 - 2 gamma mu_u + gamma^2 L^2; in (0, 1): {'yes' if result['q_in_unit_interval'] else 'NO'}",
        ),
        line(
            "contraction",
            g(result["contraction_factor"]),
            "[float]",
            f"||I - gamma Qu||, sound factor per inner iteration (sqrt(q) = {g(result['sqrt_q'])})",
        ),
        line(
            "gamma",
            g(result["gamma"]),
            "[data]",
            f"paper: < 2/(mu_u+L) = {g(result['gamma_max_paper'])}; q < 1 iff < 2 mu_u/L^2 = "
            f"{g(result['gamma_max_q'])}; contraction < 1 iff < {g(result['gamma_max_contraction'])}",
        ),
        line("ell", str(result["ell"]), "[data]", "largest ell with ell tau_comp <= tau_min (Assumption 2)"),
        line("d_U", g(result["d_U"]), "[exact]" if result["d_U_exact"] else "[upper bound]", "diameter of U"),
    ]
    for key in ("r", "r_proof", "r_global", "r_sound", "r_any_input"):
        upper = result[f"{key}_certified_upper"]
        how = "upper bound by ball arithmetic" if result["r_certified"] else "upper bound, NOT certified"
        lines.append(
            line(
                key,
                f"<= {g(upper, rounding='up')}",
                _status(result["r_certified"]),
                f"{how} (formula {g(result[key])})",
            )
        )
    if not result["theorem1_applies"]:
        lines.append("  Theorem 1 does NOT apply to this problem (see the notes).")
    lines += ["notes:"] + [f"  - {note}" for note in result["notes"]]
    return "\n".join(lines)


def _add_constants(commands: argparse._SubParsersAction) -> None:
    parser = add_command(commands, "constants")
    parser.add_argument("file", help="problem file (TOML)")
    add_json(parser)
    parser.set_defaults(run=_constants_command, human=_constants_human)


# -- check ---------------------------------------------------------------------------------------


def _check_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    return check_hypotheses(problem, sampling=args.sampling, case3=args.case3).to_dict()


def _check_human(result: dict[str, Any]) -> str:
    marks = {True: "holds", False: "FAILS", None: "undecided"}
    lines = [f"hypotheses (hfo check, sampling={result['sampling']}, case3={result['case3']}):"]
    for check in result["checks"]:
        mark = marks[check["holds"]] if check["holds"] is not None or check["id"] in result["not_holding"] else "n/a"
        lines.append(f"  {check['id']:<34} {mark:<9} {check['detail']}")
    failing = result["not_holding"]
    verdict = "every hypothesis holds" if result["all_hold"] else "not all hold: " + ", ".join(failing)
    lines.append(f"  => {verdict}")
    return "\n".join(lines)


def _add_check(commands: argparse._SubParsersAction) -> None:
    parser = add_command(commands, "check")
    parser.add_argument("file", help="problem file (TOML)")
    add_sampling(parser)
    add_case3(parser)
    add_json(parser)
    parser.set_defaults(run=_check_command, human=_check_human)


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``simulate``, ``constants`` and ``check``."""
    _add_simulate(commands)
    _add_constants(commands)
    _add_check(commands)
