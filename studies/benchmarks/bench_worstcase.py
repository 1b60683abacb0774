"""Benchmark of the worst case (``hfo worst-case``) and the margins on a corpus of plants.

Run ``python studies/benchmarks/bench_worstcase.py``; it writes ``reports/benchmarks/worstcase.json``
and ``reports/benchmarks/worstcase.md``. For every plant of :func:`corpus.corpus` (and Section VI),
with a = 0.3 sigma_min(A), b = 0.1 ||B||_F, h = 0.1 ||H||_F:

* ``worst_case`` (12 random starts beside the structured ones): wall time, the achieved error, the
  upper bound and their ratio. Target: < 20 s for n <= 30.
* an independent optimiser over the full matrices (A_hat, B_hat, H_hat): scipy SLSQP with the norm balls
  as constraints, objective the projected fixed point of :func:`fixed_point_error`, from the best of a
  random search on the norm spheres (n <= 12; larger plants get the random search only). Target: the
  worst case is within 1 % of it (error >= 0.99 x baseline).

OpenBLAS is limited to one thread (the script restarts itself with ``OPENBLAS_NUM_THREADS=1``).
"""

from __future__ import annotations

import json
import os
from typing import Any

from common import OUTPUT, ROOT, machine, single_blas_thread, timed

TARGET_SECONDS = 20.0
RANDOM_SAMPLES = 300
SLSQP_STATES = 12


def baseline(problem, bounds: tuple[float, float, float], seed: int = 5) -> dict[str, Any]:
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
            return fixed_point_error(problem, *unpack(z))[0]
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


def main() -> None:
    single_blas_thread(__file__)
    import numpy as np
    from corpus import corpus

    from hfo_analysis import load_problem
    from hfo_analysis.worstcase import worst_case

    problems = [load_problem(ROOT / "problems" / "paper_section6.toml"), *corpus()]
    rows = []
    for problem in problems:
        plant = problem.plant
        a = 0.3 * float(np.linalg.svd(plant.A, compute_uv=False)[-1])
        K0 = problem.objective.Qu + problem.H.T @ problem.objective.Qy @ problem.H
        h = 0.3 * float(np.linalg.eigvalsh(K0)[0]) / float(np.linalg.norm(problem.H.T @ problem.objective.Qy, 2))
        bounds = (a, 0.1 * float(np.linalg.norm(plant.B)), h)
        seconds, result = timed(lambda problem=problem, bounds=bounds: worst_case(problem, *bounds), 1)
        reference = baseline(problem, bounds)
        rows.append(
            {
                "problem": problem.name,
                "n": plant.n,
                "m": plant.m,
                "U": problem.input_set.kind,
                "bounds": bounds,
                "error": result.error,
                "error_upper": result.upper.value,
                "ratio": result.ratio,
                "best_start": result.best_start,
                "solves": result.solves,
                "seconds": seconds["best"],
                **reference,
                "within_1_percent": bool(result.error >= 0.99 * reference["baseline_best"]),
            }
        )
        print(rows[-1], flush=True)
    report = {"machine": machine(), "load": os.getloadavg(), "target_seconds": TARGET_SECONDS, "rows": rows}
    OUTPUT.mkdir(parents=True, exist_ok=True)
    (OUTPUT / "worstcase.json").write_text(json.dumps(report, indent=2) + "\n")
    lines = [
        "# Benchmark: worst-case perturbations on a corpus",
        "",
        "Generated by `python studies/benchmarks/bench_worstcase.py`. Bounds a = 0.3 sigma_min(A), b = 0.1 ||B||_F,",
        "h = 0.3 lambda_min(K0) / ||H^T Qy|| (K0 = Qu + H^T Qy H: the fixed point stays unique); `error` is the",
        "achieved worst error (re-evaluated independently at the maximiser),",
        "`upper` the norm-bounded upper bound (floating point, not certified). Baseline: random search on the norm",
        f"spheres ({RANDOM_SAMPLES} samples) then scipy SLSQP over the full matrices (n <= {SLSQP_STATES}).",
        f"Load average during the run: {', '.join(f'{x:.2f}' for x in report['load'])} (2 cores, shared).",
        "",
        "| plant | n | m | U | error | upper | upper/error | baseline | random | within 1 % | time [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        ratio = "-" if row["ratio"] is None else f"{row['ratio']:.3f}"
        kind = "" if row["slsqp"] else " (random only)"
        lines.append(
            f"| {row['problem']} | {row['n']} | {row['m']} | {row['U']} | {row['error']:.6g} "
            f"| {row['error_upper']:.6g} | {ratio} | {row['baseline_best']:.6g}{kind} | {row['random_best']:.6g} "
            f"| {'yes' if row['within_1_percent'] else 'NO'} | {row['seconds']:.2f} |"
        )
    lines += ["", "Machine: " + ", ".join(f"{key} {value}" for key, value in report["machine"].items()) + "."]
    (OUTPUT / "worstcase.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
