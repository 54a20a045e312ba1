"""Run X (the paper's experiment) under the `lab` realism: docs/realism.md's table as a test."""

from __future__ import annotations

import pytest

from fixedtime_robot.analysis import hardware_replay as bench
from fixedtime_robot.analysis.hardware_replay import BenchFigures, TuningPoint
from fixedtime_robot.sim.realism import PROFILES


@pytest.fixture(scope="module")
def lab_x():
    return bench.run_x(PROFILES["lab"])


# docs/realism.md, "Run X under lab, Table 1 gains": max ||e|| after 5 s, RMS after 2 s,
# chattering [N m/s]; the true error, the laws seeing encoder counts and a filtered difference.
TABLE = {"fixed-tsmc": (4.11e-3, 2.56e-3, 5.22e4), "tsmc": (4.82e-3, 3.16e-3, 4.66e4),
         "ftsmc": (4.22e-3, 2.90e-3, 3.31e4)}


def test_run_x_under_lab_all_three_laws_complete_with_the_documented_figures(lab_x):
    for law, (max5, rms, chat) in TABLE.items():
        f = bench.figures(lab_x[law])
        assert f.completed
        assert f.max_after_5 == pytest.approx(max5, rel=0.02)
        assert f.rms_after_2 == pytest.approx(rms, rel=0.02)
        assert f.chattering == pytest.approx(chat, rel=0.02)
        # what the law saw is not what the arm did: the realism was applied
        assert lab_x[law].meta["realism"]["encoder_counts"] == 10_000


def test_run_x_under_lab_the_hardware_claims_hold_or_fail_as_documented(lab_x):
    verdicts = [c.holds for c in bench.check_hardware_claims(lab_x)]
    # tracking holds; beats FTSMC holds (3% apart: it failed under the smooth friction of
    # before issue 21); beats TSMC holds; no saturation fails; least chattering fails
    assert verdicts == [True, True, True, False, False]


def test_the_fair_tuning_picks_per_law_the_least_error_within_the_one_budget():
    pts = bench.tune("lab", laws=("ftsmc",), phis=(0.005, 0.5),
                     estimators={k: bench.ESTIMATORS[k] for k in ("difference 100 Hz",
                                                                  "difference 10 Hz")},
                     duration=6.0)
    assert len(pts) == 4 and {p.phi for p in pts} == {0.005, 0.5}
    pick = bench.best(pts, budget=2e4)["ftsmc"]
    ok = [p for p in pts if p.figures.chattering <= 2e4]
    assert pick in ok and pick.figures.rms_after_2 == min(p.figures.rms_after_2 for p in ok)
    # the low cutoff filters: less chattering than 100 Hz at the same layer
    by = {(p.phi, p.estimator): p.figures for p in pts}
    assert by[(0.005, "difference 10 Hz")].chattering < by[(0.005, "difference 100 Hz")].chattering


def test_no_point_within_the_budget_is_reported_as_none():
    f = BenchFigures(1e-3, 1e-3, 5e4, 0.0, True)
    assert bench.best([TuningPoint("tsmc", 0.1, "x", f)], budget=1e4) == {"tsmc": None}
