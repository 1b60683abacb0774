"""Benchmark of the batched grid closeness (``hfo_analysis.arc.closeness``) against the pointwise loop.

Run ``python studies/benchmarks/bench_closeness.py``; it writes ``reports/benchmarks/closeness.json``
and ``reports/benchmarks/closeness.md``. The baseline is ``reference_closeness`` of
``tests/test_arc.py``: the same grid, one sampled point at a time with ``HybridArc.state_at`` (the
test suite checks the two agree). Timings, each repeated (best and median reported):

(a) ``closeness`` on Section VI arcs over T = 10 (``post_jump`` sampling, ``mid`` reset), tau = 200,
    points = 5 and 20: the perturbed example (``problems/paper_section6_perturbed.toml``, fewer jumps,
    so epsilon = inf) against the nominal one, and the nominal arcs of the resets ``max`` and ``mid``
    (a finite epsilon, every interval compared). Every call gets fresh copies of the arcs, so their
    exponentials are not cached yet (as for a new perturbed solution).
(b) ``robustness_margin`` as run by ``hfo robustness problems/paper_section6.toml --tau 50 --eps 0.5``,
    in-process with the batched closeness and with the reference loop in its place; and the
    command itself (a subprocess, so its wall time includes starting Python and the imports).
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from types import ModuleType
from typing import Any
from unittest import mock

from common import OUTPUT, ROOT, machine, single_blas_thread, timed

from hfo_analysis import Closeness, HybridArc, closeness, load_problem, simulate
from hfo_analysis import robustness as robustness_module

COMMAND = ["robustness", "problems/paper_section6.toml", "--tau", "50", "--eps", "0.5"]


def load_reference() -> ModuleType:
    """Import ``tests/test_arc.py`` (its ``reference_closeness`` is the baseline shared with the tests)."""
    sys.path.insert(0, str(ROOT / "tests"))
    spec = importlib.util.spec_from_file_location("test_arc", ROOT / "tests" / "test_arc.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def arcs() -> dict[str, HybridArc]:
    """The Section VI arcs of (a)."""
    nominal = load_problem(ROOT / "problems" / "paper_section6.toml")
    perturbed = load_problem(ROOT / "problems" / "paper_section6_perturbed.toml")
    options = {"sampling": "post_jump", "reset": "mid"}
    return {
        "nominal": simulate(nominal, 10.0, **options),
        "reset_max": simulate(nominal, 10.0, sampling="post_jump", reset="max"),
        "perturbed": simulate(perturbed, 10.0, perturbed=True, **options),
    }


def closeness_benchmark(reference: ModuleType) -> list[dict[str, Any]]:
    """(a) batched closeness vs the pointwise reference, fresh arcs (cold exponential caches) per call."""
    sampled, tau = arcs(), 200.0
    rows = []
    for first, second in (("perturbed", "nominal"), ("reset_max", "nominal")):
        a, b = sampled[first], sampled[second]
        for points in (5, 20):
            fast, result = timed(lambda a=a, b=b, points=points: closeness(replace(a), replace(b), tau, points), 7)
            slow, expected = timed(
                lambda a=a, b=b, points=points: reference.reference_closeness(replace(a), replace(b), tau, points), 3
            )
            rows.append(
                {
                    "pair": f"{first} vs {second}",
                    "jumps": [a.jumps, b.jumps],
                    "tau": tau,
                    "points": points,
                    "epsilon": result.epsilon,
                    "reference_epsilon": expected,
                    "difference": 0.0 if result.epsilon == expected else abs(result.epsilon - expected),
                    "batched_seconds": fast,
                    "reference_seconds": slow,
                    "speedup_best": slow["best"] / fast["best"],
                    "speedup_median": slow["median"] / fast["median"],
                }
            )
    return rows


def robustness_benchmark(reference: ModuleType) -> dict[str, Any]:
    """(b) the Section VI robustness margin (tau = 50, eps = 0.5, defaults) with each closeness."""
    problem = load_problem(ROOT / "problems" / "paper_section6.toml")

    def margin() -> Any:
        return robustness_module.robustness_margin(problem, 50.0, 0.5)

    def pointwise(first: HybridArc, second: HybridArc, tau: float, points: int = 20) -> Closeness:
        return Closeness(reference.reference_closeness(first, second, tau, points), tau, "pointwise reference")

    fast, result = timed(margin, 3)
    with mock.patch.object(robustness_module, "closeness", pointwise):
        slow, baseline = timed(margin, 2)
    values = [value for point in result.curve for value in point.per_solution]
    baseline_values = [value for point in baseline.curve for value in point.per_solution]
    same_deltas = [point.delta for point in result.curve] == [point.delta for point in baseline.curve]
    script = Path(sys.executable).parent / "hfo"  # the console script of this environment
    wall, _ = timed(lambda: subprocess.run([str(script), *COMMAND], cwd=ROOT, check=True, capture_output=True), 3)
    return {
        "command": "hfo " + " ".join(COMMAND),
        "evaluations": len(result.curve),
        "delta_max": result.delta_max,
        "same_delta_max": result.delta_max == baseline.delta_max,
        "same_deltas": same_deltas,
        "largest_relative_difference": max(
            0.0 if a == b else abs(a - b) / abs(b) for a, b in zip(values, baseline_values, strict=True)
        ),
        "batched_seconds": fast,
        "reference_seconds": slow,
        "speedup_best": slow["best"] / fast["best"],
        "command_wall_seconds": wall,
    }


def markdown(results: dict[str, Any]) -> str:
    """The short report table."""
    rows, margin, info = results["closeness"], results["robustness"], results["machine"]

    def ms(seconds: dict[str, float], unit: str = "ms") -> str:
        scale = 1e3 if unit == "ms" else 1.0
        return f"{seconds['best'] * scale:.2f} / {seconds['median'] * scale:.2f} {unit}"

    lines = [
        "# Benchmark: batched grid closeness",
        "",
        "Generated by `python studies/benchmarks/bench_closeness.py`: wall times by `time.perf_counter`, best / median",
        "of the repeats. The baseline is `reference_closeness` of `tests/test_arc.py`, the same grid one sampled point",
        "at a time with `HybridArc.state_at` (the tests check that both agree to 1e-12). The machine is shared with",
        "other work: medians vary.",
        "",
        "| (a) `closeness`, Section VI, T = 10, tau = 200 | jumps | points | epsilon | batched | pointwise loop "
        "| ratio (best / median) | difference |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['pair']} | {row['jumps'][0]}, {row['jumps'][1]} | {row['points']} | {row['epsilon']:.6g} "
            f"| {ms(row['batched_seconds'])} | {ms(row['reference_seconds'])} "
            f"| {row['speedup_best']:.0f}x / {row['speedup_median']:.0f}x | {row['difference']:.1e} |"
        )
    lines += [
        "",
        "Each call of (a) gets fresh copies of the arcs, so the matrix exponentials are computed in it (as for a new",
        "perturbed solution); with epsilon = inf (a jump index the other arc lacks) the batched version stops before",
        "evaluating any state, the loop only after comparing the intervals up to it.",
        "",
        f"(b) `robustness_margin` as run by `{margin['command']}` (its defaults; {margin['evaluations']} values of "
        f"delta): batched {ms(margin['batched_seconds'], 's')}, with the pointwise loop "
        f"{ms(margin['reference_seconds'], 's')} ({margin['speedup_best']:.1f}x); same delta_max "
        f"{margin['same_delta_max']} ({margin['delta_max']:.6g}), same deltas evaluated {margin['same_deltas']}, "
        "largest relative difference of the closeness of a sampled solution "
        f"{margin['largest_relative_difference']:.1e}. The command itself takes "
        f"{ms(margin['command_wall_seconds'], 's')} of wall time, most of it starting Python and importing numpy, "
        "scipy, cvxpy and python-control.",
        "",
        f"Machine: {info['cpu']}, {info['cores']} cores, {info['platform']}; Python {info['python']}, "
        f"numpy {info['numpy']}, scipy {info['scipy']}; OPENBLAS_NUM_THREADS={info['OPENBLAS_NUM_THREADS']}.",
        "",
    ]
    return "\n".join(lines)


def main() -> None:
    """Run both benchmarks and write the JSON and Markdown reports."""
    single_blas_thread(__file__)
    reference = load_reference()
    results = {
        "closeness": closeness_benchmark(reference),
        "robustness": robustness_benchmark(reference),
        "machine": machine(),
    }
    OUTPUT.mkdir(parents=True, exist_ok=True)
    (OUTPUT / "closeness.json").write_text(json.dumps(results, indent=2) + "\n")
    (OUTPUT / "closeness.md").write_text(markdown(results))
    print(markdown(results))


if __name__ == "__main__":
    main()
