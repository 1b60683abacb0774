"""Benchmark of the closed-loop verdict (issue 9) on a seeded corpus of random problems.

Run ``python studies/benchmarks/bench_verdicts.py [--count 300] [--seed 0]``; it writes
``reports/benchmarks/verdicts.json`` and ``reports/benchmarks/verdicts.md``.

For each problem of :mod:`verdict_corpus` and each sampling (``post_jump``, ``pre_jump``,
``measured``) it times :func:`~hfo_analysis.convergence.closed_loop_verdict` and cross-checks the
answer by simulation:

* ``true``: four simulations (resets min, max, mid, random) from different initial states
  (random x, u and z != u, timers anywhere in their ranges) along which every input period must
  contract the period state's distance to the fixed point in the certificate's norm P by the
  certified c: ||s_{p+1} - s*||_P <= c ||s_p - s*||_P from the third input change on (before it
  the held sample and z are arbitrary), up to the floating-point noise of the simulated states;
* ``false``: the witness (its periodic timing) simulated from Pi_U(u* + s (1, ..., -0.5)), s <= 1e-8
  small enough for the linearisation to hold for two cycles, for up to 3000 periods: the error must
  grow more than twofold; the deviation of its rate per period (while below 1e-3) from rate_lower
  is recorded (it is meaningless when the error leaves the linear range within a few periods).

It also times verdicts on plants with n = 20, 35 and 50 states (m = 3, each U kind, each sampling).
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from typing import Any

from common import OUTPUT, machine, single_blas_thread

SAMPLINGS = ("post_jump", "pre_jump", "measured")
RESETS = ("min", "max", "mid", "random")

#: State dimensions of the large plants timed (m = 3; measured: the certificate over cells up to
#: Limits.max_sdp_states, the separated one at every n).
LARGE_STATES = (20, 35, 50)


def _period_states(arc, sampling: str, n: int, m: int):
    """The period state at each input change (after the G2 jump): u_p, (u_p, u_{p-1}) or (x_p, u_p)."""
    import numpy as np

    rows = [row for row, kind in zip(arc.jump_rows, arc.jump_kinds, strict=True) if kind == "G2"]
    inputs = arc.u[rows]
    if sampling == "post_jump":
        return inputs
    if sampling == "pre_jump":
        return np.hstack([inputs[1:], inputs[:-1]])
    return np.hstack([arc.x[rows], inputs])


def _check_true(problem, verdict, sampling: str, seed: int) -> dict[str, Any]:
    """Simulations along which every period must contract by the certified rate (module notes)."""
    import numpy as np

    from hfo_analysis import HFOError, InitialCondition, simulate

    rng = np.random.default_rng(seed)
    n, m = problem.plant.n, problem.plant.m
    lin, certificate = verdict.linearization, verdict.global_certificate
    P, c = (certificate.P, verdict.rate_upper) if certificate is not None else (None, verdict.rate_upper)
    star = {"post_jump": lin.u, "pre_jump": np.concatenate([lin.u, lin.u]), "measured": np.concatenate([lin.x, lin.u])}[
        sampling
    ]
    box = problem.input_set.bounding_box()
    timing = problem.timing
    worst, runs = 0.0, 0
    periods_needed = 60
    failures, violated = [], False
    for reset in RESETS:
        # points of U: projections pulled slightly towards u* (inside U by convexity)
        u0 = lin.u + 0.999 * (problem.input_set.project(rng.uniform(box.lower, box.upper)) - lin.u)
        z0 = lin.u + 0.999 * (problem.input_set.project(rng.uniform(box.lower, box.upper)) - lin.u)
        initial = InitialCondition(
            x=lin.x + rng.standard_normal(n),
            u=u0,
            z=z0,
            tau_c=float(rng.uniform(0.0, timing.tau_max)),
            tau_g=float(rng.uniform(0.0, timing.tau_comp)),
        )
        horizon = timing.tau_max * periods_needed
        try:
            arc = simulate(problem.replace(initial=initial), horizon, sampling=sampling, reset=reset, seed=seed)
        except HFOError as error:
            failures.append(f"{reset}: {error}")
            continue
        runs += 1
        states = _period_states(arc, sampling, n, m) - star
        if P is None:
            continue
        norms = np.sqrt(np.einsum("ij,jk,ik->i", states, P, states))
        # floating-point noise of the simulated states (and of u*) is ~1e-15 (1 + |s*|); ratios are read
        # only where the distance is far above it, and a violation must exceed it
        noise = 1e-12 * (1 + np.linalg.norm(star)) * np.sqrt(np.linalg.norm(P, 2))
        for before, after in zip(norms[3:-1], norms[4:], strict=True):
            if before > 1e3 * noise:
                worst = max(worst, after / before)
                violated = violated or bool(after > c * before + noise)
    return {
        "simulations": runs,
        "worst_ratio": float(worst),
        "sound": not violated,
        "failures": failures,
    }


def _check_false(problem, verdict, sampling: str) -> dict[str, Any]:
    """The witness simulated from u* + 1e-8 (1, ..., -0.5): the error must grow at about rate_lower."""
    import numpy as np

    from hfo_analysis import HFOError, InitialCondition, simulate

    witness, lin = verdict.witness, verdict.linearization
    length = len(witness.counts)
    size = max(1e-14, min(1e-8, 1e-5 * verdict.rate_lower ** (-2.0 * length)))  # local for two cycles
    start = problem.input_set.project(lin.u + size * np.linspace(1.0, -0.5, lin.u.size))
    initial = InitialCondition(
        x=lin.x, u=start, z=start, tau_c=witness.periods[0], tau_g=witness.pattern.tau_g_at_change
    )
    growth_per_cycle = max(verdict.rate_lower, 1 + 1e-6) ** length
    cycles = min(max(4, int(np.ceil(np.log(1e5) / np.log(growth_per_cycle)))), max(4, 3000 // length))
    horizon = sum(witness.periods) * cycles + 0.5 * witness.periods[0]
    periods = list(witness.periods[1:] + witness.periods[:1])
    try:
        arc = simulate(problem.replace(initial=initial), horizon, sampling=sampling, reset=periods)
    except HFOError as error:
        return {"reproduced": False, "failure": str(error)}
    rows = [row for row, kind in zip(arc.jump_rows, arc.jump_kinds, strict=True) if kind == "G2"]
    errors = np.linalg.norm(arc.u[rows] - lin.u, axis=1)
    if sampling == "measured":
        errors = errors + np.linalg.norm(arc.x[rows] - lin.x, axis=1)
    # the local regime: errors below 1e-3 (growth 1e5 from the start), whole cycles, second half
    local = int(np.argmax(errors > 1e-3)) if np.any(errors > 1e-3) else len(errors) - 1
    first = length * max(1, (local // length) // 2)
    last = first + length * max(1, (local - first) // length)
    last = min(last, len(errors) - 1)
    rate = float((errors[last] / errors[first]) ** (1.0 / max(1, last - first)))
    growth = float(np.max(errors) / errors[0])
    return {
        "simulated_rate": rate,
        "relative_deviation": abs(rate - verdict.rate_lower) / verdict.rate_lower,
        "growth": growth,
        "reproduced": bool(growth > 2),
    }


def _run_corpus(count: int, seed: int, shard: int, shards: int, samplings: tuple[str, ...]) -> list[dict[str, Any]]:
    from verdict_corpus import corpus

    from hfo_analysis import HFOError
    from hfo_analysis.convergence import closed_loop_verdict

    rows = []
    for description, problem in corpus(count, seed)[shard::shards]:
        for sampling in samplings:
            try:
                verdict, seconds, cpu = _timed(closed_loop_verdict, problem, sampling)
            except HFOError as error:
                rows.append({**description, "sampling": sampling, "holds": "error", "error": str(error)})
                continue
            row = {
                **description,
                "n": problem.plant.n,
                "sampling": sampling,
                "holds": verdict.holds,
                "rate_lower": verdict.rate_lower,
                "rate_upper": verdict.rate_upper,
                "seconds": seconds,
                "cpu_seconds": cpu,
            }
            if verdict.holds is True:
                row["check"] = _check_true(problem, verdict, sampling, seed=description["index"])
            elif verdict.holds is False:
                row["check"] = _check_false(problem, verdict, sampling)
            rows.append(row)
            print(
                f"{description['index']:4d} m={description['m']} {description['U']:8s} {sampling:9s} "
                f"{verdict.holds!s:5s} [{verdict.rate_lower}, {verdict.rate_upper}] {seconds:.2f}s",
                flush=True,
            )
    return rows


def _timed(function, *args):
    """(function(*args), its wall time, its CPU time in this process): the CPU time is what a loaded
    machine barely changes (the SDP solvers run on one thread)."""
    start, cpu = time.perf_counter(), time.process_time()
    value = function(*args)
    return value, time.perf_counter() - start, time.process_time() - cpu


def _large_plants(samplings: tuple[str, ...]) -> list[dict[str, Any]]:
    """Verdict times with n = LARGE_STATES states, m = 3."""
    from verdict_corpus import KINDS_U, random_problem

    from hfo_analysis.convergence import closed_loop_verdict

    rows = []
    for n in LARGE_STATES:
        for index, kind_U in enumerate(KINDS_U):
            problem = random_problem(900 + index, "random", kind_U, 3, n=n)
            for sampling in samplings:
                verdict, seconds, cpu = _timed(closed_loop_verdict, problem, sampling)
                rows.append(
                    {
                        "n": n,
                        "U": kind_U,
                        "sampling": sampling,
                        "holds": verdict.holds,
                        "seconds": seconds,
                        "cpu_seconds": cpu,
                        "rate_lower": verdict.rate_lower,
                        "rate_upper": verdict.rate_upper,
                    }
                )
    return rows


def _markdown(rows: list[dict[str, Any]], large: list[dict[str, Any]], meta: dict[str, Any]) -> str:
    import numpy as np

    lines = [
        "# Closed-loop verdicts on a random corpus (issue 9)",
        "",
        f"Command: `{meta['command']}` ({meta['wall_seconds']:.0f} s wall time, load average {meta['load']})"
        + "".join(
            f"; then `{r['command']}` ({r['wall_seconds']:.0f} s, load average {r['load']})"
            for r in meta.get("reruns", [])
        )
        + ".",
        f"Corpus: {meta['count']} problems (seed {meta['seed']}), n 2-8, m 1-3, A random / symmetric / Jordan-type, "
        "U box / ball / polytope, gamma half of the time below the q < 1 limit; every problem under every sampling.",
        "",
        "## Verdicts (true / false / null) by m, U kind and sampling",
        "",
        "| m | U | " + " | ".join(SAMPLINGS) + " |",
        "|---|---|" + "---|" * len(SAMPLINGS),
    ]
    for m in (1, 2, 3):
        for kind in ("box", "ball", "polytope"):
            cells = []
            for sampling in SAMPLINGS:
                tally = Counter(
                    r["holds"] for r in rows if r["m"] == m and r["U"] == kind and r["sampling"] == sampling
                )
                cells.append(f"{tally[True]} / {tally[False]} / {tally[None]}")
            lines.append(f"| {m} | {kind} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| sampling | true | false | null | error | null % | median s | 90 % s | max s | 90 % CPU s | max CPU s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for sampling in SAMPLINGS:
        subset = [r for r in rows if r["sampling"] == sampling]
        tally = Counter(r["holds"] for r in subset)
        seconds = np.array([r["seconds"] for r in subset if "seconds" in r])
        cpu = np.array([r["cpu_seconds"] for r in subset if "cpu_seconds" in r])
        cpu_text = f"{np.quantile(cpu, 0.9):.2f} | {cpu.max():.2f}" if cpu.size else "- | -"
        lines.append(
            f"| {sampling} | {tally[True]} | {tally[False]} | {tally[None]} | {tally['error']} | "
            f"{100 * tally[None] / len(subset):.1f} | "
            f"{np.median(seconds):.2f} | {np.quantile(seconds, 0.9):.2f} | {seconds.max():.2f} | "
            f"{cpu_text} |"
        )
    trues = [r for r in rows if r["holds"] is True]
    falses = [r for r in rows if r["holds"] is False]
    unsound_true = [r for r in trues if not r["check"]["sound"]]
    unreproduced = [r for r in falses if not r["check"].get("growth", 0.0) > 2]
    deviations = [r["check"]["relative_deviation"] for r in falses if "relative_deviation" in r["check"]]
    deviations = [d for d in deviations if np.isfinite(d)] or [0.0]
    lines += [
        "",
        "## Cross-checks by simulation",
        "",
        f"- `true` ({len(trues)}): {sum(r['check']['simulations'] for r in trues)} simulations (resets "
        f"{', '.join(RESETS)}; random x, u, z != u, timers anywhere); every period from the third input change on "
        f"contracts by the certified c in the certificate's norm in all but {len(unsound_true)} "
        f"({sum(len(r['check']['failures']) for r in trues)} simulations could not run).",
        f"- `false` ({len(falses)}): the witness simulated from near u*: the error grows more than twofold "
        f"in all but {len(unreproduced)}; its simulated rate per period deviates from "
        f"rate_lower by a median of {np.median(deviations):.2g} (90 % quantile {np.quantile(deviations, 0.9):.2g}).",
    ]
    for r in [r for r in rows if r["holds"] == "error"]:
        lines.append(f"  - problem {r['index']} ({r['sampling']}): the verdict raised: {r['error']}")
    for r in unsound_true + unreproduced:
        lines.append(f"  - problem {r['index']} ({r['sampling']}, m = {r['m']}, {r['U']}): {r['check']}")
    gaps = [r["rate_upper"] - r["rate_lower"] for r in trues if r["rate_lower"] is not None]
    bracketed = [r for r in rows if r.get("rate_lower") is not None and r.get("rate_upper") is not None]
    inverted = [r for r in bracketed if r["rate_lower"] > r["rate_upper"] * (1 + 1e-9)]
    lines += [
        "",
        "## Rate brackets",
        "",
        f"For `true` verdicts the certified rate_upper exceeds the pattern lower bound rate_lower by a median of "
        f"{np.median(gaps):.3g} (90 % quantile {np.quantile(gaps, 0.9):.3g}). Of the {len(bracketed)} verdicts "
        f"with both bounds, {len(inverted)} have rate_lower > rate_upper (a contradiction: none is expected).",
        "",
        "## Large plants, m = 3",
        "",
        "| n | U | sampling | verdict | seconds | CPU s | rate_lower | rate_upper |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in large:
        bracket = f"{r['rate_lower']} | {r['rate_upper']}"
        cpu_text = f"{r['cpu_seconds']:.2f}" if "cpu_seconds" in r else "-"
        lines.append(
            f"| {r.get('n', 50)} | {r['U']} | {r['sampling']} | {r['holds']} | {r['seconds']:.2f} | {cpu_text} | "
            f"{bracket} |"
        )
    lines += [
        "",
        f"Machine: {meta['machine']['cpu']}, {meta['machine']['cores']} cores, shared with other jobs. "
        "CPU s: the verdict's CPU time in its own process (single-threaded solvers), which the other jobs' "
        "load changes far less than the wall time.",
    ]
    return "\n".join(lines) + "\n"


def _shard(count: int, seed: int, shard: int, shards: int, samplings: tuple[str, ...]) -> None:
    start = time.perf_counter()
    rows = _run_corpus(count, seed, shard, shards, samplings)
    large = _large_plants(samplings) if shard == shards - 1 else []
    part = {"rows": rows, "large": large, "seconds": time.perf_counter() - start}
    (OUTPUT / f"verdicts.shard{shard}.json").write_text(json.dumps(part) + "\n")


def _run_shards(args) -> None:
    """One process per shard (problems index = shard mod shards); each writes verdicts.shard<i>.json."""
    from multiprocessing import Process

    OUTPUT.mkdir(parents=True, exist_ok=True)
    processes = [
        Process(target=_shard, args=(args.count, args.seed, i, args.shards, args.samplings)) for i in range(args.shards)
    ]
    for process in processes:
        process.start()
    for process in processes:
        process.join()


def main() -> None:
    single_blas_thread(__file__)
    import os

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=300)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--shards", type=int, default=1, help="run in this many processes (one per core)")
    parser.add_argument("--merge", action="store_true", help="only merge the shards' results into the report")
    parser.add_argument(
        "--samplings",
        type=lambda text: tuple(text.split(",")),
        default=SAMPLINGS,
        help="re-run only these (comma-separated); the other samplings' rows are kept from verdicts.json",
    )
    args = parser.parse_args()
    start = time.perf_counter()
    if not args.merge:
        _run_shards(args)
    rows, large, wall = [], [], 0.0
    for shard in range(args.shards):
        path = OUTPUT / f"verdicts.shard{shard}.json"
        part = json.loads(path.read_text())
        rows += part["rows"]
        large += part["large"]
        wall = max(wall, part["seconds"])
        if not args.merge:
            path.unlink()
    meta = {
        "command": f"python studies/benchmarks/bench_verdicts.py --count {args.count} --seed {args.seed} "
        f"--shards {args.shards}",
        "count": args.count,
        "seed": args.seed,
        "wall_seconds": max(wall, time.perf_counter() - start),
        "load": " ".join(f"{x:.2f}" for x in os.getloadavg()),
        "machine": machine(),
    }
    if set(args.samplings) != set(SAMPLINGS):
        previous = json.loads((OUTPUT / "verdicts.json").read_text())
        kept = [r for r in previous["rows"] if r["sampling"] not in args.samplings]
        kept_large = [r for r in previous["large"] if r["sampling"] not in args.samplings]
        rerun = {key: meta[key] for key in ("wall_seconds", "load")}
        rerun["command"] = meta["command"] + " --samplings " + ",".join(args.samplings)
        meta = previous["meta"] | {"reruns": [*previous["meta"].get("reruns", []), rerun]}
        rows, large = kept + rows, kept_large + large
    (OUTPUT / "verdicts.json").write_text(json.dumps({"meta": meta, "rows": rows, "large": large}, indent=1) + "\n")
    (OUTPUT / "verdicts.md").write_text(_markdown(rows, large, meta))


if __name__ == "__main__":
    main()
