"""The implicit friction (fixedtime_robot.sim.friction): exact stiction, breakaway, dissipation,
agreement with a stiff smooth reference, batches, and no substeps needed on any arm."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pinocchio as pin
import pytest

from fixedtime_robot.controllers.base import Controller
from fixedtime_robot.exceptions import InvalidArgumentError
from fixedtime_robot.model.catalogue import BUNDLED_ROBOTS
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.sim.batch import simulate_batch
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.friction import implicit_friction
from fixedtime_robot.sim.realism import PROFILES, Realism
from fixedtime_robot.sim.results import SimulationResult
from fixedtime_robot.sim.sensing import start_realism
from fixedtime_robot.sim.simulator import rk4_hold, simulate
from fixedtime_robot.trajectories import Constant

H = 1e-3


class Torque(Controller):
    """An open-loop torque: ``tau(t)`` whatever the state."""

    name = "torque"

    def __init__(self, nominal, tau):
        super().__init__(nominal)
        self.tau = tau

    def compute_torque(self, t, q, v, ref):
        self.s = np.zeros_like(q)
        return np.broadcast_to(np.asarray(self.tau(t), float), np.shape(q)).copy()


def one_joint(inertia: float) -> Dynamics:
    """A hinge about z carrying ``inertia`` [kg m^2], no gravity."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRZ(), pin.SE3.Identity(), "hinge")
    model.appendBodyToJoint(j, pin.Inertia(1.0, np.zeros(3), np.eye(3) * inertia),
                            pin.SE3.Identity())
    model.gravity.linear = np.zeros(3)
    return Dynamics(model)


def run_torque(plant, tau, q0, duration, realism, v0=None):
    dyn = plant if isinstance(plant, Dynamics) else Dynamics(plant.model)
    return simulate(plant, Torque(dyn, tau), Constant(np.asarray(q0, float)), duration=duration,
                    q0=q0, v0=v0, realism=realism, tau_max=np.inf)


# ------------------------------------------------------------------ stiction
def test_a_joint_held_below_its_coulomb_level_never_moves_gravity_off():
    model = pin.Model(load_robot("su2020_2dof").model)
    model.gravity.linear = np.zeros(3)
    q0 = np.array([0.3, -0.4])
    res = run_torque(Dynamics(model), lambda t: [0.9, -0.7], q0, 1.0,
                     Realism(coulomb=1.0, viscous=0.5))
    assert np.all(res.v == 0.0)  # exactly, at every sample
    assert np.all(res.q == q0)
    # the friction carries the whole torque (to the O(h^2) Coriolis of RK4's stage velocities)
    np.testing.assert_allclose(res.tau_friction[:-1], [[0.9, -0.7]] * 1000, rtol=1e-8)


def test_an_arm_held_against_gravity_within_the_coulomb_level_stays_exactly_still():
    robot = load_robot("su2020_2dof")  # vertical plane: g(q) ~ 20 N m at joint 1
    q0 = np.array([0.4, 0.5])
    g0 = Dynamics(robot.model).gravity(q0)
    res = run_torque(robot, lambda t: g0 + [0.8, -0.8], q0, 1.0, Realism(coulomb=1.0))
    assert np.all(res.v == 0.0) and np.all(res.q == q0)
    # 0.2 N m short of holding it: it falls
    slips = run_torque(robot, lambda t: g0 + [1.2, 0.0], q0, 0.2, Realism(coulomb=1.0))
    assert np.abs(slips.v[-1, 0]) > 1e-3 and slips.q[-1, 0] > q0[0]


def test_a_joint_at_rest_at_both_ends_keeps_q_where_the_formula_alone_drifts_h2_a1_a4_12():
    robot = load_robot("su2020_2dof")
    dyn = Dynamics(robot.model)
    q, v = np.array([0.4, 0.5]), np.zeros(2)
    tau = dyn.gravity(q) + [0.5, -0.3]
    fwd = dyn.forward_dynamics
    a1 = fwd(q, v, tau)  # the RK4 stages by hand
    q2, v2 = q + 0.5 * H * v, v + 0.5 * H * a1
    a2 = fwd(q2, v2, tau)
    q3, v3 = q + 0.5 * H * v2, v + 0.5 * H * a2
    a3 = fwd(q3, v3, tau)
    a4 = fwd(q + H * v3, v + H * a3, tau)
    q_f, v_f = rk4_hold(fwd, q, v, tau, H, 1)
    out = implicit_friction(dyn.mass_matrix(q_f), H, q, v, q_f, v_f, 0.0, 1.0)
    assert np.all(out.v == 0.0) and np.all(out.q == q)  # held: bit for bit
    drift = q_f + 0.5 * H * (out.v - v_f) - q  # q+ = q_f + h/2 (v+ - v_f) alone
    np.testing.assert_allclose(drift, H**2 / 12 * (a1 - a4), rtol=0, atol=1e-16)  # roundoff
    assert 1e-15 < np.abs(drift).max() < 1e-14  # O(h^3): 2e-15 rad a period here
    # one joint under a constant torque without gravity: a1 = a4, the formula is exact
    hinge = one_joint(0.02)
    q_f, v_f = rk4_hold(hinge.forward_dynamics, np.zeros(1), np.zeros(1), np.array([0.5]), H, 1)
    out = implicit_friction(hinge.mass_matrix(q_f), H, np.zeros(1), np.full(1, 1e-300), q_f,
                            v_f, 0.0, 1.0)  # v != 0: the formula, not the held rule
    assert out.v[0] == 0.0 and abs(out.q[0]) <= 1e-20  # roundoff of q_f = 1.25e-5 rad


# ------------------------------------------------------------------ breakaway
def test_above_coulomb_one_joint_accelerates_at_tau_minus_fc_minus_b_v_over_i_to_o_h():
    inertia, B, Fc, tau = 0.01, 0.5, 1.0, 3.0
    res = run_torque(one_joint(inertia), lambda t: [tau], [0.0], 0.5,
                     Realism(viscous=B, coulomb=Fc))
    v = res.v[:, 0]
    a = np.diff(v) / H
    # backward Euler: exact at the period's end velocity (RK4 is exact without gravity)
    np.testing.assert_allclose(a, (tau - Fc - B * v[1:]) / inertia, rtol=1e-9, atol=1e-8)
    # at the start velocity the error is (B / I) h |a|: O(h)
    err = np.abs(a - (tau - Fc - B * v[:-1]) / inertia)
    assert np.all(err <= B / inertia * H * np.abs(a) * (1 + 1e-6) + 1e-9)
    assert err.max() == pytest.approx(B / inertia * H * a[0], rel=1e-6)  # 10 rad/s^2 at first
    # against v(t) = v_inf (1 - exp(-lam t)), lam = B/I: backward Euler's first-order error,
    # at most (lam h / 2) v_inf max(lam t exp(-lam t)) = lam h v_inf / (2 e) = 0.0368 rad/s
    lam, v_inf = B / inertia, (tau - Fc) / B
    exact = v_inf * (1 - np.exp(-lam * res.t))
    assert np.abs(v - exact).max() == pytest.approx(lam * H * v_inf / (2 * np.e), rel=0.05)
    # the recorded friction torque is B v+ + Fc on the sliding joint
    np.testing.assert_allclose(res.tau_friction[:-1, 0], B * v[1:] + Fc, rtol=1e-9)


def test_a_ramped_torque_breaks_the_joint_away_within_one_period_of_tau_equal_fc():
    slope, Fc = 2.0, 1.0  # N m/s: tau = Fc at t = 0.5 s
    res = run_torque(one_joint(0.01), lambda t: [slope * t], [0.0], 1.0, Realism(coulomb=Fc))
    moving = np.flatnonzero(res.v[:, 0] != 0.0)
    assert np.all(res.q[: moving[0], 0] == 0.0)
    # the torque held over [t_k, t_k+1) is 2 t_k: the first period with 2 t_k > 1 N m
    assert res.t[moving[0] - 1] == pytest.approx(Fc / slope + H, abs=1e-12)
    assert np.all(res.v[moving[0]:, 0] > 0)


# ------------------------------------------------------------------ the step itself
def test_the_step_dissipates_and_satisfies_the_optimality_conditions_on_panda(rng):
    robot = load_robot("panda")
    dyn = Dynamics(robot.model)
    lo, hi = robot.position_limits
    B, Fc = np.full(7, 0.5), np.linspace(0.2, 2.0, 7)
    mixed = 0
    for _ in range(200):
        q_f = rng.uniform(lo, hi)
        v_f = rng.normal(size=7) * rng.choice([1e-3, 1e-2, 0.1, 1.0])
        M = dyn.mass_matrix(q_f)
        out = implicit_friction(M, H, q_f, v_f, q_f, v_f, B, Fc)
        assert 0 < out.sweeps < 1000
        vp, dv = out.v, v_f - out.v
        loss = 0.5 * v_f @ M @ v_f - 0.5 * vp @ M @ vp
        bound = 0.5 * dv @ M @ dv + H * (vp @ (B * vp) + Fc @ np.abs(vp))
        assert loss >= bound * (1 - 1e-9) - 1e-15 and loss >= 0
        f = M @ dv / H  # the friction torque: B v + Fc sgn(v), |f| <= Fc where stuck
        np.testing.assert_allclose(out.tau, f, rtol=1e-9, atol=1e-9)
        slide = vp != 0
        np.testing.assert_allclose(f[slide], (B * vp + Fc * np.sign(vp))[slide], rtol=1e-8,
                                   atol=1e-9)
        assert np.all(np.abs(f[~slide]) <= Fc[~slide] * (1 + 1e-9))
        mixed += 0 < slide.sum() < 7
    assert mixed > 50  # stuck and sliding joints together, coupled through M


def test_the_step_does_not_modify_its_inputs_and_refuses_bad_shapes():
    dyn = one_joint(0.1)
    q, v, q_f, v_f = (np.array([x]) for x in (0.1, 0.2, 0.3, 0.4))
    M = dyn.mass_matrix(q_f)
    copies = [x.copy() for x in (M, q, v, q_f, v_f)]
    implicit_friction(M, H, q, v, q_f, v_f, 0.5, 1.0)
    assert all(np.array_equal(a, b) for a, b in zip(copies, (M, q, v, q_f, v_f)))
    with pytest.raises(InvalidArgumentError, match="share one shape"):
        implicit_friction(M, H, q, v, np.zeros(2), v_f, 0.5, 1.0)
    with pytest.raises(InvalidArgumentError, match=">= 0"):
        implicit_friction(M, H, q, v, q_f, v_f, 0.5, -1.0)
    with pytest.raises(InvalidArgumentError, match="h must be > 0"):
        implicit_friction(M, 0.0, q, v, q_f, v_f, 0.5, 1.0)


# ------------------------------------------------------------------ against a stiff reference
def test_the_implicit_model_at_1_ms_agrees_with_the_smooth_model_as_v_s_goes_to_zero():
    run = build_run("su2020_2dof", "paper-X", "fixed-tsmc", duration=1.0)
    friction = dict(viscous=0.5, coulomb=5.0)
    none = run.simulate()
    implicit = run.simulate(realism=Realism(**friction))
    assert implicit.meta["substeps"] == 1

    def smooth(v_s, substeps):
        return run.simulate(substeps=substeps, realism=Realism(
            **friction, coulomb_velocity=v_s, friction_model="smooth")).q

    ref1, ref2 = smooth(1e-4, 16), smooth(5e-5, 32)  # RK4 converged: 4e-13 rad from 64 steps
    effect = np.abs(ref2 - none.q).max()  # what the friction changes: 5.0e-5 rad
    d1, d2 = np.abs(implicit.q - ref1).max(), np.abs(implicit.q - ref2).max()
    limit = np.abs(implicit.q - (2 * ref2 - ref1)).max()  # Richardson: v_s -> 0
    # measured: d1 = 4.5e-6 (9% of the effect), d2 = 2.5e-6, limit 5.4e-7 (1.1%)
    assert d2 < 0.65 * d1
    assert d1 < 0.15 * effect and limit < 0.03 * effect
    # today's smooth lab (v_s = 0.05) misses most of it: 92% of the effect
    lab_like = run.simulate(realism=Realism(**friction, friction_model="smooth")).q
    assert np.abs(lab_like - ref2).max() > 0.5 * effect


def test_the_smooth_model_is_todays_tanh_inside_the_rk4_bit_for_bit():
    model = pin.Model(load_robot("su2020_2dof").model)
    model.gravity.linear = np.zeros(3)
    dyn = Dynamics(model)
    B, Fc, vs = 0.5, 1.0, 0.05
    res = run_torque(dyn, lambda t: [2.0, -1.5], [0.1, 0.2], 0.2,
                     Realism(viscous=B, coulomb=Fc, friction_model="smooth"), v0=[0.3, -0.1])
    assert res.tau_friction is None
    q, v = res.q[0], res.v[0]
    for k in range(res.t.size - 1):
        q, v = rk4_hold(lambda q, v, u: dyn.forward_dynamics(q, v, u - (B * v + Fc * np.tanh(
            v / vs))), q, v, np.array([2.0, -1.5]), H, 1)
        assert np.array_equal(q, res.q[k + 1]) and np.array_equal(v, res.v[k + 1])


# ------------------------------------------------------------------ batches
def test_the_batch_rows_equal_single_runs_with_a_friction_per_trajectory(rng):
    run = build_run("panda", duration=0.3, realism="lab")
    q0 = run.q0 + rng.normal(size=(3, 7)) * 0.05
    rows = [dataclasses.replace(PROFILES["lab"], coulomb=c) for c in (0.5, 1.0, 2.0)]
    batch = simulate_batch(run.robot, run.controller, run.reference, duration=0.3, q0=q0,
                           tau_max=run.tau_max, record=True, realism=rows)
    for i in range(3):
        one = simulate(run.robot, run.controller, run.reference, duration=0.3, q0=q0[i],
                       tau_max=run.tau_max, realism=rows[i])
        np.testing.assert_allclose(batch.q[:, i], one.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(batch.tau[:, i], one.tau, rtol=0, atol=1e-9)
        assert (one.v == 0).any()  # some joint stuck on the way


def test_friction_step_on_batch_rows_uses_each_rows_own_friction(rng):
    robot = load_robot("panda")
    dyn = Dynamics(robot.model)
    rows = [Realism(viscous=b, coulomb=c) for b, c in ((0.1, 0.3), (0.5, 1.0), (0.2, 2.0))]
    q, v = rng.normal(size=(3, 7)) * 0.5, rng.normal(size=(3, 7)) * 0.05
    rs = start_realism(rows, 7, H, model=robot.model, batch=3)
    rs.plant(dyn)
    q_f, v_f = rk4_hold(dyn.forward_dynamics, q, v, np.zeros((3, 7)), H, 1)
    idx = np.array([2, 0])
    got_q, got_v = rs.friction_step(q[idx], v[idx], q_f[idx], v_f[idx], idx)
    for j, i in enumerate(idx):
        one = implicit_friction(dyn.mass_matrix(q_f[i]), H, q[i], v[i], q_f[i], v_f[i],
                                rows[i].viscous, rows[i].coulomb)
        assert np.array_equal(got_q[j], one.q) and np.array_equal(got_v[j], one.v)
    assert np.array_equal(rs.tau_friction[1], implicit_friction(
        dyn.mass_matrix(q_f[0]), H, q[0], v[0], q_f[0], v_f[0], 0.1, 0.3).tau)


# ------------------------------------------------------------------ the parameter
def test_friction_model_is_checked_described_and_the_implicit_plant_is_frictionless():
    with pytest.raises(InvalidArgumentError) as err:
        Realism(friction_model="stiff")
    assert str(err.value) == "realism: friction_model must be one of implicit, smooth, got 'stiff'"
    assert Realism().friction_model == "implicit" == PROFILES["lab"].friction_model
    assert "coulomb_velocity" not in PROFILES["industrial"].describe()
    smooth = dataclasses.replace(PROFILES["industrial"], friction_model="smooth")
    assert "friction_model=smooth" in smooth.describe() and "coulomb_velocity=0.2" in \
        smooth.describe()
    assert Realism.from_dict({"profile": "lab", "friction_model": "smooth"}).to_dict()[
        "friction_model"] == "smooth"
    robot = load_robot("panda")
    dyn = Dynamics(robot.model)
    rs = start_realism("lab", 7, H, model=robot.model, tau_max=robot.effort_limit)
    _, fwd = rs.plant(dyn)
    q, v, tau = np.full(7, 0.2), np.full(7, 0.5), np.ones(7)
    assert rs.implicit and np.array_equal(fwd(q, v, tau), dyn.forward_dynamics(q, v, tau))


def test_tau_friction_is_saved_and_loaded_with_the_result(tmp_path):
    res = run_torque(one_joint(0.01), lambda t: [3.0], [0.0], 0.05, Realism(coulomb=1.0))
    assert np.isnan(res.tau_friction[-1]).all()  # no period after the last sample
    res.save(tmp_path)
    back = SimulationResult.load(tmp_path)
    np.testing.assert_array_equal(back.tau_friction, res.tau_friction)


# ------------------------------------------------------------------ every arm, substeps = 1
@pytest.mark.parametrize("robot", [*BUNDLED_ROBOTS, "kinova"])
def test_lab_and_industrial_start_with_substeps_1_and_a_half_second_run_stays_finite(robot):
    for profile in ("lab", "industrial"):
        run = build_run(robot, duration=0.5, realism=profile)
        assert run.substeps == 1 and run.realism.friction_model == "implicit"
        # the DAC spans +-tau_max: an arm without effort limits gets finite ones
        lim = {} if np.all(np.isfinite(run.tau_max)) else {"tau_max": np.full(run.robot.n, 50.0)}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # URDF velocity limits passed on some arms
            res = run.simulate(**lim)
        assert res.ok, (robot, profile, res.message)
        assert np.all(np.isfinite(res.q)) and np.all(np.isfinite(res.v))
        assert np.all(np.isfinite(res.tau_friction[:-1]))
