r"""Computed torque: nominal inverse dynamics plus PD, the classical reference.

.. math:: \tau = M_0(q)\,(\ddot q_d - K_d\dot e - K_p e) + C_0(q,\dot q)\dot q + g_0(q)

With the exact model the error obeys :math:`\ddot e + K_d\dot e + K_p e = 0`: exponential, not
finite-time, convergence. The recorded :math:`s` is :math:`\dot e + K_d^{-1}K_p e`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..jit import kernel, prange
from ..model.dynamics import Dynamics
from ..trajectories import Reference
from ..validation import positive_diagonal
from ._bandwidth import bandwidth
from .base import Array, Controller

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ['ComputedTorque', 'computed_torque_row', 'computed_torque_rows', 'pd_settling_time']


class ComputedTorque(Controller):
    """Computed-torque control with nominal inverse dynamics.

    Args:
        nominal: nominal model.
        Kp: positive diagonal stiffness [1/s^2], ``(n,)`` or scalar (every command builds
            the law with ``from_bounds``, which places Kp, Kd unless given).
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

    @classmethod
    def from_bounds(cls, nominal: Dynamics, bounds: Bounds, *, dt: float | None = None,
                    kappa_omega: float = 0.03, **gains: Any) -> ComputedTorque:
        r"""Critically damped PD at the highest bandwidth the arm allows:
        :math:`K_p = \omega^2`, :math:`K_d = 2\omega` (the law multiplies them by
        :math:`M_0(q)`, so they are accelerations per rad and per rad/s on every joint).

        .. math:: \omega = \min(\omega_{\mathrm{hold}},\ \kappa_\omega/dt)

        :math:`\omega_{\mathrm{hold}}` keeps the zero-order-hold loop
        :math:`\ddot e = -\mu(K_pe + K_d\dot e)` inside spectral radius 0.95 for every
        :math:`\mu \in [\mu_1, 2\mu_2]` (:math:`\lambda(M^{-1}M_0)` from the bounds, 1
        without them; :func:`~fixedtime_robot.controllers._bandwidth.hold_bandwidth`): about
        390 rad/s at 1 ms. What limits :math:`\omega` first in practice is the torque limit:
        at the 0.1 rad start offset :math:`K_p e_0 M_0` saturates the joints, and a saturated
        start couples them through :math:`M^{-1}`. The feedback stays inside the limits only up
        to 10-15 rad/s (:func:`~fixedtime_robot.controllers._bandwidth.torque_bandwidth` on
        the bundled arms); the loop tolerates a brief saturation up to about 30 rad/s
        (computed torque with integral action at 40 rad/s diverged on Panda, measured), hence
        :math:`\kappa_\omega = 0.03` (30 rad/s at 1 ms). An arm without effort limits gets
        :math:`\omega_{\mathrm{hold}}`. Predicted settling of a start
        offset :math:`e_0` to :math:`\varepsilon`: :math:`(1 + \omega t)e^{-\omega t} \le
        \varepsilon/e_0` (:func:`pd_settling_time`).

        Args:
            nominal: the nominal model.
            bounds: the model bounds (their :math:`\mu_1, \mu_2` when estimated).
            dt: control period [s]; default 1 ms.
            kappa_omega: :math:`\omega\,dt` cap, in (0, 1).
            **gains: explicit Kp, Kd override the placed ones.

        Returns:
            The controller.
        """
        w = bandwidth(nominal, bounds, dt, kappa_omega, [1, 2])
        params: dict[str, Any] = {"Kp": w ** 2, "Kd": 2 * w}
        params.update(gains)
        return cls(nominal, **params)

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The computed torque. See :class:`~fixedtime_robot.controllers.base.Controller`."""
        return self.kernel_torque(t, q, v, ref)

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


def pd_settling_time(omega: float, e0: float, eps: float) -> float:
    r"""The time [s] after which a critically damped :math:`\ddot e + 2\omega\dot e +
    \omega^2 e = 0` from :math:`e(0) = e_0`, :math:`\dot e(0) = 0` stays within ``eps``:
    the root of :math:`(1 + \omega t)e^{-\omega t} = \varepsilon/e_0` (0 if
    :math:`e_0 \le \varepsilon`).

    Args:
        omega: bandwidth [rad/s], > 0.
        e0: initial error [rad].
        eps: tolerance [rad], > 0.

    Returns:
        The time [s].
    """
    r = eps / e0
    if r >= 1.0:
        return 0.0
    x = max(1.0, -np.log(r))  # Newton on f(x) = log(1 + x) - x - log r, x = omega t
    for _ in range(50):
        x -= (np.log1p(x) - x - np.log(r)) / (1.0 / (1.0 + x) - 1.0)
    return float(x / omega)
