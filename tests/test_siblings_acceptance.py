"""Issue 31's first acceptance point, at a reduced size: on panda, ur5 and xarm7 at 1 ms with
the torque limits on, the TSMC and FTSMC siblings designed for T = 2 s settle into the common
band (the default law's delta) from 1 rad, or ``design`` refuses them in one line.

Reduced to fit ~3 min on 2 shared cores: the verification takes 8 corners (not 128) and 8
uniform draws (not 200), and the campaign 24 initial conditions (not 200) at ||e(0)|| = 1 rad;
every one of them must settle (the full-size figures, 200 of 200 per cell, are in
``docs/passivity_form.md``, "the siblings").
"""

from __future__ import annotations

import numpy as np
import pytest

from fixedtime_robot.analysis.campaign import run_campaign
from fixedtime_robot.design import verify
from fixedtime_robot.design.common import InfeasibleTargetError
from fixedtime_robot.design.target import design

CAMPAIGN_SAMPLES = 24


@pytest.mark.slow
@pytest.mark.parametrize("law", ["tsmc-metric", "ftsmc-metric"])
@pytest.mark.parametrize("arm", ["panda", "ur5", "xarm7"])
def test_the_siblings_designed_for_2_s_settle_into_the_common_band_from_1_rad(arm, law,
                                                                              tmp_path,
                                                                              monkeypatch):
    monkeypatch.setattr(verify, "MAX_CORNERS", 8)
    try:
        d = design(arm, 2.0, law=law, verify_samples=8)
    except InfeasibleTargetError as exc:  # the accepted alternative: refused, in one line
        assert "\n" not in str(exc) and f"no gains of {law}" in str(exc)
        return
    band = d.verification["band"]
    assert d.controller_file.design["target_met_by"] == "T_verified"  # no Theorem 1
    assert d.T_verified <= 2.0
    path = d.controller_file.save(tmp_path / f"{law}.json")
    res = run_campaign(arm, controllers=[law], controller_file=str(path),
                       samples=CAMPAIGN_SAMPLES, error_scales=[1.0], saturation=(True,),
                       workers=1, seed=3)
    assert res.delta == pytest.approx(band)  # the common band, not the campaign's default
    (cell,) = res.cells
    settled = np.isfinite(cell.settling) & ~np.asarray(cell.diverged)
    assert settled.mean() >= 0.99, f"{settled.sum()} of {settled.size} settled"
