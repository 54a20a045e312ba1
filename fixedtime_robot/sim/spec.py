"""One description of a run: the arm, the nominal model the law knows, the scenario, the law and
its gains (or a controller file), the bounds, the control period and the realism.

:func:`~fixedtime_robot.sim.build.build_run`, :func:`~fixedtime_robot.design.target.design`,
:func:`~fixedtime_robot.analysis.comparison.compare`,
:func:`~fixedtime_robot.analysis.campaign.run_campaign` and every command of the command line
take a :class:`RunSpec` (the command line fills it from one shared group of options,
:mod:`fixedtime_robot.cli.common`), so an option means the same thing everywhere.

>>> spec = RunSpec("panda", mass_scale=0.9, dt=1e-3)         # doctest: +SKIP
>>> run = build_run(spec)                                      # doctest: +SKIP
>>> run = build_run(spec.replace(law="tsmc"))                  # doctest: +SKIP
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pinocchio as pin

from ..controllers.controller_file import GAINS_SCHEMA, ControllerFile
from ..exceptions import InvalidArgumentError
from ..files.inputs import check_document, integer, nullable, number, one_of
from ..model.payload import PAYLOAD_SCHEMA, PayloadRange
from ..model.robots import Robot, load_robot, robot_from_model
from .scenarios import default_controllers, default_scenario
from .simulator import MAX_SUBSTEPS

__all__ = ["RunSpec", "robot_name", "law_list", "MAX_SUBSTEPS", "DEFAULT_DT", "RUN_SPEC_SCHEMA"]

#: the control period [s] when neither the spec nor a controller file gives one
DEFAULT_DT = 1e-3
_FRACTION = nullable(number("in [0, 1)", minimum=0, exclusiveMaximum=1))
_NAME = nullable({"type": "string", "minLength": 1, "description": "a name"})
#: The JSON Schema of a spec's plain fields: their types and ranges, checked on construction.
RUN_SPEC_SCHEMA = {
    "type": "object", "properties": {
        "seed": integer("an integer >= 0", minimum=0),
        "bound_samples": integer("an integer >= 1", minimum=1),
        "dt": number("a control period > 0 [s]", exclusiveMinimum=0),
        "substeps": integer(f"an integer in [1, {MAX_SUBSTEPS}]", minimum=1,
                            maximum=MAX_SUBSTEPS),
        "duration": nullable(number("a duration > 0 [s]", exclusiveMinimum=0)),
        "mass_scale": nullable(number("a factor > 0", exclusiveMinimum=0)),
        "uncertainty": _FRACTION, "uncertainty_set": _FRACTION,
        "balance_inertia": nullable({"type": "boolean", "description": "true or false"}),
        "lock_joints": nullable({"type": "array", "uniqueItems": True,
                                 "items": {"type": "string", "description": "a joint name"},
                                 "description": "joint names, each once"}),
        "package_dirs": {"type": "array", "description": "directories",
                         "items": {"type": "string", "description": "a directory"}},
        "law": _NAME, "scenario": _NAME,
        "gains": nullable(GAINS_SCHEMA),
        "q0": nullable({"type": "array", "items": number("a finite number [rad]"),
                        "description": "initial positions [rad], one finite number per joint"}),
        "armature": nullable(one_of(
            "a rotor inertia >= 0 [kg m^2], or a list of them, one per joint",
            number("a number >= 0 [kg m^2]", minimum=0),
            {"type": "array", "items": number("a number >= 0 [kg m^2]", minimum=0)})),
        "payload": nullable(PAYLOAD_SCHEMA),
    },
}


def robot_name(robot: Any) -> str:
    """The name a robot goes by: a loaded robot's name, else a URDF path's stem, else the name
    itself (what :func:`~fixedtime_robot.sim.scenarios.default_scenario` keys on)."""
    name = getattr(robot, "name", None)
    if isinstance(name, str):
        return name
    text = os.fspath(robot) if isinstance(robot, (str, os.PathLike)) else str(robot)
    return Path(text).stem if text.endswith(".urdf") else text


@dataclass(frozen=True)
class RunSpec:
    """What builds a run. Every field but ``robot`` has a default: the scenario's, or the arm's.

    Attributes:
        robot: bundled name, URDF path, or a loaded :class:`~fixedtime_robot.model.robots.Robot`
            (or a Pinocchio model).
        armature: rotor inertia [kg m^2] per joint (one value or one per joint), replacing the
            URDF's.
        lock_joints: joints to lock (default: the bundled robot's).
        package_dirs: directories for ``package://`` mesh URIs.
        balance_inertia: repair the inertias no rigid body has, by the nearest physical ones
            (default: the controller file's choice, else no).
        mass_scale: the URDF is the true plant; nominal masses and inertias = this factor times
            its (default: the scenario's, 0.8).
        uncertainty: the URDF is the true plant; the nominal factors are drawn uniform in
            ``[1-a, 1+a]`` (with ``seed``).
        uncertainty_set: robust bounds: the URDF is the nominal model, and the bounds hold for
            every true plant whose masses are within ``[1-a, 1+a]`` of it.
        nominal: the nominal model the law knows, given (replaces the three above).
        seed: seed of every random draw of the run: the nominal masses (``uncertainty``) and
            the bound samples (a campaign also seeds its initial conditions with it).
        scenario: scenario name (default: ``paper-A`` on the paper's arm, ``generic`` elsewhere).
        reference: a trajectory, a CSV of joint waypoints or of poses (told apart by the
            header), or :class:`~fixedtime_robot.model.taskspace.TaskWaypoints`, replacing the
            scenario's; poses become a joint reference by IK
            (:func:`~fixedtime_robot.model.ik.joint_reference`, preferred posture ``q0``).
        frame: the frame a pose reference gives the poses of (default: the tool frame).
        retime: stretch the times of a pose reference that is faster than the URDF's velocity
            limits allow (with a warning) instead of refusing it.
        disturbance: :math:`d(t)` replacing the scenario's (an object or its command-line form).
        q0: initial positions ``(n,)`` [rad], replacing the scenario's.
        duration: final time [s] (default: the scenario's, or the reference's end).
        law: registry name (default: the controller file's, else the scenario's first).
        gains: the law's gains, overriding the scenario's (and the file's).
        controller_file: a controller file written by ``design`` (path or
            :class:`~fixedtime_robot.controllers.controller_file.ControllerFile`); read once,
            here. It fixes the nominal model, the bounds, the scenario and the law.
        bounds: ``None`` (the scenario's choice), ``"paper"``, ``"auto"``, a
            :class:`~fixedtime_robot.bounds.Bounds`, a dict of values or a bounds JSON path.
        bound_samples: samples for bound estimation.
        bound_laws: the laws estimated bounds are for (default: this law).
        bound_options: keywords for :func:`~fixedtime_robot.bounds.estimate_bounds`
            (``margin``, ``holdout``, ``D``, ``refine``, ``disturbance_bound``).
        payload: a payload range the estimated bounds hold over (a point mass anywhere in
            ``[low, high]`` kg at a frame, default the tool frame): a
            :class:`~fixedtime_robot.model.payload.PayloadRange`, its dict, or its text
            (``"MAX"``, ``"MIN:MAX"``). Beside a controller file: the file's (another is
            refused). The payload a run carries is the realism's ``payload``.
        dt: control period [s] (default: the controller file's, else 1e-3; beside a controller
            file it must be the file's).
        substeps: RK4 steps per period, at most :data:`MAX_SUBSTEPS`.
        realism: ``None``/``"ideal"``, ``"lab"``, ``"industrial"``, a JSON/TOML path or a
            :class:`~fixedtime_robot.sim.realism.Realism`.

    Raises:
        InvalidArgumentError: values of the wrong type or out of range
            (:data:`RUN_SPEC_SCHEMA`), a nominal model given twice, or a ``dt`` other than the
            controller file's.
        FixedTimeRobotError: an unreadable controller file.
    """

    robot: Any
    # the arm
    armature: float | Sequence[float] | None = None
    lock_joints: Sequence[str] | None = None
    package_dirs: Sequence[str] = ()
    balance_inertia: bool | None = None
    # the nominal model the law knows
    mass_scale: float | None = None
    uncertainty: float | None = None
    uncertainty_set: float | None = None
    nominal: Any = None
    seed: int = 0
    # the scenario
    scenario: str | None = None
    reference: Any = None
    frame: str | None = None
    retime: bool = False
    disturbance: Any = None
    q0: Any = None
    duration: float | None = None
    # the law
    law: str | None = None
    gains: Mapping[str, Any] | None = None
    controller_file: Any = None
    # the bounds
    bounds: Any = None
    bound_samples: int = 4096
    bound_laws: Sequence[str] | None = None
    bound_options: Mapping[str, Any] | None = None
    payload: PayloadRange | None = None
    # the loop
    dt: float | None = None
    substeps: int = 1
    realism: Any = None

    def __post_init__(self) -> None:
        if self.controller_file is not None and not isinstance(self.controller_file,
                                                               ControllerFile):
            object.__setattr__(self, "controller_file", ControllerFile.load(self.controller_file))
        cf = self.controller_file
        if cf is not None and (self.mass_scale is not None or self.uncertainty is not None
                               or self.nominal is not None):
            raise InvalidArgumentError(
                "the controller file fixes the nominal model "
                f"({cf.nominal}); drop --mass-scale / --mass-uncertainty")
        if self.uncertainty_set is not None and (self.mass_scale is not None
                                                 or self.uncertainty is not None
                                                 or self.nominal is not None or cf is not None):
            raise InvalidArgumentError(
                "--uncertainty-set makes the URDF the nominal model; drop --mass-scale, "
                "--mass-uncertainty and --controller-file")
        if isinstance(self.package_dirs, (str, os.PathLike)):
            object.__setattr__(self, "package_dirs", (os.fspath(self.package_dirs),))
        if isinstance(self.lock_joints, str):
            object.__setattr__(self, "lock_joints", (self.lock_joints,))
        if isinstance(self.package_dirs, (list, tuple)):
            object.__setattr__(self, "package_dirs", tuple(
                os.fspath(d) if isinstance(d, (str, os.PathLike)) else d
                for d in self.package_dirs))
        object.__setattr__(self, "dt", _period(self.dt, cf))
        object.__setattr__(self, "payload", _payload(self.payload, cf))
        doc = {k: getattr(self, k) for k in RUN_SPEC_SCHEMA["properties"]}
        doc["payload"] = None if self.payload is None else self.payload.to_dict()
        check_document(doc, RUN_SPEC_SCHEMA, "RunSpec")

    @property
    def robot_name(self) -> str:
        """The arm's name (:func:`robot_name`)."""
        return robot_name(self.robot)

    @property
    def scenario_name(self) -> str:
        """The scenario the run uses: the given one, the controller file's, or the arm's
        default."""
        cf = self.controller_file
        return self.scenario or (cf.scenario if cf is not None else None) \
            or default_scenario(self.robot_name)

    @property
    def law_name(self) -> str:
        """The law the run uses: the given one, the controller file's, or the arm's default."""
        cf = self.controller_file
        return self.law or (cf.law if cf is not None else None) \
            or default_controllers(self.robot_name)[0]

    def load_robot(self) -> Robot:
        """The arm as a loaded :class:`~fixedtime_robot.model.robots.Robot` (itself when the
        spec holds one), with the spec's rotor inertia, locked joints, package directories and
        inertia repair; those not given are the controller file's, the arm as it was designed
        (its ``arm.locked_joints``, the ``armature`` it was given, its ``package_dirs``, its
        ``arm.balance_inertia``).

        Raises:
            FixedTimeRobotError: what :func:`~fixedtime_robot.model.robots.load_robot` rejects.
        """
        if isinstance(self.robot, Robot):
            return self.robot
        cf = self.controller_file
        lock, armature, balance = self.lock_joints, self.armature, self.balance_inertia
        if cf is not None:
            lock = cf.locked_joints if lock is None else lock
            armature = cf.armature_given if armature is None else armature
            balance = cf.balance_inertia if balance is None else balance
        if isinstance(self.robot, pin.Model) or isinstance(getattr(self.robot, "model", None),
                                                            pin.Model):
            return robot_from_model(self.robot, lock_joints=lock, armature=armature)
        dirs = self.package_dirs or tuple(cf.package_dirs if cf is not None else ())
        return load_robot(self.robot, package_dirs=dirs, lock_joints=lock, armature=armature,
                          balance_inertia=bool(balance))

    def replace(self, **changes: Any) -> RunSpec:
        """A copy with ``changes`` (field names of :class:`RunSpec`).

        Raises:
            InvalidArgumentError: an unknown field.
        """
        check_fields(changes, "RunSpec.replace")
        return dataclasses.replace(self, **changes)

    @classmethod
    def of(cls, robot: Any, what: str = "build_run", **fields: Any) -> RunSpec:
        """``robot`` if it is a spec already (with ``fields`` replaced), else a new spec.

        Args:
            robot: a :class:`RunSpec`, or what its ``robot`` field takes.
            what: the caller's name, for the error.
            **fields: :class:`RunSpec` fields.

        Raises:
            InvalidArgumentError: an unknown field.
        """
        check_fields(fields, what)
        if isinstance(robot, RunSpec):
            return dataclasses.replace(robot, **fields) if fields else robot
        return cls(robot, **fields)


def law_list(laws: Any, what: str = "controllers") -> list[str] | None:
    """Law names as a list: a sequence of names, or one name (or a comma list) as text.

    Args:
        laws: None, ``"fixed-tsmc"``, ``"fixed-tsmc,tsmc"`` or ``["fixed-tsmc", "tsmc"]``.
        what: the argument's name, for the message.

    Returns:
        The names, or None.

    Raises:
        InvalidArgumentError: anything else (a number, a list with a non-name in it).
    """
    if laws is None:
        return None
    if isinstance(laws, str):
        return [x.strip() for x in laws.split(",") if x.strip()]
    if isinstance(laws, Sequence) and all(isinstance(x, str) for x in laws):
        return list(laws)
    raise InvalidArgumentError(f"{what} must be law names (a list, or one name as text), got "
                               f"{laws!r}")


def _period(dt: Any, cf: ControllerFile | None) -> Any:
    """The run's control period: the given one, else the controller file's, else DEFAULT_DT; a
    given one beside a file must be the file's (its gains were designed for it)."""
    if cf is None:
        return DEFAULT_DT if dt is None else dt
    if dt is not None and dt != cf.dt:
        raise InvalidArgumentError(
            f"the controller file was designed for dt = {cf.dt:g} s, not {dt!r}: drop --dt (the "
            "file's period is used) or run `fixedtime-robot design --dt` for the new period")
    return cf.dt


def _payload(payload: Any, cf: ControllerFile | None) -> PayloadRange | None:
    """The run's payload range: the given one (a PayloadRange, its dict or its text), else the
    controller file's; a given one beside a file must be the file's (its bounds hold over
    it)."""
    if payload is None or isinstance(payload, PayloadRange):
        given = payload
    elif isinstance(payload, Mapping):
        given = PayloadRange.from_dict(payload)
    elif isinstance(payload, str):
        given = PayloadRange.parse(payload)
    else:
        raise InvalidArgumentError(f"payload must be a PayloadRange, its dict or MIN:MAX text "
                                   f"[kg], got {payload!r}")
    if cf is None:
        return given
    recorded = cf.payload_range
    if given is not None and given != recorded:
        said = "no payload" if recorded is None else f"a payload of {recorded.describe()}"
        raise InvalidArgumentError(
            f"the controller file was designed for {said}, not {given.describe()}: drop "
            "--payload (the file's range is used) or run `fixedtime-robot design --payload`")
    return recorded


def check_fields(fields: Mapping[str, Any], what: str) -> None:
    """Refuse keywords that are not :class:`RunSpec` fields, naming them and the valid ones.

    Raises:
        InvalidArgumentError: an unknown field.
    """
    known = [f.name for f in dataclasses.fields(RunSpec)]
    bad = sorted(set(fields) - set(known))
    if bad:
        raise InvalidArgumentError(
            f"{what}() has no option {', '.join(map(repr, bad))}; the options of a run are "
            f"{', '.join(known[1:])}")
