"""URDFs that would crash Pinocchio or run with silently wrong physics are refused in one line."""

from __future__ import annotations

import subprocess
import sys

import pytest
from test_robots import joint, link, two_link, urdf

from fixedtime_robot.cli import main
from fixedtime_robot.exceptions import (
    FixedTimeRobotError,
    NonPhysicalInertiaError,
    RobotNotFoundError,
    UnsupportedRobotError,
    URDFParseError,
)
from fixedtime_robot.model.robots import load_robot


def three_link(extra: str = "", **kw) -> str:
    return "\n".join([link("base"), link("l1"), link("l2"), link("tool", **kw),
                      joint("j1", "base", "l1"), joint("j2", "l1", "l2"),
                      joint("j3", "l2", "tool"), extra])


def test_a_joint_back_to_an_earlier_link_is_a_kinematic_loop_not_a_segfault(tmp_path):
    p = urdf(tmp_path, three_link(joint("loop", "tool", "l1")))
    proc = subprocess.run([sys.executable, "-m", "fixedtime_robot.cli", "info", str(p)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and "kinematic loop: link 'l1' is the child of joints 'j1' and 'loop'" \
        in err[0]


def test_a_joint_cycle_without_a_root_is_a_kinematic_loop(tmp_path):
    body = "\n".join([link("a"), link("b"), joint("ab", "a", "b"), joint("ba", "b", "a")])
    with pytest.raises(UnsupportedRobotError, match=r"kinematic loop through joints"):
        load_robot(urdf(tmp_path, body))


MASS = """<link name="l2"><inertial><origin xyz="{xyz}"/><mass value="{mass}"/>
<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>"""


def custom_l2(mass="1", ixx="0.01", xyz="0 0 0.1") -> str:
    return "\n".join([link("base"), link("l1"), MASS.format(mass=mass, ixx=ixx, xyz=xyz),
                      joint("j1", "base", "l1"), joint("j2", "l1", "l2")])


@pytest.mark.parametrize(("kw", "message"), [
    ({"mass": "nan"}, r"link 'l2' <mass>: value='nan' is not finite"),
    ({"mass": "inf"}, r"link 'l2' <mass>: value='inf' is not finite"),
    ({"mass": "heavy"}, r"link 'l2' <mass>: value='heavy' must be 1 number"),
    ({"ixx": "inf"}, r"link 'l2' <inertia>: ixx='inf' is not finite"),
    ({"xyz": "nan 0 0"}, r"link 'l2' <origin>: xyz='nan 0 0' is not finite"),
    ({"xyz": "0 0"}, r"xyz='0 0' must be 3 numbers"),
])
def test_values_urdfdom_would_drop_are_refused_naming_the_link(tmp_path, kw, message):
    with pytest.raises(URDFParseError, match=message):
        load_robot(urdf(tmp_path, custom_l2(**kw)))


def limited(limit: str, axis: str = "1 0 0") -> str:
    j2 = (f'<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>'
          f'<axis xyz="{axis}"/>{limit}</joint>')
    return "\n".join([link("base"), link("l1"), link("l2"), joint("j1", "base", "l1"), j2])


@pytest.mark.parametrize(("limit", "axis", "message"), [
    ('<limit lower="-1" upper="1" effort="0" velocity="2"/>', "1 0 0",
     r"joint 'j2': effort=\"0\" is a zero torque limit"),
    ('<limit lower="1" upper="-1" effort="5" velocity="2"/>', "1 0 0",
     r"joint 'j2': lower limit 1 is above the upper limit -1"),
    ('<limit lower="-1" upper="1" effort="-5" velocity="2"/>', "1 0 0",
     r"joint 'j2': negative effort limit -5"),
    ('<limit lower="-1" upper="1" effort="5" velocity="2"/>', "0 0 0",
     r"joint 'j2': <axis xyz='0 0 0'> has zero length"),
])
def test_limits_and_axes_that_would_be_misread_are_refused_naming_the_joint(tmp_path, limit,
                                                                            axis, message):
    with pytest.raises(URDFParseError, match=message):
        load_robot(urdf(tmp_path, limited(limit, axis)))


def test_a_cad_exporters_zero_effort_and_velocity_mean_no_torque_limit_with_a_warning(tmp_path):
    body = limited('<limit lower="-1" upper="1" effort="0" velocity="0"/>')
    with pytest.warns(UserWarning, match=r"joint 'j2' has effort=\"0\" velocity=\"0\""):
        r = load_robot(urdf(tmp_path, body))
    assert r.effort_limit[1] == float("inf") and r.position_limits[1][1] == 1.0


def test_all_zero_limits_mean_no_limits(tmp_path):
    r = load_robot(urdf(tmp_path, limited('<limit lower="0" upper="0" effort="0" velocity="0"/>')))
    assert r.effort_limit[1] == float("inf")


def test_a_huge_mass_is_called_ill_conditioned_not_too_little_inertia(tmp_path):
    with pytest.raises(NonPhysicalInertiaError, match=r"ill-conditioned.*'j2' weighs 1e\+12 kg"):
        load_robot(urdf(tmp_path, custom_l2(mass="1e12")))


def test_a_directory_given_as_the_urdf_is_called_a_directory(tmp_path):
    with pytest.raises(RobotNotFoundError, match="is a directory, not a regular file"):
        load_robot(tmp_path)


def test_every_check_is_a_package_error_and_a_value_error(tmp_path):
    for body in (custom_l2(mass="nan"), limited('<limit lower="1" upper="-1" effort="5" '
                                                'velocity="2"/>')):
        with pytest.raises(FixedTimeRobotError) as exc:
            load_robot(urdf(tmp_path, body))
        assert isinstance(exc.value, ValueError)


def test_the_cli_reports_a_nan_mass_in_one_line_with_exit_2(tmp_path, capsys):
    assert main(["info", str(urdf(tmp_path, two_link(mass=float("nan"))))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not finite" in err[0]
