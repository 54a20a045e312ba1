"""Friction-dominated joints: the nominal friction at the surface's reference velocity instead of
the disturbance observer (fixedtime_robot/design/profile.py, friction_feedforward.py, issue 30)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest

from fixedtime_robot.controllers.controller_file import ControllerFile
from fixedtime_robot.controllers.friction_feedforward import FrictionFeedforward
from fixedtime_robot.design.profile import (
    OBSERVER_COUPLED,
    OBSERVER_LAG,
    bench_additions,
    compensation_of,
    coupling_groups,
    friction_dominated,
    observer_for,
    observer_of_run,
    reference_speeds,
)
from fixedtime_robot.exceptions import InvalidArgumentError
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.realism import PROFILES, Realism
from fixedtime_robot.trajectories import Constant, Reference
from tests.fuzz_inputs import base_documents
from tests.test_controller_schema import write

ARM = "su2020_2dof"
B_HAT, FC_HAT, V_EPS = np.array([0.3, 0.1]), np.array([0.5, 0.2]), 0.01


@pytest.fixture(scope="module")
def law():
    return build_run(ARM, "generic", "fixed-tsmc-metric", duration=2.0).controller


def test_the_laws_reference_velocity_is_the_reference_less_the_surface_terms(law):
    rng = np.random.default_rng(1)
    q, v = rng.uniform(-1, 1, size=2), rng.normal(size=2)
    ref = Reference(q - np.array([0.3, -0.2]), rng.normal(size=2), rng.normal(size=2))
    e = q - ref.q  # far from 0: S_alpha(e) is sig^alpha(e) there
    expected = (ref.v - law.K1 * np.sign(e) * np.abs(e) ** law.alpha
                - law.K2 * np.sign(e) * np.abs(e) ** law.beta)
    qr = law.reference_velocity(*law.rows(q, v, ref))
    assert np.allclose(qr, expected, rtol=1e-9, atol=1e-12)
    Q, V = np.stack([q, q + 0.1]), np.stack([v, -v])
    rows = law.reference_velocity(*law.rows(Q, V, ref))
    assert np.allclose(rows[0], qr, atol=1e-12)
    assert np.allclose(rows[1] - rows[0], law.reference_velocity(*law.rows(Q[1], V[1], ref))
                       - qr, atol=1e-12)


def test_at_the_surface_the_coulomb_term_pushes_against_the_error_where_the_reference_rests(law):
    """With the reference at rest the reference's velocity gives no friction torque at all; at
    the surface's q_r the model is B q_r + F_c tanh(q_r / v_eps), against the error."""
    q, v = np.array([0.4, -0.3]), np.zeros(2)
    ref = Reference(np.array([0.6, -0.5]), np.zeros(2), np.zeros(2))  # e = (-0.2, +0.2)
    at_ref = FrictionFeedforward(law, B_HAT, FC_HAT, velocity=V_EPS)
    at_surface = FrictionFeedforward(law, B_HAT, FC_HAT, velocity=V_EPS, at="surface")
    base = law.compute_torque(0.0, q, v, ref)
    assert np.allclose(at_ref.compute_torque(0.0, q, v, ref) - base, 0.0, atol=1e-12)
    extra = at_surface.compute_torque(0.0, q, v, ref) - base
    qr = law.reference_velocity(*law.rows(q, v, ref))
    assert np.allclose(extra, B_HAT * qr + FC_HAT * np.tanh(qr / V_EPS), atol=1e-12)
    assert np.all(np.sign(extra) == -np.sign(q - ref.q))
    assert np.all(np.abs(extra) > 0.99 * FC_HAT)  # |q_r| >> v_eps: the whole Coulomb level
    tau, s = np.empty(2), np.empty(2)
    at_surface.torque_into(0.0, q, v, ref.q, ref.v, ref.a, tau, s)
    assert np.allclose(tau, at_surface.compute_torque(0.0, q, v, ref), atol=1e-12)
    assert at_surface.describe()["at"] == "surface" and at_ref.describe()["at"] == "reference"


@pytest.mark.parametrize("share, sign", [(0.0, +1), (1.0, 0), (2.0, -1)])
def test_at_the_surface_the_adaptation_follows_the_sliding_variable(law, share, sign):
    r"""The Coulomb estimate moves by -gamma_F tanh(q_r / v_eps) s / lambda: up while the joint
    sticks (s = -q_r), still on the surface, down once it runs past q_r. A rule on the error e
    would raise it in all three (e has one sign)."""
    a = {"time": 0.5, "error": 5e-3, "range": 0.5, "speeds": [1.0, 1.0]}
    ff = FrictionFeedforward(law, B_HAT, FC_HAT, velocity=V_EPS, adaptation=a, at="surface")
    q = np.array([0.4, -0.3])
    ref = Reference(np.array([0.6, -0.5]), np.zeros(2), np.zeros(2))  # e = (-0.2, +0.2)
    qr = law.reference_velocity(*law.rows(q, np.zeros(2), ref))
    v = share * qr  # stuck, on the surface, twice its speed
    ff.compute_torque(0.0, q, v, ref)  # the first call of a run: no step
    ff.compute_torque(1e-3, q, v, ref)
    dF = ff.diagnostics()["friction_estimate"]["coulomb"] - FC_HAT
    d = law.delta  # the surface's slope at the band: s(e = delta, at rest) / delta
    lam = (law.K1 * d ** law.alpha + law.K2 * d ** law.beta) / d
    gamma_F = a["range"] * FC_HAT / (a["time"] * a["error"])
    expected = -1e-3 * gamma_F * np.tanh(qr / V_EPS) * (v - qr) / lam
    assert np.allclose(dF, expected, rtol=1e-9, atol=1e-15)
    assert np.all(np.sign(np.round(dF, 15)) == sign)


def test_a_bad_at_or_a_law_without_a_surface_is_refused_in_one_line(law):
    with pytest.raises(InvalidArgumentError, match="at must be one of reference, surface, "
                                                    "got 'joint'"):
        FrictionFeedforward(law, 0.1, 0.2, at="joint")
    ct = build_run(ARM, "generic", "computed-torque").controller
    with pytest.raises(InvalidArgumentError,
                       match="needs a law with a surface hook .*got computed-torque"):
        FrictionFeedforward(ct, 0.1, 0.2, at="surface")


def test_a_joint_is_friction_dominated_when_its_inertia_settles_within_the_observers_lag():
    lab = PROFILES["lab"]
    B = lab.nominal_viscous
    panda = np.array([1.4, 2.6, 0.9, 0.8, 0.02, 0.04, 0.01])  # roughly: none
    assert not friction_dominated(lab, panda).any()
    xarm = np.array([0.47, 1.36, 0.23, 0.36, 2e-3, 0.01, 1e-4])  # the wrist's 5 and 7
    assert friction_dominated(lab, xarm).tolist() == [False] * 4 + [True, False, True]
    edge = B * OBSERVER_LAG
    assert friction_dominated(lab, np.array([0.999 * edge, edge])).tolist() == [True, False]
    assert not friction_dominated(None, xarm).any()
    assert not friction_dominated(Realism(coulomb=1.0), xarm).any()  # no nominal model


@pytest.mark.parametrize("at, says", [
    ("joint", r"'reference' or 'surface'"),
    ("surface", r"at='surface' needs a law with a surface hook \(the passivity form's "
                r"family\), got fixed-tsmc; use at='reference'"),
])
def test_a_controller_file_says_where_its_friction_model_is_taken(tmp_path, at, says):
    """The schema takes 'reference' or 'surface' alone; the paper's law (the base file's) has
    no surface hook, so a file that asks for it is refused when the run is built."""
    doc = json.loads(base_documents()["controller.json"])
    doc["design"]["friction_compensation"] = {"viscous": 0.4, "coulomb": 0.8, "at": at}
    path = write(tmp_path, doc)
    with pytest.raises(InvalidArgumentError, match=says):
        build_run(ARM, controller_file=ControllerFile.load(path), duration=0.01)
    doc["design"]["friction_compensation"]["at"] = "reference"
    run = build_run(ARM, controller_file=ControllerFile.load(write(tmp_path, doc)),
                    duration=0.01)
    ff = run.controller
    while not isinstance(ff, FrictionFeedforward):
        ff = ff.law
    assert ff.at == "reference"


def _arm(tip_mass: float) -> pin.Model:
    """A planar 2-link arm: a 1 kg upper link and a tip link of ``tip_mass`` kg."""
    model = pin.Model()
    parent, place = 0, pin.SE3.Identity()
    for i, m in enumerate((1.0, tip_mass)):
        j = model.addJoint(parent, pin.JointModelRY(), place, f"j{i}")
        model.appendBodyToJoint(j, pin.Inertia(m, np.array([0.0, 0.0, 0.25]),
                                               np.diag([0.01, 0.01, 0.01]) * m),
                                pin.SE3.Identity())
        parent, place = j, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5]))
    return model


@pytest.mark.parametrize("tip_mass, weak", [(0.01, True), (1.0, False)])
def test_beside_an_observer_every_joint_gets_the_friction_model_and_a_weak_one_the_arms_gain(
        tip_mass, weak):
    lab = PROFILES["lab"]
    q0 = np.array([0.3, -0.4])
    run = SimpleNamespace(nominal=_arm(tip_mass), q0=q0, reference=Constant(q0), duration=1.0,
                          dt=1e-3, tau_max=np.array([50.0, 10.0]))
    M = Dynamics(run.nominal).mass_matrix(q0)
    assert friction_dominated(lab, np.diagonal(M)).tolist() == [False, weak]
    alone = observer_of_run(lab, run)
    b = bench_additions(lab, run, velocity_filter=False, observer=True)
    # the friction model on every joint, at the surface, beside the observer (which then
    # estimates what the model leaves); a friction-dominated joint's observer at the arm's gain
    arm = alone["gain"][0]  # the one heavy link's
    assert b.observer["gain"] == [arm, min(arm, alone["gain"][1]) if weak else alone["gain"][1]]
    c = b.compensation
    assert c["at"] == "surface" and c["viscous"] == lab.nominal_viscous
    assert c["coulomb"] == lab.nominal_coulomb and c["adaptation"]["range"] > 0
    # without the observer the whole nominal model, at the reference's velocity, as before
    plain = bench_additions(lab, run, velocity_filter=False, observer=False).compensation
    assert plain == compensation_of(lab, reference_speeds(run.reference, run.duration))
    assert "at" not in plain


def _wrist_pair() -> pin.Model:
    """A 1 kg upper link on RY, then two RX joints at one point: the first link's own
    inertia 1.5e-3 kg m^2, the second's 3e-3, so M_23 = M_33 = 3e-3 and M_22 = 4.5e-3
    (coupling sqrt(3 / 4.5) = 0.82); only the last is friction-dominated under lab."""
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelRY(), pin.SE3.Identity(), "shoulder")
    model.appendBodyToJoint(j, pin.Inertia(1.0, np.array([0.0, 0.0, 0.25]),
                                           np.diag([0.01, 0.01, 0.01])), pin.SE3.Identity())
    place = pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5]))
    for i, I in enumerate((1.5e-3, 3e-3)):
        j = model.addJoint(j, pin.JointModelRX(), place if i == 0 else pin.SE3.Identity(),
                           f"wrist{i}")
        model.appendBodyToJoint(j, pin.Inertia(1e-6, np.zeros(3), np.diag([I, I, I])),
                                pin.SE3.Identity())
    return model


def test_a_joint_coupled_to_a_friction_dominated_one_keeps_an_observer_at_the_arms_gain():
    """Its estimate carries the neighbour's stick-slip through the coupling: at its own (the
    cap's) gain it would feed it back a lag late, so it takes the arm's slower gain."""
    lab = PROFILES["lab"]
    q0 = np.array([0.2, 0.1, -0.3])
    run = SimpleNamespace(nominal=_wrist_pair(), q0=q0, reference=Constant(q0), duration=1.0,
                          dt=1e-3, tau_max=np.array([0.3, 10.0, 10.0]))  # a slow shoulder
    M = Dynamics(run.nominal).mass_matrix(q0)
    c = M[1, 2] / np.sqrt(M[1, 1] * M[2, 2])
    assert c >= OBSERVER_COUPLED and abs(M[0, 1]) < 1e-9 and abs(M[0, 2]) < 1e-9
    assert friction_dominated(lab, np.diagonal(M)).tolist() == [False, False, True]
    assert coupling_groups(M).tolist() == [0, 1, 1]
    alone = observer_for(lab, run.dt, np.diagonal(M), run.tau_max)["gain"]  # no groups
    assert alone[0] < alone[1]  # the shoulder (the arm's one heavy link) is the slower
    b = bench_additions(lab, run, velocity_filter=False, observer=True)
    assert b.observer["gain"] == [alone[0], alone[0], alone[0]]
    assert b.compensation["coulomb"] == lab.nominal_coulomb
    assert b.compensation["at"] == "surface"
