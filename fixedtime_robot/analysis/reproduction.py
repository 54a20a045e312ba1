"""Reproduce the paper's runs A-E and X (SPEC's table), with figures and a report of its claims.

Figures are named after the paper's:

- fig02-fig04 (run A): errors of Fixed TSMC (24) vs TSMC [17]; torques of each.
- fig05-fig06 (run B): errors of the continuous (60) vs discontinuous Fixed TSMC; torques.
- fig07-fig08 (run C): errors of Fixed TSMC vs FTSMC [20] (both continuous, with d1); torques.
- fig09-fig10 (run D): as C with K0 = diag(5, 4), against run C's Fixed TSMC; torques.
- fig11-fig13 (run E): errors on reference (72); torques of each.
- fig17-fig20 (run X): positions against the reference, errors, torques, sliding variables.

Each claim of the paper is checked with numbers and reported as holds or fails.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..files.outputs import atomic_write_text
from ..sim.build import build_run
from ..sim.results import SimulationResult
from ..sim.scenarios import SCENARIOS
from ..viz.plotting import (
    STYLES,
    joint_labels,
    log_floor,
    plot_comparison,
    save_figure,
    semilog_floored,
)
from .comparison import COLUMNS, metrics_rows, realism_note
from .tables import escape, markdown_table

__all__ = ["RUNS", "Claim", "Reproduction", "run_all", "check_claims", "chattering_ratios",
           "reproduce"]

#: run -> (scenario, controllers)
RUNS: dict[str, tuple[str, tuple[str, ...]]] = {
    "A": ("paper-A", ("fixed-tsmc", "tsmc", "ftsmc")),
    "B": ("paper-B", ("fixed-tsmc", "tsmc", "ftsmc")),
    "C": ("paper-C", ("fixed-tsmc", "ftsmc")),
    "D": ("paper-D", ("fixed-tsmc", "ftsmc")),
    "E": ("paper-E", ("fixed-tsmc", "ftsmc")),
    "X": ("paper-X", ("fixed-tsmc", "tsmc", "ftsmc")),
}

Runs = dict[str, dict[str, SimulationResult]]


@dataclass
class Claim:
    """One of the paper's claims, checked.

    Attributes:
        text: the claim.
        measured: the numbers behind the verdict.
        holds: the verdict.
    """

    text: str
    measured: str
    holds: bool


@dataclass
class Reproduction:
    """All runs, the claims and the files written."""

    runs: Runs
    claims: list[Claim]
    files: list[Path] = field(default_factory=list)


def run_all(runs: dict[str, tuple[str, tuple[str, ...]]] = RUNS,
            progress: Callable[[str], None] | None = None, realism: Any = None) -> Runs:
    """Simulate every run of :data:`RUNS` on the paper's arm.

    Args:
        runs: which runs and controllers.
        progress: called with a label before each simulation.
        realism: the same realism for every law and run (see
            :func:`~fixedtime_robot.sim.build.build_run`), or None.

    Returns:
        ``{run: {controller: result}}``.
    """
    out: Runs = {}
    for key, (scenario, controllers) in runs.items():
        out[key] = {}
        for name in controllers:
            if progress:
                progress(f"run {key} ({scenario}) {name}")
            out[key][name] = build_run("su2020_2dof", scenario, name,
                                       realism=realism).simulate()
            if out[key][name].status == "interrupted":  # Ctrl-C: stop, not at the next run
                raise KeyboardInterrupt
    return out


def _t(res: SimulationResult, eps: float = 1e-2) -> float:
    return res.metrics.settling[eps]


def _faster(a: float, b: float) -> bool:
    return bool(np.isfinite(a) and (not np.isfinite(b) or a < b))


def chattering_ratios(runs: Runs) -> dict[str, float]:
    """Chattering index of each law in run A (discontinuous) over run B (continuous)."""
    return {c: runs["A"][c].metrics.chattering / runs["B"][c].metrics.chattering
            for c in runs["A"] if c in runs["B"]}


def check_claims(runs: Runs) -> list[Claim]:
    """Check the paper's claims on the runs (see SPEC's list).

    Args:
        runs: output of :func:`run_all`.

    Returns:
        The claims, each with its numbers and verdict.
    """
    claims = []
    every = [(k, c, r) for k, rr in runs.items() for c, r in rr.items()]
    worst = max(every, key=lambda x: x[2].metrics.max_after)
    claims.append(Claim(
        "Every controller tracks (||e|| <= 1e-2 at the end of every run)",
        f"largest final ||e|| = {max(r.metrics.final_error for _, _, r in every):.2e}; largest "
        f"||e|| after the transient: {worst[2].metrics.max_after:.2e} (run {worst[0]}, "
        f"{worst[1]})",
        all(r.ok and r.metrics.final_error <= 1e-2 for _, _, r in every)))
    a = runs["A"]
    claims.append(Claim(
        "Run A: the Fixed TSMC reaches ||e|| <= 1e-2 sooner than TSMC [17]",
        f"Fixed TSMC {_t(a['fixed-tsmc']):.3f} s, TSMC {_t(a['tsmc']):.3f} s",
        _faster(_t(a["fixed-tsmc"]), _t(a["tsmc"]))))
    for key in ("C", "E"):
        r = runs[key]
        claims.append(Claim(
            f"Run {key}: the continuous Fixed TSMC settles (1e-2) sooner than the continuous "
            "FTSMC [20]",
            f"Fixed TSMC {_t(r['fixed-tsmc']):.3f} s, FTSMC {_t(r['ftsmc']):.3f} s",
            _faster(_t(r["fixed-tsmc"]), _t(r["ftsmc"]))))
    claims.append(Claim(
        "Run D (K0 = diag(5, 4)) settles sooner than run C (K0 = diag(2, 2))",
        f"run D {_t(runs['D']['fixed-tsmc']):.3f} s, run C {_t(runs['C']['fixed-tsmc']):.3f} s",
        _faster(_t(runs["D"]["fixed-tsmc"]), _t(runs["C"]["fixed-tsmc"]))))
    ratios = chattering_ratios(runs)
    claims.append(Claim(
        "The continuous forms remove chattering (index at least 100x lower than the "
        "discontinuous law, run A against run B)",
        f"chattering A/B: Fixed TSMC {a['fixed-tsmc'].metrics.chattering:.4g} / "
        f"{runs['B']['fixed-tsmc'].metrics.chattering:.4g} N m/s = {ratios['fixed-tsmc']:.0f}x; "
        f"TSMC {ratios['tsmc']:.0f}x; FTSMC {ratios['ftsmc']:.0f}x",
        min(ratios.values()) >= 100))
    fixed_peak = {k: max(rr["fixed-tsmc"].metrics.peak_torque_ratio) for k, rr in runs.items()}
    sat = {f"{k}/{c}": r.metrics.saturated_fraction for k, c, r in every}
    within = all(np.all(np.abs(r.tau) <= r.tau_max + 1e-9) for _, _, r in every)
    claims.append(Claim(
        "Without excessive torque: every run stays within the torque limits (enforced by "
        "saturation) and the continuous Fixed TSMC never saturates after 1 s",
        "peak |tau|/limit of the Fixed TSMC: "
        + ", ".join(f"{k} {v:.0%}" for k, v in fixed_peak.items())
        + "; saturated samples: " + ", ".join(f"{k} {v:.1%}" for k, v in sat.items() if v > 0),
        within and all(int(((np.abs(rr["fixed-tsmc"].tau_cmd) > rr["fixed-tsmc"].tau_max)
                            .any(1) & (rr["fixed-tsmc"].t >= 1.0)).sum()) == 0
                       for k, rr in runs.items() if k != "A")))
    x = runs["X"]
    after5 = {c: float(r.error_norm[r.t >= 5.0].max()) for c, r in x.items()}
    claims.append(Claim(
        "Run X (experiment's settings, horizontal plane, 30 N m): all three laws track, the Fixed "
        "TSMC most closely (reference: 7e-6, 4e-5, 7e-5)",
        ", ".join(f"{c} {v:.1e}" for c, v in after5.items()) + " rad max ||e|| after 5 s",
        all(v < 1e-3 for v in after5.values())
        and after5["fixed-tsmc"] <= min(after5["tsmc"], after5["ftsmc"])))
    return claims


def _positions(results: dict[str, SimulationResult], path: Path, title: str) -> Path:
    first = next(iter(results.values()))
    names = joint_labels(first)
    fig = Figure(figsize=(8, 2.4 * len(names) + 0.5), layout="constrained")
    ax = fig.subplots(len(names), 1, sharex=True, squeeze=False)
    for i, name in enumerate(names):
        ax[i, 0].plot(first.t, first.q_des[:, i], color="k", lw=2.5, alpha=0.35, label="q_d")
        for k, (label, r) in enumerate(results.items()):
            ax[i, 0].plot(r.t, r.q[:, i], lw=1, ls=STYLES[k % len(STYLES)], label=label)
        ax[i, 0].set_ylabel(f"q {name} [rad]")
    ax[0, 0].legend(fontsize=8)
    ax[0, 0].set_title(title)
    ax[-1, 0].set_xlabel("t [s]")
    return save_figure(fig, path, dpi=90)


def _sliding(results: dict[str, SimulationResult], path: Path, title: str) -> Path:
    fig = Figure(figsize=(8, 3), layout="constrained")
    ax = fig.subplots()
    norms = {label: np.linalg.norm(r.s, axis=1) for label, r in results.items()}
    floor = log_floor(*norms.values())
    for k, (label, s) in enumerate(norms.items()):
        semilog_floored(ax, results[label].t, s, floor, lw=1,
                        ls=STYLES[k % len(STYLES)], label=label)
    ax.set_ylabel("||s||")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    ax.set_title(title)
    return save_figure(fig, path, dpi=90)


def write_figures(runs: Runs, out: Path) -> list[Path]:
    """Write fig02-fig13 and fig17-fig20 into ``out``."""
    lab = {"fixed-tsmc": "Fixed TSMC", "tsmc": "TSMC [17]", "ftsmc": "FTSMC [20]"}

    def named(rr: dict[str, SimulationResult]) -> dict[str, SimulationResult]:
        return {lab[k]: v for k, v in rr.items()}

    A, B, C, D, E, X = (runs[k] for k in "ABCDEX")
    files = [
        plot_comparison(named(A), out / "fig02.png", title="Run A: tracking errors"),
        plot_comparison({"Fixed TSMC": A["fixed-tsmc"]}, out / "fig03.png", quantity="torque",
                        title="Run A: torques, Fixed TSMC (24)"),
        plot_comparison({"TSMC [17]": A["tsmc"]}, out / "fig04.png", quantity="torque",
                        title="Run A: torques, TSMC [17]"),
        plot_comparison({"continuous (60)": B["fixed-tsmc"], "discontinuous (24)":
                         A["fixed-tsmc"]}, out / "fig05.png",
                        title="Run B: errors, Fixed TSMC continuous vs discontinuous"),
        plot_comparison({"Fixed TSMC (60)": B["fixed-tsmc"]}, out / "fig06.png",
                        quantity="torque", title="Run B: torques, continuous Fixed TSMC"),
        plot_comparison(named(C), out / "fig07.png", title="Run C: errors (with d1)"),
        plot_comparison(named(C), out / "fig08.png", quantity="torque", title="Run C: torques"),
        plot_comparison({"K0 = diag(5, 4) (D)": D["fixed-tsmc"], "K0 = diag(2, 2) (C)":
                         C["fixed-tsmc"], "FTSMC [20]": D["ftsmc"]}, out / "fig09.png",
                        title="Run D: errors, larger K0"),
        plot_comparison({"Fixed TSMC (D)": D["fixed-tsmc"]}, out / "fig10.png",
                        quantity="torque", title="Run D: torques"),
        plot_comparison(named(E), out / "fig11.png", title="Run E: errors on (72), with d1"),
        plot_comparison({"Fixed TSMC": E["fixed-tsmc"]}, out / "fig12.png", quantity="torque",
                        title="Run E: torques, Fixed TSMC"),
        plot_comparison({"FTSMC [20]": E["ftsmc"]}, out / "fig13.png", quantity="torque",
                        title="Run E: torques, FTSMC [20]"),
        _positions(named(X), out / "fig17.png", "Run X: positions"),
        plot_comparison(named(X), out / "fig18.png", title="Run X: errors"),
        plot_comparison(named(X), out / "fig19.png", quantity="torque", title="Run X: torques"),
        _sliding(named(X), out / "fig20.png", "Run X: sliding variables"),
    ]
    return files


def report_markdown(runs: Runs, claims: list[Claim], figure_dir: str = ".") -> str:
    """The reproduction report: claims, then each run's metrics and figures."""
    lines = ["# Reproduction of Su, Zheng and Mercorelli (2020)", "",
             "Generated by `fixedtime-robot reproduce` on the bundled `su2020_2dof` arm (true "
             "masses 0.5, 1.5 kg; nominal 0.8x; rotor inertia 5 kg m^2 unperturbed), 1 ms "
             "sample-and-hold, RK4, torque saturation. Gains and bounds are the paper's (SPEC).",
             "", "## The paper's claims", "",
             "| claim | measured | verdict |", "|---|---|---|"]
    for c in claims:
        lines.append(f"| {escape(c.text)} | {escape(c.measured)} | "
                     f"{'holds' if c.holds else 'FAILS'} |")
    figs = {"A": "fig02-fig04", "B": "fig05-fig06", "C": "fig07-fig08", "D": "fig09-fig10",
            "E": "fig11-fig13", "X": "fig17-fig20"}
    first_fig = {"A": "fig02", "B": "fig05", "C": "fig07", "D": "fig09", "E": "fig11",
                 "X": "fig18"}
    for key, rr in runs.items():
        sc = SCENARIOS[RUNS[key][0]]
        lines += ["", f"## Run {key}: {sc.description}", "",
                  markdown_table(metrics_rows(rr), COLUMNS), "",
                  f"Figures {figs[key]}. ![run {key}]({figure_dir}/{first_fig[key]}.png)"]
    lines += ["", "Settling times t(eps) are the first time after which ||e|| <= eps holds to "
              "the end of the run; RMS and max are taken after 2 s; chattering is the total "
              "variation of the applied torque per second; 'saturated' is the fraction of "
              "samples in which a request exceeded a limit.", ""]
    return "\n".join(lines)


def reproduce(out: str | os.PathLike[str],
              progress: Callable[[str], None] | None = None,
              realism: Any = None) -> Reproduction:
    """Run A-E and X, write the figures and ``report.md`` into ``out``.

    Args:
        out: the output directory.
        progress: called with a label before each simulation.
        realism: the same realism for every law and run, or None (ideal).

    Returns:
        The :class:`Reproduction`.
    """
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    runs = run_all(progress=progress, realism=realism)
    claims = check_claims(runs)
    files = write_figures(runs, d)
    report = d / "report.md"
    text = report_markdown(runs, claims)
    note = realism_note(runs["A"]) if "A" in runs else ""
    if note:  # realism: say so under the title
        head, _, rest = text.partition("\n\n")
        text = f"{head}\n\n{note}{rest}"
    atomic_write_text(report, text)
    return Reproduction(runs, claims, [*files, report])
