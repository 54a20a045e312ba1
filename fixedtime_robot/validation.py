"""Validation of gains and bounds: clear errors that name the value and the valid range."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidGainError

__all__ = ["positive_diagonal", "in_range"]


def positive_diagonal(name: str, value: ArrayLike, n: int) -> NDArray[np.float64]:
    """Validate a positive diagonal gain and return its diagonal as a new ``(n,)`` array.

    Args:
        name: the gain's symbol, for the message.
        value: a scalar, ``n`` values, or an ``(n, n)`` diagonal matrix.
        n: number of joints.

    Returns:
        The diagonal, copied.

    Raises:
        InvalidGainError: wrong shape, off-diagonal entries, or an entry that is not > 0.
    """
    a = np.array(value, dtype=float)
    if a.ndim == 2:
        if a.shape != (n, n) or np.any(a != np.diag(np.diag(a))):
            raise InvalidGainError(f"{name} must be a positive diagonal {n}x{n} matrix, "
                                   f"got {a.tolist()}")
        a = np.diag(a).copy()
    elif a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise InvalidGainError(f"{name} must have {n} diagonal entries, got {a.size}")
    if not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise InvalidGainError(f"{name} must be positive diagonal (every entry > 0), "
                               f"got {a.tolist()}")
    return a


def in_range(name: str, value: float, lo: float, hi: float, *, lo_open: bool = True,
             hi_open: bool = True) -> float:
    """Validate a scalar gain against an interval.

    Args:
        name: the gain's symbol, for the message.
        value: the value.
        lo: lower end (``-inf`` for none).
        hi: upper end (``inf`` for none).
        lo_open: exclude ``lo``.
        hi_open: exclude ``hi``.

    Returns:
        ``float(value)``.

    Raises:
        InvalidGainError: outside the interval; the message names both.
    """
    x = float(value)
    ok = np.isfinite(x) and (x > lo if lo_open else x >= lo) and (x < hi if hi_open else x <= hi)
    if not ok:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise InvalidGainError(f"{name} must be in {left}{lo:g}, {hi:g}{right}, got {value!r}")
    return x
