"""What the benchmark scripts share: paths, one BLAS thread, a wall-time helper, machine facts."""

from __future__ import annotations

import importlib.metadata
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
OUTPUT = ROOT / "reports" / "benchmarks"


def single_blas_thread(script: str) -> None:
    """Restart ``script`` with OPENBLAS_NUM_THREADS=1 unless it is set.

    OpenBLAS fixes its thread count when numpy is imported, and on two cores a second thread only
    contends on these small matrices; call this before importing numpy.
    """
    if "OPENBLAS_NUM_THREADS" not in os.environ:
        environment = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
        os.execve(sys.executable, [sys.executable, str(Path(script).resolve()), *sys.argv[1:]], environment)


def timed(function: Callable[[], Any], repeats: int) -> tuple[dict[str, float], Any]:
    """Run ``function`` ``repeats`` times; first, best and median wall time (perf_counter) and the last result."""
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return {"first": times[0], "best": min(times), "median": statistics.median(times), "repeats": repeats}, result


def machine() -> dict[str, Any]:
    """The processor, the platform and the versions of the libraries that set the timings."""
    cpu = platform.processor()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        names = [
            line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines() if line.startswith("model name")
        ]
        cpu = names[0] if names else cpu
    packages = ("hfo_analysis", "numpy", "scipy", "cvxpy", "clarabel", "control", "casadi")
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        **{name: importlib.metadata.version(name) for name in packages},
        "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS"),
    }
