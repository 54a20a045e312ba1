"""What the playback scene holds: the tool-frame path, the ghost's placements, no server."""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
import pytest
import umsgpack
from test_server_binding import descendants, listening, socket_inodes

from fixedtime_robot.cli import main
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.robots import load_robot, tool_frame
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.viz.meshcat_server import recording_visualizer
from fixedtime_robot.viz.playback import animate, load_scene


@pytest.mark.parametrize(("robot", "frame"), [("panda", "panda_hand_tcp"), ("ur5", "tool0"),
                                              ("su2020_2dof", "tool")])
def test_the_tool_frame_is_the_end_of_the_chain(robot, frame):
    model = load_robot(robot).model
    assert model.frames[tool_frame(model)].name == frame


def node(tree, path: str):
    for key in path.strip("/").split("/"):
        tree = tree[key]
    return tree


def transform(n) -> np.ndarray:
    return np.array(umsgpack.unpackb(n.transform)["matrix"]).reshape(4, 4).T


@pytest.fixture(scope="module")
def panda_scene():
    fixed = dict(m1=0.1, m2=10.0, b0=1.0, b1=1.0, b2=1.0)  # no bound estimation needed
    res = build_run("panda", "generic", "computed-torque", bounds=fixed, duration=0.1).simulate()
    scene = load_scene(res)
    vis, rec = recording_visualizer()
    animate(scene, vis, fps=30)
    return scene, rec


def test_the_desired_path_starts_at_the_tool_frame_not_a_centre_of_mass(panda_scene):
    scene, rec = panda_scene
    path = umsgpack.unpackb(node(rec.bridge.tree, "fixedtime/path").object)
    array = path["object"]["geometries"][0]["data"]["attributes"]["position"]["array"]
    start = np.frombuffer(array.data, dtype=np.float32)[:3]
    m, d = scene.model, scene.model.createData()
    pin.framesForwardKinematics(m, d, Dynamics(m).configuration(scene.result.q_des[0]))
    np.testing.assert_allclose(start, d.oMf[m.getFrameId("panda_hand_tcp")].translation,
                               atol=1e-6)
    com = (d.oMi[-1] * pin.SE3(np.eye(3), m.inertias[-1].lever)).translation
    assert np.linalg.norm(start - com) > 0.05  # the old path was this far off the tool


def test_every_ghost_body_is_placed_at_the_desired_pose_not_left_at_the_origin(panda_scene):
    scene, rec = panda_scene
    m, d = scene.model, scene.model.createData()
    pin.forwardKinematics(m, d, Dynamics(m).configuration(scene.result.q_des[0]))
    pin.updateGeometryPlacements(m, d, scene.visual, gd := scene.visual.createData())
    for g in scene.visual.geometryObjects:
        got = transform(node(rec.bridge.tree, f"fixedtime/desired/visuals/{g.name}"))
        np.testing.assert_allclose(got[:3, 3], gd.oMg[scene.visual.getGeometryId(g.name)]
                                   .translation, atol=1e-9, err_msg=g.name)
    first = next(g.name for g in scene.visual.geometryObjects if g.name.startswith("panda_link1_"))
    link1 = transform(node(rec.bridge.tree, f"fixedtime/desired/visuals/{first}"))
    assert link1[2, 3] == pytest.approx(0.333, abs=1e-3)  # was 0: below the base


def test_play_html_starts_no_server_and_does_not_advertise_one(tmp_path, capsys):
    res = build_run("su2020_2dof", "paper-B", duration=0.2).simulate()
    res.save(tmp_path / "r")
    me = os.getpid()
    procs, socks = descendants(me), listening(socket_inodes({me}))
    assert main(["play", str(tmp_path / "r"), "--html", str(tmp_path / "p.html")]) == 0
    assert descendants(me) == procs and listening(socket_inodes({me})) == socks
    out = capsys.readouterr().out
    assert "You can open the visualizer" not in out and "127.0.0.1:7000" not in out
    assert "wrote" in out
