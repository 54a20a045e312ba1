r"""External disturbances :math:`d(t)` of the plant (1), with a known bound
:math:`\|d(t)\| \le d_M`.

A disturbance is a callable ``d(t) -> (n,)`` (or ``(N, n)`` for an array of times).
:func:`equivalent_disturbance` reads the one a recorded run's plant saw off its states.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..exceptions import InvalidArgumentError
from ..files.grammar import parse_float
from ..files.inputs import read_table

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = ["Disturbance", "PaperD1", "ConstantDisturbance", "SineDisturbance",
           "TabulatedDisturbance", "disturbance_from_dict", "parse_disturbance",
           "equivalent_disturbance"]

#: the largest magnitude of a number in a ``constant:`` or ``sine:`` spec [N m, rad/s]
MAX_SPEC_VALUE = 1e9


class Disturbance:
    """Base: zero disturbance on ``n`` joints."""

    def __init__(self, n: int) -> None:
        self.n = int(n)

    def __call__(self, t: float | ArrayLike) -> NDArray[np.float64]:
        """:math:`d(t)` [N m], ``(n,)`` or ``(N, n)``."""
        return np.zeros(np.shape(t) + (self.n,))

    @property
    def bound(self) -> float:
        r"""A bound :math:`d_M \ge \sup_t \|d(t)\|` [N m]."""
        return 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description."""
        return {"type": "none", "n": self.n}


class PaperD1(Disturbance):
    r"""The paper's disturbance :math:`d_1`, n = 2:

    .. math:: d_1(t) = [2\sin t + 0.5\sin 200\pi t,\; \cos 2t + 0.5 \sin 200\pi t]

    Its norm peaks at about 2.92 N m.
    """

    def __init__(self) -> None:
        super().__init__(2)

    def __call__(self, t: float | ArrayLike) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=float)
        hf = 0.5 * np.sin(200 * np.pi * t)
        return np.stack([2 * np.sin(t) + hf, np.cos(2 * t) + hf], axis=-1)

    @property
    def bound(self) -> float:
        t = np.linspace(0.0, 2 * np.pi, 400_001)
        return float(np.max(np.linalg.norm(self(t), axis=-1))) * 1.001

    def to_dict(self) -> dict[str, Any]:
        return {"type": "paper-d1", "n": 2}


def _per_joint(value: ArrayLike, n: int, what: str) -> NDArray[np.float64]:
    try:
        out = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    except (TypeError, ValueError):
        raise InvalidArgumentError(
            f"{what} needs one value or {n} (one per joint), got "
            f"{np.asarray(value, dtype=object).tolist()}") from None
    if not np.all(np.isfinite(out)):
        raise InvalidArgumentError(f"{what} must be finite numbers [N m, rad/s], got "
                                   f"{out.tolist()}")
    return out


class ConstantDisturbance(Disturbance):
    r"""A constant torque :math:`d(t) = d_0` (e.g. an unmodelled payload).

    Args:
        value: :math:`d_0` [N m], scalar (every joint) or ``(n,)``.
        n: number of joints.
    """

    def __init__(self, value: ArrayLike, n: int) -> None:
        super().__init__(n)
        self.value = _per_joint(value, self.n, "a constant disturbance")

    def __call__(self, t: float | ArrayLike) -> NDArray[np.float64]:
        return np.broadcast_to(self.value, np.shape(t) + (self.n,)).copy()

    @property
    def bound(self) -> float:
        return float(np.linalg.norm(self.value))

    def to_dict(self) -> dict[str, Any]:
        return {"type": "constant", "n": self.n, "value": self.value.tolist()}


class SineDisturbance(Disturbance):
    r"""Per-joint sinusoids :math:`d_i(t) = A_i \sin(\omega_i t + \varphi_i)`.

    Args:
        amplitude: :math:`A` [N m], scalar or ``(n,)``.
        frequency: :math:`\omega` [rad/s], scalar or ``(n,)``.
        n: number of joints.
        phase: :math:`\varphi` [rad], scalar or ``(n,)``.
    """

    def __init__(self, amplitude: ArrayLike, frequency: ArrayLike, n: int,
                 phase: ArrayLike = 0.0) -> None:
        super().__init__(n)
        self.amplitude = _per_joint(amplitude, self.n, "a sine amplitude")
        self.frequency = _per_joint(frequency, self.n, "a sine frequency")
        self.phase = _per_joint(phase, self.n, "a sine phase")

    def __call__(self, t: float | ArrayLike) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=float)[..., None]
        return self.amplitude * np.sin(self.frequency * t + self.phase)

    @property
    def bound(self) -> float:
        return float(np.linalg.norm(self.amplitude))

    def to_dict(self) -> dict[str, Any]:
        return {"type": "sine", "n": self.n, "amplitude": self.amplitude.tolist(),
                "frequency": self.frequency.tolist(), "phase": self.phase.tolist()}


class TabulatedDisturbance(Disturbance):
    """A sampled disturbance, linearly interpolated, held at its end values outside the table.

    Args:
        times: sample times [s] ``(K,)``, strictly increasing.
        values: :math:`d` at those times [N m] ``(K, n)``.
        source: where the table came from (recorded).

    Raises:
        InvalidArgumentError: shapes that disagree, times not increasing, non-finite values.
    """

    def __init__(self, times: ArrayLike, values: ArrayLike, source: str | None = None) -> None:
        self.times = np.array(times, dtype=float).reshape(-1)
        self.values = np.array(values, dtype=float).reshape(self.times.size, -1)
        super().__init__(self.values.shape[1])
        if self.times.size < 1 or not np.all(np.diff(self.times) > 0):
            raise InvalidArgumentError("disturbance times must be strictly increasing")
        if not (np.all(np.isfinite(self.times)) and np.all(np.isfinite(self.values))):
            raise InvalidArgumentError("disturbance values must be finite numbers")
        self.source = source

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str]) -> TabulatedDisturbance:
        """Read ``t, d_1, ..., d_n`` rows, a header row first, from a CSV file
        (:func:`~fixedtime_robot.files.inputs.read_table`: a file without a header is refused,
        never read one row short).

        Args:
            path: the file.

        Returns:
            The disturbance.

        Raises:
            InvalidArgumentError: a missing or malformed file.
        """
        table = read_table(path, "disturbance file")
        p, data = table.source, table.data
        if data.shape[1] < 2:
            raise InvalidArgumentError(f"{p}: expected columns t, d_1, ..., d_n")
        try:
            return cls(data[:, 0], data[:, 1:], source=p)
        except InvalidArgumentError as exc:
            raise InvalidArgumentError(f"{p}: {exc}") from None

    def __call__(self, t: float | ArrayLike) -> NDArray[np.float64]:
        t = np.asarray(t, dtype=float)
        cols = [np.interp(t, self.times, self.values[:, i]) for i in range(self.n)]
        return np.stack(cols, axis=-1)

    @property
    def bound(self) -> float:
        return float(np.max(np.linalg.norm(self.values, axis=1)))

    def to_dict(self) -> dict[str, Any]:
        return {"type": "table", "n": self.n, "times": self.times.tolist(),
                "values": self.values.tolist(), "source": self.source}


def parse_disturbance(spec: str, n: int) -> Disturbance | None:
    """A disturbance from its command-line form.

    Forms: ``none``; ``paper`` (or ``d1``: the paper's :math:`d_1`, 2 joints);
    ``constant:V`` (``V`` one value or a comma list per joint, [N m]);
    ``sine:A,W`` (amplitude [N m] and frequency [rad/s] on every joint; or
    ``sine:A1;A2,W1;W2`` per joint); or the path of a CSV file (``t, d_1..d_n``).

    Args:
        spec: the text.
        n: number of joints.

    Returns:
        The disturbance (None for ``none``).

    Raises:
        InvalidArgumentError: an unknown form, bad numbers or the wrong number of joints.
    """
    text = spec.strip()
    low = text.lower()
    forms = "none, paper (d1), constant:V, sine:A,W, or a CSV path"

    def numbers(part: str, sep: str) -> list[float]:
        try:
            values = [parse_float(x) for x in part.split(sep) if x.strip()]
        except ValueError:
            raise InvalidArgumentError(
                f"--disturbance {spec!r}: {part!r} is not a number list (ASCII decimals); use "
                f"{forms}") from None
        if not all(abs(x) <= MAX_SPEC_VALUE for x in values):  # nan and inf too
            raise InvalidArgumentError(
                f"--disturbance {spec!r}: {part!r} has a value outside [-{MAX_SPEC_VALUE:g}, "
                f"{MAX_SPEC_VALUE:g}] [N m, rad/s]")
        return values

    d: Disturbance | None
    if low == "none":
        return None
    if low in ("paper", "d1", "paper-d1"):
        d = PaperD1()
    elif low.startswith(("constant:", "sine:")):
        d = _parametric(text, spec, n, numbers)
    elif low.endswith(".csv") or Path(text).is_file():
        d = TabulatedDisturbance.from_csv(text)
    else:
        raise InvalidArgumentError(f"unknown disturbance {spec!r}; use {forms}")
    if d.n != n:
        raise InvalidArgumentError(
            f"the disturbance {spec!r} acts on {d.n} joints, the robot has {n}")
    return d


def _parametric(text: str, spec: str, n: int, numbers: Any) -> Disturbance:
    """``constant:V`` or ``sine:A,W``, its values checked like a CSV's (finite numbers)."""
    kind, rest = text.split(":", 1)
    try:
        if kind.lower() == "constant":
            return ConstantDisturbance(numbers(rest, ","), n)
        parts = rest.split(",")
        if len(parts) != 2:
            raise InvalidArgumentError("sine needs amplitude and frequency, e.g. sine:0.5,3")
        return SineDisturbance(numbers(parts[0], ";"), numbers(parts[1], ";"), n)
    except InvalidArgumentError as exc:
        msg = str(exc)
        raise InvalidArgumentError(msg if msg.startswith("--disturbance") else
                                   f"--disturbance {spec!r}: {msg}") from None


def disturbance_from_dict(d: dict[str, Any] | None) -> Disturbance | None:
    """Rebuild a disturbance from :meth:`Disturbance.to_dict`.

    Args:
        d: the dictionary, or None.

    Returns:
        The disturbance, or None.

    Raises:
        InvalidArgumentError: unknown type.
    """
    if d is None:
        return None
    if d.get("type") == "paper-d1":
        return PaperD1()
    if d.get("type") == "none":
        return Disturbance(d.get("n", 0))
    if d.get("type") == "constant":
        return ConstantDisturbance(d["value"], d["n"])
    if d.get("type") == "sine":
        return SineDisturbance(d["amplitude"], d["frequency"], d["n"], d.get("phase", 0.0))
    if d.get("type") == "table":
        return TabulatedDisturbance(d["times"], d["values"], d.get("source"))
    raise InvalidArgumentError(f"unknown disturbance type {d.get('type')!r}")


def equivalent_disturbance(model: pin.Model, t: ArrayLike, q: ArrayLike, v: ArrayLike,
                           tau: ArrayLike) -> NDArray[np.float64]:
    r"""The :math:`d(t)` of the plant (1) that moves ``model`` as recorded: per period
    :math:`d_k = \tau_k - \mathrm{RNEA}(\bar q_k, \bar v_k, a_k)`, the midpoint
    :math:`\bar q_k = (q_k + q_{k+1})/2` (the same for :math:`\bar v_k`) and
    :math:`a_k = (v_{k+1} - v_k)/(t_{k+1} - t_k)`.

    Args:
        model: the plant (a Pinocchio model; armature and gravity as it ran).
        t: sample times [s], ``(N,)``.
        q: positions ``(N, n)``.
        v: velocities ``(N, n)``.
        tau: the torque held over each period [N m], ``(N, n)`` (the last row unused).

    Returns:
        ``(N - 1, n)`` [N m] (nan after a repeated time); ``(0, n)`` for fewer than two
        samples.

    Its own error is :math:`O(dt^2)` (the midpoint rule on a smooth stretch between two
    torque steps): the run's :math:`d(t)`, friction or a payload the model lacks show up above
    it (:mod:`~fixedtime_robot.sim.verdict` measures it on ideal runs).

    Raises:
        InvalidArgumentError: shapes that do not match the model.
    """
    from .dynamics import Dynamics

    t = np.asarray(t, dtype=float)
    q, v, tau = (np.asarray(x, dtype=float) for x in (q, v, tau))
    N = t.size
    if q.ndim != 2 or q.shape[0] != N or v.shape != q.shape or tau.shape != q.shape \
            or q.shape[1] != model.nv:
        raise InvalidArgumentError(f"equivalent_disturbance: t (N,) and q, v, tau (N, "
                                   f"{model.nv}), got {t.shape}, {q.shape}, {v.shape}, "
                                   f"{tau.shape}")
    if N < 2:
        return np.zeros((0, q.shape[1]))
    dt = np.diff(t)[:, None]
    qm = np.ascontiguousarray(0.5 * (q[1:] + q[:-1]))
    vm = np.ascontiguousarray(0.5 * (v[1:] + v[:-1]))
    a = np.divide(v[1:] - v[:-1], dt, out=np.zeros_like(vm), where=dt > 0)
    d = tau[:-1] - Dynamics(model).inverse_dynamics(qm, vm, a)
    d[~(dt[:, 0] > 0)] = np.nan  # a repeated time (a robot's stale clock): no period
    return d
