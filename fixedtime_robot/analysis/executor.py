"""Run picklable tasks in this process, in local worker processes, or on a Dask cluster, with
progress and Ctrl-C that keeps what finished (:func:`map_tasks`)."""

from __future__ import annotations

import concurrent.futures as cf
import signal
import socket
from collections.abc import Callable
from typing import Any

from ..exceptions import InvalidArgumentError

__all__ = ["check_scheduler", "map_tasks", "TasksInterrupted"]

Task = dict[str, Any]


def check_scheduler(address: str, timeout: float = 3.0) -> None:
    """Fail fast, in one line, when Dask is missing or nothing listens at ``address``.

    Raises:
        InvalidArgumentError: no ``distributed`` module, a malformed address, or a closed port.
    """
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise InvalidArgumentError(
            "--scheduler needs Dask: pip install 'fixedtime-robot[dask]'") from None
    rest = address.split("://", 1)[-1]
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit():
        raise InvalidArgumentError(f"--scheduler expects tcp://HOST:PORT, got {address!r}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise InvalidArgumentError(f"no Dask scheduler at {address}: {exc.strerror or exc}; "
                                   "start one with `dask scheduler` or drop --scheduler") \
            from None


class TasksInterrupted(Exception):  # noqa: N818 (a signal, not an error)
    """Ctrl-C during :func:`map_tasks`: carries the results of the tasks already finished.

    Attributes:
        done: the finished tasks' results, in the order they finished.
    """

    def __init__(self, done: list[dict[str, Any]]) -> None:
        super().__init__("interrupted")
        self.done = done


def _worker_signals() -> None:
    """Workers leave Ctrl-C to the parent, and die at once when it terminates them (a forked
    worker would otherwise inherit the CLI's SIGTERM-as-Ctrl-C handler)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def map_tasks(fn: Callable[[Task], Task], tasks: list[Task], workers: int,
              scheduler: str | None, progress: Callable[[int, int], None] | None) -> list[Task]:
    """``fn`` on every task, in this process (``workers == 1``), in ``workers`` local processes,
    or on the Dask scheduler at ``scheduler``.

    Args:
        fn: a module-level function (picklable), task -> result.
        tasks: the tasks (picklable).
        workers: local processes (1: this process); ignored with a scheduler.
        scheduler: a Dask scheduler address, or None.
        progress: called ``(done, total)`` after each finished task.

    Returns:
        The results, in the order the tasks finished.

    Raises:
        TasksInterrupted: Ctrl-C; it carries the results of the tasks that finished. The
            workers are stopped.
        InvalidArgumentError: no Dask, or no scheduler at ``scheduler``.
    """
    done: list[Task] = []
    try:
        _run_tasks(fn, tasks, workers, scheduler, progress, done)
    except KeyboardInterrupt:
        raise TasksInterrupted(done) from None
    return done


def _run_tasks(fn: Callable[[Task], Task], tasks: list[Task], workers: int,
               scheduler: str | None, progress: Callable[[int, int], None] | None,
               done: list[Task]) -> None:
    if scheduler is not None:
        check_scheduler(scheduler)
        from distributed import Client, as_completed

        with Client(scheduler, timeout=10) as client:
            futures = client.map(fn, tasks, pure=False)
            for fut in as_completed(futures):
                done.append(fut.result())
                if progress:
                    progress(len(done), len(tasks))
        return
    if workers <= 1:
        for t in tasks:
            done.append(fn(t))
            if progress:
                progress(len(done), len(tasks))
        return
    pool = cf.ProcessPoolExecutor(max_workers=workers, initializer=_worker_signals)
    try:
        pending = {pool.submit(fn, t) for t in tasks}
        while pending:
            # wake up often: Ctrl-C may land on another thread, and the main thread only sees
            # it once it runs again (as_completed would sleep until the next chunk is done)
            finished, pending = cf.wait(pending, timeout=0.1, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                done.append(fut.result())
                if progress:
                    progress(len(done), len(tasks))
    except BaseException:
        # Ctrl-C (or a failed task): do not wait for the running chunks; stop the workers
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(timeout=2)
            if p.is_alive():
                p.kill()
        raise
    pool.shutdown(wait=True)
