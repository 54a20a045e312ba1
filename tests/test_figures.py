"""Figures show every joint (or say which and why), keep the effort limits in view, and tell
overlapping runs apart."""

from __future__ import annotations

import numpy as np
import pytest

from fixedtime_robot import compare
from fixedtime_robot.viz.plotting import comparison_figure, result_figure


@pytest.fixture(scope="module")
def panda_cmp():
    return compare("panda", ["fixed-tsmc-passivity", "computed-torque"], duration=0.3,
                   bound_samples=64)


def panels(fig, prefix):
    return [ax for ax in fig.axes if ax.get_visible() and ax.get_ylabel().startswith(prefix)]


@pytest.mark.parametrize("quantity, prefix", [("torque", "tau "), ("error", "e ")])
def test_a_7_dof_comparison_figure_has_all_7_joints(panda_cmp, quantity, prefix):
    fig = panda_cmp.plot(quantity)
    shown = panels(fig, prefix)
    joints = panda_cmp.results["computed-torque"].meta["robot"]["joints"]
    assert len(joints) == 7
    assert sorted(ax.get_ylabel().split()[1] for ax in shown) == sorted(joints)
    assert "not shown" not in fig.get_suptitle()  # nothing left out, nothing to explain


def test_every_torque_panel_keeps_its_effort_limits_in_view(panda_cmp):
    fig = panda_cmp.plot("torque")
    run = panda_cmp.results["computed-torque"]
    limit_of = dict(zip(run.meta["robot"]["joints"], run.tau_max))
    for ax in panels(fig, "tau "):
        limit = limit_of[ax.get_ylabel().split()[1]]
        lo, hi = ax.get_ylim()
        assert lo <= -limit and hi >= limit
        drawn = sorted(ln.get_ydata()[0] for ln in ax.get_lines()
                       if len(ln.get_ydata()) == 2)  # axhline: the limits
        assert drawn == pytest.approx([-limit, limit])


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


def test_the_result_figure_keeps_every_joints_limit_in_view(panda_cmp):
    run = panda_cmp.results["computed-torque"]
    ax = result_figure(run).axes[2]
    assert ax.get_ylim()[1] >= run.tau_max.max() and ax.get_ylim()[0] <= -run.tau_max.max()
