"""One set of conditions per comparison, and the defaults a reviewer would choose (issue 31,
items 3 and 4): every law of a ``compare`` or ``campaign`` runs under the same realism (a
controller file's profile applies to all of them), the header states the conditions once;
``compare`` includes computed torque with integral action on the arms; a campaign's default
error scales and initial conditions stay inside the joint limits; an unsettled cell is marked
in the settling plot."""

from __future__ import annotations

import json
import re

import numpy as np
import pinocchio as pin
import pytest

from fixedtime_robot.analysis.campaign import (
    campaign_initial_conditions,
    default_error_scales,
    run_campaign,
)
from fixedtime_robot.analysis.campaign_records import CampaignResult, Cell
from fixedtime_robot.analysis.comparison import _rows_and_columns, conditions_header
from fixedtime_robot.cli import main
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.envelope import bounded_limits
from fixedtime_robot.sim.realism import PROFILES
from fixedtime_robot.sim.scenarios import default_controllers

LAB = PROFILES["lab"].describe()


@pytest.fixture(scope="module")
def lab_file(tmp_path_factory):
    """A controller file designed for the lab profile (about 30 s)."""
    path = tmp_path_factory.mktemp("lab") / "lab.json"
    assert main(["design", "su2020_2dof", "--T", "5", "--realism", "lab", "--bound-samples",
                 "64", "--out", str(path)]) == 0
    assert json.loads(path.read_text())["design"]["realism"]["name"] == "lab"
    return path


def _header_realism(md: str) -> str:
    return re.search(r"^- realism: (.*)$", md, re.M).group(1)


def test_compare_with_a_lab_controller_file_runs_every_law_under_lab_as_its_header_says(
        lab_file, tmp_path, capsys):
    laws = ("fixed-tsmc", "tsmc", "computed-torque")
    code = main(["compare", "su2020_2dof", "--controller-file", str(lab_file), "--laws",
                 ",".join(laws), "--duration", "0.2", "--out", str(tmp_path)])
    assert code in (0, 1)  # ran (0.2 s is too short to settle)
    md = (tmp_path / "metrics.md").read_text()
    assert _header_realism(md) == LAB
    assert "Every law ran under these conditions." in md
    assert "| conditions |" not in md  # no law differs, so no column says so
    for law in laws:
        meta = json.loads((tmp_path / law / "result.json").read_text())
        assert meta["realism"]["name"] == "lab", law
        assert meta["realism"]["encoder_counts"] == PROFILES["lab"].encoder_counts
        from fixedtime_robot.sim.realism import Realism

        assert Realism.from_dict(meta["realism"]).describe() == _header_realism(md), law


def test_compare_with_a_lab_controller_file_and_realism_ideal_runs_every_law_ideal(lab_file):
    from fixedtime_robot.analysis.comparison import compare

    cmp_ = compare("su2020_2dof", ["fixed-tsmc", "tsmc"], controller_file=lab_file,
                   realism="ideal", duration=0.1)
    assert all("realism" not in r.meta for r in cmp_.results.values())
    assert "- realism: ideal" in cmp_.conditions()


def test_a_campaign_with_a_lab_controller_file_runs_every_law_under_lab(lab_file, tmp_path):
    res = run_campaign("su2020_2dof", controllers=["fixed-tsmc", "tsmc"], error_scales=[0.5],
                       samples=2, saturation=(True,), duration=0.3, workers=1,
                       controller_file=lab_file, out=tmp_path)
    recorded = res.realism_by_law["on"]
    assert set(recorded) == {"fixed-tsmc", "tsmc"}
    assert set(recorded.values()) == {LAB} and res.realism == LAB
    md = (tmp_path / "campaign.md").read_text()
    assert _header_realism(md) == LAB and "Every law ran under these conditions." in md
    assert json.loads((tmp_path / "campaign.json").read_text())["realism_by_law"] == \
        res.realism_by_law


def test_a_law_that_ran_under_other_conditions_gets_a_conditions_column_and_the_header_says_so():
    ideal = build_run("su2020_2dof", "paper-A", "tsmc", duration=0.05).simulate()
    lab = build_run("su2020_2dof", "paper-A", "fixed-tsmc", duration=0.05,
                    realism="lab").simulate()
    results = {"fixed-tsmc": lab, "tsmc": ideal, "computed-torque": build_run(
        "su2020_2dof", "paper-A", "computed-torque", duration=0.05, realism="lab").simulate()}
    rows, columns = _rows_and_columns(results)
    assert columns[-1] == "conditions"
    by_law = {r["controller"]: r["conditions"] for r in rows}
    assert by_law == {"fixed-tsmc": "as stated", "tsmc": "realism: ideal",
                      "computed-torque": "as stated"}
    header = conditions_header(results)
    assert _header_realism(header) == LAB
    assert "Not every law ran under these conditions**: tsmc" in header


def test_compare_on_an_arm_includes_computed_torque_integral_the_paper_arm_keeps_its_set():
    assert "computed-torque-integral" in default_controllers("panda")
    assert default_controllers("panda")[0] == "fixed-tsmc-metric"
    # the paper's arm: its comparison's laws as they were (reproduce has its own lists)
    assert default_controllers("su2020_2dof") == ("fixed-tsmc", "fixed-tsmc-passivity",
                                                  "tsmc", "ftsmc")
    assert default_controllers("panda", campaign=True) == ("fixed-tsmc-metric", "tsmc",
                                                           "ftsmc")


@pytest.mark.parametrize("robot", ["su2020_2dof", "panda", "ur5", "xarm7", "z1", "so100"])
def test_the_default_error_scales_stay_inside_the_smallest_joint_range(robot):
    model = load_robot(robot).model
    lo, hi = bounded_limits(model)
    scales = default_error_scales(model)
    assert max(scales) <= 0.5 * np.min(hi - lo) <= np.min(hi - lo)
    assert list(scales) == sorted(scales) and scales[:3] == (0.01, 0.1, 1.0)


def test_the_default_error_scales_of_panda_are_the_decades_and_half_its_smallest_range():
    assert default_error_scales(load_robot("panda").model) == (0.01, 0.1, 1.0, 1.5)


def test_every_campaign_initial_condition_lies_within_the_joint_limits():
    robot = load_robot("panda")
    lo, hi = bounded_limits(robot.model)
    q_d0 = 0.5 * (lo + hi)
    q0, how = campaign_initial_conditions(q_d0, 100.0, 50, 3, robot.model)
    assert q0.shape == (50, 7) and np.all(q0 >= lo) and np.all(q0 <= hi)
    assert how["clipped"] == 50 and how["e0_max"] <= np.linalg.norm(hi - lo)
    q0, _ = campaign_initial_conditions(q_d0, 100.0, 50, 3, robot.model, margin=0.01)
    assert np.all(q0 >= lo + 0.01 - 1e-12) and np.all(q0 <= hi - 0.01 + 1e-12)
    # unclipped on request (Theorem 1's setting), and a small draw is left as it is
    far, how = campaign_initial_conditions(q_d0, 100.0, 50, 3, robot.model, inside_limits=False)
    assert how["clipped"] == 0
    np.testing.assert_allclose(np.linalg.norm(far - q_d0, axis=1), 100.0)
    near, how = campaign_initial_conditions(q_d0, 0.1, 50, 3, robot.model)
    assert how["clipped"] == 0
    np.testing.assert_allclose(np.linalg.norm(near - q_d0, axis=1), 0.1)


def test_a_campaign_past_the_joint_range_clips_its_initial_conditions_and_says_so(tmp_path):
    res = run_campaign("su2020_2dof", controllers=["fixed-tsmc"], error_scales=[10.0],
                       samples=4, saturation=(False,), duration=0.2, workers=1, out=tmp_path)
    lo, hi = bounded_limits(load_robot("su2020_2dof").model)
    q0 = res.cells[0].q0
    assert np.all(q0 >= lo) and np.all(q0 <= hi)
    assert "clipped to the joint limits: at 10, 4 of 4 clipped" in \
        (tmp_path / "campaign.md").read_text()


def test_prismatic_joints_start_on_their_reference_so_radians_and_metres_are_not_added():
    model = pin.Model()
    j1 = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "shoulder")
    j2 = model.addJoint(j1, pin.JointModelPX(), pin.SE3.Identity(), "slide")
    for j in (j1, j2):
        model.appendBodyToJoint(j, pin.Inertia.Random(), pin.SE3.Identity())
    model.lowerPositionLimit[:] = [-3.0, 0.0]
    model.upperPositionLimit[:] = [3.0, 0.2]
    q_d0 = np.array([0.0, 0.1])
    q0, how = campaign_initial_conditions(q_d0, 1.0, 20, 0, model)
    assert np.all(q0[:, 1] == 0.1)  # the slide on its reference
    np.testing.assert_allclose(np.abs(q0[:, 0]), 1.0)  # the whole 1 rad on the revolute joint
    assert how["prismatic"] == ["slide"]
    assert default_error_scales(model) == (0.01, 0.1, 1.0, 3.0)  # half the revolute range


def test_the_settling_plot_marks_the_unsettled_and_diverged_cells_instead_of_dropping_them():
    from matplotlib.lines import Line2D

    from fixedtime_robot.viz.plotting import campaign_figure

    ok = Cell("fixed-tsmc", False, 0.1, np.array([0.5, 0.6]), np.zeros(2, bool))
    unsettled = Cell("fixed-tsmc", False, 1.0, np.array([0.7, np.nan]), np.zeros(2, bool))
    diverged = Cell("tsmc", False, 1.0, np.array([np.nan, np.nan]), np.ones(2, bool))
    fine = Cell("tsmc", False, 0.1, np.array([0.4, 0.4]), np.zeros(2, bool))
    fig = campaign_figure(CampaignResult("su2020_2dof", "paper-A", 0.01, 5.0, None,
                                         [ok, unsettled, fine, diverged]))
    ax = fig.axes[0]
    marks = {ln.get_gid(): list(ln.get_xdata()) for ln in ax.get_lines()
             if isinstance(ln, Line2D) and (ln.get_gid() or "").startswith("unsettled:")}
    assert marks == {"unsettled:fixed-tsmc": [1.0], "unsettled:tsmc": [1.0]}
    assert all(ln.get_marker() == "x" for ln in ax.get_lines()
               if (ln.get_gid() or "").startswith("unsettled:"))
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels.count("diverged/unsettled") == 1
    notes = [t.get_text() for t in ax.texts]
    assert "1 not settled" in notes and "2 not settled (2 diverged)" in notes


def test_campaign_help_states_the_default_error_scales(capsys):
    with pytest.raises(SystemExit):
        main(["campaign", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "Default: 0.01,0.1,1 and half the arm's smallest joint range" in out
    assert "--beyond-limits" in out
