"""Reproduce the paper's runs A-E and X; with --docs, refresh docs/paper_reproduction.md."""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from fixedtime_robot.analysis.reproduction import report_markdown, reproduce

DOCS = Path(__file__).resolve().parents[1] / "docs"
DOC_FIGURES = ("fig02", "fig05", "fig07", "fig09", "fig11", "fig18")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default="results/reproduction", help="output directory")
    p.add_argument("--docs", action="store_true",
                   help="also write docs/paper_reproduction.md and its figures")
    args = p.parse_args()
    out = Path(args.out) if not args.docs else Path(tempfile.mkdtemp())
    rep = reproduce(out, progress=print)
    for c in rep.claims:
        print(f"[{'holds' if c.holds else 'FAILS'}] {c.text}: {c.measured}")
    if args.docs:
        figs = DOCS / "figures" / "paper"
        figs.mkdir(parents=True, exist_ok=True)
        for name in DOC_FIGURES:
            shutil.copy(out / f"{name}.png", figs / f"{name}.png")
        (DOCS / "paper_reproduction.md").write_text(
            report_markdown(rep.runs, rep.claims, figure_dir="figures/paper"))
        print(f"wrote {DOCS / 'paper_reproduction.md'}")
    else:
        print(f"wrote {out / 'report.md'}")


if __name__ == "__main__":
    main()
