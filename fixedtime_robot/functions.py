r"""The element-wise nonlinear functions of the Fixed TSMC, eqs. (13)-(19).

All functions act element-wise on arrays of any shape and never modify their input.

.. math::

    s_\alpha(x) = \begin{cases} |x|^\alpha \operatorname{sgn}(x) & |x| \ge \delta \\
                                \delta^{\alpha-1} x & |x| < \delta \end{cases}
    \qquad
    f_\alpha(x) = \begin{cases} \alpha |x|^{\alpha-1} & |x| \ge \delta \\
                                \delta^{\alpha-1} & |x| < \delta \end{cases}

    \operatorname{sig}^\beta(x) = |x|^\beta \operatorname{sgn}(x), \qquad
    H_\beta(x) = |x|^{\beta-1}

with :math:`0 < \alpha < 1`, :math:`0 < \delta \le 1` and :math:`\beta > 0`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["s_alpha", "f_alpha", "s_and_f_alpha", "sig", "h_beta", "SlidingSurface",
           "sliding_surface"]


def s_alpha(x: ArrayLike, alpha: float | ArrayLike, delta: float) -> NDArray[np.float64]:
    r"""The saturated power function :math:`s_\alpha` of (13)-(14).

    Linear with slope :math:`\delta^{\alpha-1}` inside :math:`|x| < \delta`, so that it is
    continuous at :math:`\pm\delta` and has a bounded derivative (no singularity at 0).

    Args:
        x: input, any shape.
        alpha: exponent, 0 < alpha < 1 (scalar or broadcastable to ``x``).
        delta: width of the linear zone, 0 < delta <= 1.

    Returns:
        Array of the shape of ``x``.
    """
    x = np.asarray(x, dtype=float)
    ax = np.abs(x)
    outer = np.sign(x) * np.power(np.maximum(ax, delta), alpha)
    inner = np.power(delta, np.asarray(alpha) - 1.0) * x
    return np.where(ax >= delta, outer, inner)


def f_alpha(x: ArrayLike, alpha: float | ArrayLike, delta: float) -> NDArray[np.float64]:
    r"""The derivative :math:`f_\alpha = ds_\alpha/dx` of (15)-(16), bounded by
    :math:`\delta^{\alpha-1}`.

    Args:
        x: input, any shape.
        alpha: exponent, 0 < alpha < 1.
        delta: width of the linear zone, 0 < delta <= 1.

    Returns:
        Array of the shape of ``x``.
    """
    x = np.asarray(x, dtype=float)
    ax = np.abs(x)
    outer = alpha * np.power(np.maximum(ax, delta), np.asarray(alpha) - 1.0)
    inner = np.broadcast_to(np.power(delta, np.asarray(alpha) - 1.0), x.shape)
    return np.where(ax >= delta, outer, inner)


def s_and_f_alpha(x: ArrayLike, alpha: float, delta: float
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r""":math:`s_\alpha(x)` and :math:`f_\alpha(x)` of (13)-(16) in one pass (the controller's
    hot path).

    Args:
        x: input, any shape.
        alpha: exponent, 0 < alpha < 1 (scalar).
        delta: width of the linear zone, 0 < delta <= 1.

    Returns:
        ``(s_alpha(x), f_alpha(x))``, each of the shape of ``x``.
    """
    x = np.asarray(x, dtype=float)
    ax = np.abs(x)
    outer = ax >= delta
    slope = delta ** (alpha - 1.0)
    p = np.power(np.maximum(ax, delta), alpha - 1.0)  # |x|^(alpha-1) outside, delta^.. inside
    s = np.where(outer, p * x, slope * x)  # |x|^alpha sgn x = |x|^(alpha-1) x
    f = np.where(outer, alpha * p, slope)
    return s, f


def sig(x: ArrayLike, beta: float | ArrayLike) -> NDArray[np.float64]:
    r"""The signed power :math:`\operatorname{sig}^\beta(x) = |x|^\beta \operatorname{sgn}(x)`
    of (17).

    Args:
        x: input, any shape.
        beta: exponent, > 0 (scalar or broadcastable to ``x``).

    Returns:
        Array of the shape of ``x``; 0 where ``x`` is 0.
    """
    x = np.asarray(x, dtype=float)
    return np.sign(x) * np.power(np.abs(x), beta)


def h_beta(x: ArrayLike, beta: float | ArrayLike) -> NDArray[np.float64]:
    r"""The diagonal of :math:`H_\beta(e) = \operatorname{diag}(|e_i|^{\beta-1})` of (19).

    This is :math:`\frac{d}{dx}\operatorname{sig}^\beta(x) / \beta`, bounded for
    :math:`\beta \ge 1`.

    Args:
        x: input, any shape.
        beta: exponent, >= 1.

    Returns:
        Array of the shape of ``x``.
    """
    x = np.asarray(x, dtype=float)
    return np.power(np.abs(x), np.asarray(beta) - 1.0)


class SlidingSurface(NamedTuple):
    r"""The sliding variable (20) and the diagonal gain of its rate term.

    Attributes:
        s: :math:`s = \dot e + K_1 S_\alpha(e) + K_2 \operatorname{Sig}^\beta(e)`, shape of e.
        gain: the diagonal of :math:`K_1 F_\alpha(e) + \beta K_2 H_\beta(e)`, so that
            :math:`\dot s = \ddot e + \text{gain}\,\dot e`; (23) cancels
            :math:`\text{gain}\,\dot e` through :math:`M_0`, the passivity form through
            :math:`\ddot q_r = \ddot q_d - \text{gain}\,\dot e`.
    """

    s: NDArray[np.float64]
    gain: NDArray[np.float64]


def sliding_surface(e: NDArray[np.float64], e_dot: NDArray[np.float64],
                    K1: NDArray[np.float64], K2: NDArray[np.float64], alpha: float,
                    beta: float, delta: float) -> SlidingSurface:
    r"""The paper's sliding surface (20) and its rate gain (23): the one copy both laws use.

    .. math::

        s &= \dot e + K_1 S_\alpha(e) + K_2 \operatorname{Sig}^\beta(e)     && (20)\\
        \dot s &= \ddot e + (K_1 F_\alpha(e) + \beta K_2 H_\beta(e))\,\dot e  && (23)

    Args:
        e: tracking error ``(..., n)`` [rad].
        e_dot: its rate, same shape [rad/s].
        K1: diagonal of :math:`K_1` ``(n,)`` > 0.
        K2: diagonal of :math:`K_2` ``(n,)`` > 0.
        alpha: exponent in (0, 1).
        beta: exponent > 1.
        delta: linear-zone width in (0, 1].

    Returns:
        The :class:`SlidingSurface` ``(s, gain)``.
    """
    S, F = s_and_f_alpha(e, alpha, delta)  # S_alpha(e), diag of F_alpha(e)
    abs_e_b1 = np.power(np.abs(e), beta - 1.0)  # diag of H_beta(e)
    s = e_dot + K1 * S + K2 * abs_e_b1 * e  # K2 Sig^beta(e) = K2 |e|^(beta-1) e
    return SlidingSurface(s, K1 * F + beta * K2 * abs_e_b1)
