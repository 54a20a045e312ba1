r"""Bounds of what sensing does to the law (velocity and sliding-variable noise, the delay's
effect on the layer), and the sensing-aware boundary layer they give a law
(:func:`sensing_layer`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..controllers.velocity_filter import lowpass_coefficient
from ..exceptions import InvalidArgumentError
from .realism import LEVANT_ACCURACY, Realism

__all__ = ["cutoffs", "position_error_bound", "velocity_noise_bound", "sliding_error_bounds",
           "sliding_noise_bound", "sensing_layer",
           "delayed_kappa", "fit_to_bench"]

Array = NDArray[np.float64]


# ---------------------------------------------------------------------- noise bounds
def cutoffs(filter_cutoff: Any, n: int) -> Array:
    """A controller's velocity filter cutoffs [Hz] per joint ``(n,)``, nan where a joint is not
    filtered: one number for every joint, a list with None (or 0) for an unfiltered joint, or
    None for no filter."""
    if filter_cutoff is None:
        return np.full(n, np.nan)
    raw = np.broadcast_to(np.asarray(filter_cutoff, dtype=object), (n,))
    return np.array([np.nan if x is None or not float(x) > 0 else float(x) for x in raw])


def position_error_bound(realism: Realism, n: int) -> Array:
    r"""A bound :math:`\epsilon_q` [rad or m] per joint ``(n,)`` of the measured position's
    error: half the encoder's quantum :math:`\Delta/2` plus :math:`3\sigma_q` of the noise."""
    Dq = np.zeros(n) if realism.encoder_counts is None else \
        2 * np.pi / np.broadcast_to(np.asarray(realism.encoder_counts, float), (n,))
    return Dq / 2 + 3 * np.broadcast_to(np.asarray(realism.position_noise, float), (n,))


def sliding_error_bounds(realism: Realism, dt: float, *, K1: ArrayLike, alpha: float,
                         delta: float, n: int = 1, filter_cutoff: Any = None) -> Array:
    r"""Per joint ``(n,)``: :math:`|\delta s_i| \le \varepsilon_{v,i} + K_{1,i}\,
    \delta^{\alpha-1}\epsilon_{q,i}` (:func:`sliding_noise_bound` is their weighted norm)."""
    return velocity_noise_bound(realism, dt, n, filter_cutoff) + np.broadcast_to(
        np.asarray(K1, float), (n,)) * delta ** (alpha - 1.0) * position_error_bound(realism, n)


def velocity_noise_bound(realism: Realism, dt: float, n: int = 1,
                         filter_cutoff: Any = None) -> Array:
    r"""A bound :math:`\varepsilon_v` [rad/s] per joint of the velocity estimate's sensing error.

    - ``"true"``: 0.
    - ``"difference"``: with position errors :math:`|\epsilon_k| \le \Delta/2`, the filtered
      difference :math:`\sum_j h_j(\epsilon_{k-j} - \epsilon_{k-j-1})/dt` with
      :math:`h_j = a(1-a)^j` is bounded by :math:`\frac{\Delta}{2 dt}(h_0 + \sum_j |h_j -
      h_{j-1}|) = a\Delta/dt` (the :math:`h_j` decrease to 0).
    - ``"levant"``: :data:`LEVANT_ACCURACY` times :math:`\sqrt{\varepsilon L} + L\,dt`
      with :math:`\varepsilon = \Delta/2`.

    Position noise adds :math:`3\sigma_q` to :math:`\Delta/2` (a 3-sigma bound).

    A controller's own first-order filter of cutoff ``filter_cutoff`` on top
    (:class:`~fixedtime_robot.controllers.velocity_filter.VelocityFilter`) makes the
    estimator's response to the position error the FIR :math:`g = h' * h * (\delta_0 -
    \delta_1)/dt`, and the bound is exact for it: :math:`\varepsilon \sum_j |g_j|`
    (numerically over the taps until they vanish; the bench's filter alone gives
    :math:`a\Delta/dt` again).

    Args:
        realism: the parameters.
        dt: control period [s].
        n: number of joints.
        filter_cutoff: the controller's own low-pass on the estimate [Hz] (one for every
            joint, or per joint with None for an unfiltered one; :func:`cutoffs`), or None.

    Returns:
        ``(n,)``.
    """
    eps = position_error_bound(realism, n)
    if realism.velocity == "true":
        return np.zeros(n)
    if realism.velocity == "difference":
        a = float(lowpass_coefficient(realism.velocity_cutoff, dt))
        cut = cutoffs(filter_cutoff, n)
        out = 2 * a * eps / dt
        for fc in set(cut[np.isfinite(cut)].tolist()):
            a2 = float(lowpass_coefficient(fc, dt))
            taps = int(np.ceil(40.0 / min(a, a2))) + 2  # (1 - a)^taps < e^-40
            j = np.arange(taps)
            h = np.convolve(a * (1 - a) ** j, a2 * (1 - a2) ** j)[:taps]
            g = np.diff(np.concatenate([[0.0], h, [0.0]])) / dt
            out = np.where(cut == fc, eps * float(np.abs(g).sum()), out)
        return out
    L = np.broadcast_to(np.asarray(realism.levant_L, float), (n,))
    # a controller's low-pass (positive impulse response, unit gain) cannot raise it
    return LEVANT_ACCURACY * (np.sqrt(eps * L) + L * dt)


def sliding_noise_bound(realism: Realism, dt: float, *, K1: ArrayLike, alpha: float,
                        delta: float, D: ArrayLike | None = None, n: int = 1,
                        filter_cutoff: Any = None) -> float:
    r"""A bound of :math:`\|\delta s\|_D`, the sensing error of the sliding variable (20).

    With the measured :math:`e^m = e + \epsilon_q`, :math:`\dot e^m = \dot e + \epsilon_v`:
    :math:`\delta s = \epsilon_v + K_1 (S_\alpha(e^m) - S_\alpha(e)) + K_2(\ldots)`. Near the
    surface (:math:`|e| < \delta`) :math:`S_\alpha` is linear with slope
    :math:`\delta^{\alpha-1}` and the :math:`\operatorname{Sig}^\beta` term's slope
    :math:`\beta|e|^{\beta-1}` vanishes, so

    .. math:: |\delta s_i| \le \varepsilon_{v,i} + K_{1,i}\,\delta^{\alpha-1}\varepsilon_{q,i}.

    Args:
        realism: the parameters.
        dt: control period [s].
        K1: the law's K1 (scalar or ``(n,)``).
        alpha: the law's alpha.
        delta: the law's linear-zone width.
        D: the diagonal preconditioner (default ones).
        n: joints.
        filter_cutoff: the controller's own low-pass on the velocity [Hz], or None.

    Returns:
        The bound.
    """
    ds = sliding_error_bounds(realism, dt, K1=K1, alpha=alpha, delta=delta, n=n,
                              filter_cutoff=filter_cutoff)
    w = np.ones(n) if D is None else np.broadcast_to(np.asarray(D, float), (n,))
    return float(np.sqrt(np.sum(w * ds * ds)))


def delayed_kappa(kappa: float, delay: int) -> float:
    r"""The auto layer's loop-gain target under a delay of ``delay`` samples.

    Inside the layer the sampled :math:`s` obeys, to first order,
    :math:`s_{k+1} = s_k - g\,s_{k-d}` with :math:`g = dt\,(u/\varphi)\,m_2`. Its
    characteristic polynomial :math:`z^{d+1} - z^d + g` has every root inside the unit circle
    iff :math:`g < 2\sin(\pi / (2(2d+1)))`: 2 without delay, 1 for one sample, 0.62 for two,
    0.45 for three. Scaling the target by :math:`\sin(\pi/(2(2d+1)))` keeps the margin the
    undelayed design has (:math:`\kappa = 0.8` is 40% of the limit 2; so is 0.4 of 1).

    Args:
        kappa: the undelayed target, in (0, 2).
        delay: samples, >= 0.

    Returns:
        The target for this delay.
    """
    return float(kappa * np.sin(np.pi / (2 * (2 * delay + 1))))


def sensing_layer(controller: Any, realism: Realism | None, eta: float = 1.0,
                  filter_cutoff: Any = None) -> dict[str, float]:
    r"""Make a sliding-mode law's ``phi="auto"`` account for the sensing: noise floor and delay.

    **Noise.** Inside the layer (60) the switching term is the linear gain
    :math:`(u/\varphi) D` on the *measured* :math:`s`; its sensing error :math:`\delta s` then
    enters the torque as :math:`(u/\varphi) D\,\delta s`, whose size relative to the switching
    gain :math:`u` is :math:`\|\delta s\|_D / \varphi`. Keeping that ratio below :math:`\eta`
    needs :math:`\varphi \ge \|\delta s\|_D / \eta` (:func:`sliding_noise_bound`), so the
    floor becomes :math:`\varphi_{\min} = \max(\varphi_{\min}, \|\delta s\|_D/\eta)`. A law
    without a diagonal ``D`` (the passivity form, whose layer is in the :math:`\hat M` norm)
    is weighted by :math:`\operatorname{diag}\hat M` at the neutral pose.

    **Delay.** With the command applied ``d`` samples late, the layer's loop is stable only for
    a smaller gain; :math:`\kappa` becomes :func:`delayed_kappa` of it.

    The auto layer is then :math:`\varphi = \max(\varphi_{\min}, u\,m_2\,dt/\kappa)` with
    both. Laws on the surface (20) with ``phi="auto"`` are changed (their ``layer`` object when
    they have one); other laws, and a fixed ``phi``, are left alone.

    Args:
        controller: the law (changed in place: called once by
            :func:`~fixedtime_robot.sim.build.build_run` on the law it has just built).
        realism: the sensing, or None.
        eta: allowed noise-to-gain ratio, > 0.
        filter_cutoff: the controller's own low-pass on the velocity [Hz] (its
            :class:`~fixedtime_robot.controllers.velocity_filter.VelocityFilter`), or None.

    Returns:
        What was changed (``phi_min``, ``kappa``), empty when nothing was.
    """
    layer = getattr(controller, "layer", None)
    target = layer if hasattr(layer, "phi_min") else controller
    surface = all(hasattr(controller, a) for a in ("K1", "alpha", "delta", "dt", "n"))
    if realism is None or not surface or getattr(target, "phi", None) != "auto":
        return {}
    if not eta > 0:
        raise InvalidArgumentError(f"eta must be > 0, got {eta}")
    D = getattr(controller, "D", None)
    if D is None and hasattr(controller, "nominal"):
        D = np.diagonal(controller.nominal.mass_matrix(np.zeros(controller.n))).copy()
    changed: dict[str, float] = {}
    floor = sliding_noise_bound(realism, controller.dt, K1=controller.K1,
                                alpha=controller.alpha, delta=controller.delta, D=D,
                                n=controller.n, filter_cutoff=filter_cutoff) / eta
    if floor > target.phi_min:
        changed["phi_min"] = floor
    if realism.delay > 0:
        changed["kappa"] = delayed_kappa(target.kappa, realism.delay)
    for obj in {id(controller): controller, id(target): target}.values():
        for key, value in changed.items():
            if hasattr(obj, key):
                setattr(obj, key, value)
    if hasattr(controller, "_params"):
        controller._params.update(changed)
    return changed


def fit_to_bench(controller: Any, realism: Realism | None,
                 compensation: dict[str, Any] | None = None,
                 velocity_filter: Any = None, dt: float | None = None,
                 observer: dict[str, Any] | None = None) -> Any:
    """The law as it runs on a profile's bench: its own velocity filter, its auto layer fitted
    to the sensing through that filter (:func:`sensing_layer`, on the law itself), a
    disturbance observer around them, and the nominal friction in its feedforward.

    Args:
        controller: the law just built (its layer is changed in place).
        realism: the profile, or None.
        compensation: ``{"viscous", "coulomb"[, "velocity", "adaptation", "at"]}`` (a
            :class:`~fixedtime_robot.controllers.friction_feedforward.FrictionFeedforward`),
            or None.
        velocity_filter: the controller's low-pass cutoff [Hz], one or per joint (None for an
            unfiltered joint; a
            :class:`~fixedtime_robot.controllers.velocity_filter.VelocityFilter` at the law's
            period), or None.
        dt: the control period [s] the filter is stepped at (default the law's ``dt``; a law
            without one, e.g. computed torque, needs it given).
        observer: ``{"gain": K_O [1/s], "lowpass": f_r [Hz]}`` (a
            :class:`~fixedtime_robot.controllers.disturbance_observer.DisturbanceObserver`),
            or None.

    Returns:
        The law to run: ``controller``, or it wrapped.
    """
    from ..controllers.disturbance_observer import DisturbanceObserver
    from ..controllers.friction_feedforward import FrictionFeedforward
    from ..controllers.velocity_filter import VelocityFilter

    sensing_layer(controller, realism, filter_cutoff=velocity_filter)
    law, period = controller, controller.dt if dt is None else dt
    if np.isfinite(cutoffs(velocity_filter, controller.n)).any():
        law = VelocityFilter(law, velocity_filter, period)
    if observer:
        law = DisturbanceObserver(law, observer["gain"], observer.get("lowpass"), period)
    if compensation:
        law = FrictionFeedforward(law, compensation["viscous"], compensation["coulomb"],
                                  **{k: compensation[k] for k in ("velocity", "adaptation", "at")
                                     if k in compensation})
    return law
