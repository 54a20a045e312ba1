"""``fixedtime-robot run ROBOT --backend sim|mujoco|franka|ur --controller-file F``: a controller
file's law on a robot (or a simulator behind the same protocol), with a live status line, a
timing report and a safe stop; the result is saved in ``simulate``'s format."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ..files.manifest import touched
from ..files.outputs import check_output_dir, write_error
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
    _add_ros2(p)
    p.add_argument("--dry-run", action="store_true",
                   help="connect and read the state, command nothing")
    for flag, (_, kind, text) in SAFETY.items():
        p.add_argument(flag, type=kind, help=text)
    p.add_argument("--rt-priority", type=common.PRIORITY, default=0, metavar="P",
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


def _add_ros2(p: argparse.ArgumentParser) -> None:
    """The ros2 backend's options (docs/hardware.md, ROS 2)."""
    p.add_argument("--state-topic", help="ros2: the sensor_msgs/JointState topic (default "
                   "/joint_states)")
    p.add_argument("--command-topic", help="ros2: the JointGroupEffortController's "
                   "Float64MultiArray topic (default /effort_controller/commands)")
    p.add_argument("--command-joints", metavar="J1,J2,...", help="ros2: the effort "
                   "controller's joint order (default the URDF's)")
    p.add_argument("--robot-adds-gravity", action="store_true", default=None,
                   help="ros2: the hardware interface adds g(q) itself (the loop then sends "
                   "tau - g0(q)); default: it applies the effort as it is")
    p.add_argument("--reference-topic", metavar="TOPIC", help="take the reference from one "
                   "trajectory_msgs/JointTrajectory on this topic (ros2 extra; checked as a CSV)")


def _spec(a: argparse.Namespace) -> RunSpec:
    spec = RunSpec(a.robot, armature=common.parse_armature(a.armature),
                   lock_joints=common.locks(a.lock), balance_inertia=a.balance_inertia,
                   package_dirs=tuple(a.package_dir or ()), reference=a.reference,
                   duration=a.duration, controller_file=a.controller_file,
                   payload=common.payload(a))
    if a.reference_topic is None:
        return spec
    from ..exceptions import InvalidArgumentError
    from ..hardware.ros2_io import reference_from_topic

    if a.reference is not None:
        raise InvalidArgumentError("give --reference or --reference-topic, not both")
    return spec.replace(reference=reference_from_topic(a.reference_topic,
                                                       spec.load_robot().joint_names))


def _options(a: argparse.Namespace) -> dict[str, Any]:
    ros2 = {"state_topic": a.state_topic, "command_topic": a.command_topic,
            "adds_gravity": a.robot_adds_gravity,
            "joints": a.command_joints.split(",") if a.command_joints else None}
    given = [k for k, v in ros2.items() if v is not None]
    if given and a.backend != "ros2":
        from ..exceptions import InvalidArgumentError

        flag = {"adds_gravity": "robot_adds_gravity", "joints": "command_joints"}.get(
            given[0], given[0])
        raise InvalidArgumentError(f"--{flag.replace('_', '-')} is for the ros2 backend, not "
                                   f"{a.backend}")
    if a.backend == "sim":
        return {"realism": common.realism(a)}
    if a.realism or a.realism_set:
        from ..exceptions import InvalidArgumentError

        raise InvalidArgumentError(f"--realism is for the sim backend; the {a.backend} "
                                   "backend is real")
    if a.backend == "ros2":
        return {**ros2, "state_timeout": a.deadline}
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
        interrupted (SIGINT, SIGTERM, SIGHUP or SIGQUIT: the first one is a safe stop, any
        later one is counted, not obeyed, until the record is written), 2 when ``out`` could
        not be written (a full disk, ...): the record, kept in memory, is then written to a
        fresh directory in the temporary directory (else the home or working directory),
        named on stderr.

    Raises:
        OutputPathError: the record could be written nowhere (the line says where it was
            tried).
        InfeasibleReferenceError: the reference needs more than the envelope allows (checked
            before the backend connects;
            :func:`~fixedtime_robot.hardware.session.check_feasible`).
    """
    from ..hardware.record import RUN_FILES
    from ..hardware.session import run_robot
    from .simulate import summary

    limits = _file_rate(spec, _limits(safety or {}))
    out_dir = Path(out or f"results/{spec.robot_name}-run-{backend}")
    check_output_dir(out_dir, "--out", touched(out_dir, RUN_FILES))
    if spec.payload is not None and (options or {}).get("realism") is not None:
        from ..sim.build import warn_payload_outside  # the payload the sim backend carries

        warn_payload_outside(spec.payload, options["realism"])
    tty = sys.stderr.isatty()

    def status(s: Any) -> None:
        try:
            print(("\r" if tty else "") + s.line(), end="" if tty else "\n", file=sys.stderr,
                  flush=True)
        except OSError:  # the terminal went away (SIGHUP follows): the loop goes on to its stop
            pass

    with _one_interrupt() as settle:  # the first signal stops the robot safely; the record
        # is saved and said: a later signal is counted, not raised, until the verdict is out
        rr = run_robot(spec, backend, host=host, safety=limits, relative=relative,
                       on_status=None if quiet else status, priority=priority, feasible=True,
                       **(options or {}))
        settle()  # the robot holds: no signal cuts the record or its report short
        saved, failed_write = _save(rr, out_dir)  # before any print: the terminal may be gone
        if tty and not quiet:
            print(file=sys.stderr)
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
        print(f"wrote {saved}/result.npz, result.json, timing.npz"
              + (", stop/" if rr.stop is not None else ""))
        sys.stdout.flush()  # what was printed, then the stop line, then the verdict
        if failed_write is not None:
            print(f"{common.PROG}: error: {failed_write}; the record was saved in {saved} "
                  "instead", file=sys.stderr)
        if rr.exit_code == 130:
            print(f"{common.PROG}: interrupted: {res.message}; saved in {saved}", file=sys.stderr)
        elif rr.exit_code:
            print(f"{common.PROG}: {res.message}", file=sys.stderr)
        failed = None if rr.exit_code else common.settle_by_failure(res.verdict, settle_by)
        if failed:
            print(failed, file=sys.stderr)
        sys.stderr.flush()
        print(res.verdict.line(), flush=True)  # the last line: the verdict, stop or not
        if failed_write is not None:
            return 2
        return 1 if failed else rr.exit_code


#: the signals that end a command (the command line raises KeyboardInterrupt on each)
_STOP_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")
                      if hasattr(signal, n))


@contextlib.contextmanager
def _one_interrupt() -> Iterator[Callable[[], None]]:
    """The first signal that ends the command raises KeyboardInterrupt (the loop's safe stop);
    any after it is counted, not raised: the stop, the record, its writing and what is said of
    it are not cut short (SIGKILL still ends the process).

    Yields:
        What the caller calls once the robot is at rest and the record made: from then on
        every signal is counted, not raised, to the end of the block.
    """
    came: list[int] = []
    saved: dict[int, Any] = {}

    def later(signum: int, frame: Any) -> None:
        came.append(signum)

    def settle() -> None:
        for other in saved:
            signal.signal(other, later)

    def first(signum: int, frame: Any) -> None:
        came.append(signum)
        settle()
        raise KeyboardInterrupt("Ctrl-C" if signum == signal.SIGINT else
                                signal.Signals(signum).name)

    try:
        for signum in _STOP_SIGNALS:
            if signal.getsignal(signum) is not signal.SIG_IGN:  # nohup's SIGHUP stays ignored
                saved[signum] = signal.signal(signum, first)
    except ValueError:  # not the main thread: the caller's handlers stay
        pass
    try:
        yield settle
    finally:
        for signum, handler in saved.items():
            signal.signal(signum, handler)


def _fallbacks() -> list[Path]:
    """Where a record goes when its ``--out`` cannot be written: the temporary directory (often
    another file system), the home directory, the working directory."""
    import tempfile

    return [Path(tempfile.gettempdir()), Path.home(), Path.cwd()]


def _save(rr: Any, out_dir: Path) -> tuple[Path, str | None]:
    """Write the record (kept in memory until now) in ``out_dir``, else in a fresh directory of
    a fallback place (:func:`_fallbacks`), named.

    Returns:
        Where it was saved, and the one line of the failed write (None when ``out_dir`` took
        it).

    Raises:
        OutputPathError: it could be written nowhere (the record is lost; the line says where
            it was tried).
    """
    import tempfile

    from ..exceptions import OutputPathError

    try:
        return rr.save(out_dir), None
    except OSError as exc:
        why = str(write_error(out_dir, exc))
    tried = []
    for base in _fallbacks():
        try:
            fallback = Path(tempfile.mkdtemp(prefix=f"{out_dir.name}-", dir=base))
            return rr.save(fallback), why
        except OSError as exc:
            tried.append(f"{base} ({getattr(exc, 'strerror', None) or exc})")
    raise OutputPathError(f"{why}; no fallback could be written either: "
                          f"{'; '.join(tried)}; the record is lost")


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
