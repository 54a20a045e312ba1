"""Record reference runs (q, tau, s) with the pre-rewrite code, for tests/test_hot_path.py.

Run once from the repository root: ``python tests/data/make_reference_runs.py``. It writes
``tests/data/reference_runs.npz``: for each case the controller's gains (JSON) and the first
samples of q, tau and s, so that the test rebuilds the same law and compares. The Panda
generic baselines (c5-c7) were re-recorded alone at issue 11, when their defaults changed.
"""

import json
import time
from pathlib import Path

import numpy as np

from fixedtime_robot.sim.build import build_run

#: Every STRIDE-th sample is kept (a small file; errors would grow between them anyway).
STRIDE = 5

#: (robot, scenario, law, duration [s]) of each recorded case.
CASES = [
    ("su2020_2dof", "paper-A", "fixed-tsmc", 0.3),
    ("su2020_2dof", "paper-A", "tsmc", 0.3),
    ("su2020_2dof", "paper-A", "ftsmc", 0.3),
    ("su2020_2dof", "paper-X", "fixed-tsmc", 0.3),
    ("panda", "generic", "fixed-tsmc", 0.3),
    ("panda", "generic", "computed-torque", 0.2),
    ("panda", "generic", "tsmc", 0.2),
    ("panda", "generic", "ftsmc", 0.2),
    ("panda", "generic", "fixed-tsmc-passivity", 0.2),
]


def main() -> None:
    out: dict[str, np.ndarray] = {}
    for i, (robot, scenario, law, duration) in enumerate(CASES):
        t0 = time.perf_counter()
        run = build_run(robot, scenario, law, duration=duration)
        res = run.simulate()
        key = f"c{i}"
        out[key + "_case"] = np.array(json.dumps([robot, scenario, law, duration,
                                                  run.controller.params]))
        for name in ("q", "tau", "s"):
            out[f"{key}_{name}"] = getattr(res, name)[::STRIDE]
        out[key + "_diag"] = np.array(json.dumps(res.meta["diagnostics"]))
        print(robot, scenario, law, res.status, len(res.t), f"{time.perf_counter() - t0:.1f} s")
    np.savez_compressed(Path(__file__).with_name("reference_runs.npz"), **out)


if __name__ == "__main__":
    main()
