"""``fixedtime-robot compare ROBOT``: several laws on one scenario, the same plant, nominal model
and bounds; a metrics table (Markdown, CSV) and overlaid figures."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ..files.outputs import check_output_dir
from ..sim.spec import RunSpec
from . import common

__all__ = ["add_parser", "compare"]


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``compare``: the model group, the laws, given bounds, the motion, the realism."""
    p = sub.add_parser("compare", help="several controllers on one scenario, same plant")
    common.add_run(p, several=True)
    p.add_argument("--out", help="output directory (default results/compare-ROBOT-SCENARIO)")
    p.set_defaults(call=lambda a: compare(common.run_spec(a), common.names(a.laws), out=a.out,
                                          max_error=a.max_error))


def compare(spec: RunSpec, laws: Sequence[str] | None = None, *, out: str | None = None,
            max_error: float = 1e3) -> int:
    """Run ``laws`` on the spec's run and write the comparison.

    Args:
        spec: the run (its law is ignored).
        laws: registry names (default: both Fixed TSMC laws and the baselines, and on arms
            other than the paper's computed torque with integral action). Every law runs
            under the same realism: the one given, else the controller file's profile.
        out: output directory (default ``results/compare-ROBOT-SCENARIO``).
        max_error: stop a run, as diverged, once ``||e||`` exceeds this [rad].

    Returns:
        0 when every run succeeded, 1 when one diverged, 130 when interrupted.
    """
    from ..analysis.comparison import compare as compare_laws
    out_dir = check_output_dir(out or f"results/compare-{spec.robot_name}-"
                               f"{spec.scenario or 'default'}", "--out")
    cmp_ = compare_laws(spec, laws, out=out_dir, error_bound=max_error)
    if cmp_.interrupted:
        print(f"{common.PROG}: interrupted: saved the runs computed so far "
              f"({', '.join(cmp_.results)}) in {out_dir}", file=sys.stderr)
        return 130
    print(f"{cmp_.robot} / {cmp_.scenario}")
    print(cmp_.conditions().rstrip())
    print(cmp_.table())
    print("wrote " + ", ".join(str(p) for p in cmp_.files))
    return 0 if all(r.ok for r in cmp_.results.values()) else 1


