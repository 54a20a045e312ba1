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

The law is one kernel (:func:`cti_row`, and :func:`cti_rows` on a batch); the integral state
is one row per arm, kept in the order of the batch's live rows
(:meth:`ComputedTorqueIntegral.keep_rows`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..jit import kernel, prange
from ..model.dynamics import Dynamics
from ..trajectories import Reference
from ..validation import in_range, positive_diagonal
from ._bandwidth import bandwidth
from .base import Array, Controller

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ["ComputedTorqueIntegral", "cti_row", "cti_rows"]


@kernel
def cti_row(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array, P: Array,
            z: Array, e_prev: Array, dt: float, s_out: Array, a_out: Array) -> None:
    r"""One arm: the integrator step, :math:`s` and the commanded acceleration (the torque is
    ``rnea(q, v, a)``), the one implementation of the law (module docstring).

    With ``dt > 0`` (the time since the last call) the integral state advances first by
    forward Euler on the previous error, where it is within :math:`e_{on}`, and is clamped:
    :math:`z \leftarrow \operatorname{clip}(z + dt\,e_{prev}, -z_{max}, z_{max})`. Then
    ``e_prev`` becomes this call's error, :math:`s = \dot e + K_p/K_d\,e` and
    :math:`a = \ddot q_d - K_d\dot e - K_p e - K_i z`.

    Args:
        q, v, rq, rv, ra: the state and the reference ``(n,)``.
        G: ``[Kp, Kd, Ki]`` ``(3, n)``.
        P: ``[z_max, e_on]``.
        z: the integral state ``(n,)`` [rad s], updated in place.
        e_prev: the previous error ``(n,)``, updated in place.
        dt: time since the previous call [s]; <= 0: no integration.
        s_out: out, ``(n,)``.
        a_out: out, the commanded acceleration ``(n,)``.
    """
    z_max, e_on = P[0], P[1]
    for i in range(q.shape[0]):
        if dt > 0.0:
            ep = e_prev[i]
            zi = z[i] + dt * (ep if abs(ep) <= e_on else 0.0)
            z[i] = min(max(zi, -z_max), z_max)
        e = q[i] - rq[i]
        e_dot = v[i] - rv[i]
        e_prev[i] = e
        s_out[i] = e_dot + G[0, i] / G[1, i] * e
        a_out[i] = ra[i] - G[1, i] * e_dot - G[0, i] * e - G[2, i] * z[i]


@kernel
def cti_rows(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array, P: Array,
             z: Array, e_prev: Array, dt: float, s_out: Array, a_out: Array) -> None:
    """:func:`cti_row` on each row of ``(B, n)`` arrays (``z``, ``e_prev`` one row each)."""
    for b in prange(q.shape[0]):
        cti_row(q[b], v[b], rq[b], rv[b], ra[b], G, P, z[b], e_prev[b], dt, s_out[b],
                a_out[b])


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
        self._G = np.ascontiguousarray(np.stack([self.Kp, self.Kd, self.Ki]))
        self._P = np.array([self.z_max, self.e_on])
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
        omega = bandwidth(nominal, bounds, dt, kappa_omega, [1, 3, 3])
        params: dict[str, Any] = {"Kp": 3 * omega ** 2, "Kd": 3 * omega, "Ki": omega ** 3}
        params.update(gains)
        return cls(nominal, **params)

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The torque of the module docstring (:func:`cti_row`). See :class:`Controller` for
        arguments."""
        return self.kernel_torque(t, q, v, ref)

    def _advance(self, t: float, shape: tuple[int, ...]) -> float:
        """The integration step of this call: 0 on the first call (or a new shape, which
        restarts the integrator), else the time since the previous call (if it advanced)."""
        if self._z is None or self._z.shape != shape:
            self._z, self._e, self._t = np.zeros(shape), np.zeros(shape), None
        return self._elapsed(t)

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        dt = self._advance(t, q.shape)
        cti_row(q, v, rq, rv, ra, self._G, self._P, self._z, self._e, dt, s, tau_cmd)
        tau_cmd[:] = self.rnea(q, v, tau_cmd)
        self.s = s

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        dt = self._advance(t, q.shape)
        a = np.empty_like(tau_cmd)
        cti_rows.variant(threads)(q, v, rq, rv, ra, self._G, self._P, self._z, self._e, dt, s,
                                  a)
        if self.nominal._identity:
            self.nominal.rnea_rows(q, v, a, tau_cmd, threads)
        else:
            tau_cmd[:] = self.nominal.inverse_dynamics(q, v, a)
        self.s = s

    def keep_rows(self, rows: NDArray[np.intp]) -> None:
        """Keep the integral state of the batch's rows ``rows`` (the others stopped)."""
        if self._z is not None and self._z.ndim == 2 and self._e is not None:
            self._z, self._e = self._z[rows], self._e[rows]

    def reset(self) -> None:
        super().reset()
        self._z: Array | None = None
        self._t: float | None = None
        self._e: Array | None = None
