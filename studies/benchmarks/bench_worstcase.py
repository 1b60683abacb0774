"""Benchmark of the margins and the worst-case perturbation search (issue 4) on the Section VI example.

Run ``python studies/benchmarks/bench_worstcase.py``; it writes ``reports/benchmarks/worstcase.json``
and ``reports/benchmarks/worstcase.md``. Timings (best and median of a few repeats, target < 30 s each):

(a) ``hfo margin``: the complex stability radius and mu* along E = J;
(b) ``hfo worst-case`` with a = b = h = 0.1 (default 12 starts), sampling ``pre_jump``;
(c) the same with a = b = h = 0.5.

It also records the error of the paper's own perturbation (A_hat = mu J, B_hat = mu J, H_hat = mu J,
mu = 0.1, Table I) for comparison, and a 20000-sample random search on the norm spheres.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
from common import OUTPUT, ROOT, machine, single_blas_thread, timed

from hfo_analysis import load_problem
from hfo_analysis.worstcase import asymptotic_error, complex_stability_radius, directional_margin, worst_case

TARGET_SECONDS = 30.0


def _random_search(problem, bound: float, count: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    n, m, p = problem.plant.n, problem.plant.m, problem.plant.p
    best = 0.0
    for _ in range(count):
        mats = []
        for shape in ((n, n), (n, m), (p, m)):
            sample = rng.standard_normal(shape)
            mats.append(bound * sample / np.linalg.norm(sample))
        best = max(best, asymptotic_error(problem, *mats)[0])
    return best


def main() -> None:
    single_blas_thread(__file__)
    problem = load_problem(ROOT / "problems" / "paper_section6.toml")
    A = problem.plant.A
    margin_times, (radius, margin) = timed(lambda: (complex_stability_radius(A), directional_margin(A, "ones")), 5)
    runs: dict[str, Any] = {}
    for bound in (0.1, 0.5):
        times, result = timed(lambda bound=bound: worst_case(problem, bound, bound, bound), 3)
        random_best = _random_search(problem, bound, 20000, seed=1)
        runs[f"{bound:g}"] = {
            "error": result.error,
            "converges": result.converges,
            "converges_detail": result.converges_detail,
            "perturbed_hurwitz": result.perturbed_hurwitz,
            "solves": result.solves,
            "random_search_best_20000": random_best,
            "seconds_best": times["best"],
            "seconds_median": times["median"],
        }
    n = problem.plant.n
    paper_error = asymptotic_error(problem, 0.1 * np.ones((n, n)), 0.1 * np.ones((n, 1)), 0.1 * np.ones((n, 1)))[0]
    report = {
        "problem": "problems/paper_section6.toml",
        "machine": machine(),
        "target_seconds": TARGET_SECONDS,
        "margin": {
            "complex_stability_radius": radius.value,
            "omega": radius.omega,
            "mu_star": margin.mu_star,
            "crossing": margin.crossing,
            "real_structured_radius": margin.structured_radius,
            "violating_table1": list(margin.violating_table1),
            "seconds_best": margin_times["best"],
            "seconds_median": margin_times["median"],
        },
        "worst_case": runs,
        "paper_perturbation_mu_0.1_error": paper_error,
    }
    OUTPUT.mkdir(parents=True, exist_ok=True)
    (OUTPUT / "worstcase.json").write_text(json.dumps(report, indent=2) + "\n")
    lines = [
        "# Margins and worst-case perturbations (Section VI)",
        "",
        f"Platform: {report['machine']['platform']}, Python {report['machine']['python']}; "
        f"target < {TARGET_SECONDS:g} s each.",
        "",
        "| computation | result | best [s] | median [s] |",
        "|---|---|---|---|",
        f"| margin (r_C, mu* along J) | r_C = {radius.value:.10g}, mu* = {margin.mu_star:.10g} ({margin.crossing}) "
        f"| {margin_times['best']:.4f} | {margin_times['median']:.4f} |",
    ]
    for bound, run in runs.items():
        lines.append(
            f"| worst case a = b = h = {bound} | error = {run['error']:.10g}, converges = {run['converges']} "
            f"(random search best {run['random_search_best_20000']:.10g}) | {run['seconds_best']:.3f} "
            f"| {run['seconds_median']:.3f} |"
        )
    lines += [
        "",
        f"Table I's mu violating Assumption 1 (A + mu J not Hurwitz): {list(margin.violating_table1)}.",
        f"The paper's own perturbation with mu = 0.1 (all-ones A_hat, B_hat, H_hat) gives error {paper_error:.6g}.",
    ]
    (OUTPUT / "worstcase.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
