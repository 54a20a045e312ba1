r"""The gain grid of the fixed-time designs, and its least-effort screening.

Theorem 1's times, the hold figures and the effort estimate over :math:`k, K_0` (or
:math:`\kappa_0`), :math:`K_1, K_2` (:mod:`.fixed_time` says which)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..controllers.theory import comparison_time, metric_reaching_coefficients

__all__ = ["GainGrid", "screen_grid", "surface_grid", "layer_time", "EXPONENTS_R",
           "EXPONENTS_BETA"]

_K = np.logspace(-2, 3, 41)      # k
_G = np.logspace(-3, 4, 57)      # g0 (paper's law: K0 = g0 M0) or kappa0
_K12 = np.logspace(-2, 3, 41)    # K1, K2
#: the exponents searched besides the scenario's: r of Sig^r(s), beta of Sig^beta(e)
EXPONENTS_R = (1.2, 1.3, 1.5, 2.0)
EXPONENTS_BETA = (1.2, 1.5, 2.0)
#: the share of the target the gentle fallback's reaching may take (:func:`screen_grid`): on a
#: Kinova at T = 3 s (lab, 0-1 kg, urdf+rate), 0.1 picked k = 4.2, kappa0 = 17.8 (one 1 kg
#: corner of 352 past joint 4's velocity limit at 17 ms), 0.15 k = 2.4, kappa0 = 13.3 (none),
#: 0.2 k = 1.8, kappa0 = 10 (none, but settling in 2.8 s of the 3)
REACH_SHARE = 0.15


def surface_grid(E: float, alpha: float, beta: float, delta: float) -> tuple[Any, Any, Any, Any]:
    """Over the (K1, K2) grid: Te terms' factors, the surface slope factors and s0."""
    K1, K2 = np.meshgrid(_K12, _K12, indexing="ij")
    s_a = max(E, delta) ** alpha if E >= delta else delta ** (alpha - 1) * E
    s0 = K1 * s_a + K2 * E ** beta
    slope = K1 * delta ** (alpha - 1) + beta * K2 * max(E, delta) ** (beta - 1)
    return K1, K2, s0, slope


def layer_time(E: float, alpha: float, beta: float, delta: float, points: int = 200) -> Any:
    r"""Over the (K1, K2) grid: the nominal sliding time [s] from the covered error to the
    layer, :math:`t_\delta = \int_\delta^E de\,/\,(K_1 S_\alpha(e) + K_2 e^\beta)` (the
    surface (20) on one joint; trapezoids on a log grid of ``points`` errors; 0 at
    :math:`E \le \delta`). Where Theorem 1's :math:`T_e` bounds every start, this is the time
    the surface takes from the covered error, which the verified settling follows."""
    K1, K2 = np.meshgrid(_K12, _K12, indexing="ij")
    if E <= delta:
        return np.zeros_like(K1)
    e = np.geomspace(delta, E, points)  # (p,)
    w = 1.0 / (K1[..., None] * e ** alpha + K2[..., None] * e ** beta)  # (41, 41, p)
    return (0.5 * (w[..., 1:] + w[..., :-1]) * np.diff(e)).sum(axis=-1)


Point = tuple[int, int, int, int]


def screen_grid(T: float, Ts: Any, Te: Any, s0: Any, surf: Any, effort: Callable[[Any], Any],
            reach_gain: Any, r: float, dt: float, kappa_h: float, kappa_r: float,
            s_max: float = np.inf, effort_max: float = np.inf, floor: float = 0.0,
            pick: Any = None, reach_max: float = np.inf
            ) -> tuple[tuple[float, Point] | None, float, Point | None]:
    r"""The least-effort grid point meeting ``T`` under the hold limits, the smallest T they
    allow, and the fastest point.

    Args:
        T: the target [s].
        Ts: Theorem 1's reaching time on the (k, g) grid [s].
        Te: Theorem 1's sliding time on the (K1, K2) grid [s].
        s0: the largest :math:`|s_i|` from rest on the (K1, K2) grid.
        surf: the surface slope on the (K1, K2) grid [1/s].
        effort: the effort estimate on the (k, g) grid at one s0 [N m].
        reach_gain: the reaching term's acceleration gain a g on the (k, g) grid.
        r: the reaching exponent.
        dt: control period [s].
        kappa_h: limit of dt x surface slope.
        kappa_r: limit of the reaching term's figure dt a g s0^(r-1).
        s_max: the largest s0 [rad/s]: the surface's velocity :math:`|\dot q_r - \dot q_d|`
            from rest at the covered error stays within the envelope's velocity limits.
        effort_max: the largest gain-dependent effort, the estimate less ``floor`` [N m]:
            the torque a torque-rate limit lets swing within the watchdog's time.
        floor: the part of the effort estimate the bounds set, whatever the gains [N m].
        pick: the sliding time on the (K1, K2) grid [s] the fastest point minimizes, with
            ``Ts`` (None: ``Te``, Theorem 1's T). Given one (e.g. :func:`layer_time`), the
            fastest point's reaching gains are the least effort whose ``Ts`` is at most
            ``reach_max`` [s] (e.g. :data:`REACH_SHARE` of the target), or the surface's
            fastest reaching when it has none that quick: where the surface sets the pace, a
            stronger reaching buys little time and swings torque the rate and velocity limits
            punish.

    Returns:
        ``(effort, (i, j, a, c))`` of the chosen point (None when none meets T), the smallest
        T over the points within the limits (inf when there is none) and the point with the
        least ``Ts + pick`` (None).
    """
    best: tuple[float, Point] | None = None
    smallest, fastest, quickest = np.inf, None, np.inf
    gentle, pick = pick is not None, Te if pick is None else pick
    for i in range(s0.shape[0]):
        for j in range(s0.shape[1]):
            if dt * surf[i, j] > kappa_h or s0[i, j] > s_max:
                continue
            eff = effort(s0[i, j])
            ok = (dt * reach_gain * s0[i, j] ** (r - 1) <= kappa_r) & (eff - floor <= effort_max)
            if not ok.any():
                continue
            T_ij = Ts + Te[i, j]
            smallest = min(smallest, float(np.where(ok, T_ij, np.inf).min()))
            if gentle:  # the least effort that reaches within reach_max
                quick = Ts <= max(reach_max, float(np.where(ok, Ts, np.inf).min()))
                P_ok = np.where(ok & quick, eff, np.inf)
            else:  # the fastest reaching
                P_ok = np.where(ok, T_ij, np.inf)
            if np.isfinite(P_ok.min()):
                a, c = np.unravel_index(int(np.argmin(P_ok)), P_ok.shape)
                if Ts[a, c] + pick[i, j] < quickest:
                    quickest = float(Ts[a, c] + pick[i, j])
                    fastest = (i, j, int(a), int(c))
            meet = ok & (T_ij <= T)
            if meet.any():
                e_m = np.where(meet, eff, np.inf)
                a, c = np.unravel_index(int(np.argmin(e_m)), e_m.shape)
                if best is None or e_m[a, c] < best[0]:
                    best = (float(e_m[a, c]), (i, j, int(a), int(c)))
    return best, smallest, fastest


class GainGrid:
    """Theorem 1's times, the hold figures and the effort over the gain grid, for one law,
    one covered error E and one pair of exponents (r, beta)."""

    def __init__(self, law: str, b: Any, n: int, E: float, alpha: float, beta: float,
                 r: float, delta: float, accel: float) -> None:
        self.law, self.alpha, self.beta, self.r, self.delta = law, alpha, beta, r, delta
        K1, K2, self.s0, self.surf = surface_grid(E, alpha, beta, delta)
        self.Te = (2.0 ** ((1 - alpha) / 2) / ((1 - alpha) * K1)
                   + 2.0 ** ((1 - beta) / 2) * n ** ((beta - 1) / 2) / ((beta - 1) * K2))
        kk, gg = np.meshgrid(_K, _G, indexing="ij")  # (k, g)
        self.gg = gg
        if law == "fixed-tsmc":
            D = np.ones(n) if b.D is None else np.asarray(b.D, float)
            msum = b.m1 + b.m2
            self.K0_of_g = 2.0 / msum * D  # K0 = g M0
            self.Ts = (2.0 / (kk * np.sqrt(msum)) + 2.0 * n ** ((r - 1) / 2)
                       * D.max() ** ((r + 1) / 2) / ((r - 1) * gg * self.K0_of_g.min()
                                                     * msum ** ((r + 1) / 2)))
            self.floor = float(np.sqrt(D.max()) * b.b0 / (1 - b.c))

            def effort(s: Any) -> Any:
                reach = gg * self.K0_of_g.max() * s ** r
                return reach + np.sqrt(D.max()) * (kk + b.b0 + b.c * reach) / (1 - b.c)
            self.reach_gain = accel * gg
        elif law == "fixed-tsmc-passivity":
            q = b.passivity
            b_coef = q.mu1 * (n * q.M_d) ** ((1 - r) / 2) * (2.0 / q.nu) ** ((r + 1) / 2)
            self.Ts = np.sqrt(2.0) / (kk * np.sqrt(q.mu1)) + 2.0 / ((r - 1) * gg * b_coef)
            self.reach_gain = accel * gg
            self.floor = float(np.sqrt(q.M_bar) * (q.beta_g + q.beta_d))

            def effort(s: Any) -> Any:
                return gg * q.M_d * s ** r + np.sqrt(q.M_bar) * (kk + q.beta_g + q.beta_d)
        else:  # the metric form, m_ref = M_d: the cap stays inactive over the covered error
            q = b.passivity
            a_c, b_c = metric_reaching_coefficients(k=kk, kappa0=gg, r=r, mu1=q.mu1,
                                                    m_ref=q.M_d)
            self.Ts = comparison_time(a_c, 0.5, b_c, (r + 1) / 2)
            # ||s||_M_hat / sqrt(m_ref) <= c_s max|s_i| (M_hat <= mu2 M_bar I), and it grows by
            # at most sqrt(mu2/mu1) along the run: the cap's figure at the covered error
            c_s = np.sqrt(q.mu2 * q.M_bar * n / q.M_d) * np.sqrt(q.mu2 / q.mu1)
            self.reach_gain = q.mu2 * c_s ** (r - 1) * gg
            self.floor = float(np.sqrt(q.mu2 * q.M_bar) * (q.beta_g + q.beta_d))

            def effort(s: Any) -> Any:
                return (gg * q.mu2 * q.M_bar * np.sqrt(n) * s * (c_s * s) ** (r - 1)
                        + np.sqrt(q.mu2 * q.M_bar) * (kk + q.beta_g + q.beta_d))
        self.effort = effort

    def gains(self, i: int, j: int, a: int, c: int) -> dict[str, Any]:
        """The constructor keywords of grid point (K1[i], K2[j], k[a], g[c])."""
        out: dict[str, Any] = {"k": float(_K[a]), "K1": float(_K12[i]), "K2": float(_K12[j]),
                               "alpha": self.alpha, "beta": self.beta, "r": self.r,
                               "delta": self.delta, "phi": "auto"}
        g = float(_G[c])
        if self.law == "fixed-tsmc":
            out["K0"] = (g * self.K0_of_g).tolist()
        else:
            out["kappa0"] = g
        return out
