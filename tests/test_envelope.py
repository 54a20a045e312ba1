"""The robot's envelope in verification: the run loop's watchdog and limiter in the batch, the
metric form's rate box, the stated set and the horizon (issue 30)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fixedtime_robot.controllers.fixed_tsmc_metric import RATE_SHARE
from fixedtime_robot.controllers.registry import make_controller_from_bounds
from fixedtime_robot.design import verify
from fixedtime_robot.exceptions import InvalidArgumentError, InvalidGainError
from fixedtime_robot.hardware import safety
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim import envelope as env_mod
from fixedtime_robot.sim.batch import simulate_batch
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.envelope import ENVELOPES, STOP_REASONS, Envelope, envelope_of
from fixedtime_robot.trajectories import Constant, Sinusoid, Waypoints


@pytest.fixture(scope="module")
def panda():
    return build_run("panda", duration=1.0)


def _metric(run, **gains):
    p = {**run.controller.params, **gains}
    return make_controller_from_bounds("fixed-tsmc-metric", Dynamics(run.nominal), run.bounds,
                                       **p)


def test_the_run_loop_and_the_verification_share_one_limiter_and_one_watchdog_check():
    assert safety.limit_torque is env_mod.limit_torque
    assert safety.check_state is env_mod.check_state
    assert safety.bounded_limits is env_mod.bounded_limits


def test_the_franka_envelope_is_the_fcis_torque_limits_and_1000_n_m_per_s():
    e = envelope_of("franka")
    assert e.tau_max == (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
    assert e.torque_rate == 1000.0
    assert envelope_of("urdf", 500.0).torque_rate == 500.0
    assert Envelope.from_dict(e.to_dict()) == e


@pytest.mark.parametrize("bad", [dict(torque_rate=-1.0), dict(joint_margin=math.inf),
                                 dict(error_bound=0.0), dict(tau_max=(1.0, float("nan")))])
def test_an_envelope_out_of_range_is_refused_naming_the_value(bad):
    with pytest.raises(InvalidArgumentError, match="envelope: "):
        Envelope(**bad)


def test_an_unknown_envelope_name_is_refused_with_the_valid_ones():
    with pytest.raises(InvalidArgumentError, match="urdf, franka"):
        envelope_of("kuka")


def test_a_start_past_a_velocity_limit_is_stopped_by_the_watchdog_at_once_not_diverged(panda):
    q0 = np.broadcast_to(panda.reference(0.0).q, (2, panda.robot.n)).copy()
    v0 = np.zeros_like(q0)
    v0[1, 2] = 3.0  # joint 3 past its 2.175 rad/s
    kw = dict(duration=0.05, q0=q0, v0=v0, dt=1e-3)
    res = simulate_batch(panda.robot, _metric(panda), panda.reference,
                         envelope=envelope_of("urdf"), **kw)
    assert res.stopped.tolist() == [False, True]
    assert STOP_REASONS[res.stop_reason[1]] == "velocity-limit"
    assert res.stopped_at[1] == 0.0
    assert not res.diverged.any()
    assert res.stop_reasons() == {"velocity-limit": 1}
    free = simulate_batch(panda.robot, _metric(panda), panda.reference, **kw)
    assert not free.stopped.any()


def test_without_a_rate_box_the_law_trips_the_torque_rate_watchdog_from_a_large_error(panda):
    ref0 = panda.reference(0.0)
    q0 = ref0.q + 0.2 * np.array([[1.0, -1, 1, -1, 1, -1, 1]])
    env = dataclasses.replace(envelope_of("franka"), velocity_scale=math.inf)
    res = simulate_batch(panda.robot, _metric(panda), panda.reference, duration=0.2, q0=q0,
                         dt=1e-3, envelope=env)
    assert res.stopped[0] and STOP_REASONS[res.stop_reason[0]] == "torque-rate"
    assert res.stopped_at[0] == pytest.approx(0.049, abs=3e-3)  # 50 periods of limiting


def test_the_metric_forms_rate_box_keeps_every_step_inside_the_robots_rate(panda):
    ref0 = panda.reference(0.0)
    q0 = ref0.q + 0.2 * np.array([[1.0, -1, 1, -1, 1, -1, 1], [-1.0, -1, 1, 1, -1, -1, 1]])
    env = dataclasses.replace(envelope_of("franka"), velocity_scale=math.inf)
    law = _metric(panda, torque_rate=1000.0)
    res = simulate_batch(panda.robot, law, panda.reference, duration=0.3, q0=q0, dt=1e-3,
                         envelope=env, record=True)
    assert not res.stopped.any()
    step = np.abs(np.diff(res.tau, axis=0))
    assert step.max() <= RATE_SHARE * 1000.0 * 1e-3 + 1e-9
    assert res.peak_rate.max() <= RATE_SHARE * 1000.0 + 1e-6
    # the first command starts from the nominal gravity, as the run loop's limiter does
    g0 = Dynamics(panda.nominal).gravity(q0)
    assert np.abs(res.tau[0] - g0).max() <= RATE_SHARE * 1000.0 * 1e-3 + 1e-9
    assert res.saturated.min() > 0  # the box bound: Theorem 1's premise failed there


def test_a_rate_limit_that_is_not_positive_is_a_gain_error(panda):
    with pytest.raises(InvalidGainError, match="torque_rate"):
        _metric(panda, torque_rate=0.0)


def test_the_law_forgets_its_previous_command_on_reset(panda):
    law = _metric(panda, torque_rate=1000.0)
    ref = panda.reference(0.0)
    law.compute_torque(0.0, ref.q + 0.1, ref.v, ref)
    assert law._prev is not None
    law.reset()
    assert law._prev is None


def test_the_verification_set_is_the_box_with_its_corners_and_uniform_draws():
    n, E = 3, 0.5
    q_d0 = np.array([0.1, -0.2, 0.3])
    q, fixed = verify.verification_set(q_d0, E, 4000, seed=1)
    e = q - q_d0
    assert fixed == 2**n + 2 * n
    corners = {tuple(np.sign(x).astype(int)) for x in e[:2**n]}
    assert len(corners) == 2**n and np.allclose(np.abs(e[:2**n]), E)
    assert np.abs(e).max() <= E + 1e-12
    draws = e[fixed:]
    # uniform on the box: per joint, half the draws within E/2, mean 0 (4000 draws: 4 sigma)
    assert np.abs((np.abs(draws) < E / 2).mean(axis=0) - 0.5).max() < 4 * 0.5 / np.sqrt(4000)
    assert np.abs(draws.mean(axis=0)).max() < 4 * E / np.sqrt(3 * 4000)


def test_the_verification_set_is_clipped_to_the_joint_limits():
    q_d0 = np.array([0.0, 0.9])
    q, _ = verify.verification_set(q_d0, 0.5, 100, seed=0, lo=np.array([-1.0, -1.0]),
                                   hi=np.array([1.0, 1.0]))
    assert q[:, 1].max() == 1.0 and q[:, 1].min() == pytest.approx(0.4)


def test_epsilon_takes_the_union_bound_over_the_candidates_verified_on_the_same_draws():
    assert verify.scenario_epsilon(200) == pytest.approx(math.log(1e3) / 200)
    assert verify.scenario_epsilon(200, 1e-3, 3) == pytest.approx(math.log(3e3) / 200)
    assert verify.scenario_epsilon(200, 1e-3, 3) > verify.scenario_epsilon(200)
    assert verify.scenario_epsilon(5) == 1.0  # ln(1e3) > 5 draws: a bound of 1, not 1.38


def test_the_horizon_covers_one_period_of_the_reference_or_its_end():
    sine = Sinusoid(np.zeros(2), 0.2, [2 * np.pi / 4.0, 2 * np.pi / 3.0])
    assert sine.period == pytest.approx(4.0)
    assert verify.verification_horizon(sine, 2.0, 10.0) == pytest.approx(6.0)
    wp = Waypoints([0.0, 2.0, 5.0], [[0.0, 0.0], [0.3, 0.1], [0.0, 0.0]])
    assert verify.verification_horizon(wp, 2.0, 5.0) == pytest.approx(6.0)
    assert verify.verification_horizon(Constant([0.0, 0.0]), 2.0, 5.0) == pytest.approx(3.0)


def test_a_trajectory_that_leaves_its_band_before_the_end_is_not_settled(panda):
    """The settling time is the first time after which the error stays in the band to the
    end: a run that starts on the reference, then is pushed out by a late kick, is settled
    only after the kick, or not at all."""
    from fixedtime_robot.model.disturbances import Disturbance

    class LateKick(Disturbance):
        def __call__(self, t):
            t = np.asarray(t, float)
            return np.where(((t > 0.45) & (t < 0.5))[..., None], 30.0, 0.0) * np.ones(self.n)

    ref0 = panda.reference(0.0)
    law = _metric(panda)
    kw = dict(duration=0.6, q0=ref0.q[None], v0=ref0.v[None], eps=(0.005,))
    quiet = simulate_batch(panda.robot, law, panda.reference, **kw)
    assert quiet.settling[0, 0] == 0.0
    kicked = simulate_batch(panda.robot, law, panda.reference, disturbance=LateKick(7), **kw)
    assert kicked.max_error[0] > 0.005
    assert kicked.settling[0, 0] > 0.45 or np.isnan(kicked.settling[0, 0])


def test_a_verification_states_its_set_envelope_horizon_and_figures(panda):
    run = build_run("panda")
    law = _metric(run, torque_rate=1000.0, K1=1.0, K2=0.5)  # a surface inside the velocities
    v = verify.verify_gains(run, law, 2.0, 0.05, samples=8, envelope=envelope_of("franka"),
                            chattering=1e4, candidates=2)
    assert v["set"]["shape"] == "box" and v["set"]["radius"] == 0.05
    assert v["initial_conditions"] == verify.MAX_CORNERS + 2 * 7 + 8
    assert v["envelope"]["name"] == "franka" and v["envelope"]["torque_rate"] == 1000.0
    assert v["horizon"] == pytest.approx(2.0 + run.reference.period)
    assert v["epsilon"] == pytest.approx(math.log(2e3) / 8)
    assert v["stopped"] == 0 and v["passed"]
    assert v["peak_rate"] <= RATE_SHARE * 1000.0 + 1e-6
    assert 0 < v["chattering"] < 1e4


def test_a_failing_verification_ends_at_its_probes_first_sample_past_T(panda):
    law = _metric(panda, torque_rate=1000.0, K1=1.0, K2=0.5)
    v = verify.verify_gains(panda, law, 0.05, 0.05, samples=4, envelope=envelope_of("franka"))
    assert not v["passed"] and v["unsettled"] > 0
    assert v["initial_conditions"] == verify.PROBE  # the probe: corners only
    assert 0.05 <= v["ended_at"] <= 0.05 + 2 * panda.dt < v["horizon"]


@pytest.mark.parametrize("T", [4.0, 0.05])  # passes (settled by 2.7 s); fails past T
def test_a_verification_that_ends_at_its_first_failure_gives_the_same_verdict(T):
    run = build_run("su2020_2dof", "generic", "fixed-tsmc-metric", duration=1.0)
    law = _metric(run, torque_rate=2000.0)
    kw = dict(samples=4, envelope=envelope_of("urdf", 2000.0))
    fast = verify.verify_gains(run, law, T, 0.05, **kw)
    full = verify.verify_gains(run, law, T, 0.05, fail_fast=False, **kw)
    assert fast["passed"] == full["passed"] == (T == 4.0)
    assert np.isnan(full["ended_at"]) and full["initial_conditions"] == 4 + 2 * 2 + 4
    if fast["passed"]:
        assert np.isnan(fast["ended_at"]) and fast["max_settling"] == full["max_settling"]
        assert fast["initial_conditions"] == full["initial_conditions"]
    else:  # ended at the first sample at or after T with a trajectory outside the band
        assert T <= fast["ended_at"] <= T + 2 * run.dt < full["horizon"]


def test_envelopes_are_registered_by_name():
    assert set(ENVELOPES) >= {"urdf", "franka"}
    assert ENVELOPES["urdf"].torque_rate is None


@pytest.mark.parametrize("argv, message", [
    (["--envelope", "kuka"], "--envelope must be one of urdf, franka"),
    (["--torque-rate", "-5"], "expected a finite number > 0"),
    (["--torque-rate", "1000,1000,1000"], "torque_rate must be one value or 2"),
])
def test_design_refuses_a_bad_envelope_in_one_line(tmp_path, capsys, argv, message):
    from fixedtime_robot.cli import main

    try:
        rc = main(["design", "su2020_2dof", "--T", "3", "--out", str(tmp_path / "c.json"),
                   "--bound-samples", "64", "--no-progress", *argv])
    except SystemExit as exc:  # argparse's own refusal: one usage line and the error
        rc = exc.code
    err = [x for x in capsys.readouterr().err.strip().splitlines()
           if "warning" not in x.lower()]
    assert rc == 2 and message in err[-1]
    assert len([x for x in err if not x.startswith("usage:") and x.strip()
                and not x.startswith(" ")]) == 1
    assert not (tmp_path / "c.json").exists()


def test_a_design_inside_an_envelope_covers_the_start_tolerance_box_and_says_so(tmp_path,
                                                                                 capsys):
    """Inside an envelope the default covered set is the run loop's start tolerance (0.2 rad):
    the file states it, and `run` takes the file's torque-rate limit."""
    from fixedtime_robot.cli import main
    from fixedtime_robot.controllers.controller_file import ControllerFile

    out = tmp_path / "c.json"
    assert main(["design", "su2020_2dof", "--law", "fixed-tsmc-metric", "--T", "3", "--out",
                 str(out), "--bound-samples", "64", "--no-progress", "--torque-rate", "2000",
                 "--verify-samples", "20"]) == 0
    d = ControllerFile.load(out).design
    assert d["verified_set"]["radius"] == 0.2 and d["max_initial_error"] == 0.2
    assert d["envelope"]["torque_rate"] == 2000.0
    assert d["peak_rate"] <= 2000.0 + 1e-6  # the limiter let nothing faster through
    assert "|e_i(0)| <= 0.2 rad" in d["summary"] and "torque rate <= 2000 N m/s" in d["summary"]
