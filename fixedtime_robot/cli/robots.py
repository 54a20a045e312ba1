"""``fixedtime-robot robots``: the arms known by name, with DOF, source and effort limits."""

from __future__ import annotations

import argparse

import numpy as np

from ..exceptions import FixedTimeRobotError

__all__ = ["add_parser", "robots"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``robots``: no options."""
    p = sub.add_parser("robots", help="list the bundled robots")
    p.set_defaults(call=lambda a: robots())


def robots() -> int:
    """List the bundled robots with DOF, source and effort limits.

    Returns:
        0.
    """
    from ..model.catalogue import list_robots
    from ..model.robots import load_robot

    print(f"{'name':<28} {'DOF':>3}  {'source':<18} effort limits [N m]  description")
    for entry in list_robots():
        try:
            r = load_robot(entry.name)
            lim = ", ".join("none" if not np.isfinite(x) else f"{x:g}" for x in r.effort_limit)
            dof = str(r.n)
        except FixedTimeRobotError as exc:
            lim, dof = f"unavailable: {exc}", "?"
        locked = f" (locked: {', '.join(entry.lock_joints)})" if entry.lock_joints else ""
        print(f"{entry.name:<28} {dof:>3}  {entry.source:<18} [{lim}]  {entry.description}"
              f"{locked}")
    return 0
