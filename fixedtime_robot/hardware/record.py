"""The record of a robot run: the controlled phase and the safe stop in ``simulate``'s format
(:class:`~fixedtime_robot.sim.results.SimulationResult`), the wall-clock timing, and what was
sent (:class:`RobotRun`)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..controllers.base import Controller
from ..files.manifest import replace_result
from ..files.outputs import atomic_write
from ..sim.results import SimulationResult
from ..sim.verdict import judge
from ..trajectories import Trajectory
from .backend import Backend
from .safety import STATUS, SafetyLimits
from .timing import TimingReport

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = ["RobotRun", "EXIT_CODE", "RUN_FILES", "recorded_rows", "robot_run"]

Array = NDArray[np.float64]

#: the exit code of each result status (the command line's table): a run that reached its end
#: exits 0 whether it settled or not (``--settle-by`` makes not settling an exit 1)
EXIT_CODE = {"settled": 0, "not-settled": 0, "completed": 0, "interrupted": 130}
#: the files a robot run writes in its directory (``stop/``: only after a safe stop)
RUN_FILES = ("result.npz", "result.json", "timing.npz", "stop/result.npz", "stop/result.json")


@dataclass
class RobotRun:
    """The record of one robot run.

    Attributes:
        result: the controlled phase, the format of ``simulate`` (its status and message say
            how it ended; ``meta["safety"]`` holds the reason).
        stop: the safe stop (same format; ``q_des`` is the pose it held), or None.
        timing: the wall-clock timing of the controlled phase.
        tau_sent: the torque written to the robot [N m] ``(N, n)``.
        reason: why it ended (:data:`~fixedtime_robot.hardware.safety.REASONS`).
    """

    result: SimulationResult
    stop: SimulationResult | None
    timing: TimingReport
    tau_sent: Array
    reason: str

    @property
    def exit_code(self) -> int:
        """0 reached its end (settled or not), 130 interrupted, 1 any other stop (the README's
        table)."""
        return EXIT_CODE.get(self.result.status, 1)

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """``result.npz`` + ``result.json`` (as ``simulate``), ``stop/`` (the safe stop) and
        ``timing.npz`` (periods, work per cycle, the torque sent), each written atomically; the
        files of a previous run there that this one did not write are removed
        (:func:`~fixedtime_robot.files.manifest.replace_result`).

        Args:
            directory: the result directory.

        Returns:
            The directory.

        Raises:
            OutputPathError: a file cannot be written (a full disk, ...; one line naming it).
        """
        out = self.result.save(directory)
        written = [out / "result.npz", out / "result.json"]
        if self.stop is not None:
            self.stop.save(out / "stop")
            written += [out / "stop" / "result.npz", out / "stop" / "result.json"]
        arrays = {"periods": self.timing.periods, "work": self.timing.work,
                  "tau_sent": self.tau_sent, "dt": np.array(self.timing.dt)}
        written.append(atomic_write(out / "timing.npz",
                                    lambda fh: np.savez_compressed(fh, **arrays)))
        # the whole record: a previous run's stop/ (or any other file of it) does not stay
        replace_result(out, written, "run", legacy=RUN_FILES)
        return out


def recorded_rows(rec: dict[str, Array], k: int, reference: Trajectory, T: Array, grid: Array,
                  RQ: Array, RV: Array, RA: Array) -> dict[str, Array]:
    """The first ``k`` records, with the reference at the recorded times (the precomputed rows
    ``RQ, RV, RA`` on the grid ``k dt`` when the times are on it)."""
    out = {key: x[:k] for key, x in rec.items()}
    if k and np.allclose(T[:k], grid[:k], rtol=0.0, atol=1e-9 * grid[1]):
        out["rq"], out["rv"], out["ra"] = RQ[:k], RV[:k], RA[:k]
    else:
        r = reference(T[:k])
        n = RQ.shape[1]
        out["rq"], out["rv"], out["ra"] = (np.asarray(x, dtype=float).reshape(k, n) for x in r)
    return out


def robot_run(r: dict[str, Array], T: Array, k: int, reason: str, detail: str,
              controller: Controller, reference: Trajectory, backend: Backend,
              safety: SafetyLimits, timing: TimingReport, stop: dict[str, Any] | None,
              meta: dict[str, Any] | None, duration: float, wall_time: float, *,
              model: pin.Model | None = None) -> RobotRun:
    """The :class:`RobotRun` of a finished loop: both results in ``simulate``'s format, judged
    as ``simulate`` judges a run (:mod:`~fixedtime_robot.sim.verdict`): one that reached its end
    is ``"settled"`` or ``"not-settled"``.

    Args:
        r: the records of :func:`recorded_rows`.
        T: the robot times [s] ``(N,)`` (the first ``k`` recorded).
        k: the samples recorded.
        reason: why the loop ended.
        detail: the watchdog's one line on it.
        controller: the law.
        reference: the reference run.
        backend: the backend.
        safety: the limits used.
        timing: the wall-clock timing.
        stop: the safe stop's rows, note and hold pose, or None.
        meta: the run's metadata (robot, scenario, bounds...).
        duration: the duration asked for [s].
        wall_time: the loop's wall time [s].
        model: the arm's URDF model, for the verdict's equivalent disturbance (None: loaded
            again from ``meta["robot"]`` when needed).

    Returns:
        The record.
    """
    n = backend.n
    status = STATUS[reason]
    t_end = float(T[k - 1]) if k else 0.0
    if reason == "completed":
        message = f"ran {k} samples to t = {t_end:.4g} s"
    else:
        message = f"stopped ({reason}) at t = {t_end:.4g} s: {detail}; kept the {k} samples " \
                  "before"
    stop_info: dict[str, Any] = {"reason": reason, "detail": detail or None,
                                 "limits": safety.to_dict()}
    stop_res = None
    if stop is not None:
        rows = stop["rows"]
        stop_info.update(note=stop["note"], ignored_interrupts=stop["ignored_interrupts"])
        if rows:
            ts = np.array([r[0] for r in rows])
            qs, vs, taus, wants = (np.array([r[i] for r in rows]) for i in range(1, 5))
            q_hold = np.broadcast_to(qs[-1] if stop["q_rest"] is None else stop["q_rest"],
                                     qs.shape).copy()
            stop_info.update(duration=float(ts[-1] - ts[0]), v_start=float(np.abs(vs[0]).max()),
                             v_end=float(np.abs(vs[-1]).max()))
            stop_res = SimulationResult(
                t=ts, q=qs, v=vs, q_des=q_hold, v_des=np.zeros_like(vs), a_des=np.zeros_like(vs),
                tau=taus, tau_cmd=wants, e=qs - q_hold, s=np.zeros_like(vs),
                tau_max=np.asarray(backend.limits.tau_max, float),
                status="completed", message=f"safe stop after {reason}: {stop['note']}",
                meta={"controller": "safe-stop", "dt": backend.period, "backend":
                      backend.describe(), "safety": stop_info})
            stop_res.status = stop_res.verdict.kind  # at rest in the held pose, or not
    info = {"controller": controller.name, "gains": controller.params, "dt": backend.period,
            "substeps": 1, "duration": duration,
            "tau_max": np.asarray(backend.limits.tau_max, float),
            "q0": r["q"][0] if k else np.full(n, np.nan), "v0": r["v"][0] if k else
            np.full(n, np.nan), "reference": reference.to_dict(), "disturbance": None,
            "diagnostics": controller.diagnostics(), "wall_time": wall_time,
            **(meta or {}), "backend": backend.describe(), "safety": stop_info,
            "timing": timing.to_dict()}
    tau_max = np.asarray(backend.limits.tau_max, float)
    e = r["q"] - r["rq"]
    verdict = judge(T[:k], e, tau_cmd=r["tc"], tau_max=tau_max, tau=r["tau"], q=r["q"],
                    v=r["v"], status=status, message=message, meta=info,
                    controller=controller, model=model)
    if status == "completed":  # it reached its end: the verdict says how
        status, message = verdict.kind, f"{message}; {verdict.line()}"
    result = SimulationResult(t=T[:k], q=r["q"], v=r["v"], q_des=r["rq"], v_des=r["rv"],
                              a_des=r["ra"], tau=r["tau"], tau_cmd=r["tc"], e=e, s=r["s"],
                              tau_max=tau_max, status=status, message=message, meta=info,
                              q_meas=r["qm"], v_meas=r["vm"], verdict=verdict)
    return RobotRun(result, stop_res, timing, r["sent"], reason)
