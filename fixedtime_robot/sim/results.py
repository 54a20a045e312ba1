"""The record of one closed-loop run, saved as ``result.npz`` + ``result.json``.

``result.npz`` holds ``t`` ``(N,)`` and ``q, v, q_des, v_des, a_des, tau, tau_cmd, e, s``
(each ``(N, n)``), ``tau_max`` ``(n,)``, and what the controller saw, ``q_meas, v_meas``
``(N, n)`` (the true ``q, v`` without a realism layer; older files without them load with
``q_meas = q``, ``v_meas = v``), and under a realism's implicit friction ``tau_friction``
``(N, n)``. ``result.json`` holds the status, the verdict
(:class:`~fixedtime_robot.sim.verdict.Verdict`), the robot, the controller and its gains, the
bounds, the scenario, dt, the metrics and the package versions. A file saved before verdicts
(status ``"completed"``) loads with its verdict computed.

Saving is atomic: both files are written to temporary files in the directory first, then
renamed over the old ones, so a full disk leaves the previous result whole. Both carry the same
``save_id``; :meth:`SimulationResult.load` refuses a pair whose ids differ (a reader between the
two renames, or files copied from different runs).
"""

from __future__ import annotations

import json
import os
import uuid
from dataclasses import dataclass, field
from functools import cached_property
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import (
    CorruptResultError,
    InvalidArgumentError,
    OutputPathError,
    ResultNotFoundError,
)
from ..files.inputs import array_of, check_document, load_document
from ..files.npz import declared_arrays, load_npz
from ..files.outputs import commit_temps, write_temp
from ..files.serialization import to_jsonable
from .metrics import Metrics, compute_metrics
from .verdict import REACHED_END, Verdict, judge_result

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..model.taskspace import ToolError
    from ..viz.notebook import Playback

__all__ = ["SimulationResult", "package_versions", "ARRAYS"]

ARRAYS = ("t", "q", "v", "q_des", "v_des", "a_des", "tau", "tau_cmd", "e", "s")
MEASURED = ("q_meas", "v_meas")  # what the controller saw (realism); optional in old files
NPZ, JSON = "result.npz", "result.json"
#: the longest a loaded result may last [s] (about 28 hours); its times start at 0 or later
MAX_DURATION = 1e5
#: the size cap of ``result.json`` [bytes]
MAX_JSON_BYTES = 64 * 2**20
_TEXT = {"type": "string", "description": "a string"}
_TEXTS = array_of(_TEXT, "a list of strings")
#: What a loaded ``result.json`` must be where it is read back: the robot it ran on (its
#: name, URDF, package directories, joints) and the status and message as text.
RESULT_JSON_SCHEMA = {
    "type": "object", "description": "an object (a result written by `simulate --out`)",
    "properties": {
        "status": _TEXT, "message": _TEXT,
        "robot": {"type": "object", "description": "an object describing the robot",
                  "properties": {"name": _TEXT, "source": _TEXT, "urdf": _TEXT,
                                 "package_dirs": _TEXTS, "joints": _TEXTS,
                                 "locked_joints": _TEXTS,
                                 "armature": array_of({"type": "number", "description":
                                                       "a finite number"},
                                                      "a list of finite numbers")}},
        "verdict": {"type": ["object", "null"], "description": "an object or null"},
        "nominal": {"type": ["object", "null"], "description": "an object or null"},
        "reference": {"type": ["object", "null"], "description": "an object or null"}}}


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
        status: ``"settled"`` or ``"not-settled"`` (it reached its final time, inside its
            band to the end or not: the :attr:`verdict`), ``"diverged"`` (non-finite state),
            ``"error-bound"``, ``"interrupted"`` (Ctrl-C: the samples up to then), a robot
            run's ``"safety-stop"``; ``"completed"`` in a file saved before verdicts (it
            reached its final time).
        message: one line saying how the run ended.
        meta: robot, controller, gains, bounds, scenario, dt, diagnostics, versions.
        q_meas: the positions the controller saw ``(N, n)`` (default: the true ``q``).
        v_meas: the velocities the controller saw ``(N, n)`` (default: the true ``v``).
        verdict: settled, not settled or diverged, against the run's band and stated time
            (default: judged from the arrays and ``meta`` by
            :func:`~fixedtime_robot.sim.verdict.judge_result`).
        tau_friction: the friction torque applied over the period after each sample [N m]
            ``(N, n)`` (the implicit friction of a realism: its impulse over dt; nan at the
            last sample), or None.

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
    verdict: Verdict | None = field(default=None, compare=False)
    tau_friction: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        if self.q_meas is None:
            self.q_meas = self.q
        if self.v_meas is None:
            self.v_meas = self.v
        if self.verdict is None:
            self.verdict = judge_result(self)

    def __repr__(self) -> str:
        """One line, as python-control's response objects: what ran, how it ended, its size
        (the arrays are attributes, not printed)."""
        robot = (self.meta.get("robot") or {}).get("name", "?")
        what = " / ".join(str(x) for x in (robot, self.meta.get("controller"),
                                            self.meta.get("scenario")) if x)
        final = float(np.linalg.norm(self.e[-1])) if self.t.size else float("nan")
        return (f"<SimulationResult {what}: {self.status}, {self.t.size} samples to t = "
                f"{self.t[-1] if self.t.size else 0.0:.4g} s, n = {self.e.shape[1]}; "
                f"final ||e|| = {final:.3g} rad>")

    @property
    def ok(self) -> bool:
        """True when the run reached its final time (settled or not: see :attr:`converged`)."""
        return self.status in REACHED_END

    @property
    def converged(self) -> bool:
        """True when the run settled into its band (:attr:`verdict`) by its end."""
        return self.verdict is not None and self.verdict.converged

    @property
    def error_norm(self) -> NDArray[np.float64]:
        """||e|| per sample, ``(N,)``."""
        return np.linalg.norm(self.e, axis=1)

    @cached_property
    def tool_error(self) -> ToolError | None:
        """The frame's position and orientation error per sample against the poses of a
        task-space reference (:func:`~fixedtime_robot.model.taskspace.tool_error`, the arm
        loaded again from ``meta["robot"]``); None for a joint reference or an arm without a
        URDF (a Pinocchio model)."""
        task = (self.meta.get("reference") or {}).get("task")
        if not isinstance(task, dict) or (self.meta.get("robot") or {}).get("source") == "model":
            return None
        from ..model.robots import described_robot
        from ..model.taskspace import TaskWaypoints, tool_error

        robot = described_robot(self.meta.get("robot"), "the tool-frame error")
        return tool_error(robot.model, TaskWaypoints.from_dict(task), self.t, self.q)

    @cached_property
    def metrics(self) -> Metrics:
        """The run's :class:`~fixedtime_robot.sim.metrics.Metrics` (transient from ``meta``)."""
        return compute_metrics(self.t, self.e, self.tau, self.tau_cmd, self.tau_max,
                               transient=self.meta.get("transient"), tool=self.tool_error)

    def plot(self, *, title: str | None = None) -> Figure:
        """Errors, ||e|| and torques (:func:`~fixedtime_robot.viz.plotting.result_figure`).

        Args:
            title: figure title (default: robot, controller, scenario, status).

        Returns:
            A matplotlib Figure: shown inline in Jupyter, ``fig.savefig(path)`` to write it.
        """
        from ..viz.plotting import result_figure

        return result_figure(self, title=title)

    def play(self, *, fps: float = 30.0, meshes: str | None = None, ghost: bool = True,
             height: int = 480) -> Playback:
        """The 3D playback, shown inline in Jupyter (the page ``play --html`` writes).

        Args:
            fps: frames per second.
            meshes: ``"visual"``, ``"collision"`` or ``"shapes"`` (default: the playback's).
            ghost: draw the desired motion too.
            height: viewer height [px].

        Returns:
            A :class:`~fixedtime_robot.viz.notebook.Playback` (``.save(path)`` writes the HTML).
        """
        from ..viz.notebook import playback

        return playback(self, fps=fps, meshes=meshes, ghost=ghost, height=height)

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write ``result.npz`` and ``result.json`` into ``directory`` (created if needed).

        Args:
            directory: the result directory.

        Returns:
            The directory.

        Raises:
            OutputPathError: it cannot be written (a full disk, a file where the directory must
                go, ...: one line naming the path; no temporary file is left).
        """
        out = Path(directory)
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:  # a file or a dangling symlink there, a full disk, ...
            raise OutputPathError(f"cannot write the result in {out}: "
                                  f"{exc.strerror or exc}; choose another directory") from None
        save_id = uuid.uuid4().hex
        arrays = {"tau_max": self.tau_max,
                  **{k: getattr(self, k) for k in (*ARRAYS, *MEASURED)},
                  **({} if self.tau_friction is None else {"tau_friction": self.tau_friction}),
                  "save_id": np.array(save_id)}
        verdict = self.verdict if self.verdict is not None else judge_result(self)
        doc = {"status": self.status, "message": self.message, "samples": int(self.t.size),
               **self.meta, "verdict": verdict.to_dict(), "metrics": self.metrics.to_dict(),
               "versions": package_versions(), "save_id": save_id}
        text = json.dumps(to_jsonable(doc), indent=2) + "\n"
        npz_tmp = write_temp(out / NPZ, lambda fh: np.savez_compressed(fh, **arrays))
        try:
            json_tmp = write_temp(out / JSON, lambda fh: fh.write(text.encode("utf-8")))
        except BaseException:
            npz_tmp.unlink(missing_ok=True)
            raise
        commit_temps([(npz_tmp, out / NPZ), (json_tmp, out / JSON)])
        return out

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> SimulationResult:
        """Read a result written by :meth:`save`.

        Args:
            directory: the result directory.

        Returns:
            The result.

        Raises:
            ResultNotFoundError: no ``result.npz``/``result.json`` there.
            CorruptResultError: unreadable, not regular files, too large, arrays declared
                above :data:`~fixedtime_robot.files.npz.MAX_ARRAY_BYTES` (refused before
                loading), not real numbers (a complex ``q``), of the wrong shapes, times that
                are not finite, are negative, do not increase or pass :data:`MAX_DURATION`,
                or a ``result.json`` not of :data:`RESULT_JSON_SCHEMA`.
        """
        d = Path(directory)
        if not (d / NPZ).is_file() or not (d / JSON).is_file():
            raise ResultNotFoundError(
                f"no result in {d}: expected {NPZ} and {JSON} (written by "
                "`fixedtime-robot simulate --out DIR`)"
            )
        names = (*ARRAYS, "tau_max", *MEASURED, "tau_friction", "save_id")
        # the sizes the archive declares are checked before a byte of an array is allocated
        declared = declared_arrays(d / NPZ, "damaged result", error=CorruptResultError,
                                   allowed=("save_id",))
        missing = [k for k in (*ARRAYS, "tau_max") if k not in declared]
        if missing:
            raise CorruptResultError(f"damaged result in {d}: {NPZ} lacks {missing}")
        _check_shapes({k: v.shape for k, v in declared.items() if k in names[:-1]}, d)
        arrays = load_npz(d / NPZ, names, "damaged result", error=CorruptResultError)
        npz_id = str(arrays.pop("save_id")) if "save_id" in arrays else None
        # float64 records whatever real dtype was stored (Pinocchio takes no float16 or int q)
        arrays = {k: v.astype(np.float64, copy=False) for k, v in arrays.items()}
        _check_times(arrays["t"], d)
        doc = load_document(d / JSON, "damaged result", error=CorruptResultError,
                            max_bytes=MAX_JSON_BYTES)
        if not isinstance(doc, dict):
            raise CorruptResultError(f"damaged result in {d}: {JSON} holds a "
                                     f"{type(doc).__name__}, not an object")
        if doc.pop("save_id", None) != npz_id:
            raise CorruptResultError(f"mismatched result in {d}: {NPZ} and {JSON} come from "
                                     "different saves; re-run the simulation")
        check_document(doc, RESULT_JSON_SCHEMA, f"damaged result {d / JSON}",
                       CorruptResultError)
        status, message = doc.pop("status", "completed"), doc.pop("message", "")
        for key in ("metrics", "versions", "samples"):
            doc.pop(key, None)
        verdict = doc.pop("verdict", None)  # absent in a file saved before verdicts: judged
        try:
            return cls(**arrays, status=str(status), message=str(message), meta=doc,
                       verdict=None if verdict is None else Verdict.from_dict(verdict))
        except InvalidArgumentError as exc:
            raise CorruptResultError(f"damaged result in {d}: {JSON}: {exc}") from None


def _check_shapes(shapes: dict[str, tuple[int, ...]], d: Path) -> None:
    """``t`` (N,), every other record (N, n), ``tau_max`` (n,): from the shapes the archive
    declares, before loading."""
    t, q = shapes["t"], shapes["q"]
    if len(t) != 1 or t[0] < 1 or len(q) != 2:
        raise CorruptResultError(f"damaged result in {d}: t must be (N,) and q (N, n) numbers, "
                                 f"got {t} and {q}")
    N, n = t[0], q[1]
    wrong = [f"{k} {shapes[k]}" for k in (*ARRAYS[1:], *MEASURED, "tau_friction")
             if k in shapes and shapes[k] != (N, n)]
    if shapes["tau_max"] != (n,):
        wrong.append(f"tau_max {shapes['tau_max']}")
    if wrong:
        raise CorruptResultError(f"damaged result in {d}: expected ({N}, {n}) arrays and "
                                 f"tau_max ({n},), got {', '.join(wrong)}")


def _check_times(t: np.ndarray, d: Path) -> None:
    """Sample times: finite, from 0 on, strictly increasing, at most :data:`MAX_DURATION`."""
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)):
        k = int(np.flatnonzero(~np.isfinite(t))[0])
        raise CorruptResultError(f"damaged result in {d}: t[{k}] = {t[k]} is not a finite "
                                 "time")
    if t[0] < 0:
        raise CorruptResultError(f"damaged result in {d}: t[0] = {t[0]:g} s is negative; "
                                 "times start at 0")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise CorruptResultError(f"damaged result in {d}: times must increase, got t[{k}] = "
                                 f"{t[k]:g} s then t[{k + 1}] = {t[k + 1]:g} s")
    if t[-1] > MAX_DURATION:
        raise CorruptResultError(f"damaged result in {d}: t[-1] = {t[-1]:g} s is past the "
                                 f"{MAX_DURATION:g} s a result may last")
