"""The API reference builds from the docstrings with zero warnings (a broken docstring fails),
and the derivations in docs/ are part of it."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("sphinx")
pytest.importorskip("myst_parser")

DOCS = Path(__file__).resolve().parents[1] / "docs"


def sphinx(src: Path, out: Path, env: dict[str, str] | None = None
           ) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-E", "-q",
                           "-b", "html", str(src), str(out)], capture_output=True, text=True,
                          timeout=300, env={**os.environ, **(env or {})})


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    src = tmp_path_factory.mktemp("docs") / "src"
    shutil.copytree(DOCS, src, ignore=shutil.ignore_patterns("_build", "generated"))
    out = src.parent / "html"
    return sphinx(src, out), out


@pytest.mark.slow
def test_the_api_docs_build_with_zero_warnings(built):
    proc, _ = built
    assert proc.returncode == 0 and proc.stderr.strip() == "", proc.stderr[-3000:]


def test_every_public_module_has_a_page_with_its_docstrings(built):
    _, out = built
    pages = out / "api" / "generated"
    for mod in ("model.robots", "sim.scenarios", "sim.spec", "trajectories",
                "model.disturbances", "bounds.container", "bounds.estimate", "viz.plotting",
                "controllers.fixed_tsmc_passivity", "viz.notebook", "controllers.fixed_tsmc",
                "viz.playback", "cli.simulate"):
        page = (pages / f"fixedtime_robot.{mod}.html").read_text()
        assert "Parameters" in page or "Variables" in page, mod  # napoleon rendered Args:
    text = (pages / "fixedtime_robot.sim.build.html").read_text()
    assert "build_run" in text and "reference" in text and "Raises" in text


def test_the_derivations_are_linked_from_the_index(built):
    _, out = built
    index = (out / "index.html").read_text()
    for page in ("bounds", "diagonal_preconditioner", "boundary_layer", "fixed_time",
                 "paper_reproduction", "adding_a_controller"):
        assert f'href="{page}.html"' in index and (out / f"{page}.html").is_file(), page


def test_a_broken_docstring_fails_the_build(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(DOCS / "conf.py", src / "conf.py")
    (tmp_path / "broken_mod.py").write_text(
        'def f(x):\n    """One line.\n\n    Args:\n        x: a value\n'
        '          *unclosed emphasis\n    """\n')
    (src / "index.rst").write_text("Broken\n======\n\n.. autofunction:: broken_mod.f\n")
    proc = sphinx(src, tmp_path / "html", env={"PYTHONPATH": str(tmp_path)})
    assert proc.returncode != 0 and "broken_mod" in proc.stderr
    assert "Inline emphasis start-string without end-string" in proc.stderr, proc.stderr
