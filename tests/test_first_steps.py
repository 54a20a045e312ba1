"""The small things a newcomer meets first: a short repr, the status said once, and `robots --all`
listing every arm that loads by name from example-robot-data."""

from __future__ import annotations

import re

from fixedtime_robot import build_run
from fixedtime_robot.cli import main
from fixedtime_robot.cli.simulate import summary
from fixedtime_robot.model.catalogue import example_robot_names
from fixedtime_robot.model.robots import load_robot


def test_a_result_prints_in_one_short_line_without_its_arrays():
    res = build_run("su2020_2dof", "paper-A", duration=0.5).simulate()
    text = repr(res)
    assert "\n" not in text and len(text) < 200 and "array" not in text
    assert re.fullmatch(r"<SimulationResult su2020_2dof / fixed-tsmc / paper-A: not-settled, 501 "
                        r"samples to t = 0\.5 s, n = 2; final \|\|e\|\| = [\d.e+-]+ rad>",
                        text), text


def test_the_summary_says_how_the_run_ended_once_and_leaves_the_verdict_to_its_own_line():
    res = build_run("su2020_2dof", "paper-A", duration=0.2).simulate()
    text = summary(res)
    assert text.splitlines()[0] == "not-settled: ran 201 samples to t = 0.2 s"
    assert "not settled:" not in text  # the verdict's line is the command's last line
    assert res.message.startswith("ran 201 samples to t = 0.2 s; not settled: final ||e|| = ")


def test_robots_all_lists_every_example_robot_data_arm_with_its_dof_and_checks(capsys):
    assert main(["robots"]) == 0
    assert "robots --all" in capsys.readouterr().out  # the short list says there is more
    assert main(["robots", "--all", "--no-progress"]) == 0
    out = capsys.readouterr().out
    names = example_robot_names()
    assert len(names) > 50 and "kinova" in names
    rows = {ln.split()[0]: ln.split()[1:3] for ln in out.split("example-robot-data:", 1)[1]
            .splitlines()[2:] if ln.strip() and not ln[0].isdigit()}
    assert set(rows) == set(names)
    assert rows["kinova"] == ["6", "pass"] and rows["iris_simple"][:2] == ["-", "fail:"]
    passed = [n for n, (_, verdict) in rows.items() if verdict.startswith("pass")]
    assert re.search(rf"^{len(passed)} of {len(names)} pass the URDF checks", out, re.M)
    assert load_robot("alexander_v1.lowerBodyOnly").n == int(rows["alexander_v1.lowerBodyOnly"][0])
