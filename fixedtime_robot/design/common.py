"""What every design shares: the laws it tunes, its refusal (with a failed verification in
words), and the rounding of the T it names."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..exceptions import FixedTimeRobotError, InvalidArgumentError

__all__ = ["FIXED_TIME_LAWS", "BASELINE_LAWS", "SIBLING_LAWS", "InfeasibleTargetError",
           "check_law", "largest_covered", "round_up", "verification_failures"]

#: the laws ``design`` tunes with Theorem 1 (:mod:`.fixed_time`)
FIXED_TIME_LAWS = ("fixed-tsmc", "fixed-tsmc-passivity", "fixed-tsmc-metric")
#: the baselines ``design`` tunes with the bound of their own structure (:mod:`.baselines`)
BASELINE_LAWS = ("tsmc", "ftsmc", "computed-torque", "computed-torque-integral")
#: the metric form's TSMC and FTSMC siblings, designed by the verification (:mod:`.siblings`)
SIBLING_LAWS = ("tsmc-metric", "ftsmc-metric")


def largest_covered(feasible: Callable[[float], bool], E: float) -> float | None:
    """The largest covered error in [E/1000, E] at which ``feasible`` holds (a bisection on
    log E, to 5%, rounded down to 2 digits), or None when it fails even at E/1000."""
    lo = E * 1e-3
    if not feasible(lo):
        return None
    hi = E
    while hi / lo > 1.05:
        mid = float(np.sqrt(lo * hi))
        lo, hi = (mid, hi) if feasible(mid) else (lo, mid)
    step = 10.0 ** (np.floor(np.log10(lo)) - 1)  # rounded down to 2 digits: still feasible
    return float(np.floor(lo / step + 1e-9) * step)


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
    tuned = FIXED_TIME_LAWS + SIBLING_LAWS + BASELINE_LAWS
    if law not in tuned:
        raise InvalidArgumentError(f"design tunes {', '.join(tuned)}, got {law!r}")


def verification_failures(v: dict[str, Any], T: float) -> str:
    """A verification's (:func:`~.verify.verify_gains`) failures in words: a band wider than
    the covered error, or diverged, stopped (with the reasons), unsettled, over the chattering
    budget; for one that ended at its first failure, what had failed by then (``T``: its
    target [s])."""
    if "band_past_error" in v:
        return (f"its band {v['band']:.3g} rad is wider than the covered error "
                f"{v['band_past_error']:g} rad")
    m = v.get("band_measured") or {}
    if m and not m.get("held", True):  # no step of the ladder, with one above it, held
        w = [f"{x:.3g} s" if x is not None and np.isfinite(x) else "never"
             for x in m["worst_settling"]]
        return (f"no measured band: of the steps {m['ladder'][0]:.3g}-{m['ladder'][-1]:.3g} "
                f"rad, none below the widest held on the probe's {m['corners']} corners from "
                f"T = {T:.3g} s to the horizon's end "
                f"(the worst settling into each: {', '.join(w)})")
    stops = ", ".join(f"{k} {c}" for k, c in (v.get("stop_reasons") or {}).items())
    failed = (f"{v['diverged']} diverged, {v.get('stopped', 0)} stopped by the watchdog"
              + (f" ({stops})" if stops else ""))
    end = v.get("ended_at", np.nan)
    if np.isfinite(end):  # what had failed when it ended
        what = (failed if v["diverged"] + v.get("stopped", 0) else
                f"{v['unsettled']} of {v['initial_conditions']} outside the band")
        return f"{what} at t = {end:.3g} s, where it ended at its first failure (T = {T:g} s)"
    return (f"{failed}, {v['unsettled']} unsettled, {v.get('over_budget', 0)} over the "
            f"chattering budget, the worst settling {v['max_settling']:.3g} s, of "
            f"{v['initial_conditions']} within {T:g} s")
