"""Words that match behaviour (issue 32, item 7): the docs, the notebooks, ``--help``, the
gallery and the messages name the default law, the statuses, the joints and the options the
code uses."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.cli.common import HELP
from fixedtime_robot.sim.scenarios import PAPER_ROBOT, default_controllers

ROOT = Path(__file__).resolve().parents[1]


def _flat(text: str) -> str:
    return " ".join(text.split())


def _help(capsys, *argv: str) -> str:
    with pytest.raises(SystemExit) as stop:
        main([*argv, "--help"])
    assert stop.value.code == 0
    return _flat(capsys.readouterr().out)


# --- the default law ---------------------------------------------------------------------------

def test_the_law_help_names_the_metric_form_the_default_on_arms(capsys):
    assert default_controllers("panda")[0] == "fixed-tsmc-metric"
    assert default_controllers(PAPER_ROBOT)[0] == "fixed-tsmc"
    assert "fixed-tsmc on the paper's arm and fixed-tsmc-metric elsewhere" in _flat(HELP["--law"])
    for command in ("design", "simulate"):
        text = _help(capsys, command)
        assert "fixed-tsmc on the paper's arm and fixed-tsmc-metric elsewhere" in text, command
        assert "fixed-tsmc-passivity elsewhere" not in text, command


def test_the_tutorial_names_the_metric_form_the_default_and_runs_it():
    text = (ROOT / "docs" / "tutorial_own_arm.md").read_text()
    section = _flat(text.split("## 2. Look at it")[1].split("## 3.")[0])
    assert "The default on every arm but the paper's is the metric form `fixed-tsmc-metric`" \
        in section
    assert "`fixed-tsmc-passivity`, the default" not in section
    # every command that names a Fixed TSMC law names the one `design` wrote
    commands = [ln for ln in text.splitlines() if ln.startswith("fixedtime-robot ")]
    assert not [c for c in commands if "fixed-tsmc-passivity" in c]


def test_no_doc_or_notebook_calls_the_passivity_form_the_default():
    stale = re.compile(r"passivity[- ]form(?:(?!metric)[^.]){0,40}\(the default"
                       r"|passivity`?, the default")
    files = [*ROOT.glob("docs/*.md"), ROOT / "README.md", *ROOT.glob("examples/*.ipynb")]
    hits = [f.name for f in files if stale.search(_flat(f.read_text()))]
    assert not hits


def test_the_own_urdf_notebook_estimates_and_prints_the_bounds_of_the_law_it_runs():
    nb = json.loads((ROOT / "examples" / "your_own_urdf.ipynb").read_text())
    code = ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]
    bounds_cell = next(c for c in code if "estimate_bounds" in c)
    assert "law = default_controllers(robot.name)[0]" in bounds_cell
    assert "laws=(law,)" in bounds_cell and "print(bounds.passivity.table())" in bounds_cell
    assert "bounds.table()" not in bounds_cell  # the paper's law's m1, m2, c, b0, b2
    run_cell = next(c for c in code if "build_run" in c)
    assert 'build_run(robot, "generic", law, bounds=bounds' in run_cell


# --- the gallery's statuses --------------------------------------------------------------------

def test_the_gallery_status_column_holds_the_statuses_the_verdict_gives():
    from fixedtime_robot.sim.verdict import DIVERGED, KINDS

    text = (ROOT / "docs" / "gallery.md").read_text()
    header = next(ln for ln in text.splitlines() if ln.startswith("| arm |"))
    columns = [c.strip() for c in header.strip("|").split("|")]
    rows = [[c.strip() for c in ln.strip("|").split("|")] for ln in text.splitlines()
            if ln.startswith("| ") and not ln.startswith("| arm |")
            and len(ln.split("|")) == len(columns) + 2]
    statuses = {r[columns.index("status")] for r in rows}
    assert rows and statuses <= set(KINDS) | set(DIVERGED), statuses
    assert "completed" not in text


def test_the_gallery_and_its_script_explain_the_status_column_in_the_same_words():
    doc = _flat((ROOT / "docs" / "gallery.md").read_text())
    script = _flat((ROOT / "scripts" / "gallery.py").read_text())
    said = ("\"status\" is the run's verdict (`fixedtime_robot/sim/verdict.py`): `settled`")
    assert said in doc and said in script
    assert "reached their end without saturation after 1 s" in doc
    assert "reached their end without saturation after 1 s" in script


# --- joints by name ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def panda():
    from fixedtime_robot.model.robots import load_robot

    return load_robot("panda")


def test_the_watchdog_names_a_joint_past_its_limit_by_number_and_urdf_name(panda):
    from fixedtime_robot.hardware.safety import SafetyLimits, Watchdog

    model = panda.model
    dog = Watchdog(SafetyLimits(error_bound=np.inf), model, 1e-3)
    q = np.clip(np.zeros(model.nv), dog.lo + 0.1, dog.hi - 0.1)
    q[3] = dog.hi[3] + 0.05
    assert dog.state(0.0, 0.0, q, np.zeros(model.nv), q) == "joint-limit"
    assert dog.detail.startswith("joint 4 (panda_joint4) at ")
    q[3] = 0.5 * (dog.lo[3] + dog.hi[3])
    v = np.zeros(model.nv)
    v[1] = 2 * dog.v_max[1]
    assert dog.state(0.0, 0.001, q, v, q) == "velocity-limit"
    assert dog.detail.startswith("joint 2 (panda_joint2) at ")


def test_the_run_loop_names_the_joint_a_robot_starts_away_from_the_reference_at(panda):
    from fixedtime_robot.exceptions import InvalidArgumentError
    from fixedtime_robot.hardware.loop import check_start
    from fixedtime_robot.hardware.safety import SafetyLimits
    from fixedtime_robot.trajectories import Constant

    q_d = np.array([0.0, 0.2, 0.0, -1.5, 0.0, 1.8, 0.8])
    q0 = q_d.copy()
    q0[5] += 0.5
    with pytest.raises(InvalidArgumentError, match=r"start at joint 6 \(panda_joint6\) \(more"):
        check_start(Constant(q_d), q0, panda.model, SafetyLimits(), 1.0)


# --- meshes, names, gains ----------------------------------------------------------------------

def test_a_missing_package_mesh_warning_names_package_dir(tmp_path):
    pytest.importorskip("trimesh")
    from fixedtime_robot.model.robots import load_robot
    from fixedtime_robot.viz.meshes import visual_geometry

    urdf = tmp_path / "one_link.urdf"
    urdf.write_text("""<?xml version="1.0"?>
<robot name="one_link">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="10" velocity="2"/></joint>
  <link name="l1">
    <inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0"
      iyz="0"/></inertial>
    <visual><geometry><mesh filename="package://my_arm_description/meshes/l1.stl"/>
      </geometry></visual>
  </link>
</robot>""")
    robot = load_robot(urdf)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        visual_geometry(robot, robot.model)
    (w,) = [str(w.message) for w in caught if "l1.stl" in str(w.message)]
    assert w.startswith("one_link: visual mesh package://my_arm_description/meshes/l1.stl of "
                        "link l1 not found; drawn as a sphere (give --package-dir DIR, a "
                        "directory holding my_arm_description/")
    assert "\n" not in w


def test_ur3_is_refused_with_did_you_mean_ur3_robot(capsys):
    from fixedtime_robot.exceptions import URDFParseError
    from fixedtime_robot.model.catalogue import example_robot_names
    from fixedtime_robot.model.robots import load_robot

    if not {"ur3", "ur3_robot"} <= set(example_robot_names()):
        pytest.skip("example-robot-data's ur3 is not installed")
    with pytest.raises(URDFParseError, match=r"not a valid URDF: .*; did you mean ur3_robot\? "):
        load_robot("ur3")
    assert main(["info", "ur3"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "did you mean ur3_robot?" in err
    assert load_robot("ur3_robot").n == 6  # and that one loads


def test_a_urdf_path_that_fails_is_not_told_of_other_names(tmp_path):
    from fixedtime_robot.exceptions import URDFParseError
    from fixedtime_robot.model.robots import load_robot

    bad = tmp_path / "ur3.urdf"
    bad.write_text('<?xml version="1.0"?>\n<robot><link name="a"/></robot>')
    with pytest.raises(URDFParseError) as err:
        load_robot(bad)
    assert "did you mean" not in str(err.value)


def test_the_laws_command_lists_each_gain_with_its_default_and_range(capsys):
    from fixedtime_robot.controllers.registry import CONTROLLERS

    assert main(["laws", "fixed-tsmc-metric"]) == 0
    out = capsys.readouterr().out
    assert "fixed-tsmc-metric (the default on every arm but the paper's su2020_2dof)" in out
    assert re.search(r"^  kappa0=10 +reaching-rate gain kappa_0 > 0", out, re.M)
    assert re.search(r"^  delta=0.005 +linear-zone width 0 < delta <= 1", out, re.M)
    assert "generic: phi=auto" in _flat(out)  # what the scenario replaces
    assert ":data:" not in out
    assert main(["laws"]) == 0
    out = capsys.readouterr().out
    assert all(re.search(rf"^{re.escape(name)}[ :]", out, re.M) for name in CONTROLLERS)


def test_an_unknown_law_is_refused_by_laws_in_one_line(capsys):
    assert main(["laws", "fixed-tsmc-nope"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("fixedtime-robot: error: unknown law 'fixed-tsmc-nope'; one "
                                   "of ") and captured.err.count("\n") == 1


def test_the_gain_help_is_one_short_line_pointing_at_the_laws_command(capsys):
    for command in ("compare", "campaign", "simulate"):
        text = _help(capsys, command)
        gain = re.search(r" --gain NAME=VALUE (override .*?) --phi PHI ", text).group(1)
        assert gain.endswith("`fixedtime-robot laws LAW` lists each law's gains and defaults")
        assert len(gain) < 250 and "[fixed-tsmc]" not in gain, command


def test_an_unknown_gain_points_at_the_laws_command():
    from fixedtime_robot.controllers.registry import make_controller
    from fixedtime_robot.exceptions import InvalidGainError
    from fixedtime_robot.model.dynamics import Dynamics
    from fixedtime_robot.model.robots import load_robot

    nominal = Dynamics(load_robot("su2020_2dof").model)
    with pytest.raises(InvalidGainError, match="`fixedtime-robot laws tsmc` lists their "
                                               "defaults, units and ranges"):
        make_controller("tsmc", nominal, K9=1.0)
