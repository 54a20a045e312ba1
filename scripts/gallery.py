"""Run every bundled arm with every law (the three Fixed TSMC forms and the four baselines);
write docs/gallery.md."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from fixedtime_robot.analysis.tables import escape
from fixedtime_robot.bounds import inertia_spread
from fixedtime_robot.model.catalogue import list_robots
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.scenarios import PAPER_ROBOT, SCENARIOS
from fixedtime_robot.sim.verdict import REACHED_END

#: the default law on arms (the metric form) first
DEFAULT = "fixed-tsmc-metric"
LAWS = (DEFAULT, "fixed-tsmc-passivity", "fixed-tsmc", "tsmc", "ftsmc", "computed-torque",
        "computed-torque-integral")
NO_LAYER = ("computed-torque", "computed-torque-integral")
COLUMNS = ("arm", "DOF", "rotor inertia", "law", "c scalar", "c diagonal", "c of the law",
           "Theorem 1 T [s]", "phi", "omega [rad/s]", "t(1e-2) [s]", "RMS after 2 s",
           "chattering [N m/s]", "RMS torque [N m]", "peak / limit", "saturated after 1 s",
           "status")


def _phi(res) -> str:
    d = res.meta.get("diagnostics", {})
    if "phi_min_used" in d:
        return f"auto {d['phi_min_used']:.3g}-{d['phi_max_used']:.3g}"
    phi = res.meta["gains"].get("phi")
    return "-" if phi is None else f"{phi:g}"


def _omega(ctrl) -> str:
    """The bandwidth computed torque (and its integral form) was placed at."""
    if ctrl.name == "computed-torque":
        return f"{float(np.sqrt(ctrl.Kp[0])):.3g}"
    if ctrl.name == "computed-torque-integral":
        return f"{float(np.sqrt(ctrl.Kp[0] / 3)):.3g}"
    return "-"


def rows_for(name: str, armature: float | None) -> list[dict[str, str]]:
    """One row per law on one arm; the laws share the plant, nominal model and bounds."""
    robot = load_robot(name, armature=armature)
    scenario = "paper-B" if name == PAPER_ROBOT else "generic"
    spread = inertia_spread(robot, samples=1024)
    out, bounds = [], None
    for law in LAWS:
        run = build_run(robot, scenario, law, bounds=bounds, bound_laws=LAWS)
        bounds = run.bounds
        res = run.simulate()
        m = res.metrics
        ctrl = run.controller
        t1 = ctrl.convergence_time().T if hasattr(ctrl, "convergence_time") else None
        # at a limit: clipped by the simulator, or put there by the law's own allocation
        sat_after = int((np.any(np.abs(res.tau_cmd) >= res.tau_max, axis=1)
                         & (res.t >= 1.0)).sum())
        ratio = max(m.peak_torque_ratio) if np.isfinite(res.tau_max).any() else None
        out.append({
            "arm": name, "DOF": str(robot.n),
            "rotor inertia": f"{robot.armature.max():g} ({robot.armature_source})",
            "law": law, "c scalar": f"{spread.c_scalar:.4f}",
            "c diagonal": f"{spread.c_diagonal:.4f}",
            "c of the law": f"{ctrl.c:.4f}" if law == "fixed-tsmc" else "-",
            "Theorem 1 T [s]": f"{t1:.3g}" if t1 is not None else "-",
            "phi": _phi(res) if law not in NO_LAYER else "-",
            "omega [rad/s]": _omega(ctrl),
            "t(1e-2) [s]": "never" if np.isnan(m.settling[0.01]) else f"{m.settling[0.01]:.3f}",
            "RMS after 2 s": f"{m.rms_after:.1e}", "chattering [N m/s]": f"{m.chattering:.3g}",
            "RMS torque [N m]": f"{float(np.sqrt(np.mean(np.sum(res.tau ** 2, axis=1)))):.3g}",
            "peak / limit": "no limits" if ratio is None else f"{ratio:.0%}",
            "saturated after 1 s": str(sat_after), "status": res.status,
        })
    return out


def summarize(rows: list[dict[str, str]]) -> str:
    """The gallery's findings, with the numbers taken from the rows."""
    def rms(r: dict[str, str]) -> float:
        return float(r["RMS after 2 s"])

    def T(r: dict[str, str]) -> float:
        return float(r["Theorem 1 T [s]"])

    def pick(law: str, rotor: bool) -> list[dict[str, str]]:
        return [r for r in rows if r["arm"] != PAPER_ROBOT and r["law"] == law
                and (("argument" in r["rotor inertia"]) == rotor)]

    pb, fb = pick(DEFAULT, False), pick("fixed-tsmc", False)
    pr, fr = pick(DEFAULT, True), pick("fixed-tsmc", True)
    eb = pick("fixed-tsmc-passivity", False)
    late = [f"{r['law']} on {r['arm']} ({r['saturated after 1 s']})" for r in rows
            if r["saturated after 1 s"] != "0"]
    big = [r for r in pb if int(r["DOF"]) >= 6]
    wins = sum(rms(p) < rms(f) for p, f in zip(pb + pr, fb + fr))
    cb = [float(r["c diagonal"]) for r in fb]
    sat_late = sum(int(r["saturated after 1 s"]) for r in rows)
    return "\n".join([
        f"- **Without rotor inertia** (the URDFs users bring) the metric form tracks to RMS "
        f"{min(map(rms, pb)):.1e}-{max(map(rms, pb)):.1e} rad after 2 s, with a chattering index "
        f"of at most {max(float(r['chattering [N m/s]']) for r in pb):.3g} N m/s, and its "
        f"Theorem-1 T is {min(map(T, big)):.2g}-{max(map(T, big)):.2g} s on the 6-7-DOF arms. "
        f"The paper's law on the same runs: RMS {min(map(rms, fb)):.1e}-{max(map(rms, fb)):.1e} "
        f"rad and T = {min(map(T, fb)):.3g}-{max(map(T, fb)):.3g} s, because even with the "
        f"diagonal D its c is {min(cb):.3f}-{max(cb):.4f} (switching gain 1/(1 - c) = "
        f"{1 / (1 - min(cb)):.0f}-{1 / (1 - max(cb)):.0f}x). The element-wise passivity form "
        f"`fixed-tsmc-passivity`: RMS {min(map(rms, eb)):.1e}-{max(map(rms, eb)):.1e} rad, T "
        f"{min(map(T, eb)):.2g}-{max(map(T, eb)):.2g} s.",
        f"- **With rotor inertia 0.1 kg m^2** the paper's law improves (RMS at most "
        f"{max(map(rms, fr)):.1e} rad, T {min(map(T, fr)):.3g}-{max(map(T, fr)):.3g} s) and the "
        f"metric form stays at {min(map(rms, pr)):.1e}-{max(map(rms, pr)):.1e} rad, T "
        f"{min(map(T, pr)):.2g}-{max(map(T, pr)):.2g} s.",
        f"- The metric form has the lower error than the paper's law in {wins} of "
        f"{len(pb + pr)} arm runs.",
        "- Most arms reach their torque limits during the first 0.2 s (the 0.1 rad initial "
        f"offset is removed then); {sat_late} samples saturate after 1 s in the whole gallery"
        + (f", all in {', '.join(late)}." if late else "."),
        f"- {sum(r['status'] in REACHED_END for r in rows)} of {len(rows)} runs reach their "
        f"end ({sum(r['status'] == 'settled' for r in rows)} settled into their band, "
        f"{sum(r['status'] == 'not-settled' for r in rows)} not); "
        f"{sum(r['status'] not in REACHED_END for r in rows)} diverge.",
    ])


def winners(rows: list[dict[str, str]]) -> str:
    """Per arm and rotor setting: the law with the least error and the least effort.

    Only runs that reached their end without saturation after 1 s compete; the effort is the RMS
    torque (the chattering index beside it)."""
    head = ("| arm | rotor inertia | least error (RMS after 2 s) | runner-up | least RMS torque "
            "| least chattering |\n|---|---|---|---|---|---|")
    lines = [head]
    keys = dict.fromkeys((r["arm"], r["rotor inertia"]) for r in rows)
    for arm, rotor in keys:
        rs = [r for r in rows if r["arm"] == arm and r["rotor inertia"] == rotor
              and r["status"] in REACHED_END and r["saturated after 1 s"] == "0"]
        if not rs:
            continue
        by_err = sorted(rs, key=lambda r: float(r["RMS after 2 s"]))
        eff = min(rs, key=lambda r: float(r["RMS torque [N m]"]))
        chat = min(rs, key=lambda r: float(r["chattering [N m/s]"]))
        lines.append(
            f"| {arm} | {rotor} | {by_err[0]['law']} ({by_err[0]['RMS after 2 s']}) | "
            f"{by_err[1]['law']} ({by_err[1]['RMS after 2 s']}) | {eff['law']} "
            f"({eff['RMS torque [N m]']} N m) | {chat['law']} "
            f"({chat['chattering [N m/s]']} N m/s) |")
    return "\n".join(lines)


def _paper_offset() -> float:
    """The largest initial joint error of run B [rad]."""
    sc = SCENARIOS["paper-B"]
    return float(np.max(np.abs(np.asarray(sc.q0) - sc.reference(0.0).q)))


def baselines(rows: list[dict[str, str]]) -> str:
    """The issue's acceptance figures for the baselines, from the rows."""
    arms = [r for r in rows if r["arm"] != PAPER_ROBOT and "argument" not in r["rotor inertia"]]
    cti = [r for r in arms if r["law"] == "computed-torque-integral"]
    smc = [r for r in arms if r["law"] in ("tsmc", "ftsmc")]
    ct = [r for r in arms if r["law"] == "computed-torque"]
    worst = max(cti, key=lambda r: float(r["RMS after 2 s"]))
    chat = max(smc, key=lambda r: float(r["chattering [N m/s]"]))
    err_smc = [float(r["RMS after 2 s"]) for r in smc]
    fixed = {r["arm"]: float(r["RMS after 2 s"]) for r in arms if r["law"] == DEFAULT}
    cti_wins = [r["arm"] for r in cti if float(r["RMS after 2 s"]) < fixed[r["arm"]]]
    omegas = sorted({r["omega [rad/s]"] for r in cti}, key=float)
    return "\n".join([
        f"- **Computed torque with integral action** (three poles at -omega, omega = "
        f"{', '.join(omegas)} rad/s) reaches RMS "
        f"after 2 s of at most {worst['RMS after 2 s']} rad on the arms without rotor inertia "
        f"(worst: {worst['arm']}); it beats the metric form on "
        f"{', '.join(cti_wins) if cti_wins else 'none of them'}. Plain **computed torque** "
        f"(critically damped, omega = "
        f"{', '.join(sorted({r['omega [rad/s]'] for r in ct}, key=float))} rad/s) stays at "
        f"{min(float(r['RMS after 2 s']) for r in ct):.1e}"
        f"-{max(float(r['RMS after 2 s']) for r in ct):.1e} rad: the 20% gravity mismatch over "
        "K_p.",
        f"- **TSMC and FTSMC** (arm-scaled switching gain, surface matched to the Fixed TSMC's "
        f"sliding phase, sampling-aware layer) chatter at most "
        f"{chat['chattering [N m/s]']} N m/s ({chat['law']} on {chat['arm']}), with "
        f"{sum(int(r['saturated after 1 s']) for r in smc)} saturated samples after 1 s, and "
        f"track to {min(err_smc):.1e}-{max(err_smc):.1e} rad: their surfaces are linear in e, so "
        "inside the layer the error is the acceleration mismatch over the stiffness the hold "
        "allows, as for computed torque; the fixed-time surface's S_alpha(e) is what the "
        "Fixed TSMC gains over them.",
        "- On the paper's arm the integral form, placed at the same bandwidth, saturates after "
        f"1 s: run B starts {_paper_offset():.2g} rad off the reference, far beyond the 0.1 rad "
        "the cap was chosen for; the paper's own gains keep the other laws inside the limits "
        "there."
        if any(r["law"] == "computed-torque-integral" and r["arm"] == PAPER_ROBOT
               and r["saturated after 1 s"] != "0" for r in rows) else "",
    ]).rstrip()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" /
                                        "gallery.md"))
    args = p.parse_args()
    rows = []
    started = time.perf_counter()
    for entry in list_robots():
        for armature in (None, 0.1):
            if entry.name == PAPER_ROBOT and armature is not None:
                continue  # its rotors (5 kg m^2) are part of the paper's model
            for r in rows_for(entry.name, armature):
                rows.append(r)
                print(" | ".join(r.values()), flush=True)
    reading = summarize(rows)
    head = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS)
    body = "\n".join("| " + " | ".join(escape(r[c]) for c in COLUMNS) + " |" for r in rows)
    text = f"""# Gallery: every bundled arm

Generated by `python scripts/gallery.py` ({time.perf_counter() - started:.0f} s). Each arm runs
its default scenario: `paper-B` on the paper's arm (the paper's gains and bounds; its law is the
default there), `generic` elsewhere (sinusoids inside the joint limits, 0.1 rad initial offset,
nominal masses 0.8x the URDF's, bounds estimated by sampling, 1 ms hold, URDF effort limits).
Seven laws run on the same plant, nominal model and bounds: the metric form
`fixed-tsmc-metric` (the default on arms, `docs/passivity_form.md`; its default gains,
`phi="auto"`, its torque allocated under the limits), the element-wise passivity form
`fixed-tsmc-passivity` (the same gains), the paper's law `fixed-tsmc` (diagonal
preconditioner D, `phi="auto"`, K1 = K2 = 8, K0 = 2 M0), and the baselines as `from_bounds`
tunes them for the arm: `tsmc` and `ftsmc` with the arm-scaled switching gain, the surface
matched to the Fixed TSMC's and the sampling-aware layer (`tuning="arm"`),
`computed-torque` (critically damped PD) and `computed-torque-integral` (three poles at
-omega), at the bandwidth "omega" the hold and the torque limits allow (`from_bounds`). On
the paper's arm TSMC, FTSMC and computed torque keep the paper's gains (run B); the integral
form, which the paper did not run, is placed as on the other arms. Each arm runs twice: with
the URDF's rotor inertia (none in example-robot-data; grippers locked) and with 0.1 kg m^2 on
every joint.

"c scalar" and "c diagonal" are sampled over the joint box; "c of the law" is the one the
paper's law used (from its estimated bounds); 1/(1 - c) multiplies its switching gain (25).
"Theorem 1 T" is each law's a-priori convergence time. "phi" is the range the sampling-aware
layer took. "peak / limit" is the largest ratio of peak applied torque to the effort limit.
"saturated after 1 s" counts the samples with a joint at its torque limit after 1 s: clipped by
the simulator, or put there by the metric form's allocation. "status" is the run's verdict
(`fixedtime_robot/sim/verdict.py`): `settled` (inside its band, the law's delta or else 1e-2 rad,
from some time to its end), `not-settled` (it reached its end outside the band), `diverged` or
`error-bound`.

<!-- table: gallery/runs -->
{head}
{body}

## Who wins

Among the runs that reached their end without saturation after 1 s (taken from the table above
by the same `python scripts/gallery.py`):

<!-- table: gallery/who-wins -->
{winners(rows)}

## Reading it

{reading}
{baselines(rows)}
"""
    Path(args.out).write_text(text)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
