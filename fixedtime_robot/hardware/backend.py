r"""What the real-time loop asks of a robot: the backend protocol.

A backend is the one place that knows how to talk to one kind of robot (or simulator). The
loop (:mod:`~fixedtime_robot.hardware.loop`) needs only this from it:

- :meth:`Backend.connect` / :meth:`Backend.close`: open and release the connection;
- :meth:`Backend.start`: enter torque control (nothing is commanded before it);
- :meth:`Backend.read_state` :math:`\to (t, q, \dot q)`: the robot's time [s], positions
  ``(n,)`` [rad] and velocities ``(n,)`` [rad/s]. A *paced* backend (``paced = True``) blocks
  until the robot's next cycle: the robot is the clock. Otherwise the loop sleeps to its own
  absolute deadlines before each read;
- :meth:`Backend.write_torque` ``(tau)``: the torque [N m] ``(n,)`` for the next period, in the
  robot's own convention, i.e. **without** what the robot adds itself (:attr:`Backend.adds`);
- :meth:`Backend.hold`: leave torque control; the robot holds its pose by its own means
  (brakes, its position controller, a simulator's brake).

and what it declares:

- :attr:`Backend.period` [s]: its control period (1 ms Franka, 2 ms UR e-Series);
- :attr:`Backend.adds`: what the robot adds to the torque it is given, :class:`Compensation`
  (a Franka adds gravity and motor friction, a UR gravity and part of the friction, the
  package's own plants nothing). The loop subtracts the law's :math:`\hat g(q)` from the
  torque it sends when the robot adds gravity: :math:`\tau_{sent} = \tau - \hat g(q)`;
- :attr:`Backend.limits`: the robot's torque and torque-rate limits, :class:`RobotLimits`.

A backend that needs an optional driver imports it on first use through :func:`require`, which
refuses in one line naming the ``pip`` command when the extra is not installed.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from ..exceptions import FixedTimeRobotError

__all__ = ["Backend", "RobotState", "Compensation", "RobotLimits", "BackendError",
           "BackendNotInstalledError", "require"]

Array = NDArray[np.float64]


class BackendNotInstalledError(FixedTimeRobotError, ImportError):
    """A backend whose optional driver is not installed (the message names the pip command)."""


class BackendError(FixedTimeRobotError, RuntimeError):
    """The robot refused, or the connection failed (the driver's reason in one line)."""


def require(module: str, extra: str, backend: str) -> Any:
    """Import an optional driver, or refuse in one line that names the pip command.

    Args:
        module: the driver's module, e.g. ``"pylibfranka"``.
        extra: the package's extra that installs it, e.g. ``"franka"``.
        backend: the backend's name, for the message.

    Returns:
        The module.

    Raises:
        BackendNotInstalledError: the module cannot be imported.
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise BackendNotInstalledError(
            f"the {backend} backend needs {module}, which is not installed; install the "
            f"optional extra: pip install -e \".[{extra}]\" (or pip install "
            f"\"fixedtime-robot[{extra}]\")") from None


class RobotState(NamedTuple):
    """One sample of the robot.

    Attributes:
        t: the robot's time [s] (the backend's clock: simulated time, the sum of libfranka's
            cycle durations, the UR controller's timestamp).
        q: positions [rad] ``(n,)``.
        v: velocities [rad/s] ``(n,)``.
    """

    t: float
    q: Array
    v: Array


@dataclass(frozen=True)
class Compensation:
    """What a robot adds to the torque it is given.

    Attributes:
        gravity: it adds its own :math:`g(q)` (Franka, UR, Kinova): the loop sends
            :math:`\\tau - \\hat g(q)`.
        friction: ``"none"``, ``"partial"`` or ``"full"``: the friction compensation the robot
            adds (informative: the loop does not model friction).
        note: one line on where this comes from.
    """

    gravity: bool = False
    friction: str = "none"
    note: str = ""

    def __post_init__(self) -> None:
        if self.friction not in ("none", "partial", "full"):
            raise ValueError(f"friction must be none, partial or full, got {self.friction!r}")

    def to_dict(self) -> dict[str, Any]:
        """For a result's metadata."""
        return {"gravity": self.gravity, "friction": self.friction, "note": self.note}


@dataclass(frozen=True)
class RobotLimits:
    """The limits the robot itself enforces (a reflex or a protective stop past them).

    Attributes:
        tau_max: torque limits [N m] ``(n,)``; inf for none.
        dtau_max: torque-rate limits [N m/s] ``(n,)``; inf for none.
    """

    tau_max: Array
    dtau_max: Array


@runtime_checkable
class Backend(Protocol):
    """The protocol the real-time loop drives (module docstring).

    Attributes:
        name: the registry name.
        n: number of joints.
        period: control period [s].
        paced: ``read_state`` blocks until the robot's next cycle.
        adds: what the robot adds to the torque it is given.
        limits: the robot's own torque and torque-rate limits.
    """

    name: str
    n: int
    period: float
    paced: bool
    adds: Compensation
    limits: RobotLimits

    def connect(self) -> None:
        """Open the connection (nothing moves).

        Raises:
            BackendError: the robot cannot be reached.
        """

    def start(self) -> None:
        """Enter torque control."""

    def read_state(self) -> RobotState:
        """The next state (blocks until the robot's next cycle when ``paced``)."""

    def write_torque(self, tau: Array) -> None:
        """Command ``tau`` [N m] ``(n,)`` (without what the robot adds) for the next period."""

    def hold(self) -> None:
        """Leave torque control; the robot holds its pose by its own means."""

    def close(self) -> None:
        """Release the connection (idempotent)."""

    def describe(self) -> dict[str, Any]:
        """A JSON-ready summary (name, host, period, what it adds), for the result."""
