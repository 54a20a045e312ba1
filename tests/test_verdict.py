"""A verdict on every run: settled into its band (when), not settled, or diverged; and why a
stated settling time does not cover a run (realism, saturation, a bound exceeded, an early end)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from fixedtime_robot.analysis.campaign_records import VERDICT, CampaignResult, Cell
from fixedtime_robot.analysis.comparison import COLUMNS, compare
from fixedtime_robot.cli import main
from fixedtime_robot.controllers.registry import make_controller
from fixedtime_robot.exceptions import InvalidArgumentError
from fixedtime_robot.model.disturbances import equivalent_disturbance, parse_disturbance
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.realism import PROFILES, Realism
from fixedtime_robot.sim.results import SimulationResult
from fixedtime_robot.sim.simulator import simulate
from fixedtime_robot.sim.verdict import (
    DEFAULT_BAND,
    DISTURBANCE_TOLERANCE,
    Verdict,
    judge,
    judge_result,
    same_realism,
)
from fixedtime_robot.trajectories import PaperStep65

BOUND_REASON = "the equivalent disturbance reached"


def _stating(run, T: float, kind: str = "T_cert", **meta):
    """The run with a controller file's stated time (and more metadata), a new Run."""
    return dataclasses.replace(run, meta={**run.meta, "stated_time": {"T": T, "kind": kind},
                                          **meta})


def _peak_torque(res) -> float:
    return float(np.linalg.norm(res.tau, axis=1).max())


@pytest.fixture(scope="module")
def run_a():
    """The paper's run A, ideal: settles into delta = 0.01 rad at 0.884 s."""
    return build_run("su2020_2dof", "paper-A")


@pytest.fixture(scope="module")
def res_a(run_a):
    return run_a.simulate()


@pytest.fixture(scope="module")
def late_a(run_a):
    """Run A against a stated T_cert of 0.5 s it does not meet (it settles at 0.884 s)."""
    return _stating(run_a, 0.5).simulate()


# ---------------------------------------------------------------------- the three kinds
def test_the_papers_run_a_settles_into_its_laws_delta_before_theorem_1s_T(res_a):
    v = res_a.verdict
    assert res_a.status == "settled" and res_a.ok and res_a.converged
    assert (v.kind, v.band, v.band_source, v.late, v.reasons) == (
        "settled", 0.01, "the law's delta", False, [])
    assert v.settled_at == pytest.approx(0.884, abs=1e-9)
    assert v.stated_kind == "Theorem 1" and v.stated_time == pytest.approx(28.317, abs=1e-3)
    assert v.line() == ("settled at 0.884 s into ||e|| <= 0.01 rad (the law's delta), before "
                        "Theorem 1's T = 28.3 s")
    assert res_a.message == "ran 5001 samples to t = 5 s; " + v.line()
    assert v.stayed_within == pytest.approx(res_a.metrics.max_after, rel=1e-12)  # after 2 s
    assert v.max_disturbance is None  # settled in time: no reason looked for


def test_a_law_with_tiny_gains_does_not_settle_and_says_its_run_ended_before_T():
    res = build_run("su2020_2dof", "paper-A", duration=2.0,
                    gains={"K1": 0.05, "K2": 0.05}).simulate()
    v = res.verdict
    assert res.status == "not-settled" and res.ok and not res.converged
    assert v.kind == "not-settled" and v.settled_at is None
    assert v.final_error == pytest.approx(0.758, abs=1e-3)
    assert v.stayed_within == pytest.approx(0.847, abs=1e-3) and v.tail_from == 1.0
    assert v.stated_time == pytest.approx(172, abs=1)
    assert v.reasons[-1] == "the run ended at 2 s, before T"
    assert v.line().startswith("not settled: final ||e|| = 0.758 rad, stayed within 0.847 rad "
                               "after 1 s, band 0.01 rad (the law's delta); Theorem 1's T = "
                               "172 s does not cover this run: torque at a limit until t = ")


def test_a_diverging_run_is_judged_diverged_with_the_time_and_how_it_ended(paper_robot):
    ctrl = make_controller("computed-torque", Dynamics(paper_robot.model), Kp=1e8, Kd=1e5)
    res = simulate(paper_robot, ctrl, PaperStep65(), duration=2.0, q0=[1.0, 1.5],
                   tau_max=np.inf)
    v = res.verdict
    assert res.status == "diverged" and not res.ok and not res.converged
    assert v.kind == "diverged" and v.end == res.t[-1] and v.detail == res.message
    assert v.band == DEFAULT_BAND and v.band_source == "default"  # computed torque: no delta
    assert v.reasons == [f"the run ended early at t = {res.t[-1]:.4g} s (diverged)"]
    assert v.line().startswith(f"diverged at t = {res.t[-1]:.4g} s (the state became "
                               "non-finite between")
    bound = simulate(paper_robot, ctrl, PaperStep65(), duration=2.0, q0=[1.0, 1.5],
                     tau_max=np.inf, error_bound=5.0)
    assert bound.status == "error-bound" and bound.verdict.kind == "diverged"
    assert "exceeded the error bound 5" in bound.verdict.line()


# ---------------------------------------------------------------------- the reasons
def test_a_realism_outside_theorem_1s_setting_is_a_reason_and_names_the_profile(run_a):
    res = _stating(run_a, 0.5, duration=1.5).simulate(duration=1.5, realism="lab")
    v = res.verdict
    assert v.late and v.settled_at == pytest.approx(0.904, abs=1e-9)
    assert v.reasons[0] == "realism lab is outside Theorem 1's setting (exact state, no delay)"
    assert v.line().startswith("settled at 0.904 s into ||e|| <= 0.01 rad (the law's delta), "
                               "after T_cert = 0.5 s: realism lab is outside")
    # the realism the file was verified for is compared by its parameters, not its name
    renamed = {**PROFILES["lab"].to_dict(), "name": "bench", "seed": 7}
    same = judge_result(dataclasses.replace(res, meta={**res.meta, "design_realism": renamed}))
    assert not any("realism" in r for r in same.reasons)
    other = PROFILES["industrial"].to_dict()
    moved = judge_result(dataclasses.replace(res, meta={**res.meta, "design_realism": other}))
    assert moved.reasons[0] == ("realism lab is not the realism (industrial) the controller "
                                "file was verified for")


def test_realisms_are_the_same_setting_when_their_parameters_are():
    lab = PROFILES["lab"].to_dict()
    assert same_realism(lab, {**lab, "name": "mine", "seed": 3})
    assert same_realism(None, {"name": "ideal"}) and same_realism(None, None)
    assert not same_realism(lab, None)
    assert not same_realism(lab, {**lab, "delay": 2})
    assert same_realism({"profile": "lab"}, lab)


def test_the_torque_at_a_limit_is_a_reason_with_the_time_it_was_last_there(late_a):
    v = late_a.verdict
    assert late_a.status == "settled" and v.late and v.stated_kind == "T_cert"
    # a sliding-mode instant: to a few samples (it moved by 6 samples between CPUs and builds)
    last = late_a.metrics.last_saturated
    assert last == pytest.approx(0.809, abs=0.01)
    assert v.reasons == [f"torque at a limit until t = {last:.3g} s (Theorem 1's premise is "
                         f"none; T from there ends at {last + 0.5:.3g} s)"]
    assert v.line().startswith("settled at ") and v.line().endswith(
        "into ||e|| <= 0.01 rad (the law's delta), after T_cert = 0.5 s: " + v.reasons[0])
    assert v.short() == f"settled at {late_a.metrics.settling[1e-2]:.3g} s, after T_cert"
    assert late_a.metrics.settling[1e-2] == pytest.approx(0.884, abs=0.01)


def test_a_constant_disturbance_past_the_bounds_d_M_is_a_reason_with_its_size(run_a):
    d = parse_disturbance("constant:5", 2)  # ||d|| = 5 sqrt(2) = 7.07 N m; the bounds: d_M 0
    assert run_a.meta["bounds"]["disturbance_bound"] == 0.0 and run_a.disturbance is None
    res = _stating(run_a, 0.5).simulate(disturbance=d, duration=2.0)
    v = res.verdict
    assert v.disturbance_bound == 0.0
    assert v.max_disturbance == pytest.approx(5 * np.sqrt(2), rel=1e-4)  # the estimate's error
    assert any(r.startswith(f"{BOUND_REASON} ||d|| = 7.07 N m at t = ") and
               r.endswith("above the d_M = 0 N m the bounds assumed") for r in v.reasons)


def test_the_papers_d1_within_its_stated_bound_is_not_a_reason():
    run = build_run("su2020_2dof", "paper-C", duration=2.0)
    res = _stating(run, 0.5).simulate()
    v = res.verdict
    assert run.meta["disturbance_bound"] == pytest.approx(2.92, abs=0.01)
    assert v.late and 2.4 < v.max_disturbance < v.disturbance_bound == run.meta[
        "disturbance_bound"]
    assert not any(r.startswith(BOUND_REASON) for r in v.reasons)


def test_friction_the_bounds_do_not_know_shows_up_as_a_bound_exceeded(run_a):
    res = _stating(run_a, 0.5).simulate(
        duration=1.5, realism=Realism(coulomb=30.0, coulomb_velocity=0.5))
    v = res.verdict
    assert (v.late or v.kind == "not-settled") and v.reasons[0].startswith(
        "realism custom is outside Theorem 1's setting")
    # the implicit friction: the full Coulomb level on both sliding joints, 30 sqrt(2)
    assert 30.0 < v.max_disturbance <= 30 * np.sqrt(2) * (1 + 1e-6)
    assert any(r.startswith(BOUND_REASON) for r in v.reasons)


@pytest.mark.parametrize("arm", ["su2020_2dof", "panda"])
def test_an_ideal_run_never_reports_a_bound_exceeded(arm, late_a):
    """The estimate's own error on ideal runs (the tolerance sits 160x above the largest)."""
    if arm == "panda":
        run = build_run("panda", duration=1.0)
        res = _stating(run, 0.05).simulate()  # it settles at 0.098 s: late, so judged
        ratio = 5e-6  # measured 4.9e-6
    else:
        res, ratio = late_a, 1e-6  # measured 2.2e-7
    v = res.verdict
    assert v.late and v.max_disturbance is not None and v.disturbance_bound == 0.0
    assert v.max_disturbance <= ratio * _peak_torque(res) < DISTURBANCE_TOLERANCE * \
        _peak_torque(res)
    assert not any(r.startswith(BOUND_REASON) for r in v.reasons)


def test_the_equivalent_disturbance_of_a_held_torque_is_the_constant_d_to_1e_3(paper_robot):
    ctrl = make_controller("computed-torque", Dynamics(paper_robot.model))
    d = parse_disturbance("constant:2,-1", 2)
    res = simulate(paper_robot, ctrl, PaperStep65(), duration=1.0, q0=[0.1, 0.1],
                   disturbance=d, tau_max=np.inf)
    est = equivalent_disturbance(paper_robot.model, res.t, res.q, res.v, res.tau)
    assert est.shape == (res.t.size - 1, 2)
    err = np.abs(est - [2.0, -1.0]).max()  # the midpoint rule's O(dt^2): measured 3.1e-4 N m
    assert err <= 1e-3 and err <= 1e-5 * _peak_torque(res)
    with pytest.raises(InvalidArgumentError, match="q, v, tau"):
        equivalent_disturbance(paper_robot.model, res.t, res.q[:, :1], res.v, res.tau)


# ---------------------------------------------------------------------- the band
def test_the_band_is_the_argument_then_the_runs_band_then_the_laws_delta_then_the_default():
    t = np.linspace(0.0, 1.0, 11)
    e = np.c_[0.1 * (1.0 - t) + 0.0025, np.zeros(11)]  # ||e|| = 0.1 (1 - t) + 0.0025
    kw = dict(tau_cmd=np.zeros((11, 2)), tau_max=np.full(2, np.inf))
    band = {"value": 0.05, "source": "the controller file's band for realism lab"}
    meta = {"band": band, "gains": {"delta": 0.025}}
    v = judge(t, e, band=0.035, meta=meta, **kw)
    assert (v.band, v.band_source, v.settled_at) == (0.035, "argument", pytest.approx(0.7))
    v = judge(t, e, meta=meta, **kw)
    assert (v.band, v.band_source, v.settled_at) == (0.05, band["source"], pytest.approx(0.6))
    v = judge(t, e, meta={"gains": {"delta": 0.025}}, **kw)
    assert (v.band, v.band_source, v.settled_at) == (0.025, "the law's delta",
                                                     pytest.approx(0.8))
    v = judge(t, e, meta={}, **kw)
    assert (v.band, v.band_source, v.settled_at) == (DEFAULT_BAND, "default", pytest.approx(1.0))
    assert meta == {"band": band, "gains": {"delta": 0.025}}  # not modified
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(InvalidArgumentError, match="band"):
            judge(t, e, band=bad, **kw)
    with pytest.raises(InvalidArgumentError, match=r"meta\['band'\]"):
        judge(t, e, meta={"band": {"value": "wide"}}, **kw)


def test_a_band_given_to_simulate_judges_the_run_against_it(run_a):
    res = run_a.simulate(duration=1.0, band=0.1)
    assert res.verdict.band_source == "argument" and res.status == "settled"
    assert res.verdict.settled_at == pytest.approx(res.metrics.settling[0.1], abs=1e-12)


# ---------------------------------------------------------------------- the record
def test_a_verdict_round_trips_through_its_dict_and_refuses_what_is_out_of_range(late_a):
    v = late_a.verdict
    d = json.loads(json.dumps(v.to_dict()))
    assert d["line"] == v.line() and Verdict.from_dict(d) == v
    reasons = ["a"]
    w = Verdict("not-settled", 0.01, "default", None, 0.5, 0.6, 2.0, 5.0, reasons=reasons)
    w.reasons.append("b")
    assert reasons == ["a"]  # the verdict keeps a copy
    for bad in (dict(kind="done"), dict(band=0.0), dict(settled_at=1.0),
                dict(stated_time=1.0), dict(stated_time=1.0, stated_kind="T_guessed"),
                dict(late=True), dict(reasons="why"), dict(max_disturbance=-1.0)):
        with pytest.raises(InvalidArgumentError, match="verdict"):
            dataclasses.replace(w, **bad)
    with pytest.raises(InvalidArgumentError, match="missing keys"):
        Verdict.from_dict({"kind": "settled"})


def test_result_json_records_the_verdict_and_status_and_an_old_completed_file_is_judged(
        late_a, tmp_path):
    late_a.save(tmp_path)
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["status"] == "settled" and doc["verdict"]["line"] == late_a.verdict.line()
    back = SimulationResult.load(tmp_path)
    assert back.status == "settled" and back.verdict == late_a.verdict and back.converged
    # a file written before verdicts: status "completed", no verdict (judged on loading)
    doc.pop("verdict")
    doc.update(status="completed", message="completed 5001 samples to t = 5 s")
    (tmp_path / "result.json").write_text(json.dumps(doc))
    old = SimulationResult.load(tmp_path)
    assert old.status == "completed" and old.ok and old.converged
    assert old.verdict.line() == late_a.verdict.line()  # the same reasons, from the record


def test_a_robot_run_on_the_sim_backend_is_judged_as_simulate_judges_it(run_a):
    from fixedtime_robot.hardware.loop import run_loop
    from fixedtime_robot.hardware.registry import make_backend
    from fixedtime_robot.hardware.safety import SafetyLimits

    run = _stating(run_a, 0.5)
    be = make_backend("sim", run)
    be.connect()
    rr = run_loop(be, run.controller, run.reference, nominal=run.nominal,
                  model=run.robot.model, duration=5.0, pace=False, meta=run.meta,
                  safety=SafetyLimits(error_bound=np.inf, joint_margin=0.0,
                                      limit_time=np.inf))
    sim = run.simulate()
    assert (rr.reason, rr.result.status, rr.exit_code) == ("completed", "settled", 0)
    assert rr.result.verdict.line() == sim.verdict.line()


# ---------------------------------------------------------------------- the command line
def _cli(capsys, *args: str) -> tuple[int, list[str], str]:
    code = main(["simulate", "su2020_2dof", "--no-plot", "--no-progress", *args])
    out, err = capsys.readouterr()
    return code, out.strip().splitlines(), err


def test_simulate_prints_the_verdict_last_and_settle_by_auto_exits_1_only_when_not_settled(
        tmp_path, capsys):
    code, out, err = _cli(capsys, "--duration", "0.5", "--out", str(tmp_path / "a"))
    doc = json.loads((tmp_path / "a" / "result.json").read_text())
    assert code == 0 and doc["status"] == "not-settled"  # without the flag: exit 0, it says so
    assert out[-1] == doc["verdict"]["line"] and out[-1].startswith("not settled: final")
    assert out[-2].startswith("wrote ")
    code, out, err = _cli(capsys, "--duration", "0.5", "--out", str(tmp_path / "a"),
                          "--settle-by", "auto")
    assert code == 1 and out[-1].startswith("not settled: final")
    assert err.strip() == ("fixedtime-robot: not settled by Theorem 1's T = 28.3 s "
                           "(--settle-by auto): " + out[-1].split("; Theorem 1's T")[0])
    code, out, err = _cli(capsys, "--duration", "1.5", "--out", str(tmp_path / "b"),
                          "--settle-by", "auto")
    assert code == 0 and err == "" and out[-1].startswith("settled at 0.884 s into ||e||")
    code, out, err = _cli(capsys, "--duration", "1.5", "--out", str(tmp_path / "b"),
                          "--settle-by", "0.5")
    assert code == 1 and "not settled by 0.5 s (--settle-by 0.5)" in err


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "soon"])
def test_a_bad_settle_by_is_refused_in_one_line_with_exit_2(value, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["simulate", "su2020_2dof", "--settle-by", value])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.strip().splitlines()) == 1
    assert "--settle-by: expected auto or a time > 0 [s]" in err


def test_the_compare_table_and_the_figure_title_carry_the_verdict(tmp_path):
    cmp_ = compare("su2020_2dof", ["fixed-tsmc", "computed-torque"], "paper-A", duration=1.5,
                   out=tmp_path)
    assert COLUMNS[2] == "verdict"
    rows = {r.split("|")[1].strip(): r.split("|")[3].strip() for r in cmp_.table().splitlines()[2:]}
    assert rows["fixed-tsmc"] == "settled at 0.884 s"
    assert rows["computed-torque"] == cmp_.results["computed-torque"].verdict.short()
    assert "verdict" in (tmp_path / "metrics.csv").read_text().splitlines()[0]
    title = cmp_.results["fixed-tsmc"].plot().axes[0].get_title()
    assert title.endswith("settled at 0.884 s into ||e|| <= 0.01 rad (the law's delta), before "
                          "Theorem 1's T = 28.3 s")


def test_the_campaign_table_counts_settled_not_settled_and_diverged_per_setting():
    cell = Cell("fixed-tsmc", True, 1.0, np.array([0.5, np.nan, 0.7, np.nan]),
                np.array([False, False, False, True]))
    res = CampaignResult("su2020_2dof", "paper-A", 0.01, 5.0, 2.0, [cell])
    assert res.rows()[0][VERDICT] == "2 / 1 / 1"
