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

**Quality.** Bulk evaluation is batched (``rneaInParallel`` on a ``ModelPool``). The worst
samples of each quantity seed a local search (``scipy.optimize.minimize``, L-BFGS-B). The
reported b's are the raw maxima times ``1 + margin``; m1, m2 are the refined extremes
(refinement converges on this smooth problem, and the hold-out check guards it). The
diagnostics hold each running maximum against the sample count and the violations found on
fresh, independent samples.


from __future__ import annotations

import json
import os

The functions here take the quantity evaluator as a callable ``evaluate(samples) -> {name:
values}``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.stats import qmc
from threadpoolctl import threadpool_limits

from ..exceptions import InvalidArgumentError
from ..model.dynamics import Dynamics
from ..model.robots import Robot

__all__ = ["Family", "body_models", "check_estimation", "plant_family", "Sampler", "running_max",
           "refine", "extremes", "holdout", "revolution_box", "evaluate_in_chunks"]

Array = NDArray[np.float64]


class Family:
    """The true plant as A + sum_b sigma_b X_b, evaluated in batches.

    Known plant: one component (the true model, armature included), sigma = 1.
    Uncertainty set: one component per body of the nominal model, A = nominal armature.
    """

    def __init__(self, models: list[pin.Model], armature: Array, threads: int) -> None:
        self.parts = [Dynamics(m, threads=threads) for m in models]
        self.A = np.asarray(armature, dtype=float)
        self.n = self.parts[0].n

    @property
    def size(self) -> int:
        return len(self.parts)

    def components(self, q: Array, u: Array) -> tuple[Array, Array, Array]:
        """Per component: M_b (B, K, n, n), (C u)_b (B, K, n), g_b (B, K, n)."""
        Ms, Cus, gs = [], [], []
        for part in self.parts:
            g = part.gravity(q)
            Cus.append(part.nle(q, u) - g)
            Ms.append(part.mass_matrix(q))
            gs.append(g)
        return np.stack(Ms, 1), np.stack(Cus, 1), np.stack(gs, 1)

    def combine(self, parts: tuple[Array, Array, Array], sigma: Array
                ) -> tuple[Array, Array, Array]:
        """M, C u, g for factor vectors sigma (B, K)."""
        Mb, Cub, gb = parts
        M = np.einsum("bk,bkij->bij", sigma, Mb) + np.diag(self.A)
        return M, np.einsum("bk,bki->bi", sigma, Cub), np.einsum("bk,bki->bi", sigma, gb)


def body_models(model: pin.Model) -> list[pin.Model]:
    """One model per body: that body's inertia alone, no armature (the family's M_b, C_b, g_b)."""
    out = []
    for j in range(1, model.njoints):
        m = pin.Model(model)
        for i in range(1, model.njoints):
            if i != j:
                m.inertias[i] = pin.Inertia.Zero()
        m.armature = np.zeros(model.nv)
        out.append(m)
    return out


# ---------------------------------------------------------------------------- sampling
def check_estimation(samples: int, margin: float, disturbance_bound: float) -> None:
    """Validate the arguments every bound estimator takes.

    Args:
        samples: number of Sobol samples, >= 16.
        margin: relative safety margin, >= 0.
        disturbance_bound: d_M [N m], >= 0.

    Raises:
        InvalidArgumentError: one of them out of range; the message names it.
    """
    if samples < 16:
        raise InvalidArgumentError(f"samples must be >= 16, got {samples}")
    if margin < 0:
        raise InvalidArgumentError(f"margin must be >= 0, got {margin}")
    if disturbance_bound < 0:
        raise InvalidArgumentError(f"disturbance bound d_M must be >= 0, got {disturbance_bound}")


def plant_family(plant: Robot, nominal: pin.Model | None, uncertainty: float | None,
                 threads: int) -> tuple[Family, Dynamics, str]:
    """The true plant's family, the nominal model and the mode's name.

    Args:
        plant: the true plant (known-plant mode) or the nominal model (uncertainty set).
        nominal: the nominal model (known-plant mode).
        uncertainty: the ``a`` of the uncertainty set, or None.
        threads: threads for the batched Pinocchio calls.

    Returns:
        ``(family, nominal dynamics, "known-plant" or "uncertainty-set")``.

    Raises:
        InvalidArgumentError: ``a`` outside [0, 1), or known-plant mode without a nominal model.
    """
    model = plant.model
    if uncertainty is not None:
        if not 0 <= uncertainty < 1:
            raise InvalidArgumentError(f"mass uncertainty must be in [0, 1), got {uncertainty}")
        return (Family(body_models(model), np.asarray(model.armature), threads),
                Dynamics(model, threads=threads), "uncertainty-set")
    if nominal is None:
        raise InvalidArgumentError(
            "known-plant mode needs the nominal model; or give uncertainty=a for the "
            "uncertainty-set mode"
        )
    return Family([model], np.zeros(model.nv), threads), Dynamics(nominal, threads=threads), \
        "known-plant"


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
            vals = -sign * evaluate(trial)[key]
            return float(vals[0]), (vals[1:] - vals[0]) / h

        x0 = np.concatenate([fixed["q"][0], fixed["u"][0]])
        res = minimize(f, x0, jac=True, method="L-BFGS-B",
                       bounds=[(a, b) for a, b in zip(lo, hi - h)] + [(None, None)] * n,
                       options={"maxiter": 100, "ftol": 1e-15, "gtol": 1e-10})
        val = -sign * float(res.fun)
        best = max(best, val) if sign > 0 else min(best, val)
    return best


def evaluate_in_chunks(evaluate: Callable[[dict[str, Array]], dict[str, Array]],
                       s: dict[str, Array], chunk: int = 4096) -> dict[str, Array]:
    """``evaluate`` over all samples, in chunks that keep memory bounded."""
    N = len(next(iter(s.values())))
    parts = [evaluate({k: v[i:i + chunk] for k, v in s.items()}) for i in range(0, N, chunk)]
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def extremes(evaluate: Callable[[dict[str, Array]], dict[str, Array]], sampler: Sampler,
             s: dict[str, Array], r: Mapping[str, Array], signs: Mapping[str, float],
             starts: int) -> tuple[dict[str, float], dict[str, float]]:
    """The sampled extreme of each quantity, refined from its worst samples.

    Args:
        evaluate: the quantity evaluator.
        sampler: the sampler (gives the box for the local search).
        s: the samples.
        r: the quantities at the samples.
        signs: quantity -> 1 (a sup) or -1 (an inf).
        starts: local searches per quantity (0 = none).

    Returns:
        ``(raw, refine_gain)``: the extremes and the refined over the sampled extreme.
    """
    raw, gain = {}, {}
    with threadpool_limits(limits=1):  # BLAS threads on 14-variable searches cost 7x
        for key, sign in signs.items():
            raw[key], gain[key] = _extreme(evaluate, sampler, s, r[key], key, sign, starts)
    return raw, gain


def _extreme(evaluate: Callable[[dict[str, Array]], dict[str, Array]], sampler: Sampler,
             s: dict[str, Array], values: Array, key: str, sign: float, starts: int
             ) -> tuple[float, float]:
    sampled = float(np.max(sign * values) * sign)
    best = sampled
    if starts:
        found = refine(evaluate, sampler, s, values, key, sign, starts)
        best = max(best, found) if sign > 0 else min(best, found)
    return best, (best / sampled if sampled != 0 else 1.0)


def holdout(evaluate: Callable[[dict[str, Array]], dict[str, Array]], sampler: Sampler,
            limits: Mapping[str, tuple[float, float]], samples: int, seed: int
            ) -> dict[str, Any]:
    """Count violations of reported bounds on fresh uniform samples.

    Args:
        evaluate: the quantity evaluator.
        sampler: the sampler.
        limits: quantity -> (reported bound, sign): sign 1 for an upper bound, -1 for a lower.
        samples: number of fresh samples.
        seed: seed of the generator.

    Returns:
        ``{"samples", "violations": {quantity: count}, "violations_total", "worst_ratio"}``
        where ``worst_ratio`` is the largest sampled value over its bound (for a lower bound:
        the bound over the smallest value).
    """
    count = dict.fromkeys(limits, 0)
    worst = dict.fromkeys(limits, 0.0)
    tol = 1e-9
    for i in range(0, samples, 8192):
        r = evaluate(sampler.uniform(min(8192, samples - i), seed + i))
        for k, (lim, sign) in limits.items():
            if sign < 0:
                count[k] += int(np.sum(r[k] < lim * (1 - tol)))
                worst[k] = max(worst[k], float(lim / r[k].min()))
            else:
                count[k] += int(np.sum(r[k] > lim * (1 + tol)))
                worst[k] = max(worst[k], float(r[k].max() / max(lim, 1e-300)))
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
