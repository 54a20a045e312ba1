"""The README's claims: its Python example runs and prints what it says."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_python_example_prints_its_metric(tmp_path, monkeypatch):
    block = re.search(r"```python\n(.*?)```", README.read_text(), re.S).group(1)
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(block, "README.md", "exec"), {})
    match = re.fullmatch(r"time to \|\|e\|\| <= 1e-2: (\d\.\d{3}) s\n", out.getvalue())
    assert match and float(match.group(1)) < 1.5
    assert (tmp_path / "results" / "paper-A" / "result.json").is_file()


def test_the_readme_two_setup_commands_are_the_ones_ci_runs():
    text = README.read_text()
    ci = (README.parent / ".ci" / "run").read_text()
    assert '.venv/bin/pip install -e ".[test]"' in text and 'pip install -q -e ".[test]"' in ci
    assert ".venv/bin/python -m pytest -q" in text and ".venv/bin/python -m pytest -q" in ci


def test_every_file_the_readme_links_exists():
    links = re.findall(r"\]\(((?:docs|urdf)/[^)#]+)\)", README.read_text())
    assert "docs/figures/playback_su2020_2dof.png" in links
    assert "docs/figures/playback_panda.png" in links
    missing = [p for p in links if not (README.parent / p).is_file()]
    assert not missing, missing
