r"""Task-space references: poses of one frame of the arm at given times.

:class:`TaskWaypoints` holds the poses :math:`T_k = (R_k, p_k)` of a frame (by default the arm's
tool frame, :func:`~fixedtime_robot.model.robots.tool_frame`) at times :math:`t_k`, or its
positions only, and blends them into a C² Cartesian path:

- positions by the quintic spline at rest at both ends (the one of
  :class:`~fixedtime_robot.trajectories.Waypoints`);
- orientations by slerp with quintic time scaling,

  .. math:: R(t) = R_k \exp\big(s(\sigma)\log(R_k^\top R_{k+1})\big), \qquad
            s = 10\sigma^3 - 15\sigma^4 + 6\sigma^5, \quad \sigma = \frac{t - t_k}{t_{k+1} - t_k},

  so that :math:`\omega = \dot\omega = 0` at every waypoint (the rotation pauses there while the
  position passes through).

:func:`~fixedtime_robot.model.ik.to_joint_reference` turns them into a
:class:`TaskReference`, a joint :class:`~fixedtime_robot.trajectories.Waypoints` the laws track
like any other; :func:`tool_error` measures a joint motion against the blended path.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from ..exceptions import FixedTimeRobotError, InvalidArgumentError
from ..files.inputs import MAX_TABLE_BYTES, decode_text, read_bytes
from ..trajectories import Waypoints
from .dynamics import Dynamics
from .robots import tool_frame

__all__ = ["TaskWaypoints", "TaskReference", "ToolError", "tool_error", "is_pose_csv",
           "describe_time", "POSE_HEADERS", "UnreachablePoseError", "SingularPathError",
           "InfeasibleTimingError"]

Array = NDArray[np.float64]
#: the headers of a pose CSV: position only, quaternion (xyzw), URDF roll-pitch-yaw [m, rad]
POSE_HEADERS = ("t,x,y,z", "t,x,y,z,qx,qy,qz,qw", "t,x,y,z,roll,pitch,yaw")


class UnreachablePoseError(InvalidArgumentError):
    """A waypoint, or a stretch of path, that the frame cannot reach within the joint limits."""


class SingularPathError(InvalidArgumentError):
    """A path on which the frame Jacobian's smallest singular value drops below the floor."""


class InfeasibleTimingError(InvalidArgumentError):
    """Timing that would need a joint faster than its URDF velocity limit."""


def describe_time(times: Array, t: float) -> str:
    """Where ``t`` [s] is, for messages: the waypoint ``k`` at its time, else the segment around
    it (``between waypoints k-1 and k``).

    Args:
        times: the waypoint times [s], ``(k,)``.
        t: the time [s].
    """
    k = int(np.searchsorted(times, t - 1e-9))
    if k < times.size and abs(times[k] - t) < 1e-9:
        return f"waypoint {k} (t = {times[k]:g} s)"
    return f"t = {t:.4g} s, between waypoints {k - 1} and {k} ({times[k - 1]:g}, {times[k]:g} s)"


def _rows(path: Path) -> list[list[str]]:
    """The rows that are not comments, read by the one reader (a regular file of at most
    :data:`~fixedtime_robot.files.inputs.MAX_TABLE_BYTES`; a FIFO or /dev/zero is refused at
    once, a byte-order mark handled as in every CSV)."""
    text = decode_text(read_bytes(path, "file", max_bytes=MAX_TABLE_BYTES), f"file {path}")
    return [r for r in csv.reader(io.StringIO(text, newline=""))
            if r and not r[0].lstrip().startswith("#")]


def _header(path: Path) -> list[str]:
    """The first row that is not a comment, stripped and lower-cased ([] if none)."""
    rows = _rows(path)
    return [h.strip().lower() for h in rows[0]] if rows else []


def is_pose_csv(path: str | os.PathLike[str]) -> bool:
    """True when the file's header is a pose header (:data:`POSE_HEADERS`), False otherwise
    (a joint CSV, or a file that cannot be read: its own reader says why)."""
    try:
        return ",".join(_header(Path(path))) in POSE_HEADERS
    except (FixedTimeRobotError, csv.Error):
        return False


@dataclass(frozen=True, eq=False)
class TaskWaypoints:
    """Poses of one frame at given times, blended into a C² path (:meth:`sample`).

    Attributes:
        times: waypoint times :math:`t_k` [s], ``(k,)``, strictly increasing, ``k >= 2``.
        positions: the frame's origin :math:`p_k` in the world [m], ``(k, 3)``.
        orientations: ``None`` (position only), unit quaternions ``xyzw`` ``(k, 4)``, or URDF
            roll-pitch-yaw [rad] ``(k, 3)`` (fixed axes: :math:`R = R_z(y) R_y(p) R_x(r)`).
        frame: the frame's name; ``None`` is the arm's tool frame
            (:func:`~fixedtime_robot.model.robots.tool_frame`).
        source: where the poses came from (a CSV path), for messages.

    Raises:
        InvalidArgumentError: a wrong shape or value, named with its valid range.
    """

    times: Array
    positions: Array
    orientations: Array | None = None
    frame: str | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        t, p = np.array(self.times, float).reshape(-1), np.array(self.positions, float)
        if t.size < 2 or p.shape != (t.size, 3) or not np.isfinite(np.append(t, p)).all():
            raise InvalidArgumentError(f"task waypoints need k >= 2 finite times and positions "
                                       f"(k, 3), got {t.size} times, positions of shape {p.shape}")
        if not np.all(np.diff(t) > 0):
            raise InvalidArgumentError(
                f"task waypoint times must be strictly increasing, got {t.tolist()}")
        o = None if self.orientations is None else np.array(self.orientations, dtype=float)
        if o is not None and (o.shape not in ((t.size, 4), (t.size, 3)) or
                              not np.isfinite(o).all()):
            raise InvalidArgumentError(f"orientations must be finite quaternions xyzw ({t.size}, 4)"
                                       f" or roll-pitch-yaw ({t.size}, 3), got shape {o.shape}")
        norm = np.linalg.norm(o, axis=1) if o is not None and o.shape[1] == 4 else np.ones(t.size)
        if np.any(np.abs(norm - 1.0) > 1e-3):
            k = int(np.argmax(np.abs(norm - 1.0)))
            raise InvalidArgumentError(f"the quaternion of waypoint {k} (t = {t[k]:g} s) has norm "
                                       f"{norm[k]:.4g}; give unit quaternions xyzw (1 +- 1e-3)")
        o = None if o is None else o / norm[:, None]  # unit quaternions (rpy: divided by 1)
        if self.frame is not None and not (isinstance(self.frame, str) and self.frame):
            raise InvalidArgumentError(f"frame must be a frame name or None, got {self.frame!r}")
        for name, value in (("times", t), ("positions", p), ("orientations", o)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "_path", Waypoints(t, p))  # the positions' quintic spline

    @property
    def t_end(self) -> float:
        """The last waypoint time [s]."""
        return float(self.times[-1])

    def rotations(self) -> Array | None:
        """The waypoints' rotation matrices :math:`R_k` ``(k, 3, 3)``, or None (positions only)."""
        return None if self.orientations is None else self._rotation().as_matrix()

    def _rotation(self) -> Rotation:
        o = np.asarray(self.orientations)  # (k, 4) xyzw or (k, 3) rpy
        return Rotation.from_quat(o) if o.shape[1] == 4 else Rotation.from_euler("xyz", o)

    def with_frame(self, frame: str) -> TaskWaypoints:
        """The same poses of ``frame``."""
        return TaskWaypoints(self.times, self.positions, self.orientations, frame, self.source)

    def retimed(self, times: ArrayLike) -> TaskWaypoints:
        """The same poses at other ``times`` [s] ``(k,)``."""
        return TaskWaypoints(times, self.positions, self.orientations, self.frame, self.source)

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str], *, frame: str | None = None) -> TaskWaypoints:
        """Read poses: a header ``t,x,y,z[,qx,qy,qz,qw]`` or ``t,x,y,z,roll,pitch,yaw``
        (any case; [s, m, rad]), then one row per waypoint. Lines starting with ``#`` are
        comments.

        Args:
            path: the CSV file.
            frame: the frame (``None``: the tool frame).

        Returns:
            The :class:`TaskWaypoints` (``source`` is the path).

        Raises:
            InvalidArgumentError: an unreadable file, another header, a bad row (named).
        """
        p = Path(path)
        try:
            rows = _rows(p)
        except (FixedTimeRobotError, csv.Error) as exc:
            raise InvalidArgumentError(f"cannot read the pose file {p}: {exc}") from None
        head = [h.strip().lower() for h in rows[0]] if rows else []
        if ",".join(head) not in POSE_HEADERS:
            raise InvalidArgumentError(f"{p}: the header must be t,x,y,z[,qx,qy,qz,qw] or "
                                       f"t,x,y,z,roll,pitch,yaw, got {','.join(head)!r}")
        data = np.empty((len(rows) - 1, len(head)))
        for i, row in enumerate(rows[1:], start=2):
            try:
                if len(row) != len(head):
                    raise ValueError
                data[i - 2] = [float(x) for x in row]
                if "_" in "".join(row) or not np.all(np.isfinite(data[i - 2])):
                    raise ValueError  # float() takes 1_000, nan and inf: a file does not
            except ValueError:
                raise InvalidArgumentError(f"{p}: row {i} must be {len(head)} finite numbers, "
                                           f"got {row}") from None
        try:
            return cls(data[:, 0], data[:, 1:4], data[:, 4:] if len(head) > 4 else None,
                       frame, str(p))
        except InvalidArgumentError as exc:
            raise InvalidArgumentError(f"{p}: {exc}") from None

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TaskWaypoints:
        """Inverse of :meth:`to_dict`."""
        return cls(d["times"], d["positions"], d.get("orientations"), d.get("frame"),
                   d.get("source"))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: times, positions, orientations, frame, source."""
        return {"times": self.times.tolist(), "positions": self.positions.tolist(),
                "orientations": None if self.orientations is None else
                self.orientations.tolist(), "frame": self.frame, "source": self.source}

    def sample(self, t: ArrayLike) -> tuple[Array, Array | None]:
        r"""The blended path at times ``t`` [s] ``(N,)`` (held at the ends outside them).

        Returns:
            Positions :math:`p(t)` [m] ``(N, 3)`` and rotations :math:`R(t)` ``(N, 3, 3)``
            (None for positions only).
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        pos = self._path(t).q  # type: ignore[attr-defined]
        if self.orientations is None:
            return pos, None
        tc = np.clip(t, self.times[0], self.times[-1])
        k = np.clip(np.searchsorted(self.times, tc, side="right") - 1, 0, self.times.size - 2)
        sig = (tc - self.times[k]) / (self.times[k + 1] - self.times[k])
        s = sig**3 * (10 - 15 * sig + 6 * sig**2)
        rot = self._rotation()
        step = (rot[:-1].inv() * rot[1:]).as_rotvec()  # log(R_k^T R_{k+1}), (k - 1, 3)
        return pos, (rot[k] * Rotation.from_rotvec(s[:, None] * step[k])).as_matrix()


class TaskReference(Waypoints):
    """The joint reference made from task waypoints: a quintic
    :class:`~fixedtime_robot.trajectories.Waypoints` through the IK samples (C⁴).

    Attributes:
        task: the :class:`TaskWaypoints`, its frame resolved (and its times, if retimed).
        solver: ``"pink"`` or ``"clik"``.
        report: what :func:`~fixedtime_robot.model.ik.check_reference` measured on it.
    """

    def __init__(self, times: ArrayLike, positions: ArrayLike, *, task: TaskWaypoints,
                 solver: str, names: list[str] | None = None) -> None:
        super().__init__(times, positions, names=names, source=task.source)
        self.task, self.solver = task, solver
        self.report: dict[str, Any] = {}

    def describe(self) -> str:
        """One line: the poses, the IK solver and the sample count."""
        w = self.task
        return (f"{w.times.size} {'positions' if w.orientations is None else 'poses'} of "
                f"{w.frame} over [{w.times[0]:g}, {w.t_end:g}] s, {self.solver} IK at "
                f"{self.times.size} samples" + (f", from {w.source}" if w.source else ""))

    def to_dict(self) -> dict[str, Any]:
        """The joint spline's dict (read back as plain Waypoints), the poses and the solver."""
        return {**super().to_dict(), "task": self.task.to_dict(), "solver": self.solver}


class ToolError(NamedTuple):
    r"""How far a frame is from its task path, per sample.

    Attributes:
        frame: the frame's name.
        position: :math:`\lVert p(q(t)) - p_d(t)\rVert` [m], ``(N,)``.
        angle: :math:`\lVert\log(R(q(t))^\top R_d(t))\rVert` [rad], ``(N,)``, or None
            (positions only).
    """

    frame: str
    position: Array
    angle: Array | None


def tool_error(model: pin.Model, task: TaskWaypoints, t: ArrayLike, q: ArrayLike) -> ToolError:
    """The frame's position and orientation error of the joint motion ``q`` against the task's
    blended path (forward kinematics at every sample).

    Args:
        model: the Pinocchio model (the arm's, locked joints removed).
        task: the poses; ``frame`` ``None`` is the tool frame.
        t: times [s], ``(N,)``.
        q: joint positions [rad], ``(N, n)``.

    Returns:
        The :class:`ToolError`.

    Raises:
        InvalidArgumentError: a frame the model does not have, or ``q`` not ``(N, n)``.
    """
    dyn = Dynamics(model)
    m, d = dyn.model, dyn.data
    frame = task.frame or str(m.frames[tool_frame(m)].name)
    if not m.existFrame(frame):
        raise InvalidArgumentError(f"the model has no frame {frame!r}; e.g. "
                                   f"{[f.name for f in m.frames][-3:]}")
    t, q = np.atleast_1d(np.asarray(t, float)), np.asarray(q, float)
    if q.shape != (t.size, dyn.n):
        raise InvalidArgumentError(f"q must be ({t.size}, {dyn.n}), got {q.shape}")
    fid, (pos, rot) = m.getFrameId(frame), task.sample(t)
    err = np.empty(t.size)
    ang = None if rot is None else np.empty(t.size)
    for k, qk in enumerate(dyn.configuration(q)):
        pin.framesForwardKinematics(m, d, qk)
        T = d.oMf[fid]
        err[k] = np.linalg.norm(T.translation - pos[k])
        if ang is not None and rot is not None:
            ang[k] = np.linalg.norm(pin.log3(T.rotation.T @ rot[k]))
    return ToolError(frame, err, ang)
