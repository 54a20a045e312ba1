r"""Check the fixed-time claim at scale: settling time against the size of the initial error.

Theorem 1 bounds the convergence time of the Fixed TSMC by :math:`T = T_s + T_e` whatever the
initial state; finite-time laws (the TSMC [17] and FTSMC [20]) settle later the larger the
initial error. A campaign draws, at each magnitude ``scale`` of the initial error, random initial
conditions :math:`q(0) = q_d(0) + \text{scale}\cdot u` (:math:`u` uniform on the unit sphere,
:math:`\dot q(0) = \dot q_d(0)`), runs every controller on them in batches
(:func:`~fixedtime_robot.batch.simulate_batch`), once without torque saturation (the theorem's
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

import concurrent.futures as cf
import csv
import dataclasses
import io
import json
import os
import signal
import socket
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .batch import simulate_batch
from .exceptions import InvalidArgumentError, UnknownNameError
from .outputs import atomic_write, atomic_write_text
from .realism import Realism, resolve_realism
from .scenarios import build_run, default_controllers, default_scenario
from .simulator import check_memory, check_timing

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from .notebook import Playback
    from .results import SimulationResult

__all__ = ["CampaignResult", "run_campaign", "initial_conditions", "Cell", "campaign_figure",
           "plot_campaign", "check_scheduler"]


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
        source: the robot as :func:`~fixedtime_robot.scenarios.build_run` takes it (bundled
            name or URDF path), to replay a cell.
        gains: the gain overrides used.
        dt: control period [s].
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
    source: str | None = None
    gains: dict[str, Any] | None = None
    dt: float = 1e-3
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
        """Settling time against ||e(0)|| (:func:`campaign_figure`), a matplotlib Figure."""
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
        if cell.q0 is None or self.source is None:
            raise InvalidArgumentError("this campaign did not keep its initial conditions")
        late = np.where(np.isnan(cell.settling), np.inf, cell.settling)
        k = int(np.argmax(late))
        horizon = self.duration if not np.isfinite(late[k]) else \
            min(self.duration, float(late[k]) + self.hold)
        run = build_run(self.source, self.scenario, controller, gains=self.gains, dt=self.dt,
                        q0=cell.q0[k], duration=horizon)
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
            The :class:`~fixedtime_robot.notebook.Playback`.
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


def initial_conditions(q_d0: np.ndarray, scale: float, samples: int,
                       seed: int) -> np.ndarray:
    """``q_d0 + scale * u`` with ``u`` uniform on the unit sphere, ``(samples, n)``."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(samples, q_d0.size))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return q_d0 + scale * u


def _task(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one chunk (picklable in, picklable out): used by processes and Dask workers."""
    run = build_run(spec["robot"], spec["scenario"], spec["controller"], gains=spec["gains"],
                    bounds=spec["bounds"], dt=spec["dt"], mass_scale=spec["mass_scale"],
                    realism=spec.get("realism"), controller_file=spec.get("controller_file"))
    q0 = np.asarray(spec["q0"])
    ref0 = run.reference(0.0)
    res = simulate_batch(run.robot, run.controller, run.reference, duration=spec["duration"],
                         q0=q0, v0=np.broadcast_to(ref0.v, q0.shape), dt=spec["dt"],
                         tau_max=None if spec["saturation"] else np.inf,
                         disturbance=run.disturbance, error_bound=10.0 * (spec["scale"] + 1.0),
                         eps=(spec["delta"],), threads=1, hold=spec["hold"],
                         realism=run.realism)
    return {"key": spec["key"], "settling": res.settling[:, 0], "diverged": res.diverged,
            "t_end": res.t_end}


def check_scheduler(address: str, timeout: float = 3.0) -> None:
    """Fail fast, in one line, when Dask is missing or nothing listens at ``address``.

    Raises:
        InvalidArgumentError: no ``distributed`` module, a malformed address, or a closed port.
    """
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise InvalidArgumentError(
            "--scheduler needs Dask: pip install 'fixedtime-robot[dask]'") from None
    rest = address.split("://", 1)[-1]
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit():
        raise InvalidArgumentError(f"--scheduler expects tcp://HOST:PORT, got {address!r}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise InvalidArgumentError(f"no Dask scheduler at {address}: {exc.strerror or exc}; "
                                   "start one with `dask scheduler` or drop --scheduler") \
            from None


class _InterruptedError(Exception):
    """Ctrl-C during the tasks: carries the ones already finished."""

    def __init__(self, done: list[dict[str, Any]]) -> None:
        super().__init__("interrupted")
        self.done = done


def _worker_signals() -> None:
    """Workers leave Ctrl-C to the parent, and die at once when it terminates them (a forked
    worker would otherwise inherit the CLI's SIGTERM-as-Ctrl-C handler)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _executor_map(tasks: list[dict[str, Any]], workers: int, scheduler: str | None,
                  progress: Callable[[int, int], None] | None) -> list[dict[str, Any]]:
    done: list[dict[str, Any]] = []
    try:
        _run_tasks(tasks, workers, scheduler, progress, done)
    except KeyboardInterrupt:
        raise _InterruptedError(done) from None
    return done


def _run_tasks(tasks: list[dict[str, Any]], workers: int, scheduler: str | None,
               progress: Callable[[int, int], None] | None, done: list[dict[str, Any]]) -> None:
    if scheduler is not None:
        check_scheduler(scheduler)
        from distributed import Client, as_completed

        with Client(scheduler, timeout=10) as client:
            futures = client.map(_task, tasks, pure=False)
            for fut in as_completed(futures):
                done.append(fut.result())
                if progress:
                    progress(len(done), len(tasks))
        return
    if workers <= 1:
        for t in tasks:
            done.append(_task(t))
            if progress:
                progress(len(done), len(tasks))
        return
    pool = cf.ProcessPoolExecutor(max_workers=workers, initializer=_worker_signals)
    try:
        pending = {pool.submit(_task, t) for t in tasks}
        while pending:
            # wake up often: Ctrl-C may land on another thread, and the main thread only sees
            # it once it runs again (as_completed would sleep until the next chunk is done)
            finished, pending = cf.wait(pending, timeout=0.1, return_when=cf.FIRST_COMPLETED)
            for fut in finished:
                done.append(fut.result())
                if progress:
                    progress(len(done), len(tasks))
    except BaseException:
        # Ctrl-C (or a failed task): do not wait for the running chunks; stop the workers
        procs = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            p.terminate()
        for p in procs:
            p.join(timeout=2)
            if p.is_alive():
                p.kill()
        raise
    pool.shutdown(wait=True)


def run_campaign(
    robot: str = "su2020_2dof",
    *,
    controllers: Sequence[str] | None = None,
    error_scales: Sequence[float] = (0.01, 0.1, 1.0, 10.0, 100.0),
    samples: int = 200,
    scenario: str | None = None,
    saturation: Sequence[bool] = (False, True),
    duration: float = 40.0,
    hold: float = 2.0,
    dt: float = 1e-3,
    chunk: int = 2000,
    seed: int = 0,
    workers: int | None = None,
    scheduler: str | None = None,
    gains: dict[str, Any] | None = None,
    out: str | os.PathLike[str] | None = None,
    progress: bool | Callable[[int, int], None] = False,
    realism: Realism | str | os.PathLike[str] | None = None,
    controller_file: str | os.PathLike[str] | None = None,
) -> CampaignResult:
    """Settling time against initial error for several controllers.

    Args:
        robot: robot name or URDF path.
        controllers: registry names; default the paper's law and the baselines on the paper's
            arm, the passivity form and the baselines elsewhere.
        error_scales: magnitudes ||e(0)|| [rad].
        samples: initial conditions per scale (the same for every controller).
        scenario: scenario (reference, gains, bounds); default ``paper-A`` on the paper's arm.
        saturation: which settings to run: False = no torque limits (Theorem 1's setting).
        duration: longest horizon [s].
        hold: a batch ends early once all its live trajectories have stayed within delta for
            this long [s]; settling is measured to that end.
        dt: control period [s].
        chunk: trajectories per batched task.
        seed: seed of the initial conditions.
        workers: local processes (default: CPU count); 1 runs in this process.
        scheduler: a Dask scheduler address (``tcp://127.0.0.1:8786``); overrides ``workers``.
        gains: gain overrides for every controller.
        out: directory for the table, plot and raw times (None writes nothing).
        progress: True for a tqdm bar, or a callback ``(done, total)``.
        realism: the same sensing, timing, actuation and friction for every law (see
            :mod:`~fixedtime_robot.realism`); None or ``"ideal"`` for none. Runs without
            saturation leave out the DAC (it has no range there).
        controller_file: a controller file (``design``): its law runs with its gains, bounds
            and nominal model, and leads the default list (:func:`build_run`'s
            ``controller_file``).

    Returns:
        The :class:`CampaignResult`.

    Raises:
        InvalidArgumentError: empty lists or bad sizes.
    """
    name = str(robot)
    cf_law = None
    if controller_file is not None:
        from .controller_file import ControllerFile

        cf = ControllerFile.load(controller_file)
        cf_law, scenario, controller_file = cf.law, scenario or cf.scenario, str(controller_file)
        if controllers is None:
            controllers = [cf.law, *[c for c in default_controllers(cf.robot, campaign=True)
                                     if c not in ("fixed-tsmc", "fixed-tsmc-passivity")]]
    if controllers is None:
        controllers = default_controllers(Path(name).stem if name.endswith(".urdf") else name,
                                          campaign=True)
    if not controllers or not error_scales:
        raise InvalidArgumentError("give at least one controller and one error scale")
    if samples < 1 or chunk < 1:
        raise InvalidArgumentError(f"samples and chunk must be >= 1, got {samples}, {chunk}")
    if not all(np.isfinite(s) and s > 0 for s in error_scales):
        raise InvalidArgumentError(f"error scales must be finite and > 0, got "
                                   f"{list(error_scales)}")
    if not (np.isfinite(duration) and duration > 0):
        raise InvalidArgumentError(f"duration must be a finite number > 0 s, got {duration}")
    if not (np.isfinite(hold) and hold >= 0):
        raise InvalidArgumentError(f"hold must be a finite number >= 0 s, got {hold}")
    if workers is not None and workers < 1:
        raise InvalidArgumentError(f"workers must be >= 1, got {workers}")
    scenario = scenario or default_scenario(name)
    sensing = resolve_realism(realism)
    probe = build_run(robot, scenario, controllers[0], gains=gains, dt=dt,
                      bound_laws=controllers, controller_file=controller_file)
    check_memory(check_timing(duration, dt, 1), probe.robot.n, 3, "each batch")
    bounds: Any = probe.bounds  # estimated once, for every law
    delta = 0.01
    T_by: dict[str, float] = {}
    for c in controllers:
        law = probe.controller if c == controllers[0] else build_run(
            probe.robot, scenario, c, gains=gains, bounds=bounds, dt=dt,
            controller_file=controller_file if c == cf_law else None).controller
        if hasattr(law, "convergence_time"):
            if not T_by:
                delta = law.delta  # the threshold of the first law with a theorem
            T_by[c] = law.convergence_time().T
    T = next(iter(T_by.values()), None)
    q_d0 = probe.reference(0.0).q
    tasks = []
    initial: dict[float, np.ndarray] = {}
    for si, scale in enumerate(error_scales):
        q0 = initial_conditions(q_d0, float(scale), samples, seed + si)
        initial[float(scale)] = q0
        for c in controllers:
            for sat in saturation:
                for start in range(0, samples, chunk):
                    tasks.append({
                        "key": (c, float(scale), bool(sat), start), "robot": probe.robot.name
                        if probe.robot.source != "path" else str(probe.robot.urdf_path),
                        "scenario": scenario, "controller": c, "gains": gains,
                        "bounds": bounds, "dt": dt, "mass_scale": None,
                        "q0": q0[start:start + chunk], "duration": duration,
                        "saturation": bool(sat), "scale": float(scale), "delta": delta,
                        "hold": hold,
                        "controller_file": controller_file if c == cf_law else None,
                        "realism": sensing if sat or sensing is None
                        else dataclasses.replace(sensing, dac_bits=None)})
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
        parts = _executor_map(tasks, workers or os.cpu_count() or 1, scheduler, callback)
    except _InterruptedError as stop:  # keep and write the chunks that finished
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
    result = CampaignResult(probe.robot.name, scenario, delta, duration, T, cells,
                            T_by_controller=T_by,
                            realism=None if sensing is None else sensing.describe(),
                            source=tasks[0]["robot"] if tasks else name, gains=gains, dt=dt,
                            hold=hold, tasks_done=len(parts), tasks_total=len(tasks))
    if out is not None:
        result.files = write_campaign(result, Path(out))
    return result


COLUMNS = ("controller", "saturation", "||e(0)|| [rad]", "samples", "median [s]", "max [s]",
           "unsettled", "diverged", "max <= T")


def write_campaign(result: CampaignResult, out: Path) -> list[Path]:
    """Write ``campaign.md``, ``campaign.csv``, ``settling.png`` and ``settling.npz``."""
    from .comparison import escape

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
    plots = [plot_campaign(result, out / "settling.png")] if result.cells else []
    return [md, csv_path, *plots, npz, out / "campaign.json"]


def campaign_figure(result: CampaignResult) -> Figure:
    """Median and maximum settling time against ||e(0)||, one panel per saturation setting.

    Args:
        result: the campaign.

    Returns:
        A new :class:`~matplotlib.figure.Figure`.
    """
    from .plotting import InlineFigure

    sats = sorted({c.saturation for c in result.cells})
    fig = InlineFigure(figsize=(6 * len(sats), 4), layout="constrained")
    axes = fig.subplots(1, len(sats), squeeze=False, sharey=True)
    for ax, sat in zip(axes[0], sats):
        for ctrl in dict.fromkeys(c.controller for c in result.cells):
            cells = [c for c in result.cells if c.controller == ctrl and c.saturation == sat]
            x = [c.scale for c in cells]
            line, = ax.semilogx(x, [c.max if np.isfinite(c.max) else np.nan for c in cells],
                                "o-", label=f"{ctrl} max")
            ax.semilogx(x, [c.median for c in cells], "s--", color=line.get_color(), alpha=0.6,
                        label=f"{ctrl} median")
            bad = [c for c in cells if not np.isfinite(c.max)]
            for c in bad:
                ax.annotate(f"{c.n_unsettled + c.n_diverged} not settled", (c.scale, 0),
                            fontsize=7, color=line.get_color())
        if result.T is not None:
            ax.axhline(result.T, color="k", ls=":", label=f"Theorem 1 T = {result.T:.1f} s")
        ax.set_xlabel("||e(0)|| [rad]")
        ax.set_title(("with torque saturation" if sat else "without saturation (Theorem 1)")
                     if result.realism is None else
                     ("with saturation" if sat else "without saturation") + ", realism "
                     "(outside Theorem 1)")
        ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel(f"time to ||e|| <= {result.delta:g} [s]")
    axes[0, -1].legend(fontsize=7)
    return fig


def plot_campaign(result: CampaignResult, path: Path) -> Path:
    """Write :func:`campaign_figure` as a PNG."""
    from .plotting import save_figure

    return save_figure(campaign_figure(result), path, dpi=100)
