"""Validation of gains and bounds: clear errors that name the value and the valid range; the
one grammar of numbers written as text (:func:`parse_float`, :func:`parse_int`, from
:mod:`fixedtime_robot.files.grammar`: ASCII decimals, no underscores, no hex, no other
scripts' digits); and the stated range of every numeric option of the command line
(:func:`ranged`), checked by argparse before any work.

An option's value outside its range is refused in one line that names the value and the range,
e.g. ``--mass-scale: expected a finite number > 0 and <= 10, got '1e308'``. The work the
options make together is capped as well (:func:`~fixedtime_robot.sim.simulator.check_work`).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .exceptions import InvalidArgumentError, InvalidGainError
from .files.grammar import parse_float, parse_int

__all__ = ["positive_diagonal", "in_range", "parse_float", "parse_int", "ranged", "POS_INT",
           "NONNEG_INT", "POS_FLOAT", "NONNEG_FLOAT", "BOUND", "NAME", "FLOAT", "FPS",
           "SETTLE_BY", "MAX_SECONDS", "MAX_SAMPLES", "MAX_ARMATURE", "MAX_ERROR_SCALE", "rates",
           "auto_or", "floats", "error_scales"]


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


# ----------------------------------------------------------------------------- options
def _number(kind: type, test: Callable[[Any], bool], what: str) -> Callable[[str], Any]:
    """An argparse type: ``kind(text)`` that passes ``test``, else a one-line usage error.

    Numbers (``int``, ``float``) are read by the one grammar of
    :func:`parse_float` and :func:`parse_int`: ASCII decimals, no underscores, no hex, no
    other scripts' digits."""
    read = {int: parse_int, float: parse_float}.get(kind, kind)

    def parse(text: str) -> Any:
        try:
            x = read(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not test(x):
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return x

    parse.__name__ = what
    return parse


def ranged(kind: type, lo: float, hi: float, unit: str = "", *, lo_open: bool = False,
           hi_open: bool = False) -> Callable[[str], Any]:
    """An argparse type for a number in a stated range, e.g. ``ranged(float, 0, 10,
    lo_open=True)`` for (0, 10], said "a finite number > 0 and <= 10"; refused in one line
    that names the value and the range.

    Args:
        kind: ``int`` or ``float``.
        lo: the lower end.
        hi: the upper end (finite: every option has one).
        unit: said after the range, e.g. ``"s"``.
        lo_open: exclude ``lo``.
        hi_open: exclude ``hi``.
    """
    def test(x: Any) -> bool:
        return (math.isfinite(x) and (x > lo if lo_open else x >= lo)
                and (x < hi if hi_open else x <= hi))

    fmt = (lambda v: str(int(v))) if kind is int else (lambda v: f"{v:g}")
    what = (f"{'an integer' if kind is int else 'a finite number'} {'>' if lo_open else '>='} "
            f"{fmt(lo)} and {'<' if hi_open else '<='} {fmt(hi)}" + (f" [{unit}]" if unit else ""))
    return _number(kind, test, what)


POS_INT = _number(int, lambda x: x >= 1, "an integer >= 1")
NONNEG_INT = _number(int, lambda x: x >= 0, "an integer >= 0")
POS_FLOAT = _number(float, lambda x: math.isfinite(x) and x > 0, "a finite number > 0")
NONNEG_FLOAT = _number(float, lambda x: math.isfinite(x) and x >= 0, "a finite number >= 0")
BOUND = _number(float, lambda x: x > 0 and not math.isnan(x), "a number > 0 (inf for none)")
NAME = _number(str, lambda x: bool(x.strip()), "a name")

#: the largest duration of a run or a design target [s] (about 11.6 days of robot time)
MAX_SECONDS = 1e6
#: the most samples of any sampled estimate (bound samples, verification draws, initial
#: conditions per error scale)
MAX_SAMPLES = 10**7
#: the stated range of every numeric option (see :func:`ranged`); the work they make
#: together is capped too (:data:`~fixedtime_robot.sim.simulator.MAX_PLANT_STEPS`)
MASS_SCALE = ranged(float, 0, 10, lo_open=True)
#: any number by the grammar (its range checked where it is used, e.g. [0, 1) by the spec)
FLOAT = _number(float, lambda x: True, "a number")
SEED = ranged(int, 0, 2**32 - 1)
DT = ranged(float, 1e-6, 1.0, "s")
DURATION = ranged(float, 0, MAX_SECONDS, "s", lo_open=True)
TIME = ranged(float, 0, MAX_SECONDS, "s", lo_open=True)
HOLD = ranged(float, 0, MAX_SECONDS, "s")
SAMPLES = ranged(int, 1, MAX_SAMPLES)
VERIFY_SAMPLES = ranged(int, 1, 10**5)
INITIAL_CONDITIONS = ranged(int, 1, 10**6)
CHUNK = ranged(int, 1, 10**6)
ERROR = ranged(float, 0, 100, "rad", lo_open=True)
TORQUE = ranged(float, 0, 1e9, "N m")
RATE = ranged(float, 0, 1e9, "N m/s", lo_open=True)
MARGIN = ranged(float, 0, 10)
KAPPA = ranged(float, 0, 2, lo_open=True, hi_open=True)
PRIORITY = ranged(int, 0, 99)
#: the largest rotor inertia [kg m^2] of ``--armature`` (the URDF's own cap on G^2 J)
MAX_ARMATURE = 1e6


def rates(text: str) -> float | tuple[float, ...]:
    """A torque-rate limit [N m/s]: one number > 0, or a comma list of them (one per joint)."""
    parts = [RATE(x.strip()) for x in text.split(",")]
    return parts[0] if len(parts) == 1 else tuple(parts)


rates.__name__ = "a number > 0 and <= 1e9 [N m/s], or a comma list of them, one per joint"
FPS = _number(float, lambda x: math.isfinite(x) and 0 < x <= 240, "frames/s in (0, 240]")


def auto_or(parse: Callable[[str], Any]) -> Callable[[str], Any]:
    """An argparse type: ``"auto"`` (any case), else what ``parse`` makes of the text."""
    def parse_auto(text: str) -> Any:
        return "auto" if text.strip().lower() == "auto" else parse(text)

    parse_auto.__name__ = parse.__name__
    return parse_auto


#: ``--settle-by``: ``auto``, or a time [s], a finite number > 0
SETTLE_BY = auto_or(_number(float, lambda x: math.isfinite(x) and 0 < x <= MAX_SECONDS,
                            f"auto or a time > 0 [s], at most {MAX_SECONDS:g}"))


SETTLE_BY.__name__ = f"auto or a time > 0 [s], at most {MAX_SECONDS:g}"


def floats(text: str, what: str) -> list[float]:
    """A comma list of finite numbers, or InvalidArgumentError naming ``what``."""
    try:
        values = [parse_float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InvalidArgumentError(f"{what} expects a comma list of numbers (ASCII "
                                   f"decimals), got {text!r}") from None
    if not values or not all(math.isfinite(x) for x in values):
        raise InvalidArgumentError(f"{what} expects finite numbers, got {text!r}")
    return values


#: the largest ``--error-scales`` magnitude [rad] (a campaign's default ladder ends at 100)
MAX_ERROR_SCALE = 100.0


def error_scales(text: str) -> list[float]:
    """``--error-scales``: a comma list of magnitudes > 0 and <= :data:`MAX_ERROR_SCALE` [rad].

    Raises:
        InvalidArgumentError: not numbers, not finite, or out of that range.
    """
    values = floats(text, "--error-scales")
    if not all(0 < x <= MAX_ERROR_SCALE for x in values):
        raise InvalidArgumentError(f"--error-scales expects magnitudes > 0 and <= "
                                   f"{MAX_ERROR_SCALE:g} [rad], got {text!r}")
    return values
