"""From a controller file to a robot run: build the law, make the backend, check the start,
run the loop, hold (:func:`run_robot`), or only connect and read (:func:`dry_run`).

>>> from fixedtime_robot.hardware import run_robot
>>> spec = RunSpec("panda", controller_file="controller.json")       # doctest: +SKIP
>>> rr = run_robot(spec, "sim", duration=10.0)                        # doctest: +SKIP
>>> rr.result.metrics.rms_after, rr.timing.to_dict()["period_ms"]     # doctest: +SKIP
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InfeasibleReferenceError, InvalidArgumentError
from ..sim.build import Run, build_run
from ..sim.spec import RunSpec
from .backend import Backend
from .loop import LiveStatus, RobotRun, check_start, run_loop
from .registry import make_backend
from .safety import SafetyLimits

__all__ = ["run_robot", "dry_run", "DryRun", "prepare"]

Array = NDArray[np.float64]


@dataclass
class DryRun:
    """What a dry run read, with nothing commanded.

    Attributes:
        backend: the backend's description.
        t: the robot's times [s] ``(N,)``.
        q: positions ``(N, n)``.
        v: velocities ``(N, n)``.
        q_des0: where the reference starts ``(n,)``.
        start_ok: the robot is within the start tolerance of it (or ``relative``).
        message: one line on the start check.
    """

    backend: dict[str, Any]
    t: Array
    q: Array
    v: Array
    q_des0: Array
    start_ok: bool
    message: str


def prepare(spec: RunSpec, backend: str, *, host: str | None = None,
            **options: Any) -> tuple[Run, Backend]:
    """The run a controller file builds and its (unconnected) backend.

    Raises:
        InvalidArgumentError: no controller file, or a backend that does not fit it.
    """
    if spec.controller_file is None:
        raise InvalidArgumentError("a robot run needs --controller-file (written by "
                                   "`fixedtime-robot design`): the law, gains, bounds and "
                                   "nominal model, fixed before the robot moves")
    run = build_run(spec.replace(dt=spec.controller_file.dt))
    return run, make_backend(backend, run, host=host, **options)


def dry_run(spec: RunSpec, backend: str, *, host: str | None = None, reads: int = 20,
            relative: bool = False, safety: SafetyLimits | None = None,
            **options: Any) -> DryRun:
    """Connect and read the state ``reads`` times; command nothing.

    Args:
        spec: the run (a controller file is required).
        backend: registry name.
        host: the robot's address.
        reads: how many states to read.
        relative: the start check as a ``relative`` run would do it.
        safety: ``start_tolerance``.
        **options: the backend's own options.

    Returns:
        The :class:`DryRun`.
    """
    safety = safety or SafetyLimits()
    run, be = prepare(spec, backend, host=host, **options)
    be.connect()
    try:
        states = []
        for _ in range(reads):
            states.append(be.read_state())
            time.sleep(be.period)
    finally:
        be.close()
    t = np.array([s.t for s in states])
    q, v = np.array([s.q for s in states]), np.array([s.v for s in states])
    r0 = np.asarray(run.reference(0.0).q, float)
    try:
        check_start(run.reference, q[-1], run.robot.model, safety,
                    spec.duration or run.duration, relative=relative)
        ok, msg = True, "the robot may start here"
    except InvalidArgumentError as exc:
        ok, msg = False, str(exc)
    return DryRun(be.describe(), t, q, v, r0, ok, msg)


def check_feasible(run: Run, be: Backend, safety: SafetyLimits, duration: float,
                   realism: Any = None) -> None:
    """Refuse, before the backend connects, a reference the robot cannot follow, against the
    limits the run loop will apply: the torque (the backend's limits x ``tau_scale``) on the
    controller file's nominal model with the profile's friction and payload, the velocity
    (``velocity_scale`` x the URDF's), the position limits less ``joint_margin`` and the torque
    rate (``dtau_max``, else the backend's: a Franka's 1000 N m/s), over ``duration`` [s]
    (:func:`~fixedtime_robot.sim.feasibility.check_run`). With ``relative`` the reference is
    checked where it is given (the shift to the robot's pose comes later).

    Raises:
        InfeasibleReferenceError: in one line naming the joint, the time and needed/limit.
    """
    from ..sim.feasibility import check_run

    n = run.robot.n
    rate = np.broadcast_to(np.asarray(be.limits.dtau_max if safety.dtau_max is None
                                      else safety.dtau_max, dtype=float), (n,))
    vlim = np.asarray(run.robot.model.velocityLimit, dtype=float) * safety.velocity_scale
    f = check_run(run, torque_rate=rate if np.isfinite(rate).any() else None,
                  joint_margin=safety.joint_margin, realism=realism, velocity_limit=vlim,
                  duration=duration,
                  tau_max=np.asarray(be.limits.tau_max, dtype=float) * safety.tau_scale)
    if not f.ok:
        raise InfeasibleReferenceError(f"{f.line()}; refusing to run it on {be.name}")


def run_robot(spec: RunSpec, backend: str = "sim", *, host: str | None = None,
              duration: float | None = None, safety: SafetyLimits | None = None,
              relative: bool = False, on_status: Callable[[LiveStatus], None] | None = None,
              status_every: float = 0.5, pace: bool = True, priority: int = 0,
              feasible: bool = False, **options: Any) -> RobotRun:
    """Run a controller file's law on a backend, then hold.

    Args:
        spec: the run: the arm and its controller file (required), optionally a reference.
        backend: registry name (``sim``, ``mujoco``, ``franka``, ``ur`` or one's own).
        host: the robot's address.
        duration: robot time [s] (default the spec's, else the scenario's).
        safety: the watchdog's thresholds.
        relative: start the reference where the robot is.
        on_status: the live status callback.
        status_every: its interval [s].
        pace: pace unpaced backends to the wall clock.
        priority: ``SCHED_FIFO`` priority of the loop (0: the ordinary scheduler).
        feasible: refuse, before connecting, a reference the robot cannot follow
            (:func:`check_feasible`; the command line does); False leaves it to the watchdog.
        **options: the backend's own options (``realism`` for ``sim``, ``realtime`` for
            ``franka``, ``interfaces`` for ``ur``).

    Returns:
        The :class:`~fixedtime_robot.hardware.loop.RobotRun`.

    Raises:
        FixedTimeRobotError: bad input (before anything moves), a missing extra, or a robot
            that cannot be reached.
    """
    safety = safety or SafetyLimits()
    run, be = prepare(spec, backend, host=host, **options)
    duration = float(duration or spec.duration or run.duration)
    if feasible:
        check_feasible(run, be, safety, duration, options.get("realism"))
    be.connect()
    try:
        first = be.read_state()
        reference = check_start(run.reference, np.asarray(first.q, float), run.robot.model,
                                safety, duration, relative=relative)
        meta = {**run.meta, "relative": relative}
        c = run.controller
        if hasattr(c, "convergence_time"):
            meta["theorem1"] = c.convergence_time()._asdict()
        return run_loop(be, c, reference, nominal=run.nominal, model=run.robot.model,
                        duration=duration, safety=safety, meta=meta, on_status=on_status,
                        status_every=status_every, pace=pace, priority=priority)
    finally:
        be.close()
