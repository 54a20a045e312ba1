r"""Figures of merit of a closed-loop run.

- **Settling time** to :math:`\varepsilon`: the first time after which
  :math:`\|e\| \le \varepsilon` holds to the end of the run (``nan`` if it never does).
- **RMS and max error** of :math:`\|e\|` after a transient time.
- **Peak torque** :math:`\max_t |\tau_i|` per joint, and its ratio to the limit.
- **Chattering index**: the total variation of the applied torque per second,
  :math:`\frac{1}{T}\sum_k \sum_i |\tau_{k+1,i} - \tau_{k,i}|` [N m/s].
- **Saturation**: the fraction of samples where any joint's request exceeded its limit.
- **Tool frame** (a task-space reference only): RMS and max after the transient of the frame's
  position error :math:`\lVert p(q) - p_d\rVert` [m] and orientation error
  :math:`\lVert\log(R(q)^\top R_d)\rVert` [rad] against the blended poses
  (:func:`~fixedtime_robot.model.taskspace.tool_error`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..files.serialization import to_jsonable

if TYPE_CHECKING:
    from ..model.taskspace import ToolError

__all__ = ["Metrics", "settling_time", "chattering_index", "compute_metrics", "DEFAULT_EPS",
           "default_transient", "last_saturated"]

DEFAULT_EPS: tuple[float, ...] = (1e-1, 1e-2, 1e-3)


def settling_time(t: NDArray[np.float64], err: NDArray[np.float64], eps: float) -> float:
    r"""First time after which ``err <= eps`` to the end.

    Args:
        t: times [s], ``(N,)``.
        err: error norms, ``(N,)``.
        eps: threshold.

    Returns:
        The time [s], or ``nan`` if the last sample is outside (or any sample is non-finite
        after it).
    """
    if err.size == 0:
        return float("nan")
    outside = ~(err <= eps)  # nan counts as outside
    if outside[-1]:
        return float("nan")
    idx = np.flatnonzero(outside)
    return float(t[0] if idx.size == 0 else t[idx[-1] + 1])


def default_transient(t: NDArray[np.float64]) -> float:
    """The default start of the steady-state window [s] after ``t[0]``: 2 s, or half the run if
    shorter (0 for no samples).

    Args:
        t: times [s], ``(N,)``.
    """
    return min(2.0, 0.5 * float(t[-1] - t[0])) if t.size else 0.0


def last_saturated(t: NDArray[np.float64], tau_cmd: NDArray[np.float64],
                   tau_max: NDArray[np.float64]) -> float:
    """Time [s] of the last sample with a joint at its torque limit, nan when none.

    A sample is at a limit when a request reaches it: clipped by the simulator, or put there by
    the law's own allocation (``|tau_cmd_i| >= tau_max_i``).

    Args:
        t: times [s], ``(N,)``.
        tau_cmd: requested torques [N m], ``(N, n)``.
        tau_max: limits [N m], ``(n,)`` (inf for none).
    """
    sat = np.any(np.abs(tau_cmd) >= tau_max, axis=1)
    return float(t[np.flatnonzero(sat)[-1]]) if sat.any() else float("nan")


def chattering_index(t: NDArray[np.float64], tau: NDArray[np.float64]) -> float:
    """Total variation of ``tau`` per second [N m/s], summed over joints.

    Args:
        t: times ``(N,)``.
        tau: torques ``(N, n)``.

    Returns:
        The index; 0 for fewer than two samples.
    """
    if t.size < 2:
        return 0.0
    return float(np.abs(np.diff(tau, axis=0)).sum() / (t[-1] - t[0]))


@dataclass
class Metrics:
    """Figures of merit of one run (see the module docstring).

    Attributes:
        settling: ``{eps: time [s] or nan}``.
        transient: the time [s] after which the ``*_after`` figures are taken.
        rms_after: RMS of ||e|| after ``transient`` [rad].
        max_after: max of ||e|| after ``transient`` [rad].
        final_error: ||e|| at the last sample [rad].
        peak_torque: max ``|tau_i|`` per joint [N m], applied torque.
        peak_torque_ratio: peak over the limit per joint (0 where there is no limit).
        chattering: total variation of tau per second [N m/s].
        chattering_after: the same after ``transient``.
        saturated_fraction: fraction of samples with a joint at its torque limit (clipped by
            the simulator, or put there by the law's allocation).
        saturated_after: number of such samples after ``transient``.
        last_saturated: time [s] of the last such sample, nan when none: Theorem 1's premise
            (no saturation) holds from there on.
        tool_frame: the frame of a task-space reference, else None (and the four below).
        tool_position_rms: RMS of the frame's position error after ``transient`` [m].
        tool_position_max: max of the frame's position error after ``transient`` [m].
        tool_angle_rms: RMS of its orientation error after ``transient`` [rad] (None for
            positions only).
        tool_angle_max: max of its orientation error after ``transient`` [rad].
    """

    settling: dict[float, float]
    transient: float
    rms_after: float
    max_after: float
    final_error: float
    peak_torque: list[float]
    peak_torque_ratio: list[float]
    chattering: float
    chattering_after: float
    saturated_fraction: float
    saturated_after: int
    last_saturated: float = float("nan")
    extra: dict[str, Any] = field(default_factory=dict)
    tool_frame: str | None = None
    tool_position_rms: float | None = None
    tool_position_max: float | None = None
    tool_angle_rms: float | None = None
    tool_angle_max: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (nan becomes None, keys of ``settling`` become strings)."""
        d = asdict(self)
        d["settling"] = {f"{k:g}": (None if np.isnan(v) else v) for k, v in self.settling.items()}
        return to_jsonable(d)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Metrics:
        """Inverse of :meth:`to_dict`."""
        d = dict(d)
        d["settling"] = {float(k): (np.nan if v is None else float(v))
                         for k, v in d["settling"].items()}
        for key in ("rms_after", "max_after", "final_error", "last_saturated"):
            d[key] = np.nan if d.get(key) is None else d[key]
        return cls(**d)


def _rms_max(x: NDArray[np.float64] | None,
             after: NDArray[np.bool_]) -> tuple[float | None, float | None]:
    """RMS and max of ``x`` ``(N,)`` over the samples ``after``, or None where there are none."""
    if x is None or not after.any():
        return None, None
    return float(np.sqrt(np.mean(x[after] ** 2))), float(x[after].max())


def compute_metrics(
    t: NDArray[np.float64],
    e: NDArray[np.float64],
    tau: NDArray[np.float64],
    tau_cmd: NDArray[np.float64],
    tau_max: NDArray[np.float64],
    *,
    eps: Sequence[float] = DEFAULT_EPS,
    transient: float | None = None,
    tool: ToolError | None = None,
) -> Metrics:
    """Compute :class:`Metrics` from recorded arrays.

    Args:
        t: times ``(N,)`` [s].
        e: errors ``(N, n)``.
        tau: applied torques ``(N, n)``.
        tau_cmd: requested torques ``(N, n)``.
        tau_max: limits ``(n,)`` (inf for none).
        eps: settling thresholds.
        transient: start of the steady-state window [s]; default 2 s, or half the run if
            shorter.
        tool: the tool frame's errors per sample (a task-space reference), or None.

    Returns:
        The metrics.
    """
    err = np.linalg.norm(e, axis=1)
    if transient is None:
        transient = default_transient(t)
    after = t >= t[0] + transient if t.size else np.zeros(0, bool)
    # a sample at a limit: clipped by the simulator, or put there by the law's own allocation
    sat = np.any(np.abs(tau_cmd) >= tau_max, axis=1)
    lim = np.where(np.isfinite(tau_max), tau_max, np.nan)
    peak = np.abs(tau).max(axis=0) if t.size else np.zeros(tau.shape[1])
    ratio = np.nan_to_num(peak / lim, nan=0.0)
    pos = _rms_max(None if tool is None else tool.position, after)
    ang = _rms_max(None if tool is None else tool.angle, after)
    return Metrics(
        settling={float(x): settling_time(t, err, x) for x in eps},
        transient=float(transient),
        rms_after=float(np.sqrt(np.mean(err[after] ** 2))) if after.any() else float("nan"),
        max_after=float(err[after].max()) if after.any() else float("nan"),
        final_error=float(err[-1]) if err.size else float("nan"),
        peak_torque=peak.tolist(),
        peak_torque_ratio=ratio.tolist(),
        chattering=chattering_index(t, tau),
        chattering_after=chattering_index(t[after], tau[after]) if after.sum() > 1 else 0.0,
        saturated_fraction=float(sat.mean()) if sat.size else 0.0,
        saturated_after=int(sat[after].sum()),
        last_saturated=last_saturated(t, tau_cmd, tau_max),
        tool_frame=None if tool is None else tool.frame,
        tool_position_rms=pos[0], tool_position_max=pos[1],
        tool_angle_rms=ang[0], tool_angle_max=ang[1],
    )
