"""Where seed tasks run: in this process, in local worker processes, or on a dask cluster.

:func:`execute` yields each task's result as it finishes (in completion order). Results never
depend on the executor: a task's seeds come from ``(study seed, run index)`` alone
(:func:`grr_env.study.config.run_seeds`) and the caller keys results by run, not by arrival.

Tasks are consumed lazily with a bounded number in flight (memory does not grow with the task
count), and an ``initializer`` runs in every worker before its first task (the study warms the
compiled kernels there, so no compile time lands inside a timed run).

* ``workers == 1``: run the tasks one after another in this process.
* ``workers > 1``: a :class:`concurrent.futures.ProcessPoolExecutor` with the ``spawn`` start
  method (no inherited threads or state from the parent). Workers end when the parent process
  dies, even by SIGKILL (:func:`watch_parent`); the multiprocessing resource tracker then sees
  its last user gone and ends too. As with any ``spawn`` pool, a script
  that starts a study this way must guard its entry point with ``if __name__ == "__main__":``
  (the ``grr-slam`` command does).
* ``scheduler="tcp://host:port"``: submit to a running dask.distributed scheduler with
  ``Client(address)``; the cluster's workers need the project installed.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TypeVar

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
    tasks: Iterable[T],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    initializer: Callable[..., object] | None = None,
    initargs: tuple[Any, ...] = (),
    window: int | None = None,
) -> Iterator[R]:
    """Run ``fn`` over ``tasks``, yielding results as they complete.

    ``tasks`` is consumed lazily: at most ``window`` tasks are in flight (submitted, result not
    yet yielded), so a generator of any length costs constant memory.

    Args:
        fn: a picklable module-level function.
        tasks: picklable task objects (any iterable; a generator is not materialised).
        workers: local processes (``None``: the core count); ignored with ``scheduler``.
        scheduler: dask.distributed scheduler address (e.g. ``"tcp://127.0.0.1:8786"``).
        initializer: called as ``initializer(*initargs)`` once in every worker before its
            first task (in this process before the first task when ``workers == 1``; on every
            dask worker with ``Client.run``).
        window: tasks in flight (default: twice the worker count).
    """
    it = iter(tasks)
    n = 1 if scheduler else check_workers(workers)
    head = list(itertools.islice(it, max(n, 1)))
    if not head:
        return
    pending = itertools.chain(head, it)
    if scheduler:
        yield from _execute_dask(fn, pending, scheduler, initializer, initargs, window)
        return
    n = min(n, len(head))
    if n == 1:
        if initializer is not None:
            initializer(*initargs)
        for task in pending:
            yield fn(task)
        return
    win = max(window or 2 * n, n)
    yield from _execute_processes(fn, pending, n, initializer, initargs, win)


def _worker_init(
    parent_pid: int, initializer: Callable[..., object] | None, initargs: tuple[Any, ...]
) -> None:
    """First thing in a worker: die with the parent, then the caller's initializer."""
    watch_parent(parent_pid)
    if initializer is not None:
        initializer(*initargs)


def watch_parent(parent_pid: int, interval: float = 0.5) -> None:
    """End this process when ``parent_pid`` dies (even by SIGKILL): on Linux the kernel sends
    SIGKILL (``prctl(PR_SET_PDEATHSIG)``); everywhere a daemon thread polls ``os.getppid()``
    every ``interval`` seconds and calls ``os._exit`` once the parent is gone."""
    _set_pdeathsig()
    if os.getppid() != parent_pid:  # the parent died before we got here
        os._exit(1)

    def poll() -> None:
        while True:
            time.sleep(interval)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=poll, name="grr-slam-parent-watch", daemon=True).start()


def _set_pdeathsig() -> None:
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - no prctl: the poll thread remains
        pass


def _execute_processes(
    fn: Callable[[T], R],
    tasks: Iterator[T],
    workers: int,
    initializer: Callable[..., object] | None,
    initargs: tuple[Any, ...],
    window: int,
) -> Iterator[R]:
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=_worker_init,
        initargs=(os.getpid(), initializer, initargs),
    ) as pool:
        in_flight: set[Future[R]] = set()
        try:
            for t in itertools.islice(tasks, window):
                in_flight.add(pool.submit(fn, t))
            while in_flight:
                done, in_flight = wait(in_flight, return_when=FIRST_COMPLETED)
                for t in itertools.islice(tasks, len(done)):
                    in_flight.add(pool.submit(fn, t))
                for fut in done:
                    yield fut.result()
        finally:
            for fut in in_flight:
                fut.cancel()


def _execute_dask(
    fn: Callable[[T], R],
    tasks: Iterator[T],
    address: str,
    initializer: Callable[..., object] | None,
    initargs: tuple[Any, ...],
    window: int | None,
) -> Iterator[R]:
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
        if initializer is not None:
            client.run(initializer, *initargs)
        win = window or 2 * max(1, sum(client.nthreads().values()))
        live = {client.submit(fn, t, pure=False) for t in itertools.islice(tasks, win)}
        futures = as_completed(list(live))
        try:
            for fut in futures:
                live.discard(fut)
                for t in itertools.islice(tasks, 1):
                    nxt = client.submit(fn, t, pure=False)
                    live.add(nxt)
                    futures.add(nxt)
                yield fut.result()
        finally:
            client.cancel(list(live))
    finally:
        client.close()
