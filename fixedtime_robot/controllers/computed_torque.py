r"""Computed torque: nominal inverse dynamics plus PD, the classical reference.

.. math:: \tau = M_0(q)\,(\ddot q_d - K_d\dot e - K_p e) + C_0(q,\dot q)\dot q + g_0(q)

With the exact model the error obeys :math:`\ddot e + K_d\dot e + K_p e = 0`: exponential, not
finite-time, convergence. The recorded :math:`s` is :math:`\dot e + K_d^{-1}K_p e`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..dynamics import Dynamics
from ..jit import kernel, prange
from ..trajectories import Reference
from . import register_controller
from .base import Array, Controller, positive_diagonal

__all__ = ["ComputedTorque", "computed_torque_row", "computed_torque_rows"]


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
        self._G = np.ascontiguousarray(np.stack([self.Kp, self.Kd]))

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The computed torque. See :class:`~fixedtime_robot.controllers.base.Controller`."""
        q, v, rq, rv, ra = self.rows(q, v, ref)
        s, a = np.empty_like(q), np.empty_like(q)
        if q.ndim == 1:
            self.torque_into(t, q, v, rq, rv, ra, a, s)
            return a
        self.torque_rows(t, q, v, rq, rv, ra, a, s, self.nominal._threads(q.shape[0]))
        return a

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        a = np.empty_like(tau_cmd)
        computed_torque_rows.variant(threads)(q, v, rq, rv, ra, self._G, s, a)
        if self.nominal._identity:
            self.nominal.rnea_rows(q, v, a, tau_cmd, threads)
        else:
            tau_cmd[:] = self.nominal.inverse_dynamics(q, v, a)
        self.s = s

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        computed_torque_row(q, v, rq, rv, ra, self._G, s, tau_cmd)
        tau_cmd[:] = self.rnea(q, v, tau_cmd)
        self.s = s


@kernel
def computed_torque_row(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                        s_out: Array, a_out: Array) -> None:
    r"""One arm: :math:`s = \dot e + K_p/K_d\,e` and the commanded acceleration
    :math:`a = \ddot q_d - K_d\dot e - K_p e` (the torque is ``rnea(q, v, a)``).
    ``G = [Kp, Kd]``."""
    Kp, Kd = G[0], G[1]
    for i in range(q.shape[0]):
        e = q[i] - rq[i]
        e_dot = v[i] - rv[i]
        s_out[i] = e_dot + Kp[i] / Kd[i] * e
        a_out[i] = ra[i] - Kd[i] * e_dot - Kp[i] * e


@kernel
def computed_torque_rows(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                         s_out: Array, a_out: Array) -> None:
    """:func:`computed_torque_row` on each row of ``(B, n)`` arrays."""
    for b in prange(q.shape[0]):
        computed_torque_row(q[b], v[b], rq[b], rv[b], ra[b], G, s_out[b], a_out[b])
