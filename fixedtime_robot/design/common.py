"""What every design shares: the laws it tunes, its refusal, and the rounding of the T it names."""

from __future__ import annotations

import numpy as np

from ..exceptions import FixedTimeRobotError, InvalidArgumentError

__all__ = ["FIXED_TIME_LAWS", "BASELINE_LAWS", "InfeasibleTargetError", "check_law", "round_up"]

#: the laws ``design`` tunes with Theorem 1 (:mod:`.fixed_time`)
FIXED_TIME_LAWS = ("fixed-tsmc", "fixed-tsmc-passivity", "fixed-tsmc-metric")
#: the baselines ``design`` tunes with the bound of their own structure (:mod:`.baselines`)
BASELINE_LAWS = ("tsmc", "ftsmc", "computed-torque", "computed-torque-integral")


def round_up(x: float, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits, rounded up: a smallest feasible T printed so
    that typing it back is feasible (``.4g`` may round it down)."""
    if not (np.isfinite(x) and x > 0):
        return f"{x:g}"
    step = 10.0 ** (np.floor(np.log10(x)) - digits + 1)
    return f"{np.ceil(x / step - 1e-9) * step:.{digits}g}"


class InfeasibleTargetError(FixedTimeRobotError, ValueError):
    """No gains meet the target T within the sampled-data (and torque) limits.

    Attributes:
        smallest_T: the smallest T the limits allow at the covered error [s].
        largest_error: the largest covered error at which the target is feasible [rad]
            (None when not searched or none).
    """

    def __init__(self, message: str, *, smallest_T: float = float("nan"),
                 largest_error: float | None = None) -> None:
        super().__init__(message)
        self.smallest_T, self.largest_error = smallest_T, largest_error


def check_law(law: str) -> None:
    """Refuse a law ``design`` does not tune.

    Raises:
        InvalidArgumentError: neither a fixed-time law nor a baseline.
    """
    if law not in FIXED_TIME_LAWS + BASELINE_LAWS:
        raise InvalidArgumentError(
            f"design tunes {', '.join(FIXED_TIME_LAWS + BASELINE_LAWS)}, got {law!r}")
