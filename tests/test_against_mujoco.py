"""The plant checked against an independent engine: MuJoCo, compiled from the same URDF.

Runs with the optional extra (``pip install -e ".[bench]"``, installed in CI) and is skipped
without it. :func:`fixedtime_robot.model.mujoco_plant.mujoco_model` builds the MuJoCo model; its
docstring lists what MuJoCo's URDF import changes by default and how each change is undone:
joint damping and friction (set to 0), joint limits (disabled, with contacts and all
constraints), gravity 9.81 (set to the Pinocchio model's, 9.8 on the paper's arm), rotor inertia
(ignored by MuJoCo: Pinocchio's ``model.armature`` is copied into ``dof_armature``), fixed links
fused (``fusestatic`` kept on, as Pinocchio also merges them; Panda's locked fingers become
fixed joints), and its refusal of the paper's zero-inertia point masses, handled with
``<compiler boundinertia="1e-14">``. That bound moves every entry of M(q) by at most
``nbody * 1e-14`` kg m^2, which the first test asserts is below 1e-13 of M, inside the 1e-12
tolerance.

Panda and UR5 have no rotor inertia in their URDFs, so they are loaded with a seeded,
per-joint armature to exercise the copy; the paper's arm keeps its 5 kg m^2 rotors.
"""

from __future__ import annotations

import numpy as np
import pytest

from fixedtime_robot.controllers.registry import make_controller
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.model.uncertainty import perturb_model
from fixedtime_robot.sim.simulator import simulate
from fixedtime_robot.trajectories import Sinusoid

mujoco = pytest.importorskip("mujoco")

from fixedtime_robot.model.mujoco_plant import mass_matrix, mujoco_model  # noqa: E402

ARMS = ("panda", "ur5", "su2020_2dof")
BOUND_INERTIA = 1e-14  # [kg m^2], mujoco_model's default


def _robot(name: str):
    if name == "su2020_2dof":
        return load_robot(name)
    n = {"panda": 7, "ur5": 6}[name]
    return load_robot(name, armature=np.random.default_rng(1).uniform(0.05, 0.5, n).tolist())


@pytest.fixture(scope="module", params=ARMS)
def pair(request):
    robot = _robot(request.param)
    return robot, mujoco_model(robot, dt=1e-3)


def _states(robot, count: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    lo, hi = robot.position_limits
    for _ in range(count):
        yield rng.uniform(lo, hi), rng.normal(0.0, 2.0, robot.n)


def test_mujoco_keeps_the_rotor_inertia_and_gravity_and_drops_damping(pair):
    robot, m = pair
    np.testing.assert_array_equal(m.dof_armature, robot.armature)
    np.testing.assert_array_equal(m.opt.gravity, robot.gravity)
    assert not np.any(m.dof_damping) and not np.any(m.dof_frictionloss)
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    if robot.name == "su2020_2dof":
        assert m.opt.gravity[2] == -9.8 and np.all(m.dof_armature == 5.0)


def test_mass_matrix_and_bias_forces_agree_with_pinocchio_to_1e_12(pair):
    robot, m = pair
    d = mujoco.MjData(m)
    dyn = Dynamics(robot.model)
    worst_M = worst_b = 0.0
    for q, v in _states(robot, 20):
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        M_pin, b_pin = dyn.mass_matrix(q), dyn.nle(q, v)  # b = C(q, v) v + g(q)
        M_err = np.abs(mass_matrix(m, d) - M_pin).max() / np.abs(M_pin).max()
        b_err = np.abs(d.qfrc_bias - b_pin).max() / np.abs(b_pin).max()
        worst_M, worst_b = max(worst_M, M_err), max(worst_b, b_err)
        # boundinertia's largest possible change of M, relative: far inside the tolerance.
        assert m.nbody * BOUND_INERTIA / np.abs(M_pin).max() < 1e-13
    assert worst_M < 1e-12, f"{robot.name}: M differs by {worst_M:.3g} relative"
    assert worst_b < 1e-12, f"{robot.name}: C v + g differs by {worst_b:.3g} relative"


def test_gravity_alone_agrees_so_the_bias_check_sees_gravity(pair):
    robot, m = pair
    d = mujoco.MjData(m)
    dyn = Dynamics(robot.model)
    for q, _ in _states(robot, 5, seed=3):
        d.qpos[:], d.qvel[:] = q, 0.0
        mujoco.mj_forward(m, d)
        g = dyn.gravity(q)
        assert np.abs(g).max() > 1.0  # gravity is really there
        np.testing.assert_allclose(d.qfrc_bias, g, rtol=0, atol=1e-12 * np.abs(g).max())


def test_an_open_loop_replay_of_a_closed_loop_torque_sequence_agrees_to_1e_9_rad(pair):
    robot, m = pair
    dt, duration = 1e-3, 0.5
    lo, hi = robot.position_limits
    ref = Sinusoid.inside_limits(lo, hi, fraction=0.3, max_amplitude=0.4, period=1.0)
    ctrl = make_controller("computed-torque", Dynamics(perturb_model(robot.model,
                                                                     mass_scale=0.8)))
    q0 = np.clip(ref(0.0).q + 0.1, lo, hi)
    res = simulate(robot, ctrl, ref, duration=duration, q0=q0, dt=dt)
    assert res.ok
    assert np.abs(np.diff(res.tau, axis=0)).max() > 1e-3  # a torque that really varies
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = res.q[0], res.v[0]
    q_mj = np.empty_like(res.q)
    q_mj[0] = d.qpos
    for k in range(res.t.size - 1):
        d.qfrc_applied[:] = res.tau[k]  # held over the step, as the simulator holds it
        mujoco.mj_step(m, d)
        q_mj[k + 1] = d.qpos
    assert np.ptp(res.q, axis=0).max() > 0.05  # the arm really moved
    err = np.abs(q_mj - res.q).max()
    assert err < 1e-9, f"{robot.name}: the replays differ by {err:.3g} rad over {duration} s"
