"""The closed loop: the paper's runs A and B, divergence handling, results and metrics."""

from __future__ import annotations

import numpy as np
import pytest

from fixedtime_robot.controllers.base import Controller
from fixedtime_robot.controllers.registry import make_controller
from fixedtime_robot.exceptions import InvalidArgumentError, ResultNotFoundError
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.metrics import chattering_index, settling_time
from fixedtime_robot.sim.results import ARRAYS, SimulationResult
from fixedtime_robot.sim.simulator import simulate
from fixedtime_robot.trajectories import Constant, ExperimentX, PaperSine72, PaperStep65, Sinusoid


@pytest.fixture(scope="module")
def run_a():
    return build_run("su2020_2dof", "paper-A").simulate()


@pytest.fixture(scope="module")
def run_b():
    return build_run("su2020_2dof", "paper-B").simulate()


def test_run_a_enters_1e_2_within_1_5_s_and_stays(run_a):
    assert run_a.ok
    t_settle = run_a.metrics.settling[1e-2]
    assert t_settle <= 1.5
    assert np.all(run_a.error_norm[run_a.t >= t_settle] <= 1e-2)


def test_run_a_error_at_5_s_is_below_1e_3(run_a):
    assert run_a.t[-1] == pytest.approx(5.0)
    assert run_a.error_norm[-1] <= 1e-3


def test_run_a_applied_torques_stay_within_the_limits(run_a):
    assert np.all(np.abs(run_a.tau) <= np.array([100.0, 50.0]) + 1e-12)
    # the discontinuous law asks for more at times: saturation is what enforces the limits
    assert run_a.metrics.saturated_fraction > 0


def test_run_b_tracks_like_run_a_with_100x_less_chattering(run_a, run_b):
    assert run_b.metrics.settling[1e-2] <= 1.5
    assert run_b.error_norm[-1] <= 1e-3
    assert np.all(np.abs(run_b.tau) <= np.array([100.0, 50.0]))
    ratio = run_a.metrics.chattering / run_b.metrics.chattering
    assert ratio >= 100, ratio


def test_saving_and_loading_gives_back_the_same_result(run_a, tmp_path):
    run_a.save(tmp_path)
    back = SimulationResult.load(tmp_path)
    for k in ARRAYS:
        np.testing.assert_array_equal(getattr(back, k), getattr(run_a, k))
        if k != "t":
            assert getattr(back, k).shape == (run_a.t.size, 2)
    assert back.status == run_a.status
    assert back.meta["controller"] == "fixed-tsmc"
    assert back.meta["gains"]["K0"] == [2.0, 2.0]
    assert back.meta["scenario"] == "paper-A"
    assert back.meta["bounds"]["b0"] == 12.0
    assert back.metrics.settling == run_a.metrics.settling


def test_loading_a_directory_without_a_result_is_a_clear_error(tmp_path):
    with pytest.raises(ResultNotFoundError, match="no result in .*expected result.npz"):
        SimulationResult.load(tmp_path)


def test_a_diverging_run_stops_says_so_and_keeps_its_samples(paper_robot, tmp_path):
    # Computed torque with a huge gain on an unsaturated plant: the 1 ms hold goes unstable.
    ctrl = make_controller("computed-torque", Dynamics(paper_robot.model), Kp=1e8, Kd=1e5)
    res = simulate(paper_robot, ctrl, PaperStep65(), duration=2.0, q0=[1.0, 1.5],
                   tau_max=np.inf)
    assert res.status == "diverged"
    assert "non-finite" in res.message
    assert 1 < res.t.size < 2001
    assert np.all(np.isfinite(res.q))
    res.save(tmp_path)
    back = SimulationResult.load(tmp_path)
    assert back.status == "diverged" and back.t.size == res.t.size


def test_an_error_past_the_user_bound_stops_the_run(paper_robot):
    ctrl = make_controller("computed-torque", Dynamics(paper_robot.model), Kp=1e8, Kd=1e5)
    res = simulate(paper_robot, ctrl, PaperStep65(), duration=2.0, q0=[1.0, 1.5],
                   tau_max=np.inf, error_bound=5.0)
    assert res.status == "error-bound"
    assert "exceeded the error bound 5" in res.message
    assert np.all(res.error_norm <= 5.0)


def test_substeps_converge_to_the_same_trajectory(paper_robot, paper_nominal_dyn):
    kw = dict(m1=0.09, m2=0.2, b0=12.0, b2=2.8, phi=0.005)
    a = simulate(paper_robot, make_controller("fixed-tsmc", paper_nominal_dyn, **kw),
                 PaperStep65(), duration=1.0, q0=[1.0, 1.5], substeps=1)
    b = simulate(paper_robot, make_controller("fixed-tsmc", paper_nominal_dyn, **kw),
                 PaperStep65(), duration=1.0, q0=[1.0, 1.5], substeps=4)
    assert np.max(np.abs(a.q - b.q)) < 1e-6


class GravityHold(Controller):
    """A minimal law: the exact gravity torque."""

    name = "gravity-hold"

    def compute_torque(self, t, q, v, ref):
        self.s = np.zeros_like(q)
        return self.nominal.gravity(q)


def test_holding_the_exact_gravity_torque_keeps_the_arm_still(paper_robot):
    res = simulate(paper_robot, GravityHold(Dynamics(paper_robot.model)), Constant([0.3, 0.2]),
                   duration=1.0, q0=[0.3, 0.2])
    assert np.max(np.abs(res.e)) < 1e-9


@pytest.mark.parametrize(("bad", "message"), [
    (dict(dt=0.0), r"dt \(control period\) must be > 0 s, got 0.0"),
    (dict(duration=1e-4), r"duration must be >= dt"),
    (dict(substeps=0), r"substeps must be an integer in \[1, 10000\]"),
    (dict(q0=[1.0]), r"q0 and v0 must have 2 entries"),
    (dict(tau_max=-1.0), r"torque limits must be > 0"),
])
def test_bad_simulation_arguments_are_rejected(bad, message, paper_robot, paper_nominal_dyn):
    ctrl = make_controller("computed-torque", paper_nominal_dyn)
    kw = dict(duration=1.0, q0=[1.0, 1.5]) | bad
    with pytest.raises(InvalidArgumentError, match=message):
        simulate(paper_robot, ctrl, PaperStep65(), **kw)


# ----------------------------------------------------------------------------- references
@pytest.mark.parametrize("ref", [PaperStep65(), PaperSine72(), ExperimentX(),
                                 Sinusoid([0.1, -0.2, 0.3], [0.2, 0.1, 0.3], [1.0, 2.0, 0.5],
                                          [0.0, 0.5, 1.0])])
def test_reference_derivatives_are_exact(ref):
    t = np.linspace(0.1, 8.0, 200)
    h = 1e-5
    r, rp, rm = ref(t), ref(t + h), ref(t - h)
    np.testing.assert_allclose((rp.q - rm.q) / (2 * h), r.v, atol=1e-7)
    np.testing.assert_allclose((rp.v - rm.v) / (2 * h), r.a, atol=1e-6)
    single = ref(t[3])
    np.testing.assert_allclose(single.q, r.q[3])


def test_generic_reference_stays_inside_the_joint_limits():
    lo, hi = np.array([-2.0, 0.0, -0.1]), np.array([2.0, 3.0, 0.1])
    ref = Sinusoid.inside_limits(lo, hi)
    q = ref(np.linspace(0, 30, 3000)).q
    assert np.all(q > lo) and np.all(q < hi)


# ----------------------------------------------------------------------------- metrics
def test_settling_time_is_the_last_entry_into_the_band():
    t = np.arange(10.0)
    err = np.array([5, 0.5, 0.05, 0.5, 0.05, 0.01, 0.01, 0.01, 0.01, 0.01])
    assert settling_time(t, err, 0.1) == 4.0
    assert settling_time(t, err, 1.0) == 1.0
    assert np.isnan(settling_time(t, err, 1e-3))
    assert np.isnan(settling_time(t, np.append(err[:-1], np.nan), 0.1))


def test_chattering_index_is_total_variation_per_second():
    t = np.linspace(0, 2, 5)
    tau = np.array([[0, 0], [1, 0], [0, 0], [1, 0], [0, 2]], dtype=float)
    assert chattering_index(t, tau) == pytest.approx((4 + 2) / 2.0)
