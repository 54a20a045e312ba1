r"""The plant family the bounds hold over, and the terms a bound's quantities are built from.

*Known plant*: the true URDF against the nominal model. *Uncertainty set*: every body's mass and
inertia within :math:`[1-a, 1+a]` times nominal, :math:`M = A + \sum_b \sigma_b M_b` (likewise
:math:`C\dot q` and :math:`g`). *Payload range*: one more component :math:`m M_p` whose
multiplier is the payload :math:`m \in [m_-, m_+]` (:mod:`.sampling`'s docstring has the
whole story). :class:`Family` evaluates the terms of a batch of samples (:class:`Terms`);
:func:`plant_family` builds the family of a run.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..exceptions import InvalidArgumentError
from ..model.dynamics import Dynamics
from ..model.payload import PayloadRange, unit_payload_model
from ..model.robots import Robot

__all__ = ["Family", "Terms", "body_models", "worst_level", "PAYLOAD_LEVELS", "check_estimation",
           "plant_family"]

Array = NDArray[np.float64]

#: payload levels per sample for quantities not convex in the payload (the two ends and
#: evenly spaced interior levels; the convex ones and the bracketed inertia take the ends)
PAYLOAD_LEVELS = 5


class Family:
    """The true plant as A + sum_b sigma_b X_b (+ m X_p, a payload m at a frame), evaluated in
    batches.

    Known plant: one component (the true model, armature included), sigma = 1.
    Uncertainty set: one component per body of the nominal model, A = nominal armature.
    Payload range: the terms X_p of a unit point mass at the frame of ``model`` (the URDF the
    components come from), with m anywhere in ``payload``; not counted in :attr:`size` (it has
    no body factor).
    """

    def __init__(self, models: list[pin.Model], armature: Array, threads: int,
                 payload: PayloadRange | None = None, model: pin.Model | None = None) -> None:
        self.parts = [Dynamics(m, threads=threads) for m in models]
        self.A = np.asarray(armature, dtype=float)
        self.n = self.parts[0].n
        self.payload = payload
        self.payload_part = None if payload is None else Dynamics(
            unit_payload_model(models[0] if model is None else model, payload.frame),
            threads=threads)

    @property
    def size(self) -> int:
        return len(self.parts)

    def payload_levels(self, k: int = PAYLOAD_LEVELS) -> list[float]:
        """The payload masses a quantity is evaluated at: ``k`` levels of the range, ends
        included ([0.0] without a payload)."""
        return [0.0] if self.payload is None else self.payload.levels(k)

    def mass_parts(self, q: Array) -> Array:
        """Per component: M_b, ``(B, K, n, n)``."""
        return np.stack([part.mass_matrix(q) for part in self.parts], 1)

    def force_parts(self, q: Array, u: Array) -> tuple[Array, Array]:
        """Per component: (C u)_b and g_b, each ``(B, K, n)``."""
        Cus, gs = [], []
        for part in self.parts:
            g = part.gravity(q)
            Cus.append(part.nle(q, u) - g)
            gs.append(g)
        return np.stack(Cus, 1), np.stack(gs, 1)

    def components(self, q: Array, u: Array) -> tuple[Array, Array, Array]:
        """Per component: M_b (B, K, n, n), (C u)_b (B, K, n), g_b (B, K, n)."""
        return (self.mass_parts(q), *self.force_parts(q, u))

    def combine(self, parts: tuple[Array, Array, Array], sigma: Array
                ) -> tuple[Array, Array, Array]:
        """M, C u, g for factor vectors sigma (B, K), without the payload."""
        Mb, Cub, gb = parts
        M = np.einsum("bk,bkij->bij", sigma, Mb) + np.diag(self.A)
        return M, np.einsum("bk,bki->bi", sigma, Cub), np.einsum("bk,bki->bi", sigma, gb)


class Terms:
    """The model terms at a batch of samples, each computed on first use, so that an evaluator
    asked for one quantity (a local search refines one at a time) computes only its terms.

    Args:
        family: the true plant's family.
        nominal: the nominal model.
        s: the samples (``q``, ``u``, and ``sigma`` in uncertainty-set mode).
        mass: the payload [kg] the true terms (M, C u, g) are at (default: the range's low end,
            0 without a payload); :meth:`at` gives the same batch at another.

    Attributes:
        q: configurations ``(B, n)``.
        u: unit velocity directions ``(B, n)``.
        sigma: body factors ``(B, K)`` (ones in known-plant mode).
        mass: the payload [kg].
    """

    def __init__(self, family: Family, nominal: Dynamics, s: Mapping[str, Array],
                 mass: float | None = None, _shared: dict[str, Any] | None = None) -> None:
        self.family, self.nominal, self._s = family, nominal, s
        self.q, self.u = s["q"], s["u"]
        self.sigma = s.get("sigma", np.ones((self.q.shape[0], family.size)))
        payload = family.payload
        self.mass = float(mass if mass is not None else (0.0 if payload is None
                                                         else payload.low))
        self._memo: dict[str, Any] = {}
        self._shared: dict[str, Any] = {} if _shared is None else _shared

    def at(self, mass: float) -> Terms:
        """The same batch with the payload ``mass`` [kg]: the terms that do not depend on it
        (the components, the nominal model's, :meth:`share`'d ones) are computed once for
        every level; each level's own terms once)."""
        mass = float(mass)
        if mass == self.mass:
            return self
        return self.share(f"level {mass!r}", lambda: Terms(self.family, self.nominal, self._s,
                                                            mass, self._shared))

    def get(self, name: str, compute: Callable[[], Any]) -> Any:
        """``compute()`` once per batch and payload level under ``name`` (an evaluator's own
        intermediate)."""
        if name not in self._memo:
            self._memo[name] = compute()
        return self._memo[name]

    def share(self, name: str, compute: Callable[[], Any]) -> Any:
        """``compute()`` once per batch under ``name``, shared by every payload level (a term
        that does not depend on the payload)."""
        if name not in self._shared:
            self._shared[name] = compute()
        return self._shared[name]

    @property
    def Mb(self) -> Array:
        """M_b per component ``(B, K, n, n)``."""
        return self.share("Mb", lambda: self.family.mass_parts(self.q))

    @property
    def Cub(self) -> Array:
        """(C u)_b per component ``(B, K, n)``."""
        return self.share("forces", lambda: self.family.force_parts(self.q, self.u))[0]

    @property
    def gb(self) -> Array:
        """g_b per component ``(B, K, n)``."""
        return self.share("forces", lambda: self.family.force_parts(self.q, self.u))[1]

    def _payload_terms(self) -> tuple[Array, Array, Array]:
        part = self.family.payload_part
        assert part is not None
        g = part.gravity(self.q)
        return part.mass_matrix(self.q), part.nle(self.q, self.u) - g, g

    @property
    def Mp(self) -> Array:
        """The unit payload's M_p ``(B, n, n)`` (zeros without a payload)."""
        if self.family.payload_part is None:
            return np.zeros((self.q.shape[0], self.family.n, self.family.n))
        return self.share("payload", self._payload_terms)[0]

    @property
    def Cup(self) -> Array:
        """The unit payload's C_p(q, u) u ``(B, n)``."""
        if self.family.payload_part is None:
            return np.zeros((self.q.shape[0], self.family.n))
        return self.share("payload", self._payload_terms)[1]

    @property
    def gp(self) -> Array:
        """The unit payload's g_p(q) ``(B, n)``."""
        if self.family.payload_part is None:
            return np.zeros((self.q.shape[0], self.family.n))
        return self.share("payload", self._payload_terms)[2]

    @property
    def M(self) -> Array:
        """The true M at the factors and the payload ``(B, n, n)``."""
        def compute() -> Array:
            M = np.einsum("bk,bkij->bij", self.sigma, self.Mb) + np.diag(self.family.A)
            return M + self.mass * self.Mp if self.mass else M
        return self.get("M", compute)

    @property
    def Cu(self) -> Array:
        """The true C(q, u) u at the factors and the payload ``(B, n)``."""
        def compute() -> Array:
            Cu = np.einsum("bk,bki->bi", self.sigma, self.Cub)
            return Cu + self.mass * self.Cup if self.mass else Cu
        return self.get("Cu", compute)

    @property
    def g(self) -> Array:
        """The true g(q) at the factors and the payload ``(B, n)``."""
        def compute() -> Array:
            g = np.einsum("bk,bki->bi", self.sigma, self.gb)
            return g + self.mass * self.gp if self.mass else g
        return self.get("g", compute)

    @property
    def Mrb(self) -> Array:
        """The sum of the components' M_b ``(B, n, n)`` (uncertainty set: M without A)."""
        return self.share("Mrb", lambda: self.Mb.sum(axis=1))

    def bracket(self, a: float | None) -> tuple[Array, Array]:
        """``(M_lo, M_hi)``, each ``(B, n, n)``: the lightest and the heaviest true inertia over
        the set, exact (every M_b and M_p is positive semidefinite): known plant
        ``M + m_- M_p, M + m_+ M_p``; uncertainty set ``A + (1 -+ a) sum M_b + m_-+ M_p``."""
        def compute() -> tuple[Array, Array]:
            p = self.family.payload
            lo_m, hi_m = (0.0, 0.0) if p is None else (p.low, p.high)
            if a is None:
                base = np.einsum("bk,bkij->bij", self.sigma, self.Mb) + np.diag(self.family.A)
                lo, hi = base, base
            else:
                A = np.diag(self.family.A)
                lo, hi = A + (1 - a) * self.Mrb, A + (1 + a) * self.Mrb
            if p is not None:
                lo, hi = lo + lo_m * self.Mp, hi + hi_m * self.Mp
            return lo, hi
        return self.share(f"bracket {a}", compute)

    @property
    def Mh(self) -> Array:
        """The nominal M ``(B, n, n)``."""
        return self.share("Mh", lambda: self.nominal.mass_matrix(self.q))

    @property
    def gh(self) -> Array:
        """The nominal g ``(B, n)``."""
        return self.share("gh", lambda: self.nominal.gravity(self.q))

    @property
    def Chu(self) -> Array:
        """The nominal C(q, u) u ``(B, n)``."""
        return self.share("Chu", lambda: self.nominal.nle(self.q, self.u) - self.gh)


def worst_level(T: Terms, levels: Sequence[float], compute: Callable[[Terms], Array],
                sign: float = 1.0) -> Array:
    """A quantity's worst value over payload levels, per sample: ``compute(T.at(m))`` for
    every ``m`` in ``levels``, the largest (``sign`` 1) or the smallest (-1)."""
    if len(levels) == 1:
        return compute(T.at(levels[0]))
    values = np.stack([compute(T.at(m)) for m in levels])
    return values.max(axis=0) if sign > 0 else values.min(axis=0)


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
                 threads: int, payload: PayloadRange | None = None
                 ) -> tuple[Family, Dynamics, str]:
    """The true plant's family, the nominal model and the mode's name.

    Args:
        plant: the true plant (known-plant mode) or the nominal model (uncertainty set).
        nominal: the nominal model (known-plant mode).
        uncertainty: the ``a`` of the uncertainty set, or None.
        threads: threads for the batched Pinocchio calls.
        payload: a payload range the true plant may carry (at a frame of ``plant``), or None.

    Returns:
        ``(family, nominal dynamics, "known-plant" or "uncertainty-set")``.

    Raises:
        InvalidArgumentError: ``a`` outside [0, 1), known-plant mode without a nominal model,
            or a payload frame that is not one of ``plant``'s.
    """
    model = plant.model
    if payload is not None and not isinstance(payload, PayloadRange):
        raise InvalidArgumentError(f"payload must be a PayloadRange or None, got {payload!r}")
    if uncertainty is not None:
        if not 0 <= uncertainty < 1:
            raise InvalidArgumentError(f"mass uncertainty must be in [0, 1), got {uncertainty}")
        return (Family(body_models(model), np.asarray(model.armature), threads, payload,
                       model), Dynamics(model, threads=threads), "uncertainty-set")
    if nominal is None:
        raise InvalidArgumentError(
            "known-plant mode needs the nominal model; or give uncertainty=a for the "
            "uncertainty-set mode"
        )
    return (Family([model], np.zeros(model.nv), threads, payload, model),
            Dynamics(nominal, threads=threads), "known-plant")
