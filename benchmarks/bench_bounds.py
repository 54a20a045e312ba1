"""Throughput of the bound estimator's batched bulk evaluation, in configurations per second.

Run: ``python benchmarks/bench_bounds.py``. Times the sampling pass of ``estimate_bounds``
(``refine=0``, no hold-out) on Panda (fingers locked) and on the paper's arm, known-plant mode.
Target: >= 1e4 configurations per second on Panda.
"""

from __future__ import annotations

import time

from fixedtime_robot.bounds import estimate_bounds
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.model.uncertainty import perturb_model


def rate(name: str, samples: int = 16384, **kw) -> float:
    robot = load_robot(name)
    nominal = perturb_model(robot.model, mass_scale=0.8)
    estimate_bounds(robot, nominal, samples=256, refine=0, holdout=0, **kw)  # warm-up
    t0 = time.perf_counter()
    estimate_bounds(robot, nominal, samples=samples, refine=0, holdout=0, **kw)
    return samples / (time.perf_counter() - t0)


def main() -> None:
    print(f"{'robot':<14} {'mode':<18} {'configs/s':>12}")
    for name in ("panda", "su2020_2dof"):
        print(f"{name:<14} {'known plant':<18} {rate(name):12.0f}")
    robot = load_robot("panda")
    t0 = time.perf_counter()
    estimate_bounds(robot, uncertainty=0.2, samples=4096, refine=0, holdout=0)
    print(f"{'panda':<14} {'uncertainty set':<18} {4096 / (time.perf_counter() - t0):12.0f}")
    print("target: >= 10000 configs/s on panda (known plant)")


if __name__ == "__main__":
    main()
