r"""The controller interface and the logic every sliding-mode law shares.

A controller maps the measured state and the desired motion to a torque request:
``compute_torque(t, q, v, ref) -> tau`` with ``q, v`` of shape ``(n,)`` (one arm) or ``(B, n)``
(a batch of arms in lockstep). It never saturates: the simulator applies the torque limits.
After each call, :attr:`Controller.s` holds the sliding variable it used, same shape as ``q``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..dynamics import Dynamics, shape_errors
from ..trajectories import Reference
from ..validation import in_range, positive_diagonal

__all__ = ["Controller", "positive_diagonal", "in_range", "unit_direction"]

Array = NDArray[np.float64]


def unit_direction(s: Array, norm: Array, phi: float | Array) -> Array:
    r"""The switching direction :math:`s / (\|s\| + \varphi)`, defined everywhere.

    For the discontinuous law (``phi = 0``) it is 0 where :math:`s = 0` exactly: (24) leaves
    :math:`s/\|s\|` undefined there, and any unit vector would be as valid; 0 is the
    set-valued map's minimum-norm element.

    Args:
        s: the (weighted) sliding variable, ``(..., n)``.
        norm: its norm, ``(..., 1)``.
        phi: boundary-layer width >= 0, scalar or ``(..., 1)``.

    Returns:
        ``(..., n)``.
    """
    den = norm + phi
    return np.divide(s, den, out=np.zeros_like(s), where=den > 0)


class Controller(ABC):
    """Base of every control law.

    Subclasses set :attr:`name`, validate their gains in ``__init__`` (raising
    :class:`~fixedtime_robot.exceptions.InvalidGainError`), store them with
    :meth:`_record`, and implement :meth:`compute_torque`.

    Args:
        nominal: the nominal model the law knows (never the true plant).

    Attributes:
        name: registry name.
        nominal: the nominal :class:`~fixedtime_robot.dynamics.Dynamics`.
        n: number of joints.
        s: the sliding variable of the last call, ``(n,)`` or ``(B, n)``.
    """

    name: ClassVar[str] = "controller"

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        impl = cls.__dict__.get("compute_torque")
        if impl is not None and not getattr(impl, "__isabstractmethod__", False):
            # wrong shapes: InvalidArgumentError instead of numpy's or Pinocchio's error
            cls.compute_torque = shape_errors(f"{cls.__name__}.compute_torque", 2)(impl)

    def __init__(self, nominal: Dynamics) -> None:
        self.nominal = nominal
        self.n = nominal.n
        self.s: Array = np.zeros(self.n)
        self._params: dict[str, Any] = {}

    @abstractmethod
    def compute_torque(self, t: float, q: Array, v: Array, ref: Reference) -> Array:
        """The torque request.

        Args:
            t: time [s].
            q: measured positions, ``(n,)`` or ``(B, n)``.
            v: measured velocities, same shape.
            ref: desired motion, arrays broadcastable to ``q``.

        Returns:
            Torque [N m], same shape as ``q``; not saturated.
        """

    @staticmethod
    def errors(q: Array, v: Array, ref: Reference) -> tuple[Array, Array]:
        r"""Tracking errors :math:`e = q - q_d` and :math:`\dot e = \dot q - \dot q_d`."""
        return q - ref.q, v - ref.v

    def _record(self, **params: Any) -> None:
        self._params = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                        for k, v in params.items()}

    @property
    def params(self) -> dict[str, Any]:
        """The gains as given to the constructor, JSON-ready."""
        return dict(self._params)

    @property
    def continuous(self) -> bool:
        """True for a boundary-layer (chattering-free) form."""
        return self._params.get("phi") not in (None, 0, 0.0)

    def diagnostics(self) -> dict[str, Any]:
        """Run-time figures the law kept (e.g. the largest sampled-data layer gain)."""
        return {}

    def reset(self) -> None:
        """Clear run-time state before a new run."""
        self.s = np.zeros(self.n)


class NominalInertiaSMC(Controller):
    r"""Shared part of the baselines that use the nominal inertia :math:`M_0(q)`.

    Their robust term (69) is

    .. math:: u_1 = -\big(b_0 + b_1\|q\| + b_2\|\dot q\|^2 + k_1/\|M_0^{-1}(q)\|\big)
              \frac{s}{\|s\| (+\varphi)},

    with :math:`1/\|M_0^{-1}(q)\|_2 = \lambda_{\min}(M_0(q))`, and b0, b1, b2 bounding the
    classic lumped uncertainty :math:`\|\Delta M\ddot q + \Delta C\dot q + \Delta g + d\|`.

    Args:
        nominal: nominal model.
        k1: gain > 0 [rad/s^2] on the reaching term.
        b0: bound constant [N m], >= 0.
        b1: bound coefficient on :math:`\|q\|`, >= 0.
        b2: bound coefficient on :math:`\|\dot q\|^2`, >= 0.
        phi: boundary layer > 0, or None for the discontinuous law.
    """

    def __init__(self, nominal: Dynamics, *, k1: float, b0: float, b1: float, b2: float,
                 phi: float | None) -> None:
        super().__init__(nominal)
        self.k1 = in_range("k1", k1, 0.0, np.inf)
        self.b0 = in_range("b0", b0, 0.0, np.inf, lo_open=False)
        self.b1 = in_range("b1", b1, 0.0, np.inf, lo_open=False)
        self.b2 = in_range("b2", b2, 0.0, np.inf, lo_open=False)
        self.phi = None if phi in (None, 0, 0.0) else in_range("phi", phi, 0.0, np.inf)

    def robust_term(self, q: Array, v: Array, s: Array) -> Array:
        """The switching torque :math:`u_1` of (69) [N m], shape of ``s``."""
        lam_min = np.linalg.eigvalsh(self.nominal.mass_matrix(q))[..., :1]  # (..., 1)
        gain = (self.b0 + self.b1 * np.linalg.norm(q, axis=-1, keepdims=True)
                + self.b2 * np.sum(v * v, axis=-1, keepdims=True) + self.k1 * lam_min)
        norm = np.linalg.norm(s, axis=-1, keepdims=True)
        return -gain * unit_direction(s, norm, self.phi or 0.0)
