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

The wrapper keeps the law's interface (``compute_torque``, the hot paths ``torque_into`` and
``torque_rows``, its gains, layer and Theorem 1): every attribute it does not define is the
law's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import InvalidArgumentError
from ..trajectories import Reference
from .base import Array, Controller
from .wrapped import WrappedLaw

__all__ = ["FrictionFeedforward", "COMPENSATION_VELOCITY"]

#: :math:`v_\varepsilon` [rad/s]: the width of the compensation's smooth sign
COMPENSATION_VELOCITY = 0.01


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


class FrictionFeedforward(WrappedLaw):
    r"""A law with the nominal friction :math:`\hat B\dot q_d + \hat F_c\tanh(\dot q_d/
    v_\varepsilon)` added to its torque (module docstring).

    Args:
        law: the law (its own feedforward, feedback and layer are unchanged).
        viscous: :math:`\hat B` [N m s/rad], one number or ``(n,)``, >= 0.
        coulomb: :math:`\hat F_c` [N m], one number or ``(n,)``, >= 0.
        velocity: :math:`v_\varepsilon` [rad/s], > 0.

    Raises:
        InvalidArgumentError: a negative or non-finite level, or a velocity that is not > 0.
    """

    key = "friction_compensation"

    def __init__(self, law: Controller, viscous: ArrayLike, coulomb: ArrayLike,
                 velocity: float = COMPENSATION_VELOCITY) -> None:
        super().__init__(law)
        self.B_hat = _per_joint("viscous", viscous, self.n)    # (n,) [N m s/rad]
        self.Fc_hat = _per_joint("coulomb", coulomb, self.n)   # (n,) [N m]
        if not (np.isfinite(velocity) and velocity > 0):
            raise InvalidArgumentError(f"friction compensation: velocity must be > 0 rad/s, "
                                       f"got {velocity!r}")
        self.v_eps = float(velocity)

    def friction(self, v_d: Array) -> Array:
        r""":math:`\hat B\dot q_d + \hat F_c\tanh(\dot q_d/v_\varepsilon)` [N m], ``v_d``'s shape
        (``(n,)`` or ``(B, n)``)."""
        return self.B_hat * v_d + self.Fc_hat * np.tanh(v_d / self.v_eps)

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The law's torque plus the nominal friction at ``ref.v`` (same shape as ``q``)."""
        tau = self.law.compute_torque(t, q, v, ref)
        return tau + self.friction(np.broadcast_to(np.asarray(ref.v, float), np.shape(tau)))

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        """The law's hot path, then the nominal friction added to ``tau_cmd`` ``(n,)``."""
        self.law.torque_into(t, q, v, rq, rv, ra, tau_cmd, s)
        tau_cmd += self.friction(rv)

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        """The law's batched hot path, then the nominal friction added to ``tau_cmd``
        ``(B, n)``."""
        self.law.torque_rows(t, q, v, rq, rv, ra, tau_cmd, s, threads)
        tau_cmd += self.friction(rv)

    def describe(self) -> dict[str, Any]:
        """The nominal friction model, JSON-ready."""
        return {"viscous": self.B_hat.tolist(), "coulomb": self.Fc_hat.tolist(),
                "velocity": self.v_eps, "at": "the reference's velocity"}
