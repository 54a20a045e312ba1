r"""Implicit Coulomb + viscous friction: backward Euler over the held period, exact stiction.

The realism layer's true plant (:mod:`.realism`, ``friction_model="implicit"``) applies per
joint the friction :math:`\tau_f = B\dot q + F_c\operatorname{sgn}(\dot q)` with the set-valued
sign :math:`\operatorname{sgn}(0) = [-1, 1]` (a joint sticks while the torque on it stays within
:math:`F_c`). Over one control period :math:`h` with the torque held:

1. RK4 integrates the plant *without* friction over the period (as the ideal simulator does),
   from :math:`(q_k, \dot q_k)` to :math:`(q_f, v_f)`;
2. the end velocity :math:`v^+` is the minimiser of the strongly convex problem

   .. math:: \min_v\; \tfrac12 (v - v_f)^\top \tfrac{M(q_f)}{h} (v - v_f)
             + \tfrac12 v^\top \operatorname{diag}(B)\, v + \textstyle\sum_i F_{c,i} |v_i|,

   whose optimality condition

   .. math:: \Big(\tfrac{M}{h} + \operatorname{diag} B\Big) v^+
             + F_c \circ \partial|v^+| \ni \tfrac{M}{h} v_f

   is backward Euler of the friction impulse, :math:`M (v^+ - v_f) = -h\,\tau_f(v^+)`, with
   the set-valued sign: stiction up to :math:`F_c`, no regularisation, no stiffness limit on
   :math:`h` (it is unconditionally stable);
3. the positions take the friction's velocity change as accrued linearly over the period,

   .. math:: q^+ = q_f + \tfrac h2 (v^+ - v_f),

   and a joint at rest at both ends of the period (:math:`\dot q_{k,i} = v^+_i = 0`: stiction
   held it) keeps its position, :math:`q^+_i = q_{k,i}` exactly. (The formula alone leaves it
   :math:`\tfrac{h^2}{12}(a_{1,i} - a_{4,i})` away, RK4's curvature of the frictionless motion
   between its first and last stage accelerations: zero for a constant acceleration, e.g. one
   joint under a constant torque without gravity, :math:`O(h^3)` otherwise.)

The step is first order in :math:`h` (backward Euler, and friction split from the RK4): on one
joint from rest under :math:`\tau > F_c`, :math:`I(v^+ - v)/h = \tau - F_c - Bv^+` exactly and
the velocity is within :math:`\lambda h v_\infty/(2e)` of the exact one,
:math:`\lambda = B/I` (``tests/test_friction.py``).

The friction torque applied over the period is :math:`f = \tfrac{M}{h}(v_f - v^+)` [N m]
(the impulse over :math:`h`); by the optimality condition :math:`f_i = B_i v^+_i + F_{c,i}
\operatorname{sgn}(v^+_i)` on a sliding joint and :math:`|f_i| \le F_{c,i}` on a stuck one
(:math:`v^+_i = 0`).

**Dissipation.** Multiplying the optimality condition by :math:`v^{+\top}`:
:math:`v^{+\top} \tfrac{M}{h}(v_f - v^+) = v^{+\top} B v^+ + \sum_i F_{c,i}|v^+_i| \ge 0`, so
:math:`\|v^+\|_M^2 \le \langle v^+, v_f\rangle_M \le \|v^+\|_M \|v_f\|_M` and

.. math:: \tfrac12 v_f^\top M v_f - \tfrac12 v^{+\top} M v^+ \ge \tfrac12\|v_f - v^+\|_M^2
          + h\,\big(v^{+\top} B v^+ + \textstyle\sum_i F_{c,i}|v^+_i|\big) \ge 0

(:math:`M = M(q_f)`): the step never adds kinetic energy.

**The solver** (:func:`coulomb_descent`) is exact coordinate descent on the problem above,
:math:`A = M/h + \operatorname{diag}B`, :math:`r = (M/h)v_f`: per joint the soft threshold
:math:`w = r_i - \sum_{j\ne i} A_{ij} v_j`, :math:`v_i = 0` if :math:`|w| \le F_{c,i}`, else
:math:`(w - F_{c,i}\operatorname{sgn} w)/A_{ii}`, swept from :math:`v = v_f`. Each sweep
decreases the objective; it stops when a sweep changes no :math:`v_i` by more than
``tol`` :math:`\max_i|v_i|`. Coordinate descent alone converges linearly, slowly where
:math:`M` couples its joints strongly (up to ~1000 sweeps on Panda or xArm7 measured at
:math:`10^{-13}`); so once two sweeps in a row give the same pattern :math:`\sigma_i \in
\{-1, 0, 1\}` (stuck or sliding, and which way) it also tries the exact minimiser on that
pattern, :math:`A_{SS} v_S = r_S - F_{c,S}\circ\sigma_S`, :math:`v_{\bar S} = 0`, and keeps it
if it satisfies the optimality conditions (:math:`\operatorname{sgn} v_S = \sigma_S`,
:math:`|r_i - A_{iS} v_S| \le F_{c,i}` off :math:`S`): then it is *the* minimiser, to roundoff.
Measured over 600 random states per arm (Panda, kinova, xArm7, Z1, SO-100, su2020_2dof; h = 1
ms, lab's and industrial's friction): 2 sweeps at the median, 9-28 at the 99th percentile, 178
at most (Panda); it agrees with plain coordinate descent run to 1e-15 within 6e-14 (relative).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..controllers.allocation import solve_block
from ..exceptions import InvalidArgumentError
from ..jit import kernel

__all__ = ["FrictionStep", "coulomb_descent", "friction_row", "friction_rows",
           "implicit_friction", "step", "TOLERANCE", "MAX_SWEEPS"]

Array = NDArray[np.float64]

#: the coordinate descent's stopping rule: no velocity changed by more than this, relative
TOLERANCE = 1e-13
#: the most coordinate-descent sweeps per period (the iterate is then returned as it is)
MAX_SWEEPS = 10_000


@kernel
def coulomb_descent(A: Array, r: Array, fc: Array, v: Array, tol: float,
                    max_sweeps: int) -> int:
    r"""``v`` :math:`\leftarrow \arg\min_v \tfrac12 v^\top A v - r^\top v + \sum_i f_{c,i}
    |v_i|` in place, by exact coordinate descent from the given ``v`` (module docstring).

    Args:
        A: the SPD matrix ``(n, n)`` (every entry read; the pattern solve reads its upper
            triangle).
        r: the linear term ``(n,)``.
        fc: the Coulomb levels :math:`\ge 0`, ``(n,)``.
        v: the start ``(n,)``, overwritten by the minimiser.
        tol: stop when a sweep changes no entry by more than ``tol * max|v|``.
        max_sweeps: the most sweeps.

    Returns:
        The number of sweeps done; ``-1`` when ``max_sweeps`` passed without convergence
        (``v`` holds the last iterate).
    """
    n = r.shape[0]
    sig = np.zeros(n, np.int64)
    prev = np.zeros(n, np.int64)
    idx = np.empty(n, np.int64)
    rhs = np.empty(n)
    x = np.empty(n)
    for sweep in range(max_sweeps):
        change = 0.0
        scale = 0.0
        for i in range(n):
            w = r[i]
            for j in range(n):
                if j != i:
                    w -= A[i, j] * v[j]
            if abs(w) <= fc[i]:
                y = 0.0
                sig[i] = 0
            elif w > 0.0:
                y = (w - fc[i]) / A[i, i]
                sig[i] = 1
            else:
                y = (w + fc[i]) / A[i, i]
                sig[i] = -1
            change = max(change, abs(y - v[i]))
            scale = max(scale, abs(y))
            v[i] = y
        if change <= tol * scale:
            return sweep + 1
        same = sweep > 0
        for i in range(n):
            same = same and sig[i] == prev[i]
            prev[i] = sig[i]
        if not same:
            continue
        # the same pattern twice: the exact minimiser on it, kept if it is optimal
        m = 0
        for i in range(n):
            if sig[i] != 0:
                idx[m] = i
                rhs[m] = r[i] - fc[i] * sig[i]
                m += 1
        solve_block(A, idx, m, rhs, x)
        ok = True
        for a in range(m):
            ok = ok and x[a] * sig[idx[a]] > 0.0
        for i in range(n):
            if ok and sig[i] == 0:
                w = r[i]
                for a in range(m):
                    w -= A[i, idx[a]] * x[a]
                ok = abs(w) <= fc[i]
        if ok:
            for i in range(n):
                v[i] = 0.0
            for a in range(m):
                v[idx[a]] = x[a]
            return sweep + 1
    return -1


@kernel
def friction_row(M: Array, h: float, viscous: Array, coulomb: Array, q: Array, v: Array,
                 q_f: Array, v_f: Array, tol: float, max_sweeps: int, q_out: Array,
                 v_out: Array, f_out: Array) -> int:
    r"""One arm's friction step (module docstring): ``q_out, v_out`` :math:`= (q^+, v^+)` and
    ``f_out`` the friction torque :math:`\tfrac{M}{h}(v_f - v^+)` [N m].

    Args:
        M: :math:`M(q_f)` ``(n, n)``, its upper triangle read (CRBA's).
        h: the period [s].
        viscous: B ``(n,)`` [N m s/rad].
        coulomb: F_c ``(n,)`` [N m].
        q: positions at the period's start ``(n,)``.
        v: velocities at the period's start ``(n,)``.
        q_f: positions at its end without friction ``(n,)``.
        v_f: velocities at its end without friction ``(n,)``.
        tol: see :func:`coulomb_descent`.
        max_sweeps: see :func:`coulomb_descent`.
        q_out: ``(n,)``, written.
        v_out: ``(n,)``, written.
        f_out: ``(n,)``, written.

    Returns:
        The sweeps (:func:`coulomb_descent`); 0 for a non-finite row, which passes through
        unchanged (``f_out`` = 0) for the caller's divergence check.
    """
    n = v_f.shape[0]
    total = 0.0
    for i in range(n):
        total += q_f[i] + v_f[i]
        for j in range(i, n):
            total += M[i, j]
    if not math.isfinite(total):
        for i in range(n):
            q_out[i] = q_f[i]
            v_out[i] = v_f[i]
            f_out[i] = 0.0
        return 0
    A = np.empty((n, n))
    r = np.empty(n)
    for i in range(n):
        for j in range(i, n):
            a = M[i, j] / h
            A[i, j] = a
            A[j, i] = a
    for i in range(n):
        ri = 0.0
        for j in range(n):
            ri += A[i, j] * v_f[j]
        r[i] = ri
        v_out[i] = v_f[i]
    for i in range(n):
        A[i, i] += viscous[i]
    sweeps = coulomb_descent(A, r, coulomb, v_out, tol, max_sweeps)
    for i in range(n):
        A[i, i] -= viscous[i]
    for i in range(n):
        fi = 0.0
        for j in range(n):
            fi += A[i, j] * (v_f[j] - v_out[j])
        f_out[i] = fi
        if v[i] == 0.0 and v_out[i] == 0.0:
            q_out[i] = q[i]  # held by stiction over the whole period
        else:
            q_out[i] = q_f[i] + 0.5 * h * (v_out[i] - v_f[i])
    return sweeps


@kernel
def friction_rows(M: Array, h: float, viscous: Array, coulomb: Array, q: Array, v: Array,
                  q_f: Array, v_f: Array, tol: float, max_sweeps: int, q_out: Array,
                  v_out: Array, f_out: Array, sweeps: NDArray[np.int64]) -> None:
    """:func:`friction_row` on each row: ``M`` ``(m, n, n)``, every other array ``(m, n)``,
    ``sweeps`` ``(m,)``. Serial: a row costs about a microsecond."""
    for b in range(v_f.shape[0]):
        sweeps[b] = friction_row(M[b], h, viscous[b], coulomb[b], q[b], v[b], q_f[b], v_f[b],
                                 tol, max_sweeps, q_out[b], v_out[b], f_out[b])


class FrictionStep(NamedTuple):
    r"""The end of a period with friction.

    Attributes:
        q: positions :math:`q^+`, shape of ``q_f``.
        v: velocities :math:`v^+`, shape of ``v_f``.
        tau: the friction torque applied over the period :math:`\tfrac{M}{h}(v_f - v^+)`
            [N m], shape of ``v_f``.
        sweeps: coordinate-descent sweeps, ``()`` or ``(B,)`` (-1: not converged).
    """

    q: Array
    v: Array
    tau: Array
    sweeps: NDArray[np.int64]


def _c(x: ArrayLike) -> Array:
    return np.ascontiguousarray(x, dtype=float)


def implicit_friction(M: ArrayLike, h: float, q: ArrayLike, v: ArrayLike, q_f: ArrayLike,
                      v_f: ArrayLike, viscous: ArrayLike, coulomb: ArrayLike, *,
                      tol: float = TOLERANCE, max_sweeps: int = MAX_SWEEPS) -> FrictionStep:
    r"""Backward-Euler Coulomb + viscous friction over one period (module docstring).

    Args:
        M: the mass matrix at the frictionless end :math:`M(q_f)`, ``(n, n)`` or, for a
            batch, ``(B, n, n)`` [kg m^2]; its upper triangle is read.
        h: the period [s], > 0.
        q: positions at the period's start [rad or m], ``(n,)`` or ``(B, n)``.
        v: velocities at the period's start [rad/s or m/s], same shape.
        q_f: positions at the period's end without friction (RK4), same shape.
        v_f: velocities at the period's end without friction, same shape.
        viscous: B [N m s/rad] >= 0, a number, ``(n,)`` or ``(B, n)``.
        coulomb: F_c [N m] >= 0, a number, ``(n,)`` or ``(B, n)``.
        tol: the coordinate descent's relative stopping change.
        max_sweeps: the most sweeps.

    Returns:
        The :class:`FrictionStep` (new arrays; the inputs are not modified).

    Raises:
        InvalidArgumentError: shapes that do not agree, ``h <= 0``, or a negative friction.
    """
    v_f = _c(v_f)
    shape = v_f.shape
    if v_f.ndim not in (1, 2) or shape[-1] < 1:
        raise InvalidArgumentError(f"implicit_friction: v_f must be (n,) or (B, n), got "
                                   f"shape {shape}")
    n = shape[-1]
    q, v, q_f = (_c(x) for x in (q, v, q_f))
    M = _c(M)
    if q.shape != shape or v.shape != shape or q_f.shape != shape or \
            M.shape != shape + (n,):
        raise InvalidArgumentError(f"implicit_friction: q, v, q_f, v_f must share one shape "
                                   f"(n,) or (B, n) and M be (..., n, n); got {q.shape}, "
                                   f"{v.shape}, {q_f.shape}, {shape} and M {M.shape}")
    if not (np.isfinite(h) and h > 0):
        raise InvalidArgumentError(f"implicit_friction: h must be > 0 s, got {h!r}")
    try:
        B, Fc = (_c(np.broadcast_to(np.asarray(x, float), shape)) for x in (viscous, coulomb))
    except ValueError:
        raise InvalidArgumentError(f"implicit_friction: viscous and coulomb must be numbers, "
                                   f"(n,) or {shape}; got {np.shape(viscous)} and "
                                   f"{np.shape(coulomb)}") from None
    if not (np.all(B >= 0) and np.all(Fc >= 0)):
        raise InvalidArgumentError("implicit_friction: viscous and coulomb must be >= 0")
    return step(M, float(h), B, Fc, q, v, q_f, v_f, tol=float(tol), max_sweeps=int(max_sweeps))


def step(M: Array, h: float, viscous: Array, coulomb: Array, q: Array, v: Array, q_f: Array,
         v_f: Array, *, tol: float = TOLERANCE, max_sweeps: int = MAX_SWEEPS) -> FrictionStep:
    """:func:`implicit_friction` without its checks (the simulators' per-period call): every
    array C-contiguous float64 of the shapes there, ``viscous`` and ``coulomb`` of the shape of
    ``v_f``."""
    shape = v_f.shape
    q_out, v_out, f_out = np.empty(shape), np.empty(shape), np.empty(shape)
    if v_f.ndim == 1:
        s = friction_row(M, h, viscous, coulomb, q, v, q_f, v_f, tol, max_sweeps, q_out,
                         v_out, f_out)
        return FrictionStep(q_out, v_out, f_out, np.array(s))
    sweeps = np.empty(shape[0], np.int64)
    friction_rows(M, h, viscous, coulomb, q, v, q_f, v_f, tol, max_sweeps, q_out, v_out,
                  f_out, sweeps)
    return FrictionStep(q_out, v_out, f_out, sweeps)
