"""The paper's claims, each a test with numbers, on the runs of SPEC's table."""

from __future__ import annotations

import numpy as np
import pytest

from fixedtime_robot.analysis.comparison import compare
from fixedtime_robot.analysis.reproduction import chattering_ratios, check_claims, run_all
from fixedtime_robot.cli import main


@pytest.fixture(scope="module")
def runs():
    return run_all()


def t_settle(res, eps=1e-2):
    return res.metrics.settling[eps]


def test_run_a_fixed_tsmc_reaches_1e_2_sooner_than_tsmc(runs):
    fixed, tsmc = t_settle(runs["A"]["fixed-tsmc"]), t_settle(runs["A"]["tsmc"])
    assert fixed < tsmc
    assert fixed < 1.0 < 1.5 < tsmc  # measured 0.88 s against 1.98 s


@pytest.mark.parametrize("run", ["C", "E"])
def test_continuous_fixed_tsmc_settles_sooner_than_continuous_ftsmc(runs, run):
    phis = [runs[run][c].meta["gains"]["phi"] for c in ("fixed-tsmc", "ftsmc")]
    assert phis == [0.005, 0.005]
    assert t_settle(runs[run]["fixed-tsmc"]) < t_settle(runs[run]["ftsmc"])


def test_run_d_with_larger_k0_settles_sooner_than_run_c(runs):
    assert t_settle(runs["D"]["fixed-tsmc"]) < t_settle(runs["C"]["fixed-tsmc"]) - 0.2


def test_continuous_forms_chatter_at_least_100x_less(runs):
    ratios = chattering_ratios(runs)
    assert set(ratios) == {"fixed-tsmc", "tsmc", "ftsmc"}
    assert all(r >= 100 for r in ratios.values()), ratios
    assert ratios["fixed-tsmc"] == pytest.approx(1000, rel=0.2)  # independent: about 1000x


def test_every_run_stays_within_the_torque_limits_and_reports_saturation(runs):
    for rr in runs.values():
        for res in rr.values():
            assert np.all(np.abs(res.tau) <= res.tau_max + 1e-12)
            sat = np.any(np.abs(res.tau_cmd) > res.tau_max, axis=1).mean()
            assert res.metrics.saturated_fraction == pytest.approx(sat)
    # saturation acts on the discontinuous law in run A, never on the continuous one in run B
    assert runs["A"]["fixed-tsmc"].metrics.saturated_fraction > 0.01
    assert runs["B"]["fixed-tsmc"].metrics.saturated_fraction == 0.0


def test_every_controller_tracks_in_every_run(runs):
    for rr in runs.values():
        for res in rr.values():
            assert res.ok and res.metrics.final_error < 1e-2


def test_run_x_matches_the_independent_implementation(runs):
    after5 = {c: r.error_norm[r.t >= 5.0].max() for c, r in runs["X"].items()}
    assert after5["fixed-tsmc"] == pytest.approx(7e-6, rel=0.3)
    assert after5["tsmc"] == pytest.approx(4e-5, rel=0.3)
    assert after5["ftsmc"] == pytest.approx(7e-5, rel=0.3)


def test_all_claims_hold(runs):
    claims = check_claims(runs)
    assert len(claims) == 8
    failed = [c.text for c in claims if not c.holds]
    assert not failed, failed


def test_compare_writes_tables_and_figures_for_every_controller(tmp_path):
    cmp_ = compare("su2020_2dof", ["fixed-tsmc", "ftsmc", "computed-torque"], "paper-C",
                   out=tmp_path, duration=3.0)
    for name in ("metrics.md", "metrics.csv", "errors.png", "torques.png"):
        assert (tmp_path / name).is_file()
    csv = (tmp_path / "metrics.csv").read_text().splitlines()
    assert len(csv) == 4 and csv[0].startswith("controller,status")
    assert (tmp_path / "ftsmc" / "result.npz").is_file()
    md = (tmp_path / "metrics.md").read_text()
    assert md.count("\n|") == 5  # header, separator, three rows
    # the same plant, nominal model and bounds for every law
    metas = [r.meta for r in cmp_.results.values()]
    assert all(m["nominal"] == metas[0]["nominal"] for m in metas)


def test_compare_cli_exits_2_on_an_unknown_controller(tmp_path, capsys):
    assert main(["compare", "su2020_2dof", "--laws", "fixed-tsmc,nope",
                 "--out", str(tmp_path)]) == 2
    assert "unknown controller 'nope'" in capsys.readouterr().err
