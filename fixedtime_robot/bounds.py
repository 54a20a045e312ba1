r"""Estimate, by sampling, the model bounds the controllers need.

**Fixed TSMC** (30)-(34), with the constant :math:`M_0 = \frac{2}{m_1+m_2}D`:

.. math::

    m_1 \le \lambda\big(D^{1/2}M^{-1}(q)D^{1/2}\big) \le m_2, \qquad
    c = \frac{m_2 - m_1}{m_1 + m_2}, \qquad
    \|\rho\|_W \le b_0 + b_2\|\dot q\|^2 + c\,\|\tau\|_W .

Since :math:`M_0\ddot q = (I - E)(\tau - C\dot q - g - d)` with :math:`E = I - M_0M^{-1}`,
:math:`\rho = -E\tau + w` with the :math:`\tau`-free part
:math:`w = C_0\dot q + g_0 - M_0M^{-1}(C\dot q + g + d)`. Writing :math:`\dot q = \|\dot q\|u`,
:math:`\|u\| = 1`, and :math:`\|x\|_W = \|D^{-1/2}x\|`:

.. math::

    b_2 &\ge \max_{q,u} \|C_0(q,u)u - M_0M^{-1}(q)C(q,u)u\|_W \\
    b_0 &\ge \max_q \|g_0(q) - M_0M^{-1}(q)g(q)\|_W
          + \max_q\, \tfrac{2}{m_1+m_2}\lambda_{\max}\big(D^{1/2}M^{-1}D^{1/2}\big)\,
            d_M/\sqrt{\min D}

**Baselines** (69): :math:`\|\rho\| \le b_0 + b_1\|q\| + b_2\|\dot q\|^2` for the classic
:math:`\rho = \Delta M\ddot q + \Delta C\dot q + \Delta g + d` (:math:`\Delta X = X - X_0`, with
the nominal :math:`M_0(q)`). With :math:`\ddot q = M^{-1}(\tau - C\dot q - g - d)` and torques
inside the effort limits :math:`|\tau_i| \le \tau_{max,i}`:

.. math::

    b_2 &\ge \max_{q,u}\|\Delta C(q,u)u - \Delta M M^{-1}C(q,u)u\| \\
    b_0 &\ge \max_{q,\tau}\|\Delta M M^{-1}\tau + \Delta g - \Delta M M^{-1}g\|
          + \max_q \|M_0(q)M^{-1}(q)\|\,d_M, \qquad b_1 = 0

(the position dependence is covered by sampling the whole joint range, so :math:`b_1 = 0`).
The norm of an affine function of :math:`\tau` peaks at a vertex of the torque box, so
:math:`\tau` is sampled on vertices.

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
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.optimize import minimize
from scipy.stats import qmc

from .dynamics import Dynamics
from .exceptions import InvalidArgumentError, InvalidBoundError, ResultNotFoundError
from .robots import Robot
from .serialization import to_jsonable

__all__ = ["Bounds", "estimate_bounds", "verify_bounds", "choose_preconditioner",
           "sample_inverse_inertia", "InertiaSpread", "inertia_spread"]

Array = NDArray[np.float64]
_QUANTITIES = ("m1", "m2", "b2", "b0_gravity", "b0_disturbance", "baseline_b2",
               "baseline_b0_torque", "baseline_b0_disturbance")


@dataclass
class Bounds:
    """Model bounds for the Fixed TSMC and the baselines, with how they were found.

    Attributes:
        m1: lower bound of lambda(D^1/2 M^-1 D^1/2) over the workspace.
        m2: upper bound.
        c: (m2 - m1)/(m1 + m2), < 1.
        b0: constant of (34) [N m], margin included.
        b2: velocity coefficient of (34) [N m s^2], margin included.
        D: diagonal preconditioner ``(n,)`` (ones = the paper's scalar law).
        baseline_b0: constant of the baselines' bound [N m], margin included.
        baseline_b1: coefficient on ||q|| (0, see the module docstring).
        baseline_b2: coefficient on ||q_dot||^2, margin included.
        margin: relative safety margin on the b's.
        disturbance_bound: d_M [N m] used.
        mode: ``"known-plant"`` or ``"uncertainty-set"``.
        uncertainty: the ``a`` of the uncertainty set (None in known-plant mode).
        raw: the sampled-and-refined maxima before the margin, per quantity.
        samples: number of samples.
        seed: seed of the sequences.
        robot: robot name.
        diagnostics: running maxima, refinement gains and the hold-out check.
    """

    m1: float
    m2: float
    c: float
    b0: float
    b2: float
    D: list[float]
    baseline_b0: float = 0.0
    baseline_b1: float = 0.0
    baseline_b2: float = 0.0
    margin: float = 0.05
    disturbance_bound: float = 0.0
    mode: str = "known-plant"
    uncertainty: float | None = None
    raw: dict[str, float] = field(default_factory=dict)
    samples: int = 0
    seed: int = 0
    robot: str = ""
    diagnostics: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (self.m1 > 0 and self.m2 >= self.m1):
            raise InvalidBoundError(f"need 0 < m1 <= m2, got m1 = {self.m1}, m2 = {self.m2}")
        if not 0 <= self.c < 1:
            raise InvalidBoundError(f"c must be in [0, 1), got {self.c}")

    @property
    def m0(self) -> float:
        """The scalar 2/(m1 + m2) of M0 = m0 D (30)."""
        return 2.0 / (self.m1 + self.m2)

    @property
    def switching_gain(self) -> float:
        """The factor 1/(1 - c) of (25)."""
        return 1.0 / (1.0 - self.c)

    def fixed_tsmc_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of :class:`~fixedtime_robot.controllers.fixed_tsmc.FixedTSMC`."""
        return {"m1": self.m1, "m2": self.m2, "c": self.c, "b0": self.b0, "b2": self.b2,
                "D": list(self.D)}

    def baseline_kwargs(self) -> dict[str, float]:
        """Keyword arguments ``b0, b1, b2`` of the TSMC and FTSMC baselines."""
        return {"b0": self.baseline_b0, "b1": self.baseline_b1, "b2": self.baseline_b2}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary."""
        return to_jsonable(asdict(self))

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the bounds as JSON.

        Args:
            path: the file.

        Returns:
            The path.
        """
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return p

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Bounds:
        """Read bounds written by :meth:`save`.

        Args:
            path: the JSON file.

        Returns:
            The bounds.

        Raises:
            ResultNotFoundError: missing or unreadable file.
            InvalidBoundError: values out of range.
        """
        p = Path(path)
        try:
            doc = json.loads(p.read_text())
        except FileNotFoundError:
            raise ResultNotFoundError(f"bounds file not found: {p}") from None
        except (OSError, ValueError) as exc:
            raise ResultNotFoundError(f"unreadable bounds file {p}: {exc}") from None
        known = {f for f in cls.__dataclass_fields__}
        try:
            return cls(**{k: v for k, v in doc.items() if k in known})
        except TypeError as exc:
            raise InvalidBoundError(f"{p}: not a bounds file ({exc})") from None

    def table(self) -> str:
        """A readable table of the reported bounds beside their raw maxima."""
        r = self.raw
        rows = [
            ("m1", self.m1, r.get("m1"), "min lambda(D^1/2 M^-1 D^1/2)"),
            ("m2", self.m2, r.get("m2"), "max lambda(D^1/2 M^-1 D^1/2)"),
            ("c", self.c, None, f"(m2-m1)/(m1+m2); 1/(1-c) = {self.switching_gain:.4g}"),
            ("b0", self.b0, r.get("b0"), f"(34), d_M = {self.disturbance_bound:g} N m"),
            ("b2", self.b2, r.get("b2"), "(34)"),
            ("baseline b0", self.baseline_b0, r.get("baseline_b0"), "(69), torques in limits"),
            ("baseline b1", self.baseline_b1, None, "(69)"),
            ("baseline b2", self.baseline_b2, r.get("baseline_b2"), "(69)"),
        ]
        lines = [f"{'bound':<12} {'reported':>12} {'raw max':>12}  note",
                 f"{'-' * 12} {'-' * 12} {'-' * 12}  {'-' * 30}"]
        for name, val, raw, note in rows:
            raw_s = f"{raw:12.6g}" if raw is not None else f"{'':>12}"
            lines.append(f"{name:<12} {val:12.6g} {raw_s}  {note}")
        for key in ("b0_gravity", "b2"):
            series = self.diagnostics.get("running_max", {}).get(key, [])
            if series:
                picks = [series[0], series[len(series) // 2], series[-1]]
                lines.append(f"running max of {key}: " + ", ".join(
                    f"{v:.6g} at {c} samples" for c, v in picks)
                    + f"; refinement x{self.diagnostics['refine_gain'].get(key, 1.0):.4f}")
        ho = self.diagnostics.get("holdout", {})
        lines.append(
            f"mode {self.mode}, {self.samples} samples, seed {self.seed}, margin "
            f"{self.margin:.0%} on the b's; hold-out: {ho.get('samples', 0)} fresh samples, "
            f"{ho.get('violations_total', 'n/a')} violations"
        )
        return "\n".join(lines)


# ---------------------------------------------------------------------------- the plant family
class _Family:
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


def _body_models(model: pin.Model) -> list[pin.Model]:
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
class _Sampler:
    """Configurations in the joint box, unit velocity directions, torque vertices, factors."""

    def __init__(self, lower: Array, upper: Array, tau_max: Array, K: int, a: float | None,
                 seed: int) -> None:
        self.lo, self.hi, self.tau_max = lower, upper, tau_max
        self.n, self.K, self.a = lower.size, K, a
        self.seed = seed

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
            pick = (np.arange(len(x)) % 2 == 0)[:, None]
            out["sigma"] = np.where(pick, vert, inner)
        return out


def sample_inverse_inertia(model: pin.Model, q: Array, D: Array | None = None) -> Array:
    """Eigenvalues of D^1/2 M^-1(q) D^1/2 at each sample.

    Args:
        model: the model.
        q: configurations ``(B, n)``.
        D: diagonal ``(n,)``, default ones.

    Returns:
        ``(B, n)`` eigenvalues, ascending.
    """
    dyn = Dynamics(model)
    M = dyn.mass_matrix(q)
    d = np.ones(dyn.n) if D is None else np.asarray(D, float)
    N = M / np.sqrt(d)[:, None] / np.sqrt(d)[None, :]
    return np.sort(1.0 / np.linalg.eigvalsh(N), axis=-1)


@dataclass(frozen=True)
class InertiaSpread:
    """How far the eigenvalues of M^-1(q) spread, and what a diagonal D gains.

    Attributes:
        m1: min over samples of lambda(M^-1).
        m2: max over samples of lambda(M^-1).
        c_scalar: (m2 - m1)/(m1 + m2) with the paper's scalar M0.
        D: the optimised diagonal preconditioner ``(n,)``.
        c_diagonal: the sampled c with D.
        samples: number of configurations.
    """

    m1: float
    m2: float
    c_scalar: float
    D: tuple[float, ...]
    c_diagonal: float
    samples: int


def inertia_spread(robot: Robot, *, samples: int = 2048, seed: int = 0) -> InertiaSpread:
    """Sample M(q) over the joint box and compare the scalar and the diagonal c.

    Args:
        robot: the robot (its true model).
        samples: Sobol configurations.
        seed: scrambling seed.

    Returns:
        The :class:`InertiaSpread`.
    """
    lo, hi = robot.position_limits
    q = lo + (hi - lo) * qmc.Sobol(robot.n, seed=seed).random(samples)
    M = Dynamics(robot.model).mass_matrix(q)
    lam = np.linalg.eigvalsh(M)
    m1, m2 = float((1 / lam[:, -1]).min()), float((1 / lam[:, 0]).max())
    c_scalar = (m2 - m1) / (m1 + m2)
    D, c_diag = choose_preconditioner(M)
    if c_diag > c_scalar:  # the optimiser starts from D = I among others; never worse
        D, c_diag = np.ones(robot.n), c_scalar
    return InertiaSpread(m1, m2, c_scalar, tuple(float(x) for x in D), c_diag, samples)


def choose_preconditioner(M: Array, *, iterations: int = 1500) -> tuple[Array, float]:
    r"""The diagonal :math:`D` that minimises the sampled condition number of
    :math:`D^{-1/2}M D^{-1/2}` (equivalently of :math:`D^{1/2}M^{-1}D^{1/2}`).

    Optimises over :math:`\log D` (Nelder-Mead), starting from the mean of
    :math:`\operatorname{diag} M(q)` (Jacobi scaling). The scale of ``D`` does not change c;
    it is returned normalised to ``max(D) = 1``.

    Args:
        M: sampled mass matrices ``(B, n, n)``.
        iterations: cap on Nelder-Mead iterations.

    Returns:
        ``(D, c)``: the diagonal ``(n,)`` and its sampled c.
    """
    n = M.shape[-1]

    def cond(logd: Array) -> float:
        s = np.exp(-0.5 * logd)
        lam = np.linalg.eigvalsh(M * s[:, None] * s[None, :])
        return float(np.log(lam[:, -1].max()) - np.log(lam[:, 0].min()))

    M = M[:: max(1, len(M) // 256)]  # a subsample keeps each evaluation cheap
    x0 = np.log(np.mean(np.diagonal(M, axis1=1, axis2=2), axis=0))
    best = min((x0, np.zeros(n)), key=cond)
    res = minimize(cond, best, method="Nelder-Mead",
                   options={"maxiter": iterations, "xatol": 1e-4, "fatol": 1e-7,
                            "adaptive": True})
    x = res.x if res.fun < cond(best) else best
    D = np.exp(x - x.max())
    kappa = np.exp(cond(x))
    return D, float((kappa - 1) / (kappa + 1))


# ---------------------------------------------------------------------------- evaluation
class _Evaluator:
    """All sampled quantities at a batch, given the plant family and the nominal model."""

    def __init__(self, family: _Family, nominal: Dynamics, D: Array,
                 uncertainty: float | None = None) -> None:
        self.family, self.nominal, self.D = family, nominal, D
        self.a = uncertainty
        self.sqrtD = np.sqrt(D)
        self.m0 = 1.0  # set once m1, m2 are known

    def evaluate(self, s: dict[str, Array]) -> dict[str, Array]:
        q, u, tau = s["q"], s["u"], s["tau"]
        parts = self.family.components(q, u)
        sigma = s.get("sigma", np.ones((q.shape[0], self.family.size)))
        M, Cu, g = self.family.combine(parts, sigma)
        Minv = np.linalg.inv(M)
        sd = self.sqrtD
        W = 1.0 / sd
        if self.a is None:
            lam = np.linalg.eigvalsh(Minv * sd[:, None] * sd[None, :])
            lam_min, lam_max = lam[:, 0], lam[:, -1]
        else:  # exact over the set: A + (1-a) sum M_b <= M <= A + (1+a) sum M_b
            Mrb = parts[0].sum(axis=1)
            A = np.diag(self.family.A)
            lam_min = 1.0 / np.linalg.eigvalsh(((1 + self.a) * Mrb + A) * W[:, None] * W)[:, -1]
            lam_max = 1.0 / np.linalg.eigvalsh(((1 - self.a) * Mrb + A) * W[:, None] * W)[:, 0]
        nom = self.nominal
        g0 = nom.gravity(q)
        C0u = nom.nle(q, u) - g0
        M0q = nom.mass_matrix(q)
        dM = M - M0q
        dM_Minv = dM @ Minv
        Minv_Cu = np.einsum("bij,bj->bi", Minv, Cu)
        Minv_g = np.einsum("bij,bj->bi", Minv, g)
        return {
            "lam_min": lam_min, "lam_max": lam_max,
            "C0u": C0u, "g0": g0, "Minv_Cu": Minv_Cu, "Minv_g": Minv_g,
            "baseline_b2": np.linalg.norm((Cu - C0u) - np.einsum("bij,bj->bi", dM, Minv_Cu),
                                          axis=1),
            "baseline_b0_torque": np.linalg.norm(
                np.einsum("bij,bj->bi", dM_Minv, tau) + (g - g0)
                - np.einsum("bij,bj->bi", dM, Minv_g), axis=1),
            "baseline_b0_disturbance": np.linalg.norm(M0q @ Minv, ord=2, axis=(1, 2)),
        }

    def fixed(self, r: dict[str, Array]) -> dict[str, Array]:
        """The Fixed TSMC's quantities, with M0 = m0 D."""
        W = 1.0 / self.sqrtD
        M0 = self.m0 * self.D
        return {
            "b2": np.linalg.norm(W * (r["C0u"] - M0 * r["Minv_Cu"]), axis=1),
            "b0_gravity": np.linalg.norm(W * (r["g0"] - M0 * r["Minv_g"]), axis=1),
            "b0_disturbance": self.m0 * r["lam_max"] / np.sqrt(self.D.min()),
        }

    def all(self, s: dict[str, Array]) -> dict[str, Array]:
        r = self.evaluate(s)
        r.update(self.fixed(r))
        r["m1"], r["m2"] = r["lam_min"], r["lam_max"]
        return r


def _running_max(values: Array, sign: float) -> list[list[float]]:
    checkpoints = [2**k for k in range(4, 40) if 2**k < values.size] + [values.size]
    acc = np.maximum.accumulate(sign * values)
    return [[int(c), float(sign * acc[c - 1])] for c in checkpoints]


def _refine(evaluator: _Evaluator, sampler: _Sampler, s: dict[str, Array], values: Array,
            key: str, sign: float, starts: int) -> float:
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
            vals = -sign * evaluator.all(trial)[key]
            return float(vals[0]), (vals[1:] - vals[0]) / h

        x0 = np.concatenate([fixed["q"][0], fixed["u"][0]])
        res = minimize(f, x0, jac=True, method="L-BFGS-B",
                       bounds=[(a, b) for a, b in zip(lo, hi - h)] + [(None, None)] * n,
                       options={"maxiter": 100, "ftol": 1e-15, "gtol": 1e-10})
        val = -sign * float(res.fun)
        best = max(best, val) if sign > 0 else min(best, val)
    return best


def estimate_bounds(
    plant: Robot,
    nominal: pin.Model | None = None,
    *,
    uncertainty: float | None = None,
    D: Array | str | None = None,
    disturbance_bound: float = 0.0,
    samples: int = 4096,
    seed: int = 0,
    margin: float = 0.05,
    refine: int = 4,
    holdout: int = 20_000,
    threads: int = 2,
) -> Bounds:
    """Estimate m1, m2, c, b0, b2 (Fixed TSMC) and b0, b1, b2 (baselines) by sampling.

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
        margin: relative safety margin on the b's, >= 0.
        refine: local searches per quantity from its worst samples (0 = none).
        holdout: fresh uniform samples for the violation check (0 = none).
        threads: threads for the batched Pinocchio calls.

    Returns:
        The :class:`Bounds`.

    Raises:
        InvalidArgumentError: bad arguments (no nominal model in known-plant mode, ...).
        InvalidBoundError: c >= 1 for the chosen D.
    """
    if samples < 16:
        raise InvalidArgumentError(f"samples must be >= 16, got {samples}")
    if margin < 0:
        raise InvalidArgumentError(f"margin must be >= 0, got {margin}")
    if disturbance_bound < 0:
        raise InvalidArgumentError(f"disturbance bound d_M must be >= 0, got {disturbance_bound}")
    model = plant.model
    n = model.nv
    if uncertainty is not None:
        if not 0 <= uncertainty < 1:
            raise InvalidArgumentError(f"mass uncertainty must be in [0, 1), got {uncertainty}")
        family = _Family(_body_models(model), np.asarray(model.armature), threads)
        nominal_dyn = Dynamics(model, threads=threads)
        mode = "uncertainty-set"
    else:
        if nominal is None:
            raise InvalidArgumentError(
                "known-plant mode needs the nominal model; or give uncertainty=a for the "
                "uncertainty-set mode"
            )
        family = _Family([model], np.zeros(n), threads)
        nominal_dyn = Dynamics(nominal, threads=threads)
        mode = "known-plant"
    lo, hi = plant.position_limits
    N = 1 << int(np.ceil(np.log2(samples)))
    sampler = _Sampler(lo, hi, plant.effort_limit, family.size, uncertainty, seed)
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

    ev = _Evaluator(family, nominal_dyn, Dv, uncertainty)
    chunks = [ev.evaluate({k: v[i:i + 4096] for k, v in s.items()}) for i in range(0, N, 4096)]
    r = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}

    raw: dict[str, float] = {}
    refine_gain: dict[str, float] = {}
    lam_min, lam_max = r["lam_min"], r["lam_max"]
    raw["m1"], raw["m2"] = float(lam_min.min()), float(lam_max.max())
    if refine:
        raw["m1"] = min(raw["m1"], _refine(ev, sampler, s, lam_min, "m1", -1.0, refine))
        raw["m2"] = max(raw["m2"], _refine(ev, sampler, s, lam_max, "m2", 1.0, refine))
    refine_gain["m1"] = raw["m1"] / float(lam_min.min())
    refine_gain["m2"] = raw["m2"] / float(lam_max.max())
    m1, m2 = raw["m1"], raw["m2"]
    c = (m2 - m1) / (m1 + m2)
    if not c < 1:
        raise InvalidBoundError(f"c = {c:.6g} >= 1; the model bounds are degenerate")
    ev.m0 = 2.0 / (m1 + m2)
    r.update(ev.fixed(r))

    for key in ("b2", "b0_gravity", "baseline_b2", "baseline_b0_torque",
                "baseline_b0_disturbance"):
        raw[key] = float(r[key].max())
        if refine:
            raw[key] = max(raw[key], _refine(ev, sampler, s, r[key], key, 1.0, refine))
        refine_gain[key] = raw[key] / max(float(r[key].max()), 1e-300)
    raw["b0_disturbance"] = 2.0 / (m1 + m2) * m2 / np.sqrt(Dv.min()) * disturbance_bound
    raw["b0"] = raw["b0_gravity"] + raw["b0_disturbance"]
    raw["baseline_b0"] = raw["baseline_b0_torque"] \
        + raw["baseline_b0_disturbance"] * disturbance_bound

    f = 1.0 + margin
    bounds = Bounds(
        m1=m1, m2=m2, c=c, b0=raw["b0"] * f, b2=raw["b2"] * f, D=Dv.tolist(),
        baseline_b0=raw["baseline_b0"] * f, baseline_b1=0.0, baseline_b2=raw["baseline_b2"] * f,
        margin=margin, disturbance_bound=disturbance_bound, mode=mode, uncertainty=uncertainty,
        raw=raw, samples=N, seed=seed, robot=plant.name,
    )
    bounds.diagnostics = {
        "domain": {"q_lower": lo.tolist(), "q_upper": hi.tolist(),
                   "velocity": "unit directions on the sphere",
                   "torque": "vertices of the effort-limit box",
                   "factors": None if uncertainty is None else [1 - uncertainty, 1 + uncertainty]},
        "running_max": {
            "m1": _running_max(lam_min, -1.0), "m2": _running_max(lam_max, 1.0),
            **{k: _running_max(r[k], 1.0) for k in ("b2", "b0_gravity", "baseline_b2",
                                                    "baseline_b0_torque")},
        },
        "refine_gain": refine_gain,
    }
    if holdout:
        bounds.diagnostics["holdout"] = holdout_check(bounds, ev, sampler, holdout, seed + 1)
    return bounds


def holdout_check(bounds: Bounds, ev: _Evaluator, sampler: _Sampler, samples: int,
                  seed: int) -> dict[str, Any]:
    """Count violations of the reported bounds on fresh uniform samples.

    Returns:
        ``{"samples", "violations": {quantity: count}, "violations_total", "worst_ratio"}``
        where ``worst_ratio`` is the largest sampled value over its bound per quantity.
    """
    f = 1.0 + bounds.margin
    limits = {"m1": bounds.m1, "m2": bounds.m2,
              **{k: bounds.raw[k] * f for k in ("b2", "b0_gravity", "baseline_b2",
                                                  "baseline_b0_torque")}}
    count = dict.fromkeys(limits, 0)
    worst = dict.fromkeys(limits, 0.0)
    tol = 1e-9
    for i in range(0, samples, 8192):
        s = sampler.uniform(min(8192, samples - i), seed + i)
        r = ev.all(s)
        for k, lim in limits.items():
            if k == "m1":
                count[k] += int(np.sum(r[k] < lim * (1 - tol)))
                worst[k] = max(worst[k], float(lim / r[k].min()))
            else:
                count[k] += int(np.sum(r[k] > lim * (1 + tol)))
                worst[k] = max(worst[k], float(r[k].max() / max(lim, 1e-300)))
    return {"samples": samples, "violations": count, "violations_total": sum(count.values()),
            "worst_ratio": worst}


def verify_bounds(bounds: Bounds, plant: Robot, nominal: pin.Model | None = None, *,
                  samples: int = 100_000, seed: int = 1, threads: int = 2) -> dict[str, Any]:
    """Check reported bounds on fresh uniform samples (independent of the estimation's).

    Args:
        bounds: the bounds to check.
        plant: the robot (true plant, or nominal in uncertainty-set mode).
        nominal: the nominal model (known-plant mode).
        samples: number of fresh samples.
        seed: seed of the generator.
        threads: threads for the batched calls.

    Returns:
        ``{"samples", "violations": {quantity: count}, "violations_total", "worst_ratio"}``.

    Raises:
        InvalidArgumentError: known-plant bounds without a nominal model.
    """
    model = plant.model
    a = bounds.uncertainty
    if a is not None:
        family = _Family(_body_models(model), np.asarray(model.armature), threads)
        nominal_dyn = Dynamics(model, threads=threads)
    elif nominal is None:
        raise InvalidArgumentError("known-plant bounds need the nominal model to be verified")
    else:
        family = _Family([model], np.zeros(model.nv), threads)
        nominal_dyn = Dynamics(nominal, threads=threads)
    ev = _Evaluator(family, nominal_dyn, np.asarray(bounds.D, dtype=float), a)
    ev.m0 = bounds.m0
    lo, hi = plant.position_limits
    sampler = _Sampler(lo, hi, plant.effort_limit, family.size, a, seed)
    return holdout_check(bounds, ev, sampler, samples, seed)
