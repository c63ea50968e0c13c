"""Where seed tasks run: in this process, in local worker processes, or on a dask cluster.

:func:`execute` yields each task's result as it finishes (in completion order). Results never
depend on the executor: a task's seeds come from ``(study seed, run index)`` alone
(:func:`grr_env.study.config.run_seeds`) and the caller keys results by run, not by arrival.

* ``workers == 1``: run the tasks one after another in this process.
* ``workers > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` start
  method (no inherited threads or state from the parent). As with any ``spawn`` pool, a script
  that starts a study this way must guard its entry point with ``if __name__ == "__main__":``
  (the ``grr-slam`` command does).
* ``scheduler="tcp://host:port"``: submit to a running dask.distributed scheduler with
  ``Client(address)``; the cluster's workers need the project installed.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import TypeVar

T = TypeVar("T")
R = TypeVar("R")


def default_workers() -> int:
    """The core count available to this process (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def check_workers(workers: int | None) -> int:
    """``workers`` validated (``None``: :func:`default_workers`)."""
    if workers is None:
        return default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int):
        raise TypeError(f"workers must be an int, got {workers!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    return workers


def execute(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
) -> Iterator[R]:
    """Run ``fn`` over ``tasks``, yielding results as they complete.

    Args:
        fn: a picklable module-level function.
        tasks: picklable task objects.
        workers: local processes (``None``: the core count); ignored with ``scheduler``.
        scheduler: dask.distributed scheduler address (e.g. ``"tcp://127.0.0.1:8786"``).
    """
    if not tasks:
        return
    if scheduler:
        yield from _execute_dask(fn, tasks, scheduler)
        return
    n = min(check_workers(workers), len(tasks))
    if n == 1:
        for task in tasks:
            yield fn(task)
        return
    yield from _execute_processes(fn, tasks, n)


def _execute_processes(fn: Callable[[T], R], tasks: Sequence[T], workers: int) -> Iterator[R]:
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        pending: set[Future[R]] = {pool.submit(fn, t) for t in tasks}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    yield fut.result()
        finally:
            for fut in pending:
                fut.cancel()


def _execute_dask(fn: Callable[[T], R], tasks: Sequence[T], address: str) -> Iterator[R]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - dask is an optional extra
        raise ValueError(
            "--scheduler needs dask.distributed: pip install 'grr-slam[dask]'"
        ) from exc
    try:
        client = Client(address, timeout=30)
    except OSError as exc:
        raise ValueError(f"cannot reach the dask scheduler at {address!r}: {exc}") from exc
    try:
        futures = client.map(fn, list(tasks), pure=False)
        try:
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            client.cancel(futures)
    finally:
        client.close()
