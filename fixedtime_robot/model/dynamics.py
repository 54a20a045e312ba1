r"""Rigid-body dynamics of a model in generalized coordinates, single or batched.

For a state :math:`(q, \dot q)` with :math:`q \in \mathbb{R}^n` (joint angles and
displacements; a continuous joint's angle unwrapped) the plant (1) is

.. math:: M(q)\ddot q + C(q, \dot q)\dot q + g(q) = \tau.

:class:`Dynamics` evaluates its terms with Pinocchio. Every method takes either one state,
arrays of shape ``(n,)``, or a batch, arrays of shape ``(B, n)``; a batch goes through
Pinocchio's parallel calls (``rneaInParallel`` / ``abaInParallel`` on a ``ModelPool``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from ..exceptions import FixedTimeRobotError, InvalidArgumentError

__all__ = ["Dynamics", "shape_errors"]

Array = NDArray[np.float64]
F = TypeVar("F", bound=Callable[..., Any])


def shape_errors(what: str, count: int) -> Callable[[F], F]:
    """Turn the numpy or Pinocchio error of a wrong-shaped call into InvalidArgumentError.

    The check runs only once the call has failed, so the hot path pays nothing for it. The
    first ``count`` array arguments after ``self`` (and any ``t``, skipped when ``what``
    names a controller) must share one shape ``(n,)`` or ``(B, n)``.
    """
    def wrap(method: F) -> F:
        @functools.wraps(method)
        def checked(self: Any, *args: Any) -> Any:
            try:
                return method(self, *args)
            except FixedTimeRobotError:
                raise
            except Exception as exc:
                arrays = args[1:1 + count] if what.endswith("compute_torque") else args[:count]
                shapes = [np.shape(a) for a in arrays]
                n = self.n
                if any(len(sh) not in (1, 2) or sh[-1] != n for sh in shapes) or \
                        len(set(shapes)) > 1:
                    raise InvalidArgumentError(
                        f"{what}: expected arrays of one shape (n,) or (B, n) with n = {n}, got "
                        f"shapes {shapes}") from exc
                raise
        return checked  # type: ignore[return-value]
    return wrap


class Dynamics:
    """The dynamics terms of one Pinocchio model.

    Args:
        model: the Pinocchio model. It is copied, so later changes to it do not leak in.
        threads: threads for batched calls.

    Attributes:
        model: the (copied) model.
        n: number of generalized coordinates, ``model.nv``.
    """

    def __init__(self, model: pin.Model, threads: int = 1) -> None:
        if not isinstance(model, pin.Model):
            raise InvalidArgumentError(f"Dynamics needs a pinocchio.Model, got "
                                       f"{type(model).__name__}")
        self.model = pin.Model(model)
        self.data = self.model.createData()
        self.n = int(self.model.nv)
        self.threads = max(1, int(threads))
        self._pool: pin.ModelPool | None = None
        self._lower = np.tril_indices(self.n, -1)
        # Continuous joints: nq = 2 (cos, sin) for nv = 1 (the angle).
        self._identity = self.model.nq == self.model.nv
        self._cont_q: list[int] = []
        self._cont_v: list[int] = []
        self._plain_q: list[int] = []
        self._plain_v: list[int] = []
        for j in range(1, self.model.njoints):
            jm = self.model.joints[j]
            if jm.nq == 2 and jm.nv == 1:
                self._cont_q.append(jm.idx_q)
                self._cont_v.append(jm.idx_v)
            else:
                self._plain_q += list(range(jm.idx_q, jm.idx_q + jm.nq))
                self._plain_v += list(range(jm.idx_v, jm.idx_v + jm.nv))

    # ------------------------------------------------------------------ coordinates
    @shape_errors("Dynamics.configuration", 1)
    def configuration(self, q: Array) -> Array:
        """Pinocchio configuration from generalized coordinates.

        Args:
            q: generalized coordinates, ``(n,)`` or ``(B, n)``.

        Returns:
            ``(nq,)`` or ``(B, nq)``.
        """
        if self._identity:
            return q
        q = np.asarray(q, dtype=float)
        out = np.empty(q.shape[:-1] + (self.model.nq,))
        out[..., self._plain_q] = q[..., self._plain_v]
        angle = q[..., self._cont_v]
        out[..., self._cont_q] = np.cos(angle)
        out[..., [i + 1 for i in self._cont_q]] = np.sin(angle)
        return out

    def _threads(self, B: int) -> int:
        # Small batches run on one thread: OpenMP workers spinning beside BLAS threads cost
        # far more than they save there (measured 8x slower on 15-row batches).
        return self.threads if B >= 512 else 1

    def _batch(self, B: int) -> pin.ModelPool:
        # One model/data copy per thread; the parallel calls split any batch size among them.
        if self._pool is None:
            self._pool = pin.ModelPool(self.model, self.threads)
        return self._pool

    def _pool_for(self, threads: int) -> pin.ModelPool:
        pool = self._batch(threads)
        if pool.size() < threads:
            self._pool = pool = pin.ModelPool(self.model, threads)
        return pool

    def rnea_rows(self, q: Array, v: Array, a: Array, out: Array, threads: int = 1) -> None:
        """``rneaInParallel`` on C-contiguous ``(B, n)`` rows into ``out``, no copies (Pinocchio
        reads and writes the ``(n, B)`` column-major transposes in place). Identity
        configurations only (``nq == nv``); the caller checks the shapes."""
        pin.rneaInParallel(threads, self._pool_for(threads), q.T, v.T, a.T, out.T)

    def aba_rows(self, q: Array, v: Array, tau: Array, out: Array, threads: int = 1) -> None:
        """``abaInParallel`` on C-contiguous ``(B, n)`` rows into ``out`` (see
        :meth:`rnea_rows`)."""
        pin.abaInParallel(threads, self._pool_for(threads), q.T, v.T, tau.T, out.T)

    def _rnea(self, q: Array, v: Array, a: Array) -> Array:
        if np.ndim(q) == 1:
            return pin.rnea(self.model, self.data, self.configuration(q), v, a).copy()
        B = q.shape[0]
        qp = np.asfortranarray(self.configuration(q).T)
        out = np.zeros((self.n, B), order="F")
        pin.rneaInParallel(self._threads(B), self._batch(B), qp, np.asfortranarray(v.T),
                           np.asfortranarray(a.T), out)
        return out.T

    # ------------------------------------------------------------------ terms
    @shape_errors("Dynamics.nle", 2)
    def nle(self, q: Array, v: Array) -> Array:
        r"""Nonlinear effects :math:`C(q, \dot q)\dot q + g(q)` [N m].

        Args:
            q: ``(n,)`` or ``(B, n)``.
            v: velocities, same shape.

        Returns:
            Same shape as ``v``.
        """
        return self._rnea(q, v, np.zeros_like(v))

    @shape_errors("Dynamics.gravity", 1)
    def gravity(self, q: Array) -> Array:
        """Gravity torque :math:`g(q)` [N m], shape of ``q``."""
        z = np.zeros_like(q)
        return self._rnea(q, z, z)

    @shape_errors("Dynamics.inverse_dynamics", 3)
    def inverse_dynamics(self, q: Array, v: Array, a: Array) -> Array:
        r""":math:`M(q)\ddot q + C(q,\dot q)\dot q + g(q)` [N m] (RNEA), shape of ``v``."""
        return self._rnea(q, v, a)

    @shape_errors("Dynamics.mass_times", 2)
    def mass_times(self, q: Array, x: Array) -> Array:
        """:math:`M(q) x` without forming :math:`M`, shape of ``x``."""
        z = np.zeros_like(x)
        return self._rnea(q, z, x) - self._rnea(q, z, z)

    @shape_errors("Dynamics.mass_matrix", 1)
    def mass_matrix(self, q: Array) -> Array:
        """:math:`M(q)`, ``(n, n)`` or ``(B, n, n)``, symmetric, armature included."""
        lo, up = self._lower  # CRBA fills the upper triangle: mirror it
        if np.ndim(q) == 1:
            M = pin.crba(self.model, self.data, self.configuration(q)).copy()
            M[lo, up] = M[up, lo]
            return M
        out = np.empty((q.shape[0], self.n, self.n))
        qp = self.configuration(q)
        for i in range(q.shape[0]):
            out[i] = pin.crba(self.model, self.data, qp[i])
        out[:, lo, up] = out[:, up, lo]
        return out

    @shape_errors("Dynamics.coriolis_matrix", 2)
    def coriolis_matrix(self, q: Array, v: Array) -> Array:
        r""":math:`C(q, \dot q)` with :math:`\dot M - 2C` skew-symmetric, ``(n, n)``."""
        return pin.computeCoriolisMatrix(self.model, self.data, self.configuration(q), v).copy()

    def coriolis_times(self, q: Array, v: Array, w: Array) -> Array:
        r""":math:`C(q, v)\,w` for the Christoffel factorization, by polarization (two RNEA).

        :math:`C(q, v)w` is symmetric bilinear in :math:`(v, w)` for that factorization and
        :math:`C(q, x)x + g(q)` = ``rnea(q, x, 0)``, so
        :math:`C(q, v)w = \tfrac14[\mathrm{rnea}(q, v + w, 0) - \mathrm{rnea}(q, v - w, 0)]`.
        It equals ``pin.computeCoriolisMatrix(q, v) @ w`` (tested).

        Args:
            q: ``(n,)`` or ``(B, n)``.
            v: velocities, same shape.
            w: vectors, same shape.

        Returns:
            Same shape as ``w`` [N m].
        """
        return 0.25 * (self.nle(q, v + w) - self.nle(q, v - w))

    def coriolis_gravity(self, q: Array, v: Array, w: Array) -> Array:
        r""":math:`C(q, v)\,w + g(q)` in two RNEA calls.

        With :math:`Q(x) = C(q, x)x`: :math:`\tfrac54\,\mathrm{rnea}(q, (v+w)/\sqrt5, 0)
        - \tfrac14\,\mathrm{rnea}(q, v - w, 0) = \tfrac14[Q(v+w) - Q(v-w)] + g`.

        Args:
            q: ``(n,)`` or ``(B, n)``.
            v: velocities, same shape.
            w: vectors, same shape.

        Returns:
            Same shape as ``w`` [N m].
        """
        return 1.25 * self.nle(q, (v + w) / np.sqrt(5.0)) - 0.25 * self.nle(q, v - w)

    @shape_errors("Dynamics.forward_dynamics", 3)
    def forward_dynamics(self, q: Array, v: Array, tau: Array) -> Array:
        r""":math:`\ddot q = M^{-1}(\tau - C\dot q - g)` (ABA), shape of ``v``."""
        if np.ndim(q) == 1:
            return pin.aba(self.model, self.data, self.configuration(q), v, tau).copy()
        B = q.shape[0]
        out = np.zeros((self.n, B), order="F")
        pin.abaInParallel(self._threads(B), self._batch(B),
                          np.asfortranarray(self.configuration(q).T), np.asfortranarray(v.T),
                          np.asfortranarray(tau.T), out)
        return out.T
