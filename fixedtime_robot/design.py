r"""Gains from a target time: the least-effort gains whose Theorem-1 bound meets a target T.

``fixedtime-robot design ROBOT --T 3 --out controller.json`` builds the arm's default run
(nominal model, bounds) through :func:`~fixedtime_robot.scenarios.build_run`, then searches the
gains :math:`k, K_0` (or :math:`\kappa_0`), :math:`K_1, K_2` of a fixed-time law (scalar on
every joint; the exponents :math:`\alpha, \beta, r, \delta` stay the scenario's) on a
logarithmic grid, and keeps, among those that satisfy

1. **the target**: Theorem 1's :math:`T_s + T_e \le T` (:mod:`~fixedtime_robot.theory`);
2. **the surface under the hold**: the sliding dynamics :math:`\dot e = -K_1 S_\alpha(e)
   - K_2 \operatorname{Sig}^\beta(e)` have slope at most
   :math:`K_1\delta^{\alpha-1} + \beta K_2 E^{\beta-1}` over :math:`|e_i| \le E` (the largest
   initial error), and :math:`dt \cdot` slope :math:`\le \kappa_h`;
3. **the reaching term under the hold**: :math:`\operatorname{Sig}^r(s)` has slope
   :math:`r|s|^{r-1}`, largest at the largest :math:`|s_i| \le s_0 = K_1 S_\alpha(E) +
   K_2 E^\beta` reachable from rest at :math:`|e_i| \le E`. The acceleration it causes is
   bounded by :math:`m_2 \cdot 2/(m_1+m_2) \cdot g_0` for the paper's law with
   :math:`K_0 = g_0 M_0` (exact: :math:`\lambda(D^{1/2}M^{-1}D^{1/2}) \le m_2`), and estimated
   by :math:`\mu_2 \kappa_0` for the passivity form (exact when :math:`\hat M` is diagonal).
   So :math:`dt \cdot a\, r\, s_0^{r-1} \le \kappa_h`;
4. **the switching term under the hold**: the sampling-aware layer ``phi="auto"``
   (:class:`~fixedtime_robot.controllers.base.BoundaryLayer`) keeps
   :math:`dt\,(u/\varphi)\,m \le \kappa` at every sample, so the file always uses it;
5. optionally **the torque limits**: the effort estimate below within the smallest limit,

the one with the least **effort estimate**: the gain-dependent torque at the largest initial
error, from rest (:math:`\dot e = 0`, so the surface's feed-forward term is 0),

- paper's law: :math:`K_{0,\max} s_0^r + \sqrt{d_{\max}}\,(k + b_0 + c K_{0,\max} s_0^r)/(1-c)`;
- passivity form: :math:`\kappa_0 M_d s_0^r + \sqrt{\bar M}\,(k + \beta_g + \beta_d)`

[N m] (:math:`\tau_0`, the model feed-forward, does not depend on the gains and is left out).
A target below the smallest T the constraints allow raises :class:`InfeasibleTargetError`,
which names that T.

Known limit (measured, open): the hold limits are per-term linearisations. Campaigns of
10^3 initial conditions over four decades up to 1 rad, without saturation, settled every
trajectory before T for the paper's arm at T = 2, 5 and 10 s (max 0.26, 0.70, 1.06 s) and for
Panda at T = 10 s and 5 s (max 1.03 s, 0.52 s). For Panda at T = 2 s (kappa0 = 31.6, k = 56,
effort estimate 6 kN m)
192 of 250 trajectories from 0.1 rad and 154 of 250 from 1 rad diverged, although a 2 s
simulation of the generic scenario with saturation tracks to 1e-4 rad. The reaching estimate
:math:`\mu_2\kappa_0` ignores the coupling of :math:`M^{-1}\operatorname{diag}\hat M`
(sampled on Panda: up to 67, against :math:`\mu_2 = 0.84`), and the sampled worst case is
far too conservative to use as it is (it rejects gains that work); a sharper held-loop bound is
the next step. The grid spans :math:`k, K_1, K_2 \in [10^{-2}, 10^3]` and
:math:`g_0, \kappa_0 \in [10^{-3}, 10^4]`, 8 points a decade; the smallest T is the smallest
over that grid (at 1 ms the surface and reaching limits are what bound it on the paper's arm
and Panda: :math:`k` at the grid's edge adds under 5 ms to :math:`T_s`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .baseline_design import BASELINE_LAWS, BaselineDesign, check_law, design_baseline
from .controller_file import ControllerFile, model_fingerprint, urdf_fingerprint
from .controllers import make_controller_from_bounds
from .dynamics import Dynamics
from .exceptions import FixedTimeRobotError, InvalidArgumentError
from .scenarios import build_run, default_controllers

__all__ = ["Design", "InfeasibleTargetError", "design", "FIXED_TIME_LAWS"]

#: the laws ``design`` tunes (those with a Theorem-1 bound)
FIXED_TIME_LAWS = ("fixed-tsmc", "fixed-tsmc-passivity")
_K = np.logspace(-2, 3, 41)      # k
_G = np.logspace(-3, 4, 57)      # g0 (paper's law: K0 = g0 M0) or kappa0
_K12 = np.logspace(-2, 3, 41)    # K1, K2


class InfeasibleTargetError(FixedTimeRobotError, ValueError):
    """No gains meet the target T within the sampled-data (and torque) limits."""


@dataclass
class Design:
    """What :func:`design` chose.

    Attributes:
        law: registry name.
        gains: the chosen gains (constructor keywords).
        Ts: Theorem 1's reaching time [s].
        Te: Theorem 1's sliding time [s].
        T: Ts + Te [s], <= the target.
        target: the target T [s].
        effort: the effort estimate [N m] (module docstring).
        binding: the constraints within 10% of their limit, e.g. ``["target T",
            "reaching term under the hold"]``.
        usage: each constraint's value over its limit (1 = binding).
        smallest_T: the smallest T the constraints allow [s].
        controller_file: the file to save.
    """

    law: str
    gains: dict[str, Any]
    Ts: float
    Te: float
    T: float
    target: float
    effort: float
    binding: list[str]
    usage: dict[str, float]
    smallest_T: float
    controller_file: ControllerFile = field(repr=False)

    def summary(self) -> str:
        """Several lines for the terminal."""
        g = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                      for k, v in self.gains.items() if k not in ("K0",))
        if "K0" in self.gains:
            g += f", K0={np.round(self.gains['K0'], 4).tolist()}"
        use = ", ".join(f"{k} {v:.2f}" for k, v in self.usage.items())
        return "\n".join([
            f"design for {self.controller_file.robot} / {self.law}: target T = "
            f"{self.target:g} s (smallest feasible T = {self.smallest_T:.4g} s)",
            f"gains: {g}",
            f"Theorem 1: Ts = {self.Ts:.4g} s, Te = {self.Te:.4g} s, T = {self.T:.4g} s",
            f"effort estimate (gain-dependent torque at the largest initial error, from rest): "
            f"{self.effort:.4g} N m",
            f"binding: {', '.join(self.binding) or 'none'}; usage (value/limit): {use}",
        ])


def _surface(E: float, alpha: float, beta: float, delta: float) -> tuple[Any, Any, Any, Any]:
    """Over the (K1, K2) grid: Te terms' factors, the surface slope factors and s0."""
    K1, K2 = np.meshgrid(_K12, _K12, indexing="ij")
    s_a = max(E, delta) ** alpha if E >= delta else delta ** (alpha - 1) * E
    s0 = K1 * s_a + K2 * E ** beta
    slope = K1 * delta ** (alpha - 1) + beta * K2 * max(E, delta) ** (beta - 1)
    return K1, K2, s0, slope


def design(
    robot: Any,
    T: float,
    *,
    law: str | None = None,
    max_initial_error: float = 1.0,
    dt: float = 1e-3,
    kappa_h: float = 0.5,
    respect_torque_limits: bool = False,
    scenario: str | None = None,
    mass_scale: float | None = None,
    uncertainty: float | None = None,
    seed: int = 0,
    armature: float | list[float] | None = None,
    lock_joints: list[str] | None = None,
    bound_samples: int = 4096,
) -> Design | BaselineDesign:
    """The least-effort gains of a fixed-time law whose Theorem-1 bound is <= ``T`` (for a
    baseline, :func:`~fixedtime_robot.baseline_design.design_baseline`).

    Args:
        robot: bundled name, URDF path, or a loaded robot.
        T: target time [s], > 0.
        law: ``fixed-tsmc`` or ``fixed-tsmc-passivity``, or a baseline of
            :data:`~fixedtime_robot.baseline_design.BASELINE_LAWS`; default the arm's default
            law.
        max_initial_error: the largest initial error [rad] the gains must keep stable
            under the hold (per joint).
        dt: control period (zero-order hold) [s].
        kappa_h: the stability margin: dt x slope <= kappa_h (< 2 is the held loop's limit).
        respect_torque_limits: also require the effort estimate <= the smallest effort limit.
        scenario: the scenario (reference, offset, bounds); default the arm's.
        mass_scale: nominal = this factor x the URDF's masses (default the scenario's 0.8).
        uncertainty: instead, nominal factors in [1 - a, 1 + a] (with ``seed``).
        seed: seed of the nominal draw and of the bound sampling.
        armature: rotor inertia [kg m^2] replacing the URDF's.
        lock_joints: joints to lock.
        bound_samples: samples for the bound estimate.

    Returns:
        The :class:`Design` (its ``controller_file`` is ready to save).

    Raises:
        InvalidArgumentError: a bad target, error range, margin or law.
        InfeasibleTargetError: no gains meet ``T``; the message names the smallest feasible T.
    """
    if not (np.isfinite(T) and T > 0):
        raise InvalidArgumentError(f"--T must be a finite time > 0 s, got {T}")
    if not (np.isfinite(max_initial_error) and max_initial_error > 0):
        raise InvalidArgumentError(f"--max-initial-error must be > 0 rad, got "
                                   f"{max_initial_error}")
    if not 0 < kappa_h < 2:
        raise InvalidArgumentError(f"kappa_h must be in (0, 2), got {kappa_h}")
    name = getattr(robot, "name", None) or os.path.splitext(os.path.basename(str(robot)))[0]
    law = law or default_controllers(name)[0]
    check_law(law, FIXED_TIME_LAWS)
    if law in BASELINE_LAWS:  # no Theorem 1: each baseline's own bound (baseline_design)
        return design_baseline(robot, T, law=law, max_initial_error=max_initial_error, dt=dt,
                               scenario=scenario, mass_scale=mass_scale,
                               uncertainty=uncertainty, seed=seed, armature=armature,
                               lock_joints=lock_joints, bound_samples=bound_samples)
    run = build_run(robot, scenario, law, dt=dt, mass_scale=mass_scale, uncertainty=uncertainty,
                    seed=seed, armature=armature, lock_joints=lock_joints,
                    bound_samples=bound_samples)
    b, p, n = run.bounds, run.controller.params, run.robot.n
    alpha, beta, r, delta = p["alpha"], p["beta"], p["r"], p["delta"]
    E = float(max_initial_error)
    K1, K2, s0, surf = _surface(E, alpha, beta, delta)
    Te = (2.0 ** ((1 - alpha) / 2) / ((1 - alpha) * K1)
          + 2.0 ** ((1 - beta) / 2) * n ** ((beta - 1) / 2) / ((beta - 1) * K2))
    kk, gg = np.meshgrid(_K, _G, indexing="ij")  # (k, g)
    if law == "fixed-tsmc":
        D = np.ones(n) if b.D is None else np.asarray(b.D, float)
        msum = b.m1 + b.m2
        K0_of_g = 2.0 / msum * D  # K0 = g M0
        Ts = (2.0 / (kk * np.sqrt(msum)) + 2.0 * n ** ((r - 1) / 2) * D.max() ** ((r + 1) / 2)
              / ((r - 1) * gg * K0_of_g.min() * msum ** ((r + 1) / 2)))
        accel = 2.0 * b.m2 / msum  # acceleration per unit g0

        def effort(s: Any) -> Any:
            reach = gg * K0_of_g.max() * s ** r
            return reach + np.sqrt(D.max()) * (kk + b.b0 + b.c * reach) / (1 - b.c)
    else:
        q = b.passivity
        b_coef = q.mu1 * (n * q.M_d) ** ((1 - r) / 2) * (2.0 / q.nu) ** ((r + 1) / 2)
        Ts = np.sqrt(2.0) / (kk * np.sqrt(q.mu1)) + 2.0 / ((r - 1) * gg * b_coef)
        accel = q.mu2

        def effort(s: Any) -> Any:
            return gg * q.M_d * s ** r + np.sqrt(q.M_bar) * (kk + q.beta_g + q.beta_d)
    tau_lim = float(np.min(run.tau_max))
    best: tuple[float, tuple[int, int, int, int]] | None = None
    smallest = np.inf
    for i in range(K1.shape[0]):
        for j in range(K1.shape[1]):
            if dt * surf[i, j] > kappa_h:
                continue
            reach_ok = dt * accel * gg * r * s0[i, j] ** (r - 1) <= kappa_h
            eff = effort(s0[i, j])
            ok = reach_ok & ((eff <= tau_lim) if respect_torque_limits else True)
            if not ok.any():
                continue
            T_ij = Ts + Te[i, j]
            smallest = min(smallest, float(T_ij[ok].min()))
            meet = ok & (T_ij <= T)
            if meet.any():
                e_m = np.where(meet, eff, np.inf)
                a, c = np.unravel_index(int(np.argmin(e_m)), e_m.shape)
                if best is None or e_m[a, c] < best[0]:
                    best = (float(e_m[a, c]), (i, j, int(a), int(c)))
    if best is None:
        why = "the 1 ms hold" if dt == 1e-3 else f"the {dt:g} s hold"
        lim = " and the torque limits" if respect_torque_limits else ""
        raise InfeasibleTargetError(
            f"no gains of {law} reach T <= {T:g} s within {why}{lim} for initial errors up to "
            f"{E:g} rad; the smallest feasible T is {smallest:.4g} s")
    eff_best, (i, j, a, c) = best
    k, g = float(_K[a]), float(_G[c])
    gains: dict[str, Any] = {"k": k, "K1": float(_K12[i]), "K2": float(_K12[j]),
                             "alpha": alpha, "beta": beta, "r": r, "delta": delta,
                             "phi": "auto"}
    if law == "fixed-tsmc":
        gains["K0"] = (g * K0_of_g).tolist()
    else:
        gains["kappa0"] = g
    ctrl = make_controller_from_bounds(law, Dynamics(run.nominal), b, dt=dt, **gains)
    t1 = ctrl.convergence_time()
    usage = {"target T": t1.T / T,
             "surface under the hold": dt * float(surf[i, j]) / kappa_h,
             "reaching term under the hold": dt * accel * g * r * float(s0[i, j]) ** (r - 1)
             / kappa_h,
             "torque limits": eff_best / tau_lim}
    binding = [k_ for k_, v in usage.items() if v >= 0.9
               and (k_ != "torque limits" or respect_torque_limits)]
    robot_obj = run.robot
    desc = {key: v for key, v in run.meta["nominal"].items() if key != "controller_file"}
    cf = ControllerFile(
        law=law, gains=gains, bounds=b.to_dict(), nominal=desc, robot=robot_obj.name,
        scenario=run.meta["scenario"], armature=np.asarray(robot_obj.armature).tolist(),
        urdf_sha256=urdf_fingerprint(robot_obj.urdf_path),
        nominal_sha256=model_fingerprint(run.nominal), dt=dt, theorem1=t1._asdict(),
        design={"target_T": T, "max_initial_error": E, "kappa_h": kappa_h,
                "effort_estimate": eff_best, "effort_limit_min": tau_lim,
                "binding": binding, "usage": usage, "smallest_T": smallest,
                "respect_torque_limits": respect_torque_limits,
                "bound_samples": bound_samples},
        source=robot_obj.name if robot_obj.source != "path" else str(robot_obj.urdf_path))
    return Design(law, gains, t1.Ts, t1.Te, t1.T, T, eff_best, binding, usage, smallest, cf)
