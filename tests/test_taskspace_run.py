"""Task-space references in runs (issue 25): the command line (``--reference poses.csv``,
``--frame``), the result's tool-frame error in the metrics, the figure and the playback, and the
closed loop on Panda and UR5 under the default law (about 10 s each)."""

from __future__ import annotations

import json
import math
import sys
import warnings

import numpy as np
import pytest
from taskspace_poses import UR5_HOME, acceptance_poses, fk, poses, write_pose_csv
from test_playback_scene import node, transform
from test_taskspace import ur5_through_the_wrist_singularity

from fixedtime_robot.cli import main
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.model.taskspace import TaskReference
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.results import SimulationResult
from fixedtime_robot.sim.spec import RunSpec

#: the paper's arm (planar, 2 DOF): its tool positions at these joint angles [rad]
ARM_Q = [np.array([1.0, 1.5]), np.array([1.3, 1.2]), np.array([1.1, 1.4])]


@pytest.fixture(scope="module")
def arm():
    return load_robot("su2020_2dof")


@pytest.fixture(scope="module")
def arm_task(arm):
    """Three positions of the paper's arm's tool over 2 s (in its plane: position only)."""
    return poses(arm, ARM_Q, [0.0, 1.0, 2.0], orientation=False)


@pytest.fixture(scope="module")
def arm_result(arm_task):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # without the [ik] extra: the CLIK fallback's line
        return build_run("su2020_2dof", reference=arm_task).simulate()


def independent_tool_error(robot, task, t, q):
    """The tool's distance to the blended path, by Pinocchio's FK sample by sample [m]."""
    pos, _ = task.sample(t)
    return np.array([np.linalg.norm(fk(robot, qk, task.frame).translation - p)
                     for qk, p in zip(q, pos)])


def test_simulate_takes_a_pose_csv_and_reports_the_tool_frame_error(tmp_path, capsys,
                                                                    monkeypatch, arm, arm_task):
    import fixedtime_robot.model.ik as ik

    monkeypatch.setitem(sys.modules, "pink", None)  # without the [ik] extra
    monkeypatch.setattr(ik, "_SOLVED", {})
    csv = write_pose_csv(tmp_path / "poses.csv", arm_task, "t,x,y,z")
    out = tmp_path / "run"
    assert main(["simulate", "su2020_2dof", "--reference", str(csv), "--out", str(out)]) == 0
    said, err = capsys.readouterr()
    fallback = [line for line in err.splitlines() if "CLIK" in line]
    assert len(fallback) == 1 and fallback[0].startswith("fixedtime-robot: warning: pin-pink")
    doc = json.loads((out / "result.json").read_text())
    ref = doc["reference"]
    assert ref["type"] == "waypoints" and ref["task"]["frame"] == "tool"
    assert ref["task"]["source"] == str(csv) and ref["solver"] == "clik"
    np.testing.assert_allclose(ref["task"]["positions"], arm_task.positions, atol=1e-15)
    assert "3 positions of tool over [0, 2] s" in doc["scenario_description"]
    z = np.load(out / "result.npz")
    err = independent_tool_error(arm, arm_task, z["t"], z["q"])
    after = z["t"] >= doc["metrics"]["transient"]
    m = doc["metrics"]
    assert m["tool_frame"] == "tool" and m["tool_angle_rms"] is None
    assert m["tool_position_max"] == pytest.approx(err[after].max(), rel=1e-9)
    assert m["tool_position_rms"] == pytest.approx(math.sqrt(np.mean(err[after] ** 2)), rel=1e-9)
    assert f"tool frame tool after 1 s: position RMS {1e3 * m['tool_position_rms']:.3g} mm" \
        in said
    assert (out / "result.png").is_file()


def test_the_result_measures_the_tool_frame_against_the_poses_and_keeps_it_on_reload(
        tmp_path, arm, arm_task, arm_result):
    te = arm_result.tool_error
    np.testing.assert_allclose(te.position, independent_tool_error(arm, arm_task, arm_result.t,
                                                                   arm_result.q), atol=1e-12)
    assert te.position[0] > 0.05 and te.position[arm_result.t >= 1.0].max() < 1e-3
    back = SimulationResult.load(arm_result.save(tmp_path / "r"))
    np.testing.assert_allclose(back.tool_error.position, te.position, atol=1e-12)
    assert back.metrics.tool_position_max == pytest.approx(arm_result.metrics.tool_position_max)


def test_a_joint_reference_has_no_tool_frame_figures(arm):
    res = build_run("su2020_2dof", "paper-A", duration=0.5).simulate()
    m = res.metrics
    assert res.tool_error is None and m.tool_frame is None and m.tool_position_rms is None
    assert len(res.plot().axes) == 3


def test_the_figure_gains_the_tool_frame_position_error(arm_result):
    fig = arm_result.plot()
    assert len(fig.axes) == 4
    ax = fig.axes[3]
    assert ax.get_ylabel() == "tool\nposition error [mm]" and ax.get_yscale() == "log"
    y = ax.lines[0].get_ydata()
    np.testing.assert_allclose(np.maximum(1e3 * arm_result.tool_error.position, ax.get_ylim()[0]),
                               y, rtol=1e-12)


def test_playback_draws_the_targets_and_the_tool_path_followed(arm_task, arm_result):
    from fixedtime_robot.viz.meshcat_server import recording_visualizer
    from fixedtime_robot.viz.playback import animate, load_scene

    scene = load_scene(arm_result, meshes="shapes")
    vis, rec = recording_visualizer()
    animate(scene, vis, fps=10)
    for k, p in enumerate(arm_task.positions):
        got = transform(node(rec.bridge.tree, f"fixedtime/targets/target_{k}"))
        np.testing.assert_allclose(got[:3, 3], p, atol=1e-12)
    targets = node(rec.bridge.tree, "fixedtime/targets")
    assert sorted(targets) == ["target_0", "target_1", "target_2"]  # positions only: no axes
    import umsgpack

    line = umsgpack.unpackb(node(rec.bridge.tree, "fixedtime/tool_path").object)
    pts = np.frombuffer(line["object"]["geometries"][0]["data"]["attributes"]["position"]
                        ["array"].data, dtype=np.float32).reshape(-1, 3)
    arm = load_robot("su2020_2dof")
    np.testing.assert_allclose(pts[0], fk(arm, arm_result.q[0]).translation, atol=1e-6)
    assert np.linalg.norm(pts[0] - arm_task.positions[0]) > 0.05  # followed, not desired
    assert np.linalg.norm(pts[-1] - arm_task.positions[-1]) < 1e-3


def test_compare_solves_the_poses_once_for_every_law(tmp_path, monkeypatch, arm_task):
    import fixedtime_robot.model.ik as ik

    calls, solve = [], ik.to_joint_reference
    monkeypatch.setattr(ik, "_SOLVED", {})
    monkeypatch.setattr(ik, "to_joint_reference", lambda *a, **k: calls.append(1) or solve(*a, **k))
    csv = write_pose_csv(tmp_path / "poses.csv", arm_task, "t,x,y,z")
    out = tmp_path / "cmp"
    assert main(["compare", "su2020_2dof", "--laws", "fixed-tsmc,tsmc", "--reference", str(csv),
                 "--out", str(out)]) == 0
    assert len(calls) == 1
    for law in ("fixed-tsmc", "tsmc"):
        doc = json.loads((out / law / "result.json").read_text())
        assert doc["reference"]["task"]["frame"] == "tool"
        assert doc["metrics"]["tool_position_max"] < 1e-3


def test_another_frame_is_given_by_name_on_the_command_line(tmp_path, arm):
    from fixedtime_robot.cli.common import run_spec
    from fixedtime_robot.cli.main import build_parser

    task = poses(arm, ARM_Q, [0.0, 1.0, 2.0], orientation=False, frame="tool_joint")
    csv = write_pose_csv(tmp_path / "poses.csv", task, "t,x,y,z")
    args = build_parser().parse_args(["simulate", "su2020_2dof", "--reference", str(csv),
                                      "--frame", "tool_joint"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # without the [ik] extra: the CLIK fallback's line
        run = build_run(run_spec(args))
    assert isinstance(run.reference, TaskReference) and run.reference.task.frame == "tool_joint"
    np.testing.assert_allclose(run.reference(2.0).q, ARM_Q[2], atol=1e-6)


def test_a_campaign_solves_the_poses_once_and_replays_its_slowest_run_on_them(monkeypatch,
                                                                              arm_task):
    import fixedtime_robot.model.ik as ik
    from fixedtime_robot.analysis.campaign import run_campaign

    calls, solve = [], ik.to_joint_reference
    monkeypatch.setattr(ik, "_SOLVED", {})
    monkeypatch.setattr(ik, "to_joint_reference", lambda *a, **k: calls.append(1) or solve(*a, **k))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # without the [ik] extra: the CLIK fallback's line
        camp = run_campaign("su2020_2dof", controllers=["fixed-tsmc"], error_scales=[0.5],
                            samples=2, saturation=(False,), duration=2.0, workers=1,
                            reference=arm_task)
        worst = camp.slowest("fixed-tsmc", 0.5)
    assert len(calls) == 1  # the replay's q0 (the IK's posture elsewhere) solves nothing again
    assert isinstance(camp.spec.reference, TaskReference)
    q_d = camp.spec.reference(worst.t).q
    np.testing.assert_allclose(worst.q_des, q_d, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(worst.e[0]), 0.5, atol=1e-9)
    assert worst.tool_error.position[worst.t >= 1.5].max() < 1e-3


def test_retime_on_the_command_line_stretches_too_fast_poses_instead_of_refusing(tmp_path):
    from fixedtime_robot.cli.common import run_spec
    from fixedtime_robot.cli.main import build_parser

    panda = load_robot("panda")
    task = acceptance_poses(panda)
    csv = write_pose_csv(tmp_path / "fast.csv", task.retimed(task.times / 10))
    args = build_parser().parse_args(["simulate", "panda", "--reference", str(csv), "--retime"])
    with pytest.warns(UserWarning, match="times stretched by"):
        run = build_run(run_spec(args))
    assert 0.5 < run.reference.t_end < 5.0  # stretched (about 7.8x), not refused
    t = np.linspace(0.0, run.reference.t_end, 20 * run.reference.times.size)
    assert np.all(np.abs(run.reference(t).v) <= panda.model.velocityLimit)


def refusal_cases(tmp_path):
    """(argv, words) of pose CSVs each command line must refuse in one line, naming where."""
    panda, ur5 = load_robot("panda"), load_robot("ur5")
    task = acceptance_poses(panda)
    far = task.positions.copy()
    far[2] = [2.0, 0.0, 0.5]  # 2 m out
    unreachable = type(task)(task.times, far, task.orientations)
    singular, start = ur5_through_the_wrist_singularity(ur5)
    return [
        (["panda", "--reference", str(write_pose_csv(tmp_path / "far.csv", unreachable))],
         "waypoint 2 (t = 2.5 s) is unreachable"),
        (["ur5", "--reference", str(write_pose_csv(tmp_path / "wrist.csv", singular,
                                                   "t,x,y,z,roll,pitch,yaw")),
          "--q0", ",".join(f"{x:.17g}" for x in start)],
         "the path passes a singularity at t = "),
        (["panda", "--reference", str(write_pose_csv(tmp_path / "fast.csv",
                                                     task.retimed(task.times / 10)))],
         "stretch the times by at least"),
        (["su2020_2dof", "--retime"], "retime stretches the times of a pose reference"),
        (["panda", "--reference", str(write_pose_csv(tmp_path / "poses.csv", task)),
          "--frame", "gripper"], "panda has no frame 'gripper'"),
        (["panda", "--reference", str(tmp_path / "poses.csv"), "--q0", "0,0"],
         "q0 must be 7 joint positions [rad] (also the IK's preferred posture), got [0.0, 0.0]"),
    ]


def test_unreachable_singular_and_too_fast_poses_are_refused_in_one_line_with_exit_2(
        tmp_path, capsys):
    for argv, words in refusal_cases(tmp_path):
        out = tmp_path / "r"
        assert main(["simulate", *argv, "--out", str(out)]) == 2, argv
        err = [line for line in capsys.readouterr().err.splitlines() if "warning" not in line]
        assert len(err) == 1 and err[0].startswith("fixedtime-robot: error: "), err
        assert words in err[0], err
        assert not out.exists()  # refused before anything ran


def test_a_frame_without_poses_is_refused_in_one_line(tmp_path, capsys):
    joint = tmp_path / "joints.csv"
    joint.write_text("t,joint1,joint2\n0,1.0,1.5\n1,1.3,1.2\n")
    for extra, words in (([], "this run has none"),
                         (["--reference", str(joint)], "this run has a joint reference")):
        assert main(["simulate", "su2020_2dof", "--frame", "tool", *extra, "--out",
                     str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0] and "t,x,y,z" in err[0], err


def test_poses_of_one_frame_with_another_frame_given_are_refused(arm_task):
    from fixedtime_robot.exceptions import InvalidArgumentError

    with pytest.raises(InvalidArgumentError, match="the poses are of 'tool', not of the frame "
                       "'link2' given"):
        build_run("su2020_2dof", reference=arm_task.with_frame("tool"), frame="link2")


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_the_default_law_tracks_the_task_reference_to_a_millimetre(name):
    robot = load_robot(name)
    task = acceptance_poses(robot)
    law = RunSpec(name).law_name  # the arm's default law, whichever the registry makes it
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the start offset passes a velocity limit briefly
        run = build_run(name, reference=task, q0=None if name == "panda" else UR5_HOME + 0.1)
        res = run.simulate()
    assert res.ok and res.meta["controller"] == law
    err = independent_tool_error(robot, run.reference.task, res.t, res.q)
    np.testing.assert_allclose(res.tool_error.position, err, atol=1e-12)
    after = err[res.t >= 1.0]
    rms, peak = math.sqrt(np.mean(after**2)), after.max()
    print(f"{name}, {law}: tool position error after 1 s: RMS "
          f"{1e3 * rms:.4f} mm, max "
          f"{1e3 * peak:.4f} mm; orientation max "
          f"{np.degrees(res.tool_error.angle[res.t >= 1.0].max()):.4f} deg")
    assert rms <= 1e-3 and peak <= 5e-3
    assert np.all(np.abs(run.reference(res.t).v) <= robot.model.velocityLimit)
