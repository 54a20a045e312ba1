"""The design campaign script (scripts/design_campaign.py) at a reduced size: in a file of its
own, so that pytest-xdist's ``--dist loadfile`` runs it beside test_design.py's designs."""

from __future__ import annotations

import re

import numpy as np
from docs_tables import Table, Tol, assert_current, checks_table, compare, read_tables, table
from test_design import DRAWS, SAMPLES  # tests/ is on sys.path


def _split(t: Table) -> Table:
    """The campaign columns "largest, diverged / unsettled (of N)" split into one figure each."""
    rows = []
    for r in t.rows:
        extra = []
        for cell in (r[t.column("limits on")], r[t.column("limits off")]):
            largest, counts = cell.split(", ", 1)
            diverged, unsettled = counts.split(" of ")[0].split(" / ")
            extra += [largest, diverged, unsettled]
        rows.append(r + extra)
    return Table(t.path, t.line, t.id, t.kind, t.header + [
        f"{s} {k}" for s in ("on", "off") for k in ("largest", "diverged", "unsettled")],
        rows, t.preamble)


#: the reduced run makes the same designs (the same candidates and grid: the gains and T_cert to
#: their printed digits; its 128 bound samples give the 4096's bounds' T_cert to 2 units of the
#: last digit) but verifies them on 20 draws, not 200: T_verified, N and epsilon differ and are
#: not compared. Its campaigns run the first 5 of the 250 seeded draws per decade: the largest
#: settling is at most the docs' (plus 3 samples of the 1 ms hold), diverged and unsettled are
#: zero exactly when the docs' are
CAMPAIGN_COLUMNS = {"covered": "same", "gains": "same", "T_cert": Tol(abs=0.002),
                    "met by": "same",
                    **{f"{s} largest": Tol(abs=0.003, side="at_most") for s in ("on", "off")},
                    **{f"{s} {k}": Tol() for s in ("on", "off") for k in ("diverged",
                                                                           "unsettled")}}


@checks_table("design/campaign")
def test_the_design_campaign_script_settles_every_trajectory_before_each_target(tmp_path):
    # the acceptance campaign (docs/design.md) with 5 instead of 250 initial errors a decade
    # and 20 instead of 200 verification draws, on the paper's arm and UR5 (Panda's designs,
    # minutes each, are checked in test_design.py; xArm7's in the full campaign, docs/design.md)
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "design_campaign.py"
    run = subprocess.run([sys.executable, str(script), "--initial-conditions", "5",
                          "--verify-samples", str(DRAWS), "--bound-samples", str(SAMPLES),
                          "--arms", "su2020_2dof,ur5", "--table", str(tmp_path / "t.md")],
                         capture_output=True, text=True,
                         timeout=1200)
    assert run.returncode == 0, run.stdout + run.stderr
    lines = [ln for ln in run.stdout.splitlines() if " at T = " in ln]
    assert len(lines) == 4 and not any("refused" in ln for ln in lines)
    assert [ln.split(" at T = ")[0] for ln in lines].count("su2020_2dof / fixed-tsmc") == 3
    for ln in lines:
        target = float(re.search(r"at T = ([\d.]+) s", ln).group(1))
        on = re.search(r"limits on: 20 trajectories, largest settling ([\d.]+) s, 0 diverged, "
                       r"0 unsettled", ln)
        assert on and float(on.group(1)) < target, ln
        assert re.search(r"limits off: largest settling [\d.]+ s, 0 diverged", ln), ln
        T_cert = float(re.search(r"T_cert = ([\d.]+) s", ln).group(1))
        T_verified = float(re.search(r"T_verified = ([\d.]+) s", ln).group(1))
        met_by = re.search(r"met by (T_cert|T_verified)", ln).group(1)
        assert min(T_cert if met_by == "T_cert" else np.inf, T_verified) <= target
        # the union bound over the K candidates verified on the same draws
        eps = float(re.search(rf"N = {DRAWS}, epsilon = ([\d.]+)", ln).group(1))
        assert any(f"{np.log(K / 1e-3) / DRAWS:.3g}" == f"{eps:.3g}" for K in range(1, 31)), ln
    # and its rows are the docs' (docs/design.md, "The acceptance campaign") at this size
    (regenerated,) = read_tables(tmp_path / "t.md")
    assert len(regenerated.rows) == 4
    assert_current(compare(_split(table("design.md", "design/campaign")), _split(regenerated),
                           ["arm / law", "target"], CAMPAIGN_COLUMNS))
