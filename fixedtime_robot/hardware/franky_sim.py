"""Serve a simulated FR3 with franky-sim on one loopback address, for the franka backend.

``python -m fixedtime_robot.hardware.franky_sim [--host 127.0.0.1]`` (``pip install -e
".[franka-sim]"``) prints ``READY <host> <startup s>`` once a libfranka client may connect, and
stops on SIGTERM or SIGINT (printing ``STOPPED ticks=... rate=...Hz``). Run it in its own
process: pylibfranka keeps the GIL while libfranka waits for the Connect answer, which a
server in the same process could then never send (docs/hardware.md).

Why not franky-sim's own ``franky-sim`` command (version 1.0.4, pinned by the extra):

- with its default ``--simulator auto`` it loads the first ``*_simulator`` module it lists, and
  crashes ("Simulator genesis could not be loaded.") when that is genesis and genesis is not
  installed: this launcher asks for MuJoCo;
- it binds each client's UDP socket to 0.0.0.0: this launcher binds it to ``--host``;
- it stops only on KeyboardInterrupt (a background process of a non-interactive shell ignores
  SIGINT), and says nothing machine-readable when it is ready.

franky-sim adds :math:`g(q)` itself (like the robot), runs its MuJoCo FR3 with joint friction,
damping and rotor inertia (0.195 kg m^2 on joints 1-4, 0.074 on 5-7) that it does not
compensate, and serves one client at a time. On two shared cores it ticks at 230-700 Hz rather
than 1 kHz; its robot time advances 1 ms per state regardless.
"""

from __future__ import annotations

import argparse
import signal
import socket
import sys
import time
from typing import Any

__all__ = ["main", "FR3_ARMATURE", "urdf_path"]

#: franky-sim's rotor inertia per joint [kg m^2] (its fr3.xml)
FR3_ARMATURE = (0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074)


def urdf_path() -> str:
    """The FR3 URDF franky-sim serves (``kGetRobotModel``): the arm to design for."""
    from franky_sim.urdf import URDF_PATH

    return str(URDF_PATH)


def _bind_udp_to_host() -> None:
    """franky-sim 1.0.4's ``_setup_udp_connection``, bound to the server's own address."""
    from franky_sim.franka_server import FrankaServer, NonBlockingReceiver

    def setup(self: Any, network_udp_port: int) -> None:
        self._FrankaServer__client_udp_port = network_udp_port
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.bind((self.hostname, 0))
        sock.setblocking(False)
        self._FrankaServer__udp_socket = sock
        self._FrankaServer__udp_receiver = NonBlockingReceiver(sock)
        self._FrankaServer__message_id = 0

    FrankaServer._setup_udp_connection = setup


def main(argv: list[str] | None = None) -> int:
    """Run the server until SIGTERM or SIGINT.

    Args:
        argv: ``--host`` (default 127.0.0.1; a loopback address).

    Returns:
        0.
    """
    t0 = time.perf_counter()
    ap = argparse.ArgumentParser(prog="python -m fixedtime_robot.hardware.franky_sim",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--host", default="127.0.0.1", help="loopback address to serve on")
    args = ap.parse_args(argv)
    if not args.host.startswith("127."):
        ap.error(f"--host must be a loopback address (127.x.y.z), got {args.host!r}")
    stop = {"flag": False}

    def _stop(signum: int, frame: Any) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        from franky_sim import SimulationServer
        from franky_sim.mujoco_simulator import MujocoSimulator
    except ImportError:
        print("franky-sim is not installed; install the optional extra: pip install -e "
              "\".[franka-sim]\"", file=sys.stderr)
        return 2
    _bind_udp_to_host()
    with MujocoSimulator(enable_visualization=False) as sim:
        robot = sim.add_robot()
        with SimulationServer(sim, hostname_candidates=[args.host]) as server:
            if robot.hostname != args.host:
                print(f"{args.host}:1337 is taken (franky-sim chose {robot.hostname}); stop "
                      "the other server first", file=sys.stderr)
                return 2
            print(f"READY {robot.hostname} {time.perf_counter() - t0:.3f}", flush=True)
            ticks, start = 0, time.perf_counter()
            while not stop["flag"]:
                server.run_once(1.0)
                ticks += 1
            wall = time.perf_counter() - start
            print(f"STOPPED ticks={ticks} wall={wall:.3f}s rate={ticks / wall:.1f}Hz",
                  flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
