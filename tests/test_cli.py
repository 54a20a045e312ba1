"""The command line: what it writes, what it prints, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.sim.results import SimulationResult


def run_main(argv):
    """main's exit code, whether it returns it or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def test_simulate_runs_paper_a_by_default_and_writes_the_result(tmp_path, capsys):
    out = tmp_path / "runA"
    assert main(["simulate", "su2020_2dof", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "paper-A" in text and "Theorem 1" in text
    for name in ("result.npz", "result.json", "result.png"):
        assert (out / name).is_file()
    res = SimulationResult.load(out)
    assert res.meta["scenario"] == "paper-A" and res.ok
    doc = json.loads((out / "result.json").read_text())
    assert doc["controller"] == "fixed-tsmc"
    assert doc["metrics"]["settling"]["0.01"] <= 1.5
    assert set(doc["versions"]) >= {"pin", "numpy", "fixedtime-robot"}


def test_simulate_accepts_gain_and_timing_overrides(tmp_path):
    out = tmp_path / "r"
    code = main(["simulate", "su2020_2dof", "--scenario", "paper-B", "--gain", "K0=5,4",
                 "--dt", "0.002", "--duration", "1", "--mass-scale", "0.9", "--out", str(out),
                 "--no-plot"])
    assert code == 0
    res = SimulationResult.load(out)
    assert res.meta["gains"]["K0"] == [5.0, 4.0]
    assert res.meta["dt"] == 0.002 and res.t[-1] == pytest.approx(1.0)
    assert res.meta["nominal"] == {"mass_scale": 0.9}
    assert not (out / "result.png").exists()


@pytest.mark.parametrize(("argv", "message"), [
    (["simulate", "nobot"], "unknown robot 'nobot'"),
    (["simulate", "/no/such.urdf"], "URDF file not found"),
    (["simulate", "su2020_2dof", "--gain", "alpha=2"], r"alpha must be in \(0, 1\), got 2.0"),
    (["simulate", "su2020_2dof", "--law", "pid"], "unknown controller 'pid'"),
    (["simulate", "su2020_2dof", "--scenario", "paper-Z"], "unknown scenario 'paper-Z'"),
    (["simulate", "su2020_2dof", "--gain", "c=1.2"], r"c must be in \[0, 1\)"),
    (["simulate", "su2020_2dof", "--gain", "K0"], "--gain expects NAME=VALUE"),
    (["simulate", "su2020_2dof", "--dt", "-1"],
     r"--dt: expected a finite number >= 1e-06 and <= 1 \[s\], got '-1'"),
    (["simulate", "panda", "--scenario", "paper-A"], "is written for su2020_2dof"),
    (["bounds", "su2020_2dof", "--mass-uncertainty", "1.5"], r"must be in \[0, 1\)"),
    (["info", "nobot"], "unknown robot"),
])
def test_bad_input_prints_one_line_and_exits_with_code_2(argv, message, capsys):
    assert run_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("fixedtime-robot: error: ")
    assert __import__("re").search(message, err), err


def test_the_console_script_gives_no_traceback_on_a_malformed_urdf(tmp_path):
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link></robot>")
    proc = subprocess.run([sys.executable, "-m", "fixedtime_robot.cli", "simulate", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert "malformed XML" in proc.stderr


@pytest.mark.parametrize("module", ["fixedtime_robot", "fixedtime_robot.cli"])
def test_python_dash_m_runs_the_same_command_as_the_console_script(module):
    proc = subprocess.run([sys.executable, "-m", module, "info", "nobot"], capture_output=True,
                          text=True)
    assert proc.returncode == 2
    assert proc.stderr.startswith("fixedtime-robot: error: unknown robot 'nobot'")


def test_robots_lists_every_bundled_arm_with_dof_and_limits(capsys):
    assert main(["robots"]) == 0
    out = capsys.readouterr().out
    for name, dof in [("su2020_2dof", 2), ("panda", 7), ("ur5", 6), ("xarm7", 7)]:
        line = next(ln for ln in out.splitlines() if ln.startswith(name + " "))
        assert f" {dof} " in line
    assert "[100, 50]" in out


def test_bounds_prints_the_table_and_theorem_1_and_writes_json(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["bounds", "su2020_2dof", "--bound-samples", "1024", "--holdout", "2000",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "m1" in text and "Theorem 1" in text and "Te = 3.689" in text
    doc = json.loads(out.read_text())
    assert doc["m1"] == pytest.approx(0.088943, rel=1e-3)
    assert doc["theorem1"]["Te"] == pytest.approx(3.689, abs=1e-3)


def test_simulate_uses_a_bounds_json(tmp_path):
    bjson = tmp_path / "b.json"
    assert main(["bounds", "su2020_2dof", "--bound-samples", "512", "--holdout", "0",
                 "--json", str(bjson)]) == 0
    out = tmp_path / "r"
    assert main(["simulate", "su2020_2dof", "--bounds", str(bjson), "--duration", "2",
                 "--out", str(out), "--no-plot"]) == 0
    res = SimulationResult.load(out)
    assert res.meta["gains"]["m1"] == pytest.approx(json.loads(bjson.read_text())["m1"])
    assert np.max(res.error_norm[res.t > 1.5]) < 1e-2


def test_info_reports_rotor_inertia_source_and_both_cs(capsys):
    assert main(["info", "su2020_2dof", "--bound-samples", "512"]) == 0
    out = capsys.readouterr().out
    assert "rotor inertia (armature) source: urdf" in out
    assert "c (scalar M0):   0.3778" in out
    assert "c (diagonal D)" in out


def test_a_usage_error_is_one_line_with_exit_code_2(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "su2020_2dof", "--dt", "fast"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ("argument --dt: expected a finite number >= 1e-06 and <= 1 [s], "
                              "got 'fast'") in err[0]
