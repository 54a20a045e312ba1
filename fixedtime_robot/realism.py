r"""From simulation to the bench: what a real controller sees and what a real plant does.

A :class:`Realism` is a set of parameters, off by default (``None`` or the ``"ideal"`` profile
is today's simulator, bit for bit). Given to :func:`~fixedtime_robot.simulator.simulate` or
:func:`~fixedtime_robot.batch.simulate_batch` it puts, between the true plant and every law:

- **Position sensing.** :math:`q^m_k = Q_\Delta(q(t_k + \delta_k) + w_k)`: Gaussian noise
  :math:`w_k \sim N(0, \sigma_q^2)`, then the encoder's rounding
  :math:`Q_\Delta(x) = \Delta \operatorname{round}(x/\Delta)` to its quantum
  :math:`\Delta = 2\pi/\text{counts}` (revolute joints, counts per revolution on the joint side)
  or the step in metres (prismatic joints). :math:`|Q_\Delta(x) - x| \le \Delta/2`.
- **Sampling jitter.** The sample is taken at :math:`t_k + \delta_k`,
  :math:`\delta_k \sim N(0, \sigma_t^2)` clipped to :math:`\pm dt/2`, to first order
  :math:`q(t_k + \delta_k) \approx q_k + \delta_k \dot q_k`; the law still believes it is
  :math:`t_k`.
- **Velocity estimation** (what the law gets for :math:`\dot q`):

  - ``"true"``: the exact velocity (today's simulator);
  - ``"difference"``: :math:`\hat v_k = (1-a)\hat v_{k-1} + a\,(q^m_k - q^m_{k-1})/dt`, the
    backward difference through a first-order low-pass of cutoff :math:`f_c`,
    :math:`a = 1 - e^{-2\pi f_c dt}` (``velocity_cutoff=None``: :math:`a = 1`, the raw
    difference). Its quantisation error is at most :math:`a\,\Delta/dt` (see
    :func:`velocity_noise_bound`).
  - ``"levant"``: Levant's robust exact differentiator (Levant 1998, *Automatica* 34(3),
    379-384; Levant 2003, *Int. J. Control* 76(9-10), 924-941), first order, explicit Euler
    at the control period:

    .. math:: z_0^+ = z_0 + dt\,(-\lambda_1 L^{1/2}|z_0 - q^m|^{1/2}\operatorname{sgn}(z_0 - q^m)
              + z_1), \qquad z_1^+ = z_1 - dt\,\lambda_0 L \operatorname{sgn}(z_0 - q^m)

    with :math:`\lambda_1 = 1.5`, :math:`\lambda_0 = 1.1` (Levant 2003) and :math:`L \ge
    \sup|\ddot q|`; :math:`\hat v_k = z_1` (the estimate at :math:`t_k`, from the samples
    before). With measurement errors bounded by :math:`\varepsilon` and sampling step
    :math:`\tau` its error is :math:`O(\sqrt{\varepsilon L}) + O(L\tau)` (Levant 1998,
    Theorem 2; Levant 2003, Theorem 6); :data:`LEVANT_ACCURACY` holds the constant measured
    for these :math:`\lambda`: :math:`|z_1 - \dot q| \le 2(\sqrt{\varepsilon L} + L\tau)`.
- **Timing.** A computation delay of :math:`d` whole samples: the torque computed from sample
  :math:`k` is applied over :math:`[t_{k+d}, t_{k+d+1})`; zero torque before the first one
  arrives.
- **Actuation**, after the software saturation: the DAC's rounding to
  :math:`2\tau_{max}/2^{bits}`; a first-order lag of time constant :math:`T_a` (discretised at
  the period, :math:`y_k = y_{k-1} + (1 - e^{-dt/T_a})(\tau_k - y_{k-1})`, from 0); Gaussian
  torque noise (then the amplifier's limit :math:`\pm\tau_{max}` again).
- **Unmodelled plant effects** the nominal model does not know: friction
  :math:`\tau_f = B\dot q + F_c \tanh(\dot q / v_s)` per joint inside the true plant's forward
  dynamics (smooth, so RK4 keeps its order; its stiffness :math:`B + F_c/v_s` is checked
  against the RK4 step), and a point payload mass at the tool frame added to the true plant's
  model only.

Every random draw comes from one generator seeded by ``seed``. A state object
(:class:`RealismState`, from :func:`start_realism`) carries the memories of one run (or one
batch; a batch may give one :class:`Realism` per trajectory, all with the same payload).
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from .dynamics import Dynamics
from .exceptions import InvalidArgumentError, UnknownNameError

__all__ = ["Realism", "RealismState", "PROFILES", "VELOCITY_ESTIMATORS", "LEVANT_ACCURACY",
           "resolve_realism", "start_realism", "velocity_noise_bound", "sliding_noise_bound",
           "sensing_layer", "delayed_kappa"]

Array = NDArray[np.float64]
PerJoint = float | tuple[float, ...]

VELOCITY_ESTIMATORS = ("true", "difference", "levant")
#: Levant's first-order gains (lambda_1, lambda_0) of Levant (2003).
LEVANT_GAINS = (1.5, 1.1)
#: Accuracy of the discretised differentiator, ``|z1 - v| <= a ((eps L)^(1/2) + L tau)``, eps the
#: bound of the position error, tau the step: the form of Levant (1998, 2003); a = 2 covers
#: every case measured (ratios 1.0-1.45 for 2^10-2^16 counts, tau = 0.1 and 1 ms; the test
#: ``test_levant_recovers_a_sinusoid_from_quantised_positions_within_its_accuracy``).
LEVANT_ACCURACY = 2.0
_PER_JOINT = ("encoder_counts", "position_noise", "levant_L", "torque_noise", "viscous",
              "coulomb", "coulomb_velocity")


def _per_joint(name: str, value: Any, lo: float, *, allow_none: bool = False,
               lo_open: bool = False) -> PerJoint | None:
    if value is None:
        if allow_none:
            return None
        raise InvalidArgumentError(f"realism: {name} must be a number, got None")
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    if arr.ndim != 1 or arr.size == 0:
        raise InvalidArgumentError(f"realism: {name} must be a number or a list per joint, "
                                   f"got {value!r}")
    bad = ~np.isfinite(arr) | (arr <= lo if lo_open else arr < lo)
    if np.any(bad):
        rel = ">" if lo_open else ">="
        raise InvalidArgumentError(f"realism: {name} must be finite and {rel} {lo:g}, got "
                                   f"{value!r}")
    return float(arr[0]) if np.ndim(value) == 0 else tuple(float(x) for x in arr)


@dataclass(frozen=True)
class Realism:
    r"""Sensing, timing, actuation and unmodelled-plant parameters (module docstring).

    Every default is the identity: ``Realism()`` changes nothing. Per-joint parameters take one
    number for every joint or a tuple with one per joint.

    Attributes:
        encoder_counts: encoder counts per revolution of each revolute joint (joint side, e.g.
            lines x 4 x gear ratio), or None for exact positions.
        prismatic_step: encoder step of prismatic joints [m], or None for exact.
        position_noise: standard deviation of Gaussian position noise [rad or m].
        velocity: ``"true"``, ``"difference"`` or ``"levant"``.
        velocity_cutoff: cutoff of the difference's first-order low-pass [Hz]; None for the
            raw difference.
        levant_L: Lipschitz constant of the velocity for Levant's differentiator, a bound on
            :math:`|\ddot q|` [rad/s^2].
        delay: computation delay [samples], an integer >= 0.
        jitter: standard deviation of the sampling instant [s] (clipped to dt/2).
        dac_bits: DAC resolution over :math:`\pm\tau_{max}` [bits], or None for exact torques.
        actuator_lag: time constant of the first-order actuator lag [s]; 0 for none.
        torque_noise: standard deviation of Gaussian torque noise [N m].
        viscous: viscous friction B [N m s/rad].
        coulomb: Coulomb friction level F_c [N m].
        coulomb_velocity: v_s of the smooth Coulomb term F_c tanh(v / v_s) [rad/s], > 0.
        payload: point mass at the tool frame [kg], in the true plant only.
        payload_frame: the frame carrying the payload; default the last frame on the last
            joint (the tool).
        seed: seed of every random draw.
        name: the profile's name (for reports).
    """

    encoder_counts: PerJoint | None = None
    prismatic_step: float | None = None
    position_noise: PerJoint = 0.0
    velocity: str = "true"
    velocity_cutoff: float | None = None
    levant_L: PerJoint = 20.0
    delay: int = 0
    jitter: float = 0.0
    dac_bits: int | None = None
    actuator_lag: float = 0.0
    torque_noise: PerJoint = 0.0
    viscous: PerJoint = 0.0
    coulomb: PerJoint = 0.0
    coulomb_velocity: PerJoint = 0.05
    payload: float = 0.0
    payload_frame: str | None = None
    seed: int = 0
    name: str = field(default="custom", compare=False)

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "encoder_counts", _per_joint("encoder_counts", self.encoder_counts, 0.0,
                                             allow_none=True, lo_open=True))
        if self.prismatic_step is not None:
            step = float(self.prismatic_step)
            if not (np.isfinite(step) and step > 0):
                raise InvalidArgumentError(
                    f"realism: prismatic_step must be > 0 m or None, got {self.prismatic_step}")
            s(self, "prismatic_step", step)
        for name in ("position_noise", "torque_noise", "viscous", "coulomb"):
            s(self, name, _per_joint(name, getattr(self, name), 0.0))
        for name in ("levant_L", "coulomb_velocity"):
            s(self, name, _per_joint(name, getattr(self, name), 0.0, lo_open=True))
        if self.velocity not in VELOCITY_ESTIMATORS:
            raise InvalidArgumentError(f"realism: velocity must be one of "
                                       f"{', '.join(VELOCITY_ESTIMATORS)}, got {self.velocity!r}")
        if self.velocity_cutoff is not None:
            fc = float(self.velocity_cutoff)
            if not (fc > 0):
                raise InvalidArgumentError(
                    f"realism: velocity_cutoff must be > 0 Hz or None, got {self.velocity_cutoff}")
            s(self, "velocity_cutoff", fc if np.isfinite(fc) else None)
        for name, value in (("delay", self.delay), ("seed", self.seed)):
            if isinstance(value, bool) or int(value) != value or int(value) < 0:
                raise InvalidArgumentError(f"realism: {name} must be an integer >= 0, got "
                                           f"{value!r}")
            s(self, name, int(value))
        if self.dac_bits is not None:
            b = self.dac_bits
            if isinstance(b, bool) or int(b) != b or not 2 <= int(b) <= 64:
                raise InvalidArgumentError(f"realism: dac_bits must be an integer in [2, 64] or "
                                           f"None, got {b!r}")
            s(self, "dac_bits", int(b))
        for name in ("jitter", "actuator_lag", "payload"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 0):
                raise InvalidArgumentError(f"realism: {name} must be finite and >= 0, got "
                                           f"{getattr(self, name)!r}")
            s(self, name, v)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, d: Mapping[str, Any], base: Realism | None = None) -> Realism:
        """Parameters from a mapping, on top of ``base`` (default the identity).

        A ``"profile"`` key names the base profile (``"lab"``, ...).

        Raises:
            UnknownNameError: an unknown parameter or profile.
            InvalidArgumentError: a value out of range.
        """
        d = dict(d)
        profile = d.pop("profile", None)
        if profile is not None:
            base = _profile(str(profile))
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise UnknownNameError(f"unknown realism parameter {unknown[0]!r}; choose from "
                                   f"{', '.join(sorted(names - {'name'}))}")
        values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in d.items()}
        if "name" not in values:
            values["name"] = f"{base.name}+" if base is not None and d else (
                base.name if base is not None else "custom")
        return dataclasses.replace(base or cls(), **values)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready parameters (tuples as lists)."""
        return {k: (list(v) if isinstance(v, tuple) else v)
                for k, v in dataclasses.asdict(self).items()}

    @property
    def is_identity(self) -> bool:
        """True when every parameter is at its identity value."""
        return self == Realism()

    def describe(self) -> str:
        """One line: the parameters that differ from the identity."""
        ident = Realism()
        parts = [f"{f.name}={getattr(self, f.name)}" for f in dataclasses.fields(self)
                 if f.name not in ("name", "seed")
                 and getattr(self, f.name) != getattr(ident, f.name)
                 and not (f.name == "levant_L" and self.velocity != "levant")]
        return f"{self.name}: " + (", ".join(parts) if parts else "ideal")

    def start(self, n: int, dt: float, *, model: pin.Model | None = None,
              tau_max: ArrayLike | None = None, substeps: int = 1,
              q0: ArrayLike | None = None, v0: ArrayLike | None = None) -> RealismState:
        """The per-run state (see :func:`start_realism`)."""
        return RealismState([self], n, dt, model=model, tau_max=tau_max, substeps=substeps,
                            q0=q0, v0=v0)


#: The profiles: values and sources in docs/realism.md.
PROFILES: dict[str, Realism] = {
    "ideal": Realism(name="ideal"),
    # the paper's bench (Section 5): a 2500-line incremental encoder read x4, velocity by
    # difference and a 100 Hz filter on the dSPACE board, its output one period late, a 16-bit
    # DAC, a torque-mode amplifier (current loop ~1 kHz), modest friction.
    "lab": Realism(encoder_counts=10_000.0, velocity="difference", velocity_cutoff=100.0,
                   delay=1, dac_bits=16, actuator_lag=2e-4, viscous=0.5, coulomb=1.0,
                   coulomb_velocity=0.05, name="lab"),
    # a modern servo arm: 20-bit absolute encoders on the joint side, drive velocity filtered
    # at 200 Hz, one-sample delay over the field bus, harmonic-drive friction.
    "industrial": Realism(encoder_counts=float(2**20), velocity="difference",
                          velocity_cutoff=200.0, delay=1, dac_bits=16, actuator_lag=2e-4,
                          viscous=0.2, coulomb=0.5, coulomb_velocity=0.2, name="industrial"),
}


def _profile(name: str) -> Realism:
    try:
        return PROFILES[name]
    except KeyError:
        raise UnknownNameError(f"unknown realism profile {name!r}; choose one of "
                               f"{', '.join(PROFILES)} or a JSON/TOML file") from None


def _read_file(path: Path) -> dict[str, Any]:
    if not path.is_file():
        raise InvalidArgumentError(f"realism file not found: {path}")
    try:
        if path.suffix.lower() == ".toml":
            import tomllib

            return tomllib.loads(path.read_text())
        doc = json.loads(path.read_text())
    except (ValueError, OSError) as exc:
        raise InvalidArgumentError(f"unreadable realism file {path}: {exc}") from None
    if not isinstance(doc, dict):
        raise InvalidArgumentError(f"realism file {path} must hold a table of parameters")
    return doc


def resolve_realism(spec: str | os.PathLike[str] | Realism | Mapping[str, Any] | None,
                    overrides: Mapping[str, Any] | None = None) -> Realism | None:
    """A profile name, a JSON/TOML file, a mapping or a :class:`Realism`, plus overrides.

    Args:
        spec: ``None``/``"ideal"`` (off), ``"lab"``, ``"industrial"``, a ``.json``/``.toml``
            path, a mapping of parameters, or a :class:`Realism`.
        overrides: parameters replacing the spec's.

    Returns:
        The :class:`Realism`, or None for the ideal simulator (today's code path).

    Raises:
        UnknownNameError: unknown profile or parameter.
        InvalidArgumentError: unreadable file or bad value.
    """
    if isinstance(spec, Realism):
        base: Realism | None = spec
    elif isinstance(spec, Mapping):
        base = Realism.from_dict(spec)
    elif spec is None or str(spec) in ("ideal", "none"):
        base = None
    elif str(spec) in PROFILES:
        base = PROFILES[str(spec)]
    elif str(spec).lower().endswith((".json", ".toml")):
        base = Realism.from_dict(_read_file(Path(spec)))
    else:
        raise UnknownNameError(f"unknown realism profile {str(spec)!r}; choose one of "
                               f"{', '.join(PROFILES)} or a .json/.toml file")
    if overrides:
        base = Realism.from_dict(overrides, base=base or PROFILES["ideal"])
    return base


def start_realism(realism: Realism | Sequence[Realism] | str | None, n: int, dt: float, *,
                  model: pin.Model | None = None, tau_max: ArrayLike | None = None,
                  substeps: int = 1, q0: ArrayLike | None = None,
                  v0: ArrayLike | None = None, batch: int | None = None) -> RealismState | None:
    """The state a simulator calls, or None for the ideal simulator.

    Args:
        realism: None or ``"ideal"`` (off), a profile name, a :class:`Realism`, or (batch only)
            one :class:`Realism` per trajectory.
        n: number of joints.
        dt: control period [s].
        model: the true plant's model (joint types, payload, friction stiffness check).
        tau_max: torque limits [N m] ``(n,)`` (needed by ``dac_bits``).
        substeps: RK4 steps per period (friction stiffness check).
        q0: initial positions ``(n,)`` or ``(B, n)`` (estimators start from them).
        v0: initial velocities, same shape (the estimators start at the true velocity).
        batch: the number of trajectories B of a batch (None: one run, ``(n,)`` arrays).

    Returns:
        The :class:`RealismState`, or None.

    Raises:
        InvalidArgumentError: a list of Realism whose length is not ``batch``.
    """
    if realism is None or isinstance(realism, (str, os.PathLike)):
        realism = resolve_realism(realism)
        if realism is None:
            return None
    rows = [realism] * (batch or 1) if isinstance(realism, Realism) else list(realism)
    if len(rows) != (batch or 1):
        raise InvalidArgumentError(f"realism: give one Realism or one per trajectory ({batch or 1}"
                                   f"), got {len(rows)}")
    return RealismState(rows, n, dt, model=model, tau_max=tau_max, substeps=substeps,
                        q0=q0, v0=v0, batched=batch is not None)


def _stack(rows: Sequence[Realism], name: str, n: int) -> Array:
    """Per-joint parameter as ``(n,)`` when every row agrees, else ``(B, n)``."""
    vals = []
    for r in rows:
        v = getattr(r, name)
        a = np.broadcast_to(np.asarray(np.nan if v is None else v, float), (n,)) \
            if np.ndim(v) == 0 or len(v) == n else None
        if a is None:
            raise InvalidArgumentError(f"realism: {name} has {len(v)} entries, the arm has {n} "
                                       "joints")
        vals.append(a)
    first = vals[0]
    if all(np.array_equal(first, v, equal_nan=True) for v in vals[1:]):
        return np.array(first)
    return np.array(vals)


def _rows_array(per_row: Sequence[Array]) -> Array:
    """One row's array when every row agrees, else the rows stacked ``(B, ...)``."""
    first = per_row[0]
    if all(np.array_equal(first, x) for x in per_row[1:]):
        return np.array(first, dtype=float)
    return np.array(per_row, dtype=float)


def _quantum(r: Realism, prismatic: NDArray[np.bool_]) -> Array:
    """The position quantum per joint [rad or m], 0 where exact."""
    n = prismatic.size
    rev = np.zeros(n) if r.encoder_counts is None else \
        2.0 * np.pi / np.broadcast_to(np.asarray(r.encoder_counts, float), (n,))
    return np.where(prismatic, r.prismatic_step or 0.0, rev)


def _uniform(rows: Sequence[Realism], name: str) -> Any:
    vals = [getattr(r, name) for r in rows]
    if any(v != vals[0] for v in vals[1:]):
        raise InvalidArgumentError(f"realism: every trajectory of a batch must have the same "
                                   f"{name}, got {sorted(set(map(str, vals)))}")
    return vals[0]


def _tool_frame(model: pin.Model, name: str | None) -> int:
    if name is not None:
        if not model.existFrame(name):
            raise InvalidArgumentError(f"realism: payload_frame {name!r} is not a frame of "
                                       f"{model.name}")
        return int(model.getFrameId(name))
    last = model.njoints - 1
    ids = [i for i, f in enumerate(model.frames) if f.parentJoint == last]
    return ids[-1]


class RealismState:
    """The memories of one run (or one batch): filters, differentiator, delay line, lag, noise.

    The simulators call, per control sample ``k``: :meth:`sense` before the law, :meth:`actuate`
    after the saturation; once before the loop :meth:`plant` for the true dynamics. In a batch
    ``rows`` are the indices of the live trajectories (``q`` and ``tau`` hold only those); the
    plant's friction acts on the rows of the last :meth:`sense`.

    Args:
        rows: one :class:`Realism`, or one per trajectory of a batch.
        n, dt, model, tau_max, substeps, q0, v0: see :func:`start_realism`.
        batched: memories of shape ``(B, n)`` (a batch) instead of ``(n,)``.

    Raises:
        InvalidArgumentError: parameters that do not fit the arm (lengths, a DAC without
            finite torque limits, a friction too stiff for the RK4 step).
    """

    def __init__(self, rows: Sequence[Realism], n: int, dt: float, *,
                 model: pin.Model | None = None, tau_max: ArrayLike | None = None,
                 substeps: int = 1, q0: ArrayLike | None = None,
                 v0: ArrayLike | None = None, batched: bool = False) -> None:
        if not rows:
            raise InvalidArgumentError("realism: give at least one Realism")
        self.realism = list(rows)
        self.n, self.dt = int(n), float(dt)
        self.B = len(rows)
        if self.B > 1 and not batched:
            raise InvalidArgumentError("realism: one Realism per trajectory needs a batch")
        self.batched = batched
        P = {name: _stack(rows, name, n) for name in _PER_JOINT}
        # position quantum per joint: 0 where exact
        prismatic = np.zeros(n, bool)
        if model is not None:
            for j in range(1, model.njoints):
                jm = model.joints[j]
                if jm.shortname().startswith(("JointModelP", "JointModelPrismatic")):
                    prismatic[jm.idx_v:jm.idx_v + jm.nv] = True
        self.quantum = _rows_array([_quantum(r, prismatic) for r in rows])  # 0 = exact
        self.quantised = bool(np.any(self.quantum > 0))
        self.position_noise = P["position_noise"]
        self.noisy_position = bool(np.any(self.position_noise > 0))
        kinds = [VELOCITY_ESTIMATORS.index(r.velocity) for r in rows]
        self.kinds = np.array(kinds)
        self.kind = kinds[0] if len(set(kinds)) == 1 else None
        cut = [np.inf if r.velocity_cutoff is None else r.velocity_cutoff for r in rows]
        self.a = _rows_array([1.0 - np.exp(-2.0 * np.pi * np.array([c]) * dt) for c in cut])
        self.levant_L = P["levant_L"]
        self.jitter = _rows_array([np.array([r.jitter]) for r in rows])  # (1,) or (B, 1)
        self.jittered = bool(np.any(self.jitter > 0))
        d = np.array([r.delay for r in rows])
        self.delay = d
        self.uniform_delay = int(d[0]) if np.all(d == d[0]) else None
        self._L = int(d.max()) + 1
        self.dac_bits = _uniform(rows, "dac_bits")
        lim = np.full(n, np.inf) if tau_max is None else \
            np.broadcast_to(np.asarray(tau_max, float), (n,))
        self.lim = lim
        if self.dac_bits is not None:
            if not np.all(np.isfinite(lim)):
                raise InvalidArgumentError("realism: dac_bits needs finite torque limits "
                                           "(give tau_max); the DAC spans +-tau_max")
            self.dac_quantum = 2.0 * lim / 2.0 ** self.dac_bits
        lag = _uniform(rows, "actuator_lag")
        self.lag_a = None if lag == 0 else 1.0 - np.exp(-dt / lag)
        self.torque_noise = P["torque_noise"]
        self.noisy_torque = bool(np.any(self.torque_noise > 0))
        self.viscous, self.coulomb = P["viscous"], P["coulomb"]
        self.v_s = P["coulomb_velocity"]
        self.friction = bool(np.any(self.viscous > 0) or np.any(self.coulomb > 0))
        self.payload = _uniform(rows, "payload")
        self.payload_frame = _uniform(rows, "payload_frame")
        seeds = [r.seed for r in rows]
        self.rng = np.random.default_rng(seeds[0] if len(set(seeds)) == 1 else seeds)
        self.substeps = int(substeps)
        if self.friction and model is not None:
            self._check_friction(model, q0)
        if self.payload > 0 and model is None:
            raise InvalidArgumentError("realism: a payload needs the plant's model")
        self._rows: Any = slice(None)
        self._init_memories(q0, v0)
        self.name = rows[0].name

    # ------------------------------------------------------------------ setup
    def _init_memories(self, q0: ArrayLike | None, v0: ArrayLike | None) -> None:
        shape = (self.B, self.n) if self.batched else (self.n,)
        q = np.zeros(shape) if q0 is None else np.broadcast_to(np.asarray(q0, float),
                                                               shape).copy()
        v = np.zeros(shape) if v0 is None else np.broadcast_to(np.asarray(v0, float),
                                                               shape).copy()
        qm = self._quantise(q, slice(None)) if self.quantised else q.copy()
        self._q_prev = qm - v * self.dt  # so the first difference is the true v0
        self._v_filt = v.copy()
        self._z0, self._z1 = qm.copy(), v.copy()  # Levant's differentiator
        self._hist = np.zeros((self._L, *shape))  # delay line of saturated commands
        self._lag = np.zeros(shape)
        self._k = -1

    def _check_friction(self, model: pin.Model, q0: ArrayLike | None) -> None:
        dyn = Dynamics(model)
        q = np.zeros(self.n) if q0 is None else np.asarray(q0, float).reshape(-1, self.n)[0]
        lam = float(np.max(1.0 / np.linalg.eigvalsh(dyn.mass_matrix(q))))
        stiff = float(np.max(self.viscous + self.coulomb / self.v_s))
        h = self.dt / self.substeps
        figure = h * stiff * lam
        if figure > 2.0:
            need = int(np.ceil(self.dt * stiff * lam / 2.0))
            raise InvalidArgumentError(
                f"realism: friction too stiff for the RK4 step: h (B + Fc/v_s) lambda_max(M^-1) "
                f"= {figure:.3g} > 2 at q0; raise coulomb_velocity (now {self.v_s.max():g} "
                f"rad/s) or use substeps >= {need}")

    def plant(self, dyn: Dynamics) -> tuple[Dynamics, Callable[[Array, Array, Array], Array]]:
        """The true plant: ``dyn`` with the payload, and its forward dynamics with friction.

        Args:
            dyn: the plant's dynamics (not modified).

        Returns:
            ``(dynamics, forward_dynamics)``.
        """
        if self.payload > 0:
            model = pin.Model(dyn.model)
            f = model.frames[_tool_frame(model, self.payload_frame)]
            point = pin.Inertia(self.payload, np.zeros(3), np.zeros((3, 3)))
            model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + f.placement.act(point)
            dyn = Dynamics(model, threads=dyn.threads)
        fwd = dyn.forward_dynamics
        if not self.friction:
            return dyn, fwd

        def forward_with_friction(q: Array, v: Array, tau: Array) -> Array:
            return fwd(q, v, tau - self.friction_torque(v))

        return dyn, forward_with_friction

    def friction_torque(self, v: Array) -> Array:
        r"""The unmodelled friction :math:`B\dot q + F_c\tanh(\dot q/v_s)` [N m], shape of ``v``.

        In a batch, ``v`` holds the rows of the last :meth:`sense`.
        """
        B, Fc, vs = (self._sel(x) for x in (self.viscous, self.coulomb, self.v_s))
        return B * v + Fc * np.tanh(v / vs)

    def _sel(self, p: Array) -> Array:
        return p if p.ndim == 1 else p[self._rows]

    def _quantise(self, x: Array, rows: Any) -> Array:
        Dq = self.quantum if self.quantum.ndim == 1 else self.quantum[rows]
        safe = np.where(Dq > 0, Dq, 1.0)
        return np.where(Dq > 0, np.round(x / safe) * safe, x)

    # ------------------------------------------------------------------ per sample
    def sense(self, k: int, q: Array, v: Array, rows: Any = None) -> tuple[Array, Array]:
        """What the law sees at sample ``k``: measured positions and estimated velocities.

        Args:
            k: sample index (0, 1, ... in order).
            q: true positions ``(n,)`` or, in a batch, ``(len(rows), n)``.
            v: true velocities, same shape.
            rows: the batch rows ``q`` holds (None: all).

        Returns:
            ``(q_meas, v_meas)``, shapes of ``q``.
        """
        r = slice(None) if rows is None else rows
        self._rows = r
        qs = q
        if self.jittered:
            dt_k = np.clip(self.rng.normal(size=q.shape[:-1] + (1,)) * self._sel(self.jitter),
                           -self.dt / 2, self.dt / 2)
            qs = qs + dt_k * v
        if self.noisy_position:
            qs = qs + self.rng.normal(size=q.shape) * self._sel(self.position_noise)
        if self.quantised:
            qs = self._quantise(qs, r)
        kind = self.kind
        if kind == 0:
            return qs, v
        est = {}
        if kind in (None, 1):
            a = self._sel(self.a)
            raw = (qs - self._q_prev[r]) / self.dt
            vf = self._v_filt[r] + a * (raw - self._v_filt[r])
            self._v_filt[r] = vf
            est[1] = vf
        self._q_prev[r] = qs
        if kind in (None, 2):
            z0, z1 = self._z0[r], self._z1[r]
            est[2] = z1
            err = z0 - qs
            L = self._sel(self.levant_L)
            lam1, lam0 = LEVANT_GAINS
            sgn = np.sign(err)
            self._z0[r] = z0 + self.dt * (-lam1 * np.sqrt(L * np.abs(err)) * sgn + z1)
            self._z1[r] = z1 - self.dt * lam0 * L * sgn
        if kind is not None:
            return qs, est[kind]
        kinds = self.kinds[r][:, None]
        out = np.where(kinds == 0, v, 0.0)
        for code, value in est.items():
            out = np.where(kinds == code, value, out)
        return qs, out

    def actuate(self, k: int, tau: Array, rows: Any = None) -> Array:
        """The torque the plant gets over the next period, from the saturated command.

        Args:
            k: sample index.
            tau: saturated command ``(n,)`` or ``(len(rows), n)``.
            rows: the batch rows (None: all).

        Returns:
            The applied torque, shape of ``tau``.
        """
        r = slice(None) if rows is None else rows
        L = self._L
        self._hist[k % L][r] = tau
        d = self.uniform_delay
        if d == 0:
            out = tau
        elif d is not None:
            out = self._hist[(k - d) % L][r].copy()
        else:
            idx = np.arange(self.B)[r]
            out = self._hist[(k - self.delay[idx]) % L, idx]
        if self.dac_bits is not None:
            out = np.clip(np.round(out / self.dac_quantum) * self.dac_quantum, -self.lim,
                          self.lim)
        if self.lag_a is not None:
            y = self._lag[r] + self.lag_a * (out - self._lag[r])
            self._lag[r] = y
            out = y
        if self.noisy_torque:
            out = np.clip(out + self.rng.normal(size=out.shape) * self._sel(self.torque_noise),
                          -self.lim, self.lim)
        return out

    def to_dict(self) -> dict[str, Any]:
        """The parameters, for a result's metadata."""
        if all(r == self.realism[0] for r in self.realism):
            return self.realism[0].to_dict()
        return {"rows": [r.to_dict() for r in self.realism]}


# ---------------------------------------------------------------------- noise bounds
def velocity_noise_bound(realism: Realism, dt: float, n: int = 1) -> Array:
    r"""A bound :math:`\varepsilon_v` [rad/s] per joint of the velocity estimate's sensing error.

    - ``"true"``: 0.
    - ``"difference"``: with position errors :math:`|\epsilon_k| \le \Delta/2`, the filtered
      difference :math:`\sum_j h_j(\epsilon_{k-j} - \epsilon_{k-j-1})/dt` with
      :math:`h_j = a(1-a)^j` is bounded by :math:`\frac{\Delta}{2 dt}(h_0 + \sum_j |h_j -
      h_{j-1}|) = a\Delta/dt` (the :math:`h_j` decrease to 0).
    - ``"levant"``: :data:`LEVANT_ACCURACY` times :math:`\sqrt{\varepsilon L} + L\,dt`
      with :math:`\varepsilon = \Delta/2`.

    Position noise adds :math:`3\sigma_q` to :math:`\Delta/2` (a 3-sigma bound).

    Args:
        realism: the parameters.
        dt: control period [s].
        n: number of joints.

    Returns:
        ``(n,)``.
    """
    Dq = np.zeros(n) if realism.encoder_counts is None else \
        2 * np.pi / np.broadcast_to(np.asarray(realism.encoder_counts, float), (n,))
    eps = Dq / 2 + 3 * np.broadcast_to(np.asarray(realism.position_noise, float), (n,))
    if realism.velocity == "true":
        return np.zeros(n)
    if realism.velocity == "difference":
        fc = realism.velocity_cutoff
        a = 1.0 if fc is None else 1.0 - np.exp(-2 * np.pi * fc * dt)
        return 2 * a * eps / dt
    L = np.broadcast_to(np.asarray(realism.levant_L, float), (n,))
    return LEVANT_ACCURACY * (np.sqrt(eps * L) + L * dt)


def sliding_noise_bound(realism: Realism, dt: float, *, K1: ArrayLike, alpha: float,
                        delta: float, D: ArrayLike | None = None, n: int = 1) -> float:
    r"""A bound of :math:`\|\delta s\|_D`, the sensing error of the sliding variable (20).

    With the measured :math:`e^m = e + \epsilon_q`, :math:`\dot e^m = \dot e + \epsilon_v`:
    :math:`\delta s = \epsilon_v + K_1 (S_\alpha(e^m) - S_\alpha(e)) + K_2(\ldots)`. Near the
    surface (:math:`|e| < \delta`) :math:`S_\alpha` is linear with slope
    :math:`\delta^{\alpha-1}` and the :math:`\operatorname{Sig}^\beta` term's slope
    :math:`\beta|e|^{\beta-1}` vanishes, so

    .. math:: |\delta s_i| \le \varepsilon_{v,i} + K_{1,i}\,\delta^{\alpha-1}\varepsilon_{q,i}.

    Args:
        realism: the parameters.
        dt: control period [s].
        K1: the law's K1 (scalar or ``(n,)``).
        alpha: the law's alpha.
        delta: the law's linear-zone width.
        D: the diagonal preconditioner (default ones).
        n: joints.

    Returns:
        The bound.
    """
    Dq = np.zeros(n) if realism.encoder_counts is None else \
        2 * np.pi / np.broadcast_to(np.asarray(realism.encoder_counts, float), (n,))
    eps_q = Dq / 2 + 3 * np.broadcast_to(np.asarray(realism.position_noise, float), (n,))
    ds = velocity_noise_bound(realism, dt, n) + np.broadcast_to(
        np.asarray(K1, float), (n,)) * delta ** (alpha - 1.0) * eps_q
    w = np.ones(n) if D is None else np.broadcast_to(np.asarray(D, float), (n,))
    return float(np.sqrt(np.sum(w * ds * ds)))


def delayed_kappa(kappa: float, delay: int) -> float:
    r"""The auto layer's loop-gain target under a delay of ``delay`` samples.

    Inside the layer the sampled :math:`s` obeys, to first order,
    :math:`s_{k+1} = s_k - g\,s_{k-d}` with :math:`g = dt\,(u/\varphi)\,m_2`. Its
    characteristic polynomial :math:`z^{d+1} - z^d + g` has every root inside the unit circle
    iff :math:`g < 2\sin(\pi / (2(2d+1)))`: 2 without delay, 1 for one sample, 0.62 for two,
    0.45 for three. Scaling the target by :math:`\sin(\pi/(2(2d+1)))` keeps the margin the
    undelayed design has (:math:`\kappa = 0.8` is 40% of the limit 2; so is 0.4 of 1).

    Args:
        kappa: the undelayed target, in (0, 2).
        delay: samples, >= 0.

    Returns:
        The target for this delay.
    """
    return float(kappa * np.sin(np.pi / (2 * (2 * delay + 1))))


def sensing_layer(controller: Any, realism: Realism | None, eta: float = 1.0) -> dict[str, float]:
    r"""Make a sliding-mode law's ``phi="auto"`` account for the sensing: noise floor and delay.

    **Noise.** Inside the layer (60) the switching term is the linear gain
    :math:`(u/\varphi) D` on the *measured* :math:`s`; its sensing error :math:`\delta s` then
    enters the torque as :math:`(u/\varphi) D\,\delta s`, whose size relative to the switching
    gain :math:`u` is :math:`\|\delta s\|_D / \varphi`. Keeping that ratio below :math:`\eta`
    needs :math:`\varphi \ge \|\delta s\|_D / \eta` (:func:`sliding_noise_bound`), so the
    floor becomes :math:`\varphi_{\min} = \max(\varphi_{\min}, \|\delta s\|_D/\eta)`. A law
    without a diagonal ``D`` (the passivity form, whose layer is in the :math:`\hat M` norm)
    is weighted by :math:`\operatorname{diag}\hat M` at the neutral pose.

    **Delay.** With the command applied ``d`` samples late, the layer's loop is stable only for
    a smaller gain; :math:`\kappa` becomes :func:`delayed_kappa` of it.

    The auto layer is then :math:`\varphi = \max(\varphi_{\min}, u\,m_2\,dt/\kappa)` with
    both. Laws on the surface (20) with ``phi="auto"`` are changed (their ``layer`` object when
    they have one); other laws, and a fixed ``phi``, are left alone.

    Args:
        controller: the law (changed in place: called once by
            :func:`~fixedtime_robot.scenarios.build_run` on the law it has just built).
        realism: the sensing, or None.
        eta: allowed noise-to-gain ratio, > 0.

    Returns:
        What was changed (``phi_min``, ``kappa``), empty when nothing was.
    """
    layer = getattr(controller, "layer", None)
    target = layer if hasattr(layer, "phi_min") else controller
    surface = all(hasattr(controller, a) for a in ("K1", "alpha", "delta", "dt", "n"))
    if realism is None or not surface or getattr(target, "phi", None) != "auto":
        return {}
    if not eta > 0:
        raise InvalidArgumentError(f"eta must be > 0, got {eta}")
    D = getattr(controller, "D", None)
    if D is None and hasattr(controller, "nominal"):
        D = np.diagonal(controller.nominal.mass_matrix(np.zeros(controller.n))).copy()
    changed: dict[str, float] = {}
    floor = sliding_noise_bound(realism, controller.dt, K1=controller.K1,
                                alpha=controller.alpha, delta=controller.delta, D=D,
                                n=controller.n) / eta
    if floor > target.phi_min:
        changed["phi_min"] = floor
    if realism.delay > 0:
        changed["kappa"] = delayed_kappa(target.kappa, realism.delay)
    for obj in {id(controller): controller, id(target): target}.values():
        for key, value in changed.items():
            if hasattr(obj, key):
                setattr(obj, key, value)
    if hasattr(controller, "_params"):
        controller._params.update(changed)
    return changed
