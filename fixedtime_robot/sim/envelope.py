r"""The robot's envelope: what the run loop's limiter and watchdog enforce, in one place for the
robot (:mod:`~fixedtime_robot.hardware.safety`) and for the verification of a design
(:func:`~fixedtime_robot.sim.batch.simulate_batch` with ``envelope=``).

On every cycle the torque request :math:`\tau^{req}_k` is rate-limited, then clipped
(:func:`limit_torque`):

.. math:: \tau^{sent}_k = \operatorname{clip}\big(\operatorname{clip}(\tau^{req}_k,
          \tau^{sent}_{k-1} - \dot\tau_{max} dt,\ \tau^{sent}_{k-1} + \dot\tau_{max} dt),
          -\tau_{max}, \tau_{max}\big),

and the state is checked (:func:`check_state`): finite, inside the URDF's position limits less
``joint_margin``, :math:`|\dot q_i| \le` ``velocity_scale`` x the URDF's velocity limit,
:math:`\|e\| \le` ``error_bound``. The watchdog stops a run when a state check fails, or when
the request stays past the torque or the rate limit for ``limit_time`` without a break. A
trajectory of a verification that the watchdog would stop has failed (:data:`STOP_REASONS`).

A named envelope (:data:`ENVELOPES`, ``--envelope NAME``) fixes the robot's own limits:
``urdf`` (the URDF's torque limits, no rate limit) and ``franka`` (the FCI's torque limits
87, 87, 87, 87, 12, 12, 12 N m and its ``controller_torque_discontinuity`` of 1000 N m/s).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidArgumentError
from ..jit import kernel
from ..model.dynamics import Dynamics

__all__ = ["Envelope", "EnvelopeArrays", "EnvelopeWatch", "ENVELOPES", "STOP_REASONS",
           "envelope_of", "bounded_limits", "check_state", "limit_torque", "envelope_rows"]

Array = NDArray[np.float64]

#: what :func:`check_state` returns
STATE_OK, STATE_NONFINITE, STATE_JOINT, STATE_VELOCITY, STATE_ERROR = range(5)
#: the bits :func:`limit_torque` returns
LIMIT_NONFINITE, LIMIT_RATE, LIMIT_TORQUE = 1, 2, 4
#: the watchdog's reason for each code :func:`envelope_rows` returns (0: none)
STOP_REASONS = ("", "non-finite", "joint-limit", "velocity-limit", "error-bound",
                "torque-limit", "torque-rate")


def _positive(name: str, value: Any, *, zero: bool = False) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"envelope: {name} must be a number, got {value!r}") from None
    if math.isnan(x) or not (x >= 0 if zero else x > 0):
        raise InvalidArgumentError(f"envelope: {name} must be {'>= 0' if zero else '> 0'} "
                                   f"(inf for none), got {value!r}")
    return x


def _per_joint(name: str, value: Any) -> float | tuple[float, ...] | None:
    if value is None:
        return None
    if np.ndim(value) == 0:
        return _positive(name, value)
    return tuple(_positive(name, x) for x in np.asarray(value, dtype=object).ravel())


@dataclass(frozen=True)
class Envelope:
    """The limits a run must stay inside (module docstring).

    Attributes:
        name: what the envelope is called (``urdf``, ``franka``, or ``custom``).
        tau_max: torque limits [N m], one value or per joint; None: the URDF's.
        torque_rate: torque-rate limits [N m/s], one value or per joint; None: none.
        joint_margin: distance inside the URDF's position limits that stops [rad].
        velocity_scale: stop past this fraction of the URDF's velocity limits (inf: none).
        error_bound: largest :math:`\\|e\\|` [rad] (inf: none); a verification from a larger
            initial error raises it to 1.5 x that error for the trajectory.
        limit_time: how long the request may stay past a limit before the stop [s].

    Raises:
        InvalidArgumentError: a value out of range (named, with the range).
    """

    name: str = "urdf"
    tau_max: float | tuple[float, ...] | None = None
    torque_rate: float | tuple[float, ...] | None = None
    joint_margin: float = 0.01
    velocity_scale: float = 1.0
    error_bound: float = 0.5
    limit_time: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "tau_max", _per_joint("tau_max [N m]", self.tau_max))
        object.__setattr__(self, "torque_rate",
                           _per_joint("torque_rate [N m/s]", self.torque_rate))
        _positive("joint_margin [rad]", self.joint_margin, zero=True)
        if not math.isfinite(float(self.joint_margin)):
            raise InvalidArgumentError(f"envelope: joint_margin must be finite, got "
                                       f"{self.joint_margin!r}")
        if 1 < _positive("velocity_scale", self.velocity_scale) < math.inf:
            raise InvalidArgumentError(f"envelope: velocity_scale must be in (0, 1] (a fraction of "
                                       f"the URDF's velocity limits) or inf for none, got "
                                       f"{self.velocity_scale!r}")
        _positive("error_bound [rad]", self.error_bound)
        _positive("limit_time [s]", self.limit_time, zero=True)

    def with_rate(self, torque_rate: Any) -> Envelope:
        """This envelope with another torque-rate limit [N m/s] (one value or per joint)."""
        return replace(self, torque_rate=torque_rate,
                       name=self.name if torque_rate == self.torque_rate else
                       f"{self.name}+rate")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (tuples as lists, inf as None)."""
        def plain(x: Any) -> Any:
            if isinstance(x, tuple):
                return [plain(y) for y in x]
            return None if isinstance(x, float) and math.isinf(x) else x
        return {k: plain(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Envelope:
        """The inverse of :meth:`to_dict`."""
        inf = (lambda x: math.inf if x is None else x)  # noqa: E731
        return cls(name=str(d.get("name", "custom")), tau_max=d.get("tau_max"),
                   torque_rate=d.get("torque_rate"),
                   joint_margin=float(d.get("joint_margin", 0.01)),
                   velocity_scale=inf(d.get("velocity_scale", 1.0)),
                   error_bound=inf(d.get("error_bound", 0.5)),
                   limit_time=inf(d.get("limit_time", 0.05)))

    def arrays(self, model: pin.Model, dt: float, tau_max: ArrayLike) -> EnvelopeArrays:
        """The per-joint arrays of this envelope on ``model`` at the control period ``dt`` [s]
        (``tau_max``: the URDF's torque limits [N m] ``(n,)``, used when the envelope has
        none)."""
        n = model.nv
        lim = np.asarray(tau_max, float) if self.tau_max is None else \
            _broadcast("tau_max", self.tau_max, n)
        rate = np.full(n, np.inf) if self.torque_rate is None else \
            _broadcast("torque_rate", self.torque_rate, n)
        lo, hi = bounded_limits(model)
        vlim = np.asarray(model.velocityLimit, dtype=float)
        v_max = np.where(vlim > 0, vlim * self.velocity_scale, np.inf)
        cycles = max(1, int(round(self.limit_time / dt))) if math.isfinite(self.limit_time) \
            else 2**62
        return EnvelopeArrays(np.minimum(lim, np.asarray(tau_max, float)), rate * dt,
                              lo + self.joint_margin, hi - self.joint_margin, v_max,
                              float(self.error_bound), cycles)


def _broadcast(name: str, value: Any, n: int) -> Array:
    a = np.asarray(value, dtype=float)
    if a.ndim and a.size != n:
        raise InvalidArgumentError(f"envelope: {name} must be one value or {n} (one per "
                                   f"joint), got {a.size}")
    return np.array(np.broadcast_to(a, (n,)), dtype=float)


@dataclass(frozen=True)
class EnvelopeArrays:
    """An :class:`Envelope` on one arm at one control period.

    Attributes:
        tau_max: torque limits [N m] ``(n,)``.
        step: the largest torque step per period, :math:`\\dot\\tau_{max} dt` [N m] ``(n,)``.
        lo, hi: the position limits less the margin [rad] ``(n,)`` (inf: none).
        v_max: velocity limits [rad/s] ``(n,)`` (inf: none).
        error_bound: largest :math:`\\|e\\|` [rad].
        limit_cycles: periods the request may stay past a limit before the stop.
    """

    tau_max: Array
    step: Array
    lo: Array
    hi: Array
    v_max: Array
    error_bound: float
    limit_cycles: int


#: the robots' own envelopes (module docstring)
ENVELOPES: dict[str, Envelope] = {
    "urdf": Envelope("urdf"),
    "franka": Envelope("franka", tau_max=(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
                       torque_rate=1000.0),
}


def envelope_of(name: str | None = None, torque_rate: Any = None) -> Envelope:
    """The named envelope (default ``urdf``), with ``torque_rate`` [N m/s] replacing its rate
    limit when given.

    Raises:
        InvalidArgumentError: an unknown name (the valid ones named).
    """
    key = "urdf" if name is None else str(name)
    if key not in ENVELOPES:
        raise InvalidArgumentError(f"--envelope must be one of {', '.join(ENVELOPES)}, got "
                                   f"{name!r}")
    env = ENVELOPES[key]
    return env if torque_rate is None else env.with_rate(torque_rate)


def bounded_limits(model: pin.Model) -> tuple[Array, Array]:
    """The URDF's position limits per velocity coordinate, ``(-inf, inf)`` where a joint has
    none (continuous joints, empty ranges)."""
    lo, hi = np.full(model.nv, -np.inf), np.full(model.nv, np.inf)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        if jm.nq == jm.nv == 1:
            a, b = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
            if np.isfinite(a) and np.isfinite(b) and b > a:
                lo[jm.idx_v], hi[jm.idx_v] = a, b
    return lo, hi


@kernel
def check_state(q: Array, v: Array, rq: Array, lo: Array, hi: Array, v_max: Array,
                e_max: float) -> int:
    r"""The state checks of one cycle, in the watchdog's order: finite, then
    :math:`lo \le q \le hi`, then :math:`|\dot q| \le \dot q_{max}`, then
    :math:`\|q - q_d\| \le e_{max}`; returns the first that fails (``STATE_*``)."""
    n = q.shape[0]
    total = 0.0
    for i in range(n):
        total += q[i] + v[i]
    if not math.isfinite(total):
        return 1
    for i in range(n):
        if q[i] < lo[i] or q[i] > hi[i]:
            return 2
    for i in range(n):
        if abs(v[i]) > v_max[i]:
            return 3
    e2 = 0.0
    for i in range(n):
        e2 += (q[i] - rq[i]) ** 2
    return 4 if math.sqrt(e2) > e_max else 0


@kernel
def limit_torque(req: Array, last: Array, step: Array, tau_max: Array, out: Array) -> int:
    r"""The limiters of the module docstring into ``out`` (and ``last``): the rate limit
    :math:`|\tau_k - \tau_{k-1}| \le` ``step``, then the clip to :math:`\pm\tau_{max}`.

    Returns the bits ``LIMIT_RATE`` (the rate limit acted) and ``LIMIT_TORQUE`` (the request
    is past :math:`\tau_{max}`), or ``LIMIT_NONFINITE`` alone, leaving ``out`` and ``last``
    unchanged, when ``req`` is not finite.
    """
    n = req.shape[0]
    total = 0.0
    for i in range(n):
        total += req[i]
    if not math.isfinite(total):
        return 1
    flags = 0
    for i in range(n):
        x = min(max(req[i], last[i] - step[i]), last[i] + step[i])
        if x != req[i]:
            flags |= 2
        if abs(req[i]) > tau_max[i]:
            flags |= 4
        x = min(max(x, -tau_max[i]), tau_max[i])
        out[i] = x
        last[i] = x
    return flags




@kernel
def envelope_rows(k: int, k_tr: int, q: Array, v: Array, rq: Array, tau_cmd: Array,
                  tau: Array, last: Array, step: Array, tau_max: Array, lo: Array, hi: Array,
                  v_max: Array, bound: Array, limit_cycles: int, idx: NDArray[np.int64],
                  rate_n: NDArray[np.int64], clip_n: NDArray[np.int64], tv: Array,
                  rate_peak: Array, code: NDArray[np.int64]) -> int:
    r"""The watchdog and the limiter of the run loop on every live row ``b`` (trajectory
    ``idx[b]``) of sample ``k``: :func:`check_state` on ``q[b], v[b]`` (error bound
    ``bound[idx[b]]``), then :func:`limit_torque` of ``tau_cmd[b]`` into ``tau[b]`` from the
    row's previous torque ``last[idx[b]]``, counting the periods in a row each limiter acted;
    the torque's total variation :math:`\sum_i|\tau_{k,i} - \tau_{k-1,i}|` is added to
    ``tv`` from sample ``k_tr`` on, and its largest step per joint kept in ``rate_peak`` [N m].
    A row the watchdog stops gets its previous torque in ``tau[b]``.

    Returns:
        The number of rows the watchdog stops, each with its code in ``code[b]`` (an index
        of :data:`STOP_REASONS`; 0 where the row goes on).
    """
    n = q.shape[1]
    old = np.empty(n)
    stopped = 0
    for b in range(q.shape[0]):
        r = idx[b]
        c = check_state(q[b], v[b], rq, lo, hi, v_max, bound[r])
        if c == 0:
            for i in range(n):
                old[i] = last[r, i]
            flags = limit_torque(tau_cmd[b], last[r], step, tau_max, tau[b])
            if flags & 1:  # a non-finite request: last[r] is left as it was
                c = 1
            else:
                rate_n[r] = rate_n[r] + 1 if flags & 2 else 0
                clip_n[r] = clip_n[r] + 1 if flags & 4 else 0
                if clip_n[r] >= limit_cycles:
                    c = 5
                elif rate_n[r] >= limit_cycles:
                    c = 6
                for i in range(n):
                    d = abs(tau[b, i] - old[i])
                    if math.isfinite(d):
                        if d > rate_peak[r, i]:
                            rate_peak[r, i] = d
                        if k >= k_tr:
                            tv[r] += d
        if c != 0:  # stopped: the arm holds the torque it had (the run loop sends no more)
            for i in range(n):
                tau[b, i] = last[r, i]
            stopped += 1
        code[b] = c
    return stopped


class EnvelopeWatch:
    r"""The envelope of one batch (:func:`envelope_rows`): its arrays, each trajectory's
    previous torque, its counters and figures, and the stops.

    Args:
        envelope: the envelope, or None (the torque limits ``lim`` alone: no rate limit, no
            state checks).
        model: the plant's model (position and velocity limits).
        dt: control period [s].
        lim: the batch's torque limits [N m] ``(n,)``.
        q0: the initial positions ``(B, n)`` (the nominal gravity the rate limit starts
            from).
        e0: the initial errors :math:`\|e(0)\|` [rad] ``(B,)`` (the error bound per
            trajectory).
        controller: the law (its nominal model; its allocation's ``active``).
        k_tr: the first sample of the chattering's window.
    """

    def __init__(self, envelope: Envelope | None, model: Any, dt: float, lim: Array,
                 q0: Array, e0: Array, controller: Any, k_tr: int) -> None:
        B, n = q0.shape
        self.controller, self.k_tr, self.dt = controller, k_tr, dt
        if envelope is None:  # the torque limits only: no rate limit, no state checks
            self.tau_max, self.step = lim, np.full(n, np.inf)
            self.lo, self.hi, self.v_max = (np.full(n, -np.inf), np.full(n, np.inf),
                                            np.full(n, np.inf))
            self.bound, self.cycles = np.full(B, np.inf), 2**62
        else:
            a = envelope.arrays(model, dt, lim)
            self.tau_max, self.step, self.lo, self.hi, self.v_max = (a.tau_max, a.step, a.lo,
                                                                     a.hi, a.v_max)
            self.bound, self.cycles = np.maximum(a.error_bound, 1.5 * e0), a.limit_cycles
        nominal = getattr(controller, "nominal", None)
        hold = nominal.gravity(np.ascontiguousarray(q0)) if isinstance(nominal, Dynamics) \
            else np.zeros((B, n))
        self.last = np.array(hold, dtype=float, order="C")  # what holds the arm at the start
        self.rate_n, self.clip_n = np.zeros(B, np.int64), np.zeros(B, np.int64)
        self.tv, self.rate_peak = np.zeros(B), np.zeros((B, n))
        self.reason, self.at = np.zeros(B, np.int64), np.full(B, np.nan)
        self.code = np.zeros(B, np.int64)
        self.stopped = np.zeros(B, bool)

    def rows(self, k: int, q: Array, v: Array, rq: Array, tau_cmd: Array, tau: Array,
             idx: NDArray[np.int64]) -> int:
        """The watchdog and the limiters on the live rows of sample ``k`` (``tau`` out);
        the number of rows stopped (their codes in ``code[:m]``, marked stopped)."""
        m = q.shape[0]
        halted = envelope_rows(k, self.k_tr, np.ascontiguousarray(q), np.ascontiguousarray(v),
                               np.ascontiguousarray(rq, dtype=float), tau_cmd, tau, self.last,
                               self.step, self.tau_max, self.lo, self.hi, self.v_max,
                               self.bound, self.cycles, idx, self.rate_n, self.clip_n, self.tv,
                               self.rate_peak, self.code[:m])
        if halted:
            rows = idx[self.code[:m] != 0]
            self.stopped[rows] = True
            self.reason[rows] = self.code[:m][self.code[:m] != 0]
            self.at[rows] = k * self.dt
        return int(halted)

    def allocated(self, m: int) -> NDArray[np.bool_]:
        """Rows whose law put a joint at a bound of its own allocation box (torque or rate)
        in its last call ``(m,)``."""
        act = getattr(self.controller, "active", None)
        if isinstance(act, np.ndarray) and act.shape == (m,):
            return act > 0
        return np.zeros(m, bool)
