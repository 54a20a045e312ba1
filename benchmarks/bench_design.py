"""How long a design takes: `design panda --T 2` in the ideal plant, inside the Franka's
envelope, and under the `lab` profile, each timed in one run against the 90 s target of
issue 30 (`design panda --T 2 --realism lab` within 90 s on 2 idle cores).

Run: ``python benchmarks/bench_design.py``. Every design runs in this process through the
command line's own ``main`` (stdout silenced), in one fresh cache directory: the first design
pays the bound estimate (printed apart, as its own line), the others reuse it where their
options are the same. The figure is wall time, so the load average before and after is printed
beside it; an accepted and a refused design both count (the exit code is printed).
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import sys
import tempfile
import time

from fixedtime_robot.cli import main as cli

#: the issue's target for `design panda --T 2 --realism lab` [s]
TARGET = 90.0
CASES = (
    ("bounds panda (the estimate the designs reuse)", ["bounds", "panda"]),
    ("design panda --T 2 (ideal plant, URDF torque limits)", ["design", "panda", "--T", "2"]),
    ("design panda --T 2 --envelope franka", ["design", "panda", "--T", "2", "--envelope",
                                              "franka"]),
    ("design panda --T 2 --realism lab", ["design", "panda", "--T", "2", "--realism", "lab"]),
)


def timed(argv: list[str], out: str) -> tuple[float, int]:
    """Wall time [s] and exit code of one command, its output swallowed."""
    sink = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(io.StringIO()):
        code = cli([*argv, *(["--out", out] if argv[0] == "design" else []), "--no-progress"])
    return time.perf_counter() - t0, code


def main() -> None:
    work = tempfile.mkdtemp(prefix="bench-design-")
    os.environ["FIXEDTIME_ROBOT_CACHE"] = work
    try:
        print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        for label, argv in CASES:
            took, code = timed(argv, os.path.join(work, "controller.json"))
            ratio = f", {took / TARGET:.2f} x the {TARGET:g} s target" \
                if "realism" in argv else ""
            print(f"{label}: {took:.1f} s (exit {code}){ratio}", flush=True)
        print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
