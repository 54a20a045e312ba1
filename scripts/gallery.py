"""Run every bundled arm on its default scenario and write docs/gallery.md."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from fixedtime_robot.bounds import inertia_spread
from fixedtime_robot.comparison import escape
from fixedtime_robot.controllers.fixed_tsmc import FixedTSMC
from fixedtime_robot.robots import list_robots, load_robot
from fixedtime_robot.scenarios import PAPER_ROBOT, build_run

COLUMNS = ("arm", "DOF", "rotor inertia", "law", "c scalar", "c diagonal", "Theorem 1 T [s]",
           "phi", "t(1e-2) [s]", "RMS after 2 s", "chattering [N m/s]", "peak / limit",
           "saturated after 1 s", "status")


def _phi(res) -> str:
    d = res.meta.get("diagnostics", {})
    if "phi_min_used" in d:
        return f"auto {d['phi_min_used']:.3g}-{d['phi_max_used']:.3g}"
    phi = res.meta["gains"].get("phi")
    return "-" if phi is None else f"{phi:g}"


def row(name: str, armature: float | None, controller: str) -> dict[str, str]:
    robot = load_robot(name, armature=armature)
    scenario = "paper-B" if name == PAPER_ROBOT else "generic"
    run = build_run(robot, scenario, controller)
    res = run.simulate()
    m = res.metrics
    spread = inertia_spread(robot, samples=1024)
    t1 = run.controller.convergence_time()._asdict() \
        if isinstance(run.controller, FixedTSMC) else None
    sat_after = int((np.any(np.abs(res.tau_cmd) > res.tau_max, axis=1) & (res.t >= 1.0)).sum())
    ratio = max(m.peak_torque_ratio) if np.isfinite(res.tau_max).any() else None
    return {
        "arm": name, "DOF": str(robot.n),
        "rotor inertia": f"{robot.armature.max():g} ({robot.armature_source})",
        "law": controller, "c scalar": f"{spread.c_scalar:.4f}",
        "c diagonal": f"{spread.c_diagonal:.4f}",
        "Theorem 1 T [s]": f"{t1['T']:.3g}" if t1 else "-",
        "phi": _phi(res) if controller == "fixed-tsmc" else "-",
        "t(1e-2) [s]": "never" if np.isnan(m.settling[0.01]) else f"{m.settling[0.01]:.3f}",
        "RMS after 2 s": f"{m.rms_after:.1e}", "chattering [N m/s]": f"{m.chattering:.3g}",
        "peak / limit": "no limits" if ratio is None else f"{ratio:.0%}",
        "saturated after 1 s": str(sat_after), "status": res.status,
    }


def summarize(rows: list[dict[str, str]]) -> str:
    """The gallery's findings, with the numbers taken from the rows."""
    def rms(r: dict[str, str]) -> float:
        return float(r["RMS after 2 s"])

    arms = [r for r in rows if r["arm"] != PAPER_ROBOT]
    fixed_rotor = [r for r in arms if r["law"] == "fixed-tsmc" and "argument" in
                   r["rotor inertia"]]
    fixed_bare = [r for r in arms if r["law"] == "fixed-tsmc" and "none" in r["rotor inertia"]]
    ct = [r for r in arms if r["law"] == "computed-torque"]
    worst = max(fixed_bare, key=rms)
    cb = [float(r["c diagonal"]) for r in fixed_bare]
    sat_late = sum(int(r["saturated after 1 s"]) for r in rows)
    wins = sum(rms(f) < rms(c) for f, c in zip(rows[::2], rows[1::2]))
    return "\n".join([
        f"- **With rotor inertia 0.1 kg m^2** the Fixed TSMC's RMS error after 2 s is at most "
        f"{max(map(rms, fixed_rotor)):.1e} rad on every arm, with a chattering index of at most "
        f"{max(float(r['chattering [N m/s]']) for r in fixed_rotor):.3g} N m/s.",
        f"- **Without rotor inertia** the light distal links spread the eigenvalues of "
        f"M^-1(q) over decades: even with the diagonal D, c is {min(cb):.3f}-{max(cb):.4f}, so "
        f"the switching gain 1/(1 - c) is {1 / (1 - min(cb)):.0f}-{1 / (1 - max(cb)):.0f}x, "
        "the sampling-aware layer widens to keep the "
        f"held loop stable, and the error floor rises: RMS {min(map(rms, fixed_bare)):.1e}-"
        f"{rms(worst):.1e} rad, worst on {worst['arm']}. This is where the law is weak, and "
        "Theorem 1's a-priori T (which grows with 1/(m1 + m2) and max D) reaches "
        f"{max(float(r['Theorem 1 T [s]']) for r in fixed_bare):.3g} s.",
        f"- **Computed torque** on the same 20% mass error has RMS {min(map(rms, ct)):.1e}-"
        f"{max(map(rms, ct)):.1e} rad: its PD gains do not reject the gravity mismatch. The "
        f"Fixed TSMC has the lower error in {wins} of {len(rows) // 2} pairs.",
        "- Most arms reach their torque limits during the first second (the 0.1 rad initial "
        f"offset is removed in about 0.1-0.3 s); {sat_late} samples saturate after 1 s "
        "in the whole gallery.",
        f"- {sum(r['status'] == 'completed' for r in rows)} of {len(rows)} runs complete; "
        f"{sum(r['status'] != 'completed' for r in rows)} diverge.",
    ])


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
            for controller in ("fixed-tsmc", "computed-torque"):
                rows.append(row(entry.name, armature, controller))
                print(" | ".join(rows[-1].values()), flush=True)
    reading = summarize(rows)
    head = "| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS)
    body = "\n".join("| " + " | ".join(escape(r[c]) for c in COLUMNS) + " |" for r in rows)
    text = f"""# Gallery: every bundled arm

Generated by `python scripts/gallery.py` ({time.perf_counter() - started:.0f} s). Each arm runs
its default scenario: `paper-B` on the paper's arm (scalar M0, phi = 0.005, the paper's gains
and bounds), `generic` elsewhere (sinusoids inside the joint limits, 0.1 rad initial offset,
nominal masses 0.8x the URDF's, bounds estimated by sampling, diagonal preconditioner D,
`phi="auto"`, K1 = K2 = 8, K0 = 2 M0). Each arm runs twice: with the URDF's rotor inertia (none
in example-robot-data) and with 0.1 kg m^2 on every joint. Computed torque (Kp = 100, Kd = 20
on the same nominal model) is the reference row.

"c scalar" and "c diagonal" are sampled over the joint box; 1/(1 - c) multiplies the switching
gain (25). "phi" is the range the sampling-aware layer took. "peak / limit" is the largest
ratio of peak applied torque to the effort limit over the joints.

{head}
{body}

## Reading it

{reading}
"""
    Path(args.out).write_text(text)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
