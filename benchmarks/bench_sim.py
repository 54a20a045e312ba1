"""Cost of one closed-loop control step, against the bare Pinocchio calls it makes.

Run: ``python benchmarks/bench_sim.py``. A Fixed TSMC step makes one RNEA (the nominal
C0 q_dot + g0) and, with one RK4 substep, four ABA calls on the true plant. Both are timed in
this run, so the printed ratio is the Python overhead of the loop.

The last lines time one closed-loop step of the passivity form (one CRBA and two RNEA in the
law) beside one of the paper's law on Panda, same scenario, same run; issue 10 asks for a ratio
of at most 1.5.
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from fixedtime_robot.scenarios import build_run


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
    res = run.simulate()
    return res.meta["wall_time"] / res.t.size * 1e6, run.robot.n


def main() -> None:
    print(f"{'robot':<14} {'DOF':>3} {'us/step':>9} {'bare pin us':>12} {'ratio':>7} "
          f"{'x real time':>12}")
    for robot, scenario in (("su2020_2dof", "paper-B"), ("panda", "generic")):
        us, n = step_us(robot, scenario)
        run = build_run(robot, scenario, "fixed-tsmc", duration=0.01)
        bare = bare_calls_us(run.robot.model)
        print(f"{robot:<14} {n:>3} {us:9.1f} {bare:12.2f} {us / bare:7.1f} "
              f"{1e3 / us:12.1f}")
    paper = min(step_us("panda", "generic", controller="fixed-tsmc")[0] for _ in range(3))
    passive = min(step_us("panda", "generic", controller="fixed-tsmc-passivity")[0]
                  for _ in range(3))
    print(f"panda step: fixed-tsmc {paper:.1f} us, fixed-tsmc-passivity {passive:.1f} us, "
          f"ratio {passive / paper:.2f} (target <= 1.5)")


if __name__ == "__main__":
    main()
