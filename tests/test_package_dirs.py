"""Package directories are kept: in result.json, in the controller file, and play takes
--package-dir, so a URDF whose meshes are package:// URIs plays with its meshes, not spheres."""

from __future__ import annotations

import json
import shutil
import warnings

import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.controllers.controller_file import ControllerFile
from fixedtime_robot.model.catalogue import example_robot_data_share
from fixedtime_robot.sim.loop import load_controller
from fixedtime_robot.sim.results import SimulationResult
from fixedtime_robot.viz.playback import load_scene

ROBOTS = example_robot_data_share() / "example-robot-data" / "robots"


def copied(tmp_path, relative):
    """An example-robot-data URDF copied away from its package: its package:// meshes resolve
    only through a package directory."""
    path = tmp_path / (relative.rsplit("/", 1)[-1])
    shutil.copy(ROBOTS / relative, path)
    return path


def mesh_scene(result_dir, **kw):
    """The playback scene and the warnings its loading gave."""
    with warnings.catch_warnings(record=True) as said:
        warnings.simplefilter("always")
        scene = load_scene(SimulationResult.load(result_dir), **kw)
    return scene, [str(w.message) for w in said]


def spheres(scene):
    """Visual objects that are not simplified meshes (a missing mesh is drawn as a sphere)."""
    return [g.name for g in scene.visual.geometryObjects if not g.meshPath.endswith(".stl")]


@pytest.mark.parametrize("robot", ["kinova", "copy"])
def test_simulate_kinova_with_a_package_dir_then_play_draws_every_mesh(robot, tmp_path, capsys):
    share = str(example_robot_data_share())
    arm = "kinova" if robot == "kinova" else str(copied(tmp_path,
                                                         "kinova_description/robots/kinova.urdf"))
    out = tmp_path / "r"
    assert main(["simulate", arm, "--package-dir", share, "--duration", "0.2",
                 "--bound-samples", "64", "--no-plot", "--no-progress", "--out", str(out),
                 "--html", str(tmp_path / "out.html")]) == 0
    assert "not found" not in capsys.readouterr().err
    assert json.loads((out / "result.json").read_text())["robot"]["package_dirs"] == [share]
    assert main(["play", str(out), "--html", str(tmp_path / "again.html"), "--no-progress"]) == 0
    assert "not found" not in capsys.readouterr().err
    scene, said = mesh_scene(out)
    assert scene.source == "meshes" and not said and not spheres(scene)
    assert len({g.name.rsplit("_", 1)[0] for g in scene.visual.geometryObjects}) == 17


def test_play_package_dir_finds_the_meshes_a_result_did_not_record(tmp_path, capsys):
    out = tmp_path / "r"
    arm = copied(tmp_path, "kinova_description/robots/kinova.urdf")
    assert main(["simulate", str(arm), "--duration", "0.1", "--bound-samples", "64",
                 "--no-plot", "--no-progress", "--out", str(out)]) == 0
    lost, said = mesh_scene(out)
    assert len(spheres(lost)) == 17 and any("not found" in s for s in said)
    share = str(example_robot_data_share())
    found, said = mesh_scene(out, package_dirs=[share])
    assert not spheres(found) and not said
    assert main(["play", str(out), "--package-dir", share, "--html", str(tmp_path / "p.html"),
                 "--no-progress"]) == 0
    assert "not found" not in capsys.readouterr().err


def test_the_controller_file_keeps_the_package_dirs_for_every_run_from_it(tmp_path, capsys):
    share = str(example_robot_data_share())
    arm = copied(tmp_path, "double_pendulum_description/urdf/double_pendulum.urdf")
    cfile = tmp_path / "c.json"
    assert main(["design", str(arm), "--T", "5", "--bound-samples", "64", "--package-dir",
                 share, "--no-progress", "--out", str(cfile)]) == 0
    assert ControllerFile.load(cfile).package_dirs == [share]
    out = tmp_path / "r"
    assert main(["simulate", str(arm), "--controller-file", str(cfile), "--duration", "0.2",
                 "--no-plot", "--no-progress", "--out", str(out)]) == 0  # no --package-dir
    assert json.loads((out / "result.json").read_text())["robot"]["package_dirs"] == [share]
    scene, said = mesh_scene(out)
    assert scene.source == "meshes" and not spheres(scene) and not said
    assert load_controller(cfile).robot.package_dirs == (share,)
