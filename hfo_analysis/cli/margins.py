"""``hfo margin`` and ``hfo worst-case``: stability margins and worst-case model perturbations."""

from __future__ import annotations

import argparse
import io
from typing import Any

import numpy as np

from ..errors import ProblemError
from ..problem import FOProblem, read_regular_file
from .common import add_command, add_json, add_sampling, count, format_vector

__all__ = ["register", "load_direction"]


# -- worst case and margins (issue 4) --------------------------------------------------------------


def load_direction(spec: str, n: int) -> np.ndarray:
    """The --direction matrix: "ones" or a .npy file holding an n x n matrix."""
    from ..margins import direction_matrix

    if spec == "ones":
        return direction_matrix("ones", n)
    data = read_regular_file(spec, "the --direction matrix")
    try:
        value = np.load(io.BytesIO(data), allow_pickle=False)
    except (OSError, ValueError, EOFError) as error:
        raise ProblemError(f"--direction: cannot read {spec!r} as a .npy matrix ({error})") from None
    return direction_matrix(value, n)


def _margin_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    from ..margins import complex_stability_radius, directional_margin

    A = problem.plant.A
    E = load_direction(args.direction, problem.plant.n)
    radius = complex_stability_radius(A)
    margin = directional_margin(A, E, radius)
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
    }


def _margin_human(result: dict[str, Any]) -> str:
    g = "{:.10g}".format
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
    return "\n".join(lines)


def _add_margin(commands: argparse._SubParsersAction) -> None:
    parser = add_command(commands, "margin")
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument(
        "--direction", default="ones", help='direction E: "ones" (all-ones J, Section VI) or a .npy n x n matrix'
    )
    add_json(parser)
    parser.set_defaults(run=_margin_command, human=_margin_human)


def _worst_case_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    from ..worstcase import worst_case

    result = worst_case(
        problem,
        args.delta_A,
        args.delta_B,
        args.delta_H,
        sampling=args.sampling,
        starts=args.starts,
        seed=args.seed,
        verdict=not args.no_verdict,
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
            f"  largest ||x_inf - x_opt|| = {result['error']:.10g}  (nominal {result['nominal_error']:.3g}; "
            f"found by {result['best_start']})",
            "  upper bound               = "
            + (
                "none"
                if result["error_upper"] is None
                else f"{result['error_upper']:.10g}  (ratio "
                + ("-" if result["ratio"] is None else f"{result['ratio']:.4g}")
                + "; "
                + ("certified" if result["error_upper_certified"] else "NOT certified")
                + f": {result['error_upper_method']})"
            ),
            *(
                [f"  certified upper bound     = {result['error_upper_certified_value']:.10g}  (norm-bounded analysis)"]
                if result["error_upper_certified_value"] is not None and not result["error_upper_certified"]
                else []
            ),
            f"  u_inf = {format_vector(result['u_inf'])}, x_inf = {format_vector(result['x_inf'])}",
            f"  maximiser norms (Frobenius): {format_vector(result['norms_F'])}",
            f"  closed loop at the maximiser: {marks[result['converges']]} - {result['converges_detail']}",
            f"  method: {result['method']}",
        ]
    if result["timer"] is not None:
        lines.append(f"  timer perturbations: {result['timer']['detail']}")
    lines += [f"  note: {note}" for note in result["notes"]]
    return "\n".join(lines)


def _add_worst_case(commands: argparse._SubParsersAction) -> None:
    parser = add_command(commands, "worst-case")
    parser.add_argument("file", help="problem file (TOML)")
    parser.add_argument("--delta-A", dest="delta_A", type=float, required=True, help="bound on ||A_hat||_F")
    parser.add_argument("--delta-B", dest="delta_B", type=float, required=True, help="bound on ||B_hat||_F")
    parser.add_argument("--delta-H", dest="delta_H", type=float, required=True, help="bound on ||H_hat||_F")
    add_sampling(parser)
    parser.add_argument(
        "--starts",
        type=count(1, 1000),
        default=12,
        help="number of random IPOPT starts beside the structured ones (default 12)",
    )
    parser.add_argument("--seed", type=count(0), default=0, help="seed of the random starts (default 0)")
    parser.add_argument(
        "--no-verdict",
        action="store_true",
        help="skip the closed-loop verdict at the maximiser (measured sampling: its SDPs take ~10 s at 24 states)",
    )
    add_json(parser)
    parser.set_defaults(run=_worst_case_command, human=_worst_case_human)


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``margin`` and ``worst-case``."""
    _add_margin(commands)
    _add_worst_case(commands)
