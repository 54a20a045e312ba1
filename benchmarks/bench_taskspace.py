"""Task-space IK: time and accuracy of both solvers at 1 ms and 10 ms samples, in one run.

Run: ``python benchmarks/bench_taskspace.py``. Panda, the issue's acceptance case (5 reachable
poses over 5 s, seed 1); pink needs the ``[ik]`` extra and is skipped without it. It prints the
IK time, the pose error at the waypoints, the path error between the samples (200 seeded times
against the blended path), the largest |q_dot|/q_dot_max on a grid 20x finer than the samples,
and the time ratio of 1 ms to 10 ms. The default sample period is 10 ms: it meets the
acceptance (0.1 mm, 0.1 deg) as well as 1 ms does, at a fraction of the time.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from fixedtime_robot.model.ik import to_joint_reference
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.model.taskspace import tool_error

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from taskspace_poses import acceptance_poses  # noqa: E402


def main() -> None:
    robot = load_robot("panda")
    task = acceptance_poses(robot)
    solvers = ["clik"] + (["pink"] if all(importlib.util.find_spec(m) for m in ("pink", "daqp"))
                          else [])
    t_check = np.random.default_rng(5).uniform(0.0, task.t_end, 200)
    print(f"{'solver':<6} {'dt':>6} {'IK [s]':>7} {'waypoints [mm / deg]':>22} "
          f"{'path [mm]':>10} {'max v/v_max':>12}")
    for solver in solvers:
        took = {}
        for dt in (1e-3, 1e-2):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                ref = to_joint_reference(robot, task, solver=solver, dt=dt)
                took[dt] = time.perf_counter() - t0
            rep = ref.report
            path = tool_error(robot.model, ref.task, t_check, ref(t_check).q).position.max()
            fine = ref(np.linspace(0.0, ref.t_end, 20 * ref.times.size)).v
            ratio = float((np.abs(fine) / robot.model.velocityLimit).max())
            print(f"{solver:<6} {dt:>6g} {took[dt]:>7.2f} "
                  f"{1e3 * rep['position_error_max']:>12.2g} / "
                  f"{math.degrees(rep['angle_error_max']):<7.2g} {1e3 * path:>10.2g} "
                  f"{ratio:>12.3f}")
        print(f"{solver}: 1 ms takes {took[1e-3] / took[1e-2]:.1f}x the time of 10 ms")


if __name__ == "__main__":
    main()
