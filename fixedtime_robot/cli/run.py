"""``fixedtime-robot run ROBOT --backend sim|mujoco|franka|ur --controller-file F``: a controller
file's law on a robot (or a simulator behind the same protocol), with a live status line, a
timing report and a safe stop; the result is saved in ``simulate``'s format."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..files.outputs import check_output_dir
from ..sim.spec import RunSpec
from . import common

__all__ = ["add_parser", "run", "dry"]

#: the safety options: flag -> (SafetyLimits field, type, help)
SAFETY = {
    "--deadline": ("deadline", common.POS_FLOAT,
                   "safe stop when two states are further apart than this [s] (default 20 "
                   "periods)"),
    "--error-bound": ("error_bound", common.BOUND, "safe stop when ||e|| exceeds this [rad] "
                      "(default 0.5)"),
    "--velocity-scale": ("velocity_scale", common.BOUND, "safe stop past this fraction of the "
                         "URDF's velocity limits (default 1)"),
    "--joint-margin": ("joint_margin", common.NONNEG_FLOAT, "safe stop this close to the URDF's "
                       "position limits [rad] (default 0.01)"),
    "--torque-scale": ("tau_scale", common.POS_FLOAT, "limit the torque to this fraction of "
                       "the robot's limits, in (0, 1] (default 1)"),
    "--torque-rate": ("dtau_max", common.BOUND, "torque-rate limit [N m/s] (default the "
                      "robot's: 1000 on a Franka, none on the simulators)"),
    "--start-tolerance": ("start_tolerance", common.BOUND, "refuse to start further than this "
                          "from the reference's start [rad] (default 0.2)"),
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``run``: the arm, a controller file, a backend, the motion, the safety limits."""
    from ..hardware.registry import BACKENDS

    p = sub.add_parser("run", help="run a controller file's law on a robot or simulator backend")
    common.add_robot(p)
    p.add_argument("--controller-file", required=True, metavar="FILE.json",
                   help=common.HELP["--controller-file"])
    p.add_argument("--backend", default="sim", choices=list(BACKENDS), help="; ".join(
        f"{e.name}: {e.summary}" for e in BACKENDS.values()) + " (default sim)")
    p.add_argument("--host", help="the robot's address (franka, ur)")
    common.add_duration(p, "of robot time (default: the scenario's, or the reference's end)")
    common._add(p, "--reference", metavar="FILE.csv")
    p.add_argument("--relative", action="store_true",
                   help="move the reference to start where the robot is")
    common.add_realism(p)
    common.add_payload(p)
    p.add_argument("--no-realtime", dest="realtime", action="store_false",
                   help="franka: accept a kernel without real-time scheduling (simulators)")
    p.add_argument("--dry-run", action="store_true",
                   help="connect and read the state, command nothing")
    for flag, (_, kind, text) in SAFETY.items():
        p.add_argument(flag, type=kind, help=text)
    p.add_argument("--rt-priority", type=common.NONNEG_INT, default=0, metavar="P",
                   help="run the loop under SCHED_FIFO at priority P, 1-99 (needs root or "
                   "CAP_SYS_NICE; default 0: the ordinary scheduler)")
    p.add_argument("--out", help="result directory (default results/ROBOT-run-BACKEND)")
    common.add_settle_by(p)
    common.add_progress(p)  # here: no live status line
    p.set_defaults(call=lambda a: (dry if a.dry_run else run)(
        _spec(a), a.backend, host=a.host, relative=a.relative,
        safety={f: getattr(a, flag.lstrip("-").replace("-", "_")) for flag, (f, _, _) in
                SAFETY.items()},
        options=_options(a), **({} if a.dry_run else {"out": a.out, "quiet": a.no_progress,
                                                      "priority": a.rt_priority,
                                                      "settle_by": a.settle_by})))


def _spec(a: argparse.Namespace) -> RunSpec:
    return RunSpec(a.robot, armature=common.parse_armature(a.armature), lock_joints=a.lock,
                   package_dirs=tuple(a.package_dir or ()), reference=a.reference,
                   duration=a.duration, controller_file=a.controller_file,
                   payload=common.payload(a))


def _options(a: argparse.Namespace) -> dict[str, Any]:
    if a.backend == "sim":
        return {"realism": common.realism(a)}
    if a.realism or a.realism_set:
        from ..exceptions import InvalidArgumentError

        raise InvalidArgumentError(f"--realism is for the sim backend; the {a.backend} "
                                   "backend is real")
    return {"realtime": a.realtime} if a.backend == "franka" else {}


def _limits(safety: dict[str, Any]) -> Any:
    from ..hardware.safety import SafetyLimits

    return SafetyLimits(**{k: v for k, v in safety.items() if v is not None})


def run(spec: RunSpec, backend: str, *, host: str | None = None, relative: bool = False,
        safety: dict[str, Any] | None = None, options: dict[str, Any] | None = None,
        out: str | None = None, quiet: bool = False, priority: int = 0,
        settle_by: str | float | None = None) -> int:
    """Run, print the live status, the timing report, the summary and, last, the verdict's
    line; save the result.

    Args:
        spec: the arm, its controller file, optionally a reference and a duration.
        backend: registry name.
        host: the robot's address.
        relative: start the reference where the robot is.
        safety: :class:`~fixedtime_robot.hardware.safety.SafetyLimits` fields (None: default).
        options: the backend's own options.
        out: the result directory.
        quiet: no live status line.
        priority: ``SCHED_FIFO`` priority of the loop (0: none).
        settle_by: ``"auto"`` (the stated time, else the end of the run) or a time [s]: a run
            not settled into its band by then exits 1; None: no check.

    Returns:
        0 when it reached its end (settled, or not settled without ``settle_by``), 1 a safety
        stop (the reason is printed and saved) or not settled by ``settle_by``, 130
        interrupted.

    Raises:
        InfeasibleReferenceError: the reference needs more than the envelope allows (checked
            before the backend connects;
            :func:`~fixedtime_robot.hardware.session.check_feasible`).
    """
    from ..hardware.session import run_robot
    from .simulate import summary

    limits = _file_rate(spec, _limits(safety or {}))
    files = ("result.npz", "result.json", "timing.npz", "stop")
    out_dir = Path(out or f"results/{spec.robot_name}-run-{backend}")
    check_output_dir(out_dir, "--out", files)
    if spec.payload is not None and (options or {}).get("realism") is not None:
        from ..sim.build import warn_payload_outside  # the payload the sim backend carries

        warn_payload_outside(spec.payload, options["realism"])
    tty = sys.stderr.isatty()

    def status(s: Any) -> None:
        print(("\r" if tty else "") + s.line(), end="" if tty else "\n", file=sys.stderr,
              flush=True)

    rr = run_robot(spec, backend, host=host, safety=limits, relative=relative,
                   on_status=None if quiet else status, priority=priority, feasible=True,
                   **(options or {}))
    if tty and not quiet:
        print(file=sys.stderr)
    rr.save(out_dir)
    res = rr.result
    print(f"{res.meta['robot']['name']} / {backend} / {res.meta['controller']} "
          f"({len(res.meta['tau_max'])} DOF, dt = {res.meta['dt']:g} s)")
    print(summary(res))
    print(rr.timing.describe())
    if rr.stop is not None:
        st = res.meta["safety"]
        print(f"safe stop: {st.get('note')}; {st.get('duration', 0.0):.3g} s from "
              f"{st.get('v_start', float('nan')):.3g} to {st.get('v_end', float('nan')):.3g} "
              "rad/s")
    print(f"wrote {out_dir}/result.npz, result.json, timing.npz"
          + (", stop/" if rr.stop is not None else ""))
    sys.stdout.flush()  # what was printed, then the stop line, then the verdict
    if rr.exit_code == 130:
        print(f"{common.PROG}: interrupted: {res.message}; saved in {out_dir}", file=sys.stderr)
    elif rr.exit_code:
        print(f"{common.PROG}: {res.message}", file=sys.stderr)
    failed = None if rr.exit_code else common.settle_by_failure(res.verdict, settle_by)
    if failed:
        print(failed, file=sys.stderr)
    sys.stderr.flush()
    print(res.verdict.line(), flush=True)  # the last line: the verdict, stop or not
    return 1 if failed else rr.exit_code


def _file_rate(spec: RunSpec, limits: Any) -> Any:
    """The limits, with the torque-rate limit of the envelope the controller file was
    designed inside (``design --envelope``/``--torque-rate``) when ``--torque-rate`` is not
    given: the run loop then enforces what the verification did (said in one line)."""
    import dataclasses

    cf = spec.controller_file
    env = (getattr(cf, "design", None) or {}).get("envelope") if cf is not None else None
    rate = (env or {}).get("torque_rate")
    if limits.dtau_max is not None or rate is None:
        return limits
    rate = tuple(rate) if isinstance(rate, list) else float(rate)
    print(f"{common.PROG}: the torque-rate limit of the controller file's {env['name']} "
          f"envelope: {rate} N m/s (--torque-rate to change it)", file=sys.stderr)
    return dataclasses.replace(limits, dtau_max=rate)


def dry(spec: RunSpec, backend: str, *, host: str | None = None, relative: bool = False,
        safety: dict[str, Any] | None = None, options: dict[str, Any] | None = None) -> int:
    """Connect, read the state, command nothing; say whether a run could start here.

    Returns:
        0 when the robot may start, 1 when it is too far from the reference's start.
    """
    from ..hardware.session import dry_run

    d = dry_run(spec, backend, host=host, relative=relative, safety=_limits(safety or {}),
                **(options or {}))
    dt = np.diff(d.t)
    print(f"{backend}: {d.backend} (nothing commanded)")
    print(f"read {d.t.size} states: q = {np.round(d.q[-1], 4).tolist()} rad, |v| <= "
          f"{np.abs(d.v).max():.3g} rad/s" + (f", robot time step {np.median(dt) * 1e3:.3g} ms"
                                              if dt.size else ""))
    print(f"the reference starts at {np.round(d.q_des0, 4).tolist()} rad: {d.message}")
    return 0 if d.start_ok else 1
