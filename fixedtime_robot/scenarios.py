"""Named runs: robot + nominal model + reference + initial state + controller + gains + bounds.

The paper's runs (SPEC's table) are ``paper-A`` ... ``paper-E`` and ``paper-X`` on
``su2020_2dof``; ``generic`` fits any arm (a smooth reference inside the joint limits, an initial
offset, a 20% lighter nominal model, bounds estimated by sampling, the diagonal preconditioner and
the sampling-aware boundary layer).

>>> run = build_run("su2020_2dof", "paper-A")          # doctest: +SKIP
>>> result = run.simulate()                             # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from .bounds import PASSIVITY_LAWS, Bounds, estimate_bounds, with_passivity
from .controllers import CONTROLLERS, Controller, make_controller_from_bounds
from .disturbances import Disturbance, PaperD1, parse_disturbance
from .dynamics import Dynamics
from .exceptions import InvalidArgumentError, InvalidBoundError, UnknownNameError
from .realism import Realism, resolve_realism, sensing_layer
from .results import SimulationResult
from .robots import Robot, load_robot, robot_from_model
from .simulator import simulate
from .trajectories import (
    ExperimentX,
    PaperSine72,
    PaperStep65,
    Sinusoid,
    Trajectory,
    Waypoints,
)
from .uncertainty import perturb_model

__all__ = ["Scenario", "Run", "SCENARIOS", "build_run", "default_scenario", "default_controllers",
           "PAPER_ROBOT", "PAPER_BOUNDS"]

PAPER_ROBOT = "su2020_2dof"

_FIXED_SIM = dict(delta=0.01, alpha=0.5, beta=1.2, r=1.2, k=1.0, K0=2.0, K1=2.0, K2=2.0)
# The paper's law on other arms: K0 in acceleration units, K0 = 2 M0 (FixedTSMC.from_bounds).
_FIXED_ARMS = {**{k: v for k, v in _FIXED_SIM.items() if k != "K0"}, "K0_per_inertia": 2.0,
               "K1": 8.0, "K2": 8.0}
_TSMC = dict(m=5, n=3, k1=4.0)
_FTSMC = dict(k1=1.0, k2=2.0, Gamma1=2.0, Gamma2=5.0 / 3.0)
#: the paper's rounded bounds (SPEC): m1 = 0.09, m2 = 0.2 (c = 0.3793), b0 = 12, b1 = 2.2, b2 = 2.8
PAPER_BOUNDS = Bounds.from_values(m1=0.09, m2=0.2, b0=12.0, b1=2.2, b2=2.8, robot=PAPER_ROBOT)
_CT = dict(Kp=100.0, Kd=20.0)
# The passivity form beside the paper's runs (for `compare`; the paper's law stays the default),
# on the paper's surface (K1 = K2 = 2, delta = 0.01): discontinuous in run A, the
# sampling-aware layer in the continuous runs.
_PASSIVITY_A: dict[str, Any] = dict(K1=2.0, K2=2.0, delta=0.01)
_PASSIVITY_C: dict[str, Any] = {**_PASSIVITY_A, "phi": "auto"}


@dataclass(frozen=True)
class Scenario:
    """A named run.

    Attributes:
        name: e.g. ``"paper-A"``.
        description: one line.
        reference: the trajectory, or a factory ``robot -> Trajectory`` for any arm.
        q0: initial positions, or None for the reference's start plus ``offset``.
        duration: final time [s].
        controllers: default gains per controller name; the first is the default law. Each
            law builds itself from these and the bounds (``Controller.from_bounds``).
        bounds: the paper's bound values (a :class:`Bounds` of mode ``"given"``), or None to
            estimate.
        disturbance: d(t), or None.
        gravity: False lays the arm in a horizontal plane (run X).
        tau_max: torque limits [N m] replacing the URDF's, or None.
        robot: the robot the scenario is written for (None = any).
        offset: initial offset [rad] from the reference for ``q0 = None``.
        mass_scale: nominal masses and inertias = true times this factor.
        preconditioner: ``"auto"`` (diagonal D) or None (the paper's scalar M0), for the
            paper's law's estimated bounds.
    """

    name: str
    description: str
    reference: Trajectory | Callable[[Robot], Trajectory]
    q0: tuple[float, ...] | None
    duration: float
    controllers: dict[str, dict[str, Any]]
    bounds: Bounds | None = None
    disturbance: Disturbance | None = None
    gravity: bool = True
    tau_max: tuple[float, ...] | None = None
    robot: str | None = PAPER_ROBOT
    offset: float = 0.1
    mass_scale: float = 0.8
    preconditioner: str | None = None

    def trajectory(self, robot: Robot) -> Trajectory:
        """The reference for ``robot``."""
        return self.reference if isinstance(self.reference, Trajectory) else self.reference(robot)


def _generic_reference(robot: Robot) -> Trajectory:
    lo, hi = robot.position_limits
    return Sinusoid.inside_limits(lo, hi, fraction=0.3, max_amplitude=0.4, period=4.0)


def _paper(name: str, description: str, reference: Trajectory, q0: tuple[float, ...],
           controllers: dict[str, dict[str, Any]], duration: float = 5.0, **kw: Any) -> Scenario:
    return Scenario(name, description, reference, q0, duration, controllers,
                    bounds=kw.pop("bounds", PAPER_BOUNDS), **kw)


_C = 0.005  # the paper's boundary layer phi
SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        _paper("paper-A", "run A (figs 2-4): reference (65), discontinuous laws (24)",
               PaperStep65(), (1.0, 1.5),
               {"fixed-tsmc": _FIXED_SIM, "tsmc": _TSMC, "ftsmc": _FTSMC,
                "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_A}),
        _paper("paper-B", "run B (figs 5-6): reference (65), continuous Fixed TSMC (60)",
               PaperStep65(), (1.0, 1.5),
               {"fixed-tsmc": {**_FIXED_SIM, "phi": _C}, "tsmc": {**_TSMC, "phi": _C},
                "ftsmc": {**_FTSMC, "phi": _C}, "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_C}),
        _paper("paper-C", "run C (figs 7-8): reference (65) from [3, 2.5] with d1, continuous",
               PaperStep65(), (3.0, 2.5),
               {"fixed-tsmc": {**_FIXED_SIM, "phi": _C}, "ftsmc": {**_FTSMC, "phi": _C},
                "tsmc": {**_TSMC, "phi": _C}, "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_C},
               disturbance=PaperD1()),
        _paper("paper-D", "run D (figs 9-10): as C with K0 = diag(5, 4)",
               PaperStep65(), (3.0, 2.5),
               {"fixed-tsmc": {**_FIXED_SIM, "K0": [5.0, 4.0], "phi": _C},
                "ftsmc": {**_FTSMC, "phi": _C}, "tsmc": {**_TSMC, "phi": _C},
                "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_C},
               disturbance=PaperD1()),
        _paper("paper-E", "run E (figs 11-13): reference (72) with d1, continuous",
               PaperSine72(), (1.0, 1.5),
               {"fixed-tsmc": {**_FIXED_SIM, "phi": _C}, "ftsmc": {**_FTSMC, "phi": _C},
                "tsmc": {**_TSMC, "phi": _C}, "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_C},
               disturbance=PaperD1(), duration=10.0),
        _paper("paper-X", "experiment (figs 17-20) replayed: horizontal plane, tau_max = 30 N m",
               ExperimentX(), (0.0, 0.0),
               {"fixed-tsmc": dict(delta=0.01, alpha=0.5, beta=1.2, r=1.5, k=1.0,
                                   K0=[4.0, 3.0], K1=2.0, K2=2.0, phi=_C),
                "tsmc": {**_TSMC, "phi": _C}, "ftsmc": {**_FTSMC, "k2": 3.0, "phi": _C},
                "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_C},
               duration=10.0, gravity=False, tau_max=(30.0, 30.0),
               bounds=Bounds.from_values(m1=0.09, m2=0.2, c=0.5, b0=15.0, b1=3.0, b2=4.0,
                                         robot=PAPER_ROBOT)),
        Scenario("generic", "any arm: sinusoids inside the joint limits, 0.1 rad initial offset",
                 _generic_reference, None, 5.0,
                 {"fixed-tsmc-passivity": {"phi": "auto"},
                  "fixed-tsmc": {**_FIXED_ARMS, "phi": "auto"},
                  "tsmc": {**_TSMC, "tuning": "arm"}, "ftsmc": {**_FTSMC, "tuning": "arm"},
                  "computed-torque": {}},
                 robot=None, preconditioner="auto"),
    )
}


def default_scenario(robot: str) -> str:
    """``paper-A`` on the paper's arm, ``generic`` on any other."""
    return "paper-A" if robot == PAPER_ROBOT else "generic"


def default_controllers(robot: str, *, campaign: bool = False) -> tuple[str, ...]:
    """The laws ``compare`` (or ``campaign``) runs by default, the default law first.

    The paper's arm keeps the paper's law first; every other arm leads with the passivity form
    (``docs/passivity_form.md``). ``compare`` shows both laws beside the baselines everywhere;
    a campaign runs the default law and the baselines.

    Args:
        robot: robot name (or URDF stem).
        campaign: the campaign's list rather than the comparison's.

    Returns:
        Registry names.
    """
    first, second = (("fixed-tsmc", "fixed-tsmc-passivity") if robot == PAPER_ROBOT
                     else ("fixed-tsmc-passivity", "fixed-tsmc"))
    return (first, "tsmc", "ftsmc") if campaign else (first, second, "tsmc", "ftsmc")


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

    def simulate(self, **kw: Any) -> SimulationResult:
        """Run it (keywords override :func:`~fixedtime_robot.simulator.simulate`'s)."""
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


def build_run(
    robot: str | os.PathLike[str] | Robot,
    scenario: str | None = None,
    controller: str | None = None,
    *,
    gains: dict[str, Any] | None = None,
    bounds: str | Bounds | dict[str, float] | os.PathLike[str] | None = None,
    dt: float = 1e-3,
    substeps: int = 1,
    duration: float | None = None,
    mass_scale: float | None = None,
    uncertainty: float | None = None,
    seed: int = 0,
    armature: float | list[float] | None = None,
    lock_joints: list[str] | None = None,
    bound_samples: int = 4096,
    q0: ArrayLike | None = None,
    nominal: pin.Model | None = None,
    bound_laws: Sequence[str] | None = None,
    realism: Realism | str | os.PathLike[str] | None = None,
    reference: Trajectory | str | os.PathLike[str] | None = None,
    disturbance: Disturbance | str | None = None,
    controller_file: Any = None,
    bound_options: dict[str, Any] | None = None,
) -> Run:
    """Assemble a run from names and overrides.

    Args:
        robot: bundled name, URDF path, or a loaded :class:`Robot`.
        scenario: scenario name; default :func:`default_scenario`.
        controller: controller name; default the scenario's first.
        gains: gain overrides for the controller.
        bounds: ``None`` (the paper's values on paper runs, estimated elsewhere), ``"paper"``,
            ``"auto"`` (estimate now), a :class:`Bounds`, a dict of values (``m1, m2, b0, b1,
            b2`` and optionally ``c``, see :meth:`Bounds.from_values`), or a bounds JSON path.
            A law that needs quantities the bounds lack (the passivity form's) gets them
            estimated and added.
        dt: control period [s].
        substeps: RK4 steps per period.
        duration: final time [s]; default the scenario's.
        mass_scale: nominal mass factor; default the scenario's (0.8).
        uncertainty: instead of ``mass_scale``, nominal factors uniform in ``[1-a, 1+a]``.
        seed: seed for ``uncertainty`` and the bound sampling.
        armature: rotor inertia [kg m^2] per joint (scalar or list), replacing the URDF's.
        lock_joints: joints to lock (default: the bundled robot's).
        bound_samples: samples for bound estimation.
        q0: initial positions, replacing the scenario's.
        nominal: the nominal model the controller knows, replacing ``mass_scale`` and
            ``uncertainty`` (e.g. the URDF itself, with the true plant drawn from a set).
        bound_laws: the laws estimated bounds are for (default: this controller); give every
            law of a comparison so that one set of bounds serves them all.
        realism: ``None``/``"ideal"``, ``"lab"``, ``"industrial"``, a JSON/TOML path or a
            :class:`~fixedtime_robot.realism.Realism` (see :mod:`~fixedtime_robot.realism`);
            a Fixed TSMC with ``phi="auto"`` then fits its layer to the sensing noise and delay
            (:func:`~fixedtime_robot.realism.sensing_layer`).
        reference: a trajectory replacing the scenario's, or the path of a CSV of times and
            joint positions (:meth:`~fixedtime_robot.trajectories.Waypoints.from_csv`). Columns
            named after the robot's joints are matched by name. It must stay inside the joint
            limits. The run starts at its start plus the scenario's offset and lasts to its
            last waypoint unless ``duration`` or ``q0`` say otherwise.
        disturbance: :math:`d(t)` replacing the scenario's: a
            :class:`~fixedtime_robot.disturbances.Disturbance` or its command-line form
            (:func:`~fixedtime_robot.disturbances.parse_disturbance`: ``none``, ``paper``,
            ``constant:V``, ``sine:A,W``, a CSV path). Its bound enters the estimated bounds.
        controller_file: a controller file (path or
            :class:`~fixedtime_robot.controller_file.ControllerFile`, written by ``design``).
            It fixes the nominal model (its ``mass_scale`` or ``uncertainty`` and seed), the
            bounds, the scenario and the law with its gains (``controller``, ``scenario``,
            ``bounds`` and ``gains`` given here still override). The URDF's and the rebuilt
            nominal model's fingerprints must match the file's.
        bound_options: keywords for :func:`~fixedtime_robot.bounds.estimate_bounds` when the
            bounds are estimated here (``margin``, ``holdout``, ``D``, ``refine``,
            ``disturbance_bound``); the defaults are those of every command, so that
            ``bounds ROBOT`` reports the T of ``simulate ROBOT --bounds auto``.

    Returns:
        The :class:`Run`.

    Raises:
        UnknownNameError: unknown scenario or controller.
        InvalidArgumentError: a paper scenario on another robot, or bad values.
        InvalidBoundError: a bounds dict or JSON without m1, m2, b0, b1, b2, or not numbers.
        FingerprintMismatchError: a controller file made for another arm or nominal model.
        FixedTimeRobotError: anything the loaders and constructors reject.
    """
    cf = None
    if controller_file is not None:
        cf, scenario, controller, gains, bounds, mass_scale, uncertainty, seed = \
            _from_controller_file(controller_file, scenario, controller, gains, bounds,
                                  mass_scale, uncertainty, nominal, seed)
    if not isinstance(robot, Robot) and (isinstance(robot, pin.Model) or isinstance(
            getattr(robot, "model", None), pin.Model)):
        robot = robot_from_model(robot, lock_joints=lock_joints, armature=armature)
    bounds = _checked_bounds(bounds)
    name = robot.name if isinstance(robot, Robot) else str(robot)
    if scenario is None:
        scenario = default_scenario(name)
    if scenario not in SCENARIOS:
        raise UnknownNameError(
            f"unknown scenario {scenario!r}; choose one of {', '.join(SCENARIOS)}")
    sc = SCENARIOS[scenario]
    plant = robot if isinstance(robot, Robot) else load_robot(
        robot, lock_joints=lock_joints, armature=armature)
    if cf is not None:
        cf.check_urdf(plant.urdf_path)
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

    if nominal is not None:
        nominal_desc: dict[str, Any] = {"given": True}
    elif uncertainty is not None:
        nominal = perturb_model(plant.model, uncertainty=uncertainty, seed=seed)
        nominal_desc = {"uncertainty": uncertainty, "seed": seed}
    else:
        scale = sc.mass_scale if mass_scale is None else mass_scale
        nominal = perturb_model(plant.model, mass_scale=scale)
        nominal_desc = {"mass_scale": scale}
    if cf is not None:
        cf.check(plant.urdf_path, nominal)
        nominal_desc = {**nominal_desc, "controller_file": cf.nominal_sha256}
    dist = sc.disturbance if disturbance is None else (
        disturbance if isinstance(disturbance, Disturbance)
        else parse_disturbance(str(disturbance), plant.n))
    d_M = dist.bound if dist is not None else 0.0
    user_ref = None  # checked before any bound is estimated
    if reference is not None:
        user_ref = _user_reference(reference, plant)
        if duration is None and hasattr(user_ref, "t_end"):
            duration = float(user_ref.t_end)
        _check_inside_limits(user_ref, plant, sc.duration if duration is None else duration)

    laws = tuple(bound_laws or (controller,))
    if bounds is None:
        bounds = "paper" if sc.bounds is not None else "auto"
    if isinstance(bounds, Bounds):
        b = bounds
    elif isinstance(bounds, dict):
        b = Bounds.from_values(**bounds)
    elif bounds == "paper":
        if sc.bounds is None:
            raise InvalidArgumentError(
                f"scenario {scenario!r} has no paper bounds; use --bounds auto or a JSON file")
        b = sc.bounds
    elif bounds == "auto":
        opts = {"D": sc.preconditioner if "fixed-tsmc" in laws else None,
                "disturbance_bound": d_M, "holdout": 0, "refine": 2, **(bound_options or {})}
        b = estimate_bounds(plant, nominal, samples=bound_samples, seed=seed, laws=laws, **opts)
    else:
        b = Bounds.load(Path(bounds))
        _check_bounds_nominal(b, nominal, str(bounds))
    arm_tuned = {**sc.controllers.get(controller, {}), **(gains or {})}.get("tuning") == "arm"
    if (PASSIVITY_LAWS.intersection(laws) or arm_tuned) and b.passivity is None:
        b = with_passivity(b, plant, nominal if b.mode != "uncertainty-set" else None,
                           uncertainty=b.uncertainty, disturbance_bound=d_M,
                           samples=bound_samples, seed=seed, holdout_samples=0, refine=2)

    params: dict[str, Any] = dict(sc.controllers.get(controller, {}))
    params.update(gains or {})
    gains_given = dict(gains or {})
    ctrl = make_controller_from_bounds(controller, Dynamics(nominal), b, dt=dt, **params)
    sensing = resolve_realism(realism)
    layer = sensing_layer(ctrl, sensing)  # realism: phi="auto" knows the noise and the delay

    ref = sc.trajectory(plant) if user_ref is None else user_ref
    if ref.n != plant.n:
        locked = f" after locking {', '.join(plant.locked_joints)}" if plant.locked_joints else ""
        raise InvalidArgumentError(
            f"scenario {scenario!r} has a {ref.n}-joint reference, {plant.name} has {plant.n} "
            f"movable joints{locked}; use --scenario generic")
    if q0 is not None:
        q_init = np.asarray(q0, dtype=float).reshape(-1)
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
        "scenario_description": sc.description if reference is None and disturbance is None
        else _custom_description(sc, user_ref, dist),
        "nominal": nominal_desc,
        "bounds": b.to_dict(),
        "gravity": plant.gravity.tolist(),
        "disturbance_bound": d_M,
        **({"realism_layer": layer} if layer else {}),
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
               sc.duration if duration is None else float(duration), dt, substeps, tau_max,
               dist, b, meta, sensing)


def _check_bounds_nominal(bounds: Bounds, nominal: pin.Model, source: str) -> None:
    """Bounds that record their nominal model's fingerprint must match this run's."""
    recorded = bounds.nominal_sha256
    if recorded is None:
        return
    from .controller_file import model_fingerprint

    if model_fingerprint(nominal) != recorded:
        raise InvalidBoundError(
            f"{source} was estimated for another nominal model (fingerprint "
            f"{recorded[:12]}...); estimate it with the same --mass-scale, --armature and "
            "--lock as this run, or drop --bounds")


def _from_controller_file(path: Any, scenario: str | None, controller: str | None,
                          gains: dict[str, Any] | None, bounds: Any, mass_scale: float | None,
                          uncertainty: float | None, nominal: Any, seed: int) -> tuple[Any, ...]:
    """build_run's arguments as a controller file fixes them (explicit ones still override)."""
    from .controller_file import ControllerFile

    cf = ControllerFile.load(path)
    if mass_scale is not None or uncertainty is not None or nominal is not None:
        raise InvalidArgumentError(
            "the controller file fixes the nominal model "
            f"({cf.nominal}); drop --mass-scale / --mass-uncertainty")
    controller = controller or cf.law
    if controller == cf.law:
        gains = {**cf.gains, **(gains or {})}
    return (cf, scenario or cf.scenario, controller, gains,
            cf.bounds_object() if bounds is None else bounds, cf.nominal.get("mass_scale"),
            cf.nominal.get("uncertainty"), int(cf.nominal.get("seed", seed)))


def _user_reference(reference: Trajectory | str | os.PathLike[str], plant: Robot) -> Trajectory:
    """A given trajectory, or waypoints read from a CSV, with columns in the robot's order."""
    ref = reference if isinstance(reference, Trajectory) else Waypoints.from_csv(reference)
    names = getattr(ref, "names", None)
    if isinstance(ref, Waypoints) and names and names != plant.joint_names \
            and sorted(names) == sorted(plant.joint_names):
        ref = ref.reordered(plant.joint_names)
    if ref.n != plant.n:
        raise InvalidArgumentError(
            f"the reference has {ref.n} joint columns, {plant.name} has {plant.n} movable "
            f"joints ({', '.join(plant.joint_names)})")
    return ref


def _check_inside_limits(ref: Trajectory, plant: Robot, duration: float) -> None:
    """Refuse a reference that leaves the URDF's joint position limits."""
    m = plant.model
    bounded = np.zeros(plant.n, bool)
    for j in range(1, m.njoints):
        jm = m.joints[j]
        if jm.nq == jm.nv:
            lo_j, hi_j = m.lowerPositionLimit[jm.idx_q], m.upperPositionLimit[jm.idx_q]
            bounded[jm.idx_v] = bool(np.isfinite(lo_j) and np.isfinite(hi_j) and hi_j > lo_j)
    lo, hi = plant.position_limits
    t = np.linspace(0.0, duration, 2001)
    q = ref(t).q
    bad = bounded & ((q < lo - 1e-9) | (q > hi + 1e-9)).any(axis=0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        k = int(np.argmax(np.maximum(lo[i] - q[:, i], q[:, i] - hi[i])))
        raise InvalidArgumentError(
            f"the reference leaves the joint limits: {plant.joint_names[i]} reaches "
            f"{q[k, i]:.4g} at t = {t[k]:.3g} s, outside [{lo[i]:.4g}, {hi[i]:.4g}]; move "
            "the waypoints inside the limits or space them further apart")


def _custom_description(sc: Scenario, ref: Trajectory | None, dist: Disturbance | None) -> str:
    """What a run with a user's reference or disturbance actually used, in one line."""
    ref_text = "the scenario's" if ref is None else (
        ref.describe() if hasattr(ref, "describe") else str(ref.to_dict().get("type")))
    dist_text = "none" if dist is None else \
        f"{dist.to_dict()['type']} (||d|| <= {dist.bound:.3g} N m)"
    return f"{sc.name}'s gains and bounds; reference: {ref_text}; disturbance: {dist_text}"
