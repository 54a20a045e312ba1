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
by polarization, :meth:`~fixedtime_robot.model.dynamics.Dynamics.coriolis_gravity`).

Sampled-data layer (``phi="auto"``): inside the layer :math:`M\dot s \approx -(u/\varphi)\hat M s`,
so s speeds up by at most :math:`(u/\varphi)\mu_2` with
:math:`\mu_2 \ge \sup_q\lambda_{\max}(M^{-1}\hat M)`; the layer is
:math:`\varphi = \max(\varphi_{\min}, u\,\mu_2\,dt/\kappa)`.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, NamedTuple

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from ..exceptions import InvalidBoundError
from ..jit import Kernel, kernel, prange
from ..model.dynamics import Dynamics
from ..trajectories import Reference
from ..validation import in_range
from .base import Array, Controller
from .functions import sig_scalar, sliding_surface_scalar
from .layer import layer_width, merge_layer_state, zero_rows
from .theory import PASSIVITY_SURFACE, ConvergenceTime, passivity_convergence_time

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ["FixedTSMCPassivity", "Surface", "passivity_phase1", "passivity_phase2"]


class Surface(NamedTuple):
    r"""What the surface hook gives at a state (:meth:`FixedTSMCPassivity.surface`).

    Attributes:
        s: the sliding variable [units of s], the state's shape.
        qr_dot: the reference velocity :math:`\dot q_r` [rad/s], the state's shape.
    """

    s: Array
    qr_dot: Array

SQRT5 = math.sqrt(5.0)


@kernel
def passivity_phase1(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array, S: Array,
                     s_out: Array, qr_dot: Array, qr_ddot: Array, x1: Array, x2: Array) -> None:
    r"""The law's first phase on one arm (rows ``(n,)``): what the nominal model is asked for.

    Writes :math:`s` (20), :math:`\dot q_r = \dot q - s`,
    :math:`\ddot q_r = \ddot q_d - (K_1F_\alpha(e) + \beta K_2H_\beta(e))\dot e`, and the
    two RNEA velocities :math:`x_1 = (\dot q + \dot q_r)/\sqrt5`, :math:`x_2 = \dot q -
    \dot q_r` of :meth:`~fixedtime_robot.model.dynamics.Dynamics.coriolis_gravity`.
    ``G = [K1, K2]``, ``S = [alpha, beta, delta, ...]``.
    """
    K1, K2 = G[0], G[1]
    alpha, beta, delta = S[0], S[1], S[2]
    for i in range(q.shape[0]):
        e_dot = v[i] - rv[i]
        s, gain = sliding_surface_scalar(q[i] - rq[i], e_dot, K1[i], K2[i], alpha, beta, delta)
        s_out[i] = s
        qr_dot[i] = v[i] - s
        qr_ddot[i] = ra[i] - gain * e_dot
        x1[i] = (v[i] + qr_dot[i]) / SQRT5
        x2[i] = v[i] - qr_dot[i]


@kernel
def passivity_phase2(M: Array, nle1: Array, nle2: Array, v: Array, s: Array, qr_dot: Array,
                     qr_ddot: Array, S: Array, L: Array, state: Array, tau: Array) -> float:
    r"""The law's second phase on one arm: the torque of the module docstring into ``tau``.

    Args:
        M: :math:`\hat M(q)` ``(n, n)``; only its upper triangle is read (CRBA's).
        nle1, nle2: ``rnea(q, x1, 0)``, ``rnea(q, x2, 0)`` of :func:`passivity_phase1`, so
            that :math:`\hat C(q,\dot q)\dot q_r + \hat g = \tfrac54 nle_1 - \tfrac14 nle_2`.
        v, s, qr_dot, qr_ddot: as in :func:`passivity_phase1`.
        S: ``[alpha, beta, delta, kappa0, r, k, beta_M, beta_C, beta_g, beta_d, mu2]``.
        L, state: the boundary layer (:func:`~.base.layer_width`).
        tau: out, the torque ``(n,)`` [N m].

    Returns:
        The switching gain u.
    """
    n = s.shape[0]
    kappa0, r, k, beta_M, beta_C, beta_g, beta_d, mu2 = (S[3], S[4], S[5], S[6], S[7], S[8],
                                                         S[9], S[10])
    Ms = np.empty(n)
    sMs = 0.0
    qrdd_sq = 0.0
    v_sq = 0.0
    qrd_sq = 0.0
    for i in range(n):
        ms = 0.0
        mq = 0.0
        for j in range(n):
            m_ij = M[i, j] if i <= j else M[j, i]
            ms += m_ij * s[j]
            mq += m_ij * qr_ddot[j]
        Ms[i] = ms
        # M q_r_dd + C(q, q_dot) q_r_dot + g - K0(q) Sig^r(s),  K0(q) = kappa0 diag M_hat
        tau[i] = mq + (1.25 * nle1[i] - 0.25 * nle2[i]) - kappa0 * M[i, i] * sig_scalar(s[i], r)
        sMs += s[i] * ms
        qrdd_sq += qr_ddot[i] * qr_ddot[i]
        v_sq += v[i] * v[i]
        qrd_sq += qr_dot[i] * qr_dot[i]
    u = (k + beta_M * math.sqrt(qrdd_sq) + beta_C * math.sqrt(v_sq) * math.sqrt(qrd_sq)
         + beta_g + beta_d)
    den = math.sqrt(max(sMs, 0.0)) + layer_width(L, u, mu2, state)
    if den > 0.0:  # - u M_hat s / (||s||_M (+ phi)); 0 at s = 0 in the discontinuous law
        for i in range(n):
            tau[i] -= u * (Ms[i] / den)
    return u


@kernel
def passivity_phase1_rows(q: Array, v: Array, rq: Array, rv: Array, ra: Array, G: Array,
                          S: Array, s_out: Array, qr_dot: Array, qr_ddot: Array, x1: Array,
                          x2: Array) -> None:
    """:func:`passivity_phase1` on each row of ``(B, n)`` arrays."""
    for b in prange(q.shape[0]):
        passivity_phase1(q[b], v[b], rq[b], rv[b], ra[b], G, S, s_out[b], qr_dot[b],
                         qr_ddot[b], x1[b], x2[b])


@kernel
def passivity_phase2_rows(M: Array, nle1: Array, nle2: Array, v: Array, s: Array,
                          qr_dot: Array, qr_ddot: Array, S: Array, L: Array, state: Array,
                          tau: Array, u_out: Array, chunks: int) -> None:
    """:func:`passivity_phase2` on each row of ``(B, n)`` arrays; ``M`` ``(B, n, n)``; the rows
    in ``chunks``, each with its own copy of the layer's figures (as
    :func:`~.fixed_tsmc.fixed_tsmc_rows`)."""
    B = s.shape[0]
    part = np.empty((chunks, state.shape[0]))
    for c in range(chunks):
        part[c, :] = state
    for c in prange(chunks):
        for b in range(c * B // chunks, (c + 1) * B // chunks):
            u_out[b] = passivity_phase2(M[b], nle1[b], nle2[b], v[b], s[b], qr_dot[b],
                                        qr_ddot[b], S, L, part[c], tau[b])
    merge_layer_state(state, part)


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
    #: the surface hook: phase 1's kernels on one arm and on rows (:func:`passivity_phase1`'s
    #: arguments, ``G`` = :attr:`_G`): s, q̇_r, q̈_r and the two RNEA velocities. A law on
    #: another surface with this chassis overrides them (``controllers/terminal_metric.py``)
    surface_row: ClassVar[Kernel] = passivity_phase1
    surface_rows: ClassVar[Kernel] = passivity_phase1_rows

    def __init__(
        self,
        nominal: Dynamics,
        *,
        kappa0: float = 10.0,
        K1: ArrayLike = PASSIVITY_SURFACE["K1"],
        K2: ArrayLike = PASSIVITY_SURFACE["K2"],
        alpha: float = PASSIVITY_SURFACE["alpha"],
        beta: float = PASSIVITY_SURFACE["beta"],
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
        self._set_surface(K1=K1, K2=K2, alpha=alpha, beta=beta, r=r, delta=delta, k=k)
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
        self._set_layer(phi, dt, kappa, phi_min)
        self.layer.warn_if_thin(self.k + self.beta_g + self.beta_d, self.mu2)
        self.u: Array = np.zeros(1)
        # the kernels' arguments and a one-arm workspace
        self._G = np.ascontiguousarray(np.stack([self.K1, self.K2]))
        self._S = np.array([self.alpha, self.beta, self.delta, self.kappa0, self.r, self.k,
                            self.beta_M, self.beta_C, self.beta_g, self.beta_d, self.mu2])
        self._L = self.layer.packed()
        self._zero = np.zeros(n)
        self._work = np.empty((4, n))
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
        """The torque of the module docstring (:func:`passivity_phase1`, one CRBA and two RNEA,
        :func:`passivity_phase2`). See the class for arguments."""
        return self.kernel_torque(t, q, v, ref)

    def _phase1(self, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                s: Array) -> tuple[Array, Array, Array, Array, Array]:
        """What phase 2 of this law and of its subclasses needs at one state: phase 1
        (the surface hook :attr:`surface_row`, :func:`passivity_phase1` here: s into ``s``,
        q̇_r, q̈_r and the two RNEA arguments), then
        M̂(q) and the two RNEA, as ``(M, nle1, nle2, qr_dot, qr_ddot)``."""
        qr_dot, qr_ddot, x1, x2 = self._work
        self.surface_row(q, v, rq, rv, ra, self._G, self._S, s, qr_dot, qr_ddot, x1, x2)
        nom = self.nominal
        M = pin.crba(nom.model, nom.data, q) if nom._identity else nom.mass_matrix(q)
        return M, self.rnea(q, x1, self._zero), self.rnea(q, x2, self._zero), qr_dot, qr_ddot

    def _phase1_rows(self, q: Array, v: Array, rq: Array, rv: Array, ra: Array, s: Array,
                     threads: int) -> tuple[Array, Array, Array, Array, Array]:
        """:meth:`_phase1` for a batch ``(B, n)`` (``M`` is ``(B, n, n)``)."""
        qr_dot, qr_ddot, x1, x2, nle1, nle2 = (np.empty_like(q) for _ in range(6))
        self.surface_rows.variant(threads)(q, v, rq, rv, ra, self._G, self._S, s, qr_dot,
                                           qr_ddot, x1, x2)
        nom = self.nominal
        M = nom.mass_matrix(q)  # (B, n, n)
        if nom._identity:
            z = zero_rows(q.shape)
            nom.rnea_rows(q, x1, z, nle1, threads)
            nom.rnea_rows(q, x2, z, nle2, threads)
        else:
            nle1[:], nle2[:] = nom.nle(q, x1), nom.nle(q, x2)
        return M, nle1, nle2, qr_dot, qr_ddot

    def surface(self, q: Array, v: Array, rq: Array, rv: Array, ra: Array) -> Surface:
        r"""The surface hook (:attr:`surface_row`) on C-contiguous ``(n,)`` or ``(B, n)``
        arrays (:meth:`~.base.Controller.rows`), without the law's feedback or its state: its
        sliding variable s (:math:`\dot e + K_1 S_\alpha(e) + K_2\operatorname{Sig}^\beta(e)`
        here) and reference velocity :math:`\dot q_r` (:math:`\dot q - s`, (20), here).

        Returns:
            The :class:`Surface`, ``q``'s shape each.
        """
        s, qr_dot, qr_ddot, x1, x2 = (np.empty_like(q) for _ in range(5))
        if q.ndim == 1:
            self.surface_row(q, v, rq, rv, ra, self._G, self._S, s, qr_dot, qr_ddot, x1, x2)
        else:
            self.surface_rows.variant(1)(q, v, rq, rv, ra, self._G, self._S, s, qr_dot,
                                         qr_ddot, x1, x2)
        return Surface(s, qr_dot)

    def reference_velocity(self, q: Array, v: Array, rq: Array, rv: Array,
                           ra: Array) -> Array:
        r"""The surface's reference velocity :math:`\dot q_r` [rad/s] (:meth:`surface`),
        ``q``'s shape."""
        return self.surface(q, v, rq, rv, ra).qr_dot

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        M, nle1, nle2, qr_dot, qr_ddot = self._phase1_rows(q, v, rq, rv, ra, s, threads)
        u = np.empty(q.shape[0])
        passivity_phase2_rows.variant(threads)(M, nle1, nle2, v, s, qr_dot, qr_ddot, self._S,
                                               self._L, self.layer.state, tau_cmd, u, threads)
        self.s, self.u = s, u[:, None]

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        M, nle1, nle2, qr_dot, qr_ddot = self._phase1(q, v, rq, rv, ra, s)
        u = passivity_phase2(M, nle1, nle2, v, s, qr_dot, qr_ddot, self._S, self._L,
                             self.layer.state, tau_cmd)
        self.s = s
        if self.u.shape != (1,):  # after a batched call
            self.u = np.zeros(1)
        self.u[0] = u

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
