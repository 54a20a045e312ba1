"""Check a controller file's stated claim on fresh draws: N new initial errors from the set the
file states, inside its envelope, to its horizon; the fraction later than T_verified must not
pass the file's epsilon.

    python scripts/fresh_draws.py controller.json --draws 1000 [--seed 7]

It prints one line per payload level and the verdict, and exits 1 when the fraction of failures
(diverged, stopped by the watchdog, unsettled by the horizon's end, or settled later than
T_verified) passes the file's epsilon.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from fixedtime_robot.controllers.controller_file import ControllerFile
from fixedtime_robot.design.verify import PAYLOAD_LEVELS, THREADS
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.payload import with_payload
from fixedtime_robot.sim.batch import simulate_batch
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.envelope import Envelope, bounded_limits
from fixedtime_robot.sim.spec import RunSpec


def fresh_draws(path: str, draws: int, seed: int) -> dict[str, float]:
    """The fresh-draw check of the module docstring; returns the figures."""
    cf = ControllerFile.load(path)
    d = cf.design
    st = d["verified_set"]
    run = build_run(RunSpec(cf.source, controller_file=cf, package_dirs=tuple(cf.package_dirs)))
    env = Envelope.from_dict(d["envelope"]) if d.get("envelope") else None
    E, T_v, eps = float(st["radius"]), float(d["T_verified"]), float(d["epsilon"])
    ref0 = run.reference(0.0)
    lo, hi = bounded_limits(run.robot.model)
    margin = 0.0 if env is None else env.joint_margin
    rng = np.random.default_rng(seed)
    q0 = np.clip(ref0.q + rng.uniform(-E, E, size=(draws, ref0.q.size)), lo + margin,
                 hi - margin)
    pay = st.get("payload")
    masses = np.linspace(pay["low"], pay["high"], PAYLOAD_LEVELS) if pay else np.zeros(1)
    level = rng.integers(0, masses.size, draws)  # each draw's payload, uniform over the levels
    band = float(d.get("band", run.controller.delta))
    late = 0
    for j, m in enumerate(masses):
        rows = np.flatnonzero(level == j)
        if not rows.size:
            continue
        plant, prof = run.robot, run.realism
        if m > 0 and prof is not None:
            prof = dataclasses.replace(prof, payload=float(m), payload_frame=pay["frame"])
        elif m > 0:
            plant = Dynamics(with_payload(run.robot.model, float(m), pay["frame"]))
        t0 = time.perf_counter()
        res = simulate_batch(plant, run.controller, run.reference, duration=float(d["horizon"]),
                             q0=q0[rows], v0=np.broadcast_to(ref0.v, (rows.size, ref0.v.size)),
                             dt=run.dt, eps=(band,), realism=prof, envelope=env,
                             error_bound=10.0 * (E + 1.0), transient=float(d["target_T"]),
                             threads=THREADS)
        st_ = res.settling[:, 0]
        bad = res.diverged | res.stopped | np.isnan(st_) | (st_ > T_v)
        late += int(bad.sum())
        print(f"payload {m:g} kg: {rows.size} draws, {int(bad.sum())} later than T_verified = "
              f"{T_v:.4g} s (stopped {int(res.stopped.sum())} {res.stop_reasons()}, diverged "
              f"{int(res.diverged.sum())}, worst settling {np.nanmax(st_):.4g} s, chattering "
              f"after T <= {np.nanmax(res.chattering):.3g} N m/s; "
              f"{time.perf_counter() - t0:.0f} s)")
    frac = late / draws
    print(f"{cf.robot}: {late} of {draws} fresh draws from the box |e_i(0)| <= {E:g} rad later "
          f"than T_verified: {frac:.4f} against the file's epsilon {eps:.4f}: "
          + ("holds" if frac <= eps else "FAILS"))
    return {"fraction": frac, "epsilon": eps, "late": late, "draws": draws}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("controller_file")
    p.add_argument("--draws", type=int, default=1000)
    p.add_argument("--seed", type=int, default=7)
    a = p.parse_args()
    r = fresh_draws(a.controller_file, a.draws, a.seed)
    return 0 if r["fraction"] <= r["epsilon"] else 1


if __name__ == "__main__":
    sys.exit(main())
