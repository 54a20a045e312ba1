"""design: gains from a target time; the controller file and its one code path."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.controllers.controller_file import ControllerFile, FingerprintMismatchError
from fixedtime_robot.design.common import InfeasibleTargetError, verification_failures
from fixedtime_robot.design.fixed_time import reaching_amplification, verify_gains
from fixedtime_robot.design.target import design
from fixedtime_robot.design.verify import BAND_SHARE
from fixedtime_robot.sim.build import build_run

SAMPLES = 128  # bounds with few samples: fast, and the same file serves every command


#: the targets design meets on each arm, Panda with the default law (the metric form)
TARGETS = {"su2020_2dof": (10.0, 5.0, 2.0), "panda": (5.0, 2.0)}
DRAWS = 20  # independent draws of each verification (the command's default is 200)


class Designs(dict):
    """``design(robot, T)`` for each (robot, T) asked for, made once when first asked for: the
    quick part asks for the 2-DOF arm's only (Panda's take minutes: its cases are slow)."""

    def __missing__(self, key: tuple[str, float]) -> object:
        robot, T = key
        self[key] = design(robot, T, bound_samples=SAMPLES, verify_samples=DRAWS)
        return self[key]


@pytest.fixture(scope="module")
def designs() -> Designs:
    return Designs()


@pytest.mark.slow
@pytest.mark.parametrize("robot, law", [("su2020_2dof", "fixed-tsmc"),
                                        ("panda", "fixed-tsmc-metric")])
def test_design_meets_each_target_and_effort_rises_as_the_target_falls(designs, robot, law):
    efforts = []
    for T in TARGETS[robot]:
        d = designs[robot, T]
        assert d.law == law
        assert d.T <= T and d.T > 0.8 * T  # Theorem 1 meets the target, not far below it
        assert d.Ts + d.Te == pytest.approx(d.T)
        assert d.usage["surface under the hold"] <= 1.0
        assert d.usage["reaching term under the hold"] <= 1.0
        assert "target T" in d.binding
        efforts.append(d.effort)
    assert all(a < b for a, b in zip(efforts, efforts[1:]))


@pytest.mark.parametrize("robot", ["su2020_2dof", pytest.param("panda", marks=pytest.mark.slow)])
def test_designed_gains_are_verified_with_the_torque_limits_and_the_file_states_both_times(
        designs, robot):
    for T in TARGETS[robot]:
        d = designs[robot, T]
        v, file = d.verification, d.controller_file.design
        assert file["verification"] == v and v["passed"] and v["torque_limits"]
        assert v["diverged"] == 0 and v["unsettled"] == 0 and v["max_settling"] < T
        n = len(d.controller_file.armature)
        corners = min(2**n, 128)  # the box's corners, each joint alone at +-E, the draws
        assert v["initial_conditions"] == corners + 2 * n + DRAWS
        assert file["verified_set"]["shape"] == "box" and file["verified_set"]["draws"] == DRAWS
        assert file["T_cert"] == d.T and file["T_verified"] == v["max_settling"]
        assert file["T_cert_premise_held"] == (v["at_limit"] == 0)
        # the union bound over every candidate verified on the same draws
        K = len(file["attempts"])
        assert file["epsilon"] == pytest.approx(np.log(K / 1e-3) / DRAWS)
        assert file["target_met_by"] == d.met_by == (
            "T_cert" if v["premise_held"] else "T_verified")
        assert f"T_cert = {d.T:.4g} s" in d.one_line() and "T_verified = " in d.one_line()
        assert d.one_line() == file["summary"] and d.summary().endswith(d.one_line())


@pytest.mark.slow
def test_a_panda_design_is_met_by_t_cert_only_where_its_premise_held(designs):
    for T in TARGETS["panda"]:
        d, v = designs["panda", T], designs["panda", T].verification
        assert v["max_settling"] < T
        if v["premise_held"]:
            assert d.met_by == "T_cert" and d.T <= T
        else:  # a torque limit was reached: T_cert does not apply from t = 0
            assert d.met_by == "T_verified" and v["last_at_limit"] < v["max_settling"]
    assert not designs["panda", 2.0].verification["premise_held"]  # 1 rad in 2 s saturates


def test_panda_reaching_term_is_amplified_by_the_coupling_of_joints_1_and_3():
    # the cause of the old divergence at T = 2 s: M^-1 diag(M_hat) reaches ~60 near the
    # generic reference (q2 ~ 0 aligns joints 1 and 3), where mu2 = lambda(M^-1 M_hat) < 1
    run = build_run("panda", None, "fixed-tsmc-passivity", bound_samples=SAMPLES)
    a = reaching_amplification(run, 1.0)
    assert a > 50 * run.bounds.passivity.mu2


def test_verification_catches_the_old_panda_gains_that_diverged_under_the_hold():
    run = build_run("panda", None, "fixed-tsmc-passivity", bound_samples=SAMPLES,
                    gains=dict(k=316.2, K1=5.623, K2=7.499, kappa0=31.62, phi="auto"))
    assert run.controller.convergence_time().T <= 2.0
    check = verify_gains(run, run.controller, 2.0, 1.0, samples=2, torque_limits=False)
    assert not check["passed"] and check["diverged"] >= 1  # it ends at the first ones
    whole = verify_gains(run, run.controller, 2.0, 1.0, samples=2, torque_limits=False,
                         fail_fast=False)
    assert not whole["passed"] and whole["diverged"] >= 4


@pytest.mark.slow
def test_a_target_theorem_1_cannot_certify_is_accepted_by_the_verified_time_and_says_so():
    # the passivity form's reaching limit allows no T_cert below ~3 s on Panda at 1 rad; its
    # fastest gains under the hold, verified with the torque limits, settle well within 2 s
    d = design("panda", 2.0, law="fixed-tsmc-passivity", bound_samples=SAMPLES,
               verify_samples=DRAWS)
    assert d.T > 2.0 and d.smallest_T > 2.0
    assert d.met_by == "T_verified" and d.verification["max_settling"] < 2.0
    assert d.controller_file.stated_time == (d.verification["max_settling"], "T_verified")
    assert "the target 2 s is met by T_verified" in d.one_line()


def test_the_scenario_exponents_alone_give_a_larger_smallest_T_than_the_search():
    kw = dict(law="fixed-tsmc-passivity", bound_samples=SAMPLES, verify=False)
    fixed = design("panda", 10.0, search_exponents=False, **kw)
    free = design("panda", 10.0, **kw)
    assert (fixed.gains["r"], fixed.gains["beta"]) == (1.5, 1.2)
    assert free.smallest_T < fixed.smallest_T and free.effort <= fixed.effort


def test_an_infeasible_target_names_the_smallest_feasible_time():
    with pytest.raises(InfeasibleTargetError, match=r"smallest feasible T is 0\.\d+ s"):
        design("su2020_2dof", 0.01, bound_samples=SAMPLES, torque_limits=False)


def test_design_cli_fails_on_one_line_with_exit_2_for_an_infeasible_target(tmp_path, capsys):
    rc = main(["design", "su2020_2dof", "--T", "0.01", "--out", str(tmp_path / "c.json"),
               "--bound-samples", str(SAMPLES), "--no-torque-limits"])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and "smallest feasible T" in err
    assert not (tmp_path / "c.json").exists()


@pytest.fixture(scope="module")
def paper_file(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("cf") / "c.json"
    assert main(["design", "su2020_2dof", "--T", "5", "--out", str(path),
                 "--bound-samples", str(SAMPLES)]) == 0
    return str(path)


@pytest.fixture(scope="module")
def panda_file(designs, tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("cf") / "panda.json"
    return str(designs["panda", 5.0].controller_file.save(path))


@pytest.mark.slow
@pytest.mark.parametrize("robot, which", [("su2020_2dof", "paper_file"),
                                          ("panda", "panda_file")])
def test_bounds_simulate_and_campaign_report_the_same_T_from_one_file(robot, which, tmp_path,
                                                                     request):
    path = request.getfixturevalue(which)
    cf = ControllerFile.load(path)
    T_file = cf.theorem1["T"]
    assert main(["bounds", robot, "--controller-file", path,
                 "--json", str(tmp_path / "b.json")]) == 0
    T_bounds = json.loads((tmp_path / "b.json").read_text())["theorem1"]["T"]
    assert main(["simulate", robot, "--controller-file", path, "--duration",
                 "0.3", "--no-plot", "--out", str(tmp_path / "sim")]) in (0, 1)
    T_sim = json.loads((tmp_path / "sim" / "result.json").read_text())["theorem1"]["T"]
    assert main(["campaign", robot, "--controller-file", path, "--initial-conditions", "2",
                 "--error-scales", "0.1", "--duration", "1", "--saturation", "off",
                 "--laws", cf.law, "--workers", "1", "--no-progress",
                 "--out", str(tmp_path / "camp")]) == 0
    T_camp = json.loads((tmp_path / "camp" / "campaign.json").read_text())["T"]
    for T in (T_bounds, T_sim):
        assert abs(T - T_file) <= 1e-12
    assert T_file <= 5.0
    # the campaign judges by the time the file stands for: T_cert, or T_verified
    assert abs(T_camp - cf.stated_time[0]) <= 1e-12


@pytest.mark.parametrize("argv, what", [
    (["simulate", "panda"], "another URDF"),
    (["simulate", "su2020_2dof", "--armature", "1"], "designed with rotor inertia [5.0, 5.0] "
     "kg m^2, this arm has [1.0, 1.0] (argument): drop --armature"),
])
def test_a_controller_file_for_another_arm_or_nominal_model_is_rejected(
        paper_file, tmp_path, capsys, argv, what):
    rc = main([*argv, "--controller-file", paper_file, "--no-plot", "--duration", "0.1",
               "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and what in err and len(err.strip().splitlines()) == 1


def test_a_controller_file_with_edited_inertias_is_rejected(paper_file, tmp_path):
    doc = json.loads(open(paper_file).read())
    doc["nominal"] = {"mass_scale": 0.9}
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(FingerprintMismatchError, match="another nominal model"):
        build_run("su2020_2dof", controller_file=bad)


def test_the_controller_file_records_law_gains_bounds_nominal_and_fingerprints(paper_file):
    cf = ControllerFile.load(paper_file)
    assert cf.law == "fixed-tsmc" and cf.nominal == {"mass_scale": 0.8}
    assert len(cf.urdf_sha256) == 64 and len(cf.nominal_sha256) == 64
    assert cf.bounds["m1"] > 0 and cf.gains["phi"] == "auto"
    assert np.allclose(cf.armature, [5.0, 5.0])


# ------------------------------------------------------------------ the controller in a loop
def test_the_loop_controller_from_a_file_tracks_the_arm_in_a_hand_written_loop(paper_file):
    import pinocchio as pin

    from fixedtime_robot.model.robots import load_robot
    from fixedtime_robot.sim.loop import load_controller, saturate

    ctrl = load_controller(paper_file)
    plant = load_robot("su2020_2dof")
    data = plant.model.createData()
    q, v, dt = np.array([0.3, -0.2]), np.zeros(2), ctrl.dt
    q_d = np.zeros(2)
    for k in range(2000):  # 2 s, semi-implicit Euler on the true plant, 1 ms hold
        tau = ctrl(k * dt, q, v, q_d, np.zeros(2), np.zeros(2))
        assert np.all(np.abs(tau) <= ctrl.tau_max)
        a = pin.aba(plant.model, data, q, v, tau)
        v = v + dt * a
        q = q + dt * v
    assert np.linalg.norm(q - q_d) < 1e-2
    d = ctrl.diagnostics()
    assert d["calls"] == 2000 and d["law"] == "fixed-tsmc"
    assert d["theorem1"]["T"] == pytest.approx(ControllerFile.load(paper_file).theorem1["T"])
    assert d["layer_gain_stable"]
    assert saturate([5.0, -300.0], [10.0, 100.0]).tolist() == [5.0, -100.0]


def test_the_loop_controller_rejects_a_file_for_another_arm(paper_file):
    from fixedtime_robot.sim.loop import load_controller

    with pytest.raises(FingerprintMismatchError, match="another URDF"):
        load_controller(paper_file, "panda")


def test_a_bounds_json_for_another_nominal_model_is_rejected(tmp_path, capsys):
    bjson = tmp_path / "b.json"
    assert main(["bounds", "su2020_2dof", "--bound-samples", "128", "--holdout", "0",
                 "--json", str(bjson)]) == 0
    assert len(json.loads(bjson.read_text())["nominal_sha256"]) == 64
    capsys.readouterr()
    rc = main(["simulate", "su2020_2dof", "--bounds", str(bjson), "--mass-scale", "0.9",
               "--duration", "0.1", "--no-plot", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    assert rc == 2 and "another nominal model" in err and len(err.strip().splitlines()) == 1
    assert main(["simulate", "su2020_2dof", "--bounds", str(bjson), "--duration", "0.1",
                 "--no-plot", "--out", str(tmp_path / "ok")]) == 0


@pytest.mark.parametrize("extra", [["--mass-scale", "0.9"], ["--mass-uncertainty", "0.2"],
                                   ["--law", "fixed-tsmc-passivity"]])
def test_bounds_with_a_controller_file_refuses_options_the_file_fixes(paper_file, tmp_path,
                                                                     capsys, extra):
    rc = main(["bounds", "su2020_2dof", "--controller-file", paper_file, *extra,
               "--json", str(tmp_path / "b.json")])
    err = capsys.readouterr().err
    assert rc == 2 and extra[0] in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "b.json").exists()


def test_the_smallest_feasible_T_a_refusal_names_is_feasible_when_typed_back():
    with pytest.raises(InfeasibleTargetError) as info:
        design("su2020_2dof", 0.01, bound_samples=SAMPLES, torque_limits=False)
    named = float(re.search(r"smallest feasible T is ([\d.]+) s", str(info.value)).group(1))
    assert named >= info.value.smallest_T  # rounded up, not down
    assert design("su2020_2dof", named, bound_samples=SAMPLES, torque_limits=False).T <= named


def test_the_old_respect_torque_limits_flag_is_refused_naming_the_new_default(tmp_path,
                                                                             capsys):
    with pytest.raises(SystemExit) as stop:
        main(["design", "panda", "--T", "5", "--respect-torque-limits",
              "--out", str(tmp_path / "c.json")])
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and len(err.splitlines()) == 1
    assert "respected by default" in err and "--no-torque-limits" in err


def test_a_robust_design_from_an_uncertainty_set_rebuilds_the_same_law_from_its_file(tmp_path):
    d = design("su2020_2dof", 5.0, uncertainty_set=0.1, bound_samples=SAMPLES)
    path = d.controller_file.save(tmp_path / "robust.json")
    run = build_run("su2020_2dof", controller_file=path)
    assert run.bounds.mode == "uncertainty-set" and run.meta["nominal"]["uncertainty_set"] == 0.1
    assert run.controller.convergence_time().T == pytest.approx(d.T, abs=1e-12) and d.T <= 5.0


def test_a_candidate_whose_probe_corners_chatter_past_the_budget_ends_after_the_probe():
    # the budget is a condition on every trajectory: a corner past it fails the candidate,
    # so the verification stops at the probe instead of running the whole set out
    run = build_run("su2020_2dof", None, "fixed-tsmc-metric", bound_samples=SAMPLES)
    free = verify_gains(run, run.controller, 2.0, 0.2, samples=8, chattering=None)
    assert free["passed"] and free["initial_conditions"] == 4 + 4 + 8  # corners, axes, draws
    budget = 0.5 * free["chattering"]  # below what the corners do
    tight = verify_gains(run, run.controller, 2.0, 0.2, samples=8, chattering=budget)
    assert not tight["passed"] and tight["over_budget"] >= 1
    assert tight["initial_conditions"] < free["initial_conditions"]  # the probe's corners only


def test_a_band_wider_than_the_covered_error_fails_the_verification_and_says_so():
    """Settling into a band wider than the set it starts from proves nothing (a controller
    file refuses such a band): the verification fails whatever the trajectories did, after its
    probe alone."""
    run = build_run("su2020_2dof", "generic", "fixed-tsmc-metric", bound_samples=SAMPLES)
    ok = verify_gains(run, run.controller, 2.0, 0.05, samples=2, band=0.04)
    wide = verify_gains(run, run.controller, 2.0, 0.05, samples=2, band=0.06)
    assert ok["passed"] and "band_past_error" not in ok
    assert not wide["passed"] and wide["band_past_error"] == 0.05
    assert wide["initial_conditions"] < ok["initial_conditions"]  # the probe, no more
    assert verification_failures(wide, 2.0) == ("its band 0.06 rad is wider than the covered "
                                                "error 0.05 rad")


def test_a_band_held_only_after_half_the_target_is_measured_by_the_target_itself():
    """Where the probe corners hold no step of the ladder by BAND_SHARE T (a surface the
    velocity limits keep slow), the band is the smallest step they hold by T, one step up."""
    run = build_run("su2020_2dof", "generic", "fixed-tsmc-metric", bound_samples=SAMPLES)
    first = verify_gains(run, run.controller, 2.0, 0.05, samples=2, band=0.01,
                         measure_band=True)["band_measured"]
    w = first["worst_settling"]
    assert w[0] < 2.0 * min(w[:-1])  # a T exists with no step but the last held by T/2, the
    T = 0.5 * (w[0] + 2.0 * min(w[:-1]))  # first held by T: midway, samples from either edge
    v = verify_gains(run, run.controller, T, 0.05, samples=2, band=0.01, measure_band=True)
    m = v["band_measured"]
    assert m["held"] and m["share_of_T"] == 1.0
    assert all(x > BAND_SHARE * T for x in m["worst_settling"][:-1])
    k = next(i for i, x in enumerate(m["worst_settling"]) if x <= T)
    assert v["band"] == m["ladder"][k + 1]


def test_a_band_no_step_of_the_ladder_holds_fails_the_verification_and_says_so():
    """A measured band needs its probe corners inside a step by BAND_SHARE T, or failing that
    by T: a target too short for either fails, and the failure names the ladder and when the
    corners got in, not the settling figures of a set that was never run."""
    run = build_run("su2020_2dof", "generic", "fixed-tsmc-metric", bound_samples=SAMPLES)
    v = verify_gains(run, run.controller, 0.05, 0.05, samples=2, band=0.01, measure_band=True)
    m = v["band_measured"]
    assert not v["passed"] and not m["held"]
    assert m["share_of_T"] == 1.0
    assert not any(w <= 0.05 for w in m["worst_settling"][:-1] if w is not None)
    text = verification_failures(v, 0.05)
    assert text.startswith(f"no measured band: of the steps {m['ladder'][0]:.3g}-"
                           f"{m['ladder'][-1]:.3g} rad, none below the widest held")
    assert text.count(" s") >= len(m["ladder"]) and "from T = 0.05 s" in text
