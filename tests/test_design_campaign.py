"""The design campaign script (scripts/design_campaign.py) at a reduced size: in a file of its
own, so that pytest-xdist's ``--dist loadfile`` runs it beside test_design.py's designs."""

from __future__ import annotations

import re

import numpy as np
import pytest
from test_design import DRAWS, SAMPLES  # tests/ is on sys.path


@pytest.mark.slow
def test_the_design_campaign_script_settles_every_trajectory_before_each_target():
    # the acceptance campaign (docs/design.md) with 5 instead of 250 initial errors a decade
    # and 20 instead of 200 verification draws, on the paper's arm and UR5 (Panda's designs,
    # minutes each, are checked in test_design.py; xArm7's in the full campaign, docs/design.md)
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "design_campaign.py"
    run = subprocess.run([sys.executable, str(script), "--initial-conditions", "5",
                          "--verify-samples", str(DRAWS), "--bound-samples", str(SAMPLES),
                          "--arms", "su2020_2dof,ur5"],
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
