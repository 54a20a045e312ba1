"""Per-trajectory-step cost of the batched simulator against the single one, on Panda.

Run: ``python benchmarks/bench_batch.py [--B 1000] [--threads 2]``. Both run the same law
(Fixed TSMC, generic scenario, fingers locked) in this process; the ratio is single / batched.
Target: the batch at least 5x cheaper per trajectory-step.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fixedtime_robot.batch import simulate_batch
from fixedtime_robot.scenarios import build_run


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--B", type=int, default=1000)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--duration", type=float, default=0.5)
    args = p.parse_args()
    run = build_run("panda", "generic", "fixed-tsmc", armature=0.1, duration=args.duration)
    steps = int(round(args.duration / run.dt)) + 1
    res = run.simulate()
    single = res.meta["wall_time"] / steps * 1e6
    rng = np.random.default_rng(0)
    q0 = run.q0 + 0.05 * rng.normal(size=(args.B, run.robot.n))
    t0 = time.perf_counter()
    simulate_batch(run.robot, run.controller, run.reference, duration=args.duration, q0=q0,
                   threads=args.threads)
    batched = (time.perf_counter() - t0) / (steps * args.B) * 1e6
    print(f"panda, {steps} steps, fixed-tsmc")
    print(f"single simulator:           {single:8.2f} us per trajectory-step")
    print(f"batched, B = {args.B}, {args.threads} threads: {batched:8.2f} us per trajectory-step")
    print(f"ratio single / batched:     {single / batched:8.1f}x (target >= 5x)")


if __name__ == "__main__":
    main()
