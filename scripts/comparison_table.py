"""Write docs/comparison.md: every law head to head on four arms, four conditions, best in bold."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import Future, ProcessPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from fixedtime_robot.analysis.executor import die_with_parent
from fixedtime_robot.controllers.controller_file import ControllerFile
from fixedtime_robot.design.common import InfeasibleTargetError
from fixedtime_robot.design.target import design
from fixedtime_robot.design.verify import THREADS, verification_horizon, verification_set
from fixedtime_robot.exceptions import FixedTimeRobotError
from fixedtime_robot.files.outputs import atomic_write_text
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.payload import with_payload
from fixedtime_robot.sim.batch import simulate_batch
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.envelope import STOP_REASONS, bounded_limits, envelope_of
from fixedtime_robot.sim.spec import RunSpec

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "comparison.md"
DESIGNS = ROOT / "results" / "comparison-designs"  # generated: not committed
COMMAND = "nice -n 10 .venv/bin/python scripts/comparison_table.py"

ARMS = ("panda", "ur5", "xarm7", "kinova")
#: the row's condition -> the realism every law runs under (payload: the ideal loop, a point
#: mass at the tool frame in the true plant only)
CONDITIONS = {"ideal": "ideal", "lab": "lab", "industrial": "industrial", "payload": "ideal"}
#: the laws, the default first
LAWS = ("fixed-tsmc-metric", "tsmc-metric", "ftsmc-metric", "computed-torque",
        "computed-torque-integral", "fixed-tsmc")
NAMES = {"fixed-tsmc-metric": "fixed-tsmc-metric (default)", "fixed-tsmc": "fixed-tsmc (paper, M0)"}
T = 2.0  #: the target every law is designed for [s]
E = 1.0  #: the per-joint box radius of the initial errors [rad] (design's default)
SEED = 31  #: the initial conditions' seed (issue 31); the designs verify on seed 0
PAYLOAD = (0.0, 3.0)  #: the payload range of the payload condition [kg]
LEVELS = 4  #: payload levels: 0, 1, 2, 3 kg
CHECK = ("ur5", "ideal", 20)  #: the check row: arm, condition, first k draws
COLUMNS = ("condition", "law", "worst settling [s]", "RMS ‖e‖ after T [rad]",
           "peak τ_cmd / limit", "chattering [N m/s]", "energy ∫‖τ‖² dt [N² m² s]",
           "safety stops")
START, END = "<!-- comparison:start -->", "<!-- comparison:end -->"


# --- the designs -----------------------------------------------------------------------------

def designs(arm: str, laws: list[str], folder: Path, reuse: bool) -> dict[str, dict[str, Any]]:
    """``design ARM --T 2 --law LAW`` for each law (ideal plant, URDF torque limits, 1 rad box),
    saved as ``folder/ARM-LAW.json``; with ``reuse``, the files already there (and the refusals
    ``folder/designs.json`` records) are read instead. law -> ``{"file": path}`` or
    ``{"refused": message}``, with the seconds the design took."""
    folder.mkdir(parents=True, exist_ok=True)
    index_path = folder / "designs.json"
    index = json.loads(index_path.read_text()) if index_path.is_file() else {}
    out = {}
    for law in laws:
        path = folder / f"{arm}-{law}.json"
        known = index.get(arm, {}).get(law)
        if reuse and known is not None and ("refused" in known or path.is_file()):
            out[law] = {**known, **({"file": str(path)} if "refused" not in known else {})}
            continue
        t0 = time.perf_counter()
        try:
            d = design(arm, T, law=law, max_initial_error=E)
            d.controller_file.save(path)
            rec: dict[str, Any] = {"file": str(path)}
        except (InfeasibleTargetError, FixedTimeRobotError) as exc:
            rec = {"refused": str(exc)}
        rec["seconds"] = round(time.perf_counter() - t0, 1)
        print(f"design {arm} / {law}: " + ("refused: " + rec["refused"] if "refused" in rec
                                           else f"{path.name}") + f" ({rec['seconds']} s)",
              flush=True)
        index = json.loads(index_path.read_text()) if index_path.is_file() else {}
        index.setdefault(arm, {})[law] = {k: (Path(v).name if k == "file" else v)
                                          for k, v in rec.items()}
        atomic_write_text(index_path, json.dumps(index, indent=1, sort_keys=True) + "\n")
        out[law] = rec
    return out


# --- one row: every law on the same initial conditions ---------------------------------------

def initial_set(run: Any, size: int, fixed_points: bool, margin: float
                ) -> tuple[np.ndarray, int]:
    """The row's initial positions: the box's corners and each joint alone at +-E (unless
    ``fixed_points`` is False), then ``size`` uniform draws on the box (seed :data:`SEED`; the
    first k of them whatever ``size``), clipped to the joint limits less ``margin``
    (:func:`~fixedtime_robot.design.verify.verification_set`, the design's set)."""
    lo, hi = bounded_limits(run.robot.model)
    q, fixed = verification_set(run.reference(0.0).q, E, size, SEED, lo + margin, hi - margin)
    return (q, fixed) if fixed_points else (q[fixed:], 0)


def payload_groups(rows: int, fixed: int) -> list[tuple[float, np.ndarray]]:
    """(payload [kg], rows): draw j carries level j mod LEVELS, the fixed points run at both
    ends of the range (as ``design --payload`` verifies)."""
    levels = np.linspace(PAYLOAD[0], PAYLOAD[1], LEVELS)
    draws = np.arange(fixed, rows)
    out = []
    for j, m in enumerate(levels):
        sel = draws[(draws - fixed) % LEVELS == j]
        if j in (0, LEVELS - 1):
            sel = np.concatenate([np.arange(fixed), sel])
        out.append((float(m), sel))
    return out


def run_law(cf_path: str, arm: str, condition: str, q0: np.ndarray, fixed: int,
            horizon: float) -> dict[str, np.ndarray]:
    """One law from its controller file on the row's initial positions, under the row's
    condition, inside the ``urdf`` envelope (the URDF's torque limits and the run loop's
    watchdog), to ``horizon``: per trajectory (payload rows: one entry per (payload, row))."""
    cf = ControllerFile.load(cf_path)
    run = build_run(RunSpec.of(arm, "comparison", law=cf.law, controller_file=cf,
                               realism=CONDITIONS[condition]))
    ref0 = run.reference(0.0)
    lim = np.asarray(run.tau_max, float)
    groups = (payload_groups(q0.shape[0], fixed) if condition == "payload"
              else [(0.0, np.arange(q0.shape[0]))])
    t = np.arange(int(round(horizon / run.dt)) + 1) * run.dt
    per: dict[str, list[np.ndarray]] = {}
    for m, rows in groups:
        plant = run.robot if m == 0 else Dynamics(with_payload(run.robot.model, m))
        common = dict(duration=horizon, q0=q0[rows], dt=run.dt, tau_max=lim,
                      v0=np.broadcast_to(ref0.v, (rows.size, ref0.v.size)),
                      error_bound=10.0 * (E + 1.0), eps=(BAND[arm],), threads=THREADS,
                      realism=run.realism, transient=T)
        # the figures: the torque limits alone, the terms the designs were verified on
        res = simulate_batch(plant, run.controller, run.reference, record=True, **common)
        # the safety column: the same runs inside the run loop's watchdog (``urdf`` envelope)
        watched = simulate_batch(plant, run.controller, run.reference,
                                 envelope=envelope_of("urdf"), **common)
        ref = run.reference(t[:res.q.shape[0]])
        err = np.linalg.norm(res.q - ref.q[:, None, :], axis=2)  # (N, B), nan once frozen
        after = t[:res.q.shape[0]] >= T - 1e-12
        finite = lim[np.isfinite(lim)]
        got = {"row": rows, "payload": np.full(rows.size, m),
               "settling": res.settling[:, 0], "diverged": res.diverged,
               "stopped": watched.stopped | watched.diverged,
               "stop_reason": np.where(watched.diverged & ~watched.stopped, -1,
                                       watched.stop_reason),
               "rms_after": np.sqrt(np.mean(err[after] ** 2, axis=0)),
               "peak": np.max(res.peak_torque[:, np.isfinite(lim)] / finite, axis=1),
               "chattering": res.chattering,
               "energy": np.sum(res.tau ** 2, axis=(0, 2)) * run.dt}
        for k, v in got.items():
            per.setdefault(k, []).append(np.asarray(v))
    out = {k: np.concatenate(v) for k, v in per.items()}
    order = np.argsort(out["row"], kind="stable")  # the row's order (payload: by draw)
    return {k: v[order] for k, v in out.items()}


BAND: dict[str, float] = {}  #: arm -> the default law's delta, every law's band


def run_row(arm: str, condition: str, made: dict[str, dict[str, Any]], size: int,
            fixed_points: bool) -> dict[str, Any]:
    """Every law of ``made`` on the same initial conditions under ``condition``."""
    first = next(v["file"] for v in made.values() if "file" in v)
    probe = build_run(RunSpec.of(arm, "comparison", controller_file=ControllerFile.load(first),
                                 law=ControllerFile.load(first).law))
    if arm not in BAND:
        default = made.get("fixed-tsmc-metric", {})
        BAND[arm] = (float(build_run(RunSpec.of(arm, "comparison", law="fixed-tsmc-metric",
                                                controller_file=default["file"]))
                           .controller.delta) if "file" in default else 0.005)
    horizon = verification_horizon(probe.reference, T, probe.duration)
    env = envelope_of("urdf")
    q0, fixed = initial_set(probe, size, fixed_points, env.joint_margin)
    laws = {}
    for law, rec in made.items():
        if "file" not in rec:
            laws[law] = {"refused": rec["refused"]}
            continue
        t0 = time.perf_counter()
        try:
            laws[law] = run_law(rec["file"], arm, condition, q0, fixed, horizon)
        except FixedTimeRobotError as exc:  # shown in its row, never dropped
            laws[law] = {"refused": f"the run failed: {exc}"}
            print(f"  {arm} / {condition} / {law}: {laws[law]['refused']}", flush=True)
            continue
        print(f"  {arm} / {condition} / {law}: {laws[law]['settling'].size} trajectories, "
              f"{time.perf_counter() - t0:.0f} s", flush=True)
    return {"arm": arm, "condition": condition, "laws": laws, "horizon": horizon,
            "fixed": fixed, "draws": size, "trajectories": int(q0.shape[0]),
            "band": BAND[arm], "q_d0": probe.reference(0.0).q}


# --- the figures and the table ---------------------------------------------------------------

def figures(p: dict[str, np.ndarray], keep: np.ndarray | None = None) -> dict[str, Any]:
    """A law's cell figures over its trajectories (``keep``: a mask of them): worst settling
    and how many did not settle, over those that did not diverge the worst RMS after T, peak
    request, chattering and energy, and how many the watchdog stopped, and why."""
    if keep is not None:
        p = {k: v[keep] for k, v in p.items()}
    ran = ~p["diverged"]
    settled = np.isfinite(p["settling"])

    def worst(x: np.ndarray) -> float:
        x = x[ran]
        return float(np.nanmax(x)) if x.size and np.isfinite(x).any() else float("nan")

    reasons: dict[str, int] = {}
    for c in p["stop_reason"][p["stopped"]]:
        why = "diverged" if c < 0 else STOP_REASONS[int(c)]
        reasons[why] = reasons.get(why, 0) + 1
    return {"n": int(p["settling"].size), "unsettled": int((~settled & ran).sum()),
            "diverged": int(p["diverged"].sum()), "stopped": int(p["stopped"].sum()),
            "reasons": reasons, "ran": int(ran.sum()),
            "settling": float(np.max(p["settling"][settled])) if settled.any() else float("nan"),
            "rms_after": worst(p["rms_after"]), "peak": worst(p["peak"]),
            "chattering": worst(p["chattering"]), "energy": worst(p["energy"])}


def g3(x: float) -> str:
    """3 significant digits."""
    return "nan" if not np.isfinite(x) else f"{x:.3g}"


def cells(f: dict[str, Any]) -> dict[str, str]:
    """A law's figures as the table's text (every count shown, nothing dropped)."""
    bad = f["n"] - f["ran"] + f["unsettled"]
    settle = (f"{f['settling']:.3f}" if not bad else
              f"NOT ALL: {bad} of {f['n']} not settled (" + ", ".join(
                  x for x in (f"{f['unsettled']} unsettled" if f["unsettled"] else "",
                              f"{f['diverged']} diverged" if f["diverged"] else "") if x)
              + ")"
              + (f"; worst settled {f['settling']:.3f}" if np.isfinite(f["settling"]) else ""))
    sub = "" if f["ran"] == f["n"] else f" (over the {f['ran']} not diverged)"
    stops = []
    if f["diverged"]:
        stops.append(f"{f['diverged']} diverged")
    if f["stopped"]:
        stops.append(f"watchdog: {f['stopped']} of {f['n']} stopped (" + ", ".join(
            f"{k} {v}" for k, v in sorted(f["reasons"].items())) + ")")
    return {"worst settling [s]": settle, "RMS ‖e‖ after T [rad]": g3(f["rms_after"]) + sub,
            "peak τ_cmd / limit": g3(f["peak"]) + sub,
            "chattering [N m/s]": g3(f["chattering"]) + sub,
            "energy ∫‖τ‖² dt [N² m² s]": g3(f["energy"]) + sub,
            "safety stops": "; ".join(stops) or "0"}


#: column -> the figure it ranks by (smaller is better)
RANKED = {"RMS ‖e‖ after T [rad]": "rms_after", "peak τ_cmd / limit": "peak",
          "chattering [N m/s]": "chattering", "energy ∫‖τ‖² dt [N² m² s]": "energy"}


def winners(figs: dict[str, dict[str, Any]]) -> dict[str, set[str]]:
    """column -> the laws in bold: the least figure (as printed, ties all bold). Settling ranks
    by (trajectories not settled, worst settling); safety stops by stops + divergences; the
    other columns among the laws none of whose trajectories diverged (all laws when every
    one had some)."""
    out: dict[str, set[str]] = {}

    def least(key: dict[str, tuple[float, ...]]) -> set[str]:
        if not key:
            return set()
        best = min(key.values())
        return {law for law, k in key.items() if k == best}

    out["worst settling [s]"] = least({
        law: (f["n"] - f["ran"] + f["unsettled"], float(f"{f['settling']:.3f}")
              if np.isfinite(f["settling"]) else math.inf) for law, f in figs.items()})
    out["safety stops"] = least({law: (f["stopped"] + f["diverged"],) for law, f in figs.items()})
    clean = {law: f for law, f in figs.items() if f["ran"] == f["n"]} or figs
    for col, key in RANKED.items():
        out[col] = least({law: (float(g3(f[key])) if np.isfinite(f[key]) else math.inf,)
                          for law, f in clean.items()})
    return out


def row_table(row: dict[str, Any], keep: np.ndarray | None = None) -> tuple[list[dict], dict]:
    """The table rows of one (arm, condition), bold where best, and the laws' figures."""
    figs = {law: figures(p, keep) for law, p in row["laws"].items() if "refused" not in p}
    best = winners(figs)
    out = []
    for law, p in row["laws"].items():
        r = {"condition": row["condition"], "law": NAMES.get(law, law)}
        if "refused" in p:
            r.update({c: "" for c in COLUMNS[2:]})
            r["worst settling [s]"] = (f"NOT RUN: {p['refused']}" if p["refused"].startswith(
                "the run failed") else f"NO DESIGN: design --T {T:g} refused: {p['refused']}")
        else:
            for col, text in cells(figs[law]).items():
                r[col] = f"**{text}**" if law in best.get(col, ()) else text
        out.append(r)
    return out, figs


def markdown(rows: list[dict[str, str]]) -> str:
    head = "| " + " | ".join(COLUMNS) + " |"
    sep = "|" + "|".join("---" for _ in COLUMNS) + "|"
    body = ["| " + " | ".join(str(r.get(c, "")).replace("|", "\\|") for c in COLUMNS) + " |"
            for r in rows]
    return "\n".join([head, sep, *body])


def tally(results: list[dict[str, Any]]) -> str:
    """Who is in bold, counted per column over the rows run (the read-across's facts)."""
    counts: dict[str, dict[str, int]] = {}
    for row in results:
        _, figs = row_table(row)
        for col, laws in winners(figs).items():
            for law in laws:
                counts.setdefault(col, {}).setdefault(law, 0)
                counts[col][law] += 1
    lines = []
    for col in COLUMNS[2:]:
        c = counts.get(col, {})
        lines.append(f"- {col}: " + ", ".join(f"{law} {k}" for law, k in
                                             sorted(c.items(), key=lambda x: -x[1])))
    return (f"In bold, counted over the {len(results)} rows (ties count for each law):\n\n"
            + "\n".join(lines))


def section(results: list[dict[str, Any]], made: dict[str, dict[str, dict[str, Any]]],
            args: argparse.Namespace, wall: float,
            partial: tuple[int, int] | None = None) -> str:
    """The generated part of docs/comparison.md: the header, one table per arm, the check row."""
    arms = list(dict.fromkeys(r["arm"] for r in results))
    first = next((r for r in results if r["trajectories"]), results[0])
    fixed = {r["arm"]: r["fixed"] for r in results}
    sizes = ", ".join(f"{a}: {fixed[a] + first['draws']}" + (
        f" ({fixed[a]} fixed points + {first['draws']} draws)" if fixed[a] else "")
        for a in arms)
    refused = [f"{a} / {law}: {rec['refused']}" for a in arms for law, rec in made[a].items()
               if "refused" in rec]
    took = "; ".join(f"{a} " + ", ".join(f"{law} {rec.get('seconds', '?')} s"
                                         for law, rec in made[a].items()) for a in arms)
    refusals = "" if not refused else (
        "\nRefused designs (their rows say so): " + "; ".join(refused) + ".")
    fx = any(r["fixed"] for r in results)
    ics = (("the per-joint box's corners (all 2^n) and each joint alone at +-" f"{E:g} rad (the "
            "fixed points), then " if fx else "") + f"N = {first['draws']} draws uniform on the "
           f"per-joint box |e_i(0)| <= {E:g} rad")
    twice = " (payload rows: the fixed points twice)" if fx else \
        " (the design's corners are left out: `--fixed-points` adds them)"
    ends = (f", the fixed points run at both {PAYLOAD[0]:g} and {PAYLOAD[1]:g} kg" if fx
            else "")
    reused = (" `--reuse-designs` read the designs already in the designs folder (made by this "
              "script's design step, as without it)." if args.reuse_designs else "")
    levels = ", ".join(f"{x:g}" for x in np.linspace(*PAYLOAD, LEVELS))
    cmd = COMMAND + ("" if args.default_run else " " + " ".join(args.argv))
    cut = ("" if partial is None else f"**PARTIAL: {partial[0]} of {partial[1]} arms written "
           "so far; the run goes on.**\n\n")
    text = f"""{cut}Generated by `{cmd}` ({wall:.0f} s wall on this 2-core machine, shared
with other work).{reused} Every figure below is computed by that run; nothing is copied in by hand.

**The laws**, each designed **once per arm for the ideal plant** by the package's `design`
(`fixedtime-robot design ARM --T {T:g} --law LAW`: target T = {T:g} s, the per-joint box
|e_i(0)| <= {E:g} rad, the URDF's torque limits on, dt = 1 ms, nominal masses 0.8x, the
verification's draws on seed 0), and **run under the row's condition with those designs**: the
lab, industrial and payload rows are not designed for (no friction feedforward, no layer or
band fitted to the bench), so every law there has the same terms. The designs are the
controller files the script writes into `--designs` (default `results/comparison-designs/`:
`ARM-LAW.json`, and `designs.json` records each design's seconds and any refusal; ur5's, the
check row's, are kept in `tests/data/comparison/` for its test): `fixed-tsmc-metric` (the
default law), its siblings
`tsmc-metric` and `ftsmc-metric` (the same chassis on the surfaces (66) and (71)),
`computed-torque`, `computed-torque-integral`, and the paper's constant-M0 `fixed-tsmc` where
`design` accepts it. Design time: {took}.

**The same footing for every law of a row**: the arm's generic scenario (its reference and
nominal model), dt = 1 ms, the URDF's torque limits on (the terms the designs were verified
on), the realism of the row (`ideal`, `lab`, `industrial`: `docs/realism.md`; `payload`: the
ideal loop with a point mass at the tool frame in the true plant only, unknown to every law,
draw j carrying {levels} kg for j mod {LEVELS}{ends}), and the same initial conditions:
{ics}, at rest relative to the reference (seed {SEED}: the same draws for every law and
condition of an arm), each clipped to the joint limits less 0.01 rad. Trajectories per law
and row: {sizes}{twice}. Horizon: T plus one period of the reference = {first['horizon']:g} s,
no early end. Band: the default law's delta, ||e|| <= {first['band']:g} rad, for every law.
A trajectory whose ||e|| passes {10 * (E + 1):g} rad or turns non-finite has diverged.

**The columns**, each over a law's trajectories of the row: *worst settling*, the largest
time after which ||e|| stays within the band to the horizon (a law with any trajectory
unsettled or diverged says how many, and ranks after every law that settled all); over the
trajectories that did not diverge (a cell says when that is not all), the worst *RMS ||e||
after T* (from T to the horizon), the worst *peak requested torque over its limit* (before
the limit clips it; the largest joint), the worst *chattering* (the sent torque's total
variation per second after T, summed over joints) and the worst *energy* (∫ Σ τ_i² dt of the
applied torque over the whole horizon, gravity included). *Safety stops*: the divergences,
and the same runs again inside the run loop's watchdog (`design --envelope urdf`'s: the
URDF's torque limits, joint limits less 0.01 rad, the URDF's velocity limits, ||e|| <= 0.5
rad or 1.5 ||e(0)||, a request past a torque limit for 50 ms): how many it would stop, and
why (the designs were not made inside it: `design` covers 0.2 rad there, `docs/design.md`).
**Bold**: the least figure of the row's column, as printed, whichever law it is (ties all
bold; safety stops by stops plus divergences; the four figures after settling among the laws
none of whose trajectories diverged, or all laws when every one had some).
{refusals}
"""
    for arm in arms:
        rows = [r for r in results if r["arm"] == arm]
        body = []
        for row in rows:
            body += row_table(row)[0]
        text += (f"\n## {arm}\n\nRegenerated by `{cmd}` (the run above).\n\n"
                 f"<!-- table: comparison/{arm} -->\n{markdown(body)}\n")
    text += "\n" + tally(results) + "\n"
    check = [r for r in results if (r["arm"], r["condition"]) == CHECK[:2]]
    if check and check[0]["draws"] >= CHECK[2]:
        row = check[0]
        k = CHECK[2]
        n = row["trajectories"]
        keep = np.zeros(n, bool)
        keep[row["fixed"]:row["fixed"] + k] = True
        table, _ = row_table(row, keep)
        again = (f"python scripts/comparison_table.py --arms {CHECK[0]} --conditions {CHECK[1]} "
                 f"--size {k} --reuse-designs --designs tests/data/comparison --out /tmp/check.md")
        text += f"""
## The check row: {CHECK[0]} / {CHECK[1]}, the first {k} draws

The same run's figures over the first {k} of the {row['draws']} draws of that row, bold
among them. `tests/test_comparison_table.py` regenerates this row as the {CHECK[0]} table of
`{again}`
(the same seeded draws: the first {k} are the same initial
conditions, trajectory by trajectory) and checks every cell to the 3 significant digits
printed.

<!-- table: comparison/check-row -->
{markdown(table)}
"""
    else:
        text += f"\n(No check row: this run did not include {CHECK[0]} / {CHECK[1]} with at "\
                f"least {CHECK[2]} draws.)\n"
    return text


def write(doc: Path, text: str) -> None:
    """Replace the generated section of ``doc`` (the text outside the markers is kept; a new
    file gets a title), atomically."""
    old = doc.read_text() if doc.is_file() else (
        "# Head to head: every law, four arms, four conditions\n\n" + START + "\n" + END +
        "\n")
    if START not in old or END not in old:
        raise SystemExit(f"{doc} has no {START} ... {END} markers")
    head, rest = old.split(START, 1)
    _, tail = rest.split(END, 1)
    atomic_write_text(doc, f"{head}{START}\n{text}{END}{tail}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--size", type=int, default=200, help="uniform draws per row (default 200)")
    p.add_argument("--arms", default=",".join(ARMS), help=f"comma list (default {','.join(ARMS)})")
    p.add_argument("--conditions", default=",".join(CONDITIONS),
                   help=f"comma list of {', '.join(CONDITIONS)} (default all)")
    p.add_argument("--laws", default=",".join(LAWS), help="comma list (default all six)")
    p.add_argument("--fixed-points", action="store_true",
                   help="add the box's corners and each joint alone at +-E before the draws")
    p.add_argument("--designs", type=Path, default=DESIGNS,
                   help="where the controller files are written "
                   "(default results/comparison-designs)")
    p.add_argument("--reuse-designs", action="store_true",
                   help="read the controller files already in --designs instead of designing")
    p.add_argument("--workers", type=int, default=1,
                   help="processes the rows run in, beside the designs (default 1)")
    p.add_argument("--out", type=Path, default=DOC, help="the document (default "
                   "docs/comparison.md; its text outside the generated markers is kept)")
    args = p.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    args.default_run = not args.argv
    arms = [a for a in args.arms.split(",") if a]
    conds = [c for c in args.conditions.split(",") if c]
    laws = [law for law in args.laws.split(",") if law]
    unknown = [c for c in conds if c not in CONDITIONS]
    if unknown or args.size < 1:
        p.error(f"unknown conditions {unknown}" if unknown else "--size must be >= 1")
    t0 = time.perf_counter()
    made: dict[str, dict[str, dict[str, Any]]] = {}
    pool = (ProcessPoolExecutor(args.workers, initializer=die_with_parent)
            if args.workers > 1 else None)
    rows: dict[tuple[str, str], Any] = {}
    for arm in arms:  # the designs here; each arm's rows start in the pool once it has them
        made[arm] = designs(arm, laws, args.designs, args.reuse_designs)
        for cond in conds:
            if not any("file" in rec for rec in made[arm].values()):  # the rows say so
                rows[arm, cond] = {"arm": arm, "condition": cond, "fixed": 0,
                                   "draws": args.size, "trajectories": 0,
                                   "horizon": float("nan"), "band": float("nan"),
                                   "laws": {law: {"refused": rec["refused"]}
                                            for law, rec in made[arm].items()}}
            elif pool is not None:
                rows[arm, cond] = pool.submit(run_row, arm, cond, made[arm], args.size,
                                              args.fixed_points)
            else:
                rows[arm, cond] = partial(run_row, arm, cond, made[arm], args.size,
                                          args.fixed_points)
    results: list[dict[str, Any]] = []
    for i, arm in enumerate(arms):
        for cond in conds:
            r = rows[arm, cond]
            results.append(r.result() if isinstance(r, Future) else r() if callable(r) else r)
            print(f"{arm} / {cond}: done at {time.perf_counter() - t0:.0f} s", flush=True)
        wall = time.perf_counter() - t0
        done = None if i == len(arms) - 1 else (i + 1, len(arms))
        text = section(results, made, args, wall, partial=done)
        write(args.out, text)  # after each arm: a run cut short keeps what it finished
    if pool is not None:
        pool.shutdown()
    print(text)
    print(f"wrote {args.out} ({wall:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
