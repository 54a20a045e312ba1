r"""Desired trajectories :math:`q_d(t)` with their exact derivatives.

A trajectory is a callable ``ref(t) -> Reference`` where ``Reference`` holds
:math:`(q_d, \dot q_d, \ddot q_d)`. ``t`` may be a scalar (arrays ``(n,)``) or an array of times
``(N,)`` (arrays ``(N, n)``).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidArgumentError

__all__ = [
    "Reference",
    "Trajectory",
    "PaperStep65",
    "PaperSine72",
    "ExperimentX",
    "Sinusoid",
    "Constant",
    "trajectory_from_dict",
]

Array = NDArray[np.float64]


class Reference(NamedTuple):
    """The desired motion at one time (or a stack of times).

    Attributes:
        q: desired position :math:`q_d` [rad or m], ``(n,)``.
        v: desired velocity :math:`\\dot q_d`, ``(n,)``.
        a: desired acceleration :math:`\\ddot q_d`, ``(n,)``.
    """

    q: Array
    v: Array
    a: Array


class Trajectory(ABC):
    """A desired trajectory. Subclasses implement :meth:`__call__` and :meth:`to_dict`."""

    n: int

    @abstractmethod
    def __call__(self, t: float | ArrayLike) -> Reference:
        """Evaluate at time ``t`` [s] (scalar or ``(N,)``)."""

    @abstractmethod
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready description that :func:`trajectory_from_dict` reads back."""


def _stack(*cols: Array) -> Array:
    return np.stack(np.broadcast_arrays(*cols), axis=-1)


class PaperStep65(Trajectory):
    r"""The paper's reference (65), n = 2.

    .. math::
        q_{d1} = 1.25 - \tfrac{7}{5}e^{-t} + \tfrac{7}{20}e^{-4t}, \qquad
        q_{d2} = 1.25 + e^{-t} - \tfrac14 e^{-4t}
    """

    n = 2

    def __call__(self, t: float | ArrayLike) -> Reference:
        t = np.asarray(t, dtype=float)
        a, b = np.exp(-t), np.exp(-4.0 * t)
        q = _stack(1.25 - 1.4 * a + 0.35 * b, 1.25 + a - 0.25 * b)
        v = _stack(1.4 * a - 1.4 * b, -a + b)
        acc = _stack(-1.4 * a + 5.6 * b, a - 4.0 * b)
        return Reference(q, v, acc)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "paper-65"}


class PaperSine72(Trajectory):
    r"""The paper's reference (72), n = 2.

    .. math::
        q_{d1} = 1.25 + \tfrac{\pi}{3}\sin(2t + \tfrac{\pi}{4}), \qquad
        q_{d2} = 0.5 \sin(2t + \tfrac{\pi}{4})
    """

    n = 2

    def __call__(self, t: float | ArrayLike) -> Reference:
        t = np.asarray(t, dtype=float)
        s, c = np.sin(2 * t + np.pi / 4), np.cos(2 * t + np.pi / 4)
        A = np.pi / 3
        q = _stack(1.25 + A * s, 0.5 * s)
        v = _stack(2 * A * c, 1.0 * c)
        acc = _stack(-4 * A * s, -2.0 * s)
        return Reference(q, v, acc)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "paper-72"}


class ExperimentX(Trajectory):
    r"""The experiment's reference (X), n = 2.

    .. math::
        q_d = \tfrac{\pi}{4}\sin(0.5t)\,[1 - e^{-0.05t^3},\; 1 - e^{-0.1t}]
    """

    n = 2

    def __call__(self, t: float | ArrayLike) -> Reference:
        t = np.asarray(t, dtype=float)
        A = np.pi / 4
        s, c = A * np.sin(0.5 * t), A * 0.5 * np.cos(0.5 * t)
        ds = -A * 0.25 * np.sin(0.5 * t)  # second derivative of A sin(0.5 t)
        e1 = np.exp(-0.05 * t**3)
        w1, dw1, ddw1 = 1 - e1, 0.15 * t**2 * e1, (0.3 * t - 0.0225 * t**4) * e1
        e2 = np.exp(-0.1 * t)
        w2, dw2, ddw2 = 1 - e2, 0.1 * e2, -0.01 * e2
        q = _stack(s * w1, s * w2)
        v = _stack(c * w1 + s * dw1, c * w2 + s * dw2)
        acc = _stack(ds * w1 + 2 * c * dw1 + s * ddw1, ds * w2 + 2 * c * dw2 + s * ddw2)
        return Reference(q, v, acc)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "experiment-X"}


class Sinusoid(Trajectory):
    r"""Per-joint sinusoids about a home pose, for any n:

    .. math:: q_{d,i}(t) = h_i + A_i \sin(\omega_i t + \varphi_i)

    Args:
        home: centre pose ``(n,)``.
        amplitude: ``A`` [rad or m], ``(n,)`` or scalar, >= 0.
        frequency: ``omega`` [rad/s], ``(n,)`` or scalar, >= 0.
        phase: ``phi`` [rad], ``(n,)`` or scalar.

    Raises:
        InvalidArgumentError: shapes that do not broadcast to ``(n,)`` or negative values.
    """

    def __init__(self, home: ArrayLike, amplitude: ArrayLike, frequency: ArrayLike,
                 phase: ArrayLike = 0.0) -> None:
        self.home = np.array(home, dtype=float)
        if self.home.ndim > 1 or not np.all(np.isfinite(self.home)):
            raise InvalidArgumentError(f"home must be a finite pose (n,), got shape "
                                       f"{self.home.shape}")
        self.home = self.home.reshape(-1)
        self.n = self.home.size
        try:
            self.amplitude = np.broadcast_to(np.asarray(amplitude, float), (self.n,)).copy()
            self.frequency = np.broadcast_to(np.asarray(frequency, float), (self.n,)).copy()
            self.phase = np.broadcast_to(np.asarray(phase, float), (self.n,)).copy()
        except ValueError:
            raise InvalidArgumentError(
                f"amplitude, frequency and phase must be scalars or have {self.n} entries"
            ) from None
        if np.any(self.amplitude < 0) or np.any(self.frequency < 0):
            raise InvalidArgumentError("amplitude and frequency must be >= 0")

    @classmethod
    def inside_limits(cls, lower: ArrayLike, upper: ArrayLike, *, fraction: float = 0.3,
                      max_amplitude: float = 0.5, period: float = 4.0) -> Sinusoid:
        """A smooth generic reference that stays well inside the joint limits.

        Centred mid-range, amplitude ``min(fraction * half-range, max_amplitude)``, frequencies
        spread around ``2 pi / period`` so the joints do not move in lockstep.

        Args:
            lower: lower joint limits ``(n,)``.
            upper: upper joint limits ``(n,)``.
            fraction: amplitude as a fraction of the half-range, in (0, 1).
            max_amplitude: cap on the amplitude [rad].
            period: base period [s].

        Returns:
            The :class:`Sinusoid`.
        """
        lo, hi = np.asarray(lower, float), np.asarray(upper, float)
        n = lo.size
        home = 0.5 * (lo + hi)
        amp = np.minimum(fraction * 0.5 * (hi - lo), max_amplitude)
        omega = 2 * np.pi / period * (1.0 + 0.15 * np.arange(n) / max(n - 1, 1))
        phase = np.linspace(0.0, np.pi / 2, n)
        return cls(home, amp, omega, phase)

    def __call__(self, t: float | ArrayLike) -> Reference:
        t = np.asarray(t, dtype=float)[..., None]
        arg = self.frequency * t + self.phase
        s, c = np.sin(arg), np.cos(arg)
        A, w = self.amplitude, self.frequency
        return Reference(self.home + A * s, A * w * c, -A * w**2 * s)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "sinusoid", "home": self.home.tolist(),
                "amplitude": self.amplitude.tolist(), "frequency": self.frequency.tolist(),
                "phase": self.phase.tolist()}


class Constant(Trajectory):
    """A constant set point ``q_d`` (regulation).

    Args:
        q: the set point ``(n,)``.
    """

    def __init__(self, q: ArrayLike) -> None:
        self.q = np.array(q, dtype=float).reshape(-1)
        self.n = self.q.size

    def __call__(self, t: float | ArrayLike) -> Reference:
        shape = np.shape(t) + (self.n,)
        z = np.zeros(shape)
        return Reference(np.broadcast_to(self.q, shape).copy(), z, z.copy())

    def to_dict(self) -> dict[str, Any]:
        return {"type": "constant", "q": self.q.tolist()}


def trajectory_from_dict(d: dict[str, Any]) -> Trajectory:
    """Rebuild a trajectory from :meth:`Trajectory.to_dict`.

    Args:
        d: the dictionary.

    Returns:
        The trajectory.

    Raises:
        InvalidArgumentError: an unknown ``type``.
    """
    kind = d.get("type")
    if kind == "paper-65":
        return PaperStep65()
    if kind == "paper-72":
        return PaperSine72()
    if kind == "experiment-X":
        return ExperimentX()
    if kind == "sinusoid":
        return Sinusoid(d["home"], d["amplitude"], d["frequency"], d["phase"])
    if kind == "constant":
        return Constant(d["q"])
    raise InvalidArgumentError(f"unknown trajectory type {kind!r}")
