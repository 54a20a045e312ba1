r"""Nonsingular terminal sliding mode of Feng, Yu and Man (Automatica 2002), the paper's [17].

.. math::

    s &= e + \lambda\operatorname{Sig}^{m/n}(\dot e)                          && (66)\\
    \tau &= M_0(q)\ddot q_d + C_0\dot q + g_0 + u_0 + u_1                     && (67)\\
    u_0 &= -\tfrac{n}{\lambda m} M_0(q) \operatorname{Sig}^{2 - m/n}(\dot e)  && (68)\\
    u_1 &= -\big(b_0 + b_1\|q\| + b_2\|\dot q\|^2 + k_1/\|M_0^{-1}(q)\|\big) s/\|s\|  && (69)

with odd integers :math:`m > n > 0`, :math:`1 < m/n < 2`, the nominal inertia matrix
:math:`M_0(q)` and the surface coefficient :math:`\lambda > 0` (1 in the paper's print; Feng,
Yu and Man's :math:`1/\beta`). The continuous form replaces :math:`s/\|s\|` by
:math:`s/(\|s\| + \varphi)`.
At :math:`\dot e = 0` the law is regular (:math:`2 - m/n > 0`), and at :math:`s = 0`
the switching direction is taken as 0.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import InvalidGainError
from ..jit import kernel, prange
from ..model.dynamics import Dynamics
from ..validation import in_range
from .base import Array
from .functions import sig_scalar
from .smc import NominalInertiaSMC

__all__ = ["TSMC", "tsmc_surface_row", "tsmc_surface_rows"]


@kernel
def tsmc_surface_row(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                     s_out: Array, a_out: Array) -> None:
    r"""One arm: :math:`s = e + \lambda\operatorname{Sig}^{m/n}(\dot e)` (66) and
    :math:`a = \ddot q_d - \frac{n}{\lambda m} \operatorname{Sig}^{2-m/n}(\dot e)` (67)-(68), so
    that :math:`\tau_0 + u_0 = M_0\,a + C_0\dot q + g_0` is one RNEA.
    ``G = [gamma, lam]`` ``(2, n)``."""
    for i in range(q.shape[0]):
        gamma, lam = G[0, i], G[1, i]
        e_dot = v[i] - rv[i]
        s_out[i] = q[i] - rq[i] + lam * sig_scalar(e_dot, gamma)
        a_out[i] = ra[i] - sig_scalar(e_dot, 2.0 - gamma) / (lam * gamma)


@kernel
def tsmc_surface_rows(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                      s_out: Array, a_out: Array) -> None:
    """:func:`tsmc_surface_row` on each row of ``(B, n)`` arrays."""
    for b in prange(q.shape[0]):
        tsmc_surface_row(q[b], v[b], rq[b], rv[b], ra[b], G, s_out[b], a_out[b])


class TSMC(NominalInertiaSMC):
    r"""Nonsingular TSMC (66)-(69).

    Args:
        nominal: nominal model, gives :math:`M_0(q)`, :math:`C_0`, :math:`g_0`.
        m: odd numerator of the exponent, > n.
        n: odd denominator, with 1 < m/n < 2.
        lam: surface coefficient :math:`\lambda > 0` of :math:`s = e + \lambda
            \operatorname{Sig}^{m/n}(\dot e)` (Feng's :math:`1/\beta`; 1 in the paper)
            [rad^(1-m/n) s^(m/n)]. On the surface the sliding phase from :math:`|e| = E` takes
            :math:`\lambda^{n/m}E^{1-n/m}/(1 - n/m)`.
        k1: reaching gain > 0.
        b0: bound constant [N m] >= 0.
        b1: bound on the ||q|| part >= 0.
        b2: bound on the ||q_dot||^2 part >= 0.
        phi: boundary layer: None (discontinuous), a width > 0, or ``"auto"`` (sampling-aware,
            as the Fixed TSMC's; see ``NominalInertiaSMC``).
        dt: control period [s]; needed for ``phi="auto"``.
        kappa: target :math:`dt\,(u/\varphi)\,m` of the auto layer, in (0, 2).
        phi_min: floor of the auto layer, > 0.
        lam_inv: a bound of :math:`\lambda_{\max}(M^{-1}(q))` [1/(kg m^2)] (auto layer).
        edot_max: velocity error [rad/s] up to which the layer bounds
            :math:`\partial s/\partial\dot e`, > 0.
        scaled: the arm-scaled switching term :math:`-u_a M_0(q) s/(|s| + \varphi)`
            (element-wise, ``NominalInertiaSMC``) instead of (69).
        mu2: a bound of :math:`\lambda_{\max}(M^{-1}M_0)` (auto layer of the scaled form).

    Raises:
        InvalidGainError: m, n not odd positive integers with 1 < m/n < 2, or a gain out of
            range.
    """

    name = "tsmc"
    surface_row, surface_rows = tsmc_surface_row, tsmc_surface_rows

    def __init__(self, nominal: Dynamics, *, m: int = 5, n: int = 3, lam: float = 1.0,
                 k1: float = 4.0,
                 b0: float = 12.0, b1: float = 2.2, b2: float = 2.8,
                 phi: float | str | None = None, dt: float | None = None, kappa: float = 0.9,
                 phi_min: float = 1e-3, lam_inv: float | None = None,
                 edot_max: float = 1.0, scaled: bool = False,
                 mu2: float | None = None) -> None:
        super().__init__(nominal, k1=k1, b0=b0, b1=b1, b2=b2, phi=phi, dt=dt, kappa=kappa,
                         phi_min=phi_min, lam_inv=lam_inv, edot_max=edot_max, scaled=scaled,
                         mu2=mu2)
        if not all(float(x).is_integer() and int(x) > 0 and int(x) % 2 == 1 for x in (m, n)):
            raise InvalidGainError(f"m and n must be positive odd integers, got m={m}, n={n}")
        self.m, self.n_exp = int(m), int(n)
        self.gamma = self.m / self.n_exp
        if not 1.0 < self.gamma < 2.0:
            raise InvalidGainError(f"m/n must be in (1, 2), got {m}/{n} = {self.gamma:.4g}")
        self.lam = in_range("lam", lam, 0.0, np.inf)
        self._record(m=self.m, n=self.n_exp, **({} if self.lam == 1.0 else {"lam": self.lam}),
                     k1=self.k1, b0=self.b0, b1=self.b1, b2=self.b2, **self._layer_params())

    def _gains(self) -> Array:
        return np.stack([np.full(self.n, self.gamma), np.full(self.n, self.lam)])

    def edot_exponent(self) -> float:
        r""":math:`\gamma = m/n` of (66)."""
        return self.gamma

    def edot_coefficient(self) -> float:
        r""":math:`\lambda` of (66)."""
        return self.lam

