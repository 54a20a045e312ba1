"""Pinocchio's own q (nq entries: a continuous joint as its cos/sin pair) is accepted beside joint
angles by the own-loop API, simulate's q0 and references, which say which they got."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fixedtime_robot import build_run
from fixedtime_robot.cli import main
from fixedtime_robot.exceptions import InvalidArgumentError
from fixedtime_robot.model.configuration import PINOCCHIO, configuration, to_angles
from fixedtime_robot.sim.loop import LoopController

ARM = "double_pendulum_continuous"  # nq = 4, nv = 2: both joints continuous


@pytest.fixture(scope="module")
def run():
    return build_run(ARM, bound_samples=64, duration=1.0)


@pytest.fixture
def ctrl(run):
    return LoopController(run.controller, run.tau_max, run.dt, saturate=False, robot=run.robot)


def test_the_loop_gives_the_same_torque_for_angles_and_pinocchios_q(run, ctrl):
    model = run.robot.model
    angles, desired = np.array([0.4, -1.1]), np.array([0.1, 0.2])
    v, z = np.array([0.3, -0.2]), np.zeros(2)
    by_angles = ctrl(0.0, angles, v, desired, z, z)
    assert ctrl.diagnostics()["forms"]["q"].startswith("joint angles (n = 2; Pinocchio's nq = 4)")
    ctrl.reset()
    q, q_d = configuration(model, angles), configuration(model, desired)
    assert q.shape == (model.nq,) and np.allclose(q, [np.cos(0.4), np.sin(0.4),
                                                        np.cos(-1.1), np.sin(-1.1)])
    by_pin = ctrl(0.0, q, v, q_d, z, z)
    np.testing.assert_allclose(by_pin, by_angles, rtol=1e-12, atol=1e-12)
    forms = ctrl.diagnostics()["forms"]
    assert forms["q"].startswith("Pinocchio's configuration (nq = 4") and "joint1" in forms["q"]
    assert forms["q_d"].startswith("Pinocchio's configuration")


def test_a_continuous_joints_error_is_pinocchios_difference_the_short_way_round(run, ctrl):
    model = run.robot.model
    z = np.zeros(2)
    q_d = np.array([np.pi - 0.1, 0.0])
    q = configuration(model, [-np.pi + 0.1, 0.0])  # 0.2 rad past q_d, across the +-pi seam
    read = to_angles(model, q, near=q_d)
    assert read.form == PINOCCHIO
    np.testing.assert_allclose(read.q - q_d, pin.difference(model, configuration(model, q_d), q),
                               atol=1e-12)
    np.testing.assert_allclose(read.q - q_d, [0.2, 0.0], atol=1e-12)
    short_way = ctrl(0.0, q, z, q_d, z, z)
    ctrl.reset()
    assert np.allclose(short_way, ctrl(0.0, np.array([np.pi + 0.1, 0.0]), z, q_d, z, z))


@pytest.mark.parametrize("q, says", [
    (np.zeros(3), r"q must have n = 2 joint angles or Pinocchio's nq = 4 configuration"),
    (np.array([2.0, 0.0, 1.0, 0.0]), r"off the unit circle .*pinocchio.normalize"),
    (np.array([np.nan, 0.0]), "q must be finite"),
])
def test_a_q_of_neither_form_is_refused_naming_both(ctrl, q, says):
    z = np.zeros(2)
    with pytest.raises(InvalidArgumentError, match=says):
        ctrl(0.0, q, z, z, z, z)


def test_simulate_takes_q0_as_pinocchios_q_and_says_so(tmp_path, capsys):
    model = build_run(ARM, bound_samples=64).robot.model
    q0 = configuration(model, [0.3, np.pi - 0.05])
    run = build_run(ARM, bound_samples=64, q0=q0, duration=0.5)
    np.testing.assert_allclose(run.q0, [0.3, np.pi - 0.05], atol=1e-12)
    assert run.meta["configuration_forms"]["q0"].startswith("Pinocchio's configuration")
    text = ",".join(f"{x:.17g}" for x in q0)
    assert main(["simulate", ARM, "--q0", text, "--bound-samples", "64", "--duration", "0.5",
                 "--no-plot", "--out", str(tmp_path / "r")]) == 0
    out = capsys.readouterr().out
    assert "q0: read as Pinocchio's configuration (nq = 4" in out


def test_a_reference_of_pinocchios_q_is_unwrapped_along_its_path(tmp_path):
    model = build_run(ARM, bound_samples=64).robot.model
    angles = np.array([[3.0, 0.0], [3.3, 0.2], [3.6, 0.4]])  # joint1 crosses +pi
    rows = configuration(model, angles)
    csv = tmp_path / "ref.csv"
    csv.write_text("t,c1,s1,c2,s2\n" + "\n".join(
        ",".join(f"{x:.17g}" for x in (t, *row)) for t, row in zip((0.0, 1.0, 2.0), rows)))
    run = build_run(ARM, reference=str(csv), bound_samples=64)
    np.testing.assert_allclose(run.reference.positions, angles, atol=1e-12)
    assert run.meta["configuration_forms"]["reference"].startswith("Pinocchio's configuration")
    q_path = run.reference(np.linspace(0, 2, 50)).q[:, 0]
    assert np.all(np.diff(q_path) > 0)  # continuous through pi, no 2 pi jump


def test_an_arm_without_continuous_joints_takes_angles_as_before(paper_robot):
    read = to_angles(paper_robot.model, [0.1, 0.2])
    assert read.text == "joint angles (n = nq = 2)" and read.q.tolist() == [0.1, 0.2]
    with pytest.raises(InvalidArgumentError, match=r"n = 2 joint angles, got shape \(3,\)"):
        to_angles(paper_robot.model, [0.1, 0.2, 0.3])
