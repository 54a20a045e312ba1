"""A payload range: the range itself, the model with a point mass at a frame, the bounds that
hold over the range, the cache that tells them apart, the controller file that records it, and
the command line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fixedtime_robot.bounds import estimate_bounds
from fixedtime_robot.cli import main
from fixedtime_robot.controllers.controller_file import (
    ControllerFile,
    model_fingerprint,
    urdf_fingerprint,
)
from fixedtime_robot.exceptions import InvalidArgumentError, InvalidBoundError
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.payload import (
    MAX_PAYLOAD,
    PayloadRange,
    payload_frame,
    unit_payload_model,
    with_payload,
)
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.model.uncertainty import perturb_model
from fixedtime_robot.sim.bounds_cache import cached_estimate
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.realism import Realism
from fixedtime_robot.sim.spec import RunSpec

SAMPLES = 256
LAWS = ("fixed-tsmc", "fixed-tsmc-metric")


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


@pytest.fixture(scope="module")
def nominal(panda):
    return perturb_model(panda.model, mass_scale=0.8)


@pytest.fixture(scope="module")
def both(panda, nominal):
    """Panda's bounds without a payload and over 0:3 kg (same samples, seed and options)."""
    kw = dict(samples=SAMPLES, holdout=0, refine=1, laws=LAWS)
    return (estimate_bounds(panda, nominal, **kw),
            estimate_bounds(panda, nominal, payload=PayloadRange(0.0, 3.0), **kw))


# ---------------------------------------------------------------------------- the range
def test_one_number_is_a_range_from_zero_and_two_are_min_and_max():
    assert PayloadRange.parse("3") == PayloadRange(0.0, 3.0)
    assert PayloadRange.parse("0.5:2") == PayloadRange(0.5, 2.0, None)
    assert PayloadRange.parse(" 1e-1:.5 ", frame="panda_hand") == PayloadRange(0.1, 0.5,
                                                                                "panda_hand")
    assert PayloadRange.parse("2:2").levels(4) == [2.0]


@pytest.mark.parametrize("text", ["", "abc", "-1", "1:-2", "nan", "inf", "1:inf", "1_000",
                                  "1:2:3", "٣", "+2", "0x10", "1,2", ":3", "3:"])
def test_a_payload_that_is_not_ascii_decimal_min_max_is_refused_in_one_line_naming_it(text):
    with pytest.raises(InvalidArgumentError) as err:
        PayloadRange.parse(text)
    msg = str(err.value)
    assert "\n" not in msg and repr(text) in msg and "MIN:MAX" in msg


def test_low_above_high_and_a_mass_beyond_the_cap_are_refused_naming_the_values():
    with pytest.raises(InvalidArgumentError, match=r"3:1 kg has low > high") as err:
        PayloadRange.parse("3:1")
    assert "\n" not in str(err.value)
    with pytest.raises(InvalidArgumentError, match=r"1001 kg is above the 1000 kg"):
        PayloadRange.parse("1001")
    with pytest.raises(InvalidArgumentError, match=r"payload high .*\[0, 1000\] kg, got nan"):
        PayloadRange(0.0, float("nan"))
    with pytest.raises(InvalidArgumentError, match=r"payload low .*got -0.5"):
        PayloadRange(-0.5, 1.0)
    with pytest.raises(InvalidArgumentError, match=r"got True"):
        PayloadRange(0.0, True)
    with pytest.raises(InvalidArgumentError, match=r"frame's name, got ''"):
        PayloadRange(0.0, 1.0, "")
    assert PayloadRange(0, MAX_PAYLOAD).high == 1000.0


def test_the_levels_are_evenly_spaced_with_both_ends_and_the_dict_round_trips():
    r = PayloadRange(1.0, 3.0, "panda_link8")
    assert r.levels(5) == [1.0, 1.5, 2.0, 2.5, 3.0]
    assert r.levels(2) == [1.0, 3.0]
    assert r.levels(1) == [3.0]
    with pytest.raises(InvalidArgumentError, match="k >= 1, got 0"):
        r.levels(0)
    assert PayloadRange.from_dict(r.to_dict()) == r
    assert r.to_dict() == {"low": 1.0, "high": 3.0, "frame": "panda_link8"}
    with pytest.raises(InvalidArgumentError, match="object of low, high"):
        PayloadRange.from_dict({"low": 0, "high": 1, "mass": 2})


# ---------------------------------------------------------------------------- the model
def test_the_model_with_m_kg_at_the_frame_weighs_m_more_and_leaves_the_input_untouched(panda):
    before = [I.mass for I in panda.model.inertias]
    loaded = with_payload(panda.model, 2.5)
    assert sum(I.mass for I in loaded.inertias) == pytest.approx(sum(before) + 2.5, abs=1e-12)
    assert [I.mass for I in panda.model.inertias] == before
    f = panda.model.frames[payload_frame(panda.model, None)]
    assert f.parentJoint == panda.model.njoints - 1
    with pytest.raises(InvalidArgumentError, match=r"payload frame 'nope' is not a frame"):
        with_payload(panda.model, 1.0, "nope")


def test_the_gravity_torque_is_affine_in_the_payload_to_1e_9(panda):
    q = np.random.default_rng(7).uniform(*panda.position_limits, size=(16, panda.n))
    g = {m: Dynamics(with_payload(panda.model, m)).gravity(q) for m in (0.0, 1.5, 3.0)}
    assert np.abs(g[1.5] - 0.5 * (g[0.0] + g[3.0])).max() < 1e-9
    unit = Dynamics(unit_payload_model(panda.model)).gravity(q)
    assert np.abs(g[3.0] - g[0.0] - 3.0 * unit).max() < 1e-9
    assert np.abs(unit).max() > 1.0  # a kilogram at the flange is felt


def test_the_realism_payload_is_the_same_point_mass(panda):
    from fixedtime_robot.sim.sensing import RealismState

    state = RealismState([Realism(payload=2.0)], panda.n, 1e-3, model=panda.model)
    dyn, _ = state.plant(Dynamics(panda.model))
    q = np.zeros((1, panda.n))
    assert np.array_equal(dyn.gravity(q), Dynamics(with_payload(panda.model, 2.0)).gravity(q))


# ---------------------------------------------------------------------------- the bounds
def test_bounds_over_0_to_3_kg_are_at_least_those_without_and_m1_is_no_larger(both):
    plain, loaded = both
    assert loaded.payload == PayloadRange(0.0, 3.0)
    assert loaded.m1 < plain.m1  # the heaviest plant: the smallest inverse inertia
    assert loaded.m2 == pytest.approx(plain.m2, rel=1e-9)  # 0 kg is in the range
    assert loaded.baseline_b0 >= plain.baseline_b0
    p, q = plain.passivity, loaded.passivity
    for k in ("beta_M", "beta_C", "beta_g", "M_bar", "M_d", "nu"):
        assert getattr(q, k) >= getattr(p, k), k
    assert q.beta_g > 3 * p.beta_g  # 3 kg of gravity the nominal model lacks
    assert q.mu1 < p.mu1 and q.mu2 == pytest.approx(p.mu2, rel=1e-9)
    assert q.beta_d == p.beta_d  # the nominal model's alone
    assert loaded.diagnostics["domain"]["payload"]["levels"] == [0.0, 0.75, 1.5, 2.25, 3.0]
    assert q.diagnostics["payload"] == {"low": 0.0, "high": 3.0, "frame": None}


@pytest.mark.parametrize("mass", [1.1, 1.5, 3.0])
def test_on_the_same_samples_the_range_covers_a_plant_carrying_one_payload_of_it(panda,
                                                                              nominal, mass):
    """Per sample, the range keeps the worst of its levels (0, 0.75, ..., 3 kg): no smaller
    than any one level's value, and the passivity form's quantities (convex in the payload)
    no smaller than any payload's between them."""
    kw = dict(samples=128, holdout=0, refine=0, laws=LAWS)
    over = estimate_bounds(panda, nominal, payload=PayloadRange(0.0, 3.0), **kw)
    one = estimate_bounds(dataclasses.replace(panda, model=with_payload(panda.model, mass)),
                          nominal, **kw)
    assert over.m1 <= one.m1 * (1 + 1e-12) and over.m2 >= one.m2 * (1 - 1e-12)
    tol = 1 + 1e-9
    for k in ("beta_M", "beta_C", "beta_g", "M_bar", "M_d", "nu"):
        assert getattr(over.passivity, k) * tol >= getattr(one.passivity, k), k
    assert over.passivity.mu1 <= one.passivity.mu1 * tol
    if mass in (1.5, 3.0):  # a level: the baselines' quantities too (not convex in it)
        for k in ("baseline_b2", "baseline_b0_torque"):
            assert over.raw[k] * tol >= one.raw[k], k


def test_the_inertia_bounds_are_exact_at_the_ends_of_the_range(panda, nominal):
    """m1 over 0:3 kg is m1 of the plant that carries 3 kg (the inertia bracketed by the
    ends), on the same samples."""
    kw = dict(samples=64, holdout=0, refine=0, laws=("fixed-tsmc",))
    over = estimate_bounds(panda, nominal, payload=PayloadRange(0.0, 3.0), **kw)
    heavy = dataclasses.replace(panda, model=with_payload(panda.model, 3.0))
    at3 = estimate_bounds(heavy, nominal, **kw)
    assert over.m1 == pytest.approx(at3.m1, rel=1e-9)


def test_uncertainty_set_bounds_cover_a_payload_too(panda):
    kw = dict(uncertainty=0.2, samples=64, holdout=0, refine=0, laws=("fixed-tsmc-metric",))
    plain = estimate_bounds(panda, **kw)
    loaded = estimate_bounds(panda, payload=PayloadRange(0.0, 2.0), **kw)
    assert loaded.mode == "uncertainty-set"
    assert loaded.m1 < plain.m1
    assert loaded.passivity.beta_g > plain.passivity.beta_g
    assert loaded.passivity.M_bar > plain.passivity.M_bar


def test_the_cache_key_differs_with_a_payload_and_the_estimates_are_not_shared(
        panda, nominal, tmp_path, monkeypatch):
    monkeypatch.setenv("FIXEDTIME_ROBOT_CACHE", str(tmp_path))
    kw = dict(samples=64, holdout=0, refine=0, laws=("fixed-tsmc-metric",))
    plain = cached_estimate(panda, nominal, **kw)
    loaded = cached_estimate(panda, nominal, payload=PayloadRange(0.0, 3.0), **kw)
    other = cached_estimate(panda, nominal, payload=PayloadRange(0.0, 1.0), **kw)
    files = sorted((tmp_path / "bounds").glob("*.json"))
    assert len(files) == 3
    assert plain.payload is None and loaded.payload == PayloadRange(0.0, 3.0)
    assert loaded.passivity.beta_g > other.passivity.beta_g > plain.passivity.beta_g
    again = cached_estimate(panda, nominal, payload=PayloadRange(0.0, 3.0), **kw)
    assert again.passivity.beta_g == loaded.passivity.beta_g
    assert len(sorted((tmp_path / "bounds").glob("*.json"))) == 3


# ---------------------------------------------------------------------------- spec and file
def test_the_spec_takes_the_range_as_text_or_dict_and_the_run_records_it(panda):
    assert RunSpec("panda", payload="3").payload == PayloadRange(0.0, 3.0)
    assert RunSpec("panda", payload={"low": 1, "high": 2}).payload == PayloadRange(1.0, 2.0)
    with pytest.raises(InvalidArgumentError, match=r"got 3"):
        RunSpec("panda", payload=3)
    run = build_run("panda", payload="0:3", bound_samples=SAMPLES, law="fixed-tsmc-metric")
    assert run.bounds.payload == PayloadRange(0.0, 3.0)
    assert run.meta["nominal"]["payload"] == {"low": 0.0, "high": 3.0, "frame": None}
    with pytest.raises(InvalidArgumentError, match=r"--payload-frame 'nope' is not a frame"):
        build_run("panda", payload=PayloadRange(0, 1, "nope"), bound_samples=SAMPLES)


def test_the_papers_bounds_are_refused_for_a_payload_and_estimated_ones_are_used_instead():
    with pytest.raises(InvalidArgumentError, match="paper's bounds hold for no payload"):
        build_run("su2020_2dof", payload="1", bounds="paper")
    run = build_run("su2020_2dof", payload="1", bound_samples=SAMPLES)
    assert run.bounds.mode == "known-plant" and run.bounds.payload == PayloadRange(0.0, 1.0)


def _controller_file(tmp_path, payload):
    run = build_run("panda", payload=payload, bound_samples=SAMPLES, law="fixed-tsmc-metric")
    desc = {k: v for k, v in run.meta["nominal"].items() if k != "controller_file"}
    b = run.bounds
    b.nominal_sha256 = model_fingerprint(run.nominal)
    cf = ControllerFile(law="fixed-tsmc-metric", gains={}, bounds=b.to_dict(), nominal=desc,
                        robot="panda", scenario=run.meta["scenario"],
                        armature=np.asarray(run.robot.armature).tolist(),
                        urdf_sha256=urdf_fingerprint(run.robot.urdf_path),
                        nominal_sha256=model_fingerprint(run.nominal), source="panda")
    return cf.save(tmp_path / "controller.json")


def test_a_controller_file_round_trips_the_range_and_its_runs_use_it(tmp_path):
    path = _controller_file(tmp_path, "0.5:3")
    cf = ControllerFile.load(path)
    assert cf.payload_range == PayloadRange(0.5, 3.0)
    assert cf.nominal == {"mass_scale": 0.8, "payload": {"low": 0.5, "high": 3.0,
                                                         "frame": None}}
    with pytest.warns(UserWarning, match="payload of 0 kg, outside the 0.5-3 kg"):
        run = build_run(RunSpec("panda", controller_file=path))  # the fingerprints match
    assert run.spec.payload == PayloadRange(0.5, 3.0)
    assert run.bounds.payload == PayloadRange(0.5, 3.0)
    same = RunSpec("panda", controller_file=path, payload="0.5:3", realism=Realism(payload=3))
    assert build_run(same).bounds.payload == PayloadRange(0.5, 3.0)
    with pytest.raises(InvalidArgumentError, match=r"designed for a payload of 0.5-3 kg at "
                                                   r"the tool frame, not 0-1 kg"):
        RunSpec("panda", controller_file=path, payload="1")


def test_a_run_carrying_a_payload_outside_the_files_range_is_warned_in_one_line(tmp_path):
    path = _controller_file(tmp_path, "0:1")
    with pytest.warns(UserWarning, match=r"payload of 2 kg, outside the 0-1 kg at the tool "
                                         r"frame") as rec:
        build_run(RunSpec("panda", controller_file=path, realism=Realism(payload=2.0)))
    assert all("\n" not in str(w.message) for w in rec)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        build_run(RunSpec("panda", controller_file=path, realism=Realism(payload=0.5)))


def test_a_bounds_file_for_no_payload_is_refused_for_a_run_with_one(tmp_path, both):
    plain, _ = both
    p = tmp_path / "b.json"
    b = dataclasses.replace(plain, nominal_sha256=model_fingerprint(
        perturb_model(load_robot("panda").model, mass_scale=0.8)))
    b.save(p)
    with pytest.raises(InvalidBoundError, match=r"hold for no payload, not every payload of "
                                                r"0-3 kg"):
        build_run("panda", payload="3", bounds=str(p), law="fixed-tsmc-metric",
                  bound_samples=SAMPLES)


# ---------------------------------------------------------------------------- command line
def test_the_command_line_refuses_a_bad_payload_in_one_line_with_exit_2(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["bounds", "panda", "--payload", "5:1"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "5:1 kg has low > high" in err and "Traceback" not in err


@pytest.mark.parametrize("argv", [["bounds", "panda", "--payload", "x"],
                                  ["simulate", "panda", "--payload", "-1"],
                                  ["campaign", "panda", "--payload", "1:nan"]])
def test_every_command_with_the_option_exits_2_on_bad_text(argv, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "--payload" in err and repr(argv[-1]) in err


def test_a_payload_frame_without_a_payload_is_refused_in_one_line(capsys):
    assert main(["bounds", "panda", "--payload-frame", "panda_hand"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "give --payload MIN:MAX" in err


def test_bounds_payload_prints_the_range_and_writes_it_in_the_json(tmp_path, capsys):
    import json

    out = tmp_path / "b.json"
    assert main(["bounds", "panda", "--payload", "0:3", "--bound-samples", "256",
                 "--holdout", "0", "--json", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "every payload of 0-3 kg at the tool frame" in text
    assert json.loads(out.read_text())["payload"] == {"low": 0.0, "high": 3.0, "frame": None}
