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


def test_the_reproduction_digests_find_no_difference_with_themselves_and_name_a_changed_array(
        tmp_path):
    sys.path.insert(0, str(SCRIPTS))
    try:
        import reproduction_digests as rd
    finally:
        sys.path.remove(str(SCRIPTS))
    mine = rd.digests({"A": ("paper-A", ("fixed-tsmc", "tsmc"))})
    # every array of both laws' results: time, states, references, torques, surfaces
    assert {k.split("/")[1] for k in mine} == {"fixed-tsmc", "tsmc"}
    assert {"A/fixed-tsmc/t", "A/fixed-tsmc/q", "A/tsmc/tau"} <= set(mine)
    assert all(len(v.split()[-1]) == 64 for v in mine.values())
    path = tmp_path / "digests.txt"
    path.write_text("".join(f"{k} {v}\n" for k, v in mine.items()))
    assert rd.differences(mine, rd.read(path)) == []
    tau = mine["A/tsmc/tau"]
    edited = dict(mine, **{"A/tsmc/tau": tau[:-1] + ("1" if tau.endswith("0") else "0")})
    edited.pop("A/fixed-tsmc/t")
    assert rd.differences(mine, edited) == ["A/fixed-tsmc/t", "A/tsmc/tau"]
