r"""The ``ur`` backend: a UR e-Series through ``ur_rtde``'s ``directTorque`` at 500 Hz
(``pip install -e ".[ur]"``; PolyScope >= 5.23).

One cycle is ur_rtde's periodic pattern: ``t0 = initPeriod()``, read ``getActualQ`` /
``getActualQd`` (the receive thread's latest state), ``directTorque(tau)``, ``kickWatchdog``,
then ``waitPeriod(t0)`` before the next read (an overrun returns at once), so the backend is
its own clock (``paced = True``). The robot's time is ``getTimestamp()`` (the controller's
clock): a receive thread that stopped shows as a stale time.

**What the robot adds.** UR's script manual on ``direct_torque``: the controller "always
compensates for gravity, meaning that the provided target torque should not include gravity
compensation"; friction is compensated in part, scaled per joint (``viscous_scale``,
``coulomb_scale``; UR's defaults 0.9/0.8 and 0.8/0.7). The loop sends :math:`\tau - \hat g(q)`.
In ur_rtde 1.6.5 the control script it uploads passes zero scales to ``direct_torque``
(read in the library, not verified on a robot), so plan for no friction compensation.

**Safety on the robot's side.** ``setWatchdog`` (10x below the loop rate): a loop that stops
kicking leaves torque mode within 20 ms. ``directTorque`` returning False (a protective stop,
the script stopped) is a robot error. :meth:`URBackend.hold` calls ``stopScript``: the robot
leaves torque mode and holds its position.

No URSim runs here: the backend is tested against a fake of the two interfaces that reproduces
their signatures and behaviour (``tests/fakes/fake_rtde.py``), given as ``interfaces``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidArgumentError
from .backend import BackendError, Compensation, RobotLimits, RobotState, require

if TYPE_CHECKING:
    from ..sim.build import Run

__all__ = ["URBackend", "ur_from_run", "OPTIONS", "UR_DEFAULT_SCALES"]

Array = NDArray[np.float64]

#: the backend's options besides ``host``
OPTIONS = ("frequency", "interfaces")
#: UR's default friction scales (viscous, Coulomb) per joint
UR_DEFAULT_SCALES = ((0.9, 0.9, 0.8, 0.9, 0.9, 0.9), (0.8, 0.8, 0.7, 0.8, 0.8, 0.8))


class URBackend:
    """A UR arm through ur_rtde (module docstring).

    Args:
        host: the robot's address.
        frequency: the control frequency [Hz] (500 on e-Series).
        tau_max: torque limits [N m] ``(6,)``.
        interfaces: ``(RTDEControlInterface, RTDEReceiveInterface)`` classes (default
            ur_rtde's; a fake in tests).
    """

    name = "ur"
    n = 6
    paced = True
    adds = Compensation(gravity=True, friction="partial",
                        note="the controller adds g(q); friction per viscous/coulomb scales "
                        "(zero in ur_rtde 1.6.5's script)")

    def __init__(self, host: str, *, frequency: float = 500.0, tau_max: Array | None = None,
                 interfaces: tuple[Callable[..., Any], Callable[..., Any]] | None = None) -> None:
        if not (np.isfinite(frequency) and frequency > 0):
            raise InvalidArgumentError(f"the ur backend's frequency must be > 0 Hz, got "
                                       f"{frequency}")
        self.host, self.frequency = host, float(frequency)
        self.period = 1.0 / self.frequency
        lim = np.full(6, np.inf) if tau_max is None else np.asarray(tau_max, float)
        self.limits = RobotLimits(lim, np.full(6, np.inf))
        self.interfaces = interfaces
        self.c: Any = None
        self.r: Any = None
        self._t0: Any = None
        self.scales = tuple(list(s) for s in UR_DEFAULT_SCALES)

    def connect(self) -> None:
        """Open the control and receive interfaces.

        Raises:
            BackendNotInstalledError: ur_rtde is not installed (and no ``interfaces``).
            BackendError: the robot cannot be reached.
        """
        if self.interfaces is None:
            control = require("rtde_control", "ur", "ur").RTDEControlInterface
            receive = require("rtde_receive", "ur", "ur").RTDEReceiveInterface
        else:
            control, receive = self.interfaces
        try:
            self.c = control(self.host, self.frequency)
            self.r = receive(self.host, self.frequency)
        except RuntimeError as exc:
            raise BackendError(f"ur_rtde: {' '.join(str(exc).split())}") from None
        step = float(self.c.getStepTime())
        if not np.isclose(step, self.period, rtol=1e-6):
            raise BackendError(f"the UR at {self.host} steps at {step * 1e3:g} ms, not the "
                               f"{self.period * 1e3:g} ms asked for")

    def start(self) -> None:
        """Arm the robot's watchdog, 10x below the loop rate."""
        self.c.setWatchdog(self.frequency / 10.0)
        self._t0 = None

    def read_state(self) -> RobotState:
        """Wait out the period begun at the previous read, then the latest state."""
        if self._t0 is not None:
            self.c.waitPeriod(self._t0)
        self._t0 = self.c.initPeriod()
        q, v = np.array(self.r.getActualQ(), float), np.array(self.r.getActualQd(), float)
        return RobotState(float(self.r.getTimestamp()), q, v)

    def write_torque(self, tau: Array) -> None:
        """``directTorque(tau)`` (non-blocking), then ``kickWatchdog``.

        Raises:
            BackendError: the robot refused (a protective stop, the script stopped).
        """
        ok = self.c.directTorque(np.asarray(tau, dtype=float).tolist(), *self.scales)
        if not ok:
            mode = self.r.getSafetyMode()
            raise BackendError(f"the UR refused directTorque (safety mode {mode}"
                               + (": protective stop" if self.r.isProtectiveStopped() else "")
                               + ")")
        self.c.kickWatchdog()

    def hold(self) -> None:
        """``stopScript``: torque mode ends, the robot holds its position."""
        if self.c is not None:
            self.c.stopScript()
        self._t0 = None

    def close(self) -> None:
        """Disconnect both interfaces."""
        for x in (self.c, self.r):
            if x is not None:
                x.disconnect()
        self.c = self.r = None

    def describe(self) -> dict[str, Any]:
        """Host, period, what the robot adds."""
        return {"name": self.name, "host": self.host, "period": self.period,
                "adds": self.adds.to_dict(), "fake": self.interfaces is not None}


def ur_from_run(run: Run, *, host: str, frequency: float = 500.0,
                interfaces: tuple[Callable[..., Any], Callable[..., Any]] | None = None
                ) -> URBackend:
    """The ``ur`` backend of a run (the URDF's effort limits).

    Raises:
        InvalidArgumentError: the arm does not have 6 joints.
    """
    from ..exceptions import InvalidArgumentError

    if run.robot.n != 6:
        raise InvalidArgumentError(f"the ur backend drives 6 joints, {run.robot.name} has "
                                   f"{run.robot.n}")
    return URBackend(host, frequency=frequency, tau_max=run.robot.effort_limit,
                     interfaces=interfaces)
