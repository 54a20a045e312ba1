"""Robust approximate fixed-time terminal sliding-mode control (Su, Zheng, Mercorelli 2020) for
any URDF arm.

The names a user needs are here; each is imported on first use, so ``import fixedtime_robot``
stays cheap and changes no global state (matplotlib backend, warnings, logging).

>>> import fixedtime_robot as ftr
>>> run = ftr.build_run("su2020_2dof", "paper-A", duration=1.0)   # doctest: +SKIP
>>> result = run.simulate()                                       # doctest: +SKIP
>>> fig = result.plot()                                           # doctest: +SKIP
>>> result.play()                                                 # doctest: +SKIP
"""

from __future__ import annotations

from importlib import import_module, metadata
from typing import TYPE_CHECKING, Any

try:
    __version__: str = metadata.version("fixedtime-robot")
except metadata.PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"

#: public name -> module that defines it
_LAZY: dict[str, str] = {
    "load_robot": "model.robots",
    "list_robots": "model.catalogue",
    "Robot": "model.robots",
    "RunSpec": "sim.spec",
    "build_run": "sim.build",
    "SCENARIOS": "sim.scenarios",
    "simulate": "sim.simulator",
    "SimulationResult": "sim.results",
    "compare": "analysis.comparison",
    "estimate_bounds": "bounds",
    "Bounds": "bounds",
    "make_controller": "controllers",
    "CONTROLLERS": "controllers",
    "Waypoints": "trajectories",
    "TaskWaypoints": "model.taskspace",
    "to_joint_reference": "model.ik",
}
#: public submodule -> where it lives
_SUBMODULES: dict[str, str] = {"trajectories": "trajectories", "disturbances": "model.disturbances"}

__all__ = [
    "__version__", "load_robot", "list_robots", "Robot", "RunSpec", "build_run", "SCENARIOS",
    "simulate", "SimulationResult", "compare", "estimate_bounds", "Bounds", "make_controller",
    "CONTROLLERS", "Waypoints", "TaskWaypoints", "to_joint_reference", "trajectories",
    "disturbances",
]

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from . import trajectories
    from .analysis.comparison import compare
    from .bounds import Bounds, estimate_bounds
    from .controllers.registry import CONTROLLERS, make_controller
    from .model import disturbances
    from .model.catalogue import list_robots
    from .model.ik import to_joint_reference
    from .model.robots import Robot, load_robot
    from .model.taskspace import TaskWaypoints
    from .sim.build import build_run
    from .sim.results import SimulationResult
    from .sim.scenarios import SCENARIOS
    from .sim.simulator import simulate
    from .sim.spec import RunSpec
    from .trajectories import Waypoints


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
    elif name in _SUBMODULES:
        value = import_module(f".{_SUBMODULES[name]}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
