"""Benchmark of the exact simulator and the compiled polytope projection against their baselines.

Run ``python studies/benchmarks/bench_simulate.py``; it writes ``reports/benchmarks/simulate.json``
and ``reports/benchmarks/simulate.md``. Three timings, each repeated (best and median reported):

(a) ``hfo_analysis.simulate`` against the solve_ivp reference simulator of the test suite
    (``tests/reference_simulator.py``: DOP853 with rtol = atol = 1e-12 between jumps, terminal
    events on the timers) on the Section VI example with T = 60. Target: at least 100x faster.
(b) ``simulate`` on a stable 200-state plant over about 1e4 jumps (``mid`` reset). Target: < 2 s.
(c) ``Polytope.project`` (the QP compiled once by cvxpy, re-solved by Clarabel) against building
    and solving a fresh cvxpy problem with Clarabel per call, on points outside the polytope.
    Target: at least 20x faster.

Besides, the 200-state plant is also simulated over a short horizon by the solve_ivp baseline, and
both projections are compared with the exact KKT projection of the test suite.

OpenBLAS is limited to one thread (the script restarts itself with ``OPENBLAS_NUM_THREADS=1``
unless that variable is set): on a shared 2-core machine its threads contend, and a 200 x 200
product is then about 25 times slower than on one thread.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import json
import sys
from types import ModuleType
from typing import Any

import cvxpy as cp
import numpy as np
from common import OUTPUT, ROOT, machine, single_blas_thread, timed

from hfo_analysis import (
    Algorithm,
    Box,
    FOProblem,
    InitialCondition,
    Objective,
    Plant,
    Polytope,
    Timing,
    load_problem,
    simulate,
)

TARGETS = {"section6_speedup": 100.0, "large_plant_seconds": 2.0, "projection_speedup": 20.0}


def load_reference_simulator() -> ModuleType:
    """Import ``tests/reference_simulator.py`` (the one solve_ivp baseline, shared with the tests)."""
    path = ROOT / "tests" / "reference_simulator.py"
    spec = importlib.util.spec_from_file_location("reference_simulator", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


def per_call(seconds: dict[str, float], calls: int) -> dict[str, float]:
    """Timings of :func:`timed` divided by the number of calls inside one run."""
    return {key: value if key == "repeats" else value / calls for key, value in seconds.items()}


def section6_benchmark(reference: ModuleType) -> dict[str, Any]:
    """(a) simulate vs the solve_ivp reference on Section VI, T = 60, post_jump sampling, mid reset."""
    problem = load_problem(ROOT / "problems" / "paper_section6.toml")
    options = {"sampling": "post_jump", "reset": "mid"}
    fast, arc = timed(lambda: simulate(problem, 60.0, **options), 7)
    slow, baseline = timed(lambda: reference.simulate_reference(problem, 60.0, **options), 3)
    same_jumps = arc.jump_kinds == baseline.jump_kinds
    flows = int(np.sum(np.diff(arc.j) == 0))
    return {
        "t_end": 60.0,
        "options": options,
        "jumps": arc.jumps,
        "flows": flows,
        "simulate_microseconds_per_event": fast["best"] / (flows + arc.jumps) * 1e6,
        "solve_ivp_milliseconds_per_flow": slow["best"] / len(baseline.segments) * 1e3,
        "simulate_seconds": fast,
        "solve_ivp_seconds": slow,
        "speedup_best": slow["best"] / fast["best"],
        "speedup_median": slow["median"] / fast["median"],
        "same_jump_sequence": same_jumps,
        "max_jump_time_gap": float(np.max(np.abs(arc.jump_times - baseline.jump_times))) if same_jumps else None,
        "final_state_gap": float(np.max(np.abs(arc.state_matrix()[-1] - baseline.final_vector()))),
    }


def large_plant(n: int = 200, m: int = 2, p: int = 10, seed: int = 0) -> FOProblem:
    """A stable n-state plant (random, shifted to have spectral abscissa -0.5) with a box U."""
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n)) / np.sqrt(n)
    A = M - (np.max(np.linalg.eigvals(M).real) + 0.5) * np.eye(n)
    B, Psi = rng.normal(size=(n, m)), rng.normal(size=(p, n)) / np.sqrt(n)
    H = -Psi @ np.linalg.solve(A, B)
    Qu, Qy = np.eye(m), np.eye(p)
    gamma = 1.0 / float(np.linalg.eigvalsh(Qu + H.T @ Qy @ H)[-1])
    return FOProblem(
        Plant(A, B, Psi, np.zeros(p)),
        Objective(Qu, Qy, H @ np.full(m, 2.0)),
        Box(-np.ones(m), np.ones(m)),
        Timing(0.01, 0.03, 0.04),
        Algorithm(gamma),
        InitialCondition(x=rng.normal(size=n)),
        name="random-200",
    )


def large_plant_benchmark(reference: ModuleType) -> dict[str, Any]:
    """(b) simulate on a 200-state plant over about 1e4 jumps (mid reset); and a short horizon
    against the solve_ivp baseline (no target: it shows how the ratio changes with n)."""
    problem = large_plant()
    t_end = 78.0  # 1 / 0.01 + 1 / 0.035 jumps per unit time: about 1e4 jumps
    seconds, arc = timed(lambda: simulate(problem, t_end, reset="mid"), 3)
    short = 2.0037
    fast, short_arc = timed(lambda: simulate(problem, short, reset="mid"), 3)
    slow, baseline = timed(lambda: reference.simulate_reference(problem, short, reset="mid"), 3)
    return {
        "n": problem.plant.n,
        "m": problem.plant.m,
        "p": problem.plant.p,
        "t_end": t_end,
        "reset": "mid",
        "jumps": arc.jumps,
        "seconds": seconds,
        "short_horizon": {
            "t_end": short,
            "jumps": short_arc.jumps,
            "simulate_seconds": fast,
            "solve_ivp_seconds": slow,
            "speedup_best": slow["best"] / fast["best"],
            "same_jump_sequence": short_arc.jump_kinds == baseline.jump_kinds,
            "final_state_gap": float(np.max(np.abs(short_arc.state_matrix()[-1] - baseline.final_vector()))),
        },
    }


def projection_benchmark(reference: ModuleType, points: int = 200) -> dict[str, Any]:
    """(c) compiled Polytope.project vs a fresh cvxpy + Clarabel problem per call (points outside U),
    both checked against the exact KKT projection of the test suite."""
    rng = np.random.default_rng(1)
    m, k = 4, 12
    polytope = Polytope(rng.normal(size=(k, m)), rng.uniform(0.5, 1.5, size=k))
    samples = 4.0 * rng.normal(size=(4 * points, m))
    outside = np.array([v for v in samples if not polytope.contains(v, tol=0.0)])[:points]
    polytope.project(outside[0])  # compile once, outside the timing

    def compiled() -> np.ndarray:
        return np.array([polytope.project(v) for v in outside])

    def fresh() -> np.ndarray:
        results = []
        for v in outside:
            u = cp.Variable(m)
            problem = cp.Problem(cp.Minimize(cp.sum_squares(u - v)), [polytope.G @ u <= polytope.h])
            problem.solve(solver=cp.CLARABEL)
            results.append(u.value)
        return np.array(results)

    fast, projected = timed(compiled, 5)
    slow, solved = timed(fresh, 3)
    exact_projection = reference.polytope_projection(polytope.G, polytope.h)
    exact = np.array([exact_projection(v) for v in outside])
    return {
        "m": m,
        "constraints": k,
        "points": len(outside),
        "compiled_seconds_per_call": per_call(fast, len(outside)),
        "fresh_cvxpy_seconds_per_call": per_call(slow, len(outside)),
        "speedup_best": slow["best"] / fast["best"],
        "speedup_median": slow["median"] / fast["median"],
        "compiled_error": float(np.max(np.abs(projected - exact))),
        "fresh_cvxpy_error": float(np.max(np.abs(solved - exact))),
    }


def markdown(results: dict[str, Any]) -> str:
    """The short report table."""
    a, b, c, info = results["section6"], results["large_plant"], results["projection"], results["machine"]
    short = b["short_horizon"]
    compiled, fresh = c["compiled_seconds_per_call"], c["fresh_cvxpy_seconds_per_call"]

    def verdict(ok: bool) -> str:
        return "met" if ok else "**missed**"

    def ms(seconds: dict[str, float]) -> str:
        return f"{seconds['best'] * 1e3:.1f} / {seconds['median'] * 1e3:.1f} ms"

    lines = [
        "# Benchmark: exact simulator and compiled projection",
        "",
        "Generated by `python studies/benchmarks/bench_simulate.py`: wall times by `time.perf_counter`, best / median",
        "of the repeats (the first run of (b) also computes H of the 200-state plant: "
        f"{b['seconds']['first']:.3f} s in all).",
        "The solve_ivp baseline is `tests/reference_simulator.py`: DOP853, rtol = atol = 1e-12, terminal events on",
        "both timers, G1/G2/G3 written out independently. The machine is shared with other work: medians vary.",
        "",
        "| benchmark | ours | baseline | ratio (best / median) | target | |",
        "|---|---|---|---|---|---|",
        f"| (a) Section VI, T = 60, {a['jumps']} jumps, `simulate` vs solve_ivp | {ms(a['simulate_seconds'])} "
        f"| {ms(a['solve_ivp_seconds'])} | {a['speedup_best']:.0f}x / {a['speedup_median']:.0f}x | >= 100x "
        f"| {verdict(a['speedup_best'] >= 100)} |",
        f"| (b) {b['n']}-state plant, T = {b['t_end']:g}, {b['jumps']} jumps (reset {b['reset']}) | {ms(b['seconds'])} "
        f"| | | < 2 s | {verdict(b['seconds']['best'] < 2)} |",
        f"| (b') same plant, T = {short['t_end']:g}, {short['jumps']} jumps, vs solve_ivp "
        f"| {ms(short['simulate_seconds'])} "
        f"| {ms(short['solve_ivp_seconds'])} | {short['speedup_best']:.0f}x | (none) | |",
        f"| (c) `Polytope.project`, {c['m']}-D, {c['constraints']} constraints, {c['points']} points outside, "
        f"vs a fresh cvxpy + Clarabel problem per call | {compiled['best'] * 1e6:.0f} / {compiled['median'] * 1e6:.0f} "
        f"us per call | {fresh['best'] * 1e3:.2f} / {fresh['median'] * 1e3:.2f} ms per call "
        f"| {c['speedup_best']:.0f}x / {c['speedup_median']:.0f}x | >= 20x | {verdict(c['speedup_best'] >= 20)} |",
        "",
        f"Cost per event in (a): `simulate` {a['simulate_microseconds_per_event']:.1f} us per jump or flow "
        f"({a['jumps']} jumps, {a['flows']} flows), solve_ivp {a['solve_ivp_milliseconds_per_flow']:.2f} ms per flow.",
        "",
        f"Agreement with the baselines: (a) same jump sequence {a['same_jump_sequence']}, largest jump-time gap "
        f"{a['max_jump_time_gap']:.1e}, final-state gap {a['final_state_gap']:.1e}; (b') same jump sequence "
        f"{short['same_jump_sequence']}, final-state gap {short['final_state_gap']:.1e}; (c) largest error against the "
        f"exact KKT projection: compiled {c['compiled_error']:.1e}, fresh cvxpy (Clarabel defaults) "
        f"{c['fresh_cvxpy_error']:.1e}.",
        "",
        f"Machine: {info['cpu']}, {info['cores']} cores, {info['platform']}; Python {info['python']}, "
        f"numpy {info['numpy']}, scipy {info['scipy']}, cvxpy {info['cvxpy']}, clarabel {info['clarabel']}, "
        f"python-control {info['control']}; "
        f"OPENBLAS_NUM_THREADS={info['OPENBLAS_NUM_THREADS']}.",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    """Run the three benchmarks and write the JSON and Markdown reports."""
    single_blas_thread(__file__)
    reference = load_reference_simulator()
    results = {
        "section6": section6_benchmark(reference),
        "large_plant": large_plant_benchmark(reference),
        "projection": projection_benchmark(reference),
        "targets": TARGETS,
        "machine": machine(),
    }
    OUTPUT.mkdir(parents=True, exist_ok=True)
    (OUTPUT / "simulate.json").write_text(json.dumps(results, indent=2) + "\n")
    (OUTPUT / "simulate.md").write_text(markdown(results))
    print(markdown(results))


if __name__ == "__main__":
    main()
