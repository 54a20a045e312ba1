r"""A campaign's records: one :class:`Cell` per (law, setting, scale), the
:class:`CampaignResult` that holds them, and its writer (``campaign.md``, ``.csv``, ``.npz``,
``settling.png``). :func:`~fixedtime_robot.analysis.campaign.run_campaign` fills them."""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import InvalidArgumentError, UnknownNameError
from ..files.outputs import atomic_write, atomic_write_text
from ..sim.build import build_run
from ..sim.spec import RunSpec

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..sim.results import SimulationResult
    from ..viz.notebook import Playback

__all__ = ["Cell", "CampaignResult", "write_campaign", "COLUMNS", "PREMISE"]


@dataclass
class Cell:
    """The settling times of one controller at one scale, with or without saturation.

    Attributes:
        controller: registry name.
        saturation: whether torque limits were applied.
        scale: ||e(0)|| of every initial condition [rad].
        settling: settling times [s] ``(N,)``, nan for unsettled or diverged.
        diverged: ``(N,)`` mask.
        q0: the initial positions ``(N, n)`` (None when not kept).
        band: the error band the law's boundary layer holds at rest [rad] (the narrowest
            over the cell; :func:`_layer_band`), or None for a law without one.
        last_saturated: time [s] of each trajectory's last sample at a torque limit ``(N,)``,
            nan where none (None when not kept): Theorem 1's premise holds from there on.
    """

    controller: str
    saturation: bool
    scale: float
    settling: np.ndarray
    diverged: np.ndarray
    q0: np.ndarray | None = None
    band: float | None = None
    last_saturated: np.ndarray | None = None

    def within(self, T: float, certified: bool = True) -> str:
        """``"yes"`` when every trajectory settled by ``T``; for a certified T (Theorem 1's),
        ``"yes, from the last torque limit"`` when each settled by T after its own last sample
        at a limit (where the theorem's premise starts to hold); else ``"NO"``."""
        if self.n_unsettled or self.n_diverged:
            return "NO"
        if self.max <= T:
            return "yes"
        if certified and self.last_saturated is not None:
            start = np.nan_to_num(self.last_saturated, nan=0.0)
            if np.all(self.settling <= start + T):
                return "yes, from the last torque limit"
        return "NO"

    def band_unreachable(self, delta: float) -> bool:
        """True when the law's layer holds the error above ``delta``: the band cannot be
        reached, whatever the time."""
        return self.band is not None and self.band > delta

    @property
    def samples(self) -> int:
        return int(self.settling.size)

    @property
    def n_diverged(self) -> int:
        return int(self.diverged.sum())

    @property
    def n_settled(self) -> int:
        """Trajectories that settled into the band (by the horizon)."""
        return self.samples - self.n_unsettled - self.n_diverged

    @property
    def n_unsettled(self) -> int:
        return int((np.isnan(self.settling) & ~self.diverged).sum())

    @property
    def settled(self) -> np.ndarray:
        return self.settling[~np.isnan(self.settling)]

    @property
    def median(self) -> float:
        s = self.settled
        return float(np.median(s)) if s.size else float("nan")

    @property
    def max(self) -> float:
        """Largest settling time; inf if any trajectory did not settle."""
        if self.n_unsettled or self.n_diverged:
            return float("inf")
        return float(self.settling.max())


@dataclass
class CampaignResult:
    """All cells of a campaign and what bounds them.

    Attributes:
        robot: robot name.
        scenario: scenario name (the reference and the gains).
        delta: the settling threshold [rad].
        duration: horizon [s].
        T: Theorem 1's bound of the first law that has one [s] (None without one).
        cells: the cells.
        files: what was written.
        T_by_controller: the time every law with one states [s]: Theorem 1's bound, or a
            controller file's T_verified.
        T_kind: law -> ``"T_cert"`` or ``"T_verified"``, which time ``T_by_controller`` holds
            (T_cert where not listed).
        realism: the realism's one-line description, or None (ideal). With a realism the
            runs are outside Theorem 1's setting (exact state, no delay, known-bounded
            uncertainty), and the table says so.
        spec: the run the campaign varied the initial state of (its robot a bundled name or a
            URDF path), to replay a cell.
        hold: the settled time that ended a batch [s].
        tuning: law -> how its gains were chosen, where a controller file gave a target
            (the baselines designed for the same T, or why not).
        tasks_done: tasks finished (all of them unless interrupted).
        tasks_total: tasks planned.
        infeasible: ``"on"``/``"off"`` (the torque limits) -> the feasibility check's line
            where the reference needs more than the robot allows in that setting
            (:mod:`~fixedtime_robot.sim.feasibility`; without the limits only its velocity
            and range count): no cell of that setting is reported settled (``"max <= T"``
            and the verdict say why).
        conditions: what every law ran under, stated once in the table's header
            (``realism``, ``payload``, ``reference``, ``envelope``, ``initial conditions``).
        realism_by_law: ``"on"``/``"off"`` (the torque limits) -> law -> the realism its
            runs recorded; where a law's differs from the others' of its setting, the table
            has a ``conditions`` column saying so.
    """

    robot: str
    scenario: str
    delta: float
    duration: float
    T: float | None
    cells: list[Cell]
    files: list[Path] = field(default_factory=list)
    T_by_controller: dict[str, float] = field(default_factory=dict)
    T_kind: dict[str, str] = field(default_factory=dict)
    realism: str | None = None
    spec: RunSpec | None = None
    hold: float = 2.0
    tuning: dict[str, str] = field(default_factory=dict)
    tasks_done: int = 0
    tasks_total: int = 0
    infeasible: dict[str, str] = field(default_factory=dict)
    conditions: dict[str, str] = field(default_factory=dict)
    realism_by_law: dict[str, dict[str, str]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.T_by_controller and self.T is not None:  # built with T alone: the paper's
            self.T_by_controller = {"fixed-tsmc": self.T}    # law's bound, as before

    @property
    def interrupted(self) -> bool:
        """True when Ctrl-C stopped the campaign: the cells hold the finished chunks only."""
        return self.tasks_done < self.tasks_total

    def cell(self, controller: str, scale: float, saturation: bool) -> Cell:
        """The cell of one controller, scale and saturation setting."""
        for c in self.cells:
            if (c.controller, c.scale, c.saturation) == (controller, scale, saturation):
                return c
        raise UnknownNameError(f"no cell for controller {controller!r} at scale {scale:g} with "
                               f"saturation {'on' if saturation else 'off'}")

    def growth(self, controller: str, low: float, high: float, saturation: bool = False) -> float:
        """Relative growth of the maximum settling time from scale ``low`` to ``high``."""
        a, b = self.cell(controller, low, saturation).max, \
            self.cell(controller, high, saturation).max
        return float(b / a - 1.0)

    def plot(self) -> Figure:
        """Settling time against ||e(0)|| (:func:`~fixedtime_robot.viz.plotting.campaign_figure`),
        a matplotlib Figure."""
        from ..viz.plotting import campaign_figure

        return campaign_figure(self)

    def slowest(self, controller: str = "fixed-tsmc", scale: float | None = None,
                saturation: bool = False) -> SimulationResult:
        """Re-simulate the initial condition of one cell that settled last (or never).

        Args:
            controller: the law.
            scale: the ||e(0)|| of the cell (default the largest).
            saturation: the cell with or without torque limits.

        Returns:
            The full run, to plot or play.

        Raises:
            InvalidArgumentError: a campaign that did not keep its initial conditions.
        """
        scale = max(c.scale for c in self.cells) if scale is None else float(scale)
        cell = self.cell(controller, scale, saturation)
        if cell.q0 is None or self.spec is None:
            raise InvalidArgumentError("this campaign did not keep its initial conditions")
        late = np.where(np.isnan(cell.settling), np.inf, cell.settling)
        k = int(np.argmax(late))
        horizon = self.duration if not np.isfinite(late[k]) else \
            min(self.duration, float(late[k]) + self.hold)
        run = build_run(self.spec, law=controller, q0=cell.q0[k], duration=horizon)
        kw: dict[str, Any] = {"v0": run.reference(0.0).v}
        if not saturation:
            kw["tau_max"] = np.full(run.robot.n, np.inf)
        return run.simulate(**kw)

    def play(self, controller: str = "fixed-tsmc", scale: float | None = None,
             saturation: bool = False, **kw: Any) -> Playback:
        """Inline playback of :meth:`slowest` (the cell's worst initial condition).

        Args:
            controller: the law.
            scale: the ||e(0)|| of the cell (default the largest).
            saturation: the cell with or without torque limits.
            **kw: ``fps``, ``meshes``, ``ghost``, ``height``.

        Returns:
            The :class:`~fixedtime_robot.viz.notebook.Playback`.
        """
        return self.slowest(controller, scale, saturation).play(**kw)

    def differing_conditions(self) -> dict[tuple[str, bool], str]:
        """(law, saturation) -> how its realism differs from the other laws' of the same
        setting (only those that differ; none when every law ran alike)."""
        from collections import Counter

        out = {}
        for setting, by_law in self.realism_by_law.items():
            if len(set(by_law.values())) < 2:
                continue
            common = Counter(by_law.values()).most_common(1)[0][0]
            for law, text in by_law.items():
                if text != common:
                    out[(law, setting == "on")] = f"realism: {text}"
        return out

    def columns(self) -> tuple[str, ...]:
        """:data:`COLUMNS`, and ``conditions`` when a law ran under other conditions."""
        return (*COLUMNS, "conditions") if self.differing_conditions() else COLUMNS

    def rows(self) -> list[dict[str, str]]:
        """One formatted row per cell."""
        out = []
        differ = self.differing_conditions()
        for c in self.cells:
            T = self.T_by_controller.get(c.controller)
            within = "-" if T is None else (
                # unsettled only, at a horizon shorter than T: nothing could be measured
                "horizon < T" if self.duration < T and not c.n_diverged and c.max > T
                else c.within(T, self.T_kind.get(c.controller, "T_cert") == "T_cert"))
            if within != "-" and self.realism is not None:
                within += " (outside Thm 1: realism)"
            verdict = f"{c.n_settled} / {c.n_unsettled} / {c.n_diverged}"
            if ("on" if c.saturation else "off") in self.infeasible:  # not tracking it
                within = "NO: infeasible reference"
                verdict = (f"0 / {c.n_settled + c.n_unsettled} / {c.n_diverged} (not settled: "
                           "infeasible reference)")
            out.append({
                "controller": c.controller, "saturation": "on" if c.saturation else "off",
                "||e(0)|| [rad]": f"{c.scale:g}", "samples": str(c.samples),
                "median [s]": f"{c.median:.3f}",
                "max [s]": (f"band not reachable: layer {c.band:.3g} > delta {self.delta:g}"
                            if c.n_unsettled and c.band_unreachable(self.delta) else
                            "unsettled" if not np.isfinite(c.max) else f"{c.max:.3f}"),
                "unsettled": str(c.n_unsettled), "diverged": str(c.n_diverged),
                "max <= T": within,
                VERDICT: verdict,
                **({"conditions": differ.get((c.controller, c.saturation), "as stated")}
                   if differ else {}),
            })
        return out


#: what "max <= T" means, under every campaign table
PREMISE = ("'max <= T': every trajectory settled by the law's stated time. For Theorem 1's T "
           "(T_cert), whose premise is no torque at a limit, 'yes, from the last torque limit' "
           "means each trajectory settled by T after its own last sample at a limit, where the "
           "premise starts to hold. A controller file's T_verified is checked as it is.\n\n")
#: the verdict column: how many of a cell's trajectories settled into the band, did not, diverged
VERDICT = "verdict: settled / not settled / diverged"
COLUMNS = ("controller", "saturation", "||e(0)|| [rad]", "samples", "median [s]", "max [s]",
           "unsettled", "diverged", "max <= T", VERDICT)


def write_campaign(result: CampaignResult, out: Path) -> list[Path]:
    """Write ``campaign.md``, ``campaign.csv``, ``settling.png`` and ``settling.npz``."""
    from .tables import escape

    out.mkdir(parents=True, exist_ok=True)
    rows = result.rows()
    columns = result.columns()
    head = "| " + " | ".join(escape(c) for c in columns) + " |\n|" + "---|" * len(columns)
    body = "\n".join("| " + " | ".join(escape(r[c]) for c in columns) + " |" for r in rows)
    T = ", ".join(f"{result.T_kind.get(c, 'T_cert')} = {v:.3f} s ({c})"
                  for c, v in result.T_by_controller.items()) or (
        "none" if result.T is None else f"{result.T:.3f} s")
    md = out / "campaign.md"
    note = "" if result.realism is None else (
        f"Realism {result.realism}. The controllers saw measured positions and estimated "
        "velocities, with delay and unmodelled friction: this is outside Theorem 1's setting "
        "(exact state, no delay), so 'max <= T' compares with T, it does not check the "
        "theorem. Settling is on the true error. Without saturation there is no torque range "
        "for the DAC, so its rounding is left out of those runs.\n\n")
    for setting, line in result.infeasible.items():
        note = (f"**Not settled** (torque limits {setting}): infeasible reference: {line}. No "
                f"trajectory with the torque limits {setting} is reported settled.\n\n") + note
    tuned = "".join(f"- {c}: {how}\n" for c, how in result.tuning.items())
    note += f"Gains for the controller file's target:\n\n{tuned}\n" if tuned else ""
    if result.conditions:  # stated once, for every law
        differ = result.differing_conditions()
        note = ("Conditions:\n\n" + "".join(f"- {k}: {v}\n" for k, v in
                                             result.conditions.items())
                + ("\nEvery law ran under these conditions.\n\n" if not differ else
                   "\n**Not every law ran under these conditions** (the conditions column "
                   "says how).\n\n") + note)
    stopped = (f"\n\n**Interrupted**: {result.tasks_done} of {result.tasks_total} tasks "
               "finished; the table holds those only." if result.interrupted else "")
    atomic_write_text(md, f"# Campaign: {result.robot} / {result.scenario}\n\nsettling to "
                      f"||e|| <= {result.delta:g} within {result.duration:g} s; the times "
                      f"the laws state: {T}{stopped}\n\n{note}{PREMISE}{head}\n{body}\n")
    csv_path = out / "campaign.csv"
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(columns))
    w.writeheader()
    w.writerows(rows)
    atomic_write_text(csv_path, buf.getvalue())
    npz = out / "settling.npz"
    atomic_write(npz, lambda fh: np.savez_compressed(
        fh, **{f"{c.controller}|{c.scale:g}|{int(c.saturation)}": c.settling
               for c in result.cells}))
    atomic_write_text(out / "campaign.json", json.dumps(
        {"robot": result.robot, "scenario": result.scenario, "delta": result.delta,
         "duration": result.duration, "T": result.T, "realism": result.realism,
         "tasks_done": result.tasks_done, "tasks_total": result.tasks_total,
         "infeasible_reference": result.infeasible or None,
         "conditions": result.conditions or None,
         "realism_by_law": result.realism_by_law or None}, indent=2) + "\n")
    from ..viz.plotting import plot_campaign

    plots = [plot_campaign(result, out / "settling.png")] if result.cells else []
    return [md, csv_path, *plots, npz, out / "campaign.json"]
