"""A user's reference for a run: a trajectory, a CSV of joint waypoints or of poses, read in the
arm's joint order (:func:`user_reference`), and checked inside the joint limits.

A joint CSV's columns are matched by name, never by position: a permutation of the arm's joints
is reordered; a subset drives those joints and holds the others where the scenario starts them
(or at ``q0``), said in one line; a column that names no joint is refused, naming the unknown
and the missing columns. A CSV of Pinocchio's configuration (``nq`` columns, cos/sin pairs for
continuous joints, positions only) is read as such.
"""

from __future__ import annotations

import os
import warnings
from typing import Any

import numpy as np

from ..exceptions import InvalidArgumentError
from ..model.configuration import unwrap_path
from ..model.robots import Robot
from ..trajectories import Trajectory, Waypoints

__all__ = ["user_reference", "check_inside_limits", "match_joint_columns"]


def match_joint_columns(ref: Waypoints, plant: Robot, hold: Any = None,
                        q0: Any = None) -> Waypoints:
    """Waypoints whose columns are named after joints, in the arm's joint order.

    Args:
        ref: the waypoints (their ``names`` name the columns).
        plant: the arm.
        hold: the trajectory (or a function of no argument that makes it) whose start holds
            the joints the columns do not name (default: 0, or the middle of their limits
            when 0 is outside them).
        q0: initial positions ``(n,)`` [rad]; when given, the held joints stay there instead.

    Returns:
        The waypoints with one column per joint of the arm, in its order.

    Raises:
        InvalidArgumentError: a column that names no joint of the arm (the unknown and the
            missing columns named), or no joint column at all.
    """
    joints, names = list(plant.joint_names), list(ref.names or [])
    unknown = [c for c in names if c not in joints]
    missing = [j for j in joints if j not in names]
    where = f"{ref.source}: " if ref.source else ""
    if unknown or not names:
        raise InvalidArgumentError(
            f"{where}the reference's columns must name {plant.name}'s joints "
            f"({', '.join(joints)}), each once: a permutation, or a subset (the others are "
            f"held); unknown columns {unknown}, missing {missing}")
    if names == joints:
        return ref
    if not missing:
        return ref.reordered(joints)
    start = _held_positions(plant, hold, q0)
    k = ref.times.size
    idx = [names.index(j) if j in names else -1 for j in joints]

    def widen(a: Any, fill: Any) -> Any:
        if a is None:
            return None
        out = np.tile(np.asarray(fill, float), (k, 1))
        for i, c in enumerate(idx):
            if c >= 0:
                out[:, i] = a[:, c]
        return out

    zeros = np.zeros(len(joints))
    held = [j for j in joints if j not in names]
    values = ", ".join(f"{j} = {start[joints.index(j)]:.4g}" for j in held)
    warnings.warn(f"{where}the reference names {len(names)} of {plant.name}'s {len(joints)} "
                  f"joints; the others are held at their start: {values} rad "
                  f"({'q0' if q0 is not None else 'the scenario start'})", stacklevel=4)
    return Waypoints(ref.times, widen(ref.positions, start),
                     velocities=widen(ref.velocities, zeros),
                     accelerations=widen(ref.accelerations, zeros), kind=ref.kind,
                     names=joints, source=ref.source)


def _held_positions(plant: Robot, hold: Any, q0: Any) -> np.ndarray:
    """Where the joints a reference does not name stay: ``q0``, else ``hold``'s start, else
    the middle of their limits (0 without limits)."""
    n = plant.n
    if q0 is not None:
        q = np.asarray(q0, dtype=float).reshape(-1)
        if q.shape == (n,) and np.all(np.isfinite(q)):
            return q
    try:  # a trajectory, or what makes one (the scenario's, made only when needed)
        traj = hold if hold is None or isinstance(hold, Trajectory) else hold()
    except Exception:  # noqa: BLE001 - no start to hold at: the middle of the limits
        traj = None
    if traj is not None and getattr(traj, "n", None) == n:
        return np.asarray(traj(0.0).q, float).reshape(n)
    lo, hi = plant.position_limits
    mid = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), 0.0)
    return np.where((lo <= 0) & (0 <= hi), 0.0, mid)


def user_reference(reference: Any, plant: Robot, frame: str | None = None,
                   q_init: Any = None, retime: bool = False,
                   hold: Any = None) -> tuple[Trajectory, str]:
    """A given trajectory, or waypoints read from a CSV, with columns in the robot's order
    (waypoints of Pinocchio's configuration, nq columns with cos/sin pairs for continuous
    joints, are read as angles, unwrapped along the path); or poses of ``frame``
    (TaskWaypoints, or a CSV with a pose header) turned into a joint reference by IK
    (preferred posture ``q_init``; ``retime``: stretch too fast a timing). Also what was
    read."""
    from ..model.ik import joint_reference
    from ..model.taskspace import TaskWaypoints, is_pose_csv

    if isinstance(reference, (str, os.PathLike)) and is_pose_csv(reference):
        reference = TaskWaypoints.from_csv(reference)
    if isinstance(reference, TaskWaypoints):
        if frame is not None and reference.frame not in (None, frame):
            raise InvalidArgumentError(f"the poses are of {reference.frame!r}, not of the frame "
                                       f"{frame!r} given; give one frame")
        posture = None if q_init is None else np.asarray(q_init, dtype=float).reshape(-1)
        if posture is not None and posture.shape != (plant.n,):
            raise InvalidArgumentError(f"q0 must be {plant.n} joint positions [rad] (also the "
                                       f"IK's preferred posture), got {posture.tolist()}")
        task = reference if frame is None else reference.with_frame(frame)
        return (joint_reference(plant, task, q_init=posture, retime=retime),
                f"poses of {task.frame or 'the tool frame'} (inverse kinematics)")
    if frame is not None or retime:
        said = (f"frame {frame!r} names the frame" if frame is not None
                else "retime stretches the times")
        raise InvalidArgumentError(
            f"{said} of a pose reference, and this run has "
            f"{'none' if reference is None else 'a joint reference'}; give poses (a CSV with "
            "the header t,x,y,z[,qx,qy,qz,qw] or t,x,y,z,roll,pitch,yaw)")
    if not isinstance(reference, (Trajectory, str, os.PathLike)):
        raise InvalidArgumentError(f"reference must be a Trajectory, TaskWaypoints or a CSV "
                                   f"path, got {reference!r}")
    ref = reference if isinstance(reference, Trajectory) else Waypoints.from_csv(reference)
    names = getattr(ref, "names", None)
    m = plant.model
    pinocchio_q = isinstance(ref, Waypoints) and ref.n == m.nq != plant.n \
        and ref.velocities is None and not set(names or ()) & set(plant.joint_names)
    if isinstance(ref, Waypoints) and names is not None and not pinocchio_q:
        ref = match_joint_columns(ref, plant, hold, q_init)
    if pinocchio_q:
        read = unwrap_path(m, ref.positions, what="the reference")
        return Waypoints(ref.times, read.q, kind=ref.kind, names=plant.joint_names,
                         source=ref.source), read.text
    if ref.n != plant.n:
        pin_q = f" or Pinocchio's nq = {m.nq} configuration (positions only)" \
            if m.nq != plant.n else ""
        raise InvalidArgumentError(
            f"the reference has {ref.n} joint columns, {plant.name} has {plant.n} movable "
            f"joints ({', '.join(plant.joint_names)}){pin_q}")
    return ref, f"joint angles (n = {plant.n})"


def check_inside_limits(ref: Trajectory, plant: Robot, duration: float) -> None:
    """Refuse a reference that leaves the URDF's joint position limits."""
    m = plant.model
    bounded = np.zeros(plant.n, bool)
    for j in range(1, m.njoints):
        jm = m.joints[j]
        if jm.nq == jm.nv:
            lo_j, hi_j = m.lowerPositionLimit[jm.idx_q], m.upperPositionLimit[jm.idx_q]
            bounded[jm.idx_v] = bool(np.isfinite(lo_j) and np.isfinite(hi_j) and hi_j > lo_j)
    lo, hi = plant.position_limits
    t = np.linspace(0.0, duration, 2001)
    q = ref(t).q
    bad = bounded & ((q < lo - 1e-9) | (q > hi + 1e-9)).any(axis=0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        k = int(np.argmax(np.maximum(lo[i] - q[:, i], q[:, i] - hi[i])))
        raise InvalidArgumentError(
            f"the reference leaves the joint limits: {plant.joint_names[i]} reaches "
            f"{q[k, i]:.4g} at t = {t[k]:.3g} s, outside [{lo[i]:.4g}, {hi[i]:.4g}]; move "
            "the waypoints inside the limits or space them further apart")
