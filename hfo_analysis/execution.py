"""Dask execution of a sweep: which process measures which point, and the streaming of the rows.

:mod:`hfo_analysis.sweep` says what a point is and how it is evaluated (:func:`~hfo_analysis.sweep.evaluate_point`,
its rows); this module runs the validated plan of a sweep on a scheduler: :func:`run_local` (Dask's
synchronous scheduler, in this process, in point order) or :func:`run_distributed` (a
``distributed`` client on a new LocalCluster or a running scheduler, points in guided chunks).
Every scheduler builds its rows with :func:`~hfo_analysis.sweep.build_row`, so that they are the same
whichever process measured the point.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import math
import os
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from .errors import ProblemError, SolverError
from .sweep import (
    SweepOptions,
    SweepPlan,
    build_row,
    evaluate_point,
    measure_outcome,
    nominal_constants,
    one_line,
    undecided_constants,
)

__all__ = [
    "CONNECT_TIMEOUT",
    "run_local",
    "run_distributed",
    "check_address",
    "local_cluster",
    "warm_workers",
    "chunks",
    "measure_chunk",
]

#: Seconds to wait for a ``tcp://...`` scheduler to answer.
CONNECT_TIMEOUT = 10

#: A chunk of a distributed sweep takes 1 / (this x worker threads) of the points still left.
_TASKS_PER_WORKER = 2

#: Points per task at most, so that rows keep streaming and an interrupt loses few finished points.
_MAX_CHUNK = 8

#: What a point evaluation imports; :func:`warm_workers` imports it on every worker first.
_EVALUATION_MODULES = (
    "hfo_analysis.simulate",
    "hfo_analysis.convergence",
    "hfo_analysis.hypotheses",
    "hfo_analysis.constants",
    "hfo_analysis.worstcase",
)


def measure_chunk(
    problem_dict: Mapping[str, Any], chunk: Sequence[tuple[int, Mapping[str, Any]]], what: str, options: dict[str, Any]
) -> list[tuple[int, dict[str, Any] | str]]:
    """Dask task: ``(index, outcome)`` of every ``(index, point)`` of a chunk
    (:func:`~hfo_analysis.sweep.measure_outcome`)."""
    settings = SweepOptions(**options)
    return [(index, measure_outcome(problem_dict, point, what, settings)) for index, point in chunk]


def run_local(
    plan: SweepPlan, what: str, options: dict[str, Any], token: str, emit: Callable[[dict[str, Any]], None]
) -> None:
    """Dask's synchronous scheduler in this process, one point after the other in point order.

    The distinct nominal problems are one graph computed first; each point is then its own small
    graph, so that its row is streamed as soon as it finishes and an interrupt loses no finished row.
    """
    import dask

    keys = list(plan.nominals)
    summaries = dask.compute(
        *(
            dask.delayed(nominal_constants, pure=False)(plan.nominals[key], dask_key_name=f"nominal-{key}-{token}")
            for key in keys
        ),
        scheduler="synchronous",
    )
    nominal = dict(zip(keys, summaries, strict=True))
    for index, point in enumerate(plan.points):
        if index in plan.invalid:
            continue
        task = dask.delayed(evaluate_point, pure=False)(
            plan.problem_dict,
            point,
            what,
            options,
            nominal[plan.nominal_of[index]],
            index,
            dask_key_name=f"point-{index}-{token}",
        )
        emit(task.compute(scheduler="synchronous"))


def local_cluster() -> Any:
    """A LocalCluster with one single-threaded worker process per core and one BLAS thread each."""
    import dask
    from distributed import LocalCluster

    single = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    # pre-spawn: set before the worker interpreter starts (numpy reads it at import)
    with dask.config.set({f"distributed.nanny.pre-spawn-environ.{k}": v for k, v in single.items()}):
        return LocalCluster(
            n_workers=os.cpu_count() or 1,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
            env=single,
        )


def _import_evaluation_modules() -> None:
    """Import what a point evaluation imports (unpickling this function already imports the package)."""
    for name in _EVALUATION_MODULES:
        importlib.import_module(name)


def warm_workers(client: Any) -> None:
    """Import the evaluation modules on every worker of ``client`` at once.

    Otherwise the first task on each worker pays it (about 1.5 s: cvxpy, casadi, control, scipy); on
    warm workers this is one round trip.
    """
    client.run(_import_evaluation_modules)


def chunks(items: Sequence[Any], workers: int) -> list[list[Any]]:
    """``items`` cut into consecutive chunks of decreasing size (guided self-scheduling).

    Each chunk takes ``1 / (_TASKS_PER_WORKER * workers)`` of the items still left, at least one and at
    most ``_MAX_CHUNK``: the first chunks amortise the per-task cost, the last single points balance the
    workers at the end (equal chunks would leave a worker idle for up to a whole chunk).

    Examples
    --------
    >>> [len(chunk) for chunk in chunks(list(range(25)), workers=2)]
    [7, 5, 4, 3, 2, 1, 1, 1, 1]
    """
    chunks, start = [], 0
    while start < len(items):
        size = min(_MAX_CHUNK, math.ceil((len(items) - start) / (_TASKS_PER_WORKER * max(workers, 1))))
        chunks.append(list(items[start : start + size]))
        start += size
    return chunks


def check_address(address: str) -> None:
    """Reject a ``scheduler`` that is not a Dask address before any work (and before ``Client``,
    whose failed construction leaves a client that blocks the interpreter's exit for a minute)."""
    if not isinstance(address, str) or "://" not in address:
        raise ProblemError(f"scheduler: expected local, processes or an address tcp://host:port, found {address!r}")
    from distributed.comm.addressing import parse_address, parse_host_port
    from distributed.comm.registry import get_backend

    try:
        scheme, location = parse_address(address, strict=True)
        get_backend(scheme)
        if scheme != "inproc":
            parse_host_port(location)
    except ValueError as error:
        raise ProblemError(f"scheduler {address}: expected an address such as tcp://host:port ({error})") from None


def run_distributed(
    plan: SweepPlan,
    what: str,
    options: dict[str, Any],
    token: str,
    emit: Callable[[dict[str, Any]], None],
    address: str | None,
) -> None:
    """A ``distributed`` client (a new LocalCluster, or the scheduler at ``address``); ``as_completed``.

    The workers are warmed (:func:`warm_workers`), the problem is scattered to all of them once, the
    nominal constants are high-priority tasks, and the points go in :func:`chunks` that measure
    without waiting for the constants: the client assembles each row
    (:func:`~hfo_analysis.sweep.build_row`) and streams a chunk's rows as soon as the chunk finishes.
    """
    from distributed import Client, as_completed

    with contextlib.ExitStack() as stack:  # closes the client, then the cluster, also on error
        try:
            target = address or stack.enter_context(local_cluster())
        except RuntimeError as error:
            raise SolverError(f"scheduler processes: the local Dask cluster did not start ({error})") from None
        try:
            client = stack.enter_context(Client(target, set_as_default=False, timeout=CONNECT_TIMEOUT))
        except Exception as error:  # OSError, TimeoutError, or garbage from a peer that is not a scheduler
            raise ProblemError(f"scheduler {address or 'processes'}: cannot connect ({error})") from None
        warm_workers(client)
        problem_future = client.scatter(plan.problem_dict, broadcast=True, hash=False)
        nominal_futures = {
            key: client.submit(nominal_constants, nominal, key=f"nominal-{key}-{token}", priority=1)
            for key, nominal in plan.nominals.items()
        }
        todo = [(index, point) for index, point in enumerate(plan.points) if index not in plan.invalid]
        futures = {
            client.submit(measure_chunk, problem_future, chunk, what, options, key=f"points-{k}-{token}"): chunk
            for k, chunk in enumerate(chunks(todo, sum(client.nthreads().values())))
        }
        summaries: dict[str, dict[str, Any]] = {}

        def summary(key: str) -> dict[str, Any]:
            if key not in summaries:
                try:
                    summaries[key] = nominal_futures[key].result()
                except Exception as error:  # a worker died or the task could not run
                    summaries[key] = undecided_constants(error)
            return summaries[key]

        try:
            for future in as_completed(futures, loop=client.loop):  # the client is not the default
                chunk = futures[future]
                try:
                    outcomes = dict(future.result())
                except Exception as error:  # a worker died or the task could not run
                    outcomes = {index: one_line(error) for index, _ in chunk}
                for index, point in chunk:
                    emit(build_row(point, index, what, outcomes[index], summary(plan.nominal_of[index])))
        except BaseException:
            client.cancel([*futures, *nominal_futures.values()], force=True)
            raise
