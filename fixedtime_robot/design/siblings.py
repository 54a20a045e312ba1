r"""Gains for the metric form's TSMC and FTSMC siblings from a target time:
``design ROBOT --T 2 --law tsmc-metric|ftsmc-metric``.

The siblings (:mod:`~fixedtime_robot.controllers.terminal_metric`) are the default law's
chassis on the surfaces (66) and (71). They are designed for the same run as the default law
(:func:`~fixedtime_robot.design.target.design` dispatches here): the same target T, covered
error :math:`E`, band (the default law's :math:`\delta`, or its reachable band under a
profile), envelope, realism profile and payload, and verified by the same verification
(:func:`~fixedtime_robot.design.verify.verify_gains`, the same draws).

**No Theorem 1.** Their surfaces' :math:`\partial s/\partial\dot e` vanishes at
:math:`\dot e = 0`, so no fixed-time bound of the reaching phase follows; a design is accepted
by its verification alone, and the file states :math:`T_{verified}` only
(``design.target_met_by = "T_verified"``, no ``theorem1``).

**The candidates**, in order, until one passes the verification:

- the surface coefficient :math:`\lambda` such that the sliding phase on the surface from
  :math:`E` takes a share :math:`\sigma` of T: TSMC's :math:`\dot e =
  -\operatorname{Sig}^{1/\gamma}(e/\lambda)` takes :math:`t_s = \lambda^{1/\gamma}
  E^{1-1/\gamma}/(1 - 1/\gamma)` (:func:`~.baselines.sliding_time`), so
  :math:`\lambda = (\sigma T(1 - 1/\gamma)/E^{1-1/\gamma})^\gamma`; FTSMC's surface is faster
  on the same :math:`\lambda` and :math:`\Gamma_2 = \gamma`;
- the velocity error :math:`\dot e_{\max}` over which the layer bounds
  :math:`\partial s/\partial\dot e` (:meth:`surface_slope`): measured, the layer's loop matters
  near the band, where :math:`|\dot e|` is small, and a layer sized for the reaching
  phase's speeds leaves a tracking error of :math:`\|s\|_{\hat M} \approx \|\Delta\|\mu_2\bar P
  dt/\kappa` past the band (panda: 7e-3 rad at :math:`\dot e_{\max} = 3` rad/s, 1e-3 at 1);
- :math:`(\sigma, \dot e_{\max})` in :data:`CANDIDATES`; the chassis's reaching gains are
  :data:`CHASSIS` (k at the top of the default law's grid: with the limits on, the allocation,
  not k, sets the reaching torque), the auto layer, and with an envelope's torque-rate limit
  the chassis's rate box.

A target none of them meets is refused in one line naming the verification's failures.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers.controller_file import ControllerFile, model_fingerprint, urdf_fingerprint
from ..controllers.registry import make_controller_from_bounds
from ..model.dynamics import Dynamics
from ..sim.build import build_run
from ..sim.envelope import Envelope
from ..sim.noise import fit_to_bench
from ..sim.spec import RunSpec
from .common import InfeasibleTargetError
from .profile import (
    bench_additions,
    profile_record,
    sensing_band,
)
from .verify import scenario_epsilon, verify_gains

__all__ = ["SiblingDesign", "design_sibling", "surface_coefficient",
           "CANDIDATES", "CHASSIS"]

#: (share of T the sliding phase takes, edot_max [rad/s]) in the order they are verified
CANDIDATES = ((0.3, 1.0), (0.3, 0.3), (0.5, 0.3), (0.2, 0.1))
#: the chassis's gains every candidate shares (module docstring)
CHASSIS = {"k": 100.0, "kappa0": 1.0, "r": 1.5, "phi": "auto"}
#: the surface exponent gamma = m/n (TSMC) and Gamma2 (FTSMC); FTSMC's Gamma1
GAMMA, GAMMA1 = 5.0 / 3.0, 2.0


def surface_coefficient(T_s: float, E: float, gamma: float = GAMMA) -> float:
    r"""The :math:`\lambda` whose sliding phase :math:`\dot e = -\operatorname{Sig}^{1/\gamma}
    (e/\lambda)` from :math:`E` takes :math:`T_s` [s]: :math:`(T_s(1 - 1/\gamma)/
    E^{1-1/\gamma})^\gamma` (module docstring)."""
    return float((T_s * (1.0 - 1.0 / gamma) / E ** (1.0 - 1.0 / gamma)) ** gamma)


@dataclass
class SiblingDesign:
    """What :func:`design_sibling` chose, and its verification.

    Attributes:
        law: registry name.
        gains: the controller file's gains.
        target: the target T [s].
        T_verified: the worst verified settling [s].
        verification: :func:`~fixedtime_robot.design.verify.verify_gains`' outcome.
        attempts: every candidate's gains and outcome, in order.
        controller_file: the file to save.
    """

    law: str
    gains: dict[str, Any]
    target: float
    T_verified: float
    verification: dict[str, Any]
    attempts: list[dict[str, Any]]
    controller_file: ControllerFile = field(repr=False)

    def summary(self) -> str:
        """Several lines for the terminal; the last says what meets the target."""
        shown = ("m", "n", "Gamma1", "Gamma2", "lam", "edot_max", "k", "kappa0", "r", "phi",
                 "torque_rate")
        g = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                      for k, v in self.gains.items() if k in shown)
        return "\n".join([
            f"design for {self.controller_file.robot} / {self.law}: target T = {self.target:g}"
            f" s at dt = {self.controller_file.dt:g} s (the metric form's chassis on this "
            "surface)", f"gains: {g}", self.one_line()])

    def one_line(self) -> str:
        """T_verified over the verification set, and that there is no Theorem 1."""
        v = self.verification
        return (f"no Theorem 1 for {self.law}: T_verified = {v['max_settling']:.4g} s over "
                f"{v['initial_conditions']} initial errors (|e_i(0)| <= "
                f"{self.controller_file.design['max_initial_error']:g} rad, {v['draws']} "
                f"uniform draws) into the band ||e|| <= {v['band']:.3g} rad"
                f"{' with the torque limits' if v['torque_limits'] else ''}, to a horizon of "
                f"{v['horizon']:.3g} s, 0 failed ({v['candidates']} candidates: failure "
                f"probability <= {v['epsilon']:.3g} at confidence {1 - v['beta']:g}); the "
                f"target {self.target:g} s is met by T_verified")


def design_sibling(spec: RunSpec, T: float, *, max_initial_error: float = 1.0,
                   torque_limits: bool = True, verify_samples: int = 200,
                   velocity_filter: bool = True, envelope: Envelope | None = None,
                   chattering: float | None = None, payload: Any = None,
                   observer: bool = True) -> SiblingDesign:
    """The first candidate of :data:`CANDIDATES` whose verification passes (module docstring),
    for the run the spec builds (the default law's run: arm, nominal model, bounds, scenario,
    ``spec.dt``, profile).

    Args:
        spec: the run (its ``law`` one of :data:`~.common.SIBLING_LAWS`; ``spec.realism`` a
            profile the caller has raised the bounds' disturbance for, as for the default law).
        T: target time [s] (checked by the caller).
        max_initial_error: the covered error E per joint [rad].
        torque_limits: verify with the run's torque limits (default), else without.
        verify_samples: independent draws of the verification.
        velocity_filter: under a profile, the law's own velocity filter where the profile asks.
        envelope: the robot's envelope the verification runs inside; its torque-rate limit is
            the chassis's rate box (None: the URDF's torque limits only).
        chattering: the verification's chattering budget [N m/s] (None: reported only).
        payload: ``(low, high, frame)`` [kg], the payload range the draws cover.
        observer: under a profile, a disturbance observer beside the law (its band measured).

    Returns:
        The :class:`SiblingDesign`.

    Raises:
        InfeasibleTargetError: no candidate passes (one line naming the last failures).
    """
    law, dt, seed = spec.law_name, spec.dt, spec.seed
    run = build_run(spec.replace(law=law))
    profile, b, E = run.realism, run.bounds, float(max_initial_error)
    bench = bench_additions(profile, run, velocity_filter=velocity_filter, observer=observer)
    compensation, vfilter, dob = bench.compensation, bench.velocity_filter, bench.observer
    nom = Dynamics(run.nominal)
    # the common band: the default law's (its delta, or its reachable band under the profile)
    default = make_controller_from_bounds("fixed-tsmc-metric", nom, b, dt=dt, phi="auto")
    band = sensing_band(profile, default, vfilter)
    rate = None if envelope is None or not torque_limits else envelope.torque_rate
    surface = ({"m": 5, "n": 3} if law == "tsmc-metric" else
               {"Gamma1": GAMMA1, "Gamma2": GAMMA})
    attempts: list[dict[str, Any]] = []
    for share, edot_max in CANDIDATES:
        gains: dict[str, Any] = {**surface, **CHASSIS, "delta": float(default.delta),
                                 "lam": surface_coefficient(share * T, E), "edot_max": edot_max}
        if rate is not None:
            gains["torque_rate"] = list(rate) if isinstance(rate, tuple) else rate
        ctrl = fit_to_bench(make_controller_from_bounds(law, nom, b, dt=dt, **gains), profile,
                            compensation, vfilter, observer=dob)
        v = verify_gains(run, ctrl, T, E, samples=verify_samples, seed=seed,
                         torque_limits=torque_limits, realism=profile, band=band,
                         envelope=envelope, chattering=chattering, payload=payload,
                         candidates=len(attempts) + 1, measure_band=dob is not None)
        attempts.append({"sliding_share": share, "gains": {k: gains[k] for k in (
            "lam", "edot_max")}, **v})
        if v["passed"]:
            break
    else:
        last = attempts[-1]
        worst = (f"the worst settling {last['max_settling']:.3g} s"
                 if np.isfinite(last["max_settling"]) else "none settled")
        raise InfeasibleTargetError(
            f"no gains of {law} settle every verified draw into ||e|| <= {band:.3g} rad within "
            f"T = {T:g} s from |e_i(0)| <= {E:g} rad ({len(attempts)} candidates; the last: "
            f"{last['diverged']} diverged, {last.get('stopped', 0)} stopped, "
            f"{last['unsettled']} unsettled of {last['initial_conditions']}, {worst}); it has no "
            "Theorem 1 to fall back on: try a larger T or a smaller --max-initial-error",
            smallest_T=float("nan"))
    v = {**v, "candidates": len(attempts),
         "epsilon": scenario_epsilon(v["draws"], v["beta"], len(attempts))}
    robot = run.robot
    desc = {key: x for key, x in run.meta["nominal"].items() if key != "controller_file"}
    cf = ControllerFile(
        law=law, gains=gains, bounds=b.to_dict(), nominal=desc, robot=robot.name,
        scenario=run.meta["scenario"], armature=np.asarray(robot.armature).tolist(),
        urdf_sha256=urdf_fingerprint(robot.urdf_path),
        nominal_sha256=model_fingerprint(run.nominal), dt=dt,
        design={"target_T": T, "max_initial_error": E,
                **profile_record(profile, compensation, v["band"], vfilter, dob),
                "T_verified": v["max_settling"], "T_cert_premise_held": False,
                "verified_initial_conditions": v["initial_conditions"],
                "verified_draws": v["draws"], "epsilon": v["epsilon"], "beta": v["beta"],
                "verified_with_torque_limits": v["torque_limits"],
                "target_met_by": "T_verified", "verified_set": v["set"],
                "envelope": v["envelope"], "horizon": v["horizon"],
                "chattering": v["chattering"], "chattering_budget": v["chattering_budget"],
                "peak_rate": v["peak_rate"], "verification": v, "attempts": attempts,
                "torque_limits": torque_limits, "bound_samples": spec.bound_samples},
        source=robot.name if robot.source != "path" else str(robot.urdf_path),
        package_dirs=list(robot.package_dirs))
    d = SiblingDesign(law, gains, T, float(v["max_settling"]), v, attempts, cf)
    cf.design["summary"] = d.one_line()
    return d
