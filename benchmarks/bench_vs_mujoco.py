"""A closed-loop step of this package against MuJoCo RK4 + a numpy PD, and against bare Pinocchio.

Run: ``pip install -e ".[bench]"`` then ``python benchmarks/bench_vs_mujoco.py [--rounds 15]``.

Everything is measured in ONE process, interleaved: each round runs every loop once, in turn,
and each figure is the median over the rounds, so a busy neighbour slows all loops alike and
the printed ratios stay meaningful. Per robot (Panda, UR5; rotor inertia 0.1 kg m^2 on every
joint; the ``generic`` scenario; dt = 1 ms, one RK4 substep) it times:

- **ours, loop**: this package's ``simulate()`` for every registered law
  (``fixedtime_robot.controllers.registry.CONTROLLERS``), as the loop's own wall time (``meta
  ["wall_time"]``) over the number of samples; **ours, call**: the whole ``simulate()`` call
  (validation, reference table, result assembly) over the same count;
- **MuJoCo**: ``mj_step`` with RK4 at 1 ms on the same URDF (``fixedtime_robot.model.mujoco_plant``:
  geometry stripped; damping, limits, contacts off; the same rotor inertia and gravity), with a
  PD torque ``Kp (q_d - q) + Kd (v_d - v)`` computed in numpy each step from a precomputed
  reference table, written to ``qfrc_applied``;
- **bare Pinocchio**: the calls a Fixed-TSMC step makes, 4 ``aba`` + 1 ``rnea`` on their own
  data, in a plain Python loop.

Targets (issue 14), on Panda: the Fixed-TSMC step <= 3x MuJoCo's and <= 2.5x bare Pinocchio.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin

from fixedtime_robot.controllers.registry import CONTROLLERS
from fixedtime_robot.model.mujoco_plant import mujoco_model
from fixedtime_robot.model.robots import Robot, load_robot
from fixedtime_robot.sim.build import Run, build_run

ARMATURE = 0.1  # [kg m^2] on every joint, as in bench_batch.py


def mujoco_pd_loop(robot: Robot, run: Run, steps: int) -> Callable[[], float]:
    """A timed MuJoCo RK4 + numpy PD run of ``steps`` samples; returns µs per sample."""
    import mujoco  # noqa: PLC0415

    m = mujoco_model(robot, dt=run.dt)
    d = mujoco.MjData(m)
    ref = run.reference(np.arange(steps) * run.dt)
    Kp, Kd = 100.0, 20.0

    def timed() -> float:
        mujoco.mj_resetData(m, d)
        d.qpos[:] = run.q0
        qpos, qvel, qfrc = d.qpos, d.qvel, d.qfrc_applied
        rq, rv = ref.q, ref.v
        t0 = time.perf_counter()
        for k in range(steps):
            qfrc[:] = Kp * (rq[k] - qpos) + Kd * (rv[k] - qvel)
            if k < steps - 1:
                mujoco.mj_step(m, d)
        return (time.perf_counter() - t0) / steps * 1e6

    return timed


def bare_pinocchio_loop(robot: Robot, steps: int) -> Callable[[], float]:
    """A timed loop of 4 ABA + 1 RNEA per step on the robot's own data; µs per step."""
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(0)
    q = pin.neutral(model) + 0.1 * rng.normal(size=model.nq)
    v, tau, a0 = rng.normal(size=model.nv), rng.normal(size=model.nv), np.zeros(model.nv)
    aba, rnea = pin.aba, pin.rnea

    def timed() -> float:
        t0 = time.perf_counter()
        for _ in range(steps):
            aba(model, data, q, v, tau)
            aba(model, data, q, v, tau)
            aba(model, data, q, v, tau)
            aba(model, data, q, v, tau)
            rnea(model, data, q, v, a0)
        return (time.perf_counter() - t0) / steps * 1e6

    return timed


def ours_loops(run: Run, steps: int) -> tuple[Callable[[], float], Callable[[], float]]:
    """Two readings of one ``simulate()``: the loop's own µs per sample, and the whole call's."""
    last: dict[str, float] = {}

    def call() -> float:
        t0 = time.perf_counter()
        res = run.simulate()
        last["call"] = (time.perf_counter() - t0) / steps * 1e6
        if res.t.size != steps:
            raise RuntimeError(f"{run.controller.name}: {res.message}")
        return res.meta["wall_time"] / steps * 1e6

    return call, lambda: last["call"]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=15, help="interleaved rounds (median)")
    p.add_argument("--duration", type=float, default=0.5, help="simulated time per run [s]")
    p.add_argument("--robots", nargs="+", default=["panda", "ur5"])
    args = p.parse_args()

    loops: dict[tuple[str, str], Callable[[], float]] = {}
    derived: dict[tuple[str, str], Callable[[], float]] = {}
    for name in args.robots:
        robot = load_robot(name, armature=ARMATURE)
        base = build_run(robot, "generic", "fixed-tsmc", duration=args.duration)
        steps = int(round(args.duration / base.dt)) + 1
        for law in CONTROLLERS:
            run = build_run(robot, "generic", law, bounds=base.bounds, duration=args.duration)
            loops[name, f"ours {law}"], derived[name, f"ours {law} (call)"] = \
                ours_loops(run, steps)
        loops[name, "MuJoCo RK4 + numpy PD"] = mujoco_pd_loop(robot, base, steps)
        loops[name, "bare Pinocchio 4 aba + rnea"] = bare_pinocchio_loop(robot, steps)

    for f in loops.values():  # warm-up: caches, lazy pools, first-call costs
        f()
    samples: dict[tuple[str, str], list[float]] = {k: [] for k in (*loops, *derived)}
    for _ in range(args.rounds):
        for key, f in loops.items():
            samples[key].append(f())
            for dkey, g in derived.items():
                if dkey[0] == key[0] and dkey[1] == f"{key[1]} (call)":
                    samples[dkey].append(g())
    med = {k: statistics.median(v) for k, v in samples.items()}

    print(f"median of {args.rounds} interleaved rounds, {args.duration:g} s at dt = 1 ms, "
          f"rotor inertia {ARMATURE} kg m^2, one process")
    for name in args.robots:
        mj = med[name, "MuJoCo RK4 + numpy PD"]
        bare = med[name, "bare Pinocchio 4 aba + rnea"]
        print(f"\n{name}: {'what':<34} {'us/step':>8} {'/MuJoCo':>8} {'/bare pin':>10}")
        rows = [f"ours {law}{tail}" for law in CONTROLLERS for tail in ("", " (call)")]
        for what in (*rows, "MuJoCo RK4 + numpy PD", "bare Pinocchio 4 aba + rnea"):
            us = med[name, what]
            print(f"{'':{len(name) + 2}}{what:<34} {us:8.2f} {us / mj:8.2f} {us / bare:10.2f}")
    if "panda" in args.robots:
        us = med["panda", "ours fixed-tsmc"]
        mj = med["panda", "MuJoCo RK4 + numpy PD"]
        bare = med["panda", "bare Pinocchio 4 aba + rnea"]
        print(f"\npanda fixed-tsmc: {us / mj:.2f}x MuJoCo (target <= 3), "
              f"{us / bare:.2f}x bare Pinocchio (target <= 2.5)")


if __name__ == "__main__":
    main()
