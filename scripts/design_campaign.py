"""Design gains for short targets on four arms, then check each design on 10^3 initial errors
with the torque limits on (and off), at the file's control period."""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from fixedtime_robot.analysis.campaign import run_campaign
from fixedtime_robot.design.common import InfeasibleTargetError
from fixedtime_robot.design.target import design

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: (robot, law, targets): the paper's arm with the paper's law; arms without rotor inertia with
#: the default law (the metric form) at issue 20's short target and at 5 s
ARMS = (("su2020_2dof", "fixed-tsmc", (2.0, 5.0, 10.0)),
        ("panda", "fixed-tsmc-metric", (2.0, 5.0)),
        ("xarm7", "fixed-tsmc-metric", (2.0,)),
        ("ur5", "fixed-tsmc-metric", (2.0,)))


def check(robot: str, law: str, T: float, *, max_initial_error: float, samples: int,
          bound_samples: int, workers: int, out: Path,
          verify_samples: int = 200) -> dict[str, Any]:
    """``design ROBOT --T T``, then campaigns with its controller file, with the URDF's torque
    limits on (the bench) and off (Theorem 1's setting).

    Each campaign draws ``samples`` initial errors on each of the spheres ||e(0)|| = E, E/10,
    E/100, E/1000 (E = ``max_initial_error``), runs to the time the file states plus 1 s
    (ending once all have stayed within the law's delta for 1 s) and measures the time to stay
    within delta.

    Returns:
        One row: the design (or its refusal), the file's T_cert, T_verified, N and epsilon,
        and each campaign's largest settling time, diverged and unsettled counts.
    """
    row: dict[str, Any] = {"robot": robot, "law": law, "target": T,
                           "covered": max_initial_error}
    try:
        d = design(robot, T, law=law, max_initial_error=max_initial_error,
                   bound_samples=bound_samples, verify_samples=verify_samples)
    except InfeasibleTargetError as exc:
        row["refused"] = str(exc)
        if exc.largest_error is None:
            return row
        # the range this target does cover, as design names it: checked the same way
        max_initial_error = row["covered"] = exc.largest_error
        d = design(robot, T, law=law, max_initial_error=max_initial_error,
                   bound_samples=bound_samples, verify_samples=verify_samples)
    path = d.controller_file.save(out / f"{robot}-{T:g}.json")
    scales = [max_initial_error * 10.0 ** -j for j in (3, 2, 1, 0)]
    v = d.verification or {}
    row.update(gains={k: d.gains[k] for k in ("k", "K1", "K2", "kappa0", "K0") if k in d.gains},
               T_cert=d.T, Ts=d.Ts, Te=d.Te, premise=v.get("premise_held"),
               T_verified=v.get("max_settling"), N=v.get("draws"), epsilon=v.get("epsilon"),
               met_by=d.met_by, effort=d.effort, binding=d.binding)
    for sat in (True, False):
        res = run_campaign(robot, controllers=[law], error_scales=scales, samples=samples,
                           saturation=(sat,), hold=1.0, workers=workers, controller_file=path)
        cells = [c for c in res.cells if c.controller == law]
        settled = np.concatenate([c.settled for c in cells])
        row["on" if sat else "off"] = dict(
            duration=res.duration, trajectories=sum(c.samples for c in cells),
            diverged=sum(c.n_diverged for c in cells),
            unsettled=sum(c.n_unsettled for c in cells),
            max_settling=float(settled.max()) if settled.size else float("nan"))
    on = row["on"]
    row["ok"] = (on["diverged"] == 0 and on["unsettled"] == 0 and on["max_settling"] < T
                 and row["off"]["diverged"] == 0)
    return row


def _gains(g: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {np.round(v, 3).tolist() if isinstance(v, list) else f'{v:.4g}'}"
                     for k, v in g.items())


def table(rows: list[dict[str, Any]]) -> str:
    """The Markdown table of the rows."""
    head = ("<!-- table: design/campaign -->\n"
            "| arm / law | target [s] | covered \\|\\|e(0)\\|\\| [rad] | gains | "
            "T_cert = Ts + Te [s] (premise held) | T_verified [s] (N, epsilon) | met by | "
            "limits on: largest settling [s], diverged / unsettled of | limits off: largest "
            "settling [s], diverged / unsettled |\n" + "|---" * 9 + "|")
    body = []
    for r in rows:
        arm = f"{r['robot']} / {r['law']}"
        if "gains" not in r:
            body.append(f"| {arm} | {r['target']:g} | | refused: {r['refused']} | | | | | |")
            continue
        on, off = r["on"], r["off"]
        body.append(
            f"| {arm} | {r['target']:g} | {r['covered']:g} | {_gains(r['gains'])} | "
            f"{r['T_cert']:.3f} = {r['Ts']:.3f} + {r['Te']:.3f} "
            f"({'yes' if r['premise'] else 'no'}) | {r['T_verified']:.3f} ({r['N']}, "
            f"{r['epsilon']:.3g}) | {r['met_by']} | {on['max_settling']:.3f}, "
            f"{on['diverged']} / {on['unsettled']} of {on['trajectories']} | "
            f"{off['max_settling']:.3f}, {off['diverged']} / {off['unsettled']} |")
    return head + "\n" + "\n".join(body)


def section(rows: list[dict[str, Any]], args: argparse.Namespace, wall: float) -> str:
    """The generated part of ``docs/design.md``."""
    n = sum(r[k]["trajectories"] for r in rows for k in ("on", "off") if k in r)
    bad = [r for r in rows if "ok" in r and not r["ok"]]
    refused = [r for r in rows if "refused" in r]
    verdict = ("Every trajectory of every design settled before its target."
               if not bad else f"{len(bad)} design(s) let a trajectory miss its target.")
    for r in refused:
        verdict += (f"\n\n{r['robot']} at {r['target']:g} s over {args.max_initial_error:g} rad "
                    f"was refused, in one line: \"{r['refused']}\"")
        if "gains" in r:
            verdict += (f" Its row is the design over the range it names "
                        f"(||e(0)|| <= {r['covered']:g} rad), checked the same way.")
    return f"""Generated by `nice -n 10 python scripts/design_campaign.py --docs` ({wall:.0f} s on
this machine, {args.workers} worker(s); bound samples {args.bound_samples}). For each arm and
target, `design ROBOT --T T --max-initial-error {args.max_initial_error:g}` chose the gains at
dt = 1 ms and verified them on the bench's terms (the URDF's torque limits on, 2n corners
and N = {args.verify_samples} independent draws; the file states T_cert and whether its
premise held, T_verified, N and epsilon, the failure probability that 0 failures in N draws
bound at confidence 0.999).
Then two campaigns with that controller file, one with the URDF's torque limits on and one
without, drew {args.samples} initial errors on each of the spheres
||e(0)|| = {args.max_initial_error:g} x 10^-3 ... {args.max_initial_error:g} rad (four
decades, {4 * args.samples} per target and setting; up to a smaller range where `design`
names one), at rest relative to the reference, under the 1 ms hold, to the file's stated time
+ 1 s (the campaign's default horizon). {n} trajectories in all.
{verdict}

{table(rows)}
"""


def write_section(doc: Path, text: str) -> None:
    """Replace the text between the design-campaign markers of ``doc``."""
    start, end = "<!-- design-campaign:start -->", "<!-- design-campaign:end -->"
    old = doc.read_text()
    pattern = re.compile(re.escape(start) + ".*?" + re.escape(end), re.S)
    if not pattern.search(old):
        raise SystemExit(f"{doc} has no {start} ... {end} markers")
    doc.write_text(pattern.sub(lambda _: f"{start}\n{text}{end}", old))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--initial-conditions", type=int, dest="samples", default=250,
                   help="initial errors per decade")
    p.add_argument("--max-initial-error", type=float, default=1.0, help="E [rad]")
    p.add_argument("--bound-samples", type=int, default=4096)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--verify-samples", type=int, default=200,
                   help="independent draws of each design's verification (design's default)")
    p.add_argument("--targets", help="comma list of targets [s] for every arm (default: each "
                   "arm's own, ARMS)")
    p.add_argument("--arms", help="comma list of the arms of ARMS to run (default: all)")
    p.add_argument("--docs", action="store_true", help="write its section of docs/design.md")
    p.add_argument("--table", type=Path, help="also write the table (its rows, the docs' "
                   "columns) to this Markdown file")
    args = p.parse_args(argv)
    arms = [a for a in ARMS if not args.arms or a[0] in args.arms.split(",")]
    if args.arms and (unknown := set(args.arms.split(",")) - {a[0] for a in ARMS}):
        p.error(f"--arms: {', '.join(sorted(unknown))} not in {', '.join(a[0] for a in ARMS)}")
    if args.docs and len(arms) < len(ARMS):
        p.error("--docs writes the whole table: run it without --arms")
    targets = [float(t) for t in args.targets.split(",")] if args.targets else None
    t0 = time.perf_counter()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for robot, law, arm_targets in arms:
            for T in (targets or arm_targets):
                r = check(robot, law, T, max_initial_error=args.max_initial_error,
                          samples=args.samples, bound_samples=args.bound_samples,
                          workers=args.workers, out=Path(tmp),
                          verify_samples=args.verify_samples)
                rows.append(r)
                note = f"refused: {r['refused']}; " if "refused" in r else ""
                print(f"{robot} / {law} at T = {T:g} s: {note}" + (
                    "" if "gains" not in r else
                    f"up to {r['covered']:g} rad: {_gains(r['gains'])}; T_cert = "
                    f"{r['T_cert']:.4g} s (premise held: {r['premise']}), T_verified = "
                    f"{r['T_verified']:.4g} s (N = {r['N']}, epsilon = {r['epsilon']:.3g}), met "
                    f"by {r['met_by']}; limits on: {r['on']['trajectories']} trajectories, "
                    f"largest settling {r['on']['max_settling']:.3f} s, "
                    f"{r['on']['diverged']} diverged, {r['on']['unsettled']} unsettled; limits "
                    f"off: largest settling {r['off']['max_settling']:.3f} s, "
                    f"{r['off']['diverged']} diverged, {r['off']['unsettled']} unsettled"
                    + ("" if r["ok"] else "  <-- FAILS")), flush=True)
    wall = time.perf_counter() - t0
    print(f"{wall:.0f} s")
    if args.table:
        args.table.write_text(table(rows) + "\n")
    if args.docs:
        write_section(DOCS / "design.md", section(rows, args, wall))
        print(f"wrote {DOCS / 'design.md'}")
    return 0 if all(r.get("ok", True) for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
