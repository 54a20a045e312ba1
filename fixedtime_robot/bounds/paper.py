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
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..model.dynamics import Dynamics
from .sampling import Family

__all__ = ["PaperEvaluator", "PAPER_QUANTITIES"]

Array = NDArray[np.float64]

#: sampled quantities (maxima, except m1) checked by the hold-out
PAPER_QUANTITIES = ("m1", "m2", "b2", "b0_gravity", "baseline_b2", "baseline_b0_torque")


class PaperEvaluator:
    """The paper's law's and the baselines' quantities at a batch, given the plant family and
    the nominal model (see the module docstring)."""

    def __init__(self, family: Family, nominal: Dynamics, D: Array,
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
