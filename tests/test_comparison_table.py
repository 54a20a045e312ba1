"""The head-to-head tables (docs/comparison.md, scripts/comparison_table.py) at a reduced size,
from the committed designs (tests/data/comparison/): the check row regenerated cell by cell, and
each arm's ideal row as the first draws of the same seeded set, which can only be better than
the committed row over all of them."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

from docs_tables import (
    Table,
    Tol,
    assert_current,
    checks_table,
    compare,
    number,
    plain,
    read_tables,
    table,
)

ROOT = Path(__file__).resolve().parents[1]
DOC = "comparison.md"
SCRIPT = ROOT / "scripts" / "comparison_table.py"
KEY = ["condition", "law"]
SETTLING, STOPS = "worst settling [s]", "safety stops"
FIGURES = ("RMS ‖e‖ after T [rad]", "peak τ_cmd / limit", "chattering [N m/s]",
           "energy ∫‖τ‖² dt [N² m² s]")
#: the check row rerun: the same 20 seeded draws with the same designs, so the same
#: trajectories. A sliding-mode settling instant to 2 samples (dt = 1 ms; a count of unsettled
#: trajectories, the cell's first number then, exactly); the figures to one unit of their 3rd
#: printed digit at worst (1 %); the stop counts and reasons word for word.
CHECK_COLUMNS: dict[str, Tol | str] = {SETTLING: Tol(abs=0.002), **{c: Tol(rel=0.01)
                                                                     for c in FIGURES},
                                       STOPS: "same"}
#: an arm's committed row is the worst over all its draws; the first K of them (the same
#: seeded initial conditions) give a worst that is at most it (1 %: the 3 printed digits).
SUBSET_FIGURES: dict[str, Tol | str] = {c: Tol(rel=0.01, side="at_most") for c in FIGURES}
K = 4  #: draws of panda's, xarm7's and kinova's ideal rows (about 1.7 s CPU per draw and arm)


def regenerate(tmp_path: Path, arms: list[str], condition: str, size: int) -> Path:
    """``scripts/comparison_table.py --arms ARMS --conditions CONDITION --size SIZE
    --reuse-designs`` on a copy of the committed designs (read, never written), into a new
    document: its path."""
    designs = tmp_path / "designs"
    if not designs.is_dir():
        shutil.copytree(ROOT / "tests" / "data" / "comparison", designs)
    out = tmp_path / f"comparison-{'-'.join(arms)}-{size}.md"
    run = subprocess.run([sys.executable, str(SCRIPT), "--arms", ",".join(arms), "--conditions",
                          condition, "--size", str(size), "--reuse-designs", "--designs",
                          str(designs), "--out", str(out)],
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert not re.search(r"^design \S+ / ", run.stdout, re.M)  # every design read, none made
    return out


def regenerated(out: Path, id: str) -> Table:
    """The table marked ``id`` in a regenerated document (the script writes the markers)."""
    (found,) = [t for t in read_tables(out) if t.id == id]
    return found


def trajectories(arm: str) -> int:
    """The trajectories per law of ``arm``'s committed rows (the doc's header says)."""
    head = table(DOC, f"comparison/{arm}").path.read_text().split("\n## ", 1)[0]
    m = re.search(rf"and row: .*?\b{arm}: (\d+)", head, re.S)
    assert m, f"the header of {DOC} gives no trajectory count for {arm}"
    return int(m.group(1))


def _counts(column: str, cell: str) -> dict[str, int] | None:
    """The counts of a settling or safety cell (None for a refused design or run)."""
    text = plain(cell)
    if text.startswith(("NO DESIGN", "NOT RUN")):
        return None
    if column == SETTLING:
        pats = {"not settled": r"NOT ALL: (\d+) of", "unsettled": r"(\d+) unsettled",
                "diverged": r"(\d+) diverged"}
        return {k: int(m.group(1)) if (m := re.search(p, text)) else 0 for k, p in pats.items()}
    m = re.search(r"watchdog: (\d+) of \d+ stopped \(([^)]*)\)", text)
    out = {"diverged": int(d.group(1)) if (d := re.search(r"(\d+) diverged", text)) else 0,
           "stopped": int(m.group(1)) if m else 0}
    for part in (m.group(2).split(", ") if m else []):
        why, count = part.rsplit(" ", 1)
        out[why] = int(count)
    return out


def subset_problems(full: Table, sub: Table, n: int, k: int) -> list[str]:
    """Where ``sub`` (the first ``k`` of the ``n`` trajectories) cannot be part of ``full``:
    a count c of the n is between k - (n - c) and min(k, c) over k of them; the worst settling
    over the settled ones at most the full row's (+2 ms, two samples); a refusal word for
    word; the figures at most the full row's (:data:`SUBSET_FIGURES`)."""
    where = f"{full.path.name}:{full.line} ({full.id})"
    problems = compare(full, sub, KEY, SUBSET_FIGURES)
    old = full.keyed(KEY)
    for key, row in sub.keyed(KEY).items():
        if key not in old:
            continue  # compare says so
        for col in (SETTLING, STOPS):
            a, b = old[key][full.column(col)], row[sub.column(col)]
            ca, cb = _counts(col, a), _counts(col, b)
            bad = [] if ca is None and plain(a) == plain(b) else ["refusal"]
            if ca is not None and cb is not None:
                bad = [w for w in ca.keys() | cb.keys() if not
                       max(0, k - (n - ca.get(w, 0))) <= cb.get(w, 0) <= min(k, ca.get(w, 0))]
            if col == SETTLING and ca is not None and cb is not None:
                worst = [number(x.split("worst settled")[1]) if "worst settled" in x else
                         float("nan") if "NOT ALL" in x else number(x)
                         for x in (plain(a), plain(b))]
                if worst[1] == worst[1] and not Tol(abs=0.002, side="at_most").accepts(*worst):
                    bad.append("worst settled")
            if bad:
                problems.append(f"{where}: row {key}, {col!r}: docs say {a!r} over {n}, the "
                                f"first {k} give {b!r} ({', '.join(sorted(bad))})")
    return problems


@checks_table("comparison/check-row", "comparison/ur5")
def test_the_check_row_and_the_ur5_ideal_row_are_current(tmp_path):
    check = table(DOC, "comparison/check-row")
    m = re.search(r"## The check row: (\w+) / (\w+), the first (\d+) draws",
                  check.path.read_text())
    assert m, f"{DOC} has no check row"
    arm, condition, k = m.group(1), m.group(2), int(m.group(3))
    assert "Generated by `nice -n 10 .venv/bin/python scripts/comparison_table.py" in "\n".join(
        check.path.read_text().splitlines()[:8])  # the command that regenerates it, at its top
    new = regenerated(regenerate(tmp_path, [arm], condition, k), f"comparison/{arm}")
    # the same first k seeded draws: the same trajectories, every cell to its printed digits
    problems = compare(check, new, KEY, CHECK_COLUMNS)
    if sorted(check.keyed(KEY)) != sorted(new.keyed(KEY)):
        problems.append(f"{DOC} ({check.id}): laws {sorted(check.keyed(KEY))}, now "
                        f"{sorted(new.keyed(KEY))}")
    if [[c.startswith("**") for c in r] for r in check.rows] != \
            [[c.startswith("**") for c in r] for r in new.rows]:
        problems.append(f"{DOC} ({check.id}): the bold cells moved")
    # and the committed ur5 row over all the draws holds these k of them
    problems += subset_problems(table(DOC, f"comparison/{arm}"), new, trajectories(arm), k)
    assert_current(problems)


@checks_table("comparison/panda", "comparison/xarm7", "comparison/kinova")
def test_the_ideal_rows_of_panda_xarm7_and_kinova_hold_their_first_draws(tmp_path):
    arms = ["panda", "xarm7", "kinova"]
    out = regenerate(tmp_path, arms, "ideal", K)
    problems = []
    for arm in arms:
        problems += subset_problems(table(DOC, f"comparison/{arm}"),
                                    regenerated(out, f"comparison/{arm}"), trajectories(arm), K)
    assert_current(problems)
