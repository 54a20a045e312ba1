r"""The Fixed TSMC in metric form: the passivity form with an :math:`\hat M`-metric reaching
term, capped at the hold's limit, and its torque allocated under the actuators' limits.

Ours, not the paper's (``docs/passivity_form.md``, "the metric form"; issue 20). The passivity
form's reaching torque :math:`-\kappa_0\operatorname{diag}\hat M\operatorname{Sig}^r(s)` moves
s through :math:`M^{-1}\operatorname{diag}\hat M`, whose largest eigenvalue is 65-133 on Panda
and xArm7 where :math:`\lambda_{\max}(M^{-1}\hat M) \approx 0.84`: at a 1 ms hold it diverges
from 1 rad. Here the whole feedback is one scalar times :math:`\hat M s`, which acts through
:math:`M^{-1}\hat M`. With the surface (20) written :math:`s = \dot q - \dot q_r`,
:math:`\|x\|_{\hat M} = \sqrt{x^\top\hat M x}` and the actuators' limits :math:`\bar\tau`:

.. math::

    \tau_{ff} &= \hat M\ddot q_r + \hat C(q,\dot q)\dot q_r + \hat g \\
    u &= k + \min(\beta_M\|\ddot q_r\|,\ \varepsilon_M\|\ddot q_r\|_{\hat M})
         + \beta_C\|\dot q\|\|\dot q_r\| + \beta_g + \beta_d, \qquad
         \varepsilon_M = \max(1/\mu_1 - 1,\ 1 - 1/\mu_2) \\
    \gamma(s) &= \kappa_0\,\min\!\big(\|s\|_{\hat M}/\sqrt{m_{ref}},\ S^\ast\big)^{r-1}
                 + \frac{u}{\|s\|_{\hat M} (+ \varphi)} \\
    \tau &= \Pi\big(\tau_{ff} - \gamma(s)\,\hat M s\big), \qquad
    \Pi(x) = \arg\min_{|\tau_i|\le\bar\tau_i} (\tau - x)^\top\hat M^{-1}(\tau - x)

and, with a torque-rate limit :math:`\dot{\bar\tau}` (``torque_rate``), the box of
:math:`\Pi` is the torque box intersected with the rate box about the law's previous
command :math:`\tau_{k-1}` (:math:`\hat g(q_0)` at the first call, what the run loop's
limiter starts from):

.. math:: \max(-\bar\tau_i,\ \tau_{k-1,i} - \rho\dot{\bar\tau}_i dt) \le \tau_{k,i}
          \le \min(\bar\tau_i,\ \tau_{k-1,i} + \rho\dot{\bar\tau}_i dt),

with :math:`\rho` = :data:`RATE_SHARE` (the rest is left to the change of
:math:`\hat g(q)` on a robot that adds its own gravity, and to the DAC), so the law never asks
for a step the robot's limiter would cut (``docs/passivity_form.md``, "inside the rate").
With :math:`m_{ref} = M_d` (so that :math:`\kappa_0` is an acceleration-rate gain, as in the
passivity form) and the hold cap :math:`S^\ast = (\kappa_r/(dt\,\mu_2\,\kappa_0))^{1/(r-1)}`.
Theorem 1 (:func:`~.theory.metric_convergence_time`): with :math:`V = \frac12 s^\top Ms`,
:math:`\dot V \le -k\sqrt{2\mu_1}V^{1/2} - \kappa_0 m_{ref}^{(1-r)/2}(2\mu_1)^{(r+1)/2}
V^{(r+1)/2}` while no torque is at a limit and the cap is inactive. Under the hold,
:math:`dt\,\mu_2\,\gamma \le \kappa + \kappa_r < 2` for every s, so the nominal V decreases at
every sample whatever :math:`\kappa_0`. :math:`\Pi` is the identity without limits; the
simulators give the law the limits they apply (:meth:`set_torque_limits`).

**The surface is a hook** (issue 31): phase 1 (:attr:`surface_row`, :attr:`surface_rows`,
the passivity form's by default) writes s and the feedforward's :math:`\dot q_r, \ddot q_r`,
and :meth:`surface_slope` bounds :math:`\partial s/\partial\dot e`; everything above (the
feedforward, u, :math:`\gamma`, the layer, :math:`\Pi` and its rate box) is this chassis.
The TSMC and FTSMC siblings (:mod:`.terminal_metric`) override only these.

Cost of one call: the passivity form's (one CRBA, two RNEA); the allocation is one comparison per
joint when the torque is inside the box (:func:`~.allocation.project_box`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidGainError
from ..jit import kernel, prange
from ..model.dynamics import Dynamics
from ..validation import in_range
from .allocation import project_box
from .base import Array
from .fixed_tsmc_passivity import FixedTSMCPassivity
from .layer import layer_width, merge_layer_state
from .theory import ConvergenceTime, metric_convergence_time

__all__ = ["FixedTSMCMetric", "metric_phase2", "metric_phase2_rows", "RATE_SHARE"]

#: the share of the robot's torque-rate limit the law's rate box takes (module docstring)
RATE_SHARE = 0.9


@kernel
def metric_phase2(M: Array, nle1: Array, nle2: Array, v: Array, s: Array, qr_dot: Array,
                  qr_ddot: Array, S: Array, L: Array, state: Array, lim: Array,
                  prev: Array, step: Array, off: Array, tau: Array) -> int:
    r"""The law's second phase on one arm (module docstring) into ``tau``.

    Args:
        M: :math:`\hat M(q)` ``(n, n)``, upper triangle read (CRBA's).
        nle1, nle2: ``rnea(q, x1, 0)``, ``rnea(q, x2, 0)`` of
            :func:`~.fixed_tsmc_passivity.passivity_phase1`.
        v, s, qr_dot, qr_ddot: as in :func:`~.fixed_tsmc_passivity.passivity_phase1`.
        S: ``[alpha, beta, delta, kappa0, r, k, beta_M, beta_C, beta_g, beta_d, mu2,
            eps_M, 1/sqrt(m_ref), S_star]``.
        L, state: the boundary layer (:func:`~.layer.layer_width`).
        lim: torque limits ``(n,)`` (inf: none).
        prev: the previous command sent ``(n,)`` [N m] (this law's and ``off``),
            overwritten with this one.
        step: the largest step per period ``(n,)`` [N m] (inf: no rate box).
        off: the torque a wrapper adds after this law ``(n,)`` [N m] (the friction
            feedforward): the box bounds the sum.
        tau: out ``(n,)`` [N m], inside the limits and the rate box.

    Returns:
        The number of joints the allocation put at a bound of its box (0: the law's torque
        was inside).
    """
    n = s.shape[0]
    kappa0, r, k, beta_M, beta_C, beta_g, beta_d, mu2 = (S[3], S[4], S[5], S[6], S[7], S[8],
                                                         S[9], S[10])
    eps_M, w_ref, S_star = S[11], S[12], S[13]
    Ms = np.empty(n)
    sMs = 0.0
    qq = 0.0
    qMq = 0.0
    vv = 0.0
    rr = 0.0
    for i in range(n):
        ms = 0.0
        mq = 0.0
        for j in range(n):
            m_ij = M[i, j] if i <= j else M[j, i]
            ms += m_ij * s[j]
            mq += m_ij * qr_ddot[j]
        Ms[i] = ms
        tau[i] = mq + (1.25 * nle1[i] - 0.25 * nle2[i])  # M q_r_dd + C(q, q_dot) q_r_dot + g
        sMs += s[i] * ms
        qq += qr_ddot[i] * qr_ddot[i]
        qMq += qr_ddot[i] * mq
        vv += v[i] * v[i]
        rr += qr_dot[i] * qr_dot[i]
    u = (k + min(beta_M * math.sqrt(qq), eps_M * math.sqrt(max(qMq, 0.0)))
         + beta_C * math.sqrt(vv) * math.sqrt(rr) + beta_g + beta_d)
    norm = math.sqrt(max(sMs, 0.0))
    den = norm + layer_width(L, u, mu2, state)
    gam = kappa0 * min(norm * w_ref, S_star) ** (r - 1.0) + (u / den if den > 0.0 else 0.0)
    inside = True
    mid = np.zeros(n)  # the box of this law's torque: its centre and half-widths
    half = lim.copy()
    for i in range(n):
        tau[i] -= gam * Ms[i]
        if step[i] < math.inf:  # the rate box about the previous command, inside the limits
            lo = max(-lim[i], prev[i] - step[i])
            hi = min(lim[i], prev[i] + step[i])
            if lo > hi:  # the previous command was past a limit: where the limiter goes
                lo = hi = min(max(min(max(tau[i] + off[i], prev[i] - step[i]),
                                      prev[i] + step[i]), -lim[i]), lim[i])
            mid[i], half[i] = 0.5 * (lo + hi) - off[i], 0.5 * (hi - lo)
        elif lim[i] < math.inf:
            mid[i] = -off[i]
        if abs(tau[i] - mid[i]) > half[i]:
            inside = False
    if inside:
        for i in range(n):
            prev[i] = tau[i] + off[i]
        return 0
    c = tau - mid
    active = project_box(M, c, half, tau)
    for i in range(n):
        tau[i] += mid[i]
        prev[i] = tau[i] + off[i]
    return active


@kernel
def metric_phase2_rows(M: Array, nle1: Array, nle2: Array, v: Array, s: Array, qr_dot: Array,
                       qr_ddot: Array, S: Array, L: Array, state: Array, lim: Array,
                       prev: Array, step: Array, off: Array, tau: Array,
                       active: NDArray[np.int64], chunks: int) -> None:
    """:func:`metric_phase2` on each row of ``(B, n)`` arrays (``prev`` and ``off`` too); ``M``
    ``(B, n, n)``;
    ``active[b]`` the number of joints put at a limit; the rows in ``chunks`` as
    :func:`~.fixed_tsmc_passivity.passivity_phase2_rows`."""
    B = s.shape[0]
    part = np.empty((chunks, state.shape[0]))
    for c in range(chunks):
        part[c, :] = state
    for c in prange(chunks):
        for b in range(c * B // chunks, (c + 1) * B // chunks):
            active[b] = metric_phase2(M[b], nle1[b], nle2[b], v[b], s[b], qr_dot[b],
                                      qr_ddot[b], S, L, part[c], lim, prev[b], step,
                                      off[b], tau[b])
    merge_layer_state(state, part)


class FixedTSMCMetric(FixedTSMCPassivity):
    r"""Fixed TSMC in metric form (module docstring), discontinuous or continuous.

    Takes the passivity form's arguments (:class:`~.fixed_tsmc_passivity.FixedTSMCPassivity`:
    the surface, :math:`\kappa_0, r, k`, the bounds, the layer) and:

    Args:
        nominal: nominal model: :math:`\hat M`, :math:`\hat C`, :math:`\hat g`.
        kappa0: reaching-rate gain :math:`\kappa_0 > 0` of :math:`\gamma_r = \kappa_0
            \min(\|s\|_{\hat M}/\sqrt{m_{ref}}, S^\ast)^{r-1}` [rad^(1-r) s^(r-2)], an
            acceleration-rate gain: the same on every joint.
        m_ref: the inertia [kg m^2] that normalises :math:`\|s\|_{\hat M}` in the reaching
            rate, > 0; default :math:`M_d`, so that ``kappa0`` [rad^(1-r) s^(r-2)] is an
            acceleration-rate gain.
        kappa_r: the cap's hold figure :math:`dt\,\mu_2\,\kappa_0 S^{\ast\,r-1}`, in
            (0, 2 - kappa).
        torque_rate: the robot's torque-rate limit [N m/s], one value or one per joint
            (> 0; None: no rate box): the allocation stays inside :data:`RATE_SHARE` of it.
        **gains: the passivity form's keywords.

    Raises:
        InvalidGainError: a gain out of range, or ``kappa_r`` with ``kappa`` at or past 2.
        InvalidBoundError: see the passivity form.
    """

    name = "fixed-tsmc-metric"

    def __init__(self, nominal: Dynamics, *, m_ref: float | None = None, kappa_r: float = 1.0,
                 torque_rate: Any = None, **gains: Any) -> None:
        super().__init__(nominal, **gains)
        self.m_ref = self.M_d if m_ref is None else in_range("m_ref", m_ref, 0.0, np.inf)
        self.kappa_r = in_range("kappa_r", kappa_r, 0.0, 2.0 - self.kappa)
        self.eps_M = max(1.0 / self.mu1 - 1.0, 1.0 - 1.0 / self.mu2)
        dt = 1e-3 if self.dt is None else self.dt
        # the surface's amplification: s moves by P q_ddot, |P| <= surface_slope() (1 here)
        amp = self.mu2 * self.surface_slope()
        self._S[10] = amp  # the auto layer's figure: dt (u/phi) mu2 P <= kappa
        #: the reaching term's cap on ||s||_M_hat / sqrt(m_ref) [units of s]
        self.S_star = (self.kappa_r / (dt * amp * self.kappa0)) ** (1.0 / (self.r - 1.0))
        self._S = np.concatenate([self._S, [self.eps_M, 1.0 / math.sqrt(self.m_ref),
                                            self.S_star]])
        self.tau_max: Array = np.full(self.n, np.inf)
        #: joints the allocation put at a limit in the last call, per row ``(B,)``
        self.active: NDArray[np.int64] = np.zeros(1, np.int64)
        self.torque_rate = None if torque_rate is None else _rates(torque_rate, self.n)
        #: the largest step of the command per period [N m] ``(n,)`` (inf: none)
        self.step = np.full(self.n, np.inf) if self.torque_rate is None else \
            RATE_SHARE * self.torque_rate * dt
        self._prev: Array | None = None  # the previous command, (n,) or (B, n)
        self._offset: Array | None = None  # what a wrapper adds after this law
        self._record(**self.params, m_ref=self.m_ref, kappa_r=self.kappa_r,
                     **({} if torque_rate is None else {"torque_rate": self.torque_rate}))

    def surface_slope(self) -> float:
        r"""The surface hook's second half: a bound :math:`\bar P` of
        :math:`\|\partial s/\partial\dot e\|` over the covered motion, by which the feedback's
        hold figures scale: the auto layer keeps :math:`dt\,(u/\varphi)\,\mu_2\bar P \le
        \kappa` and the cap :math:`dt\,\mu_2\bar P\,\gamma_r \le \kappa_r`. The surface (20)
        has :math:`\partial s/\partial\dot e = I`: 1. The first half is phase 1
        (:attr:`surface_row`, :attr:`surface_rows`: s, :math:`\dot q_r`, :math:`\ddot q_r`).

        Returns:
            :math:`\bar P` [units of s per rad/s], > 0.
        """
        return 1.0

    def set_torque_limits(self, tau_max: ArrayLike) -> None:
        """The limits the allocation keeps the torque within [N m] ``(n,)`` (inf: none)."""
        lim = np.broadcast_to(np.asarray(tau_max, dtype=float), (self.n,))
        self.tau_max = np.ascontiguousarray(np.where(lim > 0, lim, np.inf))

    def _previous(self, q: Array) -> Array:
        r"""The previous command of each row ``q.shape``: :math:`\hat g(q)` at the first call
        of a run (what the run loop's limiter starts from)."""
        if self._prev is None or self._prev.shape != q.shape:
            self._prev = np.ascontiguousarray(self.nominal.gravity(q), dtype=float)
        return self._prev

    def torque_rows(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array, threads: int = 1) -> None:
        prev = self._previous(q)
        M, nle1, nle2, qr_dot, qr_ddot = self._phase1_rows(q, v, rq, rv, ra, s, threads)
        active = np.empty(q.shape[0], np.int64)
        metric_phase2_rows.variant(threads)(M, nle1, nle2, v, s, qr_dot, qr_ddot, self._S,
                                            self._L, self.layer.state, self.tau_max, prev,
                                            self.step, self._offset_of(q), tau_cmd, active,
                                            threads)
        self.s, self.active = s, active

    def torque_into(self, t: float, q: Array, v: Array, rq: Array, rv: Array, ra: Array,
                    tau_cmd: Array, s: Array) -> None:
        prev = self._previous(q)
        M, nle1, nle2, qr_dot, qr_ddot = self._phase1(q, v, rq, rv, ra, s)
        if self.active.shape != (1,):  # after a batched call
            self.active = np.zeros(1, np.int64)
        self.active[0] = metric_phase2(M, nle1, nle2, v, s, qr_dot, qr_ddot, self._S, self._L,
                                       self.layer.state, self.tau_max, prev, self.step,
                                       self._offset_of(q), tau_cmd)
        self.s = s

    def set_offset(self, offset: Array | None) -> None:
        """The torque a wrapper adds after this law in the next call [N m] (None: none): the
        allocation keeps the sum inside the torque and rate box."""
        self._offset = None if offset is None else np.ascontiguousarray(offset, dtype=float)

    def _offset_of(self, q: Array) -> Array:
        """The offset of this call, ``q``'s shape (zeros when none was set)."""
        off = self._offset
        return off if off is not None and off.shape == q.shape else np.zeros(q.shape)

    def keep_rows(self, rows: NDArray[np.intp]) -> None:
        """The law's state of ``rows``, and their previous commands."""
        super().keep_rows(rows)
        if self._prev is not None and self._prev.ndim == 2:
            self._prev = np.ascontiguousarray(self._prev[rows])

    def reset(self) -> None:
        """Clear the run-time state: the layer's, and the previous command."""
        super().reset()
        self._prev = None

    def convergence_time(self) -> ConvergenceTime:
        """Theorem 1's bound for this law (:func:`~.theory.metric_convergence_time`)."""
        return metric_convergence_time(n=self.n, k=self.k, r=self.r, kappa0=self.kappa0,
                                       K1=self.K1, K2=self.K2, alpha=self.alpha,
                                       beta=self.beta, mu1=self.mu1, m_ref=self.m_ref)


def _rates(value: Any, n: int) -> Array:
    """A torque-rate limit [N m/s] per joint ``(n,)`` from one value or ``n``.

    Raises:
        InvalidGainError: not positive, or not one value or n.
    """
    a = np.asarray(value, dtype=float)
    if a.ndim > 1 or (a.ndim == 1 and a.size != n) or not np.all(a > 0) or np.isnan(a).any():
        raise InvalidGainError(f"torque_rate must be one value > 0 [N m/s] or {n} of them, got "
                               f"{value!r}")
    return np.array(np.broadcast_to(a, (n,)), dtype=float)
