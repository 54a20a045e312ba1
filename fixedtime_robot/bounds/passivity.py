r"""The passivity form's bounds, evaluated at a batch of samples and estimated.

With :math:`\Delta X = \hat X - X` (nominal minus true), :math:`\hat M = LL^\top` and
:math:`F = L^{-1}` (so :math:`F^\top F = \hat M^{-1}`), the lumped uncertainty of the passivity
form is :math:`\rho = \Delta M\ddot q_r + \Delta C(q,\dot q)\dot q_r + \Delta g - d` and

.. math::

    \|\rho\|_{\hat M^{-1}} = \|F\rho\| \le \beta_M\|\ddot q_r\| + \beta_C\|\dot q\|\|\dot q_r\|
                               + \beta_g + \beta_d

with

.. math::

    \beta_M &\ge \sup_q \|F\,\Delta M(q)\|, &
    \beta_C &\ge \sup_{q,\|x\|=\|y\|=1}\|F\,\Delta C(q,x)y\|
             = \sup_{q,\|u\|=1}\|F\,\Delta C(q,u)u\|, \\
    \beta_g &\ge \sup_q \|F\,\Delta g(q)\|, &
    \beta_d &\ge \sup_q \|F\|\,d_M = \sup_q d_M/\sqrt{\lambda_{\min}(\hat M)} .

The equality for :math:`\beta_C` holds because both models use the Christoffel factorization:
:math:`\Delta C(q,x)y` is symmetric bilinear, and for every unit :math:`z` the scalar form
:math:`z^\top F\Delta C(q,x)y` is then a symmetric matrix in :math:`(x, y)`, whose largest value
over unit :math:`x, y` is taken at :math:`x = \pm y` (``docs/passivity_form.md``). So one velocity
direction per sample suffices, as for the paper's :math:`b_2`.

The proof and the theorem also need

.. math::

    \mu_1 &\le \inf_q\lambda_{\min}(M^{-1}\hat M), & \mu_2 &\ge \sup_q\lambda_{\max}(M^{-1}\hat M),
    & \bar M &\ge \sup_q\lambda_{\max}(M), \\
    M_d &\ge \sup_q\max_i M_{ii}, &
    \nu &\ge \sup_q\lambda_{\max}(\operatorname{diag}(M)^{-1/2} M\operatorname{diag}(M)^{-1/2})
    \;(\le n).

**Uncertainty set** (every body's mass and inertia in :math:`[1-a, 1+a]` times nominal):
:math:`M(\sigma) = A + \sum_b\sigma_b M_b` lies between :math:`M_- = A + (1-a)\sum_b M_b` and
:math:`M_+ = A + (1+a)\sum_b M_b`, both in the set, so
:math:`\mu_1 = \lambda_{\min}(M_+^{-1}\hat M)`,
:math:`\mu_2 = \lambda_{\max}(M_-^{-1}\hat M)`, :math:`\bar M = \lambda_{\max}(M_+)` and
:math:`M_d = \max_i (M_+)_{ii}` are exact at each q. :math:`\beta_M, \beta_C, \beta_g` are norms of
affine functions of :math:`\sigma` (convex), and :math:`\nu` is a supremum of ratios of linear
functions of :math:`\sigma` (quasi-convex): their sup over the box is on a vertex, so the factors
are sampled on vertices only; for up to 7 bodies :math:`\beta_C` and :math:`\beta_g` take the
max over all :math:`2^K` vertices at each sample.

**Payload range** (a point mass :math:`m \in [m_-, m_+]` at a frame,
:mod:`~fixedtime_robot.model.payload`): the true terms gain :math:`m` times a unit point mass's,
:math:`M = \dots + m M_p` with :math:`M_p \succeq 0`. The inertia is bracketed by the two ends,
so :math:`\mu_1, \mu_2, \bar M, M_d` stay exact (:math:`M_-` at :math:`m_-`, :math:`M_+` at
:math:`m_+`); :math:`\beta_M, \beta_C, \beta_g` are norms of affine functions of :math:`m`
(convex) and :math:`\nu` is quasi-convex in it, so each is the larger of its values at the two
ends; :math:`\beta_d` is the nominal model's alone.

**Domain.** Revolute joints are sampled over whole revolutions :math:`[-\pi, \pi]` by default
(M, C, g repeat with period :math:`2\pi`): a large initial error leaves the joint limits, and the
bounds must hold wherever the arm goes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..exceptions import InvalidArgumentError
from ..model.dynamics import Dynamics
from ..model.payload import PayloadRange
from ..model.robots import Robot
from .container import PassivityBounds
from .cost import check_cost
from .sampling import (
    Family,
    Sampler,
    Terms,
    check_estimation,
    evaluate_in_chunks,
    extremes,
    holdout,
    holdout_size,
    plant_family,
    revolution_box,
    running_max,
    worst_level,
)

__all__ = ["PassivityEvaluator", "estimate_passivity", "PASSIVITY_SIGNS"]

Array = NDArray[np.float64]

#: largest number of bodies whose factor-box vertices are enumerated for beta_C and beta_g
_MAX_ENUMERATED = 7

#: quantity -> 1 for a sup, -1 for an inf
PASSIVITY_SIGNS = {"beta_M": 1.0, "beta_C": 1.0, "beta_g": 1.0, "beta_d": 1.0, "mu1": -1.0,
                   "mu2": 1.0, "M_bar": 1.0, "M_d": 1.0, "nu": 1.0}


def _mv(A: Array, x: Array) -> Array:
    return np.einsum("bij,bj->bi", A, x)


class PassivityEvaluator:
    """The passivity quantities at a batch (module docstring).

    Args:
        family: the true plant (known) or the factor family (uncertainty set).
        nominal: the nominal model.
        uncertainty: the ``a`` of the uncertainty set, None in known-plant mode.
    """

    def __init__(self, family: Family, nominal: Dynamics, uncertainty: float | None) -> None:
        self.family, self.nominal, self.a = family, nominal, uncertainty
        K = family.size
        # With up to 2^7 vertices, beta_C and beta_g take their max over every vertex at each q
        # (exact in sigma); otherwise over the sampled vertex.
        self.vertices = None
        if uncertainty is not None and K <= _MAX_ENUMERATED:
            bits = (np.arange(2**K)[:, None] >> np.arange(K)) & 1
            self.vertices = 1.0 + uncertainty * (1.0 - 2.0 * bits)  # (V, K): 1 +- a

    def __call__(self, s: dict[str, Array],
                 keys: Sequence[str] | None = None) -> dict[str, Array]:
        """Every quantity of :data:`PASSIVITY_SIGNS` (``beta_d`` per unit d_M), ``(B,)`` each
        (``keys``: only those, from only their terms)."""
        T0 = Terms(self.family, self.nominal, s)
        a = self.a
        ends = self.family.payload_levels(2)  # convex or quasi-convex in the payload

        def F() -> Array:  # F^T F = M_hat^-1
            return T0.share("F", lambda: np.linalg.inv(np.linalg.cholesky(T0.Mh)))

        def Ft() -> Array:
            return T0.share("Ft", lambda: np.swapaxes(F(), -1, -2))

        def bounds_M() -> tuple[Array, Array]:  # M_lo <= M <= M_hi over the set
            if a is None and self.family.payload is None:
                return T0.M, T0.M
            return T0.bracket(a)

        def beta(hat: Callable[[Terms], Array], true: Callable[[Terms], Array],
                 part: Callable[[Terms], Array], pay: Callable[[Terms], Array]) -> Array:
            def at(T: Terms) -> Array:
                if self.vertices is None:
                    return np.linalg.norm(_mv(F(), hat(T) - true(T)), axis=1)
                # every vertex: F (hat - sum_k sigma_vk X_k - m X_p), (B, V, n); matmul, not
                # einsum (8x)
                err = hat(T)[:, None, :] - np.matmul(self.vertices, part(T))
                if T.mass:
                    err = err - T.mass * pay(T)[:, None, :]
                return np.linalg.norm(np.matmul(err, Ft()), axis=2).max(axis=1)
            return worst_level(T0, ends, at)

        def nu_at(T: Terms) -> Array:
            d = 1.0 / np.sqrt(np.diagonal(T.M, axis1=1, axis2=2))
            return np.linalg.eigvalsh(T.M * d[:, :, None] * d[:, None, :])[:, -1]

        # eigenvalues of M_hat^-1 M are those of F M F^T; mu = 1 / them
        quantities: dict[str, Callable[[], Array]] = {
            "beta_M": lambda: worst_level(T0, ends, lambda T: np.linalg.norm(
                F() @ (T.Mh - T.M), ord=2, axis=(1, 2))),
            "beta_C": lambda: beta(lambda T: T.Chu, lambda T: T.Cu, lambda T: T.Cub,
                                   lambda T: T.Cup),
            "beta_g": lambda: beta(lambda T: T.gh, lambda T: T.g, lambda T: T.gb,
                                   lambda T: T.gp),
            "beta_d": lambda: 1.0 / np.sqrt(np.linalg.eigvalsh(T0.Mh)[:, 0]),
            "mu1": lambda: 1.0 / np.linalg.eigvalsh(F() @ bounds_M()[1] @ Ft())[:, -1],
            "mu2": lambda: 1.0 / np.linalg.eigvalsh(F() @ bounds_M()[0] @ Ft())[:, 0],
            "M_bar": lambda: np.linalg.eigvalsh(bounds_M()[1])[:, -1],
            "M_d": lambda: np.diagonal(bounds_M()[1], axis1=1, axis2=2).max(axis=1),
            "nu": lambda: worst_level(T0, ends, nu_at),
        }
        return {k: quantities[k]() for k in (quantities if keys is None else keys)}


def _sampler(plant: Robot, family: Family, uncertainty: float | None, domain: str,
             seed: int) -> Sampler:
    if domain == "revolutions":
        lo, hi = revolution_box(plant)
    elif domain == "limits":
        lo, hi = plant.position_limits
    else:
        raise InvalidArgumentError(f"domain must be 'revolutions' or 'limits', got {domain!r}")
    return Sampler(lo, hi, np.zeros(plant.n), family.size, uncertainty, seed, interior=False)


def estimate_passivity(
    plant: Robot,
    nominal: pin.Model | None = None,
    *,
    uncertainty: float | None = None,
    disturbance_bound: float = 0.0,
    samples: int = 4096,
    seed: int = 0,
    margin: float = 0.05,
    refine: int = 4,
    holdout_samples: int | str = 20_000,
    threads: int = 2,
    domain: str = "revolutions",
    payload: PayloadRange | None = None,
) -> PassivityBounds:
    """Estimate beta_M, beta_C, beta_g, beta_d, mu1, mu2, M_bar, M_d and nu by sampling.

    Args:
        plant: the robot: the true plant (known-plant mode) or the nominal model (uncertainty
            set).
        nominal: the nominal model (known-plant mode).
        uncertainty: the ``a`` of the uncertainty set; selects that mode.
        disturbance_bound: d_M >= 0 [N m].
        samples: Sobol samples (rounded up to a power of 2).
        seed: seed of the sequences (the hold-out uses ``seed + 1``).
        margin: relative margin, applied to every quantity in its conservative direction
            (sups times ``1 + margin``, mu1 divided by it; nu capped at n).
        refine: local searches per quantity from its worst samples (0 = none).
        holdout_samples: fresh uniform samples for the violation check (0 = none; ``"auto"``:
            :func:`~fixedtime_robot.bounds.sampling.holdout_size` of ``samples``).
        threads: threads for the batched Pinocchio calls.
        domain: ``"revolutions"`` (revolute joints over [-pi, pi]) or ``"limits"``.
        payload: a payload range the true plant may carry (module docstring), or None.

    Returns:
        The :class:`~fixedtime_robot.bounds.container.PassivityBounds`.

    Raises:
        InvalidArgumentError: bad arguments.
    """
    check_estimation(samples, margin, disturbance_bound)
    holdout_samples = holdout_size(samples) if holdout_samples == "auto" else holdout_samples
    check_cost(plant.model.nv, samples, holdout_samples, "the passivity form's bounds")
    family, nominal_dyn, _ = plant_family(plant, nominal, uncertainty, threads, payload)
    sampler = _sampler(plant, family, uncertainty, domain, seed)
    ev = PassivityEvaluator(family, nominal_dyn, uncertainty)
    N = 1 << int(np.ceil(np.log2(samples)))
    s = sampler.sobol(N, seed)
    label = f"bounds {plant.name}: passivity"
    r = evaluate_in_chunks(ev, s, label=f"{label} sampling")
    found = extremes(ev, sampler, s, r, PASSIVITY_SIGNS, refine, label=f"{label} refining")
    raw, gain = dict(found.raw), found.gain
    f = 1.0 + margin
    n = plant.n
    reported = {k: (v / f if PASSIVITY_SIGNS[k] < 0 else v * f) for k, v in raw.items()}
    reported["nu"] = min(reported["nu"], float(n))
    reported["beta_d"] = reported["beta_d"] * disturbance_bound
    diagnostics: dict[str, Any] = {
        "mode": "known-plant" if uncertainty is None else "uncertainty-set",
        "uncertainty": uncertainty, "samples": N, "seed": seed, "margin": margin,
        "disturbance_bound": disturbance_bound,
        "payload": None if payload is None else payload.to_dict(),
        "q_lower": sampler.lo.tolist(), "q_upper": sampler.hi.tolist(),
        "running_max": {k: running_max(r[k], sign) for k, sign in PASSIVITY_SIGNS.items()},
        "refine_gain": gain,
        "refined_max": found.refined,
    }
    raw_out = dict(raw)
    raw_out["beta_d"] = raw["beta_d"] * disturbance_bound
    bounds = PassivityBounds(**reported, domain=domain, raw=raw_out, diagnostics=diagnostics)
    if holdout_samples:
        bounds.diagnostics["holdout"] = verify_passivity(
            bounds, plant, nominal, uncertainty=uncertainty, samples=holdout_samples,
            seed=seed + 1, threads=threads, payload=payload, _prepared=(ev, sampler))
    return bounds


def verify_passivity(bounds: PassivityBounds, plant: Robot, nominal: pin.Model | None = None,
                     *, uncertainty: float | None = None, samples: int = 100_000, seed: int = 1,
                     threads: int = 2, payload: PayloadRange | None = None,
                     _prepared: tuple[Any, Sampler] | None = None) -> dict[str, Any]:
    """Check passivity bounds on fresh uniform samples (independent of the estimation's).

    Args:
        bounds: the bounds to check.
        plant: the robot (true plant, or nominal in uncertainty-set mode).
        nominal: the nominal model (known-plant mode).
        uncertainty: the uncertainty set's ``a`` (None: known plant).
        samples: fresh samples.
        seed: seed of the generator.
        threads: threads for the batched calls.
        payload: the payload range the bounds cover (default: the one their diagnostics
            record).

    Returns:
        ``{"samples", "violations": {quantity: count}, "violations_total", "worst_ratio"}``;
        ``beta_d`` is checked per unit d_M when d_M = 0.
    """
    if _prepared is None:
        if payload is None and bounds.diagnostics.get("payload"):
            payload = PayloadRange.from_dict(bounds.diagnostics["payload"])
        family, nominal_dyn, _ = plant_family(plant, nominal, uncertainty, threads, payload)
        ev: Any = PassivityEvaluator(family, nominal_dyn, uncertainty)
        sampler = _sampler(plant, family, uncertainty, bounds.domain, seed)
    else:
        ev, sampler = _prepared
    d_M = bounds.diagnostics.get("disturbance_bound", 0.0)
    limits = {k: (getattr(bounds, k), sign) for k, sign in PASSIVITY_SIGNS.items()}
    if d_M > 0:
        limits["beta_d"] = (bounds.beta_d / d_M, 1.0)
    else:
        del limits["beta_d"]
    if bounds.nu >= plant.n:  # capped at n, which always holds
        del limits["nu"]
    return holdout(ev, sampler, limits, samples, seed,
                   label=f"bounds {plant.name}: passivity hold-out")
