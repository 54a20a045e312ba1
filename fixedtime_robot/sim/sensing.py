r"""The run-time state of a realism profile (:mod:`.realism`): what the law is given at each
sample (encoder rounding, noise, jitter, velocity estimation, delay) and what the plant receives
(DAC, lag, torque noise), with the friction and payload of the true plant.

Friction: under ``friction_model="implicit"`` (the default) the plant's RK4 runs without it and
:meth:`RealismState.friction_step` resolves it over each period after the RK4 (backward Euler,
exact stiction: :mod:`.friction`); under ``"smooth"`` :math:`B\dot q + F_c\tanh(\dot q/v_s)`
is inside the RK4's forward dynamics and a friction too stiff for the step is refused."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike, NDArray

from ..controllers.velocity_filter import lowpass_coefficient
from ..exceptions import InvalidArgumentError
from ..model.dynamics import Dynamics
from ..model.payload import with_payload
from . import friction
from .realism import LEVANT_GAINS, PER_JOINT, VELOCITY_ESTIMATORS, Realism, resolve_realism

__all__ = ["RealismState", "start_realism"]

Array = NDArray[np.float64]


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
        model: the true plant's model (joint types, payload, the smooth friction's stiffness
            check).
        tau_max: torque limits [N m] ``(n,)`` (needed by ``dac_bits``).
        substeps: RK4 steps per period (the smooth friction's stiffness check).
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


class RealismState:
    """The memories of one run (or one batch): filters, differentiator, delay line, lag, noise.

    The simulators call, per control sample ``k``: :meth:`sense` before the law, :meth:`actuate`
    after the saturation, and :meth:`friction_step` after the period's RK4 when
    :attr:`implicit`; once before the loop :meth:`plant` for the true dynamics. In a batch
    ``rows`` are the indices of the live trajectories (``q`` and ``tau`` hold only those); the
    smooth friction inside the plant acts on the rows of the last :meth:`sense`.

    Args:
        rows: one :class:`Realism`, or one per trajectory of a batch.
        n, dt, model, tau_max, substeps, q0, v0: see :func:`start_realism`.
        batched: memories of shape ``(B, n)`` (a batch) instead of ``(n,)``.

    Raises:
        InvalidArgumentError: parameters that do not fit the arm (lengths, a DAC without
            finite torque limits, a smooth friction too stiff for the RK4 step).

    Attributes:
        implicit: True when the friction is on and ``friction_model="implicit"``: the plant's
            forward dynamics are frictionless and :meth:`friction_step` applies it.
        tau_friction: the friction torque of the last :meth:`friction_step` [N m], the shape
            of its ``v_f`` (None before).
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
        P = {name: _stack(rows, name, n) for name in PER_JOINT}
        # position quantum per joint: 0 where exact
        prismatic = np.zeros(n, bool)
        if model is not None:
            for j in range(1, model.njoints):
                jm = model.joints[j]
                if jm.shortname().startswith(("JointModelP", "JointModelPrismatic")):
                    prismatic[jm.idx_v:jm.idx_v + jm.nv] = True
        self.quantum = _rows_array([_quantum(r, prismatic) for r in rows])  # 0 = exact
        self.quantised = bool(np.any(self.quantum > 0))
        self._q_mask = self.quantum > 0
        self._q_safe = np.where(self._q_mask, self.quantum, 1.0)
        self.position_noise = P["position_noise"]
        self.noisy_position = bool(np.any(self.position_noise > 0))
        kinds = [VELOCITY_ESTIMATORS.index(r.velocity) for r in rows]
        self.kinds = np.array(kinds)
        self.kind = kinds[0] if len(set(kinds)) == 1 else None
        cut = [np.inf if r.velocity_cutoff is None else r.velocity_cutoff for r in rows]
        self.a = _rows_array([lowpass_coefficient(np.array([c]), dt) for c in cut])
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
        self._neg_lim = -lim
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
        self.friction_model = _uniform(rows, "friction_model")
        self.implicit = self.friction and self.friction_model == "implicit"
        self._friction = (np.ascontiguousarray(self.viscous), np.ascontiguousarray(self.coulomb))
        self.tau_friction: Array | None = None
        self._dyn: Dynamics | None = None
        self.payload = _uniform(rows, "payload")
        self.payload_frame = _uniform(rows, "payload_frame")
        seeds = [r.seed for r in rows]
        self.rng = np.random.default_rng(seeds[0] if len(set(seeds)) == 1 else seeds)
        self.substeps = int(substeps)
        if self.friction and not self.implicit and model is not None:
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
        """The true plant: ``dyn`` with the payload, and its forward dynamics: with the smooth
        friction, or frictionless when :attr:`implicit` (:meth:`friction_step` applies it).

        Args:
            dyn: the plant's dynamics (not modified).

        Returns:
            ``(dynamics, forward_dynamics)``; ``forward_dynamics`` is ``dynamics``'s own
            when :attr:`frictionless_plant`.
        """
        if self.payload > 0:
            model = with_payload(dyn.model, self.payload, self.payload_frame,
                                 what="realism: payload_frame")
            dyn = Dynamics(model, threads=dyn.threads)
        self._dyn = dyn
        fwd = dyn.forward_dynamics
        if self.frictionless_plant:
            return dyn, fwd

        def forward_with_friction(q: Array, v: Array, tau: Array) -> Array:
            return fwd(q, v, tau - self.friction_torque(v))

        return dyn, forward_with_friction

    @property
    def frictionless_plant(self) -> bool:
        """True when :meth:`plant`'s forward dynamics carry no friction (none, or implicit)."""
        return not self.friction or self.implicit

    def friction_step(self, q: Array, v: Array, q_f: Array, v_f: Array,
                      rows: Any = None) -> tuple[Array, Array]:
        r"""The end of a period with the implicit friction (:func:`.friction.implicit_friction`).

        Backward Euler of :math:`B\dot q + F_c\operatorname{sgn}(\dot q)` over the period
        ``dt``, with :math:`M(q_f)` of the true plant (payload included; :meth:`plant` first).
        Sets :attr:`tau_friction`. Without friction (or under the smooth model) it returns
        ``(q_f, v_f)`` as they are.

        Args:
            q: positions at the period's start ``(n,)`` or ``(len(rows), n)``.
            v: velocities at the period's start, same shape.
            q_f: positions at its end by the frictionless RK4, same shape.
            v_f: velocities at its end by the frictionless RK4, same shape.
            rows: the batch rows the arrays hold (None: all).

        Returns:
            ``(q, v)`` at the period's end, new arrays (the inputs are not modified).
        """
        if not self.implicit:
            return q_f, v_f
        if self._dyn is None:
            raise InvalidArgumentError("realism: friction_step needs the plant; call plant() "
                                       "first")
        dyn = self._dyn
        q_f, v_f = np.ascontiguousarray(q_f, float), np.ascontiguousarray(v_f, float)
        if v_f.ndim == 1:  # one arm: CRBA's upper triangle is all the step reads
            M = np.ascontiguousarray(pin.crba(dyn.model, dyn.data, dyn.configuration(q_f)))
        else:
            M = dyn.mass_matrix(q_f)
        r = slice(None) if rows is None else rows
        B, Fc = (p if p.ndim == v_f.ndim == 1 else np.ascontiguousarray(
            np.broadcast_to(p if p.ndim == 1 else p[r], v_f.shape)) for p in self._friction)
        out = friction.step(M, self.dt, B, Fc, np.ascontiguousarray(q, float),
                            np.ascontiguousarray(v, float), q_f, v_f)
        self.tau_friction = out.tau
        return out.q, out.v

    def friction_torque(self, v: Array) -> Array:
        r"""The smooth friction :math:`B\dot q + F_c\tanh(\dot q/v_s)` [N m], shape of ``v``
        (``friction_model="smooth"``).

        In a batch, ``v`` holds the rows of the last :meth:`sense`.
        """
        B, Fc, vs = (self._sel(x) for x in (self.viscous, self.coulomb, self.v_s))
        return B * v + Fc * np.tanh(v / vs)

    def _sel(self, p: Array) -> Array:
        return p if p.ndim == 1 else p[self._rows]

    def _quantise(self, x: Array, rows: Any) -> Array:
        mask, safe = self._q_mask, self._q_safe
        if mask.ndim == 2:
            mask, safe = mask[rows], safe[rows]
        return np.where(mask, np.rint(x / safe) * safe, x)  # rint: np.round's decimals=0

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
            dq = self.dac_quantum  # np.clip's arithmetic, without its Python wrapper
            out = np.minimum(np.maximum(np.rint(out / dq) * dq, self._neg_lim), self.lim)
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
