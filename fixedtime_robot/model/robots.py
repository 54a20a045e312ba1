"""Load a robot arm from a URDF (a bundled name or a path) into Pinocchio, and check it.

A :class:`Robot` is the *true plant*: the Pinocchio model with its rotor inertia
(``model.armature``) and gravity set, fixed base only, locked joints removed. Loading checks what
would otherwise surface later as a NaN or a wrong answer, and says so in one line:

- a missing file, a directory, or an unknown bundled name (:class:`RobotNotFoundError`);
- malformed XML, quoting urdfdom's own reason, which Pinocchio prints to file descriptor 2 and
  leaves out of its exception (:class:`URDFParseError`);
- a kinematic loop (a link that is the child of two joints, or a joint cycle), found in the XML
  before Pinocchio sees it: Pinocchio's parser crashes the process on one
  (:class:`UnsupportedRobotError`);
- a value urdfdom would silently drop or misread, checked in the XML itself: a non-numeric,
  NaN or infinite mass, inertia or origin (urdfdom drops such an ``<inertial>`` and the link
  runs with mass 0), a zero-length axis, a lower limit above the upper one, a negative or zero
  effort limit (:class:`URDFParseError`). A ``<limit>`` whose values are all 0 is the common
  "unspecified" convention and means no limit; ``effort="0" velocity="0"`` beside real position
  limits (what CAD exporters write) means no torque limit too, with a warning;
- a floating base, no movable joint (:class:`UnsupportedRobotError`); a mimic joint's group is
  locked whole (:mod:`~fixedtime_robot.model.locking`), a ``<mimic>`` on a fixed joint ignored;
- negative mass, an inertia tensor that is not positive semi-definite or breaks the triangle
  inequality, a moving body with neither mass nor inertia (:class:`NonPhysicalInertiaError`);
  ``balance_inertia=True`` (``--balance-inertia``) repairs the last three instead, said per
  link (:mod:`~fixedtime_robot.model.inertia_repair`).

URDF has no field for rotor inertia or gravity. Two extension elements carry them, and are read
here:

- ``<drake:rotor_inertia value="J"/>`` and ``<drake:gear_ratio value="G"/>`` inside a
  ``<transmission>``'s ``<actuator>`` (Drake's convention): the reflected inertia
  :math:`G^2 J` [kg m^2] becomes the armature of the transmission's joint.
- ``<fixedtime:gravity xyz="gx gy gz"/>`` at robot level: the gravity vector [m/s^2]
  (default ``0 0 -9.81``).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import (
    CorruptResultError,
    InvalidArgumentError,
    NonPhysicalInertiaError,
    RobotNotFoundError,
    UnsupportedRobotError,
    URDFParseError,
)
from ..files.inputs import MAX_URDF_BYTES, read_bytes
from .catalogue import (
    BUNDLED_ROBOTS,
    bundled_urdf,
    example_robot_data_share,
    family_lock,
    find_example_robot,
    loadable_alternative,
)
from .configuration import configuration as pinocchio_configuration
from .inertia_repair import (
    InertiaRepair,
    balance_link_inertias,
    balance_massless,
    measure_repairs,
    refuse_beyond_tolerance,
    say_repairs,
)
from .locking import (
    MimicGroup,
    check_lock_names,
    check_mimic_values,
    expand_locks,
    fixed_joint_names,
    fixed_mimics,
    lock_positions,
    mimic_groups,
    moving_mimics,
    reduce_model,
    xml_mimic_groups,
)
from .tool import tool_frame
from .urdf_checks import (
    call_capturing_fd2,
    check_link_inertias,
    check_mass_matrix,
    check_model_inertias,
    check_structure,
    check_tree,
    check_urdfdom_messages,
    check_values,
    parse_xml,
    rotor_inertia,
    urdf_gravity,
    urdfdom_reason,
)

__all__ = ["Robot", "load_robot", "robot_from_model", "reduce_model", "tool_frame",
           "described_robot"]

@dataclass
class Robot:
    """A fixed-base arm: the true plant.

    Generalized coordinates throughout this package are joint angles and displacements,
    ``q`` of shape ``(n,)`` with ``n = model.nv``; a continuous joint's angle is unwrapped.
    :class:`~fixedtime_robot.model.dynamics.Dynamics` maps them to Pinocchio's configuration.

    Attributes:
        name: bundled name, or the URDF's file stem.
        model: the Pinocchio model (armature and gravity set, locked joints removed).
        urdf_path: the URDF file.
        package_dirs: directories that ``package://`` mesh URIs resolve against.
        source: where it came from (``"fixedtime-robot"``, ``"example-robot-data"``, ``"path"``).
        locked_joints: names of the joints removed by locking.
        armature_source: where the rotor inertia came from: ``"urdf"``, ``"argument"`` or
            ``"none"`` (all zero). Always stated, never silent.
        balance_inertia: whether the loader was asked to repair non-physical inertias.
        inertia_repairs: what it repaired, per link.
        mimic_groups: the URDF's coupled joints (each group locked whole).
        default_lock: the bundled arm whose default lock this one took (``"so100"`` for
            ``so101``), or None.
        extra: anything else a loader wants to record.
    """

    name: str
    model: pin.Model
    urdf_path: Path
    package_dirs: tuple[str, ...] = ()
    source: str = "path"
    locked_joints: tuple[str, ...] = ()
    armature_source: str = "none"
    balance_inertia: bool = False
    inertia_repairs: tuple[InertiaRepair, ...] = ()
    mimic_groups: tuple[MimicGroup, ...] = ()
    default_lock: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n(self) -> int:
        """Number of degrees of freedom, ``model.nv``."""
        return int(self.model.nv)

    @property
    def joint_names(self) -> list[str]:
        """Names of the movable joints, in the order of ``q``."""
        return [str(self.model.names[j]) for j in range(1, self.model.njoints)]

    @property
    def armature(self) -> np.ndarray:
        """Rotor inertia per joint [kg m^2] (or [kg] for prismatic), shape ``(n,)``."""
        return np.array(self.model.armature, dtype=float)

    @property
    def effort_limit(self) -> np.ndarray:
        """Torque limits [N m] (or [N]), shape ``(n,)``; ``inf`` where the URDF gives none."""
        lim = np.array(self.model.effortLimit, dtype=float)
        return np.where(lim > 0, lim, np.inf)

    @property
    def position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint limits in generalized coordinates, each ``(n,)``.

        A continuous joint, or a joint whose URDF limits are empty (lower == upper), gets
        ``[-pi, pi]``.
        """
        lo = np.full(self.n, -np.pi)
        hi = np.full(self.n, np.pi)
        m = self.model
        for j in range(1, m.njoints):
            jm = m.joints[j]
            if jm.nq == jm.nv:
                a, b = m.lowerPositionLimit[jm.idx_q], m.upperPositionLimit[jm.idx_q]
                if np.isfinite(a) and np.isfinite(b) and b > a:
                    lo[jm.idx_v], hi[jm.idx_v] = a, b
        return lo, hi

    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector [m/s^2], shape ``(3,)``."""
        return np.array(self.model.gravity.linear, dtype=float)

    def configuration(self, q: Any) -> np.ndarray:
        """Pinocchio's configuration ``(nq,)`` of joint angles ``q`` ``(n,)`` (cos/sin pairs for
        continuous joints; :func:`~fixedtime_robot.model.configuration.configuration`)."""
        return pinocchio_configuration(self.model, q)

    def describe(self) -> dict[str, Any]:
        """A JSON-ready summary: name, source, DOF, joints, limits, armature and its source."""
        lo, hi = self.position_limits
        return {
            "name": self.name,
            "source": self.source,
            "urdf": str(self.urdf_path),
            "package_dirs": list(self.package_dirs),
            "n": self.n,
            "joints": self.joint_names,
            "locked_joints": list(self.locked_joints),
            "effort_limit": [None if not np.isfinite(x) else float(x) for x in self.effort_limit],
            "position_lower": lo.tolist(),
            "position_upper": hi.tolist(),
            "armature": self.armature.tolist(),
            "armature_source": self.armature_source,
            "gravity": self.gravity.tolist(),
            "balance_inertia": self.balance_inertia,
        }


def load_robot(
    robot: str | os.PathLike[str],
    *,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    lock_joints: Sequence[str] | None = None,
    armature: float | Sequence[float] | None = None,
    gravity: Sequence[float] | None = None,
    balance_inertia: bool = False,
) -> Robot:
    """Load a fixed-base arm by bundled name or URDF path, and check it.

    An example-robot-data name whose URDF does not load (``ur3``: a bare description) names
    the ones that do (``ur3_robot``) in the message. One loaded by name takes the default lock
    of the bundled arm of its family (``so101``: the gripper, like ``so100``).

    Args:
        robot: a bundled name (see :func:`list_robots`), any URDF stem in example-robot-data
            (e.g. ``"ur3_robot"``), or a path to a URDF file.
        package_dirs: directories that ``package://`` mesh URIs resolve against (meshes are only
            needed for playback); one path or ``None`` too.
        lock_joints: joint names locked at their neutral position. ``None`` keeps the bundled
            default (Panda's fingers, or the family's); ``[]`` locks nothing. A mimic joint's
            group is locked whole whatever is named (with a note when none of it is).
        armature: rotor inertia [kg m^2] for every joint (scalar) or per joint (``(n,)``). It
            replaces what the URDF's ``drake:rotor_inertia`` says. ``None`` keeps the URDF's.
        gravity: gravity vector [m/s^2], ``(3,)``; ``None`` keeps the URDF's
            ``fixedtime:gravity`` or ``[0, 0, -9.81]``.
        balance_inertia: repair the inertias no rigid body has (a negative principal moment
            within a tolerance, a broken triangle inequality, a massless moving leaf) by the
            nearest physical ones, each said in one warning
            (:mod:`~fixedtime_robot.model.inertia_repair`).

    Returns:
        The checked :class:`Robot`.

    Raises:
        RobotNotFoundError: unknown name or missing file.
        URDFParseError: the URDF parser rejects the file; the message quotes its reason.
        UnsupportedRobotError: floating base, no movable joint, a chain of mimics.
        NonPhysicalInertiaError: a link inertia no rigid body can have (not repaired).
        InvalidArgumentError: a lock name that is not a movable joint, or a bad armature
            shape.
    """
    try:
        return _load_robot(robot, package_dirs=package_dirs, lock_joints=lock_joints,
                           armature=armature, gravity=gravity,
                           balance_inertia=bool(balance_inertia))
    except (URDFParseError, UnsupportedRobotError, NonPhysicalInertiaError) as exc:
        name = str(robot)  # a bundled arm or a path: no other name meant
        other = None if name in BUNDLED_ROBOTS or os.path.lexists(name) \
            else loadable_alternative(name, _load_robot)
        if other is None:
            raise
        raise type(exc)(f"{str(exc).rstrip('.')}; did you mean {other}? (`fixedtime-robot "
                        "robots --all` lists the names that load)") from exc


def _load_robot(robot: str | os.PathLike[str], *,
                package_dirs: Sequence[str | os.PathLike[str]] = (),
                lock_joints: Sequence[str] | None = None,
                armature: float | Sequence[float] | None = None,
                gravity: Sequence[float] | None = None,
                balance_inertia: bool = False) -> Robot:
    """:func:`load_robot` without the hint of another name."""
    name = str(robot)
    if lock_joints is not None and (isinstance(lock_joints, str) or not all(
            isinstance(j, str) for j in _iterable(lock_joints, "lock_joints"))):
        raise InvalidArgumentError(f"lock_joints must be a list of joint names, got "
                                   f"{lock_joints!r}")
    entry = BUNDLED_ROBOTS.get(name)
    one = isinstance(package_dirs, (str, os.PathLike))  # one directory, as a list of one
    dirs = tuple(map(str, [package_dirs] if one else _iterable(package_dirs or (), "package_dirs")))
    if entry is not None:
        path, default_dirs = bundled_urdf(entry)
        source = entry.source
        dirs = tuple(dict.fromkeys(dirs + default_dirs))  # a directory once
        lock = tuple(entry.lock_joints if lock_joints is None else lock_joints)
    else:
        path = Path(name).expanduser()
        source = "path"
        if path.suffix.lower() != ".urdf" and len(path.parts) == 1 \
                and not os.path.lexists(path):
            # a name, not a path (a name may hold a dot: alexander_v1.lowerBodyOnly)
            found = find_example_robot(name)
            if found is None:
                known = ", ".join(BUNDLED_ROBOTS)
                raise RobotNotFoundError(
                    f"unknown robot '{name}': give a URDF path or one of {known} "
                    "(`fixedtime-robot robots` lists them)"
                )
            path, source = found, "example-robot-data"
            dirs = tuple(dict.fromkeys(dirs + (str(example_robot_data_share()),)))
        name = path.stem
        lock = tuple(lock_joints or ())
    if len(set(lock)) != len(lock):
        twice = next(j for j in lock if lock.count(j) > 1)
        raise InvalidArgumentError(f"joint '{twice}' is locked twice; name each joint to lock "
                                   "once")
    data = read_bytes(path, "URDF file", max_bytes=MAX_URDF_BYTES, error=RobotNotFoundError)
    root = parse_xml(data, path)
    if root.tag != "robot":
        raise URDFParseError(f"{path}: the root element is <{root.tag}>, not <robot>; not a URDF")
    check_tree(root, path)
    check_values(root, path)
    g_urdf = urdf_gravity(root, path)
    rotor = rotor_inertia(root, path)
    fixed_mimics(root, path)
    mimic = bool(moving_mimics(root))
    built, repairs = (balance_link_inertias(root, path) if balance_inertia else (root, []))
    text = ET.tostring(built, encoding="unicode") if built is not root else None

    def build(mimic: bool) -> Any:
        return call_capturing_fd2(lambda: pin.buildModelFromUrdf(str(path), mimic=mimic)
                                  if text is None else pin.buildModelFromXML(text, mimic=mimic))

    model, error, printed = build(mimic)
    if mimic and error is not None and "mimic" in str(error).lower():  # read from the XML
        (model, error, printed), mimic = build(False), False
    if error is not None or model is None:
        raise URDFParseError(f"{path.name}: not a valid URDF: {urdfdom_reason(printed)}")
    check_urdfdom_messages(printed, path)

    check_link_inertias(built, path)
    check_model_inertias(model, path.name)
    groups = mimic_groups(model) if mimic else xml_mimic_groups(root, model, path)
    check_mimic_values(groups, path)
    family = None
    if entry is None and lock_joints is None and source == "example-robot-data":
        family = family_lock(path, {str(n) for n in model.names[1:]} - fixed_joint_names(root))
        lock = family.lock_joints if family is not None else ()
    check_lock_names(model, lock, path.name, fixed_joint_names(root))
    lock = expand_locks(lock, groups, path.name)
    check_structure(model, root, path, lock)
    if lock:
        model, _ = reduce_model(model, lock, positions=lock_positions(groups))

    if gravity is not None:
        model.gravity.linear = _gravity(gravity)
    elif g_urdf is not None:
        model.gravity.linear = np.array(g_urdf)

    armature_source = "none"
    if armature is not None:
        model.armature = _armature(armature, model.nv)
        armature_source = "argument"
    elif rotor:
        arm = np.zeros(model.nv)
        for jname, value in rotor.items():
            if model.existJointName(jname):
                arm[model.joints[model.getJointId(jname)].idx_v] = value
        model.armature = arm
        armature_source = "urdf"
    if balance_inertia:
        repairs += balance_massless(model)
    check_mass_matrix(model, path)
    repairs = measure_repairs(model, root, repairs)
    refuse_beyond_tolerance(root, path, repairs)
    say_repairs(path.name, repairs)
    return Robot(
        name=entry.name if entry is not None else name,
        model=model,
        urdf_path=path.resolve(),
        package_dirs=dirs,
        source=source,
        locked_joints=lock,
        armature_source=armature_source,
        balance_inertia=balance_inertia,
        inertia_repairs=tuple(repairs),
        mimic_groups=tuple(groups),
        default_lock=family.name if family is not None else None,
    )


def _iterable(x: Any, what: str) -> list[Any]:
    try:
        return list(x)
    except TypeError:
        raise InvalidArgumentError(f"{what} must be a list, got {x!r}") from None


def _armature(armature: Any, n: int) -> np.ndarray:
    """Rotor inertia: one value for every joint or ``n`` values, finite and >= 0 [kg m^2]."""
    try:
        arm = np.asarray(armature, dtype=float)
        arm = np.full(n, float(arm)) if arm.ndim == 0 else arm.copy()
    except (TypeError, ValueError):
        arm = np.full(0, np.nan)
    if arm.shape != (n,) or np.any(arm < 0) or not np.all(np.isfinite(arm)):
        raise InvalidArgumentError(f"armature must be a scalar or {n} values >= 0 [kg m^2], "
                                   f"got {armature!r}")
    return arm


def _gravity(gravity: Any) -> np.ndarray:
    """A gravity argument as three finite numbers [m/s^2]."""
    try:
        g = np.asarray(gravity, dtype=float).reshape(3)
    except (TypeError, ValueError):
        g = np.full(3, np.nan)
    if not np.all(np.isfinite(g)):
        raise InvalidArgumentError(f"gravity must be 3 finite numbers [m/s^2], got {gravity!r}")
    return g


def robot_from_model(
    model: Any,
    *,
    name: str | None = None,
    lock_joints: Sequence[str] | None = None,
    armature: float | Sequence[float] | None = None,
) -> Robot:
    """A :class:`Robot` from a ``pinocchio.Model`` or ``RobotWrapper``, checked like a URDF.

    Args:
        model: a ``pinocchio.Model`` or anything with a ``.model`` (``RobotWrapper``). It is
            copied, never changed.
        name: the robot's name (default the model's name).
        lock_joints: joints locked at their neutral position.
        armature: rotor inertia [kg m^2], scalar or ``(n,)``, replacing the model's.

    Returns:
        The checked :class:`Robot` (``source="model"``; playback needs a URDF and is not
        available for it).

    Raises:
        InvalidArgumentError: not a Pinocchio model, an unknown lock name or a bad armature.
        UnsupportedRobotError: floating base, mimic or other unsupported joints, nothing to move.
        NonPhysicalInertiaError: a body inertia no rigid body has, or a singular M(q).
    """
    m = getattr(model, "model", model)
    if not isinstance(m, pin.Model):
        raise InvalidArgumentError(f"expected a pinocchio.Model or RobotWrapper, got "
                                   f"{type(model).__name__}")
    m = pin.Model(m)
    label = name or str(m.name) or "model"
    lock = tuple(lock_joints or ())
    check_lock_names(m, lock, label)
    groups = mimic_groups(m)
    lock = expand_locks(lock, groups, label)
    check_structure(m, None, Path(label), lock)
    check_model_inertias(m, label)
    if lock:
        m, _ = reduce_model(m, lock)
    source = "model"
    if armature is not None:
        m.armature = _armature(armature, m.nv)
        source = "argument"
    check_mass_matrix(m, Path(label))
    return Robot(name=label, model=m, urdf_path=Path(f"<pinocchio model {label}>"),
                 source="model", locked_joints=lock, mimic_groups=tuple(groups),
                 armature_source=source if np.any(m.armature > 0) or source == "argument"
                 else "none")


def described_robot(desc: Any, needs: str, package_dirs: Any = ()) -> Robot:
    """The arm a record describes (:meth:`Robot.describe`, a result's ``meta["robot"]``), loaded
    again: a bundled arm by name, another by its URDF, with the same locked joints and the
    package directories it records (after ``package_dirs``), its inertias repaired if they
    were (``balance_inertia``).

    Args:
        desc: the description.
        needs: what needs the arm (``"playback"``), for the message.
        package_dirs: more directories for ``package://`` URIs (``play --package-dir``).

    Returns:
        The :class:`Robot`.

    Raises:
        CorruptResultError: a description without the robot's name (and URDF).
        InvalidArgumentError: a run on a Pinocchio model, which has no URDF to load.
        RobotNotFoundError: the arm cannot be found any more.
    """
    if not isinstance(desc, dict) or not isinstance(desc.get("name"), str) or \
            (desc.get("source") == "path" and not isinstance(desc.get("urdf"), str)):
        raise CorruptResultError("the result does not say which robot it ran on (its "
                                 "result.json has no robot name and URDF)")
    if desc.get("source") == "model":
        raise InvalidArgumentError(f"the result ran on a pinocchio.Model without a URDF; "
                                   f"{needs} needs the robot's URDF")
    bundled = desc.get("source") != "path"  # by name: the loader adds its package dirs
    return load_robot(desc["name"] if bundled else desc["urdf"],
                      package_dirs=[*map(str, package_dirs), *desc.get("package_dirs", [])],
                      lock_joints=desc.get("locked_joints", []),
                      balance_inertia=desc.get("balance_inertia") is True)
