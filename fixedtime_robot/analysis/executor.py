"""Run picklable tasks in this process, in local worker processes, or on a Dask cluster, with
progress and Ctrl-C that keeps what finished (:func:`map_tasks`).

Local workers die with their parent: each asks the kernel for SIGKILL when its parent dies
(``prctl(PR_SET_PDEATHSIG)`` on Linux) and watches its parent's id from a thread as well, so a
``kill -9`` of a campaign leaves no worker computing on. A scheduler address is checked by a
Dask handshake with a timeout before any work is sent (:func:`check_scheduler`): a port that
answers with something else than Dask is refused in one line, and so is any scheme but
``tcp://`` (:data:`SCHEMES`). The client's connection after the handshake is bounded by
:data:`CONNECT_TIMEOUT`, and the wait for a first worker by :data:`WORKER_WAIT`: a scheduler
that stalls, or has no workers, ends in one line.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import signal
import socket
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

from ..exceptions import InvalidArgumentError

__all__ = ["check_scheduler", "map_tasks", "TasksInterrupted", "MAX_WORKERS",
           "check_workers", "die_with_parent", "SCHEMES", "CONNECT_TIMEOUT", "WORKER_WAIT"]

Task = dict[str, Any]

#: the most local worker processes: four per CPU (more only queue for the same cores)
MAX_WORKERS = 4 * (os.cpu_count() or 1)
#: the largest first message [bytes] a Dask scheduler's handshake may have
_HANDSHAKE_BYTES = 2**20
#: the one address scheme a scheduler may have (Dask's tls://, ws://, inproc://, ucx:// are
#: refused: this package checks a plain TCP handshake only)
SCHEMES = ("tcp",)
#: the longest wait [s] for the scheduler's handshake, and for the client's connection after it
CONNECT_TIMEOUT = 10.0
#: the longest wait [s] for a first worker to join the scheduler
WORKER_WAIT = 60.0


def check_workers(workers: int | None) -> None:
    """Refuse a worker count outside ``[1, MAX_WORKERS]``.

    Raises:
        InvalidArgumentError: with the valid range.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or not 1 <= workers <= MAX_WORKERS):
        raise InvalidArgumentError(f"workers must be an integer in [1, {MAX_WORKERS}] (four "
                                   f"per CPU of this machine), got {workers!r}")


def _recv_exactly(sock: socket.socket, n: int, deadline: float) -> bytes:
    buf = bytearray()
    while len(buf) < n:
        sock.settimeout(max(deadline - time.monotonic(), 1e-3))
        chunk = sock.recv(min(n - len(buf), 65536))
        if not chunk:
            raise ConnectionError("the peer closed the connection")
        buf += chunk
    return bytes(buf)


def _dask_handshake(host: str, port: int, timeout: float) -> None:
    """Read the scheduler's first message (Dask sends its handshake on connect) within
    ``timeout``: 8 bytes of length, then frames that decode to a dict naming the pickle
    protocol.

    Raises:
        OSError: no connection, or nothing within the timeout.
        ValueError: an answer that is not a Dask handshake.
    """
    from distributed.protocol.core import loads
    from distributed.protocol.utils import unpack_frames

    deadline = time.monotonic() + timeout
    with socket.create_connection((host, port), timeout=timeout) as sock:
        (nbytes,) = struct.unpack("<Q", _recv_exactly(sock, 8, deadline))
        if not 0 < nbytes <= _HANDSHAKE_BYTES:
            raise ValueError(f"a first message of {nbytes} bytes")
        body = _recv_exactly(sock, nbytes, deadline)
        try:
            frames, missing = unpack_frames(body, partial=True)
        except Exception as exc:  # noqa: BLE001 - any framing failure: not Dask
            raise ValueError(f"unreadable frames ({type(exc).__name__})") from None
        if sum(missing) > _HANDSHAKE_BYTES:
            raise ValueError(f"a first message of more than {_HANDSHAKE_BYTES} bytes")
        frames += [memoryview(_recv_exactly(sock, k, deadline)) for k in missing]
        try:
            msg = loads(frames, deserialize=False)
        except Exception as exc:  # noqa: BLE001 - any decoding failure: not Dask
            raise ValueError(f"undecodable frames ({type(exc).__name__})") from None
    if not (isinstance(msg, dict) and "pickle-protocol" in msg):
        raise ValueError("a message without the handshake's fields")


def check_scheduler(address: str, timeout: float = 5.0) -> None:
    """Fail fast, in one line, when Dask is missing or no Dask scheduler answers at ``address``
    within ``timeout`` [s] (a closed port, a silent server, an HTTP server...).

    Raises:
        InvalidArgumentError: no ``distributed`` module, a malformed address, a closed port, or
            no Dask handshake in time.
    """
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise InvalidArgumentError(
            "--scheduler needs Dask: pip install 'fixedtime-robot[dask]'") from None
    scheme, sep, rest = str(address).strip().partition("://")
    if not sep:
        scheme, rest = "tcp", scheme
    if scheme not in SCHEMES:
        raise InvalidArgumentError(f"--scheduler {address!r}: the scheme {scheme + '://'!r} is "
                                   "not accepted; give tcp://HOST:PORT (only tcp:// is "
                                   "supported)")
    host, _, port = rest.rpartition(":")
    if (not host or not (port.isascii() and port.isdigit()) or len(port) > 5
            or not 0 < int(port) < 65536):
        raise InvalidArgumentError(f"--scheduler expects tcp://HOST:PORT (a port in [1, "
                                   f"65535]), got {address!r}")
    try:
        _dask_handshake(host.strip("[]"), int(port), timeout)
    except (OSError, ValueError, OverflowError) as exc:
        why = (f"no Dask handshake within {timeout:g} s"
               if isinstance(exc, (TimeoutError, socket.timeout)) else
               f"not a Dask scheduler ({exc})" if isinstance(exc, ValueError)
               else (getattr(exc, "strerror", None) or str(exc)))
        raise InvalidArgumentError(f"no Dask scheduler at {address}: {why}; start one with "
                                   "`dask scheduler` or drop --scheduler") from None


def _dask_client(address: str) -> Any:
    """A Dask client of the scheduler at ``address``, connected within
    :data:`CONNECT_TIMEOUT` and with a worker within :data:`WORKER_WAIT`.

    Raises:
        InvalidArgumentError: a scheduler that stalls after its handshake, or has no worker in
            time; the client is closed first.
    """
    from distributed import Client

    try:
        client = Client(address, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise InvalidArgumentError(
            f"the Dask scheduler at {address} did not complete the connection within "
            f"{CONNECT_TIMEOUT:g} s ({type(exc).__name__}); check that it is a running "
            "`dask scheduler`, or drop --scheduler") from None
    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT)
    except (OSError, TimeoutError) as exc:
        client.close(timeout=2)
        raise InvalidArgumentError(
            f"no Dask worker joined the scheduler at {address} within {WORKER_WAIT:g} s "
            f"({type(exc).__name__}); start one with `dask worker {address}`, or drop "
            "--scheduler") from None
    except BaseException:
        client.close(timeout=2)
        raise
    return client


class TasksInterrupted(Exception):  # noqa: N818 (a signal, not an error)
    """Ctrl-C during :func:`map_tasks`: carries the results of the tasks already finished.

    Attributes:
        done: the finished tasks' results, in the order they finished.
    """

    def __init__(self, done: list[dict[str, Any]]) -> None:
        super().__init__("interrupted")
        self.done = done


def _worker_init() -> None:
    """Workers leave Ctrl-C, SIGHUP and SIGQUIT to the parent (a closed terminal sends SIGHUP
    to every process of its group: a worker that died of it would break the pool before the
    parent writes the finished tasks), die at once when it terminates them (a forked worker
    would otherwise inherit the CLI's SIGTERM-as-Ctrl-C handler), and die with it."""
    for name in ("SIGINT", "SIGHUP", "SIGQUIT"):
        if hasattr(signal, name):
            signal.signal(getattr(signal, name), signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    die_with_parent()


_PR_SET_PDEATHSIG = 1


def die_with_parent(poll: float = 0.5) -> None:
    """End this process when its parent dies: SIGKILL from the kernel (Linux's
    ``PR_SET_PDEATHSIG``), and a daemon thread that polls the parent's id every ``poll`` [s]
    (elsewhere, or should the signal not come)."""
    parent = os.getppid()
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0,
                                                0)
    except (OSError, AttributeError):  # not Linux
        pass
    if os.getppid() != parent:  # the parent died before the request took effect
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll)
        os._exit(1)

    threading.Thread(target=watch, name="die-with-parent", daemon=True).start()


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
        check_scheduler(scheduler, timeout=CONNECT_TIMEOUT)
        with _dask_client(scheduler) as client:
            from distributed import as_completed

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
    check_workers(workers)
    pool = cf.ProcessPoolExecutor(max_workers=workers, initializer=_worker_init)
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
