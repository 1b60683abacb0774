"""Benchmark of the pre-feedback design (Remark 5) on a corpus, against a random search over K.

Run ``python studies/benchmarks/bench_design.py``; it writes ``reports/benchmarks/design.json`` and
``reports/benchmarks/design.md``. For Section VI, every plant of :func:`corpus.corpus` and the
held-out-style plants of :func:`corpus.held_out_style` (a swing network, a heat grid, a long cascade):

* ``design_prefeedback(problem, eta)`` (``--method auto``, eta = 1e-3 so that the search is never cut
  short): wall time (target < 30 s for n <= 30), certified r, the family of the chosen gain, and
  whether Theorem 1's hypotheses hold for the pre-fed problem;
* the baseline, an independent search: :data:`SAMPLES` random gains K = s G (G Gaussian, s log-uniform
  over six decades of the plant's rate / ||B||^2), :data:`SAMPLES` gains around the design's
  (K (1 + 0.3 N)) and the dense scan K = -kappa B^T, each ranked by r with M the *sampled*
  sup_t ||e^{(A + B K) t}|| e^{rho' t} (a lower bound of every certified M, so the ranking favours
  the baseline); ``compute_constants`` certifies them in that order until :data:`CERTIFIED` have
  certified with Theorem 1 applying (at most 4x as many tried; where nothing certifies, e.g. the
  unverified d_U of a polytope, the float r is compared). Target: the design's certified r is at most
  1.05 x the baseline's best certified r for which Theorem 1 applies;
* up to :data:`~hfo_analysis.design_nlp.NLP_MAX_STATES` states, the same design without the NLP
  refinement over (K, P, rho') (run back to back): its certified r and time, the refinement's A/B.

OpenBLAS is limited to one thread (the script restarts itself with ``OPENBLAS_NUM_THREADS=1``).
"""

from __future__ import annotations

import json
import math
import os
import sys
from typing import Any

from common import OUTPUT, ROOT, machine, single_blas_thread, timed

TARGET_SECONDS = 30.0
SAMPLES = 60
CERTIFIED = 3
ETA = 1e-3


def _proxy(problem, K) -> float:
    """r with the sampled peak of ||e^{(A+BK)t}|| e^{rho' t} as M, min over rho' = (0.5, 0.8, 0.95) rho(A + B K)."""
    import numpy as np

    from hfo_analysis.constants import radius_formula, sampled_exponential_peak, step_size_analysis, timescale_ell

    plant, objective = problem.plant, problem.objective
    A_cl = plant.A + plant.B @ K
    decay = -float(np.max(np.linalg.eigvals(A_cl).real))
    if not decay > 0:
        return math.inf
    H = -plant.Psi @ np.linalg.solve(A_cl, plant.B)
    steps = step_size_analysis(objective.Qu, objective.Qy, H, problem.algorithm.gamma)
    if not steps.q_in_unit_interval:
        return math.inf
    factor = steps.sqrt_q ** timescale_ell(problem.timing)
    norm_B, d_U = float(np.linalg.norm(plant.B, 2)), problem.input_set.diameter().value
    best = math.inf
    for ratio in (0.5, 0.8, 0.95):
        rate = ratio * decay
        M = max(1.0, sampled_exponential_peak(A_cl, rate).value)
        best = min(best, float(radius_formula(M, norm_B, d_U, rate, problem.timing.tau_min, factor, math.exp)))
    return best


def baseline(problem, design_K, seed: int = 0, samples: int = SAMPLES) -> dict[str, Any]:
    """The independent random search (module notes), ``samples`` random and local gains each."""
    import numpy as np

    from hfo_analysis import Plant, compute_constants

    plant = problem.plant
    rng = np.random.default_rng(seed)
    rate = float(np.max(np.abs(np.linalg.eigvals(plant.A))))
    norm_B2 = float(np.linalg.norm(plant.B, 2)) ** 2
    gains = []
    for _ in range(samples):
        G = rng.standard_normal((plant.m, plant.n))
        gains.append(10 ** rng.uniform(-3, 3) * rate / norm_B2 * G / np.linalg.norm(G, 2))
        gains.append(design_K * (1 + 0.3 * rng.standard_normal(design_K.shape)))
    gains += [-kappa * rate / norm_B2 * plant.B.T for kappa in np.geomspace(1e-3, 1e3, 40)]
    ranked = sorted(((_proxy(problem, K), index) for index, K in enumerate(gains)), key=lambda item: item[0])
    best, successes, attempts = math.inf, 0, 0
    for value, index in ranked:
        if not math.isfinite(value) or successes == CERTIFIED or attempts == 4 * CERTIFIED:
            break
        K = gains[index]
        attempts += 1
        constants = compute_constants(problem.replace(plant=Plant(plant.A + plant.B @ K, plant.B, plant.Psi, plant.d)))
        if constants.theorem1_applies:  # certified r, or its float value where nothing certifies (polytope d_U)
            best = min(best, constants.radii.upper["r"] if constants.radii.certified else constants.radii.r)
            successes += 1
    return {"gains": len(gains), "best_proxy": ranked[0][0], "best_certified": best, "attempts": attempts}


def main() -> None:
    single_blas_thread(__file__)
    from unittest import mock

    from corpus import corpus, held_out_style

    from hfo_analysis import load_problem
    from hfo_analysis.design import design_prefeedback
    from hfo_analysis.design_nlp import NLP_MAX_STATES

    problems = [load_problem(ROOT / "problems" / "paper_section6.toml"), *corpus(), *held_out_style()]
    if "--quick" in sys.argv:
        problems = [p for p in problems if p.plant.n <= 12]
    rows = []
    for problem in problems:
        seconds, design = timed(lambda problem=problem: design_prefeedback(problem, ETA), 1)
        reference = baseline(problem, design.K)
        before = {"r_without_nlp": None, "seconds_without_nlp": None}
        if problem.plant.n <= NLP_MAX_STATES:
            with mock.patch("hfo_analysis.design.NLP_MAX_STATES", 0):
                plain_seconds, plain = timed(lambda problem=problem: design_prefeedback(problem, ETA), 1)
            before = {
                "r_without_nlp": plain.r_certified_upper if plain.constants.radii.certified else plain.r,
                "seconds_without_nlp": plain_seconds["best"],
            }
        open_loop = None if design.open_loop is None else design.open_loop.radii.upper["r"]
        rows.append(
            {
                "problem": problem.name,
                "n": problem.plant.n,
                "m": problem.plant.m,
                "U": problem.input_set.kind,
                "r": design.r_certified_upper if design.constants.radii.certified else design.r,
                "r_certified": design.constants.radii.certified,
                "r_open_loop": open_loop,
                "family": design.family,
                "failing_hypotheses": list(design.failing_hypotheses),
                "achieved": design.achieved,
                "nearly_uncontrollable": len(design.controllability.nearly_uncontrollable),
                "seconds": seconds["best"],
                "screened": design.screen_evaluations,
                "certified": design.certified_evaluations,
                **reference,
                **before,
                "ratio_to_baseline": (design.r_certified_upper if design.constants.radii.certified else design.r)
                / reference["best_certified"],
            }
        )
        print(rows[-1], flush=True)
    report = {"machine": machine(), "load": os.getloadavg(), "eta": ETA, "target_seconds": TARGET_SECONDS, "rows": rows}
    OUTPUT.mkdir(parents=True, exist_ok=True)
    (OUTPUT / "design.json").write_text(json.dumps(report, indent=2) + "\n")
    lines = [
        "# Benchmark: pre-feedback design (Remark 5) on a corpus",
        "",
        "The last three rows are plants of the held-out kinds: a 30-state swing network (lightly damped), a 25-node",
        "heat grid (3 heaters, 2 sensors) and a 16-state cascade (DC gain 2^15, gamma = 1/L^2: q = 1 - 1e-18).",
        "",
        f"Generated by `python studies/benchmarks/bench_design.py` (eta = {ETA:g}, `--method auto`). `r` is the",
        "certified upper bound of Theorem 1's radius of the pre-fed problem; the baseline is an independent random",
        f"search over K ({2 * SAMPLES} random and local gains plus 40 gains -kappa B^T, ranked with the sampled",
        f"transient peak as M, the best {CERTIFIED} that certify kept).",
        f"Target: r <= 1.05 x baseline, < {TARGET_SECONDS:g} s. * : r not certified, the float r is compared, for",
        "the design and the baseline alike.",
        f"Without NLP: the same design without the NLP refinement over (K, P, rho') (run up to {NLP_MAX_STATES} "
        "states; above, - ).",
        f"Load average during the run: {', '.join(f'{x:.2f}' for x in report['load'])} (2 cores, shared).",
        "",
        "| plant | n | m | U | r (design) | family | Theorem 1 | baseline r | design / baseline | open-loop r "
        "| time [s] | r without NLP | time without NLP [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        holds = "holds" if not row["failing_hypotheses"] else "fails: " + ", ".join(row["failing_hypotheses"])
        open_loop = "A not Hurwitz" if row["r_open_loop"] is None else f"{row['r_open_loop']:.6g}"
        ratio = f"{row['ratio_to_baseline']:.3f}" if math.isfinite(row["best_certified"]) else "-"
        mark = "" if row["r_certified"] else " *"
        plain = (
            "- | -"
            if row["r_without_nlp"] is None
            else f"{row['r_without_nlp']:.6g} | {row['seconds_without_nlp']:.1f}"
        )
        lines.append(
            f"| {row['problem']} | {row['n']} | {row['m']} | {row['U']} | {row['r']:.6g}{mark} "
            f"| {row['family']} | {holds} "
            f"| {row['best_certified']:.6g} | {ratio} | {open_loop} | {row['seconds']:.1f} | {plain} |"
        )
    lines += ["", "Machine: " + ", ".join(f"{key} {value}" for key, value in report["machine"].items()) + "."]
    (OUTPUT / "design.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
