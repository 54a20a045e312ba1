r"""The safety layer of the real-time loop: limits on what is sent, a watchdog, the safe stop.

**Limiters** (every cycle, on the torque sent to the robot, :class:`TorqueLimiter`): the rate,
then the magnitude,

.. math:: \tau^{sent}_k = \operatorname{clip}\big(\operatorname{clip}(\tau^{req}_k,
          \tau^{sent}_{k-1} - \dot\tau_{max} dt,\ \tau^{sent}_{k-1} + \dot\tau_{max} dt),
          -\tau_{max}, \tau_{max}\big),

so a Franka never sees a step above its 1000 N m/s (``controller_torque_discontinuity``) or a
torque past its range. Brief limiting is normal (a transient); when the law's request stays
past either limit for ``limit_time`` the law has lost authority and the watchdog stops.

**Watchdog** (:class:`Watchdog`), each cycle, in this order; the first that trips names the
stop reason:

==================  ====================================================================
``deadline``        the wall time since the previous state passed ``deadline`` [s]
``stale-state``     the robot's time did not advance for ``stale_cycles`` reads
``non-finite``      a non-finite position or velocity, or a non-finite torque from the law
``joint-limit``     a position within ``joint_margin`` of (or past) the URDF's limits
``velocity-limit``  :math:`|\dot q_i| >` ``velocity_scale`` x the URDF's velocity limit
``error-bound``     :math:`\|e\| = \|q - q_d\| >` ``error_bound``
``torque-limit``    the request past :math:`\tau_{max}` for ``limit_time`` without a break
``torque-rate``     the request past :math:`\dot\tau_{max}` for ``limit_time`` without a break
``interrupted``     Ctrl-C, SIGTERM, SIGHUP or SIGQUIT
==================  ====================================================================

**Safe stop** (:class:`SafeStop`), through the nominal model, in two phases. While the arm moves
faster than ``hold_velocity`` (:math:`\|\dot q\|_\infty`), damp every joint to a first-order
decay of time constant :math:`T` (``stop_time``), which only ever takes energy out:

.. math:: \tau = \hat n(q, \dot q) - \hat M(q)\,\dot q / T,
          \qquad \hat n = \hat C(q,\dot q)\dot q + \hat g(q);

then hold, critically damped, the pose that decay would reach,
:math:`q_r = q_h + T\dot q_h` (fixed at the switch :math:`(q_h, \dot q_h)`):

.. math:: \tau = \hat n(q, \dot q) + \hat M(q)\big((q_r - q)/T^2 - 2\dot q/T\big)

(damping alone lets the arm drift at :math:`T\,\Delta g / \hat M` under the nominal model's
gravity error; a hold toward a pose fixed while the arm is still fast would fight it). Both go
through the same rate limit and the robot's own torque limits (not ``tau_scale``, which limits
the law), until :math:`\|\dot q\|_\infty <` ``rest_velocity`` for ``rest_time``; then the
backend holds (brakes or its position controller). A stop that does not reach rest within
``stop_timeout`` holds anyway, and its line says which joint still moves and why. The damping
lasts at most five time constants (:data:`~fixedtime_robot.hardware.loop.DAMP_TIME_CONSTANTS`):
what is left then is the drift the nominal model's gravity error drives, which only the hold
stops.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidArgumentError
from ..model.dynamics import Dynamics
from ..sim.envelope import (
    LIMIT_NONFINITE,
    LIMIT_RATE,
    LIMIT_TORQUE,
    STATE_JOINT,
    STATE_NONFINITE,
    STATE_OK,
    STATE_VELOCITY,
    bounded_limits,
    check_state,
    limit_torque,
)

__all__ = ["SafetyLimits", "TorqueLimiter", "Watchdog", "SafeStop", "REASONS", "STATUS",
           "bounded_limits", "check_state", "limit_torque", "joint_labels"]

Array = NDArray[np.float64]

#: every stop reason, in the watchdog's order, and the result status each one gives (a run that
#: reached its end, ``"completed"``, is then judged: ``"settled"`` or ``"not-settled"``)
STATUS: dict[str, str] = {
    "completed": "completed", "deadline": "safety-stop", "stale-state": "safety-stop",
    "non-finite": "diverged", "joint-limit": "safety-stop", "velocity-limit": "safety-stop",
    "torque-limit": "safety-stop", "torque-rate": "safety-stop", "error-bound": "error-bound",
    "robot-error": "safety-stop", "interrupted": "interrupted",
}
REASONS = tuple(STATUS)


def _positive(name: str, value: float, *, inf: bool = True, zero: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"safety: {name} must be a number, got {value!r}") from None
    ok = (x >= 0 if zero else x > 0) and not math.isnan(x) and (inf or math.isfinite(x))
    if not ok:
        rng = (">= 0" if zero else "> 0") + (" (inf for none)" if inf else ", finite")
        raise InvalidArgumentError(f"safety: {name} must be {rng}, got {value!r}")
    return x


@dataclass(frozen=True)
class SafetyLimits:
    """The watchdog's thresholds and the safe stop's parameters (module docstring).

    Attributes:
        deadline: longest wall time between two states [s] (default 20 periods, the number of
            missed packets after which a Franka stops; None: 20 periods of the backend).
        stale_cycles: reads in a row whose robot time did not advance.
        joint_margin: distance inside the URDF's position limits that trips [rad].
        velocity_scale: trip past this fraction of the URDF's velocity limits (inf: none).
        tau_scale: the torque limit as a fraction of the robot's (and the URDF's) limits.
        dtau_max: torque-rate limit [N m/s], one value or per joint; None: the robot's.
        limit_time: how long the request may stay past a limit before the stop [s].
        error_bound: largest :math:`\\|e\\|` [rad] (inf: none).
        stop_time: the safe stop's time constant :math:`T` [s].
        hold_velocity: below this :math:`\\|\\dot q\\|_\\infty` the safe stop turns from
            damping to holding [rad/s].
        rest_velocity: :math:`\\|\\dot q\\|_\\infty` below which the arm is at rest [rad/s].
        rest_time: how long it must stay at rest before the hold [s].
        stop_timeout: longest safe stop before the hold regardless [s].
        start_tolerance: largest :math:`\\|q(0) - q_d(0)\\|_\\infty` at which a run may start
            [rad] (the reference must start where the robot is).

    Raises:
        InvalidArgumentError: a value out of range (named, with the range).
    """

    deadline: float | None = None
    stale_cycles: int = 3
    joint_margin: float = 0.01
    velocity_scale: float = 1.0
    tau_scale: float = 1.0
    dtau_max: float | tuple[float, ...] | None = None
    limit_time: float = 0.05
    error_bound: float = 0.5
    stop_time: float = 0.1
    hold_velocity: float = 0.5
    rest_velocity: float = 0.01
    rest_time: float = 0.05
    stop_timeout: float = 3.0
    start_tolerance: float = 0.2

    def __post_init__(self) -> None:
        if self.deadline is not None:
            _positive("deadline [s]", self.deadline)
        if isinstance(self.stale_cycles, bool) or int(self.stale_cycles) != self.stale_cycles \
                or self.stale_cycles < 1:
            raise InvalidArgumentError(f"safety: stale_cycles must be an integer >= 1, got "
                                       f"{self.stale_cycles!r}")
        _positive("joint_margin [rad]", self.joint_margin, inf=False, zero=True)
        if 1 < _positive("velocity_scale", self.velocity_scale) < math.inf:
            raise InvalidArgumentError(f"safety: velocity_scale must be in (0, 1] (a fraction of "
                                       f"the URDF's velocity limits) or inf for none, got "
                                       f"{self.velocity_scale!r}")
        if not 0 < float(self.tau_scale) <= 1:
            raise InvalidArgumentError(f"safety: tau_scale must be in (0, 1], got "
                                       f"{self.tau_scale!r}")
        if self.dtau_max is not None:
            for x in np.atleast_1d(np.asarray(self.dtau_max, dtype=float)):
                _positive("dtau_max [N m/s]", x)
        _positive("limit_time [s]", self.limit_time, zero=True)
        _positive("error_bound [rad]", self.error_bound)
        _positive("stop_time [s]", self.stop_time, inf=False)
        _positive("hold_velocity [rad/s]", self.hold_velocity, inf=False)
        _positive("rest_velocity [rad/s]", self.rest_velocity, inf=False)
        _positive("rest_time [s]", self.rest_time, inf=False, zero=True)
        _positive("stop_timeout [s]", self.stop_timeout, inf=False)
        _positive("start_tolerance [rad]", self.start_tolerance)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (tuples as lists)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


class TorqueLimiter:
    r"""The rate limit, then the clip (:func:`limit_torque`), counting the cycles in a row each
    one has acted.

    Args:
        tau_max: torque limits [N m] ``(n,)``.
        dtau_max: torque-rate limits [N m/s] ``(n,)``.
        dt: control period [s].
        tau0: the torque the robot holds before the first command ``(n,)`` (what the rate
            limit starts from).
    """

    def __init__(self, tau_max: ArrayLike, dtau_max: ArrayLike, dt: float,
                 tau0: ArrayLike) -> None:
        self.tau_max = np.array(tau_max, dtype=float)
        self.step = np.array(np.broadcast_to(dtau_max, self.tau_max.shape), dtype=float) * dt
        self.last = np.array(tau0, dtype=float)
        self.rate_limited = self.clipped = 0  # consecutive cycles

    def __call__(self, req: Array, out: Array) -> bool:
        """Limit the request ``req`` ``(n,)`` into ``out``; False (nothing written) when it is
        not finite."""
        flags = limit_torque(req, self.last, self.step, self.tau_max, out)
        if flags & LIMIT_NONFINITE:
            return False
        self.rate_limited = self.rate_limited + 1 if flags & LIMIT_RATE else 0
        self.clipped = self.clipped + 1 if flags & LIMIT_TORQUE else 0
        return True


def joint_labels(model: pin.Model) -> list[str]:
    """``"joint 4 (panda_joint4)"`` per velocity coordinate: its number, and the name of the
    URDF joint it belongs to (as every other message names a joint)."""
    labels = [f"joint {i + 1}" for i in range(model.nv)]
    for j in range(1, model.njoints):
        jm = model.joints[j]
        for i in range(jm.idx_v, jm.idx_v + jm.nv):
            labels[i] = f"joint {i + 1} ({model.names[j]})"
    return labels


class Watchdog:
    """The checks of one run (module docstring); each returns the reason that trips, or None,
    and leaves a one-line :attr:`detail`.

    Args:
        limits: the thresholds.
        model: the arm's model (position and velocity limits).
        dt: control period [s].
    """

    def __init__(self, limits: SafetyLimits, model: pin.Model, dt: float) -> None:
        self.limits = limits
        self.dt = float(dt)
        self.deadline = 20 * self.dt if limits.deadline is None else float(limits.deadline)
        lo, hi = bounded_limits(model)
        self.lo, self.hi = lo + limits.joint_margin, hi - limits.joint_margin
        vlim = np.asarray(model.velocityLimit, dtype=float)
        self.v_max = np.where(vlim > 0, vlim * limits.velocity_scale, np.inf)
        self.e_max = float(limits.error_bound)
        self.limit_cycles = max(1, int(round(limits.limit_time / self.dt))) \
            if math.isfinite(limits.limit_time) else math.inf
        self._t_last = -math.inf
        self._stale = 0
        self.detail = ""
        self.joints = joint_labels(model)

    def state(self, period: float, t: float, q: Array, v: Array, rq: Array) -> str | None:
        """The checks on a new state: deadline, stale, finite, joint and velocity limits, error
        bound.

        Args:
            period: wall time since the previous state [s] (0 for the first).
            t: the robot's time [s].
            q: positions ``(n,)``.
            v: velocities ``(n,)``.
            rq: the desired positions at ``t`` ``(n,)``.
        """
        if period > self.deadline:
            self.detail = (f"{period * 1e3:.1f} ms between two states, past the deadline "
                           f"{self.deadline * 1e3:.1f} ms")
            return "deadline"
        if t <= self._t_last:
            self._stale += 1
            if self._stale >= self.limits.stale_cycles:
                self.detail = (f"the robot's time stayed at {t:.4f} s for {self._stale} reads "
                               "in a row")
                return "stale-state"
        else:
            self._stale, self._t_last = 0, t
        code = check_state(q, v, rq, self.lo, self.hi, self.v_max, self.e_max) \
            if math.isfinite(t) else STATE_NONFINITE
        return None if code == STATE_OK else self._explain(code, q, v, rq)

    def _explain(self, code: int, q: Array, v: Array, rq: Array) -> str:
        """The reason and its detail for a failed :func:`check_state`."""
        if code == STATE_NONFINITE:
            self.detail = (f"non-finite state: q = {np.round(q, 4).tolist()}, v = "
                           f"{np.round(v, 4).tolist()}")
            return "non-finite"
        if code == STATE_JOINT:
            i = int(np.flatnonzero((q < self.lo) | (q > self.hi))[0])
            self.detail = (f"{self.joints[i]} at {q[i]:.4g} rad, outside [{self.lo[i]:.4g}, "
                           f"{self.hi[i]:.4g}] (the URDF's limits less "
                           f"{self.limits.joint_margin:g} rad)")
            return "joint-limit"
        if code == STATE_VELOCITY:
            i = int(np.flatnonzero(np.abs(v) > self.v_max)[0])
            self.detail = (f"{self.joints[i]} at {v[i]:.4g} rad/s, past {self.v_max[i]:.4g} "
                           "rad/s")
            return "velocity-limit"
        self.detail = (f"||e|| = {np.linalg.norm(q - rq):.3g} rad, past the error bound "
                       f"{self.e_max:g} rad")
        return "error-bound"

    def command(self, req: Array, limiter: TorqueLimiter, finite: bool) -> str | None:
        """The checks on a command: finite, sustained limiting.

        Args:
            req: the torque asked for, less what the robot adds ``(n,)``.
            limiter: the limiter after it limited ``req``.
            finite: what the limiter returned.
        """
        if not finite:
            self.detail = f"the law returned a non-finite torque {req.tolist()}"
            return "non-finite"
        for reason, count, what in (("torque-limit", limiter.clipped, "torque"),
                                    ("torque-rate", limiter.rate_limited, "torque rate")):
            if count >= self.limit_cycles:
                self.detail = (f"the law asked for more than the {what} limit for {count} "
                               f"cycles ({count * self.dt:.3g} s) in a row")
                return reason
        return None


class SafeStop:
    r"""The law of the safe stop (module docstring), in the law's convention (gravity
    included).

    Args:
        nominal: the nominal model the law knows.
        limits: ``stop_time`` (:math:`T`), ``hold_velocity``, ``rest_velocity``,
            ``rest_time``.
        dt: control period [s].

    Attributes:
        q_rest: :math:`q_r` ``(n,)``, set when the hold begins (None before).
    """

    def __init__(self, nominal: pin.Model, limits: SafetyLimits, dt: float) -> None:
        self.dyn = Dynamics(nominal)
        self.limits = limits
        self.rest_cycles = max(1, int(round(limits.rest_time / dt)))
        self._still = 0
        self.q_rest: Array | None = None

    def torque(self, q: Array, v: Array) -> Array:
        """The stopping torque [N m] ``(n,)`` at ``(q, v)``: damping, then (once slower than
        ``hold_velocity``, which fixes ``q_rest``) the hold."""
        T = self.limits.stop_time
        if self.q_rest is None and np.max(np.abs(v)) < self.limits.hold_velocity:
            self.q_rest = q + T * v
        if self.q_rest is None:
            acc = -v / T
        else:
            acc = (self.q_rest - q) / T**2 - 2.0 * v / T
        return self.dyn.nle(q, v) + self.dyn.mass_matrix(q) @ acc

    def gravity(self, q: Array) -> Array:
        r""":math:`\hat g(q)` [N m] ``(n,)`` of the nominal model."""
        return self.dyn.gravity(q)

    def at_rest(self, v: Array) -> bool:
        """True once :math:`\\|\\dot q\\|_\\infty <` ``rest_velocity`` for ``rest_time``."""
        still = bool(np.all(np.abs(v) < self.limits.rest_velocity))
        self._still = self._still + 1 if still else 0
        return self._still >= self.rest_cycles
