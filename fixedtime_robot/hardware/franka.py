r"""The ``franka`` backend: a Franka Research 3 through ``pylibfranka`` at 1 kHz
(``pip install -e ".[franka]"``).

One cycle is libfranka's own: ``readOnce()`` blocks until the robot's next state (the robot
is the clock, ``paced = True``), ``writeOnce(Torques)`` sends the torque for the next
millisecond. The robot's time is ``RobotState.time`` (its message counter in ms), so a skipped
cycle shows as a 2 ms step and a robot that stopped sending as a stale time.

**What the robot adds.** libfranka's ``Torques`` are "joint-level torques without gravity and
friction": the FCI adds :math:`g(q)` from its own model and compensates its motor friction.
The loop therefore sends :math:`\tau - \hat g(q)` (:mod:`~fixedtime_robot.hardware.loop`).
franky-sim adds gravity too (from the same FR3 model) but compensates no friction.

**Limits.** The FCI aborts a motion for a torque-rate step above 1000 N m/s
(``controller_torque_discontinuity``) or a torque past 87 N m (joints 1-4) / 12 N m (5-7),
and pylibfranka's ``writeOnce`` path filters and rate-limits nothing: the loop's limiters do.

**Connecting.** libfranka waits for the answer to its ``Connect`` request with no deadline,
holding the GIL (pylibfranka releases it nowhere), so a robot or simulator that accepts the TCP
connection but never answers hangs the process: a second client while another is connected
(the FCI and franky-sim serve one at a time), or a franky-sim server running in the same Python
process (it needs the GIL to answer). :func:`probe_connect` asks first, from Python, with a
timeout, and the backend refuses in one line when no answer comes.

**Holding.** :meth:`FrankaBackend.hold` sends a last ``Torques`` with ``motion_finished``: the
robot leaves torque control and holds its pose itself.
"""

from __future__ import annotations

import socket
import struct
import time
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidArgumentError
from .backend import BackendError, Compensation, RobotLimits, RobotState, require

if TYPE_CHECKING:
    from ..sim.build import Run

__all__ = ["FrankaBackend", "franka_from_run", "probe_connect", "FR3_TAU_MAX", "FR3_DTAU_MAX",
           "OPTIONS", "LIBFRANKA_VERSION"]

Array = NDArray[np.float64]

#: the FCI's torque limits [N m] and torque-rate limit [N m/s] (libfranka's docs)
FR3_TAU_MAX = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
FR3_DTAU_MAX = np.full(7, 1000.0)
#: the robot-server protocol version libfranka 0.21 speaks (libfranka-common kVersion)
LIBFRANKA_VERSION = 10
#: the backend's options besides ``host``
OPTIONS = ("realtime", "connect_timeout")
_PORT = 1337
_HEADER = struct.Struct("<III")  # command, command id, size (header included)


def probe_connect(host: str, timeout: float = 5.0, port: int = _PORT) -> float:
    """Send libfranka's ``Connect`` request and wait for the answer, with a timeout.

    The request is the one libfranka sends (command 0, protocol version
    :data:`LIBFRANKA_VERSION`); the connection is closed after the answer, as a failed
    libfranka client would.

    Args:
        host: the robot's address.
        timeout: how long to wait for the answer [s].
        port: the robot's TCP port.

    Returns:
        The time to the answer [s].

    Raises:
        BackendError: refused, unreachable, or no answer within ``timeout``.
    """
    t0 = time.perf_counter()
    udp = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # where the robot would stream to
    try:
        udp.bind(("127.0.0.1" if host.startswith("127.") else "", 0))
        sock = socket.create_connection((host, port), timeout=timeout)
    except OSError as exc:
        udp.close()
        raise BackendError(f"cannot reach a Franka at {host}:{port}: {exc.strerror or exc}; "
                           "check the address and that FCI is enabled (or the simulator "
                           "runs)") from None
    try:
        sock.settimeout(max(1e-3, timeout - (time.perf_counter() - t0)))
        body = struct.pack("<HH", LIBFRANKA_VERSION, udp.getsockname()[1])
        sock.sendall(_HEADER.pack(0, 0, _HEADER.size + len(body)) + body)
        got = b""
        while len(got) < _HEADER.size:
            chunk = sock.recv(64)
            if not chunk:
                raise BackendError(f"the Franka at {host} closed the connection without "
                                   "answering Connect")
            got += chunk
    except TimeoutError:
        raise BackendError(
            f"the Franka at {host} accepted the connection but did not answer Connect within "
            f"{timeout:g} s: another client is connected (the robot and franky-sim serve one "
            "at a time), or the simulator runs in this Python process (run it in its own)"
        ) from None
    finally:
        sock.close()
        udp.close()
    return time.perf_counter() - t0


class FrankaBackend:
    """A Franka through pylibfranka (module docstring).

    Args:
        host: the robot's (or franky-sim's) address.
        realtime: require a real-time kernel (libfranka's ``kEnforce``; False for a
            simulator on an ordinary kernel: ``kIgnore``).
        connect_timeout: how long :func:`probe_connect` waits [s].
        tau_max: torque limits [N m] ``(7,)`` (default the FCI's, or lower).
    """

    name = "franka"
    n = 7
    period = 1e-3
    paced = True
    adds = Compensation(gravity=True, friction="full",
                        note="the FCI adds g(q) and compensates its motor friction; franky-sim "
                        "adds g(q) only")

    def __init__(self, host: str, *, realtime: bool = True, connect_timeout: float = 5.0,
                 tau_max: Array | None = None) -> None:
        self.host, self.realtime, self.connect_timeout = host, bool(realtime), connect_timeout
        lim = FR3_TAU_MAX if tau_max is None else np.minimum(FR3_TAU_MAX, tau_max)
        self.limits = RobotLimits(lim, FR3_DTAU_MAX.copy())
        self.robot: Any = None
        self.ctrl: Any = None
        self.connect_s = float("nan")

    def connect(self) -> None:
        """Probe, then open libfranka's connection.

        Raises:
            BackendNotInstalledError: pylibfranka is not installed.
            BackendError: unreachable, no answer, or libfranka refused (its reason).
        """
        plf = require("pylibfranka", "franka", "franka")
        self.plf = plf
        self.connect_s = probe_connect(self.host, self.connect_timeout)
        cfg = plf.RealtimeConfig.kEnforce if self.realtime else plf.RealtimeConfig.kIgnore
        try:
            self.robot = plf.Robot(self.host, cfg)
        except plf.RealtimeException as exc:
            raise BackendError(f"libfranka: {exc}; on a simulator, pass --no-realtime") \
                from None
        except RuntimeError as exc:
            raise BackendError(f"libfranka could not connect to {self.host}: {exc}") from None

    def start(self) -> None:
        """Enter torque control (``start_torque_control``)."""
        try:
            self.ctrl = self.robot.start_torque_control()
        except RuntimeError as exc:
            raise BackendError(f"the Franka refused torque control: {exc}") from None

    def read_state(self) -> RobotState:
        """The robot's next state (blocks until it arrives in torque control)."""
        try:
            s = self.ctrl.readOnce()[0] if self.ctrl is not None else self.robot.read_once()
        except RuntimeError as exc:
            raise BackendError(f"the Franka stopped: {' '.join(str(exc).split())}") from None
        self.last = s
        return RobotState(s.time.to_sec(), np.array(s.q), np.array(s.dq))

    def write_torque(self, tau: Array) -> None:
        """``writeOnce(Torques(tau))``."""
        try:
            self.ctrl.writeOnce(self.plf.Torques(np.asarray(tau, dtype=float).tolist()))
        except (RuntimeError, ValueError) as exc:
            raise BackendError(f"the Franka stopped: {' '.join(str(exc).split())}") from None

    def hold(self) -> None:
        """A last ``Torques`` with ``motion_finished``: the robot holds its pose itself."""
        if self.ctrl is None:
            return
        last = self.plf.Torques([0.0] * 7)
        last.motion_finished = True
        try:
            self.ctrl.writeOnce(last)
        except RuntimeError as exc:
            raise BackendError(f"the Franka stopped: {' '.join(str(exc).split())}") from None
        finally:
            self.ctrl = None

    def measured_torque(self) -> tuple[Array, Array]:
        """The last state's ``tau_J`` (measured) and ``tau_J_d`` (commanded) [N m]: on a robot
        that adds gravity, ``tau_J - tau_J_d`` is what it added."""
        return np.array(self.last.tau_J), np.array(self.last.tau_J_d)

    def close(self) -> None:
        """Release libfranka's connection."""
        self.ctrl = None
        self.robot = None

    def describe(self) -> dict[str, Any]:
        """Host, period, what the robot adds, libfranka's version."""
        from importlib import metadata

        try:
            version = metadata.version("pylibfranka")
        except metadata.PackageNotFoundError:
            version = "not installed"
        return {"name": self.name, "host": self.host, "period": self.period,
                "adds": self.adds.to_dict(), "pylibfranka": version,
                "realtime": self.realtime, "connect_s": self.connect_s}


def franka_from_run(run: Run, *, host: str, realtime: bool = True,
                    connect_timeout: float = 5.0) -> FrankaBackend:
    """The ``franka`` backend of a run (its torque limits: the FCI's, or the URDF's if lower).

    Raises:
        InvalidArgumentError: the arm does not have 7 joints.
    """
    if run.robot.n != 7:
        raise InvalidArgumentError(f"the franka backend drives 7 joints, {run.robot.name} has "
                                   f"{run.robot.n}")
    return FrankaBackend(host, realtime=realtime, connect_timeout=connect_timeout,
                         tau_max=run.robot.effort_limit)
