"""Checks of a URDF before and after Pinocchio parses it: what would otherwise surface later as a
NaN or a wrong answer is said in one line (:func:`~fixedtime_robot.model.robots.load_robot`
lists them).

The XML checks run before Pinocchio sees the file (urdfdom silently drops a non-numeric
``<inertial>``, and Pinocchio's parser crashes the process on a kinematic loop); the model checks
run on the parsed model (joint types, inertias, a positive-definite mass matrix).
"""

from __future__ import annotations

import os
import re
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import NonPhysicalInertiaError, UnsupportedRobotError, URDFParseError

__all__ = ["SUPPORTED_JOINTS", "FLOATING_JOINTS", "GEAR_TAG", "ROTOR_TAG", "GRAVITY_TAG",
           "MAX_EFFORT", "MAX_POSITION", "MAX_REFLECTED_INERTIA", "MAX_LINKS",
           "MAX_MOVING_JOINTS",
           "call_capturing_fd2", "urdfdom_reason", "check_urdfdom_messages", "check_values",
           "check_tree", "parse_xml", "check_link_inertias", "check_tensor",
           "check_model_inertias", "rotor_inertia", "urdf_gravity", "check_structure",
           "check_mass_matrix"]

#: Joint types whose generalized coordinates this package supports. ``RUB*`` is a continuous
#: (unbounded) revolute joint: nq = 2 (cos, sin), nv = 1.
SUPPORTED_JOINTS = ("JointModelR", "JointModelP", "JointModelRUB")
FLOATING_JOINTS = ("JointModelFreeFlyer", "JointModelPlanar", "JointModelSpherical")
GEAR_TAG = "{http://drake.mit.edu}gear_ratio"
ROTOR_TAG = "{http://drake.mit.edu}rotor_inertia"
GRAVITY_TAG = "{urn:fixedtime-robot}gravity"
#: the largest effort limit [N m or N] a URDF may give (larger is a placeholder for "none":
#: write effort="0" velocity="0" for that)
MAX_EFFORT = 1e9
#: the largest joint position limit [rad or m] in magnitude
MAX_POSITION = 1e6
#: the largest reflected rotor inertia G^2 J [kg m^2] of a transmission
MAX_REFLECTED_INERTIA = 1e6
#: the most links (and the most joints) a URDF may have: the checks, Pinocchio's model and the
#: bounds all grow with it (the largest example-robot-data robot, tiago_dual, has 130)
MAX_LINKS = 1000
#: the most movable (not fixed) joints: Pinocchio's data grows as n^3 (a 100-joint chain takes
#: 70 MB, 300 joints 1.7 GB, 1000 joints more memory than this machine has); tiago_dual, the
#: largest example-robot-data robot, has 101
MAX_MOVING_JOINTS = 128
#: a decimal number as urdfdom reads one (no underscores, no hex, no inner spaces)
#: how a refusal of a repairable inertia ends: the option that repairs it
_FIX = " (or load with --balance-inertia: the nearest physical inertia, said per link)"
_DECIMAL = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(nan|inf|infinity)",
                      re.IGNORECASE)


def call_capturing_fd2(fn: Callable[[], Any]) -> tuple[Any, BaseException | None, str]:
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


def _urdfdom_lines(text: str) -> list[str]:
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return [ln for ln in lines if "ReadPixels" not in ln and not ln.startswith("at line ")]


def urdfdom_reason(text: str) -> str:
    """urdfdom's own reason, from what it printed, in one line (its first three messages)."""
    useful = _urdfdom_lines(text)
    return "; ".join(useful[:3]) if useful else "no reason given by the parser"


def check_urdfdom_messages(printed: str, path: Path) -> None:
    """A URDF that parsed, but with urdfdom's messages: each one drops or changes data (an
    ``<inertial>``, a ``<visual>``, ...), so it is an error, not a note.

    Raises:
        URDFParseError: urdfdom printed a message; it is quoted.
    """
    if _urdfdom_lines(printed):
        raise URDFParseError(f"{path.name}: urdfdom dropped or changed data while parsing it: "
                             f"{urdfdom_reason(printed)}; fix the file")


def floats_attr(el: ET.Element, attr: str, count: int, where: str, path: Path,
                 default: str | None = None) -> list[float] | None:
    """``count`` finite numbers from ``el.get(attr)``; None when absent and no default."""
    text = el.get(attr, default)
    if text is None:
        return None
    parts = text.split()
    values = [float(x) for x in parts] if all(_DECIMAL.fullmatch(x) for x in parts) else []
    if len(values) != count:
        raise URDFParseError(f"{path.name}: {where}: {attr}={text!r} must be {count} "
                             f"number{'s' if count > 1 else ''}")
    if not all(np.isfinite(values)):
        raise URDFParseError(f"{path.name}: {where}: {attr}={text!r} is not finite; urdfdom "
                             "would drop or misread it: give a finite value")
    return values


def check_origin(el: ET.Element | None, where: str, path: Path) -> None:
    if el is not None:
        floats_attr(el, "xyz", 3, f"{where} <origin>", path, "0 0 0")
        floats_attr(el, "rpy", 3, f"{where} <origin>", path, "0 0 0")


def check_values(root: ET.Element, path: Path) -> None:
    """Numbers urdfdom would drop or misread: check them in the XML, naming link and joint."""
    for link in root.findall("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"link '{link.get('name', '?')}'"
        check_origin(inertial.find("origin"), where, path)
        mass_el = inertial.find("mass")
        if mass_el is None:
            raise URDFParseError(f"{path.name}: {where}: <inertial> has no <mass>; add "
                                 '<mass value="..."/> [kg]')
        floats_attr(mass_el, "value", 1, f"{where} <mass>", path, "")
        el = inertial.find("inertia")
        if el is not None:
            for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                floats_attr(el, k, 1, f"{where} <inertia>", path, "0")
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        where = f"joint '{name}'"
        check_origin(joint.find("origin"), where, path)
        moving = joint.get("type") in ("revolute", "continuous", "prismatic")
        axis_el = joint.find("axis")
        if axis_el is not None and moving:
            axis = floats_attr(axis_el, "xyz", 3, f"{where} <axis>", path, "1 0 0")
            if float(np.linalg.norm(axis)) < 1e-9:
                raise URDFParseError(f"{path.name}: {where}: <axis xyz={axis_el.get('xyz')!r}> "
                                     "has zero length; give the joint's axis direction")
        lim = joint.find("limit")
        if lim is None or not moving:
            continue
        vals = {k: floats_attr(lim, k, 1, f"{where} <limit>", path) for k in
                ("lower", "upper", "effort", "velocity")}
        v = {k: (x[0] if x else None) for k, x in vals.items()}
        if all(x in (None, 0.0) for x in v.values()):
            continue  # all zero: the "unspecified" convention, no limits
        for k, top in (("lower", MAX_POSITION), ("upper", MAX_POSITION), ("effort", MAX_EFFORT)):
            if v[k] is not None and abs(v[k]) > top:
                raise URDFParseError(f"{path.name}: {where}: {k} limit {v[k]:g} is beyond "
                                     f"{top:g}; give the real limit" + (
                                         ' (effort="0" velocity="0" for none)'
                                         if k == "effort" else ""))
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


def check_tree(root: ET.Element, path: Path) -> None:
    """The joints must form a tree: Pinocchio's parser crashes the process on a loop.

    Linear in the tree's size (each link is walked once); at most :data:`MAX_LINKS` links and
    joints, of which at most :data:`MAX_MOVING_JOINTS` move.

    Raises:
        URDFParseError: more than :data:`MAX_LINKS` links or joints, more than
            :data:`MAX_MOVING_JOINTS` movable joints, or a joint name given twice.
        UnsupportedRobotError: a kinematic loop (a link with two parents, or a cycle).
    """
    links, joint_els = root.findall("link"), root.findall("joint")
    if max(len(links), len(joint_els)) > MAX_LINKS:
        raise URDFParseError(f"{path.name}: {len(links)} links and {len(joint_els)} joints; "
                             f"at most {MAX_LINKS} of each are supported")
    moving = sum(j.get("type") != "fixed" for j in joint_els)
    if moving > MAX_MOVING_JOINTS:
        raise URDFParseError(f"{path.name}: {moving} movable joints; at most "
                             f"{MAX_MOVING_JOINTS} are supported (the model's memory grows as "
                             "n^3): make joints fixed, or split the robot")
    seen_names: set[str] = set()
    for j in joint_els:
        name = j.get("name", "")
        if name in seen_names:
            raise URDFParseError(f"{path.name}: joint '{name}' is defined more than once; "
                                 "joint names must be unique")
        seen_names.add(name)
    parent_of: dict[str, tuple[str, str]] = {}
    for joint in joint_els:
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
    done: set[str] = set()  # links whose path to a root is known to be loop-free
    for start in parent_of:
        path_links: list[str] = []
        on_path: set[str] = set()
        link = start
        while link in parent_of and link not in done:
            if link in on_path:
                cycle = path_links[path_links.index(link):]
                joints = [parent_of[x][1] for x in cycle]
                raise UnsupportedRobotError(
                    f"{path.name}: kinematic loop through joints {joints}; only trees are "
                    "supported: remove one of the joints")
            on_path.add(link)
            path_links.append(link)
            link = parent_of[link][0]
        done.update(path_links)


def parse_xml(data: bytes, path: Path) -> ET.Element:
    """The XML tree of a URDF's bytes (read by :func:`~fixedtime_robot.files.inputs.read_bytes`).

    Raises:
        URDFParseError: malformed XML, quoting the parser's reason.
    """
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        raise URDFParseError(f"{path}: malformed XML: {exc}; fix the file") from None


def check_link_inertias(root: ET.Element, path: Path, tol: float = 1e-9) -> None:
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
        check_tensor(inertia, f"{path.name}: link '{name}'", tol)


def check_tensor(inertia: np.ndarray, where: str, tol: float = 1e-9) -> None:
    """A rotational inertia [kg m^2] must be finite, PSD and satisfy the triangle inequality."""
    if not np.all(np.isfinite(inertia)):
        raise NonPhysicalInertiaError(f"{where} has a non-finite inertia tensor")
    lam = np.linalg.eigvalsh(inertia)
    scale = tol * max(1.0, float(np.abs(lam).max()))
    if lam[0] < -scale:
        raise NonPhysicalInertiaError(
            f"{where} has an inertia tensor with a negative principal moment {lam[0]:.4g} "
            f"kg m^2; all principal moments must be >= 0{_FIX}"
        )
    if lam[0] + lam[1] < lam[2] - scale:
        raise NonPhysicalInertiaError(
            f"{where} has principal moments {lam.round(6).tolist()} that violate the triangle "
            f"inequality (I1 + I2 >= I3); no rigid body has them{_FIX}"
        )


def check_model_inertias(model: pin.Model, label: str) -> None:
    """Every body of a built model: finite mass >= 0, finite centre of mass, valid tensor."""
    for j in range(1, model.njoints):
        I = model.inertias[j]
        where = f"{label}: the body of joint '{model.names[j]}'"
        if not (np.isfinite(I.mass) and I.mass >= 0):
            raise NonPhysicalInertiaError(f"{where} has mass {I.mass:g} kg; a mass must be a "
                                          "finite number >= 0")
        if not np.all(np.isfinite(I.lever)):
            raise NonPhysicalInertiaError(f"{where} has a non-finite centre of mass")
        check_tensor(np.asarray(I.inertia), where)


def rotor_inertia(root: ET.Element, path: Path) -> dict[str, float]:
    """Reflected rotor inertia G^2 J per joint, from Drake's transmission extension, checked:
    J >= 0 [kg m^2], G > 0, G^2 J <= MAX_REFLECTED_INERTIA.

    Raises:
        URDFParseError: a value that is not a finite number in its range, naming the joint.
    """
    out: dict[str, float] = {}
    for tr in root.iter("transmission"):
        joint = tr.find("joint")
        actuator = tr.find("actuator")
        if joint is None or actuator is None:
            continue
        rotor = actuator.find(ROTOR_TAG)
        if rotor is None:
            continue
        name = joint.get("name", "")
        where = f"transmission of joint '{name}'"
        J = floats_attr(rotor, "value", 1, f"{where} <drake:rotor_inertia>", path, "")[0]
        gear = actuator.find(GEAR_TAG)
        G = floats_attr(gear, "value", 1, f"{where} <drake:gear_ratio>", path, "")[0] \
            if gear is not None else 1.0
        if J < 0 or G <= 0:
            raise URDFParseError(f"{path.name}: {where}: rotor inertia {J:g} kg m^2 and gear "
                                 f"ratio {G:g} must be >= 0 and > 0")
        if G * G * J > MAX_REFLECTED_INERTIA:
            raise URDFParseError(f"{path.name}: {where}: the reflected rotor inertia G^2 J = "
                                 f"{G * G * J:.3g} kg m^2 is beyond {MAX_REFLECTED_INERTIA:g}; "
                                 "check the gear ratio and the rotor inertia (J is the "
                                 "motor's, G the reduction)")
        out[name] = G * G * J
    return out


def urdf_gravity(root: ET.Element, path: Path) -> list[float] | None:
    """The gravity vector [m/s^2] of ``<fixedtime:gravity xyz="gx gy gz"/>``, or None.

    Raises:
        URDFParseError: not three finite numbers.
    """
    el = root.find(GRAVITY_TAG)
    if el is None:
        return None
    return floats_attr(el, "xyz", 3, "<fixedtime:gravity>", path, "0 0 -9.81")


def check_structure(model: pin.Model, root: ET.Element | None, path: Path,
                     lock: Sequence[str]) -> None:
    """Fixed base, supported joint types (a mimic joint only when locked), a movable joint left.

    Raises:
        UnsupportedRobotError: a floating base, an unsupported joint, nothing left to move.
    """
    for j in range(1, model.njoints):
        short = model.joints[j].shortname()
        if short.startswith(FLOATING_JOINTS):
            raise UnsupportedRobotError(
                f"{path.name}: joint '{model.names[j]}' is a floating base ({short}); this tool "
                "controls fixed-base arms: make the root joint fixed in the URDF"
            )
        if short == "JointModelMimic" and model.names[j] in lock:
            continue  # locked with its group (model.locking)
        if not short.startswith(SUPPORTED_JOINTS):
            raise UnsupportedRobotError(
                f"{path.name}: joint '{model.names[j]}' has unsupported type {short}; use "
                "revolute, continuous, prismatic or fixed joints, or lock it"
            )
    movable = [j for j in range(1, model.njoints) if model.names[j] not in lock]
    if not movable:
        raise UnsupportedRobotError(
            f"{path.name}: the robot has no movable joint"
            + (" left after locking" if lock else "")
            + "; a controller needs at least one revolute, continuous or prismatic joint"
        )


def check_mass_matrix(model: pin.Model, path: Path) -> None:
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
                f"<inertial> or a rotor inertia{_FIX}"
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
