r"""External disturbances :math:`d(t)` of the plant (1), with a known bound
:math:`\|d(t)\| \le d_M`.

A disturbance is a callable ``d(t) -> (n,)`` (or ``(N, n)`` for an array of times).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidArgumentError

__all__ = ["Disturbance", "PaperD1", "disturbance_from_dict"]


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
    raise InvalidArgumentError(f"unknown disturbance type {d.get('type')!r}")
