r"""The quantities of the paper's law and of the baselines, evaluated at a batch of samples.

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

**Payload range** (:class:`~fixedtime_robot.model.payload.PayloadRange`): :math:`m_1, m_2` are
exact over it (the inertia is bracketed by its ends, :meth:`~.sampling.Terms.bracket`); every
other quantity involves :math:`M^{-1}` of the payload, not convex in it, and is the worst of
:data:`~.sampling.PAYLOAD_LEVELS` levels from end to end at each sample. The terms ``Minv_Cu``
and ``Minv_g`` are then ``(B, L, n)``, one row per level, and :meth:`PaperEvaluator.fixed`
keeps the worst level once :math:`M_0` is known.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..model.dynamics import Dynamics
from .sampling import Family, Terms, worst_level

__all__ = ["PaperEvaluator", "PAPER_QUANTITIES"]

Array = NDArray[np.float64]

#: sampled quantities (maxima, except m1) checked by the hold-out
PAPER_QUANTITIES = ("m1", "m2", "b2", "b0_gravity", "baseline_b2", "baseline_b0_torque")


#: what each quantity of :meth:`PaperEvaluator.all` is computed from (the evaluate() outputs)
_INPUTS = {"m1": ("lam_min",), "m2": ("lam_max",), "b2": ("C0u", "Minv_Cu"),
           "b0_gravity": ("g0", "Minv_g"), "b0_disturbance": ("lam_max",)}


class PaperEvaluator:
    """The paper's law's and the baselines' quantities at a batch, given the plant family and
    the nominal model (see the module docstring)."""

    def __init__(self, family: Family, nominal: Dynamics, D: Array,
                 uncertainty: float | None = None) -> None:
        self.family, self.nominal, self.D = family, nominal, D
        self.a = uncertainty
        self.sqrtD = np.sqrt(D)
        self.m0 = 1.0  # set once m1, m2 are known

    def _lam(self, T: Terms) -> tuple[Array, Array]:
        sd = self.sqrtD
        W = 1.0 / sd
        if self.a is None and self.family.payload is None:
            lam = np.linalg.eigvalsh(T.get("Minv", lambda: np.linalg.inv(T.M))
                                     * sd[:, None] * sd[None, :])
            return lam[:, 0], lam[:, -1]
        # exact over the set: M_lo <= M <= M_hi (A + (1 -+ a) sum M_b + m_-+ M_p)
        M_lo, M_hi = T.bracket(self.a)
        return (1.0 / np.linalg.eigvalsh(M_hi * W[:, None] * W)[:, -1],
                1.0 / np.linalg.eigvalsh(M_lo * W[:, None] * W)[:, 0])

    def evaluate(self, s: dict[str, Array],
                 keys: Sequence[str] | None = None) -> dict[str, Array]:
        """The sampled terms (``lam_min``, ``lam_max``, ``C0u``, ``g0``, ``Minv_Cu``,
        ``Minv_g``) and the baselines' quantities, ``(B,)`` or ``(B, n)`` each (``keys``: only
        those)."""
        T0 = Terms(self.family, self.nominal, s)
        tau = s["tau"]
        levels = self.family.payload_levels()

        def Minv(T: Terms) -> Array:
            return T.get("Minv", lambda: np.linalg.inv(T.M))

        def Minv_Cu(T: Terms) -> Array:
            return T.get("Minv_Cu", lambda: np.einsum("bij,bj->bi", Minv(T), T.Cu))

        def Minv_g(T: Terms) -> Array:
            return T.get("Minv_g", lambda: np.einsum("bij,bj->bi", Minv(T), T.g))

        def dM(T: Terms) -> Array:
            return T.get("dM", lambda: T.M - T.Mh)

        def per_level(term: Callable[[Terms], Array]) -> Array:
            """``(B, n)`` without a payload, else ``(B, L, n)``: one row per level."""
            if self.family.payload is None:
                return term(T0)
            return np.stack([term(T0.at(m)) for m in levels], axis=1)

        def worst(quantity: Callable[[Terms], Array]) -> Array:
            return worst_level(T0, levels, quantity)

        terms = {
            "lam_min": lambda: T0.share("lam", lambda: self._lam(T0))[0],
            "lam_max": lambda: T0.share("lam", lambda: self._lam(T0))[1],
            "C0u": lambda: T0.Chu, "g0": lambda: T0.gh,
            "Minv_Cu": lambda: per_level(Minv_Cu), "Minv_g": lambda: per_level(Minv_g),
            "baseline_b2": lambda: worst(lambda T: np.linalg.norm(
                (T.Cu - T.Chu) - np.einsum("bij,bj->bi", dM(T), Minv_Cu(T)), axis=1)),
            "baseline_b0_torque": lambda: worst(lambda T: np.linalg.norm(
                np.einsum("bij,bj->bi", dM(T) @ Minv(T), tau) + (T.g - T.gh)
                - np.einsum("bij,bj->bi", dM(T), Minv_g(T)), axis=1)),
            "baseline_b0_disturbance": lambda: worst(lambda T: np.linalg.norm(
                T.Mh @ Minv(T), ord=2, axis=(1, 2))),
        }
        return {k: terms[k]() for k in (terms if keys is None else keys)}

    def fixed(self, r: dict[str, Array]) -> dict[str, Array]:
        """The Fixed TSMC's quantities, with M0 = m0 D (those ``r`` holds the terms of; with a
        payload range the worst of the levels ``Minv_Cu`` and ``Minv_g`` hold)."""
        W = 1.0 / self.sqrtD
        M0 = self.m0 * self.D
        out = {}

        def norm(hat: Array, minv_x: Array) -> Array:
            if minv_x.ndim == 3:  # (B, L, n): the worst level
                return np.linalg.norm(W * (hat[:, None, :] - M0 * minv_x), axis=2).max(axis=1)
            return np.linalg.norm(W * (hat - M0 * minv_x), axis=1)

        if "C0u" in r and "Minv_Cu" in r:
            out["b2"] = norm(r["C0u"], r["Minv_Cu"])
        if "g0" in r and "Minv_g" in r:
            out["b0_gravity"] = norm(r["g0"], r["Minv_g"])
        if "lam_max" in r:
            out["b0_disturbance"] = self.m0 * r["lam_max"] / np.sqrt(self.D.min())
        return out

    def all(self, s: dict[str, Array], keys: Sequence[str] | None = None) -> dict[str, Array]:
        """Every quantity (``keys``: only those, from only their terms)."""
        need = None if keys is None else list(dict.fromkeys(
            x for k in keys for x in _INPUTS.get(k, (k,))))
        r = self.evaluate(s, need)
        r.update(self.fixed(r))
        if "lam_min" in r:
            r["m1"] = r["lam_min"]
        if "lam_max" in r:
            r["m2"] = r["lam_max"]
        return r
