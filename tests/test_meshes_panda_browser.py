"""Panda's visual meshes in Chromium: its own file, so that a parallel run puts it on another
worker than test_meshes' other browser test (each waits minutes on headless Chromium)."""

from __future__ import annotations

import numpy as np
import pytest
from chromium import screenshot  # tests/ is on sys.path
from test_meshes import BOUNDS, robot_pixels

from fixedtime_robot.sim.build import build_run
from fixedtime_robot.viz.playback import write_html


@pytest.mark.slow
@pytest.mark.browser
def test_panda_with_its_visual_meshes_shows_its_materials_in_chromium(tmp_path):
    """Panda's materials are white, light grey and dark grey (plus tiny LEDs): the dark parts
    must show on the robot, which the one-colour collision meshes do not have."""
    res = build_run("panda", "generic", duration=1.0, bounds=BOUNDS).simulate()
    counts = {}
    for meshes in ("visual", "collision"):
        html = write_html(res, tmp_path / f"{meshes}.html", meshes=meshes, ghost=False)
        px = robot_pixels(screenshot(html, tmp_path / f"{meshes}.png", 1500))
        light, sat = px.max(1), (px.max(1) - px.min(1)) / np.maximum(px.max(1), 1e-9)
        counts[meshes] = (int(((light > 0.8) & (sat < 0.15)).sum()),
                          int(((light < 0.35) & (sat < 0.25)).sum()))
    (white, dark), (_, dark_collision) = counts["visual"], counts["collision"]
    assert white > 1000 and dark > 300, counts
    assert dark_collision < 50, counts  # the check tells the two apart
