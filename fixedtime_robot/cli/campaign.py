"""``fixedtime-robot campaign ROBOT``: settling time against initial error over many initial
conditions, in batches, in local processes or on a Dask cluster: is it fixed time?"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from ..files.manifest import replace_result, touched
from ..files.outputs import check_output_dir
from ..sim.spec import RunSpec
from . import common

__all__ = ["add_parser", "campaign"]

SATURATION = {"both": (False, True), "off": (False,), "on": (True,)}
#: the files a campaign writes in its directory
FILES = ("campaign.md", "campaign.csv", "settling.png", "settling.npz", "campaign.json")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """``campaign``: the model group, the laws, the realism, the grid and the executor."""
    p = sub.add_parser("campaign", help="settling time against initial error (fixed time?)")
    common.add_model(p)
    common.add_laws(p)
    common.add_realism(p)
    common.add_payload(p)
    p.add_argument("--error-scales", default=None, metavar="A,B,...",
                   help="||e(0)|| magnitudes [rad], comma list, over the revolute joints "
                   "(prismatic joints start on their reference: radians and metres are not "
                   "added). Default: 0.01,0.1,1 and half the arm's smallest joint range "
                   "(the decades up to it; 0.01,0.1,1,1.5 on panda, 0.01,0.1,1,3.1 on "
                   "su2020_2dof; 0.01,...,100 on continuous joints). Every initial condition "
                   "is clipped to the joint limits (see --beyond-limits)")
    p.add_argument("--beyond-limits", action="store_true",
                   help="do not clip the initial conditions to the joint limits (Theorem 1's "
                   "setting: a plant with no joint stops, any initial error)")
    p.add_argument("--initial-conditions", type=common.INITIAL_CONDITIONS, default=200, metavar="N",
                   help="initial conditions per error scale (default 200)")
    p.add_argument("--saturation", choices=tuple(SATURATION), default="both",
                   help="off = no torque limits (Theorem 1's setting)")
    common.add_duration(p, "(default: the largest time a law states, Theorem 1's T or a "
                        "controller file's T_verified, plus --hold; 3 x Theorem 1's T plus "
                        "--hold with the torque limits on; at least that time plus one "
                        "period of the reference; 40 without one; every batch runs to it)")
    p.add_argument("--hold", type=common.HOLD, default=2.0,
                   help="the least time past the stated time in the default --duration [s] "
                   "(default 2)")
    p.add_argument("--chunk", type=common.CHUNK, default=2000,
                   help="trajectories per batched task")
    p.add_argument("--workers", type=common.POS_INT,
                   help="local processes (default: CPU count; at most 4 per CPU)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask distributed scheduler, e.g. tcp://127.0.0.1:8786")
    p.add_argument("--out", default="results/campaign", help="output directory")
    p.set_defaults(call=lambda a: campaign(
        common.run_spec(a), common.names(a.laws),
        error_scales=None if a.error_scales is None else
        common.error_scales(a.error_scales), inside_limits=not a.beyond_limits,
        initial_conditions=a.initial_conditions, saturation=SATURATION[a.saturation],
        duration=a.duration, hold=a.hold, chunk=a.chunk, workers=a.workers,
        scheduler=a.scheduler, out=a.out, progress=not a.no_progress))


def campaign(spec: RunSpec, laws: Sequence[str] | None, *,
             error_scales: Sequence[float] | None = None, inside_limits: bool = True,
             initial_conditions: int = 200, saturation: Sequence[bool] = (False, True),
             duration: float | None = None, hold: float = 2.0, chunk: int = 2000,
             workers: int | None = None, scheduler: str | None = None,
             out: str = "results/campaign", progress: bool = True) -> int:
    """Run the campaign, print its table and Theorem 1's T, write the files.

    Args:
        spec: the run whose initial state is varied (its law is ignored: ``laws`` run).
        laws: registry names (default: the arm's default law and the baselines).
        error_scales: ``||e(0)||`` [rad] (None: inside the joint ranges,
            :func:`~fixedtime_robot.analysis.campaign.default_error_scales`).
        inside_limits: clip the initial conditions to the joint limits.
        initial_conditions: initial conditions per scale.
        saturation: False: no torque limits; True: the URDF's.
        duration: how long each run lasts [s] (None: derived from the laws' T).
        hold: the least time past the stated time in the default horizon [s].
        chunk: trajectories per batched task.
        workers: local processes (default: CPU count).
        scheduler: a Dask scheduler address, or None.
        out: output directory.
        progress: a progress bar.

    Returns:
        0, or 130 when interrupted (the finished tasks are written).
    """
    from ..analysis.campaign import run_campaign
    from ..analysis.executor import check_scheduler
    check_output_dir(out, "--out", touched(out, FILES))
    if scheduler is not None:
        check_scheduler(scheduler)
    res = run_campaign(spec, controllers=laws, error_scales=error_scales,
                       inside_limits=inside_limits,
                       samples=initial_conditions, saturation=saturation, duration=duration,
                       hold=hold, chunk=chunk, workers=workers, scheduler=scheduler, out=out,
                       progress=progress)
    replace_result(out, res.files, "campaign", legacy=FILES)  # no plot of another campaign
    print((Path(out) / "campaign.md").read_text())
    for law, T in res.T_by_controller.items():
        kind = res.T_kind.get(law, "T_cert")
        print(f"{law}: {kind} = {T:.4g} s" + (" (Theorem 1)" if kind == "T_cert" else
                                              " (the controller file's verified settling)"))
    print("wrote " + ", ".join(str(p) for p in res.files))
    if res.interrupted:
        print(f"{common.PROG}: interrupted: saved the {res.tasks_done} of {res.tasks_total} tasks "
              f"finished in {out}", file=sys.stderr)
        return 130
    return 0
