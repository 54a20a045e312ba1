"""Designs for a realism profile: the bounds, the band, the friction compensation and the
controller file that carries them (fixedtime_robot/design/profile.py, issue 21)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fixedtime_robot.controllers.disturbance_observer import DisturbanceObserver
from fixedtime_robot.controllers.friction_feedforward import ADAPTATION, FrictionFeedforward
from fixedtime_robot.design.profile import (
    DEFAULT_BAND,
    OBSERVER_GAIN_MAX,
    profile_disturbance,
    reference_speeds,
    sensing_band,
)
from fixedtime_robot.design.target import design
from fixedtime_robot.design.verify import BAND_SHARE
from fixedtime_robot.exceptions import InvalidArgumentError
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.envelope import envelope_of
from fixedtime_robot.sim.realism import PROFILES, Realism, resolve_realism
from fixedtime_robot.trajectories import Reference

ARM = "su2020_2dof"


@pytest.fixture(scope="module")
def run():
    return build_run(ARM, "generic", "fixed-tsmc-metric", duration=2.0)


def test_the_profile_disturbance_is_the_residual_friction_at_the_references_speeds_plus_the_dac(
        run):
    r = Realism(viscous=0.5, coulomb=1.0, nominal_viscous=0.4, nominal_coulomb=0.8,
                dac_bits=12)
    pd = profile_disturbance(r, run.robot.model, run.reference, run.duration, run.tau_max)
    v = np.abs(run.reference(np.linspace(0, run.duration, 2001)).v).max(axis=0)
    assert np.allclose(pd.friction, 0.1 * v + 0.2)
    assert np.allclose(pd.dac, run.tau_max / 2 ** 12)
    assert pd.total == pytest.approx(np.linalg.norm(np.add(pd.friction, pd.dac)))
    nothing_known = profile_disturbance(Realism(viscous=0.5, coulomb=1.0), run.robot.model,
                                        run.reference, run.duration, run.tau_max)
    assert np.allclose(nothing_known.friction, 0.5 * v + 1.0)


def test_under_adaptation_the_profile_disturbance_covers_the_residual_over_the_whole_box(run):
    r = Realism(viscous=0.5, coulomb=1.0, nominal_viscous=0.4, nominal_coulomb=0.8)
    pd = profile_disturbance(r, run.robot.model, run.reference, run.duration, run.tau_max,
                             adaptation_range=0.5)
    v = reference_speeds(run.reference, run.duration)
    # boxes [0.2, 0.6] and [0.4, 1.2]: the far ends are 0.3 and 0.6 from the truth
    assert np.allclose(pd.friction, 0.3 * v + 0.6)
    assert np.allclose(pd.speeds, v)


def _adaptive(run, **adaptation):
    return FrictionFeedforward(run.controller, [0.4, 0.2], [0.8, 0.5],
                               adaptation={"speeds": [1.0, 2.0], **adaptation})


def test_the_adaptation_is_one_clipped_gradient_step_per_call_on_the_position_error(run):
    ff = _adaptive(run, time=0.5, error=5e-3, range=0.5)
    ref = Reference(np.zeros(2), np.array([0.3, -0.2]), np.zeros(2))
    q, v = np.array([2e-3, 1e-3]), np.zeros(2)
    ff.compute_torque(0.0, q, v, ref)  # the first call: the identified model, no step
    assert np.array_equal(ff._theta, [[0.4, 0.2], [0.8, 0.5]])
    ff.compute_torque(1e-3, q, v, ref)
    g = 0.5 / (0.5 * 5e-3) * np.array([[0.4 / 1.0, 0.2 / 2.0], [0.8, 0.5]])
    Y = np.stack([ref.v, np.tanh(ref.v / 0.01)])
    expected = np.array([[0.4, 0.2], [0.8, 0.5]]) - 1e-3 * g * Y * q
    assert np.allclose(ff._theta, expected, rtol=1e-12)
    # the joint ahead of a positive reference (e > 0, qdot_d > 0) was over-compensated
    assert ff._theta[1, 0] < 0.8 and ff._theta[1, 1] > 0.5
    tau = ff.compute_torque(1e-3, q, v, ref)  # the same time again: no step
    assert np.allclose(ff._theta, expected, rtol=1e-12)
    assert np.allclose(tau - run.controller.compute_torque(1e-3, q, v, ref),
                       expected[0] * ref.v + expected[1] * np.tanh(ref.v / 0.01))
    for k in range(2, 2000):  # a persistent error drives each estimate to its box's end
        ff.compute_torque(k * 1e-3, 100 * q, v, ref)
    assert np.allclose(ff._theta, [[0.2, 0.3], [0.4, 0.75]])
    assert ff.diagnostics()["friction_estimate"]["coulomb"] == [0.4, 0.75]
    ff.reset()
    ff.compute_torque(0.0, q, v, ref)
    assert np.array_equal(ff._theta, [[0.4, 0.2], [0.8, 0.5]])


@pytest.mark.parametrize("clock", [(0.002, -100.0, 1e9), (0.002, 1e9), (0.002, 0.5)])
def test_a_jump_of_the_clock_holds_the_estimates_and_says_so(run, clock):
    ff = _adaptive(run, time=0.5, error=5e-3, range=0.5)
    ref = Reference(np.zeros(2), np.array([0.3, -0.2]), np.zeros(2))
    q, v = np.array([2e-3, 1e-3]), np.zeros(2)
    ff.compute_torque(0.0, q, v, ref)
    ff.compute_torque(1e-3, q, v, ref)  # one step of 1 ms
    before = ff._theta.copy()
    ff.compute_torque(clock[0], q, v, ref)  # another 1 ms: a step, no warning
    assert not np.array_equal(ff._theta, before)
    held = ff._theta.copy()
    for t in clock[1:]:
        with pytest.warns(RuntimeWarning, match="the time jumped from .* held over it"):
            ff.compute_torque(t, 100 * q, v, ref)
        assert np.array_equal(ff._theta, held)  # not driven to the ends of the box
    ff.compute_torque(clock[-1] + 1e-3, q, v, ref)  # the clock runs on from there: steps again
    assert not np.array_equal(ff._theta, held)
    assert np.all(ff._theta > ff.box[0]) and np.all(ff._theta < ff.box[1])


def test_each_row_of_a_batch_adapts_on_its_own_and_a_batch_keeps_the_rows_it_keeps(run):
    ff, one = _adaptive(run), _adaptive(run)
    rng = np.random.default_rng(3)
    Q = rng.normal(scale=1e-2, size=(3, 2))
    ref = Reference(np.zeros(2), np.array([0.3, -0.2]), np.zeros(2))
    for k in range(5):
        rows = ff.compute_torque(k * 1e-3, Q, np.zeros((3, 2)), ref)
        alone = one.compute_torque(k * 1e-3, Q[2], np.zeros(2), ref)
    assert np.allclose(rows[2], alone, atol=1e-12)
    kept = ff._theta[[2, 0]].copy()
    ff.keep_rows(np.array([2, 0]))
    assert np.array_equal(ff._theta, kept)


def test_a_bad_adaptation_setting_is_refused_in_one_line(run):
    with pytest.raises(InvalidArgumentError, match="range must be a number"):
        _adaptive(run, range=1.5)
    with pytest.raises(InvalidArgumentError, match="unknown adaptation keys"):
        _adaptive(run, gain=2.0)
    with pytest.raises(InvalidArgumentError, match="needs the reference's speeds"):
        FrictionFeedforward(run.controller, 0.4, 0.8, adaptation={})


def test_with_friction_the_only_model_error_the_estimates_move_to_the_true_friction(run):
    from dataclasses import replace

    # exact masses: with a mass error the estimates also absorb the part of it that follows
    # the reference's direction (the rule drives the tracking error, not an identification)
    bench = build_run(ARM, "generic", "fixed-tsmc-metric", duration=6.0, mass_scale=1.0,
                      realism=Realism(viscous=0.5, coulomb=1.0))
    ff = FrictionFeedforward(bench.controller, 0.4, 0.8, adaptation={  # 0.8 of the truth
        "speeds": reference_speeds(bench.reference, 6.0)})
    res = replace(bench, controller=ff).simulate()
    est = ff.diagnostics()["friction_estimate"]
    assert np.all(np.abs(np.subtract(est["coulomb"], 1.0)) < 0.1), est
    static = replace(bench, controller=FrictionFeedforward(bench.controller, 0.4, 0.8)
                     ).simulate()
    late = res.t >= 3.0
    assert res.metrics.rms_after < static.metrics.rms_after
    assert np.abs(res.e[late]).max() < np.abs(static.e[late]).max()


def test_a_payload_enters_the_profile_disturbance_as_its_torque_along_the_reference(run):
    pd = profile_disturbance(Realism(payload=2.0), run.robot.model, run.reference,
                             run.duration, run.tau_max)
    assert min(pd.payload) > 0.0
    assert pd.total == pytest.approx(np.linalg.norm(pd.payload))


def test_the_band_is_the_laws_delta_without_sensing_and_grows_with_a_coarser_encoder(run):
    c = run.controller
    assert sensing_band(None, c) == c.delta
    assert sensing_band(PROFILES["ideal"], c) == c.delta
    fine = sensing_band(Realism(encoder_counts=2.0 ** 20, velocity="difference"), c)
    coarse = sensing_band(Realism(encoder_counts=2.0 ** 12, velocity="difference"), c)
    assert c.delta <= fine < coarse
    assert sensing_band(PROFILES["lab"], None) == DEFAULT_BAND


def test_the_friction_feedforward_adds_the_nominal_model_at_the_references_velocity(run):
    law = run.controller
    ff = FrictionFeedforward(law, [0.3, 0.1], [0.5, 0.2], velocity=0.01)
    rng = np.random.default_rng(0)
    q, v = rng.normal(size=2), rng.normal(size=2)
    ref = Reference(rng.normal(size=2), np.array([0.2, -0.004]), rng.normal(size=2))
    extra = np.array([0.3, 0.1]) * ref.v + np.array([0.5, 0.2]) * np.tanh(ref.v / 0.01)
    assert np.allclose(ff.compute_torque(0.0, q, v, ref) - law.compute_torque(0.0, q, v, ref),
                       extra, atol=1e-12)
    tau, s = np.empty(2), np.empty(2)
    ff.torque_into(0.0, q, v, ref.q, ref.v, ref.a, tau, s)
    assert np.allclose(tau, ff.compute_torque(0.0, q, v, ref), atol=1e-12)
    Q, V = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
    rows = ff.compute_torque(0.0, Q, V, ref)
    assert np.allclose(rows[1], ff.compute_torque(0.0, Q[1], V[1], ref), atol=1e-12)
    assert ff.delta == law.delta and ff.name == law.name


def test_a_negative_nominal_friction_is_refused_in_one_line():
    with pytest.raises(InvalidArgumentError, match="nominal_coulomb"):
        Realism(nominal_coulomb=-1.0)
    with pytest.raises(InvalidArgumentError, match="coulomb must be finite and >= 0"):
        FrictionFeedforward(build_run(ARM, "generic").controller, 0.1, [-1.0, 0.0])


def test_what_the_controller_knows_does_not_change_the_bench():
    r = Realism(nominal_coulomb=0.5)
    assert r.is_identity and r.has_nominal_friction
    assert PROFILES["lab"].plant_only() == Realism.from_dict(
        {"profile": "lab", "nominal_viscous": 0.0, "nominal_coulomb": 0.0})


@pytest.fixture(scope="module")
def profile_file(tmp_path_factory):
    """A design for ``lab`` without the disturbance observer: the law carries the profile."""
    d = design(ARM, 5.0, scenario="generic", law="fixed-tsmc-metric", realism="lab",
               verify_samples=20, bound_samples=512, observer=False)
    path = tmp_path_factory.mktemp("profile") / "c.json"
    d.controller_file.save(path)
    return d, path


@pytest.fixture(scope="module")
def observed_file(tmp_path_factory):
    """The default design for ``lab`` with a payload range: the observer beside the law."""
    d = design(ARM, 5.0, scenario="generic", law="fixed-tsmc-metric", realism="lab",
               verify_samples=20, bound_samples=512, payload="0:0.5")
    path = tmp_path_factory.mktemp("observed") / "c.json"
    d.controller_file.save(path)
    return d, path


def test_a_design_for_a_profile_with_friction_puts_an_observer_beside_the_bare_law(
        observed_file):
    d, path = observed_file
    doc = json.loads(path.read_text())["design"]
    comp = doc["friction_compensation"]  # the model, at the surface; the observer its residual
    assert (comp["viscous"], comp["coulomb"], comp["at"]) == (0.4, 0.8, "surface")
    obs = doc["disturbance_observer"]
    assert len(obs["gain"]) == 2 and all(0 < g <= OBSERVER_GAIN_MAX for g in obs["gain"])
    ideal = build_run(ARM, "generic", "fixed-tsmc-metric", bound_samples=512)
    assert d.controller_file.bounds["disturbance_bound"] == pytest.approx(
        ideal.meta["disturbance_bound"])  # the law's bounds are the bare model's
    v = d.verification
    measured = v["band_measured"]  # the band: a step of the ladder, held on the corners
    assert v["band"] in measured["ladder"] and doc["band"] == v["band"]
    k = measured["ladder"].index(v["band"])
    assert k >= 1 and measured["worst_settling"][k - 1] <= BAND_SHARE * 5.0
    assert v["passed"] and v["max_settling"] < 5.0 and d.met_by == "T_verified"
    run = build_run(ARM, controller_file=path)
    assert isinstance(run.controller.law, DisturbanceObserver)  # inside the friction model
    assert run.controller.law.K_O.tolist() == obs["gain"]
    res = run.simulate(duration=5.0)
    assert res.verdict.kind == "settled" and res.verdict.band == pytest.approx(doc["band"])


def test_a_profile_the_law_carries_alone_gets_no_observer(profile_file):
    # lab's friction without a payload or a rate limit (the profile_file's design, but with
    # the observer allowed), and a profile of sensing and delay alone inside a rate limit
    d = design(ARM, 5.0, scenario="generic", law="fixed-tsmc-metric", realism="lab",
               verify_samples=20, bound_samples=512)
    assert "disturbance_observer" not in d.controller_file.design
    assert d.controller_file.gains == profile_file[0].controller_file.gains
    d = design(ARM, 5.0, scenario="generic", law="fixed-tsmc-metric",
               realism=Realism(delay=1, encoder_counts=10000.0), verify_samples=10,
               bound_samples=512, envelope=envelope_of("urdf", 1000.0))
    assert "disturbance_observer" not in d.controller_file.design


def test_a_design_for_a_profile_records_it_and_raises_the_disturbance_bound(profile_file):
    d, path = profile_file
    doc = json.loads(path.read_text())["design"]
    assert doc["realism"]["name"] == "lab"
    comp = doc["friction_compensation"]
    assert (comp["viscous"], comp["coulomb"]) == (0.4, 0.8)
    assert comp["adaptation"]["range"] == ADAPTATION["range"]
    assert np.allclose(comp["adaptation"]["speeds"], reference_speeds(
        build_run(ARM, "generic").reference, 5.0))
    assert doc["band"] >= d.gains["delta"]
    assert d.verification["realism"] == "lab" and d.verification["band"] == doc["band"]
    assert d.met_by == "T_verified"  # Theorem 1 does not cover sensing
    assert d.verification["passed"] and d.verification["max_settling"] < 5.0
    ideal = build_run(ARM, "generic", "fixed-tsmc-metric", bound_samples=512)
    raised = d.controller_file.bounds["disturbance_bound"]
    assert raised == pytest.approx(ideal.meta["disturbance_bound"]
                                   + doc["profile_disturbance"]["total"])


def test_a_run_from_the_file_uses_its_profile_and_compensation_unless_told_otherwise(
        profile_file):
    _, path = profile_file
    run = build_run(ARM, controller_file=path)
    assert run.realism == resolve_realism("lab")
    assert isinstance(run.controller, FrictionFeedforward)
    assert run.meta["band"]["value"] == json.loads(path.read_text())["design"]["band"]
    assert run.meta["design_realism"]["name"] == "lab"
    assert build_run(ARM, controller_file=path, realism="ideal").realism is None
    industrial = build_run(ARM, controller_file=path, realism="industrial")
    assert industrial.realism.name == "industrial"
    res = run.simulate(duration=1.0)
    assert res.meta["realism"]["name"] == "lab"


def test_the_velocity_filter_low_passes_per_row_and_keeps_the_rows_a_batch_keeps(run):
    from fixedtime_robot.controllers.velocity_filter import VelocityFilter

    vf = VelocityFilter(run.controller, 25.0, 1e-3)
    a = 1 - np.exp(-2 * np.pi * 25.0 * 1e-3)
    V0, V1 = np.zeros((3, 2)), np.ones((3, 2)) * np.array([[1.0], [2.0], [3.0]])
    assert np.array_equal(vf.filtered(V0), V0)
    assert np.allclose(vf.filtered(V1), a * V1)
    vf.keep_rows(np.array([2, 0]))
    assert np.allclose(vf.filtered(V1[[2, 0]]), (a + a * (1 - a)) * V1[[2, 0]])
    vf.reset()
    assert np.array_equal(vf.filtered(V1), V1)  # from the first sample: no transient


def test_the_noise_bound_through_the_controllers_filter_is_the_firs_exact_bound():
    from fixedtime_robot.sim.noise import velocity_noise_bound

    lab = PROFILES["lab"]
    alone = velocity_noise_bound(lab, 1e-3, 1)[0]
    both = velocity_noise_bound(lab, 1e-3, 1, filter_cutoff=25.0)[0]
    a1 = 1 - np.exp(-2 * np.pi * 100.0 * 1e-3)
    assert alone == pytest.approx(a1 * 2 * np.pi / 1e4 / 1e-3)
    # a unimodal impulse response h from h_0 = a1 a2: sum |g| = 2 max h / dt
    a2 = 1 - np.exp(-2 * np.pi * 25.0 * 1e-3)
    j = np.arange(4000)
    h = np.convolve(a1 * (1 - a1) ** j, a2 * (1 - a2) ** j)[:4000]
    assert both == pytest.approx(np.pi / 1e4 * 2 * h.max() / 1e-3, rel=1e-9)
    assert both < alone / 3


def test_a_design_filters_the_velocity_only_on_joints_whose_noise_torque_would_matter():
    from fixedtime_robot.design.profile import VELOCITY_FILTER, velocity_filter_for

    inertia, lim = np.array([1.0, 0.05, 3e-4]), np.array([80.0, 20.0, 20.0])
    # lab: 0.3 rad/s of velocity error; at 400/s: 120, 6 and 0.04 N m of noise torque
    assert velocity_filter_for(PROFILES["lab"], 1e-3, inertia, lim) == VELOCITY_FILTER
    assert velocity_filter_for(PROFILES["lab"], 1e-3, inertia[2:], lim[2:]) is None
    assert velocity_filter_for(PROFILES["industrial"], 1e-3, inertia, lim) is None
    assert velocity_filter_for(None, 1e-3, inertia, lim) is None


def test_a_velocity_filter_per_joint_leaves_an_unfiltered_joint_unchanged(run):
    from fixedtime_robot.controllers.velocity_filter import VelocityFilter
    from fixedtime_robot.sim.noise import velocity_noise_bound

    vf = VelocityFilter(run.controller, [25.0, None], 1e-3)
    vf.filtered(np.zeros(2))
    out = vf.filtered(np.ones(2))
    assert out[1] == 1.0 and 0 < out[0] < 0.2
    lab = PROFILES["lab"]
    both = velocity_noise_bound(lab, 1e-3, 2, filter_cutoff=[25.0, None])
    assert both[1] == velocity_noise_bound(lab, 1e-3, 2)[1] and both[0] < both[1] / 3
    with pytest.raises(InvalidArgumentError, match="cutoff"):
        VelocityFilter(run.controller, [-1.0, None], 1e-3)


@pytest.mark.parametrize("law", ["computed-torque", "tsmc"])
def test_a_baselines_design_for_a_profile_runs_from_its_file_with_the_same_additions(
        law, tmp_path):
    d = design(ARM, 5.0, scenario="generic", law=law, realism="lab", bound_samples=512)
    doc = d.controller_file.design
    assert doc["realism"]["name"] == "lab" and doc["velocity_filter"] == 25.0
    assert (doc["friction_compensation"]["viscous"], doc["friction_compensation"]["coulomb"],
            doc["friction_compensation"]["adaptation"]["time"]) == (0.4, 0.8,
                                                                    ADAPTATION["time"])
    path = d.controller_file.save(tmp_path / "c.json")
    run = build_run(ARM, controller_file=path)
    assert isinstance(run.controller, FrictionFeedforward)
    assert run.controller.law.key == "velocity_filter"  # the filter inside, the feedforward out
    assert run.simulate(duration=0.5).ok


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["panda", "kinova"])
def test_a_design_for_lab_settles_before_its_time_into_its_band_far_below_the_ideal_design(arm):
    """Issue 21's acceptance: ``design ARM --T 5 --realism lab``, then ``simulate
    --controller-file F --realism lab`` for 10 s (measured with 200 draws: Panda 1.4e-3 rad,
    kinova 2.5e-3 rad; the ideal-plant designs 0.76 and 1.17 rad under lab)."""
    T = 5.0
    rms = {}
    for designed_for in ("lab", None):
        d = design(arm, T, realism=designed_for, verify_samples=20)
        res = build_run(arm, controller_file=d.controller_file, realism="lab",
                        duration=10.0).simulate()
        err = np.linalg.norm(res.e, axis=1)
        rms[designed_for] = float(np.sqrt(np.mean(err[res.t >= T] ** 2)))
        if designed_for == "lab":
            band = d.controller_file.design["band"]
            assert res.verdict.kind == "settled" and not res.verdict.late, res.verdict.line()
            assert res.verdict.band == pytest.approx(band)
            assert res.verdict.settled_at < d.controller_file.stated_time[0] <= T
    assert rms["lab"] <= 1e-2
    assert rms[None] >= 3.0 * rms["lab"], rms


def test_simulate_from_a_profile_file_prints_the_friction_model_it_adapted_to(profile_file,
                                                                               tmp_path, capsys):
    from fixedtime_robot.cli import main

    _, path = profile_file
    code = main(["simulate", ARM, "--controller-file", str(path), "--duration", "1",
                 "--no-plot", "--no-progress", "--out", str(tmp_path / "out")])
    out = capsys.readouterr().out
    assert code == 0
    line = next(x for x in out.splitlines() if x.startswith("friction compensation adapted"))
    coulomb = [float(x) for x in line.split("Coulomb ")[1].split(" N m;")[0].split(", ")]
    saved = json.loads((tmp_path / "out" / "result.json").read_text())
    estimate = saved["diagnostics"]["friction_estimate"]
    assert coulomb == pytest.approx(estimate["coulomb"], rel=1e-2)
    assert all(0.4 <= c <= 1.2 for c in estimate["coulomb"])  # lab's 0.8 +- 50 %


def test_realism_set_alone_changes_the_controller_files_profile_not_the_ideal_one(profile_file):
    """``run ... --controller-file F --realism-set payload=1`` means the file's profile with a
    payload: on the ideal one, a law designed for lab's friction has its friction model
    push a frictionless wrist past its velocity limit within a sample."""
    from argparse import Namespace

    from fixedtime_robot.cli import common

    path = profile_file[1]
    on_file = common.realism(Namespace(realism=None, realism_set=["payload=1"],
                                       controller_file=str(path)))
    assert on_file.payload == 1.0 and on_file.coulomb == PROFILES["lab"].coulomb
    alone = common.realism(Namespace(realism=None, realism_set=["payload=1"],
                                     controller_file=None))
    assert alone.payload == 1.0 and alone.coulomb == 0.0
    said = common.realism(Namespace(realism="ideal", realism_set=["payload=1"],
                                    controller_file=str(path)))
    assert said.coulomb == 0.0  # --realism said: the file's profile is not used
