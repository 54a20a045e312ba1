r"""Gains for the baselines from a target time: ``design ROBOT --T SECONDS --law tsmc|ftsmc|...``.

The baselines have no Theorem 1, so each gets the bound its own structure gives, from the same
target T and the same largest initial error :math:`E` (per joint, from rest) as the fixed-time
laws (:func:`~fixedtime_robot.design.target.design` dispatches here).

**TSMC (66)-(69) and FTSMC (70)-(71)**, arm-scaled (``tuning="arm"`` of
:meth:`~fixedtime_robot.controllers.smc.NominalInertiaSMC.from_bounds`: switching term
:math:`-u_a M_0(q)\,\mathrm{sat}(s/\varphi)` with :math:`u_a \ge \|M_0^{-1}\rho\| + k_1`, the
sampling-aware layer). Outside the layer each joint obeys
:math:`\dot s_i = -P_i\,(u_a\operatorname{sgn}s_i + (M_0^{-1}\rho)_i\,[+ k_2 s_i])`, so
:math:`|s_i|` falls at least at :math:`P_i k_1`, with :math:`P_i = \gamma|\dot e_i|^{\gamma-1}`
(:math:`\gamma = m/n`, or :math:`\Gamma_2`; the arm tuning's surface coefficient
:math:`\lambda` multiplies P and divides the equivalent control; it is 1 here for brevity,
:func:`reaching_time` and :func:`sliding_time` carry it). From rest,
:math:`\ddot e_i \le -k_1 + \tfrac1\gamma c_e|\dot e_i|^{2-\gamma}` (the equivalent control
opposes; :math:`c_e = 1` for TSMC, :math:`1 + \Gamma_1E^{\Gamma_1-1}` for FTSMC), and
:math:`|\dot e_i|` stays below :math:`s_0^{1/\gamma}` before s reaches 0, so with
:math:`k_e = k_1 - \tfrac1\gamma c_e s_0^{(2-\gamma)/\gamma} > 0`: :math:`|\dot e_i| \ge k_e t`
and :math:`|s_i(t)| \le s_0 - (k_e t)^\gamma`. The **reaching phase** therefore ends by

.. math:: t_r \le s_0^{1/\gamma} / k_e, \qquad s_0 = E\ \text{(TSMC)},\quad
          s_0 = E + E^{\Gamma_1}\ \text{(FTSMC)}.

On the surface the **sliding phase** is exact: :math:`\dot e = -\operatorname{Sig}^{1/\gamma}(e)`
(TSMC; FTSMC is faster, :math:`\dot e = -\operatorname{Sig}^{1/\Gamma_2}(e +
\operatorname{Sig}^{\Gamma_1}(e))`) takes at most :math:`t_s = E^{1-1/\gamma}/(1 - 1/\gamma)`.
``design`` keeps the least :math:`k_1` (least effort: the switching torque grows with it) with
:math:`t_r + t_s \le T`; :math:`t_s` is the smallest feasible T (:math:`k_1 \to \infty`).
These bounds are for the discontinuous law; the controller file uses the auto layer, inside
which the law is a stiffness on s (the run tracks to the layer's width, not to 0).

**Computed torque** (and with integral action): no reaching phase; the bandwidth is set by the
hold and the torque limits (``ComputedTorque.from_bounds``), and the predicted settling time
of the error :math:`E` to the tolerance :math:`\varepsilon` (the default law's :math:`\delta`)
is that of the critically damped loop: :math:`(1 + \omega t)e^{-\omega t}` (PD) or
:math:`(1 + \omega t - \omega^2t^2)e^{-\omega t}` (three poles at :math:`-\omega`, for
:math:`e = \dot z`). A target below it fails: the bandwidth cannot be raised past what the
hold and the limits allow.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers.controller_file import ControllerFile, model_fingerprint, urdf_fingerprint
from ..controllers.registry import CONTROLLERS, make_controller_from_bounds
from ..model.dynamics import Dynamics
from ..sim.build import build_run
from ..sim.scenarios import SCENARIOS, default_controllers, default_scenario
from ..sim.spec import RunSpec
from .common import InfeasibleTargetError, round_up

__all__ = ["BaselineDesign", "design_baseline", "reaching_time",
           "sliding_time", "settling_time_poles"]

_K1 = np.logspace(-1, 4, 101)  # k1 grid [rad/s^2]


@dataclass
class BaselineDesign:
    """What :func:`design_baseline` chose.

    Attributes:
        law: registry name.
        gains: the controller file's gains.
        T: the predicted time [s] (reaching + sliding, or settling), <= the target.
        target: the target T [s].
        parts: the parts of T, e.g. ``{"reaching": ..., "sliding": ...}`` [s].
        smallest_T: the smallest T this law allows [s].
        effort: the effort estimate [N m]: the gain-dependent torque at the largest error,
            from rest.
        controller_file: the file to save.
        note: what the prediction assumes.
    """

    law: str
    gains: dict[str, Any]
    T: float
    target: float
    parts: dict[str, float]
    smallest_T: float
    effort: float
    controller_file: ControllerFile = field(repr=False)
    note: str = ""

    def summary(self) -> str:
        """Several lines for the terminal."""
        shown = {k: v for k, v in self.gains.items() if k in (
            "k1", "k2", "m", "n", "lam", "Gamma1", "Gamma2", "Kp", "Kd", "Ki", "phi", "kappa")}
        def fmt(v: Any) -> str:
            if isinstance(v, list) and len(set(v)) == 1:
                v = v[0]  # the same on every joint
            return f"{v:.4g}" if isinstance(v, float) else str(v)

        g = ", ".join(f"{k}={fmt(v)}" for k, v in shown.items())
        parts = ", ".join(f"{k} {v:.4g} s" for k, v in self.parts.items())
        return "\n".join([
            f"design for {self.controller_file.robot} / {self.law}: target T = {self.target:g} s "
            f"(smallest feasible T = {self.smallest_T:.4g} s)",
            f"gains: {g}",
            f"predicted: T = {self.T:.4g} s ({parts})",
            f"effort estimate (feedback torque at the largest initial error, from rest): "
            f"{self.effort:.4g} N m",
            *([self.note] if self.note else []),
        ])


def sliding_time(E: float, gamma: float, lam: float = 1.0) -> float:
    r"""The sliding phase :math:`\lambda^{1/\gamma}E^{1-1/\gamma}/(1 - 1/\gamma)` [s] of
    :math:`\dot e = -\operatorname{Sig}^{1/\gamma}(e/\lambda)` from :math:`E` (module
    docstring)."""
    return float(lam ** (1 / gamma) * E ** (1 - 1 / gamma) / (1 - 1 / gamma))


def reaching_time(k1: float, s0: float, gamma: float, c_e: float = 1.0,
                  lam: float = 1.0) -> float:
    r"""The reaching bound :math:`(s_0/\lambda)^{1/\gamma}/k_e`, :math:`k_e = k_1 -
    \tfrac{c_e}{\lambda\gamma}(s_0/\lambda)^{(2-\gamma)/\gamma}` [s]; inf when
    :math:`k_e \le 0`."""
    v = (s0 / lam) ** (1 / gamma)  # the largest |e_dot| before s reaches 0
    k_e = k1 - c_e / (lam * gamma) * v ** (2 - gamma)
    return float(v / k_e) if k_e > 0 else float("inf")


def settling_time_poles(omega: float, e0: float, eps: float, order: int) -> float:
    r"""When the critically damped loop's error from :math:`e_0` (at rest) stays within
    ``eps`` [s]: :math:`(1 + x)e^{-x}` (``order`` 2) or :math:`(1 + x - x^2)e^{-x}` (3),
    :math:`x = \omega t`."""
    x = np.linspace(0.0, 80.0, 400001)
    f = (1 + x) * np.exp(-x) if order == 2 else (1 + x - x * x) * np.exp(-x)
    out = np.flatnonzero(np.abs(e0 * f) > eps)
    return 0.0 if out.size == 0 else float(x[min(out[-1] + 1, x.size - 1)] / omega)


def _tolerance(robot_name: str, scenario: str | None) -> float:
    """The default fixed-time law's delta on this arm's scenario (its Te's tolerance)."""
    sc = SCENARIOS[scenario or default_scenario(robot_name)]
    law = default_controllers(robot_name)[0]
    delta = sc.controllers.get(law, {}).get("delta")
    if delta is None:
        delta = next(p.default for p in CONTROLLERS[law].gain_parameters() if p.name == "delta")
    return float(delta)


def design_baseline(spec: RunSpec, T: float, *, max_initial_error: float = 1.0
                    ) -> BaselineDesign:
    """The baseline's gains for the target ``T`` (module docstring), for the run the spec
    builds (its arm, nominal model, bounds, scenario and control period ``spec.dt``).

    Args:
        spec: the run (its ``law`` one of :data:`~fixedtime_robot.design.common.BASELINE_LAWS`).
        T: target time [s] (checked by the caller).
        max_initial_error: the largest initial error E per joint [rad].

    Returns:
        The :class:`BaselineDesign`.

    Raises:
        InfeasibleTargetError: ``T`` below the smallest T the law allows (one line that names
            it).
    """
    law, dt = spec.law_name, spec.dt
    E = float(max_initial_error)
    smc = law in ("tsmc", "ftsmc")
    # the arm treatment everywhere (it needs mu2: estimated then)
    run = build_run(spec.replace(law=law, gains={**(spec.gains or {}), "tuning": "arm"}
                                 if smc else spec.gains))
    ctrl, b, nom = run.controller, run.bounds, Dynamics(run.nominal)
    tau_at_E = nom.mass_matrix(np.asarray(run.q0, float))  # effort scale at the start
    parts: dict[str, float]
    if smc:
        if law == "tsmc":
            gamma, s0, c_e = ctrl.gamma, E, 1.0
        else:
            gamma = float(np.min(ctrl.Gamma2))
            G1 = float(np.max(ctrl.Gamma1))
            s0, c_e = E + E ** G1, 1.0 + G1 * E ** (G1 - 1)
        lam = ctrl.lam  # the arm tuning's surface, matched to the Fixed TSMC's
        t_s = sliding_time(E, gamma, lam)
        t_r = np.array([reaching_time(k, s0, gamma, c_e, lam) for k in _K1])
        ok = t_r + t_s <= T
        if not ok.any():
            smallest = t_s + float(np.min(t_r))
            raise InfeasibleTargetError(
                f"{law} cannot reach T <= {T:g} s from initial errors up to {E:g} rad: its "
                f"sliding phase alone takes {t_s:.4g} s; the smallest feasible T is "
                f"{round_up(smallest)} s")
        k1 = float(_K1[np.argmax(ok)])
        ctrl = make_controller_from_bounds(law, nom, b, dt=dt, **{
            **{k: v for k, v in SCENARIOS[run.meta["scenario"]].controllers.get(law, {}).items()
               if k != "phi"}, "tuning": "arm", "k1": k1, "lam": lam})  # not the paper's layer
        gains = {k: v for k, v in ctrl.params.items() if k != "dt"}  # dt is the file's
        gains["tuning"] = "given"  # the file holds every gain: rebuild exactly these
        parts = {"reaching": float(t_r[np.argmax(ok)]), "sliding": t_s}
        note = ("bounds of the discontinuous law; the file uses the sampling-aware layer, "
                "inside which the error settles to the layer's width, not to 0")
        smallest = t_s + float(np.min(t_r))
        effort = float(np.linalg.norm(tau_at_E @ np.full(ctrl.n, k1)))
    else:
        order = 2 if law == "computed-torque" else 3
        eps = _tolerance(run.robot.name, run.meta["scenario"])
        omega = float(np.sqrt(ctrl.Kp[0] / (1 if order == 2 else 3)))
        t_settle = settling_time_poles(omega, E, eps, order)
        if t_settle > T:
            raise InfeasibleTargetError(
                f"{law} at the {omega:.4g} rad/s the {dt:g} s hold and the torque limits allow "
                f"settles {E:g} rad to {eps:g} rad in {t_settle:.4g} s > T = {T:g} s; the "
                f"smallest feasible T is {round_up(t_settle)} s")
        gains = dict(ctrl.params)
        parts = {"settling": t_settle}
        note = ("settling of the loop with the exact model; a model error leaves e = "
                "M0^-1 Delta / Kp at rest" + (", use computed-torque-integral"
                                                if order == 2 else " until the integrator "
                                                "removes its constant part"))
        smallest = t_settle
        effort = float(np.linalg.norm(tau_at_E @ (ctrl.Kp * E)))
    total = float(sum(parts.values()))
    robot_obj = run.robot
    desc = {key: v for key, v in run.meta["nominal"].items() if key != "controller_file"}
    cf = ControllerFile(
        law=law, gains=gains, bounds=b.to_dict(), nominal=desc, robot=robot_obj.name,
        scenario=run.meta["scenario"], armature=np.asarray(robot_obj.armature).tolist(),
        urdf_sha256=urdf_fingerprint(robot_obj.urdf_path),
        nominal_sha256=model_fingerprint(run.nominal), dt=dt,
        design={"target_T": T, "max_initial_error": E, "predicted_T": total, "parts": parts,
                "smallest_T": smallest, "effort_estimate": effort,
                "bound_samples": spec.bound_samples},
        source=robot_obj.name if robot_obj.source != "path" else str(robot_obj.urdf_path),
        package_dirs=list(robot_obj.package_dirs))
    return BaselineDesign(law, gains, total, T, parts, smallest, effort, cf, note)
