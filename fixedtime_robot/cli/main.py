"""The ``fixedtime-robot`` command line: the parser skeleton, the exit codes and the signals.

Every subcommand lives in its own module of :mod:`fixedtime_robot.cli` (a commented parser
block, ``add_parser``, and a plain function that never sees the argparse namespace) and returns
an exit code (:data:`EXIT_CODES`): 0 on success, 1 when a run diverged or left its error bound
(or, with ``--settle-by``, did not settle into its band by then), 2 on bad input (a one-line
message and no traceback), 130 when interrupted (Ctrl-C or SIGTERM; what was computed is saved
first). Output paths are checked before any computation starts.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import warnings
from collections.abc import Sequence
from typing import Any

from ..exceptions import FixedTimeRobotError
from ..files.progress import reporting
from . import bounds, campaign, compare, design, info, laws, play, reproduce, robots, run, simulate
from .common import PROG

__all__ = ["main", "EXIT_CODES", "PROG", "build_parser"]

#: What each exit code means; printed by ``--help``.
EXIT_CODES = {0: "success", 1: "the run diverged or left its error bound (run: or a safety "
              "check stopped it, after the safe stop; with --settle-by: it did not settle into "
              "its band by then)",
              2: "bad input (one-line message)", 130: "interrupted (Ctrl-C, SIGTERM); what was "
              "computed is saved"}
EPILOG = "exit codes: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items())
#: the commands, in the order ``--help`` lists them
COMMANDS = (robots, info, laws, bounds, design, simulate, compare, play, campaign, reproduce,
            run)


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
        bound (or did not settle by ``--settle-by``), 2 bad input, 130 interrupted (SIGINT or
        SIGTERM).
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
    saved_term = _terminate_as_interrupt()
    try:
        # progress bars on stderr when it is a terminal (none with --no-progress), notes always
        with reporting(bars=False if getattr(args, "no_progress", False) else None, prog=PROG):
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
    finally:
        if saved_term is not None:
            signal.signal(signal.SIGTERM, saved_term)


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def _terminate_as_interrupt() -> Any:
    """SIGTERM raises KeyboardInterrupt, so that it saves and stops like Ctrl-C (main thread)."""
    try:
        return signal.signal(signal.SIGTERM, _raise_interrupt)
    except ValueError:  # not the main thread
        return None


if __name__ == "__main__":
    sys.exit(main())
