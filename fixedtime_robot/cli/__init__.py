"""The ``fixedtime-robot`` command line: one module per command, shared option groups in
:mod:`~fixedtime_robot.cli.common`, the parser skeleton and the exit codes in
:mod:`~fixedtime_robot.cli.main`."""

from .main import EXIT_CODES, main

__all__ = ["main", "EXIT_CODES"]
