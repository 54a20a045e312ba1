r"""Computed torque with integral action: the usual fix for a constant gravity mismatch.

.. math::

    \tau &= \hat M(q)\,(\ddot q_d - K_d\dot e - K_p e - K_i z) + \hat C(q,\dot q)\dot q
            + \hat g(q), \qquad \dot z_j = \begin{cases} e_j & |e_j| \le e_{\mathrm{on}} \\
            0 & \text{else}\end{cases}, \quad |z_j| \le z_{\max}

With the exact model the error obeys :math:`\dddot z + K_d\ddot z + K_p\dot z + K_i z = 0`.
:meth:`ComputedTorqueIntegral.from_bounds` places the three poles at :math:`-\omega`
(critically damped): :math:`K_d = 3\omega`, :math:`K_p = 3\omega^2`, :math:`K_i = \omega^3`,
at the highest bandwidth the hold and the torque limits allow (its docstring: 30 rad/s at
1 ms). A
constant torque error :math:`\Delta` leaves :math:`e = 0` and :math:`z = \hat M^{-1}\Delta/K_i`
at rest, so the clamp :math:`z_{\max}` must exceed that. The integrator runs only near the
reference (conditional integration, :math:`|e_j| \le e_{\mathrm{on}}`), so a large initial
error, during which the torque saturates, does not wind it up; it
advances by the time between calls (forward Euler), and :meth:`reset` clears it.
The recorded :math:`s` is :math:`\dot e + K_d^{-1}K_p e`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..dynamics import Dynamics
from ..trajectories import Reference
from . import register_controller
from .base import Array, Controller, in_range, positive_diagonal

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ["ComputedTorqueIntegral"]


@register_controller
class ComputedTorqueIntegral(Controller):
    """Computed torque with integral action (module docstring).

    Args:
        nominal: nominal model.
        Kp: positive diagonal stiffness [1/s^2], ``(n,)`` or scalar (every command builds
            the law with ``from_bounds``, which places Kp, Kd, Ki unless given).
        Kd: positive diagonal damping [1/s].
        Ki: positive diagonal integral gain [1/s^3].
        z_max: clamp of each integral state, > 0 [rad s].
        e_on: the integrator runs on the joints whose error is within e_on, > 0 [rad].

    Raises:
        InvalidGainError: a gain that is not positive.
    """

    name = "computed-torque-integral"

    def __init__(self, nominal: Dynamics, *, Kp: ArrayLike = 1200.0, Kd: ArrayLike = 60.0,
                 Ki: ArrayLike = 8000.0, z_max: float = 0.05, e_on: float = 0.05) -> None:
        super().__init__(nominal)
        self.Kp = positive_diagonal("Kp", Kp, self.n)
        self.Kd = positive_diagonal("Kd", Kd, self.n)
        self.Ki = positive_diagonal("Ki", Ki, self.n)
        self.z_max = in_range("z_max", z_max, 0.0, np.inf)
        self.e_on = in_range("e_on", e_on, 0.0, np.inf)
        self._record(Kp=self.Kp, Kd=self.Kd, Ki=self.Ki, z_max=self.z_max, e_on=self.e_on)
        self.reset()

    @classmethod
    def from_bounds(cls, nominal: Dynamics, bounds: Bounds, *, dt: float | None = None,
                    kappa_omega: float = 0.03, **gains: Any) -> ComputedTorqueIntegral:
        r"""Three poles at :math:`-\omega`: :math:`K_p = 3\omega^2`, :math:`K_d = 3\omega`,
        :math:`K_i = \omega^3`, with

        .. math:: \omega = \min(\omega_{\mathrm{hold}},\ \kappa_\omega/dt)

        :math:`\omega_{\mathrm{hold}}` keeps the held loop :math:`\ddot e = -\mu(K_pe +
        K_d\dot e + K_iz)` inside spectral radius 0.95 for :math:`\mu \in [\mu_1, 2\mu_2]`
        (about 260 rad/s at 1 ms,
        :func:`~fixedtime_robot.controllers._bandwidth.hold_bandwidth`). The torque limits at
        the start offset bind first (as for
        :meth:`~fixedtime_robot.controllers.computed_torque.ComputedTorque.from_bounds`): with
        :math:`\kappa_\omega = 0.03` (30 rad/s at 1 ms) every bundled arm without rotor
        inertia stays stable and reaches RMS after 2 s of 1e-4-9e-4 rad on the generic
        scenario (measured: Panda 2.6e-4, xarm7 7.0e-4, so100 8.8e-4); 0.02 left xarm7 at
        2.3e-3 and 0.04 diverged on Panda.

        Args:
            nominal: the nominal model.
            bounds: the model bounds (their :math:`\mu_1, \mu_2` when estimated).
            dt: control period [s]; default 1 ms.
            kappa_omega: :math:`\omega\,dt` cap, in (0, 1).
            **gains: explicit Kp, Kd, Ki, z_max override the placed ones.

        Returns:
            The controller.
        """
        from .computed_torque import bandwidth  # noqa: PLC0415

        omega = bandwidth(nominal, bounds, dt, kappa_omega, [1, 3, 3])
        params: dict[str, Any] = {"Kp": 3 * omega ** 2, "Kd": 3 * omega, "Ki": omega ** 3}
        params.update(gains)
        return cls(nominal, **params)

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The torque of the module docstring. See :class:`Controller` for arguments."""
        e, e_dot = self.errors(q, v, ref)
        if self._z is None or self._z.shape != e.shape:
            self._z = np.zeros_like(e)
        elif self._t is not None and t > self._t:
            active = np.abs(self._e) <= self.e_on
            self._z = np.clip(self._z + (t - self._t) * np.where(active, self._e, 0.0),
                              -self.z_max, self.z_max)
        self._t, self._e = float(t), e.copy()
        self.s = e_dot + self.Kp / self.Kd * e
        a = ref.a - self.Kd * e_dot - self.Kp * e - self.Ki * self._z
        return self.nominal.inverse_dynamics(q, v, a)

    def reset(self) -> None:
        super().reset()
        self._z: Array | None = None
        self._t: float | None = None
        self._e: Array | None = None
