"""computed-torque-integral: the integral action removes the steady error a mass mismatch leaves."""

from __future__ import annotations

import numpy as np
import pytest

from fixedtime_robot.controllers.registry import CONTROLLERS
from fixedtime_robot.sim.build import build_run


@pytest.fixture(scope="module")
def panda_runs():
    out = {}
    for law in ("computed-torque", "computed-torque-integral"):
        out[law] = build_run("panda", None, law, bound_samples=128, duration=3.0).simulate()
    return out


def test_integral_action_tracks_panda_to_2e_3_rad_ten_times_better_than_pd(panda_runs):
    ct, cti = panda_runs["computed-torque"], panda_runs["computed-torque-integral"]
    assert cti.ok and cti.metrics.rms_after <= 2e-3
    assert cti.metrics.saturated_after == 0
    assert cti.metrics.rms_after < ct.metrics.rms_after / 10


def test_its_gains_are_critically_damped_poles_at_omega_from_the_period():
    run = build_run("su2020_2dof", "paper-A", "computed-torque-integral", dt=2e-3)
    c = run.controller
    omega = 0.03 / 2e-3  # the torque cap binds; the 2 ms hold allows ~130 rad/s
    assert np.allclose(c.Kd, 3 * omega) and np.allclose(c.Kp, 3 * omega ** 2)
    assert np.allclose(c.Ki, omega ** 3)
    assert "computed-torque-integral" in CONTROLLERS


def test_the_integral_state_is_clamped_and_cleared_by_reset():
    from fixedtime_robot.trajectories import Reference

    run = build_run("su2020_2dof", "paper-A", "computed-torque-integral")
    c = run.controller
    ref = Reference(np.zeros(2), np.zeros(2), np.zeros(2))
    for k in range(2000):
        c.compute_torque(k * 1e-3, np.array([0.04, -0.04]), np.zeros(2), ref)
    assert np.allclose(np.abs(c._z), c.z_max)  # 2 s x 0.04 rad > z_max: clamped
    c.reset()
    for k in range(100):  # a large error does not wind the integrator up
        c.compute_torque(k * 1e-3, np.array([1.0, -1.0]), np.zeros(2), ref)
    assert np.allclose(c._z, 0.0)
    c.reset()
    tau0 = c.compute_torque(0.0, np.array([1.0, -1.0]), np.zeros(2), ref)
    assert np.allclose(c._z, 0.0) and np.all(np.isfinite(tau0))
