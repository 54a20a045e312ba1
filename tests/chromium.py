"""One headless Chromium screenshot for the browser tests (test_playback, test_meshes)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

BROWSERS = ("chromium", "chromium-browser", "google-chrome")
ATTEMPTS = 3
TIMEOUT = 120  # [s] per attempt: a 15 MB mesh page takes 10-40 s in software WebGL on 2 busy cores


def browser() -> str:
    """The Chromium on PATH; under CI=true its absence fails the test rather than skipping it."""
    for name in BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    if os.environ.get("CI") == "true":
        pytest.fail("no headless Chromium under CI=true: .ci/run must install Debian's chromium")
    pytest.skip("no Chromium found (apt-get install chromium); the browser test needs one")


def screenshot(html: Path, png: Path, budget_ms: int) -> np.ndarray:
    """An 800x600 RGB shot (0-255 ints) of ``html`` after ``budget_ms`` of virtual time.

    Output is discarded rather than piped (a lingering child must not hold a pipe); a stalled
    browser is killed with its process group and retried. ``--disable-dev-shm-usage`` keeps a
    container's small /dev/shm from stalling the renderer on a large page. Every compositor stage
    runs before a draw, so under load the shot is still the frame at the end of the budget.
    """
    import matplotlib.image as mpimg

    for _ in range(ATTEMPTS):
        png.unlink(missing_ok=True)
        cmd = [browser(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
               "--disable-dev-shm-usage", "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync",
               "--run-all-compositor-stages-before-draw",  # the shot is of the budget's frame
               f"--user-data-dir={tempfile.mkdtemp()}", "--window-size=800,600",
               f"--virtual-time-budget={budget_ms}", f"--screenshot={png}", html.as_uri()]
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                start_new_session=True)
        try:
            if proc.wait(timeout=TIMEOUT) == 0 and png.is_file():
                return (mpimg.imread(png)[..., :3] * 255).astype(int)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the browser we started, and its children
            proc.wait()
    pytest.fail(f"headless Chromium gave no screenshot of {html.name} in {ATTEMPTS} tries "
                f"of {TIMEOUT} s")
