"""From the simulator to the robot: the real-time loop and the robot backends.

- :mod:`~fixedtime_robot.hardware.backend`: the protocol a backend implements
  (``read_state``, ``write_torque``, what the robot adds, its period and limits);
- :mod:`~fixedtime_robot.hardware.registry`: every backend by name;
- :mod:`~fixedtime_robot.hardware.plants`: ``sim`` (the package's plant, with realism) and
  ``mujoco``;
- :mod:`~fixedtime_robot.hardware.franka`: ``franka`` (pylibfranka, ``.[franka]``);
- :mod:`~fixedtime_robot.hardware.ur`: ``ur`` (ur_rtde, ``.[ur]``);
- :mod:`~fixedtime_robot.hardware.loop`: the loop and the safe stop;
- :mod:`~fixedtime_robot.hardware.record`: the record of a run (``simulate``'s format);
- :mod:`~fixedtime_robot.hardware.safety`: limiters, watchdog, safe stop;
- :mod:`~fixedtime_robot.hardware.timing`: pacing and the timing report;
- :mod:`~fixedtime_robot.hardware.session`: from a controller file to a run
  (:func:`run_robot`, :func:`dry_run`);
- :mod:`~fixedtime_robot.hardware.franky_sim`: a franky-sim launcher for the franka backend.

No driver is imported until its backend connects.
"""

from __future__ import annotations

from typing import Any

__all__ = ["run_robot", "dry_run", "run_loop", "make_backend", "register_backend", "BACKENDS",
           "SafetyLimits", "RobotRun"]

_LAZY = {"run_robot": "session", "dry_run": "session", "run_loop": "loop", "RobotRun": "record",
         "make_backend": "registry", "register_backend": "registry", "BACKENDS": "registry",
         "SafetyLimits": "safety"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from importlib import import_module

        return getattr(import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
