r"""The robust approximate fixed-time TSMC of Su, Zheng and Mercorelli (2020), (20)-(25), (60).

.. math::

    s &= \dot e + K_1 S_\alpha(e) + K_2 \operatorname{Sig}^\beta(e)                   && (20)\\
    \tau &= \tau_0 + \tau_1 + \tau_2                                                  && (21)\\
    \tau_0 &= M_0 \ddot q_d + C_0(q,\dot q)\dot q + g_0(q)                            && (22)\\
    \tau_1 &= -K_0 \operatorname{Sig}^r(s) - M_0\,(K_1 F_\alpha(e) + \beta K_2 H_\beta(e))\,\dot e
                                                                                       && (23)\\
    \tau_2 &= -u\, D s / \|s\|_D \quad\text{or}\quad -u\, D s / (\|s\|_D + \varphi) && (24), (60)\\
    u &= \frac{k + b_0 + b_2\|\dot q\|^2 + c\,\|\tau_0 + \tau_1\|_W}{1 - c}           && (25)

with the constant inertia :math:`M_0 = \frac{2}{m_1 + m_2} D` of (30)-(33), where
:math:`m_1 \le \lambda(D^{1/2} M^{-1}(q) D^{1/2}) \le m_2` and
:math:`c = (m_2 - m_1)/(m_1 + m_2) < 1`. The norms are
:math:`\|x\|_W = \|D^{-1/2}x\|` (torques) and :math:`\|s\|_D = \sqrt{s^\top D s}`.
With :math:`D = I` this is exactly the paper's law; a diagonal :math:`D > 0` is the
preconditioner of ``docs/diagonal_preconditioner.md``.

Sampled-data boundary layer (``phi="auto"``): inside the layer :math:`\tau_2` acts as the
linear gain :math:`(u/\varphi) D` on :math:`s`, which speeds :math:`s` up by at most
:math:`(u/\varphi) m_2`. Under a hold of period :math:`dt` that loop is well damped while
:math:`dt\,(u/\varphi)\,m_2 \le \kappa` with :math:`\kappa < 1`, and unstable past 2. The auto
layer therefore takes, at every sample,

.. math:: \varphi = \max(\varphi_{\min},\; u\, m_2\, dt / \kappa)

(derivation in ``docs/boundary_layer.md``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..exceptions import InvalidBoundError
from ..jit import kernel, prange
from ..model.dynamics import Dynamics
from ..trajectories import Reference
from ..validation import positive_diagonal
from .base import Array, Controller
from .functions import sig_scalar, sliding_surface_scalar
from .layer import LayerGainWarning, layer_width, merge_layer_state, zero_rows
from .theory import ConvergenceTime, convergence_time

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ["FixedTSMC", "LayerGainWarning", "fixed_tsmc_row", "fixed_tsmc_rows"]


@kernel
def fixed_tsmc_row(q: Array, v: Array, rq: Array, rv: Array, ra: Array, nle: Array, G: Array,
                   S: Array, L: Array, state: Array, tau_cmd: Array, s_out: Array) -> float:
    r"""The law (20)-(25)/(60) on one arm: the one implementation (numba kernel).

    Args:
        q, v: measured positions and velocities ``(n,)``.
        rq, rv, ra: the reference at this sample ``(n,)``.
        nle: :math:`C_0(q,\dot q)\dot q + g_0(q)` ``(n,)`` (one RNEA).
        G: the diagonals ``[K0, K1, K2, M0, D, sqrt(D)]`` ``(6, n)``.
        S: ``[alpha, beta, r, delta, k + b0, b2, c, m2]``.
        L: the boundary layer (:meth:`~.base.BoundaryLayer.packed`).
        state: the layer's diagnostics, updated in place.
        tau_cmd: out, the torque (21) ``(n,)`` [N m].
        s_out: out, the sliding variable (20) ``(n,)``.

    Returns:
        The switching gain u of (25).
    """
    n = q.shape[0]
    # G's rows [K0, K1, K2, M0, D, sqrt(D)] read in place (a row view per call costs more
    # than the arithmetic in a batch)
    alpha, beta, r, delta, kb0, b2, c, m2 = S[0], S[1], S[2], S[3], S[4], S[5], S[6], S[7]
    v_sq = 0.0
    w_sq = 0.0
    sD_sq = 0.0
    for i in range(n):
        e = q[i] - rq[i]
        e_dot = v[i] - rv[i]
        s, gain = sliding_surface_scalar(e, e_dot, G[1, i], G[2, i], alpha, beta, delta)  # (20)
        tau0 = G[3, i] * ra[i] + nle[i]  # (22)
        tau1 = -G[0, i] * sig_scalar(s, r) - G[3, i] * gain * e_dot  # (23)
        s_out[i] = s
        tau_cmd[i] = tau0 + tau1
        v_sq += v[i] * v[i]
        w = (tau0 + tau1) / G[5, i]
        w_sq += w * w
        sD_sq += G[4, i] * s * s
    u = (kb0 + b2 * v_sq + c * math.sqrt(w_sq)) / (1.0 - c)  # (25)
    den = math.sqrt(sD_sq) + layer_width(L, u, m2, state)
    if den > 0.0:  # (24)/(60); 0 at s = 0 exactly in the discontinuous law
        for i in range(n):
            tau_cmd[i] += -u * G[4, i] * (s_out[i] / den)
    return u


@kernel
def fixed_tsmc_rows(q: Array, v: Array, rq: Array, rv: Array, ra: Array, nle: Array,
                    G: Array, S: Array, L: Array, state: Array, tau_cmd: Array, s_out: Array,
                    u_out: Array, chunks: int) -> None:
    """:func:`fixed_tsmc_row` on each row of ``(B, n)`` arrays; ``u_out`` ``(B,)``.

    The rows are split into ``chunks`` (one per thread in the parallel form), each keeping its
    own copy of the layer's figures, folded into ``state`` at the end.
    """
    B = q.shape[0]
    part = np.empty((chunks, state.shape[0]))
    for c in range(chunks):
        part[c, :] = state
    for c in prange(chunks):
        for b in range(c * B // chunks, (c + 1) * B // chunks):
            u_out[b] = fixed_tsmc_row(q[b], v[b], rq[b], rv[b], ra[b], nle[b], G, S, L,
                                      part[c], tau_cmd[b], s_out[b])
    merge_layer_state(state, part)


class FixedTSMC(Controller):
    r"""Fixed TSMC (20)-(25), discontinuous (24) or continuous (60).

    Args:
        nominal: nominal model; gives :math:`C_0\dot q + g_0` of (22).
        K0: positive diagonal gain on :math:`\operatorname{Sig}^r(s)`, ``(n,)`` or scalar.
        K1: positive diagonal gain on :math:`S_\alpha(e)`.
        K2: positive diagonal gain on :math:`\operatorname{Sig}^\beta(e)`.
        alpha: exponent :math:`0 < \alpha < 1`.
        beta: exponent :math:`\beta > 1`.
        r: exponent :math:`r > 1`.
        delta: linear-zone width :math:`0 < \delta \le 1` of :math:`s_\alpha`.
        k: reaching gain :math:`k > 0` [N m].
        m1: lower bound of :math:`\lambda(D^{1/2}M^{-1}D^{1/2})`, > 0.
        m2: upper bound, >= m1.
        b0: constant part of the bound (34) [N m], >= 0.
        b2: velocity part of the bound (34) [N m s^2], >= 0.
        c: inertia-mismatch bound of (33), default :math:`(m_2 - m_1)/(m_1 + m_2)`; a larger
            value (more conservative, as the paper's Table 1 uses) is allowed, a smaller one
            is not. Must be < 1.
        D: diagonal preconditioner ``(n,)`` > 0; default ones (the paper's law).
        phi: boundary layer: ``None`` (discontinuous (24)), a width > 0 (60), or ``"auto"``.
        dt: control period [s]; needed for ``phi="auto"`` and for the layer-gain warning.
        kappa: target :math:`dt\,(u/\varphi)\,m_2` of the auto layer, in (0, 2).
        phi_min: floor of the auto layer, > 0.

    Raises:
        InvalidGainError: a gain out of its range.
        InvalidBoundError: bounds with ``c >= 1``, ``m1 <= 0`` or ``m2 < m1``, negative b.
    """

    name = "fixed-tsmc"

    def __init__(
        self,
        nominal: Dynamics,
        *,
        K0: ArrayLike = 2.0,
        K1: ArrayLike = 2.0,
        K2: ArrayLike = 2.0,
        alpha: float = 0.5,
        beta: float = 1.2,
        r: float = 1.2,
        delta: float = 0.01,
        k: float = 1.0,
        m1: float,
        m2: float,
        b0: float,
        b2: float,
        c: float | None = None,
        D: ArrayLike | None = None,
        phi: float | str | None = None,
        dt: float | None = None,
        kappa: float = 0.8,
        phi_min: float = 1e-4,
    ) -> None:
        super().__init__(nominal)
        n = self.n
        self.K0 = positive_diagonal("K0", K0, n)
        self._set_surface(K1=K1, K2=K2, alpha=alpha, beta=beta, r=r, delta=delta, k=k)
        self.D = np.ones(n) if D is None else positive_diagonal("D", D, n)
        if not (np.isfinite(m1) and m1 > 0):
            raise InvalidBoundError(f"m1 must be > 0 (a lower bound of lambda(M^-1)), got {m1}")
        if not (np.isfinite(m2) and m2 >= m1):
            raise InvalidBoundError(f"m2 must be >= m1 = {m1:g}, got {m2}")
        c_min = (m2 - m1) / (m1 + m2)
        self.c = c_min if c is None else float(c)
        if not 0.0 <= self.c < 1.0:
            raise InvalidBoundError(
                f"c must be in [0, 1) for the law (25) to exist, got c = {self.c:.6g}; "
                "tighten m1, m2 or use the diagonal preconditioner D"
            )
        if self.c < c_min - 1e-12:
            raise InvalidBoundError(
                f"c = {self.c:.6g} is below (m2 - m1)/(m1 + m2) = {c_min:.6g}, which (33) needs"
            )
        for label, b in (("b0", b0), ("b2", b2)):
            if not (np.isfinite(b) and b >= 0):
                raise InvalidBoundError(f"{label} must be >= 0, got {b}")
        self.m1, self.m2, self.b0, self.b2 = float(m1), float(m2), float(b0), float(b2)
        self.m0 = 2.0 / (self.m1 + self.m2)
        self.M0 = self.m0 * self.D  # diagonal of the constant M0 of (30)  # (n,)
        self._sqrtD = np.sqrt(self.D)

        self._set_layer(phi, dt, kappa, phi_min)
        self.layer.warn_if_thin((self.k + self.b0) / (1.0 - self.c), self.m2)
        # the kernel's arguments (fixed_tsmc_row)
        self._G = np.ascontiguousarray(np.stack([self.K0, self.K1, self.K2, self.M0, self.D,
                                                 self._sqrtD]))
        self._S = np.array([self.alpha, self.beta, self.r, self.delta, self.k + self.b0,
                            self.b2, self.c, self.m2])
        self._L = self.layer.packed()
        self._zero = np.zeros(n)
        self._record(K0=self.K0, K1=self.K1, K2=self.K2, alpha=self.alpha, beta=self.beta,
                     r=self.r, delta=self.delta, k=self.k, m1=self.m1, m2=self.m2, b0=self.b0,
                     b2=self.b2, c=self.c, D=self.D, phi=self.phi, dt=self.dt,
                     kappa=self.kappa, phi_min=self.phi_min)

    @classmethod
    def from_bounds(cls, nominal: Dynamics, bounds: Bounds, *, dt: float | None = None,
                    K0_per_inertia: float | None = None, **gains: Any) -> FixedTSMC:
        r"""The law with m1, m2, c, b0, b2 and D from ``bounds``.

        Args:
            nominal: the nominal model.
            bounds: the model bounds.
            dt: control period [s] (for ``phi="auto"`` and the layer-gain warning).
            K0_per_inertia: read the reaching gain in acceleration units: ``K0`` =
                this times the constant :math:`M_0 = \frac{2}{m_1+m_2}D`. A torque gain of 2
                that suits the paper's 5 kg m^2 rotors makes :math:`\operatorname{Sig}^r(s)`
                alone unstable under a 1 ms hold on light links; scaled by :math:`M_0` it is the
                same acceleration gain on every arm. Ignored when ``K0`` is given: an explicit
                ``K0`` is always a torque gain.
            **gains: the other gains; they override the bounds' values.

        Returns:
            The controller.
        """
        params: dict[str, Any] = {"m1": bounds.m1, "m2": bounds.m2, "c": bounds.c,
                                  "b0": bounds.b0, "b2": bounds.b2, "D": bounds.D, "dt": dt}
        params.update(gains)
        if K0_per_inertia is not None and "K0" not in gains:
            D = np.ones(nominal.n) if params["D"] is None else np.asarray(params["D"], float)
            params["K0"] = (np.asarray(K0_per_inertia, float) * 2.0
                            / (params["m1"] + params["m2"]) * D).tolist()
        return cls(nominal, **params)

    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The torque (21) = (22) + (23) + (24)/(60) (:func:`fixed_tsmc_row`). See the class
        for arguments."""
        q, v, rq, rv, ra = self.rows(q, v, ref)
        tau, s = np.empty_like(q), np.empty_like(q)
        if q.ndim == 1:
            nle = self.rnea(q, v, np.zeros_like(v))
            self.u = np.array([fixed_tsmc_row(q, v, rq, rv, ra, nle, self._G, self._S,
                                              self._L, self.layer.state, tau, s)])
            self.s = s
        else:
            self.torque_rows(t, q, v, rq, rv, ra, tau, s, self.nominal._threads(q.shape[0]))
        return tau

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        nom = self.nominal
        nle = np.empty_like(tau_cmd)
        if nom._identity:
            nom.rnea_rows(q, v, zero_rows(tau_cmd.shape), nle, threads)
        else:
            nle[:] = nom.nle(q, v)
        u = np.empty(q.shape[0])
        fixed_tsmc_rows.variant(threads)(q, v, rq, rv, ra, nle, self._G, self._S, self._L,
                                         self.layer.state, tau_cmd, s, u, threads)
        self.s, self.u = s, u[:, None]

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        fixed_tsmc_row(q, v, rq, rv, ra, self.rnea(q, v, self._zero), self._G, self._S,
                       self._L, self.layer.state, tau_cmd, s)
        self.s = s

    def convergence_time(self) -> ConvergenceTime:
        """Theorem 1's bound T = Ts + Te (38)-(40) for these gains and bounds."""
        return convergence_time(n=self.n, k=self.k, r=self.r, K0=self.K0, K1=self.K1,
                                K2=self.K2, alpha=self.alpha, beta=self.beta, m1=self.m1,
                                m2=self.m2, D=self.D)

    def diagnostics(self) -> dict[str, Any]:
        """The largest sampled-data layer gain dt (u/phi) m2 seen, and the auto layer's range."""
        return self.layer.diagnostics()

    def reset(self) -> None:
        super().reset()
        self.layer.reset()
