"""Fair comparisons: several laws on one plant, one nominal model, one set of bounds.

:func:`compare` runs each controller on the same scenario (the bounds are estimated once and
shared), saves every result, and writes a metrics table (Markdown and CSV) and overlaid error and
torque figures.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import InvalidArgumentError
from ..files.outputs import atomic_write_text
from ..sim.build import build_run
from ..sim.results import SimulationResult
from ..sim.scenarios import default_controllers
from ..sim.spec import RunSpec, law_list
from ..viz.plotting import plot_comparison
from .tables import markdown_table, write_csv

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..viz.notebook import Playback

__all__ = ["Comparison", "compare", "metrics_rows", "realism_note", "COLUMNS"]

COLUMNS = ("controller", "status", "verdict", "t(1e-1) [s]", "t(1e-2) [s]", "t(1e-3) [s]",
           "RMS after", "max after", "final ‖e‖", "peak τ / limit", "chattering [N m/s]",
           "saturated")


def _fmt_t(x: float) -> str:
    return "never" if not np.isfinite(x) else f"{x:.3f}"


def metrics_rows(results: Mapping[str, SimulationResult]) -> list[dict[str, str]]:
    """One row of formatted metrics per run, with its verdict (settled into its band by when,
    not settled, diverged: :meth:`~fixedtime_robot.sim.verdict.Verdict.short`).

    Args:
        results: label -> run.

    Returns:
        Rows keyed by :data:`COLUMNS`.
    """
    rows = []
    for label, r in results.items():
        m = r.metrics
        ratio = max(m.peak_torque_ratio) if m.peak_torque_ratio else 0.0
        rows.append({
            "controller": label, "status": r.status,
            "verdict": "" if r.verdict is None else r.verdict.short(),
            "t(1e-1) [s]": _fmt_t(m.settling[0.1]), "t(1e-2) [s]": _fmt_t(m.settling[0.01]),
            "t(1e-3) [s]": _fmt_t(m.settling[0.001]),
            "RMS after": f"{m.rms_after:.2e}", "max after": f"{m.max_after:.2e}",
            "final ‖e‖": f"{m.final_error:.2e}",
            "peak τ / limit": f"{ratio:.0%}" if ratio else
            "[" + ", ".join(f"{p:.3g}" for p in m.peak_torque) + "]",
            "chattering [N m/s]": f"{m.chattering:.4g}",
            "saturated": f"{m.saturated_fraction:.1%}",
        })
    return rows


def realism_note(results: Mapping[str, SimulationResult]) -> str:
    """A paragraph saying which realism the runs had (empty for the ideal simulator)."""
    first = next(iter(results.values()), None)
    if first is None or "realism" not in first.meta:
        return ""
    from ..sim.realism import Realism

    r = first.meta["realism"]
    text = Realism.from_dict(r).describe() if "rows" not in r else "one per trajectory"
    return (f"Realism {text}. The controllers saw measured positions and estimated velocities "
            "(result.npz: q_meas, v_meas); every metric is on the true error q - q_d.\n\n")


@dataclass
class Comparison:
    """The runs of one comparison and what was written.

    Attributes:
        robot: robot name.
        scenario: scenario name.
        results: controller -> run.
        files: paths written.
        interrupted: Ctrl-C stopped the comparison; ``results`` holds the runs finished and
            the interrupted one (partial), and they were written like a finished comparison.
    """

    robot: str
    scenario: str
    results: dict[str, SimulationResult]
    files: list[Path]
    interrupted: bool = False

    def table(self) -> str:
        """The metrics as a Markdown table."""
        return markdown_table(metrics_rows(self.results), COLUMNS)

    def _repr_markdown_(self) -> str:
        return f"**{self.robot} / {self.scenario}**\n\n{self.table()}"

    def plot(self, quantity: str = "error", **kw: Any) -> Figure:
        """The overlaid runs (:func:`~fixedtime_robot.viz.plotting.comparison_figure`).

        Args:
            quantity: ``"error"`` or ``"torque"``.
            **kw: ``title``, ``joints``.

        Returns:
            A matplotlib Figure.
        """
        from ..viz.plotting import comparison_figure

        kw.setdefault("title", f"{self.robot} - {self.scenario}")
        return comparison_figure(self.results, quantity=quantity, **kw)

    def play(self, controllers: Sequence[str] | None = None, **kw: Any) -> Playback:
        """Inline playback of the runs, one viewer per controller.

        Args:
            controllers: which runs (default all).
            **kw: ``fps``, ``meshes``, ``ghost``, ``height``
                (:func:`~fixedtime_robot.viz.notebook.playback`).

        Returns:
            The :class:`~fixedtime_robot.viz.notebook.Playback`.

        Raises:
            InvalidArgumentError: a controller that is not in the comparison.
        """
        from ..viz.notebook import playback

        names = list(self.results) if controllers is None else list(controllers)
        missing = [c for c in names if c not in self.results]
        if missing:
            raise InvalidArgumentError(
                f"no run of {missing} in this comparison; it has {list(self.results)}")
        return playback({c: self.results[c] for c in names}, **kw)


def compare(robot: RunSpec | Any, controllers: Sequence[str] | None = None,
            scenario: str | None = None, *, out: str | os.PathLike[str] | None = None,
            error_bound: float = np.inf, **fields: Any) -> Comparison:
    """Run several controllers on one scenario with shared plant, nominal model and bounds.

    Args:
        robot: a :class:`~fixedtime_robot.sim.spec.RunSpec` (its ``law`` is ignored: each of
            ``controllers`` runs), or the arm (name or URDF path).
        controllers: registry names; default
            :func:`~fixedtime_robot.sim.scenarios.default_controllers` (both Fixed TSMC laws and
            the baselines).
        scenario: scenario name (default per robot).
        out: directory for results, tables and figures (None writes nothing).
        error_bound: stop a run, as diverged, once its ||e|| exceeds this [rad].
        **fields: :class:`~fixedtime_robot.sim.spec.RunSpec` fields (``dt``, ``duration``,
            ``mass_scale``, ``bounds``, ...). ``gains`` apply to every law.

    Returns:
        The :class:`Comparison`.

    Raises:
        InvalidArgumentError: no controller given.
    """
    if scenario is not None:
        fields["scenario"] = scenario
    spec = RunSpec.of(robot, "compare", **fields)
    controllers = law_list(controllers)
    if controllers is None:
        controllers = default_controllers(spec.robot_name)
    if not controllers:
        raise InvalidArgumentError("give at least one controller, e.g. fixed-tsmc,tsmc")
    results: dict[str, SimulationResult] = {}
    plant = None
    spec = spec.replace(bound_laws=tuple(controllers))
    for name in controllers:
        run = build_run(spec, law=name)
        if plant is None:  # loaded once, and the bounds estimated once, for every law
            plant = run.robot
            spec = spec.replace(robot=plant, bounds=run.bounds)
        results[name] = run.simulate(error_bound=error_bound)
        if results[name].status == "interrupted":  # Ctrl-C: keep what ran, skip the others
            break
    sc = next(iter(results.values())).meta["scenario"]
    files: list[Path] = []
    if out is not None:
        d = Path(out)
        d.mkdir(parents=True, exist_ok=True)
        for name, res in results.items():
            res.save(d / name)
        rows = metrics_rows(results)
        title = f"{plant.name if plant else spec.robot_name} - {sc}"
        atomic_write_text(d / "metrics.md", f"# {title}\n\n{realism_note(results)}"
                          f"{markdown_table(rows, COLUMNS)}\n")
        files += [d / "metrics.md", write_csv(rows, d / "metrics.csv", COLUMNS),
                  plot_comparison(results, d / "errors.png", quantity="error", title=title),
                  plot_comparison(results, d / "torques.png", quantity="torque", title=title)]
    return Comparison(plant.name if plant else spec.robot_name, sc, results, files,
                      interrupted=results[name].status == "interrupted")
