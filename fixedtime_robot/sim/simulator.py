r"""Sample-and-hold closed loop: a controller at period ``dt``, the plant by RK4.

At each control step :math:`k` the controller sees :math:`(q_k, \dot q_k)` and the reference at
:math:`t_k`, and asks for :math:`\tau^{cmd}_k`; the simulator saturates it,
:math:`\tau_k = \operatorname{clip}(\tau^{cmd}_k, -\tau_{max}, \tau_{max})`, and holds it while
RK4 integrates the true plant (1)

.. math:: \ddot q = M^{-1}(q)\,(\tau_k - d(t) - C(q,\dot q)\dot q - g(q))

over :math:`[t_k, t_k + dt]` in ``substeps`` steps, with :math:`d(t)` evaluated at each stage.
With a realism layer (:mod:`.realism`) the law sees the sensed state, the plant gets the
actuated torque, and the implicit friction is applied after each period's RK4
(:meth:`~fixedtime_robot.sim.sensing.RealismState.friction_step`).

A non-finite state, or :math:`\|e\|` past ``error_bound``, stops the run: the samples computed so
far are kept and the result says why it stopped.
"""

from __future__ import annotations

import math
import numbers
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..controllers.base import Controller
from ..exceptions import InvalidArgumentError
from ..files.progress import open_task
from ..jit import kernel
from ..model.disturbances import Disturbance
from ..model.dynamics import Dynamics
from ..model.robots import Robot
from ..trajectories import Trajectory
from .realism import Realism
from .results import SimulationResult
from .sensing import start_realism

__all__ = ["simulate", "check_timing", "check_work", "MAX_PLANT_STEPS", "MAX_BATCH_STEPS",
           "MAX_SUBSTEPS",
           "check_memory", "rk4_hold", "rk4_stage", "rk4_stage_rows", "saturate",
           "stage_disturbances", "torque_limits", "warn_outside_limits"]

Array = NDArray[np.float64]

#: The most memory [bytes] a run may allocate for its records; above it the run is refused.
MAX_RECORD_BYTES = 4 * 2**30


def check_memory(N: int, n: int, arrays: int, what: str = "the run") -> None:
    """Refuse a run whose ``arrays`` float64 records of ``(N, n)`` would pass MAX_RECORD_BYTES.

    Raises:
        InvalidArgumentError: with the size it would need and how to shrink it.
    """
    need = float(N) * n * 8 * arrays
    if need > MAX_RECORD_BYTES:
        raise InvalidArgumentError(
            f"{what} would record {N} samples x {n} joints ({need / 2**30:.3g} GiB, more than "
            f"{MAX_RECORD_BYTES / 2**30:g} GiB); shorten the duration or lengthen dt")


def warn_outside_limits(plant: Robot | Dynamics, q0: Array) -> None:
    """One warning if ``q0`` lies outside the URDF's joint limits (the run goes on)."""
    if not isinstance(plant, Robot):
        return
    lo, hi = plant.position_limits
    out = np.flatnonzero((q0 < lo - 1e-12) | (q0 > hi + 1e-12))
    if out.size:
        names = plant.joint_names
        i = int(out[0])
        warnings.warn(f"q0 is outside the joint limits at {len(out)} joint(s), e.g. "
                      f"{names[i] if i < len(names) else i}: {q0[i]:.4g} not in "
                      f"[{lo[i]:.4g}, {hi[i]:.4g}]; running anyway", stacklevel=3)


def _warn_velocity_limits(plant: Robot | Dynamics, t: Array, v: Array) -> None:
    """One warning if the run's velocities passed the URDF's velocity limits."""
    if not isinstance(plant, Robot):
        return
    vlim = np.asarray(plant.model.velocityLimit, dtype=float)
    if vlim.shape != (v.shape[1],):
        return
    vlim = np.where(vlim > 0, vlim, np.inf)
    over = np.abs(v) > vlim
    if over.any():
        k, i = np.argwhere(over)[0]
        name = plant.joint_names[i] if i < len(plant.joint_names) else str(i)
        warnings.warn(f"joint {name} moved at {abs(v[k, i]):.3g} past its URDF velocity limit "
                      f"{vlim[i]:.3g} at t = {t[k]:.4g} s ({int(over.any(1).sum())} samples "
                      "over a limit); the simulation does not enforce velocity limits",
                      stacklevel=3)


#: the most RK4 steps of the plant per control period
MAX_SUBSTEPS = 10_000
#: the most plant steps (control periods x substeps) one run may take: about an hour at the
#: ~30 000 RK4 steps/s of a small arm here (a 3000 s run at dt = 1e-3 s is 3e6)
MAX_PLANT_STEPS = 10**8
#: the most row-steps (trajectories x control periods) one batch of runs may take (a campaign,
#: a design's verification): 24 times the default campaign on su2020_2dof, hours on two cores
MAX_BATCH_STEPS = 10**10


def _real(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def check_timing(duration: float, dt: float, substeps: int) -> int:
    """Validate the timing and return the number of samples ``N = round(duration/dt) + 1``.

    Raises:
        InvalidArgumentError: ``dt <= 0``, ``duration < dt`` or ``substeps < 1``.
    """
    if not (_real(dt) and np.isfinite(dt) and dt > 0):
        raise InvalidArgumentError(f"dt (control period) must be > 0 s, got {dt!r}")
    if not (_real(duration) and np.isfinite(duration) and duration >= dt):
        raise InvalidArgumentError(f"duration must be >= dt = {dt:g} s, got {duration!r}")
    if not (_real(substeps) and int(substeps) == substeps and 1 <= substeps <= MAX_SUBSTEPS):
        raise InvalidArgumentError(f"substeps must be an integer in [1, {MAX_SUBSTEPS}], got "
                                   f"{substeps!r}")
    check_work(duration, dt, substeps)
    return int(round(duration / dt)) + 1


def check_work(duration: float, dt: float, substeps: int = 1, rows: int = 1,
               cap: float = MAX_PLANT_STEPS, what: str = "the run") -> float:
    """Refuse, before any work, a run whose plant steps ``duration / dt x substeps`` (x
    ``rows`` trajectories) exceed ``cap``; the product is computed in floats (no overflow).

    Returns:
        The number of plant steps.

    Raises:
        InvalidArgumentError: over the cap; the message names the product and the cap.
    """
    steps = float(duration) / float(dt) * float(substeps) * float(rows)
    if not steps <= cap:
        factors = f"duration/dt x substeps = {float(duration):g}/{float(dt):g} x {substeps}"
        if rows != 1:
            factors += f" x {rows} trajectories"
        raise InvalidArgumentError(
            f"{what} would take {factors} = {steps:.3g} {'plant' if rows == 1 else 'trajectory'} "
            f"steps, over the cap of "
            f"{cap:.3g}; use a shorter duration, a larger dt or fewer substeps"
            + (" or trajectories" if rows != 1 else ""))
    return steps


def torque_limits(plant: Robot | Dynamics, tau_max: ArrayLike | None, n: int) -> Array:
    """The saturation limits [N m], ``(n,)``: given, or the URDF's effort limits.

    Raises:
        InvalidArgumentError: a limit that is not > 0.
    """
    if tau_max is None:
        lim = plant.effort_limit if isinstance(plant, Robot) else np.full(n, np.inf)
    else:
        try:
            lim = np.broadcast_to(np.asarray(tau_max, dtype=float), (n,)).copy()
        except (TypeError, ValueError):
            raise InvalidArgumentError(f"tau_max must be a number or {n} numbers [N m], got "
                                       f"{np.asarray(tau_max, dtype=object).tolist()}") from None
    if np.any(np.isnan(lim)) or np.any(lim <= 0):
        raise InvalidArgumentError(f"torque limits must be > 0 (inf for none), got "
                                   f"{lim.tolist()}")
    return lim


def stage_disturbances(disturbance: Disturbance | None, N: int, dt: float,
                       substeps: int) -> Array | None:
    """d(t) at every RK4 stage time ``t_k + j h / 2`` (``h = dt / substeps``), for ``rk4_hold``.

    Args:
        disturbance: d(t), or None.
        N: number of control samples.
        dt: control period [s].
        substeps: RK4 steps per period.

    Returns:
        ``(N - 1, 2 substeps + 1, n)``, row k for the period after sample k; None without d.
    """
    if disturbance is None:
        return None
    h = dt / substeps
    return disturbance(np.arange(N - 1)[:, None] * dt + np.arange(2 * substeps + 1) * h / 2)


def rk4_hold(fwd: Callable[[Array, Array, Array], Array], q: Array, v: Array, tau: Array,
             h: float, substeps: int, d: Array | None = None) -> tuple[Array, Array]:
    r"""Integrate :math:`\ddot q = f(q, \dot q, \tau - d(t))` over one held period by RK4.

    The generic path (realism, callable forward dynamics). The lean paths of :func:`simulate`
    and :func:`~fixedtime_robot.sim.batch.simulate_batch` do the same sums in :func:`rk4_stage`
    between their ABA calls (same order, same bits).

    Args:
        fwd: forward dynamics ``(q, v, tau) -> a`` (single or batched shapes).
        q: positions ``(n,)`` or ``(B, n)``.
        v: velocities, same shape.
        tau: the held torque, same shape (or broadcastable).
        h: RK4 step [s] (the period over ``substeps``).
        substeps: RK4 steps in the period.
        d: disturbance at the stage times ``t_k + j h / 2``, ``(2 substeps + 1, n)`` (a row of
            :func:`stage_disturbances`), or None.

    Returns:
        ``(q, v)`` at the end of the period.
    """
    for j in range(substeps):
        if d is None:
            u0 = u1 = u2 = tau
        else:
            u0, u1, u2 = tau - d[2 * j], tau - d[2 * j + 1], tau - d[2 * j + 2]
        a1 = fwd(q, v, u0)
        q2, v2 = q + 0.5 * h * v, v + 0.5 * h * a1
        a2 = fwd(q2, v2, u1)
        q3, v3 = q + 0.5 * h * v2, v + 0.5 * h * a2
        a3 = fwd(q3, v3, u1)
        q4, v4 = q + h * v3, v + h * a3
        a4 = fwd(q4, v4, u2)
        q = q + h / 6.0 * (v + 2 * v2 + 2 * v3 + v4)
        v = v + h / 6.0 * (a1 + 2 * a2 + 2 * a3 + a4)
    return q, v


@kernel
def saturate(tau_cmd: Array, lim: Array, tau: Array) -> bool:
    r"""The saturation :math:`\tau = \operatorname{clip}(\tau^{cmd}, -\tau_{max}, \tau_{max})`
    into ``tau``; False when ``tau_cmd`` is not finite."""
    total = 0.0
    for i in range(tau_cmd.shape[0]):
        x = tau_cmd[i]
        tau[i] = min(max(x, -lim[i]), lim[i])
        total += x
    return math.isfinite(total)


@kernel
def rk4_stage(j: int, h: float, q: Array, v: Array, a: Array, qs: Array, vs: Array, aq: Array,
              av: Array, q_out: Array, v_out: Array) -> bool:
    r"""Stage ``j`` of one RK4 step of :math:`(\dot q, \ddot q = a)`, after the forward dynamics
    at the stage's point gave ``a``: the one copy of RK4's sums.

    Element-wise on 1-D arrays: one arm ``(n,)``, or the flattened rows of a batch. With
    :math:`c = h/2, h/2, h`, stages 0-2 write the next stage's point
    :math:`(q + c\,\dot q_j, \dot q + c\,a_j)` into ``(qs, vs)`` and add stage j's terms to
    the sums ``aq`` :math:`= \dot q_1 + 2\dot q_2 + 2\dot q_3` and ``av`` :math:`= a_1 + 2a_2
    + 2a_3` (in that order, so the bits are those of the textbook formula); stage 3 writes the
    step's end :math:`q + \frac h6(\dot q_1 + 2\dot q_2 + 2\dot q_3 + \dot q_4)` (the same
    for :math:`\dot q`) into ``q_out, v_out`` (which may be ``q, v``) and returns whether it
    is finite.
    """
    n = q.shape[0]
    if j == 0:
        c = 0.5 * h
        for i in range(n):
            aq[i] = v[i]
            av[i] = a[i]
            qs[i] = q[i] + c * v[i]
            vs[i] = v[i] + c * a[i]
        return True
    if j < 3:
        c = 0.5 * h if j == 1 else h
        for i in range(n):
            aq[i] += 2 * vs[i]
            av[i] += 2 * a[i]
            qs[i] = q[i] + c * vs[i]
            vs[i] = v[i] + c * a[i]
        return True
    h6 = h / 6.0
    total = 0.0
    for i in range(n):
        qn = q[i] + h6 * (aq[i] + vs[i])
        vn = v[i] + h6 * (av[i] + a[i])
        q_out[i] = qn
        v_out[i] = vn
        total += qn + vn
    return math.isfinite(total)


@kernel
def rk4_stage_rows(j: int, h: float, q: Array, v: Array, a: Array, qs: Array, vs: Array,
                   aq: Array, av: Array, rq: Array, bound: Array, idx: NDArray[np.int64],
                   ok: NDArray[np.bool_], check: bool) -> None:
    r""":func:`rk4_stage` on C-contiguous ``(B, n)`` rows (one call on the flattened rows), the
    step's end written over ``q, v``.

    At stage 3, ``ok[b]`` says row b is finite and, with ``check``, that
    :math:`\|q_b - r_q\| \le` ``bound[idx[b]]``. Serial: at ~7 ns per row and stage it costs
    less than a parallel region's start (measured, ``docs/performance.md``).
    """
    n = q.shape[1]
    rk4_stage(j, h, q.reshape(-1), v.reshape(-1), a.reshape(-1), qs.reshape(-1),
              vs.reshape(-1), aq.reshape(-1), av.reshape(-1), q.reshape(-1), v.reshape(-1))
    if j == 3:
        for b in range(q.shape[0]):
            e2 = 0.0
            total = 0.0
            for i in range(n):
                e = q[b, i] - rq[i]
                e2 += e * e
                total += q[b, i] + v[b, i]
            ok[b] = math.isfinite(total) and (not check or math.sqrt(e2) <= bound[idx[b]])


def simulate(
    plant: Robot | Dynamics,
    controller: Controller,
    reference: Trajectory,
    *,
    duration: float,
    q0: ArrayLike,
    v0: ArrayLike | None = None,
    dt: float = 1e-3,
    substeps: int = 1,
    tau_max: ArrayLike | None = None,
    disturbance: Disturbance | None = None,
    error_bound: float = np.inf,
    meta: dict[str, Any] | None = None,
    realism: Realism | str | None = None,
    band: float | None = None,
) -> SimulationResult:
    """Run the closed loop.

    Args:
        plant: the true plant; a :class:`Robot` also gives the torque limits.
        controller: the control law (reset before the run).
        reference: desired trajectory.
        duration: final time [s].
        q0: initial positions ``(n,)``.
        v0: initial velocities ``(n,)``, default 0.
        dt: control period [s]; the torque is held between samples.
        substeps: RK4 steps per control period.
        tau_max: torque limits [N m], scalar or ``(n,)``; default the URDF's effort limits
            (inf where none, or when ``plant`` is a bare :class:`Dynamics`).
        disturbance: :math:`d(t)`, default none.
        error_bound: stop when ||e|| exceeds it [rad].
        meta: extra entries for the result's metadata.
        realism: sensing, timing, actuation and unmodelled plant effects
            (:mod:`~fixedtime_robot.sim.realism`): a
            :class:`~fixedtime_robot.sim.realism.Realism` or a
            profile name; None or ``"ideal"`` is the exact loop above.
        band: the error band [rad] the run is judged against (default: ``meta["band"]``, the
            law's ``delta``, else 1e-2; :mod:`~fixedtime_robot.sim.verdict`).

    Returns:
        The :class:`SimulationResult` with its verdict: ``status`` is ``"settled"`` or
        ``"not-settled"`` for a run that reached its final time (into the band to the end or
        not), else ``"diverged"``, ``"error-bound"`` or ``"interrupted"``. With ``realism`` it
        also holds what the law saw (``q_meas``, ``v_meas``); ``tau`` is the applied torque;
        with the implicit friction, ``tau_friction`` the friction torque over each period.

    Raises:
        InvalidArgumentError: bad timing, shapes, or limits.
    """
    dyn = plant if isinstance(plant, Dynamics) else Dynamics(plant.model)
    n = dyn.n
    N = check_timing(duration, dt, substeps)
    check_memory(N, n, 8)
    lim = torque_limits(plant, tau_max, n)
    try:
        q = np.array(q0, dtype=float).reshape(-1)
        v = np.zeros(n) if v0 is None else np.array(v0, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"q0 and v0 must be {n} numbers, got {q0!r} and {v0!r}") \
            from None
    if q.shape != (n,) or v.shape != (n,):
        raise InvalidArgumentError(f"q0 and v0 must have {n} entries, got {q.size} and {v.size}")
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        raise InvalidArgumentError(f"q0 and v0 must be finite, got {q.tolist()} and {v.tolist()}")
    if np.isnan(error_bound) or error_bound <= 0:
        raise InvalidArgumentError(f"error_bound must be > 0 [rad] (inf for none), got "
                                   f"{error_bound}")
    warn_outside_limits(plant, q)
    if reference.n != n:
        raise InvalidArgumentError(f"the reference has {reference.n} joints, the plant has {n}")

    t = np.arange(N) * dt
    ref_all = reference(t)
    h = dt / substeps
    d_all = stage_disturbances(disturbance, N, dt, substeps)
    rec = {k: np.full((N, n), np.nan) for k in ("q", "v", "tau", "tau_cmd", "s")}
    controller.reset()
    controller.set_torque_limits(lim)  # a law that allocates under them (fixed-tsmc-metric)
    fwd = dyn.forward_dynamics
    # ---- realism hook (None: the ideal loop): true plant with payload and friction ----
    rs = start_realism(realism, n, dt, model=dyn.model, tau_max=lim, substeps=substeps, q0=q,
                       v0=v)
    implicit = rs is not None and rs.implicit  # friction resolved after each period's RK4
    if rs is not None:
        dyn, fwd = rs.plant(dyn)
        rec.update({key: np.full((N, n), np.nan) for key in
                    ("q_meas", "v_meas", *(("tau_friction",) if implicit else ()))})
    # ---- end realism hook ----
    Q, V, TAU, TC, SS = (rec[key] for key in ("q", "v", "tau", "tau_cmd", "s"))
    RQ, RV, RA = (np.ascontiguousarray(x, dtype=float) for x in ref_all)
    Q[0], V[0] = q, v
    # the lean RK4: Pinocchio's ABA on its own data, the stage sums in one kernel (also under
    # a realism whose plant's forward dynamics are ABA's: no friction, or the implicit one)
    lean = d_all is None and substeps == 1 and dyn._identity and \
        (rs is None or rs.frictionless_plant)
    if lean:
        model, data, aba = dyn.model, dyn.data, pin.aba
        qs, vs, aq, av = np.empty((4, n))
    check_error = bool(np.isfinite(error_bound))
    status, message, last, k = "completed", "", N - 1, 0
    started = time.perf_counter()
    bar = open_task(f"simulate {controller.name}", total=N, unit="step")
    stride = max(1, N // 200)  # progress: at most 200 updates, one modulo per step
    try:
        for k in range(N):
            if not k % stride:
                bar.update(min(stride, N - k))
            q, v, tau = Q[k], V[k], TAU[k]
            qm, vm = (q, v) if rs is None else rs.sense(k, q, v)  # realism: what the law sees
            controller.torque_into(t[k], qm, vm, RQ[k], RV[k], RA[k], TC[k], SS[k])
            finite = saturate(TC[k], lim, tau)
            if rs is not None:  # realism: delay, DAC, actuator lag, torque noise
                tau[:] = rs.actuate(k, tau.copy())
                rec["q_meas"][k], rec["v_meas"][k] = qm, vm
            if not finite:
                status, last = "diverged", k
                message = f"the controller returned a non-finite torque at t = {t[k]:.4g} s"
                break
            if k == N - 1:
                break
            if lean:
                q1, v1 = Q[k + 1], V[k + 1]
                rk4_stage(0, h, q, v, aba(model, data, q, v, tau), qs, vs, aq, av, q1, v1)
                rk4_stage(1, h, q, v, aba(model, data, qs, vs, tau), qs, vs, aq, av, q1, v1)
                rk4_stage(2, h, q, v, aba(model, data, qs, vs, tau), qs, vs, aq, av, q1, v1)
                finite = rk4_stage(3, h, q, v, aba(model, data, qs, vs, tau), qs, vs, aq, av,
                                   q1, v1)
            else:
                Q[k + 1], V[k + 1] = rk4_hold(fwd, q, v, tau, h, substeps,
                                              None if d_all is None else d_all[k])
                finite = bool(np.isfinite(np.add.reduce(Q[k + 1]) + np.add.reduce(V[k + 1])))
            if implicit and finite:  # realism: the friction over the period (backward Euler)
                Q[k + 1], V[k + 1] = rs.friction_step(q, v, Q[k + 1], V[k + 1])
                rec["tau_friction"][k] = rs.tau_friction
            if not finite:  # a nan or inf anywhere propagates
                status, last = "diverged", k
                message = (f"the state became non-finite between t = {t[k]:.4g} and "
                           f"{t[k + 1]:.4g} s; kept the {k + 1} samples before")
                break
            err = float(np.linalg.norm(Q[k + 1] - RQ[k + 1])) if check_error else 0.0
            if err > error_bound:
                status, last = "error-bound", k
                message = (f"||e|| = {err:.3g} exceeded the error bound {error_bound:g} at "
                           f"t = {t[k + 1]:.4g} s; kept the {k + 1} samples before")
                break
    except KeyboardInterrupt:  # keep what was computed; the caller saves it
        status, last = "interrupted", max(k - 1, 0)
        message = (f"interrupted at t = {t[last]:.4g} s; kept the {last + 1} samples before")
    finally:
        bar.close()
    wall = time.perf_counter() - started
    keep = slice(0, last + 1)
    q_des, v_des, a_des = (x[keep] for x in ref_all)
    _warn_velocity_limits(plant, t[keep], rec["v"][keep])
    info = {
        "controller": controller.name,
        "gains": controller.params,
        "dt": dt,
        "substeps": substeps,
        "duration": duration,
        "tau_max": lim,
        "q0": np.array(q0, dtype=float).reshape(-1),
        "v0": np.zeros(n) if v0 is None else np.asarray(v0, dtype=float).reshape(-1),
        "reference": reference.to_dict(),
        "disturbance": None if disturbance is None else disturbance.to_dict(),
        "diagnostics": controller.diagnostics(),
        "wall_time": wall,
        **({} if rs is None else {"realism": rs.to_dict()}),
        **(meta or {}),
    }
    # the verdict: settled into the band or not, or diverged; why a stated T was not met
    from .verdict import judge

    e = rec["q"][keep] - q_des
    verdict = judge(t[keep], e, tau_cmd=rec["tau_cmd"][keep], tau_max=lim, tau=rec["tau"][keep],
                    q=rec["q"][keep], v=rec["v"][keep], status=status, message=message,
                    meta=info, band=band, controller=controller, model=plant.model)
    if status == "completed":  # it reached its final time: the verdict says how
        status = verdict.kind
        message = f"ran {N} samples to t = {t[-1]:.4g} s; {verdict.line()}"
    return SimulationResult(
        t=t[keep], q=rec["q"][keep], v=rec["v"][keep], q_des=q_des, v_des=v_des, a_des=a_des,
        tau=rec["tau"][keep], tau_cmd=rec["tau_cmd"][keep], e=e,
        s=rec["s"][keep], tau_max=lim, status=status, message=message, meta=info,
        **({} if rs is None else {"q_meas": rec["q_meas"][keep], "v_meas": rec["v_meas"][keep]}),
        verdict=verdict,
        **({"tau_friction": rec["tau_friction"][keep]} if implicit else {}),
    )
