"""How long a newcomer waits: `bounds panda` and `info panda` cold and from the cache, and
`bounds panda --uncertainty-set 0.2` against `bounds panda`, each as a ratio measured in one run.

Run: ``python benchmarks/bench_commands.py``. Every command runs in this process through the
command line's own ``main`` (stdout silenced), in a fresh cache directory, after a warm-up that
imports everything (the ~2 s of imports a new process pays are printed apart, and not in the
ratios). Targets:

- a second command on the same arm, from the cache: warm / cold <= 0.1;
- ``bounds panda --uncertainty-set 0.2`` at its defaults <= 5 x ``bounds panda``.

The machine is shared: the load average before and after is printed beside the numbers.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import subprocess
import sys
import tempfile
import time

from fixedtime_robot.cli import main as cli


def timed(argv: list[str]) -> float:
    """Wall time [s] of one command, its output swallowed; it must succeed."""
    out = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = cli([*argv, "--no-progress"])
    took = time.perf_counter() - t0
    if code != 0:
        raise SystemExit(f"{' '.join(argv)} exited {code}:\n{out.getvalue()[-2000:]}")
    return took


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    """Measure in a temporary directory (its cache too), removed afterwards."""
    work = tempfile.mkdtemp(prefix="bench-commands-")
    try:
        measure(work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def measure(work: str) -> None:
    """Run the commands with their cache and outputs in ``work`` and print the ratios."""
    os.environ["FIXEDTIME_ROBOT_CACHE"] = os.path.join(work, "cache")
    print(f"load average before: {load()} (on {os.cpu_count()} cores)")
    timed(["bounds", "su2020_2dof", "--bound-samples", "64", "--json",
           os.path.join(work, "warm-up.json")])  # imports, first compilations
    out = os.path.join(work, "b.json")
    rows = []
    for label, argv in (("bounds panda", ["bounds", "panda", "--json", out]),
                        ("info panda", ["info", "panda"])):
        cold, warm = timed(argv), timed(argv)
        rows.append((label, cold, warm))
    robust = timed(["bounds", "panda", "--uncertainty-set", "0.2", "--json", out])
    plain = rows[0][1]
    env = {**os.environ, "FIXEDTIME_ROBOT_CACHE": os.path.join(work, "cache")}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "fixedtime_robot.cli", "bounds", "panda", "--json",
                    out, "--no-progress"], check=True, capture_output=True, env=env)
    process = time.perf_counter() - t0
    print(f"{'command':<40} {'cold [s]':>9} {'cached [s]':>11} {'cached/cold':>12}")
    for label, cold, warm in rows:
        print(f"{label:<40} {cold:9.2f} {warm:11.2f} {warm / cold:12.3f}  (target <= 0.1)")
    print(f"{'bounds panda --uncertainty-set 0.2':<40} {robust:9.2f} {'':>11} "
          f"{robust / plain:12.2f}  x bounds panda (target <= 5)")
    print(f"a new process, cached `bounds panda`: {process:.2f} s (imports included; "
          f"{process / plain:.3f} of the cold command)")
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
