"""``fixedtime-robot compare ROBOT``: several laws on one scenario, the same plant, nominal model
and bounds; a metrics table (Markdown, CSV) and overlaid figures."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ..files.manifest import replace_result, touched
from ..files.outputs import check_output_dir
from ..sim.spec import RunSpec
from . import common

__all__ = ["add_parser", "compare"]

#: the tables and figures of a comparison, and each law's result in its own folder
TABLES = ("metrics.md", "metrics.csv", "errors.png", "torques.png")
RESULT = ("result.npz", "result.json")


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
    from ..controllers.registry import CONTROLLERS
    from ..sim.scenarios import default_controllers

    out_dir = Path(out or f"results/compare-{spec.robot_name}-{spec.scenario or 'default'}")
    # the laws' folders, and (in a directory written before manifests) any registered law's
    legacy = (*TABLES, *(f"{law}/{name}" for law in CONTROLLERS for name in RESULT))
    check_output_dir(out_dir, "--out", touched(out_dir, (
        *TABLES, *(f"{law}/{name}" for law in (laws or default_controllers(spec.robot_name))
                   for name in RESULT), *legacy)))
    cmp_ = compare_laws(spec, laws, out=out_dir, error_bound=max_error)
    # the whole comparison: a law folder of a previous one that this one did not run goes
    replace_result(out_dir, [*(out_dir / law / name for law in cmp_.results for name in RESULT),
                             *cmp_.files], "compare", legacy=legacy)
    if cmp_.interrupted:
        print(f"{common.PROG}: interrupted: saved the runs computed so far "
              f"({', '.join(cmp_.results)}) in {out_dir}", file=sys.stderr)
        return 130
    print(f"{cmp_.robot} / {cmp_.scenario}")
    print(cmp_.conditions().rstrip())
    print(cmp_.table())
    print("gains:\n" + "".join(f"- {law}: {how}\n" for law, how in cmp_.tuning.items()).rstrip())
    print("wrote " + ", ".join(str(p) for p in cmp_.files))
    return 0 if all(r.ok for r in cmp_.results.values()) else 1


