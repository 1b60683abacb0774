"""Benchmark of the toolkit on plants of 20-500 states (issue 11): constants, check, simulate, start-up.

Run ``python studies/benchmarks/bench_scale.py``; it writes ``reports/benchmarks/scale.json``,
``reports/benchmarks/scale.md`` and the log-log figure ``reports/benchmarks/scale.png``.

(a) ``compute_constants`` on the banded non-normal family (A = -diag(U(1, 3)) + three random
    super-diagonals N(0, 1), B and Psi random / sqrt(n), m = 2, p = 3, box U) for n = 20 .. 500, with
    the certified r beside the best r over rho' computed independently: ||e^{At}|| sampled by SVD on
    a uniform grid (one expm, repeated products), the sampled sup of ||e^{At}|| e^{rho' t} for 200
    ratios rho'/rho, and r from the same formula. Targets: n = 50 < 3 s, 200 < 20 s, 500 < 2 min,
    certified r within 1.3x of that best r.
(b) ``compute_constants`` on the symmetric chain A = (n/4) tridiag(1, -2, 1); target n = 500 < 10 s.
(c) ``check_hypotheses`` on the banded family (m = 2); target n = 200 < 10 s (also ``hfo check`` wall).
(d) ``simulate`` on the chain A = 50 tridiag(1, -2, 1) (inputs at states 0 and n/2, 5 outputs,
    tau_comp = 0.01, [tau_min, tau_max] = [0.03, 0.04], gamma = 0.2, T = 80, about 1e4 jumps) with
    ``mid`` and ``random`` resets; at n = 200 also with one matrix exponential per new flow length
    (the path before issue 11), which must give the same jumps and final state. Target random, n =
    200: < 1.5 s.
(e) start-up: ``import hfo_analysis``, ``hfo --help`` (target < 0.5 s) and ``hfo constants`` on
    Section VI (target < 1.5 s), wall time of fresh interpreters.
(f) ``design_prefeedback`` (eta = 1e-3, ``auto``) on the banded family for n = 30, 50 (target n = 50
    < 60 s), its certified r beside the open-loop r and the independent random search of
    ``bench_design.baseline`` (:data:`DESIGN_SAMPLES` random and local gains each, plus 40 gains
    -kappa B^T). ``--design`` re-runs (f) only and rewrites the report from the stored other parts.
(g) ``compute_constants`` and ``check_hypotheses`` on lightly damped swing networks
    (``corpus.swing_network``, 3 inputs, box U) of 100, 200 and 400 states: rho ~ 0.05 with dozens of
    oscillatory modes near it, so rho' close to rho needs a long tail; the certified M beside an independent
    dense sample of sup_t ||e^{At}|| e^{rho' t} (SVD norms, step 0.05 up to t = 20, where the peak lies).

The worst case at n = 50 is not timed here: its module belongs to another open issue.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from typing import Any

from common import OUTPUT, ROOT, machine, single_blas_thread, timed

single_blas_thread(__file__)

import numpy as np  # noqa: E402
import scipy.linalg  # noqa: E402
from corpus import swing_network  # noqa: E402
from scale_plants import banded_plant, chain_plant  # noqa: E402

from hfo_analysis import check_hypotheses, compute_constants, radius_formula, simulate  # noqa: E402
from hfo_analysis.flow import LinearFlow  # noqa: E402

BANDED = (20, 50, 100, 200, 500)
CHAIN = (50, 200, 500)
CHECK = (20, 50, 100, 200)
SIMULATE = (50, 100, 200, 500)
SWING = (100, 200, 400)
TARGETS = {"banded_50": 3.0, "banded_200": 20.0, "banded_500": 120.0, "chain_500": 10.0, "check_200": 10.0}
RATIO_WITHIN = 1.3
DESIGN = (30, 50)
DESIGN_SAMPLES = 20
DESIGN_TARGET = 60.0


def sampled_best_r(problem, constants, step: float = 0.05, horizon: float = 60.0) -> dict[str, float]:
    """min over rho' of r(rho', sup_t ||e^{At}|| e^{rho' t} sampled), independent of the toolkit's search."""
    A = problem.plant.A
    n = A.shape[0]
    times = np.arange(0.0, horizon + step / 2, step)
    propagator = scipy.linalg.expm(A * step)
    power, norms = np.eye(n), np.empty(times.size)
    for k in range(times.size):
        norms[k] = np.linalg.norm(power, 2)
        power = propagator @ power
    factor = constants.steps.sqrt_q**constants.ell
    best = (math.inf, math.nan, math.nan)
    for ratio in np.linspace(0.005, 0.995, 199):
        rate = ratio * constants.rho
        weighted = norms * np.exp(rate * times)
        if weighted[-1] > 0.5:  # the peak may lie beyond the horizon: not a valid sample of this rate
            continue
        M = float(weighted.max())
        r = radius_formula(
            M, constants.norm_B, constants.diameter.value, rate, constants.timing.tau_min, factor, math.exp
        )
        best = min(best, (r, ratio, M))
    return {"r": best[0], "ratio": best[1], "M": best[2], "samples": int(times.size)}


def constants_row(problem, repeats: int) -> dict[str, Any]:
    seconds, c = timed(lambda: compute_constants(problem), repeats)
    return {
        "n": problem.plant.n,
        "seconds": seconds,
        "M": c.M,
        "M_sampled": c.peak.value,
        "M_certified": c.bound.certified,
        "rho": c.rho,
        "rho_used": c.rho_used,
        "r": c.radii.r,
        "r_certified": c.radii.certified,
        "r_certified_upper": c.radii.upper["r"],
        "method": c.bound.method,
        "constants": c,
    }


def dense_sampled_peak(A: np.ndarray, rate: float, step: float = 0.05, horizon: float = 20.0) -> float:
    """max_k ||e^{A t_k}|| e^{rate t_k} on a uniform grid (one expm, repeated products, SVD norms)."""
    propagator, power, peak = scipy.linalg.expm((A + rate * np.eye(A.shape[0])) * step), np.eye(A.shape[0]), 1.0
    for _ in range(int(round(horizon / step))):
        power = propagator @ power
        peak = max(peak, float(np.linalg.norm(power, 2)))
    return peak


def swing_row(n: int) -> dict[str, Any]:
    """Constants and check of a swing network of n states, with the dense sampled peak at the chosen rate."""
    problem = swing_network(n // 2, 3, 13, "box")
    row = constants_row(problem, 1)
    constants = row.pop("constants")
    row["dense_peak"] = dense_sampled_peak(problem.plant.A, constants.rho_used)
    row["check_seconds"], result = timed(lambda: check_hypotheses(problem), 1)
    row["check_failing"] = result.not_holding
    return row


def simulate_row(n: int) -> dict[str, Any]:
    problem = chain_plant(n, scale=50.0)
    row: dict[str, Any] = {"n": n}
    for reset in ("mid", "random"):
        seconds, arc = timed(lambda reset=reset: simulate(problem, 80.0, reset=reset), 2)
        row[reset] = {"seconds": seconds, "jumps": int(arc.j[-1]), "x_final_norm": float(np.linalg.norm(arc.x[-1]))}
        row[f"{reset}_arc"] = arc
    return row


def exponential_per_flow(n: int, modal_arc) -> dict[str, Any]:
    """The random-reset run with one expm per new flow length (no modal flows), and its agreement."""
    problem = chain_plant(n, scale=50.0)
    saved = LinearFlow.modal
    LinearFlow.modal = None  # class attribute shadows the cached property: every flow by expm
    try:
        seconds, arc = timed(lambda: simulate(problem, 80.0, reset="random"), 1)
    finally:
        LinearFlow.modal = saved
    same_jumps = arc.jump_kinds == modal_arc.jump_kinds and np.array_equal(arc.t, modal_arc.t)
    difference = float(np.linalg.norm(arc.x[-1] - modal_arc.x[-1]) / np.linalg.norm(arc.x[-1]))
    return {"seconds": seconds, "same_jumps_and_times": bool(same_jumps), "final_state_relative_difference": difference}


def design_row(n: int) -> dict[str, Any]:
    """(f): the design on the banded plant of n states, against the random-search baseline."""
    from bench_design import baseline

    from hfo_analysis.design import design_prefeedback

    problem = banded_plant(n)
    seconds, design = timed(lambda: design_prefeedback(problem, 1e-3), 1)
    r = design.r_certified_upper if design.constants.radii.certified else design.r
    reference = baseline(problem, design.K, samples=DESIGN_SAMPLES)
    return {
        "n": n,
        "seconds": seconds,
        "r": r,
        "r_certified": design.constants.radii.certified,
        "family": design.family,
        "failing_hypotheses": list(design.failing_hypotheses),
        "r_open_loop": None if design.open_loop is None else design.open_loop.radii.upper["r"],
        "method": design.method,
        "baseline": reference,
        "ratio_to_baseline": r / reference["best_certified"],
    }


def wall(arguments: list[str], repeats: int) -> float:
    """Best wall time of a fresh interpreter running ``arguments``."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, *arguments], check=True, capture_output=True, cwd=ROOT)
        best = min(best, time.perf_counter() - start)
    return best


def figure(report: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6.4, 5.4))
    series = [
        ("constants, banded non-normal", report["banded"], lambda r: r["seconds"]["best"], "o-"),
        ("constants, symmetric chain", report["chain"], lambda r: r["seconds"]["best"], "s-"),
        ("check, banded (m = 2)", report["check"], lambda r: r["seconds"]["best"], "^-"),
        ("simulate 1e4 jumps, mid reset", report["simulate"], lambda r: r["mid"]["seconds"]["best"], "v--"),
        ("simulate 1e4 jumps, random reset", report["simulate"], lambda r: r["random"]["seconds"]["best"], "d--"),
        ("constants, swing network", report.get("swing", []), lambda r: r["seconds"]["best"], "*-"),
        ("check, swing network (m = 3)", report.get("swing", []), lambda r: r["check_seconds"]["best"], "X-"),
    ]
    for label, rows, value, style in series:
        ax.loglog([r["n"] for r in rows], [value(r) for r in rows], style, label=label)
    baseline = report["exponential_per_flow_200"]["seconds"]["best"]
    ax.loglog([200], [baseline], "kx", markersize=9, label="simulate random, one expm per flow (before)")
    design = report.get("design", [])
    ax.loglog([r["n"] for r in design], [r["seconds"]["best"] for r in design], "P-", label="design, banded (auto)")
    ax.set_xticks(sorted({*BANDED, *CHAIN, *CHECK, *SIMULATE, *DESIGN, *SWING}))
    ax.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("number of states n")
    ax.set_ylabel("wall time [s] (best of repeats, one BLAS thread)")
    ax.set_title("hfo_analysis at scale")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    fig.tight_layout()
    fig.savefig(OUTPUT / "scale.png", dpi=130)


def design_only() -> None:
    """Re-run (f) only; the other parts are read from the stored scale.json."""
    report = json.loads((OUTPUT / "scale.json").read_text())
    report["design_load_average"] = {"before": list(__import__("os").getloadavg())}
    report["design"] = []
    for n in DESIGN:
        report["design"].append(design_row(n))
        print(f"design n = {n}: {report['design'][-1]['seconds']['best']:.1f} s, r = {report['design'][-1]['r']:.5g}")
    report["design_load_average"]["after"] = list(__import__("os").getloadavg())
    (OUTPUT / "scale.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    figure(report)
    (OUTPUT / "scale.md").write_text(markdown(report))
    print(markdown(report))


def main() -> None:
    if "--design" in sys.argv:
        design_only()
        return
    load = {"before": list(__import__("os").getloadavg())}
    banded = []
    for n in BANDED:
        row = constants_row(banded_plant(n), 1 if n >= 200 else 3)
        row["sampled_best"] = sampled_best_r(banded_plant(n), row.pop("constants"))
        row["r_over_best"] = row["r"] / row["sampled_best"]["r"]
        banded.append(row)
        print(f"banded n = {n}: {row['seconds']['best']:.2f} s, r = {row['r']:.4g}, ratio {row['r_over_best']:.3f}")
    chain = []
    for n in CHAIN:
        row = constants_row(chain_plant(n), 1 if n >= 200 else 3)
        row.pop("constants")
        chain.append(row)
        print(f"chain n = {n}: {row['seconds']['best']:.2f} s, M = {row['M']}")
    check = []
    for n in CHECK:
        problem = banded_plant(n)
        seconds, result = timed(lambda problem=problem: check_hypotheses(problem), 1 if n >= 200 else 2)
        check.append({"n": n, "seconds": seconds, "all_hold": result.all_hold})
        print(f"check n = {n}: {seconds['best']:.2f} s")
    swing = []
    for n in SWING:
        swing.append(swing_row(n))
        seconds = (swing[-1]["seconds"]["best"], swing[-1]["check_seconds"]["best"])
        print(f"swing n = {n}: constants {seconds[0]:.2f} s, check {seconds[1]:.2f} s")
    banded_plant(200).save(OUTPUT / "_banded200.toml")
    check_cli = wall(["-m", "hfo_analysis", "check", str(OUTPUT / "_banded200.toml")], 1)
    (OUTPUT / "_banded200.toml").unlink()
    simulations = []
    for n in SIMULATE:
        simulations.append(simulate_row(n))
        print(
            f"simulate n = {n}: mid {simulations[-1]['mid']['seconds']['best']:.2f} s, "
            f"random {simulations[-1]['random']['seconds']['best']:.2f} s"
        )
    modal_200 = next(row for row in simulations if row["n"] == 200)["random_arc"]
    baseline = exponential_per_flow(200, modal_200)
    for row in simulations:
        row.pop("mid_arc")
        row.pop("random_arc")
    design = [design_row(n) for n in DESIGN]
    startup = {
        "import_hfo_analysis": wall(["-c", "import hfo_analysis"], 5),
        "hfo_help": wall(["-m", "hfo_analysis", "--help"], 5),
        "hfo_constants_section6": wall(["-m", "hfo_analysis", "constants", "problems/paper_section6.toml"], 3),
    }
    load["after"] = list(__import__("os").getloadavg())
    report = {
        "machine": machine(),
        "load_average": load,
        "targets_seconds": TARGETS,
        "r_within": RATIO_WITHIN,
        "banded": banded,
        "chain": chain,
        "check": check,
        "hfo_check_cli_200_wall": check_cli,
        "swing": swing,
        "simulate": simulations,
        "exponential_per_flow_200": baseline,
        "startup_wall": startup,
        "design": design,
    }
    OUTPUT.mkdir(parents=True, exist_ok=True)
    (OUTPUT / "scale.json").write_text(json.dumps(report, indent=2, default=str) + "\n")
    figure(report)
    (OUTPUT / "scale.md").write_text(markdown(report))
    print(markdown(report))


def markdown(report: dict[str, Any]) -> str:
    m, load, startup = report["machine"], report["load_average"], report["startup_wall"]
    lines = [
        "# Scale: certified constants, check and exact simulation for 20-500 states (issue 11)",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores shared with other jobs (load average {load['before'][0]:.1f} "
        f"before, {load['after'][0]:.1f} after), one BLAS thread; Python {m['python']}, numpy {m['numpy']}, "
        f"scipy {m['scipy']}. Times are wall seconds, best of the repeats. Generated by "
        "`python studies/benchmarks/bench_scale.py`.",
        "",
        "![time against n](scale.png)",
        "",
        "## Certified constants, banded non-normal family",
        "",
        "M is certified by the grid bound (ball-arithmetic enclosure of e^(Ah), rigorous floating-point "
        "products and norms) above 12 states, by the Lyapunov SDP verified in exact rationals up to 12; "
        "the best sampled r is computed independently (SVD norms of e^(At) on a uniform grid, 199 ratios).",
        "",
        "| n | time [s] | target [s] | rho'/rho | M (certified) | M sampled | r (certified upper) "
        "| best sampled r (ratio) | r / best |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in report["banded"]:
        target = report["targets_seconds"].get(f"banded_{row['n']}")
        best = row["sampled_best"]
        lines.append(
            f"| {row['n']} | {row['seconds']['best']:.2f} | {'' if target is None else f'{target:g}'} "
            f"| {row['rho_used'] / row['rho']:.4f} | {row['M']:.4g} ({'yes' if row['M_certified'] else 'NO'}) "
            f"| {row['M_sampled']:.4g} | {row['r_certified_upper']:.5g} ({'yes' if row['r_certified'] else 'NO'}) "
            f"| {best['r']:.5g} ({best['ratio']:.3f}) | {row['r_over_best']:.3f} |"
        )
    lines += [
        "",
        f"Done when: every r / best <= {report['r_within']:g} and the times within their targets.",
        "",
        "## Certified constants, symmetric chain A = (n/4) tridiag(1, -2, 1)",
        "",
        "| n | time [s] | target [s] | M | rho'/rho | how |",
        "|---|---|---|---|---|---|",
    ]
    for row in report["chain"]:
        target = report["targets_seconds"].get(f"chain_{row['n']}")
        lines.append(
            f"| {row['n']} | {row['seconds']['best']:.2f} | {'' if target is None else f'{target:g}'} | {row['M']:g} "
            f"| {row['rho_used'] / row['rho']:.6f} | {row['method'].split(':')[0]} |"
        )
    lines += ["", "## Hypothesis check, banded family (m = 2)", "", "| n | check_hypotheses [s] |", "|---|---|"]
    lines += [f"| {row['n']} | {row['seconds']['best']:.2f} |" for row in report["check"]]
    lines += [
        "",
        f"`hfo check` at n = 200 (fresh interpreter, wall): {report['hfo_check_cli_200_wall']:.2f} s (target 10 s).",
        "",
        "## Lightly damped swing networks (3 inputs, box U)",
        "",
        "`corpus.swing_network(n / 2, 3, 13, 'box')`: rho ~ 0.05 with dozens of oscillatory modes near it. The dense "
        "peak is an independent sample of sup_t ||e^(At)|| e^(rho' t) at the chosen rate (SVD norms, step 0.05 up to "
        "t = 20, where the peak lies).",
        "",
        "| n | constants [s] | rho'/rho | M (certified) | dense peak | M / dense | r (certified upper) | check [s] "
        "| failing checks |",
        "|---|---|---|---|---|---|---|---|---|",
        *[
            f"| {row['n']} | {row['seconds']['best']:.2f} | {row['rho_used'] / row['rho']:.4f} "
            f"| {row['M']:.5g} ({'yes' if row['M_certified'] else 'NO'}) | {row['dense_peak']:.5g} "
            f"| {row['M'] / row['dense_peak']:.4f} | {row['r_certified_upper']:.5g} "
            f"({'yes' if row['r_certified'] else 'NO'}) | {row['check_seconds']['best']:.2f} "
            f"| {', '.join(row['check_failing']) or 'none'} |"
            for row in report.get("swing", [])
        ],
        "",
        "## Exact simulation, chain A = 50 tridiag(1, -2, 1), T = 80",
        "",
        "| n | mid reset [s] | jumps | random reset [s] | jumps |",
        "|---|---|---|---|---|",
    ]
    for row in report["simulate"]:
        lines.append(
            f"| {row['n']} | {row['mid']['seconds']['best']:.3f} | {row['mid']['jumps']} "
            f"| {row['random']['seconds']['best']:.3f} | {row['random']['jumps']} |"
        )
    base = report["exponential_per_flow_200"]
    lines += [
        "",
        f"n = 200, random resets with one matrix exponential per new flow length (the path before): "
        f"{base['seconds']['best']:.2f} s; same jumps and times: {base['same_jumps_and_times']}; final state "
        f"relative difference {base['final_state_relative_difference']:.2e} (target 1e-10). Target for the "
        "modal path: < 1.5 s.",
        "",
        "## Start-up (fresh interpreter, wall)",
        "",
        "| command | time [s] | target [s] |",
        "|---|---|---|",
        f"| `python -c 'import hfo_analysis'` | {report['startup_wall']['import_hfo_analysis']:.3f} | |",
        f"| `hfo --help` | {report['startup_wall']['hfo_help']:.3f} | 0.5 |",
        f"| `hfo constants problems/paper_section6.toml` | {startup['hfo_constants_section6']:.3f} | 1.5 |",
        "",
        "`hfo constants` imports cvxpy for the QP of the steady-state optimum (`hfo_analysis.optimum`), "
        "most of its wall time on this machine; `hfo --help` and `import hfo_analysis` import none of it.",
    ]
    return "\n".join(lines + _design_lines(report)) + "\n"


def _design_lines(report: dict[str, Any]) -> list[str]:
    """(f): the design table."""
    if not report.get("design"):
        return []
    load = report.get("design_load_average", report["load_average"])
    lines = [
        "",
        "## Pre-feedback design, banded family (eta = 1e-3, `--method auto`)",
        "",
        f"Load average {load['before'][0]:.1f} before, {load['after'][0]:.1f} after. The baseline is the random "
        f"search of `bench_design.py` ({2 * DESIGN_SAMPLES} random and local gains plus 40 gains -kappa B^T, ranked "
        "by r with the sampled peak as M, the best 3 that certify kept). Above the budget's max_sdp_states = 30 the "
        f"design has no Lyapunov-gain SDP. Target n = 50: < {DESIGN_TARGET:g} s.",
        "",
        "| n | time [s] | r (design, certified upper) | family | Theorem 1 | baseline r | design / baseline "
        "| open-loop r |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in report["design"]:
        holds = "holds" if not row["failing_hypotheses"] else "fails: " + ", ".join(row["failing_hypotheses"])
        lines.append(
            f"| {row['n']} | {row['seconds']['best']:.1f} | {row['r']:.6g}{'' if row['r_certified'] else ' *'} "
            f"| {row['family']} | {holds} | {row['baseline']['best_certified']:.6g} | {row['ratio_to_baseline']:.3f} "
            f"| {row['r_open_loop']:.6g} |"
        )
    return lines


if __name__ == "__main__":
    main()
