r"""The ``ros2`` backend: an arm behind ROS 2 and ros2_control, through its topics
(``pip install -e ".[ros2]"``; ROS 2 Jazzy from the package index, no setup script).

**Topics.** It reads ``sensor_msgs/JointState`` on ``state_topic`` (default ``/joint_states``,
what ros2_control's ``joint_state_broadcaster`` publishes), mapped to the URDF's joints by
name: any order, extra joints ignored, a missing joint refused at connect, naming it. It writes
``std_msgs/Float64MultiArray`` effort commands to ``command_topic`` (default
``/effort_controller/commands``, a ros2_control ``JointGroupEffortController``), in the
controller's joint order (``joints``; default the URDF's order, which the YAML of
``docs/hardware.md`` lists).

**QoS** (:func:`~fixedtime_robot.hardware.ros2_io.control_qos`): reliable, keep last, depth 1,
on both topics: best effort lost 23-59 % of the messages here, and only the newest state or
command matters.

**Clock and period.** The backend is paced by the incoming states (``paced = True``):
:meth:`Ros2Backend.read_state` spins until a state newer than the last one arrives. The robot's
time is the message's ``header.stamp`` (the receive time when the stamp is zero). The period is
the controller file's ``dt``; at connect the backend reads ``state_topic`` for ``rate_window``
seconds and refuses a period (the 10th percentile of the stamps' steps: a state this process
missed only lengthens a step) further than ``rate_tolerance`` from ``dt``, naming both (``design
... --dt`` to match, or the controller manager's ``update_rate``). The rate the states arrive at
on this machine's clock is measured too and reported (``rate_hz``): on a loaded machine it is
below the robot's rate, and the loop then follows the states it gets (a state it missed shows as
a step of 2 dt in the robot's time).

**What the robot adds** is an option (``adds_gravity``), because it depends on the hardware
interface: a plain ros2_control effort interface (Gazebo, MuJoCo, most drivers) applies the
effort as it is (False, the default); one that compensates gravity itself (franka_ros2's FR3,
a UR's) adds :math:`g(q)`, and the loop then sends :math:`\tau - \hat g(q)`. The torque limits
are the URDF's effort limits; there is no rate limit of the robot's own (``--torque-rate``).

**Stale states.** When no new state comes for ``state_timeout`` seconds (the command line: the
``--deadline``), :meth:`read_state` returns the last state again, so the watchdog trips
(``deadline``, or ``stale-state`` after repeated reads of the same time) and the safe stop runs
through the same topics; a second wait without a state raises :class:`BackendError` (the safe
stop then holds at once).

**Holding.** A ``JointGroupEffortController`` has no hold of its own, and switching to a
position controller needs ``controller_manager``'s services, whose messages are not on the
package index. :meth:`Ros2Backend.hold` therefore leaves on the topic (the controller keeps its
last command) the static holding torque at the last pose: :math:`\hat g(q)`, or zero on a
robot that adds gravity.

**Position-only robots** (a ``JointTrajectoryController`` on position interfaces) are not
driven: the laws compute torques, and a position command would run the robot's own position
loop instead of the law, so such a run would test nothing of the controller. A
``JointTrajectory`` is accepted as the *reference* instead (``--reference-topic``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..exceptions import InvalidArgumentError
from .backend import BackendError, Compensation, RobotLimits, RobotState, require
from .ros2_io import EXTRA, RosNode, control_qos, joint_index

if TYPE_CHECKING:
    from ..sim.build import Run

__all__ = ["Ros2Backend", "ros2_from_run", "OPTIONS", "STATE_TOPIC", "COMMAND_TOPIC"]

Array = NDArray[np.float64]

#: the backend's options
OPTIONS = ("state_topic", "command_topic", "adds_gravity", "joints", "connect_timeout",
           "state_timeout", "rate_tolerance", "rate_window")
STATE_TOPIC = "/joint_states"
COMMAND_TOPIC = "/effort_controller/commands"


class Ros2Backend:
    """An arm through ros2_control's topics (module docstring).

    Args:
        joint_names: the arm's joints, in the law's order.
        dt: the control period [s] (the controller file's).
        tau_max: torque limits [N m] ``(n,)`` (the URDF's).
        nominal: the nominal model (its :math:`\\hat g` holds the arm at :meth:`hold`).
        state_topic: the ``JointState`` topic.
        command_topic: the ``Float64MultiArray`` effort topic.
        adds_gravity: the hardware interface adds :math:`g(q)` to the effort it is given.
        joints: the effort controller's joint order (default ``joint_names``).
        connect_timeout: how long to wait for the first state and for the controller [s].
        state_timeout: how long :meth:`read_state` waits for a new state [s] (default 20
            periods, the watchdog's default deadline).
        rate_tolerance: the largest relative gap between the robot's period (the 10th
            percentile of the steps of the states' stamps) and ``dt``.
        rate_window: how long the states are read at connect to measure it [s].
    """

    name = "ros2"
    paced = True

    def __init__(self, joint_names: Sequence[str], dt: float, tau_max: Array,
                 nominal: pin.Model, *, state_topic: str = STATE_TOPIC,
                 command_topic: str = COMMAND_TOPIC, adds_gravity: bool = False,
                 joints: Sequence[str] | None = None, connect_timeout: float = 10.0,
                 state_timeout: float | None = None, rate_tolerance: float = 0.25,
                 rate_window: float = 0.5) -> None:
        self.joint_names = [str(j) for j in joint_names]
        self.n, self.period = len(self.joint_names), float(dt)
        order = self.joint_names if joints is None else [str(j) for j in joints]
        if sorted(order) != sorted(self.joint_names):
            raise InvalidArgumentError(
                f"the effort controller's joints {order} must be the arm's "
                f"{self.joint_names}, in the controller's order")
        # command k of the message is the law's joint perm[k]
        self.command_joints = order
        self.perm = np.array([self.joint_names.index(j) for j in order], dtype=np.intp)
        for label, x in (("connect_timeout", connect_timeout), ("rate_window", rate_window),
                         ("rate_tolerance", rate_tolerance)):
            if not (np.isfinite(x) and x > 0):
                raise InvalidArgumentError(f"the ros2 backend's {label} must be > 0, got {x}")
        self.state_timeout = 20 * self.period if state_timeout is None else float(state_timeout)
        if not (np.isfinite(self.state_timeout) and self.state_timeout > 0):
            raise InvalidArgumentError(f"the ros2 backend's state timeout (--deadline) must be "
                                       f"> 0 s, got {state_timeout}")
        self.state_topic, self.command_topic = str(state_topic), str(command_topic)
        self.adds = Compensation(
            gravity=bool(adds_gravity), friction="none",
            note=("the hardware interface adds g(q) (adds_gravity)" if adds_gravity else
                  "the hardware interface applies the effort as it is (adds_gravity off)"))
        self.limits = RobotLimits(np.asarray(tau_max, dtype=float), np.full(self.n, np.inf))
        self.connect_timeout, self.rate_tolerance = float(connect_timeout), float(rate_tolerance)
        self.rate_window = float(rate_window)
        self._nominal = (nominal, nominal.createData())
        self.ros: RosNode | None = None
        self.env: dict[str, str] = {}
        self.stats: dict[str, Any] = {}
        self._fresh: Any = None
        self._last: RobotState | None = None
        self._timeouts = 0
        self._received = self._read = 0
        self._arrivals: list[float] | None = None
        self._sec0: int | None = None
        self._idx_for: dict[tuple[str, ...], NDArray[np.intp]] = {}

    # -- connection
    def connect(self) -> None:
        """Subscribe, wait for a state, map the joints by name, measure the state rate.

        Raises:
            BackendNotInstalledError: the ``ros2`` extra is not installed.
            BackendError: no state within ``connect_timeout``, a joint missing, no velocities,
                or a rate that does not match the controller file's ``dt``.
        """
        self.ros = RosNode(f"fixedtime_robot_{int(time.time() * 1e3) % 10**9}")
        self.env = self.ros.env
        try:
            self._connect()
        except BaseException:  # a refused connect leaves no node behind (nor its DDS state)
            self.close()
            raise

    def _connect(self) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        self._Float64MultiArray = Float64MultiArray
        node = self.ros.node
        arrivals: list[float] = []
        self._arrivals = arrivals
        node.create_subscription(JointState, self.state_topic, self._on_state, control_qos())
        self.pub = node.create_publisher(Float64MultiArray, self.command_topic, control_qos())
        t0 = time.perf_counter()
        if not self.ros.spin_until(lambda: self._fresh is not None, self.connect_timeout):
            raise BackendError(
                f"no sensor_msgs/JointState on {self.state_topic} within "
                f"{self.connect_timeout:g} s ({self._env()}); start the robot's "
                "joint_state_broadcaster, or set the same ROS_DOMAIN_ID and discovery range")
        self.stats["discovery_s"] = time.perf_counter() - t0
        msg = self._fresh
        self._index(msg)  # refuses a missing joint
        if len(msg.velocity) != len(msg.name):
            raise BackendError(f"the JointState on {self.state_topic} has no velocities "
                               f"({len(msg.velocity)} for {len(msg.name)} joints); the backend "
                               "needs them (joint_state_broadcaster with velocity interfaces)")
        arrivals.clear()
        stamps: list[float] = []
        end = time.perf_counter() + max(self.rate_window, 25 * self.period)
        while time.perf_counter() < end:
            self._fresh = None
            if self.ros.spin_until(lambda: self._fresh is not None, end - time.perf_counter()):
                stamps.append(self._stamp(self._fresh))
                self._last = self._state(self._fresh)
        self._arrivals = None
        self._check_rate(np.array(arrivals), np.array(stamps))

    def _check_rate(self, arrivals: Array, stamps: Array) -> None:
        """The robot's period, the 10th percentile of the steps of the states' stamps, against
        ``dt``; the rate they arrive at on the wall clock is measured and reported (module
        docstring).

        Raises:
            BackendError: fewer than 3 states in the window, or a period further than
                ``rate_tolerance`` from ``dt``.
        """
        if arrivals.size < 3:
            raise BackendError(f"only {arrivals.size} states on {self.state_topic} in "
                               f"{self.rate_window:g} s; the robot publishes too slowly for "
                               f"dt = {self.period * 1e3:g} ms")
        rate = (arrivals.size - 1) / (arrivals[-1] - arrivals[0])
        # a state this process missed (a newer one replaced it, depth 1) only lengthens a step:
        # the robot's period is among the short steps, not their median
        step = float(np.percentile(np.diff(stamps), 10))
        self.stats.update(rate_hz=float(rate), stamp_period_s=step,
                          rate_states=int(arrivals.size))
        if abs(step / self.period - 1.0) > self.rate_tolerance:
            raise BackendError(
                f"{self.state_topic} comes every {step * 1e3:.4g} ms (the 10th percentile of "
                f"its stamps' steps; {rate:.1f} Hz read here), the controller file was "
                f"designed for dt = {self.period * 1e3:g} ms (tolerance "
                f"{self.rate_tolerance:.0%}); design it again with --dt {step:.4g}, or set the "
                "controller manager's update_rate to match")

    def _on_state(self, msg: Any) -> None:
        self._fresh = msg
        self._received += 1
        if self._arrivals is not None:
            self._arrivals.append(time.perf_counter())

    def _index(self, msg: Any) -> NDArray[np.intp]:
        key = tuple(msg.name)
        idx = self._idx_for.get(key)
        if idx is None:
            idx = self._idx_for[key] = joint_index(key, self.joint_names, self.state_topic)
        return idx

    def _stamp(self, msg: Any) -> float:
        """``header.stamp`` [s] from the first one's whole second (exact in a double), or the
        receive time when the stamp is zero."""
        s = msg.header.stamp
        if s.sec == 0 and s.nanosec == 0:
            return time.perf_counter()
        if self._sec0 is None:
            self._sec0 = int(s.sec)
        return (s.sec - self._sec0) + 1e-9 * s.nanosec

    def _state(self, msg: Any) -> RobotState:
        idx = self._index(msg)
        return RobotState(self._stamp(msg), np.asarray(msg.position, dtype=float)[idx],
                          np.asarray(msg.velocity, dtype=float)[idx])

    # -- the cycle
    def start(self) -> None:
        """Wait for the effort controller to subscribe (nothing is written before).

        Raises:
            BackendError: no subscriber on ``command_topic`` within ``connect_timeout``.
        """
        pub = self.pub
        if not self.ros.spin_until(lambda: pub.get_subscription_count() > 0,
                                   self.connect_timeout):
            raise BackendError(
                f"nothing subscribes to {self.command_topic} within {self.connect_timeout:g} s; "
                "load and activate the JointGroupEffortController (docs/hardware.md), or pass "
                "its topic")
        self._fresh = None  # the first state of the run is one that arrives from now on
        self._timeouts = 0

    def read_state(self) -> RobotState:
        """The next new state (blocks until it arrives; after ``state_timeout`` the last one
        again, once: module docstring).

        Raises:
            BackendError: a second wait of ``state_timeout`` without a state.
        """
        if self._fresh is None and not self.ros.spin_until(lambda: self._fresh is not None,
                                                            self.state_timeout):
            self._timeouts += 1
            if self._timeouts > 1 or self._last is None:
                raise BackendError(
                    f"no sensor_msgs/JointState on {self.state_topic} for "
                    f"{self._timeouts * self.state_timeout:.3g} s: the robot stopped "
                    "publishing")
            return self._last
        self._timeouts = 0
        msg, self._fresh = self._fresh, None
        self._read += 1
        self._last = self._state(msg)
        return self._last

    def write_torque(self, tau: Array) -> None:
        """Publish ``tau`` [N m] in the controller's joint order."""
        msg = self._Float64MultiArray()
        msg.data = np.asarray(tau, dtype=float)[self.perm].tolist()
        self.pub.publish(msg)

    def hold(self) -> None:
        """Leave the static holding torque at the last pose on the topic (module docstring),
        and wait (0.5 s at most) for the controller to acknowledge it."""
        if self.ros is None or self._last is None:
            return
        if self.adds.gravity:
            tau = np.zeros(self.n)
        else:
            model, data = self._nominal
            tau = pin.computeGeneralizedGravity(model, data, self._last.q)
        self.write_torque(tau)
        from rclpy.duration import Duration

        self.pub.wait_for_all_acked(Duration(seconds=0.5))

    def close(self) -> None:
        """Destroy the node and shut its context down (idempotent)."""
        if self.ros is not None:
            self.ros.close()
            self.ros = None

    def describe(self) -> dict[str, Any]:
        """Topics, QoS, joints, the measured rate, what the robot adds, the environment."""
        from importlib import metadata

        try:
            version = metadata.version("ros-jazzy-rclpy")
        except metadata.PackageNotFoundError:
            version = "not installed"
        return {"name": self.name, "period": self.period, "adds": self.adds.to_dict(),
                "state_topic": self.state_topic, "command_topic": self.command_topic,
                "qos": "reliable, keep last, depth 1, volatile",
                "joints": self.joint_names, "command_joints": self.command_joints,
                "rclpy": version, "env": self.env,
                "states_received": self._received, "states_read": self._read,
                **self.stats}

    def _env(self) -> str:
        return ", ".join(f"{k}={self.env.get(k, 'unset')}" for k in
                         ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE"))


def ros2_from_run(run: Run, *, state_topic: str = STATE_TOPIC,
                  command_topic: str = COMMAND_TOPIC, adds_gravity: bool = False,
                  joints: Sequence[str] | None = None, connect_timeout: float = 10.0,
                  state_timeout: float | None = None, rate_tolerance: float = 0.25,
                  rate_window: float = 0.5) -> Ros2Backend:
    """The ``ros2`` backend of a run: the arm's joints, the file's ``dt``, the URDF's limits.

    Raises:
        BackendNotInstalledError: the ``ros2`` extra is not installed (before anything else).
    """
    require("rclpy", EXTRA, "ros2")
    return Ros2Backend(run.robot.joint_names, run.dt, run.robot.effort_limit, run.nominal,
                       state_topic=state_topic, command_topic=command_topic,
                       adds_gravity=adds_gravity, joints=joints,
                       connect_timeout=connect_timeout, state_timeout=state_timeout,
                       rate_tolerance=rate_tolerance, rate_window=rate_window)
