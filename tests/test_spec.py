"""One run spec: every entry point builds the same run from it, it reads a controller file once,
and it refuses what it does not know."""

from __future__ import annotations

import numpy as np
import pytest

from fixedtime_robot import RunSpec, build_run
from fixedtime_robot.controllers.controller_file import ControllerFile
from fixedtime_robot.exceptions import InvalidArgumentError
from fixedtime_robot.trajectories import Reference


def _torque(run):
    ref = run.reference(0.1)
    return run.controller.compute_torque(0.1, run.q0 + 0.01, run.v0 + 0.1,
                                         Reference(ref.q, ref.v, ref.a))


def test_build_run_gives_the_same_law_from_a_spec_and_from_its_fields():
    fields = dict(scenario="paper-B", law="tsmc", dt=5e-4, mass_scale=0.9)
    a = build_run(RunSpec("su2020_2dof", **fields))
    b = build_run("su2020_2dof", "paper-B", "tsmc", dt=5e-4, mass_scale=0.9)
    c = build_run(RunSpec("su2020_2dof"), **fields)
    assert a.controller.name == b.controller.name == c.controller.name == "tsmc"
    assert np.array_equal(_torque(a), _torque(b)) and np.array_equal(_torque(a), _torque(c))
    assert a.dt == 5e-4 and a.meta["nominal"] == {"mass_scale": 0.9} and a.spec.law == "tsmc"


def test_an_unknown_option_is_refused_naming_it_and_the_valid_ones():
    with pytest.raises(InvalidArgumentError, match=r"no option 'controler'.*mass_scale"):
        build_run("su2020_2dof", controler="tsmc")
    with pytest.raises(InvalidArgumentError, match=r"no option 'bogus'"):
        RunSpec("su2020_2dof").replace(bogus=1)


@pytest.mark.parametrize("fields, what", [
    ({"bound_samples": 0}, "bound_samples must be an integer >= 1"),
    ({"uncertainty_set": 0.2, "mass_scale": 0.9}, "--uncertainty-set"),
])
def test_bad_or_conflicting_fields_are_refused_when_the_spec_is_made(fields, what):
    with pytest.raises(InvalidArgumentError, match=what):
        RunSpec("su2020_2dof", **fields)


def test_a_controller_file_is_read_once_into_the_spec(tmp_path):
    from fixedtime_robot.design import design

    path = design("su2020_2dof", 5.0, bound_samples=128, verify=False).controller_file.save(
        tmp_path / "c.json")
    spec = RunSpec("su2020_2dof", controller_file=path)
    path.unlink()  # what the spec holds is the file as it was read
    assert isinstance(spec.controller_file, ControllerFile)
    assert spec.scenario_name == "paper-A" and spec.law_name == "fixed-tsmc"
    run = build_run(spec)
    assert run.controller.params["phi"] == "auto" and run.meta["nominal"]["controller_file"]
    with pytest.raises(InvalidArgumentError, match="fixes the nominal model"):
        spec.replace(mass_scale=0.9)


def test_the_arm_named_by_a_spec_is_loaded_with_its_options():
    robot = RunSpec("panda", armature=0.1, lock_joints=["panda_finger_joint1",
                                                         "panda_finger_joint2"]).load_robot()
    assert robot.n == 7 and np.allclose(robot.armature, 0.1)
    assert RunSpec(robot).load_robot() is robot and RunSpec(robot).robot_name == "panda"
