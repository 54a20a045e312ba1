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
- a floating base, no movable joint, an unlocked mimic joint (:class:`UnsupportedRobotError`);
- negative mass, an inertia tensor that is not positive semi-definite or breaks the triangle
  inequality, a moving body with neither mass nor inertia (:class:`NonPhysicalInertiaError`).

URDF has no field for rotor inertia or gravity. Two extension elements carry them, and are read
here:

- ``<drake:rotor_inertia value="J"/>`` and ``<drake:gear_ratio value="G"/>`` inside a
  ``<transmission>``'s ``<actuator>`` (Drake's convention): the reflected inertia
  :math:`G^2 J` [kg m^2] becomes the armature of the transmission's joint.
- ``<fixedtime:gravity xyz="gx gy gz"/>`` at robot level: the gravity vector [m/s^2]
  (default ``0 0 -9.81``).
"""

from __future__ import annotations

import logging
import os
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from .exceptions import (
    InvalidArgumentError,
    NonPhysicalInertiaError,
    RobotNotFoundError,
    UnsupportedRobotError,
    URDFParseError,
)

__all__ = [
    "Robot",
    "BundledRobot",
    "BUNDLED_ROBOTS",
    "load_robot",
    "robot_from_model",
    "reduce_model",
    "list_robots",
    "example_robot_data_share",
]

log = logging.getLogger(__name__)

#: Joint types whose generalized coordinates this package supports. ``RUB*`` is a continuous
#: (unbounded) revolute joint: nq = 2 (cos, sin), nv = 1.
_SUPPORTED_JOINTS = ("JointModelR", "JointModelP", "JointModelRUB")
_FLOATING_JOINTS = ("JointModelFreeFlyer", "JointModelPlanar", "JointModelSpherical")
_GEAR_TAG = "{http://drake.mit.edu}gear_ratio"
_ROTOR_TAG = "{http://drake.mit.edu}rotor_inertia"
_GRAVITY_TAG = "{urn:fixedtime-robot}gravity"


@dataclass(frozen=True)
class BundledRobot:
    """A robot known by name.

    Attributes:
        name: the name used on the command line.
        source: ``"fixedtime-robot"`` (shipped in ``urdf/``) or ``"example-robot-data"``.
        urdf: path of the URDF relative to the source's robots directory.
        lock_joints: joints locked at their neutral position (e.g. Panda's fingers).
        description: one line for ``fixedtime-robot robots``.
    """

    name: str
    source: str
    urdf: str
    lock_joints: tuple[str, ...] = ()
    description: str = ""


BUNDLED_ROBOTS: dict[str, BundledRobot] = {
    r.name: r
    for r in (
        BundledRobot("su2020_2dof", "fixedtime-robot", "su2020_2dof.urdf", (),
                     "the paper's 2-DOF arm (61)-(64), vertical plane, J = 5 kg m^2 rotors"),
        BundledRobot("panda", "example-robot-data", "panda_description/urdf/panda.urdf",
                     ("panda_finger_joint1", "panda_finger_joint2"),
                     "Franka Emika Panda, 7 DOF, fingers locked"),
        BundledRobot("ur5", "example-robot-data", "ur_description/urdf/ur5_robot.urdf", (),
                     "Universal Robots UR5, 6 DOF"),
        BundledRobot("ur10", "example-robot-data", "ur_description/urdf/ur10_robot.urdf", (),
                     "Universal Robots UR10, 6 DOF"),
        BundledRobot("z1", "example-robot-data", "z1_description/urdf/z1.urdf",
                     ("jointGripper",), "Unitree Z1, 6 DOF, gripper locked"),
        BundledRobot("xarm7", "example-robot-data", "xarm_description/urdf/xarm7.urdf", (),
                     "UFactory xArm7, 7 DOF"),
        BundledRobot("so100", "example-robot-data", "so_arm_description/urdf/so100.urdf",
                     ("gripper",), "SO-100 low-cost arm, 5 DOF, gripper locked"),
        BundledRobot("double_pendulum", "example-robot-data",
                     "double_pendulum_description/urdf/double_pendulum.urdf", (),
                     "double pendulum, 2 DOF, no effort limits"),
        BundledRobot("double_pendulum_continuous", "example-robot-data",
                     "double_pendulum_description/urdf/double_pendulum_continuous.urdf", (),
                     "double pendulum with continuous joints (nq = 4, nv = 2)"),
    )
}


@dataclass
class Robot:
    """A fixed-base arm: the true plant.

    Generalized coordinates throughout this package are joint angles and displacements,
    ``q`` of shape ``(n,)`` with ``n = model.nv``; a continuous joint's angle is unwrapped.
    :class:`~fixedtime_robot.dynamics.Dynamics` maps them to Pinocchio's configuration.

    Attributes:
        name: bundled name, or the URDF's file stem.
        model: the Pinocchio model (armature and gravity set, locked joints removed).
        urdf_path: the URDF file.
        package_dirs: directories that ``package://`` mesh URIs resolve against.
        source: where it came from (``"fixedtime-robot"``, ``"example-robot-data"``, ``"path"``).
        locked_joints: names of the joints removed by locking.
        armature_source: where the rotor inertia came from: ``"urdf"``, ``"argument"`` or
            ``"none"`` (all zero). Always stated, never silent.
        extra: anything else a loader wants to record.
    """

    name: str
    model: pin.Model
    urdf_path: Path
    package_dirs: tuple[str, ...] = ()
    source: str = "path"
    locked_joints: tuple[str, ...] = ()
    armature_source: str = "none"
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
        }


@cache
def example_robot_data_share() -> Path:
    """The directory that example-robot-data's ``package://`` URIs resolve against.

    example-robot-data installs no Python module, only data under the cmeel prefix:
    ``<site-packages>/cmeel.prefix/share/example-robot-data/robots/...``.

    Returns:
        ``<site-packages>/cmeel.prefix/share``.

    Raises:
        RobotNotFoundError: if example-robot-data is not installed.
    """
    candidates = []
    try:
        import cmeel  # noqa: PLC0415

        candidates.append(Path(cmeel.__file__).resolve().parent.parent / "cmeel.prefix" / "share")
    except ImportError:
        pass
    candidates += [Path(p) / "cmeel.prefix" / "share" for p in sys.path if p]
    for c in candidates:
        if (c / "example-robot-data" / "robots").is_dir():
            return c
    raise RobotNotFoundError(
        "example-robot-data is not installed; install it with `pip install example-robot-data`"
    )


def _bundled_urdf(entry: BundledRobot) -> tuple[Path, tuple[str, ...]]:
    if entry.source == "fixedtime-robot":
        path = Path(str(resources.files("fixedtime_robot._urdf").joinpath(entry.urdf)))
        return path, ()
    share = example_robot_data_share()
    return share / "example-robot-data" / "robots" / entry.urdf, (str(share),)


def reduce_model(model: pin.Model, lock: Sequence[str],
                 geometries: Sequence[pin.GeometryModel] = ()
                 ) -> tuple[pin.Model, list[pin.GeometryModel]]:
    """Lock joints at the neutral position (``pin.buildReducedModel``), geometries alongside.

    Pinocchio refuses a joint whose name is also a link's (SO-100's ``gripper``): the link's
    frame is renamed for the call and named back afterwards.

    Args:
        model: the full model (not modified).
        lock: names of the joints to lock.
        geometries: geometry models of ``model`` to reduce with it.

    Returns:
        The reduced model and the reduced geometry models.
    """
    model = pin.Model(model)
    tag = "@fixedtime-robot-body"
    for i, f in enumerate(model.frames):
        if f.name in lock and f.type != pin.FrameType.JOINT:
            f.name += tag
            model.frames[i] = f
    ids = [model.getJointId(j) for j in lock]
    if geometries:
        reduced, geoms = pin.buildReducedModel(model, list(geometries), ids, pin.neutral(model))
    else:
        reduced, geoms = pin.buildReducedModel(model, ids, pin.neutral(model)), []
    for i, f in enumerate(reduced.frames):
        if f.name.endswith(tag):
            f.name = f.name[: -len(tag)]
            reduced.frames[i] = f
    return reduced, list(geoms)


def list_robots() -> list[BundledRobot]:
    """The robots known by name, in a stable order.

    Returns:
        The entries of :data:`BUNDLED_ROBOTS`.
    """
    return list(BUNDLED_ROBOTS.values())


def _find_example_robot(name: str) -> Path | None:
    """Any ``<name>.urdf`` in example-robot-data's installed robots."""
    try:
        robots = example_robot_data_share() / "example-robot-data" / "robots"
    except RobotNotFoundError:
        return None
    hits = sorted(robots.glob(f"*/urdf/{name}.urdf")) + sorted(robots.glob(f"*/robots/{name}.urdf"))
    return hits[0] if hits else None


def _call_capturing_fd2(fn: Callable[[], Any]) -> tuple[Any, BaseException | None, str]:
    """Run ``fn`` with file descriptor 2 redirected, and return what it printed there."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 2)
        result, error = None, None
        try:
            result = fn()
        except Exception as exc:  # noqa: BLE001 - reported below with urdfdom's reason
            error = exc
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode(errors="replace")
    return result, error, text


def _urdfdom_reason(text: str) -> str:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    useful = [ln for ln in lines if "ReadPixels" not in ln]
    return "; ".join(useful[:3]) if useful else "no reason given by the parser"


def _floats_attr(el: ET.Element, attr: str, count: int, where: str, path: Path,
                 default: str | None = None) -> list[float] | None:
    """``count`` finite numbers from ``el.get(attr)``; None when absent and no default."""
    text = el.get(attr, default)
    if text is None:
        return None
    try:
        values = [float(x) for x in text.split()]
    except ValueError:
        values = []
    if len(values) != count:
        raise URDFParseError(f"{path.name}: {where}: {attr}={text!r} must be {count} "
                             f"number{'s' if count > 1 else ''}")
    if not all(np.isfinite(values)):
        raise URDFParseError(f"{path.name}: {where}: {attr}={text!r} is not finite; urdfdom "
                             "would drop or misread it: give a finite value")
    return values


def _check_origin(el: ET.Element | None, where: str, path: Path) -> None:
    if el is not None:
        _floats_attr(el, "xyz", 3, f"{where} <origin>", path, "0 0 0")
        _floats_attr(el, "rpy", 3, f"{where} <origin>", path, "0 0 0")


def _check_values(root: ET.Element, path: Path) -> None:
    """Numbers urdfdom would drop or misread: check them in the XML, naming link and joint."""
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"link '{link.get('name', '?')}'"
        _check_origin(inertial.find("origin"), where, path)
        mass_el = inertial.find("mass")
        if mass_el is None:
            raise URDFParseError(f"{path.name}: {where}: <inertial> has no <mass>; add "
                                 '<mass value="..."/> [kg]')
        _floats_attr(mass_el, "value", 1, f"{where} <mass>", path, "")
        el = inertial.find("inertia")
        if el is not None:
            for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                _floats_attr(el, k, 1, f"{where} <inertia>", path, "0")
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        where = f"joint '{name}'"
        _check_origin(joint.find("origin"), where, path)
        moving = joint.get("type") in ("revolute", "continuous", "prismatic")
        axis_el = joint.find("axis")
        if axis_el is not None and moving:
            axis = _floats_attr(axis_el, "xyz", 3, f"{where} <axis>", path, "1 0 0")
            if float(np.linalg.norm(axis)) < 1e-9:
                raise URDFParseError(f"{path.name}: {where}: <axis xyz={axis_el.get('xyz')!r}> "
                                     "has zero length; give the joint's axis direction")
        lim = joint.find("limit")
        if lim is None or not moving:
            continue
        vals = {k: _floats_attr(lim, k, 1, f"{where} <limit>", path) for k in
                ("lower", "upper", "effort", "velocity")}
        v = {k: (x[0] if x else None) for k, x in vals.items()}
        if all(x in (None, 0.0) for x in v.values()):
            continue  # all zero: the "unspecified" convention, no limits
        if v["lower"] is not None and v["upper"] is not None and v["lower"] > v["upper"]:
            raise URDFParseError(f"{path.name}: {where}: lower limit {v['lower']:g} is above "
                                 f"the upper limit {v['upper']:g}; swap them")
        for k in ("effort", "velocity"):
            if v[k] is not None and v[k] < 0:
                raise URDFParseError(f"{path.name}: {where}: negative {k} limit {v[k]:g}; a "
                                     f"limit is a magnitude >= 0")
        if v["effort"] == 0.0 and not v["velocity"]:  # CAD exporters' "unspecified" pair
            warnings.warn(f"{path.name}: {where} has effort=\"0\" velocity=\"0\": read as no "
                          "torque limit", stacklevel=3)
        elif v["effort"] == 0.0:
            raise URDFParseError(f"{path.name}: {where}: effort=\"0\" is a zero torque limit, "
                                 "which cannot drive the joint; give the actuator's limit "
                                 "[N m] (or all-zero limits for none)")


def _check_tree(root: ET.Element, path: Path) -> None:
    """The joints must form a tree: Pinocchio's parser crashes the process on a loop."""
    parent_of: dict[str, tuple[str, str]] = {}
    names = [j.get("name", "") for j in root.findall("joint")]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise URDFParseError(f"{path.name}: joint '{twice[0]}' is defined more than once; "
                             "joint names must be unique")
    for joint in root.findall("joint"):
        p_el, c_el = joint.find("parent"), joint.find("child")
        if p_el is None or c_el is None:
            continue  # urdfdom says which is missing
        parent, child = p_el.get("link", ""), c_el.get("link", "")
        name = joint.get("name", "?")
        if child in parent_of:
            raise UnsupportedRobotError(
                f"{path.name}: kinematic loop: link '{child}' is the child of joints "
                f"'{parent_of[child][1]}' and '{name}'; only trees (serial or branched arms) "
                "are supported: remove one of the joints")
        parent_of[child] = (parent, name)
    for start in parent_of:
        seen, link = [start], start
        while link in parent_of:
            link = parent_of[link][0]
            if link in seen:
                joints = [parent_of[x][1] for x in seen[seen.index(link):]]
                raise UnsupportedRobotError(
                    f"{path.name}: kinematic loop through joints {joints}; only trees are "
                    "supported: remove one of the joints")
            seen.append(link)


def _parse_xml(path: Path) -> ET.Element:
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise URDFParseError(f"{path}: malformed XML: {exc}; fix the file") from None


def _check_link_inertias(root: ET.Element, path: Path, tol: float = 1e-9) -> None:
    """Reject negative masses and inertia tensors that no rigid body can have."""
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = link.get("name", "?")
        mass_el = inertial.find("mass")
        mass = float(mass_el.get("value", "0")) if mass_el is not None else 0.0
        if mass < 0:
            raise NonPhysicalInertiaError(
                f"{path.name}: link '{name}' has negative mass {mass:g} kg; a mass must be >= 0"
            )
        el = inertial.find("inertia")
        if el is None:
            continue
        g = {k: float(el.get(k, "0")) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        inertia = np.array([[g["ixx"], g["ixy"], g["ixz"]],
                            [g["ixy"], g["iyy"], g["iyz"]],
                            [g["ixz"], g["iyz"], g["izz"]]])
        _check_tensor(inertia, f"{path.name}: link '{name}'", tol)


def _check_tensor(inertia: np.ndarray, where: str, tol: float = 1e-9) -> None:
    """A rotational inertia [kg m^2] must be finite, PSD and satisfy the triangle inequality."""
    if not np.all(np.isfinite(inertia)):
        raise NonPhysicalInertiaError(f"{where} has a non-finite inertia tensor")
    lam = np.linalg.eigvalsh(inertia)
    scale = tol * max(1.0, float(np.abs(lam).max()))
    if lam[0] < -scale:
        raise NonPhysicalInertiaError(
            f"{where} has an inertia tensor with a negative principal moment {lam[0]:.4g} "
            "kg m^2; all principal moments must be >= 0"
        )
    if lam[0] + lam[1] < lam[2] - scale:
        raise NonPhysicalInertiaError(
            f"{where} has principal moments {lam.round(6).tolist()} that violate the triangle "
            "inequality (I1 + I2 >= I3); no rigid body has them"
        )


def _check_model_inertias(model: pin.Model, label: str) -> None:
    """Every body of a built model: finite mass >= 0, finite centre of mass, valid tensor."""
    for j in range(1, model.njoints):
        I = model.inertias[j]
        where = f"{label}: the body of joint '{model.names[j]}'"
        if not (np.isfinite(I.mass) and I.mass >= 0):
            raise NonPhysicalInertiaError(f"{where} has mass {I.mass:g} kg; a mass must be a "
                                          "finite number >= 0")
        if not np.all(np.isfinite(I.lever)):
            raise NonPhysicalInertiaError(f"{where} has a non-finite centre of mass")
        _check_tensor(np.asarray(I.inertia), where)


def _rotor_inertia(root: ET.Element) -> dict[str, float]:
    """Reflected rotor inertia G^2 J per joint, from Drake's transmission extension."""
    out: dict[str, float] = {}
    for tr in root.iter("transmission"):
        joint = tr.find("joint")
        actuator = tr.find("actuator")
        if joint is None or actuator is None:
            continue
        rotor = actuator.find(_ROTOR_TAG)
        if rotor is None:
            continue
        gear = actuator.find(_GEAR_TAG)
        ratio = float(gear.get("value", "1")) if gear is not None else 1.0
        out[joint.get("name", "")] = float(rotor.get("value", "0")) * ratio**2
    return out


def _check_structure(model: pin.Model, root: ET.Element | None, path: Path,
                     lock: Sequence[str]) -> None:
    for j in range(1, model.njoints):
        short = model.joints[j].shortname()
        if short.startswith(_FLOATING_JOINTS):
            raise UnsupportedRobotError(
                f"{path.name}: joint '{model.names[j]}' is a floating base ({short}); this tool "
                "controls fixed-base arms: make the root joint fixed in the URDF"
            )
        if not short.startswith(_SUPPORTED_JOINTS):
            raise UnsupportedRobotError(
                f"{path.name}: joint '{model.names[j]}' has unsupported type {short}; use "
                "revolute, continuous, prismatic or fixed joints, or lock it"
            )
    for joint in root.findall("joint") if root is not None else ():
        mimic = joint.find("mimic")
        name = joint.get("name", "?")
        if mimic is not None and name not in lock:
            raise UnsupportedRobotError(
                f"{path.name}: joint '{name}' mimics '{mimic.get('joint')}'; mimic joints are not "
                f"supported: lock it (lock_joints=['{name}'] or --lock {name})"
            )
    movable = [j for j in range(1, model.njoints) if model.names[j] not in lock]
    if not movable:
        raise UnsupportedRobotError(
            f"{path.name}: the robot has no movable joint"
            + (" left after locking" if lock else "")
            + "; a controller needs at least one revolute, continuous or prismatic joint"
        )


def _check_mass_matrix(model: pin.Model, path: Path) -> None:
    """Every moving body needs mass or inertia somewhere beyond it, or M(q) is singular."""
    for j in range(1, model.njoints):
        sub = [i for i in model.subtrees[j]]
        inertial = sum(model.inertias[i].mass + np.trace(model.inertias[i].inertia) for i in sub)
        if inertial <= 0 and model.armature[model.joints[j].idx_v] <= 0:
            body = next((f.name for f in model.frames
                         if f.parentJoint == j and f.type == pin.FrameType.BODY), "?")
            raise NonPhysicalInertiaError(
                f"{path.name}: link '{body}' (moved by joint '{model.names[j]}') has no mass and "
                "no inertia, and nothing beyond it does, so M(q) is singular; give it an "
                "<inertial> or a rotor inertia"
            )
    data = model.createData()
    rng = np.random.default_rng(0)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    box = np.isfinite(lo) & np.isfinite(hi) & (hi > lo)
    for trial in range(4):
        q = pin.neutral(model)
        if trial:
            q[box] = rng.uniform(lo[box], hi[box])
            q = pin.normalize(model, q)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        if not np.all(np.isfinite(M)):
            raise NonPhysicalInertiaError(f"{path.name}: the mass matrix is not finite at q = "
                                          f"{np.round(q, 3).tolist()}; check the link inertias")
        lam = np.linalg.eigvalsh(M)
        if lam[-1] <= 0 or lam[0] <= 1e-12 * lam[-1]:  # relative: any unit system, any scale
            masses = [(model.inertias[j].mass, model.names[j]) for j in range(1, model.njoints)]
            heavy, light = max(masses), min(masses)
            if lam[0] > 0 and heavy[0] > 1e6 * max(light[0], 1e-300):
                raise NonPhysicalInertiaError(
                    f"{path.name}: the mass matrix is too ill-conditioned to simulate "
                    f"(eigenvalues {lam[0]:.3g} to {lam[-1]:.3g}): the body of joint "
                    f"'{heavy[1]}' weighs {heavy[0]:.3g} kg against {light[0]:.3g} kg at "
                    f"'{light[1]}'; check the masses and their units")
            raise NonPhysicalInertiaError(
                f"{path.name}: the mass matrix is singular (eigenvalues {lam[0]:.3g} to "
                f"{lam[-1]:.3g}) at q = {np.round(q, 3).tolist()}; a moving body has too little "
                "inertia about its joint axis"
            )


def load_robot(
    robot: str | os.PathLike[str],
    *,
    package_dirs: Sequence[str | os.PathLike[str]] = (),
    lock_joints: Sequence[str] | None = None,
    armature: float | Sequence[float] | None = None,
    gravity: Sequence[float] | None = None,
) -> Robot:
    """Load a fixed-base arm by bundled name or URDF path, and check it.

    Args:
        robot: a bundled name (see :func:`list_robots`), any URDF stem in example-robot-data
            (e.g. ``"ur3"``), or a path to a URDF file.
        package_dirs: directories that ``package://`` mesh URIs resolve against (meshes are only
            needed for playback).
        lock_joints: joint names locked at their neutral position. ``None`` keeps the bundled
            default (Panda's fingers); ``[]`` locks nothing.
        armature: rotor inertia [kg m^2] for every joint (scalar) or per joint (``(n,)``). It
            replaces what the URDF's ``drake:rotor_inertia`` says. ``None`` keeps the URDF's.
        gravity: gravity vector [m/s^2], ``(3,)``; ``None`` keeps the URDF's
            ``fixedtime:gravity`` or ``[0, 0, -9.81]``.

    Returns:
        The checked :class:`Robot`.

    Raises:
        RobotNotFoundError: unknown name or missing file.
        URDFParseError: the URDF parser rejects the file; the message quotes its reason.
        UnsupportedRobotError: floating base, no movable joint, unlocked mimic joint.
        NonPhysicalInertiaError: a link inertia no rigid body can have.
        InvalidArgumentError: a lock name that is not a joint, or a bad armature shape.
    """
    name = str(robot)
    entry = BUNDLED_ROBOTS.get(name)
    dirs = tuple(str(d) for d in package_dirs)
    if entry is not None:
        path, default_dirs = _bundled_urdf(entry)
        source = entry.source
        dirs = dirs + default_dirs
        lock = tuple(entry.lock_joints if lock_joints is None else lock_joints)
    else:
        path = Path(name).expanduser()
        source = "path"
        if not path.suffix and not path.exists():
            found = _find_example_robot(name)
            if found is None:
                known = ", ".join(BUNDLED_ROBOTS)
                raise RobotNotFoundError(
                    f"unknown robot '{name}': give a URDF path or one of {known} "
                    "(`fixedtime-robot robots` lists them)"
                )
            path, source = found, "example-robot-data"
            dirs = dirs + (str(example_robot_data_share()),)
        name = path.stem
        lock = tuple(lock_joints or ())
    if path.is_dir():
        raise RobotNotFoundError(f"{path} is a directory, not a URDF file; give the .urdf file")
    if not path.is_file():
        raise RobotNotFoundError(f"URDF file not found: {path}; check the path")

    root = _parse_xml(path)
    if root.tag != "robot":
        raise URDFParseError(f"{path}: the root element is <{root.tag}>, not <robot>; not a URDF")
    _check_tree(root, path)
    _check_values(root, path)
    model, error, printed = _call_capturing_fd2(lambda: pin.buildModelFromUrdf(str(path)))
    if error is not None or model is None:
        raise URDFParseError(f"{path.name}: not a valid URDF: {_urdfdom_reason(printed)}")
    if printed.strip():
        log.debug("urdfdom on %s: %s", path, printed.strip())

    _check_link_inertias(root, path)
    _check_model_inertias(model, path.name)
    _check_structure(model, root, path, lock)
    unknown = [j for j in lock if not model.existJointName(j)]
    if unknown:
        raise InvalidArgumentError(
            f"{path.name}: cannot lock {unknown}: no such joint; joints are "
            f"{[str(n) for n in model.names[1:]]}"
        )
    if lock:
        model, _ = reduce_model(model, lock)

    g_el = root.find(_GRAVITY_TAG)
    if gravity is not None:
        model.gravity.linear = np.asarray(gravity, dtype=float).reshape(3)
    elif g_el is not None:
        model.gravity.linear = np.array([float(x) for x in g_el.get("xyz", "0 0 -9.81").split()])

    rotor = _rotor_inertia(root)
    armature_source = "none"
    if armature is not None:
        arm = np.broadcast_to(np.asarray(armature, dtype=float), (model.nv,)) \
            if np.ndim(armature) == 0 else np.asarray(armature, dtype=float)
        if arm.shape != (model.nv,) or np.any(arm < 0) or not np.all(np.isfinite(arm)):
            raise InvalidArgumentError(
                f"armature must be a scalar or {model.nv} values >= 0 [kg m^2], got "
                f"{np.asarray(armature).tolist()}"
            )
        model.armature = arm.copy()
        armature_source = "argument"
    elif rotor:
        arm = np.zeros(model.nv)
        for jname, value in rotor.items():
            if model.existJointName(jname):
                arm[model.joints[model.getJointId(jname)].idx_v] = value
        model.armature = arm
        armature_source = "urdf"
    _check_mass_matrix(model, path)
    return Robot(
        name=entry.name if entry is not None else name,
        model=model,
        urdf_path=path.resolve(),
        package_dirs=dirs,
        source=source,
        locked_joints=lock,
        armature_source=armature_source,
    )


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
    _check_structure(m, None, Path(label), lock)
    _check_model_inertias(m, label)
    unknown = [j for j in lock if not m.existJointName(j)]
    if unknown:
        raise InvalidArgumentError(f"{label}: cannot lock {unknown}: no such joint; joints are "
                                   f"{[str(n) for n in m.names[1:]]}")
    if lock:
        m = pin.buildReducedModel(m, [m.getJointId(j) for j in lock], pin.neutral(m))
    source = "model"
    if armature is not None:
        arm = np.asarray(armature, dtype=float)
        arm = np.full(m.nv, float(arm)) if arm.ndim == 0 else arm
        if arm.shape != (m.nv,) or np.any(arm < 0) or not np.all(np.isfinite(arm)):
            raise InvalidArgumentError(f"armature must be a scalar or {m.nv} values >= 0 "
                                       f"[kg m^2], got {np.asarray(armature).tolist()}")
        m.armature = arm.copy()
        source = "argument"
    _check_mass_matrix(m, Path(label))
    return Robot(name=label, model=m, urdf_path=Path(f"<pinocchio model {label}>"),
                 source="model", locked_joints=lock,
                 armature_source=source if np.any(m.armature > 0) or source == "argument"
                 else "none")
