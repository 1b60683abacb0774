"""Wall time and peak memory of ``hfo`` on the extreme inputs of issue 14, each a fresh process.

Run ``python studies/benchmarks/bench_bad_input.py``; it writes ``reports/benchmarks/bad_input.json``
and ``reports/benchmarks/bad_input.md``. Each case is one ``python -m hfo_analysis ...`` process
(so its time includes starting Python and the imports, about 3 s), killed after 120 s; its peak
resident memory comes from GNU ``time``. "Before" is what issue 14 measured without the work
budget (:mod:`hfo_analysis.budget`).
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from common import OUTPUT, ROOT, machine, single_blas_thread

single_blas_thread(__file__)

import numpy as np  # noqa: E402
import tomli_w  # noqa: E402

SECTION6 = ROOT / "problems" / "paper_section6.toml"
TIMEOUT = 120.0
TINY_TIMING = "tau_comp = 1e-300\ntau_min = 1e-300\ntau_max = 1e-300"


def bidiagonal(n: int, outputs: int | None = None) -> str:
    """The Section VI chain with ``n`` states; all states measured, or the first ``outputs`` of them."""
    A = -3.0 * np.eye(n) + 3.0 * np.eye(n, k=-1)
    B = np.zeros((n, 1))
    B[0, 0] = 3.0
    p = n if outputs is None else outputs
    return tomli_w.dumps(
        {
            "plant": {"A": A.tolist(), "B": B.tolist(), "Psi": np.eye(p, n).tolist()},
            "objective": {"Qu": [[0.08]], "Qy": (0.3 * np.eye(p)).tolist(), "yhat": [4.0] * p},
            "input_set": {"kind": "box", "lower": [-5.0], "upper": [5.0]},
            "timing": {"tau_comp": 0.05, "tau_min": 0.15, "tau_max": 0.2},
            "algorithm": {"gamma": 0.35},
        }
    )


def section6(**replacements: str) -> str:
    text = SECTION6.read_text()
    for old, new in replacements.items():
        text = re.sub(old, new, text)
    return text


#: (label, problem text or None for the Section VI file, arguments after the file, before)
CASES = [
    (
        "check, tau_comp = 1e-3",
        section6(**{"tau_comp = 0.05": "tau_comp = 1e-3", "tau_g = 0.05": "tau_g = 1e-3"}),
        ["check"],
        "327 s",
    ),
    ("simulate --t-end 1e9", None, ["simulate", "--t-end", "1e9"], "no bound: +170 MB/s until MemoryError"),
    (
        "simulate, tau_min = tau_max = tau_comp = 1e-300",
        section6(
            **{
                r"tau_comp = 0.05\ntau_min = 0.15\ntau_max = 0.20": TINY_TIMING,
                r"tau_c = 0.175\ntau_g = 0.05": "tau_c = 1e-300\ntau_g = 1e-300",
            }
        ),
        ["simulate", "--t-end", "1"],
        "no bound",
    ),
    (
        "simulate --perturbed, kappa_c = -1e12",
        section6() + "\n[perturbation]\nkappa_c = -1e12\n",
        ["simulate", "--t-end", "20", "--perturbed"],
        "no bound",
    ),
    ("robustness --tau 1e9", None, ["robustness", "--tau", "1e9", "--eps", "0.1"], "no bound"),
    (
        "sweep 1000 x 1000",
        None,
        [
            "sweep",
            "--set",
            "algorithm.gamma=" + ",".join(f"{0.1 + 1e-4 * i:.4f}" for i in range(1000)),
            "--set",
            "timing.tau_max=" + ",".join(f"{0.2 + 1e-4 * i:.4f}" for i in range(1000)),
        ],
        "nothing printed in 90 s, 0.8 -> 3.3 GB",
    ),
    ("constants, bidiagonal n = 100", bidiagonal(100), ["constants"], "> 300 s"),
    ("constants, bidiagonal n = 150", bidiagonal(150), ["constants"], "abort (signal 6) under a memory limit"),
    ("check, bidiagonal n = 300", bidiagonal(300), ["check"], "abort (signal 6) under a memory limit"),
    (
        "simulate --t-end 1, bidiagonal n = 3000, one output",
        bidiagonal(3000, outputs=1),
        ["simulate", "--t-end", "1"],
        "52 s, 1 GB",
    ),
]


def run(arguments: list[str]) -> dict[str, object]:
    """Exit status, wall time, peak resident memory (GNU time) and the last stderr line of one process."""
    environment = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = ["/usr/bin/time", "-f", "%M", sys.executable, "-m", "hfo_analysis", *arguments]
    start = time.perf_counter()
    try:
        done = subprocess.run(command, capture_output=True, text=True, env=environment, timeout=TIMEOUT, check=False)
        status, lines = done.returncode, done.stderr.strip().splitlines()
    except subprocess.TimeoutExpired:
        status, lines = "killed", ["", "0"]
    elapsed = time.perf_counter() - start
    peak = int(lines[-1]) / 1024 if lines and lines[-1].isdigit() else float("nan")
    message = next((line for line in lines if line.startswith("hfo:")), "")
    return {"status": status, "seconds": elapsed, "peak_mb": peak, "stderr": message}


def main() -> None:
    results = []
    with tempfile.TemporaryDirectory() as scratch:
        for label, text, arguments, before in CASES:
            path = SECTION6 if text is None else Path(scratch) / "problem.toml"
            if text is not None:
                path.write_text(text)
            command = [arguments[0], str(path), *arguments[1:]]
            outcome = run(command)
            results.append({"case": label, "before": before, **outcome})
            print(f"{label}: {outcome['status']} in {outcome['seconds']:.1f} s", flush=True)
    load = os.getloadavg()
    OUTPUT.mkdir(parents=True, exist_ok=True)
    (OUTPUT / "bad_input.json").write_text(
        json.dumps({"machine": machine(), "load": load, "results": results}, indent=2)
    )
    lines = [
        "# Extreme input: wall time of each `hfo` process (issue 14)",
        "",
        f"Load average at the end: {load[0]:.2f}, {load[1]:.2f}, {load[2]:.2f} (2 cores shared with other work).",
        "",
        "| case | before (issue 14) | now: exit | now: s | now: MB | now: the stderr line |",
        "|---|---|---|---|---|---|",
    ]
    for row in results:
        message = row["stderr"].replace("|", "\\|")
        lines.append(
            f"| {row['case']} | {row['before']} | {row['status']} | {row['seconds']:.1f} | {row['peak_mb']:.0f} "
            f"| {message} |"
        )
    (OUTPUT / "bad_input.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
