"""Arms beyond 2-DOF: rotor inertia, the diagonal preconditioner, the sampling-aware layer.

The paper's law on arms (the metric form `fixed-tsmc-metric`, the default there, is tested in
test_passivity).
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from fixedtime_robot.bounds import estimate_bounds, inertia_spread, verify_bounds
from fixedtime_robot.cli import main
from fixedtime_robot.controllers.fixed_tsmc import FixedTSMC
from fixedtime_robot.exceptions import UnsupportedRobotError
from fixedtime_robot.model.catalogue import BUNDLED_ROBOTS
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.model.uncertainty import perturb_model
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.scenarios import PAPER_ROBOT


@pytest.fixture(scope="module", params=["panda", "ur5"])
def rotor_run(request):
    run = build_run(request.param, "generic", "fixed-tsmc", armature=0.1)  # 0.8 x masses
    return run, run.simulate()


def test_the_papers_law_on_arms_uses_the_diagonal_form_and_the_auto_layer(rotor_run):
    run, _ = rotor_run
    assert isinstance(run.controller, FixedTSMC)
    assert run.controller.phi == "auto"
    assert not np.allclose(run.controller.D, 1.0)
    nominal = dict(run.meta["nominal"])
    assert nominal.pop("arm")["armature_source"] == "argument"  # the arm as built: armature=0.1
    assert nominal == {"mass_scale": 0.8}
    assert run.meta["scenario"] == "generic"


def test_rotor_inertia_arms_track_to_1e_3_rms_after_2_s(rotor_run):
    _, res = rotor_run
    assert res.ok
    assert res.metrics.rms_after <= 1e-3


def test_rotor_inertia_arms_never_saturate_after_1_s(rotor_run):
    _, res = rotor_run
    late = res.t >= 1.0
    assert not np.any(np.abs(res.tau_cmd[late]) > res.tau_max)


def test_rotor_inertia_arms_chatter_below_1000_n_m_per_s(rotor_run):
    _, res = rotor_run
    assert res.metrics.chattering <= 1000


def test_the_rotor_inertia_used_is_recorded_in_the_result(rotor_run):
    _, res = rotor_run
    assert res.meta["robot"]["armature"] == [0.1] * res.q.shape[1]
    assert res.meta["robot"]["armature_source"] == "argument"


def test_the_auto_layer_keeps_the_held_loop_gain_below_one(rotor_run):
    _, res = rotor_run
    diag = res.meta["diagnostics"]
    assert diag["max_layer_gain"] <= 0.8 + 1e-9 and diag["layer_gain_stable"]


def test_the_paper_arm_runs_to_completion_on_its_default_scenario():
    run = build_run(PAPER_ROBOT)  # paper-A, the scenario's full duration, as the gallery runs it
    assert run.controller.name == "fixed-tsmc"
    res = run.simulate()
    assert res.ok, res.message
    assert np.all(np.isfinite(res.q)) and res.t[-1] == pytest.approx(run.duration)
    assert res.metrics.final_error < 0.5


@pytest.mark.parametrize("name", sorted(BUNDLED_ROBOTS))
def test_diagonal_c_is_never_above_the_scalar_c(name):
    spread = inertia_spread(load_robot(name), samples=512)
    assert 0 <= spread.c_diagonal <= spread.c_scalar < 1


def test_diagonal_d_lowers_c_a_lot_on_ur5():
    spread = inertia_spread(load_robot("ur5"), samples=1024)
    assert spread.c_scalar > 0.99 and spread.c_diagonal < 0.95  # x150 -> x15


def test_diagonal_bounds_have_no_violation_on_fresh_samples():
    robot = load_robot("panda", armature=0.1)
    nominal = perturb_model(robot.model, mass_scale=0.8)
    b = estimate_bounds(robot, nominal, D="auto", samples=2048, holdout=0, refine=2)
    assert b.c < 0.96 and not np.allclose(b.D, 1.0)
    check = verify_bounds(b, robot, nominal, samples=20_000, seed=5)
    assert check["violations"]["b2"] == 0 and check["violations"]["b0_gravity"] == 0


def test_the_paper_arm_keeps_the_scalar_law_by_default():
    run = build_run("su2020_2dof", "paper-B")
    np.testing.assert_array_equal(run.controller.D, [1.0, 1.0])
    assert run.controller.phi == 0.005


URDF = """<?xml version="1.0"?>
<robot name="mixed" xmlns:drake="http://drake.mit.edu">
  <link name="base"/>
  <joint name="yaw" type="continuous"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/></joint>
  <link name="l1"><inertial><origin xyz="0.1 0 0.1"/><mass value="2"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial></link>
  <joint name="lift" type="prismatic"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-0.2" upper="0.2" effort="200" velocity="1"/></joint>
  <link name="l2"><inertial><origin xyz="0.2 0 0"/><mass value="1.5"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="elbow" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="60" velocity="3"/></joint>
  <link name="l3"><inertial><origin xyz="0.15 0 0"/><mass value="1"/>
    <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/></inertial></link>
  <joint name="tool" type="fixed"><parent link="l3"/><child link="tip"/>
    <origin xyz="0.3 0 0"/></joint>
  <link name="tip"><inertial><mass value="0.2"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <transmission name="t1"><joint name="yaw"/><actuator name="m1">
    <drake:rotor_inertia value="0.05"/><drake:gear_ratio value="2"/></actuator></transmission>
</robot>
"""


def test_a_urdf_with_continuous_prismatic_and_fixed_joints_tracks_its_reference(tmp_path):
    path = tmp_path / "mixed.urdf"
    path.write_text(URDF)
    robot = load_robot(path)
    assert (robot.model.nq, robot.n) == (4, 3)
    np.testing.assert_allclose(robot.armature, [0.05 * 2**2, 0, 0])  # G^2 J from Drake's tags
    res = build_run(robot, "generic", duration=3.0).simulate()
    assert res.ok
    assert res.metrics.rms_after < 1e-3
    assert res.metrics.settling[1e-2] < 1.0


def test_info_prints_joints_limits_masses_rotor_inertia_and_both_cs(capsys):
    assert main(["info", "panda", "--armature", "0.1", "--bound-samples", "256"]) == 0
    out = capsys.readouterr().out
    assert "panda_joint7" in out and "rotor inertia (armature) source: argument" in out
    assert "c (scalar M0)" in out and "c (diagonal D)" in out
    paper = re.search(r"fixed-tsmc +c = ([\d.]+) .*T = Ts \+ Te = .* = ([\d.e+]+) s", out)
    passive = re.search(r"fixed-tsmc-passivity +T = Ts \+ Te = .* = ([\d.e+]+) s", out)
    assert paper and passive, out
    assert 0.9 < float(paper.group(1)) < 1 and float(passive.group(1)) < 10 < float(paper.group(2))


def test_simulate_panda_works_with_no_other_argument(tmp_path, capsys):
    assert main(["simulate", "panda", "--out", str(tmp_path), "--no-plot",
                 "--duration", "1"]) == 0
    assert "panda / generic / fixed-tsmc-metric" in capsys.readouterr().out


def test_ur5_on_a_floating_joint_is_rejected_with_the_fix(tmp_path):
    source = load_robot("ur5").urdf_path.read_text()
    text = source.replace('<joint name="world_joint" type="fixed">',
                          '<joint name="world_joint" type="floating">')
    assert text != source, "the UR5 URDF no longer has a fixed world_joint"
    path = tmp_path / "ur5_floating.urdf"
    path.write_text(text)
    with pytest.raises(UnsupportedRobotError,
                       match="'world_joint' is a floating base.*make the root joint fixed"):
        load_robot(path)
