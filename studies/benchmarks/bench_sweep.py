"""Benchmark of ``hfo sweep``: the 25-point Table I sweep on the local and the processes scheduler.

Run ``python studies/benchmarks/bench_sweep.py``; it writes ``reports/benchmarks/sweep.json`` and
``reports/benchmarks/sweep.md`` (``--output DIR`` elsewhere; ``--baseline JSON`` adds the numbers of an
earlier run, of an earlier version of :mod:`hfo_analysis.sweep`, as "before"). The sweep is the grid of
Table I on ``problems/paper_section6_perturbed.toml``: ``perturbation.scale`` in {0.1, 0.3, 0.5, 0.7, 0.9}
times ``perturbation.kappa_c+perturbation.kappa_g`` in {-2, -1.5, -1, -0.5, 0.5}, evaluated with
``what="simulate"`` (t_end = 30) and ``what="check"``, each

- on ``local`` (Dask's synchronous scheduler in this process) and
- on a ``distributed.LocalCluster`` with one single-threaded worker process per core, started and warmed
  once (start-up and warm-up reported separately); the sweeps connect to its address (what
  ``scheduler="processes"`` does, minus start-up and warm-up).

The two schedulers alternate, run by run, so that both see the same load of the shared machine. The
end-to-end ``scheduler="processes"`` simulate sweep (start-up, warm-up, sweep, shut-down) is timed in
this process, whose workers import the package while they start (``multiprocessing`` re-imports this
script in them, as it does the ``hfo`` script), and in a fresh ``python -c`` process, whose workers start
cold (the Python API, a notebook). A probe times a pure-Python loop on one worker and on all workers at
once: ``effective_cores`` is how many cores the sweep could use while it ran.

The per-process cache of the nominal constants is cleared before every run, so each run computes
them once, as a fresh sweep does. The rows of both schedulers are compared.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from common import OUTPUT, ROOT, machine, single_blas_thread

single_blas_thread(__file__)

from hfo_analysis import execution as execution_module  # noqa: E402
from hfo_analysis import load_problem  # noqa: E402
from hfo_analysis import sweep as sweep_module  # noqa: E402

SETS = [
    "perturbation.scale=0.1,0.3,0.5,0.7,0.9",
    "perturbation.kappa_c+perturbation.kappa_g=-2,-1.5,-1,-0.5,0.5",
]
CASES = {"simulate": {"t_end": 30.0}, "check": {}}
REPEATS = 7
END_TO_END_REPEATS = 3
PROBLEM = ROOT / "problems" / "paper_section6_perturbed.toml"
COLD = f"""
import time
from hfo_analysis import load_problem, run_sweep
problem = load_problem({str(PROBLEM)!r})
start = time.perf_counter()
run_sweep(problem, {SETS!r}, what="simulate", scheduler="processes", t_end=30.0)
print(time.perf_counter() - start)
"""


def _clear_cache() -> None:
    sweep_module._constants_cached.cache_clear()


def _spin() -> float:
    """Seconds of a fixed pure-Python loop (the CPU probe)."""
    start = time.perf_counter()
    total = 0
    for i in range(3_000_000):
        total += i
    return time.perf_counter() - start


def effective_cores(client) -> float:
    """Cores available to the workers now: workers x (loop time on one worker / loop time on all at once)."""
    workers = list(client.nthreads())
    alone = min(client.submit(_spin, workers=[workers[0]], pure=False).result() for _ in range(2))
    together = max(client.run(_spin).values())
    return len(workers) * alone / together


def summary(times: list[float]) -> dict[str, Any]:
    """First, best and median wall time of the runs, and the runs."""
    return {"first": times[0], "best": min(times), "median": statistics.median(times), "runs": times}


def run(problem, what: str, scheduler: str, client=None) -> tuple[float, list[dict[str, Any]]]:
    """Wall time and rows of one sweep with a cold nominal-constants cache (here and in the workers)."""
    _clear_cache()
    if client is not None:
        client.run(_clear_cache)
    start = time.perf_counter()
    rows = sweep_module.run_sweep(problem, SETS, what=what, scheduler=scheduler, **CASES[what])
    return time.perf_counter() - start, rows


def end_to_end(problem) -> dict[str, Any]:
    """``scheduler="processes"`` simulate sweeps timed here and in fresh processes (cold workers)."""
    here = [run(problem, "simulate", "processes")[0] for _ in range(END_TO_END_REPEATS)]
    cold = []
    for _ in range(END_TO_END_REPEATS):
        output = subprocess.run([sys.executable, "-c", COLD], capture_output=True, text=True, check=True).stdout
        cold.append(float(output.strip().splitlines()[-1]))
    return {"this_process": summary(here), "fresh_process": summary(cold)}


def main() -> None:
    """Time the sweeps and write the JSON and Markdown reports."""
    from distributed import Client

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=Path, default=OUTPUT, help="directory of sweep.json and sweep.md")
    parser.add_argument("--baseline", type=Path, help="sweep.json of an earlier run, reported as 'before'")
    args = parser.parse_args()
    problem = load_problem(PROBLEM)
    results: dict[str, Any] = {"points": 25, "sets": SETS, "cases": CASES, "repeats": REPEATS, "sweeps": {}}
    start = time.perf_counter()
    cluster = execution_module.local_cluster()
    client = Client(cluster)
    client.wait_for_workers(len(cluster.workers))
    results["cluster_startup_seconds"] = time.perf_counter() - start
    start = time.perf_counter()
    execution_module.warm_workers(client)
    results["worker_warmup_seconds"] = time.perf_counter() - start
    results["workers"] = len(cluster.workers)
    address = cluster.scheduler_address
    probes = [effective_cores(client)]
    try:
        for what in CASES:
            times: dict[str, list[float]] = {"local": [], "processes": []}
            for _ in range(REPEATS):
                seconds, local_rows = run(problem, what, "local")
                times["local"].append(seconds)
                seconds, remote_rows = run(problem, what, address, client)
                times["processes"].append(seconds)
            local, remote = summary(times["local"]), summary(times["processes"])
            results["sweeps"][what] = {
                "local_seconds": local,
                "processes_seconds": remote,
                "speedup_best": local["best"] / remote["best"],
                "speedup_median": local["median"] / remote["median"],
                "identical_rows": json.dumps(local_rows) == json.dumps(remote_rows),
                "failed_points": sum(row["status"] == "failed" for row in local_rows),
                "hurwitz_points": sum(bool(row["hurwitz"]) for row in local_rows),
            }
            probes.append(effective_cores(client))
    finally:
        client.close()
        cluster.close()
    results["effective_cores"] = probes
    results["processes_end_to_end_simulate_seconds"] = end_to_end(problem)
    results["machine"] = machine() | {name: importlib.metadata.version(name) for name in ("dask", "distributed")}
    if args.baseline is not None:
        results["before"] = json.loads(args.baseline.read_text())
    args.output.mkdir(parents=True, exist_ok=True)
    (args.output / "sweep.json").write_text(json.dumps(results, indent=2) + "\n")
    (args.output / "sweep.md").write_text(markdown(results))
    print(markdown(results))


def _s(seconds: dict[str, float]) -> str:
    return f"{seconds['best']:.2f} / {seconds['median']:.2f} s"


def _table(results: dict[str, Any]) -> list[str]:
    labels = {"simulate": "`what=simulate`, t_end = 30", "check": "`what=check` (every hypothesis)"}
    lines = [
        "| sweep | local | processes | speed-up (best / median) | identical rows | Hurwitz points |",
        "|---|---|---|---|---|---|",
    ]
    for what, sweep in results["sweeps"].items():
        median = f"{sweep['speedup_median']:.2f}x" if "speedup_median" in sweep else "-"
        lines.append(
            f"| {labels[what]} | {_s(sweep['local_seconds'])} | {_s(sweep['processes_seconds'])} "
            f"| {sweep['speedup_best']:.2f}x / {median} | {sweep['identical_rows']} | {sweep['hurwitz_points']} of 25 |"
        )
    return lines


def _facts(results: dict[str, Any]) -> str:
    """Start-up, warm-up, end-to-end and CPU probe of one run, in one paragraph."""
    text = f"cluster start-up {results['cluster_startup_seconds']:.2f} s"
    if "worker_warmup_seconds" in results:
        text += f", worker warm-up {results['worker_warmup_seconds']:.2f} s"
    ends = results["processes_end_to_end_simulate_seconds"]
    if isinstance(ends, dict):
        text += (
            f"; end-to-end `processes` simulate sweep {_s(ends['this_process'])} (this process), "
            f"{_s(ends['fresh_process'])} (fresh `python -c`, cold workers)"
        )
    else:
        text += f"; end-to-end `processes` simulate sweep {ends:.2f} s (one run)"
    if "effective_cores" in results:
        text += "; effective cores " + ", ".join(f"{cores:.1f}" for cores in results["effective_cores"])
    return text + "."


def markdown(results: dict[str, Any]) -> str:
    """The short report: the table of this run, the table of the baseline, the reading."""
    info = results["machine"]
    lines = [
        "# Benchmark: parameter sweeps on Dask (`hfo sweep`)",
        "",
        "Generated by `python studies/benchmarks/bench_sweep.py`: wall times by `time.perf_counter`, best / median",
        f"of {results['repeats']} runs (local and processes alternating), of the 25-point Table I sweep",
        f"(`{SETS[0]}`, `{SETS[1]}`) on `problems/paper_section6_perturbed.toml` (the perturbed model H_FO^iota;",
        "A + mu J is Hurwitz only for mu = 0.1). `local` is Dask's synchronous scheduler in this process;",
        f"`processes` is a `distributed.LocalCluster` of {results['workers']} single-threaded worker processes (one",
        "per core), started and warmed once and reused. Each run starts with a cold cache of the nominal constants.",
        "",
        *_table(results),
        "",
        f"This run: {_facts(results)}",
    ]
    if "before" in results:
        before = results["before"]
        lines += [
            "",
            "Before (the previous `hfo_analysis/sweep.py`: one task per point, every point waiting for the",
            "nominal-constants task, no warm-up; same script and machine, run just before):",
            "",
            *_table(before),
            "",
            f"Before: {_facts(before)}",
        ]
    lines += [
        "",
        "Where the time went (measured on this machine with the previous version, warm cluster): a no-op task",
        "costs 10 ms alone and 2.4 ms per task in a batch of 25 (~60 ms of task overhead per sweep); every point",
        "waited for the one nominal-constants task (70-90 ms) while the other worker idled; the 5 Hurwitz points",
        "(mu = 0.1) cost 50 ms in `simulate` against 8 ms for the others; a cold worker imports the package",
        "(cvxpy, casadi, control: 1.5 s) in its first task, and the second worker's import came only after the",
        "first worker's import and nominal task, so the two imports ran one after the other. Above all the",
        "`effective cores` probe: the other engineers' jobs leave this sweep between 0.7 and 1.9 of the 2 cores,",
        "and at 1 core no scheduler can beat `local`. Now: the workers are warmed together before the first task",
        "(`_warm_workers`, the warm-up line; the workers of this script and of `hfo` import the package while",
        "they start, so there it is one round trip), the problem is scattered once, the constants are a",
        "high-priority task the points do not wait for (the client builds the rows), and the points go in",
        "chunks of decreasing size (7, 5, 4, 3, 2, 1, 1, 1, 1 for 25 points on 2 workers), streamed per chunk.",
        "The before and after runs above did not see the same load (compare their effective cores); read them",
        "with the A/B paragraph below (added by hand), which alternated old and new clients on one cluster.",
        "",
        f"Machine: {info['cpu']}, {info['cores']} cores, {info['platform']}; Python {info['python']}, "
        f"numpy {info['numpy']}, cvxpy {info['cvxpy']}, dask {info['dask']}, distributed {info['distributed']}; "
        f"OPENBLAS_NUM_THREADS={info['OPENBLAS_NUM_THREADS']}.",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
