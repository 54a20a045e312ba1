r"""Gains from a target time for the fixed-time laws: the least-effort gains that meet a target T,
verified on the bench's terms.

``fixedtime-robot design ROBOT --T 3 --out controller.json`` builds the arm's default run
(nominal model, bounds, control period ``--dt``) through
:func:`~fixedtime_robot.sim.build.build_run`, then searches the gains :math:`k, K_0` (or
:math:`\kappa_0`), :math:`K_1, K_2` of a fixed-time law (scalar on every joint) on a
logarithmic grid, with the exponents :math:`r \in \{1.2, 1.3, 1.5, 2\}` and :math:`\beta \in
\{1.2, 1.5, 2\}` beside the scenario's (:math:`\alpha, \delta` stay the scenario's;
``search_exponents=False`` keeps all of them), under

1. **the surface under the hold**: the sliding dynamics :math:`\dot e = -K_1 S_\alpha(e)
   - K_2 \operatorname{Sig}^\beta(e)` have slope at most
   :math:`K_1\delta^{\alpha-1} + \beta K_2 E^{\beta-1}` over :math:`|e_i| \le E` (the largest
   initial error), and :math:`dt \cdot` slope :math:`\le \kappa_h`;
2. **the reaching term under the hold**: with :math:`|s_i| \le s_0 = K_1 S_\alpha(E) + K_2
   E^\beta` from rest at :math:`|e_i| \le E`, the figure :math:`dt\,a\,g\,s_0^{r-1}` stays
   within its limit. For the paper's law (:math:`K_0 = g M_0`) :math:`a = m_2 \cdot
   2/(m_1+m_2)` and for the passivity form (:math:`K_0 = \kappa_0\operatorname{diag}\hat M`)
   :math:`a` bounds :math:`\lambda_{\max}(M^{-1}\operatorname{diag}\hat M)` sampled near the
   reference (:func:`~fixedtime_robot.design.verify.reaching_amplification`); one held step
   shrinks :math:`|s|` while the secant figure is below 2, limit :math:`\kappa_r` (1.8). The
   metric form's feedback acts through :math:`M^{-1}\hat M` and its reaching rate is capped at
   the hold's limit by the law itself (``dt mu2 gamma <= kappa + kappa_r < 2``, stable for any
   :math:`\kappa_0`); the limit here keeps the cap inactive over the covered error, Theorem 1's
   premise: :math:`dt\,\mu_2\,\kappa_0 (c_s s_0)^{r-1} \le \kappa_r` of the law (1), with
   :math:`c_s = \sqrt{\mu_2\bar M n/m_{ref}}\sqrt{\mu_2/\mu_1}`;
3. **the switching term under the hold**: the sampling-aware layer ``phi="auto"``
   (:class:`~fixedtime_robot.controllers.layer.BoundaryLayer`) keeps
   :math:`dt\,(u/\varphi)\,m \le \kappa` at every sample, so the file always uses it.

Among the gains that meet the target with Theorem 1's :math:`T_{cert} = T_s + T_e \le T`
(:mod:`~fixedtime_robot.controllers.theory`), the three exponent pairs with the least **effort
estimate** (the gain-dependent torque at the largest initial error, from rest) are verified in
that order (:func:`~fixedtime_robot.design.verify.verify_gains`: the held loop at ``dt``, with
the URDF's torque limits on unless ``torque_limits=False``, from 2n worst-case corners and N
independent draws over the covered range). The first whose every verified torque stayed
inside its limits is kept (Theorem 1's premise held); when none did, the passing one with the
least **verified peak torque** over its limit. When no gains meet the target by Theorem 1, the
fastest gains the hold allows are verified, and accepted when their verified settling meets it:
with the torque limits on, saturation, not Theorem 1, sets the pace at large errors. Under a
profile, when those fail, the **gentle** gains are verified next: the surface with the least
nominal time from the covered error to its layer (:func:`~fixedtime_robot.design.grid.
layer_time`, which the verified settling follows; Theorem 1's :math:`T_e` bounds every
start) and the least-effort reaching gains whose :math:`T_s` is within
:data:`~fixedtime_robot.design.grid.REACH_SHARE` of the target. Where the surface sets the pace, the
fastest reaching buys little time and swings the torque a rate limit makes slow to take back
(a Kinova's joints passed their velocity limits within 20-65 ms with it; the gentle gains
stopped none, ``docs/design.md``). The
controller file states both times: :math:`T_{cert}` and whether its premise held, and
:math:`T_{verified}`, the worst verified settling, with the scenario statement (0 failures in
N draws: failure probability :math:`\le \ln(1/\beta)/N` at confidence :math:`1 - \beta`), and
which of them meets the target (``design.target_met_by``). A verification that fails repeats
the search with both hold limits shrunk by 0.7, up to 5 times. A target met by neither is
refused in one line (:class:`~fixedtime_robot.design.common.InfeasibleTargetError`), naming the
smallest feasible T and, when one exists, the largest covered error at which the target is
feasible (a bisection on log E, rounded down to 2 digits).

The effort estimates [N m] (:math:`\tau_0`, the model feed-forward, does not depend on the
gains and is left out):

- paper's law: :math:`K_{0,\max} s_0^r + \sqrt{d_{\max}}\,(k + b_0 + c K_{0,\max} s_0^r)/(1-c)`;
- passivity form: :math:`\kappa_0 M_d s_0^r + \sqrt{\bar M}\,(k + \beta_g + \beta_d)`;
- metric form: :math:`\kappa_0\mu_2\bar M\sqrt n\,s_0 (c_s s_0)^{r-1} + \sqrt{\mu_2\bar M}
  (k + \beta_g + \beta_d)`.

**Why the passivity form is refused at short T** (measured, issue 20): near the generic
reference Panda's :math:`q_2 \approx 0` aligns the axes of joints 1 and 3, and
:math:`\lambda_{\max}(M^{-1}\operatorname{diag}\hat M)` is 60-68, so its reaching limit allows
no T below 3.1 s at 1 rad under the 1 ms hold. The metric form (the default on arms) has no
such coupling: ``design panda --T 2`` is accepted (``docs/design.md``).

The grid spans :math:`k, K_1, K_2 \in [10^{-2}, 10^3]` and :math:`g_0, \kappa_0 \in [10^{-3},
10^4]`, 8 points a decade.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..controllers.controller_file import ControllerFile, model_fingerprint, urdf_fingerprint
from ..controllers.registry import make_controller_from_bounds
from ..exceptions import InvalidArgumentError
from ..model.dynamics import Dynamics
from ..sim.build import build_run
from ..sim.envelope import Envelope
from ..sim.noise import fit_to_bench
from ..sim.spec import RunSpec
from .common import InfeasibleTargetError, largest_covered, round_up, verification_failures
from .grid import EXPONENTS_BETA, EXPONENTS_R, REACH_SHARE, GainGrid, layer_time, screen_grid
from .profile import (
    bench_additions,
    hold_factor,
    profile_record,
    reference_speeds,
    sensing_band,
)
from .verify import reaching_amplification, scenario_epsilon, verify_gains

__all__ = ["Design", "design_fixed_time"]

_ATTEMPTS = 5                    # screenings, each with the hold limits shrunk by _SHRINK
_SHRINK = 0.7
_LADDER = 5                      # under a profile: T, T/2, ..., T/16 screened in turn


#: the share of a joint's velocity limit the surface may ask for from rest (the rest is the
#: reference's own speed, then the overshoot while s reaches 0)
VELOCITY_SHARE = 0.75
#: with a torque-rate limit, the effort estimate stays within the torque the rate swings in
#: this long [s] (or the watchdog's limit_time, when shorter)
RATE_TIME = 0.05


def _surface_speed_limit(run: Any, envelope: Envelope | None) -> float:
    r"""The largest :math:`s_0 = K_1 S_\alpha(E) + K_2 E^\beta` [rad/s] the envelope's
    velocity limits allow: :math:`\min_i(\rho\,\dot q_{max,i} - \max_t|\dot q_{d,i}|)`
    with :math:`\rho` = :data:`VELOCITY_SHARE` (inf without an envelope or limits)."""
    if envelope is None or not np.isfinite(envelope.velocity_scale):
        return float("inf")
    vlim = np.asarray(run.robot.model.velocityLimit, float) * envelope.velocity_scale
    room = VELOCITY_SHARE * vlim - reference_speeds(run.reference, run.duration)
    room = room[vlim > 0]
    return float(max(room.min(), 0.0)) if room.size else float("inf")


def _rate_text(rate: Any) -> str:
    """A torque-rate limit [N m/s] as text: one value, or the list."""
    return f"{rate:g}" if not isinstance(rate, list) else "/".join(f"{x:g}" for x in rate)


@dataclass
class Design:
    """What :func:`design_fixed_time` chose, and how it was verified.

    Attributes:
        law: registry name.
        gains: the chosen gains (constructor keywords).
        Ts: Theorem 1's reaching time [s].
        Te: Theorem 1's sliding time [s].
        T: Theorem 1's T = Ts + Te [s] (T_cert).
        target: the target T [s].
        effort: the effort estimate [N m] (module docstring).
        binding: the constraints within 10% of their limit, e.g. ``["target T",
            "reaching term under the hold"]``.
        usage: each constraint's value over its limit (1 = binding).
        smallest_T: the smallest T_cert the hold limits allow [s].
        controller_file: the file to save.
        verification: :func:`~fixedtime_robot.design.verify.verify_gains`' outcome for these
            gains (None when not verified).
        met_by: ``"T_cert"`` (Theorem 1's T meets the target and its premise held on every
            verified trajectory) or ``"T_verified"`` (only the verified settling does).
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
    verification: dict[str, Any] | None = None
    met_by: str = "T_cert"

    def summary(self) -> str:
        """Several lines for the terminal; the last says which time meets the target."""
        g = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                      for k, v in self.gains.items() if k not in ("K0",))
        if "K0" in self.gains:
            g += f", K0={np.round(self.gains['K0'], 4).tolist()}"
        use = ", ".join(f"{k} {v:.2f}" for k, v in self.usage.items())
        return "\n".join([
            f"design for {self.controller_file.robot} / {self.law}: target T = "
            f"{self.target:g} s at dt = {self.controller_file.dt:g} s (smallest T_cert the hold "
            f"allows = {self.smallest_T:.4g} s)",
            f"gains: {g}",
            f"Theorem 1: Ts = {self.Ts:.4g} s, Te = {self.Te:.4g} s, T_cert = {self.T:.4g} s",
            f"effort estimate (gain-dependent torque at the largest initial error, from rest): "
            f"{self.effort:.4g} N m",
            f"binding: {', '.join(self.binding) or 'none'}; usage (value/limit): {use}",
            self.one_line(),
        ])

    def one_line(self) -> str:
        """T_cert and whether its premise held, T_verified over N draws and epsilon, and which
        one meets the target."""
        v = self.verification
        if v is None:
            return (f"T_cert = {self.T:.4g} s <= {self.target:g} s; not verified in simulation "
                    "(verify=False)")
        E = self.controller_file.design["max_initial_error"]
        premise = ("its premise (no torque at a limit) held on every verified trajectory"
                   if v["premise_held"] else
                   f"its premise failed: {v['at_limit']} of {v['initial_conditions']} "
                   f"trajectories reached a torque limit"
                   + (" or their rate box" if (v.get("envelope") or {}).get("torque_rate")
                      else "") + f", the last at {v['last_at_limit']:.3g} s")
        env = v.get("envelope")
        setting = ("without limits" if not v["torque_limits"] else
                   "with the URDF's torque limits" if env is None else
                   f"inside the {env['name']} envelope (the run loop's watchdog and limiter"
                   + (f", torque rate <= {_rate_text(env['torque_rate'])} N m/s"
                      if env.get("torque_rate") else "") + ")")
        if v.get("realism"):
            premise += (f"; Theorem 1 does not cover the {v['realism']} profile's sensing, "
                        "delay and friction")
            setting += (f", under the {v['realism']} profile, into the band ||e|| <= "
                        f"{v['band']:.3g} rad")
        st = v.get("set") or {}
        pay = st.get("payload")
        where = (f"{v['initial_conditions']} initial errors in the box |e_i(0)| <= {E:g} rad "
                 f"(its corners, each joint alone at +-{E:g} and {v['draws']} uniform draws"
                 + (f"; payload {pay['low']:g}:{pay['high']:g} kg in {pay['levels']} levels"
                    if pay else "") + ")")
        chat = v.get("chattering")
        figures = ("" if chat is None else
                   f"; chattering after T <= {chat:.3g} N m/s"
                   + (f" (budget {v['chattering_budget']:.3g})" if v.get("chattering_budget")
                      else "") + f", peak rate {v['peak_rate']:.3g} N m/s")
        return (f"T_cert = {self.T:.4g} s ({premise}); T_verified = {v['max_settling']:.4g} s "
                f"over {where} at dt = {self.controller_file.dt:g} s {setting}, to a horizon "
                f"of {v.get('horizon', self.target):.3g} s, 0 failed (N = {v['draws']} "
                f"independent draws, {v.get('candidates', 1)} candidates: failure probability "
                f"<= {v['epsilon']:.3g} at confidence {1 - v['beta']:g}){figures}; the target "
                f"{self.target:g} s is met by {self.met_by}")


def design_fixed_time(spec: RunSpec, T: float, *, max_initial_error: float = 1.0,
                      kappa_h: float = 0.5, kappa_r: float = 1.8, torque_limits: bool = True,
                      verify: bool = True, verify_samples: int = 200,
                      search_exponents: bool = True, velocity_filter: bool = True,
                      envelope: Envelope | None = None, chattering: float | None = None,
                      payload: Any = None, observer: bool = True) -> Design:
    """The least-effort gains of the spec's fixed-time law that meet ``T`` (module
    docstring), for the run the spec builds (its arm, nominal model, bounds, scenario and
    control period ``spec.dt``), verified on the bench's terms
    (:func:`~fixedtime_robot.design.verify.verify_gains`).

    Under ``spec.realism`` (a design for a profile, :mod:`.profile`; the caller has raised the
    bounds' disturbance by the profile's) the hold limits shrink with the delay, the law gets
    the profile's nominal friction and its sensing-fitted layer, and the verification runs
    under the profile into its reachable band; Theorem 1 does not cover sensing, so the
    target is then met by T_verified (under the profile) or not at all.

    Args:
        spec: the run (its ``law`` one of :data:`~fixedtime_robot.design.common.FIXED_TIME_LAWS`).
        T: target time [s], > 0.
        max_initial_error: the largest initial error [rad] the gains must keep stable
            under the hold (per joint).
        kappa_h: the surface's stability margin: dt x slope <= kappa_h (< 2 is the held
            loop's limit).
        kappa_r: the reaching term's limit: dt a kappa0 s0^(r-1) <= kappa_r (< 2: one held
            step shrinks ``|s|``); the metric form's own cap sets its limit instead.
        torque_limits: verify with the URDF's torque limits (the bench, default), else without
            (Theorem 1's setting).
        verify: simulate the chosen gains from the verification set and, while they fail,
            screen again with the hold limits shrunk by 0.7 (up to 5 times).
        verify_samples: independent draws of the verification (N of the scenario statement).
        search_exponents: also search r in (1.2, 1.3, 1.5, 2) and beta in (1.2, 1.5, 2); False
            keeps the scenario's.
        velocity_filter: under a profile, give the law its own velocity filter where
            :func:`~.profile.velocity_filter_for` says (False: never).
        envelope: the robot's envelope the verification runs inside (the run loop's watchdog
            and limiter, :mod:`~fixedtime_robot.sim.envelope`); its torque-rate limit also
            becomes the metric form's rate box (gain ``torque_rate``). None: the URDF's
            torque limits only.
        chattering: the budget [N m/s] on each verified trajectory's torque variation per
            second after T (None: reported, not a condition).
        payload: ``(low, high, frame)``: the payload range [kg] the verification draws over.
        observer: under a profile, put a disturbance observer beside the law
            (:func:`~.profile.observer_for`; its band is then measured,
            :func:`~fixedtime_robot.design.verify.verify_gains`); False: none.

    Returns:
        The :class:`Design` (its ``controller_file`` is ready to save).

    Raises:
        InvalidArgumentError: a bad margin.
        InfeasibleTargetError: neither T_cert nor the verified settling meets ``T``; the
            message names the smallest feasible T and, when there is one, the largest covered
            error at which ``T`` is feasible (also its attributes ``smallest_T`` and
            ``largest_error``).
    """
    for label, v in (("kappa_h", kappa_h), ("kappa_r", kappa_r)):
        if not 0 < v < 2:
            raise InvalidArgumentError(f"{label} must be in (0, 2), got {v}")
    law, dt, seed = spec.law_name, spec.dt, spec.seed
    run = build_run(spec.replace(law=law))
    profile = run.realism  # a design for a realism profile (.profile), or None
    bench = bench_additions(profile, run, velocity_filter=velocity_filter, observer=observer)
    compensation, vfilter, dob = bench.compensation, bench.velocity_filter, bench.observer
    hold = hold_factor(profile)
    kappa_h_eff, kappa_r_eff = kappa_h * hold, kappa_r * hold
    b, p, n = run.bounds, run.controller.params, run.robot.n
    alpha, delta = p["alpha"], p["delta"]
    exponents = [(p["r"], p["beta"])] + ([(r_, b_) for r_ in EXPONENTS_R for b_ in EXPONENTS_BETA
                                          if (r_, b_) != (p["r"], p["beta"])]
                                         if search_exponents else [])
    E = float(max_initial_error)
    # the metric form's limit is its own cap: inactive over the covered error
    kappa_reach = p["kappa_r"] if law == "fixed-tsmc-metric" else kappa_r_eff
    accel_of: dict[float, float] = {}

    def screen(E_: float, shrink: float, T_s: float = T, gentle_too: bool = False
               ) -> tuple[list[Any], float, list[Any]]:
        """The least-effort point of each exponent pair meeting T (by effort), the smallest
        T_cert, and the fallback's points at covered error E_: the fastest by T_cert and,
        with ``gentle_too`` under a profile (where Theorem 1 does not hold), the gentle one
        (the least Ts + the surface's time to its layer, :func:`~.grid.layer_time`, with the
        least-effort reaching within :data:`~.grid.REACH_SHARE` of the target)."""
        if E_ not in accel_of:
            accel_of[E_] = (2.0 * b.m2 / (b.m1 + b.m2) if law == "fixed-tsmc" else
                            reaching_amplification(run, E_, seed=seed)
                            if law == "fixed-tsmc-passivity" else 1.0)
        found, smallest, fastest, gentle, quickest = [], np.inf, None, None, np.inf
        for r_, beta_ in exponents:
            g = GainGrid(law, b, n, E_, alpha, beta_, r_, delta, accel_of[E_])
            args = (g.Ts, g.Te, g.s0, g.surf, g.effort, g.reach_gain, r_, dt,
                    kappa_h_eff * shrink, kappa_reach * shrink, s_max, effort_max, g.floor)
            best, sm, fast = screen_grid(T_s, *args)
            if best is not None:
                found.append((best[0], best[1], g))
            if sm < smallest:
                smallest, fastest = sm, (fast, g)
            if gentle_too and profile is not None:
                pick = layer_time(E_, alpha, beta_, delta)
                soft = screen_grid(T_s, *args, pick=pick, reach_max=REACH_SHARE * T_s)[2]
                t_soft = np.inf if soft is None else float(g.Ts[soft[2:]] + pick[soft[:2]])
                if t_soft < quickest:
                    quickest, gentle = t_soft, (soft, g)
        fallback = [x for x in (fastest, gentle) if x is not None and x[0] is not None]
        if len(fallback) == 2 and fallback[0] == fallback[1]:  # the same point twice
            fallback.pop()
        return sorted(found, key=lambda x: x[0]), smallest, fallback

    rate = None if envelope is None or not torque_limits else envelope.torque_rate
    s_max = _surface_speed_limit(run, envelope if torque_limits else None)
    # the torque the rate limit lets swing within the watchdog's time: the switching term's
    # reversal must not outlast it (else the arm overshoots its velocity limits)
    effort_max = (float("inf") if rate is None else
                  float(np.min(rate)) * min(envelope.limit_time, RATE_TIME))

    def check(point: Any, grid: GainGrid, shrink: float) -> tuple[dict[str, Any], Any,
                                                               dict[str, Any]]:
        gains = grid.gains(*point)
        if rate is not None and law == "fixed-tsmc-metric":  # the law stays inside the rate
            gains["torque_rate"] = list(rate) if isinstance(rate, tuple) else rate
        ctrl = fit_to_bench(make_controller_from_bounds(law, Dynamics(run.nominal), b, dt=dt,
                                                        **gains), profile, compensation, vfilter,
                            observer=dob)
        v = verify_gains(run, ctrl, T, E, samples=verify_samples, seed=seed,
                         torque_limits=torque_limits, realism=profile,
                         band=sensing_band(profile, ctrl, vfilter), envelope=envelope,
                         chattering=chattering, payload=payload,
                         candidates=len(attempts) + 1, measure_band=dob is not None
                         ) if verify else None
        return gains, ctrl, {"limit_scale": shrink, "gains": {
            k_: gains[k_] for k_ in ("k", "K1", "K2", "kappa0", "K0", "r", "beta")
            if k_ in gains}, **(v or {})}

    attempts: list[dict[str, Any]] = []
    chosen = fastest_ctrl = None
    smallest0 = None
    for attempt in range((_ATTEMPTS if profile is None else 2) if verify else 1):
        shrink = _SHRINK ** attempt
        found, smallest, fastest = screen(E, shrink, gentle_too=verify)
        smallest0 = smallest if smallest0 is None else smallest0
        # Theorem 1 meets T: the least verified peak torque among the three least-effort pairs
        # (in effort order, until one keeps every torque inside its limit)
        passing = []
        # under a profile, stiffer gains when the least-effort ones do not settle into the
        # band: Theorem 1's T halved, up to _LADDER times (the least-effort pair each time)
        ladder = [T] if profile is None or not verify else [T / 2.0 ** i for i in range(_LADDER)]
        for T_s in ladder:
            rung = found[:3] if T_s == T else screen(E, shrink, T_s)[0][:1]
            for eff, point, grid in rung:
                gains, ctrl, rec = check(point, grid, shrink)
                attempts.append(rec)
                if not verify or rec["passed"]:
                    passing.append((rec.get("peak_torque_ratio", 0.0), eff, point, grid, gains,
                                    ctrl, rec))
                # under a profile Theorem 1 does not apply: the first that passes is kept
                if not verify or (rec["passed"] and (rec["premise_held"] or profile)):
                    break
            if passing:
                break
        if passing:
            chosen = min(passing, key=lambda x: (x[0], x[1]))
            break
        # T_cert cannot meet T: the fastest gains the hold allows, if their verified settling
        # does (with the torque limits on, saturation, not Theorem 1, sets the pace); under a
        # profile then the gentle ones, whose reaching swings less torque
        for m, (point, grid) in enumerate(fastest if verify else []):
            gains, ctrl, rec = check(point, grid, shrink)
            attempts.append(rec)
            fastest_ctrl = ctrl if m == 0 else fastest_ctrl
            if rec["passed"]:
                chosen = (rec["peak_torque_ratio"], float(grid.effort(grid.s0[point[0],
                          point[1]])[point[2], point[3]]), point, grid, gains, ctrl, rec)
                break
        if chosen is not None:
            break
        if not found and not verify:
            break
    why = "the 1 ms hold" if dt == 1e-3 else f"the {dt:g} s hold"
    if np.isfinite(s_max) or np.isfinite(effort_max):
        why += (f" and the {envelope.name} envelope (surface speed from rest <= {s_max:.3g} "
                f"rad/s for the velocity limits"
                + (f", gain-dependent effort <= {effort_max:.3g} N m for the rate limit"
                   if np.isfinite(effort_max) else "") + ")")
    if chosen is None and not attempts:
        covered = largest_covered(lambda E_: bool(screen(E_, 1.0)[0]), E)
        alt = ("" if covered is None else
               f", or T = {T:g} s with --max-initial-error {covered:.2g}")
        if not np.isfinite(smallest0):
            raise InfeasibleTargetError(
                f"no gains of {law} satisfy {why} at any T for initial errors up to {E:g} rad",
                smallest_T=smallest0)
        raise InfeasibleTargetError(
            f"no gains of {law} reach T <= {T:g} s within {why} for initial errors up to "
            f"{E:g} rad; the smallest feasible T is {round_up(smallest0)} s{alt}",
            smallest_T=smallest0, largest_error=covered)
    if chosen is None:
        last = attempts[-1]
        feasible, horizon = None, max(8.0 * T, 4.0 * smallest0, 2.0)
        if fastest_ctrl is not None:  # how long the fastest gains do take, on the same draws
            longer = verify_gains(run, fastest_ctrl, horizon, E, samples=verify_samples,
                                  seed=seed, torque_limits=torque_limits, realism=profile,
                                  band=sensing_band(profile, fastest_ctrl, vfilter),
                                  envelope=envelope, chattering=chattering, payload=payload,
                                  measure_band=dob is not None)
            if longer["passed"]:
                feasible = max(smallest0, 1.05 * longer["max_settling"])
        named = (f"the smallest feasible T is {round_up(feasible)} s" if feasible is not None
                 else f"the fastest gains did not settle every draw within {horizon:g} s either")
        raise InfeasibleTargetError(
            f"no gains of {law} reach T <= {T:g} s under {why}"
            f"{' with the torque limits' if torque_limits else ''} for initial errors up to "
            f"{E:g} rad: {named} (the smallest T_cert the hold allows is "
            f"{round_up(smallest0)} s; the last of {len(attempts)} verified candidates: "
            f"{verification_failures(last, T)}); try a larger "
            f"T or a smaller "
            f"--max-initial-error{', or --no-torque-limits' if torque_limits else ''}",
            smallest_T=smallest0 if feasible is None else feasible)
    _, eff_best, (i, j, a, c), grid, gains, ctrl, rec = chosen
    t1 = ctrl.convergence_time()
    v = rec if verify else None
    if v is not None:  # the union bound over every candidate verified on the same draws
        v = {**v, "candidates": len(attempts),
             "epsilon": scenario_epsilon(v["draws"], v["beta"], len(attempts))}
    met_by = "T_cert" if t1.T <= T and (v is None or v["premise_held"]) and profile is None \
        else "T_verified"
    shrink = rec["limit_scale"]
    usage = {"target T": t1.T / T,
             **({"verified settling": v["max_settling"] / T} if v is not None else {}),
             "surface under the hold": dt * float(grid.surf[i, j]) / (kappa_h_eff * shrink),
             "reaching term under the hold": dt * float(grid.reach_gain[a, c])
             * float(grid.s0[i, j]) ** (grid.r - 1) / (kappa_reach * shrink)}
    if v is not None and v["torque_limits"]:
        usage["verified peak torque / limit"] = v["peak_torque_ratio"]
    binding = [k_ for k_, x in usage.items() if x >= 0.9]
    robot_obj = run.robot
    desc = {key: x for key, x in run.meta["nominal"].items() if key != "controller_file"}
    verified = {} if v is None else {
        "T_cert": t1.T, "T_cert_premise_held": v["premise_held"],
        "T_verified": v["max_settling"], "verified_initial_conditions": v["initial_conditions"],
        "verified_draws": v["draws"], "epsilon": v["epsilon"], "beta": v["beta"],
        "verified_with_torque_limits": v["torque_limits"], "target_met_by": met_by,
        "verified_set": v["set"], "envelope": v["envelope"], "horizon": v["horizon"],
        "chattering": v["chattering"], "chattering_budget": v["chattering_budget"],
        "peak_rate": v["peak_rate"]}
    cf = ControllerFile(
        law=law, gains=gains, bounds=b.to_dict(), nominal=desc, robot=robot_obj.name,
        scenario=run.meta["scenario"], armature=np.asarray(robot_obj.armature).tolist(),
        urdf_sha256=urdf_fingerprint(robot_obj.urdf_path),
        nominal_sha256=model_fingerprint(run.nominal), dt=dt, theorem1=t1._asdict(),
        design={"target_T": T, "max_initial_error": E, "kappa_h": kappa_h_eff,
                "kappa_r": kappa_reach, "reaching_amplification": accel_of[E],
                **profile_record(profile, compensation, sensing_band(profile, ctrl, vfilter)
                                 if v is None else v["band"], vfilter, dob),
                **verified, "verification": v, "attempts": attempts,
                "effort_estimate": eff_best, "binding": binding, "usage": usage,
                "smallest_T": smallest0, "torque_limits": torque_limits,
                "bound_samples": spec.bound_samples},
        source=robot_obj.name if robot_obj.source != "path" else str(robot_obj.urdf_path),
        package_dirs=list(robot_obj.package_dirs))
    d = Design(law, gains, t1.Ts, t1.Te, t1.T, T, eff_best, binding, usage, smallest0, cf, v,
               met_by)
    cf.design["summary"] = d.one_line()
    return d
