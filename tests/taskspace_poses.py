"""Seeded, reachable pose sets for the task-space tests: the tool poses of joint configurations
drawn inside the limits, so every pose is reachable by construction."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from fixedtime_robot.model.robots import tool_frame
from fixedtime_robot.model.taskspace import TaskWaypoints

#: UR5's elbow-up home [rad] (its mid-range, all zeros, is the stretched singular pose)
UR5_HOME = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


def fk(robot, q, frame=None) -> pin.SE3:
    """World pose of ``frame`` (default the tool frame) at ``q`` [rad], by Pinocchio directly."""
    m = robot.model
    d = m.createData()
    pin.framesForwardKinematics(m, d, np.asarray(q, float))
    return d.oMf[m.getFrameId(frame) if frame else tool_frame(m)].copy()


def poses(robot, qs, times, *, orientation=True, frame=None) -> TaskWaypoints:
    """Task waypoints at the poses of ``frame`` at the configurations ``qs``."""
    Ts = [fk(robot, q, frame) for q in qs]
    quat = [Rotation.from_matrix(T.rotation).as_quat() for T in Ts] if orientation else None
    return TaskWaypoints(times, [T.translation for T in Ts], quat, frame)


def reachable(robot, home, count=5, spread=0.3, seed=1) -> list[np.ndarray]:
    """``count`` seeded configurations uniform within ``spread`` [rad] of ``home``."""
    rng = np.random.default_rng(seed)
    return [home + rng.uniform(-spread, spread, robot.n) for _ in range(count)]


def home(robot) -> np.ndarray:
    """Mid-range, or UR5's elbow-up home."""
    lo, hi = robot.position_limits
    return UR5_HOME.copy() if robot.name == "ur5" else 0.5 * (lo + hi)


def acceptance_poses(robot) -> TaskWaypoints:
    """The issue's acceptance case: 5 reachable poses over 5 s (seed 1, +-0.3 rad)."""
    return poses(robot, reachable(robot, home(robot)), np.linspace(0.0, 5.0, 5))


def write_pose_csv(path, task: TaskWaypoints, header="t,x,y,z,qx,qy,qz,qw"):
    """Write ``task`` as a pose CSV with ``header`` (quaternions, rpy or positions only)."""
    rot = None if task.orientations is None else Rotation.from_matrix(task.rotations())
    cols = {"t,x,y,z": lambda k: [],
            "t,x,y,z,qx,qy,qz,qw": lambda k: list(rot[k].as_quat()),
            "t,x,y,z,roll,pitch,yaw": lambda k: list(rot[k].as_euler("xyz"))}[header]
    rows = [",".join(f"{x:.17g}" for x in [t, *p, *cols(k)])
            for k, (t, p) in enumerate(zip(task.times, task.positions))]
    path.write_text("# poses of the tool\n" + header + "\n" + "\n".join(rows) + "\n")
    return path
