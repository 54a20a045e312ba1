r"""Friction compensation: a law plus a nominal friction model in its feedforward.

Where the user knows the joints' friction (identified, as the vendors' own torque controllers
do), the law adds it to its feedforward, at the reference's velocity:

.. math:: \tau = \tau_{law}(t, q, \dot q, ref) + \hat B\,\dot q_d
          + \hat F_c \tanh(\dot q_d / v_\varepsilon)

per joint, with :math:`v_\varepsilon` = :data:`COMPENSATION_VELOCITY`. The reference's velocity,
not the measured one, keeps the sensing noise out of the Coulomb term's sign (a measured
velocity near 0 flips it at the sample rate). The bounds then cover only the residual
:math:`B\dot q - \hat B\dot q_d + F_c\operatorname{sgn}\dot q
- \hat F_c\tanh(\dot q_d/v_\varepsilon)`
(:func:`~fixedtime_robot.design.profile.profile_disturbance`). Without a nominal model
nothing is assumed and nothing is added.

**At the surface's reference velocity** (``at="surface"``). On a joint whose friction
outweighs its inertia over a period (:math:`\hat M_{ii}/\hat B_i` of a millisecond: an
xArm7's wrist under ``lab``), the law's :math:`\hat M`-scaled torque cannot move it and the
reference's velocity says nothing of the error: the joint sticks. There the model is taken at
the law's :math:`\dot q_r = \dot q_d - K_1 S_\alpha(e) - K_2\operatorname{Sig}^\beta(e)`
(:meth:`~.fixed_tsmc_passivity.FixedTSMCPassivity.surface`, the measured state),
as in Slotine and Li's adaptive law, whose regressor is taken at :math:`\dot q_r`:

.. math:: \tau = \tau_{law} + \hat B\,\dot q_r + \hat F_c \tanh(\dot q_r / v_\varepsilon),

so the Coulomb term pushes against the error, a sliding-mode term per joint whose gain the
adaptation below brings to the true level. There the rules read :math:`\dot q_r` for each
:math:`\dot q_d` and the surface's own error :math:`s_i/\lambda_i` for :math:`e_i`
(:math:`s = \dot q - \dot q_r` as measured, :math:`\lambda_i` the surface's slope at the band,
:math:`s_i(e = \delta, \dot e = 0)/\delta`, about :math:`K_{1,i}\delta^{\alpha-1}`, so that
:math:`s/\lambda` is the position error a sliding residual maps to), as in Slotine and Li's
rule :math:`\dot{\hat\theta} = -\Gamma Y^\top s`:
the estimate rises while the joint sticks (:math:`s = -\dot q_r`), rests on the surface and
falls once the joint runs past :math:`\dot q_r`. On the error :math:`e` itself,
:math:`\tanh(\dot q_r/v_\varepsilon) \approx -\operatorname{sgn} e` wherever the reference
is slow, so the rule only ever raised the estimate (a Kinova's joint 4 from 0.2 rad had it
at the box's top in 12 ms, and its 0.84 rad/s limit in 15 ms; on the sliding variable, none of
the 86 corners and draws of its design's verification set stopped on joint 4 or 6 at 0 kg, one
each with 1 kg: ``docs/design.md``).

The wrapper keeps the law's interface (``compute_torque``, the hot paths ``torque_into`` and
``torque_rows``, its gains, layer and Theorem 1): every attribute it does not define is the
law's.

**Adaptation** (optional, ``adaptation={...}``). An identified model is off by some share,
and on a light joint a residual Coulomb torque of a few tenths of a N m is a stuck error the
layer cannot close at 1 kHz with a delay. The law may then refine its model online, by the
gradient rule of adaptive friction compensation (Slotine and Li's, on the position error so
the velocity noise stays out), each joint on its own, inside a box around the identified
values:

.. math::

    \dot{\hat B}_i = -\gamma_{B,i}\,\dot q_{d,i}\,e_i, \qquad
    \dot{\hat F}_{c,i} = -\gamma_{F,i}\tanh(\dot q_{d,i}/v_\varepsilon)\,e_i, \qquad
    \hat\theta_i \in [(1-\rho)\hat\theta_{0,i},\ (1+\rho)\hat\theta_{0,i}]

(forward Euler over the time since the last call, then clipped to the box), with
:math:`e = q - q_d` as measured. The rates are set so that an error :math:`\varepsilon_a`
moves an estimate across :math:`\rho` of its identified value in :math:`\tau_a`:
:math:`\gamma_{F,i} = \rho\hat F_{c0,i}/(\tau_a\varepsilon_a)`,
:math:`\gamma_{B,i} = \rho\hat B_{0,i}/(\tau_a\varepsilon_a v_i)` at the reference's largest
speed :math:`v_i`. The estimates stay in the box, so a bound that covers the residual over the
whole box, :math:`\max(|B_i-(1-\rho)\hat B_{0,i}|, |(1+\rho)\hat B_{0,i}-B_i|)\,v_i` plus the
same for :math:`F_c` (:func:`~fixedtime_robot.design.profile.profile_disturbance`), covers the
adapted law too: Theorem 1's argument needs only the bound. Each trajectory of a batch has its
own estimates.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import InvalidArgumentError
from ..jit import kernel, prange
from ..trajectories import Reference
from .base import Array, Controller
from .wrapped import WrappedLaw

__all__ = ["FrictionFeedforward", "COMPENSATION_VELOCITY", "ADAPTATION", "friction_row",
           "friction_rows", "AT"]

#: :math:`v_\varepsilon` [rad/s]: the width of the compensation's smooth sign
COMPENSATION_VELOCITY = 0.01

#: the adaptation's defaults (module docstring): :math:`\tau_a` [s], :math:`\varepsilon_a`
#: [rad], :math:`\rho`. On the ``design --T 5 --realism P`` files of kinova (lab, industrial)
#: and Panda (lab), RMS of ||e|| after T over 10 s with tau_a = 0.125 / 0.5 / 2 s / no
#: adaptation: 2.1e-3 / 2.5e-3 / 3.1e-3 / 0.13; 1.1e-3 / 1.4e-3 / 2.2e-3 / 7.3e-2;
#: 1.0e-3 / 1.4e-3 / 2.2e-3 / 6.4e-3 rad (docs/realism.md); 0.5 s is a middle, not a tuned,
#: choice
ADAPTATION = {"time": 0.5, "error": 5e-3, "range": 0.5}
#: the velocities the model may be taken at, and what the file says of each
AT = {"reference": "the reference's velocity", "surface": "the surface's reference velocity"}


def _per_joint(name: str, x: ArrayLike, n: int) -> Array:
    try:
        a = np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise InvalidArgumentError(f"friction compensation: {name} must be one number or {n} "
                                   f"numbers, got {x!r}") from None
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise InvalidArgumentError(f"friction compensation: {name} must be finite and >= 0, "
                                   f"got {a.tolist()}")
    return a


@kernel
def friction_row(err: Array, rv: Array, G: Array, box: Array, theta: Array, dt: float,
                 v_eps: float, tau: Array) -> None:
    r"""One arm: the adaptation's step over ``dt`` (module docstring; none for ``dt <= 0``),
    then :math:`\hat B\dot q_d + \hat F_c\tanh(\dot q_d/v_\varepsilon)` added to ``tau``.

    Args:
        err: the error the rules integrate ``(n,)`` [rad]: :math:`e = q - q_d`, or the
            surface's :math:`s/\lambda` (``at="surface"``).
        rv: the velocity the model is taken at ``(n,)`` [rad/s]: :math:`\dot q_d`, or
            :math:`\dot q_r`.
        G: the rates :math:`[\gamma_B, \gamma_F]` ``(2, n)``.
        box: the estimates' box ``[lo, hi]`` ``(2, 2, n)``.
        theta: the estimates :math:`[\hat B, \hat F_c]` ``(2, n)``, updated in place.
        dt: the time since the previous call [s].
        v_eps: the smooth sign's width [rad/s].
        tau: the torque ``(n,)`` [N m], added to in place.
    """
    for i in range(err.shape[0]):
        y = np.tanh(rv[i] / v_eps)
        if dt > 0.0:
            e = err[i]
            b = theta[0, i] - dt * G[0, i] * rv[i] * e
            f = theta[1, i] - dt * G[1, i] * y * e
            theta[0, i] = min(max(b, box[0, 0, i]), box[1, 0, i])
            theta[1, i] = min(max(f, box[0, 1, i]), box[1, 1, i])
        tau[i] += theta[0, i] * rv[i] + theta[1, i] * y


@kernel
def friction_rows(err: Array, rv: Array, G: Array, box: Array, theta: Array,
                  dt: float, v_eps: float, tau: Array) -> None:
    """:func:`friction_row` on each row of ``(B, n)`` arrays (``theta`` ``(B, 2, n)``)."""
    for b in prange(err.shape[0]):
        friction_row(err[b], rv[b], G, box, theta[b], dt, v_eps, tau[b])


def _adaptation(spec: Any, n: int, B0: Array, Fc0: Array) -> dict[str, Any] | None:
    """The checked adaptation settings ``{"time", "error", "range", "speeds"}`` (defaults
    :data:`ADAPTATION`; ``speeds`` (n,) [rad/s], needed for a viscous term), or None."""
    if spec is None or spec is False:
        return None
    if spec is True:
        spec = {}
    if not isinstance(spec, dict):
        raise InvalidArgumentError(f"friction compensation: adaptation must be a mapping with "
                                   f"time, error, range and speeds, got {spec!r}")
    unknown = set(spec) - {"time", "error", "range", "speeds"}
    if unknown:
        raise InvalidArgumentError(f"friction compensation: unknown adaptation keys "
                                   f"{sorted(unknown)}; use time, error, range, speeds")
    out: dict[str, Any] = {**ADAPTATION, **{k: v for k, v in spec.items() if k != "speeds"}}
    for key, hi in (("time", np.inf), ("error", np.inf), ("range", 1.0)):
        x = out[key]
        if not (isinstance(x, (int, float)) and np.isfinite(x) and 0 < x <= hi):
            rng = "(0, 1]" if hi == 1.0 else "> 0"
            raise InvalidArgumentError(f"friction compensation: adaptation {key} must be a "
                                       f"number {rng}, got {x!r}")
        out[key] = float(x)
    speeds = spec.get("speeds")
    if speeds is None:
        if np.any(B0 > 0):
            raise InvalidArgumentError("friction compensation: adapting a viscous term needs "
                                       "the reference's speeds (adaptation 'speeds', n values "
                                       "[rad/s])")
        speeds = np.zeros(n)
    out["speeds"] = _per_joint("adaptation speeds", speeds, n)
    return out


class FrictionFeedforward(WrappedLaw):
    r"""A law with the nominal friction :math:`\hat B\dot q_d + \hat F_c\tanh(\dot q_d/
    v_\varepsilon)` added to its torque, optionally adapted online (module docstring).

    Args:
        law: the law (its own feedforward, feedback and layer are unchanged).
        viscous: :math:`\hat B_0` [N m s/rad], one number or ``(n,)``, >= 0.
        coulomb: :math:`\hat F_{c0}` [N m], one number or ``(n,)``, >= 0.
        velocity: :math:`v_\varepsilon` [rad/s], > 0.
        adaptation: None (a fixed model), or ``{"time": tau_a [s], "error": eps_a [rad],
            "range": rho in (0, 1], "speeds": (n,) [rad/s]}`` (missing keys: :data:`ADAPTATION`;
            ``speeds`` is needed where a viscous level is > 0).
        at: the velocity the model is taken at: ``"reference"`` (:math:`\dot q_d`) or
            ``"surface"`` (the law's :math:`\dot q_r`; a law with a surface hook).

    Raises:
        InvalidArgumentError: a negative or non-finite level, a velocity that is not > 0, an
            adaptation setting out of its range, or ``at`` neither of the two (or
            ``"surface"`` around a law without a surface).
    """

    key = "friction_compensation"

    def __init__(self, law: Controller, viscous: ArrayLike, coulomb: ArrayLike,
                 velocity: float = COMPENSATION_VELOCITY,
                 adaptation: dict[str, Any] | None = None, at: str = "reference") -> None:
        super().__init__(law)
        if at not in AT:
            raise InvalidArgumentError(f"friction compensation: at must be one of "
                                       f"{', '.join(AT)}, got {at!r}")
        if at == "surface" and not hasattr(law, "surface"):
            raise InvalidArgumentError(f"friction compensation: at='surface' needs a law with a "
                                       f"surface hook (the passivity form's family), got "
                                       f"{getattr(law, 'name', type(law).__name__)}; use "
                                       f"at='reference'")
        self.at = at
        if at == "surface":  # the surface's slope: s at the error delta, at rest, over delta
            z, band = np.zeros(self.n), float(law.delta)
            self._lam = np.abs(law.surface(np.full(self.n, band), z, z, z, z).s) / band
        self.B_hat = _per_joint("viscous", viscous, self.n)    # (n,) [N m s/rad]
        self.Fc_hat = _per_joint("coulomb", coulomb, self.n)   # (n,) [N m]
        if not (np.isfinite(velocity) and velocity > 0):
            raise InvalidArgumentError(f"friction compensation: velocity must be > 0 rad/s, "
                                       f"got {velocity!r}")
        self.v_eps = float(velocity)
        self.adaptation = _adaptation(adaptation, self.n, self.B_hat, self.Fc_hat)
        theta0 = np.stack([self.B_hat, self.Fc_hat])          # (2, n)
        if self.adaptation is None:
            self.gamma = np.zeros((2, self.n))
            self.box = np.stack([theta0, theta0])              # (2, 2, n): lo, hi
        else:
            a = self.adaptation
            v = a["speeds"]
            scale = a["range"] / (a["time"] * a["error"])
            self.gamma = np.stack([np.divide(scale * self.B_hat, v, out=np.zeros(self.n),
                                             where=v > 0),
                                   scale * self.Fc_hat])       # (2, n)
            self.box = np.stack([(1.0 - a["range"]) * theta0, (1.0 + a["range"]) * theta0])
        self._theta0 = theta0
        self._theta: Array | None = None  # (2, n) or (B, 2, n): the estimates of this run
        self._t: float | None = None

    def _advance(self, t: float, shape: tuple[int, ...]) -> float:
        """The adaptation step of this call [s]: 0 on the first call of a run (or a new
        shape, which starts from the identified model again) and without adaptation, else the
        time since the previous call (if it advanced)."""
        if self._theta is None or self._theta.shape[:-2] + self._theta.shape[-1:] != shape:
            self._theta = np.broadcast_to(self._theta0, (*shape[:-1], 2, self.n)).copy()
            self._t = None
        dt = self._elapsed(t)
        return dt if self.adaptation is not None else 0.0

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The law's torque plus the (adapted) nominal friction at ``ref.v`` (``q``'s
        shape)."""
        qc, vc, rq, rv, ra = self.rows(q, v, ref)
        f = self._friction(t, qc, vc, rq, rv, ra, 1)
        tau = np.array(self.law.compute_torque(t, q, v, ref), dtype=float)
        self.law.set_offset(None)
        return tau + f

    def _friction(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                  threads: int) -> Array:
        """The adaptation step and the friction of this call [N m] (``q``'s shape), handed to
        the law as the torque added after it (a law that allocates keeps the sum inside its
        box: :meth:`~.base.Controller.set_offset`)."""
        f = np.zeros(q.shape)
        if self.at == "reference":
            x, err = rv, q - rq
        else:
            sf = self.law.surface(q, v, rq, rv, ra)  # one call of the hook: s and q_r
            x, err = sf.qr_dot, sf.s / self._lam
        self._add(t, np.ascontiguousarray(err), x, f, threads)
        self.law.set_offset(f)
        return f

    def _add(self, t: float, err: Array, rv: Array, tau: Array, threads: int) -> None:
        """The adaptation step and the friction, added to ``tau`` in place (the kernels)."""
        dt = self._advance(t, err.shape)
        if err.ndim == 1:
            friction_row(err, rv, self.gamma, self.box, self._theta, dt, self.v_eps, tau)
        else:
            friction_rows.variant(threads)(err, rv, self.gamma, self.box, self._theta, dt,
                                           self.v_eps, tau)

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        """The law's hot path, then the (adapted) nominal friction added to ``tau_cmd``
        ``(n,)``."""
        f = self._friction(t, q, v, rq, rv, ra, 1)
        self.law.torque_into(t, q, v, rq, rv, ra, tau_cmd, s)
        self.law.set_offset(None)
        tau_cmd += f

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        """The law's batched hot path, then the (adapted) nominal friction added to
        ``tau_cmd`` ``(B, n)``."""
        f = self._friction(t, q, v, rq, rv, ra, threads)
        self.law.torque_rows(t, q, v, rq, rv, ra, tau_cmd, s, threads)
        self.law.set_offset(None)
        tau_cmd += f

    def keep_rows(self, rows: Any) -> None:
        """The law's, and the estimates of ``rows``."""
        self.law.keep_rows(rows)
        if self._theta is not None and self._theta.ndim == 3:
            self._theta = np.ascontiguousarray(self._theta[rows])

    def reset(self) -> None:
        """The law's, and the estimates back to the identified model."""
        self.law.reset()
        self._theta, self._t = None, None

    def diagnostics(self) -> dict[str, Any]:
        """The law's figures, and the adapted model at the last call (one arm)."""
        out = dict(self.law.diagnostics())
        if self.adaptation is not None and self._theta is not None and self._theta.ndim == 2:
            out["friction_estimate"] = {"viscous": self._theta[0].tolist(),
                                        "coulomb": self._theta[1].tolist()}
        return out

    def describe(self) -> dict[str, Any]:
        """The nominal friction model (and its adaptation), JSON-ready."""
        out: dict[str, Any] = {"viscous": self.B_hat.tolist(), "coulomb": self.Fc_hat.tolist(),
                               "velocity": self.v_eps, "at": self.at}
        if self.adaptation is not None:
            out["adaptation"] = {**self.adaptation,
                                 "speeds": self.adaptation["speeds"].tolist()}
        return out
