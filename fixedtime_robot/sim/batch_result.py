"""The outcomes of a batch of closed loops (:func:`~fixedtime_robot.sim.batch.simulate_batch`),
per trajectory, saved and loaded as one ``.npz``."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..files.outputs import atomic_write
from .envelope import STOP_REASONS

__all__ = ["BatchResult"]

Array = NDArray[np.float64]
#: the scalar fields of a saved BatchResult
_SCALARS = ("t_end", "dt", "transient", "failed_at")


@dataclass
class BatchResult:
    r"""Per-trajectory outcomes of a batch.

    Attributes:
        eps: settling thresholds ``(E,)``.
        settling: time [s] to stay within each threshold, ``(B, E)``; nan when not settled by
            the end, or diverged.
        diverged: ``(B,)`` True where the state became non-finite or passed the error bound.
        diverged_at: time [s] of divergence ``(B,)``, nan where none.
        initial_error: ||e(0)|| ``(B,)``.
        final_error: ||e|| at the last finite sample ``(B,)``.
        max_error: largest ||e|| ``(B,)``.
        saturated: number of samples with a joint at its torque limit ``(B,)`` (clipped, or
            put there by the law's allocation).
        last_saturated: time [s] of the last such sample ``(B,)``, nan where none: Theorem 1's
            premise (no saturation) holds from there on.
        peak_torque: the largest requested torque :math:`\max_k|\tau^{cmd}_{k,i}|` [N m]
            per trajectory and joint ``(B, n)`` (before the saturation).
        stopped: ``(B,)`` True where the envelope's watchdog stopped the trajectory (not
            counted as diverged).
        stop_reason: the watchdog's code per trajectory ``(B,)``, an index of
            :data:`~fixedtime_robot.sim.envelope.STOP_REASONS` (0: none).
        stopped_at: time [s] of the stop ``(B,)``, nan where none.
        peak_rate: the largest torque rate sent, :math:`\max_k|\tau_{k,i} -
            \tau_{k-1,i}|/dt` [N m/s] per trajectory and joint ``(B, n)`` (the first sample
            against the torque the arm held before it).
        chattering: the sent torque's total variation per second after the transient,
            :math:`\sum_{k \ge k_{tr}}\sum_i|\tau_{k,i} - \tau_{k-1,i}| / (t_{end} -
            t_{tr})` [N m/s] ``(B,)`` (nan where the trajectory stopped before the end).
        transient: :math:`t_{tr}` [s], the start of the chattering's window.
        failed_at: the time [s] the batch ended at its first proven failure (``fail_after`` of
            :func:`simulate_batch`), nan when it ran out.
        t_end: final time [s].
        dt: control period [s].
        q: full positions ``(N, B, n)`` when recorded, else None.
        tau: full applied torques ``(N, B, n)`` when recorded, else None.
        meta: anything the caller wants kept.
    """

    eps: Array
    settling: Array
    diverged: NDArray[np.bool_]
    diverged_at: Array
    initial_error: Array
    final_error: Array
    max_error: Array
    saturated: NDArray[np.int64]
    last_saturated: Array
    peak_torque: Array
    t_end: float
    dt: float
    stopped: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))
    stop_reason: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))
    stopped_at: Array = field(default_factory=lambda: np.zeros(0))
    peak_rate: Array = field(default_factory=lambda: np.zeros((0, 0)))
    chattering: Array = field(default_factory=lambda: np.zeros(0))
    transient: float = 0.0
    failed_at: float = float("nan")
    q: Array | None = None
    tau: Array | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def size(self) -> int:
        """Number of trajectories B."""
        return int(self.diverged.size)

    def stop_reasons(self) -> dict[str, int]:
        """How many trajectories the watchdog stopped, per reason (none: empty)."""
        codes = np.asarray(self.stop_reason, dtype=np.int64)
        return {STOP_REASONS[c]: int((codes == c).sum()) for c in np.unique(codes) if c}

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the arrays to an ``.npz`` file (meta is not kept)."""
        p = Path(path)
        p = p if p.suffix == ".npz" else p.with_name(p.name + ".npz")  # as numpy names it
        arrays = {k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)}
        return atomic_write(p, lambda fh: np.savez_compressed(fh, t_end=self.t_end, dt=self.dt,
                                                              transient=self.transient,
                                                              failed_at=self.failed_at,
                                                              **arrays))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> BatchResult:
        """Read a file written by :meth:`save`."""
        with np.load(path) as z:
            d = {k: z[k] for k in z.files}
        return cls(**{k: (float(v) if k in _SCALARS else v)
                      for k, v in d.items()})
