r"""How fast a model-based law may be on an arm: the hold's limit and the torque limits' limit.

Both are used by the baselines' :meth:`from_bounds` (computed torque, its integral form, and
the arm-scaled TSMC/FTSMC), so that each gets the highest bandwidth the arm allows.

**The hold.** With the nominal inverse dynamics a model-based law closes, per direction of
:math:`M^{-1}\hat M` (eigenvalue :math:`\mu \in [\mu_1, \mu_2]`), the loop
:math:`\ddot e = -\mu\,(K_p e + K_d\dot e\,[+ K_i z])` on a double integrator held for
:math:`dt`. Its exact zero-order-hold discretisation is
:math:`x_{k+1} = (A - \mu B K)\,x_k` with :math:`A = [[1, dt], [0, 1]]`,
:math:`B = [dt^2/2, dt]` (and :math:`z_{k+1} = z_k + dt\,e_k`). :func:`hold_bandwidth` is the
largest :math:`\omega` (gains :math:`K = c\,\omega^{j}`) whose spectral radius stays below
``radius`` for every :math:`\mu \in [\mu_1, g_m\mu_2]` (gain margin :math:`g_m`).

**The torque limits.** At the initial offset :math:`e_0` on every joint, from rest, the
feedback asks for :math:`\hat M(q)\,c_p\omega^2 e_0` on top of the gravity feed-forward
:math:`\hat g(q)`. :func:`torque_bandwidth` is the largest :math:`\omega` with
:math:`c_p\omega^2 e_0\sum_j|\hat M_{ij}(q)| \le \tau_{\max,i} - |\hat g_i(q)|` on every joint,
at the median of sampled configurations (a saturated start couples the joints through
:math:`M^{-1}` and can destabilise the held loop). It is 8-14 rad/s for three poles and
10-20 rad/s for the PD on the bundled arms; the laws tolerate a brief saturated start and are
placed above it (``ComputedTorque.from_bounds``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..model.dynamics import Dynamics
from ..validation import in_range

if TYPE_CHECKING:
    from ..bounds import Bounds

__all__ = ["hold_bandwidth", "held_radius", "torque_bandwidth"]


def held_radius(omega: float, dt: float, coeffs: Sequence[float], mu: float) -> float:
    """Spectral radius of the held loop (module docstring) with gains
    ``coeffs[j] * omega**(len(coeffs) - j)`` and the gain spread ``mu``."""
    a = dt * dt / 2.0
    k = [c * omega ** (len(coeffs) - j) for j, c in enumerate(coeffs)]
    if len(coeffs) == 2:  # [Kp, Kd] on x = [e, e_dot]
        Kp, Kd = k
        A = np.array([[1.0 - mu * a * Kp, dt - mu * a * Kd],
                      [-mu * dt * Kp, 1.0 - mu * dt * Kd]])
    else:  # [Ki, Kp, Kd] on x = [z, e, e_dot]
        Ki, Kp, Kd = k
        A = np.array([[1.0, dt, 0.0],
                      [-mu * a * Ki, 1.0 - mu * a * Kp, dt - mu * a * Kd],
                      [-mu * dt * Ki, -mu * dt * Kp, 1.0 - mu * dt * Kd]])
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def hold_bandwidth(dt: float, coeffs: Sequence[float], mu1: float = 1.0, mu2: float = 1.0, *,
                   gain_margin: float = 2.0, radius: float = 0.95) -> float:
    r"""The largest :math:`\omega` [rad/s] the zero-order hold allows (module docstring).

    Args:
        dt: control period [s].
        coeffs: ``[1, 2]`` (PD, :math:`K_p = \omega^2, K_d = 2\omega`) or ``[1, 3, 3]``
            (three poles at :math:`-\omega`: :math:`K_i, K_p, K_d`).
        mu1, mu2: the range of :math:`\lambda(M^{-1}\hat M)`.
        gain_margin: the loop must stay inside ``radius`` up to ``gain_margin * mu2``.
        radius: the largest spectral radius allowed (< 1: a decay margin per sample).

    Returns:
        :math:`\omega` [rad/s].
    """
    mus = np.linspace(mu1, gain_margin * mu2, 9)
    lo, hi = 0.0, 2.0 / dt
    for _ in range(60):  # bisection on the first omega that leaves the radius
        mid = 0.5 * (lo + hi)
        if all(held_radius(mid, dt, coeffs, mu) <= radius for mu in mus):
            lo = mid
        else:
            hi = mid
    return lo


def torque_bandwidth(nominal: Dynamics, e0: float, c_p: float = 1.0, *, samples: int = 256,
                     seed: int = 0) -> float:
    r"""The largest :math:`\omega` [rad/s] whose feedback at the offset ``e0`` stays within the
    effort limits left after gravity (module docstring); inf without limits.

    Args:
        nominal: the nominal model (its URDF effort limits and joint limits).
        e0: initial offset [rad] on every joint.
        c_p: :math:`K_p = c_p\omega^2`.
        samples: configurations sampled in the joint limits (the median one is taken).
        seed: seed of the sample.

    Returns:
        :math:`\omega` [rad/s].
    """
    model = nominal.model
    lim = np.asarray(model.effortLimit, float)
    lim = np.where(lim > 0, lim, np.inf)
    if not np.isfinite(lim).any():
        return float("inf")
    lo = np.maximum(np.asarray(model.lowerPositionLimit, float)[:nominal.n], -np.pi)
    hi = np.minimum(np.asarray(model.upperPositionLimit, float)[:nominal.n], np.pi)
    bad = ~(hi > lo)
    lo, hi = np.where(bad, -np.pi, lo), np.where(bad, np.pi, hi)
    q = np.random.default_rng(seed).uniform(lo, hi, size=(samples, nominal.n))
    M = nominal.mass_matrix(q)
    g = np.abs(nominal.gravity(q))
    budget = np.maximum(lim - g, 0.1 * lim)  # (samples, n)
    rows = np.abs(M).sum(axis=2)
    return float(np.sqrt(np.median(np.min(budget / (c_p * e0 * rows), axis=1))))


def bandwidth(nominal: Dynamics, bounds: Bounds, dt: float | None, kappa_omega: float,
              coeffs: list[float]) -> float:
    r""":math:`\omega = \min(\omega_{\mathrm{hold}}, \kappa_\omega/dt)` [rad/s] of
    :meth:`ComputedTorque.from_bounds` (``coeffs`` ``[1, 2]`` PD, ``[1, 3, 3]`` PID);
    :math:`\omega_{\mathrm{hold}}` alone for an arm whose URDF gives no effort limits (no
    torque limit binds then)."""
    kappa_omega = in_range("kappa_omega", kappa_omega, 0.0, 1.0)
    dt = 1e-3 if dt is None else float(dt)
    p = bounds.passivity
    mu1, mu2 = (p.mu1, p.mu2) if p is not None else (1.0, 1.0)
    omega = hold_bandwidth(dt, coeffs, mu1, mu2)
    limits = np.asarray(nominal.model.effortLimit, float)
    return min(omega, kappa_omega / dt) if np.any(limits > 0) else omega
