"""A fake of the ur_rtde 1.6.5 Python API (rtde_control / rtde_receive), enough to test a `ur`
torque backend without a URSim.  Signatures, types and units copy the installed 1.6.5 bindings;
behaviour copies what ur_rtde's source and UR's script manual say (docs/hardware.md, the
issue-24 research).

Use:  fake = FakeURController("127.0.0.1", model=pinocchio_model)   # registers a robot
      c = RTDEControlInterface("127.0.0.1"); r = RTDEReceiveInterface("127.0.0.1")
      ... the same calls as with ur_rtde ...
      fake.close()
Inject it by giving the backend the two classes (`URBackend(..., interfaces=(
fake_rtde.RTDEControlInterface, fake_rtde.RTDEReceiveInterface))`), or by putting this module
in sys.modules as `rtde_control` / `rtde_receive`.

The simulated controller steps at the robot period (2 ms on e-Series), either in lockstep (the
default: each waitPeriod advances it to the wall clock, so a late caller's missed steps happen
with its last torque re-applied, as on the robot; `wall_clock=False`: exactly one step per
waitPeriod, deterministic in robot time whatever the machine's load) or in a background thread
(threaded=True: closer to the real asynchrony, but an in-process thread competes with the
caller for the GIL, so its timing is loose). It:
  * compensates gravity itself: the plant integrates M qdd + c(q, v) + f(v) = tau_cmd + s*f(v)
    (f = viscous + Coulomb friction, s = the scales given to directTorque); gravity never
    appears, as on the real robot, where direct_torque "always compensates for gravity";
  * re-applies the last directTorque each step until a new one arrives (the ur_rtde script
    reads the torque from registers each cycle);
  * a watchdog (setWatchdog/kickWatchdog), protective stops (triggerProtectiveStop, a joint
    torque beyond the limits) after which directTorque returns False; stopScript ends torque
    mode and holds position.
"""
from __future__ import annotations

import datetime
import threading
import time

import numpy as np

_ROBOTS: dict[str, FakeURController] = {}
UR5E_TORQUE_LIMITS = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
DEFAULT_VISCOUS = [0.9, 0.9, 0.8, 0.9, 0.9, 0.9]
DEFAULT_COULOMB = [0.8, 0.8, 0.7, 0.8, 0.8, 0.8]


def _now_td() -> datetime.timedelta:
    return datetime.timedelta(microseconds=time.monotonic_ns() / 1000.0)


class FakeURController:
    """The simulated robot + controller, shared by the interfaces opened on its hostname."""

    def __init__(self, hostname: str = "127.0.0.1", model=None, q0=None, period: float = 0.002,
                 viscous=(2.0, 2.0, 1.5, 0.5, 0.5, 0.5), coulomb=(3.0, 3.0, 2.0, 0.8, 0.8, 0.8),
                 torque_limits=UR5E_TORQUE_LIMITS, threaded: bool = False,
                 wall_clock: bool = True):
        import pinocchio as pin
        self.pin = pin
        if model is None:   # a stand-in 6-joint arm; pass the package's UR model instead
            model = pin.buildSampleModelManipulator()
            model.armature[:] = [0.5, 0.5, 0.3, 0.1, 0.1, 0.1]   # reflected rotor inertia
        self.model = model
        if self.model.nv != 6:
            raise ValueError(f"a UR arm has 6 joints, the model has {self.model.nv}")
        self.data = self.model.createData()
        self.q = np.array(q0 if q0 is not None else [0.0, -1.57, 1.57, -1.57, -1.57, 0.0], float)
        self.v = np.zeros(6)
        self.period = period
        self.viscous, self.coulomb = np.array(viscous), np.array(coulomb)
        self.limits = np.asarray(torque_limits, float)
        self.lock = threading.Lock()
        self.t = 0.0
        self.mode = "position"          # "position" (hold) | "torque"
        self.tau = np.zeros(6)
        self.scales = (np.array(DEFAULT_VISCOUS), np.array(DEFAULT_COULOMB))
        self.q_hold = self.q.copy()
        self.protective_stop = False
        self.program_running = True
        self.watchdog_period: float | None = None
        self.last_kick = 0.0
        self.steps = 0
        self.events: list[tuple[float, str]] = []
        self._stop = threading.Event()
        self.threaded = threaded
        self.wall_clock = wall_clock  # False: one controller step per waitPeriod, exactly
        self._wall0: float | None = None
        self._thread = threading.Thread(target=self._run, daemon=True) if threaded else None
        _ROBOTS[hostname] = self
        self.hostname = hostname
        if self._thread is not None:
            self._thread.start()

    # -- the controller loop -------------------------------------------------------------
    def _run(self):
        nxt = time.perf_counter()
        while not self._stop.is_set():
            self.step()
            nxt += self.period
            d = nxt - time.perf_counter()
            if d > 0:
                time.sleep(d)
            else:
                nxt = time.perf_counter()

    def step(self):
        pin, dt = self.pin, self.period
        with self.lock:
            fric = self.viscous * self.v + self.coulomb * np.tanh(self.v / 0.01)
            if self.mode == "torque" and not self.protective_stop:
                if self.watchdog_period and self.t - self.last_kick > self.watchdog_period:
                    self._end_torque("watchdog expired")
                tau = self.tau + self.scales[0] * self.viscous * self.v \
                    + self.scales[1] * self.coulomb * np.tanh(self.v / 0.01)
            else:   # position control: stiff hold (gravity compensated by the controller)
                tau = 300.0 * (self.q_hold - self.q) - 20.0 * self.v
            g = pin.computeGeneralizedGravity(self.model, self.data, self.q).copy()
            # the robot adds g itself: the user's tau acts on a gravity-free arm
            a = pin.aba(self.model, self.data, self.q, self.v, tau + g - fric)
            self.v = self.v + dt * a
            self.q = pin.integrate(self.model, self.q, dt * self.v)
            self.t += dt
            self.steps += 1

    def catch_up(self, max_steps: int = 5000):
        """Lockstep mode: advance the controller to the wall clock, one period at a time, so a
        late caller sees the steps it missed (with its last torque re-applied)."""
        if not self.wall_clock:
            self.step()
            return
        if self._wall0 is None:
            self._wall0 = time.perf_counter() - self.period * self.steps
        due = int((time.perf_counter() - self._wall0) / self.period)
        for _ in range(min(max(due - self.steps, 1), max_steps)):
            self.step()

    def _end_torque(self, why: str):
        self.mode = "position"
        self.q_hold = self.q.copy()
        self.v[:] = 0.0
        self.program_running = False    # the control script has ended: reconnect to resume
        self.events.append((self.t, why))

    def close(self):
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        _ROBOTS.pop(self.hostname, None)


def _robot(hostname: str) -> FakeURController:
    try:
        return _ROBOTS[hostname]
    except KeyError:  # the message ur_rtde 1.6.5 gives for a closed port (measured)
        raise RuntimeError(f"Error: Could not connect to: {hostname} at 30004, verify the IP") \
            from None


class _Periodic:
    _dt: float

    def initPeriod(self) -> datetime.timedelta:  # noqa: N802 - ur_rtde's names
        return _now_td()

    def waitPeriod(self, t_cycle_start: datetime.timedelta) -> None:  # noqa: N802
        end = t_cycle_start.total_seconds() + self._dt
        rem = end - time.monotonic_ns() / 1e9
        if rem > 0:                      # an overrun returns at once, like RTDEUtility
            if rem > 2e-4:
                time.sleep(rem - 2e-4)  # clock_nanosleep to (end - slack) ...
            if not self._r.threaded:
                while time.monotonic_ns() / 1e9 < end:
                    pass                 # ... then spin, like RTDEUtility::waitPeriod
        if not self._r.threaded and isinstance(self, RTDEControlInterface):
            self._r.catch_up()           # the controller advances to the wall clock


class RTDEControlInterface(_Periodic):
    FLAG_UPLOAD_SCRIPT = 1
    FLAGS_DEFAULT = 1

    def __init__(self, hostname: str, frequency: float = -1.0, flags: int = 1,
                 ur_cap_port: int = 50002, rt_priority: int = 0) -> None:
        self._r = _robot(hostname)
        self._dt = 1.0 / frequency if frequency > 0 else self._r.period
        self._connected = True
        with self._r.lock:
            self._r.program_running = True

    def getStepTime(self) -> float:  # noqa: N802
        return self._r.period

    def directTorque(self, torque: list[float], viscous_scale: list[float] = DEFAULT_VISCOUS,  # noqa: N802
                     coulomb_scale: list[float] = DEFAULT_COULOMB) -> bool:
        if len(torque) != 6 or len(viscous_scale) != 6 or len(coulomb_scale) != 6:
            raise ValueError("directTorque: expected 6 values")
        r = self._r
        with r.lock:
            if not self._connected or r.protective_stop or not r.program_running:
                return False
            tau = np.asarray(torque, float)
            if not np.all(np.isfinite(tau)):
                return False
            if np.any(np.abs(tau) > r.limits):
                r.protective_stop = True
                r._end_torque("joint torque limit -> protective stop")
                return False
            r.mode = "torque"
            r.tau = tau
            r.scales = (np.asarray(viscous_scale, float), np.asarray(coulomb_scale, float))
            return True                  # non-blocking: returns once "sent"

    def setWatchdog(self, min_frequency: float = 10.0) -> bool:  # noqa: N802
        with self._r.lock:
            self._r.watchdog_period = 1.0 / min_frequency
            self._r.last_kick = self._r.t
        return True

    def kickWatchdog(self) -> bool:  # noqa: N802
        with self._r.lock:
            self._r.last_kick = self._r.t
        return True

    def triggerProtectiveStop(self) -> bool:  # noqa: N802
        with self._r.lock:
            self._r.protective_stop = True
            self._r._end_torque("triggerProtectiveStop")
        return True

    def stopScript(self) -> None:  # noqa: N802
        with self._r.lock:
            self._r._end_torque("stopScript")

    def isProgramRunning(self) -> bool:  # noqa: N802
        return self._r.program_running

    def isConnected(self) -> bool:  # noqa: N802
        return self._connected

    def disconnect(self) -> None:
        self._connected = False

    def reconnect(self) -> bool:
        self._connected = True
        return True


class RTDEReceiveInterface(_Periodic):
    def __init__(self, hostname: str, frequency: float = -1.0, variables: list[str] = [],  # noqa: B006
                 verbose: bool = False, use_upper_range_registers: bool = False,
                 rt_priority: int = 0) -> None:
        self._r = _robot(hostname)
        self._dt = 1.0 / frequency if frequency > 0 else self._r.period
        self._connected = True

    # non-blocking: the latest state received by ur_rtde's receive thread
    def getActualQ(self) -> list[float]:  # noqa: N802
        with self._r.lock:
            return self._r.q.tolist()

    def getActualQd(self) -> list[float]:  # noqa: N802
        with self._r.lock:
            return self._r.v.tolist()

    def getTimestamp(self) -> float:  # noqa: N802
        return self._r.t

    def getTargetMoment(self) -> list[float]:  # noqa: N802
        return self._r.tau.tolist()

    def getRobotMode(self) -> int:  # noqa: N802
        return 7                          # ROBOT_MODE_RUNNING

    def getSafetyMode(self) -> int:  # noqa: N802
        return 3 if self._r.protective_stop else 1   # PROTECTIVE_STOP / NORMAL

    def isProtectiveStopped(self) -> bool:  # noqa: N802
        return self._r.protective_stop

    def isEmergencyStopped(self) -> bool:  # noqa: N802
        return False

    def isConnected(self) -> bool:  # noqa: N802
        return self._connected

    def disconnect(self) -> None:
        self._connected = False
