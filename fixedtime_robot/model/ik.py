r"""Inverse kinematics: task waypoints turned into a feasible joint reference.

:func:`to_joint_reference` turns :class:`~fixedtime_robot.model.taskspace.TaskWaypoints` into a
:class:`~fixedtime_robot.model.taskspace.TaskReference` that every law and command uses as it
uses :class:`~fixedtime_robot.trajectories.Waypoints`:

1. **IK at each waypoint** on its own (seeded multi-start), so that an unreachable one is named.
2. **IK along the blended path** every ``dt`` and exactly at each :math:`t_k`, from a predictor
   that carries only the task-space part of the last step (:math:`VV^\top\Delta q`, ``V`` the
   row space of ``J``: no null-space drift), polished to :math:`\lVert e\rVert < 10^{-10}`:

   - **pink** (the ``[ik]`` extra: pin-pink with daqp): a QP with a FrameTask, a posture task
     and the configuration and velocity limits;
   - **CLIK** (no extra, Pinocchio only): damped least squares
     :math:`\Delta q = J^\top(JJ^\top + \lambda^2 I)^{-1} e` with :math:`\lambda^2 = 10^{-8}`,
     joints that would cross a limit dropped from the step, at most 0.5 rad per step.
3. **Fit** the quintic spline through the samples (C⁴, so :math:`\ddot q_d` is continuous) and
   **check** it (:func:`check_reference`): the poses to 0.1 mm and 0.1°, the joint limits, the
   URDF's velocity limits, and the smallest singular value of the frame Jacobian.

What fails is refused in one line naming the waypoint (index and time), never approximated.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidArgumentError
from .dynamics import Dynamics
from .robots import Robot, tool_frame
from .taskspace import (
    InfeasibleTimingError,
    SingularPathError,
    TaskReference,
    TaskWaypoints,
    UnreachablePoseError,
    describe_time,
)

__all__ = ["to_joint_reference", "check_reference", "joint_reference", "resolve_solver",
           "SOLVERS", "POSE_TOLERANCE"]

Array = NDArray[np.float64]
SOLVERS = ("auto", "pink", "clik")
#: what the reference must meet at every waypoint: position [m], orientation [rad]
POSE_TOLERANCE = (1e-4, math.radians(0.1))
_TOL = 1e-10  # IK convergence on ||e|| [m or rad]
_INSET = 1e-4  # the IK keeps this far inside the joint limits [rad or m]


class _Kinematics:
    """Forward kinematics, task error, Jacobian and one IK step, for one frame."""

    def __init__(self, robot: Robot, frame: str, full: bool, solver: str,
                 posture: Array | None = None) -> None:
        dyn = Dynamics(robot.model)  # a copy: pink stores attributes on its model
        self.model, self.data, self.cfg = dyn.model, dyn.data, dyn.configuration
        if not self.model.existFrame(frame):
            raise InvalidArgumentError(f"{robot.name} has no frame {frame!r}; e.g. "
                                       f"{[f.name for f in self.model.frames][-3:]}")
        self.fid, self.name = self.model.getFrameId(frame), frame
        self.full, self.solver = full, solver  # orientation too; "pink" or "clik"
        m, (lo, hi), js = self.model, robot.position_limits, self.model.joints[1:]
        a, b = (np.array([x[j.idx_q] for j in js]) for x in (m.lowerPositionLimit,
                                                              m.upperPositionLimit))
        bounded = np.array([j.nq == j.nv for j in js]) & np.isfinite(a + b) & (b > a)
        self.lower, self.upper = np.where(bounded, lo, -np.inf), np.where(bounded, hi, np.inf)
        inset = np.minimum(_INSET, 0.25 * (hi - lo))  # the spline between samples stays inside
        self.lo, self.hi = self.lower + inset, self.upper - inset  # what the IK keeps to
        self.vmax = np.where(m.velocityLimit > 0, m.velocityLimit, np.inf)  # [rad/s] or [m/s]
        self.posture = (np.where(bounded, 0.5 * (lo + hi), 0.0) if posture is None
                        else np.clip(posture, self.lo, self.hi))
        if solver == "pink":
            import pink

            self._pink = pink
            self.config = pink.Configuration(m, self.data, self.cfg(self.posture),
                                             copy_data=False)
            self.task = pink.FrameTask(frame, position_cost=1.0,
                                       orientation_cost=1.0 if full else 0.0)
            self.posture_task = pink.PostureTask(cost=1e-3)
            self.posture_task.set_target(self.cfg(self.posture))
            self.limits = [pink.limits.ConfigurationLimit(m), pink.limits.VelocityLimit(m)]

    def pose(self, q: Array) -> pin.SE3:
        """The frame's pose in the world at ``q`` ``(n,)``."""
        pin.framesForwardKinematics(self.model, self.data, self.cfg(q))
        return self.data.oMf[self.fid].copy()

    def error(self, q: Array, target: pin.SE3) -> Array:
        """``log6`` in the frame ``(6,)``, or the world position error ``(3,)`` [m, rad]."""
        T = self.pose(q)
        return (pin.log6(T.actInv(target)).vector if self.full
                else target.translation - T.translation)

    def svd(self, q: Array) -> tuple[float, Array]:
        """Smallest singular value of the world-aligned task Jacobian, its row space ``(n, r)``."""
        J = pin.computeFrameJacobian(self.model, self.data, self.cfg(q), self.fid,
                                     pin.LOCAL_WORLD_ALIGNED)
        _, sv, Vt = np.linalg.svd(J if self.full else J[:3], full_matrices=False)
        return float(sv[-1]), Vt.T

    def step(self, q: Array, target: pin.SE3, h: float, posture: bool) -> Array:
        """One IK step from ``q`` ``(n,)``; ``h`` [s] is pink's step for its velocity limit."""
        if self.solver == "pink":
            self.config.update(self.cfg(q))
            self.task.set_target(target)
            try:
                v = self._pink.solve_ik(self.config, [self.task, self.posture_task][:1 + posture],
                                        h, "daqp", damping=1e-12, limits=self.limits,
                                        safety_break=False)
            except self._pink.PinkError:  # an infeasible QP: no progress from here
                return q
            return np.clip(q + v * h, self.lo, self.hi)
        e = self.error(q, target)
        J = pin.computeFrameJacobian(self.model, self.data, self.cfg(q), self.fid,
                                     pin.LOCAL if self.full else pin.LOCAL_WORLD_ALIGNED)
        J, free = (J if self.full else J[:3]), np.ones(q.size, bool)
        for _ in range(3):  # clamping: drop the joints the step pushes through a limit
            Jf = J * free
            dq = Jf.T @ np.linalg.solve(Jf @ Jf.T + 1e-8 * np.eye(e.size), e)
            dq *= min(1.0, 0.5 / (np.abs(dq).max() + 1e-300))  # at most 0.5 rad per step
            if posture:  # null-space pull toward the posture
                dq += 0.5 * (np.eye(q.size) - np.linalg.pinv(Jf) @ Jf) @ (self.posture - q) * free
            hit = free & ((q + dq < self.lo) | (q + dq > self.hi))
            if not hit.any():
                break
            free &= ~hit
        return np.clip(q + dq, self.lo, self.hi)

    def solve(self, q: Array, target: pin.SE3, h: float, posture: int,
              polish: int) -> tuple[Array, float]:
        """``posture`` steps with the posture task, then task steps until ``||e|| < 1e-10``."""
        for _ in range(posture):
            q = self.step(q, target, h, True)
        for _ in range(polish):
            if np.linalg.norm(self.error(q, target)) < _TOL:
                break
            q = self.step(q, target, h, False)
        return q, float(np.linalg.norm(self.error(q, target)))


def resolve_solver(solver: str) -> str:
    """``"pink"`` if asked for or installed (with daqp), else ``"clik"``; ``"auto"`` without
    the ``[ik]`` extra says so in one line (a warning).

    Raises:
        InvalidArgumentError: an unknown solver, or ``"pink"`` without pin-pink and daqp.
    """
    if solver not in SOLVERS:
        raise InvalidArgumentError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
    if solver == "clik":
        return solver
    try:  # pink needs a QP solver too: daqp
        import pink  # noqa: F401
        import qpsolvers

        have = "daqp" in qpsolvers.available_solvers
    except ImportError:
        have = False
    if solver == "pink" and not have:
        raise InvalidArgumentError("solver='pink' needs pin-pink and daqp (pip install "
                                   "'fixedtime-robot[ik]'); or use solver='clik'")
    if not have:
        warnings.warn("pin-pink/daqp not installed (the [ik] extra): task-space IK uses the "
                      "damped least-squares CLIK fallback (limits clamped, velocity limits "
                      "checked after)", stacklevel=3)
    return "pink" if have else "clik"


def to_joint_reference(robot: Robot, waypoints: TaskWaypoints, *, solver: str = "auto",
                       q_init: ArrayLike | None = None, dt: float = 1e-2,
                       retime: bool = False, min_singular_value: float = 0.01,
                       starts: int = 20, seed: int = 0) -> TaskReference:
    r"""Turn task waypoints into a C² joint reference within the joint and velocity limits.

    Args:
        robot: the arm.
        waypoints: the poses; their ``frame`` (default the tool frame) must exist.
        solver: ``"pink"``, ``"clik"``, or ``"auto"`` (pink if installed, else CLIK, warned).
        q_init: preferred posture and first IK seed [rad] ``(n,)`` (default: mid-range); it
            picks the IK branch.
        dt: IK sample period [s], in (0, shortest segment / 4] (default 10 ms: the spline
            between the samples stays on the path to about 1e-6 mm).
        retime: stretch the times (with a warning) instead of refusing too fast a timing.
        min_singular_value: floor on the smallest singular value of the world-aligned task
            Jacobian along the path [m/rad; 1 for the angular rows].
        starts: seeded IK starts per waypoint before calling it unreachable, >= 1.
        seed: the seed of those starts.

    Returns:
        A :class:`~fixedtime_robot.model.taskspace.TaskReference` meeting every pose to 0.1 mm
        and 0.1° (its ``report``: how well, :func:`check_reference`).

    Raises:
        UnreachablePoseError: a waypoint, or a stretch of path, out of reach within the limits.
        SingularPathError: the path comes within ``min_singular_value`` of a singularity.
        InfeasibleTimingError: a joint would pass its velocity limit (and ``retime`` is off).
        InvalidArgumentError: an unknown frame or solver, a bad ``dt``, ``q_init``, ``starts``.
    """
    wp = waypoints
    if not isinstance(wp, TaskWaypoints):
        raise InvalidArgumentError(f"waypoints must be TaskWaypoints, got {type(wp).__name__}")
    quarter = float(np.diff(wp.times).min()) / 4
    if not (np.isfinite(dt) and 0 < dt <= quarter and min_singular_value >= 0 and starts >= 1):
        raise InvalidArgumentError(
            f"need 0 < dt <= {quarter:g} s (a quarter of the shortest segment), "
            f"min_singular_value >= 0, starts >= 1; got {dt}, {min_singular_value}, {starts}")
    posture = None if q_init is None else np.array(q_init, dtype=float).reshape(-1)
    if posture is not None and (posture.shape != (robot.n,) or not np.isfinite(posture).all()):
        raise InvalidArgumentError(f"q_init must be {robot.n} finite joint positions, got "
                                   f"{np.asarray(q_init).tolist()}")
    name = resolve_solver(solver)
    wp = wp.with_frame(wp.frame or str(robot.model.frames[tool_frame(robot.model)].name))
    kin = _Kinematics(robot, str(wp.frame), wp.orientations is not None, name, posture)
    for attempt in range(4):
        ref = _solve_path(robot, kin, wp, dt, min_singular_value, int(starts), seed)
        rep = check_reference(robot, ref, wp)
        if rep["velocity_ratio"] <= 1.0:
            break
        at = describe_time(wp.times, rep["velocity_time"])
        msg = (f"joint {rep['velocity_joint']} would move at {rep['velocity_peak']:.3g} rad/s, "
               f"past its URDF limit {rep['velocity_limit']:.3g}, at {at}")
        if not retime or attempt == 3:
            raise InfeasibleTimingError(f"{msg}; stretch the times by at least "
                                        f"{rep['velocity_ratio']:.3g}x (or retime=True, "
                                        "--retime)")
        stretch = 1.02 * rep["velocity_ratio"]
        wp = wp.retimed(wp.times[0] + stretch * (wp.times - wp.times[0]))
        warnings.warn(f"{msg}: times stretched by {stretch:.3g}x to "
                      f"{np.round(wp.times, 4).tolist()} s", stacklevel=2)
    if rep["position_error_max"] > POSE_TOLERANCE[0] or \
            rep["angle_error_max"] > POSE_TOLERANCE[1]:
        raise UnreachablePoseError(
            f"{name} IK misses {describe_time(wp.times, wp.times[rep['worst_waypoint']])} by "
            f"{1e3 * rep['position_error_max']:.3g} mm / {math.degrees(rep['angle_error_max']):.3g}"
            " deg, more than 0.1 mm / 0.1 deg")
    if rep["limit_margin"] < 0:  # the spline between samples (the samples are inside)
        raise UnreachablePoseError(f"the reference leaves the joint limits by "
                                   f"{-rep['limit_margin']:.3g} at "
                                   f"{describe_time(wp.times, rep['limit_time'])}")
    ref.report = rep
    return ref


def _solve_path(robot: Robot, kin: _Kinematics, wp: TaskWaypoints, dt: float,
                min_sv: float, starts: int, seed: int) -> TaskReference:
    """IK at every waypoint (seeded multi-start), then along the densely sampled path."""
    times, rng = wp.times, np.random.default_rng(seed)
    (pos, rot), q_start = wp.sample(times), kin.posture
    lo, hi = np.maximum(kin.lo, -np.pi), np.minimum(kin.hi, np.pi)
    for k in range(times.size):  # each waypoint on its own, so the unreachable one is named
        target = pin.SE3(np.eye(3) if rot is None else rot[k], pos[k])
        best = (np.inf, kin.posture)
        for s in range(starts):
            q, err = kin.solve(kin.posture if s == 0 else rng.uniform(lo, hi), target, 1.0,
                               posture=40 if s == 0 else 10, polish=60)
            best = min(best, (err, q), key=lambda b: b[0])
            if err < 1e-8:
                break
        if best[0] >= 1e-8:
            miss = kin.pose(best[1]).actInv(target)
            angle = f" / {math.degrees(np.linalg.norm(pin.log3(miss.rotation))):.3g} deg"
            raise UnreachablePoseError(
                f"{describe_time(times, times[k])} is unreachable for {robot.name}'s {kin.name} "
                f"within the joint limits: IK gets within "
                f"{1e3 * np.linalg.norm(miss.translation):.4g} mm{angle if kin.full else ''} at "
                f"best ({starts} seeded starts)")
        q_start = best[1] if k == 0 else q_start
    grid = np.unique(np.concatenate([np.linspace(a, b, int(np.ceil((b - a) / dt - 1e-9)) + 1)
                                     for a, b in zip(times[:-1], times[1:])]))
    (pos, rot), Q = wp.sample(grid), np.empty((grid.size, robot.n))
    Q[0] = q_start
    for j in range(1, grid.size + 1):
        sv, V = kin.svd(Q[j - 1])
        if sv < min_sv:
            raise SingularPathError(
                f"the path passes a singularity at {describe_time(times, grid[j - 1])}: "
                f"{kin.name}'s Jacobian has smallest singular value {sv:.3g} < "
                f"min_singular_value {min_sv:g}")
        if j == grid.size:
            break
        target = pin.SE3(kin.pose(Q[j - 1]).rotation if rot is None else rot[j], pos[j])
        # predictor: the last step's task-space part only, so no null-space drift
        guess = Q[0] if j < 2 else np.clip(Q[j - 1] + V @ (V.T @ (Q[j - 1] - Q[j - 2])),
                                           kin.lo, kin.hi)
        Q[j], err = kin.solve(guess, target, grid[j] - grid[j - 1], posture=0, polish=20)
        if err > 1e-6:  # lost the path: out of reach, or trapped at a joint limit
            stuck = np.flatnonzero(np.minimum(Q[j - 1] - kin.lo, kin.hi - Q[j - 1]) < 1e-3)
            raise UnreachablePoseError(
                f"the path leaves {kin.name}'s reach within the limits at "
                f"{describe_time(times, grid[j])}: IK misses by {err:.3g} (m, rad); at a limit "
                f"just before: {[robot.joint_names[i] for i in stuck] or 'no joint'}")
    return TaskReference(grid, Q, task=wp, solver=kin.solver, names=robot.joint_names)


def check_reference(robot: Robot, ref: Any, waypoints: TaskWaypoints) -> dict[str, Any]:
    r"""Measure a joint reference against task waypoints, at its knots and their midpoints.

    Args:
        robot: the arm.
        ref: the joint reference (a :class:`~fixedtime_robot.trajectories.Waypoints`); its
            knots ``ref.times`` are the samples checked.
        waypoints: the poses (``frame`` ``None``: the tool frame).

    Returns:
        At the :math:`t_k`: ``position_error_max`` [m], ``angle_error_max`` [rad]
        (:math:`\lVert\log(R^\top R_k)\rVert`), ``worst_waypoint``. Along the samples:
        ``limit_margin`` [rad] (< 0: outside) at ``limit_time`` [s], ``velocity_ratio``
        :math:`\max_i |\dot q_i| / \dot q_{i,\max}` (URDF limits) with ``velocity_joint``,
        ``velocity_peak``, ``velocity_limit``, ``velocity_time``; ``acceleration_peak``
        :math:`\max |\ddot q_d|`; ``samples``.
    """
    frame = waypoints.frame or str(robot.model.frames[tool_frame(robot.model)].name)
    kin = _Kinematics(robot, frame, waypoints.orientations is not None, "clik")
    rots = waypoints.rotations()
    Ts = [kin.pose(ref(float(t)).q) for t in waypoints.times]
    pe = [float(np.linalg.norm(T.translation - p)) for T, p in zip(Ts, waypoints.positions)]
    ae = [0.0 if rots is None else float(np.linalg.norm(pin.log3(T.rotation.T @ rots[k])))
          for k, T in enumerate(Ts)]
    t = np.sort(np.concatenate([ref.times, 0.5 * (ref.times[1:] + ref.times[:-1])]))
    r = ref(t)  # at the knots and their midpoints
    margin = np.minimum(r.q - kin.lower, kin.upper - r.q)
    ratio = np.abs(r.v) / kin.vmax
    jv, iv = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    jm = np.unravel_index(int(np.argmin(margin)), margin.shape)
    worst = int(np.argmax(np.array(pe) / POSE_TOLERANCE[0] + np.array(ae) / POSE_TOLERANCE[1]))
    return {"position_error_max": max(pe), "angle_error_max": max(ae), "worst_waypoint": worst,
            "limit_margin": float(margin[jm]), "limit_time": float(t[jm[0]]),
            "velocity_ratio": float(ratio[jv, iv]), "velocity_joint": robot.joint_names[iv],
            "velocity_peak": float(abs(r.v[jv, iv])), "velocity_limit": float(kin.vmax[iv]),
            "velocity_time": float(t[jv]), "acceleration_peak": float(np.abs(r.a).max()),
            "samples": int(ref.times.size)}


_SOLVED: dict[tuple[Any, ...], TaskReference] = {}  # joint_reference's memo, 8 entries


def _kinematics_key(model: pin.Model) -> tuple[Any, ...]:
    """What the IK depends on: the frames' placements at two seeded configurations (axes,
    offsets), the names and the position and velocity limits."""
    dyn = Dynamics(model)
    poses = []
    for q in (np.zeros(dyn.n), np.random.default_rng(0).uniform(-1, 1, dyn.n)):
        pin.framesForwardKinematics(dyn.model, dyn.data, dyn.configuration(q))
        poses += [f.homogeneous for f in dyn.data.oMf]
    return (tuple(f.name for f in model.frames), np.array(poses).tobytes(),
            *(np.asarray(x).tobytes() for x in (model.lowerPositionLimit,
                                                model.upperPositionLimit, model.velocityLimit)))


def joint_reference(robot: Robot, waypoints: TaskWaypoints, *,
                    q_init: ArrayLike | None = None, retime: bool = False) -> TaskReference:
    """:func:`to_joint_reference` with its defaults, solved once per arm, poses and ``q_init``
    in this process: the runs one command builds (``compare``'s laws, a campaign's cells)
    share it.

    Args:
        robot: the arm.
        waypoints: the poses.
        q_init: preferred posture [rad] ``(n,)`` (default: mid-range).
        retime: stretch too fast a timing instead of refusing it.

    Returns:
        The :class:`~fixedtime_robot.model.taskspace.TaskReference` (the same object for the
        same input).

    Raises:
        FixedTimeRobotError: what :func:`to_joint_reference` refuses.
    """
    w = waypoints
    key = (_kinematics_key(robot.model), w.frame, w.times.tobytes(), w.positions.tobytes(),
           None if w.orientations is None else (w.orientations.shape, w.orientations.tobytes()),
           None if q_init is None else np.asarray(q_init, float).tobytes(), bool(retime))
    if key not in _SOLVED:
        ref = to_joint_reference(robot, w, q_init=q_init, retime=retime)
        if len(_SOLVED) >= 8:
            _SOLVED.pop(next(iter(_SOLVED)))
        _SOLVED[key] = ref
    return _SOLVED[key]
