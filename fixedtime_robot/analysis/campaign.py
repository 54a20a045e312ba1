r"""Check the fixed-time claim at scale: settling time against the size of the initial error.

Theorem 1 bounds the convergence time of the Fixed TSMC by :math:`T = T_s + T_e` whatever the
initial state; finite-time laws (the TSMC [17] and FTSMC [20]) settle later the larger the
initial error. A campaign draws, at each magnitude ``scale`` of the initial error, random initial
conditions :math:`q(0) = q_d(0) + \text{scale}\cdot u` (:math:`u` uniform on the unit sphere,
:math:`\dot q(0) = \dot q_d(0)`), runs every controller on them in batches
(:func:`~fixedtime_robot.sim.batch.simulate_batch`), once without torque saturation (the theorem's
setting) and once with it (practice), and measures the time to stay within
:math:`\|e\| \le \delta`.

A batch runs to ``duration``, with no early end (no trajectory is proven to stay settled
before it): at least the stated time plus one period of the reference
(:func:`~fixedtime_robot.design.verify.verification_horizon`). The settling time is the first
time after which ||e|| <= delta holds to that end. With a controller file designed inside an
envelope (``design --envelope``), the file's law runs inside it with the torque limits on:
the run loop's watchdog and limiter, a trajectory it stops counted with the diverged.
A trajectory still outside at the end counts as *unsettled*; one that becomes non-finite, or
whose error grows past ``10 (scale + 1)``, counts as *diverged*. Neither is ever counted as
settled. Nor is any trajectory of a reference the arm cannot follow
(:func:`~fixedtime_robot.sim.feasibility.check_run` on the campaign's horizon): its cells say
``not settled: infeasible reference: ...``.

Tasks run in local processes (``concurrent.futures``) or on a Dask cluster (``scheduler=``).
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..controllers.controller_file import ControllerFile
from ..controllers.smc import NominalInertiaSMC
from ..design.common import FIXED_TIME_LAWS
from ..design.verify import verification_horizon
from ..exceptions import InvalidArgumentError
from ..files.inputs import check_document, integer, number
from ..model.taskspace import TaskReference
from ..sim.batch import initial_conditions, simulate_batch
from ..sim.build import build_run
from ..sim.envelope import Envelope, bounded_limits
from ..sim.feasibility import check_run
from ..sim.realism import resolve_realism
from ..sim.scenarios import default_controllers
from ..sim.simulator import MAX_BATCH_STEPS, check_memory, check_timing, check_work
from ..sim.spec import RunSpec, law_list
from .campaign_records import COLUMNS, PREMISE, CampaignResult, Cell, write_campaign
from .comparison import gains_text, one_set_of_conditions, siblings_for_the_target, with_siblings
from .executor import TasksInterrupted, check_workers, map_tasks

#: the default horizon with the torque limits on, in units of the stated T_cert (plus the hold)
SATURATED_HORIZON = 3.0
#: the most row-steps (trajectories x control periods) a campaign may take: 24 times the default
#: campaign on su2020_2dof (200 initial conditions, 3 scales, 4 laws, both saturations, 86 s)
MAX_CAMPAIGN_STEPS = MAX_BATCH_STEPS
#: the campaign's own arguments: types and ranges
CAMPAIGN_SCHEMA = {"type": "object", "properties": {
    "samples": integer("an integer >= 1", minimum=1),
    "chunk": integer("an integer >= 1", minimum=1),
    "error_scales": {"type": "array", "minItems": 1, "description": "one error scale or more",
                     "items": number("a finite number > 0 [rad]", exclusiveMinimum=0)},
    "duration": number("a finite number > 0 [s]", exclusiveMinimum=0),
    "hold": number("a finite number >= 0 [s]", minimum=0)}}

__all__ = ["CampaignResult", "run_campaign", "Cell", "COLUMNS", "PREMISE", "write_campaign",
           "default_error_scales", "campaign_initial_conditions", "SCALE_LADDER"]

#: the decades of ||e(0)|| a default campaign runs, cut to the arm's joint ranges
SCALE_LADDER = (0.01, 0.1, 1.0, 10.0, 100.0)


def _prismatic(model: Any) -> np.ndarray:
    """``(nv,)``: True at the velocity coordinate of a prismatic joint (metres, not radians)."""
    out = np.zeros(model.nv, bool)
    for j in range(1, model.njoints):
        jm = model.joints[j]
        kind = jm.shortname()
        if kind.startswith("JointModelP"):  # PX, PY, PZ, PrismaticUnaligned
            out[jm.idx_v:jm.idx_v + jm.nv] = True
    return out


def _error_joints(model: Any) -> np.ndarray:
    """The coordinates a campaign's initial error is drawn over: the revolute ones [rad]
    (prismatic joints start on their reference, so radians and metres are never added), or
    every joint of an arm with prismatic joints only [m]."""
    pris = _prismatic(model)
    return ~pris if not pris.all() else pris


def default_error_scales(model: Any) -> tuple[float, ...]:
    """The default ``error_scales`` of a campaign on this arm [rad]: the decades of
    :data:`SCALE_LADDER` up to half the smallest range of its bounded joints (those the error
    is drawn over), and that half range itself (rounded down to 2 significant digits) when
    it lies well past the last decade; the whole ladder when no such joint has a range
    (continuous joints). So every default scale is at most the smallest joint range.

    Args:
        model: the arm's Pinocchio model.

    Returns:
        Increasing scales.
    """
    lo, hi = bounded_limits(model)
    span = (hi - lo)[_error_joints(model)]
    span = span[np.isfinite(span)]
    if span.size == 0:
        return SCALE_LADDER
    cap = 0.5 * float(span.min())
    unit = 10.0 ** (np.floor(np.log10(cap)) - 1)  # 2 significant digits, rounded down
    top = float(np.round(np.floor(cap / unit + 1e-9) * unit, 12))
    out = [x for x in SCALE_LADDER if x <= cap]
    if not out or top >= 1.2 * out[-1]:
        out.append(top)
    return tuple(out)


def campaign_initial_conditions(q_d0: np.ndarray, scale: float, samples: int, seed: int,
                                model: Any, *, inside_limits: bool = True,
                                margin: float = 0.0) -> tuple[np.ndarray, dict[str, Any]]:
    r"""A campaign's initial positions at one scale: :math:`q_d(0) + 	ext{scale}\cdot u`,
    :math:`u` uniform on the unit sphere of the revolute joints
    (:func:`~fixedtime_robot.sim.batch.initial_conditions`, the same draw), prismatic joints
    on their reference (of an arm with prismatic joints only: the sphere of those, [m]);
    then clipped to the URDF's joint limits less ``margin`` (continuous joints have none).

    Args:
        q_d0: the reference's start ``(n,)``.
        scale: ||e(0)|| before clipping.
        samples: how many.
        seed: the draw's seed.
        model: the arm's Pinocchio model (limits and joint kinds).
        inside_limits: False keeps the draw as it is (Theorem 1's setting: no joint stops).
        margin: distance kept inside the limits (the envelope's ``joint_margin``).

    Returns:
        ``(samples, n)`` positions, and what was done: ``clipped`` (how many rows), the
        smallest and largest ||e(0)|| after clipping, ``prismatic`` (joints held on the
        reference).
    """
    idx = _error_joints(model)
    q0 = np.tile(np.asarray(q_d0, dtype=float), (samples, 1))
    if idx.all():
        q0 = initial_conditions(q_d0, scale, samples, seed)
    else:
        q0[:, idx] = initial_conditions(np.asarray(q_d0, float)[idx], scale, samples, seed)
    clipped = 0
    if inside_limits:
        lo, hi = bounded_limits(model)
        lo, hi = lo + margin, hi - margin
        lo, hi = np.minimum(lo, q_d0), np.maximum(hi, q_d0)  # a start at a limit stays put
        inside = np.clip(q0, lo, hi)
        clipped = int(np.any(inside != q0, axis=1).sum())
        q0 = inside
    e0 = np.linalg.norm(q0 - q_d0, axis=1)
    names = [str(model.names[j]) for j in range(1, model.njoints)
             if model.joints[j].shortname().startswith("JointModelP")]
    return q0, {"clipped": clipped, "samples": samples,
                "e0_min": float(e0.min()) if e0.size else 0.0,
                "e0_max": float(e0.max()) if e0.size else 0.0,
                "prismatic": names if not idx.all() or not names else []}


def _task(task: dict[str, Any]) -> dict[str, Any]:
    """Run one chunk (picklable in, picklable out): used by processes and Dask workers."""
    run = build_run(task["spec"])
    q0 = np.asarray(task["q0"])
    ref0 = run.reference(0.0)
    env = task.get("envelope")
    res = simulate_batch(run.robot, run.controller, run.reference, duration=task["duration"],
                         q0=q0, v0=np.broadcast_to(ref0.v, q0.shape), dt=run.dt,
                         tau_max=None if task["saturation"] else np.inf,
                         disturbance=run.disturbance, error_bound=10.0 * (task["scale"] + 1.0),
                         eps=(task["delta"],), threads=1, realism=run.realism,
                         envelope=Envelope.from_dict(env) if env and task["saturation"]
                         else None)
    # no early end: a trajectory is settled only if it stays in its band to the horizon's end
    # (the watchdog's stops count with the diverged: the robot would not have run them)
    return {"key": task["key"], "settling": res.settling[:, 0],
            "diverged": res.diverged | res.stopped,
            "t_end": res.t_end, "band": _layer_band(run.controller),
            "realism": "ideal" if run.realism is None else run.realism.describe(),
            "last_saturated": res.last_saturated}


def _layer_band(law: Any) -> float | None:
    r"""The error a baseline's boundary layer holds at rest [rad], or None for the fixed-time
    laws (their layer sits inside their own :math:`\delta`) and laws without a layer.

    For TSMC and FTSMC :math:`s = e + \dots` at :math:`\dot e = 0`, so inside the layer
    :math:`|s| \le \varphi` the error settles to about :math:`\varphi`: the narrowest layer
    the run used (the auto layer's smallest width, or the fixed one).
    """
    if not isinstance(law, NominalInertiaSMC) or law.phi is None:
        return None
    used = law.diagnostics().get("phi_min_used")
    return float(used) if used is not None else float(law.phi)


def _baselines_for_the_target(law_spec: dict[str, RunSpec],
                              cf: ControllerFile | None) -> dict[str, str]:
    """With a controller file designed for a target T, give each baseline the gains
    ``design --law`` gives it for the same T and covered error (in ``law_spec``, in place),
    so that every law runs tuned for the same target.

    Returns:
        law -> ``"designed for T = ..."`` or why the baseline keeps its default gains.
    """
    from ..design.baselines import design_baseline
    from ..design.common import BASELINE_LAWS, InfeasibleTargetError

    out: dict[str, str] = {}
    target = (cf.design or {}).get("target_T") if cf is not None else None
    if target is None:
        return out
    E = float(cf.design.get("max_initial_error", 1.0))
    for c, s in law_spec.items():
        if c not in BASELINE_LAWS or c == cf.law:
            continue
        try:
            d = design_baseline(s, float(target), max_initial_error=E)
        except InfeasibleTargetError as exc:
            out[c] = f"default gains: design refused T = {target:g} s ({exc})"
            continue
        law_spec[c] = s.replace(gains=d.controller_file.gains)
        out[c] = f"designed for T = {target:g} s over {E:g} rad (predicted {d.T:.3g} s)"
    return out


def _conditions(probe: Any, sensing: Any, spec: RunSpec, envelope: dict[str, Any] | None,
                drawn: dict[float, dict[str, Any]], inside_limits: bool,
                margin: float) -> dict[str, str]:
    """The conditions every law of the campaign ran under, one line each (the header's)."""
    carried = 0.0 if sensing is None else float(sensing.payload)
    payload = (f"{carried:g} kg at {sensing.payload_frame or 'the tool frame'}" if carried
               else "none carried") + (f"; bounds over {spec.payload.describe()}"
                                       if spec.payload is not None else "")
    clipped = {s: d for s, d in drawn.items() if d["clipped"]}
    first = next(iter(drawn.values()), {})
    how = ("q_d(0) + scale u, u uniform on the unit sphere" + (
        f" of the revolute joints (prismatic {', '.join(first['prismatic'])} start on the "
        "reference: radians and metres are not added)" if first.get("prismatic") else "")
        + ", the same draws for every law; ")
    if not inside_limits:
        how += "not clipped to the joint limits (Theorem 1's setting)"
    elif not clipped:
        how += "all inside the joint limits" + (f" less {margin:g} rad" if margin else "")
    else:
        how += "clipped to the joint limits" + (f" less {margin:g} rad" if margin else "") + \
            ": " + "; ".join(f"at {s:g}, {d['clipped']} of {d['samples']} clipped "
                             f"(||e(0)|| {d['e0_min']:.3g} to {d['e0_max']:.3g})"
                             for s, d in clipped.items())
    return {
        "realism": "ideal" if sensing is None else sensing.describe(),
        "payload": payload,
        "reference": str(probe.meta.get("scenario_description") or spec.scenario_name),
        "envelope": (f"{envelope.get('name', 'given')} (the controller file's), every law, "
                     "with the torque limits on" if envelope else
                     "none (the torque limits alone, where on)"),
        "initial conditions": how,
    }


def run_campaign(
    robot: RunSpec | Any = "su2020_2dof",
    *,
    controllers: Sequence[str] | None = None,
    error_scales: Sequence[float] | None = None,
    samples: int = 200,
    saturation: Sequence[bool] = (False, True),
    duration: float | None = None,
    hold: float = 2.0,
    chunk: int = 2000,
    workers: int | None = None,
    scheduler: str | None = None,
    out: str | os.PathLike[str] | None = None,
    progress: bool | Callable[[int, int], None] = False,
    inside_limits: bool = True,
    **fields: Any,
) -> CampaignResult:
    """Settling time against initial error for several controllers.

    Args:
        robot: a :class:`~fixedtime_robot.sim.spec.RunSpec` (its ``law`` is ignored: each of
            ``controllers`` runs), or the arm (name or URDF path).
        controllers: registry names; default the paper's law and the baselines on the paper's
            arm, the passivity form and the baselines elsewhere (a controller file's law
            first; with a file of the default law, its TSMC and FTSMC siblings designed for
            the file's T in place of the paper's constant-M0 ones:
            :func:`~fixedtime_robot.analysis.comparison.siblings_for_the_target`).
        error_scales: magnitudes ||e(0)|| [rad] (over the revolute joints; prismatic joints
            start on their reference); default :func:`default_error_scales`: the decades
            0.01, 0.1, 1, ... up to half the arm's smallest joint range, and that half range.
        samples: initial conditions per scale (the same for every controller).
        saturation: which settings to run: False = no torque limits (Theorem 1's setting).
        duration: longest horizon [s]; default the largest stated time (Theorem 1's T, or a
            controller file's T_verified) plus ``hold`` (at least 1 s), and
            :data:`SATURATED_HORIZON` times a stated T_cert (plus the hold) when the torque
            limits are on (T_cert holds from a trajectory's last sample at a limit), and at
            least the stated time plus one period of the reference; 40 s without a stated
            time. A batch runs to its end.
        hold: the least time past the stated time in the default horizon [s].
        chunk: trajectories per batched task.
        workers: local processes (default: CPU count); 1 runs in this process.
        scheduler: a Dask scheduler address (``tcp://127.0.0.1:8786``); overrides ``workers``.
        out: directory for the table, plot and raw times (None writes nothing).
        progress: True for a tqdm bar, or a callback ``(done, total)``.
        inside_limits: clip every initial condition to the URDF's joint limits (less the
            envelope's margin when one applies); False draws them as they are, past the
            limits if the scale says so (Theorem 1's setting: a plant with no joint stops).
        **fields: :class:`~fixedtime_robot.sim.spec.RunSpec` fields: the run whose initial
            state the campaign varies (``scenario``, ``dt``, ``gains`` for every law,
            ``mass_scale``, ...). Its ``seed`` also seeds the initial conditions (``seed + i``
            at the i-th scale); its ``realism`` is the same for every law (runs without
            saturation leave out the DAC: it has no range there); a ``controller_file``'s law
            runs with its gains, bounds and nominal model, and its realism profile (when none
            is given) and envelope apply to every law
            (:func:`~fixedtime_robot.analysis.comparison.one_set_of_conditions`).

    Returns:
        The :class:`CampaignResult`.

    Raises:
        InvalidArgumentError: empty lists or bad sizes.
    """
    spec = one_set_of_conditions(RunSpec.of(robot, "run_campaign", **fields))
    cf = spec.controller_file
    cf_law = None if cf is None else cf.law
    controllers = law_list(controllers)
    if controllers is None:
        controllers = default_controllers(spec.robot_name, campaign=True)
        if cf is not None:
            controllers = with_siblings([cf.law, *[c for c in controllers
                                                   if c not in FIXED_TIME_LAWS]], cf)
    if not controllers:
        raise InvalidArgumentError("give at least one controller")
    if error_scales is None:
        error_scales = default_error_scales(spec.load_robot().model)
    given = {"samples": samples, "chunk": chunk, "error_scales": error_scales,
             "duration": duration, "hold": hold}
    check_document({k: v for k, v in given.items() if v is not None}, CAMPAIGN_SCHEMA,
                   "run_campaign")  # duration None: derived from the stated times below
    check_workers(workers)
    spec = spec.replace(scenario=spec.scenario_name, law=controllers[0],
                        bound_laws=tuple(controllers))
    sensing = resolve_realism(spec.realism)
    probe = build_run(spec)
    source = probe.robot.name if probe.robot.source != "path" else str(probe.robot.urdf_path)
    rotor = probe.robot.armature.tolist() if probe.robot.armature_source == "argument" else None
    # the bounds estimated once, and the arm as built (a controller file's too), for every law
    spec = spec.replace(robot=source, bounds=probe.bounds,
                        lock_joints=list(probe.robot.locked_joints), armature=rotor)
    if isinstance(probe.reference, TaskReference):  # poses: solved once, not per worker or
        spec = spec.replace(reference=probe.reference, frame=None, retime=False)  # cell's q0
    delta = 0.01
    T_by: dict[str, float] = {}
    T_kind: dict[str, str] = {}
    law_spec = {c: spec.replace(law=c, controller_file=cf if c == cf_law else None)
                for c in controllers}
    gains_from = _baselines_for_the_target(law_spec, cf)
    gains_from.update(siblings_for_the_target(law_spec, cf))  # their own controller files
    if cf_law in law_spec:
        gains_from = {cf_law: f"the controller file's: {gains_text(cf.gains)}", **gains_from}
    built = []
    for c in controllers:
        law = probe.controller if c == controllers[0] else build_run(
            law_spec[c].replace(robot=probe.robot)).controller
        built.append(law)
        if hasattr(law, "convergence_time"):
            if not T_by:
                delta = law.delta  # the threshold of the first law with a theorem
            T_by[c] = law.convergence_time().T
            stated = cf.stated_time if c == cf_law and cf is not None else None
            if stated is not None:  # the time the file stands for (T_cert or T_verified)
                T_by[c], T_kind[c] = stated
        elif (own := law_spec[c].controller_file) is not None and own.law == c \
                and own.stated_time is not None:  # a sibling's design: T_verified only
            T_by[c], T_kind[c] = own.stated_time
    if not any(hasattr(law_, "convergence_time") for law_ in built):  # no theorem: the band
        delta = float(getattr(built[0], "delta", delta))  # a sibling carries the default law's
    T = next(iter(T_by.values()), None)
    if duration is None:  # long enough to see every law settle before the time it states
        stated = max(T_by.values()) if T_by else None
        # at a torque limit Theorem 1's premise fails: T_cert holds from each trajectory's
        # last sample there, so the saturated runs get room for that first phase (a batch
        # ends as soon as all of its trajectories have settled)
        cert_saturated = any(saturation) and any(T_kind.get(c, "T_cert") == "T_cert"
                                                 for c in T_by)
        # and at least one period of the reference past the stated time (or its end)
        duration = 40.0 if stated is None else float(max(
            (SATURATED_HORIZON if cert_saturated else 1.0) * stated + max(hold, 1.0),
            verification_horizon(probe.reference, stated, probe.duration)))
    if not (np.isfinite(duration) and duration > 0):
        raise InvalidArgumentError(f"duration must be a finite number > 0 s, got {duration}")
    check_work(duration, spec.dt, rows=samples * len(error_scales) * len(controllers)
               * len(saturation), cap=MAX_CAMPAIGN_STEPS, what="the campaign")
    check_memory(check_timing(duration, spec.dt, 1), probe.robot.n, 3, "each batch")
    # a reference the arm cannot follow is never reported settled (the cells say why); without
    # the torque limits only its velocity and range count
    infeasible = {}
    for sat in saturation:
        f = check_run(probe, duration=duration,
                      **({} if sat else {"tau_max": np.full(probe.robot.n, np.inf)}))
        if not f.ok:
            infeasible["on" if sat else "off"] = f.line()
    if infeasible:
        which = " and ".join(f"torque limits {k}" for k in infeasible)
        warnings.warn(f"infeasible reference: {next(iter(infeasible.values()))}; the campaign "
                      f"goes on, and no cell with the {which} is reported settled",
                      UserWarning, stacklevel=2)
    q_d0 = probe.reference(0.0).q
    # one envelope for every law (the controller file's, with the torque limits on)
    envelope = (cf.design or {}).get("envelope") if cf is not None else None
    margin = float(Envelope.from_dict(envelope).joint_margin) if envelope else 0.0
    tasks = []
    initial: dict[float, np.ndarray] = {}
    drawn: dict[float, dict[str, Any]] = {}
    for si, scale in enumerate(error_scales):
        q0, drawn[float(scale)] = campaign_initial_conditions(
            q_d0, float(scale), samples, spec.seed + si, probe.robot.model,
            inside_limits=inside_limits, margin=margin)
        initial[float(scale)] = q0
        for c in controllers:
            for sat in saturation:
                for start in range(0, samples, chunk):
                    tasks.append({
                        "key": (c, float(scale), bool(sat), start),
                        # "ideal" said: None would let the file's law take its profile
                        "spec": law_spec[c].replace(realism="ideal" if sensing is None else
                                                    sensing if sat else
                                                    dataclasses.replace(sensing,
                                                                        dac_bits=None)),
                        "q0": q0[start:start + chunk], "duration": duration,
                        "saturation": bool(sat), "scale": float(scale), "delta": delta,
                        "envelope": envelope})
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
    realism_by: dict[str, dict[str, str]] = {}  # setting -> law -> the realism it ran under
    for p in parts:
        c, scale, sat, start = p["key"]
        grouped.setdefault((c, scale, sat), []).append((start, p))
        realism_by.setdefault("on" if sat else "off", {})[c] = p.get("realism", "ideal")
    cells = []
    for c in controllers:
        for sat in saturation:
            for scale in error_scales:
                chunks = [p for _, p in sorted(grouped.get((c, float(scale), bool(sat)), []),
                                               key=lambda x: x[0])]
                if not chunks:  # interrupted before any chunk of this cell finished
                    continue
                bands = [p["band"] for p in chunks if p.get("band") is not None]
                cells.append(Cell(c, bool(sat), float(scale),
                                  np.concatenate([p["settling"] for p in chunks]),
                                  np.concatenate([p["diverged"] for p in chunks]),
                                  initial[float(scale)], min(bands) if bands else None,
                                  np.concatenate([p["last_saturated"] for p in chunks])))
    result = CampaignResult(probe.robot.name, spec.scenario_name, delta, duration, T, cells,
                            T_by_controller=T_by, T_kind=T_kind,
                            realism=None if sensing is None else sensing.describe(),
                            spec=spec.replace(law=None, controller_file=None, bound_laws=None),
                            hold=hold, tuning=gains_from, tasks_done=len(parts),
                            tasks_total=len(tasks),
                            infeasible=infeasible,
                            conditions=_conditions(probe, sensing, spec, envelope, drawn,
                                                   inside_limits, margin),
                            realism_by_law=realism_by)
    if out is not None:
        result.files = write_campaign(result, Path(out))
    return result
