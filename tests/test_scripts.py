"""The scripts are runnable stories: they run headless and print what they claim."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def test_demo_script_shows_the_boundary_layer_removes_chattering():
    out = subprocess.run([sys.executable, str(SCRIPTS / "demo.py")], capture_output=True,
                         text=True, check=True, timeout=120).stdout
    ratio = float(re.search(r"lowers the chattering index (\d+)x", out).group(1))
    assert ratio >= 100
    assert out.count("||e|| <= 1e-2 from") == 2


def test_every_script_has_a_docstring_and_a_main_guard():
    for path in SCRIPTS.glob("*.py"):
        text = path.read_text()
        assert text.startswith('"""'), path
        assert 'if __name__ == "__main__":' in text, path
