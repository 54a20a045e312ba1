"""Playback that looks like the robot: the URDF's visual meshes with their colours, simplified
once and cached, with a shape where a mesh is missing."""

from __future__ import annotations

import colorsys
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
from chromium import screenshot  # tests/ is on sys.path

from fixedtime_robot.model.catalogue import example_robot_data_share
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.viz.meshes import MAX_FACES, resolve_mesh, simplified_mesh, visual_geometry
from fixedtime_robot.viz.playback import load_scene, write_html

BOUNDS = {"m1": 0.1, "m2": 10.0, "b0": 10.0, "b1": 1.0, "b2": 1.0}  # skip the estimation
PANDA_VISUAL = "example-robot-data/robots/panda_description/meshes/visual"


def faces(gm):
    import trimesh

    return sum(len(trimesh.load(g.meshPath).faces) for g in gm.geometryObjects if g.meshPath)


def test_panda_visuals_keep_their_colours_and_are_simplified():
    robot = load_robot("panda")
    gm = visual_geometry(robot, robot.model)
    colors = {tuple(np.round(g.meshColor, 2)) for g in gm.geometryObjects}
    assert (1.0, 1.0, 1.0, 1.0) in colors and (0.25, 0.25, 0.25, 1.0) in colors
    assert len(colors) >= 4  # white, light grey, dark grey and the LEDs
    assert all(g.meshPath.endswith(".stl") for g in gm.geometryObjects)
    n = faces(gm)  # 134 000 triangles in the DAE files
    assert 10_000 < n <= 11 * MAX_FACES, n
    # the fingers are locked but still drawn, on the hand's joint
    finger = [g for g in gm.geometryObjects if g.name.startswith("panda_leftfinger")]
    assert finger and finger[0].parentJoint == robot.model.getJointId("panda_joint7")


def test_simplified_meshes_are_cached_by_content_and_settings(tmp_path):
    dae = example_robot_data_share() / PANDA_VISUAL / "link0.dae"
    first = simplified_mesh(dae, cache=tmp_path)
    stamps = [p.path.stat().st_mtime_ns for p in first]
    again = simplified_mesh(dae, cache=tmp_path)
    assert [p.path for p in again] == [p.path for p in first]
    assert [p.path.stat().st_mtime_ns for p in again] == stamps  # not rebuilt
    small = simplified_mesh(dae, cache=tmp_path, max_faces=600)
    assert small[0].path.parent != first[0].path.parent  # settings are part of the key
    # decimation reaches its target to within a few percent (and keeps 12 per colour)
    assert sum(p.faces for p in small) <= 1.15 * 600 < sum(p.faces for p in first)
    assert sum(p.faces for p in first) <= 1.15 * MAX_FACES
    (first[0].path.parent / "parts.json").write_text("{broken")
    with pytest.warns(UserWarning, match=r"mesh cache entry .* ignored .*not valid JSON"):
        rebuilt = simplified_mesh(dae, cache=tmp_path)
    assert [p.faces for p in rebuilt] == [p.faces for p in first]


def test_an_unwritable_cache_falls_back_to_a_private_directory_of_the_temporary_directory():
    dae = example_robot_data_share() / PANDA_VISUAL / "finger.dae"
    parts = simplified_mesh(dae, cache=Path("/proc/no-cache-here"))
    assert parts and all(p.path.is_file() for p in parts)
    assert Path(tempfile.gettempdir()) in parts[0].path.parents
    own = next(d for d in parts[0].path.parents if d.parent == Path(tempfile.gettempdir()))
    assert own.name == f"fixedtime-robot-{os.getuid()}" and own.stat().st_mode & 0o077 == 0


def test_mesh_names_resolve_by_package_relative_or_absolute_path(tmp_path):
    (tmp_path / "pkg" / "meshes").mkdir(parents=True)
    mesh = tmp_path / "pkg" / "meshes" / "a.stl"
    mesh.write_bytes(b"solid a\nendsolid a\n")
    urdf = tmp_path / "pkg" / "robot.urdf"
    urdf.write_text("<robot name='r'/>")
    assert resolve_mesh("meshes/a.stl", urdf, ()) == mesh
    assert resolve_mesh("package://pkg/meshes/a.stl", urdf, (str(tmp_path),)) == mesh
    assert resolve_mesh(f"file://{mesh}", urdf, ()) == mesh
    assert resolve_mesh("package://pkg/meshes/none.stl", urdf, (str(tmp_path),)) is None


LINK = """
  <joint name="{j}" type="revolute"><parent link="{parent}"/><child link="{child}"/>
    <origin xyz="{x} 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20" velocity="3"/>
  </joint>
  <link name="{child}">
    <inertial><origin xyz="0.15 0 0"/><mass value="0.5"/>
      <inertia ixx="0.001" iyy="0.004" izz="0.004" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.15 0 0"/><geometry><mesh filename="{mesh}"/></geometry>
      <material name="{material}"/></visual>
  </link>"""


def two_link_urdf(tmp_path, second_mesh="meshes/bar.stl"):
    import trimesh

    (tmp_path / "meshes").mkdir(exist_ok=True)
    trimesh.creation.box([0.3, 0.08, 0.08]).export(tmp_path / "meshes" / "bar.stl")
    body = "".join(LINK.format(j=f"j{i}", parent=p, child=c, x=x, mesh=m, material=mat)
                   for i, (p, c, x, m, mat) in enumerate(
                       [("base", "l1", 0.0, "meshes/bar.stl", "orange"),
                        ("l1", "l2", 0.3, second_mesh, "green")], start=1))
    path = tmp_path / "two_link.urdf"
    path.write_text(f"""<?xml version="1.0"?>
<robot name="two_link">
  <material name="orange"><color rgba="1 0.5 0 1"/></material>
  <material name="green"><color rgba="0.1 0.8 0.1 1"/></material>
  <link name="base"/>{body}
</robot>""")
    return path


def test_a_missing_mesh_is_drawn_as_a_shape_with_a_one_line_warning(tmp_path):
    import coal

    urdf = two_link_urdf(tmp_path, second_mesh="meshes/gone.stl")
    robot = load_robot(urdf)
    with pytest.warns(UserWarning) as caught:
        gm = visual_geometry(robot, robot.model)
    (w,) = [w for w in caught if "gone.stl" in str(w.message)]
    assert "\n" not in str(w.message)
    assert str(w.message) == "two_link: visual mesh meshes/gone.stl of link l2 not found; " \
                             "drawn as a sphere (looked for relative to the URDF's directory; " \
                             "--package-dir adds directories for package:// names only)"
    kinds = {g.name: type(g.geometry) for g in gm.geometryObjects}
    assert kinds["l2_0"] is coal.Sphere and any(k.startswith("l1_0") for k in kinds)


def test_play_with_a_missing_mesh_still_writes_the_page_after_one_warning_line(tmp_path):
    urdf = two_link_urdf(tmp_path, second_mesh="meshes/gone.stl")
    res = build_run(urdf, duration=0.3, bounds=BOUNDS).simulate()
    res.save(tmp_path / "run")
    proc = subprocess.run([sys.executable, "-m", "fixedtime_robot.cli", "play",
                           str(tmp_path / "run"), "--html", str(tmp_path / "p.html")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.splitlines() == [
        "fixedtime-robot: warning: two_link: visual mesh meshes/gone.stl of link l2 not found; "
        "drawn as a sphere (looked for relative to the URDF's directory; --package-dir adds "
        "directories for package:// names only)"]
    assert (tmp_path / "p.html").stat().st_size > 0.5e6


def robot_pixels(img):
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    mask = (b - np.maximum(r, g)) < 20  # not meshcat's blue background
    mask[:30] = False
    return img[mask] / 255.0


@pytest.mark.slow
@pytest.mark.browser
def test_a_urdfs_materials_colour_its_meshes_two_hues_on_screen(tmp_path):
    urdf = two_link_urdf(tmp_path)
    res = build_run(urdf, duration=0.5, bounds=BOUNDS).simulate()
    html = write_html(res, tmp_path / "p.html", ghost=False)
    px = robot_pixels(screenshot(html, tmp_path / "p.png", 1500))
    hsv = np.array([colorsys.rgb_to_hsv(*p) for p in px])
    lit = hsv[(hsv[:, 1] > 0.5) & (hsv[:, 2] > 0.3)]
    orange = int(((lit[:, 0] > 0.04) & (lit[:, 0] < 0.12)).sum())  # hue about 30 degrees
    green = int(((lit[:, 0] > 0.28) & (lit[:, 0] < 0.40)).sum())  # about 120 degrees
    assert orange > 500 and green > 500, (orange, green)


def test_the_default_playback_draws_the_visual_meshes():
    res = build_run("panda", "generic", duration=0.05, bounds=BOUNDS).simulate()
    scene = load_scene(res)
    assert scene.source == "meshes"
    assert all(os.path.basename(os.path.dirname(g.meshPath)) for g in scene.visual.geometryObjects
               if g.meshPath)
    colors = {tuple(np.round(g.meshColor, 2)) for g in scene.visual.geometryObjects}
    assert (0.25, 0.25, 0.25, 1.0) in colors
