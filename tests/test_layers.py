"""The house: wings import only wings below them (import-linter), modules stay small, the package
root stays a face, and the command line has one module per command."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "fixedtime_robot"
LINT = [sys.executable, "-c", "import sys; from importlinter.cli import lint_imports_command; "
        "sys.exit(lint_imports_command())"]


def _lint(cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {"PYTHONPATH": str(cwd), "PATH": "/usr/bin:/bin"}
    return subprocess.run([*LINT, "--no-cache"], cwd=cwd, capture_output=True, text=True,
                          env=env, timeout=300)


def test_every_import_contract_in_pyproject_is_kept():
    out = _lint(ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "0 broken" in out.stdout and "KEPT" in out.stdout


@pytest.mark.parametrize("module, upward", [
    ("model/robots.py", "from ..cli import main"),        # a low wing reaching the command line
    ("controllers/tsmc.py", "from .registry import CONTROLLERS"),  # a law reaching the registry
    ("viz/plotting.py", "from ..sim.results import SimulationResult"),  # a view knowing a record
])
def test_an_import_that_runs_back_up_breaks_the_contract(tmp_path, module, upward):
    shutil.copytree(PKG, tmp_path / "fixedtime_robot",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    target = tmp_path / "fixedtime_robot" / module
    target.write_text(target.read_text() + f"\n{upward}  # noqa\n")
    out = _lint(tmp_path)
    assert out.returncode == 1 and "BROKEN" in out.stdout, out.stdout + out.stderr


def _modules() -> list[Path]:
    return sorted(p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts)


def test_no_module_of_the_package_is_over_500_lines():
    long = {str(p.relative_to(ROOT)): n for p in _modules()
            if (n := len(p.read_text().splitlines())) > 500}
    assert not long, long


def test_the_package_root_holds_at_most_8_modules_besides_its_face():
    root = [p.name for p in PKG.glob("*.py") if p.name != "__init__.py"]
    assert len(root) <= 8, root


def test_the_command_line_has_one_module_per_command():
    from fixedtime_robot.cli.main import COMMANDS, build_parser

    commands = set(build_parser()._subparsers._group_actions[0].choices)
    modules = {p.stem for p in (PKG / "cli").glob("*.py")} - {"__init__", "__main__", "main",
                                                               "common"}
    assert modules == commands == {m.__name__.rsplit(".", 1)[1] for m in COMMANDS}
