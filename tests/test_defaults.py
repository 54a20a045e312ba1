"""One code path for every command: the same arm, law and options give the same Theorem-1 T."""

from __future__ import annotations

import json
import re

import pytest

from fixedtime_robot.cli import main


def _T_of_commands(robot: str, law: str | None, tmp_path, capsys) -> dict[str, float]:
    """T from bounds, simulate and campaign; ``law`` None: bounds and simulate take their
    default law (the campaign is given the arm's default law)."""
    T: dict[str, float] = {}
    pick = [] if law is None else ["--law", law]
    assert main(["bounds", robot, *pick, "--holdout", "0",
                 "--json", str(tmp_path / "b.json")]) == 0
    doc = json.loads((tmp_path / "b.json").read_text())["theorem1"]
    T["bounds"] = doc["T"]
    law = law or doc["law"]
    pick = [] if "--law" not in pick else ["--law", law]
    assert main(["simulate", robot, *pick, "--bounds", "auto", "--duration",
                 "0.01", "--no-plot", "--out", str(tmp_path / "sim")]) == 0
    assert json.loads((tmp_path / "sim" / "result.json").read_text())["controller"] \
        == law
    T["simulate"] = json.loads((tmp_path / "sim" / "result.json").read_text())["theorem1"]["T"]
    assert main(["campaign", robot, "--laws", law, "--initial-conditions", "1", "--error-scales",
                 "0.01", "--duration", "0.01", "--hold", "0", "--saturation", "off",
                 "--workers", "1", "--no-progress", "--out", str(tmp_path / "camp")]) == 0
    T["campaign"] = json.loads((tmp_path / "camp" / "campaign.json").read_text())["T"]
    capsys.readouterr()
    return T


def _T_of_info(robot: str, law: str, capsys) -> float:
    assert main(["info", robot]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines()
                if ln.strip().startswith(law + " "))
    return float(re.search(r"= ([\d.]+) s$", line).group(1))


def test_bounds_simulate_campaign_and_info_report_the_same_T_without_a_controller_file(
        tmp_path, capsys):
    robot, law = "panda", "fixed-tsmc-metric"
    T = _T_of_commands(robot, None, tmp_path, capsys)  # every command's default law
    T["info"] = _T_of_info(robot, law, capsys)  # printed to 4 digits
    for cmd, t in T.items():
        assert t == pytest.approx(T["bounds"], rel=1e-12 if cmd != "info" else 1e-3), (cmd, T)


def test_on_the_paper_arm_bounds_reports_the_T_of_simulate_with_estimated_bounds(
        tmp_path, capsys):
    T = _T_of_commands("su2020_2dof", "fixed-tsmc", tmp_path, capsys)
    assert T["bounds"] == pytest.approx(T["simulate"], rel=1e-12)
    # the campaign (and a plain simulate) use paper-A's given bounds: bounds says so
    assert main(["bounds", "su2020_2dof", "--holdout", "0", "--bound-samples", "256",
                 "--json", str(tmp_path / "b2.json")]) == 0
    out = capsys.readouterr().out
    paper_T = float(re.search(r"with the scenario's given bounds .*T = ([\d.]+) s", out).group(1))
    assert paper_T == pytest.approx(T["campaign"], rel=1e-3)
    assert _T_of_info("su2020_2dof", "fixed-tsmc", capsys) == pytest.approx(T["campaign"],
                                                                             rel=1e-3)


def test_result_json_records_the_gains_given_and_the_scaled_K0_apart(tmp_path):
    assert main(["simulate", "panda", "--law", "fixed-tsmc", "--duration", "0.01",
                 "--no-plot", "--out", str(tmp_path / "a")]) == 0
    doc = json.loads((tmp_path / "a" / "result.json").read_text())
    assert doc["gains_given"] == {}
    scaled = doc["gains_scaled"]["K0"]
    assert scaled["K0_per_inertia"] == 2.0 and scaled["K0"] == doc["gains"]["K0"]
    assert main(["simulate", "panda", "--law", "fixed-tsmc", "--gain", "K0=2",
                 "--duration", "0.01", "--no-plot", "--out", str(tmp_path / "b")]) in (0, 1)
    doc = json.loads((tmp_path / "b" / "result.json").read_text())
    assert doc["gains_given"] == {"K0": 2.0} and "gains_scaled" not in doc
    assert doc["gains"]["K0"] in (2.0, [2.0] * 7)  # a given K0 is used as given
