"""Issue 30's bench case with a momentum observer beside the metric law: Panda, lab, 1000 N m/s.

An experiment, not a design: the bundled Panda (0.8x nominal masses), the ``lab`` profile, the
Franka's rate limit and a payload of 0, 1.5 and 3 kg, run the way ``run --backend sim`` runs
(``session.prepare`` and ``hardware.loop.run_loop``: the same watchdog and limiter), from the
scenario's start and relative, 10 s at 1 ms. The law is a controller file's metric form with a
fixed layer and a velocity filter; beside it De Luca's generalized-momentum observer on the
nominal model,

    p_k = M̂(q_k) v_k,   r_k = K_O (p_k − p_0 − Σ_{j<k} (τ_j + Ĉ(q_j, v_j)ᵀ v_j − ĝ(q_j) + r_j) dt),

from the measured q, v: r tends to the lumped disturbance (payload, friction, model error) with
a first-order lag, and the command is τ = τ_law − r, given to the law as its offset so that the
allocation keeps the sum inside the torque box and the rate box. ``docs/design.md`` has the
measured table ("A momentum observer, measured and not yet in the design").

    python scripts/momentum_observer_experiment.py                  # the observer, 6 runs
    python scripts/momentum_observer_experiment.py --K-O 0          # without it: the stops
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from fixedtime_robot.controllers.base import Controller
from fixedtime_robot.controllers.controller_file import ControllerFile
from fixedtime_robot.controllers.fixed_tsmc_metric import FixedTSMCMetric
from fixedtime_robot.controllers.velocity_filter import VelocityFilter
from fixedtime_robot.controllers.wrapped import WrappedLaw
from fixedtime_robot.design.profile import sensing_band
from fixedtime_robot.hardware.loop import check_start, run_loop
from fixedtime_robot.hardware.safety import SafetyLimits
from fixedtime_robot.hardware.session import prepare
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.metrics import chattering_index, settling_time
from fixedtime_robot.sim.realism import resolve_realism
from fixedtime_robot.sim.spec import RunSpec

T = 3.0  # the bench's target [s]: RMS and chattering are measured after it


class MomentumObserver(WrappedLaw):
    r"""The law, with the observer's estimate subtracted (module docstring).

    Args:
        law: the law.
        nominal: the nominal model (what the observer knows): its M̂, Ĉ and ĝ.
        K_O: observer gain per joint [1/s], ``(n,)`` or one value.
        dt: control period [s].
        lowpass: a first-order low-pass on r per joint [Hz] (None: none).
    """

    key = "momentum_observer"

    def __init__(self, law: Controller, nominal: Dynamics, K_O: np.ndarray, dt: float,
                 lowpass: np.ndarray | None = None) -> None:
        super().__init__(law)
        n = self.n
        self.__dict__.update(
            model=nominal, dt=float(dt),
            K_O=np.broadcast_to(np.asarray(K_O, float), (n,)).copy(),
            a=None if lowpass is None else
            1.0 - np.exp(-2 * np.pi * np.broadcast_to(np.asarray(lowpass, float), (n,)) * dt))
        self.reset()

    def reset(self) -> None:
        self.law.reset()
        n = self.n
        self.__dict__.update(p0=None, integral=np.zeros(n), r=np.zeros(n), applied=np.zeros(n),
                             beta=np.zeros(n), history=[])

    def _estimate(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """r_k from the measured state, and the applied (filtered) estimate."""
        m, s = self.model, self.__dict__
        p = m.mass_matrix(q) @ v
        s["beta"] = m.coriolis_matrix(q, v).T @ v - m.gravity(q)
        if s["p0"] is None:
            s["p0"] = p.copy()
        s["r"] = self.K_O * (p - s["p0"] - s["integral"])
        s["applied"] = s["r"] if self.a is None else s["applied"] + self.a * (s["r"] - s["applied"])
        return s["applied"]

    def torque_into(self, t, q, v, rq, rv, ra, tau_cmd, s) -> None:  # type: ignore[override]
        offset = -self._estimate(np.asarray(q, float), np.asarray(v, float))
        self.law.set_offset(offset)
        self.law.torque_into(t, q, v, rq, rv, ra, tau_cmd, s)
        self.law.set_offset(None)
        tau_cmd += offset
        self.__dict__["integral"] = self.integral + (tau_cmd + self.beta + self.r) * self.dt
        self.history.append(self.r.copy())

    def compute_torque(self, t, q, v, ref):  # type: ignore[override]
        raise NotImplementedError("this experiment wraps the run loop's path (torque_into)")


def fmt(x: float | None, spec: str) -> str:
    """A figure, or "-" for none."""
    return "-" if x is None else format(x, spec)


def per_joint(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.split(",")])


def one(args: argparse.Namespace, payload: float, relative: bool) -> dict:
    """One 10 s run on the sim backend's loop; its figures."""
    cf = ControllerFile.load(args.controller_file)
    profile = resolve_realism("lab", {"payload": payload})
    run, backend = prepare(RunSpec("panda", controller_file=cf, duration=args.duration), "sim",
                           realism=profile)
    base = run.controller
    law = FixedTSMCMetric(base.nominal, **{**base.params, "phi": args.phi})
    controller: Controller = VelocityFilter(law, list(per_joint(args.velocity_filter)), run.dt)
    if np.any(per_joint(args.K_O) > 0):
        controller = MomentumObserver(controller, Dynamics(run.nominal), per_joint(args.K_O),
                                      run.dt, per_joint(args.lowpass))
    controller.set_torque_limits(np.asarray(backend.limits.tau_max, float))
    safety = SafetyLimits(dtau_max=args.torque_rate)
    backend.connect()
    try:
        first = backend.read_state()
        ref = check_start(run.reference, np.asarray(first.q, float), run.robot.model, safety,
                          args.duration, relative=relative)
        done = run_loop(backend, controller, ref, nominal=run.nominal, model=run.robot.model,
                        duration=args.duration, safety=safety,
                        meta={**run.meta, "relative": relative}, pace=False)
    finally:
        backend.close()
    res, t = done.result, done.result.t
    err = np.linalg.norm(res.e, axis=1)
    after = t >= T
    band = float(sensing_band(profile, law, [None if f >= 1000 else f
                                             for f in per_joint(args.velocity_filter)]))
    ok = done.reason == "completed"
    return dict(payload=payload, start="relative" if relative else "scenario",
                stop="none" if ok else f"{done.reason} at {t[-1]:.3f} s", band=band,
                settled_band=settling_time(t, err, band) if ok else None,
                settled_delta=settling_time(t, err, float(law.params["delta"])) if ok else None,
                rms=float(np.sqrt(np.mean(err[after] ** 2))) if after.any() else None,
                rate=float(np.abs(np.diff(done.tau_sent, axis=0)).max() / run.dt),
                chattering=chattering_index(t[after], res.tau[after]) if after.sum() > 1 else None)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--controller-file", type=Path,
                   help="the law's file (default: `design panda --T 3 --envelope franka`, made "
                        "once into a temporary directory)")
    p.add_argument("--K-O", dest="K_O", default="30,30,30,30,200,100,200",
                   help="observer gain per joint [1/s]; 0: no observer")
    p.add_argument("--lowpass", default="40", help="low-pass on r [Hz], one or per joint")
    p.add_argument("--velocity-filter", default="50,50,50,50,1000,1000,1000",
                   help="the law's velocity low-pass per joint [Hz] (1000: none)")
    p.add_argument("--phi", type=float, default=0.1, help="the law's boundary layer [rad/s]")
    p.add_argument("--torque-rate", type=float, default=1000.0, help="[N m/s]")
    p.add_argument("--duration", type=float, default=10.0, help="[s]")
    args = p.parse_args(argv)
    if args.controller_file is None:
        args.controller_file = Path(tempfile.mkdtemp(prefix="observer-")) / "ideal.json"
        subprocess.run([sys.executable, "-m", "fixedtime_robot", "design", "panda", "--T", "3",
                        "--envelope", "franka", "--out", str(args.controller_file)], check=True)
    print("| payload [kg] | start | safety stop | settled into the band (δ) [s] | "
          "RMS ‖e‖ after 3 s [rad] | peak rate [N m/s] | chattering after 3 s [N m/s] |")
    print("|---|---|---|---|---|---|---|")
    for payload in (0.0, 1.5, 3.0):
        for relative in (False, True):
            r = one(args, payload, relative)
            print(f"| {payload:g} | {r['start']} | {r['stop']} | {fmt(r['settled_band'], '.3f')}"
                  f" ({r['band']:.4f} rad; δ: {fmt(r['settled_delta'], '.3f')}) | "
                  f"{fmt(r['rms'], '.2e')} | {r['rate']:.0f} | {fmt(r['chattering'], '.3g')} |",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
