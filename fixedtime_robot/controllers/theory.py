r"""Theorem 1: the a-priori bound on the convergence time, (38)-(40).

.. math::

    T &\le T_s + T_e \\
    T_s &= \frac{2}{k\sqrt{m_1+m_2}}
        + \frac{2\, n^{(r-1)/2}\, d_{\max}^{(r+1)/2}}{(r-1)\,\lambda(K_0)\,(m_1+m_2)^{(r+1)/2}}
        && \text{(reaching } s = 0\text{)} \\
    T_e &= \frac{2^{(1-\alpha)/2}}{(1-\alpha)\,\lambda(K_1)}
        + \frac{2^{(1-\beta)/2}\, n^{(\beta-1)/2}}{(\beta-1)\,\lambda(K_2)}
        && (\|e\| \le \delta)

with :math:`\lambda(K)` the smallest diagonal entry and :math:`d_{\max}` the largest entry of the
preconditioner :math:`D` (1 for the paper's law). Both terms follow from Lemma 1,
:math:`T \le \frac{1}{a(1-p)} + \frac{1}{b(q-1)}` for :math:`\dot V \le -aV^p - bV^q`, applied to
(49) and (56). The printed :math:`T_e` term for :math:`K_2` is garbled in the paper; this is the
form (56) gives. The theorem assumes the discontinuous law and no torque saturation.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidBoundError
from ..validation import in_range, positive_diagonal

__all__ = ["ConvergenceTime", "convergence_time", "passivity_convergence_time", "sliding_time",
           "PASSIVITY_SURFACE", "fixed_time_sliding_time", "comparison_time",
           "metric_reaching_coefficients", "metric_convergence_time"]

#: The passivity form's default surface (20): the defaults of its constructor's K1, K2, alpha and
#: beta, and the surface the baselines' sliding phase is matched to.
PASSIVITY_SURFACE: dict[str, float] = {"K1": 10.0, "K2": 8.0, "alpha": 0.5, "beta": 1.2}


class ConvergenceTime(NamedTuple):
    """Theorem 1's bound.

    Attributes:
        Ts: time to reach s = 0 [s].
        Te: time from s = 0 to ||e|| <= delta [s].
        T: Ts + Te [s].
    """

    Ts: float
    Te: float
    T: float


def convergence_time(
    *,
    n: int,
    k: float,
    r: float,
    K0: ArrayLike,
    K1: ArrayLike,
    K2: ArrayLike,
    alpha: float,
    beta: float,
    m1: float,
    m2: float,
    D: ArrayLike | None = None,
) -> ConvergenceTime:
    """Theorem 1's fixed-time bound for the given gains and bounds.

    Args:
        n: number of joints.
        k: reaching gain > 0.
        r: exponent > 1.
        K0: positive diagonal gain, ``(n,)`` or scalar.
        K1: positive diagonal gain.
        K2: positive diagonal gain.
        alpha: exponent in (0, 1).
        beta: exponent > 1.
        m1: lower inverse-inertia bound > 0.
        m2: upper inverse-inertia bound >= m1.
        D: diagonal preconditioner (default ones).

    Returns:
        The :class:`ConvergenceTime`; it does not depend on the initial state.

    Raises:
        InvalidGainError: a gain out of range.
        InvalidBoundError: m1 <= 0 or m2 < m1.
    """
    if not (m1 > 0 and m2 >= m1):
        raise InvalidBoundError(f"need 0 < m1 <= m2, got m1 = {m1}, m2 = {m2}")
    k = in_range("k", k, 0.0, np.inf)
    r = in_range("r", r, 1.0, np.inf)
    k0 = positive_diagonal("K0", K0, n).min()
    d_max = 1.0 if D is None else float(positive_diagonal("D", D, n).max())
    msum = m1 + m2
    Ts = 2.0 / (k * np.sqrt(msum)) + 2.0 * n ** ((r - 1) / 2) * d_max ** ((r + 1) / 2) / (
        (r - 1) * k0 * msum ** ((r + 1) / 2))
    Te = sliding_time(n=n, K1=K1, K2=K2, alpha=alpha, beta=beta)
    return ConvergenceTime(float(Ts), float(Te), float(Ts + Te))


def sliding_time(*, n: int, K1: ArrayLike, K2: ArrayLike, alpha: float, beta: float) -> float:
    r"""Theorem 1's :math:`T_e`: from :math:`s = 0` to :math:`\|e\| \le \delta`, (56).

    .. math:: T_e = \frac{2^{(1-\alpha)/2}}{(1-\alpha)\lambda(K_1)}
              + \frac{2^{(1-\beta)/2} n^{(\beta-1)/2}}{(\beta-1)\lambda(K_2)}

    The same for both laws: they share the surface (20).

    Args:
        n: number of joints.
        K1: positive diagonal gain.
        K2: positive diagonal gain.
        alpha: exponent in (0, 1).
        beta: exponent > 1.

    Returns:
        :math:`T_e` [s].

    Raises:
        InvalidGainError: a gain out of range.
    """
    alpha = in_range("alpha", alpha, 0.0, 1.0)
    beta = in_range("beta", beta, 1.0, np.inf)
    k1 = positive_diagonal("K1", K1, n).min()
    k2 = positive_diagonal("K2", K2, n).min()
    return float(2.0 ** ((1 - alpha) / 2) / ((1 - alpha) * k1) + 2.0 ** ((1 - beta) / 2) * n ** (
        (beta - 1) / 2) / ((beta - 1) * k2))


def passivity_convergence_time(
    *,
    n: int,
    k: float,
    r: float,
    kappa0: float,
    K1: ArrayLike,
    K2: ArrayLike,
    alpha: float,
    beta: float,
    mu1: float,
    M_d: float,
    nu: float | None = None,
) -> ConvergenceTime:
    r"""Theorem 1's bound for the passivity form (``docs/passivity_form.md``).

    With :math:`V = \frac12 s^\top M(q) s` (true M),
    :math:`\dot V \le -k\sqrt{2\mu_1 V} - b V^{(r+1)/2}` and Lemma 1 give

    .. math::

        T_s = \frac{\sqrt2}{k\sqrt{\mu_1}} + \frac{2}{(r-1)\,b}, \qquad
        b = \kappa_0\,\mu_1\,(n M_d)^{(1-r)/2}\,(2/\nu)^{(r+1)/2},

    and :math:`T_e` as Theorem 1 (:func:`sliding_time`). :math:`\nu \le n` bounds
    :math:`\lambda_{\max}(\operatorname{diag}(M)^{-1/2} M \operatorname{diag}(M)^{-1/2})`;
    SPEC's constant is :math:`\nu = n`, and a sampled :math:`\nu` shortens the second term of
    :math:`T_s` by the factor :math:`(\nu/n)^{(r+1)/2}`.

    Args:
        n: number of joints.
        k: reaching gain > 0.
        r: exponent > 1.
        kappa0: reaching gain of :math:`K_0(q) = \kappa_0\operatorname{diag}\hat M(q)`, > 0.
        K1: positive diagonal gain.
        K2: positive diagonal gain.
        alpha: exponent in (0, 1).
        beta: exponent > 1.
        mu1: lower bound of :math:`\lambda(M^{-1}\hat M)`, > 0.
        M_d: upper bound of :math:`\max_i M_{ii}(q)`, > 0.
        nu: the constant :math:`\nu` in [1, n]; default n.

    Returns:
        The :class:`ConvergenceTime`.

    Raises:
        InvalidGainError: a gain out of range.
        InvalidBoundError: mu1 <= 0, M_d <= 0 or nu outside [1, n].
    """
    if not (mu1 > 0 and M_d > 0):
        raise InvalidBoundError(f"need mu1 > 0 and M_d > 0, got mu1 = {mu1}, M_d = {M_d}")
    nu = float(n) if nu is None else float(nu)
    if not 1.0 <= nu <= n * (1 + 1e-12):
        raise InvalidBoundError(f"nu must be in [1, n = {n}], got {nu}")
    k = in_range("k", k, 0.0, np.inf)
    r = in_range("r", r, 1.0, np.inf)
    kappa0 = in_range("kappa0", kappa0, 0.0, np.inf)
    b = kappa0 * mu1 * (n * M_d) ** ((1 - r) / 2) * (2.0 / nu) ** ((r + 1) / 2)
    Ts = np.sqrt(2.0) / (k * np.sqrt(mu1)) + 2.0 / ((r - 1) * b)
    Te = sliding_time(n=n, K1=K1, K2=K2, alpha=alpha, beta=beta)
    return ConvergenceTime(float(Ts), float(Te), float(Ts + Te))


def fixed_time_sliding_time(n: int) -> float:
    r"""Theorem 1's :math:`T_e` [s] of the passivity form's default surface
    (:data:`PASSIVITY_SURFACE`) on ``n`` joints: what the baselines' surfaces are matched to
    (:meth:`~fixedtime_robot.controllers.smc.NominalInertiaSMC.from_bounds`)."""
    return sliding_time(n=n, **PASSIVITY_SURFACE)


def comparison_time(a: ArrayLike, p: float, b: ArrayLike, q: float) -> NDArray[np.float64]:
    r"""The time the comparison equation :math:`\dot W = -aW^p - bW^q` (:math:`0 < p < 1 <
    q`) takes to reach 0 from any :math:`W(0)`: its exact integral, uniform in :math:`W(0)`,

    .. math:: T^\ast = \int_0^\infty \frac{dW}{aW^p + bW^q}
              = \frac{\pi}{(q - p)\sin(\pi(1 - p)/(q - p))}\,
                a^{-(q-1)/(q-p)}\,b^{-(1-p)/(q-p)},

    by :math:`W = (a/b)^{1/(q-p)}x` and :math:`\int_0^\infty x^{s-1}/(1 + x^w)\,dx =
    \pi/(w\sin(\pi s/w))`. It is below Lemma 1's :math:`1/(a(1-p)) + 1/(b(q-1))`, which
    bounds each term apart. By the comparison lemma, any V with :math:`\dot V \le -aV^p -
    bV^q` reaches 0 by then.

    Args:
        a: coefficient > 0 (array or scalar).
        p: exponent in (0, 1).
        b: coefficient > 0 (array or scalar).
        q: exponent > 1.

    Returns:
        :math:`T^\ast` [s], the broadcast shape of ``a`` and ``b``.
    """
    w = q - p
    return (np.pi / (w * np.sin(np.pi * (1.0 - p) / w))
            * np.asarray(a, float) ** (-(q - 1.0) / w) * np.asarray(b, float) ** (-(1.0 - p) / w))


def metric_reaching_coefficients(*, k: ArrayLike, kappa0: ArrayLike, r: float, mu1: float,
                                 m_ref: float) -> tuple[Any, Any]:
    r"""The coefficients of :math:`\dot V \le -aV^{1/2} - bV^{(r+1)/2}` for ``fixed-tsmc-metric``
    (``docs/passivity_form.md``, "the metric form", step 6):

    .. math:: a = k\sqrt{2\mu_1}, \qquad b = \kappa_0\, m_{ref}^{(1-r)/2}\,(2\mu_1)^{(r+1)/2}.

    Returns:
        ``(a, b)``, the broadcast shapes of ``k`` and ``kappa0``.
    """
    a = np.asarray(k, float) * np.sqrt(2.0 * mu1)
    b = np.asarray(kappa0, float) * m_ref ** ((1.0 - r) / 2.0) * (2.0 * mu1) ** ((r + 1.0) / 2.0)
    return a, b


def metric_convergence_time(*, n: int, k: float, r: float, kappa0: float, K1: ArrayLike,
                            K2: ArrayLike, alpha: float, beta: float, mu1: float,
                            m_ref: float) -> ConvergenceTime:
    r"""Theorem 1's bound for ``fixed-tsmc-metric``: :math:`T_s` the exact comparison time
    (:func:`comparison_time`) of :func:`metric_reaching_coefficients`, :math:`T_e` as Theorem 1
    (:func:`sliding_time`). Premise: no torque at a limit and the reaching cap inactive
    (``docs/passivity_form.md``).

    Raises:
        InvalidGainError: a gain out of range.
        InvalidBoundError: mu1 <= 0 or m_ref <= 0.
    """
    if not (mu1 > 0 and m_ref > 0):
        raise InvalidBoundError(f"need mu1 > 0 and m_ref > 0, got mu1 = {mu1}, m_ref = {m_ref}")
    k = in_range("k", k, 0.0, np.inf)
    r = in_range("r", r, 1.0, np.inf)
    kappa0 = in_range("kappa0", kappa0, 0.0, np.inf)
    a, b = metric_reaching_coefficients(k=k, kappa0=kappa0, r=r, mu1=mu1, m_ref=m_ref)
    Ts = float(comparison_time(a, 0.5, b, (r + 1.0) / 2.0))
    Te = sliding_time(n=n, K1=K1, K2=K2, alpha=alpha, beta=beta)
    return ConvergenceTime(Ts, Te, Ts + Te)
