r"""The Fixed TSMC in passivity form: the paper's surface (20) with the nominal M̂(q), Ĉ, ĝ.

Ours, not the paper's (SPEC, "the passivity form for real arms"; ``docs/passivity_form.md``).
The paper's law knows the inertia only through a constant :math:`M_0`, so on arms whose
:math:`M^{-1}(q)` spreads over decades its switching gain grows as :math:`1/(1-c)`. This form
keeps the sliding surface (20), the reaching terms and the structure of Theorem 1, and uses the
nominal model's full :math:`\hat M(q)`, :math:`\hat C(q,\dot q)`, :math:`\hat g(q)` in the way of
Slotine and Li. With :math:`s = \dot q - \dot q_r`:

.. math::

    \dot q_r &= \dot q_d - K_1 S_\alpha(e) - K_2 \operatorname{Sig}^\beta(e), \qquad
    \ddot q_r = \ddot q_d - (K_1 F_\alpha(e) + \beta K_2 H_\beta(e))\,\dot e \\
    \tau &= \hat M\ddot q_r + \hat C(q,\dot q)\dot q_r + \hat g - K_0(q)\operatorname{Sig}^r(s)
            - u\,\frac{\hat M s}{\|s\|_{\hat M} (+ \varphi)}, \qquad
            K_0(q) = \kappa_0 \operatorname{diag}\hat M(q) \\
    u &= k + \beta_M\|\ddot q_r\| + \beta_C\|\dot q\|\|\dot q_r\| + \beta_g + \beta_d

with :math:`\|s\|_{\hat M} = \sqrt{s^\top\hat M s}` and :math:`\hat C` the Christoffel
factorization (:math:`\dot{\hat M} - 2\hat C` skew-symmetric). The bounds :math:`\beta_\cdot`,
:math:`\mu_1, \mu_2, M_d, \nu` come from :func:`~fixedtime_robot.bounds.estimate_bounds`
(``laws=("fixed-tsmc-passivity",)``).

Cost of one call: one CRBA (:math:`\hat M`, for :math:`\hat M\ddot q_r`, :math:`\hat M s`,
:math:`\|s\|_{\hat M}` and :math:`K_0`) and two RNEA (:math:`\hat C(q,\dot q)\dot q_r + \hat g`
by polarization, :meth:`~fixedtime_robot.dynamics.Dynamics.coriolis_gravity`).

Sampled-data layer (``phi="auto"``): inside the layer :math:`M\dot s \approx -(u/\varphi)\hat M s`,
so s speeds up by at most :math:`(u/\varphi)\mu_2` with
:math:`\mu_2 \ge \sup_q\lambda_{\max}(M^{-1}\hat M)`; the layer is
:math:`\varphi = \max(\varphi_{\min}, u\,\mu_2\,dt/\kappa)`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..dynamics import Dynamics
from ..exceptions import InvalidBoundError
from ..functions import sig, sliding_surface
from ..theory import ConvergenceTime, passivity_convergence_time
from ..trajectories import Reference
from . import register_controller
from .base import Array, BoundaryLayer, Controller, in_range, positive_diagonal, unit_direction

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ["FixedTSMCPassivity"]


def _norm(x: Array) -> Array:
    return np.sqrt((x * x).sum(-1, keepdims=True))


@register_controller
class FixedTSMCPassivity(Controller):
    r"""Fixed TSMC in passivity form (module docstring), discontinuous or continuous.

    Args:
        nominal: nominal model: :math:`\hat M`, :math:`\hat C`, :math:`\hat g`.
        kappa0: reaching gain :math:`\kappa_0 > 0` of :math:`K_0(q) = \kappa_0\operatorname{diag}
            \hat M(q)` [rad^(1-r) s^(r-2)], an acceleration gain: the same on every joint.
        K1: positive diagonal gain on :math:`S_\alpha(e)`.
        K2: positive diagonal gain on :math:`\operatorname{Sig}^\beta(e)`.
        alpha: exponent :math:`0 < \alpha < 1`.
        beta: exponent :math:`\beta > 1`.
        r: exponent :math:`r > 1`.
        delta: linear-zone width :math:`0 < \delta \le 1` of :math:`s_\alpha`.
        k: reaching gain :math:`k > 0`, in the :math:`\hat M^{-1}` norm of a torque.
        beta_M: :math:`\sup_q\|\hat M^{-1/2}\Delta M\|`, >= 0.
        beta_C: :math:`\sup\|\hat M^{-1/2}\Delta C(q,x)y\|` over unit x, y, >= 0.
        beta_g: :math:`\sup_q\|\hat M^{-1/2}\Delta g\|`, >= 0.
        beta_d: :math:`\sup_q\|\hat M^{-1/2}\|\,d_M`, >= 0.
        mu1: :math:`\inf_q\lambda_{\min}(M^{-1}\hat M)` > 0 (Theorem 1 only).
        mu2: :math:`\sup_q\lambda_{\max}(M^{-1}\hat M)` >= mu1 (the auto layer).
        M_d: :math:`\sup_q\max_i M_{ii}` > 0 (Theorem 1 only).
        nu: :math:`\sup_q\lambda_{\max}(D_M^{-1/2} M D_M^{-1/2})` with
            :math:`D_M = \operatorname{diag}(M)`, in [1, n]; default n (SPEC's constant).
        phi: boundary layer: ``None`` (discontinuous), a width > 0 (in the units of
            :math:`\|s\|_{\hat M}`), or ``"auto"``.
        dt: control period [s]; needed for ``phi="auto"``.
        kappa: target :math:`dt\,(u/\varphi)\,\mu_2` of the auto layer, in (0, 2).
        phi_min: floor of the auto layer, > 0.

    Raises:
        InvalidGainError: a gain out of its range.
        InvalidBoundError: a negative beta, mu1 <= 0, mu2 < mu1, M_d <= 0, nu outside [1, n].
    """

    name = "fixed-tsmc-passivity"

    def __init__(
        self,
        nominal: Dynamics,
        *,
        kappa0: float = 10.0,
        K1: ArrayLike = 10.0,
        K2: ArrayLike = 8.0,
        alpha: float = 0.5,
        beta: float = 1.2,
        r: float = 1.5,
        delta: float = 0.005,
        k: float = 1.0,
        beta_M: float,
        beta_C: float,
        beta_g: float,
        beta_d: float = 0.0,
        mu1: float,
        mu2: float,
        M_d: float,
        nu: float | None = None,
        phi: float | str | None = None,
        dt: float | None = None,
        kappa: float = 0.9,
        phi_min: float = 1e-3,
    ) -> None:
        super().__init__(nominal)
        n = self.n
        self.kappa0 = in_range("kappa0", kappa0, 0.0, np.inf)
        self.K1 = positive_diagonal("K1", K1, n)
        self.K2 = positive_diagonal("K2", K2, n)
        self.alpha = in_range("alpha", alpha, 0.0, 1.0)
        self.beta = in_range("beta", beta, 1.0, np.inf)
        self.r = in_range("r", r, 1.0, np.inf)
        self.delta = in_range("delta", delta, 0.0, 1.0, hi_open=False)
        self.k = in_range("k", k, 0.0, np.inf)
        for label, b in (("beta_M", beta_M), ("beta_C", beta_C), ("beta_g", beta_g),
                         ("beta_d", beta_d)):
            if not (np.isfinite(b) and b >= 0):
                raise InvalidBoundError(f"{label} must be >= 0, got {b}")
        if not (np.isfinite(mu1) and mu1 > 0):
            raise InvalidBoundError(f"mu1 must be > 0 (a lower bound of lambda(M^-1 M_hat)), "
                                    f"got {mu1}")
        if not (np.isfinite(mu2) and mu2 >= mu1):
            raise InvalidBoundError(f"mu2 must be >= mu1 = {mu1:g}, got {mu2}")
        if not (np.isfinite(M_d) and M_d > 0):
            raise InvalidBoundError(f"M_d must be > 0 (the largest diagonal entry of M), "
                                    f"got {M_d}")
        nu = float(n) if nu is None else float(nu)
        if not 1.0 <= nu <= n * (1 + 1e-12):
            raise InvalidBoundError(f"nu must be in [1, n = {n}] (a bound of lambda_max of the "
                                    f"Jacobi-scaled M), got {nu}")
        self.beta_M, self.beta_C, self.beta_g, self.beta_d = (
            float(beta_M), float(beta_C), float(beta_g), float(beta_d))
        self.mu1, self.mu2, self.M_d, self.nu = float(mu1), float(mu2), float(M_d), min(nu, n)
        self.layer = BoundaryLayer(phi, dt, kappa, phi_min)
        self.phi, self.dt = self.layer.phi, self.layer.dt
        self.kappa, self.phi_min = self.layer.kappa, self.layer.phi_min
        self.layer.warn_if_thin(self.k + self.beta_g + self.beta_d, self.mu2)
        self.u: Array = np.zeros(1)
        self._record(kappa0=self.kappa0, K1=self.K1, K2=self.K2, alpha=self.alpha,
                     beta=self.beta, r=self.r, delta=self.delta, k=self.k, beta_M=self.beta_M,
                     beta_C=self.beta_C, beta_g=self.beta_g, beta_d=self.beta_d, mu1=self.mu1,
                     mu2=self.mu2, M_d=self.M_d, nu=self.nu, phi=self.phi, dt=self.dt,
                     kappa=self.kappa, phi_min=self.phi_min)

    @classmethod
    def from_bounds(cls, nominal: Dynamics, bounds: Bounds, *, dt: float | None = None,
                    **gains: Any) -> FixedTSMCPassivity:
        """The law with the passivity quantities of ``bounds``; ``gains`` override them.

        Raises:
            InvalidBoundError: ``bounds`` carry no passivity quantities.
        """
        p = bounds.passivity
        if p is None:
            raise InvalidBoundError(
                "these bounds carry no passivity quantities (beta_M, beta_C, ...); estimate "
                "them with `fixedtime-robot bounds ROBOT --law fixed-tsmc-passivity` or "
                "estimate_bounds(..., laws=('fixed-tsmc-passivity',))")
        params: dict[str, Any] = {"beta_M": p.beta_M, "beta_C": p.beta_C, "beta_g": p.beta_g,
                                  "beta_d": p.beta_d, "mu1": p.mu1, "mu2": p.mu2,
                                  "M_d": p.M_d, "nu": p.nu, "dt": dt}
        params.update(gains)
        return cls(nominal, **params)

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The torque of the module docstring. See the class for arguments."""
        e, e_dot = self.errors(q, v, ref)
        s, gain = sliding_surface(e, e_dot, self.K1, self.K2, self.alpha, self.beta,
                                  self.delta)  # (20)  # (..., n)
        qr_dot = v - s  # q_dot_d - K1 S_alpha(e) - K2 Sig^beta(e)
        qr_ddot = ref.a - gain * e_dot  # q_dd_d - (K1 F_alpha(e) + beta K2 H_beta(e)) e_dot
        M = self.nominal.mass_matrix(q)  # (..., n, n)
        Ms = np.matmul(M, s[..., None])[..., 0]
        tau0 = np.matmul(M, qr_ddot[..., None])[..., 0] \
            + self.nominal.coriolis_gravity(q, v, qr_dot)  # M q_r_dd + C(q, q_dot) q_r_d + g
        K0 = self.kappa0 * np.diagonal(M, axis1=-2, axis2=-1)  # K0(q) = kappa0 diag M_hat
        s_M = np.sqrt(np.abs((s * Ms).sum(-1, keepdims=True)))  # M_hat > 0: abs of rounding
        u = (self.k + self.beta_M * _norm(qr_ddot) + self.beta_C * _norm(v) * _norm(qr_dot)
             + self.beta_g + self.beta_d)  # (..., 1)
        phi = self.layer.width(u, self.mu2)
        self.s = s
        self.u = u
        direction = unit_direction(Ms, s_M, 0.0) if self.phi is None else Ms / (s_M + phi)
        return tau0 - K0 * sig(s, self.r) - u * direction

    def convergence_time(self) -> ConvergenceTime:
        """Theorem 1's bound for this law, T = Ts + Te (``docs/passivity_form.md``)."""
        return passivity_convergence_time(n=self.n, k=self.k, r=self.r, kappa0=self.kappa0,
                                          K1=self.K1, K2=self.K2, alpha=self.alpha,
                                          beta=self.beta, mu1=self.mu1, M_d=self.M_d,
                                          nu=self.nu)

    def diagnostics(self) -> dict[str, Any]:
        """The largest sampled-data layer gain dt (u/phi) mu2 seen, and the auto layer's range."""
        return self.layer.diagnostics()

    def reset(self) -> None:
        super().reset()
        self.layer.reset()
