r"""Locked joints and mimic joints: which joints a load locks, and the locked model.

A ``<mimic joint="L" multiplier="m" offset="o"/>`` tag couples a joint F to its leader L:
:math:`q_F = m\,q_L + o`. Pinocchio reads it (``buildModelFromUrdf(path, mimic=True)``) into a
``JointModelMimic`` with no coordinate of its own, but its dynamics (``aba``) does not support
one. This package does not control a coupled group as one degree of freedom: it **locks the
group** (leader and followers) at the leader's neutral position, the followers at
:math:`m\,q_L + o`, through Pinocchio's own ``buildReducedModel`` on the mimic model, which
places each follower by its multiplier and offset. Naming any member of a group in
``lock_joints`` (``--lock``) locks the whole group; a group nobody named is locked all the same,
with a note (in example-robot-data every movable group is a gripper's fingers).

A ``<mimic>`` on a *fixed* joint (talos' grippers) couples nothing that moves: it is ignored,
with a note.
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pinocchio as pin

from ..exceptions import InvalidArgumentError, UnsupportedRobotError, URDFParseError

__all__ = ["MimicGroup", "MIMIC_JOINT", "fixed_mimics", "moving_mimics", "mimic_groups",
           "expand_locks", "reduce_model", "fixed_joint_names", "check_lock_names",
           "xml_mimic_groups", "lock_positions", "check_mimic_values"]

#: Pinocchio's short name of a mimic joint
MIMIC_JOINT = "JointModelMimic"


@dataclass(frozen=True)
class MimicGroup:
    r"""Joints that move together: a leader and the followers that mimic it.

    Attributes:
        leader: the mimicked joint's name.
        followers: ``(name, multiplier, offset)`` per follower, as Pinocchio read them:
            :math:`q_F = m\,q_L + o` [rad or m].
    """

    leader: str
    followers: tuple[tuple[str, float, float], ...]

    @property
    def members(self) -> tuple[str, ...]:
        """The leader, then the followers."""
        return (self.leader, *(f[0] for f in self.followers))

    def describe(self) -> str:
        """One line: ``L (F = m L + o, ...)``."""
        parts = ", ".join(f"{f} = {m:g} {self.leader}" + (f" {'+' if o >= 0 else '-'} "
                                                          f"{abs(o):g}" if o else "")
                          for f, m, o in self.followers)
        return f"{self.leader} ({parts})"


def fixed_joint_names(root: ET.Element) -> set[str]:
    """The names of the URDF's fixed joints."""
    return {j.get("name", "") for j in root.findall("joint") if j.get("type") == "fixed"}


def fixed_mimics(root: ET.Element, path: Path) -> list[str]:
    """The fixed joints that carry a ``<mimic>``; each is ignored, said in one note.

    Args:
        root: the URDF's XML.
        path: the URDF, for the note.

    Returns:
        Their names, in the file's order.
    """
    names = [j.get("name", "?") for j in root.findall("joint")
             if j.get("type") == "fixed" and j.find("mimic") is not None]
    if names:
        warnings.warn(f"{path.name}: <mimic> on fixed joint{'s' if len(names) > 1 else ''} "
                      f"{', '.join(names)} ignored (a fixed joint does not move)", stacklevel=3)
    return names


def moving_mimics(root: ET.Element) -> dict[str, str]:
    """``{follower: leader}`` of the movable joints that carry a ``<mimic>``."""
    return {j.get("name", "?"): (j.find("mimic").get("joint") or "?")  # type: ignore[union-attr]
            for j in root.findall("joint")
            if j.get("type") != "fixed" and j.find("mimic") is not None}


def mimic_groups(model: pin.Model) -> list[MimicGroup]:
    """The coupled groups of a model built with ``mimic=True``, read from its mimic joints.

    Args:
        model: the Pinocchio model.

    Returns:
        One group per leader, in the model's order.

    Raises:
        UnsupportedRobotError: a joint that mimics a mimic joint (a chain of mimics).
    """
    groups: dict[str, list[tuple[str, float, float]]] = {}
    for j in range(1, model.njoints):
        if model.joints[j].shortname() != MIMIC_JOINT:
            continue
        jm = model.joints[j].extract()
        leader = int(model.mimicked_joints[list(model.mimicking_joints).index(j)])
        if model.joints[leader].shortname() == MIMIC_JOINT:
            raise UnsupportedRobotError(
                f"joint '{model.names[j]}' mimics '{model.names[leader]}', itself a mimic joint; "
                "make it mimic the leader directly (multipliers multiply)")
        groups.setdefault(str(model.names[leader]), []).append(
            (str(model.names[j]), float(jm.scaling), float(jm.offset)))
    return [MimicGroup(k, tuple(v)) for k, v in groups.items()]


def xml_mimic_groups(root: ET.Element, model: pin.Model, path: Path) -> list[MimicGroup]:
    """The coupled groups read from the XML's ``<mimic>`` tags (multiplier 1 and offset 0 by
    default), for a model built without mimic joints: Pinocchio's reader refuses a follower
    that comes before its leader in its traversal ("The parent joint of the mimic joint is not
    in the kinematic tree": romeo, talos_full_v2).

    Raises:
        UnsupportedRobotError: a leader that is not a movable joint, or a chain of mimics.
    """
    groups: dict[str, list[tuple[str, float, float]]] = {}
    follows = moving_mimics(root)
    for j in root.findall("joint"):
        el, name = j.find("mimic"), j.get("name", "?")
        if j.get("type") == "fixed" or el is None:
            continue
        leader = el.get("joint", "?")
        if leader in follows or not model.existJointName(leader):
            raise UnsupportedRobotError(
                f"{path.name}: joint '{name}' mimics '{leader}', "
                + ("itself a mimic joint; make it mimic the leader directly" if leader in follows
                   else "which is not a movable joint; fix the <mimic> tag"))
        groups.setdefault(leader, []).append((name, float(el.get("multiplier", "1")),
                                              float(el.get("offset", "0"))))
    return [MimicGroup(k, tuple(v)) for k, v in groups.items()]


def check_mimic_values(groups: Sequence[MimicGroup], path: Path, top: float = 1e6) -> None:
    """A follower's multiplier and offset must be within ``top`` in magnitude (a larger one is
    a placeholder or a typo that would put the locked follower out of the world).

    Raises:
        URDFParseError: naming the follower and the value.
    """
    for g in groups:
        for f, m, o in g.followers:
            if max(abs(m), abs(o)) > top:
                raise URDFParseError(f"{path.name}: joint '{f}': <mimic multiplier=\"{m:g}\" "
                                     f"offset=\"{o:g}\"> is beyond {top:g}; give the real "
                                     "coupling")


def lock_positions(groups: Sequence[MimicGroup]) -> dict[str, float]:
    r"""Where a locked group's followers stand: :math:`m\,q_L + o` at the leader's neutral
    position 0 [rad or m] (what Pinocchio computes itself on a mimic model)."""
    return {f: m * 0.0 + o for g in groups for f, m, o in g.followers}


def expand_locks(lock: Sequence[str], groups: Sequence[MimicGroup], label: str,
                 note: bool = True) -> tuple[str, ...]:
    """The joints to lock: ``lock``, then every member of each mimic group (a group is locked
    whole, whichever member was named; one nobody named is locked with a note).

    Args:
        lock: the names asked for, in order (not modified).
        groups: the model's mimic groups.
        label: the URDF's name, for the note.
        note: say, in one warning, which groups nobody named.

    Returns:
        The names, each once.
    """
    out = list(dict.fromkeys(lock))
    unnamed = []
    for g in groups:
        if not set(g.members) & set(out):
            unnamed.append(g)
        out += [m for m in g.members if m not in out]
    if unnamed and note:
        said = "; ".join(g.describe() for g in unnamed)
        leaders = " ".join(f"--lock {g.leader}" for g in unnamed)
        warnings.warn(f"{label}: mimic joints locked as a group at the leader's neutral "
                      f"position (a coupled group is not controlled): {said}; {leaders} says "
                      "so", stacklevel=3)
    return tuple(out)


def check_lock_names(model: pin.Model, lock: Sequence[str], label: str,
                     fixed: set[str] | None = None) -> None:
    """Refuse a lock name that is not a joint of ``model``, in one line.

    Raises:
        InvalidArgumentError: the name of a fixed joint (nothing to lock) or of no joint.
    """
    still = [j for j in lock if j in (fixed or set())]
    if still:
        raise InvalidArgumentError(f"{label}: cannot lock {still}: a fixed joint in the URDF "
                                   "does not move; drop it from --lock")
    unknown = [j for j in lock if not model.existJointName(j)]
    if unknown:
        raise InvalidArgumentError(f"{label}: cannot lock {unknown}: no such joint; joints are "
                                   f"{[str(n) for n in model.names[1:]]}")


def reduce_model(model: pin.Model, lock: Sequence[str],
                 geometries: Sequence[pin.GeometryModel] = (),
                 positions: Mapping[str, float] | None = None,
                 ) -> tuple[pin.Model, list[pin.GeometryModel]]:
    """Lock joints at the neutral position (``pin.buildReducedModel``), geometries alongside.

    On a model with mimic joints, lock each group whole: Pinocchio then places a follower at
    its multiplier times the leader's neutral position plus its offset. On a model without
    them, ``positions`` (:func:`lock_positions`) places the followers.

    Pinocchio refuses a joint whose name is also a link's (SO-100's ``gripper``): the link's
    frame is renamed for the call and named back afterwards.

    Args:
        model: the full model (not modified).
        lock: names of the joints to lock.
        geometries: geometry models of ``model`` to reduce with it.
        positions: ``{joint: q}`` [rad or m] of locked one-coordinate joints away from
            neutral (a joint without a coordinate of its own, or not locked, is skipped).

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
    q = pin.neutral(model)
    for name, value in (positions or {}).items():
        jm = model.joints[model.getJointId(name)] if name in lock else None
        if jm is not None and jm.nq == 1:
            q[jm.idx_q] = value
    if geometries:
        reduced, geoms = pin.buildReducedModel(model, list(geometries), ids, q)
    else:
        reduced, geoms = pin.buildReducedModel(model, ids, q), []
    for i, f in enumerate(reduced.frames):
        if f.name.endswith(tag):
            f.name = f.name[: -len(tag)]
            reduced.frames[i] = f
    return reduced, list(geoms)
