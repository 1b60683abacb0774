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
import os
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from hfo_analysis import load_problem
from hfo_analysis.worstcase import asymptotic_error, complex_stability_radius, directional_margin, worst_case

ROOT = Path(__file__).resolve().parents[2]
OUTPUT = ROOT / "reports" / "benchmarks"
TARGET_SECONDS = 30.0


def _timed(function, repeats: int) -> tuple[Any, list[float]]:
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return result, times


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
    if "OPENBLAS_NUM_THREADS" not in os.environ:
        os.environ["OPENBLAS_NUM_THREADS"] = "1"
        os.execv(sys.executable, [sys.executable, *sys.argv])
    problem = load_problem(ROOT / "problems" / "paper_section6.toml")
    A = problem.plant.A
    (radius, margin), margin_times = _timed(lambda: (complex_stability_radius(A), directional_margin(A, "ones")), 5)
    runs: dict[str, Any] = {}
    for bound in (0.1, 0.5):
        result, times = _timed(lambda bound=bound: worst_case(problem, bound, bound, bound), 3)
        random_best = _random_search(problem, bound, 20000, seed=1)
        runs[f"{bound:g}"] = {
            "error": result.error,
            "converges": result.converges,
            "converges_detail": result.converges_detail,
            "perturbed_hurwitz": result.perturbed_hurwitz,
            "solves": result.solves,
            "random_search_best_20000": random_best,
            "seconds_best": min(times),
            "seconds_median": statistics.median(times),
        }
    n = problem.plant.n
    paper_error = asymptotic_error(problem, 0.1 * np.ones((n, n)), 0.1 * np.ones((n, 1)), 0.1 * np.ones((n, 1)))[0]
    report = {
        "problem": "problems/paper_section6.toml",
        "platform": platform.platform(),
        "python": platform.python_version(),
        "target_seconds": TARGET_SECONDS,
        "margin": {
            "complex_stability_radius": radius.value,
            "omega": radius.omega,
            "mu_star": margin.mu_star,
            "crossing": margin.crossing,
            "real_structured_radius": margin.structured_radius,
            "violating_table1": list(margin.violating_table1),
            "seconds_best": min(margin_times),
            "seconds_median": statistics.median(margin_times),
        },
        "worst_case": runs,
        "paper_perturbation_mu_0.1_error": paper_error,
    }
    OUTPUT.mkdir(parents=True, exist_ok=True)
    (OUTPUT / "worstcase.json").write_text(json.dumps(report, indent=2) + "\n")
    lines = [
        "# Margins and worst-case perturbations (Section VI)",
        "",
        f"Platform: {report['platform']}, Python {report['python']}; target < {TARGET_SECONDS:g} s each.",
        "",
        "| computation | result | best [s] | median [s] |",
        "|---|---|---|---|",
        f"| margin (r_C, mu* along J) | r_C = {radius.value:.10g}, mu* = {margin.mu_star:.10g} ({margin.crossing}) "
        f"| {min(margin_times):.4f} | {statistics.median(margin_times):.4f} |",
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
