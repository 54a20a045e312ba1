"""Bounds that say when they are not yet bounds: hold-out violations or a running maximum still
rising end `bounds` with a warning that gives the count, the worst excess and the
--bound-samples that would fix it; a converged estimate ends without one."""

from __future__ import annotations

import re

import pytest

from fixedtime_robot.bounds import Bounds, holdout_size, shortfalls
from fixedtime_robot.cli import main

WARNING = re.compile(r"fixedtime-robot: warning: the paper's law's and the baselines' bounds are "
                     r"not converged: (\d+) of (\d+) hold-out samples exceed them \(.*worst: "
                     r"\w+ by [\d.]+%\).*; estimate with --bound-samples (\d+) \(or more\)")


def bounds_cli(tmp_path, *args):
    return ["bounds", *args, "--law", "fixed-tsmc", "--no-progress", "--json",
            str(tmp_path / "b.json")]


def test_a_converged_estimate_ends_without_a_warning(tmp_path, capsys):
    assert main(bounds_cli(tmp_path, "su2020_2dof")) == 0  # its defaults: 4096 samples
    out, err = capsys.readouterr()
    assert "hold-out: 12288 fresh samples, 0 violations" in out  # 3 x 4096: the auto size
    assert "warning" not in err


def test_violations_end_with_the_count_the_worst_excess_and_the_samples_that_fix_them(
        tmp_path, capsys):
    assert main(bounds_cli(tmp_path, "su2020_2dof", "--bound-samples", "16",
                           "--holdout", "4096")) == 0
    out, err = capsys.readouterr()
    found = WARNING.search(err)
    assert found, err
    count, checked, advice = map(int, found.groups())
    assert checked == 4096 and f"hold-out: 4096 fresh samples, {count} violations" in out
    assert err.strip().splitlines()[-1].startswith("fixedtime-robot: warning:")  # it ends so
    # the advice works: with that many samples the same hold-out finds nothing
    assert advice >= 3 * 4096 / count and advice > 16
    assert main(bounds_cli(tmp_path, "su2020_2dof", "--bound-samples", str(advice),
                           "--holdout", "4096")) == 0
    out, err = capsys.readouterr()
    assert "4096 fresh samples, 0 violations" in out and "warning" not in err


def _estimated(**diagnostics) -> Bounds:
    return Bounds(m1=0.5, m2=2.0, c=0.6, b0=1.0, b2=1.0, D=[1.0, 1.0], samples=4096,
                  diagnostics=diagnostics)


def test_a_running_maximum_still_rising_is_a_shortfall_and_a_flat_one_is_not():
    rising = _estimated(running_max={"b2": [[2048, 2.0], [4096, 2.2]],
                                     "m1": [[2048, 0.5], [4096, 0.49]]})
    (short,) = shortfalls(rising)
    assert short.rising == pytest.approx({"b2": 0.1})  # m1 fell 2 %: inside the 5 % margin
    assert short.suggested == 4 * 4096 and short.total == 0
    assert "b2 rose 10.0% over the last doubling to 4096 samples" in short.describe()
    flat = _estimated(running_max={"b2": [[2048, 2.19], [4096, 2.2]],
                                   "baseline_b2": [[2048, 1e-14], [4096, 3e-14]]})  # noise
    assert shortfalls(flat) == []


def test_a_refined_maximum_that_stays_is_no_shortfall_where_the_sampled_one_still_rises():
    # Panda's beta_C: sampled 0.366 -> 0.407 from 2048 to 4096 samples, refined 0.495 at both
    sampled = {"b2": [[2048, 0.366], [4096, 0.407]]}
    assert shortfalls(_estimated(running_max=sampled,
                                 refined_max={"b2": [[2048, 0.4952], [4096, 0.4952]]})) == []
    (short,) = shortfalls(_estimated(running_max=sampled,
                                     refined_max={"b2": [[2048, 0.45], [4096, 0.4952]]}))
    assert short.rising == pytest.approx({"b2": 0.4952 / 0.45 - 1})
    assert "the refined maximum of b2 rose 10.0% over the last doubling" in short.describe()
    (short,) = shortfalls(_estimated(running_max=sampled))  # an estimate without refinement
    assert "the running maximum of b2 rose 11.2%" in short.describe()


def test_only_the_parts_the_law_in_use_needs_are_checked():
    from fixedtime_robot.bounds import PassivityBounds

    b = _estimated(running_max={"b2": [[2048, 2.0], [4096, 2.2]]})
    b.passivity = PassivityBounds(beta_M=1.0, beta_C=1.0, beta_g=1.0, beta_d=0.0, mu1=0.5,
                                  mu2=1.5, M_bar=2.0, M_d=2.0, nu=1.0, diagnostics={
                                      "samples": 4096, "margin": 0.05,
                                      "running_max": {"beta_C": [[2048, 1.0], [4096, 1.3]]}})
    parts = {law: [x.part for x in shortfalls(b, law)] for law in (None, "fixed-tsmc",
                                                                  "fixed-tsmc-metric")}
    assert parts[None] == ["the paper's law's and the baselines'", "the passivity form's"]
    assert parts["fixed-tsmc"] == ["the paper's law's and the baselines'"]
    assert parts["fixed-tsmc-metric"] == ["the passivity form's"]


def test_the_suggested_samples_follow_the_rule_of_three():
    b = _estimated(holdout={"samples": 12288, "violations": {"b2": 4, "m1": 0},
                            "worst_ratio": {"b2": 1.034, "m1": 0.99}})
    (short,) = shortfalls(b)
    assert short.violations == {"b2": 4} and short.excess == pytest.approx({"b2": 0.034})
    assert short.suggested == 16384  # max(4 N, 3 H / v = 9216) up to a power of 2
    assert holdout_size(4096) == 12288 and holdout_size(3000) == 12288


@pytest.mark.slow
def test_bounds_panda_fixed_tsmc_at_its_defaults_reports_no_violation_or_ends_with_the_warning(
        tmp_path, capsys):
    assert main(bounds_cli(tmp_path, "panda")) == 0
    out, err = capsys.readouterr()
    found = re.search(r"mode known-plant, 4096 samples.*hold-out: (\d+) fresh samples, (\d+) "
                      r"violations", out)
    assert found and int(found.group(1)) == 12288
    if int(found.group(2)):
        advice = WARNING.search(err)
        assert advice, err
        # the advice, followed, lowers what it reported: no violation left, no warning
        assert main(bounds_cli(tmp_path, "panda", "--bound-samples", advice.group(3))) == 0
        out, err = capsys.readouterr()
        assert re.search(r"hold-out: \d+ fresh samples, 0 violations", out), out
        assert "warning" not in err, err
    else:
        assert "hold-out samples exceed them" not in err
    assert "rose" not in err  # the refined maxima stay put at 4096 samples
