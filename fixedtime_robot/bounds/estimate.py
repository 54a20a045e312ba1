"""Estimate every law's bounds in one call, and check them on fresh samples.

:func:`estimate_bounds` always estimates the paper's law's and the baselines' quantities
(:mod:`.paper`); the passivity form's (:mod:`.passivity`) only when a law that needs them is
named in ``laws``, so that the paper's runs do not pay for them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import InvalidArgumentError, InvalidBoundError
from ..model.payload import PayloadRange
from ..model.robots import Robot
from .container import Bounds
from .cost import check_cost
from .paper import PAPER_QUANTITIES, PaperEvaluator
from .passivity import estimate_passivity, verify_passivity
from .preconditioner import choose_preconditioner
from .sampling import (
    Sampler,
    check_estimation,
    evaluate_in_chunks,
    extremes,
    holdout,
    holdout_size,
    plant_family,
    running_max,
)

__all__ = ["estimate_bounds", "verify_bounds", "with_passivity", "resolve_holdout",
           "PASSIVITY_LAWS"]

#: laws that need the passivity quantities
PASSIVITY_LAWS = frozenset({"fixed-tsmc-passivity", "fixed-tsmc-metric", "tsmc-metric",
                            "ftsmc-metric"})


def estimate_bounds(
    plant: Robot,
    nominal: pin.Model | None = None,
    *,
    uncertainty: float | None = None,
    D: Any = None,
    disturbance_bound: float = 0.0,
    samples: int = 4096,
    seed: int = 0,
    margin: float = 0.05,
    refine: int = 4,
    holdout: int | str = 20_000,
    threads: int = 2,
    laws: Sequence[str] = ("fixed-tsmc",),
    payload: PayloadRange | None = None,
) -> Bounds:
    """Estimate m1, m2, c, b0, b2 (Fixed TSMC), b0, b1, b2 (baselines) and, if asked, the
    passivity form's quantities, by sampling.

    Args:
        plant: the robot. In known-plant mode its model is the true plant; in uncertainty-set
            mode it is the nominal model.
        nominal: the nominal model (known-plant mode); required unless ``uncertainty`` is set.
        uncertainty: the ``a`` of the uncertainty set ``[1 - a, 1 + a]`` on every body's mass
            and inertia; selects uncertainty-set mode.
        D: the diagonal preconditioner: None or ones (the paper's scalar M0), ``"auto"`` (chosen
            to minimise c), or ``(n,)`` values > 0.
        disturbance_bound: d_M >= 0 [N m].
        samples: number of Sobol samples (rounded up to a power of 2).
        seed: seed of the scrambled sequences; the hold-out uses ``seed + 1``.
        margin: relative safety margin on the b's (and the passivity quantities), >= 0.
        refine: local searches per quantity from its worst samples (0 = none).
        holdout: fresh uniform samples for the violation check (0 = none; ``"auto"``: what
            the estimate must show, :func:`~fixedtime_robot.bounds.sampling.holdout_size`).
        threads: threads for the batched Pinocchio calls.
        laws: the laws the bounds are for (registry names); the passivity quantities are
            estimated when one of :data:`PASSIVITY_LAWS` is among them.
        payload: a payload range (a point mass anywhere in ``[low, high]`` kg at a frame of
            ``plant``) every true plant may carry; the bounds hold for all of them
            (:mod:`~fixedtime_robot.bounds.sampling`). None: no payload.

    Returns:
        The :class:`Bounds`.

    Raises:
        InvalidArgumentError: bad arguments (no nominal model in known-plant mode, ...).
        InvalidBoundError: c >= 1 for the chosen D.
    """
    check_estimation(samples, margin, disturbance_bound)
    holdout = resolve_holdout(holdout, samples)
    check_cost(plant.model.nv, samples, holdout)
    family, nominal_dyn, mode = plant_family(plant, nominal, uncertainty, threads, payload)
    n = plant.model.nv
    label = f"bounds {plant.name}"
    lo, hi = plant.position_limits
    N = 1 << int(np.ceil(np.log2(samples)))
    sampler = Sampler(lo, hi, plant.effort_limit, family.size, uncertainty, seed)
    s = sampler.sobol(N, seed)

    if isinstance(D, str):
        if D != "auto":
            raise InvalidArgumentError(f"D must be None, 'auto' or {n} values > 0, got {D!r}")
        Dv, _ = choose_preconditioner(nominal_dyn.mass_matrix(s["q"][: min(N, 1024)]))
    elif D is None:
        Dv = np.ones(n)
    else:
        Dv = np.asarray(D, dtype=float).reshape(-1)
        if Dv.shape != (n,) or np.any(Dv <= 0):
            raise InvalidArgumentError(f"D must have {n} entries > 0, got {Dv.tolist()}")

    ev = PaperEvaluator(family, nominal_dyn, Dv, uncertainty)
    r = evaluate_in_chunks(ev.evaluate, s, label=f"{label}: sampling")
    lam_min, lam_max = r["lam_min"], r["lam_max"]
    r["m1"], r["m2"] = lam_min, lam_max
    found = extremes(ev.all, sampler, s, r, {"m1": -1.0, "m2": 1.0}, refine,
                     label=f"{label}: refining")
    raw, refine_gain, refined = dict(found.raw), dict(found.gain), dict(found.refined)
    m1, m2 = raw["m1"], raw["m2"]
    c = (m2 - m1) / (m1 + m2)
    if not c < 1:
        raise InvalidBoundError(f"c = {c:.6g} >= 1; the model bounds are degenerate")
    ev.m0 = 2.0 / (m1 + m2)
    r.update(ev.fixed(r))
    more = extremes(ev.all, sampler, s, r, dict.fromkeys(
        ("b2", "b0_gravity", "baseline_b2", "baseline_b0_torque", "baseline_b0_disturbance"),
        1.0), refine, label=f"{label}: refining")
    raw.update(more.raw)
    refine_gain.update(more.gain)
    refined.update(more.refined)
    raw["b0_disturbance"] = 2.0 / (m1 + m2) * m2 / np.sqrt(Dv.min()) * disturbance_bound
    raw["b0"] = raw["b0_gravity"] + raw["b0_disturbance"]
    raw["baseline_b0"] = raw["baseline_b0_torque"] \
        + raw["baseline_b0_disturbance"] * disturbance_bound

    f = 1.0 + margin
    bounds = Bounds(
        m1=m1, m2=m2, c=c, b0=raw["b0"] * f, b2=raw["b2"] * f, D=Dv.tolist(),
        baseline_b0=raw["baseline_b0"] * f, baseline_b1=0.0, baseline_b2=raw["baseline_b2"] * f,
        margin=margin, disturbance_bound=disturbance_bound, mode=mode, uncertainty=uncertainty,
        raw=raw, samples=N, seed=seed, robot=plant.name, payload=payload,
    )
    bounds.diagnostics = {
        "domain": {"q_lower": lo.tolist(), "q_upper": hi.tolist(),
                   "velocity": "unit directions on the sphere",
                   "torque": "vertices of the effort-limit box",
                   "factors": None if uncertainty is None else [1 - uncertainty, 1 + uncertainty],
                   "payload": None if payload is None else {
                       **payload.to_dict(), "levels": family.payload_levels(),
                       "inertia": "bracketed by the two ends"}},
        "running_max": {
            "m1": running_max(lam_min, -1.0), "m2": running_max(lam_max, 1.0),
            **{k: running_max(r[k], 1.0) for k in ("b2", "b0_gravity", "baseline_b2",
                                                   "baseline_b0_torque")},
        },
        "refine_gain": refine_gain,
        "refined_max": refined,
    }
    if holdout:
        bounds.diagnostics["holdout"] = _paper_holdout(bounds, ev, sampler, holdout, seed + 1)
    if PASSIVITY_LAWS.intersection(laws):
        bounds.passivity = estimate_passivity(
            plant, nominal, uncertainty=uncertainty, disturbance_bound=disturbance_bound,
            samples=samples, seed=seed, margin=margin, refine=refine, holdout_samples=holdout,
            threads=threads, payload=payload)
    return bounds


def resolve_holdout(holdout: int | str, samples: int) -> int:
    """A hold-out size: a count >= 0, or ``"auto"`` for
    :func:`~fixedtime_robot.bounds.sampling.holdout_size` of ``samples``.

    Raises:
        InvalidArgumentError: anything else.
    """
    if holdout == "auto":
        return holdout_size(samples)
    if isinstance(holdout, bool) or not isinstance(holdout, (int, np.integer)) or holdout < 0:
        raise InvalidArgumentError(f"holdout must be an integer >= 0 or 'auto', got {holdout!r}")
    return int(holdout)


def with_passivity(bounds: Bounds, plant: Robot, nominal: pin.Model | None, **kw: Any) -> Bounds:
    """``bounds`` with the passivity quantities added (a new object; ``bounds`` is unchanged).

    Args:
        bounds: bounds without (or with) passivity quantities.
        plant: the robot (true plant, or nominal in uncertainty-set mode).
        nominal: the nominal model (known-plant mode).
        **kw: :func:`~fixedtime_robot.bounds.passivity.estimate_passivity` keywords.

    Returns:
        The new :class:`Bounds`.
    """
    return dataclasses.replace(bounds, passivity=estimate_passivity(plant, nominal, **kw))


def _paper_holdout(bounds: Bounds, ev: PaperEvaluator, sampler: Sampler, samples: int,
                   seed: int) -> dict[str, Any]:
    f = 1.0 + bounds.margin
    limits = {"m1": (bounds.m1, -1.0), "m2": (bounds.m2, 1.0),
              **{k: (bounds.raw[k] * f, 1.0) for k in PAPER_QUANTITIES[2:]}}
    return holdout(ev.all, sampler, limits, samples, seed,
                   label=f"bounds {bounds.robot}: hold-out")


def verify_bounds(bounds: Bounds, plant: Robot, nominal: pin.Model | None = None, *,
                  samples: int = 100_000, seed: int = 1, threads: int = 2) -> dict[str, Any]:
    """Check reported bounds on fresh uniform samples (independent of the estimation's).

    Args:
        bounds: the bounds to check (estimated ones: their raw maxima are needed).
        plant: the robot (true plant, or nominal in uncertainty-set mode).
        nominal: the nominal model (known-plant mode).
        samples: number of fresh samples (with the payload range the bounds record).
        seed: seed of the generator.
        threads: threads for the batched calls.

    Returns:
        ``{"samples", "violations": {quantity: count}, "violations_total", "worst_ratio"}``;
        with passivity quantities also ``"passivity"``: the same for them.

    Raises:
        InvalidArgumentError: known-plant bounds without a nominal model, or given bounds.
    """
    if bounds.mode == "given":
        raise InvalidArgumentError("given bounds have no raw maxima to verify; estimate them")
    a = bounds.uncertainty
    if a is None and nominal is None:
        raise InvalidArgumentError("known-plant bounds need the nominal model to be verified")
    family, nominal_dyn, _ = plant_family(plant, nominal, a, threads, bounds.payload)
    ev = PaperEvaluator(family, nominal_dyn, np.asarray(bounds.D, dtype=float), a)
    ev.m0 = bounds.m0
    lo, hi = plant.position_limits
    sampler = Sampler(lo, hi, plant.effort_limit, family.size, a, seed)
    out = _paper_holdout(bounds, ev, sampler, samples, seed)
    if bounds.passivity is not None:
        out["passivity"] = verify_passivity(bounds.passivity, plant, nominal, uncertainty=a,
                                            samples=samples, seed=seed, threads=threads,
                                            payload=bounds.payload)
    return out
