"""The record of one closed-loop run, saved as ``result.npz`` + ``result.json``.

``result.npz`` holds ``t`` ``(N,)`` and ``q, v, q_des, v_des, a_des, tau, tau_cmd, e, s``
(each ``(N, n)``), ``tau_max`` ``(n,)``, and what the controller saw, ``q_meas, v_meas``
``(N, n)`` (the true ``q, v`` without a realism layer; older files without them load with
``q_meas = q``, ``v_meas = v``). ``result.json`` holds the status, the robot, the controller
and its gains, the bounds, the scenario, dt, the metrics and the package versions.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from functools import cached_property
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .exceptions import ResultNotFoundError
from .metrics import Metrics, compute_metrics
from .serialization import to_jsonable

__all__ = ["SimulationResult", "package_versions", "ARRAYS"]

ARRAYS = ("t", "q", "v", "q_des", "v_des", "a_des", "tau", "tau_cmd", "e", "s")
MEASURED = ("q_meas", "v_meas")  # what the controller saw (realism); optional in old files
NPZ, JSON = "result.npz", "result.json"


def package_versions() -> dict[str, str]:
    """Versions of this package and of the libraries a result depends on."""
    out = {}
    for dist in ("fixedtime-robot", "pin", "numpy", "scipy", "example-robot-data", "meshcat"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


@dataclass
class SimulationResult:
    """Recorded samples of a run, one row per control step, and what produced them.

    Attributes:
        t: sample times [s], ``(N,)``.
        q: positions ``(N, n)``.
        v: velocities ``(N, n)``.
        q_des: desired positions ``(N, n)``.
        v_des: desired velocities ``(N, n)``.
        a_des: desired accelerations ``(N, n)``.
        tau: applied (saturated) torques [N m] ``(N, n)``, held over the next period.
        tau_cmd: requested torques [N m] ``(N, n)``.
        e: tracking errors ``q - q_des`` ``(N, n)``.
        s: the controller's sliding variable ``(N, n)``.
        tau_max: torque limits [N m] ``(n,)``, inf for none.
        status: ``"completed"``, ``"diverged"`` (non-finite state) or ``"error-bound"``.
        message: one line saying how the run ended.
        meta: robot, controller, gains, bounds, scenario, dt, diagnostics, versions.
        q_meas: the positions the controller saw ``(N, n)`` (default: the true ``q``).
        v_meas: the velocities the controller saw ``(N, n)`` (default: the true ``v``).

    The metrics are always on the true error ``e = q - q_des``.
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    v: NDArray[np.float64]
    q_des: NDArray[np.float64]
    v_des: NDArray[np.float64]
    a_des: NDArray[np.float64]
    tau: NDArray[np.float64]
    tau_cmd: NDArray[np.float64]
    e: NDArray[np.float64]
    s: NDArray[np.float64]
    tau_max: NDArray[np.float64]
    status: str = "completed"
    message: str = ""
    meta: dict[str, Any] = field(default_factory=dict)
    q_meas: NDArray[np.float64] | None = None
    v_meas: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if self.q_meas is None:
            self.q_meas = self.q
        if self.v_meas is None:
            self.v_meas = self.v

    @property
    def ok(self) -> bool:
        """True when the run reached its final time."""
        return self.status == "completed"

    @property
    def error_norm(self) -> NDArray[np.float64]:
        """||e|| per sample, ``(N,)``."""
        return np.linalg.norm(self.e, axis=1)

    @cached_property
    def metrics(self) -> Metrics:
        """The run's :class:`~fixedtime_robot.metrics.Metrics` (transient from ``meta``)."""
        return compute_metrics(self.t, self.e, self.tau, self.tau_cmd, self.tau_max,
                               transient=self.meta.get("transient"))

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write ``result.npz`` and ``result.json`` into ``directory`` (created if needed).

        Args:
            directory: the result directory.

        Returns:
            The directory.
        """
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out / NPZ, tau_max=self.tau_max,
                            **{k: getattr(self, k) for k in (*ARRAYS, *MEASURED)})
        doc = {"status": self.status, "message": self.message, "samples": int(self.t.size),
               **self.meta, "metrics": self.metrics.to_dict(), "versions": package_versions()}
        (out / JSON).write_text(json.dumps(to_jsonable(doc), indent=2) + "\n")
        return out

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> SimulationResult:
        """Read a result written by :meth:`save`.

        Args:
            directory: the result directory.

        Returns:
            The result.

        Raises:
            ResultNotFoundError: no ``result.npz``/``result.json`` there, or unreadable.
        """
        d = Path(directory)
        if not (d / NPZ).is_file() or not (d / JSON).is_file():
            raise ResultNotFoundError(
                f"no result in {d}: expected {NPZ} and {JSON} (written by "
                "`fixedtime-robot simulate --out DIR`)"
            )
        try:
            with np.load(d / NPZ) as z:
                arrays = {k: z[k] for k in (*ARRAYS, "tau_max")}
                arrays.update({k: z[k] for k in MEASURED if k in z.files})
            doc = json.loads((d / JSON).read_text())
        except (OSError, ValueError, KeyError) as exc:
            raise ResultNotFoundError(f"unreadable result in {d}: {exc}") from None
        status, message = doc.pop("status", "completed"), doc.pop("message", "")
        for key in ("metrics", "versions", "samples"):
            doc.pop(key, None)
        return cls(**arrays, status=status, message=message, meta=doc)

