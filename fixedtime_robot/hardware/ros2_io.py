r"""What the ``ros2`` backend and its simulated robot node share: the environment, the QoS, one
node in its own context, the joint mapping by name, and a reference from a
``trajectory_msgs/JointTrajectory`` topic (``pip install -e ".[ros2]"``).

**Environment.** ROS 2 Jazzy comes from the package index (``ros-jazzy-rclpy``): no setup
script, no ``AMENT_PREFIX_PATH``, no ``RMW_IMPLEMENTATION`` (the default rmw is Fast DDS). The
dependency ``ros-wheels-bootstrapper`` restarts the interpreter with the library path set, so
``python -S`` breaks ``import rclpy``, and a child started with ``sys.executable`` inherits the
path. :func:`ros_environment` sets ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` when it is not set: it
was the only lossless setup measured here (reliable QoS, 4655-5000 replies of 5000 at 1 kHz),
and Fast DDS's shared-memory transport leaves ``/dev/shm/fastrtps_*`` segments behind a node
that is killed. ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (``LOCALHOST`` for a
robot on this machine, ``SUBNET`` for one on the network) are the user's.

**Loopback.** rmw_fastrtps's ``LOCALHOST`` confines discovery, not the sockets: measured here, it
still binds UDP ports on 0.0.0.0 and the host's address and opens shared memory. Where the range
is ``LOCALHOST`` (and always for the simulated robot node, a service this package starts), and no
Fast DDS profile of the user's is set, :func:`ros_environment` loads the package's profile
``fastdds_loopback.xml`` instead (``FASTRTPS_DEFAULT_PROFILES_FILE``, the range then ``SUBNET``
so that rmw_fastrtps applies the profile as it is): UDPv4 on 127.0.0.1 only, no shared memory,
no multicast, discovery by unicast to 127.0.0.1. Every socket then binds 127.0.0.1, and a peer
that runs with the plain ``LOCALHOST`` range still discovers it (measured both ways).

**QoS** (:data:`QOS_DEPTH`, :func:`control_qos`): reliable, keep last, depth 1, volatile, for
the states and the commands. Reliable because best effort lost 23-59 % of the messages here;
depth 1 because only the newest state or command matters: an older one in a queue would be
acted on late.

**Signals.** :class:`RosNode` initialises rclpy in a context of its own *without* rclpy's signal
handlers, so SIGINT and SIGTERM stay the caller's (the command line turns both into
``KeyboardInterrupt``: the safe stop runs), and shuts the context down on :meth:`RosNode.close`:
Fast DDS then removes what it made.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidArgumentError
from ..trajectories import Waypoints
from .backend import BackendError, require

__all__ = ["RosNode", "ros_environment", "control_qos", "joint_index", "trajectory_waypoints",
           "reference_from_topic", "QOS_DEPTH", "EXTRA"]

Array = NDArray[np.float64]

#: the package's extra for ROS 2
EXTRA = "ros2"
#: the history depth of the control topics
QOS_DEPTH = 1


#: the Fast DDS profile that binds every socket to 127.0.0.1 (module docstring)
LOOPBACK_PROFILE = Path(__file__).with_name("fastdds_loopback.xml")
#: the variables through which a user gives Fast DDS a profile of their own
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def ros_environment(loopback: bool | None = None) -> dict[str, str]:
    """Set the process's DDS environment before rclpy starts (module docstring).

    ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` unless it is set, and the loopback profile where it
    applies.

    Args:
        loopback: bind every socket to 127.0.0.1; ``None``: where the user's
            ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is ``LOCALHOST``. A profile of the user's
            (:data:`PROFILE_VARIABLES`) always wins.

    Returns:
        The ROS environment in force, for a result's metadata.
    """
    os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
    if loopback is None:
        loopback = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").upper() == "LOCALHOST"
    if loopback and not any(os.environ.get(k) for k in PROFILE_VARIABLES):
        os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(LOOPBACK_PROFILE)
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"  # the profile confines it
    keys = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS",
            "FASTDDS_BUILTIN_TRANSPORTS", "RMW_IMPLEMENTATION", *PROFILE_VARIABLES)
    return {k: os.environ[k] for k in keys if k in os.environ}


def control_qos(transient: bool = False) -> Any:
    """The QoS of the control topics: reliable, keep last, depth 1 (volatile; ``transient``:
    transient local, for a latched reference)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                      depth=QOS_DEPTH, durability=DurabilityPolicy.TRANSIENT_LOCAL if transient
                      else DurabilityPolicy.VOLATILE)


class RosNode:
    """One rclpy node in its own context, spun by a single-threaded executor.

    Args:
        name: the node's name.
        what: the backend that needs ROS 2, for the message of a missing extra.
        loopback: as :func:`ros_environment`'s.

    Raises:
        BackendNotInstalledError: the ``ros2`` extra is not installed.
        BackendError: rclpy could not start (its reason).
    """

    def __init__(self, name: str, what: str = "ros2", loopback: bool | None = None) -> None:
        rclpy = require("rclpy", EXTRA, what)
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        self.env = ros_environment(loopback)
        self.context = Context()
        try:
            rclpy.init(args=[], context=self.context,
                       signal_handler_options=SignalHandlerOptions.NO)
            self.node = rclpy.create_node(name, context=self.context,
                                          start_parameter_services=False, enable_rosout=False)
        except Exception as exc:  # rclpy's errors derive from many bases
            self._shutdown()
            raise BackendError(f"rclpy could not start a node: {' '.join(str(exc).split())}") \
                from None
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``done()`` or ``timeout`` [s] has passed; return ``done()``."""
        end = time.perf_counter() + timeout
        while not done():
            left = end - time.perf_counter()
            if left <= 0:
                return done()
            self.executor.spin_once(timeout_sec=left)
        return True

    def close(self) -> None:
        """Destroy the node and shut the context down (idempotent)."""
        if getattr(self, "executor", None) is not None:
            self.executor.shutdown(timeout_sec=0.5)
            self.executor = None
        if getattr(self, "node", None) is not None:
            self.node.destroy_node()
            self.node = None
        self._shutdown()

    def _shutdown(self) -> None:
        ctx = getattr(self, "context", None)
        if ctx is not None and ctx.ok():
            ctx.try_shutdown()


def joint_index(names: Sequence[str], wanted: Sequence[str], source: str) -> NDArray[np.intp]:
    """Where each of ``wanted`` is in ``names`` (extra names ignored).

    Args:
        names: the names a message gives, in its order.
        wanted: the arm's joints, in the controller's order.
        source: the topic, for the message.

    Returns:
        Indices into ``names``, one per wanted joint.

    Raises:
        BackendError: a wanted joint is missing (named, with what the message has).
    """
    pos = {str(n): i for i, n in enumerate(names)}
    missing = [w for w in wanted if w not in pos]
    if missing:
        raise BackendError(
            f"{source} has no joint {', '.join(repr(m) for m in missing)} of the arm; it has "
            f"{', '.join(map(str, names)) or 'no joints'}: check the URDF (or --lock) against "
            "the robot's joint_state_broadcaster")
    return np.array([pos[w] for w in wanted], dtype=np.intp)


def trajectory_waypoints(msg: Any, joint_names: Sequence[str], source: str) -> Waypoints:
    """A ``trajectory_msgs/JointTrajectory`` as the package's joint reference: the points'
    ``time_from_start`` [s] and positions [rad], with their velocities (and accelerations)
    when every point has them, mapped by name to ``joint_names`` (extra joints ignored). The
    checks of a CSV reference follow when the run is built.

    Raises:
        BackendError: a joint of the arm is missing.
        InvalidArgumentError: fewer than 2 points, or points without one position per joint.
    """
    idx = joint_index(list(msg.joint_names), joint_names, source)
    pts = list(msg.points)
    width = len(msg.joint_names)
    if len(pts) < 2 or any(len(p.positions) != width for p in pts):
        raise InvalidArgumentError(
            f"the JointTrajectory on {source} needs at least 2 points with one position per "
            f"joint ({width}), got {len(pts)} points; publish the whole path in one message")
    t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in pts])
    q = np.array([np.asarray(p.positions, float)[idx] for p in pts])
    kw: dict[str, Any] = {}
    if all(len(p.velocities) == width for p in pts):
        kw["velocities"] = np.array([np.asarray(p.velocities, float)[idx] for p in pts])
        if all(len(p.accelerations) == width for p in pts):
            kw["accelerations"] = np.array([np.asarray(p.accelerations, float)[idx]
                                            for p in pts])
    return Waypoints(t, q, names=list(joint_names), source=f"ros2:{source}", **kw)


def reference_from_topic(topic: str, joint_names: Sequence[str], timeout: float = 10.0,
                         node: RosNode | None = None) -> Waypoints:
    """Wait for one ``JointTrajectory`` on ``topic`` and turn it into a joint reference.

    It listens with both durabilities (transient local, for a latched publisher, and volatile),
    reliable, depth 1.

    Args:
        topic: the topic, e.g. ``/fixedtime_robot/reference``.
        joint_names: the arm's joints, in the controller's order.
        timeout: how long to wait [s].
        node: a node to listen with (default: one of its own, closed after).

    Returns:
        The :class:`~fixedtime_robot.trajectories.Waypoints`.

    Raises:
        BackendNotInstalledError: the ``ros2`` extra is not installed.
        BackendError: nothing arrived within ``timeout``, or a joint is missing.
    """
    own = node is None
    ros = RosNode("fixedtime_robot_reference") if node is None else node
    from trajectory_msgs.msg import JointTrajectory

    got: list[Any] = []
    subs = [ros.node.create_subscription(JointTrajectory, topic, got.append,
                                         control_qos(transient)) for transient in (True, False)]
    try:
        if not ros.spin_until(lambda: bool(got), timeout):
            raise BackendError(
                f"no trajectory_msgs/JointTrajectory on {topic} within {timeout:g} s "
                f"(ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '0')}); publish it there, "
                "reliable (transient local to latch it)")
        return trajectory_waypoints(got[0], joint_names, topic)
    finally:
        for s in subs:
            ros.node.destroy_subscription(s)
        if own:
            ros.close()
