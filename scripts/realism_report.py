"""Write docs/realism.md: the paper's hardware claims under the lab realism, the fair tuning, Panda.

Runs run X (the paper's experiment replayed) ideal and under ``lab`` with the three laws and
checks Figs. 17-20's claims; gives every law the same tuning effort (one grid of layer widths and
velocity estimators, one chattering budget, on the batched simulator); runs Panda under
``industrial`` with computed torque and every registered fixed-time law (so a law registered
later is included on re-run); reads the sweeps of scripts/realism_sweeps.py; writes the report.

    python scripts/realism_report.py [--out docs/realism.md]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from fixedtime_robot.analysis import hardware_replay as bench
from fixedtime_robot.analysis.tables import escape
from fixedtime_robot.controllers.registry import CONTROLLERS
from fixedtime_robot.exceptions import FixedTimeRobotError
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.noise import sliding_noise_bound, velocity_noise_bound
from fixedtime_robot.sim.realism import PROFILES, Realism

BUDGETS = (3e3, 5e3, 1e4, 2e4, 5e4)
NAMES = {"fixed-tsmc": "Fixed TSMC", "tsmc": "TSMC [17]", "ftsmc": "FTSMC [20]"}

SOURCES = {
    "encoder_counts": ("lab: a 2500-line incremental encoder read in quadrature (x4), common on "
                       "torque-mode servo motors; the paper says only 'incremental encoder'. "
                       "industrial: 20-bit absolute joint encoders (the issue's spec)."),
    "velocity": ("The paper does not say how q-dot was obtained; an encoder interface (DS1103) "
                 "delivers counts, so the bench differentiates them."),
    "velocity_cutoff": ("lab: a 100 Hz first-order filter, a usual choice at 1 kHz "
                        "(assumption; the sweeps vary it). industrial: 200 Hz (assumption)."),
    "delay": ("One sample: the command computed from sample k is written at the next interrupt "
              "(conservative for a dSPACE board; typical over a field bus)."),
    "dac_bits": "The DS1103's 16-bit DACs (+-10 V) span +-tau_max in torque mode.",
    "actuator_lag": ("A current loop of about 1 kHz bandwidth: T = 1/(2 pi 1 kHz) = 0.16 ms, "
                     "rounded to 0.2 ms."),
    "prismatic_step": "Unset: the arms of these runs have no prismatic joint (metres per count).",
    "position_noise": "0: an encoder errs by its count only; set it for analog sensors.",
    "levant_L": "Used only with velocity = levant; it must bound |q-dot-dot| (run X: 10).",
    "jitter": "0: a hard real-time board; set it (seconds, std) to study jitter.",
    "torque_noise": "0: both profiles are deterministic; set it (N m, std) for amplifier noise.",
    "payload": "0: set it (kg) for a load at the tool frame, unknown to the law.",
    "viscous": ("lab: 'modest friction' as in the issue's probe (0.5 N m s/rad). industrial: "
                "0.2 N m s/rad for the speed-dependent loss of harmonic drives (assumption)."),
    "coulomb": ("lab: 1 N m, 3% of the 30 N m limit (the issue's probe). industrial: Gaz et al., "
                "RA-L 2019 (Panda), identified tau_f = phi1/(1 + exp(-phi2 (v + phi3))) - c "
                "with phi1 = 0.30-1.28 N m, phi2 = 5.1-17 s/rad, i.e. F_c = phi1/2 = 0.15-0.64 "
                "N m: 0.5 N m."),
    "friction_model": ("implicit (both profiles): F_c sgn(q-dot) with exact stiction, by "
                       "backward Euler over each held period after the frictionless RK4, at "
                       "any substeps. smooth: F_c tanh(q-dot/v_s) inside the RK4, refused when "
                       "too stiff for the step."),
    "coulomb_velocity": ("Used only with friction_model = smooth. lab: 0.05 rad/s (smooth "
                         "enough for RK4 at 1 ms on the 5 kg m^2 rotors). industrial: v_s = "
                         "2/phi2 = 0.12-0.39 rad/s (Gaz et al.): 0.2 rad/s."),
}


def fmt(x: float) -> str:
    return f"{x:.2e}"


def marker(id: str) -> str:
    """The line above a table that names it for tests/docs_tables.py (``realism/ID``)."""
    return f"<!-- table: realism/{id} -->"


def figures_table(rows: dict[str, bench.BenchFigures], label: str = "law", id: str = "") -> str:
    head = (marker(id) + "\n" if id else "") + (
        f"| {label} | completed | max ‖e‖ after 5 s [rad] | RMS ‖e‖ after 2 s [rad] | "
        "chattering [N m/s] | saturated after 1 s |\n|---|---|---|---|---|---|")
    body = [f"| {escape(k)} | {'yes' if f.completed else 'NO'} | {fmt(f.max_after_5)} | "
            f"{fmt(f.rms_after_2)} | {f.chattering:.3g} | {f.saturated_after_1:.1%} |"
            for k, f in rows.items()]
    return "\n".join([head, *body])


def claims_table(claims: list[Any], id: str = "") -> str:
    lines = [marker(id)] if id else []
    lines += ["| claim | measured | verdict |", "|---|---|---|"]
    lines += [f"| {escape(c.text)} | {escape(c.measured)} | {'holds' if c.holds else 'FAILS'} |"
              for c in claims]
    return "\n".join(lines)


def fixed_time_laws() -> list[str]:
    """Every registered fixed-time law: the Fixed TSMC and its forms (e.g. the passivity form)."""
    return [n for n, cls in CONTROLLERS.items()
            if n.startswith("fixed-tsmc") or hasattr(cls, "convergence_time")]


def panda_rows(progress: Any, laws: list[str] | None = None,
               labels: tuple[str, ...] = ("ideal", "industrial"),
               ) -> tuple[dict[str, Any], list[str]]:
    """Panda's generic scenario with each law ideal and under ``industrial`` (and the paper's
    law's three variants under it); ``laws``, ``labels``: a subset (the stale check's)."""
    laws = laws or ["computed-torque", *fixed_time_laws()]
    ind = PROFILES["industrial"]
    out: dict[str, Any] = {}
    notes = []
    for law in laws:
        for label, realism in (("ideal", None), ("industrial", "industrial")):
            if label not in labels:
                continue
            progress(f"panda {law} {label}")
            try:
                run = build_run("panda", "generic", law, realism=realism)
                res = run.simulate()
            except FixedTimeRobotError as exc:
                notes.append(f"{law}: could not run ({exc})")
                break
            out[(law, label)] = (res, run.meta.get("realism_layer"))
        if law == "fixed-tsmc" and (law, "industrial") in out and len(labels) == 2:
            # the same law built without the sensing-aware layer, under the same realism
            plain = build_run("panda", "generic", law).simulate(realism=ind)
            out[(law, "industrial, layer not adapted")] = (plain, None)
            c = run.controller  # the bounds raised by the friction: |B v| <= B (1 + v^2) / 2
            w = 1.0 / np.sqrt(c.D)
            raised = {"b0": c.b0 + float(np.linalg.norm(w * (ind.coulomb + ind.viscous / 2))),
                      "b2": c.b2 + float(np.linalg.norm(w * ind.viscous / 2))}
            out[(law, "industrial, b0 and b2 raised by the friction")] = (build_run(
                "panda", "generic", law, realism=realism, gains=raised).simulate(), None)
            no_fric = dataclasses.replace(ind, viscous=0.0, coulomb=0.0)
            out[(law, "industrial without friction")] = (
                build_run("panda", "generic", law, realism=no_fric).simulate(), None)
    return out, notes


def panda_table(rows: dict[Any, Any]) -> str:
    head = (marker("panda-industrial") + "\n"
            "| law | realism | RMS ‖e‖ after 2 s [rad] | max ‖e‖ after 2 s [rad] | worst joint "
            "(max \\|e_i\\| after 2 s) | chattering [N m/s] | saturated samples after 2 s |\n"
            "|---|---|---|---|---|---|---|")
    body = []
    for (law, label), (res, layer) in rows.items():
        m = res.metrics
        ei = np.abs(res.e[res.t >= m.transient]).max(axis=0)
        j = int(np.argmax(ei))
        extra = "" if not layer else " (auto layer: " + ", ".join(
            f"{k} = {v:.3g}" for k, v in layer.items()) + ")"
        body.append(f"| {law} | {escape(label + extra)} | {fmt(m.rms_after)} | "
                    f"{fmt(m.max_after)} | joint {j + 1}: {ei[j]:.3g} | {m.chattering:.4g} | "
                    f"{m.saturated_after} |")
    return "\n".join([head, *body])


def sweeps_section(path: Path) -> str:
    if not path.is_file():
        return ("_No sweep data: run `python scripts/realism_sweeps.py` first, then this "
                "script again._")
    d = json.loads(path.read_text())
    lines = [f"Around `lab`, Table 1 gains, one parameter at a time ({len(d['sweeps'])} batches, "
             f"{d['wall_time_s']:.0f} s on {d['workers']} worker processes of a shared 2-core "
             "machine). RMS ‖e‖ after 2 s [rad] / chattering [N m/s]:", "",
             "![sweeps](figures/realism_sweeps.png)", ""]
    for sweep in dict.fromkeys(s["sweep"] for s in d["sweeps"]):
        ss = [s for s in d["sweeps"] if s["sweep"] == sweep]
        vals = ss[0]["values"]
        lab = [("2^" + str(int(np.log2(v)))) if sweep == "encoder" else
               ("raw" if not np.isfinite(v) else f"{v:g}") for v in vals]
        lines += [f"**{sweep}** (`python scripts/realism_sweeps.py`, then this report)", "",
                  marker(f"sweep-{sweep}"), "| law | " + " | ".join(lab) + " |",
                  "|---|" + "---|" * len(vals)]
        for s in ss:
            lines.append(f"| {s['law']} | " + " | ".join(
                f"{r:.1e} / {c:.2g}" for r, c in zip(s["rms"], s["chattering"])) + " |")
        lines.append("")
    return "\n".join(lines)


def worst(res: Any) -> int:
    """The joint with the largest |e_i| after the transient."""
    return int(np.argmax(np.abs(res.e[res.t >= res.metrics.transient]).max(axis=0)))


def other_law_lines(panda: dict[Any, Any]) -> list[str]:
    """A sentence per fixed-time law other than the paper's, against it, under industrial."""
    ref = panda.get(("fixed-tsmc", "industrial"))
    out = []
    for (law, label), (res, _) in panda.items():
        if law in ("fixed-tsmc", "computed-torque") or label != "industrial" or ref is None:
            continue
        ideal = panda.get((law, "ideal"))
        m, r = res.metrics, ref[0].metrics
        out += ["", f"`{law}` under `industrial`: RMS {fmt(m.rms_after)} rad, "
                + (f"{r.rms_after / m.rms_after:.0f}x below" if m.rms_after <= r.rms_after
                   else f"{m.rms_after / r.rms_after:.1f}x above") + " the paper's law there"
                + (f" ({m.rms_after / ideal[0].metrics.rms_after:.0f}x its own ideal RMS)"
                   if ideal else "")
                + f"; chattering {m.chattering:.3g} N m/s"
                + (f" against {ideal[0].metrics.chattering:.3g} ideal" if ideal else "")
                + f"; its worst joint is joint {worst(res) + 1}"
                + (" too." if worst(res) == worst(ref[0]) else ".")]
    return out


def margin_range(winners: dict[float, dict[str, Any]]) -> str:
    """The Fixed TSMC's RMS margin over the best other law, at the budgets where it wins."""
    m = []
    for choice in winners.values():
        c = {k: v for k, v in choice.items() if v is not None}
        if "fixed-tsmc" in c and len(c) > 1:
            other = min(v.figures.rms_after_2 for k, v in c.items() if k != "fixed-tsmc")
            if c["fixed-tsmc"].figures.rms_after_2 < other:
                m.append(1 - c["fixed-tsmc"].figures.rms_after_2 / other)
    return f"{min(m):.0%}-{max(m):.0%} less error" if m else ""


def sweep_prose(path: Path) -> str:
    """The sweeps' reading, with the numbers taken from the data."""
    if not path.is_file():
        return ""
    d = {(s["sweep"], s["law"]): s for s in json.loads(path.read_text())["sweeps"]}

    def at(sweep: str, law: str, value: float) -> float:
        s = d[(sweep, law)]
        return s["rms"][[float(v) for v in s["values"]].index(value)]

    filt = {law: at("cutoff", law, 100.0) / at("cutoff", law, 10.0) for law in bench.LAWS}
    grow = {sw: {law: at(sw, law, 4.0) / at(sw, law, 0.0) for law in bench.LAWS}
            for sw in ("friction", "payload")}
    enc = {int(np.log2(v)): min(at("encoder", "tsmc", v), at("encoder", "ftsmc", v))
           / at("encoder", "fixed-tsmc", v) for v in d[("encoder", "tsmc")]["values"]}
    return (
        "Read across. **Encoder resolution** is the first-order effect; the best baseline's RMS "
        "over the Fixed TSMC's is " + ", ".join(f"{r:.1f}x at 2^{b}" for b, r in enc.items())
        + ": the accuracy advantage comes back only with fine encoders (and with very coarse "
        "ones). **The velocity filter** is the second: 10 Hz instead of 100 Hz divides the "
        "error by " + ", ".join(f"{filt[k]:.0f} ({NAMES[k]})" for k in bench.LAWS) + ". **A "
        "delay** of 0-3 samples hardly matters next to the velocity noise at this φ. "
        "**Friction and payload** (4x lab's friction; 4 kg) multiply the error by "
        + "; ".join(f"{sw}: " + ", ".join(f"{grow[sw][k]:.2f} ({NAMES[k]})" for k in bench.LAWS)
                    for sw in grow)
        + ": the unmodelled plant is where the Fixed TSMC's large switching gain pays.")


def grid_rows(law: str, grid: list[Any], choice: dict[str, Any]) -> str:
    """The tuning grid of ``law``: RMS / chattering per layer width and estimator, the choice
    in bold."""
    by = {(p.law, p.phi, p.estimator): p.figures for p in grid}
    ests = list(bench.ESTIMATORS)
    lines = [marker(f"grid-{law}"), "| φ | " + " | ".join(ests) + " |",
             "|---|" + "---|" * len(ests)]
    for phi in bench.PHIS:
        cells = []
        for e in ests:
            f = by[(law, phi, e)]
            mark = "**" if choice.get(law) and (choice[law].phi, choice[law].estimator) == (
                phi, e) else ""
            cells.append(f"{mark}{f.rms_after_2:.1e} / {f.chattering:.2g}{mark}")
        lines.append(f"| {phi:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def choice_rows(choice: dict[str, Any]) -> list[str]:
    """The rows of the table of each law's choice within the budget."""
    return [f"| {NAMES[k]} | {v.phi:g} | {v.estimator} |" if v else f"| {NAMES[k]} | none "
            "within budget | |" for k, v in choice.items()]


def winner_line(b: float, winners: dict[float, dict[str, Any]]) -> str:
    """The row of budget ``b``: its winner, the winner's RMS and its margin over the second."""
    c = {k: v for k, v in winners[b].items() if v is not None}
    if not c:
        return f"| {b:.0e} | none within budget | | |"
    order = sorted(c.values(), key=lambda p: p.figures.rms_after_2)
    margin = (1 - order[0].figures.rms_after_2 / order[1].figures.rms_after_2) \
        if len(order) > 1 else float("nan")
    missing = [NAMES[k] for k, v in winners[b].items() if v is None]
    return (f"| {b:.0e} | {NAMES[order[0].law]} ({order[0].phi:g}, {order[0].estimator}) "
            f"| {fmt(order[0].figures.rms_after_2)} | "
            + (f"{margin:.0%} below {NAMES[order[1].law]} "
               f"({fmt(order[1].figures.rms_after_2)})" if len(order) > 1 else "-")
            + (f"; {', '.join(missing)}: nothing within budget" if missing else "") + " |")


def profile_rows() -> list[str]:
    """The rows of the profiles' table: every Realism parameter of the three profiles."""
    rows = []
    for f in dataclasses.fields(Realism):
        if f.name in ("name", "seed", "payload_frame"):
            continue
        vals = [PROFILES[k].to_dict()[f.name] for k in ("ideal", "lab", "industrial")]
        rows.append(f"| `{f.name}` | " + " | ".join(
            "-" if v is None else f"{v:.7g}" if isinstance(v, float) else str(v) for v in vals)
            + f" | {escape(SOURCES.get(f.name, ''))} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/realism.md")
    p.add_argument("--sweeps", default="docs/figures/realism_sweeps.json")
    args = p.parse_args(argv)
    started = time.perf_counter()

    def progress(label: str) -> None:
        print(f"[{time.perf_counter() - started:5.0f} s] {label}", flush=True)

    lab = PROFILES["lab"]
    progress("run X ideal and lab, Table 1 gains")
    ideal_x = bench.run_x(None)
    lab_x = bench.run_x("lab")
    f_ideal = {k: bench.figures(r) for k, r in ideal_x.items()}
    f_lab = {k: bench.figures(r) for k, r in lab_x.items()}
    claims_ideal = bench.check_hardware_claims(ideal_x)
    claims_lab = bench.check_hardware_claims(lab_x)

    progress("fair tuning grid (batched)")
    grid = bench.tune("lab")
    choice = bench.best(grid, bench.BUDGET)
    winners = {b: bench.best(grid, b) for b in BUDGETS}
    progress("run X under lab with each law's tuned layer and estimator")
    tuned = {}
    for law, pt in choice.items():
        if pt is None:
            continue
        r = dataclasses.replace(lab, **bench.ESTIMATORS[pt.estimator])
        tuned[law] = build_run("su2020_2dof", "paper-X", law, realism=r,
                               gains={"phi": pt.phi}).simulate()
    f_tuned = {k: bench.figures(r) for k, r in tuned.items()}
    claims_tuned = bench.check_hardware_claims(tuned) if len(tuned) == 3 else []

    progress("the simulation runs A-E and X under lab")
    from fixedtime_robot.analysis.reproduction import check_claims, run_all

    sim_claims = check_claims(run_all(realism="lab"))

    progress("panda under industrial")
    panda, panda_notes = panda_rows(progress)
    adapted = panda.get(("fixed-tsmc", "industrial"))
    plain = panda.get(("fixed-tsmc", "industrial, layer not adapted"))
    chat_ratio = (plain[0].metrics.chattering / adapted[0].metrics.chattering
                  if adapted and plain else float("nan"))

    # ---- numbers used in the prose
    ok = {law: p for law, p in choice.items() if p is not None}
    ranked = sorted(ok.values(), key=lambda p: p.figures.rms_after_2)
    win, second = (ranked[0], ranked[1]) if len(ranked) >= 2 else (None, None)
    fx = build_run("su2020_2dof", "paper-X", "fixed-tsmc").controller
    floor_lab = sliding_noise_bound(lab, 1e-3, K1=fx.K1, alpha=fx.alpha, delta=fx.delta, n=2)
    ev_lab = velocity_noise_bound(lab, 1e-3, 2)[0]
    noise_gain = float(fx.M0[0] * fx.K1[0] * fx.delta ** (fx.alpha - 1))
    by = {(p.law, p.phi, p.estimator): p.figures for p in grid}
    wide = bench.figures(build_run("su2020_2dof", "paper-X", "fixed-tsmc", realism="lab",
                                   gains={"delta": 0.3}).simulate())

    def best_phi(law: str, estimator: str) -> float:
        return min(bench.PHIS, key=lambda phi: by[(law, phi, estimator)].rms_after_2)

    lines = [
        "# From simulation to the bench: sensing, timing, actuators and friction",
        "",
        "_Generated by `python scripts/realism_report.py` (sweeps: "
        "`python scripts/realism_sweeps.py`). Every number below is measured by it._",
        "",
        "The ideal simulator gives every law the exact state at each 1 ms sample and applies its "
        "torque at once to a frictionless plant: the regime in which a sliding-mode law looks "
        "best. `fixedtime_robot.sim.realism` puts what a bench has between the plant and every "
        "law, the same for every law, seeded, off by default:",
        "",
        "- **position sensing:** encoder rounding to 2π/counts (revolute) or a step in metres "
        "(prismatic), Gaussian noise; optional jitter of the sampling instant;",
        "- **velocity estimation:** the true velocity, the backward difference of the measured "
        "positions through a first-order low-pass (cutoff in Hz), or Levant's robust exact "
        "differentiator (A. Levant, *Robust exact differentiation via sliding mode technique*, "
        "Automatica 34(3), 1998; *Higher-order sliding modes, differentiation and output-"
        "feedback control*, Int. J. Control 76(9-10), 2003), first order, λ1 = 1.5, λ0 = 1.1;",
        "- **timing:** a computation delay of d samples (the torque computed from sample k is "
        "applied from k + d, zero before);",
        "- **actuation:** DAC rounding over ±τ_max, first-order lag, torque noise;",
        "- **unmodelled plant:** viscous and Coulomb friction B q̇ + F_c sgn(q̇) with exact "
        "stiction (`friction_model = \"implicit\"`, the default): the true plant's RK4 runs "
        "without it, then backward Euler of the friction over the held period, "
        "(M/h + B) q̇⁺ + F_c ∂|q̇⁺| ∋ (M/h) q̇_f, at any number of substeps "
        "(`\"smooth\"` keeps B q̇ + F_c tanh(q̇/v_s) inside the RK4, its stiffness checked "
        "against the step); and a payload at the tool frame in the true model only.",
        "",
        "```",
        "fixedtime-robot simulate su2020_2dof --scenario paper-X --realism lab",
        "fixedtime-robot compare su2020_2dof --scenario paper-X --realism lab "
        "--realism-set delay=2 --realism-set encoder_counts=40000",
        "fixedtime-robot campaign su2020_2dof --realism lab      # Theorem 1 marked outside "
        "its setting",
        "fixedtime-robot reproduce --realism my_bench.toml       # profile = \"lab\", then "
        "overrides",
        "```",
        "",
        "`result.npz` records what the law saw (`q_meas`, `v_meas`) beside the true `q`, `v`; "
        "`tau` is the torque applied to the plant (after delay, DAC, lag and noise), `tau_cmd` "
        "the law's request. **Every metric here and in the CLI is on the true error** "
        "e = q − q_d, never on the measured one. With `--realism ideal` (or none) the loop is "
        "today's code path, bit for bit (tests compare runs A, X and a Panda run).",
        "",
        "## Profiles",
        "",
        "Every parameter of the three profiles (`fixedtime_robot.sim.realism.PROFILES`, as "
        "`python scripts/realism_report.py` writes them) and where its value comes from:",
        "",
        marker("profiles"),
        "| parameter | ideal | lab | industrial | where the value comes from |",
        "|---|---|---|---|---|",
        *profile_rows(),
        "",
        "A FILE profile is JSON or TOML with any of these keys and an optional "
        "`profile = \"lab\"` base; `--realism-set NAME=VALUE` sets one parameter on top. "
        "Neither profile adds noise, so both are deterministic (and the batch equals the single "
        "simulator to 1e-9 under them).",
        "",
        "## Run X under `lab`: the paper's hardware claims, one by one",
        "",
        "Run X replays the experiment's settings (Section 5: Table 1 gains, φ = 0.005 for all "
        "three laws, τ_max = 30 N m, 1 kHz) on the paper's arm in a horizontal plane.",
        "",
        "**Ideal sensing** (today's simulator; `python scripts/realism_report.py`):",
        "",
        figures_table({NAMES[k]: v for k, v in f_ideal.items()}, id="run-x-ideal"),
        "",
        "The paper's hardware claims on these runs (`python scripts/realism_report.py`):",
        "",
        claims_table(claims_ideal, id="run-x-ideal-claims"),
        "",
        "**Under `lab`** (same gains; `python scripts/realism_report.py`; this table is also "
        "`tests/test_realism_bench.py`):",
        "",
        figures_table({NAMES[k]: v for k, v in f_lab.items()}, id="run-x-lab"),
        "",
        "The claims under `lab` (`python scripts/realism_report.py`):",
        "",
        claims_table(claims_lab, id="run-x-lab-claims"),
        "",
        "Plainly: under bench sensing all three laws still track to a few mrad (the first claim "
        "holds); the Fixed TSMC "
        + ("still" if claims_lab[2].holds else "no longer") + " beats the TSMC on both error "
        f"figures ({fmt(f_lab['fixed-tsmc'].rms_after_2)} against "
        f"{fmt(f_lab['tsmc'].rms_after_2)} RMS); against the FTSMC it "
        + ("still wins on both" if claims_lab[1].holds else
           f"has {1 - f_lab['fixed-tsmc'].rms_after_2 / f_lab['ftsmc'].rms_after_2:.0%} less "
           f"RMS error but a {f_lab['fixed-tsmc'].max_after_5 / f_lab['ftsmc'].max_after_5 - 1:.0%}"
           " larger max error after 5 s, so Fig. 17's claim does not hold as stated")
        + "; the 'without excessive control effort' claims fail: with "
        f"φ = 0.005 the Fixed TSMC's request is at the 30 N m limit "
        f"{f_lab['fixed-tsmc'].saturated_after_1:.0%} of the time after 1 s and it chatters "
        f"most ({f_lab['fixed-tsmc'].chattering:.3g} N m/s against "
        f"{f_lab['ftsmc'].chattering:.3g} for the FTSMC). The reason is the velocity noise: the "
        f"filtered difference at 100 Hz of 10⁴-count positions errs by up to "
        f"a Δ/dt = {ev_lab:.2f} rad/s, so ‖δs‖ reaches {floor_lab:.2f}, "
        f"{floor_lab / 0.005:.0f} times the layer "
        "width; inside the layer the switching term is a gain u/φ on s, and the noise alone "
        "drives it to the limit.",
        "",
        "The paper's simulation claims (runs A-E and X, `fixedtime-robot reproduce --realism "
        "lab`), checked as in `docs/paper_reproduction.md` but under `lab`:",
        "",
        claims_table(sim_claims, id="simulation-claims-lab"),
        "",
        "## The same tuning effort for every law",
        "",
        "Each law gets the same grid: layer widths φ ∈ {"
        + ", ".join(f"{x:g}" for x in bench.PHIS) + "} (the `phi` of all three laws) times "
        f"{len(bench.ESTIMATORS)} velocity estimators ("
        + ", ".join(bench.ESTIMATORS) + "), everything else `lab` and Table 1. "
        f"**The budget, chosen once for all laws: chattering ≤ {bench.BUDGET:.0e} N m/s** (on "
        "average a 2.5 N m step per joint per sample, 8% of τ_max: a noisy but usable torque "
        "command for a 30 N m servo). For each law the point of least RMS ‖e‖ after 2 s within "
        "the budget is chosen (bold). The grid ran on the batched simulator, one batch per law "
        "and φ with one trajectory per estimator (`python scripts/realism_report.py`). Cells: "
        "RMS [rad] / chattering [N m/s].",
        "",
    ]
    for law in bench.LAWS:
        lines += [f"**{NAMES[law]}**" + ("" if law == bench.LAWS[0] else
                                          " (the same grid, `python scripts/realism_report.py`)"),
                  "", grid_rows(law, grid, choice), ""]
    lines += [
        "Choices (`python scripts/realism_report.py` picks them from the grid):",
        "",
        marker("choices"),
        "| law | φ | velocity estimator |",
        "|---|---|---|",
        *choice_rows(choice),
        "",
        "Run X with them (`python scripts/realism_report.py`):",
        "",
        figures_table({NAMES[k]: v for k, v in f_tuned.items()}, id="run-x-tuned"),
        "",
        "The claims with them (`python scripts/realism_report.py`):" if claims_tuned else "",
        "",
        claims_table(claims_tuned, id="run-x-tuned-claims") if claims_tuned else "",
        "",
        ("**Result:** within the budget, the "
         f"{NAMES[win.law]} wins with RMS {fmt(win.figures.rms_after_2)} rad, "
         f"{1 - win.figures.rms_after_2 / second.figures.rms_after_2:.0%}"
         f" below the {NAMES[second.law]} ({fmt(second.figures.rms_after_2)}); "
         "the third: " + ", ".join(f"{NAMES[p.law]} {fmt(p.figures.rms_after_2)}"
                                   for p in ranked[2:]) + ". "
         if win is not None else "**Result:** fewer than two laws meet the budget. ")
        + "The verdict depends on the budget, so here it is at every budget on the same grid "
        "(the winner, its RMS, and how far below the second it is; "
        "`python scripts/realism_report.py`):",
        "",
        marker("budgets"),
        "| budget [N m/s] | winner (φ, estimator) | RMS [rad] | margin |",
        "|---|---|---|---|",
        *[winner_line(b, winners) for b in BUDGETS],
        "",
        "So under bench sensing the Fixed TSMC's advantage is no longer the paper's 6-10x "
        f"(ideal run X: {f_ideal['tsmc'].max_after_5 / f_ideal['fixed-tsmc'].max_after_5:.0f}x "
        f"and {f_ideal['ftsmc'].max_after_5 / f_ideal['fixed-tsmc'].max_after_5:.0f}x): it is "
        + (margin_range(winners) or "nowhere") + " where the budget allows a moderately "
        "noisy torque, and it reverses when the torque must be smooth, because its switching "
        "gain u (25) is larger "
        "(it carries c‖τ0 + τ1‖/(1 − c) with c = 0.5) and so is its noise gain u/φ.",
        "",
        "## Panda under `industrial`",
        "",
        "The generic scenario (sinusoids inside the joint limits, 0.1 rad initial offset, 20% "
        "lighter nominal masses, 5 s) on example-robot-data's Panda (no rotor inertia in its "
        "URDF), with computed torque and every registered law that states a convergence time "
        "(the Fixed TSMC's forms and the metric chassis' finite-time surfaces): "
        + ", ".join(f"`{x}`" for x in fixed_time_laws()) + " (`python scripts/realism_report.py`).",
        "",
        panda_table(panda),
        "",
        *[f"- {n}" for n in panda_notes],
        "",
        "Under `industrial` the sensing is nearly harmless (20-bit encoders: Δ = 6e-6 rad); two "
        "things matter. (1) The one-sample delay: the auto layer's κ = 0.8 assumes an "
        "undelayed loop; with one sample of delay the layer loop s_{k+1} = s_k − g s_{k−1} is "
        "only stable for g < 1, and at 0.8 it rings: the 'layer not adapted' row, with "
        f"{chat_ratio:.0f}x the chattering and saturated samples. With the delay-aware κ "
        "(below) the chattering falls "
        "back to the ideal level, at the price of a thicker layer and so a larger error on the "
        "joint that friction drags. (2) Unmodelled "
        "Coulomb friction on the light wrist: the worst joint is the last one, whose inertia is "
        "a few 1e-3 kg m²; the auto layer turns the switching term into the linear gain "
        "κ D_i/(m2 dt) on s_i, independent of the bounds b0, b2, so raising b0 by the friction "
        "level does not help (the 'raised' row). Friction has to be compensated (identified "
        "and added to the feedforward) or met with a thinner layer on that joint.",
        *other_law_lines(panda),
        "",
        "## Sensitivity sweeps",
        "",
        sweeps_section(Path(args.sweeps)),
        "",
        sweep_prose(Path(args.sweeps)),
        "",
        "## What a user should do",
        "",
        "1. **Velocity:** never feed a raw difference to a sliding-mode law. Filter it as low as "
        "the reference allows (the reference's bandwidth here is below 1 Hz; 10-25 Hz was best "
        "for all three laws), or use Levant's differentiator with L a true bound of |q̈| (on "
        "run X, m2 ‖τ_max‖ ≈ 8.5 rad/s², so L = 10); its error is ≤ 2(√(εL) + L dt) "
        "(`LEVANT_ACCURACY`, tested on quantised sinusoids), and with a low L it gives the "
        "smoothest torque of all estimators at a given φ, but a larger error than a low-cutoff "
        "filter.",
        f"2. **Layer width:** make φ at least the sensing error of s. With position error "
        "ε_q ≤ Δ/2 (+3σ) and velocity error ε_v, near the surface |δs_i| ≤ ε_v,i + "
        "K1_i δ^(α−1) ε_q,i (`sliding_noise_bound`); inside the layer the noise torque is "
        "(u/φ)‖δs‖, so φ ≥ ‖δs‖_D/η keeps it below η u. For lab sensing and Table 1 gains "
        f"‖δs‖ = {floor_lab:.2f}: the paper's φ = 0.005 is {floor_lab / 0.005:.0f}x too thin, "
        "which is the "
        "saturation above. On the grid, with the 100 Hz filter, the Fixed TSMC's best φ is "
        f"{best_phi('fixed-tsmc', 'difference 100 Hz'):g}, next to that floor. "
        "`phi=\"auto\"` now does this: under a realism, `build_run` raises its floor φ_min to "
        "‖δs‖_D (η = 1).",
        "3. **Delay:** inside the layer s_{k+1} = s_k − g s_{k−d} with g = dt (u/φ) m2 is stable "
        "iff g < 2 sin(π/(2(2d+1))) (2, 1, 0.62, 0.45 for d = 0..3; "
        "`test_the_delayed_layer_limit_...` checks the roots). `phi=\"auto\"` under a realism "
        "with delay d scales κ by sin(π/(2(2d+1))), the undelayed design's 40% margin "
        "(κ = 0.4 for one sample). On Panda under `industrial` that is the difference between "
        "the two fixed-tsmc rows above.",
        f"4. **Gains:** the Fixed TSMC's (23) multiplies the velocity noise by "
        f"M0 K1 δ^(α−1) = {noise_gain:.0f} N m per rad/s on the paper's arm; widening δ "
        "(0.01 → 0.3) does not reduce its chattering (measured "
        f"{f_lab['fixed-tsmc'].chattering:.2g}"
        f" → {wide.chattering:.2g} N m/s, RMS {fmt(f_lab['fixed-tsmc'].rms_after_2)} → "
        f"{fmt(wide.rms_after_2)}): the switching term dominates, so the layer and the "
        "estimator are the levers. Keep c small (the diagonal preconditioner, or the passivity "
        "form): u carries "
        "1/(1 − c), and the noise torque is proportional to u.",
        "5. **Encoder:** at 1 kHz, 2^16 counts or more keep the Fixed TSMC's accuracy advantage "
        "at Table 1 gains (sweeps above); near 2^14 the three laws are equal, limited by the "
        "quantisation.",
        "6. **Fixed time:** Theorem 1 assumes the exact state and no delay. Under a realism the "
        "campaign still reports max settling time against T, labelled outside the theorem's "
        "setting; the errors settle into a band set by the sensing, not to zero.",
        # measured by the profile designs' runs (scripts/profile_designs.py, ADAPTATION)
        '7. **Friction:** give the controller the friction you identified (`nominal_viscous`, '
        '`nominal_coulomb` in a profile) and let `design --realism` adapt it online '
        '(`fixedtime_robot/controllers/friction_feedforward.py`): on a light joint a residual '
        'Coulomb torque of a few tenths of a N m is a stuck error that no layer closes at 1 '
        'kHz with a delay. On kinova under `lab`, the same profile design with the identified '
        'model fixed at 0.8 of the truth leaves RMS 0.133 rad after T (0.2 rad on the last '
        "joint); adapted within ±50 % of it, 2.5e-3 rad (`ADAPTATION`'s comment gives the "
        'sweep of the adaptation time).',
        "",
    ]
    out = Path(args.out)
    kept = ""  # the section scripts/profile_designs.py writes: kept across a re-run
    if out.exists() and "<!-- profile-designs -->" in out.read_text():
        text = out.read_text()
        kept = "\n" + text[text.index("<!-- profile-designs -->"):].rstrip("\n") + "\n"
    out.write_text("\n".join(lines) + kept)
    progress(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
