"""The package's errors: one root, each also derived from the fitting builtin.

Catch :class:`FixedTimeRobotError` to handle every error this package raises on bad input; catch
the builtin (``ValueError``, ``FileNotFoundError``, ...) where that reads better.
"""

from __future__ import annotations

__all__ = [
    "FixedTimeRobotError",
    "RobotNotFoundError",
    "URDFParseError",
    "UnsupportedRobotError",
    "NonPhysicalInertiaError",
    "InvalidGainError",
    "InvalidBoundError",
    "InvalidArgumentError",
    "UnknownNameError",
    "ResultNotFoundError",
    "CorruptResultError",
    "OutputPathError",
    "InfeasibleReferenceError",
]


class FixedTimeRobotError(Exception):
    """Root of every error raised by fixedtime_robot on bad input."""


class RobotNotFoundError(FixedTimeRobotError, FileNotFoundError):
    """A URDF file, or a bundled robot name, that cannot be found."""


class URDFParseError(FixedTimeRobotError, ValueError):
    """A URDF that the parser rejects (malformed XML, missing link, missing limits, ...)."""


class UnsupportedRobotError(FixedTimeRobotError, ValueError):
    """A robot this package cannot control: floating base, no movable joint, mimic joint."""


class NonPhysicalInertiaError(FixedTimeRobotError, ValueError):
    """A link whose inertia is not physical: negative mass, bad tensor, massless moving leaf."""


class InvalidGainError(FixedTimeRobotError, ValueError):
    """A controller gain outside its valid range."""


class InvalidBoundError(FixedTimeRobotError, ValueError):
    """A model bound (m1, m2, c, b0, b1, b2, ...) outside its valid range, e.g. c >= 1."""


class InvalidArgumentError(FixedTimeRobotError, ValueError):
    """Any other argument outside its valid range (dt, duration, shapes, ...)."""


class UnknownNameError(FixedTimeRobotError, LookupError):
    """A controller, scenario or robot name that is not registered."""

    def __str__(self) -> str:  # LookupError would quote the message like a KeyError
        return str(self.args[0]) if self.args else ""


class ResultNotFoundError(FixedTimeRobotError, FileNotFoundError):
    """A result directory without a saved result."""


class CorruptResultError(ResultNotFoundError):
    """A result whose files are damaged, truncated, mismatched or of the wrong shape."""


class OutputPathError(FixedTimeRobotError, OSError):
    """An output path that cannot be written (a file where a directory must go, read-only...)."""

    def __str__(self) -> str:  # OSError would format (errno, strerror) pairs
        return str(self.args[0]) if self.args else ""


class InfeasibleReferenceError(FixedTimeRobotError, ValueError):
    """A reference the robot cannot follow: it needs more torque, torque rate, velocity or
    range than the robot's envelope allows (:mod:`~fixedtime_robot.sim.feasibility`)."""
