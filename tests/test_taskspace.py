"""Task-space references (issue 25): poses of the tool turned into a feasible joint reference.

Every pose set comes from a seeded generator and is reachable by construction (forward
kinematics of configurations inside the limits, tests/taskspace_poses.py). Both solvers run when
the ``[ik]`` extra is installed; without it the pink cases skip and the CLIK fallback runs.
"""

from __future__ import annotations

import importlib.util
import sys
import warnings

import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial.transform import Rotation
from taskspace_poses import (
    UR5_HOME,
    acceptance_poses,
    fk,
    home,
    poses,
    reachable,
    write_pose_csv,
)

from fixedtime_robot.exceptions import InvalidArgumentError
from fixedtime_robot.model.ik import check_reference, joint_reference, to_joint_reference
from fixedtime_robot.model.robots import load_robot, tool_frame
from fixedtime_robot.model.taskspace import (
    InfeasibleTimingError,
    SingularPathError,
    TaskReference,
    TaskWaypoints,
    UnreachablePoseError,
    is_pose_csv,
    tool_error,
)
from fixedtime_robot.trajectories import trajectory_from_dict

HAVE_PINK = all(importlib.util.find_spec(m) for m in ("pink", "daqp"))
SOLVERS = [pytest.param("pink", marks=pytest.mark.skipif(
    not HAVE_PINK, reason="the [ik] extra (pin-pink, daqp) is not installed")), "clik"]


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def eight(panda, tmp_path_factory):
    """Panda with its left finger free (8 DOF): its URDF without the fingers' mimic tag, so
    that locking the right finger leaves the left one (a mimic group is locked whole)."""
    import re
    from pathlib import Path

    text = re.sub(r"<mimic\b[^>]*/>", "", Path(panda.urdf_path).read_text())
    path = tmp_path_factory.mktemp("panda8") / "panda.urdf"
    path.write_text(text)
    return load_robot(path, lock_joints=["panda_finger_joint2"])


@pytest.fixture(scope="module")
def ur5():
    return load_robot("ur5")


@pytest.fixture(scope="module")
def panda_task(panda):
    return acceptance_poses(panda)


@pytest.fixture(scope="module", params=SOLVERS)
def panda_ref(request, panda, panda_task):
    """The acceptance case: 5 reachable poses over 5 s, at the default dt (10 ms)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "auto" is not used here: no fallback warning
        return to_joint_reference(panda, panda_task, solver=request.param)


def waypoint_errors(robot, ref, task):
    """Position [m] and angle [rad] error of the reference's FK at each waypoint time."""
    R = task.rotations()
    out = []
    for k, t in enumerate(task.times):
        T = fk(robot, ref(float(t)).q, task.frame)
        out.append((np.linalg.norm(T.translation - task.positions[k]),
                    np.linalg.norm(pin.log3(T.rotation.T @ R[k]))))
    return np.array(out)


def test_fk_of_the_reference_meets_every_pose_to_a_tenth_of_a_mm_and_a_tenth_of_a_degree(
        panda, panda_task, panda_ref):
    err = waypoint_errors(panda, panda_ref, panda_task)
    assert err[:, 0].max() <= 1e-4, err
    assert np.degrees(err[:, 1].max()) <= 0.1, err
    assert isinstance(panda_ref, TaskReference) and panda_ref.n == panda.n
    assert panda_ref.report["position_error_max"] == pytest.approx(err[:, 0].max(), abs=1e-12)
    assert panda_ref.task.frame == panda.model.frames[tool_frame(panda.model)].name


def test_the_reference_is_within_the_joint_and_velocity_limits_at_every_sample(panda,
                                                                             panda_ref):
    t = np.linspace(0.0, panda_ref.t_end, 20 * panda_ref.times.size)  # 20x the IK samples
    r = panda_ref(t)
    lo, hi = panda.position_limits
    assert np.all(r.q >= lo) and np.all(r.q <= hi)
    assert np.all(np.abs(r.v) <= np.asarray(panda.model.velocityLimit))
    assert panda_ref.report["velocity_ratio"] <= 1.0


def test_the_reference_acceleration_is_continuous(panda_ref):
    knots, eps = panda_ref.times[1:-1], 1e-9
    jump = np.abs(panda_ref(knots + eps).a - panda_ref(knots - eps).a).max()
    assert jump < 1e-4, jump
    t = np.linspace(0.0, panda_ref.t_end, 200_001)  # 25 us: a step in q_dd shows as a spike
    jerk = np.abs(np.diff(panda_ref(t).a, axis=0)).max() / (t[1] - t[0])
    assert jerk < 100.0, jerk
    r0, r1 = panda_ref(0.0), panda_ref(panda_ref.t_end)  # at rest at both ends
    assert np.abs(np.concatenate([r0.v, r0.a, r1.v, r1.a])).max() < 1e-6


def test_the_reference_follows_the_blended_path_between_waypoints(panda, panda_task, panda_ref):
    t = np.random.default_rng(5).uniform(0.0, 5.0, 50)
    err = tool_error(panda.model, panda_ref.task, t, panda_ref(t).q)
    assert err.position.max() < 1e-6 and err.angle.max() < 1e-6, err


def test_the_blend_passes_every_waypoint_and_rests_at_both_ends(panda_task):
    pos, rot = panda_task.sample(panda_task.times)
    np.testing.assert_allclose(pos, panda_task.positions, atol=1e-12)
    np.testing.assert_allclose(rot, panda_task.rotations(), atol=1e-12)
    h = 1e-4
    for te in panda_task.times[[0, -1]]:  # centred differences: ~0 at rest
        p, r = panda_task.sample([te - h, te, te + h])
        assert np.linalg.norm(p[2] - p[0]) / (2 * h) < 1e-6
        assert np.linalg.norm(pin.log3(r[0].T @ r[2])) / (2 * h) < 1e-6


@pytest.mark.parametrize("solver", SOLVERS)
def test_position_only_waypoints_meet_every_position(panda, solver):
    task = poses(panda, reachable(panda, home(panda), 4, seed=2), [0, 1.5, 3, 4.5],
                 orientation=False)
    ref = to_joint_reference(panda, task, solver=solver)
    err = tool_error(panda.model, ref.task, task.times, ref(task.times).q)
    assert err.position.max() <= 1e-4 and err.angle is None
    assert f"4 positions of panda_hand_tcp over [0, 4.5] s, {solver} IK" in ref.describe()


def test_another_frame_is_tracked_by_name(panda):
    task = poses(panda, reachable(panda, home(panda), 3, seed=4), [0, 1, 2], frame="panda_link8")
    ref = to_joint_reference(panda, task, solver="clik")
    assert ref.task.frame == "panda_link8"
    assert waypoint_errors(panda, ref, task)[:, 0].max() <= 1e-4
    with pytest.raises(InvalidArgumentError, match="no frame 'gripper'"):
        to_joint_reference(panda, task.with_frame("gripper"), solver="clik")


def test_a_joint_the_ik_holds_at_its_limit_stays_inside_between_the_samples(panda, eight):
    # Panda with its left finger free: the tool frame is that finger, which rests at 0, its
    # lower limit; the spline between IK samples at the limit itself would overshoot by 1e-6
    qs = [np.append(q, 0.0) for q in reachable(panda, home(panda), 2, seed=7)]
    ref = to_joint_reference(eight, poses(eight, qs, [0.0, 1.0]), solver="clik")
    assert ref.task.frame == "panda_leftfinger"
    q = ref(np.linspace(0.0, 1.0, 20 * ref.times.size)).q
    lo, hi = eight.position_limits
    assert np.all(q >= lo) and np.all(q <= hi) and ref.report["limit_margin"] > 0


def test_the_reference_round_trips_through_its_dict(panda_ref):
    back = trajectory_from_dict(panda_ref.to_dict())
    t = np.random.default_rng(6).uniform(0, panda_ref.t_end, 100)
    np.testing.assert_allclose(back(t).q, panda_ref(t).q, atol=1e-12)
    np.testing.assert_allclose(back(t).a, panda_ref(t).a, atol=1e-9)
    task = TaskWaypoints.from_dict(panda_ref.to_dict()["task"])
    assert task.frame == "panda_hand_tcp"
    np.testing.assert_allclose(task.sample(t)[1], panda_ref.task.sample(t)[1], atol=1e-12)


def test_without_the_extra_auto_falls_back_to_clik_and_says_so_in_one_line(monkeypatch, panda,
                                                                          panda_task):
    monkeypatch.setitem(sys.modules, "pink", None)  # import pink now raises ImportError
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ref = to_joint_reference(panda, panda_task)
    said = [str(w.message) for w in caught if "CLIK" in str(w.message)]
    assert len(said) == 1 and "\n" not in said[0] and "[ik]" in said[0], said
    assert ref.solver == "clik"
    # the fallback meets the reference acceptance itself, not only the 1 mm it is allowed
    err = waypoint_errors(panda, ref, panda_task)
    assert err[:, 0].max() <= 1e-4 and np.degrees(err[:, 1].max()) <= 0.1
    with pytest.raises(InvalidArgumentError, match=r"solver='pink' needs pin-pink and daqp"):
        to_joint_reference(panda, panda_task, solver="pink")


@pytest.mark.parametrize("solver", SOLVERS)
def test_an_unreachable_pose_is_refused_naming_its_waypoint(panda, panda_task, solver):
    far = np.array(panda_task.positions)
    far[2] = [2.0, 0.0, 0.5]  # 2 m out: Panda reaches about 0.85 m
    task = TaskWaypoints(panda_task.times, far, panda_task.orientations)
    with pytest.raises(UnreachablePoseError) as err:
        to_joint_reference(panda, task, solver=solver)
    msg = str(err.value)
    assert "waypoint 2 (t = 2.5 s) is unreachable for panda's panda_hand_tcp" in msg
    assert "\n" not in msg


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_path_that_leaves_the_reach_between_two_reachable_poses_is_refused_naming_them(
        panda, solver):
    down = Rotation.from_euler("xyz", [np.pi, 0.0, 0.0]).as_quat()  # tool pointing down
    task = TaskWaypoints([0, 4], [[0.5, 0, 0.3], [-0.5, 0, 0.3]], [down, down])  # via the base
    with pytest.raises(UnreachablePoseError) as err:
        to_joint_reference(panda, task, solver=solver)
    msg = str(err.value)
    assert "the path leaves panda_hand_tcp's reach" in msg and "\n" not in msg
    assert "between waypoints 0 and 1 (0, 4 s)" in msg


def ur5_through_the_wrist_singularity(ur5):
    """UR5's wrist singularity: wrist 2 (q5) at 0 aligns wrists 1 and 3; the path crosses it."""
    qs = [UR5_HOME + [0, 0, 0, 0, 1.17, 0], UR5_HOME + [0.2, 0.1, -0.1, 0, 1.57, 0.1],
          UR5_HOME + [0.4, 0.2, -0.2, 0, 1.97, 0.2]]
    return poses(ur5, qs, [0, 1, 2]), qs[0]


@pytest.mark.parametrize("solver", SOLVERS)
def test_a_path_through_a_singularity_is_refused_naming_the_waypoints_around_it(ur5, solver):
    task, start = ur5_through_the_wrist_singularity(ur5)
    with pytest.raises(SingularPathError) as err:
        to_joint_reference(ur5, task, solver=solver, q_init=start)
    msg = str(err.value)
    assert "between waypoints 0 and 1 (0, 1 s)" in msg and "\n" not in msg
    assert "min_singular_value 0.01" in msg


def test_timing_that_breaks_a_velocity_limit_is_refused_or_stretched_on_request(panda,
                                                                              panda_task):
    fast = panda_task.retimed(panda_task.times / 10)
    with pytest.raises(InfeasibleTimingError) as err:
        to_joint_reference(panda, fast, solver="clik")
    msg = str(err.value)
    assert "past its URDF limit" in msg and "between waypoints" in msg and "\n" not in msg
    assert "stretch the times by at least" in msg
    with pytest.warns(UserWarning, match="times stretched by"):
        ref = to_joint_reference(panda, fast, solver="clik", retime=True)
    assert check_reference(panda, ref, ref.task)["velocity_ratio"] <= 1.0
    assert 0.5 < ref.t_end < 5.0  # about 3.9 s: stretched just enough, not back to 5 s


def test_bad_options_are_refused_in_one_line(panda, panda_task):
    for kwargs, words in [(dict(dt=0.0), r"0 < dt <= 0.3125"), (dict(solver="ik"), "'ik'"),
                          (dict(q_init=[0.0] * 3), "q_init must be 7"),
                          (dict(starts=0), "starts >= 1")]:
        with pytest.raises(InvalidArgumentError, match=words):
            to_joint_reference(panda, panda_task, **kwargs)
    with pytest.raises(InvalidArgumentError, match="must be TaskWaypoints"):
        to_joint_reference(panda, panda_task.positions)


def test_the_same_poses_are_solved_once_per_arm(monkeypatch, panda, eight):
    import fixedtime_robot.model.ik as ik

    calls, solve = [], ik.to_joint_reference
    monkeypatch.setattr(ik, "_SOLVED", {})
    monkeypatch.setattr(ik, "to_joint_reference",
                        lambda *a, **k: calls.append(a) or solve(*a, solver="clik", **k))
    task = poses(panda, reachable(panda, home(panda), 2, seed=7), [0.0, 1.0],
                 frame="panda_hand_tcp")
    first = joint_reference(panda, task)
    assert joint_reference(panda, task.retimed(task.times)) is first  # equal poses: no solve
    assert joint_reference(load_robot("panda", armature=0.1), task) is first  # same kinematics
    assert len(calls) == 1
    assert joint_reference(panda, task.retimed([0.0, 2.0])).t_end == 2.0  # other times
    assert joint_reference(eight, task).n == 8  # other kinematics
    joint_reference(panda, task, q_init=home(panda) + 0.01)  # another posture
    assert len(calls) == 4


@pytest.mark.parametrize("kwargs, words", [
    (dict(times=[0, 2, 1], positions=np.zeros((3, 3))), "strictly increasing, got [0.0, 2.0"),
    (dict(times=[0, 1], positions=np.zeros((2, 2))), "positions of shape (2, 2)"),
    (dict(times=[0], positions=np.zeros((1, 3))), "k >= 2"),
    (dict(times=[0, 1], positions=[[0, 0, np.nan], [0, 0, 0]]), "finite"),
    (dict(times=[0, 1], positions=np.zeros((2, 3)), orientations=np.zeros((2, 5))),
     "got shape (2, 5)"),
    (dict(times=[0, 1], positions=np.zeros((2, 3)),
          orientations=[[0, 0, 0, 1], [0, 0, 0, 0.5]]), "waypoint 1 (t = 1 s) has norm 0.5"),
    (dict(times=[0, 1], positions=np.zeros((2, 3)), frame=""), "frame must be"),
])
def test_task_waypoints_refuse_bad_input_in_one_line_naming_the_value(kwargs, words):
    with pytest.raises(InvalidArgumentError) as err:
        TaskWaypoints(**kwargs)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_a_pose_csv_reads_quaternions_and_rpy_as_the_same_rotations(tmp_path):
    rng = np.random.default_rng(3)
    rot = Rotation.from_rotvec(rng.uniform(-1, 1, (4, 3)))
    task = TaskWaypoints(np.arange(4.0), rng.uniform(-0.5, 0.5, (4, 3)), rot.as_quat())
    read = {}
    for header in ("t,x,y,z,qx,qy,qz,qw", "t,x,y,z,roll,pitch,yaw", "t,x,y,z"):
        f = write_pose_csv(tmp_path / f"{len(header)}.csv",
                           task if header != "t,x,y,z" else TaskWaypoints(task.times,
                                                                          task.positions),
                           header)
        assert is_pose_csv(f)
        read[header] = TaskWaypoints.from_csv(f)
        np.testing.assert_allclose(read[header].positions, task.positions)
        assert read[header].source == str(f)
    assert read["t,x,y,z"].orientations is None
    for header in ("t,x,y,z,qx,qy,qz,qw", "t,x,y,z,roll,pitch,yaw"):
        np.testing.assert_allclose(read[header].rotations(), rot.as_matrix(), atol=1e-12)
    # URDF rpy is fixed-axis X, then Y, then Z: Pinocchio's rpyToMatrix agrees
    np.testing.assert_allclose(read["t,x,y,z,roll,pitch,yaw"].rotations()[2],
                               pin.rpy.rpyToMatrix(*rot.as_euler("xyz")[2]), atol=1e-12)


@pytest.mark.parametrize("text, words", [
    ("t,q1,q2\n0,1,2\n1,2,3\n", "the header must be t,x,y,z"),
    ("t,x,y,z\n0,1,2,3\n1,2,x,3\n", "row 3 must be 4 finite numbers"),
    ("t,x,y,z\n0,1,2,3\n1,2,3\n", "row 3 must be 4 finite numbers"),
    ("t,x,y,z\n0,1,2,3\n1,2,nan,3\n", "row 3 must be 4 finite numbers"),
    ("t,x,y,z\n0,1,2,3\n1_000,2,3,inf\n", "row 3 must be 4 finite numbers"),
    ("t,x,y,z\n0,1,2,3\n", "k >= 2"),
])
def test_a_pose_csv_with_another_header_or_a_bad_row_is_refused_naming_it(tmp_path, text,
                                                                          words):
    f = tmp_path / "poses.csv"
    f.write_text(text)
    with pytest.raises(InvalidArgumentError) as err:
        TaskWaypoints.from_csv(f)
    assert words in str(err.value) and str(f) in str(err.value)
    with pytest.raises(InvalidArgumentError, match="cannot read the pose file"):
        TaskWaypoints.from_csv(tmp_path / "missing.csv")


def test_a_joint_csv_is_not_a_pose_csv(tmp_path):
    joint = tmp_path / "joints.csv"
    joint.write_text("# joints\nt,panda_joint1,panda_joint2\n0,0,0\n1,0.1,0.1\n")
    assert not is_pose_csv(joint) and not is_pose_csv(tmp_path / "missing.csv")
    upper = tmp_path / "upper.csv"
    upper.write_text("T, X, Y, Z\n0,0,0,0\n1,0,0,1\n")
    assert is_pose_csv(upper)


def test_the_tool_error_is_the_offset_from_the_path(panda, panda_task):
    t = np.linspace(0.0, 5.0, 7)
    q = np.tile(home(panda), (t.size, 1))
    err = tool_error(panda.model, TaskWaypoints(t, [fk(panda, qk).translation + [0, 0, 0.01]
                                                    for qk in q]), t, q)
    np.testing.assert_allclose(err.position, 0.01, atol=1e-12)  # 1 cm above, every sample
    assert err.frame == "panda_hand_tcp" and err.angle is None
    with pytest.raises(InvalidArgumentError, match=r"q must be \(7, 7\)"):
        tool_error(panda.model, panda_task, t, q[:, :3])
