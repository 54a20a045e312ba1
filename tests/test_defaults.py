"""One code path for every command: the same arm, law and options give the same Theorem-1 T."""

from __future__ import annotations

import json
import re

import pytest

from fixedtime_robot.cli import main


def _T_of_commands(robot: str, law: str, tmp_path, capsys) -> dict[str, float]:
    T: dict[str, float] = {}
    assert main(["bounds", robot, "--law", law, "--holdout", "0",
                 "--json", str(tmp_path / "b.json")]) == 0
    T["bounds"] = json.loads((tmp_path / "b.json").read_text())["theorem1"]["T"]
    assert main(["simulate", robot, "--controller", law, "--bounds", "auto", "--duration",
                 "0.01", "--no-plot", "--out", str(tmp_path / "sim")]) == 0
    T["simulate"] = json.loads((tmp_path / "sim" / "result.json").read_text())["theorem1"]["T"]
    assert main(["campaign", robot, "--controllers", law, "--samples", "1", "--error-scales",
                 "0.01", "--duration", "0.01", "--hold", "0", "--saturation", "off",
                 "--workers", "1", "--no-progress", "--out", str(tmp_path / "camp")]) == 0
    T["campaign"] = json.loads((tmp_path / "camp" / "campaign.json").read_text())["T"]
    capsys.readouterr()
    return T


@pytest.mark.parametrize("robot, law", [("panda", "fixed-tsmc-passivity"),
                                        ("panda", "fixed-tsmc")])
def test_bounds_simulate_campaign_and_info_report_the_same_T_without_a_controller_file(
        robot, law, tmp_path, capsys):
    T = _T_of_commands(robot, law, tmp_path, capsys)
    assert main(["info", robot]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines()
                if ln.strip().startswith(law + " "))
    T["info"] = float(re.search(r"= ([\d.]+) s$", line).group(1))
    for cmd, t in T.items():
        assert t == pytest.approx(T["bounds"], rel=1e-12 if cmd != "info" else 1e-3), (cmd, T)
