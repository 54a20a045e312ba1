"""``fixedtime-robot robots``: the arms known by name, with DOF, source and effort limits;
``--all`` adds every robot example-robot-data installs, and whether it passes the URDF checks."""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from ..exceptions import FixedTimeRobotError
from ..files.progress import task
from . import common

__all__ = ["add_parser", "robots"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``robots``: ``--all``, ``--no-progress``."""
    p = sub.add_parser("robots", help="list the bundled robots (--all: every robot "
                       "example-robot-data installs)")
    p.add_argument("--all", action="store_true",
                   help="also every robot that loads by name from example-robot-data (any of "
                   "them works as ROBOT), with its DOF and whether it passes the URDF checks")
    p.add_argument("--balance-inertia", action="store_true",
                   help=common.HELP["--balance-inertia"] + "; here: load each one so")
    common.add_progress(p)
    p.set_defaults(call=lambda a: robots(every=a.all, balance_inertia=a.balance_inertia))


def robots(every: bool = False, balance_inertia: bool = False) -> int:
    """List the bundled robots with DOF, source and effort limits; with ``every``, then every
    robot example-robot-data installs, loaded and checked.

    Args:
        every: also list example-robot-data's robots.
        balance_inertia: load each with its non-physical inertias repaired (the count of
            repaired links is shown).

    Returns:
        0.
    """
    from ..model.catalogue import example_robot_names, list_robots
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
    if not every:
        print("(any robot of example-robot-data loads by name too: `fixedtime-robot robots "
              "--all` lists them)")
        return 0
    names = example_robot_names()
    print(f"\nexample-robot-data: {len(names)} robots by name ({'DOF':>3}, URDF checks)")
    print(f"{'name':<28} {'DOF':>3}  checks")
    rows, passed = [], 0
    with task("robots: loading example-robot-data", total=len(names), unit="robot") as bar:
        for name in names:
            with warnings.catch_warnings(record=True) as said:  # counted, not printed
                warnings.simplefilter("always")
                try:
                    r = load_robot(name, balance_inertia=balance_inertia)
                    fixed = len(r.inertia_repairs)
                    notes = [w for w in said if "--balance-inertia" not in str(w.message)]
                    rows.append(f"{name:<28} {r.n:>3}  pass" + (
                        f" ({fixed} link inertia{'s' if fixed > 1 else ''} repaired)"
                        if fixed else "") + (
                        f" ({len(notes)} warnings on loading, e.g. {notes[0].message})"
                        if notes else ""))
                    passed += 1
                except FixedTimeRobotError as exc:
                    rows.append(f"{name:<28} {'-':>3}  fail: {' '.join(str(exc).split())}")
            bar.update()
    print("\n".join(rows))
    print(f"{passed} of {len(names)} pass the URDF checks (fixed base, physical inertias"
          f"{' after --balance-inertia' if balance_inertia else ''}, a movable joint left "
          "after locking; mimic groups locked) and run as ROBOT")
    return 0
