r"""Desired trajectories :math:`q_d(t)` with their exact derivatives.

A trajectory is a callable ``ref(t) -> Reference`` where ``Reference`` holds
:math:`(q_d, \dot q_d, \ddot q_d)`. ``t`` may be a scalar (arrays ``(n,)``) or an array of times
``(N,)`` (arrays ``(N, n)``).
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidArgumentError
from .files.inputs import read_table

__all__ = [
    "Reference",
    "Trajectory",
    "PaperStep65",
    "PaperSine72",
    "ExperimentX",
    "Sinusoid",
    "Constant",
    "Waypoints",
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

    @property
    def period(self) -> float | None:
        """The time [s] after which the motion repeats (its longest joint period; 0 for a
        constant), or None for a motion that does not repeat."""
        return None

    @property
    def end(self) -> float | None:
        """The time [s] from which the reference is at rest, or None (it never is)."""
        return None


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
        s, c = np.sin(2 * t + np.pi / 4), np.cos(2 * t + np.pi / 4)  # period pi
        A = np.pi / 3
        q = _stack(1.25 + A * s, 0.5 * s)
        v = _stack(2 * A * c, 1.0 * c)
        acc = _stack(-4 * A * s, -2.0 * s)
        return Reference(q, v, acc)

    @property
    def period(self) -> float:
        r""":math:`\pi` [s]: both joints move at 2 rad/s."""
        return float(np.pi)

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

    @property
    def period(self) -> float:
        r"""The longest period :math:`2\pi/\omega_i` [s] of a moving joint (0: none moves)."""
        w = self.frequency[(self.frequency > 0) & (self.amplitude > 0)]
        return float(2 * np.pi / w.min()) if w.size else 0.0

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

    @property
    def period(self) -> float:
        """0: a set point repeats at once."""
        return 0.0


class Waypoints(Trajectory):
    r"""A smooth reference through waypoints :math:`q_k` at times :math:`t_k`, C² at the knots.

    Three forms, by what is given:

    - ``kind="spline"`` (default): the quintic interpolating spline through the waypoints, at
      rest at both ends (:math:`\dot q_d = \ddot q_d = 0` at :math:`t_0` and :math:`t_K`). It
      passes every inner waypoint without stopping and is C⁴.
    - ``kind="min-jerk"``: minimum-jerk rest-to-rest segments,
      :math:`q_k + (q_{k+1} - q_k)(10\sigma^3 - 15\sigma^4 + 6\sigma^5)` with
      :math:`\sigma = (t - t_k)/(t_{k+1} - t_k)`; it stops at every waypoint.
    - ``velocities`` and ``accelerations`` given (e.g. read from a CSV): the quintic Hermite
      segments that match :math:`q, \dot q, \ddot q` at every knot.

    Outside :math:`[t_0, t_K]` the reference holds the end positions at rest.

    Args:
        times: knot times [s], ``(K+1,)``, strictly increasing, K >= 1.
        positions: waypoints ``(K+1, n)`` [rad or m].
        velocities: optional :math:`\dot q_d` at the knots ``(K+1, n)``.
        accelerations: optional :math:`\ddot q_d` at the knots ``(K+1, n)`` (needs
            ``velocities``; zero when only velocities are given).
        kind: ``"spline"`` or ``"min-jerk"`` (ignored when velocities are given).
        names: optional joint names of the columns.
        source: where the waypoints came from (recorded in :meth:`to_dict`).

    Raises:
        InvalidArgumentError: fewer than 2 knots, times not increasing, shapes that disagree,
            non-finite values or an unknown ``kind``.
    """

    KINDS = ("spline", "min-jerk")

    def __init__(self, times: ArrayLike, positions: ArrayLike, *,
                 velocities: ArrayLike | None = None, accelerations: ArrayLike | None = None,
                 kind: str = "spline", names: list[str] | None = None,
                 source: str | None = None) -> None:
        from scipy.interpolate import BPoly, make_interp_spline

        try:
            self.times = np.array(times, dtype=float).reshape(-1)
            P = np.array(positions, dtype=float)
        except (TypeError, ValueError):
            raise InvalidArgumentError(f"waypoint times and positions must be numbers, got "
                                       f"{times!r} and {positions!r}") from None
        self.positions = P.reshape(self.times.size, -1) if P.ndim == 1 else P
        if self.times.size < 2 or self.positions.shape[0] != self.times.size:
            raise InvalidArgumentError(
                f"waypoints need at least 2 times and one row of positions per time, got "
                f"{self.times.size} times and positions of shape {P.shape}")
        if not np.all(np.diff(self.times) > 0):
            raise InvalidArgumentError(
                f"waypoint times must be strictly increasing, got {self.times.tolist()}")
        if kind not in self.KINDS:
            raise InvalidArgumentError(f"kind must be one of {self.KINDS}, got {kind!r}")
        self.n = self.positions.shape[1]
        shape = self.positions.shape
        self.velocities = None if velocities is None else np.array(velocities, float)
        self.accelerations = None if accelerations is None else np.array(accelerations, float)
        for label, arr in (("velocities", self.velocities),
                           ("accelerations", self.accelerations)):
            if arr is not None and arr.shape != shape:
                raise InvalidArgumentError(f"{label} must have shape {shape}, got {arr.shape}")
        if self.accelerations is not None and self.velocities is None:
            raise InvalidArgumentError("accelerations need velocities too")
        if not all(np.all(np.isfinite(a)) for a in (self.times, self.positions,
                                                     self.velocities, self.accelerations)
                   if a is not None):
            raise InvalidArgumentError("waypoints must be finite numbers")
        if names is not None and len(names) != self.n:
            raise InvalidArgumentError(f"{len(names)} names for {self.n} joints")
        self.kind = kind
        self.names = None if names is None else [str(x) for x in names]
        self.source = source
        if self.velocities is not None or kind == "min-jerk":
            v = np.zeros(shape) if self.velocities is None else self.velocities
            a = np.zeros(shape) if self.accelerations is None else self.accelerations
            self._q: Any = BPoly.from_derivatives(self.times, np.stack([self.positions, v, a], 1))
        else:
            rest = [(1, np.zeros(self.n)), (2, np.zeros(self.n))]
            self._q = make_interp_spline(self.times, self.positions, k=5, bc_type=(rest, rest))
        self._v, self._a = self._q.derivative(1), self._q.derivative(2)

    @property
    def t_end(self) -> float:
        """The last knot time [s]."""
        return float(self.times[-1])

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str], *, kind: str = "spline") -> Waypoints:
        """Read a reference from a CSV file (:func:`~fixedtime_robot.files.inputs.read_table`).

        The first row names the columns, each once: the time [s] first (``t`` or ``time``),
        then one column per joint (its name), optionally followed by ``v_<joint>`` and
        ``a_<joint>`` columns with the velocities and accelerations. Lines starting with ``#``
        are comments. UTF-8 (a byte-order mark is dropped), -16 or -32 with their mark.

        Args:
            path: the CSV file.
            kind: interpolation when only positions are given (see :class:`Waypoints`).

        Returns:
            The :class:`Waypoints` (``source`` is the path).

        Raises:
            InvalidArgumentError: a missing or malformed file, with what is wrong and where.
        """
        table = read_table(path, "reference file", min_rows=2)
        p, header, data = table.source, table.header, table.data
        cols = list(header[1:])
        joints = [c for c in cols if not c.startswith(("v_", "a_"))]
        col = {c: k + 1 for k, c in enumerate(cols)}
        stray = [c for c in cols if c.startswith(("v_", "a_")) and c[2:] not in joints]
        if stray:
            raise InvalidArgumentError(
                f"{p}: columns {stray} name no joint column (joints: {joints})")
        pos = data[:, [col[j] for j in joints]]
        vel = acc = None
        if any(f"v_{j}" in col for j in joints):
            missing = [f"v_{j}" for j in joints if f"v_{j}" not in col]
            if missing:
                raise InvalidArgumentError(f"{p}: velocity columns missing: {missing}")
            vel = data[:, [col[f"v_{j}"] for j in joints]]
            if any(f"a_{j}" in col for j in joints):
                missing = [f"a_{j}" for j in joints if f"a_{j}" not in col]
                if missing:
                    raise InvalidArgumentError(f"{p}: acceleration columns missing: {missing}")
                acc = data[:, [col[f"a_{j}"] for j in joints]]
        try:
            return cls(data[:, 0], pos, velocities=vel, accelerations=acc, kind=kind,
                       names=joints, source=str(p))
        except InvalidArgumentError as exc:
            raise InvalidArgumentError(f"{p}: {exc}") from None

    def reordered(self, names: list[str]) -> Waypoints:
        """The same reference with its columns in the order of ``names``.

        Args:
            names: every column name, in the wanted order (e.g. the robot's joints).

        Returns:
            A new :class:`Waypoints`.

        Raises:
            InvalidArgumentError: the names are not a permutation of the columns'.
        """
        if self.names is None or sorted(names) != sorted(self.names):
            raise InvalidArgumentError(f"cannot reorder columns {self.names} as {names}")
        idx = [self.names.index(x) for x in names]
        pick = (lambda a: None if a is None else a[:, idx])  # noqa: E731
        return Waypoints(self.times, self.positions[:, idx], velocities=pick(self.velocities),
                         accelerations=pick(self.accelerations), kind=self.kind,
                         names=list(names), source=self.source)

    def describe(self) -> str:
        """One line: how many waypoints, over which span, interpolated how, from where."""
        how = ("quintic Hermite through given q, v, a" if self.velocities is not None else
               "minimum-jerk segments (rest at each)" if self.kind == "min-jerk" else
               "quintic spline, rest at both ends")
        src = f" from {self.source}" if self.source else ""
        return (f"{self.times.size} waypoints{src} over [{self.times[0]:g}, {self.t_end:g}] s, "
                f"{how}")

    def __call__(self, t: float | ArrayLike) -> Reference:
        t = np.asarray(t, dtype=float)
        tc = np.clip(t, self.times[0], self.times[-1])
        inside = ((t >= self.times[0]) & (t <= self.times[-1]))[..., None]
        q = np.asarray(self._q(tc), float)
        v = np.where(inside, self._v(tc), 0.0)
        a = np.where(inside, self._a(tc), 0.0)
        return Reference(q, v, a)

    @property
    def end(self) -> float:
        """The time [s] of the last waypoint, where the reference comes to rest."""
        return float(self.times[-1])

    def to_dict(self) -> dict[str, Any]:
        return {"type": "waypoints", "kind": self.kind, "times": self.times.tolist(),
                "positions": self.positions.tolist(),
                "velocities": None if self.velocities is None else self.velocities.tolist(),
                "accelerations": None if self.accelerations is None
                else self.accelerations.tolist(),
                "names": self.names, "source": self.source}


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
    if kind == "waypoints":
        return Waypoints(d["times"], d["positions"], velocities=d.get("velocities"),
                         accelerations=d.get("accelerations"), kind=d.get("kind", "spline"),
                         names=d.get("names"), source=d.get("source"))
    raise InvalidArgumentError(f"unknown trajectory type {kind!r}")
