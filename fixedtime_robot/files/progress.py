"""Progress of long computations (bars on stderr) and one-line notes while a command runs.

The work that takes seconds (sampling and refining bounds, the hold-out, a simulated run, a
design search, the meshes of a playback) reports through :func:`task`; what a user should know
about the answer's provenance (bounds reused from the cache) through :func:`note`, on stdout
beside the command's report. Both do nothing unless a caller asked for them with
:func:`reporting`: the command line does, the Python API does not (importing or calling the
package prints nothing of its own).

Inside ``reporting(bars)``, each task is a tqdm bar on stderr (``bars=None``: only when stderr
is a terminal, tqdm's own convention, so logs and pipes stay clean; ``--no-progress`` gives
``bars=False``), shown once the task has run for :data:`DELAY` seconds and cleared when it
ends; notes are printed as one line each.

>>> with reporting(bars=None):                               # doctest: +SKIP
...     with task("bounds panda: sampling", total=4096) as bar:
...         bar.update(4096)
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any

__all__ = ["reporting", "task", "open_task", "note", "Task", "DELAY", "active"]

#: a task's bar appears once it has run this long [s]
DELAY = 0.5


@dataclass(frozen=True)
class _Reporter:
    bars: bool | None  # None: when stderr is a terminal
    prog: str


_REPORTER: ContextVar[_Reporter | None] = ContextVar("fixedtime_robot_progress", default=None)


@contextmanager
def reporting(bars: bool | None = None, prog: str = "fixedtime-robot") -> Iterator[None]:
    """Within the block, tasks show progress bars and notes are printed (on stderr).

    Args:
        bars: True: always show bars; False: never (``--no-progress``); None: when stderr
            is a terminal.
        prog: the prefix of a note.
    """
    token = _REPORTER.set(_Reporter(bars, prog))
    try:
        yield
    finally:
        _REPORTER.reset(token)


def active() -> bool:
    """True inside :func:`reporting` (a command is running)."""
    return _REPORTER.get() is not None


class Task:
    """A running task: advance it with :meth:`update` (a no-op outside :func:`reporting`);
    :meth:`close` ends it (:func:`task` does, on leaving its block)."""

    def __init__(self, bar: Any = None) -> None:
        self._bar = bar

    def close(self) -> None:
        """End the task (its bar is cleared)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def update(self, n: int = 1) -> None:
        """``n`` more units done."""
        if self._bar is not None:
            self._bar.update(n)

    def describe(self, text: str) -> None:
        """Change the task's description (e.g. the stage within it)."""
        if self._bar is not None:
            self._bar.set_description_str(text, refresh=False)


def open_task(desc: str, total: int | float | None = None, unit: str = "it") -> Task:
    """A task with ``total`` units (None: unknown), shown as a bar while :func:`reporting`;
    the caller closes it (:func:`task` is the block form).

    Args:
        desc: what runs, e.g. ``"bounds panda: hold-out"``.
        total: units to do, or None.
        unit: the unit's name.

    Returns:
        The :class:`Task`.
    """
    reporter = _REPORTER.get()
    if reporter is None or reporter.bars is False:
        return Task()
    from tqdm import tqdm

    disable = None if reporter.bars is None else False  # None: tqdm hides it off a terminal
    return Task(tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, leave=False,
                     delay=DELAY, disable=disable, dynamic_ncols=True, mininterval=0.2))


@contextmanager
def task(desc: str, total: int | float | None = None, unit: str = "it") -> Iterator[Task]:
    """:func:`open_task` as a block: the task ends with it.

    Yields:
        The :class:`Task`.
    """
    running = open_task(desc, total, unit)
    try:
        yield running
    finally:
        running.close()


def note(text: str) -> None:
    """Print ``text`` as one line on stdout (beside the command's own report), inside
    :func:`reporting` (else nothing).

    Args:
        text: the note (whitespace is collapsed to one line).
    """
    reporter = _REPORTER.get()
    if reporter is not None:
        print(f"{reporter.prog}: {' '.join(text.split())}", flush=True)
