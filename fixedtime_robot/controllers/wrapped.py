"""A law inside a wrapper that changes what goes in or comes out, and is the law otherwise.

The bench-side additions of a design for a realism profile wrap the law they were designed
with: :class:`~.friction_feedforward.FrictionFeedforward` (a nominal friction model in the
feedforward) and :class:`~.velocity_filter.VelocityFilter` (the controller's own low-pass on
the measured velocity). Every attribute a wrapper does not define is the law's (its gains,
layer, bounds, Theorem 1), so the simulators, the designs and the reports read it as the law.
"""

from __future__ import annotations

from typing import Any

from .base import Array, Controller

__all__ = ["WrappedLaw"]


class WrappedLaw(Controller):
    """The shared delegation of a wrapper (module docstring).

    Args:
        law: the law.
    """

    #: the key of :meth:`describe` in :attr:`params`
    key = "wrapper"

    def __init__(self, law: Controller) -> None:
        self.__dict__["law"] = law  # before anything: __getattr__ reads it
        self.name = law.name
        self.nominal, self.n = law.nominal, law.n

    def __getattr__(self, name: str) -> Any:
        return getattr(self.__dict__["law"], name)

    @property
    def s(self) -> Array:  # type: ignore[override]
        """The law's sliding variable of the last call."""
        return self.law.s

    @s.setter
    def s(self, value: Array) -> None:
        self.law.s = value

    def set_torque_limits(self, tau_max: Any) -> None:
        """The law's (saturation stays in the simulator)."""
        self.law.set_torque_limits(tau_max)

    def keep_rows(self, rows: Any) -> None:
        """The law's."""
        self.law.keep_rows(rows)

    def set_offset(self, offset: Any) -> None:
        """The law's."""
        self.law.set_offset(offset)

    def reset(self) -> None:
        """The law's."""
        self.law.reset()

    def describe(self) -> dict[str, Any]:
        """What the wrapper adds, JSON-ready (a subclass says)."""
        return {}

    @property
    def params(self) -> dict[str, Any]:
        """The law's gains and what the wrappers add, each under its :attr:`key`."""
        return {**self.law.params, self.key: self.describe()}

    def diagnostics(self) -> dict[str, Any]:
        """The law's figures."""
        return self.law.diagnostics()
