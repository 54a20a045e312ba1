r"""The real-time loop: any registered law through any backend, at the backend's period.

Each cycle :math:`k`, with the robot's time :math:`t_k` (from the backend):

1. wait for the deadline (:class:`~fixedtime_robot.hardware.timing.Pacer`), unless the backend
   is its own clock, and read :math:`(t_k, q_k, \dot q_k)`;
2. the watchdog's state checks (:mod:`~fixedtime_robot.hardware.safety`);
3. the law, :math:`\tau^{cmd}_k = \tau(t_k, q_k, \dot q_k, q_d(t_k), \dot q_d(t_k),
   \ddot q_d(t_k))`, in the convention of the paper's (1) (gravity included);
4. what the robot adds is taken off, :math:`\tau^{req}_k = \tau^{cmd}_k - \hat g(q_k)` when the
   robot adds its own gravity (Franka, UR), else :math:`\tau^{req}_k = \tau^{cmd}_k`;
5. the limiters (rate, then magnitude) give :math:`\tau^{sent}_k`, which is written;
6. the watchdog's command checks (sustained limiting, error bound).

The run ends at its duration (robot time) or when a check trips; either way the safe stop damps
the arm to rest and the backend holds. Ctrl-C (and SIGTERM, SIGHUP and SIGQUIT, which the
command line turns into Ctrl-C, naming the signal) is a safe stop too. Everything is recorded
in the format of
:func:`~fixedtime_robot.sim.simulator.simulate` (:class:`~fixedtime_robot.sim.results.
SimulationResult`: ``tau`` is the applied torque in the law's convention,
:math:`\tau^{sent}_k + \hat g(q_k)` on a robot that adds gravity), so ``play``, ``plot`` and the
metrics work on a robot run; the safe stop is a second result of the same format, and the wall
clock a :class:`~fixedtime_robot.hardware.timing.TimingReport`.
"""

from __future__ import annotations

import dataclasses
import gc
import os
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..controllers.base import Controller
from ..exceptions import InvalidArgumentError
from ..sim.simulator import check_memory
from ..trajectories import Trajectory
from .backend import Backend, BackendError
from .record import RobotRun, recorded_rows, robot_run
from .safety import (
    SafeStop,
    SafetyLimits,
    TorqueLimiter,
    Watchdog,
    bounded_limits,
    check_state,
    joint_labels,
)
from .timing import OVERRUN_TOLERANCE, Pacer, TimingReport

__all__ = ["RobotRun", "LiveStatus", "run_loop", "check_start"]

Array = NDArray[np.float64]

class LiveStatus(NamedTuple):
    """What the live status line shows.

    Attributes:
        t: robot time [s].
        error: :math:`\\|e\\|` [rad].
        headroom: torque headroom, :math:`1 - \\max_i |\\tau^{sent}_i| / \\tau_{max,i}`.
        jitter_ms: the largest :math:`|T_k - dt|` over the last status interval [ms].
        overruns: overruns so far.
    """

    t: float
    error: float
    headroom: float
    jitter_ms: float
    overruns: int

    def line(self) -> str:
        """One line for the terminal."""
        return (f"t {self.t:7.3f} s  ||e|| {self.error:.3e} rad  torque headroom "
                f"{self.headroom:6.1%}  jitter {self.jitter_ms:6.3f} ms  overruns "
                f"{self.overruns}")


class _Shifted(Trajectory):
    """A reference moved to start where the robot is: :math:`q_d(t) + \\Delta`."""

    def __init__(self, base: Trajectory, offset: Array) -> None:
        self.base, self.offset, self.n = base, np.asarray(offset, float), base.n

    def __call__(self, t: Any) -> Any:
        r = self.base(t)
        return r._replace(q=r.q + self.offset)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "shifted", "offset": self.offset.tolist(), "base": self.base.to_dict()}


def check_start(reference: Trajectory, q0: Array, model: pin.Model, limits: SafetyLimits,
                duration: float, *, relative: bool = False) -> Trajectory:
    """The reference to run: it must start where the robot is, or be moved there.

    Args:
        reference: the desired trajectory.
        q0: the robot's positions before the start [rad] ``(n,)``.
        model: the arm (position limits of a moved reference).
        limits: ``start_tolerance``.
        duration: the run's duration [s].
        relative: move the reference by :math:`q(0) - q_d(0)` rather than refuse.

    Returns:
        The reference (moved when ``relative``).

    Raises:
        InvalidArgumentError: the robot is too far from the reference's start, or the moved
            reference leaves the joint limits.
    """
    r0 = np.asarray(reference(0.0).q, dtype=float)
    gap = q0 - r0
    if relative:
        moved = _Shifted(reference, gap)
        lo, hi = bounded_limits(model)
        q = moved(np.linspace(0.0, duration, 1001)).q
        bad = ((q < lo) | (q > hi)).any(axis=0)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise InvalidArgumentError(
                f"the reference moved to start at the robot's pose leaves the limits of "
                f"{joint_labels(model)[i]} ([{lo[i]:.4g}, {hi[i]:.4g}] rad); move the robot "
                f"nearer the reference's start {np.round(r0, 4).tolist()}")
        return moved
    worst = float(np.max(np.abs(gap)))
    if worst > limits.start_tolerance:
        i = int(np.argmax(np.abs(gap)))
        raise InvalidArgumentError(
            f"the robot is {worst:.3g} rad from the reference's start at "
            f"{joint_labels(model)[i]} (more than the start tolerance "
            f"{limits.start_tolerance:g} rad): q = "
            f"{np.round(q0, 4).tolist()}, q_d(0) = {np.round(r0, 4).tolist()}; move the robot "
            "there first, or pass --relative to start the reference where the robot is")
    return reference


def run_loop(backend: Backend, controller: Controller, reference: Trajectory, *,
             nominal: pin.Model, model: pin.Model, duration: float,
             safety: SafetyLimits | None = None, meta: dict[str, Any] | None = None,
             on_status: Callable[[LiveStatus], None] | None = None,
             status_every: float = 0.5, pace: bool = True, priority: int = 0) -> RobotRun:
    """Run the law through a connected backend for ``duration`` seconds of robot time.

    Args:
        backend: a connected backend (:meth:`~fixedtime_robot.hardware.backend.Backend.connect`
            done; it is left connected, in hold).
        controller: the law (reset before the run).
        reference: the desired trajectory (:func:`check_start` it first).
        nominal: the nominal model the law knows (its :math:`\\hat g` is taken off for robots
            that add gravity; the safe stop uses it).
        model: the arm's model (position and velocity limits).
        duration: robot time to run [s].
        safety: the watchdog's thresholds (default :class:`SafetyLimits`).
        meta: entries for the result's metadata (robot, scenario, bounds...).
        on_status: called every ``status_every`` seconds of robot time with a
            :class:`LiveStatus`.
        status_every: the status interval [s].
        pace: pace an unpaced backend to the wall clock (False: as fast as it goes, e.g. in
            tests; the deadline check is then off).
        priority: run the loop under ``SCHED_FIFO`` at this priority (1-99; 0: the ordinary
            scheduler). The garbage collector is off while the loop runs either way.

    Returns:
        The :class:`RobotRun` (its ``exit_code`` is the command line's).

    Raises:
        InvalidArgumentError: a law, reference or duration that does not fit the backend.
        BackendError: the robot refused to enter torque control.
    """
    safety = safety or SafetyLimits()
    n, dt = backend.n, float(backend.period)
    if controller.n != n or reference.n != n:
        raise InvalidArgumentError(f"the {backend.name} backend has {n} joints, the law "
                                   f"{controller.n} and the reference {reference.n}")
    if not (np.isfinite(duration) and duration >= dt):
        raise InvalidArgumentError(f"duration must be >= the period {dt:g} s, got {duration}")
    N = int(round(duration / dt)) + 1
    check_memory(N, n, 12, "the robot run")
    rec = {k: np.full((N, n), np.nan) for k in ("q", "v", "qm", "vm", "tau", "tc", "s", "sent")}
    # the reference on the robot's time grid k dt (evaluated at t itself off the grid)
    grid = np.arange(N) * dt
    RQ, RV, RA = (np.ascontiguousarray(x, dtype=float) for x in reference(grid))
    T, wall, work = np.full(N, np.nan), np.full(N, np.nan), np.full(N, np.nan)
    truth = getattr(backend, "true_state", None)  # a simulator's true state and torque
    applied = getattr(backend, "applied_torque", None)
    stopper = SafeStop(nominal, safety, dt)
    if not (pace or backend.paced):  # as fast as it goes: no deadline
        safety = dataclasses.replace(safety, deadline=float("inf"))
    dog = Watchdog(safety, model, dt)
    tau_max = np.asarray(backend.limits.tau_max, dtype=float) * safety.tau_scale
    controller.set_torque_limits(tau_max)  # a law that allocates keeps inside them, as in sim
    try:
        dtau = np.broadcast_to(np.asarray(backend.limits.dtau_max if safety.dtau_max is None
                                          else safety.dtau_max, dtype=float), (n,))
    except ValueError:
        raise InvalidArgumentError(f"the torque-rate limit must be one value or {n}, got "
                                   f"{safety.dtau_max!r}") from None
    adds_g = backend.adds.gravity
    pacer = Pacer(dt) if pace and not backend.paced else None
    every = max(1, int(round(status_every / dt)))
    load = os.getloadavg()
    req, zero = np.empty(n), np.zeros(n)
    _warm_up(controller, stopper, dog, RQ[0], RV[0], RA[0], req)
    reason, k, pending, t0 = "completed", 0, None, None
    limiter: TorqueLimiter | None = None
    restore = _realtime(priority)
    at_start: KeyboardInterrupt | None = None
    try:
        backend.start()
    except KeyboardInterrupt as exc:  # the signal came while torque control started
        at_start = exc
    except BaseException:
        restore()
        raise
    started = time.perf_counter()
    overruns = 0
    try:
        if at_start is not None:
            raise at_start
        if pacer is not None:
            pacer.start()
        while k < N:
            if pacer is not None and k > 0:
                pacer.wait()
            st = backend.read_state()
            now = time.perf_counter()
            t0 = st.t if t0 is None else t0
            t = st.t - t0
            qm, vm = st.q, st.v
            j = int(round(t / dt))
            if 0 <= j < N and abs(t - grid[j]) <= 1e-9 * dt:
                rq, rv, ra = RQ[j], RV[j], RA[j]
            else:
                rq, rv, ra = (np.ascontiguousarray(x, dtype=float) for x in reference(t))
            if limiter is None:  # the rate limit starts from what holds the arm now
                hold = adds_g or not np.all(np.isfinite(qm))
                limiter = TorqueLimiter(tau_max, dtau, dt,
                                        zero if hold else stopper.gravity(qm))
            q, v = (qm, vm) if truth is None else truth()
            why = dog.state(0.0 if k == 0 else now - wall[k - 1], t, q, v, rq)
            if why is not None:
                reason, pending = why, st
                break
            tc, sent = rec["tc"][k], rec["sent"][k]
            controller.torque_into(t, qm, vm, rq, rv, ra, tc, rec["s"][k])
            g = stopper.gravity(qm) if adds_g else zero
            np.subtract(tc, g, out=req)
            finite = limiter(req, sent)
            why = dog.command(req, limiter, finite)
            if not finite:
                reason, pending = why, st
                break
            backend.write_torque(sent)
            rec["q"][k], rec["v"][k], rec["qm"][k], rec["vm"][k] = q, v, qm, vm
            if applied is None:
                np.add(sent, g, out=rec["tau"][k])
            else:
                rec["tau"][k] = applied()
            T[k], wall[k] = t, now
            work[k] = time.perf_counter() - now
            k += 1
            if why is not None:
                reason = why
                break
            if on_status is not None and k % every == 0:
                status = _status(t, q, rq, sent, tau_max, wall[max(0, k - every - 1):k], dt,
                                 overruns)
                overruns = status.overruns
                on_status(status)
            if t >= duration - 0.5 * dt:
                break
    except KeyboardInterrupt as exc:  # the command line names the signal
        said = exc.args[0] if exc.args else "Ctrl-C"
        reason, dog.detail = "interrupted", f"interrupted ({said})"
        if k == 0:  # before the first command: the state now starts the record and the stop
            limiter, pending = _first_sample(backend, stopper, rec, T, wall, tau_max, dtau, dt,
                                             adds_g, truth, applied)
            k, t0 = (1, pending.t) if pending is not None else (0, t0)
    except BackendError as exc:
        reason, dog.detail = "robot-error", str(exc)
    wall_time = time.perf_counter() - started
    stop = None
    try:
        if reason != "robot-error" and limiter is not None:
            stop = _safe_stop(backend, stopper, limiter, pending, pacer, adds_g, safety,
                              t0 or 0.0)
        elif reason != "robot-error":
            backend.hold()
    finally:
        restore()
    clock = "loop" if pacer is not None else ("robot" if backend.paced else "none")
    timing = TimingReport(dt, np.diff(wall[:k]), work[:k], clock, load)
    rows = recorded_rows(rec, k, reference, T, grid, RQ, RV, RA)
    return robot_run(rows, T, k, reason, dog.detail, controller, reference, backend, safety,
                     timing, stop, meta, duration, wall_time, model=model)


def _first_sample(backend: Backend, stopper: SafeStop, rec: dict[str, Array], T: Array,
                  wall: Array, tau_max: Array, dtau: Array, dt: float, adds_g: bool,
                  truth: Any, applied: Any) -> tuple[TorqueLimiter | None, Any]:
    """A run interrupted before its first command: one state read, recorded as the run's only
    sample with the torque that held the arm (nothing was commanded), and the limiter the safe
    stop starts from; ``(None, None)`` when the robot gives no state (it is held then)."""
    try:
        st = backend.read_state()
    except (BackendError, KeyboardInterrupt):
        return None, None
    qm, vm = np.asarray(st.q, dtype=float), np.asarray(st.v, dtype=float)
    g = stopper.gravity(qm) if np.all(np.isfinite(qm)) else np.zeros(backend.n)
    hold = np.zeros(backend.n) if adds_g else g  # what the loop's limiter starts from
    q, v = (qm, vm) if truth is None else truth()
    rec["q"][0], rec["v"][0], rec["qm"][0], rec["vm"][0] = q, v, qm, vm
    rec["tc"][0] = rec["sent"][0] = hold
    rec["tau"][0] = (hold + g if adds_g else hold) if applied is None else applied()
    rec["s"][0] = 0.0
    T[0], wall[0] = 0.0, time.perf_counter()
    return TorqueLimiter(tau_max, dtau, dt, hold), st


def _realtime(priority: int) -> Callable[[], None]:
    """Turn the garbage collector off and, with ``priority``, switch to ``SCHED_FIFO``; return
    what undoes both.

    Raises:
        InvalidArgumentError: the priority is out of range or not permitted here.
    """
    if isinstance(priority, bool) or int(priority) != priority or not 0 <= priority <= 99:
        raise InvalidArgumentError(f"the real-time priority must be an integer in 0..99, got "
                                   f"{priority!r}")
    old = None
    if priority:
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        except (OSError, AttributeError) as exc:
            raise InvalidArgumentError(
                f"cannot run the loop under SCHED_FIFO at priority {priority} ({exc}); run as "
                "root or with CAP_SYS_NICE, or drop --rt-priority") from None
    was_on = gc.isenabled()
    gc.disable()

    def restore() -> None:
        if was_on:
            gc.enable()
        if old is not None:
            os.sched_setscheduler(0, old[0], old[1])

    return restore


def _warm_up(controller: Controller, stopper: SafeStop, dog: Watchdog, rq: Array, rv: Array,
             ra: Array, out: Array) -> None:
    """Compile (or load) every kernel of the cycle and run the law once at the reference's
    start, before torque control: a robot's first cycle must not wait for numba (~50 ms)."""
    s = np.empty_like(out)
    controller.torque_into(0.0, rq.copy(), rv.copy(), rq, rv, ra, out, s)
    TorqueLimiter(np.ones_like(out), np.ones_like(out), 1.0, np.zeros_like(out))(out, s)
    check_state(rq, rv, rq, dog.lo, dog.hi, dog.v_max, dog.e_max)
    stopper.torque(rq, rv)
    stopper.q_rest = None
    controller.reset()


def _status(t: float, q: Array, rq: Array, sent: Array, tau_max: Array, window: Array,
            dt: float, overruns: int) -> LiveStatus:
    """The status line of the last interval (``window``: its wall times, one before it)."""
    head = 1.0 - float(np.max(np.abs(sent) / tau_max))
    p = np.diff(window)
    jitter = float(np.max(np.abs(p - dt))) * 1e3 if p.size else 0.0
    over = overruns + int(np.count_nonzero(p > (1 + OVERRUN_TOLERANCE) * dt))
    return LiveStatus(t, float(np.linalg.norm(q - rq)), head, jitter, over)


#: the damping phase of the safe stop lasts at most this many time constants ``stop_time``: by
#: then the first-order decay has taken off all but e^-5 (0.7 %) of the velocity, and what is
#: left is the drift the nominal model's gravity error drives (:math:`T\,\Delta g / \hat M`;
#: 0.7 rad/s on ur3_robot at its nominal masses), which only the hold stops
DAMP_TIME_CONSTANTS = 5.0


def _safe_stop(backend: Backend, stopper: SafeStop, limiter: TorqueLimiter, pending: Any,
               pacer: Pacer | None, adds_g: bool, safety: SafetyLimits,
               t0: float) -> dict[str, Any]:
    """Damp to rest through the limiters, then hold (module docstring of ``safety``): the
    damping turns into the hold once slower than ``hold_velocity`` or after
    :data:`DAMP_TIME_CONSTANTS` x ``stop_time``, whichever comes first."""
    rows: list[tuple[float, Array, Array, Array, Array]] = []
    note, ignored = "at rest", 0
    limiter.tau_max = np.asarray(backend.limits.tau_max, dtype=float)  # not the law's scale
    started = None
    clipped = rated = cycles = 0
    while True:
        try:
            st = pending
            if st is None:
                if pacer is not None:
                    pacer.wait()
                st = backend.read_state()
            pending = None
            q, v = np.asarray(st.q, dtype=float), np.asarray(st.v, dtype=float)
            started = st.t if started is None else started
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
                note = "the state was not finite: held at once"
                break
            if stopper.q_rest is None and \
                    st.t - started >= DAMP_TIME_CONSTANTS * safety.stop_time:
                stopper.q_rest = q + safety.stop_time * v  # the drift: hold where it would go
            g = stopper.gravity(q) if adds_g else 0.0
            want = stopper.torque(q, v)
            sent = np.empty(backend.n)
            if not limiter(want - g, sent):
                note = f"the stop torque was not finite at t = {st.t - t0:.4g} s: held at once"
                break
            backend.write_torque(sent)
            cycles += 1
            clipped += limiter.clipped > 0
            rated += limiter.rate_limited > 0
            rows.append((st.t - t0, q, v, sent + g, want))
            if stopper.at_rest(v):
                break
            if st.t - started > safety.stop_timeout:
                note = _not_at_rest(safety, v, clipped / cycles, rated / cycles,
                                    stopper.q_rest is not None)
                break
        except KeyboardInterrupt:  # the stop is short: finish it
            ignored += 1
            pending = None
        except BackendError as exc:
            note = f"the robot stopped itself during the safe stop: {exc}"
            break
    for _ in range(3):  # the hold must happen: a Ctrl-C here does not skip it
        try:
            backend.hold()
            break
        except KeyboardInterrupt:
            ignored += 1
        except BackendError as exc:
            note += f"; hold failed: {exc}"
            break
    return {"rows": rows, "note": note, "q_rest": stopper.q_rest,
            "ignored_interrupts": ignored}


def _not_at_rest(safety: SafetyLimits, v: Array, clipped: float, rated: float,
                 holding: bool) -> str:
    """The stop line of a safe stop that did not reach rest by ``stop_timeout``: which joint
    still moves, and why (the torque or rate limits, or a model the hold cannot absorb)."""
    i = int(np.argmax(np.abs(v)))
    if clipped >= 0.2:
        why = (f"the stop torque was at the robot's torque limits {clipped:.0%} of the time: "
               "the arm needs more torque to stop than the robot gives")
    elif rated >= 0.2:
        why = (f"the torque-rate limit held the stop torque back {rated:.0%} of the time "
               "(--torque-rate)")
    elif not holding:
        why = (f"it stayed faster than the hold velocity {safety.hold_velocity:g} rad/s "
               "(a stop_timeout shorter than the damping)")
    else:
        why = ("the nominal model differs from the arm more than the hold (time constant "
               f"{safety.stop_time:g} s) absorbs")
    return (f"not at rest after {safety.stop_timeout:g} s: joint {i + 1} still at "
            f"{abs(float(v[i])):.3g} rad/s, because {why}; the backend holds it now")
