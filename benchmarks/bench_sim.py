"""Cost of one closed-loop control step, against the bare Pinocchio calls it makes.

Run: ``python benchmarks/bench_sim.py``. A Fixed TSMC step makes one RNEA (the nominal
C0 q_dot + g0) and, with one RK4 substep, four ABA calls on the true plant. Both are timed in
this run, so the printed ratio is the Python overhead of the loop.

A second table gives the per-call latency of ``compute_torque`` on Panda, for every registered
law, as one would call it from one's own control loop: the median and the 99th percentile of
single calls timed one by one (``perf_counter_ns``, whose own cost, ~0.1 µs, is included), at
the states of a closed-loop run.

Then the same for :class:`fixedtime_robot.sim.loop.LoopController`, the controller-file API for
one's own loop (law + Reference + saturation per call).

The last lines time one closed-loop step of the passivity form (one CRBA and two RNEA in the
law) beside one of the paper's law on Panda, same scenario, same run (issue 10 asks for a ratio
of at most 1.5), and the metric form, the default, beside the passivity form, single and batched
(issue 20 asks for at most 1.2).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pinocchio as pin

from fixedtime_robot.controllers.registry import CONTROLLERS
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.trajectories import Reference


def bare_calls_us(model: pin.Model, repeats: int = 20000) -> float:
    """Microseconds for 4 ABA + 1 RNEA at random states."""
    data = model.createData()
    rng = np.random.default_rng(0)
    q = pin.neutral(model)
    v, tau = rng.normal(size=model.nv), rng.normal(size=model.nv)
    t0 = time.perf_counter()
    for _ in range(repeats):
        for _ in range(4):
            pin.aba(model, data, q, v, tau)
        pin.rnea(model, data, q, v, 0 * v)
    return (time.perf_counter() - t0) / repeats * 1e6


def step_us(robot: str, scenario: str, duration: float = 2.0,
            controller: str = "fixed-tsmc") -> tuple[float, int]:
    run = build_run(robot, scenario, controller, duration=duration)
    run.simulate(duration=0.01)  # warm-up: the first call loads (or compiles) the kernels
    res = run.simulate()
    return res.meta["wall_time"] / res.t.size * 1e6, run.robot.n


def latency_us(law: str, robot: str = "panda", calls: int = 5000,
               bounds: Any = None) -> tuple[float, float]:
    """Median and 99th percentile [µs] of one ``compute_torque`` call, over ``calls`` calls."""
    run = build_run(robot, "generic", law, duration=0.5, bounds=bounds)
    res = run.simulate()
    ctrl = run.controller
    ctrl.reset()
    refs = [Reference(res.q_des[k], res.v_des[k], res.a_des[k]) for k in range(res.t.size)]
    for k in range(200):  # warm-up
        ctrl.compute_torque(res.t[k], res.q[k], res.v[k], refs[k])
    out = np.empty(calls)
    clock = time.perf_counter_ns
    for i in range(calls):
        k = i % res.t.size
        t, q, v, ref = res.t[k], res.q[k], res.v[k], refs[k]
        t0 = clock()
        ctrl.compute_torque(t, q, v, ref)
        out[i] = clock() - t0
    return float(np.median(out)) / 1e3, float(np.percentile(out, 99)) / 1e3


def print_latency(robot: str = "panda") -> None:
    """The per-call latency table of every registered law on ``robot``."""
    bounds = build_run(robot, "generic", "fixed-tsmc", duration=0.01).bounds
    print(f"\ncompute_torque latency on {robot}, one call at a time")
    print(f"{'law':<22} {'median us':>10} {'p99 us':>8}")
    for law in CONTROLLERS:
        med, p99 = latency_us(law, robot, bounds=bounds)
        print(f"{law:<22} {med:10.2f} {p99:8.2f}")


def loop_latency_us(robot: str = "panda", calls: int = 5000) -> tuple[float, float]:
    """Median and 99th percentile [µs] of one ``LoopController`` call
    (``fixedtime_robot.sim.loop``).

    The controller comes from a controller file designed for T = 5 s (the arm's default law),
    and each call includes building the Reference and the saturation, as a user's loop pays.
    """
    import tempfile
    from pathlib import Path

    from fixedtime_robot.design.target import design
    from fixedtime_robot.sim.loop import load_controller

    with tempfile.TemporaryDirectory() as tmp:
        path = design(robot, 5.0, bound_samples=512).controller_file.save(Path(tmp) / "c.json")
        ctrl = load_controller(path)
    res = build_run(robot, "generic", ctrl.controller.name, duration=0.5).simulate()
    states = [(res.t[k], res.q[k], res.v[k], res.q_des[k], res.v_des[k], res.a_des[k])
              for k in range(res.t.size)]
    for k in range(200):  # warm-up
        ctrl(*states[k])
    out = np.empty(calls)
    clock = time.perf_counter_ns
    for i in range(calls):
        args = states[i % len(states)]
        t0 = clock()
        ctrl(*args)
        out[i] = clock() - t0
    return float(np.median(out)) / 1e3, float(np.percentile(out, 99)) / 1e3


def main() -> None:
    print(f"{'robot':<14} {'DOF':>3} {'us/step':>9} {'bare pin us':>12} {'ratio':>7} "
          f"{'x real time':>12}")
    for robot, scenario in (("su2020_2dof", "paper-B"), ("panda", "generic")):
        us, n = step_us(robot, scenario)
        run = build_run(robot, scenario, "fixed-tsmc", duration=0.01)
        bare = bare_calls_us(run.robot.model)
        print(f"{robot:<14} {n:>3} {us:9.1f} {bare:12.2f} {us / bare:7.1f} "
              f"{1e3 / us:12.1f}")
    print_latency("panda")
    med, p99 = loop_latency_us("panda")
    print(f"LoopController (fixedtime_robot.sim.loop) on panda: median {med:.2f} us, "
          f"p99 {p99:.2f} us per call")
    runs = {law: build_run("panda", "generic", law, duration=2.0)
            for law in ("fixed-tsmc", "fixed-tsmc-passivity", "fixed-tsmc-metric")}
    best = {law: np.inf for law in runs}
    for _ in range(5):  # interleaved, the best of 5 each
        for law, run in runs.items():
            res = run.simulate()
            best[law] = min(best[law], res.meta["wall_time"] / res.t.size * 1e6)
    paper, passive, metric = (best[law] for law in runs)
    print(f"panda step: fixed-tsmc {paper:.1f} us, fixed-tsmc-passivity {passive:.1f} us, "
          f"ratio {passive / paper:.2f} (target <= 1.5)")
    print(f"panda step: fixed-tsmc-metric (the default, torque limits on) {metric:.1f} us, "
          f"ratio to fixed-tsmc-passivity {metric / passive:.2f} (issue 20: target <= 1.2)")
    print_batched_ratio()


def print_batched_ratio(B: int = 256, duration: float = 0.5) -> None:
    """One batched step per trajectory of the metric form against the passivity form's (Panda,
    B trajectories at 1 rad, the URDF's limits, one thread), interleaved, the best of 3."""
    from fixedtime_robot.sim.batch import initial_conditions, simulate_batch

    best = {}
    for law in ("fixed-tsmc-passivity", "fixed-tsmc-metric"):
        run = build_run("panda", "generic", law)
        ref0 = run.reference(0.0)
        q0 = initial_conditions(ref0.q, 1.0, B, 0)
        simulate_batch(run.robot, run.controller, run.reference, duration=0.01, q0=q0)  # warm
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            simulate_batch(run.robot, run.controller, run.reference, duration=duration, q0=q0,
                           v0=np.broadcast_to(ref0.v, q0.shape), error_bound=30.0)
            times.append(time.perf_counter() - t0)
        best[law] = min(times) / (B * round(duration / run.dt)) * 1e6
    print(f"panda batched (B = {B}): fixed-tsmc-passivity {best['fixed-tsmc-passivity']:.2f} "
          f"us, fixed-tsmc-metric {best['fixed-tsmc-metric']:.2f} us per trajectory-step, "
          f"ratio {best['fixed-tsmc-metric'] / best['fixed-tsmc-passivity']:.2f}")


if __name__ == "__main__":
    main()
