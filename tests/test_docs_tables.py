"""Every table in the docs says what it holds, every figure table names the command that
regenerates it, and a slow test regenerates each one and fails on stale figures
(``tests/docs_tables.py`` has the rules)."""

from __future__ import annotations

import json
import math
import re
import shutil

import pytest
from docs_tables import (
    COMMAND,
    Tol,
    all_tables,
    assert_current,
    checked_ids,
    checks_table,
    compare,
    number,
    read_tables,
    table,
)

from fixedtime_robot.cli.main import main

TABLES = all_tables()


def _where(t) -> str:
    return f"{t.path.name}:{t.line}"


def test_every_table_in_the_docs_carries_a_marker_saying_what_it_holds():
    unmarked = [_where(t) for t in TABLES if t.kind is None]
    assert not unmarked, ("tables without a `<!-- table: ID -->`, `<!-- table: ID timing -->` "
                          f"or `<!-- table: words -->` line above the header: {unmarked}")
    assert len(TABLES) >= 60  # the docs' tables were found at all


def test_every_figure_table_names_the_command_that_regenerates_it():
    silent = [_where(t) for t in TABLES
              if t.kind in ("figures", "timing") and not COMMAND.search(t.preamble)]
    assert not silent, f"figure tables with no command in the text above them: {silent}"


def test_every_record_says_it_is_one_and_why_it_cannot_be_rerun():
    records = [t for t in TABLES if t.kind == "record"]
    unsaid = [_where(t) for t in records
              if not re.search(r"\brecord\b", t.preamble) or "not committed" not in t.preamble]
    assert not unsaid, f"record tables whose text does not say they are records: {unsaid}"
    assert len(records) <= 2  # the prototype's candidates; a new table gets a command instead


def test_every_figure_table_has_a_slow_test_that_regenerates_it_and_every_check_a_table():
    ids = {t.id for t in TABLES if t.kind == "figures"}
    checked = checked_ids()
    assert not ids - set(checked), f"figure tables no test checks: {sorted(ids - set(checked))}"
    assert not set(checked) - ids, f"checks of no table: {sorted(set(checked) - ids)}"
    dup = [t.id for t in TABLES if t.kind == "figures"]
    assert len(dup) == len(set(dup)), "two figure tables share an ID"


@pytest.mark.parametrize("cell, value", [("**0.465**", 0.465), ("2.95e+04", 2.95e4),
                                         ("1.2 × 10^-3", 1.2e-3), ("−0.5 rad", -0.5),
                                         ("12 %", 12.0), ("NOT ALL: 20 of 20", 20.0)])
def test_a_cell_reads_as_its_first_number(cell, value):
    assert number(cell) == pytest.approx(value)


def test_a_cell_without_a_number_is_nan_and_nan_agrees_only_with_nan():
    assert math.isnan(number("—"))
    assert Tol(rel=1.0).accepts(math.nan, math.nan) and not Tol(rel=1.0).accepts(math.nan, 1.0)


def test_a_one_sided_tolerance_accepts_only_its_side():
    assert Tol(abs=0.002, side="at_most").accepts(1.0, 0.5)
    assert not Tol(abs=0.002, side="at_most").accepts(1.0, 1.01)
    assert Tol(rel=0.1, side="at_least").accepts(1.0, 5.0)
    assert not Tol(rel=0.01).accepts(1.0, 1.02)


BOUNDS_COLUMNS = {"estimate": Tol(rel=2e-3)}  # Sobol samples, seeded: the digits printed


def regenerate_bounds_table(tmp_path) -> list[list[str]]:
    """``fixedtime-robot bounds su2020_2dof`` (and with ``--disturbance-bound 2.92``): the
    rows of docs/bounds.md's table, at the docs' size (1.5 s each)."""
    rows = []
    for d_M in (0.0, 2.92):
        out = tmp_path / f"b{d_M}.json"
        assert main(["bounds", "su2020_2dof", "--disturbance-bound", str(d_M),
                     "--json", str(out)]) == 0
        raw = json.loads(out.read_text())["raw"]
        if d_M:
            rows.append(["b0 raw, d_M = 2.92 (`--disturbance-bound 2.92`)", f"{raw['b0']:g}", ""])
            continue
        c = (raw["m2"] - raw["m1"]) / (raw["m1"] + raw["m2"])
        rows += [["m1", f"{raw['m1']:g}", ""], ["m2", f"{raw['m2']:g}", ""], ["c", f"{c:g}", ""],
                 ["b2 raw", f"{raw['b2']:g}", ""], ["b0 raw, d_M = 0", f"{raw['b0']:g}", ""]]
    return rows


@checks_table("bounds/paper-arm")
def test_the_bounds_table_is_current(tmp_path):
    assert_current(compare(table("bounds.md", "bounds/paper-arm"),
                           regenerate_bounds_table(tmp_path), ["quantity"], BOUNDS_COLUMNS))


def test_a_deliberately_edited_figure_fails_its_stale_check(tmp_path, monkeypatch):
    """The docs copied, one figure of the bounds table edited (c 0.377833 -> 0.397833): the
    check names the cell, the docs' value and the regenerated one."""
    docs = tmp_path / "docs"
    shutil.copytree(table("bounds.md", "bounds/paper-arm").path.parent, docs)
    text = (docs / "bounds.md").read_text()
    assert "| c | 0.377833 |" in text
    (docs / "bounds.md").write_text(text.replace("| c | 0.377833 |", "| c | 0.397833 |"))
    monkeypatch.setenv("FIXEDTIME_DOCS_DIR", str(docs))
    edited = table("bounds.md", "bounds/paper-arm")
    assert edited.path == docs / "bounds.md"
    with pytest.raises(pytest.fail.Exception, match=r"row \('c',\), 'estimate': docs say "
                                                      r"'0.397833', now '0.377833'"):
        assert_current(compare(edited, regenerate_bounds_table(tmp_path), ["quantity"],
                               BOUNDS_COLUMNS))
    monkeypatch.delenv("FIXEDTIME_DOCS_DIR")
    assert_current(compare(table("bounds.md", "bounds/paper-arm"),
                           regenerate_bounds_table(tmp_path), ["quantity"], BOUNDS_COLUMNS))


def test_the_reader_finds_a_tables_rows_marker_and_preamble(tmp_path):
    doc = tmp_path / "x.md"
    doc.write_text("# A\nGenerated by `python scripts/x.py`.\n\n<!-- table: a/b -->\n"
                   "| k | v [s] |\n|---|---|\n| one | **1.5** |\n| two \\| three | 2 |\n\n"
                   "## B\n| k |\n|---|\n| z |\n")
    first, second = read_tables(doc)
    assert (first.id, first.kind, first.line, first.header) == ("a/b", "figures", 5,
                                                                ["k", "v [s]"])
    assert first.rows == [["one", "**1.5**"], ["two | three", "2"]]
    assert COMMAND.search(first.preamble) and not COMMAND.search(second.preamble)
    assert second.kind is None
    assert compare(first, [["one", "1.6"]], ["k"], {"v [s]": Tol(rel=0.1)}) == []
    assert compare(first, [["one", "1.8"]], ["k"], {"v [s]": Tol(rel=0.1)})
