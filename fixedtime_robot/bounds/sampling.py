r"""The sampling machinery every law's bounds share.

A law's bound is an extreme (sup or inf) over configurations, velocity directions, torques and,
in uncertainty-set mode, body factors, of a quantity the law's module evaluates at a batch
(:mod:`.paper`, :mod:`.passivity`). This module samples, evaluates in batches, refines, and
checks on fresh samples.

**Domain.** Configurations fill the joint box (URDF limits; :math:`[-\pi, \pi]` for continuous
or unlimited joints) with a scrambled Sobol sequence; velocity directions are Sobol points mapped
to the unit sphere (normalised Gaussians); torque vertices are drawn at random.

**Two modes.** *Known plant*: the true URDF against the nominal model, as the paper does.
*Uncertainty set*: only the nominal URDF is known, and every body's mass and inertia lie within
:math:`[1-a, 1+a]` times nominal. The dynamics are linear in those factors
(:math:`M = A + \sum_b \sigma_b M_b`, likewise :math:`C\dot q` and :math:`g`), so each sample is
paired with factor vectors (vertices and interior points of the box). Because every
:math:`M_b \succeq 0`, the inertia bounds are exact:
:math:`A + (1-a)\sum_b M_b \preceq M \preceq A + (1+a)\sum_b M_b`.

**Payload range.** A payload :math:`m \in [m_-, m_+]` at a frame adds :math:`m` times the terms
of a unit point mass there (:mod:`~fixedtime_robot.model.payload`): one more component of the
family, :math:`M = A + \sum_b \sigma_b M_b + m M_p`, whose multiplier is not a body factor but
the payload. :math:`M_p \succeq 0`, so the inertia is bracketed by the two ends exactly
(:meth:`Terms.bracket`); the other quantities are evaluated at several payload levels per
sample (:meth:`Family.payload_levels`, the two ends and evenly spaced interior levels, each a
:meth:`Terms.at` sharing the level-free terms) and the worst level is kept
(:func:`worst_level`).

**Quality.** Bulk evaluation is batched (``rneaInParallel`` on a ``ModelPool``). The worst
samples of each quantity seed a local search (``scipy.optimize.minimize``, L-BFGS-B). The
reported b's are the raw maxima times ``1 + margin``; m1, m2 are the refined extremes
(refinement converges on this smooth problem, and the hold-out check guards it). The
diagnostics hold each running maximum against the sample count and the violations found on
fresh, independent samples (:func:`holdout_size` sizes them).

The functions here take the quantity evaluator as a callable ``evaluate(samples, keys=None) ->
{name: values}`` (``keys``: only those quantities, computed from only their terms,
:class:`Terms`; None: every one).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import threadpool_limits

from ..files.progress import task
from ..model.robots import Robot
from .family import (
    PAYLOAD_LEVELS,
    Family,
    Terms,
    body_models,
    check_estimation,
    plant_family,
    worst_level,
)

__all__ = ["Family", "Terms", "body_models", "worst_level", "PAYLOAD_LEVELS", "check_estimation",
           "plant_family", "Sampler", "running_max", "refine", "extremes", "Extremes", "holdout",
           "holdout_size", "revolution_box", "evaluate_in_chunks"]

Array = NDArray[np.float64]

class Sampler:
    """Configurations in a box, unit velocity directions, torque vertices, factor vectors.

    Args:
        lower: lower corner of the configuration box ``(n,)``.
        upper: upper corner ``(n,)``.
        tau_max: torque limits ``(n,)`` (inf = none: sampled as 0).
        K: number of body factors (uncertainty set).
        a: half-width of the factor box, None in known-plant mode.
        seed: seed of the sequences.
        interior: half the factor vectors inside the box (else all on vertices, for
            quantities convex or quasi-convex in the factors, whose sup is on a vertex).
    """

    def __init__(self, lower: Array, upper: Array, tau_max: Array, K: int, a: float | None,
                 seed: int, interior: bool = True) -> None:
        self.lo, self.hi, self.tau_max = lower, upper, tau_max
        self.n, self.K, self.a = lower.size, K, a
        self.seed = seed
        self.interior = interior

    def sobol(self, N: int, seed: int) -> dict[str, Array]:
        from scipy.stats import qmc  # scipy.stats takes a second to import: only when sampling

        n = self.n
        dim = 3 * n + (self.K if self.a is not None else 0)
        eng = qmc.Sobol(d=dim, scramble=True, seed=seed)
        x = eng.random(N)
        return self._map(x)

    def uniform(self, N: int, seed: int) -> dict[str, Array]:
        dim = 3 * self.n + (self.K if self.a is not None else 0)
        return self._map(np.random.default_rng(seed).random((N, dim)))

    def _map(self, x: Array) -> dict[str, Array]:
        n = self.n
        q = self.lo + (self.hi - self.lo) * x[:, :n]
        from scipy.special import ndtri  # noqa: PLC0415

        g = ndtri(np.clip(x[:, n:2 * n], 1e-12, 1 - 1e-12))
        u = g / np.linalg.norm(g, axis=1, keepdims=True)
        tau = np.where(x[:, 2 * n:3 * n] < 0.5, -1.0, 1.0) * np.where(
            np.isfinite(self.tau_max), self.tau_max, 0.0)
        out = {"q": q, "u": u, "tau": tau}
        if self.a is not None:
            y = x[:, 3 * n:]
            # half the samples on vertices of the factor box, half inside
            vert = np.where(y < 0.5, 1 - self.a, 1 + self.a)
            inner = 1 - self.a + 2 * self.a * y
            pick = (np.arange(len(x)) % 2 == 0)[:, None] | (not self.interior)
            out["sigma"] = np.where(pick, vert, inner)
        return out


def running_max(values: Array, sign: float) -> list[list[float]]:
    """The running maximum (sign 1) or minimum (sign -1) at powers-of-two sample counts."""
    checkpoints = [2**k for k in range(4, 40) if 2**k < values.size] + [values.size]
    acc = np.maximum.accumulate(sign * values)
    return [[int(c), float(sign * acc[c - 1])] for c in checkpoints]


def refine(evaluate: Callable[[dict[str, Array]], dict[str, Array]], sampler: Sampler,
           s: dict[str, Array], values: Array, key: str, sign: float, starts: int) -> float:
    """Local search (L-BFGS-B) from the worst samples; returns the best ``key`` found.

    The search runs over (q, u) with the other sample coordinates held; the objective and its
    forward-difference gradient are evaluated in one batched call per iterate.
    """
    from scipy.optimize import minimize

    n = sampler.n
    lo, hi = sampler.lo, sampler.hi
    order = np.argsort(-sign * values)[:starts]
    best = float(values[order[0]])
    h = 1e-7
    for i in order:
        fixed = {k: np.repeat(v[i:i + 1], 2 * n + 1, axis=0) for k, v in s.items()}

        def f(x: Array, fixed: dict[str, Array] = fixed) -> tuple[float, Array]:
            X = np.repeat(x[None, :], 2 * n + 1, axis=0)
            X[1:] += h * np.eye(2 * n)
            trial = dict(fixed)
            trial["q"] = np.clip(X[:, :n], lo, hi)
            uu = X[:, n:]
            trial["u"] = uu / np.maximum(np.linalg.norm(uu, axis=1, keepdims=True), 1e-12)
            vals = -sign * evaluate(trial, keys=(key,))[key]  # that quantity's terms only
            return float(vals[0]), (vals[1:] - vals[0]) / h

        x0 = np.concatenate([fixed["q"][0], fixed["u"][0]])
        res = minimize(f, x0, jac=True, method="L-BFGS-B",
                       bounds=[(a, b) for a, b in zip(lo, hi - h)] + [(None, None)] * n,
                       options={"maxiter": 100, "ftol": 1e-15, "gtol": 1e-10})
        val = -sign * float(res.fun)
        best = max(best, val) if sign > 0 else min(best, val)
    return best


def evaluate_in_chunks(evaluate: Callable[[dict[str, Array]], dict[str, Array]],
                       s: dict[str, Array], chunk: int = 1024,
                       label: str = "bounds: sampling") -> dict[str, Array]:
    """``evaluate`` over all samples, in chunks that keep memory bounded (each sample is
    evaluated on its own, so the chunk size does not change the values).

    Args:
        evaluate: the quantity evaluator.
        s: the samples.
        chunk: samples per call.
        label: the progress task's description.

    Returns:
        Every quantity at every sample.
    """
    N = len(next(iter(s.values())))
    parts = []
    with task(label, total=N, unit="sample") as bar:
        for i in range(0, N, chunk):
            parts.append(evaluate({k: v[i:i + chunk] for k, v in s.items()}))
            bar.update(len(parts[-1][next(iter(parts[-1]))]))
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


@dataclass(frozen=True)
class Extremes:
    """What :func:`extremes` found.

    Attributes:
        raw: quantity -> its extreme, sampled and refined.
        gain: quantity -> the refined over the sampled extreme.
        refined: quantity -> ``[[N/2, extreme from the first half], [N, raw]]``, each sampled
            and refined the same way (with refinement only): whether the extreme the estimate
            reports still moves with the sample count (a sampled running maximum keeps rising
            where the refinement already found the supremum).
    """

    raw: dict[str, float]
    gain: dict[str, float]
    refined: dict[str, list[list[float]]]


def extremes(evaluate: Callable[[dict[str, Array]], dict[str, Array]], sampler: Sampler,
             s: dict[str, Array], r: Mapping[str, Array], signs: Mapping[str, float],
             starts: int, label: str = "bounds: refining") -> Extremes:
    """The sampled extreme of each quantity, refined from its worst samples, and the same from
    the first half of the samples.

    Args:
        evaluate: the quantity evaluator.
        sampler: the sampler (gives the box for the local search).
        s: the samples.
        r: the quantities at the samples.
        signs: quantity -> 1 (a sup) or -1 (an inf).
        starts: local searches per quantity (0 = none).
        label: the progress task's description.

    Returns:
        The :class:`Extremes`.
    """
    raw, gain, refined = {}, {}, {}
    N = len(next(iter(s.values())))
    half = {k: v[:N // 2] for k, v in s.items()}
    with threadpool_limits(limits=1), \
            task(label, total=len(signs) if starts else None, unit="quantity") as bar:
        for key, sign in signs.items():  # BLAS threads on 14-variable searches cost 7x
            bar.describe(f"{label} {key}")
            raw[key], gain[key] = _extreme(evaluate, sampler, s, r[key], key, sign, starts)
            if starts and N >= 32:
                first, _ = _extreme(evaluate, sampler, half, r[key][:N // 2], key, sign,
                                    starts)
                refined[key] = [[N // 2, first], [N, raw[key]]]
            bar.update()
    return Extremes(raw, gain, refined)


def _extreme(evaluate: Callable[[dict[str, Array]], dict[str, Array]], sampler: Sampler,
             s: dict[str, Array], values: Array, key: str, sign: float, starts: int
             ) -> tuple[float, float]:
    sampled = float(np.max(sign * values) * sign)
    best = sampled
    if starts:
        found = refine(evaluate, sampler, s, values, key, sign, starts)
        best = max(best, found) if sign > 0 else min(best, found)
    return best, (best / sampled if sampled != 0 else 1.0)


def holdout_size(samples: int) -> int:
    r"""The hold-out that shows what an estimate from ``samples`` Sobol samples can claim.

    An extreme taken over :math:`N` samples is exceeded by a fresh sample with probability
    about :math:`1/(N+1)` (before the margin). Zero violations in :math:`H` fresh samples show,
    at 95 % confidence, that at most :math:`3/H` of the domain exceeds the bounds (the rule of
    three, :math:`(1-p)^H \le 0.05`). :math:`H = 3N` therefore shows that fewer than one
    configuration in :math:`N` does: as fine as the estimate itself resolves, and no finer. A
    miss of that size (the estimate not converged yet) is found with 95 % probability.

    Args:
        samples: the estimate's sample count (rounded up to a power of 2, as it is).

    Returns:
        :math:`H = 3N`.
    """
    return 3 * (1 << int(np.ceil(np.log2(max(int(samples), 1)))))


def holdout(evaluate: Callable[[dict[str, Array]], dict[str, Array]], sampler: Sampler,
            limits: Mapping[str, tuple[float, float]], samples: int, seed: int,
            label: str = "bounds: hold-out") -> dict[str, Any]:
    """Count violations of reported bounds on fresh uniform samples.

    Args:
        evaluate: the quantity evaluator.
        sampler: the sampler.
        limits: quantity -> (reported bound, sign): sign 1 for an upper bound, -1 for a lower.
        samples: number of fresh samples.
        seed: seed of the generator.
        label: the progress task's description.

    Returns:
        ``{"samples", "violations": {quantity: count}, "violations_total", "worst_ratio"}``
        where ``worst_ratio`` is the largest sampled value over its bound (for a lower bound:
        the bound over the smallest value). A value beyond its bound by less than 1e-9 of it
        plus 1e-12 is rounding, not a violation (a quantity that is 0 for the pair, such as
        the baselines' b2 of a nominal model scaled from the plant).
    """
    count = dict.fromkeys(limits, 0)
    worst = dict.fromkeys(limits, 0.0)
    tol, atol = 1e-9, 1e-12  # relative; absolute: a quantity that is 0 up to rounding
    with task(label, total=samples, unit="sample") as bar:
        for i in range(0, samples, 8192):
            r = evaluate(sampler.uniform(min(8192, samples - i), seed + i))
            for k, (lim, sign) in limits.items():
                if sign < 0:
                    count[k] += int(np.sum(r[k] < lim * (1 - tol) - atol))
                    worst[k] = max(worst[k], float(lim / r[k].min()))
                else:
                    count[k] += int(np.sum(r[k] > lim * (1 + tol) + atol))
                    worst[k] = max(worst[k], float(r[k].max() / max(lim, 1e-300)))
            bar.update(min(8192, samples - i))
    return {"samples": samples, "violations": count, "violations_total": sum(count.values()),
            "worst_ratio": worst}


def revolution_box(robot: Robot) -> tuple[Array, Array]:
    """The configuration box with every revolute joint over a whole revolution [-pi, pi].

    M, C and g are 2 pi-periodic in a revolute joint's angle, so this box covers every
    configuration, also those a large initial error reaches beyond the joint limits. Prismatic
    joints keep their limits.

    Args:
        robot: the robot.

    Returns:
        ``(lower, upper)``, each ``(n,)``.
    """
    lo, hi = robot.position_limits
    lo, hi = lo.copy(), hi.copy()
    m = robot.model
    for j in range(1, m.njoints):
        jm = m.joints[j]
        if "P" not in jm.shortname().replace("JointModel", ""):
            lo[jm.idx_v], hi[jm.idx_v] = -np.pi, np.pi
    return lo, hi
