r"""Inertia repair on request (``--balance-inertia``, the name of MuJoCo's compiler option).

A rigid body's principal moments :math:`\lambda_1, \lambda_2, \lambda_3` [kg m^2] satisfy the
triangle inequalities :math:`\lambda_i + \lambda_j \ge \lambda_k` (which imply
:math:`\lambda_i \ge 0`): they form a convex cone :math:`C`. URDFs written by hand or by CAD
exporters often miss it by a little (allegro's ``[2e-6, 3e-6, 7e-6]``, a sensor mount's
``[1e-3, 1e-3, 1e-2]``, a negative moment of a few 1e-8 on an antenna). The repair projects each
such tensor to the nearest physical one in the Frobenius norm: with
:math:`I = R\,\mathrm{diag}(\lambda)\,R^\top`,

.. math::  I' = R\,\mathrm{diag}(\Pi_C(\lambda))\,R^\top,
           \qquad \Pi_C(\lambda) = \arg\min_{\mu \in C} \lVert \mu - \lambda \rVert_2,

exact (the nearest point of a polyhedral cone, over its faces; then :data:`MARGIN` inside it),
mass and centre of mass kept.
A negative moment is repaired only within :data:`NEGATIVE_TOLERANCE` of the robot's largest
principal moment (a larger one is a typo, refused), or on a link that moves with no joint
(where it changes nothing). A moving body with neither mass nor
inertia, with nothing beyond it, makes :math:`M(q)` singular; it is given
:data:`MASSLESS_FRACTION` of the lightest body's mass and of the smallest inertia about a
joint, as an isotropic tensor at its joint. Each repair is said per link, with how much it
changes the robot's total inertia about the joint it changes most:
:math:`|\Delta M_{jj}| / M_{jj}` at the neutral configuration.
"""

from __future__ import annotations

import copy
import dataclasses
import itertools
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import NonPhysicalInertiaError

__all__ = ["InertiaRepair", "NEGATIVE_TOLERANCE", "MASSLESS_FRACTION", "TOLERANCE", "FLAG",
           "project_moments", "balance_tensor", "balance_link_inertias", "balance_massless",
           "measure_repairs", "say_repairs", "refuse_beyond_tolerance"]

#: the command-line flag that asks for the repair
FLAG = "--balance-inertia"
#: the tolerance of the checks: a defect smaller than this times the larger of 1 and the
#: largest moment's magnitude is none
TOLERANCE = 1e-9
#: the largest negative principal moment repaired, relative to the robot's largest
#: principal moment of any link
NEGATIVE_TOLERANCE = 1e-3
#: the mass and inertia a massless leaf is given, relative to the lightest body's mass and the
#: smallest (non-zero) inertia about a joint
MASSLESS_FRACTION = 1e-2
#: how far inside the cone a repaired tensor is put, relative to its largest moment (a point on
#: a facet may round to just outside it: MuJoCo's compiler then refuses it)
MARGIN = 1e-9
_TENSOR = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
#: the cone's facets: a_k . lambda >= 0
_FACETS = np.array([[-1.0, 1.0, 1.0], [1.0, -1.0, 1.0], [1.0, 1.0, -1.0]])


@dataclass(frozen=True)
class InertiaRepair:
    r"""One link's repair.

    Attributes:
        link: the link's name.
        defect: ``"negative"`` (a negative principal moment), ``"triangle"`` (the triangle
            inequality broken) or ``"massless"`` (no mass and no inertia on a moving leaf).
        before: the principal moments before [kg m^2], ascending, ``(3,)``.
        after: the principal moments after [kg m^2], ascending, ``(3,)``.
        change: the Frobenius norm of the tensor's change [kg m^2].
        relative: the largest :math:`|\Delta M_{jj}|/M_{jj}` over the joints at neutral (0
            when the link moves with no joint), or None before it is measured.
        joint: the joint of that largest change, or None.
        mass: the mass it was given [kg] (``"massless"`` only, else 0).
    """

    link: str
    defect: str
    before: tuple[float, float, float]
    after: tuple[float, float, float]
    change: float
    relative: float | None = None
    joint: str | None = None
    mass: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: what a controller file's ``arm.inertia_repairs`` keeps."""
        return {"link": self.link, "defect": self.defect, "before": list(self.before),
                "after": list(self.after), "change": self.change, "relative": self.relative,
                "joint": self.joint, "mass": self.mass}

    def line(self) -> str:
        """One line: what changed and by how much."""
        what = {"negative": "a negative principal moment",
                "triangle": "principal moments that break the triangle inequality",
                "massless": "no mass and no inertia on a moving leaf"}[self.defect]
        fmt = ", ".join(f"{x:.4g}" for x in self.before)
        new = ", ".join(f"{x:.4g}" for x in self.after)
        extra = f" and {self.mass:.3g} kg" if self.mass else ""
        rel = ("" if self.relative is None else
               " (moves with no joint)" if self.joint is None else
               f" ({100 * self.relative:.3g} % of the inertia about joint '{self.joint}')")
        return (f"link '{self.link}' had {what}: moments [{fmt}] -> [{new}] kg m^2{extra}, "
                f"change {self.change:.3g} kg m^2{rel}")


def project_moments(lam: Any) -> np.ndarray:
    r"""The nearest principal moments a rigid body can have (Euclidean norm).

    Args:
        lam: principal moments [kg m^2], ``(3,)``.

    Returns:
        :math:`\Pi_C(\lambda)`, ``(3,)``: ``lam`` itself when it is in the cone.
    """
    lam = np.asarray(lam, dtype=float).reshape(3)
    if np.all(_FACETS @ lam >= 0):
        return lam.copy()
    best, dist = np.zeros(3), float(np.linalg.norm(lam))  # the apex: all facets active
    for k in (1, 2):
        for active in itertools.combinations(range(3), k):
            A = _FACETS[list(active)]
            x = lam - A.T @ np.linalg.solve(A @ A.T, A @ lam)
            d = float(np.linalg.norm(x - lam))
            if np.all(_FACETS @ x >= -1e-15 * max(1.0, float(np.abs(lam).max()))) and d < dist:
                best, dist = x, d
    return np.maximum(best, 0.0)  # a rounding below 0 on a facet (clipping keeps the cone)


def _defect(lam: np.ndarray, tol: float = TOLERANCE) -> str | None:
    scale = tol * max(1.0, float(np.abs(lam).max()))
    if lam[0] < -scale:
        return "negative"
    if lam[0] + lam[1] < lam[2] - scale:
        return "triangle"
    return None


def balance_tensor(inertia: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The nearest physical rotational inertia: eigen-decompose, project the principal
    moments (:func:`project_moments`), rebuild.

    Args:
        inertia: a symmetric rotational inertia [kg m^2], ``(3, 3)``.

    Returns:
        The repaired tensor ``(3, 3)``, the principal moments before and after ``(3,)`` each.
    """
    inertia = np.asarray(inertia, dtype=float)
    lam, R = np.linalg.eigh(0.5 * (inertia + inertia.T))
    new = project_moments(lam)
    if not np.array_equal(new, lam):  # off the facet by MARGIN, so rounding keeps it inside
        new = new + MARGIN * float(new.max())
    out = R @ np.diag(new) @ R.T
    return 0.5 * (out + out.T), lam, np.sort(new)


def _tensor(el: ET.Element) -> np.ndarray:
    g = {k: float(el.get(k, "0")) for k in _TENSOR}
    return np.array([[g["ixx"], g["ixy"], g["ixz"]], [g["ixy"], g["iyy"], g["iyz"]],
                     [g["ixz"], g["iyz"], g["izz"]]])


def balance_link_inertias(root: ET.Element, path: Path
                          ) -> tuple[ET.Element, list[InertiaRepair]]:
    """Repair every link's tensor that no rigid body has, in a copy of the URDF's XML.

    Args:
        root: the URDF's XML, with its values checked (not modified).
        path: the URDF, for the messages.

    Returns:
        The repaired copy (``root`` itself when nothing needs repair) and the repairs, in
        the file's order (``relative`` not yet measured).

    """
    bad = [(i, name, lam, d) for i, name, lam in _moments(root)
           if (d := _defect(lam)) is not None]
    if not bad:
        return root, []
    out = copy.deepcopy(root)
    links = out.findall("link")
    repairs = []
    for i, name, _, defect in bad:
        el = links[i].find("inertial/inertia")
        if el is None:  # not in a copy of the tree it was found in
            continue
        old = _tensor(el)
        new, before, after = balance_tensor(old)
        for k, (r, c) in zip(_TENSOR, ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
            el.set(k, repr(float(new[r, c])))
        repairs.append(InertiaRepair(name, defect, tuple(map(float, before)),  # type: ignore
                                     tuple(map(float, after)),
                                     float(np.linalg.norm(new - old))))
    return out, repairs


def _moments(root: ET.Element) -> list[tuple[int, str, np.ndarray]]:
    """``(index, name, principal moments)`` of every link with an ``<inertia>``."""
    out = []
    for i, link in enumerate(root.findall("link")):
        el = link.find("inertial/inertia")
        if el is not None:
            out.append((i, link.get("name", "?"), np.linalg.eigvalsh(_tensor(el))))
    return out


def refuse_beyond_tolerance(root: ET.Element, path: Path,
                            repairs: list[InertiaRepair]) -> None:
    """Refuse a repaired negative moment beyond :data:`NEGATIVE_TOLERANCE` of the robot's
    largest principal moment on a link that a joint moves (a typo, not a rounding); on a link
    that moves with no joint (``relative`` 0) the repair changes no :math:`M(q)`.

    Raises:
        NonPhysicalInertiaError: such a moment, naming the link.
    """
    largest = max((float(np.abs(lam).max()) for _, _, lam in _moments(root)), default=0.0)
    for r in repairs:
        if r.defect == "negative" and -r.before[0] > NEGATIVE_TOLERANCE * largest and \
                r.relative != 0.0:
            raise NonPhysicalInertiaError(
                f"{path.name}: link '{r.link}' has a principal moment {r.before[0]:.4g} kg m^2, "
                f"more negative than {FLAG} repairs on a moving link ({NEGATIVE_TOLERANCE:g} x "
                f"the largest, {largest:.4g}); fix its <inertia> in the URDF")


def balance_massless(model: pin.Model) -> list[InertiaRepair]:
    """Give each moving leaf body with neither mass, inertia nor rotor inertia a small one:
    :data:`MASSLESS_FRACTION` of the lightest body's mass and of the smallest non-zero
    inertia about a joint (isotropic, at its joint). Changes ``model`` in place (the loader's
    own copy).

    Args:
        model: the locked model, armature set.

    Returns:
        The repairs; each is all of its joint's inertia (``relative`` 1).
    """
    def empty(j: int) -> bool:
        return all(model.inertias[i].mass + np.trace(model.inertias[i].inertia) <= 0
                   for i in model.subtrees[j]) and model.armature[model.joints[j].idx_v] <= 0

    leaves = [j for j in range(1, model.njoints) if empty(j)]
    if not leaves:
        return []
    M = pin.crba(model, model.createData(), pin.neutral(model))
    diag = np.diag(M)
    masses = [model.inertias[j].mass for j in range(1, model.njoints)
              if model.inertias[j].mass > 0]
    inertia = MASSLESS_FRACTION * float(diag[diag > 0].min()) if np.any(diag > 0) else 1e-6
    mass = MASSLESS_FRACTION * min(masses) if masses else 1e-3
    out = []
    for j in leaves:
        if not empty(j):  # a parent of a repaired leaf
            continue
        model.inertias[j] = pin.Inertia(mass, np.zeros(3), inertia * np.eye(3))
        body = next((f.name for f in model.frames
                     if f.parentJoint == j and f.type == pin.FrameType.BODY), model.names[j])
        out.append(InertiaRepair(str(body), "massless", (0.0, 0.0, 0.0), (inertia,) * 3,
                                 float(np.sqrt(3) * inertia), relative=1.0,
                                 joint=str(model.names[j]), mass=mass))
    return out


def measure_repairs(model: pin.Model, root: ET.Element,
                    repairs: list[InertiaRepair]) -> list[InertiaRepair]:
    r"""Each tensor repair's change of the robot's inertia about each joint, at neutral:
    :math:`\Delta M = J_\omega^\top\,\Delta I\,J_\omega` with the link's angular Jacobian
    :math:`J_\omega` ``(3, n)`` in its frame (mass and centre of mass are kept), relative to
    :math:`M_{jj}` of ``model``.

    Args:
        model: the robot's final model (locked, repaired).
        root: the URDF's original XML (the tensors before, their frames' orientations).
        repairs: the repairs (a measured one is kept as it is).

    Returns:
        The repairs with ``relative`` and ``joint`` set.
    """
    data = model.createData()
    q = pin.neutral(model)
    M = np.diag(pin.crba(model, data, q)).copy()
    links = {x.get("name"): x for x in root.findall("link")}
    out = []
    for r in repairs:
        fid = next((i for i, f in enumerate(model.frames)
                    if f.name == r.link and f.type == pin.FrameType.BODY), None)
        el = links.get(r.link)
        if r.relative is not None or fid is None or el is None:
            out.append(r)
            continue
        old = _tensor(el.find("inertial/inertia"))  # type: ignore[arg-type]
        origin = el.find("inertial/origin")
        rpy = [float(v) for v in (origin.get("rpy", "0 0 0") if origin is not None
                                  else "0 0 0").split()]
        R = pin.rpy.rpyToMatrix(*rpy)
        dI = R @ (balance_tensor(old)[0] - old) @ R.T
        J = pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)[3:]
        dM = np.abs(np.einsum("ij,ik,kj->j", J, dI, J))
        moved = np.abs(J).sum(axis=0) > 0
        if not np.any(moved):
            out.append(dataclasses.replace(r, relative=0.0))
            continue
        rel = np.where(moved & (M > 0), dM / np.where(M > 0, M, 1.0), -1.0)
        j = int(np.argmax(rel))
        name = next(str(model.names[k]) for k in range(1, model.njoints)
                    if model.joints[k].idx_v <= j < model.joints[k].idx_v + model.joints[k].nv)
        out.append(dataclasses.replace(r, relative=max(float(rel[j]), 0.0), joint=name))
    return out


def say_repairs(label: str, repairs: list[InertiaRepair]) -> None:
    """One warning per repaired link (what changed and by how much)."""
    for r in repairs:
        warnings.warn(f"{label}: {FLAG}: {r.line()}", stacklevel=3)
