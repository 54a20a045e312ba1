r"""The same plant in MuJoCo: an independent check and a speed peer (optional ``.[bench]``).

:func:`mujoco_model` compiles a :class:`~fixedtime_robot.model.robots.Robot`'s URDF with MuJoCo so
that its rigid-body dynamics :math:`M(q)\ddot q + C(q,\dot q)\dot q + g(q) = \tau` are the ones
Pinocchio evaluates for the package, with generalized coordinates in the same order (MuJoCo's
``qpos``/``qvel`` of a hinge or slide joint is this package's ``q``/``v``, a continuous joint's
angle included).

MuJoCo's URDF import differs from the package's plant by default, and each difference is undone:

- **joint damping and friction** (``<dynamics damping friction>``) become ``dof_damping`` and
  ``dof_frictionloss`` (Panda's URDF has damping 0.003): set to 0; springs to 0;
- **joint limits** become limit constraints: disabled (``mjDSBL_LIMIT``), as are contacts and
  every other constraint (the bodies carry no geometry anyway: visuals and collisions are
  stripped before compiling, so no mesh is read);
- **gravity** is MuJoCo's default :math:`(0, 0, -9.81)`, as it cannot read the
  ``<fixedtime:gravity>`` element (the paper's arm uses 9.8): set to the Pinocchio model's;
- **rotor inertia** (``<drake:rotor_inertia>`` in a ``<transmission>``) is ignored: the
  Pinocchio model's ``armature`` is copied into ``dof_armature``;
- **fixed links are fused** into their parents (``fusestatic``, on by default for URDF). Kept
  on: Pinocchio also merges a fixed link's inertia into its parent body, so neither M nor the
  bias changes; only body frames disappear. Locked joints (Panda's fingers, locked at 0) are
  turned into fixed joints first, which is what Pinocchio's ``buildReducedModel`` does (a
  locked mimic follower at a non-zero offset has it folded into its origin);
- **inertias repaired** by ``--balance-inertia`` are written into the URDF MuJoCo compiles, as
  the same projection (its own ``balanceinertia`` averages instead); a massless leaf is left
  to ``boundinertia``;
- **zero-inertia point masses are refused** ("mass and inertia of moving bodies must be larger
  than mjMINVAL"): the paper's arm has two. The compiler's ``boundinertia`` raises every
  principal moment to at least ``boundinertia`` (default 1e-14 kg m^2 here). A body's inertia
  then moves by at most that much in the 2-norm, so every entry of M(q) moves by at most
  ``nbody * boundinertia`` (each joint axis is a unit vector), below 1e-13 for these arms
  relative to their M; arms whose moments are all larger are unchanged.

The integrator is MuJoCo's RK4 at the control period, with the torque applied through
``qfrc_applied`` (held over the step, as the package's sample-and-hold simulator does).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

from ..exceptions import FixedTimeRobotError, UnsupportedRobotError
from .inertia_repair import balance_link_inertias
from .locking import lock_positions
from .robots import Robot

__all__ = ["mujoco_model", "mass_matrix", "MuJoCoNotInstalledError"]


class MuJoCoNotInstalledError(FixedTimeRobotError, ImportError):
    """MuJoCo is needed and not installed (``pip install "fixedtime-robot[bench]"``)."""


def _mujoco() -> Any:
    try:
        import mujoco  # noqa: PLC0415
    except ImportError:
        raise MuJoCoNotInstalledError(
            "MuJoCo is not installed; install the optional extra: pip install -e \".[bench]\""
        ) from None
    return mujoco


def _stripped_urdf(robot: Robot, boundinertia: float) -> str:
    """The robot's URDF without geometry, extensions or locked joints, for MuJoCo's compiler."""
    root = ET.parse(robot.urdf_path).getroot()
    if robot.inertia_repairs:  # the tensors Pinocchio's plant has (the same projection)
        root = balance_link_inertias(root, robot.urdf_path)[0]
    at = lock_positions(robot.mimic_groups)
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    for joint in root.findall("joint"):
        if joint.get("name") in robot.locked_joints:
            _fold(joint, at.get(joint.get("name", ""), 0.0))  # a follower's m * 0 + o
            joint.set("type", "fixed")  # locked at 0, Pinocchio's neutral for these joints
            for el in joint.findall("mimic") + joint.findall("limit"):
                joint.remove(el)
    for el in list(root):
        if el.tag == "transmission" or el.tag.startswith("{") or el.tag == "mujoco":
            root.remove(el)
    ET.SubElement(ET.SubElement(root, "mujoco"), "compiler", fusestatic="true",
                  discardvisual="true", boundinertia=repr(float(boundinertia)))
    return ET.tostring(root, encoding="unicode")


def _fold(joint: ET.Element, q: float) -> None:
    """Move a joint locked at ``q`` [rad or m] (not 0) into its origin, so that fixed it
    places its child where the locked joint did."""
    if q == 0.0:
        return
    import pinocchio as pin

    origin = joint.find("origin")
    if origin is None:
        origin = ET.SubElement(joint, "origin")
    xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()])
    R = pin.rpy.rpyToMatrix(*[float(v) for v in origin.get("rpy", "0 0 0").split()])
    axis_el = joint.find("axis")
    axis = np.array([float(v) for v in (axis_el.get("xyz", "1 0 0") if axis_el is not None
                                        else "1 0 0").split()])
    axis /= np.linalg.norm(axis)
    if joint.get("type") == "prismatic":
        xyz = xyz + R @ axis * q
    else:
        R = R @ pin.AngleAxis(q, axis).matrix()
    origin.set("xyz", " ".join(repr(float(v)) for v in xyz))
    origin.set("rpy", " ".join(repr(float(v)) for v in pin.rpy.matrixToRpy(R)))


def mujoco_model(robot: Robot, *, dt: float = 1e-3, boundinertia: float = 1e-14) -> Any:
    """A MuJoCo model of the robot's true plant, integrated by RK4 at ``dt``.

    Args:
        robot: the loaded robot (its Pinocchio model gives armature and gravity).
        dt: RK4 step [s].
        boundinertia: lower bound on every body's principal moments [kg m^2] (needed by
            point masses; see the module docstring for its effect on M).

    Returns:
        The ``mujoco.MjModel``.

    Raises:
        MuJoCoNotInstalledError: MuJoCo is not installed.
        UnsupportedRobotError: MuJoCo's joints differ from the robot's (names or order).
    """
    mujoco = _mujoco()
    m = mujoco.MjModel.from_xml_string(_stripped_urdf(robot, boundinertia))
    names = [m.joint(i).name for i in range(m.njnt)]
    if names != robot.joint_names or m.nv != robot.n or m.nq != robot.n:
        raise UnsupportedRobotError(
            f"{robot.name}: MuJoCo's joints {names} (nq = {m.nq}) differ from the robot's "
            f"{robot.joint_names}; cannot compare the two plants"
        )
    m.dof_armature[:] = robot.armature
    m.dof_damping[:] = 0.0
    m.dof_frictionloss[:] = 0.0
    m.jnt_stiffness[:] = 0.0
    m.opt.gravity[:] = robot.gravity
    off = mujoco.mjtDisableBit
    m.opt.disableflags |= int(off.mjDSBL_CONSTRAINT | off.mjDSBL_LIMIT | off.mjDSBL_CONTACT)
    m.opt.integrator = int(mujoco.mjtIntegrator.mjINT_RK4)
    m.opt.timestep = float(dt)
    return m


def mass_matrix(m: Any, d: Any) -> np.ndarray:
    """The dense M(q) of MuJoCo data after ``mj_forward``, ``(nv, nv)``, armature included."""
    mujoco = _mujoco()
    out = np.zeros((m.nv, m.nv))
    try:
        mujoco.mj_fullM(m, d, out)  # MuJoCo >= 4
    except TypeError:
        mujoco.mj_fullM(m, out, d.qM)  # MuJoCo 3
    return out
