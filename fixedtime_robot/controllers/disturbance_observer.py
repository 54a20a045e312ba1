r"""A disturbance observer beside the law: the lumped torque the nominal model misses,
estimated from the measured motion and subtracted from the command.

The plant is :math:`M(q)\ddot q + C(q,\dot q)\dot q + g(q) = \tau + d` with :math:`d` the
payload, friction and model error the nominal model :math:`\hat M, \hat C, \hat g` does not
hold. The observer reads it back from the measured :math:`q_k, v_k` and the torque it held
over the last period, per joint and sample:

.. math::

    \hat d_k &= \mathrm{RNEA}_{\hat M,\hat C,\hat g}\big(q_k,\ v_k,\ (v_k - v_{k-1})/dt\big)
               - \tau_{k-1} \\
    r_k &= r_{k-1} + a_O\,(\hat d_k - r_{k-1}), \qquad a_O = 1 - e^{-K_O dt} \\
    \bar r_k &= \bar r_{k-1} + a_f\,(r_k - \bar r_{k-1}), \qquad a_f = 1 - e^{-2\pi f_r dt} \\
    \tau_k &= \tau_{law,k} - \bar r_k

from :math:`r_0 = \bar r_0 = 0`: a first-order lag :math:`K_O` [1/s] on the residual of the
nominal inverse dynamics, the discrete form of De Luca's generalized-momentum observer
(:math:`r = K_O(p - \int(\tau + \hat C^\top\dot q - \hat g + r))`, the same lag on the same
residual, written with the acceleration's difference instead of the momentum's), then a
low-pass :math:`f_r` [Hz] against the velocity noise that :math:`\hat d` carries
(:math:`\hat M_{ii}\,\sigma_{v,i}/dt` per sample, :math:`K_O\hat M_{ii}\sigma_{v,i}` after
the lag). The estimate is handed to the law as its offset, so a law that allocates its torque
(``fixed-tsmc-metric``) keeps the sum inside its torque box and rate box.

With the model error :math:`\mu = \lambda_{\min}(M^{-1}\hat M)` the loop's pole sits near
:math:`\mu K_O`, not :math:`K_O`: a 3 kg payload on a Panda gives :math:`\mu` down to 0.18.
Theorem 1 does not cover the observer (its residual :math:`d - \bar r` has no bound where the
Coulomb friction reverses: a step); a design with it states T_verified only.

**Beside a friction model.** A wrapper outside the observer (the nominal friction
feedforward :math:`\hat f` of
:class:`~fixedtime_robot.controllers.friction_feedforward.FrictionFeedforward`) adds its torque
after it. The observer counts that torque as part of its nominal model, not of the command:
:math:`\tau_{k-1}` above is the law's command less :math:`\bar r`, without :math:`\hat f`, so
:math:`\hat d_k = d + \hat f`, the friction the model leaves, and the applied
:math:`\tau_{law} - \bar r + \hat f` tends to :math:`\tau_{law} - d` as before. The model
takes the Coulomb reversal at once and the observer only its residual and the payload's
weight: on a Kinova's joint 5, whose observer its coupling slows to the arm's 57 1/s, the
reversal errors fell from 0.044 to 0.015 rad (``docs/design.md``). Counted as a command, the
estimate would cancel the model and the sum compensate the friction twice (86 of 86 of that
Kinova's verification set stopped at its velocity limit).

The observer's state is per trajectory: a batch that drops rows keeps the state of the rows
it keeps. It reads the velocity as measured (a velocity filter of the law's sits inside it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import InvalidArgumentError
from ..trajectories import Reference
from .base import Array, Controller
from .velocity_filter import lowpass_coefficient, per_joint_cutoffs
from .wrapped import WrappedLaw

__all__ = ["DisturbanceObserver"]


class DisturbanceObserver(WrappedLaw):
    r"""A law with the observed disturbance :math:`\bar r` subtracted (module docstring).

    Args:
        law: the law (possibly inside its velocity filter).
        gain: :math:`K_O` [1/s] >= 0, one value or one per joint (0: that joint unobserved).
        lowpass: :math:`f_r` [Hz] > 0 on :math:`r`, one value or one per joint (None: none).
        dt: the control period [s] the observer is stepped at (one call per sample), > 0.

    Raises:
        InvalidArgumentError: a gain < 0, a cut-off that is not > 0, or a bad period.
    """

    key = "disturbance_observer"

    def __init__(self, law: Controller, gain: Any, lowpass: Any, dt: float) -> None:
        super().__init__(law)
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
            raise InvalidArgumentError(f"disturbance observer: dt must be a finite number > 0, "
                                       f"got {dt!r}")
        try:
            K_O = np.broadcast_to(np.asarray(gain, dtype=float), (self.n,)).copy()
            f_r, valid = per_joint_cutoffs(lowpass, self.n)
        except (TypeError, ValueError):
            raise InvalidArgumentError(f"disturbance observer: gain and lowpass must be one "
                                       f"number or {self.n} each, got {gain!r} and {lowpass!r}"
                                       ) from None
        if not np.all(np.isfinite(K_O) & (K_O >= 0)):
            raise InvalidArgumentError(f"disturbance observer: gain K_O must be finite and >= 0 "
                                       f"[1/s], got {gain!r}")
        if not valid:
            raise InvalidArgumentError(f"disturbance observer: lowpass must be > 0 [Hz] (or "
                                       f"None), got {lowpass!r}")
        self.K_O, self.f_r, self.observer_dt = K_O, f_r, float(dt)  # (n,) [1/s], (n,) [Hz]
        self.a_O = 1.0 - np.exp(-K_O * self.observer_dt)           # (n,)
        self.a_f = lowpass_coefficient(f_r, self.observer_dt)     # (n,)
        self._outer: Array | None = None  # what a wrapper outside adds after this one
        self.reset_observer()

    def reset_observer(self) -> None:
        """Forget the estimates and the last sample."""
        self._v_prev: Array | None = None    # (n,) or (B, n)
        self._tau_prev: Array | None = None  # what was commanded last, less the outer offset
        self._r: Array | None = None         # r_k
        self._r_bar: Array | None = None     # the low-passed estimate the command subtracts

    def estimate(self, q: Array, v: Array) -> Array:
        r""":math:`\bar r_k` [N m] from the measured ``q``, ``v`` ``(n,)`` or ``(B, n)`` (a new
        array; the state advances one sample; 0 at a run's first sample)."""
        if self._v_prev is None or self._v_prev.shape != v.shape:
            self._v_prev, self._r = v.copy(), np.zeros(v.shape)
            self._r_bar = np.zeros(v.shape)
            return self._r_bar.copy()
        acc = (v - self._v_prev) / self.observer_dt
        d_hat = self.law.nominal.inverse_dynamics(q, v, acc) - self._tau_prev
        self._r = self._r + self.a_O * (d_hat - self._r)
        self._r_bar = self._r_bar + self.a_f * (self._r - self._r_bar)
        self._v_prev = v.copy()
        return self._r_bar.copy()

    def _around(self, q: Array, v: Array, tau_cmd: Array, call: Any) -> None:
        """The law's call with the estimate (and an outer offset) as its offset; the command
        is kept for the next sample."""
        r_bar = self.estimate(np.asarray(q, float), np.asarray(v, float))
        outer = self._outer if self._outer is not None and self._outer.shape == tau_cmd.shape \
            else 0.0
        self.law.set_offset(outer - r_bar)
        call()
        self.law.set_offset(None)
        tau_cmd -= r_bar
        self._tau_prev = tau_cmd.copy()  # the command less the outer model's torque

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The law's torque less the estimate (``q``'s shape)."""
        out = np.empty(np.shape(q))

        def call() -> None:
            out[...] = self.law.compute_torque(t, q, v, ref)
        self._around(q, v, out, call)
        return out

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        """The law's hot path less the estimate ``(n,)``."""
        self._around(q, v, tau_cmd,
                     lambda: self.law.torque_into(t, q, v, rq, rv, ra, tau_cmd, s))

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        """The law's batched hot path less the estimate ``(B, n)``."""
        self._around(q, v, tau_cmd,
                     lambda: self.law.torque_rows(t, q, v, rq, rv, ra, tau_cmd, s, threads))

    def set_offset(self, offset: Any) -> None:
        """The torque a wrapper outside adds after this one (the observer counts it in its
        model, not in the command it holds, and the law's allocation keeps the sum in its
        box)."""
        self._outer = None if offset is None else np.asarray(offset, dtype=float)

    def keep_rows(self, rows: Any) -> None:
        """The law's, and the observer's state of ``rows``."""
        self.law.keep_rows(rows)
        for name in ("_v_prev", "_tau_prev", "_r", "_r_bar"):
            x = getattr(self, name)
            if x is not None and x.ndim == 2:
                setattr(self, name, np.ascontiguousarray(x[rows]))

    def reset(self) -> None:
        """The law's, and the observer's state."""
        self.law.reset()
        self.reset_observer()

    def describe(self) -> dict[str, Any]:
        """The observer, JSON-ready."""
        return {"gain": self.K_O.tolist(),
                "lowpass": [None if np.isnan(x) else float(x) for x in self.f_r],
                "dt": self.observer_dt}
