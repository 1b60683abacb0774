"""The ``hfo`` command (also ``python -m hfo_analysis``).

Every command takes a problem file (TOML, DESIGN.md) and ``--json`` for one JSON object on
stdout. Bad input gives one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .constants import compute_constants
from .errors import HFOError, ProblemError
from .hypotheses import check_hypotheses
from .model import Case3Order, Sampling
from .problem import FOProblem, load_problem
from .simulate import simulate

__all__ = ["main", "build_parser"]


def _jsonable(value: Any) -> Any:
    """Convert numpy values (recursively) into JSON-serialisable Python values."""
    if isinstance(value, dict):
        return {key: _jsonable(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(item) for item in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        number = float(value)
        return number if np.isfinite(number) else str(number)
    return value


def _emit(result: dict[str, Any], as_json: bool, human: Callable[[dict[str, Any]], str]) -> None:
    print(json.dumps(_jsonable(result)) if as_json else human(result))


def _format_vector(values: Any) -> str:
    return "[" + ", ".join(f"{float(v):.6g}" for v in np.ravel(values)) + "]"


def _add_sampling(
    parser: argparse.ArgumentParser,
    help: str = "value of y_s at an input change (default: pre_jump, eq. (g2def) as written)",
) -> None:
    parser.add_argument("--sampling", choices=[s.value for s in Sampling], default="pre_jump", help=help)


def _add_case3(
    parser: argparse.ArgumentParser, help: str = "order of G1 and G2 when both timers are zero (default g1_first)"
) -> None:
    parser.add_argument("--case3", choices=[c.value for c in Case3Order], default="g1_first", help=help)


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
    if args.save:
        _save_arc(arc, args.save)
    if args.plot:
        from .report.figures import plot_arc

        semantics = f"sampling={args.sampling}, reset={args.reset}" + (", perturbed" if args.perturbed else "")
        plot_arc(arc, x_opt, args.plot, title=f"{problem.name or args.file}: {semantics}")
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
        "error_max_last_period": float(np.max(error[arc.t >= arc.t_final - problem.timing.tau_max])),
        "sampling": args.sampling,
        "reset": args.reset,
        "seed": args.seed,
        "case3": args.case3,
        "perturbed": args.perturbed,
        "method": "exact event-driven simulation (closed-form event times, matrix-exponential flows)",
    }


def _save_arc(arc, path: str) -> None:
    if path.endswith(".npz"):
        arc.to_npz(path)
    elif path.endswith(".csv"):
        arc.to_csv(path)
    elif path.endswith(".mat"):
        arc.to_mat(path)
    else:
        raise ProblemError(f"--save: expected a file ending in .npz, .csv or .mat, found {path!r}")


def _simulate_human(result: dict[str, Any]) -> str:
    lines = [
        f"simulated H_FO{'^iota (perturbed)' if result['perturbed'] else ''} up to t = {result['t_end']:g}: "
        f"{result['jumps']} jumps ({result['jumps_g1']} gradient steps G1, {result['jumps_g2']} input changes G2)",
        f"  semantics: sampling={result['sampling']}, reset={result['reset']}, case3={result['case3']}",
        f"  x_final = {_format_vector(result['x_final'])}",
        f"  u_final = {_format_vector(result['u_final'])}   (u_opt = {_format_vector(result['u_opt'])})",
        f"  ||x - x_opt|| at the end: {result['error_final']:.3e}"
        f" (largest over the last tau_max: {result['error_max_last_period']:.3e})",
    ]
    return "\n".join(lines)


def _add_simulate(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser("simulate", help="simulate H_FO (or H_FO^iota) exactly")
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument("--t-end", type=float, required=True, help="final ordinary time")
    parser.add_argument("--j-max", type=int, default=None, help="maximum number of jumps")
    _add_sampling(parser)
    parser.add_argument(
        "--reset", default="min", help="tau_c reset: min, max, mid, random, or comma-separated values (default: min)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of --reset random (default 0)")
    _add_case3(parser)
    parser.add_argument("--perturbed", action="store_true", help="simulate H_FO^iota with [perturbation]")
    parser.add_argument("--save", help="write the arc to .npz, .csv or .mat (HyEQ layout)")
    parser.add_argument("--plot", help="draw the arc and ||x - x_opt|| to a .png or .pdf")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=_simulate_command, human=_simulate_human)


# -- constants -------------------------------------------------------------------------------------


def _constants_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    return compute_constants(problem).to_dict()


def _status(certified: bool) -> str:
    return "[certified]" if certified else "[not certified]"


def _constants_human(result: dict[str, Any]) -> str:
    def line(name: str, value: str, status: str, how: str) -> str:
        return f"  {name:<13} {value:<26} {status:<16} {how}"

    g = "{:.6g}".format
    lines = [
        "constants of Theorems 1 and 2 (hfo constants; add --json for every field and its provenance)",
        line("H", _format_vector(result["H"]), "[float]", "-Psi A^-1 B (python-control dcgain)"),
        line("u_opt", _format_vector(result["u_opt"]), "[float]", "problem (4), QP with cvxpy + Clarabel"),
        line("x_opt", _format_vector(result["x_opt"]), "[float]", "x_tilde = -A^-1 B u_tilde"),
        line("rho", g(result["rho"]), "[float]", "min |Re lambda(A)|, eq. (rhodef)"),
        line(
            "defective",
            "yes" if result["defective"] else "no",
            "[numerical]",
            f"slowest eigenvalues: algebraic multiplicity {result['algebraic_multiplicity']}, geometric "
            f"{result['geometric_multiplicity']}; eigenvector basis condition {g(result['eigenvector_condition'])}",
        ),
        line(
            "rho_used",
            g(result["rho_used"]),
            _status(result["M_certified"]),
            f"rho'/rho = {result['rate_ratio']:.4g}, chosen to minimise r",
        ),
        line(
            "M",
            g(result["M"]),
            _status(result["M_certified"]),
            "Lyapunov SDP, sqrt(kappa/s) verified in exact rationals",
        ),
        line(
            "M_sampled",
            g(result["M_sampled"]),
            "[estimate]",
            f"sup of ||e^(At)|| e^(rho' t) sampled (max at t = {result['M_sampled_t']:.4g}); lower bound of best M",
        ),
        line("||B||", g(result["norm_B"]), "[float]", "spectral norm"),
        line("L", g(result["L"]), "[float]", "lambda_max(Qu + H^T Qy H), eq. (L)"),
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
    for key, label in (
        ("r", "r"),
        ("r_proof", "r_proof"),
        ("r_global", "r_global"),
        ("r_sound", "r_sound"),
        ("r_any_input", "r_any_input"),
    ):
        upper = "{:.10g}".format(result[f"{key}_certified_upper"])
        how = "certified upper bound" if result["r_certified"] else "upper bound, NOT certified:"
        lines.append(line(label, g(result[key]), "[float]", f"{how} {upper} (ball arithmetic)"))
    if not result["theorem1_applies"]:
        lines.append("  Theorem 1 does NOT apply to this problem (see the notes).")
    lines += ["notes:"] + [f"  - {note}" for note in result["notes"]]
    return "\n".join(lines)


def _add_constants(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser("constants", help="the constants of Theorems 1 and 2 (H, rho, M, L, q, ell, d_U, r)")
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=_constants_command, human=_constants_human)


# -- check ---------------------------------------------------------------------------------------


def _check_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    return check_hypotheses(problem, sampling=args.sampling, case3=args.case3).to_dict()


def _check_human(result: dict[str, Any]) -> str:
    marks = {True: "holds", False: "FAILS", None: "undecided"}
    lines = [f"hypotheses (hfo check, sampling={result['sampling']}, case3={result['case3']}):"]
    for check in result["checks"]:
        lines.append(f"  {check['id']:<34} {marks[check['holds']]:<9} {check['detail']}")
    failing = [c["id"] for c in result["checks"] if c["holds"] is not True]
    verdict = "every hypothesis holds" if result["all_hold"] else "not all hold: " + ", ".join(failing)
    lines.append(f"  => {verdict}")
    return "\n".join(lines)


def _add_check(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser("check", help="check every hypothesis of the theorems, and the closed-loop verdict")
    parser.add_argument("file", help="problem file (TOML)")
    _add_sampling(parser)
    _add_case3(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=_check_command, human=_check_human)


# -- design (issue 4) ------------------------------------------------------------------------------


def _design_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    from .design import design_prefeedback, tune_gamma, tune_timing

    design = design_prefeedback(problem, args.eta, method=args.method)
    result = design.to_dict()
    if args.tune is not None:
        tune = tune_gamma if args.tune == "gamma" else tune_timing
        result["tuning"] = {"parameter": args.tune, **tune(design.problem, args.sampling, args.case3).to_dict()}
    return result


def _design_human(result: dict[str, Any]) -> str:
    g = "{:.6g}".format
    status = "ACHIEVED" if result["achieved"] else "NOT achieved"
    poles = ", ".join(f"{re:.6g}{im:+.4g}j" if im else f"{re:.6g}" for re, im in result["poles"])
    lines = [
        f"pre-feedback design u = K x + v (Remark tunerho, --method {result['design_method']}): "
        f"r <= eta = {g(result['eta'])} {status}",
        f"  K       = {[[float(f'{k:.6g}') for k in row] for row in np.atleast_2d(result['K'])]}",
        f"  poles   = [{poles}]",
        f"  r       = {g(result['r'])}  (certified upper bound {result['r_certified_upper']:.10g}"
        f"{'' if result['r_certified'] else ', NOT certified'}; open loop: "
        + ("A not Hurwitz" if result["r_open_loop"] is None else g(result["r_open_loop"]))
        + ")",
        f"  rho'    = {g(result['rho_used'])}  (rho = {g(result['rho'])}),  M = {g(result['M'])} "
        f"{'[certified]' if result['M_certified'] else '[NOT certified]'}  (sampled {g(result['M_sampled'])})",
        f"  q       = {g(result['q'])}, L = {g(result['L'])}, ell = {result['ell']}; Theorem 1 applies to the pre-fed "
        f"problem: {'yes' if result['theorem1_applies'] else 'NO'}",
        f"  floor   r_any_input = M ||B|| d_U / rho' = {g(result['r_any_input'])}",
        f"  u_opt   = {_format_vector(result['u_opt'])}, x_opt = {_format_vector(result['x_opt'])} (pre-fed)",
    ]
    if result["u_opt_open_loop"] is not None:
        lines.append(
            f"  open loop: u_opt = {_format_vector(result['u_opt_open_loop'])}, "
            f"x_opt = {_format_vector(result['x_opt_open_loop'])}"
        )
    lines.append(f"  explored {result['screen_evaluations']} gains, certified {result['certified_evaluations']}")
    lines += [f"  - {sentence}" for sentence in result["limits"]]
    if "tuning" in result:
        tuning = result["tuning"]
        verdict = {True: "converges (certified)", False: "diverges", None: "undecided globally"}[tuning["holds"]]
        if tuning["parameter"] == "gamma":
            lines.append(
                f"  tuned gamma = {g(tuning['gamma'])} for the pre-fed loop: {verdict}, contraction "
                f"{g(tuning['contraction'])} per input period; there r = {g(tuning['r'])}, q = {g(tuning['q'])}"
            )
        else:
            widest = tuning["widest"]
            lines.append(
                f"  tuned timing [tau_min, tau_max] = [{g(tuning['tau_min'])}, {g(tuning['tau_max'])}] for the pre-fed "
                f"loop: {verdict}, contraction {g(tuning['contraction'])} per input period "
                f"(decay rate {g(tuning['rate'])} per second); widest convergent interval: "
                + ("none" if widest is None else f"[{g(widest['tau_min'])}, {g(widest['tau_max'])}]")
            )
        lines.append(f"    {tuning['detail']}")
    return "\n".join(lines)


def _add_design(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser("design", help="pre-feedback gain K making the certified r <= eta (Remark tunerho)")
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument("--eta", type=float, required=True, help="target radius eta > 0")
    parser.add_argument(
        "--method",
        choices=["place", "lqr"],
        default="place",
        help="pole placement over pole shapes (default) or LQR with a prescribed degree of stability",
    )
    parser.add_argument(
        "--tune",
        choices=["gamma", "timing"],
        help="also choose gamma, or [tau_min, tau_max] given tau_comp, for the pre-fed loop: the sharp verdict "
        "with the fastest contraction",
    )
    _add_sampling(parser, "semantics of the verdict used by --tune (default: pre_jump)")
    _add_case3(parser, "order of G1 and G2 when both timers are zero, for --tune (default g1_first)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=_design_command, human=_design_human)


# -- worst case and margins (issue 4) --------------------------------------------------------------


def _load_direction(spec: str, n: int) -> np.ndarray:
    """The --direction matrix: "ones" or a .npy file holding an n x n matrix."""
    from .worstcase import direction_matrix

    if spec == "ones":
        return direction_matrix("ones", n)
    try:
        value = np.load(spec, allow_pickle=False)
    except (OSError, ValueError) as error:
        raise ProblemError(f"--direction: cannot read {spec!r} as a .npy matrix ({error})") from None
    return direction_matrix(value, n)


def _margin_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    from .worstcase import TABLE1_MU, complex_stability_radius, directional_margin

    A = problem.plant.A
    E = _load_direction(args.direction, problem.plant.n)
    radius = complex_stability_radius(A)
    margin = directional_margin(A, E)
    return {
        "complex_stability_radius": radius.value,
        "complex_stability_radius_omega": radius.omega,
        "complex_stability_radius_method": radius.method,
        "sigma_min_A": float(np.linalg.svd(A, compute_uv=False)[-1]),
        "direction": args.direction,
        "norm_direction": margin.norm_E,
        "mu_star": margin.mu_star,
        "mu_star_crossing": margin.crossing,
        "mu_star_omega": margin.omega,
        "mu_star_bisection": margin.mu_bisection,
        "mu_star_method": margin.method,
        "real_structured_radius": margin.structured_radius,
        "table1_mu": list(TABLE1_MU),
        "table1_mu_violating_assumption1": list(margin.violating_table1),
    }


def _margin_human(result: dict[str, Any]) -> str:
    g = "{:.10g}".format
    violating = result["table1_mu_violating_assumption1"]
    lines = [
        "stability margins of A (Assumption 1):",
        f"  complex stability radius  {g(result['complex_stability_radius'])} at omega = "
        f"{result['complex_stability_radius_omega']:.6g}  ({result['complex_stability_radius_method']})",
        f"  sigma_min(A)              {g(result['sigma_min_A'])}  (smallest real perturbation making A singular)",
        f"  direction E = {result['direction']} (||E||_2 = {g(result['norm_direction'])}):",
        f"    mu*                     {g(result['mu_star'])}  ({result['mu_star_crossing']} crossing at omega = "
        f"{result['mu_star_omega']:.6g}; bisection on the spectral abscissa: {result['mu_star_bisection']})",
        f"    real structured radius  {g(result['real_structured_radius'])}  (mu* ||E||_2)",
        f"    method: {result['mu_star_method']}",
    ]
    if violating:
        lines.append(
            "  Table I's mu in {0.1, 0.3, 0.5, 0.7, 0.9}: A + mu E violates Assumption 1 (not Hurwitz) for mu = "
            + ", ".join(f"{mu:g}" for mu in violating)
        )
    else:
        lines.append("  Table I's mu in {0.1, 0.3, 0.5, 0.7, 0.9}: A + mu E is Hurwitz for all of them")
    return "\n".join(lines)


def _add_margin(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser("margin", help="stability radius of A and the margin mu* along a direction E")
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument(
        "--direction", default="ones", help='direction E: "ones" (all-ones J, Section VI) or a .npy n x n matrix'
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=_margin_command, human=_margin_human)


def _worst_case_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    from .worstcase import worst_case

    result = worst_case(
        problem, args.delta_A, args.delta_B, args.delta_H, sampling=args.sampling, starts=args.starts, seed=args.seed
    )
    return result.to_dict()


def _worst_case_human(result: dict[str, Any]) -> str:
    bounds = f"||A_hat||_F <= {result['delta_A']:g}, ||B_hat||_F <= {result['delta_B']:g}, " + (
        f"||H_hat||_F <= {result['delta_H']:g}"
    )
    if result["unbounded"]:
        lines = [f"worst case over {bounds}: UNBOUNDED", f"  {result['converges_detail']}"]
    else:
        marks = {True: "converges", False: "does NOT converge", None: "undecided"}
        lines = [
            f"worst case over {bounds} (sampling={result['sampling']}):",
            f"  largest ||x_inf - x_opt|| = {result['error']:.10g}  (nominal {result['nominal_error']:.3g})",
            f"  u_inf = {_format_vector(result['u_inf'])}, x_inf = {_format_vector(result['x_inf'])}",
            f"  maximiser norms (Frobenius): {_format_vector(result['norms_F'])}",
            f"  closed loop at the maximiser: {marks[result['converges']]} - {result['converges_detail']}",
            f"  method: {result['method']}",
        ]
    if result["timer"] is not None:
        lines.append(f"  timer perturbations: {result['timer']['detail']}")
    lines += [f"  note: {note}" for note in result["notes"]]
    return "\n".join(lines)


def _add_worst_case(commands: argparse._SubParsersAction) -> None:
    parser = commands.add_parser("worst-case", help="worst asymptotic error over norm-bounded A_hat, B_hat, H_hat")
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument("--delta-A", dest="delta_A", type=float, required=True, help="bound on ||A_hat||_F")
    parser.add_argument("--delta-B", dest="delta_B", type=float, required=True, help="bound on ||B_hat||_F")
    parser.add_argument("--delta-H", dest="delta_H", type=float, required=True, help="bound on ||H_hat||_F")
    _add_sampling(parser)
    parser.add_argument("--starts", type=int, default=12, help="number of random IPOPT starts (default 12)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random starts (default 0)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(run=_worst_case_command, human=_worst_case_human)


# -- entry point -------------------------------------------------------------------------------------

#: Functions adding one sub-command each, in the order of ``hfo --help``.
COMMANDS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_simulate,
    _add_constants,
    _add_check,
    _add_design,
    _add_margin,
    _add_worst_case,
]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr with exit status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"hfo: error: {message}\n")
        raise SystemExit(2)


def build_parser() -> argparse.ArgumentParser:
    """The ``hfo`` argument parser with every sub-command."""
    parser = _Parser(prog="hfo", description="Analysis and design of hybrid feedback optimization (H_FO).")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in COMMANDS:
        add(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``hfo``; returns the exit status (0 success, 2 bad input or failed solver)."""
    args = build_parser().parse_args(argv)
    try:
        problem = load_problem(args.file)
        result = args.run(args, problem)
        _emit(result, args.json, args.human)
    except HFOError as error:
        sys.stderr.write(f"hfo: error: {error}\n")
        return 2
    except BrokenPipeError:  # the reader (e.g. `head`) closed stdout: not an error of ours
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - let the interpreter's final flush succeed
    return 0
