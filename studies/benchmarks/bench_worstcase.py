"""Benchmark of the worst case (``hfo worst-case``), its upper bound and the certified polytope d_U.

Run ``python studies/benchmarks/bench_worstcase.py``; it writes ``reports/benchmarks/worstcase.json``
and ``reports/benchmarks/worstcase.md``. For every plant of :func:`corpus.corpus` (and Section VI, the
n = 50 full-triangle plant of issue 11, and two plants in the style of the held-out ones: a 25-node heat grid
with 3 heaters and 2 sensors, p < m, and a 24-state cascade of non-normal blocks with cond(K0) ~ 3e8), with
a = 0.3 sigma_min(A), b = 0.1 ||B||_F, h = 0.3 lambda_min(K0) / ||H^T Qy||, under the ``pre_jump`` and the
``measured`` sampling:

* ``worst_case`` (12 random starts beside the structured ones): wall time, the achieved error, the
  upper bound and their ratio. Target: < 20 s for n <= 30, < 30 s for n = 50, ratio <= 2. Every row
  includes the closed-loop verdict at the maximiser (as ``hfo worst-case`` does by default).
* an independent optimiser over the full matrices (A_hat, B_hat, H_hat): scipy SLSQP with the norm balls
  as constraints, objective the fixed point of :func:`fixed_point_error`, from the best of a random search
  on the norm spheres (n <= 12; larger plants get the random search only). Target: the worst case is
  within 1 % of it (error >= 0.99 x baseline).
* ``pre_jump`` with delta_H ten and thirty times that h on a swing network, a heat grid, a random plant and a
  block cascade (16-24 states), where sym K > 0 binds and the branch-and-bound over cells of u of
  ``worstcase_jump`` (which keeps sym K >= 0) replaces a loose norm-bounded bound.
* the certified diameter bracket lower <= d_U <= upper of the corpus's polytopes and of random ones
  (exact vertex enumeration where the m-subsets of faces are few, LP widths with exact dual certificates
  otherwise), against the float vertex enumeration where it exists.

OpenBLAS is limited to one thread (the script restarts itself with ``OPENBLAS_NUM_THREADS=1``).
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

from common import OUTPUT, ROOT, machine, single_blas_thread, timed

TARGET_SECONDS = 20.0
TARGET_SECONDS_50 = 30.0
RANDOM_SAMPLES = 300
SLSQP_STATES = 12
SAMPLINGS = ("pre_jump", "measured")
LARGE_H = (10.0, 30.0)  # delta_H of the second and third tables, in units of bench_bounds' h
VERDICTS = {True: "yes", False: "no", None: "?"}


def baseline(problem, bounds: tuple[float, float, float], sampling: str, seed: int = 5) -> dict[str, Any]:
    """Random search on the norm spheres, then SLSQP over the full matrices from its best point."""
    import numpy as np
    from scipy.optimize import minimize

    from hfo_analysis.errors import SolverError
    from hfo_analysis.worstcase import fixed_point_error

    n, m, p = problem.plant.n, problem.plant.m, problem.plant.p
    shapes = ((n, n), (n, m), (p, m))
    sizes = np.cumsum([0] + [r * c for r, c in shapes])
    rng = np.random.default_rng(seed)

    def unpack(z):
        return tuple(z[sizes[i] : sizes[i + 1]].reshape(shapes[i]) for i in range(3))

    def error(z) -> float:
        try:
            return fixed_point_error(problem, *unpack(z), sampling=sampling)[0]
        except (SolverError, np.linalg.LinAlgError):
            return 0.0

    best, best_z = -1.0, None
    for _ in range(RANDOM_SAMPLES):
        parts = []
        for shape, radius in zip(shapes, bounds, strict=True):
            sample = rng.standard_normal(shape)
            parts.append((radius * sample / np.linalg.norm(sample)).ravel())
        z = np.concatenate(parts)
        value = error(z)
        if value > best:
            best, best_z = value, z
    random_best = best
    if n <= SLSQP_STATES:
        constraints = [
            {"type": "ineq", "fun": lambda z, i=i, r=r: r**2 - float(np.sum(z[sizes[i] : sizes[i + 1]] ** 2))}
            for i, r in enumerate(bounds)
        ]
        result = minimize(
            lambda z: -error(z),
            best_z,
            method="SLSQP",
            constraints=constraints,
            options={"maxiter": 200, "ftol": 1e-12},
        )
        z = result.x
        for i, r in enumerate(bounds):
            norm = np.linalg.norm(z[sizes[i] : sizes[i + 1]])
            if norm > r:
                z[sizes[i] : sizes[i + 1]] *= r / norm
        best = max(best, error(z))
    return {"random_best": random_best, "baseline_best": best, "slsqp": n <= SLSQP_STATES}


def bench_bounds(problem) -> tuple[float, float, float]:
    """a = 0.3 sigma_min(A), b = 0.1 ||B||_F, h = 0.3 lambda_min(K0) / ||H^T Qy|| (the fixed point stays unique)."""
    import numpy as np

    plant = problem.plant
    a = 0.3 * float(np.linalg.svd(plant.A, compute_uv=False)[-1])
    K0 = problem.objective.Qu + problem.H.T @ problem.objective.Qy @ problem.H
    h = 0.3 * float(np.linalg.eigvalsh(K0)[0]) / float(np.linalg.norm(problem.H.T @ problem.objective.Qy, 2))
    return a, 0.1 * float(np.linalg.norm(plant.B)), h


def worst_case_rows(problems, samplings=SAMPLINGS, h_scale: float = 1.0) -> list[dict[str, Any]]:
    """One row per problem and sampling at :func:`bench_bounds`, delta_H scaled by ``h_scale``."""
    from hfo_analysis.worstcase import worst_case

    rows = []
    for problem in problems:
        plant = problem.plant
        a, b, h = bench_bounds(problem)
        bounds = (a, b, h * h_scale)
        for sampling in samplings:
            seconds, result = timed(
                lambda problem=problem, bounds=bounds, sampling=sampling: worst_case(
                    problem, *bounds, sampling=sampling
                ),
                1,
            )
            reference = baseline(problem, bounds, sampling)
            rows.append(
                {
                    "problem": problem.name,
                    "n": plant.n,
                    "m": plant.m,
                    "U": problem.input_set.kind,
                    "sampling": sampling,
                    "converges": result.converges,
                    "bounds": bounds,
                    "error": result.error,
                    "error_upper": result.upper.value,
                    "error_upper_certified": result.upper.certified,
                    "error_upper_certified_value": result.upper.certified_value,
                    "ratio": result.ratio,
                    "best_start": result.best_start,
                    "solves": result.solves,
                    "seconds": seconds["best"],
                    **reference,
                    "within_1_percent": bool(result.error >= 0.99 * reference["baseline_best"]),
                }
            )
            print(rows[-1], flush=True)
    return rows


def diameter_rows(problems) -> list[dict[str, Any]]:
    import numpy as np

    from hfo_analysis import Polytope
    from hfo_analysis.errors import ProblemError

    sets = [(p.name, p.input_set) for p in problems if p.input_set.kind == "polytope"]
    for m, k in ((2, 10), (4, 20), (5, 30), (8, 40)):
        rng = np.random.default_rng(100 + m)
        sets.append((f"random polytope m = {m}, {k} faces", Polytope(rng.standard_normal((k, m)), 1 + rng.random(k))))
    rows = []
    for name, polytope in sets:
        start = time.perf_counter()
        bracket = polytope.certified_diameter()
        seconds = time.perf_counter() - start
        try:
            vertices = polytope.vertices()
            gaps = vertices[:, None, :] - vertices[None, :, :]
            floating = float(np.max(np.linalg.norm(gaps, axis=-1)))
        except ProblemError:
            floating = None
        rows.append(
            {
                "set": name,
                "m": polytope.dim,
                "faces": polytope.G.shape[0],
                "lower": bracket.lower,
                "upper": bracket.upper,
                "certified": bracket.certified,
                "float_vertices": floating,
                "bounding_box": polytope.bounding_box().diameter().value,
                "method": bracket.method,
                "seconds": seconds,
            }
        )
        print(rows[-1], flush=True)
    return rows


def table_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The rows of a worst-case table (the header is the caller's)."""
    lines = []
    for row in rows:
        ratio = "-" if row["ratio"] is None else f"{row['ratio']:.3f}"
        kind = "" if row["slsqp"] else " (random only)"
        certified = row.get("error_upper_certified_value")
        proof = (
            "yes" if row.get("error_upper_certified") else "no" + ("" if certified is None else f" ({certified:.6g})")
        )
        lines.append(
            f"| {row['problem']} | {row['n']} | {row['m']} | {row['U']} | {row['sampling']} | {row['error']:.6g} "
            f"| {row['error_upper']:.6g} | {proof} | {ratio} | {row['baseline_best']:.6g}{kind} "
            f"| {row['random_best']:.6g} | {'yes' if row['within_1_percent'] else 'NO'} | {VERDICTS[row['converges']]} "
            f"| {row['seconds']:.2f} |"
        )
    return lines


def large_h_lines(report: dict[str, Any]) -> list[str]:
    """The sections of the pre_jump rows with delta_H at LARGE_H times the uniqueness scale."""
    from hfo_analysis.worstcase_jump import CELLS

    lines = []
    for scale, rows in zip(LARGE_H, report["large_h_rows"], strict=True):
        lines += [
            f"## delta_H {scale:g} times the uniqueness scale (`pre_jump`)",
            "",
            f"The same a and b, h = {scale:g} x 0.3 lambda_min(K0) / ||H^T Qy||: sym K > 0 now binds. Where the",
            "norm-bounded bound stays above 1.1 times the error found, the branch-and-bound over cells of u",
            "(`worstcase_jump`: a cell is dropped when a semidefinite test shows that no H_hat with ||H_hat||_F <=",
            "delta_H and sym K >= 0 makes one of its points the fixed point) takes its place, refined until",
            f"upper/error <= 1.1 or its cell budget is spent ({CELLS} cells for m <= 3 while upper/error > 2, a",
            "sixth of them below); it is a floating-point ESTIMATE, the certified norm-bounded bound is given in",
            "brackets.",
            "",
            "| plant | n | m | U | sampling | error | upper | certified | upper/error | baseline | random | within 1 % "
            "| converges | time [s] |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
            *table_lines(rows),
            "",
        ]
    return lines


def markdown(report: dict[str, Any]) -> list[str]:
    from hfo_analysis.worstcase import REFINE_CELLS

    lines = [
        "# Benchmark: worst-case perturbations on a corpus",
        "",
        "Generated by `python studies/benchmarks/bench_worstcase.py`. Bounds a = 0.3 sigma_min(A), b = 0.1 ||B||_F,",
        "h = 0.3 lambda_min(K0) / ||H^T Qy|| (K0 = Qu + H^T Qy H: the fixed point stays unique); `error` is the",
        "achieved worst error (re-evaluated independently at the maximiser), `upper` the upper bound (the norm-bounded",
        "analysis, for one input the loop-gain bound; `measured`: the smaller of it and the branch-and-bound over",
        "s = F z of `worstcase_measured`; `pre_jump`: where that is above 1.1 times the error, the smaller of it and",
        "the branch-and-bound over cells of u of `worstcase_jump`); `certified` says whether `upper` is verified",
        "rigorously (ball arithmetic, exact rationals), else the certified bound (if any) is given in brackets and",
        "`upper` is a floating-point ESTIMATE (a branch-and-bound). Baseline: random search on the norm spheres",
        f"({RANDOM_SAMPLES} samples) then scipy SLSQP over the full matrices (n <= {SLSQP_STATES}). Every row",
        "includes the closed-loop verdict at the maximiser (`converges`: yes, no, or ? when undecided), as",
        "`hfo worst-case` does by default.",
        f"Load average during the run: {', '.join(f'{x:.2f}' for x in report['load'])} (2 cores, shared).",
        "",
        "| plant | n | m | U | sampling | error | upper | certified | upper/error | baseline | random | within 1 % "
        "| converges | time [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    lines += table_lines(report["rows"])
    loose = [row for row in report["rows"] if row["ratio"] is not None and row["ratio"] > 2]
    tight = [row for row in report["rows"] if row["ratio"] is not None and row["ratio"] <= 1.1]
    lines += [
        "",
        f"upper/error <= 2 in {len(report['rows']) - len(loose)} of {len(report['rows'])} rows, <= 1.1 in "
        f"{len(tight)}. Above 2: "
        + (", ".join(f"{row['problem']} ({row['sampling']}, {row['ratio']:.2f})" for row in loose) or "none")
        + ". The `measured` bound drops the uniqueness of the fixed point (sym K > 0) except for the cut",
        "u^T K u >= 0 (per cell, and on an affine piece as one more slab of the cell); it is refined after the",
        f"search while upper/error > 2, by up to {REFINE_CELLS} more cells. Its cells are boxes along the principal",
        "axes of s's ellipsoid in the K0^-1-metric, halved along the axis that moves u most, in the K0-norm and the",
        "Euclidean norm at alternate depths; for a ball U they take the affine map of a reference multiplier with",
        "a remainder sized by the multiplier's range over the cell; on small cells a second dual frees lambda from",
        "the directions the box pins. The search ends with the full-matrix NLP that keeps sym K > 0",
        "(`worstcase_unique`: under `measured`, and under `pre_jump` when delta_H > 0).",
        "",
        *large_h_lines(report),
        "## Certified polytope diameter d_U",
        "",
        "`lower` and `upper` are verified in exact rationals (`Polytope.certified_diameter`); `float` is the maximum",
        "distance between the floating-point vertices (half-space intersection, m <= 6), `box` the bounding-box",
        "diameter (the old unverified fallback).",
        "",
        "| set | m | faces | lower | upper | upper/lower | float | box | method | time [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in report["diameters"]:
        floating = "-" if row["float_vertices"] is None else f"{row['float_vertices']:.10g}"
        method = "exact vertices" if row["method"].startswith("exact") else "LP widths, exact duals"
        lines.append(
            f"| {row['set']} | {row['m']} | {row['faces']} | {row['lower']:.10g} | {row['upper']:.10g} "
            f"| {row['upper'] / row['lower']:.4f} | {floating} | {row['bounding_box']:.6g} | {method} "
            f"| {row['seconds']:.3f} |"
        )
    lines += ["", "Machine: " + ", ".join(f"{key} {value}" for key, value in report["machine"].items()) + "."]
    return lines


def main() -> None:
    single_blas_thread(__file__)
    from corpus import block_cascade, corpus, full_triangle, heat_grid, random_plant, swing_network

    from hfo_analysis import load_problem

    problems = [
        load_problem(ROOT / "problems" / "paper_section6.toml"),
        *corpus(),
        heat_grid(5, "box"),
        heat_grid(5, "ball"),
        block_cascade(12, 3, "ball"),
        block_cascade(10, 3, "polytope", seed=23),
        swing_network(12, 3, 5, "ball"),
        swing_network(14, 3, 22, "polytope"),
        full_triangle(50),
    ]
    large_h = [
        swing_network(10, 3, 21, "box"),
        heat_grid(4, "polytope", seed=22),
        random_plant(23, 16, 3, 4, "polytope"),
        block_cascade(12, 3, "polytope"),
    ]
    report = {
        "machine": machine(),
        "target_seconds": TARGET_SECONDS,
        "target_seconds_n50": TARGET_SECONDS_50,
        "rows": worst_case_rows(problems),
        "large_h_rows": [worst_case_rows(large_h, ("pre_jump",), scale) for scale in LARGE_H],
        "diameters": diameter_rows(problems),
        "load": os.getloadavg(),
    }
    OUTPUT.mkdir(parents=True, exist_ok=True)
    (OUTPUT / "worstcase.json").write_text(json.dumps(report, indent=2) + "\n")
    lines = markdown(report)
    (OUTPUT / "worstcase.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
