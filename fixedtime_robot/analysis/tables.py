"""Tables of results: Markdown and CSV, written the same way by every analysis."""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Sequence
from pathlib import Path

from ..files.outputs import atomic_write_text

__all__ = ["markdown_table", "write_csv", "escape"]


def escape(cell: str) -> str:
    """Escape the pipes of a Markdown table cell."""
    return cell.replace("|", "\\|")


def markdown_table(rows: Sequence[dict[str, str]], columns: Sequence[str]) -> str:
    """A Markdown table of ``rows`` with the header ``columns``."""
    head = "| " + " | ".join(columns) + " |"
    sep = "|" + "|".join("---" for _ in columns) + "|"
    body = ["| " + " | ".join(escape(str(r.get(c, ""))) for c in columns) + " |" for r in rows]
    return "\n".join([head, sep, *body])


def write_csv(rows: Sequence[dict[str, str]], path: str | os.PathLike[str],
              columns: Sequence[str]) -> Path:
    """Write ``rows`` as CSV with the header ``columns``."""
    buf = io.StringIO(newline="")
    w = csv.DictWriter(buf, fieldnames=list(columns))
    w.writeheader()
    w.writerows(rows)
    return atomic_write_text(Path(path), buf.getvalue())
