"""The Python API raises the package's errors, each also the fitting builtin."""

from __future__ import annotations

import inspect

import numpy as np
import pinocchio as pin
import pytest
from test_robots import joint, link, urdf

import fixedtime_robot.exceptions as exceptions
from fixedtime_robot.exceptions import (
    CorruptResultError,
    FixedTimeRobotError,
    InvalidArgumentError,
    InvalidBoundError,
    NonPhysicalInertiaError,
    ResultNotFoundError,
    UnsupportedRobotError,
)
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.results import SimulationResult
from fixedtime_robot.trajectories import Sinusoid

BUILTINS = (ValueError, LookupError, OSError)


def test_every_package_error_is_also_a_builtin_error():
    classes = [c for _, c in inspect.getmembers(exceptions, inspect.isclass)
               if issubclass(c, FixedTimeRobotError) and c is not FixedTimeRobotError]
    assert len(classes) >= 11
    for c in classes:
        assert issubclass(c, BUILTINS), c


@pytest.fixture(scope="module")
def run():
    return build_run("su2020_2dof", "paper-B", duration=0.2)


@pytest.mark.parametrize("shape", [(3,), (1,), (2, 2, 2)])
def test_wrong_shapes_in_compute_torque_are_invalid_arguments(run, shape):
    ref = run.reference(0.0)
    with pytest.raises(InvalidArgumentError, match=r"n = 2, got shapes"):
        run.controller.compute_torque(0.0, np.zeros(shape), np.zeros(shape), ref)


@pytest.mark.parametrize("call", [
    lambda d: d.forward_dynamics(np.zeros(3), np.zeros(3), np.zeros(3)),
    lambda d: d.mass_matrix(np.zeros(5)),
    lambda d: d.nle(np.zeros(2), np.zeros(3)),
    lambda d: d.inverse_dynamics(np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3))),
])
def test_wrong_shapes_in_dynamics_are_invalid_arguments(run, call):
    with pytest.raises(InvalidArgumentError, match=r"Dynamics\.\w+: expected arrays"):
        call(Dynamics(run.robot.model))


def test_dynamics_of_something_else_than_a_model_is_an_invalid_argument():
    with pytest.raises(InvalidArgumentError, match="needs a pinocchio.Model, got str"):
        Dynamics("panda")


@pytest.mark.parametrize(("tau_max", "message"), [
    ([1.0, 2.0, 3.0], "tau_max must be a number or 2 numbers"),
    (float("nan"), "torque limits must be > 0"),
    ([-1.0, 5.0], "torque limits must be > 0"),
])
def test_bad_torque_limits_are_invalid_arguments(run, tau_max, message):
    with pytest.raises(InvalidArgumentError, match=message):
        run.simulate(tau_max=tau_max)


def test_a_nan_initial_state_is_bad_input_not_a_divergence(run):
    with pytest.raises(InvalidArgumentError, match="q0 and v0 must be finite"):
        run.simulate(q0=[np.nan, np.nan])


def test_a_bounds_dict_without_its_keys_names_the_missing_ones():
    with pytest.raises(InvalidBoundError, match="bounds lack m2, b0, b1, b2"):
        build_run("su2020_2dof", bounds={"m1": 0.1})
    with pytest.raises(InvalidBoundError, match="finite numbers"):
        build_run("su2020_2dof", bounds=dict(m1=0.1, m2="x", b0=1, b1=1, b2=1))


def test_a_matrix_home_pose_is_rejected_not_flattened():
    with pytest.raises(InvalidArgumentError, match=r"home must be a finite pose \(n,\)"):
        Sinusoid(np.zeros((2, 2)), 0.1, 1.0)


def test_a_truncated_npz_and_a_list_json_are_corrupt_results(tmp_path, run):
    res = run.simulate()
    for name, damage in (("npz", lambda d: (d / "result.npz").write_bytes(b"PK\x03\x04xx")),
                         ("json", lambda d: (d / "result.json").write_text("[]"))):
        d = tmp_path / name
        res.save(d)
        damage(d)
        with pytest.raises(CorruptResultError) as exc:
            SimulationResult.load(d)
        assert isinstance(exc.value, ResultNotFoundError) and isinstance(exc.value, OSError)


def test_build_run_takes_a_pinocchio_model_and_a_robot_wrapper():
    robot = load_robot("su2020_2dof")
    ref = build_run(robot, "paper-B", duration=0.3).simulate()
    by_model = build_run(pin.Model(robot.model), "generic", "computed-torque",
                         duration=0.3)
    assert by_model.robot.source == "model" and by_model.robot.n == 2
    wrapper = pin.RobotWrapper(robot.model)
    by_wrapper = build_run(wrapper, "generic", "computed-torque", duration=0.3)
    np.testing.assert_allclose(by_wrapper.robot.armature, robot.armature)
    assert by_wrapper.simulate().ok and ref.ok


def free_flyer_model() -> pin.Model:
    m = pin.Model()
    j = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    m.appendBodyToJoint(j, pin.Inertia.FromBox(1.0, 0.1, 0.2, 0.3), pin.SE3.Identity())
    return m


def test_a_model_gets_the_loaders_checks(tmp_path):
    with pytest.raises(UnsupportedRobotError, match="floating base"):
        build_run(free_flyer_model(), "generic")
    bad = load_robot(urdf(tmp_path, "\n".join([link("base"), link("l1"),
                                               joint("j1", "base", "l1")]))).model
    bad.inertias[1] = pin.Inertia(-1.0, np.zeros(3), np.eye(3))
    with pytest.raises(NonPhysicalInertiaError, match="joint 'j1' has mass -1 kg"):
        build_run(bad, "generic")
    zero = pin.Model(bad)
    zero.inertias[1] = pin.Inertia(0.0, np.zeros(3), np.zeros((3, 3)))
    with pytest.raises(NonPhysicalInertiaError, match="no mass and no inertia"):
        build_run(zero, "generic")


def test_bounds_load_refuses_a_json_that_is_not_an_object(tmp_path):
    from fixedtime_robot.bounds import Bounds
    from fixedtime_robot.exceptions import InvalidBoundError

    for text in ("[1, 2]", "null", "3"):
        (tmp_path / "b.json").write_text(text)
        with pytest.raises(InvalidBoundError, match="not a bounds file"):
            Bounds.load(tmp_path / "b.json")


@pytest.mark.parametrize("law", ["fixed-tsmc", "fixed-tsmc-passivity", "tsmc", "ftsmc",
                                 "computed-torque", "computed-torque-integral"])
def test_an_unknown_gain_name_is_refused_with_the_laws_gain_names(law):
    from fixedtime_robot.exceptions import InvalidGainError
    from fixedtime_robot.sim.build import build_run

    with pytest.raises(InvalidGainError, match=rf"{law} has no gain 'foo'; its gains are .*\bphi\b"
                       if law not in ("computed-torque", "computed-torque-integral") else
                       rf"{law} has no gain 'foo'; its gains are .*\bKp\b"):
        build_run("su2020_2dof", "paper-A", law, gains={"foo": 1.0})


def test_package_dirs_none_or_one_path_load_and_a_number_is_refused_in_one_line(tmp_path):
    from fixedtime_robot import load_robot
    from fixedtime_robot.exceptions import InvalidArgumentError

    assert load_robot("su2020_2dof", package_dirs=None).package_dirs == ()
    assert str(tmp_path) in load_robot("su2020_2dof", package_dirs=tmp_path).package_dirs
    with pytest.raises(InvalidArgumentError, match="package_dirs must be a list, got 5"):
        load_robot("su2020_2dof", package_dirs=5)
