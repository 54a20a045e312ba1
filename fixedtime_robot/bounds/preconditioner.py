r"""How far M(q) spreads, and the diagonal preconditioner D of the paper's law.

On real arms the eigenvalues of :math:`M^{-1}(q)` spread over decades, so the paper's scalar
:math:`M_0` gives :math:`c` close to 1. A constant diagonal :math:`D` (``docs/
diagonal_preconditioner.md``) is chosen to minimise the sampled condition number of
:math:`D^{1/2}M^{-1}D^{1/2}`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..files.progress import task
from ..model.dynamics import Dynamics
from ..model.robots import Robot
from .cost import check_cost

__all__ = ["sample_inverse_inertia", "InertiaSpread", "inertia_spread", "choose_preconditioner"]

Array = NDArray[np.float64]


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
    check_cost(robot.n, samples, what="the spread of M(q)")
    from scipy.stats import qmc  # scipy.stats takes a second to import: only when sampling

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

    from scipy.optimize import minimize

    M = M[:: max(1, len(M) // 256)]  # a subsample keeps each evaluation cheap
    x0 = np.log(np.mean(np.diagonal(M, axis1=1, axis2=2), axis=0))
    best = min((x0, np.zeros(n)), key=cond)
    with task("bounds: choosing the preconditioner D", total=iterations,
              unit="iteration") as bar:
        res = minimize(cond, best, method="Nelder-Mead", callback=lambda _: bar.update(),
                       options={"maxiter": iterations, "xatol": 1e-4, "fatol": 1e-7,
                                "adaptive": True})
    x = res.x if res.fun < cond(best) else best
    D = np.exp(x - x.max())
    kappa = np.exp(cond(x))
    return D, float((kappa - 1) / (kappa + 1))
