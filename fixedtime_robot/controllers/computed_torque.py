r"""Computed torque: nominal inverse dynamics plus PD, the classical reference.

.. math:: \tau = M_0(q)\,(\ddot q_d - K_d\dot e - K_p e) + C_0(q,\dot q)\dot q + g_0(q)

With the exact model the error obeys :math:`\ddot e + K_d\dot e + K_p e = 0`: exponential, not
finite-time, convergence. The recorded :math:`s` is :math:`\dot e + K_d^{-1}K_p e`.
"""

from __future__ import annotations

from numpy.typing import ArrayLike

from ..dynamics import Dynamics
from ..trajectories import Reference
from . import register_controller
from .base import Array, Controller, positive_diagonal

__all__ = ["ComputedTorque"]


@register_controller
class ComputedTorque(Controller):
    """Computed-torque control with nominal inverse dynamics.

    Args:
        nominal: nominal model.
        Kp: positive diagonal stiffness [1/s^2], ``(n,)`` or scalar.
        Kd: positive diagonal damping [1/s].

    Raises:
        InvalidGainError: a gain that is not positive diagonal.
    """

    name = "computed-torque"

    def __init__(self, nominal: Dynamics, *, Kp: ArrayLike = 100.0, Kd: ArrayLike = 20.0) -> None:
        super().__init__(nominal)
        self.Kp = positive_diagonal("Kp", Kp, self.n)
        self.Kd = positive_diagonal("Kd", Kd, self.n)
        self._record(Kp=self.Kp, Kd=self.Kd)

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The computed torque. See :class:`~fixedtime_robot.controllers.base.Controller`."""
        e, e_dot = self.errors(q, v, ref)
        self.s = e_dot + self.Kp / self.Kd * e
        return self.nominal.inverse_dynamics(q, v, ref.a - self.Kd * e_dot - self.Kp * e)
