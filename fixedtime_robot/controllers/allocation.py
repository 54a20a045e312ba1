r"""Torque allocation under the actuators' limits in the :math:`\hat M^{-1}` metric: the box QP

.. math:: \tau = \Pi(\tau^{cmd}) = \arg\min_{|\tau_i| \le \bar\tau_i}
          (\tau - \tau^{cmd})^\top \hat M^{-1} (\tau - \tau^{cmd})

that ``fixed-tsmc-metric`` applies to its torque (``docs/passivity_form.md``, "the metric
form"). In acceleration form (:math:`\Delta\tau = \hat M\Delta a`) the cost is
:math:`\Delta a^\top\hat M\Delta a`: the commanded acceleration stays exact on every joint that
is not at a limit. With :math:`\tau^{cmd} = \tau_{ff} - \gamma\hat M s` and :math:`\tau_{ff}`
inside the box, the projection inequality gives :math:`s^\top(\tau - \tau_{ff}) \le
-\|\tau - \tau_{ff}\|^2_{\hat M^{-1}}/\gamma \le 0` (the feedback still descends the Lyapunov
function); far from the surface the result tends to :math:`-\bar\tau\operatorname{sgn}(s)`.
Without limits (``inf``) it is the identity.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..jit import kernel

__all__ = ["project_box", "solve_block"]

Array = NDArray[np.float64]


@kernel
def solve_block(A: Array, idx: NDArray[np.int64], m: int, rhs: Array, x: Array) -> None:
    """x[:m] = A[idx, idx]^-1 rhs[:m] for the SPD block of A on idx[:m] (Cholesky of a local
    copy; A's upper triangle is read)."""
    Lm = np.empty((m, m))
    for a in range(m):
        for b in range(a + 1):
            i, j = idx[a], idx[b]
            v = A[i, j] if i <= j else A[j, i]
            for c in range(b):
                v -= Lm[a, c] * Lm[b, c]
            if a == b:
                Lm[a, a] = math.sqrt(max(v, 1e-300))
            else:
                Lm[a, b] = v / Lm[b, b]
    for a in range(m):
        v = rhs[a]
        for c in range(a):
            v -= Lm[a, c] * x[c]
        x[a] = v / Lm[a, a]
    for a in range(m - 1, -1, -1):
        v = x[a]
        for c in range(a + 1, m):
            v -= Lm[c, a] * x[c]
        x[a] = v / Lm[a, a]


@kernel
def project_box(M: Array, c: Array, lim: Array, tau: Array) -> int:
    r"""``tau`` = argmin over :math:`|\tau_i| \le` ``lim[i]`` of
    :math:`(\tau - c)^\top M^{-1}(\tau - c)` (M SPD, upper triangle read); returns the number
    of joints at a limit (0: ``c`` was inside and ``tau = c``).

    Acceleration form: with :math:`\Delta\tau = M\Delta a` the cost is
    :math:`\Delta a^\top M\Delta a` and its gradient in :math:`\tau` is :math:`\Delta a`. For
    a working set A held at bounds :math:`b_A`, the minimiser has :math:`\Delta a_F = 0`,
    :math:`M_{AA}\Delta a_A = b_A - c_A`, :math:`\tau_F = c_F + M_{FA}\Delta a_A`; KKT:
    :math:`\Delta a_i \le 0` at an upper bound, :math:`\ge 0` at a lower one. Primal active
    set from :math:`\operatorname{clip}(c)` (feasible): step to the working set's minimiser,
    cut at the first bound crossed (it joins the set), or release the joint with the largest
    wrong-signed :math:`\Delta a`. Finite for a strictly convex QP; capped at 8n iterations
    (the iterate stays feasible and no worse than the clip).
    """
    n = c.shape[0]
    inside = True
    for i in range(n):
        if abs(c[i]) > lim[i]:
            inside = False
    if inside:
        for i in range(n):
            tau[i] = c[i]
        return 0
    act = np.zeros(n, np.int64)  # 0 free, +1 upper, -1 lower
    for i in range(n):
        if c[i] > lim[i]:
            tau[i] = lim[i]
            act[i] = 1
        elif c[i] < -lim[i]:
            tau[i] = -lim[i]
            act[i] = -1
        else:
            tau[i] = c[i]
    idx = np.empty(n, np.int64)
    rhs = np.empty(n)
    da = np.empty(n)
    star = np.empty(n)
    for _ in range(8 * n):
        m = 0
        for i in range(n):
            if act[i] != 0:
                idx[m] = i
                rhs[m] = act[i] * lim[i] - c[i]
                m += 1
        if m > 0:
            solve_block(M, idx, m, rhs, da)
        for i in range(n):
            if act[i] != 0:
                star[i] = act[i] * lim[i]
            else:
                v = c[i]
                for a in range(m):
                    j = idx[a]
                    v += (M[i, j] if i <= j else M[j, i]) * da[a]
                star[i] = v
        step = 1.0
        block = -1
        for i in range(n):
            if act[i] == 0:
                p = star[i] - tau[i]
                if p > 0.0 and star[i] > lim[i]:
                    t = (lim[i] - tau[i]) / p
                    if t < step:
                        step, block = t, i
                elif p < 0.0 and star[i] < -lim[i]:
                    t = (-lim[i] - tau[i]) / p
                    if t < step:
                        step, block = t, i
        for i in range(n):
            tau[i] += step * (star[i] - tau[i])
        if block >= 0:
            tau[block] = lim[block] if tau[block] > 0.0 else -lim[block]
            act[block] = 1 if tau[block] > 0.0 else -1
            continue
        worst = 0.0
        leave = -1
        for a in range(m):
            i = idx[a]
            wrong = act[i] * da[a]
            if wrong > worst:
                worst, leave = wrong, i
        if leave < 0:
            break
        act[leave] = 0
    m = 0
    for i in range(n):
        if act[i] != 0:
            m += 1
    return max(m, 1)
