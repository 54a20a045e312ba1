r"""The paper's hardware comparison (Section 5, Figs. 17-20) replayed under a realism layer.

Run X (SPEC: reference (X), horizontal plane, Table 1 gains, :math:`\tau_{max}` = 30 N m) is
simulated with every law under the same :class:`~fixedtime_robot.sim.realism.Realism`; the figures
of merit are on the *true* error: max :math:`\|e\|` after 5 s, RMS of :math:`\|e\|` after 2 s,
and the chattering index (total variation of the applied torque per second).

:func:`tune` gives every law the same tuning effort: over one grid of boundary-layer widths
:math:`\varphi` and velocity estimators it picks, per law, the pair of least RMS error whose
chattering stays within one budget. The grid runs on the batched simulator, one batch per law
and :math:`\varphi` with one trajectory per estimator.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..sim.batch import simulate_batch
from ..sim.build import build_run
from ..sim.realism import Realism, resolve_realism
from ..sim.results import SimulationResult
from .reproduction import Claim

__all__ = ["LAWS", "ESTIMATORS", "BenchFigures", "figures", "run_x", "check_hardware_claims",
           "TuningPoint", "tune", "batch_figures"]

#: the three laws of the paper's experiment
LAWS = ("fixed-tsmc", "tsmc", "ftsmc")
#: the velocity estimators of the fair tuning (name -> Realism fields)
ESTIMATORS: dict[str, dict[str, Any]] = {
    "difference 200 Hz": dict(velocity="difference", velocity_cutoff=200.0),
    "difference 100 Hz": dict(velocity="difference", velocity_cutoff=100.0),
    "difference 50 Hz": dict(velocity="difference", velocity_cutoff=50.0),
    "difference 25 Hz": dict(velocity="difference", velocity_cutoff=25.0),
    "difference 10 Hz": dict(velocity="difference", velocity_cutoff=10.0),
    "Levant L = 10": dict(velocity="levant", levant_L=10.0),
    "Levant L = 20": dict(velocity="levant", levant_L=20.0),
    "Levant L = 50": dict(velocity="levant", levant_L=50.0),
}
#: the boundary-layer widths of the fair tuning
PHIS = (0.005, 0.02, 0.05, 0.2, 0.5, 2.0)
#: the chattering budget of the fair tuning [N m/s]
BUDGET = 1.0e4


@dataclass(frozen=True)
class BenchFigures:
    """Figures of merit of one run, on the true error.

    Attributes:
        max_after_5: max ||e|| for t >= 5 s [rad].
        rms_after_2: RMS of ||e|| for t >= 2 s [rad].
        chattering: total variation of the applied torque per second [N m/s].
        saturated_after_1: fraction of samples after 1 s with a saturated request.
        completed: whether the run reached its end.
    """

    max_after_5: float
    rms_after_2: float
    chattering: float
    saturated_after_1: float
    completed: bool


def batch_figures(t: np.ndarray, err: np.ndarray, tau: np.ndarray, tau_cmd: np.ndarray | None,
                  lim: np.ndarray, completed: bool = True) -> BenchFigures:
    """:class:`BenchFigures` from arrays ``t (N,)``, ``err (N,)``, ``tau (N, n)``."""
    sat = 0.0 if tau_cmd is None else float(
        np.any(np.abs(tau_cmd[t >= 1.0]) > lim + 1e-12, axis=1).mean())
    return BenchFigures(float(err[t >= 5.0].max()), float(np.sqrt(np.mean(err[t >= 2.0] ** 2))),
                        float(np.abs(np.diff(tau, axis=0)).sum() / (t[-1] - t[0])), sat,
                        bool(completed))


def figures(res: SimulationResult) -> BenchFigures:
    """The :class:`BenchFigures` of a result."""
    return batch_figures(res.t, res.error_norm, res.tau, res.tau_cmd, res.tau_max, res.ok)


def run_x(realism: Realism | str | None, laws: Sequence[str] = LAWS,
          gains: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, SimulationResult]:
    """Run X with every law under one realism.

    Args:
        realism: the realism (a profile name, a :class:`Realism`, or None).
        laws: registry names.
        gains: per-law gain overrides (e.g. the tuned ``phi``).

    Returns:
        law -> result.
    """
    return {law: build_run("su2020_2dof", "paper-X", law, realism=realism,
                           gains=dict((gains or {}).get(law, {}))).simulate() for law in laws}


def check_hardware_claims(results: Mapping[str, SimulationResult]) -> list[Claim]:
    """The paper's hardware claims (Section 5, Figs. 17-20), checked on run X results.

    Args:
        results: law -> result for ``fixed-tsmc``, ``tsmc`` and ``ftsmc``.

    Returns:
        The claims with numbers and verdicts.
    """
    f = {law: figures(r) for law, r in results.items()}
    fx, ts, ft = f["fixed-tsmc"], f["tsmc"], f["ftsmc"]
    claims = [
        Claim("Figs. 17-18: the three laws track favourably (complete, max ||e|| after 5 s "
              "<= 1e-2 rad)",
              ", ".join(f"{k} {v.max_after_5:.2e}" for k, v in f.items()),
              all(v.completed and v.max_after_5 <= 1e-2 for v in f.values())),
        Claim("Fig. 17: the Fixed TSMC tracks more closely than the FTSMC [20] (max ||e|| after "
              "5 s and RMS after 2 s both lower)",
              f"max {fx.max_after_5:.2e} vs {ft.max_after_5:.2e}; RMS {fx.rms_after_2:.2e} vs "
              f"{ft.rms_after_2:.2e}",
              fx.max_after_5 < ft.max_after_5 and fx.rms_after_2 < ft.rms_after_2),
        Claim("Fig. 18: the Fixed TSMC tracks more closely than the TSMC [17] (max ||e|| after "
              "5 s and RMS after 2 s both lower)",
              f"max {fx.max_after_5:.2e} vs {ts.max_after_5:.2e}; RMS {fx.rms_after_2:.2e} vs "
              f"{ts.rms_after_2:.2e}",
              fx.max_after_5 < ts.max_after_5 and fx.rms_after_2 < ts.rms_after_2),
        Claim("Figs. 19-20: without excessive control effort: the Fixed TSMC's requests stay "
              "within 30 N m after 1 s",
              f"saturated samples after 1 s: Fixed TSMC {fx.saturated_after_1:.1%}, TSMC "
              f"{ts.saturated_after_1:.1%}, FTSMC {ft.saturated_after_1:.1%}",
              fx.saturated_after_1 == 0.0),
        Claim("Figs. 19-20: ... and its torque chatters no more than the baselines' (chattering "
              "index)",
              f"Fixed TSMC {fx.chattering:.3g}, TSMC {ts.chattering:.3g}, FTSMC "
              f"{ft.chattering:.3g} N m/s",
              fx.chattering <= min(ts.chattering, ft.chattering)),
    ]
    return claims


@dataclass(frozen=True)
class TuningPoint:
    """One (law, phi, estimator) of the fair tuning and its figures."""

    law: str
    phi: float
    estimator: str
    figures: BenchFigures


def tune(realism: Realism | str | None = "lab", laws: Sequence[str] = LAWS,
         phis: Sequence[float] = PHIS, estimators: Mapping[str, Mapping[str, Any]] = ESTIMATORS,
         duration: float = 10.0) -> list[TuningPoint]:
    """Run X for every law, layer width and velocity estimator, on the batched simulator.

    Args:
        realism: the base realism; each estimator replaces its velocity fields.
        laws: registry names.
        phis: boundary-layer widths (the ``phi`` gain of every law).
        estimators: name -> :class:`Realism` fields.
        duration: final time [s] (>= 5).

    Returns:
        Every point of the grid.
    """
    base = resolve_realism(realism) or Realism()
    rows = [dataclasses.replace(base, **fields) for fields in estimators.values()]
    out = []
    for law in laws:
        for phi in phis:
            run = build_run("su2020_2dof", "paper-X", law, gains={"phi": float(phi)},
                            duration=duration)
            B = len(rows)
            res = simulate_batch(run.robot, run.controller, run.reference, duration=duration,
                                 q0=np.broadcast_to(run.q0, (B, run.robot.n)),
                                 tau_max=run.tau_max, record=True, realism=rows)
            t = np.arange(res.q.shape[0]) * run.dt
            q_d = run.reference(t).q
            err = np.linalg.norm(res.q - q_d[:, None, :], axis=2)
            for i, name in enumerate(estimators):
                out.append(TuningPoint(law, float(phi), name, batch_figures(
                    t, err[:, i], res.tau[:, i], None, run.tau_max,
                    completed=not bool(res.diverged[i]))))
    return out


def best(points: Sequence[TuningPoint], budget: float = BUDGET) -> dict[str, TuningPoint | None]:
    """Per law, the point of least RMS error with chattering <= budget (None if none)."""
    laws = dict.fromkeys(p.law for p in points)
    choice: dict[str, TuningPoint | None] = {}
    for law in laws:
        ok = [p for p in points if p.law == law and p.figures.completed
              and p.figures.chattering <= budget]
        choice[law] = min(ok, key=lambda p: p.figures.rms_after_2) if ok else None
    return choice
