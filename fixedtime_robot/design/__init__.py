"""Gains from a target time:

- :mod:`~fixedtime_robot.design.target`: :func:`design`, the dispatch;
- :mod:`~fixedtime_robot.design.fixed_time`: the fixed-time laws' Theorem-1 search;
- :mod:`~fixedtime_robot.design.baselines`: the baselines' own bounds;
- :mod:`~fixedtime_robot.design.common`: the laws tuned, the refusal, rounding.
"""

from .baselines import BaselineDesign
from .common import BASELINE_LAWS, FIXED_TIME_LAWS, InfeasibleTargetError
from .fixed_time import Design
from .target import design

__all__ = ["design", "Design", "BaselineDesign", "InfeasibleTargetError", "FIXED_TIME_LAWS",
           "BASELINE_LAWS"]
