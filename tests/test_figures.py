"""Figures show every joint (or say which and why), scale torque panels to the data with the
limits drawn where in view and named where above it, keep their legends off the data, and tell
overlapping runs apart."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg

from fixedtime_robot import compare
from fixedtime_robot.analysis.campaign_records import CampaignResult, Cell
from fixedtime_robot.viz.plotting import campaign_figure, comparison_figure, result_figure


@pytest.fixture(scope="module")
def panda_cmp():
    return compare("panda", ["fixed-tsmc-passivity", "computed-torque"], duration=0.3,
                   bound_samples=64)


@pytest.fixture(scope="module")
def ur3_cmp():  # limits 330, 330, 150, 54, 54, 54 N m; torques a tenth of them or less
    return compare("ur3_robot", ["fixed-tsmc-passivity", "computed-torque"], duration=0.3,
                   bound_samples=64)


def panels(fig, prefix):
    return [ax for ax in fig.axes if ax.get_visible() and ax.get_ylabel().startswith(prefix)]


def limit_lines(ax):
    """The heights of the axhlines drawn (the limits), sorted."""
    return sorted(float(ln.get_ydata()[0]) for ln in ax.get_lines()
                  if len(ln.get_ydata()) == 2 and ln.get_ydata()[0] == ln.get_ydata()[1])


def legend_texts(ax):
    legend = ax.get_legend()
    return [] if legend is None else [t.get_text() for t in legend.get_texts()]


def reaching(run):
    """A copy of ``run`` whose torque on every joint peaks exactly at its limit (the run's own
    arrays untouched)."""
    peak = np.abs(run.tau).max(axis=0)
    return replace(run, tau=run.tau / peak * run.tau_max)


@pytest.mark.parametrize("quantity, prefix", [("torque", "tau "), ("error", "e ")])
def test_a_7_dof_comparison_figure_has_all_7_joints(panda_cmp, quantity, prefix):
    fig = panda_cmp.plot(quantity)
    shown = panels(fig, prefix)
    joints = panda_cmp.results["computed-torque"].meta["robot"]["joints"]
    assert len(joints) == 7
    assert sorted(ax.get_ylabel().split()[1] for ax in shown) == sorted(joints)
    assert "not shown" not in fig.get_suptitle()  # nothing left out, nothing to explain


def test_a_torque_panel_far_below_its_limit_is_scaled_to_the_data_and_names_the_limit(ur3_cmp):
    fig = ur3_cmp.plot("torque")
    run = ur3_cmp.results["computed-torque"]
    joints = run.meta["robot"]["joints"]
    shown = panels(fig, "tau ")
    assert len(shown) == len(joints) == 6
    for ax in shown:
        i = joints.index(ax.get_ylabel().split()[1])
        peak = max(np.abs(r.tau[:, i]).max() for r in ur3_cmp.results.values())
        limit = run.tau_max[i]
        lo, hi = ax.get_ylim()
        assert lo == pytest.approx(-hi) and peak <= hi <= 1.2 * peak
        assert hi < limit  # the limit is far above: not drawn, but named
        assert limit_lines(ax) == []
        texts = legend_texts(ax)
        k = texts.index(f"limit ±{limit:g} N m")
        assert texts[k + 1] == "(above the view)"


def test_the_result_figure_scales_torques_to_the_data_and_names_the_limits_above_it(ur3_cmp):
    run = ur3_cmp.results["computed-torque"]
    ax = result_figure(run).axes[2]
    peak = np.abs(run.tau).max()
    lo, hi = ax.get_ylim()
    assert lo == pytest.approx(-hi) and peak <= hi <= 1.2 * peak
    in_view = sorted(x for lim in run.tau_max if lim <= hi for x in (-lim, lim))
    assert limit_lines(ax) == in_view  # each joint's pair only where it is in view
    above = sorted({lim for lim in run.tau_max if lim > hi})
    assert above and 330.0 in above
    note = next(t for t in legend_texts(ax) if t.startswith("limits above the view:"))
    for lim in above:
        names = [n for n, x in zip(run.meta["robot"]["joints"], run.tau_max) if x == lim]
        assert f"±{lim:g} N m: " in note and all(n in note.replace("\n  ", " ") for n in names)


def test_a_run_that_reaches_its_limits_shows_both_limit_lines_in_view(ur3_cmp):
    run = ur3_cmp.results["computed-torque"]
    before = run.tau.copy()
    hit = reaching(run)
    assert np.array_equal(run.tau, before) and hit.tau is not run.tau
    fig = comparison_figure({"reaching": hit}, quantity="torque")
    joints = run.meta["robot"]["joints"]
    for ax in panels(fig, "tau "):
        limit = run.tau_max[joints.index(ax.get_ylabel().split()[1])]
        lo, hi = ax.get_ylim()
        assert limit_lines(ax) == pytest.approx([-limit, limit])
        assert lo <= -limit and limit <= hi <= 1.2 * limit
        assert f"limit ±{limit:g} N m" in legend_texts(ax)
        assert "(above the view)" not in legend_texts(ax)
    ax = result_figure(hit).axes[2]
    assert limit_lines(ax) == sorted(x for lim in run.tau_max for x in (-lim, lim))
    assert ax.get_ylim()[1] >= run.tau_max.max()
    assert not any(t.startswith("limits above") for t in legend_texts(ax))


@pytest.mark.parametrize("fill", [0.0, np.nan])
def test_a_panel_without_torque_data_keeps_a_span_from_its_limit_or_1_n_m(ur3_cmp, fill):
    run = ur3_cmp.results["computed-torque"]
    for limits, span in ((run.tau_max, 1.08 * run.tau_max.min()), (np.full(6, np.inf), 1.08)):
        blank = replace(run, tau=np.full_like(run.tau, fill), tau_max=limits)
        fig = comparison_figure({"blank": blank}, quantity="torque")
        for ax in [result_figure(blank).axes[2], *panels(fig, "tau ")]:
            lo, hi = ax.get_ylim()
            assert np.isfinite(hi) and hi >= span * (1 - 1e-9) and lo == pytest.approx(-hi)


def overlaps(a, b, slack=1.0):
    return (min(a.x1, b.x1) - max(a.x0, b.x0) > slack
            and min(a.y1, b.y1) - max(a.y0, b.y0) > slack)


def campaign():
    cells = [Cell(law, sat, scale, np.array(times), np.zeros(2, bool))
             for law in ("fixed-tsmc", "tsmc") for sat in (False, True)
             for scale, times in ((0.1, [0.5, 0.6]), (1.0, [0.7, np.nan]))]
    return CampaignResult("su2020_2dof", "paper-A", 0.01, 5.0, 5.4, cells)


FIGURES = {
    "result": lambda c: result_figure(c.results["fixed-tsmc-passivity"]),
    "result, limits reached": lambda c: result_figure(reaching(c.results["computed-torque"])),
    "torque": lambda c: comparison_figure(c.results, quantity="torque"),
    "error": lambda c: comparison_figure(c.results, quantity="error"),
    "some joints": lambda c: comparison_figure(c.results, quantity="torque", joints=[0, 4]),
    "settling": lambda c: campaign_figure(campaign()),
}


@pytest.mark.parametrize("robot, figure", [(r, f) for f in FIGURES for r in ("panda", "ur3")
                                           if f != "settling" or r == "panda"])
def test_every_legend_lies_outside_every_panel(panda_cmp, ur3_cmp, robot, figure):
    fig = FIGURES[figure](panda_cmp if robot == "panda" else ur3_cmp)
    FigureCanvasAgg(fig)
    fig.canvas.draw()  # constrained layout places the panels and legends at drawing
    legends = [ax.get_legend() for ax in fig.axes if ax.get_legend() is not None] + fig.legends
    boxes = [ax.get_window_extent() for ax in fig.axes if ax.get_visible()]
    assert legends and boxes
    for legend in legends:
        box = legend.get_window_extent()
        assert not [b for b in boxes if overlaps(box, b)], [t.get_text() for t in
                                                             legend.get_texts()]
        assert fig.bbox.contains(box.x0 + 1, box.y0 + 1) and fig.bbox.contains(box.x1 - 1,
                                                                                box.y1 - 1)


def test_identical_runs_overlaid_stay_apart_by_colour_dash_and_staggered_markers(panda_cmp):
    run = panda_cmp.results["computed-torque"]
    fig = comparison_figure({"a": run, "b": run}, quantity="torque")
    ax = panels(fig, "tau ")[0]
    a, b = (next(ln for ln in ax.get_lines() if ln.get_label() == k) for k in "ab")
    assert np.array_equal(a.get_ydata(), b.get_ydata())
    assert a.get_color() != b.get_color() and a.get_linestyle() != b.get_linestyle()
    assert a.get_marker() != b.get_marker() and a.get_markevery() != b.get_markevery()
    assert a.get_linewidth() > b.get_linewidth() and a.get_zorder() < b.get_zorder()


def test_a_figure_of_some_joints_says_which_are_shown_and_which_are_not(panda_cmp):
    fig = comparison_figure(panda_cmp.results, quantity="error", joints=[0, 3], title="panda")
    assert len(panels(fig, "e ")) == 2
    title = fig.get_suptitle()
    assert "joints panda_joint1, panda_joint4 of 7" in title
    assert "not shown: panda_joint2, panda_joint3, panda_joint5" in title
    with pytest.raises(ValueError, match=r"joints must be indices in \[0, 7\)"):
        comparison_figure(panda_cmp.results, joints=[7])
