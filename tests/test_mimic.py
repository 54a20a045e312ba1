"""Mimic joints (issue 32, item 2): a coupled group is locked whole, its followers where the
URDF's multiplier and offset put them; a <mimic> on a fixed joint is ignored with a note; an
example-robot-data arm takes the default lock of the bundled arm of its family."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.controllers.controller_file import model_fingerprint
from fixedtime_robot.exceptions import InvalidArgumentError, UnsupportedRobotError
from fixedtime_robot.model.catalogue import find_example_robot
from fixedtime_robot.model.locking import (
    lock_positions,
    mimic_groups,
    reduce_model,
    xml_mimic_groups,
)
from fixedtime_robot.model.robots import load_robot

LINK = ('<link name="{0}"><inertial><origin xyz="0 0 0.1"/><mass value="1"/><inertia '
        'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>')
JOINT = ('<joint name="{0}" type="{3}"><parent link="{1}"/><child link="{2}"/><origin '
         'xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" '
         'velocity="5"/>{4}</joint>')
BAXTER_OTHERS = ["head_pan", *(f"right_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1",
                                                      "w2"))]


def write(tmp_path: Path, links: list[str], joints: list[tuple[str, ...]]) -> Path:
    body = "\n".join([LINK.format(n) for n in links]
                     + [JOINT.format(*j, *([""] * (5 - len(j)))) for j in joints])
    p = tmp_path / "mimic.urdf"
    p.write_text(f'<?xml version="1.0"?>\n<robot name="m">\n{body}\n</robot>\n')
    return p


def coupled(tmp_path: Path) -> Path:
    """A base with a moving arm (j0) and two fingers: f2 mimics f1, q_f2 = -2 q_f1 + 0.3."""
    mimic = '<mimic joint="f1" multiplier="-2" offset="0.3"/>'
    return write(tmp_path, ["base", "l0", "b1", "b2"],
                 [("j0", "base", "l0", "revolute"), ("f1", "l0", "b1", "prismatic"),
                  ("f2", "l0", "b2", "prismatic", mimic)])


def placement(model: pin.Model, q: np.ndarray, frame: str) -> pin.SE3:
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    return data.oMf[model.getFrameId(frame)]


def test_a_locked_follower_stands_at_multiplier_times_the_leader_plus_offset(tmp_path):
    path = coupled(tmp_path)
    with pytest.warns(UserWarning, match=r"f1 \(f2 = -2 f1 \+ 0\.3\)"):
        robot = load_robot(path)
    assert robot.joint_names == ["j0"] and set(robot.locked_joints) == {"f1", "f2"}
    free = pin.buildModelFromUrdf(str(path))  # no mimic: f2 set by hand to -2 * 0 + 0.3
    q = pin.neutral(free)
    q[free.joints[free.getJointId("f2")].idx_q] = -2 * 0.0 + 0.3
    for angle in (0.0, 0.7):
        q[free.joints[free.getJointId("j0")].idx_q] = angle
        want = placement(free, q, "b2")
        got = placement(robot.model, np.array([angle]), "b2")
        np.testing.assert_allclose(got.homogeneous, want.homogeneous, atol=1e-12)
    assert np.linalg.norm(placement(robot.model, np.zeros(1), "b2").translation
                          - placement(robot.model, np.zeros(1), "b1").translation) > 0.29


def test_the_xml_reading_locks_a_group_where_pinocchios_mimic_model_does(tmp_path):
    """The path for URDFs whose mimics Pinocchio's reader refuses (romeo, talos_full_v2)."""
    import xml.etree.ElementTree as ET

    path = coupled(tmp_path)
    free = pin.buildModelFromUrdf(str(path))
    groups = xml_mimic_groups(ET.parse(path).getroot(), free, path)
    assert [(g.leader, g.followers) for g in groups] == [("f1", (("f2", -2.0, 0.3),))]
    assert lock_positions(groups) == {"f2": 0.3}
    by_xml, _ = reduce_model(free, ["f1", "f2"], positions=lock_positions(groups))
    by_pin, _ = reduce_model(pin.buildModelFromUrdf(str(path), mimic=True), ["f1", "f2"])
    for q in (np.zeros(1), np.array([-1.1])):
        np.testing.assert_allclose(placement(by_xml, q, "b2").homogeneous,
                                   placement(by_pin, q, "b2").homogeneous, atol=1e-12)


@pytest.mark.filterwarnings("ignore:.*read as no torque limit")
def test_romeo_whose_mimics_pinocchio_refuses_loads_with_its_hands_locked_from_the_xml():
    with pytest.raises(ValueError, match="mimic"):
        pin.buildModelFromUrdf(str(find_example_robot("romeo")), mimic=True)
    with pytest.warns(UserWarning, match=r"LHand \(LFinger12 = 1 LHand"):
        robot = load_robot("romeo")
    assert {"LHand", "LFinger12", "RHand"} <= set(robot.locked_joints)
    assert not {"LHand", "LFinger12"} & set(robot.joint_names)


def test_pinocchio_reads_the_urdf_multiplier_and_offset_of_baxters_grippers():
    path = find_example_robot("baxter")
    groups = {g.leader: g.followers for g in
              mimic_groups(pin.buildModelFromUrdf(str(path), mimic=True))}
    assert groups == {"l_gripper_l_finger_joint": (("l_gripper_r_finger_joint", -1.0, 0.0),),
                      "r_gripper_l_finger_joint": (("r_gripper_r_finger_joint", -1.0, 0.0),)}


def test_locking_a_mimic_model_gives_the_model_a_mimic_free_lock_gave():
    """Bundled Panda's fingers: the fingerprint of controller files written before is kept."""
    robot = load_robot("panda")
    free = pin.buildModelFromUrdf(str(robot.urdf_path))
    ids = [free.getJointId(j) for j in ("panda_finger_joint1", "panda_finger_joint2")]
    old = pin.buildReducedModel(free, ids, pin.neutral(free))
    assert model_fingerprint(robot.model) == model_fingerprint(old)


def test_baxters_left_arm_with_its_other_limbs_locked_keeps_seven_joints_grippers_locked():
    with pytest.warns(UserWarning, match="l_gripper_l_finger_joint.*r_gripper_l_finger_joint"):
        robot = load_robot("baxter", lock_joints=BAXTER_OTHERS)
    assert robot.joint_names == [f"left_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1",
                                                       "w2")]
    assert {"l_gripper_l_finger_joint", "l_gripper_r_finger_joint"} <= set(robot.locked_joints)
    M = pin.crba(robot.model, robot.model.createData(), np.zeros(7))
    assert np.linalg.eigvalsh(np.triu(M) + np.triu(M, 1).T)[0] > 1e-4


def test_naming_the_leader_locks_the_group_without_a_note():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        robot = load_robot("baxter", lock_joints=[*BAXTER_OTHERS, "l_gripper_l_finger_joint",
                                                  "r_gripper_l_finger_joint"])
    assert robot.n == 7 and len(robot.locked_joints) == len(BAXTER_OTHERS) + 4


def test_mimic_tags_on_fixed_joints_are_ignored_with_one_note_and_cannot_be_locked():
    with pytest.warns(UserWarning, match=r"<mimic> on fixed joints "
                      r"gripper_left_inner_double_joint, .* ignored") as said:
        robot = load_robot("talos_left_arm")
    assert sum("ignored" in str(w.message) for w in said) == 1
    assert "gripper_left_joint" in robot.joint_names and robot.n == 7
    with pytest.raises(InvalidArgumentError, match=r"cannot lock "
                       r"\['gripper_left_fingertip_1_joint'\]: a fixed joint"), \
            warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the note, said above
        load_robot("talos_left_arm", lock_joints=["gripper_left_fingertip_1_joint"])


def test_a_mimic_of_a_missing_joint_is_refused_in_one_line(tmp_path):
    path = write(tmp_path, ["base", "l0", "l1"],
                 [("j0", "base", "l0", "revolute"),
                  ("j1", "l0", "l1", "revolute", '<mimic joint="nope"/>')])
    with pytest.raises(UnsupportedRobotError, match="'j1' mimics 'nope', which is not a "
                       "movable joint") as err:
        load_robot(path)
    assert "\n" not in str(err.value)


def test_panda_collision_and_so101_take_their_bundled_familys_gripper_lock():
    panda = load_robot("panda_collision")
    assert panda.default_lock == "panda" and panda.n == 7
    assert set(panda.locked_joints) == {"panda_finger_joint1", "panda_finger_joint2"}
    so101 = load_robot("so101")
    assert so101.default_lock == "so100" and so101.locked_joints == ("gripper",)
    assert so101.n == 5 and load_robot("so101", lock_joints=[]).n == 6
    assert load_robot("ur3_gripper").default_lock is None  # its bundled ur5 locks nothing


def test_info_says_the_default_lock_and_lock_none_unlocks_it(capsys):
    assert main(["info", "so101", "--bound-samples", "64", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "locked joints: gripper (by default, like the bundled so100's; --lock none" in out
    assert main(["info", "so101", "--lock", "none", "--bound-samples", "64",
                 "--no-progress"]) == 0
    assert "so101: 6 DOF" in capsys.readouterr().out


def test_info_ur3_points_to_ur3_robot_in_one_line(capsys):
    assert main(["info", "ur3", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No name given for the robot; did you mean ur3_robot?" in err[0]


def test_mujocos_plant_places_a_follower_locked_at_its_offset_where_pinocchio_does(tmp_path):
    mujoco = pytest.importorskip("mujoco")
    from fixedtime_robot.model.mujoco_plant import mass_matrix, mujoco_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the group's note
        robot = load_robot(coupled(tmp_path))
    m = mujoco_model(robot)
    d = mujoco.MjData(m)
    for angle in (0.0, 0.9):
        d.qpos[:] = angle
        mujoco.mj_forward(m, d)
        M = pin.crba(robot.model, robot.model.createData(), np.array([angle]))
        np.testing.assert_allclose(mass_matrix(m, d), M, rtol=1e-10)
        g = pin.computeGeneralizedGravity(robot.model, robot.model.createData(),
                                          np.array([angle]))
        np.testing.assert_allclose(d.qfrc_bias, g, rtol=1e-10, atol=1e-12)


def test_lock_none_beside_a_joint_name_is_refused_in_one_line(capsys):
    assert main(["info", "su2020_2dof", "--lock", "none", "--lock", "joint1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--lock none locks no joint; drop it or the joint names " \
        "['joint1']" in err[0]
