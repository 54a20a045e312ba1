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

from ..jit import ElementWise, kernel

__all__ = ["s_alpha", "f_alpha", "s_and_f_alpha", "sig", "h_beta", "SlidingSurface",
           "sliding_surface", "s_alpha_scalar", "f_alpha_scalar", "sig_scalar",
           "h_beta_scalar", "sliding_surface_scalar"]


# ---- the one copy of each formula: scalar kernels (numba), used by every law's kernel ----
@kernel
def s_alpha_scalar(x: float, alpha: float, delta: float) -> float:
    r""":math:`s_\alpha(x)` of (13)-(14) for one float: :math:`|x|^{\alpha-1}x` outside
    :math:`|x| < \delta`, :math:`\delta^{\alpha-1}x` inside."""
    ax = abs(x)
    if ax >= delta:
        return ax ** (alpha - 1.0) * x  # |x|^alpha sgn x
    return delta ** (alpha - 1.0) * x


@kernel
def f_alpha_scalar(x: float, alpha: float, delta: float) -> float:
    r""":math:`f_\alpha(x)` of (15)-(16) for one float."""
    ax = abs(x)
    if ax >= delta:
        return alpha * ax ** (alpha - 1.0)
    return delta ** (alpha - 1.0)


@kernel
def sig_scalar(x: float, beta: float) -> float:
    r""":math:`\operatorname{sig}^\beta(x) = |x|^\beta \operatorname{sgn}(x)` of (17) for one
    float; 0 at 0."""
    if x > 0.0:
        return x ** beta
    if x < 0.0:
        return -((-x) ** beta)
    return x * 0.0  # 0 (and nan for nan)


@kernel
def h_beta_scalar(x: float, beta: float) -> float:
    r""":math:`|x|^{\beta-1}`, a diagonal entry of :math:`H_\beta` of (19), for one float."""
    return abs(x) ** (beta - 1.0)


@kernel
def sliding_surface_scalar(e: float, e_dot: float, K1: float, K2: float, alpha: float,
                           beta: float, delta: float) -> tuple[float, float]:
    r"""One joint's :math:`s` of (20) and its rate gain of (23) (see :func:`sliding_surface`).

    :math:`K_2\operatorname{Sig}^\beta(e)` is taken as :math:`K_2 H_\beta(e)\,e`, which
    shares :math:`H_\beta(e)` with the gain.
    """
    h = h_beta_scalar(e, beta)
    s = e_dot + K1 * s_alpha_scalar(e, alpha, delta) + K2 * h * e
    return s, K1 * f_alpha_scalar(e, alpha, delta) + beta * K2 * h


_s_alpha = ElementWise(s_alpha_scalar, 3)
_f_alpha = ElementWise(f_alpha_scalar, 3)
_sig = ElementWise(sig_scalar, 2)
_h_beta = ElementWise(h_beta_scalar, 2)


def s_alpha(x: ArrayLike, alpha: float | ArrayLike, delta: float) -> NDArray[np.float64]:
    r"""The saturated power function :math:`s_\alpha` of (13)-(14), element-wise.

    Linear with slope :math:`\delta^{\alpha-1}` inside :math:`|x| < \delta`, so that it is
    continuous at :math:`\pm\delta` and has a bounded derivative (no singularity at 0).
    Built on :func:`s_alpha_scalar`.

    Args:
        x: input, any shape.
        alpha: exponent, 0 < alpha < 1 (scalar or broadcastable to ``x``).
        delta: width of the linear zone, 0 < delta <= 1.

    Returns:
        Array of the shape of ``x``.
    """
    return _s_alpha(np.asarray(x, dtype=float), alpha, delta)


def f_alpha(x: ArrayLike, alpha: float | ArrayLike, delta: float) -> NDArray[np.float64]:
    r"""The derivative :math:`f_\alpha = ds_\alpha/dx` of (15)-(16), bounded by
    :math:`\delta^{\alpha-1}`; built on :func:`f_alpha_scalar`.

    Args:
        x: input, any shape.
        alpha: exponent, 0 < alpha < 1.
        delta: width of the linear zone, 0 < delta <= 1.

    Returns:
        Array of the shape of ``x``.
    """
    return _f_alpha(np.asarray(x, dtype=float), alpha, delta)


def s_and_f_alpha(x: ArrayLike, alpha: float, delta: float
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r""":math:`s_\alpha(x)` and :math:`f_\alpha(x)` of (13)-(16).

    Args:
        x: input, any shape.
        alpha: exponent, 0 < alpha < 1 (scalar).
        delta: width of the linear zone, 0 < delta <= 1.

    Returns:
        ``(s_alpha(x), f_alpha(x))``, each of the shape of ``x``.
    """
    return s_alpha(x, alpha, delta), f_alpha(x, alpha, delta)


def sig(x: ArrayLike, beta: float | ArrayLike) -> NDArray[np.float64]:
    r"""The signed power :math:`\operatorname{sig}^\beta(x) = |x|^\beta \operatorname{sgn}(x)`
    of (17), element-wise; built on :func:`sig_scalar`.

    Args:
        x: input, any shape.
        beta: exponent, > 0 (scalar or broadcastable to ``x``).

    Returns:
        Array of the shape of ``x``; 0 where ``x`` is 0.
    """
    return _sig(np.asarray(x, dtype=float), beta)


def h_beta(x: ArrayLike, beta: float | ArrayLike) -> NDArray[np.float64]:
    r"""The diagonal of :math:`H_\beta(e) = \operatorname{diag}(|e_i|^{\beta-1})` of (19);
    built on :func:`h_beta_scalar`.

    This is :math:`\frac{d}{dx}\operatorname{sig}^\beta(x) / \beta`, bounded for
    :math:`\beta \ge 1`.

    Args:
        x: input, any shape.
        beta: exponent, >= 1.

    Returns:
        Array of the shape of ``x``.
    """
    return _h_beta(np.asarray(x, dtype=float), beta)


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
    e, e_dot = np.broadcast_arrays(np.asarray(e, dtype=float), np.asarray(e_dot, dtype=float))
    E = np.ascontiguousarray(e).reshape(-1, e.shape[-1])
    Ed = np.ascontiguousarray(e_dot).reshape(E.shape)
    s, gain = np.empty(E.shape), np.empty(E.shape)
    _sliding_surface_rows(E, Ed, np.broadcast_to(np.asarray(K1, float), E.shape[1:]).copy(),
                          np.broadcast_to(np.asarray(K2, float), E.shape[1:]).copy(),
                          float(alpha), float(beta), float(delta), s, gain)
    return SlidingSurface(s.reshape(e.shape), gain.reshape(e.shape))


@kernel
def _sliding_surface_rows(E: NDArray[np.float64], Ed: NDArray[np.float64],
                          K1: NDArray[np.float64], K2: NDArray[np.float64], alpha: float,
                          beta: float, delta: float, s: NDArray[np.float64],
                          gain: NDArray[np.float64]) -> None:
    """:func:`sliding_surface_scalar` over rows ``(B, n)`` into ``s`` and ``gain``."""
    for b in range(E.shape[0]):
        for i in range(E.shape[1]):
            s[b, i], gain[b, i] = sliding_surface_scalar(E[b, i], Ed[b, i], K1[i], K2[i], alpha,
                                                         beta, delta)
