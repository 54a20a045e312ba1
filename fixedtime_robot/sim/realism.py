r"""From simulation to the bench: what a real controller sees and what a real plant does.

A :class:`Realism` is a set of parameters, off by default (``None`` or the ``"ideal"`` profile
is today's simulator, bit for bit). Given to :func:`~fixedtime_robot.sim.simulator.simulate` or
:func:`~fixedtime_robot.sim.batch.simulate_batch` it puts, between the true plant and every law:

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
- **Unmodelled plant effects** the nominal model does not know: viscous + Coulomb friction
  per joint, and a point payload mass at the tool frame added to the true plant's model only.
  The friction (``friction_model``):

  - ``"implicit"`` (default): :math:`\tau_f = B\dot q + F_c\operatorname{sgn}(\dot q)`, the
    sign set-valued at rest (stiction up to :math:`F_c`), resolved inside each held period
    (:mod:`.friction`): RK4 integrates the plant without friction to :math:`(q_f, v_f)`, then
    backward Euler of the friction, :math:`(M(q_f)/h + B)\,v^+ + F_c\circ\partial|v^+| \ni
    (M(q_f)/h)\,v_f`, and :math:`q^+ = q_f + \tfrac h2(v^+ - v_f)`. Unconditionally stable
    and dissipative: any ``substeps``, exact stiction;
  - ``"smooth"``: :math:`\tau_f = B\dot q + F_c \tanh(\dot q / v_s)` inside the true plant's
    forward dynamics (smooth, so RK4 keeps its order; its stiffness :math:`B + F_c/v_s` is
    checked against the RK4 step and a run too stiff for it is refused). ``coulomb_velocity``
    is :math:`v_s`, used by this model only.

Every random draw comes from one generator seeded by ``seed``. A state object
(:class:`RealismState`, from :func:`start_realism`) carries the memories of one run (or one
batch; a batch may give one :class:`Realism` per trajectory, all with the same payload).
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..exceptions import InvalidArgumentError, UnknownNameError
from ..files.inputs import check_document, integer, load_document, nullable, number, one_of

__all__ = ["Realism", "PROFILES", "VELOCITY_ESTIMATORS", "FRICTION_MODELS", "LEVANT_ACCURACY",
           "LEVANT_GAINS", "PER_JOINT", "resolve_realism"]

Array = NDArray[np.float64]
PerJoint = float | tuple[float, ...]

VELOCITY_ESTIMATORS = ("true", "difference", "levant")
#: the friction models: backward Euler with exact stiction (default), or tanh inside the RK4
FRICTION_MODELS = ("implicit", "smooth")
#: Levant's first-order gains (lambda_1, lambda_0) of Levant (2003).
LEVANT_GAINS = (1.5, 1.1)
#: Accuracy of the discretised differentiator, ``|z1 - v| <= a ((eps L)^(1/2) + L tau)``, eps the
#: bound of the position error, tau the step: the form of Levant (1998, 2003); a = 2 covers
#: every case measured (ratios 1.0-1.45 for 2^10-2^16 counts, tau = 0.1 and 1 ms; the test
#: ``test_levant_recovers_a_sinusoid_from_quantised_positions_within_its_accuracy``).
LEVANT_ACCURACY = 2.0
PER_JOINT = ("encoder_counts", "position_noise", "levant_L", "torque_noise", "viscous",
              "coulomb", "coulomb_velocity")
#: the nominal friction model a controller may be given (not the plant's: see Realism)
NOMINAL_FRICTION = ("nominal_viscous", "nominal_coulomb")
#: the longest computation delay [samples]
MAX_DELAY = 1_000_000

_NUM = number("a finite number")
_JOINTS = one_of("a number or a list of numbers, one per joint", _NUM,
                 {"type": "array", "items": _NUM, "minItems": 1})
#: The JSON Schema of a realism file (and of the fields of :class:`Realism`): the types; the
#: ranges are checked by :class:`Realism`, whose messages name the parameter and its range.
REALISM_SCHEMA = {
    "type": "object", "description": "a table of realism parameters",
    "properties": {
        **{k: _JOINTS for k in PER_JOINT + NOMINAL_FRICTION if k != "encoder_counts"},
        "encoder_counts": nullable(_JOINTS),
        "prismatic_step": nullable(_NUM), "velocity_cutoff": nullable(_NUM),
        "velocity": {"enum": list(VELOCITY_ESTIMATORS),
                     "description": "one of " + ", ".join(VELOCITY_ESTIMATORS)},
        "friction_model": {"enum": list(FRICTION_MODELS),
                           "description": "one of " + ", ".join(FRICTION_MODELS)},
        "delay": integer(f"an integer >= 0, at most {MAX_DELAY} [samples]", minimum=0,
                         maximum=MAX_DELAY),
        "dac_bits": nullable(integer("an integer in [2, 64]", minimum=2, maximum=64)),
        **{k: _NUM for k in ("jitter", "actuator_lag", "payload")},
        "payload_frame": nullable({"type": "string", "description": "a frame name"}),
        "seed": integer("an integer >= 0", minimum=0),
        "name": {"type": "string", "description": "a name"},
        "profile": {"type": "string", "description": "a profile name"},
    },
}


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
        friction_model: ``"implicit"`` (backward Euler over the period, exact stiction; any
            ``substeps``) or ``"smooth"`` (``F_c tanh(v / v_s)`` inside the RK4; refused when
            too stiff for the step).
        coulomb_velocity: v_s of the smooth Coulomb term F_c tanh(v / v_s) [rad/s], > 0; used
            only by ``friction_model="smooth"``.
        payload: point mass at the tool frame [kg], in the true plant only.
        payload_frame: the frame carrying the payload; default the last frame on the last
            joint (the tool).
        nominal_viscous: the identified viscous friction :math:`\hat B` [N m s/rad] a
            controller designed for this profile is given (not the plant's; 0: nothing known).
        nominal_coulomb: the identified Coulomb level :math:`\hat F_c` [N m] (0: nothing
            known). ``design --realism`` puts both in the controller file, and the law built
            from it adds :math:`\hat B\dot q_d + \hat F_c\tanh(\dot q_d/v_\varepsilon)` to its
            feedforward (:mod:`~fixedtime_robot.controllers.friction_feedforward`).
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
    friction_model: str = "implicit"
    coulomb_velocity: PerJoint = 0.05
    payload: float = 0.0
    payload_frame: str | None = None
    nominal_viscous: PerJoint = 0.0
    nominal_coulomb: PerJoint = 0.0
    seed: int = 0
    name: str = field(default="custom", compare=False)

    def __post_init__(self) -> None:
        check_document({f.name: getattr(self, f.name) for f in dataclasses.fields(self)},
                       REALISM_SCHEMA, "realism")
        s = object.__setattr__
        s(self, "encoder_counts", _per_joint("encoder_counts", self.encoder_counts, 0.0,
                                             allow_none=True, lo_open=True))
        if self.prismatic_step is not None:
            step = float(self.prismatic_step)
            if not (np.isfinite(step) and step > 0):
                raise InvalidArgumentError(
                    f"realism: prismatic_step must be > 0 m or None, got {self.prismatic_step}")
            s(self, "prismatic_step", step)
        for name in ("position_noise", "torque_noise", "viscous", "coulomb", *NOMINAL_FRICTION):
            s(self, name, _per_joint(name, getattr(self, name), 0.0))
        for name in ("levant_L", "coulomb_velocity"):
            s(self, name, _per_joint(name, getattr(self, name), 0.0, lo_open=True))
        if self.velocity not in VELOCITY_ESTIMATORS:
            raise InvalidArgumentError(f"realism: velocity must be one of "
                                       f"{', '.join(VELOCITY_ESTIMATORS)}, got {self.velocity!r}")
        if self.friction_model not in FRICTION_MODELS:
            raise InvalidArgumentError(f"realism: friction_model must be one of "
                                       f"{', '.join(FRICTION_MODELS)}, got "
                                       f"{self.friction_model!r}")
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
        """True when every parameter of the bench is at its identity value (the nominal
        friction model is the controller's knowledge, not the bench's)."""
        return self.plant_only() == Realism()

    @property
    def has_nominal_friction(self) -> bool:
        """True when the profile gives a controller a nominal friction model."""
        return any(np.any(np.asarray(getattr(self, k)) > 0) for k in NOMINAL_FRICTION)

    def plant_only(self) -> Realism:
        """The bench without the controller's nominal friction model (what the plant and the
        sensors do; two profiles that differ only in what the controller knows are the same
        bench)."""
        return dataclasses.replace(self, nominal_viscous=0.0, nominal_coulomb=0.0,
                                   name=self.name)

    def describe(self) -> str:
        """One line: the parameters that differ from the identity."""
        ident = Realism()
        parts = [f"{f.name}={getattr(self, f.name)}" for f in dataclasses.fields(self)
                 if f.name not in ("name", "seed")
                 and getattr(self, f.name) != getattr(ident, f.name)
                 and not (f.name == "levant_L" and self.velocity != "levant")
                 and not (f.name == "coulomb_velocity" and self.friction_model != "smooth")]
        return f"{self.name}: " + (", ".join(parts) if parts else "ideal")


#: The profiles: values and sources in docs/realism.md.
PROFILES: dict[str, Realism] = {
    "ideal": Realism(name="ideal"),
    # the paper's bench (Section 5): a 2500-line incremental encoder read x4, velocity by
    # difference and a 100 Hz filter on the dSPACE board, its output one period late, a 16-bit
    # DAC, a torque-mode amplifier (current loop ~1 kHz), modest friction.
    "lab": Realism(encoder_counts=10_000.0, velocity="difference", velocity_cutoff=100.0,
                   delay=1, dac_bits=16, actuator_lag=2e-4, viscous=0.5, coulomb=1.0,
                   coulomb_velocity=0.05, nominal_viscous=0.4, nominal_coulomb=0.8,
                   name="lab"),
    # Both give a controller an identified friction model at 0.8 of the true levels (an
    # identification within 20 %, on the under-compensating side, as drives ship it); only a
    # controller file designed for the profile uses it (docs/realism.md).
    # a modern servo arm: 20-bit absolute encoders on the joint side, drive velocity filtered
    # at 200 Hz, one-sample delay over the field bus, harmonic-drive friction.
    "industrial": Realism(encoder_counts=float(2**20), velocity="difference",
                          velocity_cutoff=200.0, delay=1, dac_bits=16, actuator_lag=2e-4,
                          viscous=0.2, coulomb=0.5, coulomb_velocity=0.2, nominal_viscous=0.16,
                          nominal_coulomb=0.4, name="industrial"),
}


def _profile(name: str) -> Realism:
    try:
        return PROFILES[name]
    except KeyError:
        raise UnknownNameError(f"unknown realism profile {name!r}; choose one of "
                               f"{', '.join(PROFILES)} or a JSON/TOML file") from None


def _read_file(path: Path) -> dict[str, Any]:
    doc = load_document(path, "realism file")
    if not isinstance(doc, dict):
        raise InvalidArgumentError(f"realism file {path} must hold a table of parameters")
    check_document(doc, REALISM_SCHEMA, f"realism file {path}")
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
        try:
            base = Realism.from_dict(_read_file(Path(spec)))
        except InvalidArgumentError as exc:
            raise InvalidArgumentError(f"realism file {spec}: {exc}" if str(spec) not in
                                       str(exc) else str(exc)) from None
    else:
        raise UnknownNameError(f"unknown realism profile {str(spec)!r}; choose one of "
                               f"{', '.join(PROFILES)} or a .json/.toml file")
    if overrides:
        base = Realism.from_dict(overrides, base=base or PROFILES["ideal"])
    return base


