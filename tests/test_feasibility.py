"""The feasibility check of a reference against the robot's envelope (issue 30, item 4): the
torque it needs on the nominal model (with a payload range and friction), its velocity and
position, and where design, run, simulate and campaign use it."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from test_mimic import BAXTER_OTHERS

from fixedtime_robot.analysis.campaign_records import CampaignResult, Cell
from fixedtime_robot.cli import main
from fixedtime_robot.exceptions import FixedTimeRobotError, InfeasibleReferenceError
from fixedtime_robot.model.payload import with_payload
from fixedtime_robot.model.robots import BUNDLED_ROBOTS, load_robot
from fixedtime_robot.model.uncertainty import perturb_model
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.feasibility import (
    check_reference,
    check_run,
    inverse_dynamics,
    needed_torque,
)
from fixedtime_robot.sim.realism import resolve_realism
from fixedtime_robot.sim.scenarios import SCENARIOS
from fixedtime_robot.trajectories import Constant, Sinusoid, Waypoints

POSE = np.array([0.0, -0.3, 0.0, -1.8, 0.0, 1.6, 0.8])  # panda, arm reaching forward


def run_main(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.fixture(scope="module")
def panda():
    robot = load_robot("panda")
    return robot, perturb_model(robot.model, mass_scale=0.8)


def gravity(model, q):
    return pin.computeGeneralizedGravity(model, model.createData(), q)


def errors(err: str) -> list[str]:
    """stderr's lines but the warnings of other modules (a DeprecationWarning of a module
    edited elsewhere is printed once, when it is compiled)."""
    return [ln for ln in err.strip().splitlines()
            if not ln.startswith("fixedtime-robot: warning:") or "infeasible" in ln]


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_the_new_error_is_a_package_error_and_a_value_error():
    assert issubclass(InfeasibleReferenceError, FixedTimeRobotError)
    assert issubclass(InfeasibleReferenceError, ValueError)


def test_a_reference_held_still_at_a_pose_needs_exactly_the_nominal_gravity_torque(panda):
    robot, nominal = panda
    g = gravity(nominal, POSE)
    tau = inverse_dynamics(nominal, Constant(POSE), np.linspace(0, 1, 11))
    assert np.max(np.abs(tau - g)) < 1e-9
    f = check_reference(nominal, Constant(POSE), 1.0, tau_max=robot.effort_limit,
                        joint_names=robot.joint_names)
    assert f.ok and f.shortfalls == () and f.samples == 1001
    assert f.peaks["torque"] == pytest.approx(np.max(np.abs(g) / robot.effort_limit), abs=1e-9)
    assert f.peaks["velocity"] == 0.0
    assert f.line().startswith("the reference fits the envelope over 1 s")


def test_a_payload_range_needs_its_heavy_ends_torque_where_gravity_dominates_and_is_affine(
        panda):
    robot, nominal = panda
    still = Constant(POSE)
    t0 = np.zeros(1)
    tau0, tau3 = (inverse_dynamics(nominal, still, t0, payload=m)[0] for m in (0.0, 3.0))
    need = needed_torque(nominal, still, t0, payload=(0.0, 3.0))[0]
    heavier = np.abs(tau3) >= np.abs(tau0)
    assert heavier[[1, 3]].all()  # the shoulder and the elbow carry the payload's weight
    assert np.array_equal(need[heavier], np.abs(tau3)[heavier])
    assert np.array_equal(need, np.maximum(np.abs(tau0), np.abs(tau3)))
    # a point mass at the tool: the same torque as the model that carries it
    loaded = with_payload(nominal, 3.0)
    assert np.max(np.abs(tau3 - gravity(loaded, POSE))) < 1e-9
    # affine in the mass along a moving reference (the generic scenario's), not only at rest
    ref = SCENARIOS["generic"].trajectory(robot)
    t = np.linspace(0.0, 2.0, 41)
    tau_0, tau_15, tau_3 = (inverse_dynamics(nominal, ref, t, payload=m) for m in (0, 1.5, 3))
    assert np.max(np.abs(tau_15 - 0.5 * (tau_0 + tau_3))) < 1e-9
    assert np.max(np.abs(tau_3 - tau_0)) > 1.0  # and the payload matters


def test_friction_adds_its_viscous_and_coulomb_magnitudes(panda):
    robot, nominal = panda
    ref = SCENARIOS["generic"].trajectory(robot)
    t = np.linspace(0.0, 1.0, 21)
    bare = needed_torque(nominal, ref, t)
    rubbed = needed_torque(nominal, ref, t, viscous=0.5, coulomb=1.0)
    assert np.max(np.abs(rubbed - bare - (0.5 * np.abs(ref(t).v) + 1.0))) < 1e-12


def test_torque_limits_below_gravity_are_refused_naming_the_joint_the_time_and_need_over_limit(
        panda):
    robot, nominal = panda
    g = gravity(nominal, POSE)
    lim = robot.effort_limit.copy()
    lim[1] = 0.9 * abs(g[1])
    f = check_reference(nominal, Constant(POSE), 2.0, tau_max=lim, payload=(0.0, 3.0),
                        joint_names=robot.joint_names)
    assert not f.ok
    s = f.shortfalls[0]
    heavy = abs(gravity(with_payload(nominal, 3.0), POSE)[1])
    assert (s.what, s.joint, s.name, s.t, s.unit) == ("torque", 1, "panda_joint2", 0.0, "N m")
    assert s.needed == pytest.approx(heavy, abs=1e-9) and s.limit == lim[1]
    assert s.ratio == pytest.approx(heavy / lim[1], rel=1e-12)
    line = f.line()
    assert line.startswith(f"the reference needs {heavy / lim[1]:.3g}x joint 2 (panda_joint2)'s "
                           f"torque limit at t = 0 s: {heavy:.4g} N m against {lim[1]:.4g} N m")
    assert "with the payload 0:3 kg at panda_hand_tcp" in line and "\n" not in line
    doc = f.to_dict()
    assert json.loads(json.dumps(doc, allow_nan=False)) == doc
    assert doc["ok"] is False and doc["shortfalls"][0]["joint"] == 1


def test_a_csv_reference_faster_than_the_urdfs_velocity_limit_names_the_velocity_shortfall(
        panda, tmp_path):
    robot, nominal = panda
    header = "t," + ",".join(robot.joint_names)
    rows = ["0," + ",".join(f"{x:g}" for x in POSE),
            "1," + ",".join(f"{x:g}" for x in POSE + np.r_[2.0, np.zeros(6)])]
    ref = Waypoints.from_csv(write(tmp_path / "fast.csv", "\n".join([header, *rows]) + "\n"))
    f = check_reference(nominal, ref, 1.0, tau_max=np.inf, joint_names=robot.joint_names)
    assert [s.what for s in f.shortfalls] == ["velocity"]
    s = f.shortfalls[0]
    # a quintic at rest at both ends peaks at 15/8 x (2 rad / 1 s), half-way
    assert (s.joint, s.name, s.unit) == (0, "panda_joint1", "rad/s")
    assert s.needed == pytest.approx(3.75, abs=1e-6) and s.t == pytest.approx(0.5, abs=1e-3)
    assert s.limit == robot.model.velocityLimit[0] == 2.175
    assert "velocity limit at t = 0.5 s: 3.75 rad/s against 2.175 rad/s" in f.line()


def test_a_reference_past_the_position_limits_less_the_margin_is_a_position_shortfall(panda):
    robot, nominal = panda
    q = POSE.copy()
    q[3] = robot.model.upperPositionLimit[3] - 0.005  # inside the URDF, inside 0.01 of it
    f = check_reference(nominal, Constant(q), 0.5, tau_max=np.inf, joint_margin=0.01,
                        joint_names=robot.joint_names)
    s = f.shortfalls[0]
    assert (s.what, s.joint, s.needed) == ("position", 3, q[3])
    assert s.limit == pytest.approx(robot.model.upperPositionLimit[3] - 0.01, abs=1e-12)
    assert "above its upper limit" in f.line()
    assert check_reference(nominal, Constant(q), 0.5, tau_max=np.inf).ok  # no margin: inside


@pytest.mark.parametrize("arm", ["panda", "ur5", "xarm7", "kinova"])
def test_the_generic_scenario_with_a_0_to_3_kg_payload_fits_the_envelope(arm):
    robot = load_robot(arm)
    nominal = perturb_model(robot.model, mass_scale=0.8)
    ref = SCENARIOS["generic"].trajectory(robot)
    f = check_reference(nominal, ref, 5.0, tau_max=robot.effort_limit, payload=(0.0, 3.0),
                        joint_margin=0.01, torque_rate=1000.0, joint_names=robot.joint_names)
    assert f.ok, f.line()
    assert f.peaks["torque"] < 0.9 and f.peaks["velocity"] <= 0.9 + 1e-12
    assert f.peaks["torque-rate"] < 0.1


def test_check_run_takes_the_profiles_friction_and_payload():
    ideal = check_run(build_run("su2020_2dof"))
    lab = check_run(build_run("su2020_2dof", realism=resolve_realism("lab", {"payload": 2.0})))
    assert ideal.ok and lab.ok
    assert ideal.terms == "inverse dynamics of the nominal model, no payload"
    # the profile with an override is named "lab+"; the tool frame of the paper's arm "tool"
    assert lab.terms == ("inverse dynamics of the nominal model with the payload 2 kg at tool, "
                         "the lab+ profile's friction")
    assert lab.peaks["torque"] > ideal.peaks["torque"]


def test_a_campaign_over_an_infeasible_reference_reports_no_cell_settled():
    cells = [Cell("fixed-tsmc", sat, 0.1, np.array([0.2, 0.3]), np.zeros(2, bool))
             for sat in (False, True)]
    res = CampaignResult("su2020_2dof", "paper-A", 0.01, 3.0, 1.0, cells,
                         infeasible={"on": "the reference needs 2x joint 1 (joint1)'s ..."})
    off, on = res.rows()
    assert off["max <= T"] == "yes" and off["verdict: settled / not settled / diverged"] \
        == "2 / 0 / 0"
    assert on["max <= T"] == "NO: infeasible reference"
    assert on["verdict: settled / not settled / diverged"] == \
        "0 / 2 / 0 (not settled: infeasible reference)"


@pytest.fixture(scope="module")
def fast_csv(tmp_path_factory):
    """su2020_2dof: joint 1 through 3 rad in 0.2 s (thousands of N m through its rotors)."""
    return write(tmp_path_factory.mktemp("ref") / "fast.csv", "t,joint1,joint2\n0,0,0\n0.2,3,0\n")


def test_design_refuses_a_reference_the_arm_cannot_follow_in_one_line_with_exit_2(
        fast_csv, tmp_path, capsys):
    out = tmp_path / "c.json"
    assert run_main(["design", "su2020_2dof", "--T", "3", "--reference", str(fast_csv),
                     "--out", str(out), "--no-progress"]) == 2
    err = "\n".join(errors(capsys.readouterr().err))
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("fixedtime-robot: error: the reference needs ")
    assert "joint 1 (joint1)'s torque limit at t = " in err and "also past its velocity" in err
    assert not out.exists()


def test_design_refuses_torque_limits_below_gravity_in_one_line_with_exit_2(tmp_path, capsys):
    urdf = Path(__file__).parent.parent / "urdf" / "su2020_2dof.urdf"
    weak = write(tmp_path / "weak.urdf", urdf.read_text().replace('effort="100"', 'effort="20"'))
    still = write(tmp_path / "still.csv", "t,joint1,joint2\n0,0,0\n2,0,0\n")
    assert run_main(["design", str(weak), "--T", "3", "--reference", str(still),
                     "--bound-samples", "256", "--out", str(tmp_path / "c.json"),
                     "--no-progress"]) == 2
    err = "\n".join(errors(capsys.readouterr().err))
    g = 0.8 * 31.36  # the nominal model's (0.8 x the URDF's masses) gravity at q = 0 [N m]
    assert err.strip() == (
        f"fixedtime-robot: error: the reference needs {g / 20:.3g}x joint 1 (joint1)'s torque "
        f"limit at t = 0 s: {g:.4g} N m against 20 N m (inverse dynamics of the nominal model, "
        "no payload); no gains can track it: slow the reference down, keep it where gravity "
        "needs less, or lighten the payload")


def test_run_campaign_warns_and_reports_an_infeasible_reference_not_settled(fast_csv,
                                                                            tmp_path):
    from fixedtime_robot.analysis.campaign import run_campaign

    with pytest.warns(UserWarning, match="^infeasible reference: the reference needs "):
        res = run_campaign("su2020_2dof", controllers=["fixed-tsmc"], error_scales=(0.1,),
                           samples=2, saturation=(False, True), duration=0.3, workers=1,
                           reference=str(fast_csv), out=tmp_path / "c")
    assert set(res.infeasible) == {"on", "off"}  # past the velocity limit either way
    assert all(r["max <= T"] == "NO: infeasible reference" for r in res.rows())
    assert "infeasible reference: the reference needs" in (tmp_path / "c" / "campaign.md") \
        .read_text()
    doc = json.loads((tmp_path / "c" / "campaign.json").read_text())
    assert doc["infeasible_reference"]["on"].startswith("the reference needs 40.5x joint 1")


@pytest.fixture(scope="module")
def controller_file(tmp_path_factory):
    from fixedtime_robot.design.target import design

    d = design("su2020_2dof", 3.0, verify=False)
    path = tmp_path_factory.mktemp("cf") / "controller.json"
    d.controller_file.save(path)
    return path


def test_the_controller_file_records_the_reference_and_its_feasibility(controller_file):
    doc = json.loads(controller_file.read_text())["design"]
    assert doc["reference"] == "scenario"
    assert doc["feasibility"]["ok"] is True and doc["feasibility"]["shortfalls"] == []
    assert doc["feasibility"]["line"].startswith("the reference fits the envelope over 5 s")


def test_run_refuses_an_infeasible_reference_in_one_line_before_any_backend(
        controller_file, fast_csv, tmp_path, capsys):
    out = tmp_path / "run"
    assert run_main(["run", "su2020_2dof", "--backend", "sim", "--controller-file",
                     str(controller_file), "--reference", str(fast_csv), "--out", str(out),
                     "--no-progress"]) == 2
    err = "\n".join(errors(capsys.readouterr().err))
    assert len(err.splitlines()) == 1
    assert err.startswith("fixedtime-robot: error: the reference needs ")
    assert err.strip().endswith("; refusing to run it on sim")
    assert not (out / "result.json").exists()


def test_simulate_warns_in_one_line_on_an_infeasible_reference_and_goes_on(fast_csv, tmp_path,
                                                                            capsys):
    out = tmp_path / "sim"
    code = run_main(["simulate", "su2020_2dof", "--reference", str(fast_csv), "--duration",
                     "0.3", "--no-plot", "--out", str(out), "--no-progress"])
    assert code in (0, 1)
    err = capsys.readouterr().err
    warned = [ln for ln in err.splitlines() if "infeasible reference" in ln]
    assert len(warned) == 1
    assert warned[0].startswith("fixedtime-robot: warning: infeasible reference: the reference "
                                "needs ")
    assert (out / "result.json").exists()


@pytest.mark.parametrize("arm", sorted(BUNDLED_ROBOTS))
def test_the_generic_reference_of_every_bundled_arm_keeps_its_mid_range_home(arm):
    robot = load_robot(arm)
    lo, hi = robot.position_limits
    ref = SCENARIOS["generic"].trajectory(robot)
    np.testing.assert_allclose(ref.home, Sinusoid.inside_limits(lo, hi).home)


@pytest.mark.parametrize("arm, locks", [("talos_left_arm", []), ("baxter", BAXTER_OTHERS)])
def test_an_arm_that_cannot_hold_its_mid_range_pose_gets_a_generic_reference_it_can_follow(
        arm, locks):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # talos' mimic tags on fixed joints, noted on loading
        robot = load_robot(arm, lock_joints=locks)
    lo, hi = robot.position_limits
    ref = SCENARIOS["generic"].trajectory(robot)
    mid = Sinusoid(Sinusoid.inside_limits(lo, hi).home, ref.amplitude, ref.frequency, ref.phase)
    kw = dict(tau_max=robot.effort_limit, joint_margin=0.01, joint_names=robot.joint_names)
    # on the true model (the plant the run meets; the nominal one is 0.8x lighter)
    held_out = check_reference(robot.model, mid, 5.0, **kw)
    assert not held_out.ok and held_out.peaks["torque"] > 1.0  # why the home moved
    f = check_reference(robot.model, ref, 5.0, **kw)
    assert f.ok, f.line()
    assert f.peaks["torque"] <= 0.8 + 0.01  # 80 % (checked every 10 ms; here every 1 ms)
    assert np.all(ref.home - ref.amplitude >= lo) and np.all(ref.home + ref.amplitude <= hi)
    assert np.max(ref.amplitude) > 0.0
