"""The registry of backends: every robot the loop can drive, by name.

The bundled backends are listed here, one module each: :mod:`.plants` (``sim``, ``mujoco``),
:mod:`.franka` (``franka``, ``pip install -e ".[franka]"``), :mod:`.ur` (``ur``,
``pip install -e ".[ur]"``) and :mod:`.ros2` (``ros2``, ``pip install -e ".[ros2]"``). A
driver is imported only when its backend is made, so the base install needs none. A backend
of your own joins with :func:`register_backend` (recipe in ``docs/hardware.md``).

A factory takes the :class:`~fixedtime_robot.sim.build.Run` the controller file built (the arm,
its start, its period, its realism) and the backend's options (``host`` and the backend's own),
and returns an unconnected :class:`~fixedtime_robot.hardware.backend.Backend`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..exceptions import InvalidArgumentError, UnknownNameError
from ..sim.build import Run
from . import franka, plants, ros2, ur
from .backend import Backend

__all__ = ["BACKENDS", "BackendEntry", "register_backend", "make_backend"]

Factory = Callable[..., Backend]


@dataclass(frozen=True)
class BackendEntry:
    """One registered backend.

    Attributes:
        name: the registry name (``--backend NAME``).
        factory: ``factory(run, host=..., **options) -> Backend``.
        summary: one line for ``--help``.
        needs_host: it talks to a robot at ``--host``.
        options: the keyword options the factory takes besides ``host``.
    """

    name: str
    factory: Factory
    summary: str
    needs_host: bool = False
    options: tuple[str, ...] = ()


#: name -> entry, in listing order: the bundled backends, then any registered later
BACKENDS: dict[str, BackendEntry] = {
    e.name: e for e in (
        BackendEntry("sim", plants.sim_from_run,
                     "the package's own plant (RK4), with --realism profiles", False,
                     ("realism",)),
        BackendEntry("mujoco", plants.mujoco_from_run,
                     "the same URDF in MuJoCo (pip install -e \".[bench]\")"),
        BackendEntry("franka", franka.franka_from_run,
                     "a Franka (FR3) through pylibfranka at 1 kHz (pip install -e \".[franka]\")",
                     True, franka.OPTIONS),
        BackendEntry("ur", ur.ur_from_run,
                     "a UR e-Series through ur_rtde directTorque at 500 Hz "
                     "(pip install -e \".[ur]\")", True, ur.OPTIONS),
        BackendEntry("ros2", ros2.ros2_from_run,
                     "an arm behind ros2_control's topics: JointState in, "
                     "JointGroupEffortController out, paced by the states "
                     "(pip install -e \".[ros2]\")", False, ros2.OPTIONS),
    )
}


def register_backend(name: str, summary: str, *, needs_host: bool = False,
                     options: tuple[str, ...] = ()) -> Callable[[Factory], Factory]:
    """Decorator: register a backend factory under ``name``.

    Args:
        name: the registry name.
        summary: one line for ``--help``.
        needs_host: it needs ``--host``.
        options: the keyword options the factory takes besides ``host``.

    Returns:
        The decorator (it returns the factory unchanged).

    Raises:
        ValueError: the name is taken by another factory.
    """
    def add(factory: Factory) -> Factory:
        other = BACKENDS.get(name)
        if other is not None and other.factory is not factory:
            raise ValueError(f"backend name {name!r} is already registered by {other.factory}")
        BACKENDS[name] = BackendEntry(name, factory, summary, needs_host, options)
        return factory

    return add


def make_backend(name: str, run: Run, *, host: str | None = None, **options: Any) -> Backend:
    """Build a registered backend for a run (unconnected).

    Args:
        name: registry name.
        run: what the controller file built.
        host: the robot's address (backends that talk to a robot).
        **options: the backend's own options (None values are dropped).

    Returns:
        The backend.

    Raises:
        UnknownNameError: no such backend.
        InvalidArgumentError: a missing host, an option the backend does not take, or a
            period that is not the one the controller file was designed for.
    """
    if name not in BACKENDS:
        raise UnknownNameError(f"unknown backend {name!r}; choose one of {', '.join(BACKENDS)}")
    entry = BACKENDS[name]
    given = {k: v for k, v in options.items() if v is not None}
    bad = sorted(set(given) - set(entry.options))
    if bad:
        raise InvalidArgumentError(
            f"the {name} backend takes no {', '.join(bad)}"
            + (f"; its options are {', '.join(entry.options)}" if entry.options else ""))
    if entry.needs_host and not host:
        raise InvalidArgumentError(f"the {name} backend needs --host (the robot's address)")
    if not entry.needs_host and host:
        raise InvalidArgumentError(f"the {name} backend runs here and takes no --host")
    backend = entry.factory(run, **({"host": host} if entry.needs_host else {}), **given)
    if not np.isclose(backend.period, run.dt, rtol=1e-9, atol=0.0):
        raise InvalidArgumentError(
            f"the {name} backend runs at {backend.period * 1e3:g} ms, the controller file was "
            f"designed for dt = {run.dt * 1e3:g} ms; design it again with --dt {backend.period:g}")
    if backend.n != run.robot.n:
        raise InvalidArgumentError(f"the {name} backend drives {backend.n} joints, "
                                   f"{run.robot.name} has {run.robot.n}")
    return backend
