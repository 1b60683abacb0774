"""``hfo design``: pre-feedback gains (Remark 5 of the paper) and gamma / timing tuning."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from ..design import DESIGN_METHODS
from ..problem import FOProblem
from .common import add_case3, add_command, add_json, add_sampling, format_vector
from .progress import progress

__all__ = ["register"]


# -- design (issue 4) ------------------------------------------------------------------------------


def _design_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    from ..design import design_prefeedback
    from ..tuning import tune_gamma, tune_timing

    with progress("hfo design", args.json) as step:
        design = design_prefeedback(problem, args.eta, method=args.method, progress=step)
        result = design.to_dict()
        if args.tune is not None:
            step(f"tuning {args.tune}")
            tune = tune_gamma if args.tune == "gamma" else tune_timing
            result["tuning"] = {"parameter": args.tune, **tune(design.problem, args.sampling, args.case3).to_dict()}
    return result


def _design_human(result: dict[str, Any]) -> str:
    g = "{:.6g}".format
    status = "ACHIEVED" if result["achieved"] else "NOT achieved"
    poles = ", ".join(f"{re:.6g}{im:+.4g}j" if im else f"{re:.6g}" for re, im in result["poles"])
    lines = [
        f"pre-feedback design u = K x + v (Remark 5, --method {result['design_method']}): "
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
        f"  u_opt   = {format_vector(result['u_opt'])}, x_opt = {format_vector(result['x_opt'])} (pre-fed)",
    ]
    if result["u_opt_open_loop"] is not None:
        lines.append(
            f"  open loop: u_opt = {format_vector(result['u_opt_open_loop'])}, "
            f"x_opt = {format_vector(result['x_opt_open_loop'])}"
        )
    control = result["controllability"]
    lines.append(
        f"  controllability (PBH): smallest relative margin {control['margin']:.3g}; "
        f"{len(control['nearly_uncontrollable'])} nearly uncontrollable mode(s)"
        + (f": {control['description']}" if control["description"] else "")
    )
    failing = result["failing_hypotheses"]
    lines.append(
        f"  explored {result['screen_evaluations']} gains, certified {result['certified_evaluations']}; chosen family "
        f"{result['family']}; Theorem 1's hypotheses for the pre-fed problem: "
        + ("all hold" if not failing else "FAILING " + ", ".join(failing))
    )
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


def register(commands: argparse._SubParsersAction) -> None:
    parser = add_command(commands, "design")
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument("--eta", type=float, required=True, help="target radius eta > 0")
    parser.add_argument(
        "--method",
        choices=list(DESIGN_METHODS),
        default="auto",
        help="auto (default): every family (Lyapunov-gain SDP rays, -kappa B^T, LQR weight sweeps, pole "
        "placement); or one family: lyapunov, place, lqr",
    )
    parser.add_argument(
        "--tune",
        choices=["gamma", "timing"],
        help="also choose gamma, or [tau_min, tau_max] given tau_comp, for the pre-fed loop: the sharp verdict "
        "with the fastest contraction",
    )
    add_sampling(parser, "semantics of the verdict used by --tune (default: pre_jump)")
    add_case3(parser, "order of G1 and G2 when both timers are zero, for --tune (default g1_first)")
    add_json(parser)
    parser.set_defaults(run=_design_command, human=_design_human)
