"""Control laws, one per module, found by name through the registry
(:mod:`~fixedtime_robot.controllers.registry`).

>>> from fixedtime_robot.controllers import CONTROLLERS, make_controller
>>> sorted(CONTROLLERS)  # doctest: +SKIP
['computed-torque', 'computed-torque-integral', 'fixed-tsmc', 'fixed-tsmc-passivity', ...]

The interface is :class:`~fixedtime_robot.controllers.base.Controller`; a new law subclasses it
in its own module and is listed in the registry (recipe in ``docs/adding_a_controller.md``).
"""

from .base import Controller
from .registry import CONTROLLERS, make_controller, make_controller_from_bounds, register_controller

__all__ = ["Controller", "CONTROLLERS", "register_controller", "make_controller",
           "make_controller_from_bounds"]
