r"""The TSMC and FTSMC surfaces on the metric form's chassis: ``tsmc-metric``, ``ftsmc-metric``.

Ours, not the paper's (issue 31; ``docs/passivity_form.md``, "the siblings"). The paper's
baselines (66)-(71) know the inertia only through :math:`M_0`; these two laws are the default
law :class:`~.fixed_tsmc_metric.FixedTSMCMetric` with its sliding surface replaced, and nothing
else: the nominal :math:`\hat M(q), \hat C, \hat g` feedforward, the :math:`\hat M`-metric
reaching and switching terms, the allocation :math:`\Pi` under the torque and rate box, the
auto layer, the friction offset and the velocity filter are the chassis's, by inheritance.
Only the surface hook (phase 1 and :meth:`~.fixed_tsmc_metric.FixedTSMCMetric.surface_slope`)
is overridden. With :math:`e = q - q_d`:

.. math::

    \text{TSMC (66), (68):}\quad s &= e + \lambda\operatorname{Sig}^{\gamma}(\dot e), \quad
        \gamma = m/n \in (1, 2), \qquad
        a = \ddot q_d - \tfrac{1}{\lambda\gamma}\operatorname{Sig}^{2-\gamma}(\dot e) \\
    \text{FTSMC (71), (70):}\quad s &= e + \operatorname{Sig}^{\Gamma_1}(e)
        + \lambda\operatorname{Sig}^{\Gamma_2}(\dot e), \qquad
        a = \ddot q_d - \tfrac{1}{\lambda}\Gamma_2^{-1}(I + \Gamma_1
        \operatorname{diag}|e_i|^{\Gamma_{1,i}-1})\operatorname{Sig}^{2-\Gamma_2}(\dot e)

and the chassis's torque with :math:`\dot q_r = \dot q`, :math:`\ddot q_r = a`:

.. math::

    \tau = \Pi\big(\hat M a + \hat C(q,\dot q)\dot q + \hat g - \gamma(s)\,\hat M s\big), \quad
    u = k + \min(\beta_M\|a\|, \varepsilon_M\|a\|_{\hat M}) + \beta_C\|\dot q\|^2
        + \beta_g + \beta_d

(:math:`\gamma(s)` as the default law's). With :math:`\dot s = P(\ddot e - (a - \ddot q_d))`,
:math:`P = \partial s/\partial\dot e = \lambda\gamma\operatorname{diag}|\dot e_i|^{\gamma-1}`
(or :math:`\Gamma_{2,i}`): with the exact model and no limit, :math:`\ddot q = a - \gamma(s)s`,
so :math:`\dot s = -\gamma(s)Ps` and :math:`\tfrac{d}{dt}\tfrac12\|s\|^2 = -\gamma(s)
s^\top Ps \le 0`; on :math:`s = 0` the error follows the surface's ODE,
:math:`\dot e = -\operatorname{Sig}^{1/\gamma}(e/\lambda)` (TSMC). The reaching law is the
chassis's (:math:`\kappa_0` power rate plus switching), not (69)/(70)'s, so that a comparison
differs by the surface only; a gain :math:`\kappa_0` here is in :math:`\mathrm{rad^{1-r}s^{-2}}`
(s is in rad). The hold figures scale by :math:`\bar P = \sup\|P\|` over
:math:`|\dot e_i| \le \dot e_{\max}` (:meth:`surface_slope`).

**No Theorem 1.** :math:`P` vanishes at :math:`\dot e = 0`, so no fixed-time bound of the
reaching phase follows as for the surface (20): these laws have no ``convergence_time``
(``hasattr`` is False), and ``design`` states their ``T_verified`` only
(:mod:`~fixedtime_robot.design.siblings`).
"""

from __future__ import annotations

import math
from typing import Any, NoReturn

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import InvalidGainError
from ..jit import kernel, prange
from ..model.dynamics import Dynamics
from ..validation import in_range, positive_diagonal
from .base import Array
from .fixed_tsmc_metric import FixedTSMCMetric
from .functions import h_beta_scalar, sig_scalar

__all__ = ["TSMCMetric", "FTSMCMetric", "tsmc_metric_phase1", "ftsmc_metric_phase1"]

SQRT5 = math.sqrt(5.0)


@kernel
def tsmc_metric_phase1(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                       S: Array, s_out: Array, qr_dot: Array, qr_ddot: Array, x1: Array,
                       x2: Array) -> None:
    r"""TSMC's phase 1 on one arm: :math:`s = e + \lambda\operatorname{Sig}^\gamma(\dot e)`
    (66), :math:`\dot q_r = \dot q`, :math:`\ddot q_r = \ddot q_d -
    \operatorname{Sig}^{2-\gamma}(\dot e)/(\lambda\gamma)` (68), and the RNEA velocities
    :math:`x_1 = 2\dot q/\sqrt5`, :math:`x_2 = 0` (so that phase 2 forms
    :math:`\hat C(q,\dot q)\dot q + \hat g`). ``G = [gamma, lam]`` ``(2, n)``; ``S`` unread."""
    for i in range(q.shape[0]):
        gamma, lam = G[0, i], G[1, i]
        e_dot = v[i] - rv[i]
        s_out[i] = q[i] - rq[i] + lam * sig_scalar(e_dot, gamma)
        qr_dot[i] = v[i]
        qr_ddot[i] = ra[i] - sig_scalar(e_dot, 2.0 - gamma) / (lam * gamma)
        x1[i] = 2.0 * v[i] / SQRT5
        x2[i] = 0.0


@kernel
def ftsmc_metric_phase1(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                        S: Array, s_out: Array, qr_dot: Array, qr_ddot: Array, x1: Array,
                        x2: Array) -> None:
    r"""FTSMC's phase 1 on one arm: s of (71), :math:`\dot q_r = \dot q`, :math:`\ddot q_r =
    \ddot q_d - (1 + \Gamma_1|e|^{\Gamma_1-1})\operatorname{Sig}^{2-\Gamma_2}(\dot e)/
    (\lambda\Gamma_2)` ((70) without its reaching term), and the RNEA velocities as
    :func:`tsmc_metric_phase1`. ``G = [Gamma1, Gamma2, lam]`` ``(3, n)``; ``S`` unread."""
    for i in range(q.shape[0]):
        G1, G2, lam = G[0, i], G[1, i], G[2, i]
        e = q[i] - rq[i]
        e_dot = v[i] - rv[i]
        s_out[i] = e + sig_scalar(e, G1) + lam * sig_scalar(e_dot, G2)
        qr_dot[i] = v[i]
        qr_ddot[i] = ra[i] - ((1.0 + G1 * h_beta_scalar(e, G1))
                              * sig_scalar(e_dot, 2.0 - G2) / (lam * G2))
        x1[i] = 2.0 * v[i] / SQRT5
        x2[i] = 0.0


@kernel
def tsmc_metric_phase1_rows(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                            S: Array, s_out: Array, qr_dot: Array, qr_ddot: Array, x1: Array,
                            x2: Array) -> None:
    """:func:`tsmc_metric_phase1` on each row of ``(B, n)`` arrays."""
    for b in prange(q.shape[0]):
        tsmc_metric_phase1(q[b], v[b], rq[b], rv[b], ra[b], G, S, s_out[b], qr_dot[b],
                           qr_ddot[b], x1[b], x2[b])


@kernel
def ftsmc_metric_phase1_rows(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                             S: Array, s_out: Array, qr_dot: Array, qr_ddot: Array, x1: Array,
                             x2: Array) -> None:
    """:func:`ftsmc_metric_phase1` on each row of ``(B, n)`` arrays."""
    for b in prange(q.shape[0]):
        ftsmc_metric_phase1(q[b], v[b], rq[b], rv[b], ra[b], G, S, s_out[b], qr_dot[b],
                            qr_ddot[b], x1[b], x2[b])


class _TerminalMetric(FixedTSMCMetric):
    """The chassis's keywords for a sibling (module docstring): the surface's gains are set
    by the subclass before this runs (:meth:`surface_slope` needs them), and the surface
    (20)'s gains of the chassis are dropped."""

    def _chassis(self, nominal: Dynamics, own: dict[str, Any], *, kappa0: float, r: float,
                 k: float, delta: float, torque_rate: Any, **chassis: Any) -> None:
        """Build the chassis and record this law's gains.

        Args:
            nominal: the nominal model.
            own: the surface's gains as recorded (JSON-ready).
            kappa0, r, k, delta, torque_rate: the chassis's gains (the subclass's Args).
            **chassis: the bounds and the layer's keywords, passed on.
        """
        super().__init__(nominal, kappa0=kappa0, r=r, k=k, delta=delta,
                         torque_rate=torque_rate, **chassis)
        # this law has no surface (20): its K1, K2, alpha, beta must not be read for it
        # (the sensing layer, Theorem 1)
        del self.K1, self.K2, self.alpha, self.beta
        self._G = np.ascontiguousarray(self._surface_gains())
        p = self._params
        self._record(**own, kappa0=self.kappa0, r=self.r, k=self.k, delta=self.delta,
                     edot_max=self.edot_max,
                     **{key: p[key] for key in ("beta_M", "beta_C", "beta_g", "beta_d", "mu1",
                                                "mu2", "M_d", "nu", "phi", "dt", "kappa",
                                                "phi_min", "m_ref", "kappa_r")},
                     **({} if torque_rate is None else {"torque_rate": p["torque_rate"]}))

    def _surface_gains(self) -> Array:
        """The ``G`` argument of phase 1 ``(rows, n)``."""
        raise NotImplementedError

    @property
    def convergence_time(self) -> NoReturn:
        """No Theorem 1 for this surface (module docstring): AttributeError, so that
        ``hasattr(law, "convergence_time")`` is False."""
        raise AttributeError(f"{self.name} has no Theorem 1: its time is T_verified, from "
                             "`design`'s verification")


class TSMCMetric(_TerminalMetric):
    r"""The nonsingular TSMC surface (66) on the metric form's chassis (module docstring).

    The bounds ``beta_M, beta_C, beta_g, beta_d, mu1, mu2, M_d, nu`` are the chassis's
    (:class:`~.fixed_tsmc_passivity.FixedTSMCPassivity`).

    Args:
        nominal: nominal model: :math:`\hat M`, :math:`\hat C`, :math:`\hat g`.
        m: odd numerator of :math:`\gamma = m/n`, > n.
        n: odd denominator, with 1 < m/n < 2.
        lam: surface coefficient :math:`\lambda > 0` of :math:`s = e + \lambda
            \operatorname{Sig}^{\gamma}(\dot e)` [rad^(1-m/n) s^(m/n)]; on the surface the
            sliding phase from :math:`|e| = E` takes :math:`\lambda^{1/\gamma}
            E^{1-1/\gamma}/(1 - 1/\gamma)`.
        edot_max: the velocity error [rad/s] up to which :meth:`surface_slope` bounds
            ds/d(e_dot), > 0 (the auto layer and the cap scale by that bound).
        kappa0: reaching-rate gain :math:`\kappa_0 > 0` [rad^(1-r) s^-2] (s in rad).
        r: exponent :math:`r > 1` of the reaching rate.
        k: reaching gain :math:`k > 0`, in the :math:`\hat M^{-1}` norm of a torque
            [N m (kg m^2)^(-1/2)].
        delta: the band [rad] the law is judged by (the default law's), in (0, 1].
        phi: boundary layer: ``None``, a width > 0 in the units of the M_hat norm of s
            [rad (kg m^2)^(1/2)], or ``"auto"``.
        dt: control period [s]; needed for ``phi="auto"``.
        kappa: target dt (u/phi) mu2 P_bar of the auto layer, in (0, 2) [-].
        phi_min: floor of the auto layer, > 0 [rad (kg m^2)^(1/2)].
        m_ref: the inertia [kg m^2] normalising :math:`\|s\|_{\hat M}`, > 0; default M_d.
        kappa_r: the cap's hold figure, in (0, 2 - kappa).
        torque_rate: the robot's torque-rate limit [N m/s] (None: no rate box).

    Raises:
        InvalidGainError: m, n not odd with 1 < m/n < 2, or a gain out of range.
        InvalidBoundError: see the chassis.
    """

    name = "tsmc-metric"
    surface_row, surface_rows = tsmc_metric_phase1, tsmc_metric_phase1_rows

    def __init__(self, nominal: Dynamics, *, m: int = 5, n: int = 3, lam: float = 1.0,
                 edot_max: float = 1.0, kappa0: float = 10.0, r: float = 1.5, k: float = 1.0,
                 delta: float = 0.005, beta_M: float, beta_C: float, beta_g: float,
                 beta_d: float = 0.0, mu1: float, mu2: float, M_d: float,
                 nu: float | None = None, phi: float | str | None = None,
                 dt: float | None = None, kappa: float = 0.9, phi_min: float = 1e-3,
                 m_ref: float | None = None, kappa_r: float = 1.0,
                 torque_rate: Any = None) -> None:
        if not all(float(x).is_integer() and int(x) > 0 and int(x) % 2 == 1 for x in (m, n)):
            raise InvalidGainError(f"m and n must be positive odd integers, got m={m}, n={n}")
        self.m, self.n_exp = int(m), int(n)
        self.gamma = self.m / self.n_exp
        if not 1.0 < self.gamma < 2.0:
            raise InvalidGainError(f"m/n must be in (1, 2), got {m}/{n} = {self.gamma:.4g}")
        self.lam = in_range("lam", lam, 0.0, np.inf)
        self.edot_max = in_range("edot_max", edot_max, 0.0, np.inf)
        self._chassis(nominal, {"m": self.m, "n": self.n_exp, "lam": self.lam}, kappa0=kappa0,
                      r=r, k=k, delta=delta, torque_rate=torque_rate,
                      beta_M=beta_M, beta_C=beta_C, beta_g=beta_g, beta_d=beta_d, mu1=mu1,
                      mu2=mu2, M_d=M_d, nu=nu, phi=phi, dt=dt, kappa=kappa, phi_min=phi_min,
                      m_ref=m_ref, kappa_r=kappa_r)

    def surface_slope(self) -> float:
        r""":math:`\bar P = \lambda\gamma\dot e_{\max}^{\gamma-1}` [s]."""
        return self.lam * self.gamma * self.edot_max ** (self.gamma - 1.0)

    def _surface_gains(self) -> Array:
        return np.stack([np.full(self.n, self.gamma), np.full(self.n, self.lam)])


class FTSMCMetric(_TerminalMetric):
    r"""The nonsingular fast TSMC surface (71) on the metric form's chassis (module docstring).

    The bounds ``beta_M, beta_C, beta_g, beta_d, mu1, mu2, M_d, nu`` are the chassis's
    (:class:`~.fixed_tsmc_passivity.FixedTSMCPassivity`).

    Args:
        nominal: nominal model.
        Gamma1: exponents on e, diagonal ``(n,)`` or scalar, each > Gamma2.
        Gamma2: exponents on :math:`\dot e`, each in (1, 2).
        lam: coefficient :math:`\lambda > 0` of :math:`\operatorname{Sig}^{\Gamma_2}(\dot e)`
            [rad^(1-Gamma2) s^Gamma2].
        edot_max: the velocity error [rad/s] up to which :meth:`surface_slope` bounds
            ds/d(e_dot), > 0 (the auto layer and the cap scale by that bound).
        kappa0: reaching-rate gain :math:`\kappa_0 > 0` [rad^(1-r) s^-2] (s in rad).
        r: exponent :math:`r > 1` of the reaching rate.
        k: reaching gain :math:`k > 0`, in the :math:`\hat M^{-1}` norm of a torque
            [N m (kg m^2)^(-1/2)].
        delta: the band [rad] the law is judged by (the default law's), in (0, 1].
        phi: boundary layer: ``None``, a width > 0 in the units of the M_hat norm of s
            [rad (kg m^2)^(1/2)], or ``"auto"``.
        dt: control period [s]; needed for ``phi="auto"``.
        kappa: target dt (u/phi) mu2 P_bar of the auto layer, in (0, 2) [-].
        phi_min: floor of the auto layer, > 0 [rad (kg m^2)^(1/2)].
        m_ref: the inertia [kg m^2] normalising :math:`\|s\|_{\hat M}`, > 0; default M_d.
        kappa_r: the cap's hold figure, in (0, 2 - kappa).
        torque_rate: the robot's torque-rate limit [N m/s] (None: no rate box).

    Raises:
        InvalidGainError: exponents out of range, or a gain out of range.
        InvalidBoundError: see the chassis.
    """

    name = "ftsmc-metric"
    surface_row, surface_rows = ftsmc_metric_phase1, ftsmc_metric_phase1_rows

    def __init__(self, nominal: Dynamics, *, Gamma1: ArrayLike = 2.0,
                 Gamma2: ArrayLike = 5.0 / 3.0, lam: float = 1.0, edot_max: float = 1.0,
                 kappa0: float = 10.0, r: float = 1.5, k: float = 1.0, delta: float = 0.005,
                 beta_M: float, beta_C: float, beta_g: float, beta_d: float = 0.0,
                 mu1: float, mu2: float, M_d: float, nu: float | None = None,
                 phi: float | str | None = None, dt: float | None = None, kappa: float = 0.9,
                 phi_min: float = 1e-3, m_ref: float | None = None, kappa_r: float = 1.0,
                 torque_rate: Any = None) -> None:
        n = nominal.n
        self.Gamma1 = positive_diagonal("Gamma1", Gamma1, n)
        self.Gamma2 = positive_diagonal("Gamma2", Gamma2, n)
        if np.any(self.Gamma2 <= 1.0) or np.any(self.Gamma2 >= 2.0):
            raise InvalidGainError(f"Gamma2 must be in (1, 2), got {self.Gamma2.tolist()}")
        if np.any(self.Gamma1 <= self.Gamma2):
            raise InvalidGainError(
                f"Gamma1 must exceed Gamma2 entry-wise, got Gamma1 = {self.Gamma1.tolist()}, "
                f"Gamma2 = {self.Gamma2.tolist()}")
        self.lam = in_range("lam", lam, 0.0, np.inf)
        self.edot_max = in_range("edot_max", edot_max, 0.0, np.inf)
        self._chassis(nominal, {"Gamma1": self.Gamma1.tolist(), "Gamma2": self.Gamma2.tolist(),
                                "lam": self.lam}, kappa0=kappa0, r=r, k=k, delta=delta,
                      torque_rate=torque_rate, beta_M=beta_M,
                      beta_C=beta_C, beta_g=beta_g, beta_d=beta_d, mu1=mu1, mu2=mu2, M_d=M_d,
                      nu=nu, phi=phi, dt=dt, kappa=kappa, phi_min=phi_min, m_ref=m_ref,
                      kappa_r=kappa_r)

    def surface_slope(self) -> float:
        r""":math:`\bar P = \max_i\lambda\Gamma_{2,i}\dot e_{\max}^{\Gamma_{2,i}-1}` [s]."""
        return float(np.max(self.lam * self.Gamma2 * self.edot_max ** (self.Gamma2 - 1.0)))

    def _surface_gains(self) -> Array:
        return np.stack([self.Gamma1, self.Gamma2, np.full(self.n, self.lam)])
