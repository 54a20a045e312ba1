r"""Nonsingular fast terminal sliding mode, the paper's [20], (70)-(71).

.. math::

    s &= e + \operatorname{Sig}^{\Gamma_1}(e) + \lambda\operatorname{Sig}^{\Gamma_2}(\dot e)
                                                                                    && (71)\\
    \tau &= M_0(q)\ddot q_d + C_0\dot q + g_0 + u_0 + u_1\\
    u_0 &= -M_0(q)\big[k_2 s + \Gamma_2^{-1}
            (I + \Gamma_1 \operatorname{diag}(|e_i|^{\Gamma_{1,i}-1}))/\lambda
            \operatorname{Sig}^{2-\Gamma_2}(\dot e)\big]                           && (70)

and :math:`u_1` as (69) with this :math:`s`. :math:`\Gamma_1 > \Gamma_2`, :math:`1 < \Gamma_2 < 2`
(diagonal). At :math:`\dot e = 0` the law is regular (:math:`2 - \Gamma_2 > 0`); at
:math:`s = 0` the switching direction is 0.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import InvalidGainError
from ..jit import kernel, prange
from ..model.dynamics import Dynamics
from ..validation import in_range, positive_diagonal
from .base import Array
from .functions import h_beta_scalar, sig_scalar
from .smc import NominalInertiaSMC

__all__ = ["FTSMC", "ftsmc_surface_row", "ftsmc_surface_rows"]


@kernel
def ftsmc_surface_row(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                      s_out: Array, a_out: Array) -> None:
    r"""One arm: s of (71) and :math:`a = \ddot q_d - u_0\text{'s bracket}` of (70), so that
    :math:`M_0\ddot q_d + C_0\dot q + g_0 + u_0` is one RNEA.
    ``G = [Gamma1, Gamma2, k2, lam]``."""
    for i in range(q.shape[0]):
        G1, G2, k2, lam = G[0, i], G[1, i], G[2, i], G[3, i]
        e = q[i] - rq[i]
        e_dot = v[i] - rv[i]
        s = e + sig_scalar(e, G1) + lam * sig_scalar(e_dot, G2)  # (71)
        s_out[i] = s
        a_out[i] = ra[i] - (k2 * s + (1.0 + G1 * h_beta_scalar(e, G1))
                            * sig_scalar(e_dot, 2.0 - G2) / (lam * G2))  # (70)


@kernel
def ftsmc_surface_rows(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                       s_out: Array, a_out: Array) -> None:
    """:func:`ftsmc_surface_row` on each row of ``(B, n)`` arrays."""
    for b in prange(q.shape[0]):
        ftsmc_surface_row(q[b], v[b], rq[b], rv[b], ra[b], G, s_out[b], a_out[b])


class FTSMC(NominalInertiaSMC):
    r"""Nonsingular fast TSMC (70)-(71).

    Args:
        nominal: nominal model.
        Gamma1: exponents on e, diagonal ``(n,)`` or scalar, each > Gamma2.
        Gamma2: exponents on e_dot, each in (1, 2).
        lam: coefficient :math:`\lambda > 0` of :math:`\operatorname{Sig}^{\Gamma_2}(\dot e)`
            in s (1 in the paper) [rad^(1-Gamma2) s^Gamma2].
        k1: reaching gain > 0 of (69).
        k2: linear gain > 0 on s in (70).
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
        InvalidGainError: exponents out of range, or a gain out of range.
    """

    name = "ftsmc"
    surface_row, surface_rows = ftsmc_surface_row, ftsmc_surface_rows

    def __init__(self, nominal: Dynamics, *, Gamma1: ArrayLike = 2.0,
                 Gamma2: ArrayLike = 5.0 / 3.0, lam: float = 1.0, k1: float = 1.0,
                 k2: float = 2.0,
                 b0: float = 12.0, b1: float = 2.2, b2: float = 2.8,
                 phi: float | str | None = None, dt: float | None = None, kappa: float = 0.9,
                 phi_min: float = 1e-3, lam_inv: float | None = None,
                 edot_max: float = 1.0, scaled: bool = False,
                 mu2: float | None = None) -> None:
        super().__init__(nominal, k1=k1, b0=b0, b1=b1, b2=b2, phi=phi, dt=dt, kappa=kappa,
                         phi_min=phi_min, lam_inv=lam_inv, edot_max=edot_max, scaled=scaled,
                         mu2=mu2)
        self.Gamma1 = positive_diagonal("Gamma1", Gamma1, self.n)
        self.Gamma2 = positive_diagonal("Gamma2", Gamma2, self.n)
        if np.any(self.Gamma2 <= 1.0) or np.any(self.Gamma2 >= 2.0):
            raise InvalidGainError(f"Gamma2 must be in (1, 2), got {self.Gamma2.tolist()}")
        if np.any(self.Gamma1 <= self.Gamma2):
            raise InvalidGainError(
                f"Gamma1 must exceed Gamma2 entry-wise, got Gamma1 = {self.Gamma1.tolist()}, "
                f"Gamma2 = {self.Gamma2.tolist()}"
            )
        self.k2 = in_range("k2", k2, 0.0, np.inf)
        self.lam = in_range("lam", lam, 0.0, np.inf)
        self._record(Gamma1=self.Gamma1, Gamma2=self.Gamma2,
                     **({} if self.lam == 1.0 else {"lam": self.lam}), k1=self.k1, k2=self.k2,
                     b0=self.b0, b1=self.b1, b2=self.b2, **self._layer_params())

    def _gains(self) -> Array:
        return np.stack([self.Gamma1, self.Gamma2, np.full(self.n, self.k2),
                         np.full(self.n, self.lam)])

    def edot_exponent(self) -> float:
        r""":math:`\max_i\Gamma_{2,i}` of (71) (:math:`\partial s_i/\partial\dot e_i =
        \Gamma_{2,i}|\dot e_i|^{\Gamma_{2,i}-1}`)."""
        return float(np.max(self.Gamma2))

    def edot_coefficient(self) -> float:
        r""":math:`\lambda` of (71)."""
        return self.lam

