"""Cost of a realism profile: a 10 s run under ``lab`` and ``industrial`` against the ideal run.

Run: ``python benchmarks/bench_realism.py [--rounds 5] [--duration 10] [robots ...]``
(default robots: panda kinova; kinova is example-robot-data's 6-DOF arm, loaded by name).

Each profile is built by ``build_run(robot, duration=..., realism=...)`` (the ideal run with
``realism=None``: the lean numba loop), warmed up (the kernels load or compile), then timed in
rounds in this one process, each round running the three in turn; a figure is the median over
the rounds (docs/performance.md, "Method": a neighbour's burst slows a whole round alike).
Printed per run: the wall time of the whole ``simulate`` call and of its loop
(``meta["wall_time"]``), the ratios to the ideal run, the status and the final largest joint
error. Under the implicit friction (the profiles' default) every run is at
``substeps = 1``; the smooth model needed about 17 substeps on kinova under ``lab``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fixedtime_robot.sim.build import build_run

PROFILES = ("ideal", "lab", "industrial")


def timed(run) -> tuple[float, float, object]:
    """Wall time [s] of one ``run.simulate()`` and of its loop, and the result."""
    t0 = time.perf_counter()
    res = run.simulate()
    return time.perf_counter() - t0, float(res.meta["wall_time"]), res


def bench(robot: str, duration: float, rounds: int) -> None:
    runs = {p: build_run(robot, duration=duration, realism=None if p == "ideal" else p)
            for p in PROFILES}
    for run in runs.values():  # warm-up
        run.simulate(duration=0.05)
    times: dict[str, list[tuple[float, float]]] = {p: [] for p in PROFILES}
    last = {}
    for _ in range(rounds):
        for p, run in runs.items():
            call, loop, last[p] = timed(run)
            times[p].append((call, loop))
    best = {p: (*np.median(np.array(times[p]), axis=0), last[p]) for p in PROFILES}
    ideal_call, ideal_loop, _ = best["ideal"]
    n = runs["ideal"].robot.n
    print(f"\n{robot} ({n} DOF), {duration:g} s at dt = {runs['ideal'].dt * 1e3:g} ms, "
          f"median of {rounds} rounds")
    print(f"{'profile':<11} {'substeps':>8} {'simulate [s]':>12} {'ratio':>6} {'loop [s]':>9} "
          f"{'ratio':>6}  status     final max|e| [rad]")
    for p in PROFILES:
        call, loop, res = best[p]
        print(f"{p:<11} {runs[p].substeps:>8d} {call:>12.3f} {call / ideal_call:>6.2f} "
              f"{loop:>9.3f} {loop / ideal_loop:>6.2f}  {res.status:<10} "
              f"{np.abs(res.e[-1]).max():.3g}")
    print(f"ratios (simulate call): lab/ideal = {best['lab'][0] / ideal_call:.2f}, "
          f"industrial/ideal = {best['industrial'][0] / ideal_call:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("robots", nargs="*", default=["panda", "kinova"])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    for robot in a.robots:
        bench(robot, a.duration, a.rounds)


if __name__ == "__main__":
    main()
