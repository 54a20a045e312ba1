r"""The loop's clock and its timing report.

:class:`Pacer` keeps absolute deadlines :math:`t_k = t_0 + k\,dt` on the monotonic clock: it
sleeps until ``spin`` before the deadline, then spins (``time.sleep`` alone wakes 50-100 µs
late on Linux, and later under load). A cycle that reaches its wait after its deadline does not
wait, and the next deadline is counted from then, so a late cycle is not followed by a burst of
short ones. Backends that are their own clock (libfranka's ``readOnce`` blocks until the robot's
next state, ur_rtde's ``waitPeriod``) are not paced by it.

:class:`TimingReport` holds the wall-clock periods between states (the time from one
``read_state`` return to the next) and the loop's own work per cycle (state in to torque out),
with their p50, p99 and max, the period error :math:`|T_k - dt|`, and the overruns: periods
longer than :math:`(1 + \text{tolerance})\,dt` (tolerance 0.5: a missed cycle).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["Pacer", "TimingReport", "OVERRUN_TOLERANCE"]

Array = NDArray[np.float64]

#: a period longer than (1 + this) x dt is an overrun
OVERRUN_TOLERANCE = 0.5


class Pacer:
    """Absolute-deadline pacing: sleep, then spin the last ``spin`` seconds (module docstring).

    Args:
        dt: period [s].
        spin: how long before each deadline to stop sleeping and spin [s].
    """

    def __init__(self, dt: float, spin: float = 3e-4) -> None:
        self.dt = float(dt)
        self.spin = float(spin)
        self.next: float | None = None
        self.late = 0

    def start(self) -> None:
        """The first deadline is one period from now."""
        self.next = time.perf_counter() + self.dt

    def wait(self) -> None:
        """Return at the next deadline (at once when it has passed: ``late`` counts those)."""
        if self.next is None:
            self.start()
        target = self.next
        now = time.perf_counter()
        if now >= target:
            self.late += 1
            self.next = now + self.dt
            return
        if target - now > self.spin:
            time.sleep(target - now - self.spin)
        while time.perf_counter() < target:
            pass
        self.next = target + self.dt


def _stats_ms(x: Array) -> dict[str, float]:
    if x.size == 0:
        return {"p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    p50, p99 = np.percentile(x, [50, 99])
    return {"p50": float(p50) * 1e3, "p99": float(p99) * 1e3, "max": float(x.max()) * 1e3}


@dataclass
class TimingReport:
    """The wall-clock timing of one run.

    Attributes:
        dt: the nominal period [s].
        periods: wall time between successive states [s] ``(N - 1,)``.
        work: the loop's work per cycle, state in to torque out [s] ``(N,)``.
        paced_by: ``"loop"`` (the :class:`Pacer`) or ``"robot"`` (the backend's own clock).
        load: the 1, 5 and 15 minute load averages at the start of the run.
    """

    dt: float
    periods: Array
    work: Array
    paced_by: str
    load: tuple[float, float, float] = (float("nan"),) * 3

    @property
    def overruns(self) -> int:
        """Periods longer than ``(1 + OVERRUN_TOLERANCE) dt``."""
        return int(np.count_nonzero(self.periods > (1 + OVERRUN_TOLERANCE) * self.dt))

    def to_dict(self) -> dict[str, Any]:
        """p50/p99/max [ms] of the period, of the period error and of the work; overruns."""
        err = np.abs(self.periods - self.dt)
        return {"dt_ms": self.dt * 1e3, "cycles": int(self.work.size),
                "paced_by": self.paced_by, "period_ms": _stats_ms(self.periods),
                "period_error_ms": _stats_ms(err), "work_ms": _stats_ms(self.work),
                "overruns": self.overruns, "overrun_tolerance": OVERRUN_TOLERANCE,
                "load_average": list(self.load)}

    def describe(self) -> str:
        """The report in three lines, for the terminal."""
        d = self.to_dict()

        def f(k: str) -> str:
            s = d[k]
            return f"p50 {s['p50']:.3f}, p99 {s['p99']:.3f}, max {s['max']:.3f} ms"

        load = ", ".join(f"{x:.2f}" for x in self.load)
        return (f"timing ({d['cycles']} cycles at {d['dt_ms']:g} ms, paced by the "
                f"{self.paced_by}; load average {load}):\n"
                f"  period {f('period_ms')}; |period - dt| {f('period_error_ms')}\n"
                f"  work per cycle {f('work_ms')}; overruns (> {1 + OVERRUN_TOLERANCE:g} dt): "
                f"{d['overruns']}")
