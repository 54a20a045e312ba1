"""Per-trajectory-step cost of the batched simulator against the single one, and its floor.

Run: ``python benchmarks/bench_batch.py [--B 1000] [--threads 2] [--rounds 5]``. Both run the
same law (Fixed TSMC, generic scenario, fingers locked) in this process; the ratio is single /
batched. Target: the batch at least 5x cheaper per trajectory-step.

Then the batch against its floor, 4 x ``abaInParallel`` per step on the same (n, B) arrays
(issue 14's targets: <= 1.15x on 1 thread, <= 1.25x on 2), with 1 x ``rneaInParallel`` (the
nominal C0 q_dot + g0 every step needs) printed beside it: each round measures the batch and the
floor on 1 thread and on ``--threads`` threads in turn, so both ratios come from one run
(medians over the rounds). The machine's load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import pinocchio as pin

from fixedtime_robot.sim.batch import simulate_batch
from fixedtime_robot.sim.build import Run, build_run


def floor_us(run: Run, q0: np.ndarray, steps: int, threads: int) -> tuple[float, float]:
    """µs per trajectory-step of 4 abaInParallel, and of 1 rneaInParallel, over ``steps``."""
    B, n = q0.shape
    pool = pin.ModelPool(run.robot.model, threads)
    npool = pin.ModelPool(run.nominal, threads)
    q, v, tau, out = q0.copy(), np.zeros((B, n)), np.zeros((B, n)), np.empty((B, n))
    t0 = time.perf_counter()
    for _ in range(steps):
        for _ in range(4):
            pin.abaInParallel(threads, pool, q.T, v.T, tau.T, out.T)
    t1 = time.perf_counter()
    for _ in range(steps):
        pin.rneaInParallel(threads, npool, q.T, v.T, tau.T, out.T)
    t2 = time.perf_counter()
    return (t1 - t0) / (steps * B) * 1e6, (t2 - t1) / (steps * B) * 1e6


def batched_us(run: Run, q0: np.ndarray, duration: float, steps: int, threads: int) -> float:
    """µs per trajectory-step of one ``simulate_batch``."""
    t0 = time.perf_counter()
    simulate_batch(run.robot, run.controller, run.reference, duration=duration, q0=q0,
                   threads=threads)
    return (time.perf_counter() - t0) / (steps * q0.shape[0]) * 1e6


def against_floor(run: Run, q0: np.ndarray, duration: float, thread_counts: list[int],
                  rounds: int) -> None:
    """Print the batch against its floor for each thread count: every round measures all of
    them in turn (interleaved), medians of ``rounds`` after one warm-up round."""
    steps = int(round(duration / run.dt)) + 1
    got: dict[int, dict[str, list[float]]] = {
        T: {"batch": [], "aba": [], "rnea": []} for T in thread_counts}
    for i in range(rounds + 1):  # round 0 warms up (kernels, thread pools)
        for T in thread_counts:
            # a short run first: OpenMP's threads awake and settled before the timed ones;
            # the batch and its floor take turns at going first (the first after a change of
            # thread count reads slower)
            simulate_batch(run.robot, run.controller, run.reference, duration=0.005, q0=q0,
                           threads=T)
            if i % 2:
                a, r = floor_us(run, q0, steps, T)
                b = batched_us(run, q0, duration, steps, T)
            else:
                b = batched_us(run, q0, duration, steps, T)
                a, r = floor_us(run, q0, steps, T)
            if i:
                for key, x in (("batch", b), ("aba", a), ("rnea", r)):
                    got[T][key].append(x)
    for T in thread_counts:
        b, a, r = (statistics.median(got[T][key]) for key in ("batch", "aba", "rnea"))
        target = 1.15 if T == 1 else 1.25
        print(f"{T} thread(s): batch {b:6.2f}, floor 4 x abaInParallel {a:6.2f}, "
              f"1 x rneaInParallel {r:5.2f} us per trajectory-step; batch / floor "
              f"{b / a:5.3f} (target <= {target}), batch / (floor + rnea) {b / (a + r):5.3f}, "
              f"rnea / floor {r / a:5.3f}")


def bare_single_us(run: Run, steps: int) -> float:
    """µs per step of the bare Pinocchio calls a single Fixed-TSMC step makes (4 aba, 1 rnea),
    on their own data, along a recorded state."""
    model, data = run.robot.model, run.robot.model.createData()
    nom, ndata = run.nominal, run.nominal.createData()
    q, v, tau = run.q0.copy(), np.zeros(run.robot.n), np.zeros(run.robot.n)
    t0 = time.perf_counter()
    for _ in range(steps):
        pin.rnea(nom, ndata, q, v, tau)
        for _ in range(4):
            pin.aba(model, data, q, v, tau)
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--B", type=int, default=1000)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--duration", type=float, default=0.5)
    p.add_argument("--rounds", type=int, default=5, help="interleaved rounds against the floor")
    args = p.parse_args()
    run = build_run("panda", "generic", "fixed-tsmc", armature=0.1, duration=args.duration)
    steps = int(round(args.duration / run.dt)) + 1
    run.simulate(duration=0.01)  # warm-up: the first call loads (or compiles) the kernels
    res = run.simulate()
    single = res.meta["wall_time"] / steps * 1e6
    rng = np.random.default_rng(0)
    q0 = run.q0 + 0.05 * rng.normal(size=(args.B, run.robot.n))
    for T in sorted({1, args.threads}):  # warm-up: compile or load the kernels
        simulate_batch(run.robot, run.controller, run.reference, duration=0.01, q0=q0,
                       threads=T)
    t0 = time.perf_counter()
    simulate_batch(run.robot, run.controller, run.reference, duration=args.duration, q0=q0,
                   threads=args.threads)
    batched = (time.perf_counter() - t0) / (steps * args.B) * 1e6
    print(f"panda, {steps} steps, fixed-tsmc; load average {os.getloadavg()[0]:.2f} "
          f"(numba threading layer: {_layer()})")
    print(f"single simulator:           {single:8.2f} us per trajectory-step")
    print(f"batched, B = {args.B}, {args.threads} threads: {batched:8.2f} us per trajectory-step")
    bare = bare_single_us(run, steps)
    print(f"ratio single / batched:     {single / batched:8.1f}x (issue 7's target >= 5x)")
    print(f"  the single step is {single / bare:.2f}x its own bare Pinocchio calls (4 aba + 1 "
          f"rnea, {bare:.2f} us): since issue 14 it has little overhead left for the batch to "
          "save, and the ratio is at most about that floor over the batch's (below)")
    short = min(args.duration, 0.05)
    print(f"\nagainst the floor, B = {args.B}, {short:g} s runs, median of {args.rounds} "
          "rounds, the thread counts interleaved in each:")
    against_floor(run, q0, short, sorted({1, args.threads}), args.rounds)
    print(f"load average after: {os.getloadavg()[0]:.2f}")


def _layer() -> str:
    try:
        import numba  # noqa: PLC0415

        return str(numba.threading_layer())
    except (ImportError, ValueError):  # ValueError: no parallel kernel has run
        return "none started"


if __name__ == "__main__":
    main()
