"""Loading URDFs: the paper's arm against its closed form, and every bad input's message."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from conftest import closed_form

from fixedtime_robot.exceptions import (
    FixedTimeRobotError,
    InvalidArgumentError,
    NonPhysicalInertiaError,
    RobotNotFoundError,
    UnsupportedRobotError,
    URDFParseError,
)
from fixedtime_robot.model.catalogue import BUNDLED_ROBOTS
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.model.uncertainty import perturb_model

LINK = """<link name="{name}"><inertial><origin xyz="0 0 0.1"/><mass value="{mass}"/>
<inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial></link>"""
JOINT = """<joint name="{name}" type="{type}"><parent link="{parent}"/><child link="{child}"/>
<origin xyz="0 0 0.2"/><axis xyz="{axis}"/>{limit}{extra}</joint>"""
LIMIT = '<limit lower="-2" upper="2" effort="10" velocity="5"/>'


def urdf(tmp_path: Path, body: str, name: str = "robot.urdf") -> Path:
    p = tmp_path / name
    p.write_text(f'<?xml version="1.0"?>\n<robot name="test">\n{body}\n</robot>\n')
    return p


def link(name: str, mass: float = 1.0, ixx: float = 0.01, iyy: float = 0.01,
         izz: float = 0.01) -> str:
    return LINK.format(name=name, mass=mass, ixx=ixx, iyy=iyy, izz=izz)


def joint(name: str, parent: str, child: str, type: str = "revolute", axis: str = "1 0 0",
          extra: str = "") -> str:
    limit = LIMIT if type in ("revolute", "prismatic") else ""
    return JOINT.format(name=name, type=type, parent=parent, child=child, axis=axis,
                        limit=limit, extra=extra)


def two_link(**kw) -> str:
    return "\n".join([link("base"), link("l1"), link("l2", **kw),
                      joint("j1", "base", "l1"), joint("j2", "l1", "l2")])


# ----------------------------------------------------------------------------- the paper's arm
def test_mass_matrix_coriolis_and_gravity_match_the_closed_form_at_200_states(paper_robot, rng):
    dyn = Dynamics(paper_robot.model)
    for _ in range(200):
        q = rng.uniform(-np.pi, np.pi, 2)
        qd = rng.uniform(-5, 5, 2)
        M, C, G = closed_form(q, qd)
        np.testing.assert_allclose(dyn.mass_matrix(q), M, atol=1e-9, rtol=0)
        np.testing.assert_allclose(dyn.nle(q, qd) - dyn.gravity(q), C @ qd, atol=1e-9, rtol=0)
        np.testing.assert_allclose(dyn.gravity(q), G, atol=1e-9, rtol=0)


def test_nominal_model_with_mass_scale_08_is_the_closed_form_with_04_and_12(paper_nominal, rng):
    dyn = Dynamics(paper_nominal)
    for _ in range(200):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2)
        M, C, G = closed_form(q, qd, m1=0.4, m2=1.2)
        np.testing.assert_allclose(dyn.mass_matrix(q), M, atol=1e-9, rtol=0)
        np.testing.assert_allclose(dyn.nle(q, qd), C @ qd + G, atol=1e-9, rtol=0)


def test_mdot_minus_2c_is_skew_symmetric(paper_robot, rng):
    dyn = Dynamics(paper_robot.model)
    h = 1e-6
    for _ in range(50):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-3, 3, 2)
        Mdot = (dyn.mass_matrix(q + h * qd) - dyn.mass_matrix(q - h * qd)) / (2 * h)
        N = Mdot - 2 * dyn.coriolis_matrix(q, qd)
        np.testing.assert_allclose(N + N.T, 0.0, atol=1e-6)


def test_rotor_inertia_and_gravity_come_from_the_urdf_extensions(paper_robot):
    np.testing.assert_array_equal(paper_robot.armature, [5.0, 5.0])
    assert paper_robot.armature_source == "urdf"
    np.testing.assert_allclose(paper_robot.gravity, [0, 0, -9.8])
    np.testing.assert_array_equal(paper_robot.effort_limit, [100.0, 50.0])


def test_armature_argument_replaces_the_urdf_value_and_is_reported():
    r = load_robot("su2020_2dof", armature=[1.0, 2.0])
    np.testing.assert_array_equal(r.armature, [1.0, 2.0])
    assert r.describe()["armature_source"] == "argument"


def test_perturb_model_returns_a_new_model_and_leaves_the_input_untouched(paper_robot):
    before = [paper_robot.model.inertias[i].mass for i in (1, 2)]
    nominal = perturb_model(paper_robot.model, mass_scale=0.5)
    assert [paper_robot.model.inertias[i].mass for i in (1, 2)] == before
    assert nominal.inertias[1].mass == pytest.approx(0.25)
    np.testing.assert_array_equal(nominal.armature, paper_robot.model.armature)


def test_random_mass_factors_are_seeded_and_inside_the_range(paper_robot):
    a = perturb_model(paper_robot.model, uncertainty=0.3, seed=7)
    b = perturb_model(paper_robot.model, uncertainty=0.3, seed=7)
    for i in (1, 2):
        assert a.inertias[i].mass == b.inertias[i].mass
        ratio = a.inertias[i].mass / paper_robot.model.inertias[i].mass
        assert 0.7 <= ratio <= 1.3


def test_link_scales_accept_link_and_joint_names(paper_robot):
    nominal = perturb_model(paper_robot.model, link_scales={"link2": 2.0})
    assert nominal.inertias[2].mass == pytest.approx(3.0)
    assert nominal.inertias[1].mass == pytest.approx(0.5)
    with pytest.raises(InvalidArgumentError, match="unknown body 'nope'"):
        perturb_model(paper_robot.model, link_scales={"nope": 2.0})


def test_bundled_urdf_is_found_by_a_non_editable_install(tmp_path):
    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation",
                    "--quiet", "--target", str(tmp_path / "site"), str(root)], check=True)
    code = ("import sys; sys.path.insert(0, sys.argv[1]);"
            "from fixedtime_robot.model.robots import load_robot; r = load_robot('su2020_2dof');"
            "assert str(r.urdf_path).startswith(sys.argv[1]), r.urdf_path; print(r.n)")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "site")], check=True,
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.stdout.strip() == "2"


@pytest.mark.parametrize("name", sorted(BUNDLED_ROBOTS))
def test_every_bundled_robot_loads_with_a_positive_definite_mass_matrix(name, rng):
    r = load_robot(name)
    lo, hi = r.position_limits
    dyn = Dynamics(r.model)
    for _ in range(5):
        assert np.linalg.eigvalsh(dyn.mass_matrix(rng.uniform(lo, hi)))[0] > 0


def test_panda_loads_with_its_fingers_locked():
    r = load_robot("panda")
    assert r.n == 7 and "panda_finger_joint1" in r.locked_joints


# ----------------------------------------------------------------------------- joint types
def test_continuous_and_prismatic_joints_map_to_generalized_coordinates(tmp_path):
    body = "\n".join([link("base"), link("l1"), link("l2"), link("l3"),
                      joint("j1", "base", "l1", "continuous"),
                      joint("j2", "l1", "l2", "prismatic", axis="0 0 1"),
                      joint("j3", "l2", "l3", "fixed")])
    r = load_robot(urdf(tmp_path, body))
    assert (r.model.nq, r.n) == (3, 2)
    dyn = Dynamics(r.model)
    np.testing.assert_allclose(dyn.configuration(np.array([0.3, 0.1])),
                               [np.cos(0.3), np.sin(0.3), 0.1])
    lo, hi = r.position_limits
    np.testing.assert_allclose([lo[0], hi[0]], [-np.pi, np.pi])
    np.testing.assert_allclose([lo[1], hi[1]], [-2, 2])


# ----------------------------------------------------------------------------- bad input
def test_missing_file_says_not_found(tmp_path):
    with pytest.raises(RobotNotFoundError, match="URDF file not found: .*nope.urdf"):
        load_robot(tmp_path / "nope.urdf")


def test_unknown_name_lists_the_bundled_robots():
    with pytest.raises(RobotNotFoundError, match="unknown robot 'robby'.*su2020_2dof"):
        load_robot("robby")


def test_malformed_xml_is_rejected_with_the_parser_reason(tmp_path):
    p = tmp_path / "bad.urdf"
    p.write_text('<robot name="x"><link name="a"></robot>')
    with pytest.raises(URDFParseError, match="malformed XML: mismatched tag: line 1"):
        load_robot(p)


def test_urdfdom_reason_is_quoted_when_pinocchio_rejects_the_file(tmp_path):
    body = "\n".join([link("base"), link("l1"), joint("j1", "base", "ghost")])
    with pytest.raises(URDFParseError, match=r"not a valid URDF: .*ghost"):
        load_robot(urdf(tmp_path, body))


def test_missing_limits_are_reported_by_urdfdom(tmp_path):
    body = "\n".join([link("base"), link("l1"),
                      JOINT.format(name="j1", type="revolute", parent="base", child="l1",
                                   axis="1 0 0", limit="", extra="")])
    with pytest.raises(URDFParseError, match="limits"):
        load_robot(urdf(tmp_path, body))


def test_floating_base_says_how_to_fix_it(tmp_path):
    body = "\n".join([link("world"), link("base"), link("l1"),
                      joint("float", "world", "base", "floating"), joint("j1", "base", "l1")])
    with pytest.raises(UnsupportedRobotError,
                       match="floating base.*make the root joint fixed"):
        load_robot(urdf(tmp_path, body))


def test_no_movable_joint_is_rejected(tmp_path):
    body = "\n".join([link("base"), link("l1"), joint("j1", "base", "l1", "fixed")])
    with pytest.raises(UnsupportedRobotError, match="no movable joint"):
        load_robot(urdf(tmp_path, body))


def test_negative_mass_is_rejected(tmp_path):
    with pytest.raises(NonPhysicalInertiaError, match="link 'l2' has negative mass -1"):
        load_robot(urdf(tmp_path, two_link(mass=-1.0)))


def test_inertia_violating_the_triangle_inequality_is_rejected(tmp_path):
    with pytest.raises(NonPhysicalInertiaError, match="link 'l2'.*triangle inequality"):
        load_robot(urdf(tmp_path, two_link(ixx=0.01, iyy=0.01, izz=0.05)))


def test_negative_principal_moment_is_rejected(tmp_path):
    with pytest.raises(NonPhysicalInertiaError, match="link 'l2'.*negative principal moment"):
        load_robot(urdf(tmp_path, two_link(ixx=-0.01)))


def test_massless_moving_leaf_is_rejected(tmp_path):
    body = "\n".join([link("base"), link("l1"), '<link name="l2"/>',
                      joint("j1", "base", "l1"), joint("j2", "l1", "l2")])
    with pytest.raises(NonPhysicalInertiaError, match="link 'l2'.*no mass and no inertia"):
        load_robot(urdf(tmp_path, body))


def test_a_mimic_group_is_locked_whole_with_a_note_and_locking_a_follower_locks_its_leader(
        tmp_path):
    body = "\n".join([link("base"), link("l1"), link("l2"), link("l3"),
                      joint("j1", "base", "l1"),
                      joint("j2", "l1", "l2", extra='<mimic joint="j1"/>'),
                      joint("j0", "l2", "l3")])
    path = urdf(tmp_path, body)
    with pytest.warns(UserWarning, match="locked as a group.*j1 \\(j2 = 1 j1\\).*--lock j1"):
        robot = load_robot(path)
    assert robot.joint_names == ["j0"] and set(robot.locked_joints) == {"j1", "j2"}
    assert load_robot(path, lock_joints=["j2"]).joint_names == ["j0"]


def test_locking_an_unknown_joint_names_the_joints(paper_robot):
    with pytest.raises(InvalidArgumentError, match="cannot lock \\['nope'\\].*joint1"):
        load_robot("su2020_2dof", lock_joints=["nope"])


def test_all_load_errors_share_the_package_root():
    for cls in (RobotNotFoundError, URDFParseError, UnsupportedRobotError,
                NonPhysicalInertiaError):
        assert issubclass(cls, FixedTimeRobotError)
    assert issubclass(RobotNotFoundError, FileNotFoundError)
    assert issubclass(URDFParseError, ValueError)


def test_pinocchio_model_is_unchanged_by_dynamics_copy(paper_robot):
    dyn = Dynamics(paper_robot.model)
    dyn.model.armature = np.zeros(2)
    assert paper_robot.model.armature[0] == 5.0
    assert isinstance(dyn.model, pin.Model)


def test_bundled_grippers_are_locked_and_a_joint_named_like_its_link_can_be_locked():
    from fixedtime_robot.model.robots import reduce_model

    z1, so100 = load_robot("z1"), load_robot("so100")
    assert (z1.n, z1.locked_joints) == (6, ("jointGripper",))
    assert (so100.n, so100.locked_joints) == (5, ("gripper",))  # a joint and a link: "gripper"
    assert [f.name for f in so100.model.frames].count("gripper") == 2  # names kept
    full, geom = pin.buildModelsFromUrdf(str(so100.urdf_path), list(so100.package_dirs),
                                         geometry_types=pin.GeometryType.COLLISION)
    reduced, (g,) = reduce_model(full, ["gripper"], [geom])
    assert reduced.nv == 5 and g.ngeoms == geom.ngeoms
