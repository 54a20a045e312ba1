"""The passivity form of the Fixed TSMC: its dynamics terms, bounds, theorem and acceptance."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from fixedtime_robot.analysis.campaign import run_campaign
from fixedtime_robot.analysis.comparison import compare
from fixedtime_robot.bounds import estimate_bounds, estimate_passivity, verify_passivity
from fixedtime_robot.cli import main
from fixedtime_robot.controllers.fixed_tsmc import FixedTSMC
from fixedtime_robot.controllers.fixed_tsmc_passivity import FixedTSMCPassivity
from fixedtime_robot.controllers.functions import sliding_surface
from fixedtime_robot.controllers.theory import passivity_convergence_time
from fixedtime_robot.model.catalogue import BUNDLED_ROBOTS
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.model.uncertainty import perturb_model
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.scenarios import default_controllers
from fixedtime_robot.sim.simulator import simulate
from fixedtime_robot.trajectories import Reference

TIGHT = {"panda", "ur5", "ur10", "z1", "xarm7"}  # RMS after 2 s <= 3e-4 rad; others 1e-3


@pytest.fixture(scope="module")
def panda():
    return load_robot("panda")


# ------------------------------------------------------------------------- dynamics terms
def test_polarized_rnea_equals_pinocchios_coriolis_matrix(panda, rng):
    dyn = Dynamics(panda.model)
    for _ in range(20):
        q, v, w = rng.normal(size=(3, 7)) * [[2.0], [3.0], [3.0]]
        Cw = dyn.coriolis_matrix(q, v) @ w
        np.testing.assert_allclose(dyn.coriolis_times(q, v, w), Cw, rtol=0, atol=1e-11)
        np.testing.assert_allclose(dyn.coriolis_gravity(q, v, w), Cw + dyn.gravity(q),
                                   rtol=0, atol=1e-10)


def test_mdot_minus_2c_is_skew_symmetric(panda, rng):
    dyn = Dynamics(panda.model)
    h = 1e-6
    for _ in range(10):
        q, v = rng.normal(size=(2, 7))
        M_dot = (dyn.mass_matrix(q + h * v) - dyn.mass_matrix(q - h * v)) / (2 * h)
        N = M_dot - 2 * dyn.coriolis_matrix(q, v)
        assert np.abs(N + N.T).max() < 1e-7 * max(1.0, np.abs(M_dot).max())


def test_batched_coriolis_gravity_equals_single_calls(panda, rng):
    dyn = Dynamics(panda.model)
    q, v, w = rng.normal(size=(3, 5, 7))
    batch = dyn.coriolis_gravity(q, v, w)
    for i in range(5):
        np.testing.assert_allclose(batch[i], dyn.coriolis_gravity(q[i], v[i], w[i]), atol=1e-12)


def test_the_surface_gain_is_the_rate_of_s_along_a_motion(rng):
    """s(t) of (20) along e(t) = sin-like motion: ds/dt = e_ddot + gain * e_dot (23)."""
    K1, K2 = np.array([2.0, 8.0]), np.array([3.0, 1.0])
    for t in rng.uniform(0.1, 3.0, 10):
        def surf(t):
            e = np.array([0.5 * np.sin(2 * t), 0.02 * np.cos(t)])
            e_dot = np.array([np.cos(2 * t), -0.02 * np.sin(t)])
            return e, e_dot, sliding_surface(e, e_dot, K1, K2, 0.5, 1.2, 0.01)
        h = 1e-6
        e, e_dot, (s, gain) = surf(t)
        e_ddot = np.array([-2 * np.sin(2 * t), -0.02 * np.cos(t)])
        ds = (surf(t + h)[2].s - surf(t - h)[2].s) / (2 * h)
        np.testing.assert_allclose(ds, e_ddot + gain * e_dot, rtol=1e-5, atol=1e-6)


def test_both_laws_see_the_same_sliding_variable(paper_robot, paper_nominal_dyn, rng):
    fixed = FixedTSMC(paper_nominal_dyn, m1=0.09, m2=0.2, b0=12.0, b2=2.8, K1=8.0, K2=8.0)
    passive = FixedTSMCPassivity(paper_nominal_dyn, beta_M=0.3, beta_C=0.3, beta_g=3.0,
                                 mu1=0.8, mu2=0.8, M_d=8.0, K1=8.0, K2=8.0, delta=0.01)
    q, v = rng.normal(size=(2, 6, 2))
    ref = Reference(rng.normal(size=(6, 2)), rng.normal(size=(6, 2)), rng.normal(size=(6, 2)))
    fixed.compute_torque(0.0, q, v, ref)
    passive.compute_torque(0.0, q, v, ref)
    np.testing.assert_array_equal(fixed.s, passive.s)


# ------------------------------------------------------------------------- bounds
@pytest.fixture(scope="module")
def panda_known(panda):
    nominal = perturb_model(panda.model, mass_scale=0.8)
    return estimate_passivity(panda, nominal, samples=4096, holdout_samples=20_000,
                              refine=2), nominal


@pytest.fixture(scope="module")
def panda_set(panda):
    return estimate_passivity(panda, uncertainty=0.2, samples=4096, holdout_samples=20_000,
                              refine=2)


def test_known_plant_passivity_bounds_have_no_holdout_violation(panda_known):
    p, _ = panda_known
    assert p.diagnostics["holdout"]["violations_total"] == 0
    assert p.diagnostics["holdout"]["samples"] == 20_000
    # M_hat = 0.8 M exactly (no rotor inertia): mu1 = mu2 = 0.8 before the 5% margin
    assert p.raw["mu1"] == pytest.approx(0.8, rel=1e-9) and p.raw["mu2"] == pytest.approx(0.8)
    assert p.mu1 == pytest.approx(0.8 / 1.05) and p.mu2 == pytest.approx(0.84)
    assert 1.0 <= p.nu <= 7 and p.domain == "revolutions"


@pytest.mark.slow
def test_uncertainty_set_passivity_bounds_have_no_holdout_violation(panda_set):
    p = panda_set
    assert p.diagnostics["mode"] == "uncertainty-set"
    assert p.diagnostics["holdout"]["violations_total"] == 0
    # exact inertia bounds over the box: M_hat = M(1) between M(0.8) and M(1.2)
    assert p.raw["mu1"] == pytest.approx(1 / 1.2, rel=1e-9)
    assert p.raw["mu2"] == pytest.approx(1 / 0.8, rel=1e-9)


@pytest.mark.slow
def test_passivity_bounds_survive_an_independent_check_of_fresh_samples(panda, panda_known,
                                                                       panda_set):
    p, nominal = panda_known
    assert verify_passivity(p, panda, nominal, samples=20_000, seed=17)["violations_total"] == 0
    check = verify_passivity(panda_set, panda, uncertainty=0.2, samples=20_000, seed=17)
    assert check["violations_total"] == 0 and check["samples"] == 20_000


def test_the_passivity_bound_covers_rho_of_plants_drawn_from_the_set(panda, panda_set, rng):
    r"""Independent of the estimator: ||M_hat^-1/2 rho|| <= beta_M|a| + beta_C|v||w| + beta_g."""
    p = panda_set
    nom = Dynamics(panda.model)
    for seed in range(5):
        true = Dynamics(perturb_model(panda.model, uncertainty=0.2, seed=seed))
        for _ in range(100):
            q = rng.uniform(-np.pi, np.pi, 7)
            v, w, a = rng.normal(size=(3, 7)) * rng.choice([0.1, 1.0, 10.0])
            rho = (nom.mass_matrix(q) - true.mass_matrix(q)) @ a \
                + nom.coriolis_times(q, v, w) - true.coriolis_times(q, v, w) \
                + nom.gravity(q) - true.gravity(q)
            L = np.linalg.cholesky(nom.mass_matrix(q))
            lhs = np.linalg.norm(np.linalg.solve(L, rho))
            bound = p.beta_M * np.linalg.norm(a) \
                + p.beta_C * np.linalg.norm(v) * np.linalg.norm(w) + p.beta_g
            assert lhs <= bound * (1 + 1e-9)
            mu = np.linalg.eigvals(np.linalg.solve(true.mass_matrix(q), nom.mass_matrix(q)))
            assert p.mu1 <= mu.real.min() and mu.real.max() <= p.mu2


def test_the_papers_runs_do_not_estimate_passivity_bounds():
    assert build_run("su2020_2dof", "paper-A").bounds.passivity is None


# ------------------------------------------------------------------------- theorem
def test_the_tightened_constant_shortens_ts_by_nu_over_n():
    base = dict(n=7, k=1.0, r=1.5, kappa0=10.0, K1=10.0, K2=8.0, alpha=0.5, beta=1.2,
                mu1=0.8, M_d=4.0)
    spec, tight = passivity_convergence_time(**base), passivity_convergence_time(**base, nu=3.5)
    first = np.sqrt(2) / np.sqrt(0.8)
    assert (tight.Ts - first) == pytest.approx((spec.Ts - first) * (3.5 / 7) ** 1.25)
    assert spec.Te == tight.Te
    # SPEC's probe gains: K1 = K2 = 8, kappa0 = 2, k = 1, r = 1.2 on panda: Ts ~ 36 s
    probe = passivity_convergence_time(**{**base, "kappa0": 2.0, "r": 1.2, "M_d": 3.72})
    assert 20 < probe.Ts < 60


def test_vdot_obeys_the_theorem_outside_the_chattering_band(panda):
    """Fine hold, no saturation, no disturbance, discontinuous law, large initial errors.

    V = s^T M s / 2 with the true M. Outside the band V > M_bar (u h mu2)^2 / 2 the finite
    difference of V is below -k sqrt(2 mu1 V) - b V^((r+1)/2) at the smaller endpoint (the
    bound is decreasing in V, so that is the lenient side); s then reaches the rest band (u at
    its floor k + beta_g) long before Ts.
    """
    run = build_run(panda, "generic", "fixed-tsmc-passivity", gains={"phi": None})
    c, p = run.controller, run.bounds.passivity
    assert c.phi is None
    h = 1e-4
    true = Dynamics(panda.model)
    b = c.kappa0 * c.mu1 * (c.n * c.M_d) ** ((1 - c.r) / 2) * (2 / c.nu) ** ((c.r + 1) / 2)
    a = c.k * np.sqrt(2 * c.mu1)
    Ts = c.convergence_time().Ts
    rng = np.random.default_rng(3)
    for scale in (1.0, 10.0):
        u0 = rng.normal(size=7)
        q0 = run.reference(0.0).q + scale * u0 / np.linalg.norm(u0)
        c.reset()
        res = simulate(panda, c, run.reference, duration=0.35, q0=q0, dt=h, tau_max=np.inf,
                       v0=run.reference(0.0).v, error_bound=1e6)
        assert res.ok
        V = 0.5 * np.einsum("bi,bij,bj->b", res.s, true.mass_matrix(res.q), res.s)
        c.compute_torque(0.0, res.q, res.v, Reference(res.q_des, res.v_des, res.a_des))
        u = c.u[:, 0]
        band = 0.5 * p.M_bar * (u * h * c.mu2) ** 2
        dV = np.diff(V) / h
        Vm = np.minimum(V[:-1], V[1:])
        rhs = -a * np.sqrt(Vm) - b * Vm ** ((c.r + 1) / 2)
        out = V[:-1] > band[:-1]
        assert out.sum() > 50
        assert np.all(dV[out] <= rhs[out])  # measured: at least 3.6x more negative
        rest = 0.5 * p.M_bar * ((c.k + c.beta_g + c.beta_d) * h * c.mu2) ** 2
        reached = res.t[np.argmax(V <= rest)]
        assert V[-1] <= rest and 0 < reached < 0.3 < Ts


# ------------------------------------------------------------------------- acceptance
_RUNS: dict[str, tuple] = {}


def _generic(name):
    if name not in _RUNS:
        run = build_run(name, "generic")
        _RUNS[name] = (run, run.simulate())
    return _RUNS[name]


@pytest.mark.parametrize("name", sorted(BUNDLED_ROBOTS))
def test_every_bundled_arm_tracks_with_the_metric_form_by_default(name):
    run, res = _generic(name)
    assert run.controller.name == "fixed-tsmc-metric" and run.controller.phi == "auto"
    assert run.robot.armature_source in ("none", "urdf")
    assert res.ok, res.message
    assert res.metrics.rms_after <= (3e-4 if name in TIGHT else 1e-3)
    late = res.t >= 1.0
    assert not np.any(np.abs(res.tau_cmd[late]) >= res.tau_max)  # none at a limit after 1 s
    assert res.metrics.chattering <= 1000.0
    assert res.meta["diagnostics"]["max_layer_gain"] <= 0.9 + 1e-9


@pytest.mark.parametrize("name", sorted(n for n in BUNDLED_ROBOTS if n != "su2020_2dof"))
def test_theorem_1_gives_a_meaningful_time_on_every_arm(name):
    run, _ = _generic(name)
    T = run.controller.convergence_time().T
    if run.robot.n >= 6:
        assert T <= 10.0
    assert np.isfinite(T) and T > 0


def test_twenty_unknown_true_plants_track_with_uncertainty_set_bounds(panda, panda_set):
    """Bounds from the URDF alone (+-20% per body); the true plants are drawn from that box."""
    b = estimate_bounds(panda, uncertainty=0.2, samples=256, holdout=0, refine=0)
    b = dataclasses.replace(b, passivity=panda_set)
    rms = []
    for seed in range(20):
        true = perturb_model(panda.model, uncertainty=0.2, seed=1000 + seed)
        plant = dataclasses.replace(panda, model=true)
        res = build_run(plant, "generic", "fixed-tsmc-passivity", bounds=b,
                        nominal=panda.model).simulate()
        assert res.ok
        assert not np.any(np.abs(res.tau_cmd[res.t >= 1.0]) > res.tau_max)
        rms.append(res.metrics.rms_after)
    assert max(rms) <= 3e-4, rms


@pytest.mark.slow
def test_the_passivity_form_settles_before_its_t_over_four_decades(panda):
    """CI-sized twin of docs/fixed_time.md's 10^4-condition campaign: same decades and setting
    (discontinuous law, no saturation, 0.1 ms hold), 100 initial conditions (20 a decade: the
    slow part's time; tests/test_batch.py runs 10^4 of the paper's law)."""
    res = run_campaign("panda", controllers=("fixed-tsmc-passivity",),
                       error_scales=(0.003, 0.03, 0.3, 3.0, 30.0), samples=20,
                       saturation=(False,), dt=1e-4, hold=0.2, duration=6.0, chunk=20,
                       workers=2, seed=21, gains={"phi": None},
                       inside_limits=False)  # Theorem 1's setting: not clipped to the limits
    T = res.T_by_controller["fixed-tsmc-passivity"]
    assert T <= 10.0 and res.delta == 0.005
    assert sum(c.samples for c in res.cells) == 100
    assert max(c.scale for c in res.cells) / min(c.scale for c in res.cells) >= 1e4
    for c in res.cells:
        assert c.n_diverged == 0 and c.n_unsettled == 0
        assert c.max <= T
    assert all(r["max <= T"] == "yes" for r in res.rows())


def test_compare_shows_both_laws_and_the_baselines_with_one_set_of_bounds():
    cmp_ = compare("su2020_2dof", duration=0.5)  # paper-A, the paper's bounds
    assert list(cmp_.results) == ["fixed-tsmc", "fixed-tsmc-passivity", "tsmc", "ftsmc"]
    metas = [r.meta["bounds"] for r in cmp_.results.values()]
    assert all(m == metas[0] for m in metas) and metas[0]["passivity"]["mu1"] > 0
    assert metas[0]["m1"] == 0.09  # the paper's values, with the passivity quantities added
    assert default_controllers("panda")[:2] == ("fixed-tsmc-metric", "fixed-tsmc")
    assert default_controllers("panda", campaign=True) == ("fixed-tsmc-metric", "tsmc",
                                                           "ftsmc")
    assert default_controllers("su2020_2dof", campaign=True)[0] == "fixed-tsmc"


# ------------------------------------------------------------------------- CLI
def test_bounds_cli_prints_and_writes_the_passivity_quantities(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["bounds", "ur5", "--law", "fixed-tsmc-passivity", "--bound-samples", "256",
                 "--holdout", "2000", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    for key in ("beta_M", "beta_C", "beta_g", "mu1", "M_bar", "nu", "hold-out: 2000 fresh"):
        assert key in text
    assert "Theorem 1 for fixed-tsmc-passivity" in text
    doc = json.loads(out.read_text())
    assert doc["theorem1"]["law"] == "fixed-tsmc-passivity"
    assert doc["theorem1"]["T"] < 10.0
    assert doc["passivity"]["beta_g"] > 0 and doc["passivity"]["mu1"] > 0


def test_simulate_uses_a_passivity_bounds_json(tmp_path, capsys):
    bjson = tmp_path / "b.json"
    assert main(["bounds", "double_pendulum", "--law", "fixed-tsmc-passivity", "--bound-samples",
                 "256", "--holdout", "0", "--json", str(bjson)]) == 0
    assert main(["simulate", "double_pendulum", "--bounds", str(bjson), "--duration", "2",
                 "--no-plot", "--out", str(tmp_path / "r")]) == 0
    text = capsys.readouterr().out
    assert "double_pendulum / generic / fixed-tsmc-metric" in text  # the default law
    assert "Theorem 1: T <= Ts + Te" in text
