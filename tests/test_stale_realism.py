"""The figure tables of docs/realism.md regenerated at a reduced size: stale figures fail.

The tables are written by ``python scripts/realism_report.py`` (the sweeps' by
``python scripts/realism_sweeps.py``, the profile designs' by
``python scripts/profile_designs.py --docs``). Every run here is deterministic: the ``lab`` and
``industrial`` profiles add no noise (encoder rounding, delay, DAC, lag and friction only), so a
rerun gives the docs' figures to their printed digits; the tolerances below are the printed
digits plus a margin for floating-point differences between machines, well below the 5-10 %
edit a stale figure is. The reduced size is fewer cells (grid cells, sweep columns, laws) at the
docs' own horizon, never a shorter run: the RMS after 2 s of a shorter run is another number.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
from collections.abc import Sequence
from typing import Any

import pytest
from docs_tables import NUMBER as PRINTED
from docs_tables import (
    ROOT,
    Table,
    Tol,
    assert_current,
    cells,
    checks_table,
    compare,
    paired,
    plain,
    read_tables,
    table,
)

from fixedtime_robot.analysis import hardware_replay as bench
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.realism import PROFILES

sys.path.insert(0, str(ROOT / "scripts"))
import profile_designs  # noqa: E402
import realism_report as report  # noqa: E402
import realism_sweeps as sweeps  # noqa: E402

DOC = "realism.md"
NUMBER = re.compile(PRINTED.pattern + "|nan")  # a cell may print nan

#: run X's figures (3 significant digits): max and RMS of a deterministic rerun to 2 %, the
#: chattering (total variation of a switching torque, the figure most sensitive to a flipped
#: encoder count) to 3 %, saturated samples after 1 s to half a percentage point
RUN_X = {"completed": "same", "max ‖e‖ after 5 s": Tol(rel=0.02),
         "RMS ‖e‖ after 2 s": Tol(rel=0.02), "chattering": Tol(rel=0.03),
         "saturated after 1 s": Tol(abs=0.5)}


# ---------------------------------------------------------------- helpers


def script_rows(markdown: str | Sequence[str]) -> list[list[str]]:
    """The body rows of a table a script printed (its marker, header and rule dropped)."""
    lines = markdown.splitlines() if isinstance(markdown, str) else list(markdown)
    rows = [ln for ln in lines if ln.startswith("|")]
    if len(rows) >= 2 and set(rows[1]) <= set("|-: "):
        rows = rows[2:]
    return [cells(r) for r in rows]


def half_unit(text: str, sig: int | None = None) -> float:
    """Half a unit of the last digit printed in ``text`` (``sig``: of ``sig`` significant
    digits, for %g figures whose trailing zeros were dropped)."""
    if text == "nan":
        return 0.0
    if sig is not None:
        x = abs(float(text))
        return 0.0 if x == 0 else 0.5 * 10.0 ** (math.floor(math.log10(x)) - sig + 1)
    m = re.match(r"[-+]?\d*(?:\.(\d*))?(?:[eE]([-+]?\d+))?$", text)
    return 0.5 * 10.0 ** (int(m.group(2) or 0) - len(m.group(1) or ""))


def numbers_close(committed: Table, rows: Sequence[Sequence[str]], key: Sequence[str],
                  columns: dict[str, float], sig: int | tuple | None = None,
                  new_sig: int | tuple | None = None) -> list[str]:
    """Like :func:`docs_tables.compare`, for cells of several numbers ("6.2e-03 / 5.3e+04",
    a claim's measurements): every number of the cell, in order, within the printed digits of
    both (half a unit of each one's last digit, or of ``sig`` significant digits) plus
    ``rel`` of the committed one, and the words between the numbers the same. ``sig``: the
    committed numbers' significant digits (one for all, or one per number of the cell; None:
    read from the text), ``new_sig`` the regenerated ones'."""

    def at(s: int | tuple | None, i: int) -> int | None:
        return s[i] if isinstance(s, tuple) else s

    problems, pairs = paired(committed, rows, key)
    for where, k, old, new in pairs:
        for name, rel in columns.items():
            a, b = plain(old[committed.column(name)]), plain(new[committed.column(name)])
            xa, xb = NUMBER.findall(a), NUMBER.findall(b)
            ok = NUMBER.sub("#", a) == NUMBER.sub("#", b) and len(xa) == len(xb) and all(
                (x == y == "nan") or ("nan" not in (x, y) and abs(float(x) - float(y))
                                      <= half_unit(x, at(sig, i)) + half_unit(y, at(new_sig, i))
                                      + rel * abs(float(x)))
                for i, (x, y) in enumerate(zip(xa, xb)))
            if not ok:
                problems.append(f"{where}: row {k}, {name!r}: docs say {a!r}, now {b!r} "
                                f"(tolerance: the printed digits + {rel:.0%})")
    return problems


def figure_rows(results: dict[str, Any]) -> list[list[str]]:
    """The rows of a run X table, as the report prints them."""
    return script_rows(report.figures_table({report.NAMES[k]: bench.figures(r)
                                             for k, r in results.items()}))


def claim_rows(results: dict[str, Any]) -> list[list[str]]:
    return script_rows(report.claims_table(bench.check_hardware_claims(results)))


@pytest.fixture(scope="module")
def run_x():
    """Run X with the three laws, ideal and under ``lab`` (Table 1 gains): 6 runs of 10 s."""
    return {"ideal": bench.run_x(None), "lab": bench.run_x("lab")}


# ---------------------------------------------------------------- the profiles and run X


@checks_table("realism/profiles")
def test_the_profiles_table_is_the_profiles_of_the_code():
    # configuration, not a measurement: every value exactly as fixedtime_robot.sim.realism has it
    assert_current(compare(table(DOC, "realism/profiles"), script_rows(report.profile_rows()),
                           ["parameter"], dict.fromkeys(
                               ["ideal", "lab", "industrial", "where the value"], "same")))


@checks_table("realism/run-x-ideal", "realism/run-x-ideal-claims", "realism/run-x-lab",
              "realism/run-x-lab-claims")
def test_the_run_x_tables_ideal_and_under_lab_are_current(run_x):
    problems = []
    for which in ("ideal", "lab"):
        problems += compare(table(DOC, f"realism/run-x-{which}"), figure_rows(run_x[which]),
                            ["law"], RUN_X)
        claims = table(DOC, f"realism/run-x-{which}-claims")
        rows = claim_rows(run_x[which])
        problems += compare(claims, rows, ["claim"], {"verdict": "same"})
        # the measurements (3 digits, percentages to 0.1): the rerun's to 2 %
        problems += numbers_close(claims, rows, ["claim"], {"measured": 0.02})
    assert_current(problems)


@checks_table("realism/simulation-claims-lab")
def test_the_simulation_claims_under_lab_are_current():
    # runs A-E and X under lab at the docs' size (5 s CPU: no smaller run gives these claims);
    # settling instants (printed to 1 ms) and the other measurements to 1 % (9 ms at 0.9 s: a
    # few samples of a deterministic rerun), the verdicts the same
    from fixedtime_robot.analysis.reproduction import check_claims, run_all

    committed = table(DOC, "realism/simulation-claims-lab")
    rows = script_rows(report.claims_table(check_claims(run_all(realism="lab"))))
    assert_current(compare(committed, rows, ["claim"], {"verdict": "same"})
                   + numbers_close(committed, rows, ["claim"], {"measured": 0.01}))


# ---------------------------------------------------------------- the fair tuning


def committed_grid() -> dict[tuple[str, float, str], bench.TuningPoint]:
    """The docs' tuning grid, cell by cell (RMS and chattering to their 2 printed digits)."""
    out = {}
    for law in bench.LAWS:
        t = table(DOC, f"realism/grid-{law}")
        for row in t.rows:
            for est in bench.ESTIMATORS:
                rms, chat = (float(x) for x in NUMBER.findall(plain(row[t.column(est)])))
                phi = float(plain(row[0]))
                out[(law, phi, est)] = bench.TuningPoint(
                    law, phi, est, bench.BenchFigures(math.nan, rms, chat, 0.0, True))
    return out


#: the estimators whose cells are rerun: the filtered differences, on the single simulator,
#: which equals ``bench.tune``'s batch to 1e-9 with them. Not Levant's differentiator: there the
#: single simulator and the batch disagree (fixed-tsmc, phi = 0.2, L = 10: RMS 1.29e-3 against
#: the batch's 1.22e-3, chattering 7.3e3 against 5.6e3), and a batch of one costs 2.2 s; its
#: cells are read from the docs (the full report reproduces them).
RERUN = tuple(e for e in bench.ESTIMATORS if e.startswith("difference"))


def grid_cell(law: str, phi: float, estimator: str) -> bench.TuningPoint:
    """One cell of the tuning grid, rerun on the single simulator (the batch of
    ``bench.tune`` equals it to 1e-9 under the deterministic lab profile with a filtered
    difference)."""
    realism = dataclasses.replace(PROFILES["lab"], **bench.ESTIMATORS[estimator])
    res = build_run("su2020_2dof", "paper-X", law, realism=realism,
                    gains={"phi": phi}).simulate()
    f = bench.figures(res)
    return bench.TuningPoint(law, phi, estimator, dataclasses.replace(f, saturated_after_1=0.0))


def regenerated_grid() -> tuple[dict[tuple[str, float, str], bench.TuningPoint], set]:
    """The committed grid with the cells a table depends on rerun (filtered differences only):
    the Fixed TSMC's row at its chosen layer (the paper's law), the baselines' rows at the
    paper's layer 0.005 (also the cutoff sweep's cells), every law's choice within the budget,
    and at every budget of the budget table the winner and the second, until those are all
    rerun (19 runs of 10 s instead of the grid's 144)."""
    grid = committed_grid()
    rerun: set = set()

    def rerun_cell(k: tuple[str, float, str]) -> None:
        if k not in rerun and k[2] in RERUN:
            grid[k] = grid_cell(*k)
            rerun.add(k)

    for est in RERUN:
        for cell in (("fixed-tsmc", 0.2, est), ("tsmc", 0.005, est), ("ftsmc", 0.005, est)):
            rerun_cell(cell)
    while True:
        todo = set()
        for b in (bench.BUDGET, *report.BUDGETS):
            best = [p for p in bench.best(list(grid.values()), b).values() if p is not None]
            best.sort(key=lambda p: p.figures.rms_after_2)
            todo |= {(p.law, p.phi, p.estimator) for p in (best if b == bench.BUDGET
                                                            else best[:2])}
        if {k for k in todo if k[2] in RERUN} <= rerun:
            return grid, rerun
        for k in sorted(todo - rerun):
            rerun_cell(k)


@pytest.fixture(scope="module")
def tuning():
    grid, rerun = regenerated_grid()
    points = list(grid.values())
    return points, rerun, bench.best(points, bench.BUDGET)


@checks_table("realism/grid-fixed-tsmc", "realism/grid-tsmc", "realism/grid-ftsmc")
def test_the_tuning_grids_rerun_cells_are_current(tuning):
    # each rerun cell against the docs' 2 printed digits (half a unit of the last) + 1 %
    points, rerun, choice = tuning
    problems = []
    for law in bench.LAWS:
        committed = table(DOC, f"realism/grid-{law}")
        rows = []
        for phi in sorted({k[1] for k in rerun if k[0] == law}):
            row = [f"{phi:g}"] + [""] * len(bench.ESTIMATORS)
            for i, est in enumerate(bench.ESTIMATORS):
                p = next(p for p in points if (p.law, p.phi, p.estimator) == (law, phi, est))
                row[i + 1] = (f"{p.figures.rms_after_2:.6e} / {p.figures.chattering:.6e}"
                              if (law, phi, est) in rerun else committed.keyed(["φ"])[
                                  (f"{phi:g}",)][i + 1])
            rows.append(row)
        problems += numbers_close(committed, rows, ["φ"], dict.fromkeys(bench.ESTIMATORS, 0.01),
                                  sig=2)
        # the bold cell is the law's choice within the budget
        bold = [(plain(r[0]), committed.header[i]) for r in committed.rows
                for i, c in enumerate(r) if c.startswith("**")]
        want = [] if choice[law] is None else [(f"{choice[law].phi:g}", choice[law].estimator)]
        if bold != want:
            problems.append(f"{DOC} ({committed.id}): bold cell {bold}, the choice is {want}")
    assert_current(problems)


@checks_table("realism/choices", "realism/budgets", "realism/run-x-tuned",
              "realism/run-x-tuned-claims")
def test_the_choices_the_budgets_and_run_x_with_the_choices_are_current(tuning):
    # the choices from the grid (its rerun cells where they decide), the same; the budget
    # table's winners the same, their RMS (3 digits, rerun) to 2 %, the margins (rerun RMS of
    # the winner and the second) to the printed percent + 2 %; run X with the choices as the
    # other run X tables
    points, rerun, choice = tuning
    problems = compare(table(DOC, "realism/choices"), script_rows(report.choice_rows(choice)),
                       ["law"], {"φ": "same", "velocity estimator": "same"})
    winners = {b: bench.best(points, b) for b in report.BUDGETS}
    budgets = table(DOC, "realism/budgets")
    rows = [cells(report.winner_line(b, winners)) for b in report.BUDGETS]
    problems += compare(budgets, rows, ["budget"], {"winner": "same", "RMS": Tol(rel=0.02)})
    problems += numbers_close(budgets, rows, ["budget"], {"margin": 0.02})
    tuned = {law: build_run("su2020_2dof", "paper-X", law, realism=dataclasses.replace(
        PROFILES["lab"], **bench.ESTIMATORS[p.estimator]), gains={"phi": p.phi}).simulate()
        for law, p in choice.items() if p is not None}
    problems += compare(table(DOC, "realism/run-x-tuned"), figure_rows(tuned), ["law"], RUN_X)
    claims = table(DOC, "realism/run-x-tuned-claims")
    rows = claim_rows(tuned)
    problems += compare(claims, rows, ["claim"], {"verdict": "same"})
    problems += numbers_close(claims, rows, ["claim"], {"measured": 0.02})
    assert_current(problems)


# ---------------------------------------------------------------- Panda, the sweeps


@checks_table("realism/panda-industrial")
def test_the_panda_table_is_current_for_computed_torque_and_the_passivity_form():
    # 2 of the 4 laws (computed torque and the passivity form), ideal and under industrial:
    # the auto layer's figures in the key (configuration: the same), RMS and max to 2 %,
    # chattering 3 %, the worst joint the same and its error to 2 %, saturated samples to 3
    # samples + 2 %
    panda, _ = report.panda_rows(lambda label: None,
                                 laws=["computed-torque", "fixed-tsmc-passivity"])
    committed = table(DOC, "realism/panda-industrial")
    rows = script_rows(report.panda_table(panda))
    cols = {"RMS ‖e‖ after 2 s": Tol(rel=0.02), "max ‖e‖ after 2 s": Tol(rel=0.02),
            "chattering": Tol(rel=0.03), "saturated samples": Tol(rel=0.02, abs=3)}
    assert_current(compare(committed, rows, ["law", "realism"], cols)
                   + numbers_close(committed, rows, ["law", "realism"], {"worst joint": 0.02}))


#: the sweep cells rerun at the docs' 10 s (one value away from lab's per sweep; the paper's
#: law and one baseline, 10 runs of the sweeps' 75): RMS after 2 s and chattering, each to its
#: 2 printed digits + 1 %
SWEEP_CELLS = {"encoder": (2.0 ** 16, ("fixed-tsmc", "tsmc")),
               "delay": (2, ("fixed-tsmc", "ftsmc")),
               "cutoff": (400.0, ("fixed-tsmc",)),
               "friction": (4.0, ("fixed-tsmc", "ftsmc")),
               "payload": (4.0, ("fixed-tsmc", "tsmc"))}


def sweep_label(sweep: str, value: float) -> str:
    return ("2^" + str(int(math.log2(value)))) if sweep == "encoder" else (
        "raw" if not math.isfinite(value) else f"{value:g}")


@checks_table("realism/sweep-encoder", "realism/sweep-delay", "realism/sweep-cutoff",
              "realism/sweep-friction", "realism/sweep-payload")
def test_the_sensitivity_sweeps_are_current_at_one_value_each_and_at_lab(run_x, tuning):
    # lab itself is a column of four sweeps (delay 1, cutoff 100, friction 1, payload 0):
    # run X under lab (the fixture's runs) gives it; the baselines' cutoffs 10-200 Hz are the
    # grid's rerun cells at phi = 0.005; one more value per sweep is rerun
    lab = {law: bench.figures(r) for law, r in run_x["lab"].items()}
    points, rerun, _ = tuning
    problems = []
    committed = table(DOC, "realism/sweep-cutoff")
    for law in ("tsmc", "ftsmc"):
        row, cols = [law] + [""] * (len(committed.header) - 1), {}
        for p in points:
            if (p.law, p.phi, p.estimator) in rerun and p.law == law and p.phi == 0.005:
                col = f"{float(p.estimator.split()[1]):g}"
                row[committed.column(col)] = (f"{p.figures.rms_after_2:.6e} / "
                                              f"{p.figures.chattering:.6e}")
                cols[col] = 0.01
        problems += numbers_close(committed, [row], ["law"], cols, sig=2)
    for sweep, (value, laws) in SWEEP_CELLS.items():
        committed = table(DOC, f"realism/sweep-{sweep}")
        at_lab = {"delay": 1, "cutoff": 100.0, "friction": 1.0, "payload": 0.0}.get(sweep)
        for law in bench.LAWS:
            cols, row = {}, [law] + [""] * (len(committed.header) - 1)
            if law in laws:
                rms, chat = sweeps.sweep_point(law, sweep, value)
                row[committed.column(sweep_label(sweep, value))] = f"{rms:.6e} / {chat:.6e}"
                cols[sweep_label(sweep, value)] = 0.01
            if at_lab is not None:
                row[committed.column(sweep_label(sweep, at_lab))] = (
                    f"{lab[law].rms_after_2:.6e} / {lab[law].chattering:.6e}")
                cols[sweep_label(sweep, at_lab)] = 0.01
            if cols:
                problems += numbers_close(committed, [row], ["law"], cols, sig=2)
    assert_current(problems)


# ---------------------------------------------------------------- the profile designs


#: the law whose designs are regenerated: its designs take about a second each (the fixed-time
#: laws' designs verified under a profile take minutes: tests/test_profile_design.py checks them)
DESIGN_LAW = "computed-torque-integral"


@pytest.mark.parametrize("arm, profile", [("panda", "lab"), ("kinova", None)],
                         ids=["panda", "kinova"])
@checks_table("realism/designs-panda-lab", "realism/designs-panda-industrial",
              "realism/designs-kinova-lab", "realism/designs-kinova-industrial")
def test_the_profile_design_tables_are_current_for_one_law(arm, profile, tmp_path):
    # scripts/profile_designs.py's own rows for one law on one arm: its design for the ideal
    # plant (run 10 s under both profiles: a cell of each table) and on Panda its design for
    # lab (kinova's designs for a profile take 3 s each: not rerun); the cells (3 digits:
    # RMS after T, chattering, saturated samples) and the ratio to 2 % of a deterministic
    # rerun, the verdict's words the same and its numbers (the instant it settled: a few
    # samples of 1 ms) to 1 %
    rows = profile_designs.one(arm, DESIGN_LAW, "ideal")
    if profile:
        rows += profile_designs.one(arm, DESIGN_LAW, profile)
    doc = tmp_path / "designs.md"
    doc.write_text("\n".join(profile_designs.table(rows)) + "\n")
    problems = []
    for new in read_tables(doc):
        if not new.id.startswith(f"realism/designs-{arm}-"):
            continue
        mine = [r for r in new.rows if plain(r[0]) == DESIGN_LAW]
        committed = table(DOC, new.id)
        cells3 = ["designed for the ideal plant"]
        if profile and new.id.endswith(f"-{profile}"):  # its design for the profile is rerun
            cells3.append("designed for the profile")
            problems += numbers_close(committed, mine, ["law"], {"ratio": 0.02}, sig=3,
                                      new_sig=3)
            problems += numbers_close(committed, mine, ["law"], {"verdict": 0.01})
        # RMS and chattering printed %.3g (trailing zeros dropped), saturation %.1f %
        problems += numbers_close(committed, mine, ["law"], dict.fromkeys(cells3, 0.02),
                                  sig=(3, 3, None), new_sig=(3, 3, None))
    assert_current(problems)
