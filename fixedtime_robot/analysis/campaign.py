r"""Check the fixed-time claim at scale: settling time against the size of the initial error.

Theorem 1 bounds the convergence time of the Fixed TSMC by :math:`T = T_s + T_e` whatever the
initial state; finite-time laws (the TSMC [17] and FTSMC [20]) settle later the larger the
initial error. A campaign draws, at each magnitude ``scale`` of the initial error, random initial
conditions :math:`q(0) = q_d(0) + \text{scale}\cdot u` (:math:`u` uniform on the unit sphere,
:math:`\dot q(0) = \dot q_d(0)`), runs every controller on them in batches
(:func:`~fixedtime_robot.sim.batch.simulate_batch`), once without torque saturation (the theorem's
setting) and once with it (practice), and measures the time to stay within
:math:`\|e\| \le \delta`.

A batch runs until every live trajectory has stayed within delta for ``hold`` seconds, or to
``duration``; the settling time is the first time after which ||e|| <= delta holds to that end.
A trajectory still outside at the end counts as *unsettled*; one that becomes non-finite, or
whose error grows past ``10 (scale + 1)``, counts as *diverged*. Neither is ever counted as
settled.

Tasks run in local processes (``concurrent.futures``) or on a Dask cluster (``scheduler=``).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..exceptions import InvalidArgumentError, UnknownNameError
from ..files.inputs import check_document, integer, number
from ..files.outputs import atomic_write, atomic_write_text
from ..sim.batch import initial_conditions, simulate_batch
from ..sim.build import build_run
from ..sim.realism import resolve_realism
from ..sim.scenarios import default_controllers
from ..sim.simulator import check_memory, check_timing
from ..sim.spec import RunSpec, law_list
from .executor import TasksInterrupted, check_workers, map_tasks

#: the campaign's own arguments: types and ranges
CAMPAIGN_SCHEMA = {"type": "object", "properties": {
    "samples": integer("an integer >= 1", minimum=1),
    "chunk": integer("an integer >= 1", minimum=1),
    "error_scales": {"type": "array", "minItems": 1, "description": "one error scale or more",
                     "items": number("a finite number > 0 [rad]", exclusiveMinimum=0)},
    "duration": number("a finite number > 0 [s]", exclusiveMinimum=0),
    "hold": number("a finite number >= 0 [s]", minimum=0)}}

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from ..sim.results import SimulationResult
    from ..viz.notebook import Playback

__all__ = ["CampaignResult", "run_campaign", "Cell"]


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
    """

    controller: str
    saturation: bool
    scale: float
    settling: np.ndarray
    diverged: np.ndarray
    q0: np.ndarray | None = None

    @property
    def samples(self) -> int:
        return int(self.settling.size)

    @property
    def n_diverged(self) -> int:
        return int(self.diverged.sum())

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
        T_by_controller: Theorem 1's bound of every law that has one [s].
        realism: the realism's one-line description, or None (ideal). With a realism the
            runs are outside Theorem 1's setting (exact state, no delay, known-bounded
            uncertainty), and the table says so.
        spec: the run the campaign varied the initial state of (its robot a bundled name or a
            URDF path), to replay a cell.
        hold: the settled time that ended a batch [s].
        tasks_done: tasks finished (all of them unless interrupted).
        tasks_total: tasks planned.
    """

    robot: str
    scenario: str
    delta: float
    duration: float
    T: float | None
    cells: list[Cell]
    files: list[Path] = field(default_factory=list)
    T_by_controller: dict[str, float] = field(default_factory=dict)
    realism: str | None = None
    spec: RunSpec | None = None
    hold: float = 2.0
    tasks_done: int = 0
    tasks_total: int = 0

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

    def rows(self) -> list[dict[str, str]]:
        """One formatted row per cell."""
        out = []
        for c in self.cells:
            T = self.T_by_controller.get(c.controller)
            within = "-" if T is None else (
                "yes" if c.max <= T else
                # unsettled only, at a horizon shorter than T: nothing could be measured
                "horizon < T" if self.duration < T and not c.n_diverged else "NO")
            if within != "-" and self.realism is not None:
                within += " (outside Thm 1: realism)"
            out.append({
                "controller": c.controller, "saturation": "on" if c.saturation else "off",
                "||e(0)|| [rad]": f"{c.scale:g}", "samples": str(c.samples),
                "median [s]": f"{c.median:.3f}",
                "max [s]": "unsettled" if not np.isfinite(c.max) else f"{c.max:.3f}",
                "unsettled": str(c.n_unsettled), "diverged": str(c.n_diverged),
                "max <= T": within,
            })
        return out


def _task(task: dict[str, Any]) -> dict[str, Any]:
    """Run one chunk (picklable in, picklable out): used by processes and Dask workers."""
    run = build_run(task["spec"])
    q0 = np.asarray(task["q0"])
    ref0 = run.reference(0.0)
    res = simulate_batch(run.robot, run.controller, run.reference, duration=task["duration"],
                         q0=q0, v0=np.broadcast_to(ref0.v, q0.shape), dt=run.dt,
                         tau_max=None if task["saturation"] else np.inf,
                         disturbance=run.disturbance, error_bound=10.0 * (task["scale"] + 1.0),
                         eps=(task["delta"],), threads=1, hold=task["hold"],
                         realism=run.realism)
    return {"key": task["key"], "settling": res.settling[:, 0], "diverged": res.diverged,
            "t_end": res.t_end}


def run_campaign(
    robot: RunSpec | Any = "su2020_2dof",
    *,
    controllers: Sequence[str] | None = None,
    error_scales: Sequence[float] = (0.01, 0.1, 1.0, 10.0, 100.0),
    samples: int = 200,
    saturation: Sequence[bool] = (False, True),
    duration: float = 40.0,
    hold: float = 2.0,
    chunk: int = 2000,
    workers: int | None = None,
    scheduler: str | None = None,
    out: str | os.PathLike[str] | None = None,
    progress: bool | Callable[[int, int], None] = False,
    **fields: Any,
) -> CampaignResult:
    """Settling time against initial error for several controllers.

    Args:
        robot: a :class:`~fixedtime_robot.sim.spec.RunSpec` (its ``law`` is ignored: each of
            ``controllers`` runs), or the arm (name or URDF path).
        controllers: registry names; default the paper's law and the baselines on the paper's
            arm, the passivity form and the baselines elsewhere (a controller file's law
            first).
        error_scales: magnitudes ||e(0)|| [rad].
        samples: initial conditions per scale (the same for every controller).
        saturation: which settings to run: False = no torque limits (Theorem 1's setting).
        duration: longest horizon [s].
        hold: a batch ends early once all its live trajectories have stayed within delta for
            this long [s]; settling is measured to that end.
        chunk: trajectories per batched task.
        workers: local processes (default: CPU count); 1 runs in this process.
        scheduler: a Dask scheduler address (``tcp://127.0.0.1:8786``); overrides ``workers``.
        out: directory for the table, plot and raw times (None writes nothing).
        progress: True for a tqdm bar, or a callback ``(done, total)``.
        **fields: :class:`~fixedtime_robot.sim.spec.RunSpec` fields: the run whose initial
            state the campaign varies (``scenario``, ``dt``, ``gains`` for every law,
            ``mass_scale``, ...). Its ``seed`` also seeds the initial conditions (``seed + i``
            at the i-th scale); its ``realism`` is the same for every law (runs without
            saturation leave out the DAC: it has no range there); a ``controller_file``'s law
            runs with its gains, bounds and nominal model.

    Returns:
        The :class:`CampaignResult`.

    Raises:
        InvalidArgumentError: empty lists or bad sizes.
    """
    spec = RunSpec.of(robot, "run_campaign", **fields)
    cf = spec.controller_file
    cf_law = None if cf is None else cf.law
    controllers = law_list(controllers)
    if controllers is None:
        controllers = default_controllers(spec.robot_name, campaign=True)
        if cf is not None:
            controllers = [cf.law, *[c for c in controllers
                                     if c not in ("fixed-tsmc", "fixed-tsmc-passivity")]]
    if not controllers:
        raise InvalidArgumentError("give at least one controller")
    check_document({"samples": samples, "chunk": chunk, "error_scales": error_scales,
                    "duration": duration, "hold": hold}, CAMPAIGN_SCHEMA, "run_campaign")
    check_workers(workers)
    spec = spec.replace(scenario=spec.scenario_name, law=controllers[0],
                        bound_laws=tuple(controllers))
    sensing = resolve_realism(spec.realism)
    probe = build_run(spec)
    source = probe.robot.name if probe.robot.source != "path" else str(probe.robot.urdf_path)
    spec = spec.replace(robot=source, bounds=probe.bounds)  # estimated once, for every law
    from ..model.taskspace import TaskReference

    if isinstance(probe.reference, TaskReference):  # poses: solved once, not per worker or
        spec = spec.replace(reference=probe.reference, frame=None, retime=False)  # cell's q0
    check_memory(check_timing(duration, spec.dt, 1), probe.robot.n, 3, "each batch")
    delta = 0.01
    T_by: dict[str, float] = {}
    law_spec = {c: spec.replace(law=c, controller_file=cf if c == cf_law else None)
                for c in controllers}
    for c in controllers:
        law = probe.controller if c == controllers[0] else build_run(
            law_spec[c].replace(robot=probe.robot)).controller
        if hasattr(law, "convergence_time"):
            if not T_by:
                delta = law.delta  # the threshold of the first law with a theorem
            T_by[c] = law.convergence_time().T
    T = next(iter(T_by.values()), None)
    q_d0 = probe.reference(0.0).q
    tasks = []
    initial: dict[float, np.ndarray] = {}
    for si, scale in enumerate(error_scales):
        q0 = initial_conditions(q_d0, float(scale), samples, spec.seed + si)
        initial[float(scale)] = q0
        for c in controllers:
            for sat in saturation:
                for start in range(0, samples, chunk):
                    tasks.append({
                        "key": (c, float(scale), bool(sat), start),
                        "spec": law_spec[c].replace(realism=sensing if sat or sensing is None
                                                    else dataclasses.replace(sensing,
                                                                             dac_bits=None)),
                        "q0": q0[start:start + chunk], "duration": duration,
                        "saturation": bool(sat), "scale": float(scale), "delta": delta,
                        "hold": hold})
    bar = None
    callback: Callable[[int, int], None] | None = None
    if progress is True:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), desc=f"campaign {probe.robot.name}", unit="task")

        def callback(done: int, total: int) -> None:
            bar.update(1)
    elif callable(progress):
        callback = progress
    try:
        parts = map_tasks(_task, tasks, workers or os.cpu_count() or 1, scheduler, callback)
    except TasksInterrupted as stop:  # keep and write the chunks that finished
        parts = stop.done
    finally:
        if bar is not None:
            bar.close()
    grouped: dict[tuple[str, float, bool], list[tuple[int, dict[str, Any]]]] = {}
    for p in parts:
        c, scale, sat, start = p["key"]
        grouped.setdefault((c, scale, sat), []).append((start, p))
    cells = []
    for c in controllers:
        for sat in saturation:
            for scale in error_scales:
                chunks = [p for _, p in sorted(grouped.get((c, float(scale), bool(sat)), []),
                                               key=lambda x: x[0])]
                if not chunks:  # interrupted before any chunk of this cell finished
                    continue
                cells.append(Cell(c, bool(sat), float(scale),
                                  np.concatenate([p["settling"] for p in chunks]),
                                  np.concatenate([p["diverged"] for p in chunks]),
                                  initial[float(scale)]))
    result = CampaignResult(probe.robot.name, spec.scenario_name, delta, duration, T, cells,
                            T_by_controller=T_by,
                            realism=None if sensing is None else sensing.describe(),
                            spec=spec.replace(law=None, controller_file=None, bound_laws=None),
                            hold=hold, tasks_done=len(parts), tasks_total=len(tasks))
    if out is not None:
        result.files = write_campaign(result, Path(out))
    return result


COLUMNS = ("controller", "saturation", "||e(0)|| [rad]", "samples", "median [s]", "max [s]",
           "unsettled", "diverged", "max <= T")


def write_campaign(result: CampaignResult, out: Path) -> list[Path]:
    """Write ``campaign.md``, ``campaign.csv``, ``settling.png`` and ``settling.npz``."""
    from .tables import escape

    out.mkdir(parents=True, exist_ok=True)
    rows = result.rows()
    head = "| " + " | ".join(escape(c) for c in COLUMNS) + " |\n|" + "---|" * len(COLUMNS)
    body = "\n".join("| " + " | ".join(escape(r[c]) for c in COLUMNS) + " |" for r in rows)
    T = ", ".join(f"{v:.3f} s ({c})" for c, v in result.T_by_controller.items()) or (
        "none" if result.T is None else f"{result.T:.3f} s")
    md = out / "campaign.md"
    note = "" if result.realism is None else (
        f"Realism {result.realism}. The controllers saw measured positions and estimated "
        "velocities, with delay and unmodelled friction: this is outside Theorem 1's setting "
        "(exact state, no delay), so 'max <= T' compares with T, it does not check the "
        "theorem. Settling is on the true error. Without saturation there is no torque range "
        "for the DAC, so its rounding is left out of those runs.\n\n")
    stopped = (f"\n\n**Interrupted**: {result.tasks_done} of {result.tasks_total} tasks "
               "finished; the table holds those only." if result.interrupted else "")
    atomic_write_text(md, f"# Campaign: {result.robot} / {result.scenario}\n\nsettling to "
                      f"||e|| <= {result.delta:g} within {result.duration:g} s; Theorem 1: "
                      f"T = {T}{stopped}\n\n{note}{head}\n{body}\n")
    csv_path = out / "campaign.csv"
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(COLUMNS))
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
         "tasks_done": result.tasks_done, "tasks_total": result.tasks_total}, indent=2) + "\n")
    from ..viz.plotting import plot_campaign

    plots = [plot_campaign(result, out / "settling.png")] if result.cells else []
    return [md, csv_path, *plots, npz, out / "campaign.json"]


