"""Jitter of the real-time loop at 1 kHz: the sim backend on Panda, four ways, in one run.

Run: ``python benchmarks/bench_loop.py [--seconds 10] [--hogs 2] [--controller-file F]``.

The loop (``fixedtime_robot.hardware``) runs the controller file's law (by default a ``design
panda --T 5`` file: the metric form) on Panda through the ``sim`` backend, paced by its own
clock (absolute deadlines, sleep then spin), for ``--seconds`` of robot time in each of four
configurations, interleaved:

- the ordinary scheduler, the machine as it is;
- ``SCHED_FIFO`` priority 40 (``--rt-priority 40``), the machine as it is;
- each of the two again with ``--hogs`` extra busy processes started by this benchmark (one
  ``while True: pass`` each, stopped by their pid when the configuration ends): a known load on
  top of whatever the shared machine runs.

It prints the period's p50/p99/max, the period error :math:`|T_k - dt|` p99 and max, the
overruns (periods over 1.5 ms), the loop's work per cycle, and the 1-minute load average before
each configuration, then the ratio of the period error's p99 without and with SCHED_FIFO. The
acceptance asks for a p99 period error <= 0.2 ms and 0 overruns at an idle load.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

from fixedtime_robot.controllers.controller_file import ControllerFile
from fixedtime_robot.design.target import design
from fixedtime_robot.hardware.safety import SafetyLimits
from fixedtime_robot.hardware.session import run_robot
from fixedtime_robot.sim.spec import RunSpec


def _hogs(count: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]


def _stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        os.kill(p.pid, signal.SIGTERM)
        p.wait(timeout=10)


def one(spec: RunSpec, seconds: float, priority: int, hogs: int) -> dict:
    """One configuration: the timing report of a ``seconds`` run, with the load before it."""
    procs = _hogs(hogs)
    try:
        load = os.getloadavg()[0]
        rr = run_robot(spec.replace(duration=seconds), "sim", priority=priority,
                       safety=SafetyLimits(deadline=1.0))  # measure stalls, do not stop
    finally:
        _stop(procs)
    d = rr.timing.to_dict()
    return {"load": load, "reason": rr.reason, **d}


def main() -> int:
    """Run the four configurations and print the table and the ratio."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--hogs", type=int, default=2)
    ap.add_argument("--controller-file", help="a Panda controller file (default: designed "
                    "here for T = 5 s)")
    args = ap.parse_args()
    path = args.controller_file
    if path is None:
        path = str(Path(tempfile.mkdtemp()) / "panda.json")
        design("panda", 5.0, bound_samples=128, verify=False).controller_file.save(path)
    spec = RunSpec("panda", controller_file=path)
    law = ControllerFile.load(path).law
    rows = []
    for hogs in dict.fromkeys((0, args.hogs)):  # --hogs 0: the two configurations once
        for priority in (0, 40):
            rows.append((priority, hogs, one(spec, args.seconds, priority, hogs)))
    print(f"sim backend, Panda, {law}, 1 kHz, {args.seconds:g} s each "
          f"({os.cpu_count()} cores)")
    print(f"{'scheduler':>12} {'hogs':>4} {'load':>5} | {'period p50':>10} {'p99':>7} "
          f"{'max':>7} | {'|err| p99':>9} {'max':>7} | {'overruns':>8} | {'work p50':>8} "
          f"{'p99':>6} [ms]")
    for priority, hogs, d in rows:
        p, e, w = d["period_ms"], d["period_error_ms"], d["work_ms"]
        sched = f"FIFO {priority}" if priority else "ordinary"
        print(f"{sched:>12} {hogs:>4} {d['load']:5.2f} | {p['p50']:10.3f} {p['p99']:7.3f} "
              f"{p['max']:7.3f} | {e['p99']:9.3f} {e['max']:7.3f} | {d['overruns']:8d} | "
              f"{w['p50']:8.3f} {w['p99']:6.3f}" + ("" if d["reason"] == "completed"
                                                    else f"  ({d['reason']})"))
    for hogs in dict.fromkeys((0, args.hogs)):  # --hogs 0: the two configurations once
        a, b = (d for pr, h, d in rows if h == hogs)
        ratio = a["period_error_ms"]["p99"] / b["period_error_ms"]["p99"]
        print(f"period error p99, ordinary / FIFO, {hogs} hogs: {ratio:.1f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
