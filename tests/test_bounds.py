"""Bound estimation (30)-(34), the baselines' bound, and Theorem 1 (38)-(40)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fixedtime_robot.bounds import Bounds, estimate_bounds, verify_bounds
from fixedtime_robot.controllers.theory import convergence_time
from fixedtime_robot.exceptions import InvalidArgumentError, InvalidBoundError
from fixedtime_robot.model.disturbances import PaperD1
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.uncertainty import perturb_model
from fixedtime_robot.sim.build import build_run


@pytest.fixture(scope="module")
def paper_bounds(paper_robot, paper_nominal):
    return estimate_bounds(paper_robot, paper_nominal, samples=4096, seed=0, holdout=0)


@pytest.fixture(scope="module")
def paper_bounds_d(paper_robot, paper_nominal):
    return estimate_bounds(paper_robot, paper_nominal, disturbance_bound=PaperD1().bound,
                           samples=4096, seed=0, holdout=0)


def test_inverse_inertia_bounds_of_the_paper_arm_are_within_01_percent(paper_bounds):
    assert paper_bounds.m1 == pytest.approx(0.088943, rel=1e-3)
    assert paper_bounds.m2 == pytest.approx(0.196971, rel=1e-3)
    assert paper_bounds.c == pytest.approx(0.37783, rel=1e-3)


def test_raw_maxima_reach_99_percent_of_the_known_values(paper_bounds, paper_bounds_d):
    assert paper_bounds.raw["b2"] >= 0.99 * 0.628
    assert paper_bounds.raw["b0"] >= 0.99 * 5.98
    assert paper_bounds_d.raw["b0"] >= 0.99 * 10.0
    assert PaperD1().bound == pytest.approx(2.92, abs=0.01)


def test_the_margin_is_applied_to_the_bs_and_reported_apart(paper_bounds):
    assert paper_bounds.margin == 0.05
    assert paper_bounds.b0 == pytest.approx(1.05 * paper_bounds.raw["b0"])
    assert paper_bounds.b2 == pytest.approx(1.05 * paper_bounds.raw["b2"])


@pytest.mark.slow
def test_reported_bounds_have_no_violation_on_a_million_fresh_samples(paper_robot, paper_nominal,
                                                                      paper_bounds):
    check = verify_bounds(paper_bounds, paper_robot, paper_nominal, samples=1_000_000, seed=99)
    assert check["samples"] == 1_000_000
    assert check["violations"]["b0_gravity"] == 0
    assert check["violations"]["b2"] == 0
    assert check["violations_total"] == 0


def test_the_bound_34_covers_every_sampled_rho_of_the_true_plant(paper_robot, paper_nominal,
                                                                  paper_bounds_d, rng):
    """Independent of the estimator: rho = M0 q_dd + C0 q_d + g0 - tau from Pinocchio's ABA."""
    b = paper_bounds_d
    true, nom = Dynamics(paper_robot.model), Dynamics(paper_nominal)
    M0 = b.m0 * np.asarray(b.D)
    dM = b.disturbance_bound
    for _ in range(3000):
        q = rng.uniform(-np.pi, np.pi, 2)
        v = rng.normal(size=2) * rng.choice([0.1, 1.0, 10.0])
        tau = rng.uniform(-1, 1, 2) * [100.0, 50.0]
        d = rng.normal(size=2)
        d *= rng.uniform(0, dM) / np.linalg.norm(d)
        acc = true.forward_dynamics(q, v, tau - d)
        rho = M0 * acc + nom.nle(q, v) - tau
        assert np.linalg.norm(rho) <= b.b0 + b.b2 * v @ v + b.c * np.linalg.norm(tau) + 1e-9


def test_the_baseline_bound_covers_every_sampled_rho_with_torques_in_limits(
        paper_robot, paper_nominal, paper_bounds_d, rng):
    b = paper_bounds_d
    true, nom = Dynamics(paper_robot.model), Dynamics(paper_nominal)
    for _ in range(3000):
        q = rng.uniform(-np.pi, np.pi, 2)
        v = rng.normal(size=2) * rng.choice([0.1, 1.0, 10.0])
        tau = rng.uniform(-1, 1, 2) * [100.0, 50.0]
        d = rng.normal(size=2)
        d *= rng.uniform(0, b.disturbance_bound) / np.linalg.norm(d)
        acc = true.forward_dynamics(q, v, tau - d)
        rho = (true.inverse_dynamics(q, v, acc) - nom.inverse_dynamics(q, v, acc)) + d
        bound = b.baseline_b0 + b.baseline_b1 * np.linalg.norm(q) + b.baseline_b2 * v @ v
        assert np.linalg.norm(rho) <= bound + 1e-9


def test_uncertainty_set_bounds_hold_for_plants_drawn_from_the_set(paper_robot, rng):
    a = 0.2
    b = estimate_bounds(paper_robot, uncertainty=a, samples=4096, seed=3, holdout=0)
    assert b.mode == "uncertainty-set"
    nom = Dynamics(paper_robot.model)  # the URDF is the nominal model here
    M0 = b.m0 * np.asarray(b.D)
    for seed in range(20):
        plant = Dynamics(perturb_model(paper_robot.model, uncertainty=a, seed=seed))
        for _ in range(200):
            q = rng.uniform(-np.pi, np.pi, 2)
            lam = 1 / np.linalg.eigvalsh(plant.mass_matrix(q))
            assert b.m1 * (1 - 1e-9) <= lam.min() and lam.max() <= b.m2 * (1 + 1e-9)
            v = rng.normal(size=2) * 3
            tau = rng.uniform(-1, 1, 2) * [100.0, 50.0]
            rho = M0 * plant.forward_dynamics(q, v, tau) + nom.nle(q, v) - tau
            assert np.linalg.norm(rho) <= b.b0 + b.b2 * v @ v + b.c * np.linalg.norm(tau)


def test_running_maxima_are_monotone_and_end_at_the_sampled_maximum(paper_bounds):
    for key, series in paper_bounds.diagnostics["running_max"].items():
        values = [v for _, v in series]
        counts = [c for c, _ in series]
        assert counts[-1] == paper_bounds.samples
        if key == "m1":
            assert all(x >= y for x, y in zip(values, values[1:]))
        else:
            assert all(x <= y for x, y in zip(values, values[1:]))
    assert paper_bounds.diagnostics["running_max"]["b2"][-1][1] <= paper_bounds.raw["b2"]


def test_holdout_diagnostics_count_violations(paper_robot, paper_nominal):
    b = estimate_bounds(paper_robot, paper_nominal, samples=256, holdout=5000, refine=0,
                        margin=0.0)
    ho = b.diagnostics["holdout"]
    assert ho["samples"] == 5000
    assert set(ho["violations"]) >= {"m1", "m2", "b2", "b0_gravity"}
    # with no margin and no refinement on 256 samples, fresh samples do find larger values
    assert max(ho["worst_ratio"].values()) > 1.0


def test_bounds_save_and_load_round_trip(paper_bounds, tmp_path):
    back = Bounds.load(paper_bounds.save(tmp_path / "b.json"))
    assert back.m1 == paper_bounds.m1 and back.b0 == paper_bounds.b0
    assert back.raw == paper_bounds.raw


def test_bounds_with_c_at_or_above_one_are_rejected():
    with pytest.raises(InvalidBoundError, match=r"c must be in \[0, 1\), got 1.0"):
        Bounds(m1=0.1, m2=0.2, c=1.0, b0=1.0, b2=1.0, D=[1.0, 1.0])


def test_known_plant_mode_needs_the_nominal_model(paper_robot):
    with pytest.raises(InvalidArgumentError, match="needs the nominal model"):
        estimate_bounds(paper_robot)


def test_estimation_leaves_the_models_untouched(paper_robot, paper_nominal):
    masses = [paper_nominal.inertias[i].mass for i in (1, 2)]
    estimate_bounds(paper_robot, paper_nominal, samples=64, holdout=0, refine=0)
    assert [paper_nominal.inertias[i].mass for i in (1, 2)] == masses
    assert isinstance(paper_nominal, pin.Model)


def test_theorem_1_for_the_papers_gains():
    gains = dict(n=2, k=1, r=1.2, K0=2, K1=2, K2=2, alpha=0.5, beta=1.2)
    T = convergence_time(m1=0.088943, m2=0.196971, **gains)
    assert T.Ts == pytest.approx(25.0, abs=0.05)
    assert T.Te == pytest.approx(3.69, abs=0.005)
    assert convergence_time(m1=0.09, m2=0.2, **gains).Ts == pytest.approx(24.6, abs=0.05)
    assert T.T == pytest.approx(T.Ts + T.Te)


def test_theorem_1_time_shrinks_with_larger_gains_and_grows_with_d_max():
    base = dict(n=2, k=1, r=1.2, K0=2, K1=2, K2=2, alpha=0.5, beta=1.2, m1=0.09, m2=0.2)
    T = convergence_time(**base).T
    assert convergence_time(**{**base, "K0": 5}).T < T
    assert convergence_time(**{**base, "K1": 4, "K2": 4}).T < T
    assert convergence_time(**base, D=[2.0, 1.0]).T > T


def test_paper_a_with_estimated_bounds_meets_run_a_acceptance():
    res = build_run("su2020_2dof", "paper-A", bounds="auto").simulate()
    assert res.ok
    assert res.meta["bounds"]["mode"] == "known-plant"
    t_settle = res.metrics.settling[1e-2]
    assert t_settle <= 1.5 and np.all(res.error_norm[res.t >= t_settle] <= 1e-2)
    assert res.error_norm[-1] <= 1e-3
    assert np.all(np.abs(res.tau) <= [100.0, 50.0])
