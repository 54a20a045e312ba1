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


#: the README's two test commands: the quick part (<= 10 min on 2 cores), the at-scale checks
TEST_COMMANDS = ('.venv/bin/python -m pytest -q -n auto -m "not slow"',
                 ".venv/bin/python -m pytest -q -n 4 -m slow")


def test_the_readme_setup_and_test_commands_are_the_ones_ci_runs():
    text = README.read_text()
    ci = (README.parent / ".ci" / "run").read_text()
    assert '.venv/bin/pip install -e ".[test]"' in text
    assert re.search(r'pip install -q -e "\.\[test[,\]]', ci)  # the test extra (and others)
    ci_tests = [ln.strip() for ln in ci.splitlines() if "-m pytest" in ln]
    assert ci_tests == list(TEST_COMMANDS)  # both parts, the quick one first
    readme_tests = [ln.strip() for ln in text.splitlines() if "-m pytest" in ln]
    assert readme_tests == list(TEST_COMMANDS)


def test_the_slow_marker_is_declared_and_the_at_scale_checks_carry_it():
    import tomllib

    markers = tomllib.loads((README.parent / "pyproject.toml").read_text())["tool"]["pytest"][
        "ini_options"]["markers"]
    assert any(m.startswith("slow:") for m in markers)
    tests = README.parent / "tests"
    for path, name in (("test_batch.py", "ten_thousand_initial_conditions"),
                       ("test_design_campaign.py", "the_design_campaign_script"),
                       ("test_meshes_panda_browser.py",
                        "panda_with_its_visual_meshes_shows_its_materials")):
        text = (tests / path).read_text()
        (start,) = [m.start() for m in re.finditer(rf"^def test_\w*{name}", text, re.M)]
        head = text[:start].rstrip().splitlines()
        # slow by its own mark, or by the stale-figure check's (docs_tables.checks_table)
        assert any("@pytest.mark.slow" in ln or "@checks_table(" in ln for ln in head[-2:]), \
            (path, name)


def test_every_file_the_readme_links_exists():
    links = re.findall(r"\]\(((?:docs|urdf)/[^)#]+)\)", README.read_text())
    assert "docs/figures/playback_su2020_2dof.png" in links
    assert "docs/figures/playback_panda.png" in links
    missing = [p for p in links if not (README.parent / p).is_file()]
    assert not missing, missing
