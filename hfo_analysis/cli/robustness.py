"""``hfo robustness``: a sampled (tau, eps)-robustness margin of H_FO along a perturbation direction (Theorem 3)."""

from __future__ import annotations

import argparse
import math
from typing import Any

from ..errors import ProblemError
from ..problem import FOProblem
from .common import add_case3, add_json, add_output, add_problem_command, add_sampling, count, positive
from .progress import progress

__all__ = ["register"]


#: Most values of --deltas: each costs a set of simulations.
MAX_DELTAS = 1000


def _numbers(text: str, option: str) -> list[float]:
    try:
        values = [float(value) for value in text.split(",") if value.strip()]
    except ValueError:
        raise ProblemError(f"{option}: expected comma-separated numbers, found {text[:40]!r}") from None
    if len(values) > MAX_DELTAS:
        raise ProblemError(f"{option}: {len(values)} values; at most {MAX_DELTAS} (each costs a set of simulations)")
    return values


def _robustness_command(args: argparse.Namespace, problem: FOProblem) -> dict[str, Any]:
    from ..robustness import robustness_margin

    delta_range = (1e-4, 1.0)
    if args.delta_range is not None:
        values = _numbers(args.delta_range, "--delta-range")
        if len(values) != 2:
            raise ProblemError(f"--delta-range: expected LOW,HIGH, found {args.delta_range!r}")
        delta_range = (values[0], values[1])
    with progress("hfo robustness", args.json):
        result = robustness_margin(
            problem,
            args.tau,
            args.eps,
            args.direction,
            sampling=args.sampling,
            case3=args.case3,
            deltas=None if args.deltas is None else _numbers(args.deltas, "--deltas"),
            delta_range=delta_range,
            grid=args.grid,
            refine=not args.no_refine,
            random_solutions=args.random,
            seed=args.seed,
            points=args.points,
        )
    if args.plot:
        from ..report.robustness_figure import plot_robustness

        plot_robustness(
            result, args.outputs.staged(args.plot), mu_star=_hurwitz_margin(problem, result.direction.A_hat)
        )
    return result.to_dict() | {"plot": args.plot}


def _hurwitz_margin(problem: FOProblem, A_hat: Any) -> float | None:
    """mu*: the smallest delta with A + delta A_hat not Hurwitz (None without a model error in A)."""
    import numpy as np

    from ..margins import directional_margin

    if A_hat is None or not np.any(A_hat):
        return None
    return directional_margin(problem.plant.A, np.asarray(A_hat, dtype=float)).mu_star


def _robustness_human(result: dict[str, Any]) -> str:
    g = "{:.4g}".format
    direction = result["direction"]
    lines = [
        f"robustness along '{direction['name']}' (Theorem 3): SAMPLED ESTIMATE, not a certificate (certified: false)",
        f"  horizon tau = {g(result['tau'])} (t + j <= tau), target eps = {g(result['eps'])}, "
        f"sampling = {result['sampling']}, case3 = {result['case3']}",
        f"  solutions sampled: {', '.join(s['label'] for s in result['solutions'])}",
        f"  delta_max = {g(result['delta_max'])} (eps there = {g(result['eps_at_delta_max'])}); "
        + (
            f"first failing delta = {g(result['delta_fail'])}"
            if result["delta_fail"] is not None
            else "no evaluated delta failed"
        ),
    ]
    if math.isfinite(result["delta_admissible"]):
        lines.append(f"  admissible deltas: up to {g(result['delta_admissible'])}")
    lines.append("  delta          eps(delta)     worst solution   jumps match  A Hurwitz")
    labels = [s["label"] for s in result["solutions"]]
    for point in result["curve"]:
        per = point["eps_per_solution"]
        worst = labels[max(range(len(per)), key=lambda i: float(per[i]))]
        marker = " <= eps" if float(point["eps"]) <= result["eps"] else ""
        lines.append(
            f"  {point['delta']:<14.6g} {float(point['eps']):<14.6g} {worst:<16} "
            f"{'yes' if all(point['jump_patterns_match']) else 'NO':<12} {'yes' if point['hurwitz'] else 'NO'}{marker}"
        )
    lines += ["notes:"] + [f"  - {note}" for note in result["notes"]]
    if result.get("plot"):
        lines.append(f"figure: {result['plot']}")
    return "\n".join(line for line in lines if line)


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``robustness``."""
    parser = add_problem_command(commands, "robustness")
    parser.add_argument(
        "--tau", type=positive(), required=True, help="hybrid-time horizon: compare points with t + j <= tau"
    )
    parser.add_argument("--eps", type=positive(), required=True, help="target epsilon of (tau, eps)-closeness")
    parser.add_argument(
        "--direction",
        default=None,
        help="problem (the [perturbation] section, default if present), model (its A_hat, B_hat, H_hat only), "
        "timers (its kappa, theta only) or ones (A_hat = B_hat = H_hat = J, default otherwise); "
        "delta multiplies all of it, delta = 1 being the file's perturbation",
    )
    parser.add_argument("--deltas", help="comma-separated values of delta instead of the automatic grid")
    parser.add_argument("--delta-range", help="LOW,HIGH of the automatic geometric grid (default 1e-4,1)")
    parser.add_argument("--grid", type=count(2, 1000), default=9, help="points of the automatic grid (default 9)")
    parser.add_argument("--no-refine", action="store_true", help="do not bisect on the threshold")
    parser.add_argument(
        "--random", type=count(0, 1000), default=3, help="seeded random-reset solutions besides min/max/mid (3)"
    )
    parser.add_argument("--seed", type=count(0), default=0, help="seed of the first random solution (default 0)")
    parser.add_argument(
        "--points", type=count(2, 1000), default=5, help="closeness grid points per flow interval (default 5)"
    )
    add_sampling(parser)
    add_case3(parser)
    add_output(parser, "--plot", kind="figure", help="draw eps versus delta to a .png or .pdf")
    add_json(parser)
    parser.set_defaults(run=_robustness_command, human=_robustness_human)
