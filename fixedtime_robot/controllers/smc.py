r"""The nominal-inertia sliding-mode family: the part of TSMC (66)-(69) and FTSMC (70)-(71) that
uses the nominal inertia :math:`M_0(q)`, its robust term (69) and the arm-scaled form, with their
kernels."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidBoundError, InvalidGainError
from ..jit import Kernel, kernel, prange
from ..model.dynamics import Dynamics
from ..trajectories import Reference
from ..validation import in_range
from .base import Array, Controller
from .layer import layer_width, merge_layer_state
from .theory import fixed_time_sliding_time

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ["NominalInertiaSMC", "robust_row", "robust_rows"]


class NominalInertiaSMC(Controller):
    r"""Shared part of the baselines that use the nominal inertia :math:`M_0(q)`.

    Their robust term (69) is

    .. math:: u_1 = -\underbrace{\big(b_0 + b_1\|q\| + b_2\|\dot q\|^2
              + k_1/\|M_0^{-1}(q)\|\big)}_{u} \frac{s}{\|s\| (+\varphi)},

    with :math:`1/\|M_0^{-1}(q)\|_2 = \lambda_{\min}(M_0(q))`, and b0, b1, b2 bounding the
    classic lumped uncertainty :math:`\|\Delta M\ddot q + \Delta C\dot q + \Delta g + d\|`.
    The **arm-scaled form** (``scaled=True``, ours; :meth:`from_bounds` derives it) uses the
    gain matrix :math:`u_a M_0(q)` instead of the scalar u, element-wise:

    .. math:: u_1 = -u_a M_0(q)\,\frac{s}{|s| (+\varphi)}, \qquad u_a = (b_0 + b_1\|q\|
              + b_2\|\dot q\|^2)\,\|M_0^{-1}(q)\| + k_1 \quad [\mathrm{rad/s^2}].

    **Sampled-data layer** (``phi="auto"``, as the Fixed TSMC's, SPEC's sampled-data note).
    Inside the layer :math:`u_1` is the torque gain :math:`u/\varphi` on s. It changes
    :math:`\ddot q` by at most :math:`(u/\varphi)\lambda_{\max}(M^{-1})\|s\|`, and s by
    :math:`\dot s = \dots + P\,\ddot e` with the law's :math:`P = \partial s/\partial\dot e`
    (diagonal, :meth:`layer_slope` bounds it for :math:`|\dot e_i| \le \dot e_{\max}`). So
    the law's amplification bound is

    .. math:: m = \bar\lambda\,\bar P, \qquad \bar\lambda \ge \sup_q
              \lambda_{\max}(M^{-1}(q)), \qquad \varphi = \max(\varphi_{\min},
              u\,m\,dt/\kappa)

    at every sample (:class:`BoundaryLayer`), which keeps :math:`dt\,(u/\varphi)\,m \le
    \kappa`. :meth:`from_bounds` takes :math:`\bar\lambda = m_2/\min D` from the bounds
    (:math:`m_2 \ge \lambda_{\max}(D^{1/2}M^{-1}D^{1/2})`). In the scaled form the torque
    gain is :math:`(u_a/\varphi) M_0`, which moves :math:`\ddot q` by at most
    :math:`\mu_2 u_a/\varphi` per unit of s (:math:`M^{-1}M_0 \preceq \mu_2 I`), so
    :math:`m = \mu_2\bar P` with :math:`u = u_a`: uniform over the joints, as the passivity
    form's. At run time :math:`\bar P` is evaluated at :math:`\max(\dot e_{\max},
    \max_i|\dot e_i|)`, so a fast transient widens the layer instead of destabilising it.

    Args:
        nominal: nominal model.
        k1: gain > 0 [rad/s^2] on the reaching term.
        b0: bound constant [N m], >= 0.
        b1: bound coefficient on :math:`\|q\|`, >= 0.
        b2: bound coefficient on :math:`\|\dot q\|^2`, >= 0.
        phi: boundary layer: ``None`` (discontinuous), a width > 0 (in the units of s), or
            ``"auto"``.
        dt: control period [s]; needed for ``phi="auto"``.
        kappa: target :math:`dt\,(u/\varphi)\,m` of the auto layer, in (0, 2).
        phi_min: floor of the auto layer, > 0.
        lam_inv: :math:`\bar\lambda \ge \sup_q\lambda_{\max}(M^{-1}(q))` [1/(kg m^2)];
            needed for ``phi="auto"``.
        edot_max: the velocity error [rad/s] up to which :meth:`layer_slope` bounds P, > 0.
        scaled: the arm-scaled form (above) instead of (69).
        mu2: :math:`\mu_2 \ge \sup_q\lambda_{\max}(M^{-1}M_0)`; needed for the scaled
            form's ``phi="auto"``.

    Raises:
        InvalidGainError: a gain out of range, or ``phi="auto"`` without ``dt``, or without
            ``lam_inv`` (``mu2`` for the scaled form).
    """

    def __init__(self, nominal: Dynamics, *, k1: float, b0: float, b1: float, b2: float,
                 phi: float | str | None, dt: float | None = None, kappa: float = 0.9,
                 phi_min: float = 1e-3, lam_inv: float | None = None,
                 edot_max: float = 1.0, scaled: bool = False, mu2: float | None = None) -> None:
        super().__init__(nominal)
        self.k1 = in_range("k1", k1, 0.0, np.inf)
        self.b0 = in_range("b0", b0, 0.0, np.inf, lo_open=False)
        self.b1 = in_range("b1", b1, 0.0, np.inf, lo_open=False)
        self.b2 = in_range("b2", b2, 0.0, np.inf, lo_open=False)
        self._set_layer(phi, dt, kappa, phi_min)
        self.lam_inv = None if lam_inv is None else in_range("lam_inv", lam_inv, 0.0, np.inf)
        self.mu2 = None if mu2 is None else in_range("mu2", mu2, 0.0, np.inf)
        self.scaled = bool(scaled)
        if self.phi == "auto" and self._amplification() is None:
            need = "mu2 (a bound of lambda_max(M^-1 M0))" if self.scaled else \
                "lam_inv (a bound of lambda_max(M^-1))"
            raise InvalidGainError(f"phi='auto' needs {need}; build the law with from_bounds")
        self.edot_max = in_range("edot_max", edot_max, 0.0, np.inf)

    def _amplification(self) -> float | None:
        """How much the layer's torque gain speeds the acceleration up per unit of s:
        :math:`\\bar\\lambda` (paper's form, a torque), :math:`\\mu_2` (scaled form)."""
        return self.mu2 if self.scaled else self.lam_inv

    def _layer_params(self) -> dict[str, Any]:
        """The layer's settings for :meth:`_record` (only those that differ from the
        discontinuous/fixed-width law, so the paper's records stay as they were)."""
        out: dict[str, Any] = {"phi": self.phi}
        if self.scaled:
            out["scaled"] = True
        if self.phi == "auto":
            out.update(dt=self.dt, kappa=self.kappa, phi_min=self.phi_min,
                       lam_inv=self.lam_inv, mu2=self.mu2, edot_max=self.edot_max)
        return out

    def edot_exponent(self) -> float:
        r"""The law's exponent :math:`\gamma` on :math:`\dot e` in s, so that
        :math:`\partial s_i/\partial\dot e_i = \lambda\gamma|\dot e_i|^{\gamma-1}`."""
        raise NotImplementedError

    def edot_coefficient(self) -> float:
        r"""The law's coefficient :math:`\lambda` of :math:`\operatorname{Sig}^\gamma(\dot e)`
        in s."""
        raise NotImplementedError

    def layer_slope(self) -> float:
        r""":math:`\bar P = \lambda\gamma\,\dot e_{\max}^{\gamma-1} \ge \max_i \partial s_i/
        \partial\dot e_i` for :math:`|\dot e_i| \le \dot e_{\max}`. At run time the layer
        uses :math:`\lambda\gamma\max(\dot e_{\max}, \max_i|\dot e_i|)^{\gamma-1}`, so a fast
        transient widens it instead of leaving it unstable."""
        g = self.edot_exponent()
        return self.edot_coefficient() * g * self.edot_max ** (g - 1.0)

    @property
    def layer_gain_bound(self) -> float:
        r"""The amplification bound :math:`m = \bar\lambda\bar P` of the auto layer (0 when
        :math:`\bar\lambda` is unknown)."""
        amp = self._amplification()
        return 0.0 if amp is None else amp * self.layer_slope()

    @classmethod
    def from_bounds(cls, nominal: Dynamics, bounds: Bounds, *, dt: float | None = None,
                    tuning: str = "given", kappa_omega: float = 0.03,
                    **gains: Any) -> Controller:
        r"""The law from ``bounds``: b0, b1, b2 of (69), :math:`\bar\lambda = m_2/\min D`,
        :math:`\mu_2` (when estimated) and the period ``dt``; ``gains`` override them.

        ``tuning="arm"`` is the treatment of a new arm (the generic scenario's default):

        - **switching gain scaled by the arm**: the scaled form
          :math:`u_1 = -u_a M_0(q)\,\mathrm{sat}(s/\varphi)` (element-wise) with
          :math:`u_a = (b_0 + b_1\|q\| + b_2\|\dot q\|^2)\,\|M_0^{-1}(q)\| + k_1`
          [rad/s^2], where :math:`b_0` is at least :math:`\sqrt{\mu_2\bar M}(\beta_g +
          \beta_d) \ge \|\Delta g + d\|` (:math:`\hat M \preceq \mu_2 M \preceq \mu_2\bar M
          I`; a floor for arms whose URDF gives no effort limits to sample). Since
          :math:`\ddot e = \ddot e_{eq} - u_a\,\mathrm{sat}(s/\varphi)
          - M_0^{-1}\rho` and :math:`\|M_0^{-1}\rho\|_\infty \le \|M_0^{-1}\|\,
          (b_0 + b_1\|q\| + b_2\|\dot q\|^2)`, outside the layer
          :math:`\tfrac{d}{dt}\tfrac12 s^\top s = -\sum_i P_i s_i(u_a\operatorname{sgn}s_i
          + (M_0^{-1}\rho)_i) \le -k_1\sum_i P_i|s_i|` (the reaching condition of (66)-(69),
          :math:`P = \partial s/\partial\dot e \ge 0`). The paper's scalar (69) cannot be
          used on these arms: its layer must satisfy :math:`\varphi \ge u\bar\lambda\bar P
          dt/\kappa` with :math:`\bar\lambda = \sup\lambda_{\max}(M^{-1})` of 300-20000
          1/(kg m^2) on the bundled arms, which leaves a stiffness :math:`u/\varphi` of a few
          N m/rad (measured on Panda: RMS error 4 rad).
        - **the surface matched to the Fixed TSMC's**: on :math:`s = e +
          \lambda\operatorname{Sig}^\gamma(\dot e) = 0` the sliding phase from 1 rad takes
          :math:`\lambda^{1/\gamma}/(1 - 1/\gamma)` (2.5 s with the paper's
          :math:`\lambda = 1`); :math:`\lambda = ((1 - 1/\gamma)\,T_e)^\gamma` makes it the
          passivity form's :math:`T_e` with its default surface
          (:func:`fixed_time_sliding_time`, 0.86-0.95 s on 2-7 joints). This also lowers the
          layer's :math:`\bar P = \lambda\gamma\dot e_{\max}^{\gamma-1}`, so the hold allows a
          stiffer layer (measured on Panda: RMS after 2 s 1.1e-2 rad against 1.6e-2 with
          :math:`\lambda = 1`).
        - **the layer sampling-aware** (``phi="auto"``) with the scaled form's amplification
          bound :math:`m = \mu_2\bar P` (:math:`M^{-1}M_0 \preceq \mu_2 I`), and
          :math:`\kappa = \min(0.9,\ \omega^2 m\,dt)`: inside the layer the law is a
          stiffness :math:`u_a/\varphi \le \omega^2` on s, capped at the computed-torque
          bandwidth :math:`\omega` the hold and the torque limits allow
          (:meth:`~fixedtime_robot.controllers.computed_torque.ComputedTorque.from_bounds`),
          so that the 0.1 rad start offset does not saturate the arm for long (with the
          matched :math:`\lambda` the cap binds: :math:`\kappa = 0.25` on Panda at 1 ms and
          :math:`\kappa_\omega = 0.03`). :math:`\bar P` is taken at
          :math:`\max(\dot e_{\max}, \max_i|\dot e_i|)` at every sample: with a fixed
          :math:`\dot e_{\max} = 1` rad/s the saturated start of Panda reached 16 rad/s,
          the figure passed 2 and the wrist was thrown 3.6 rad off (measured).

        Args:
            nominal: the nominal model.
            bounds: the model bounds.
            dt: control period [s].
            tuning: ``"given"`` (the gains as given: the paper's runs) or ``"arm"`` (the
                generic scenario's default on every other arm).
            kappa_omega: the bandwidth cap :math:`\omega\,dt` of ``tuning="arm"``.
            **gains: the law's gains; they override what the bounds give.

        Returns:
            The controller.

        Raises:
            InvalidGainError: an unknown ``tuning``.
            InvalidBoundError: ``tuning="arm"`` with bounds that carry no :math:`\mu_2`.
        """
        base = {"b0": bounds.baseline_b0, "b1": bounds.baseline_b1, "b2": bounds.baseline_b2,
                **_layer_bounds(bounds, dt)}
        if tuning == "given":
            return cls(nominal, **{**base, **gains})
        if tuning != "arm":
            raise InvalidGainError(f"tuning must be 'given' or 'arm', got {tuning!r}")
        if bounds.passivity is None:
            raise InvalidBoundError(
                "tuning='arm' needs mu2 = sup lambda_max(M^-1 M0) from the bounds; estimate "
                "them with `fixedtime-robot bounds ROBOT --law fixed-tsmc-passivity`")
        from ._bandwidth import bandwidth  # noqa: PLC0415 (the module imports this one)

        omega = bandwidth(nominal, bounds, dt, kappa_omega, [1, 2])
        p = bounds.passivity
        base["b0"] = max(base["b0"], float(np.sqrt(p.mu2 * p.M_bar) * (p.beta_g + p.beta_d)))
        params = {**base, "scaled": True, "phi": "auto", **gains}
        law = cls(nominal, **params)
        if "lam" not in gains:  # the surface matched to the Fixed TSMC's sliding phase
            g = law.edot_exponent()
            params["lam"] = ((1.0 - 1.0 / g) * fixed_time_sliding_time(law.n)) ** g
            law = cls(nominal, **params)
        if "kappa" not in gains and law.dt is not None:
            params["kappa"] = min(0.9, omega ** 2 * law.layer_gain_bound * law.dt)
            law = cls(nominal, **params)
        return law

    #: the law's surface kernel on one arm: ``(q, v, rq, rv, ra, G, s_out, a_out)`` writes s
    #: and the acceleration a of :math:`\tau_0 + u_0 = \mathrm{rnea}(q, \dot q, a)`
    surface_row: ClassVar[Kernel]
    #: the same on ``(B, n)`` rows
    surface_rows: ClassVar[Kernel]

    def _gains(self) -> Array:
        """The ``G`` argument of :attr:`surface_row` (the law's diagonals, ``(k, n)``)."""
        raise NotImplementedError

    def _packed(self) -> tuple[Array, Array]:
        if not hasattr(self, "_G"):
            self._G = np.ascontiguousarray(self._gains())
            amp = self._amplification()
            self._P = np.array([self.b0, self.b1, self.b2, self.k1,
                                0.0 if amp is None else amp * self.edot_coefficient(),
                                float(self.scaled),
                                self.edot_exponent(), self.edot_max])
            self._L = self.layer.packed()
        return self._G, self._P

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        r"""The torque :math:`\mathrm{rnea}(q, \dot q, a) + u_1` (69). See
        :class:`Controller`."""
        return self.kernel_torque(t, q, v, ref)

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        G, P = self._packed()
        a = np.empty_like(tau_cmd)
        self.surface_rows.variant(threads)(q, v, rq, rv, ra, G, s, a)
        nom = self.nominal
        if nom._identity:
            nom.rnea_rows(q, v, a, tau_cmd, threads)
        else:
            tau_cmd[:] = nom.inverse_dynamics(q, v, a)
        robust_rows.variant(threads)(q, v, rv, s, nom.mass_matrix(q), P, self._L,
                                     self.layer.state, tau_cmd, threads)
        self.s = s

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        G, P = self._packed()
        self.surface_row(q, v, rq, rv, ra, G, s, tau_cmd)  # tau_cmd holds a for now
        tau_cmd[:] = self.rnea(q, v, tau_cmd)
        nom = self.nominal
        M = pin.crba(nom.model, nom.data, q) if nom._identity else nom.mass_matrix(q)
        robust_row(q, v, rv, s, M, P, self._L, self.layer.state, tau_cmd)
        self.s = s

    def robust_term(self, q: Array, v: Array, s: Array, v_d: Array | None = None) -> Array:
        """The switching torque :math:`u_1` of (69) [N m], shape of ``s`` (``v_d``: the
        desired velocity, default 0; it sets the auto layer's slope)."""
        q, v, s = (np.ascontiguousarray(x, dtype=float) for x in (q, v, s))
        rv = np.zeros_like(v) if v_d is None else np.ascontiguousarray(
            np.broadcast_to(np.asarray(v_d, dtype=float), v.shape))
        out = np.zeros(s.shape)
        P = self._packed()[1]
        state = self.layer.state.copy()  # a probe: the run's figures stay as they are
        if q.ndim == 1:
            robust_row(q, v, rv, s, self.nominal.mass_matrix(q), P, self._L, state, out)
        else:
            robust_rows(q, v, rv, s, self.nominal.mass_matrix(q), P, self._L, state, out, 1)
        return out

    def diagnostics(self) -> dict[str, Any]:
        """The largest sampled-data layer gain dt (u/phi) m seen (when m is known), and the
        auto layer's range."""
        return self.layer.diagnostics() if self._amplification() is not None else {}

    def reset(self) -> None:
        super().reset()
        self.layer.reset()


def _layer_bounds(bounds: Bounds, dt: float | None) -> dict[str, Any]:
    r"""The period and :math:`\bar\lambda = m_2/\min D \ge \sup_q\lambda_{\max}(M^{-1})`
    (since :math:`D^{1/2}M^{-1}D^{1/2} \preceq m_2 I`) for a baseline's layer."""
    d_min = 1.0 if bounds.D is None else float(np.min(bounds.D))
    out: dict[str, Any] = {"dt": dt, "lam_inv": float(bounds.m2) / d_min}
    if bounds.passivity is not None:
        out["mu2"] = float(bounds.passivity.mu2)
    return out


@kernel
def robust_row(q: Array, v: Array, rv: Array, s: Array, M: Array, P: Array, L: Array,
               state: Array, tau: Array) -> None:
    r"""Adds the switching torque :math:`u_1` of (69) to ``tau`` (one arm, ``(n,)``).

    :math:`\lambda_{\min}(M_0(q))` comes from ``M``'s upper triangle (CRBA's).
    ``P = [b0, b1, b2, k1, amp, scaled, gamma, edot_max]``: the layer's amplification bound
    is ``amp * gamma * max(edot_max, max|v - rv|)**(gamma - 1)`` (:class:`NominalInertiaSMC`),
    ``scaled`` 1 for the arm-scaled form; ``L, state`` the boundary layer
    (:func:`layer_width`; the discontinuous law gives 0 at s = 0).
    """
    n = q.shape[0]
    A = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            A[i, j] = M[i, j]
            A[j, i] = M[i, j]
    lam_min = np.linalg.eigvalsh(A)[0]
    q_sq = 0.0
    v_sq = 0.0
    s_sq = 0.0
    ed_max = P[7]
    for i in range(n):
        q_sq += q[i] * q[i]
        v_sq += v[i] * v[i]
        s_sq += s[i] * s[i]
        ed_max = max(ed_max, abs(v[i] - rv[i]))
    m = P[4] * P[6] * ed_max ** (P[6] - 1.0)
    if P[5] > 0.0:  # arm-scaled: -u_a M0(q) sat(s/phi), element-wise, u_a [rad/s^2]
        u_a = (P[0] + P[1] * math.sqrt(q_sq) + P[2] * v_sq) / lam_min + P[3]
        phi = layer_width(L, u_a, m, state)
        w = np.empty(n)
        for j in range(n):
            den_j = abs(s[j]) + phi
            w[j] = s[j] / den_j if den_j > 0.0 else 0.0
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += A[i, j] * w[j]
            tau[i] += -u_a * acc
        return
    gain = P[0] + P[1] * math.sqrt(q_sq) + P[2] * v_sq + P[3] * lam_min
    den = math.sqrt(s_sq) + layer_width(L, gain, m, state)
    if den > 0.0:
        for i in range(n):
            tau[i] += -gain * (s[i] / den)


@kernel
def robust_rows(q: Array, v: Array, rv: Array, s: Array, M: Array, P: Array, L: Array,
                state: Array, tau: Array, chunks: int) -> None:
    """:func:`robust_row` on each row of ``(B, n)`` arrays; ``M`` ``(B, n, n)``.

    The rows are split into ``chunks`` (one per thread in the parallel form), each keeping its
    own copy of the layer's figures, folded into ``state`` at the end.
    """
    B = q.shape[0]
    part = np.empty((chunks, state.shape[0]))
    for c in range(chunks):
        part[c, :] = state
    for c in prange(chunks):
        for b in range(c * B // chunks, (c + 1) * B // chunks):
            robust_row(q[b], v[b], rv[b], s[b], M[b], P, L, part[c], tau[b])
    merge_layer_state(state, part)
