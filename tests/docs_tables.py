"""The figure tables of ``docs/`` and the README, read as data, for the stale-figure checks.

Every Markdown table in ``docs/*.md`` and ``README.md`` has a marker comment on the line right
above its header row:

- ``<!-- table: ID -->``: a table of figures. The text between the previous heading (or
  table) and the table names the command that regenerates it, and a slow test decorated with
  :func:`checks_table` ``("ID")`` regenerates it at a reduced size and compares it with the
  committed figures within a stated tolerance (:func:`compare`).
- ``<!-- table: ID timing -->``: figures of time (µs per step, periods, wall seconds). The
  command is named the same way; the figures depend on the machine and its load, so no test
  compares them (speed belongs in ``benchmarks/``, never in a timed test).
- ``<!-- table: ID record -->``: figures of a measurement whose code is no longer in the tree
  (a research prototype's): the text above it says it is a record and why it cannot be rerun;
  no test can regenerate it, and none pretends to.
- ``<!-- table: words -->``: no measured figures (definitions, options, exit codes).

``tests/test_docs_tables.py`` checks that every table carries its marker, every figure table its
command and every ID a check. ``FIXEDTIME_DOCS_DIR`` points the checks at another copy of the
docs (the test that edits a figure on purpose uses it).
"""

from __future__ import annotations

import importlib.util
import math
import os
import re
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"^<!-- table: (?P<id>[\w./-]+)(?: (?P<kind>timing|record))? -->$")
RULE = re.compile(r"^\|\s*:?-{3,}")
#: a command a reader can type: a script, the CLI, a benchmark or pytest
COMMAND = re.compile(r"`(?:nice [^`]*|\.venv/bin/)?(?:python3? (?:-m )?(?:scripts|benchmarks|"
                     r"fixedtime_robot|pytest)|fixedtime-robot |pytest )[^`]*`")
#: a number as the docs print it (``1.5``, ``.5``, ``-2e-03``)
NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
CHECKS = re.compile(r"checks_table\(((?:\s*\"[\w./-]+\",?)+)\s*\)")


def docs_dir() -> Path:
    """The docs the checks read: ``FIXEDTIME_DOCS_DIR`` or the repository's ``docs/``."""
    return Path(os.environ.get("FIXEDTIME_DOCS_DIR") or ROOT / "docs")


def documents() -> list[Path]:
    """Every Markdown file a table may sit in: ``docs/*.md`` and the README."""
    return sorted(docs_dir().glob("*.md")) + [ROOT / "README.md"]


@dataclass(frozen=True)
class Table:
    """One Markdown table.

    Attributes:
        path: the file it is in.
        line: its header row's line number (1-based).
        id: its marker's ID (``"words"`` for a table of words; None without a marker).
        kind: ``"figures"``, ``"timing"``, ``"record"`` or ``"words"`` (None without a
            marker).
        header: the header's cells.
        rows: the body's cells, row by row.
        preamble: the text between the previous heading or table and this table.
    """

    path: Path
    line: int
    id: str | None
    kind: str | None
    header: list[str]
    rows: list[list[str]] = field(repr=False)
    preamble: str = field(repr=False)

    def column(self, name: str) -> int:
        """The index of the column whose header is ``name`` (or starts with it)."""
        if name in self.header:
            return self.header.index(name)
        for i, h in enumerate(self.header):
            if h.startswith(name):
                return i
        raise KeyError(f"{self.path.name}:{self.line}: no column {name!r} in {self.header}")

    def keyed(self, key: Sequence[str]) -> dict[tuple[str, ...], list[str]]:
        """The rows by the cells of the ``key`` columns (bold and backticks stripped)."""
        idx = [self.column(k) for k in key]
        return {tuple(plain(r[i]) for i in idx): r for r in self.rows}


def cells(line: str) -> list[str]:
    """The cells of a table row (``\\|`` is a literal bar inside a cell)."""
    return [c.strip().replace("\\|", "|")
            for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


def plain(cell: str) -> str:
    """A cell without Markdown emphasis or code marks."""
    return cell.replace("**", "").replace("`", "").strip()


def read_tables(path: Path) -> Iterator[Table]:
    """Every table of ``path``, in order, with its marker and the text before it."""
    lines = path.read_text().splitlines()
    start = 0  # where the current preamble began
    i = 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("#"):
            start = i + 1
        if line.startswith("|") and i + 1 < len(lines) and RULE.match(lines[i + 1]):
            m = MARKER.match(lines[i - 1].strip()) if i else None
            kind = None if m is None else ("words" if m["id"] == "words" else
                                           m["kind"] or "figures")
            j = i + 2
            while j < len(lines) and lines[j].startswith("|"):
                j += 1
            yield Table(path=path, line=i + 1, id=None if m is None else m["id"], kind=kind,
                        header=[plain(c) for c in cells(line)],
                        rows=[cells(r) for r in lines[i + 2:j]],
                        preamble="\n".join(lines[start:i]))
            start = i = j
            continue
        i += 1


def all_tables() -> list[Table]:
    """Every table of every document."""
    return [t for p in documents() for t in read_tables(p)]


def table(doc: str, id: str) -> Table:
    """The table with marker ``id`` in ``doc`` (a name in ``docs/`` or ``"README.md"``)."""
    path = ROOT / doc if doc == "README.md" else docs_dir() / doc
    found = [t for t in read_tables(path) if t.id == id]
    if len(found) != 1:
        raise LookupError(f"{path}: {len(found)} tables marked {id!r}, expected one")
    return found[0]


def number(cell: str) -> float:
    """The first number of a cell (``**0.465**``, ``2.95e+04``, ``1.2 × 10^-3``, ``12 %``);
    NaN when it has none."""
    text = plain(cell).replace("−", "-").replace(",", "")
    m = NUMBER.search(text)
    if m is None:
        return math.nan
    value = float(m.group(0))
    p = re.match(r"\s*[×x]\s*10\^?\(?([-+]?\d+)\)?", text[m.end():])
    return value * 10.0 ** int(p.group(1)) if p else value


def numbers(cell: str) -> list[float]:
    """Every number of a cell, in order (a sentence of figures: "0.884 s, 2.9e-05 rad")."""
    return [float(x) for x in NUMBER.findall(plain(cell).replace("−", "-"))]


@dataclass(frozen=True)
class Tol:
    """How close a regenerated figure must be to the committed one: ``|new - old| <= abs +
    rel * |old|``; ``at_most`` / ``at_least`` accept any value on that side of the committed
    one beyond the tolerance (a maximum over fewer samples is at most the full run's)."""

    rel: float = 0.0
    abs: float = 0.0
    side: str = "both"  # "both", "at_most" or "at_least"

    def accepts(self, old: float, new: float) -> bool:
        """Whether ``new`` agrees with ``old``."""
        if math.isnan(old) or math.isnan(new):
            return math.isnan(old) and math.isnan(new)
        slack = self.abs + self.rel * abs(old)
        if self.side == "at_most":
            return new <= old + slack
        if self.side == "at_least":
            return new >= old - slack
        return abs(new - old) <= slack


def compare(committed: Table, regenerated: Table | Iterable[Sequence[str]], key: Sequence[str],
            columns: dict[str, Tol | str]) -> list[str]:
    """The disagreements between a committed table and its regeneration.

    Rows are matched by the ``key`` columns; only the rows the regeneration has are compared
    (a reduced size may give fewer). A column with a :class:`Tol` is compared as numbers, one
    with ``"same"`` as text (bold and code marks aside).

    Args:
        committed: the table in the docs.
        regenerated: the table the command made now (a :class:`Table`, or rows with the
            committed table's columns).
        key: the columns that name a row.
        columns: column -> tolerance (or ``"same"``).

    Returns:
        One line per disagreement, empty when the table is current.
    """
    problems, pairs = paired(committed, regenerated, key)
    for where, k, old, new in pairs:
        for name, tol in columns.items():
            a, b = old[committed.column(name)], new[committed.column(name)]
            ok = plain(a) == plain(b) if tol == "same" else tol.accepts(number(a), number(b))
            if not ok:
                problems.append(f"{where}: row {k}, {name!r}: docs say {a!r}, now {b!r}"
                                + ("" if tol == "same" else f" (tolerance {tol})"))
    return problems


def paired(committed: Table, regenerated: Table | Iterable[Sequence[str]],
           key: Sequence[str]) -> tuple[list[str], list[tuple[str, tuple[str, ...], list[str],
                                                           list[str]]]]:
    """The rows of a regeneration beside the committed ones they name (by the ``key``
    columns; a regenerated :class:`Table` in the committed table's column order).

    Returns:
        The problems of the pairing itself (a row the docs lack, no rows at all), and per
        regenerated row the docs have: where (``file:line (ID)``), its key, the committed row
        and the regenerated row.
    """
    if isinstance(regenerated, Table):
        order = [regenerated.header.index(h) if h in regenerated.header else None
                 for h in committed.header]
        rows = [["" if i is None else r[i] for i in order] for r in regenerated.rows]
    else:
        rows = [list(r) for r in regenerated]
    new = Table(committed.path, 0, committed.id, committed.kind, committed.header, rows,
                "").keyed(key)
    old = committed.keyed(key)
    where = f"{committed.path.name}:{committed.line} ({committed.id})"
    problems = [f"{where}: row {k} regenerated but not in the docs" for k in new if k not in old]
    if not new:
        problems.append(f"{where}: the regeneration gave no rows")
    return problems, [(where, k, old[k], row) for k, row in new.items() if k in old]


def script(name: str) -> ModuleType:
    """A module of ``scripts/`` (they are not a package), loaded from its file."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    spec.loader.exec_module(module)  # type: ignore[union-attr]
    return module


def assert_current(problems: list[str]) -> None:
    """Fail with every disagreement, one per line, and the advice to regenerate."""
    if problems:
        pytest.fail("stale figures (regenerate the table with the command above it):\n"
                    + "\n".join(problems), pytrace=False)


def checks_table(*ids: str) -> Callable:
    """Mark a test as the stale-figure check of the tables ``ids`` (a slow test).

    ``tests/test_docs_tables.py`` finds these calls in the test modules' source, so every
    figure table's ID must appear in one.
    """
    def mark(test: Callable) -> Callable:
        test.checks_tables = ids  # type: ignore[attr-defined]
        return pytest.mark.slow(test)
    return mark


def checked_ids(tests_dir: Path = ROOT / "tests") -> dict[str, str]:
    """ID -> the test module whose :func:`checks_table` names it."""
    found: dict[str, str] = {}
    for path in sorted(tests_dir.glob("test_*.py")):
        for m in CHECKS.finditer(path.read_text()):
            for id in re.findall(r"\"([\w./-]+)\"", m.group(1)):
                found[id] = path.name
    return found
