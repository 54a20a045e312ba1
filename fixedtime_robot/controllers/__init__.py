"""Control laws, one per module, found by name through a registry.

>>> from fixedtime_robot.controllers import CONTROLLERS, make_controller
>>> sorted(CONTROLLERS)  # doctest: +SKIP
['computed-torque', 'fixed-tsmc', 'ftsmc', 'tsmc']

To add a law, subclass :class:`Controller` in a new module and decorate it with
:func:`register_controller` (recipe in ``docs/adding_a_controller.md``).
"""

from __future__ import annotations

from typing import Any

from ..dynamics import Dynamics
from ..exceptions import InvalidGainError, UnknownNameError
from .base import Controller

__all__ = ["Controller", "CONTROLLERS", "register_controller", "make_controller"]

#: name -> controller class
CONTROLLERS: dict[str, type[Controller]] = {}


def register_controller(cls: type[Controller]) -> type[Controller]:
    """Class decorator: register a controller under ``cls.name``.

    Args:
        cls: the controller class.

    Returns:
        ``cls``, unchanged.

    Raises:
        ValueError: if the name is taken by another class.
    """
    other = CONTROLLERS.get(cls.name)
    if other is not None and other is not cls:
        raise ValueError(f"controller name {cls.name!r} is already registered by {other}")
    CONTROLLERS[cls.name] = cls
    return cls


def make_controller(name: str, nominal: Dynamics, **gains: Any) -> Controller:
    """Build a registered controller.

    Args:
        name: registry name, e.g. ``"fixed-tsmc"``.
        nominal: the nominal model.
        **gains: the law's gains (see each class).

    Returns:
        The controller.

    Raises:
        UnknownNameError: unknown name.
        InvalidGainError: a gain out of range, or a gain the law does not take.
    """
    try:
        cls = CONTROLLERS[name]
    except KeyError:
        raise UnknownNameError(
            f"unknown controller {name!r}; choose one of {', '.join(sorted(CONTROLLERS))}"
        ) from None
    try:
        return cls(nominal, **gains)
    except TypeError as exc:
        raise InvalidGainError(f"{name}: {exc}") from None


# Register the bundled laws (import order = listing order).
from . import computed_torque, fixed_tsmc, ftsmc, tsmc  # noqa: E402, F401
