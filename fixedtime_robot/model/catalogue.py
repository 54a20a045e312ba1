"""The robots known by name: the bundled URDFs and example-robot-data's."""

from __future__ import annotations

import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

from ..exceptions import FixedTimeRobotError, RobotNotFoundError

__all__ = ["BundledRobot", "BUNDLED_ROBOTS", "list_robots", "example_robot_data_share",
           "bundled_urdf", "find_example_robot", "example_robot_names", "similar_robot_names",
           "loadable_alternative", "family_lock"]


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


def bundled_urdf(entry: BundledRobot) -> tuple[Path, tuple[str, ...]]:
    if entry.source == "fixedtime-robot":
        path = Path(str(resources.files("fixedtime_robot._urdf").joinpath(entry.urdf)))
        return path, ()
    share = example_robot_data_share()
    return share / "example-robot-data" / "robots" / entry.urdf, (str(share),)


def list_robots() -> list[BundledRobot]:
    """The robots known by name, in a stable order.

    Returns:
        The entries of :data:`BUNDLED_ROBOTS`.
    """
    return list(BUNDLED_ROBOTS.values())


def example_robot_names() -> list[str]:
    """Every name that loads by name from example-robot-data: the stems of its installed URDFs
    (``robots/*/urdf/*.urdf`` and ``robots/*/robots/*.urdf``), sorted, each once (the first
    file of a stem is the one :func:`find_example_robot` loads).

    Returns:
        The names; empty when example-robot-data is not installed.
    """
    try:
        robots = example_robot_data_share() / "example-robot-data" / "robots"
    except RobotNotFoundError:
        return []
    return sorted({p.stem for pattern in ("*/urdf/*.urdf", "*/robots/*.urdf")
                   for p in robots.glob(pattern)})


def find_example_robot(name: str) -> Path | None:
    """Any ``<name>.urdf`` in example-robot-data's installed robots."""
    try:
        robots = example_robot_data_share() / "example-robot-data" / "robots"
    except RobotNotFoundError:
        return None
    hits = sorted(robots.glob(f"*/urdf/{name}.urdf")) + sorted(robots.glob(f"*/robots/{name}.urdf"))
    return hits[0] if hits else None


def similar_robot_names(name: str, limit: int = 3) -> list[str]:
    """Other example-robot-data names a user who typed ``name`` may have meant, the names that
    start with ``name_``: ``name_robot`` first (``ur3`` is a bare description, ``ur3_robot``
    the arm), then the others ending in ``_robot``, then the rest.

    Args:
        name: the name given.
        limit: at most this many.

    Returns:
        The names, best first; empty when none (or example-robot-data is not installed).
    """
    names = [n for n in example_robot_names() if n.startswith(f"{name}_")]
    return sorted(names, key=lambda n: (n != f"{name}_robot", not n.endswith("_robot"),
                                        n))[:limit]


def loadable_alternative(name: str, load: Callable[[str], object]) -> str | None:
    """The first of :func:`similar_robot_names` that loads (``ur3``: ``ur3_robot``), or None.

    Args:
        name: the name that did not load.
        load: loads a name, raising :class:`~fixedtime_robot.exceptions.FixedTimeRobotError`
            when it cannot (its warnings are not shown).
    """
    for other in similar_robot_names(name):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                load(other)
                return other
            except FixedTimeRobotError:
                continue
    return None


def family_lock(path: Path, movable: set[str]) -> BundledRobot | None:
    """The bundled arm of the same family whose default lock an example-robot-data arm takes:
    one whose URDF is in the same description package (``so_arm_description``: ``so101`` like
    the bundled ``so100``, ``panda_collision`` like ``panda``) and whose locked joints
    (its gripper) are all movable joints of this one.

    Args:
        path: the example-robot-data URDF loaded by name.
        movable: the names of its movable joints.

    Returns:
        The bundled entry, or None (no family, or the family locks nothing).
    """
    package = path.parent.parent.name
    for entry in BUNDLED_ROBOTS.values():
        if entry.source == "example-robot-data" and entry.lock_joints and \
                Path(entry.urdf).parts[0] == package and set(entry.lock_joints) <= movable:
            return entry
    return None
