r"""A simulated robot behind ROS 2 topics, for the ``ros2`` backend (``pip install -e
".[ros2]"``).

``python -m fixedtime_robot.hardware.ros2_sim URDF --controller-file F [--adds-gravity]``
serves the package's own plant (:class:`~fixedtime_robot.hardware.plants.SimBackend`: the URDF's
dynamics by RK4) as a ros2_control hardware loop with a ``joint_state_broadcaster`` and a
``JointGroupEffortController`` would:

- every period ``dt`` (the controller file's, or ``--dt``) of the wall clock it runs
  ros2_control's cycle: *read* the state, *update* (publish it as a ``sensor_msgs/JointState``
  on ``/joint_states``, ``--state-topic``, with ``header.stamp`` the simulated time, the
  start's wall time plus :math:`k\,dt`; take the newest effort command), *write* (integrate the
  plant over the period with that command held: a zero-order hold). Commands
  (``std_msgs/Float64MultiArray`` on ``/effort_controller/commands``, ``--command-topic``; a
  message of the wrong length is ignored, as ros2_control's forward command controller does)
  are received between the cycles. So the answer to state :math:`k` acts from cycle
  :math:`k+1` on, one period after the state was read (``--realism-set delay=1`` in the sim
  backend's terms), and an answer that misses the next cycle acts a period later still;
- ``--adds-gravity``: it adds the plant's own :math:`g(q)` to the command, as a hardware
  interface that compensates gravity would; otherwise the command is applied as it is;
- before the first command the arm stands still at its start (the controller file's, or
  ``--q0``) with its brakes on; when no command has come for ``--brake-after`` seconds
  (default 0.1) the brakes go on again (velocity zeroed, pose kept), as a hardware interface's
  command timeout would, until the next command; ``--brake-after 0``: never (the last
  command stays applied);
- QoS reliable, keep last, depth 1 (:func:`~fixedtime_robot.hardware.ros2_io.control_qos`);
- ``--omit-joint``, ``--extra-joint`` and ``--reverse`` change what the states name, to test
  the backend's mapping by name.

It prints ``READY <state topic> <command topic> <dt> <startup s>`` once it publishes, and stops
on SIGTERM or SIGINT, printing ``STOPPED states=... commands=... late=... bad=... brakes=...
rate=...Hz rtt_p50=...ms rtt_p99=...ms wall=...s``: the states it published, the commands it
received (of the right length), the periods in which no command came before the next state
(a command applied late or not at all), the commands of the wrong length, the command
timeouts, the publishing rate, and the time from publishing a state to the first command
after it (the round trip, when it came within the period).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import Any

import numpy as np

__all__ = ["main"]


def _parse(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m fixedtime_robot.hardware.ros2_sim",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("robot", help="URDF path or bundled name (panda, ur5, ...)")
    ap.add_argument("--controller-file", metavar="F.json",
                    help="its dt is the publishing period, its start the arm's")
    ap.add_argument("--dt", type=float, help="the period [s] (default the controller file's)")
    ap.add_argument("--q0", help="start positions [rad], comma separated (default the "
                    "controller file's start)")
    ap.add_argument("--adds-gravity", action="store_true",
                    help="add the plant's g(q) to each command (a gravity-compensating "
                    "hardware interface)")
    ap.add_argument("--state-topic", default="/joint_states")
    ap.add_argument("--command-topic", default="/effort_controller/commands")
    ap.add_argument("--brake-after", type=float, default=0.1, metavar="S",
                    help="brakes on after S seconds without a command (0: never)")
    ap.add_argument("--omit-joint", action="append", default=[], metavar="NAME",
                    help="leave this joint out of the states")
    ap.add_argument("--extra-joint", action="append", default=[], metavar="NAME",
                    help="add this joint (at 0) to the states")
    ap.add_argument("--reverse", action="store_true", help="name the joints in reverse order")
    ap.add_argument("--lock", action="append", default=None, metavar="JOINT",
                    help="lock a joint (default: the bundled robot's, e.g. Panda's fingers)")
    return ap.parse_args(argv)


def _plant(args: argparse.Namespace) -> tuple[Any, float, np.ndarray]:
    """The robot, the period [s] and the start ``q0`` [rad]."""
    from ..exceptions import InvalidArgumentError
    from ..sim.spec import RunSpec

    spec = RunSpec(args.robot, lock_joints=args.lock, controller_file=args.controller_file)
    if args.controller_file is not None:
        from ..sim.build import build_run

        run = build_run(spec.replace(dt=spec.controller_file.dt))
        robot, dt, q0 = run.robot, run.dt, run.q0
    else:
        robot, dt, q0 = spec.load_robot(), None, None
    dt = args.dt if args.dt is not None else dt
    if dt is None or not (np.isfinite(dt) and dt > 0):
        raise InvalidArgumentError(f"give --controller-file or --dt > 0 s, got dt = {dt}")
    if args.q0 is not None:
        q0 = np.array([float(x) for x in args.q0.split(",")])
    if q0 is None:
        lo, hi = robot.position_limits
        q0 = np.clip(np.zeros(robot.n), lo, hi)
    return robot, float(dt), np.asarray(q0, dtype=float)


def main(argv: list[str] | None = None) -> int:
    """Serve the plant until SIGTERM or SIGINT.

    Returns:
        0, or 2 on bad input (one line on stderr).
    """
    t_start = time.perf_counter()
    args = _parse(argv)
    stop = {"flag": False}

    def _stop(signum: int, frame: Any) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    from ..exceptions import FixedTimeRobotError

    try:
        robot, dt, q0 = _plant(args)
        from .ros2_io import RosNode

        ros = RosNode("fixedtime_robot_sim", loopback=True)  # a service: 127.0.0.1 only
    except FixedTimeRobotError as exc:
        print(f"ros2_sim: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    try:
        return _serve(args, ros, robot, dt, q0, stop, t_start)
    finally:
        ros.close()


def _serve(args: argparse.Namespace, ros: Any, robot: Any, dt: float, q0: np.ndarray,
           stop: dict[str, bool], t_start: float) -> int:
    """The publishing loop (module docstring)."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from ..model.dynamics import Dynamics
    from .plants import SimBackend
    from .ros2_io import control_qos

    plant = SimBackend(robot, dt, q0=q0)
    plant.connect()
    n, names = robot.n, list(robot.joint_names)
    keep = [i for i, j in enumerate(names) if j not in args.omit_joint]
    if args.reverse:
        keep = keep[::-1]
    out_names = [names[i] for i in keep] + list(args.extra_joint)
    pad = [0.0] * len(args.extra_joint)
    gravity = Dynamics(robot.model).gravity if args.adds_gravity else None
    cmd: dict[str, Any] = {"tau": None, "answered": True, "sent": 0.0, "at": 0.0}
    rtt: list[float] = []
    counts = {"commands": 0, "bad": 0, "late": 0, "pending": 0, "brakes": 0}

    def on_command(msg: Any) -> None:
        now = time.perf_counter()
        if len(msg.data) != n:
            counts["bad"] += 1
            return
        cmd["tau"], cmd["at"] = np.asarray(msg.data, dtype=float), now
        counts["commands"] += 1
        counts["late"] += counts["pending"]  # periods without an answer, before this one
        counts["pending"] = 0
        if not cmd["answered"]:
            rtt.append(now - cmd["sent"])
            cmd["answered"] = True

    node = ros.node
    pub = node.create_publisher(JointState, args.state_topic, control_qos())
    node.create_subscription(Float64MultiArray, args.command_topic, on_command, control_qos())
    epoch = time.time_ns()
    dt_ns = int(round(dt * 1e9))
    print(f"READY {args.state_topic} {args.command_topic} {dt:g} "
          f"{time.perf_counter() - t_start:.3f}", flush=True)
    k = 0
    begin = nxt = time.perf_counter()
    while not stop["flag"]:
        # ros2_control's cycle: read() the state, update() (the broadcaster publishes it, the
        # effort controller takes the newest command), write() that command for the period
        st = plant.read_state()
        if cmd["tau"] is not None and 0 < args.brake_after < time.perf_counter() - cmd["at"]:
            cmd["tau"] = None  # the command timeout: brakes on
            plant.hold()
            counts["brakes"] += 1
        latched = cmd["tau"]
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(epoch + k * dt_ns, 10**9)
        msg.name = out_names
        msg.position = [float(st.q[i]) for i in keep] + pad
        msg.velocity = [float(st.v[i]) for i in keep] + pad
        if latched is not None and not cmd["answered"]:
            counts["pending"] += 1
        cmd["answered"], cmd["sent"] = False, time.perf_counter()
        pub.publish(msg)
        if latched is not None:
            if not plant.active:
                plant.start()
            plant.write_torque(latched if gravity is None else latched + gravity(plant.q))
        else:
            plant.write_torque(np.zeros(n))  # the brakes: time passes, the arm stays
        k += 1
        nxt += dt
        while not stop["flag"] and (left := nxt - time.perf_counter()) > 0:
            ros.executor.spin_once(timeout_sec=max(left - 4e-4, 0.0))  # it overshoots
        if time.perf_counter() > nxt + dt:  # late: no burst of short periods after it
            nxt = time.perf_counter()
    wall = time.perf_counter() - begin
    p50, p99 = (np.percentile(rtt, [50, 99]) * 1e3) if rtt else (float("nan"),) * 2
    print(f"STOPPED states={k} commands={counts['commands']} late={counts['late']} "
          f"bad={counts['bad']} brakes={counts['brakes']} rate={k / wall:.1f}Hz "
          f"rtt_p50={p50:.3f}ms rtt_p99={p99:.3f}ms wall={wall:.3f}s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
