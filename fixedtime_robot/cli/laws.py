"""``fixedtime-robot laws [LAW]``: each registered law's gains, with their defaults, units and
ranges (read from the classes, :func:`~fixedtime_robot.controllers.gain_docs.law_gains`), and
the gains each scenario sets for it. ``--gain NAME=VALUE`` overrides any of them."""

from __future__ import annotations

import argparse
import shutil
import textwrap
from typing import Any

from ..exceptions import UnknownNameError
from . import common

__all__ = ["add_parser", "laws"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``laws``: an optional law name."""
    p = sub.add_parser("laws", help="each law's gains, their defaults and ranges (what --gain "
                       "takes)")
    p.add_argument("law", nargs="?", metavar="LAW", type=common.NAME,
                   help="one law (default: every registered law)")
    common.add_progress(p)
    p.set_defaults(call=lambda a: laws(a.law))


def _value(v: Any) -> str:
    """A default as ``--gain`` would take it."""
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, (list, tuple)):
        return ",".join(_value(x) for x in v)
    return "none" if v is None else str(v)


def _role(name: str) -> str:
    """Where the law is the default, if anywhere."""
    from ..sim.scenarios import PAPER_ROBOT, default_controllers

    if name == default_controllers("any-arm")[0]:
        return f" (the default on every arm but the paper's {PAPER_ROBOT})"
    if name == default_controllers(PAPER_ROBOT)[0]:
        return f" (the paper's law: the default on {PAPER_ROBOT})"
    return ""


def describe(name: str, width: int = 100) -> str:
    """One law's block: its summary, then one line per gain (default, meaning with units and
    range), then the gains each scenario sets for it.

    Raises:
        UnknownNameError: not a registered law.
    """
    from ..controllers.gain_docs import law_gains
    from ..controllers.registry import CONTROLLERS
    from ..sim.scenarios import SCENARIOS

    if name not in CONTROLLERS:
        raise UnknownNameError(f"unknown law '{name}'; one of {', '.join(CONTROLLERS)}")
    cls = CONTROLLERS[name]
    summary = (cls.__doc__ or "").strip().splitlines()[0].replace(" (module docstring)", "")
    lines = textwrap.wrap(f"{name}{_role(name)}: {summary} [{cls.__module__}]", width=width,
                          subsequent_indent="    ")
    gains = law_gains(name)
    col = max(len(f"{g}={_value(d)}") for g, d, _ in gains) + 2
    for g, d, doc in gains:
        head = f"  {g}={_value(d)}".ljust(col + 2)
        lines += textwrap.wrap(doc, width=width, initial_indent=head,
                               subsequent_indent=" " * (col + 2)) or [head.rstrip()]
    by_gains: dict[str, list[str]] = {}  # the scenarios that set the same gains, together
    for s in SCENARIOS.values():
        if s.controllers.get(name):
            given = ", ".join(f"{k}={_value(v)}" for k, v in s.controllers[name].items())
            by_gains.setdefault(given, []).append(s.name)
    sets = [f"{', '.join(names)}: {given}" for given, names in by_gains.items()]
    if sets:
        lines += textwrap.wrap("the scenarios set: " + "; ".join(sets), width=width,
                               initial_indent="  ", subsequent_indent="    ")
    return "\n".join(lines)


def laws(law: str | None = None) -> int:
    """Print one law's gains (or every registered law's), their defaults and ranges.

    Args:
        law: a registry name, or None for every law.

    Returns:
        0.

    Raises:
        UnknownNameError: ``law`` is not a registered law.
    """
    from ..controllers.registry import CONTROLLERS

    width = max(60, min(100, shutil.get_terminal_size((100, 24)).columns))
    blocks = [describe(name, width) for name in (list(CONTROLLERS) if law is None else [law])]
    print("\n".join(textwrap.wrap(
        "Gains as --gain NAME=VALUE takes them (a diagonal gain: one value or a comma list per "
        "joint), each with the law's default. A scenario's gains replace the defaults, a "
        "controller file's replace both, and --gain replaces any.", width=width)))
    for block in blocks:
        print()
        print(block)
    return 0
