r"""Can the robot follow the reference at all? The torque, torque rate, velocity and position a
reference needs, against the robot's envelope, before any design, simulation or run.

A tracking law can only do what the arm allows: where the reference itself needs more torque
than a joint has (gravity above a limit, a payload too heavy), no gain makes the error settle,
and a design verified on it (or a campaign over it) would report a settling that the arm never
delivers. :func:`check_reference` samples the reference every ``samples_dt`` over
:math:`[0, \text{duration}]` and computes, per joint :math:`i` and sample :math:`t_k`,

.. math::

    \tau^{need}(m) = \operatorname{RNEA}(q_d, \dot q_d, \ddot q_d)
                    + m\,\operatorname{RNEA}_p(q_d, \dot q_d, \ddot q_d),
    \qquad
    |\tau^{need}_i| \le \max_{m \in \{m_-, m_+\}} |\tau^{need}_i(m)|
                       + |B_i \dot q_{d,i}| + F_{c,i},

on the **nominal** model (the one the law knows), where
:math:`m\,\operatorname{RNEA}_p = J_p^T m (\ddot p - g) + \dots` is the inverse dynamics of a
point mass :math:`m` at the payload frame
(:func:`~fixedtime_robot.model.payload.unit_payload_model`): the torque is affine in the mass,
so the two ends of the payload range bracket it. :math:`B, F_c` are the plant's viscous and
Coulomb friction (a realism profile's; the Coulomb term is counted at its full level, since at
rest the stiction may take any value up to it). It then compares:

=================  ==========================================================================
``torque``         :math:`|\tau^{need}_i|` against :math:`\tau_{max,i}` [N m]
``torque-rate``    :math:`|\Delta\tau^{need}_i| / \Delta t` (without the Coulomb jump) against
                   the rate limit [N m/s]
``velocity``       :math:`|\dot q_{d,i}|` against the URDF's velocity limit [rad/s]
``position``       :math:`q_{d,i}` inside the URDF's position limits less ``joint_margin``
                   [rad] (continuous joints have none)
=================  ==========================================================================

The worst sample of each quantity that fails is a :class:`Shortfall`; :class:`Feasibility`
holds them and says the first in one line: ``the reference needs 1.11x joint 1 (shoulder)'s
torque limit at t = 0.53 s: 97.6 N m against 87 N m (...)``. :func:`check_run` checks a
:class:`~fixedtime_robot.sim.build.Run` with its own objects.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidArgumentError
from ..model.configuration import configuration
from ..model.payload import PayloadRange, unit_payload_model
from ..model.payload import payload_frame as frame_index
from ..trajectories import Trajectory
from .envelope import bounded_limits

__all__ = ["Shortfall", "Feasibility", "check_reference", "check_run", "inverse_dynamics",
           "needed_torque", "QUANTITIES"]

Array = NDArray[np.float64]

#: the quantities checked, in the order a refusal names them
QUANTITIES = ("torque", "velocity", "position", "torque-rate")
#: the most samples one check evaluates (a 100 s reference at 1 ms; a longer one: evenly)
MAX_SAMPLES = 100_001
_PRISMATIC = ("JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned")


@dataclass(frozen=True)
class Shortfall:
    """The worst sample at which the reference needs more than one limit allows.

    Attributes:
        what: ``"torque"``, ``"velocity"``, ``"position"`` or ``"torque-rate"``.
        joint: the joint's index in ``q`` (0-based; the line says ``joint joint + 1``).
        name: the joint's name.
        t: the time of the sample [s].
        needed: what the reference needs there: :math:`|\\tau|` [N m], :math:`|\\dot q|`
            [rad/s], the position :math:`q` [rad] (signed) or :math:`|\\dot\\tau|` [N m/s].
        limit: the limit it is compared with (for a position, the bound it passes, signed).
        unit: the unit of both (``"N m"``, ``"N"``, ``"rad/s"``, ``"m/s"``, ``"rad"``,
            ``"m"``, ``"N m/s"``, ``"N/s"``).
    """

    what: str
    joint: int
    name: str
    t: float
    needed: float
    limit: float
    unit: str

    @property
    def ratio(self) -> float:
        """needed / limit (for a position: how far past the bound, in units of it; > 1)."""
        if self.what == "position":
            return 1.0 + abs(self.needed - self.limit) / max(abs(self.limit), 1e-12)
        return self.needed / self.limit if self.limit > 0 else math.inf

    def line(self) -> str:
        """``needs 1.11x joint 1 (shoulder)'s torque limit at t = 0.53 s: 97.6 N m against
        87 N m`` (no subject, no terms)."""
        who = f"joint {self.joint + 1} ({self.name})"
        if self.what == "position":
            side = "above its upper" if self.needed > self.limit else "below its lower"
            return (f"takes {who} to {self.needed:.4g} {self.unit} at t = {self.t:.3g} s, "
                    f"{side} limit {self.limit:.4g} {self.unit} (the URDF's less the margin)")
        return (f"needs {self.ratio:.3g}x {who}'s {self.what} limit at t = {self.t:.3g} s: "
                f"{self.needed:.4g} {self.unit} against {self.limit:.4g} {self.unit}")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (finite numbers only: a shortfall's limit is finite)."""
        return {"what": self.what, "joint": self.joint, "name": self.name, "t": self.t,
                "needed": self.needed, "limit": self.limit, "unit": self.unit,
                "ratio": self.ratio}


@dataclass(frozen=True)
class Feasibility:
    """What :func:`check_reference` found.

    Attributes:
        shortfalls: the worst shortfall of each quantity that fails, in :data:`QUANTITIES`'
            order (empty: the reference fits).
        terms: what the torque counts, for the line (``"inverse dynamics of the nominal model
            with the payload 0-3 kg at frame 'panda_hand', the lab profile's friction"``).
        peaks: per quantity checked against a finite limit, the largest needed/limit over
            joints and samples (positions: how close to a bound, 1 at it).
        duration: the horizon checked [s].
        samples: how many samples.
    """

    shortfalls: tuple[Shortfall, ...]
    terms: str
    peaks: dict[str, float] = field(default_factory=dict)
    duration: float = 0.0
    samples: int = 0

    @property
    def ok(self) -> bool:
        """True when the reference fits every limit checked."""
        return not self.shortfalls

    def line(self) -> str:
        """One sentence: the first shortfall, with the terms of the torque (and the other
        quantities that fail), or what fits."""
        if self.ok:
            peaks = ", ".join(f"{k} {v:.2f}" for k, v in self.peaks.items())
            return (f"the reference fits the envelope over {self.duration:.3g} s (peak "
                    f"needed/limit: {peaks or 'no finite limit'}; {self.terms})")
        first, more = self.shortfalls[0], [s.what for s in self.shortfalls[1:]]
        also = f"; also past its {', '.join(more)} limit" if more else ""
        return f"the reference {first.line()} ({self.terms}){also}"

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: ``ok``, the line, the shortfalls, the terms, the peaks."""
        return {"ok": self.ok, "line": self.line(),
                "shortfalls": [s.to_dict() for s in self.shortfalls], "terms": self.terms,
                "peaks": {k: float(v) for k, v in self.peaks.items()},
                "duration": self.duration, "samples": self.samples}


def _per_joint(name: str, value: Any, n: int, *, none: float) -> Array:
    """One value or ``n`` as an array (None: ``none``); >= 0, not nan."""
    if value is None:
        return np.full(n, none)
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"feasibility: {name} must be numbers, got {value!r}") \
            from None
    if a.ndim > 1 or (a.ndim == 1 and a.size != n):
        raise InvalidArgumentError(f"feasibility: {name} must be one value or {n} (one per "
                                   f"joint), got {a.size}")
    if np.any(np.isnan(a)) or np.any(a < 0):
        raise InvalidArgumentError(f"feasibility: {name} must be >= 0 (inf for none), got "
                                   f"{np.ravel(a).tolist()}")
    return np.array(np.broadcast_to(a, (n,)), dtype=float)


def _payload(payload: Any, frame: str | None) -> PayloadRange:
    """A :class:`PayloadRange` of ``(low, high)``, one mass, or a range."""
    if isinstance(payload, PayloadRange):
        return payload if frame is None else PayloadRange(payload.low, payload.high, frame)
    if isinstance(payload, (tuple, list)) and len(payload) == 2:
        return PayloadRange(payload[0], payload[1], frame)
    if isinstance(payload, (int, float, np.integer, np.floating)) \
            and not isinstance(payload, bool):
        return PayloadRange(float(payload), float(payload), frame)
    raise InvalidArgumentError(f"feasibility: payload must be a mass, (low, high) [kg] or a "
                               f"PayloadRange, got {payload!r}")


def _limit_or_none(a: Array) -> Array:
    """0 and inf both mean no limit: inf."""
    return np.where((a > 0) & np.isfinite(a), a, np.inf)


def _worst(what: str, needed: Array, limit: Array, t: Array, names: Sequence[str],
           units: Sequence[str]) -> tuple[Shortfall | None, float | None]:
    """The worst needed/limit of ``needed`` ``(K, n)`` against ``limit`` ``(n,)``: a
    :class:`Shortfall` when past 1 (else None), and the peak ratio (None: no finite limit)."""
    finite = np.isfinite(limit)
    if not finite.any() or needed.size == 0:
        return None, None
    ratio = np.where(finite, needed / np.where(finite, limit, 1.0), 0.0)
    k, i = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
    peak = float(ratio[k, i])
    if peak <= 1.0 + 1e-12:
        return None, peak
    return Shortfall(what, int(i), names[i], float(t[k]), float(needed[k, i]),
                     float(limit[i]), units[i]), peak


def _position(q: Array, lo: Array, hi: Array, t: Array, names: Sequence[str],
              units: Sequence[str]) -> tuple[Shortfall | None, float | None]:
    """The sample furthest past ``[lo, hi]`` (a Shortfall, else None) and the peak of
    :math:`|q - c| / (h/2)` (1 at a bound; None when no joint has a bound)."""
    bounded = np.isfinite(lo) & np.isfinite(hi)
    if not bounded.any() or q.size == 0:
        return None, None
    past = np.where(bounded, np.maximum(lo - q, q - hi), -np.inf)
    k, i = np.unravel_index(int(np.argmax(past)), past.shape)
    lo_b, hi_b = np.where(bounded, lo, -1.0), np.where(bounded, hi, 1.0)
    half = np.where(bounded & (hi_b > lo_b), (hi_b - lo_b) / 2, np.inf)
    mid = (hi_b + lo_b) / 2
    peak = float(np.max(np.where(bounded, np.abs(q - mid) / half, 0.0)))
    if past[k, i] <= 1e-12:
        return None, peak
    bound = lo[i] if q[k, i] < lo[i] else hi[i]
    return Shortfall("position", int(i), names[i], float(t[k]), float(q[k, i]),
                     float(bound), units[i]), peak


def _rnea(model: pin.Model, q: Array, v: Array, a: Array) -> Array:
    """RNEA at every row of ``(K, nq)``, ``(K, nv)``, ``(K, nv)``: ``(K, nv)`` [N m]."""
    data = model.createData()
    out = np.empty((q.shape[0], model.nv))
    for k in range(q.shape[0]):
        out[k] = pin.rnea(model, data, q[k], v[k], a[k])
    return out


def _sample(model: pin.Model, reference: Trajectory, t: Array) -> tuple[Array, ...]:
    """``q, v, a`` ``(K, n)`` of the reference at ``t`` ``(K,)``, and Pinocchio's ``q``
    ``(K, nq)``."""
    n, K = model.nv, t.size
    q, v, a = (np.asarray(x, dtype=float).reshape(K, -1) for x in reference(t))
    if q.shape[1] != n or v.shape[1] != n or a.shape[1] != n:
        raise InvalidArgumentError(f"feasibility: the reference has {q.shape[1]} joints, the "
                                   f"model {n}")
    return q, v, a, configuration(model, q)


def _torques(model: pin.Model, qc: Array, v: Array, a: Array,
             pr: PayloadRange) -> tuple[Array, Array]:
    """RNEA of the model, and of a 1 kg point mass at the payload frame alone (zeros without a
    payload): a payload ``m`` needs ``tau0 + m tau_p``."""
    tau0 = _rnea(model, qc, v, a)
    tau_p = _rnea(unit_payload_model(model, pr.frame), qc, v, a) if pr.high > 0 \
        else np.zeros_like(tau0)
    return tau0, tau_p


def inverse_dynamics(model: pin.Model, reference: Trajectory, t: ArrayLike, *,
                     payload: float = 0.0, payload_frame: str | None = None) -> Array:
    r"""The signed torque the reference needs on ``model`` carrying ``payload``:

    .. math:: \tau(t) = \operatorname{RNEA}(q_d, \dot q_d, \ddot q_d)
              + m\,\operatorname{RNEA}_p(q_d, \dot q_d, \ddot q_d)

    (affine in :math:`m`: the 1 kg point mass's inverse dynamics times :math:`m`).

    Args:
        model: the model (the nominal one, for a feasibility check).
        reference: the trajectory (joint angles ``(n,)``, ``n = model.nv``).
        t: times [s] ``(K,)``.
        payload: the point mass [kg], >= 0.
        payload_frame: its frame (None: the tool frame).

    Returns:
        ``(K, n)`` [N m].
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    pr = _payload(payload, payload_frame)
    _, v, a, qc = _sample(model, reference, t)
    tau0, tau_p = _torques(model, qc, v, a, pr)
    return tau0 + pr.high * tau_p


def needed_torque(model: pin.Model, reference: Trajectory, t: ArrayLike, *,
                  payload: Any = (0.0, 0.0), payload_frame: str | None = None,
                  viscous: ArrayLike | None = None,
                  coulomb: ArrayLike | None = None) -> Array:
    r"""The torque magnitude the reference needs per joint, over the payload range, with the
    friction (what :func:`check_reference` compares with the torque limits):

    .. math:: |\tau^{need}_i| = \max_{m\in\{m_-, m_+\}} |\tau_i(m)|
              + |B_i\dot q_{d,i}| + F_{c,i}

    Args:
        model, reference, payload, payload_frame, viscous, coulomb: as :func:`check_reference`.
        t: times [s] ``(K,)``.

    Returns:
        ``(K, n)`` [N m], >= 0.
    """
    t = np.atleast_1d(np.asarray(t, dtype=float))
    n, pr = model.nv, _payload(payload, payload_frame)
    _, v, a, qc = _sample(model, reference, t)
    tau0, tau_p = _torques(model, qc, v, a, pr)
    B = _per_joint("viscous [N m s/rad]", viscous, n, none=0.0)
    Fc = _per_joint("coulomb [N m]", coulomb, n, none=0.0)
    return np.maximum(np.abs(tau0 + pr.low * tau_p), np.abs(tau0 + pr.high * tau_p)) \
        + np.abs(B * v) + Fc


def check_reference(model: pin.Model, reference: Trajectory, duration: float, *,
                    tau_max: ArrayLike, velocity_limit: ArrayLike | None = None,
                    position_limits: tuple[ArrayLike, ArrayLike] | None = None,
                    joint_margin: float = 0.0, torque_rate: ArrayLike | None = None,
                    payload: Any = (0.0, 0.0), payload_frame: str | None = None,
                    viscous: ArrayLike | None = None, coulomb: ArrayLike | None = None,
                    samples_dt: float = 1e-3, joint_names: Sequence[str] | None = None,
                    friction_source: str | None = None,
                    model_source: str = "the nominal model") -> Feasibility:
    r"""The torque, torque rate, velocity and position ``reference`` needs over
    :math:`[0, \text{duration}]`, against the limits (module docstring):

    .. math::

        |\tau^{need}_i| = \max_{m\in\{m_-, m_+\}}
            |\operatorname{RNEA}(q_d, \dot q_d, \ddot q_d)_i + m\,(J_p^T(\ddot p - g) + \dots)_i|
            + |B_i \dot q_{d,i}| + F_{c,i}
        \;\le\; \tau_{max,i}

    Args:
        model: the nominal model the law knows (its gravity included).
        reference: the trajectory; its positions are joint angles ``(K, n)``,
            ``n = model.nv`` (a continuous joint's angle; :mod:`~fixedtime_robot.model
            .configuration`).
        duration: the horizon [s], > 0.
        tau_max: torque limits [N m], one value or ``(n,)`` (inf or 0: none).
        velocity_limit: [rad/s], one value or ``(n,)``; None: the model's ``velocityLimit``
            (0 or inf: none).
        position_limits: ``(lo, hi)`` [rad] ``(n,)`` each; None: the URDF's
            (:func:`~fixedtime_robot.sim.envelope.bounded_limits`: continuous joints and
            empty ranges have none).
        joint_margin: distance inside the position limits the reference must keep [rad].
        torque_rate: torque-rate limits [N m/s], one value or ``(n,)``; None: not checked.
        payload: ``(low, high)`` [kg], one mass, or a
            :class:`~fixedtime_robot.model.payload.PayloadRange` (its frame unless
            ``payload_frame`` is given).
        payload_frame: the frame carrying the payload (None: the tool frame, the last frame
            on the last joint: :func:`~fixedtime_robot.model.payload.payload_frame`).
        viscous: the plant's viscous friction :math:`B` [N m s/rad], one value or ``(n,)``.
        coulomb: its Coulomb level :math:`F_c` [N m], one value or ``(n,)``.
        samples_dt: the sampling step [s], > 0.
        joint_names: the joints' names ``(n,)`` (default the model's).
        friction_source: what the friction is, for the line (default ``"friction B, F_c"``).
        model_source: what ``model`` is, for the line.

    Returns:
        The :class:`Feasibility`.

    Raises:
        InvalidArgumentError: a bad duration, step, limit, payload, frame or reference size.
    """
    n = model.nv
    duration, samples_dt = float(duration), float(samples_dt)
    if not (math.isfinite(duration) and duration > 0):
        raise InvalidArgumentError(f"feasibility: duration must be a finite time > 0 s, got "
                                   f"{duration}")
    if not (math.isfinite(samples_dt) and samples_dt > 0):
        raise InvalidArgumentError(f"feasibility: samples_dt must be > 0 s, got {samples_dt}")
    K = int(math.ceil(duration / samples_dt - 1e-9)) + 1
    if K > MAX_SAMPLES:  # a long run: MAX_SAMPLES evenly spaced samples (the rate is coarser)
        K = MAX_SAMPLES
    pr = _payload(payload, payload_frame)
    names = list(joint_names) if joint_names is not None else \
        [str(model.names[j]) for j in range(1, model.njoints)][:n]
    if len(names) != n:
        raise InvalidArgumentError(f"feasibility: {len(names)} joint names for {n} joints")
    prismatic = np.zeros(n, bool)
    prismatic[[jm.idx_v for jm in model.joints[1:] if jm.shortname() in _PRISMATIC]] = True
    t = np.linspace(0.0, duration, K)
    q, v, a, qc = _sample(model, reference, t)
    tau0, tau_p = _torques(model, qc, v, a, pr)  # affine in the mass: its ends bracket it
    ends = [tau0 + pr.low * tau_p, tau0 + pr.high * tau_p]
    B = _per_joint("viscous [N m s/rad]", viscous, n, none=0.0)
    Fc = _per_joint("coulomb [N m]", coulomb, n, none=0.0)
    friction = np.abs(B * v) + Fc
    tau_need = np.maximum(np.abs(ends[0]), np.abs(ends[1])) + friction
    lim = _limit_or_none(_per_joint("tau_max [N m]", tau_max, n, none=np.inf))
    vlim = _limit_or_none(_per_joint("velocity_limit [rad/s]", model.velocityLimit
                                     if velocity_limit is None else velocity_limit, n,
                                     none=np.inf))
    lo, hi = bounded_limits(model) if position_limits is None else (
        np.array(np.broadcast_to(np.asarray(x, dtype=float), (n,))) for x in position_limits)
    margin = float(joint_margin)
    if not (math.isfinite(margin) and margin >= 0):
        raise InvalidArgumentError(f"feasibility: joint_margin must be a finite number >= 0 "
                                   f"rad, got {joint_margin}")
    room = np.where(np.isfinite(hi - lo), (hi - lo) / 2, np.inf)  # (n,)
    if np.any(tight := margin >= room):
        i = int(np.argmax(tight))
        raise InvalidArgumentError(
            f"the joint margin {margin:g} leaves no room inside joint {i + 1} ({names[i]})'s "
            f"position limits [{lo[i]:g}, {hi[i]:g}]: give a margin below {room[i]:g}")
    lo, hi = lo + margin, hi - margin
    unit_t = ["N" if p else "N m" for p in prismatic]
    results = {
        "torque": _worst("torque", tau_need, lim, t, names, unit_t),
        "velocity": _worst("velocity", np.abs(v), vlim, t, names,
                           ["m/s" if p else "rad/s" for p in prismatic]),
        "position": _position(q, lo, hi, t, names, ["m" if p else "rad" for p in prismatic]),
    }
    if torque_rate is not None and K > 1:
        rate_lim = _limit_or_none(_per_joint("torque_rate [N m/s]", torque_rate, n,
                                             none=np.inf))
        h = t[1] - t[0]
        smooth = [e + B * v for e in ends]  # the Coulomb level's jump at a reversal left out
        rate = np.maximum(*(np.abs(np.diff(s, axis=0)) / h for s in smooth))
        results["torque-rate"] = _worst("torque-rate", rate, rate_lim, t[1:], names,
                                        [u + "/s" for u in unit_t])
    found = [(k, *results[k]) for k in QUANTITIES if k in results]
    return Feasibility(tuple(f for _, f, _ in found if f is not None),
                       _terms(model, pr, B, Fc, friction_source, model_source),
                       {k: p for k, _, p in found if p is not None and math.isfinite(p)},
                       duration, K)


def _terms(model: pin.Model, pr: PayloadRange, B: Array, Fc: Array,
           friction_source: str | None, model_source: str) -> str:
    """What the torque counts, for the line."""
    if pr.high > 0:
        where = model.frames[frame_index(model, pr.frame)].name
        span = f"{pr.low:g}" if pr.low == pr.high else f"{pr.low:g}:{pr.high:g}"
        said = f"inverse dynamics of {model_source} with the payload {span} kg at {where}"
    else:
        said = f"inverse dynamics of {model_source}, no payload"
    if np.any(B > 0) or np.any(Fc > 0):
        said += ", " + (friction_source or "friction B, F_c")
    return said


def check_run(run: Any, *, payload: Any = None, torque_rate: ArrayLike | None = None,
              joint_margin: float = 0.01, realism: Any = None,
              velocity_limit: ArrayLike | None = None, duration: float | None = None,
              samples_dt: float | None = None,
              tau_max: ArrayLike | None = None) -> Feasibility:
    """:func:`check_reference` of a :class:`~fixedtime_robot.sim.build.Run`'s own objects:
    its nominal model, reference, duration and torque limits, the URDF's velocity and position
    limits, and the friction and payload of its realism profile.

    Args:
        run: the run (``nominal``, ``reference``, ``duration``, ``tau_max``, ``robot``,
            ``realism``, ``dt``).
        payload: ``(low, high)`` [kg], one mass or a
            :class:`~fixedtime_robot.model.payload.PayloadRange`; None: the spec's
            ``payload`` when it has one, else the profile's payload when > 0, else none.
        torque_rate: torque-rate limit [N m/s] (None: not checked).
        joint_margin: distance inside the position limits [rad] (the watchdog's default).
        realism: the profile whose friction counts (None: ``run.realism``).
        velocity_limit: [rad/s] (None: the URDF's).
        duration: the horizon [s] (None: ``run.duration``).
        samples_dt: the sampling step [s] (None: the run's ``dt``, at least 1e-3 s).
        tau_max: torque limits [N m] (None: ``run.tau_max``).

    Returns:
        The :class:`Feasibility`.
    """
    prof = run.realism if realism is None else realism
    if isinstance(prof, str):  # "ideal"
        prof = None
    frame = getattr(prof, "payload_frame", None)
    if payload is None:
        spec_payload = getattr(getattr(run, "spec", None), "payload", None)
        if isinstance(spec_payload, PayloadRange):
            payload = spec_payload
        elif prof is not None and float(getattr(prof, "payload", 0.0)) > 0:
            payload = (float(prof.payload), float(prof.payload))
        else:
            payload = (0.0, 0.0)
    viscous = coulomb = None
    source = None
    if prof is not None and (np.any(np.asarray(prof.viscous) > 0)
                             or np.any(np.asarray(prof.coulomb) > 0)):
        viscous, coulomb = prof.viscous, prof.coulomb
        source = f"the {prof.name} profile's friction"
    step = max(float(run.dt), 1e-3) if samples_dt is None else float(samples_dt)
    return check_reference(
        run.nominal, run.reference, float(run.duration if duration is None else duration),
        tau_max=run.tau_max if tau_max is None else tau_max, velocity_limit=velocity_limit,
        joint_margin=joint_margin, torque_rate=torque_rate, payload=payload,
        payload_frame=None if isinstance(payload, PayloadRange) else frame,
        viscous=viscous, coulomb=coulomb, samples_dt=step,
        joint_names=list(run.robot.joint_names), friction_source=source)
