"""The example notebooks run clean, top to bottom, in a fresh kernel: they cannot rot."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def kernel(tmp_path_factory):
    """A kernel spec for this very interpreter, whatever kernels the machine has."""
    root = tmp_path_factory.mktemp("jupyter")
    spec = root / "kernels" / "fixedtime-test"
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "fixedtime-robot tests", "language": "python"}))
    mp = pytest.MonkeyPatch()
    mp.setenv("JUPYTER_PATH", str(root))
    mp.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")  # as in Jupyter
    yield "fixedtime-test"
    mp.undo()


def execute(name: str, kernel: str, cwd: Path) -> list:
    nb = nbformat.read(EXAMPLES / name, as_version=4)
    assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), \
        f"{name} is committed with outputs; clear them"
    nbclient.NotebookClient(nb, timeout=180, kernel_name=kernel,
                            resources={"metadata": {"path": str(cwd)}}).execute()
    return [c for c in nb.cells if c.cell_type == "code"]


def texts(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")


def data(cell, mime: str) -> list:
    return [o["data"][mime] for o in cell.outputs if mime in o.get("data", {})]


def test_the_paper_notebook_runs_a_against_tsmc_with_figures_and_playback(kernel, tmp_path):
    cells = execute("paper_run_a.ipynb", kernel, tmp_path)
    assert "joints ['joint1', 'joint2']" in texts(cells[0])
    table = data(cells[1], "text/markdown")[0]
    assert "| fixed-tsmc |" in table and "| tsmc |" in table
    assert data(cells[2], "image/png") and data(cells[3], "image/png")  # error, torque figures
    assert "t(1e-2): Fixed TSMC" in texts(cells[4])
    page = data(cells[5], "text/html")[0]
    assert page.startswith("<iframe srcdoc=") and len(page) > 0.5e6
    assert "visiting the following URL" not in texts(cells[5])  # no server to visit


def test_the_own_urdf_notebook_goes_from_bounds_to_playback(kernel, tmp_path):
    cells = execute("your_own_urdf.ipynb", kernel, tmp_path)
    assert "three_link 3 DOF: ['yaw', 'shoulder', 'elbow']" in texts(cells[0])
    # the bounds of the law it runs (the metric form, the default on arms), not the paper's
    assert texts(cells[1]).startswith("the bounds fixed-tsmc-metric uses:\n")
    assert "beta_M" in texts(cells[1]) and "mu1" in texts(cells[1])
    assert "m1" not in texts(cells[1]) and "b0" not in texts(cells[1])
    assert "4 waypoints over [0, 3] s" in texts(cells[2])
    assert texts(cells[3]).startswith("law: fixed-tsmc-metric\nsettled final ||e||")
    assert "\nsettled at 0.1 s into ||e|| <= 0.005 rad (the law's delta), before" in texts(cells[3])
    assert data(cells[4], "image/png")
    page = data(cells[5], "text/html")[0]
    assert page.startswith("<iframe srcdoc=") and len(page) > 0.5e6
