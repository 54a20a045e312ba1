"""Every registered law: gains validated, undefined points handled, and run A tracked."""

from __future__ import annotations

import numpy as np
import pytest

from fixedtime_robot.controllers.fixed_tsmc import FixedTSMC, LayerGainWarning
from fixedtime_robot.controllers.registry import CONTROLLERS, make_controller
from fixedtime_robot.exceptions import InvalidBoundError, InvalidGainError, UnknownNameError
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.simulator import simulate
from fixedtime_robot.trajectories import PaperStep65, Reference

BOUNDS = dict(m1=0.09, m2=0.2, b0=12.0, b2=2.8)
BASE = dict(b0=12.0, b1=2.2, b2=2.8)
PASSIVITY = dict(beta_M=0.3, beta_C=0.3, beta_g=3.0, mu1=0.8, mu2=0.8, M_d=8.0)
DEFAULTS = {"fixed-tsmc": BOUNDS, "tsmc": BASE, "ftsmc": BASE, "computed-torque": {},
            "fixed-tsmc-passivity": PASSIVITY, "fixed-tsmc-metric": PASSIVITY,
            "computed-torque-integral": {}, "tsmc-metric": PASSIVITY, "ftsmc-metric": PASSIVITY}


def make(name, nominal, **kw):
    return make_controller(name, nominal, **{**DEFAULTS[name], **kw})


def test_the_registry_holds_the_nine_laws():
    assert set(CONTROLLERS) == {"fixed-tsmc", "fixed-tsmc-passivity", "fixed-tsmc-metric",
                                "tsmc", "ftsmc", "computed-torque", "computed-torque-integral",
                                "tsmc-metric", "ftsmc-metric"}


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_every_controller_tracks_run_a_with_the_exact_model(name, paper_robot):
    exact = Dynamics(paper_robot.model)
    res = simulate(paper_robot, make(name, exact), PaperStep65(), duration=4.0, q0=[1.0, 1.5])
    assert res.ok
    assert res.metrics.settling[1e-2] < 3.0
    assert res.error_norm[-1] < 5e-3
    assert np.all(np.abs(res.tau) <= res.tau_max + 1e-12)


BAD_GAINS = [
    ("fixed-tsmc", {"alpha": 1.0}, r"alpha must be in \(0, 1\), got 1.0"),
    ("fixed-tsmc", {"alpha": 0.0}, r"alpha must be in \(0, 1\)"),
    ("fixed-tsmc", {"beta": 1.0}, r"beta must be in \(1, inf\), got 1.0"),
    ("fixed-tsmc", {"r": 0.5}, r"r must be in \(1, inf\), got 0.5"),
    ("fixed-tsmc", {"delta": 1.5}, r"delta must be in \(0, 1\], got 1.5"),
    ("fixed-tsmc", {"k": 0.0}, r"k must be in \(0, inf\), got 0.0"),
    ("fixed-tsmc", {"K0": [1.0, -1.0]}, r"K0 must be positive diagonal.*-1.0"),
    ("fixed-tsmc", {"K1": [[1.0, 0.5], [0.5, 1.0]]}, r"K1 must be a positive diagonal 2x2"),
    ("fixed-tsmc", {"K2": [1.0, 2.0, 3.0]}, r"K2 must have 2 diagonal entries, got 3"),
    ("fixed-tsmc", {"phi": "wide"}, r"phi must be None, a width > 0 or 'auto'"),
    ("fixed-tsmc", {"phi": "auto"}, r"phi='auto' needs the control period dt"),
    ("fixed-tsmc", {"foo": 1.0}, r"fixed-tsmc has no gain 'foo'; its gains are .*K0"),
    ("tsmc", {"m": 4, "n": 3}, r"m and n must be positive odd integers, got m=4, n=3"),
    ("tsmc", {"m": 7, "n": 3}, r"m/n must be in \(1, 2\), got 7/3"),
    ("tsmc", {"k1": -1.0}, r"k1 must be in \(0, inf\), got -1.0"),
    ("tsmc", {"b1": -0.1}, r"b1 must be in \[0, inf\), got -0.1"),
    ("ftsmc", {"Gamma2": 2.5}, r"Gamma2 must be in \(1, 2\)"),
    ("ftsmc", {"Gamma1": 1.5}, r"Gamma1 must exceed Gamma2 entry-wise"),
    ("ftsmc", {"k2": 0.0}, r"k2 must be in \(0, inf\), got 0.0"),
    ("computed-torque", {"Kp": 0.0}, r"Kp must be positive diagonal"),
    ("fixed-tsmc-passivity", {"kappa0": 0.0}, r"kappa0 must be in \(0, inf\), got 0.0"),
    ("fixed-tsmc-passivity", {"r": 1.0}, r"r must be in \(1, inf\), got 1.0"),
    ("fixed-tsmc-passivity", {"K1": [1.0, 0.0]}, r"K1 must be positive diagonal"),
    ("fixed-tsmc-passivity", {"phi": "auto"}, r"phi='auto' needs the control period dt"),
    ("fixed-tsmc-passivity", {"kappa": 2.0, "dt": 1e-3}, r"kappa must be in \(0, 2\)"),
    ("fixed-tsmc-passivity", {"K0": 2.0}, r"fixed-tsmc-passivity has no gain 'K0'.*kappa0"),
    ("computed-torque", {"Kd": [1.0, np.nan]}, r"Kd must be positive diagonal"),
    ("fixed-tsmc-metric", {"kappa0": -1.0}, r"kappa0 must be in \(0, inf\), got -1.0"),
    ("fixed-tsmc-metric", {"m_ref": 0.0}, r"m_ref must be in \(0, inf\), got 0.0"),
    ("fixed-tsmc-metric", {"kappa_r": 1.5}, r"kappa_r must be in \(0, 1.1\), got 1.5"),
    ("fixed-tsmc-metric", {"K0": 2.0}, r"fixed-tsmc-metric has no gain 'K0'.*kappa0.*m_ref"),
]


@pytest.mark.parametrize(("name", "gains", "message"), BAD_GAINS)
def test_bad_gains_are_rejected_with_the_value_and_the_range(name, gains, message,
                                                            paper_nominal_dyn):
    with pytest.raises(InvalidGainError, match=message):
        make(name, paper_nominal_dyn, **gains)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_every_controller_rejects_a_negative_gain(name, paper_nominal_dyn):
    key = {"fixed-tsmc": "K0", "tsmc": "k1", "ftsmc": "k2", "computed-torque": "Kp",
           "fixed-tsmc-passivity": "kappa0", "fixed-tsmc-metric": "kappa0",
           "computed-torque-integral": "Ki", "tsmc-metric": "kappa0",
           "ftsmc-metric": "kappa0"}[name]
    with pytest.raises(InvalidGainError, match=key):
        make(name, paper_nominal_dyn, **{key: -1.0})


@pytest.mark.parametrize(("bounds", "message"), [
    (dict(m1=0.1, m2=0.1, c=1.0), r"c must be in \[0, 1\).*got c = 1"),
    (dict(m1=0.0, m2=0.2), r"m1 must be > 0"),
    (dict(m1=0.2, m2=0.1), r"m2 must be >= m1"),
    (dict(m1=0.09, m2=0.2, c=0.2), r"c = 0.2 is below \(m2 - m1\)/\(m1 \+ m2\) = 0.3793"),
    (dict(b0=-1.0), r"b0 must be >= 0"),
])
def test_bounds_that_break_the_law_are_rejected(bounds, message, paper_nominal_dyn):
    with pytest.raises(InvalidBoundError, match=message):
        make("fixed-tsmc", paper_nominal_dyn, **bounds)


@pytest.mark.parametrize(("bounds", "message"), [
    (dict(beta_M=-0.1), r"beta_M must be >= 0, got -0.1"),
    (dict(mu1=0.0), r"mu1 must be > 0"),
    (dict(mu1=0.9, mu2=0.8), r"mu2 must be >= mu1 = 0.9, got 0.8"),
    (dict(M_d=0.0), r"M_d must be > 0"),
    (dict(nu=2.5), r"nu must be in \[1, n = 2\]"),
])
def test_passivity_bounds_that_break_the_law_are_rejected(bounds, message, paper_nominal_dyn):
    with pytest.raises(InvalidBoundError, match=message):
        make("fixed-tsmc-passivity", paper_nominal_dyn, **bounds)


def test_unknown_controller_lists_the_registered_ones(paper_nominal_dyn):
    with pytest.raises(UnknownNameError, match="unknown controller 'pid'.*fixed-tsmc"):
        make_controller("pid", paper_nominal_dyn)


def test_gains_are_copied_not_aliased(paper_nominal_dyn):
    K0 = np.array([2.0, 3.0])
    c = make("fixed-tsmc", paper_nominal_dyn, K0=K0)
    K0[0] = 100.0
    assert c.K0[0] == 2.0


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_at_zero_error_and_zero_sliding_variable_the_torque_is_finite(name, paper_nominal_dyn):
    c = make(name, paper_nominal_dyn)
    ref = PaperStep65()(0.5)
    tau = c.compute_torque(0.5, ref.q.copy(), ref.v.copy(), ref)
    assert np.all(np.isfinite(tau))
    np.testing.assert_allclose(c.s, 0.0, atol=1e-15)
    # with e = e_dot = 0 only the nominal feed-forward remains: no switching term
    if name == "fixed-tsmc":  # constant M0 of (30) in tau0 (22)
        ff = c.M0 * ref.a + paper_nominal_dyn.nle(ref.q, ref.v)
    else:  # nominal M0(q)
        ff = paper_nominal_dyn.inverse_dynamics(ref.q, ref.v, ref.a)
    np.testing.assert_allclose(tau, ff, atol=1e-12)


@pytest.mark.parametrize("name", ["tsmc", "ftsmc"])
def test_baselines_are_regular_where_the_error_rate_vanishes(name, paper_nominal_dyn):
    c = make(name, paper_nominal_dyn)
    ref = Reference(np.array([1.0, 1.0]), np.zeros(2), np.zeros(2))
    tau = c.compute_torque(0.0, np.array([1.2, 0.9]), np.zeros(2), ref)  # e != 0, e_dot = 0
    assert np.all(np.isfinite(tau))
    np.testing.assert_allclose(c.s, [0.2, -0.1] if name == "tsmc" else
                               np.array([0.2, -0.1]) + np.sign([0.2, -0.1]) * [0.04, 0.01])


def test_diagonal_form_with_identity_d_gives_the_scalar_torques(paper_nominal_dyn, rng):
    scalar = make("fixed-tsmc", paper_nominal_dyn, phi=0.005)
    diag = make("fixed-tsmc", paper_nominal_dyn, phi=0.005, D=[1.0, 1.0])
    for _ in range(100):
        q, v = rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2)
        ref = PaperStep65()(rng.uniform(0, 5))
        np.testing.assert_array_equal(scalar.compute_torque(0, q, v, ref),
                                      diag.compute_torque(0, q, v, ref))


def test_diagonal_form_scales_m0_and_keeps_the_weighted_norm_identity(paper_nominal_dyn):
    c = make("fixed-tsmc", paper_nominal_dyn, D=[2.0, 0.5])
    np.testing.assert_allclose(c.M0, 2 / 0.29 * np.array([2.0, 0.5]))


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_a_batch_gives_the_same_torques_as_single_calls(name, paper_nominal_dyn, rng):
    c = make(name, paper_nominal_dyn)
    q, v = rng.uniform(-3, 3, (6, 2)), rng.uniform(-2, 2, (6, 2))
    t = 0.7
    ref = PaperStep65()(np.full(6, t))
    batch = c.compute_torque(t, q, v, ref)
    for i in range(6):
        one = c.compute_torque(t, q[i], v[i], PaperStep65()(t))
        np.testing.assert_allclose(batch[i], one, rtol=1e-12, atol=1e-10)


def test_a_layer_too_thin_for_the_period_warns(paper_nominal_dyn):
    with pytest.warns(LayerGainWarning, match=r"too thin for dt = 0.001 s.*phi='auto'"):
        make("fixed-tsmc", paper_nominal_dyn, phi=1e-5, dt=1e-3)


def test_auto_layer_keeps_the_sampled_gain_at_kappa(paper_robot, paper_nominal_dyn):
    c = make("fixed-tsmc", paper_nominal_dyn, phi="auto", dt=1e-3, kappa=0.8)
    res = simulate(paper_robot, c, PaperStep65(), duration=2.0, q0=[1.0, 1.5])
    assert res.meta["diagnostics"]["max_layer_gain"] == pytest.approx(0.8, abs=1e-9)
    assert isinstance(c, FixedTSMC)
