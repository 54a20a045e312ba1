"""Browser playback: the static meshcat HTML, loaded in a real headless Chromium."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from chromium import screenshot  # tests/ is on sys.path

from fixedtime_robot.cli import main
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.results import SimulationResult
from fixedtime_robot.viz.playback import _frames, load_scene, write_html


def foreground(img: np.ndarray) -> int:
    """Pixels that are not meshcat's blue background gradient (the robot is not blue-dominant)."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    mask = (b - np.maximum(r, g)) < 20
    mask[:30] = False  # the controls banner
    return int(mask.sum())


@pytest.fixture(scope="module")
def paper_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    res = build_run("su2020_2dof", "paper-B", duration=3.0).simulate()
    res.save(out)
    return out


@pytest.mark.slow
@pytest.mark.browser
def test_static_html_shows_the_robot_and_moves(tmp_path):
    # A 20 s run: on a loaded machine Chromium may take seconds of real time to load the page, and
    # a 3 s animation (played once) would then be at its last frame in both shots.
    res = build_run("su2020_2dof", "paper-B", duration=20.0).simulate()
    html = write_html(res, tmp_path / "play.html")
    empty = tmp_path / "empty.html"
    from fixedtime_robot.viz.meshcat_server import recording_visualizer

    vis, rec = recording_visualizer()  # the same empty stage as the playback: grid hidden
    vis["/Grid"].set_property("visible", False)
    empty.write_text(rec.static_html())
    base = foreground(screenshot(empty, tmp_path / "empty.png", 1500))
    early = screenshot(html, tmp_path / "early.png", 300)
    late = screenshot(html, tmp_path / "late.png", 2500)
    assert foreground(early) > base + 2000, (foreground(early), base)
    changed = int((np.abs(early - late).sum(axis=-1) > 30).sum())
    if changed <= 2000:  # one more shot, later: the two may have caught the same phase of the sine
        late = screenshot(html, tmp_path / "later.png", 4100)
        changed = int((np.abs(early - late).sum(axis=-1) > 30).sum())
    assert changed > 2000, changed


def test_the_html_is_self_contained(paper_result, tmp_path):
    html = write_html(SimulationResult.load(paper_result), tmp_path / "p.html", fps=30)
    text = html.read_text()
    assert "<script" in text and "<script src=" not in text  # the viewer JS is embedded
    assert 0.5e6 < html.stat().st_size < 5e6


def test_animation_frames_sample_the_run_at_real_time(paper_result):
    res = SimulationResult.load(paper_result)
    idx = _frames(res, 30.0)
    assert idx.size == 91  # 3 s at 30 fps, both ends
    np.testing.assert_allclose(np.diff(res.t[idx]), 1 / 30, atol=1e-3)


def test_links_without_visuals_are_drawn_as_shapes(paper_result):
    scene = load_scene(SimulationResult.load(paper_result))
    assert scene.source == "shapes"
    names = [g.name for g in scene.visual.geometryObjects]
    assert sum(n.startswith("link_") for n in names) == 2
    assert sum(n.startswith("mass_") for n in names) == 2


def test_panda_uses_its_meshes_with_the_fingers_locked(tmp_path):
    res = build_run("panda", "generic", duration=0.05, bounds="auto").simulate()
    scene = load_scene(res)
    assert scene.source == "meshes" and scene.model.nv == 7
    assert scene.visual.ngeoms >= 8


def test_play_without_a_result_is_a_one_line_error(tmp_path, capsys):
    assert main(["play", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no result in" in err[0]


def test_play_with_a_robot_that_cannot_be_found_is_a_one_line_error(paper_result, tmp_path,
                                                                     capsys):
    broken = tmp_path / "broken"
    shutil.copytree(paper_result, broken)
    doc = (broken / "result.json").read_text()
    doc = doc.replace('"name": "su2020_2dof"', '"name": "gone"').replace(
        '"source": "fixedtime-robot"', '"source": "path"')
    doc = doc.replace(str(build_run("su2020_2dof").robot.urdf_path), "/nowhere/gone.urdf")
    (broken / "result.json").write_text(doc)
    assert main(["play", str(broken), "--html", str(tmp_path / "x.html")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "URDF file not found: /nowhere/gone.urdf" in err[0]


def test_play_html_writes_the_file_and_reports_its_size(paper_result, tmp_path, capsys):
    out = tmp_path / "p.html"
    assert main(["play", str(paper_result), "--html", str(out)]) == 0
    assert out.is_file() and "MB" in capsys.readouterr().out


def test_live_playback_serves_on_localhost(paper_result, capsys):
    assert main(["play", str(paper_result), "--seconds", "0.5"]) == 0
    out = capsys.readouterr().out
    assert "http://127.0.0.1:" in out


def test_simulate_html_writes_the_playback_beside_the_result(tmp_path):
    assert main(["simulate", "su2020_2dof", "--scenario", "paper-B", "--duration", "1",
                 "--no-plot", "--html", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "playback.html").stat().st_size > 0.5e6
    assert (tmp_path / "result.npz").is_file()


def test_a_10_s_panda_playback_at_30_fps_is_at_most_20_mb(tmp_path):
    res = build_run("panda", "generic", duration=10.0).simulate()
    html = write_html(res, tmp_path / "panda.html", fps=30)
    size = html.stat().st_size
    assert 1e6 < size <= 20e6, size  # measured 10.6 MB with the coloured visual meshes
