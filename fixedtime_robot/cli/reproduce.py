"""``fixedtime-robot reproduce``: the paper's runs A-E and X, its figures and a report of its
claims."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..files.manifest import replace_result, touched
from ..files.outputs import check_output_dir
from . import common

__all__ = ["add_parser", "reproduce"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``reproduce``: the output directory and the realism."""
    p = sub.add_parser("reproduce", help="the paper's runs A-E and X, figures and report")
    p.add_argument("--out", default="results/reproduction", help="output directory")
    common.add_realism(p)
    common.add_progress(p)
    p.set_defaults(call=lambda a: reproduce(a.out, realism=common.realism(a)))


def reproduce(out: str, *, realism: Any = None) -> int:
    """Runs A-E and X with the paper's figures and a report of its claims.

    Args:
        out: output directory.
        realism: a :class:`~fixedtime_robot.sim.realism.Realism`, or None (ideal).

    Returns:
        0.
    """
    from ..analysis.reproduction import reproduce as reproduce_runs

    check_output_dir(out, "--out", touched(out, ()))
    rep = reproduce_runs(out, progress=lambda label: print(label, flush=True), realism=realism)
    replace_result(out, rep.files, "reproduce")  # no file of another result left beside it
    for c in rep.claims:
        print(f"[{'holds' if c.holds else 'FAILS'}] {c.text}: {c.measured}")
    print(f"wrote {len(rep.files)} files into {out} (report: {Path(out) / 'report.md'})")
    return 0
