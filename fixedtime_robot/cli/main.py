"""The ``fixedtime-robot`` command line: the parser skeleton, the exit codes and the signals.

Every subcommand lives in its own module of :mod:`fixedtime_robot.cli` (a commented parser
block, ``add_parser``, and a plain function that never sees the argparse namespace) and returns
an exit code (:data:`EXIT_CODES`): 0 on success, 1 when a run diverged or left its error bound
(or, with ``--settle-by``, did not settle into its band by then), 2 on bad input (a one-line
message and no traceback), 130 when interrupted (Ctrl-C, SIGTERM, SIGHUP or SIGQUIT: each
raises KeyboardInterrupt, so ``run`` stops the robot safely and every command saves what was
computed first; a signal ignored when the command started, as under ``nohup``, stays ignored).
Output paths are checked before any computation starts, against the command's input files: no
output may be an input (:func:`~fixedtime_robot.files.outputs.reading`). A write that fails (a
full disk, ...) is one line naming the path, exit 2.
"""

from __future__ import annotations

import argparse
import errno
import os
import signal
import sys
import warnings
from collections.abc import Sequence
from typing import Any

from ..exceptions import FixedTimeRobotError
from ..files.outputs import reading, write_error
from ..files.progress import reporting
from . import bounds, campaign, compare, design, info, laws, play, reproduce, robots, run, simulate
from .common import PROG

__all__ = ["main", "EXIT_CODES", "PROG", "build_parser", "input_files"]

#: What each exit code means; printed by ``--help``.
EXIT_CODES = {0: "success", 1: "the run diverged or left its error bound (run: or a safety "
              "check stopped it, after the safe stop; with --settle-by: it did not settle into "
              "its band by then)",
              2: "bad input (one-line message; or an output that cannot be written)",
              130: "interrupted (Ctrl-C, SIGTERM, SIGHUP, SIGQUIT); what was computed is saved"}
#: the signals that end a command as Ctrl-C does (``run``: a safe stop, then the record saved)
STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                     if hasattr(signal, name))
#: the errors of a write that failed for want of space or permission (one line, exit 2)
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG, errno.EIO}
EPILOG = "exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items())
#: the commands, in the order ``--help`` lists them
COMMANDS = (robots, info, laws, bounds, design, simulate, compare, play, campaign, reproduce,
            run)


#: the options that name an input file: namespace key -> the flag, for the messages
INPUT_OPTIONS = {"robot": "ROBOT", "controller_file": "--controller-file",
                 "reference": "--reference", "bounds": "--bounds", "realism": "--realism",
                 "disturbance": "--disturbance"}


def input_files(args: argparse.Namespace) -> list[tuple[str, str]]:
    """``(flag, path)`` of every input file the parsed options name (those that exist as
    files: a bundled robot's name or ``--bounds auto`` is none), and a ``play`` result's files:
    no output may be one of them (:func:`~fixedtime_robot.files.outputs.reading`)."""
    a = vars(args)
    found = [(flag, str(a[key])) for key, flag in INPUT_OPTIONS.items()
             if isinstance(a.get(key), str) and os.path.isfile(a[key])]
    if isinstance(a.get("result_dir"), str):  # play RESULT
        found += [("RESULT", os.path.join(a["result_dir"], name))
                  for name in ("result.npz", "result.json")]
    return found


class _Parser(argparse.ArgumentParser):
    """argparse, with usage errors on one line (exit code 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{PROG}: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser: one subparser per command module (each adds its own block)."""
    from .. import __version__

    p = _Parser(prog=PROG, description="Fixed-time terminal sliding-mode "
                "control (Su, Zheng, Mercorelli 2020) for any URDF arm.", epilog=EPILOG)
    p.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for command in COMMANDS:
        command.add_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``fixedtime-robot``.

    Args:
        argv: arguments (default ``sys.argv[1:]``).

    Returns:
        The exit code (:data:`EXIT_CODES`): 0 success, 1 a run that diverged or left its error
        bound (or did not settle by ``--settle-by``), 2 bad input, 130 interrupted (SIGINT,
        SIGTERM, SIGHUP or SIGQUIT).
    """
    args = build_parser().parse_args(argv)
    with warnings.catch_warnings():  # restored on return: the caller's warning state is kept
        warnings.showwarning = _show_warning
        warnings.filterwarnings("default", category=UserWarning, module="fixedtime_robot")
        return _run(args)


def _show_warning(message: Warning | str, category: type[Warning], filename: str,
                  lineno: int, file: Any = None, line: str | None = None) -> None:
    """Warnings on one line of stderr, without the source line."""
    print(f"{PROG}: warning: {' '.join(str(message).split())}", file=sys.stderr)


def _run(args: argparse.Namespace) -> int:
    saved = _signals_as_interrupt()
    try:
        # progress bars on stderr when it is a terminal (none with --no-progress), notes always;
        # no output may be one of the command's input files
        with reporting(bars=False if getattr(args, "no_progress", False) else None, prog=PROG), \
                reading(input_files(args)):
            return int(args.call(args))
    except FixedTimeRobotError as exc:
        print(f"{PROG}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{PROG}: error: out of memory; use a shorter duration, a larger dt or fewer "
              "samples", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into `head`: the reader left, nothing to report
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:  # a write outside the one writer: a full disk, a read-only disk
        if exc.errno not in _WRITE_ERRNOS:
            raise
        print(f"{PROG}: error: {write_error(exc.filename or 'a file', exc)}", file=sys.stderr)
        return 2
    finally:
        for signum, handler in saved.items():
            signal.signal(signum, handler)


def _raise_interrupt(signum: int, frame: Any) -> None:
    """Raise KeyboardInterrupt naming the signal (``run`` records it as the stop's reason)."""
    raise KeyboardInterrupt("Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name)


def _signals_as_interrupt() -> dict[int, Any]:
    """SIGINT, SIGTERM, SIGHUP and SIGQUIT raise KeyboardInterrupt, so that each saves and
    stops like Ctrl-C (in the main thread; a signal ignored at the start stays ignored).

    Returns:
        The previous handler of each signal changed, to restore.
    """
    saved: dict[int, Any] = {}
    for signum in STOP_SIGNALS:
        try:
            if signal.getsignal(signum) is signal.SIG_IGN:
                continue  # nohup's SIGHUP, a background job's SIGINT: said to go on
            saved[signum] = signal.signal(signum, _raise_interrupt)
        except (ValueError, OSError):  # not the main thread
            break
    return saved


if __name__ == "__main__":
    sys.exit(main())
