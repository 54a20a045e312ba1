"""A run assembled from its spec: the true plant, the nominal model, the law built from the bounds,
the reference, the initial state and the realism (:func:`build_run`)."""

from __future__ import annotations

import dataclasses
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..bounds import PASSIVITY_LAWS, Bounds
from ..controllers import Controller
from ..controllers.registry import CONTROLLERS, make_controller_from_bounds
from ..exceptions import (
    FixedTimeRobotError,
    InvalidArgumentError,
    InvalidBoundError,
    UnknownNameError,
)
from ..model.configuration import to_angles
from ..model.disturbances import Disturbance, parse_disturbance
from ..model.dynamics import Dynamics
from ..model.payload import PayloadRange, payload_frame
from ..model.robots import Robot
from ..model.uncertainty import perturb_model
from ..trajectories import Trajectory
from .bounds_cache import cached_estimate, cached_passivity
from .noise import fit_to_bench, sensing_layer
from .realism import Realism, resolve_realism
from .results import SimulationResult
from .scenarios import SCENARIOS, Scenario, default_scenario
from .simulator import simulate
from .spec import RunSpec
from .user_reference import check_inside_limits, user_reference

__all__ = ["Run", "build_run", "build", "warn_payload_outside", "arm_record", "check_arm"]


@dataclass
class Run:
    """Everything one simulation needs, built by :func:`build_run`.

    Attributes:
        robot: the true plant.
        nominal: the nominal model the controller knows.
        controller: the law.
        reference: the trajectory.
        q0: initial positions ``(n,)``.
        v0: initial velocities ``(n,)``.
        duration: final time [s].
        dt: control period [s].
        substeps: RK4 steps per period.
        tau_max: torque limits [N m] ``(n,)``.
        disturbance: d(t) or None.
        bounds: the bounds the laws use.
        meta: what the result records (robot, scenario, mass scale, seed, ...).
        realism: sensing, timing, actuation and unmodelled plant effects, or None (ideal).
        spec: the :class:`~fixedtime_robot.sim.spec.RunSpec` it was built from.
    """

    robot: Robot
    nominal: pin.Model
    controller: Controller
    reference: Trajectory
    q0: np.ndarray
    v0: np.ndarray
    duration: float
    dt: float
    substeps: int
    tau_max: np.ndarray
    disturbance: Disturbance | None
    bounds: Bounds
    meta: dict[str, Any] = field(default_factory=dict)
    realism: Realism | None = None
    spec: RunSpec | None = None

    def simulate(self, **kw: Any) -> SimulationResult:
        """Run it (keywords override :func:`~fixedtime_robot.sim.simulator.simulate`'s)."""
        args: dict[str, Any] = dict(duration=self.duration, q0=self.q0, v0=self.v0, dt=self.dt,
                                    substeps=self.substeps, tau_max=self.tau_max,
                                    disturbance=self.disturbance, meta=self.meta,
                                    realism=self.realism)
        args.update(kw)
        return simulate(self.robot, self.controller, self.reference, **args)


BOUND_KEYS = ("m1", "m2", "b0", "b1", "b2")


def _checked_bounds(bounds: Any) -> Any:
    """A bounds dict must hold numbers for BOUND_KEYS (a JSON file is checked by Bounds.load)."""
    if isinstance(bounds, dict):
        doc = bounds
        missing = [k for k in BOUND_KEYS if k not in doc]
        if missing:
            raise InvalidBoundError(f"bounds lack {', '.join(missing)}; give "
                                    f"{', '.join(BOUND_KEYS)} (and optionally c)")
        bad = {k: doc[k] for k in (*BOUND_KEYS, "c") if k in doc and not (
            isinstance(doc[k], (int, float)) and not isinstance(doc[k], bool)
            and np.isfinite(doc[k]))}
        if bad:
            raise InvalidBoundError(f"bounds must be finite numbers, got {bad}")
    return bounds


def build_run(robot: RunSpec | str | os.PathLike[str] | Robot, scenario: str | None = None,
              controller: str | None = None, **fields: Any) -> Run:
    """Assemble a run from a :class:`~fixedtime_robot.sim.spec.RunSpec`, or from names and the
    spec's fields.

    ``build_run(spec)``, ``build_run("panda")``, ``build_run("su2020_2dof", "paper-A",
    "tsmc", dt=1e-3)`` and ``build_run(spec, law="tsmc")`` all work: ``scenario`` and
    ``controller`` are the spec's ``scenario`` and ``law``, and ``fields`` any of its fields
    (they replace a given spec's).

    The nominal model is the spec's ``nominal``, else drawn (``uncertainty``) or scaled
    (``mass_scale``, default the scenario's) from the URDF, else the URDF itself
    (``uncertainty_set``: the bounds then hold for every plant in the set). Bounds: ``None``
    means the paper's values on paper runs and an estimate elsewhere; a law that needs
    quantities the bounds lack (the passivity form's) gets them estimated and added. A
    controller file fixes the nominal model (its ``mass_scale`` or ``uncertainty`` and seed),
    the bounds, the scenario and the law with its gains (``law``, ``scenario``, ``bounds`` and
    ``gains`` given still override), and the URDF's and the rebuilt nominal model's
    fingerprints must match the file's. A payload range (the spec's ``payload``, or the file's)
    makes estimated bounds hold for every payload in it (the paper's values hold for none);
    a run whose true payload (the realism's) is outside a controller file's range is warned
    of. A user's reference must stay inside the joint limits;
    the run starts at its start plus the scenario's offset and lasts to its last waypoint
    unless ``duration`` or ``q0`` say otherwise. With a realism profile, a Fixed TSMC with
    ``phi="auto"`` fits its layer to the sensing noise and delay
    (:func:`~fixedtime_robot.sim.noise.sensing_layer`).

    Args:
        robot: a :class:`~fixedtime_robot.sim.spec.RunSpec`, or the arm (bundled name, URDF
            path, a loaded :class:`Robot` or a Pinocchio model).
        scenario: the spec's ``scenario``.
        controller: the spec's ``law``.
        **fields: other :class:`~fixedtime_robot.sim.spec.RunSpec` fields.

    Returns:
        The :class:`Run` (its ``spec`` is the spec it was built from).

    Raises:
        UnknownNameError: unknown scenario or controller.
        InvalidArgumentError: a paper scenario on another robot, an unknown field, or bad
            values.
        InvalidBoundError: a bounds dict or JSON without m1, m2, b0, b1, b2, or not numbers.
        FingerprintMismatchError: a controller file made for another arm or nominal model.
        FixedTimeRobotError: anything the loaders and constructors reject.
    """
    if scenario is not None:
        fields["scenario"] = scenario
    if controller is not None:
        fields["law"] = controller
    return build(RunSpec.of(robot, "build_run", **fields))


def build(spec: RunSpec) -> Run:
    """:func:`build_run` of one spec (see there)."""
    cf = spec.controller_file
    scenario, controller, gains, bounds = spec.scenario, spec.law, spec.gains, spec.bounds
    mass_scale, uncertainty, seed = spec.mass_scale, spec.uncertainty, spec.seed
    uncertainty_set = spec.uncertainty_set
    if cf is not None:
        scenario, controller = scenario or cf.scenario, controller or cf.law
        if controller == cf.law:
            gains = {**cf.gains, **(gains or {})}
        bounds = cf.bounds_object() if bounds is None else bounds
        mass_scale, uncertainty = cf.nominal.get("mass_scale"), cf.nominal.get("uncertainty")
        uncertainty_set = cf.nominal.get("uncertainty_set")
        seed = int(cf.nominal.get("seed", seed))
    reference, duration = spec.reference, spec.duration
    bounds = _checked_bounds(bounds)
    if scenario is None:
        scenario = default_scenario(spec.robot_name)
    if scenario not in SCENARIOS:
        raise UnknownNameError(
            f"unknown scenario {scenario!r}; choose one of {', '.join(SCENARIOS)}")
    sc = SCENARIOS[scenario]
    plant = spec.load_robot()
    if cf is not None:
        cf.check_urdf(plant.urdf_path)
        check_arm(cf, plant)
    if sc.robot is not None and plant.name != sc.robot:
        raise InvalidArgumentError(
            f"scenario {scenario!r} is written for {sc.robot}, not {plant.name}; use "
            "--scenario generic for other arms"
        )
    if not sc.gravity:
        plant = dataclasses.replace(plant, model=pin.Model(plant.model))
        plant.model.gravity.linear = np.zeros(3)
    controller = controller or next(iter(sc.controllers))
    if controller not in CONTROLLERS:
        raise UnknownNameError(
            f"unknown controller {controller!r}; choose one of {', '.join(sorted(CONTROLLERS))}")

    payload = spec.payload  # the controller file's, when there is one (RunSpec checks)
    if payload is not None:
        payload_frame(plant.model, payload.frame, "--payload-frame")
    nominal, nominal_desc = _nominal(spec, plant, sc, mass_scale, uncertainty,
                                     uncertainty_set, seed)
    if payload is not None:
        nominal_desc = {**nominal_desc, "payload": payload.to_dict()}
    if cf is None and (spec.lock_joints is not None or spec.armature is not None
                       or plant.balance_inertia):
        # the arm as it was built on request (what a design's controller file keeps, so a
        # later command need not repeat --lock and --armature); the default arm needs none
        nominal_desc = {**nominal_desc, "arm": arm_record(plant)}
    if cf is not None:
        cf.check(plant.urdf_path, nominal)
        nominal_desc = {**nominal_desc, "controller_file": cf.nominal_sha256}
    dist = sc.disturbance if spec.disturbance is None else (
        spec.disturbance if isinstance(spec.disturbance, Disturbance)
        else parse_disturbance(str(spec.disturbance), plant.n))
    d_M = dist.bound if dist is not None else 0.0
    user_ref, forms = None, {}  # checked before any bound is estimated
    if reference is not None or spec.frame is not None or spec.retime:
        user_ref, forms["reference"] = user_reference(
            reference, plant, spec.frame, spec.q0, spec.retime,
            hold=lambda: sc.trajectory(plant))  # the start of the joints a CSV does not name
        if duration is None and hasattr(user_ref, "t_end"):
            duration = float(user_ref.t_end)
        check_inside_limits(user_ref, plant, sc.duration if duration is None else duration)

    laws = tuple(spec.bound_laws or (controller,))
    b = _bounds(spec, bounds, sc, scenario, plant, nominal, laws, d_M, seed, payload)
    arm_tuned = {**sc.controllers.get(controller, {}), **(gains or {})}.get("tuning") == "arm"
    if (PASSIVITY_LAWS.intersection(laws) or arm_tuned) and b.passivity is None:
        b = cached_passivity(b, plant, nominal if b.mode != "uncertainty-set" else None,
                             uncertainty=b.uncertainty, disturbance_bound=d_M,
                             samples=spec.bound_samples, seed=seed, holdout_samples=0, refine=2,
                             payload=b.payload if b.mode != "given" else payload)

    params: dict[str, Any] = dict(sc.controllers.get(controller, {}))
    params.update(gains or {})
    gains_given = dict(gains or {})
    ctrl = make_controller_from_bounds(controller, Dynamics(nominal), b, dt=spec.dt, **params)
    designed = (cf.design or {}) if cf is not None and controller == cf.law else {}
    # the profile: the one given (``"ideal"`` said), else the one the file was designed for
    try:
        sensing = resolve_realism(spec.realism if spec.realism is not None
                                  else designed.get("realism"))
    except FixedTimeRobotError as exc:
        if spec.realism is not None:
            raise
        raise InvalidArgumentError(f"controller file: design.realism: {exc}") from None
    if cf is not None and payload is not None:
        warn_payload_outside(payload, sensing)
    # realism: phi="auto" knows the noise (through the file's velocity filter) and the delay;
    # the file's nominal friction model goes into the law's feedforward
    comp, vfilter = designed.get("friction_compensation"), designed.get("velocity_filter")
    observer = designed.get("disturbance_observer")
    layer = sensing_layer(ctrl, sensing, filter_cutoff=vfilter)
    ctrl = fit_to_bench(ctrl, None, comp, vfilter, dt=spec.dt, observer=observer)

    ref = sc.trajectory(plant) if user_ref is None else user_ref
    if ref.n != plant.n:
        locked = f" after locking {', '.join(plant.locked_joints)}" if plant.locked_joints else ""
        raise InvalidArgumentError(
            f"scenario {scenario!r} has a {ref.n}-joint reference, {plant.name} has {plant.n} "
            f"movable joints{locked}; use --scenario generic")
    if spec.q0 is not None:  # angles, or Pinocchio's q: a continuous joint near the reference
        read = to_angles(plant.model, np.asarray(spec.q0, dtype=float).reshape(-1),
                         near=ref(0.0).q, what="q0")
        q_init, forms["q0"] = read.q, read.text
    elif sc.q0 is not None and reference is None:
        q_init = np.asarray(sc.q0, dtype=float)
    else:
        lo, hi = plant.position_limits
        r0 = ref(0.0).q
        q_init = np.clip(r0 + sc.offset, lo, hi)
        q_init = np.where(q_init == r0, r0 - sc.offset, q_init)
    tau_max = plant.effort_limit if sc.tau_max is None else np.asarray(sc.tau_max, float)
    meta = {
        "robot": plant.describe(),
        "scenario": scenario,
        "scenario_description": sc.description if reference is None and spec.disturbance is None
        else _custom_description(sc, user_ref, dist),
        "nominal": nominal_desc,
        "bounds": b.to_dict(),
        "gravity": plant.gravity.tolist(),
        "disturbance_bound": d_M,
        **({"realism_layer": layer} if layer else {}),
        **({"band": {"value": float(designed["band"]),
                     "source": f"the controller file (designed for the "
                     f"{(designed.get('realism') or {}).get('name', 'custom')} profile)"}}
           if "band" in designed else {}),
        **({"design_realism": designed["realism"]} if designed.get("realism") else {}),
        **({"friction_compensation": comp} if comp else {}),
        **({"velocity_filter": vfilter} if vfilter else {}),
        **({"disturbance_observer": observer} if observer else {}),
        **({"stated_time": dict(zip(("T", "kind"), cf.stated_time)),
            "design_summary": (cf.design or {}).get("summary")}
           if cf is not None and controller == cf.law and cf.stated_time is not None else {}),
        # what the given q0 and reference were read as (angles, or Pinocchio's configuration)
        **({"configuration_forms": forms} if forms and plant.model.nq != plant.n else {}),
        # what the user gave (--gain, a controller file) apart from what the law derived
        "gains_given": {k: v.tolist() if isinstance(v, np.ndarray) else v
                        for k, v in gains_given.items()},
        **({"gains_scaled": {"K0": {"K0_per_inertia": params["K0_per_inertia"],
                                    "K0": ctrl.params.get("K0"),
                                    "rule": "K0 = K0_per_inertia x 2/(m1+m2) D "
                                    "(the scenario's default; a given K0 is a torque gain)"}}}
           if "K0_per_inertia" in params and "K0" not in params else {}),
    }
    return Run(plant, nominal, ctrl, ref, q_init, np.zeros(plant.n),
               sc.duration if duration is None else float(duration), spec.dt, spec.substeps,
               tau_max, dist, b, meta, sensing, spec)


def _nominal(spec: RunSpec, plant: Robot, sc: Scenario, mass_scale: float | None,
             uncertainty: float | None, uncertainty_set: float | None,
             seed: int) -> tuple[pin.Model, dict[str, Any]]:
    """The nominal model the law knows, and how it was made (what the result records)."""
    if spec.nominal is not None:
        return spec.nominal, {"given": True}
    if uncertainty_set is not None:  # robust bounds: the URDF is the nominal model
        return plant.model, {"uncertainty_set": uncertainty_set}
    if uncertainty is not None:
        return (perturb_model(plant.model, uncertainty=uncertainty, seed=seed),
                {"uncertainty": uncertainty, "seed": seed})
    scale = sc.mass_scale if mass_scale is None else mass_scale
    return perturb_model(plant.model, mass_scale=scale), {"mass_scale": scale}


def arm_record(robot: Robot) -> dict[str, Any]:
    """How the arm was built, as a controller file keeps it (its ``arm``): the source, the
    movable joints, the locked joints and where the rotor inertia came from.

    Args:
        robot: the loaded arm.

    Returns:
        A JSON-ready dict.
    """
    return {"source": robot.source, "joints": list(robot.joint_names),
            "locked_joints": list(robot.locked_joints),
            "armature_source": robot.armature_source,
            **({"balance_inertia": True,
                "inertia_repairs": [r.to_dict() for r in robot.inertia_repairs]}
               if robot.balance_inertia else {})}


def check_arm(cf: Any, plant: Robot) -> None:
    """Refuse an arm built otherwise than the controller file's, naming the cause: other locked
    joints (``--lock``), other inertia repairs (``--balance-inertia``), other movable joints,
    or another rotor inertia (``--armature``).

    Args:
        cf: the :class:`~fixedtime_robot.controllers.controller_file.ControllerFile`.
        plant: the arm about to run.

    Raises:
        FingerprintMismatchError: the arm differs from the file's.
    """
    from ..controllers.controller_file import FingerprintMismatchError

    def said(locks: Any) -> str:
        return ", ".join(locks) if locks else "no joint"

    redo = "run `fixedtime-robot design` again for this arm"
    if cf.locked_joints is not None and set(plant.locked_joints) != set(cf.locked_joints):
        raise FingerprintMismatchError(
            f"this controller file was designed with {said(cf.locked_joints)} locked, this run "
            f"locks {said(plant.locked_joints)}: drop --lock (the file's locks are used) or "
            f"{redo}")
    links = [", ".join(x) or "none" for x in ([r["link"] for r in (cf.arm or {}).get(
        "inertia_repairs", [])], [r.link for r in plant.inertia_repairs])]
    if links[0] != links[1]:  # the flag on an arm it does not change changes nothing
        raise FingerprintMismatchError(
            f"this controller file was designed {'with' if cf.balance_inertia else 'without'} "
            f"--balance-inertia (repaired links: {links[0]}), this arm is loaded "
            f"{'with' if plant.balance_inertia else 'without'} it (repaired links: {links[1]}): "
            f"drop --balance-inertia (the file's choice is used) or {redo}")
    joints = (cf.arm or {}).get("joints")
    if len(cf.armature) != plant.n or (joints is not None and joints != plant.joint_names):
        designed = f"{len(cf.armature)} movable joints" + (f" ({', '.join(joints)})"
                                                           if joints else "")
        raise FingerprintMismatchError(
            f"this controller file was designed for {designed}, {plant.name} moves {plant.n} "
            f"here ({', '.join(plant.joint_names)}; locked: {said(plant.locked_joints)}): give "
            f"the design's --lock (a file that records its locks needs none) or {redo}")
    if not np.allclose(plant.armature, cf.armature, rtol=1e-12, atol=0.0):
        raise FingerprintMismatchError(
            f"this controller file was designed with rotor inertia {list(cf.armature)} kg m^2, "
            f"this arm has {plant.armature.tolist()} ({plant.armature_source}): drop "
            f"--armature (the file's is used) or {redo}")


def warn_payload_outside(payload: PayloadRange, sensing: Realism | None) -> None:
    """One line when the payload the run carries (the realism's) is not in the controller
    file's range: its bounds, and so its times, do not cover it.

    Args:
        payload: the controller file's range.
        sensing: the run's realism (None or ``"ideal"``: no payload).
    """
    if not isinstance(sensing, Realism):
        sensing = None
    mass = 0.0 if sensing is None else float(sensing.payload)
    frame = None if sensing is None or mass == 0.0 else sensing.payload_frame
    if payload.contains(mass) and (mass == 0.0 or frame == payload.frame):
        return
    where = "" if frame == payload.frame else \
        f" at {'the tool frame' if frame is None else repr(frame)}"
    warnings.warn(f"the run carries a payload of {mass:g} kg{where}, outside the "
                  f"{payload.describe()} the controller file was designed for: its bounds and "
                  "stated times do not cover it", stacklevel=3)


def _bounds(spec: RunSpec, bounds: Any, sc: Scenario, scenario: str, plant: Robot,
            nominal: pin.Model, laws: tuple[str, ...], d_M: float, seed: int,
            payload: PayloadRange | None = None) -> Bounds:
    """The bounds as given (an object, values, ``"paper"``, a JSON path) or estimated
    (``"auto"``, the default off the paper's runs and with a payload range) for ``laws``,
    over ``payload``."""
    if bounds is None:
        bounds = "paper" if sc.bounds is not None and spec.uncertainty_set is None \
            and payload is None else "auto"
    if isinstance(bounds, Bounds):
        return _check_bounds_payload(bounds, payload, "the bounds given")
    if isinstance(bounds, dict):
        return Bounds.from_values(**bounds)
    if bounds == "paper":
        if sc.bounds is None:
            raise InvalidArgumentError(
                f"scenario {scenario!r} has no paper bounds; use --bounds auto or a JSON file")
        if payload is not None:
            raise InvalidArgumentError(
                f"the paper's bounds hold for no payload, not {payload.describe()}; use "
                "--bounds auto (estimated over the range) or drop --payload")
        return sc.bounds
    if bounds == "auto" and spec.uncertainty_set is not None:
        return cached_estimate(plant, None, uncertainty=spec.uncertainty_set,
                               samples=spec.bound_samples, seed=seed, laws=laws,
                               **{"D": None, "disturbance_bound": d_M, "payload": payload,
                                  **(spec.bound_options or {})})
    if not isinstance(bounds, (str, os.PathLike)):
        raise InvalidBoundError(f"bounds must be None, 'paper', 'auto', a Bounds, a dict of "
                                f"values or a bounds JSON path, got {bounds!r}")
    if bounds == "auto":
        opts = {"D": sc.preconditioner if "fixed-tsmc" in laws else None,
                "disturbance_bound": d_M, "holdout": 0, "refine": 2, "payload": payload,
                **(spec.bound_options or {})}
        return cached_estimate(plant, nominal, samples=spec.bound_samples, seed=seed,
                               laws=laws, **opts)
    b = Bounds.load(Path(bounds))
    _check_bounds_nominal(b, nominal, str(bounds))
    return _check_bounds_payload(b, payload, str(bounds))


def _check_bounds_payload(bounds: Bounds, payload: PayloadRange | None,
                          source: str) -> Bounds:
    """Estimated bounds must hold over the run's payload range: their own range must hold it
    (values given, ``"given"``, are the user's word)."""
    if payload is None or bounds.mode == "given":
        return bounds
    have = bounds.payload
    if have is None or have.frame != payload.frame or not (
            have.contains(payload.low) and have.contains(payload.high)):
        said = "no payload" if have is None else have.describe()
        raise InvalidBoundError(
            f"{source} hold for {said}, not every payload of {payload.describe()}; estimate "
            "them with the same --payload (or drop --bounds)")
    return bounds


def _check_bounds_nominal(bounds: Bounds, nominal: pin.Model, source: str) -> None:
    """Estimated bounds must record their nominal model's fingerprint, and it must match this
    run's (bounds whose mode is ``"given"`` are values, for no model in particular)."""
    recorded = bounds.nominal_sha256
    if recorded is None and bounds.mode == "given":
        return
    if recorded is None:
        raise InvalidBoundError(
            f"{source} holds {bounds.mode} bounds but no nominal_sha256 (the fingerprint of "
            "the nominal model they were estimated for), so they cannot be checked against "
            "this run; estimate them again with `fixedtime-robot bounds --json`, or give "
            'values as "mode": "given"')
    from ..controllers.controller_file import model_fingerprint

    if model_fingerprint(nominal) != recorded:
        raise InvalidBoundError(
            f"{source} was estimated for another nominal model (fingerprint "
            f"{recorded[:12]}...); estimate it with the same --mass-scale, --armature and "
            "--lock as this run, or drop --bounds")


def _custom_description(sc: Scenario, ref: Trajectory | None, dist: Disturbance | None) -> str:
    """What a run with a user's reference or disturbance actually used, in one line."""
    ref_text = "the scenario's" if ref is None else (
        ref.describe() if hasattr(ref, "describe") else str(ref.to_dict().get("type")))
    dist_text = "none" if dist is None else \
        f"{dist.to_dict()['type']} (||d|| <= {dist.bound:.3g} N m)"
    return f"{sc.name}'s gains and bounds; reference: {ref_text}; disturbance: {dist_text}"
