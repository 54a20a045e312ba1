"""The metric form's TSMC and FTSMC siblings (tsmc-metric, ftsmc-metric): the default law's
chassis with only the surface replaced, the surface's ODE on s = 0, s decaying with the exact
model, the torque and rate box, no Theorem 1, and a round trip through a controller file."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from fixedtime_robot.controllers.controller_file import (
    ControllerFile,
    model_fingerprint,
    urdf_fingerprint,
)
from fixedtime_robot.controllers.registry import CONTROLLERS, make_controller
from fixedtime_robot.controllers.terminal_metric import FTSMCMetric, TSMCMetric
from fixedtime_robot.exceptions import FixedTimeRobotError, InvalidGainError
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.simulator import simulate
from fixedtime_robot.sim.spec import RunSpec
from fixedtime_robot.trajectories import Constant, Reference

SIBLINGS = ("tsmc-metric", "ftsmc-metric")
BOUNDS = dict(beta_M=0.3, beta_C=0.3, beta_g=3.0, mu1=0.8, mu2=1.2, M_d=8.0)
GAMMA = 5.0 / 3.0


def _surface(law: str, e: np.ndarray, e_dot: np.ndarray, lam: float) -> np.ndarray:
    """s of (66) or (71) with the laws' default exponents."""
    sig = np.sign(e_dot) * np.abs(e_dot) ** GAMMA
    return e + lam * sig if law == "tsmc-metric" else e + np.sign(e) * e ** 2 + lam * sig


def _on_surface_rate(law: str, e: np.ndarray, lam: float) -> np.ndarray:
    """The velocity error on s = 0: e_dot = -Sig^(1/gamma)(w / lam), w = e (+ Sig^2(e))."""
    w = e if law == "tsmc-metric" else e + np.sign(e) * e ** 2
    return -np.sign(w) * (np.abs(w) / lam) ** (1.0 / GAMMA)


@pytest.mark.parametrize("law", SIBLINGS)
def test_the_sibling_is_the_metric_chassis_with_only_its_surface_replaced(law, paper_robot,
                                                                          paper_nominal_dyn):
    """Without limits: tau = M a + C(q, v) v + g - gamma(s) M s, gamma the chassis's, a the
    surface's equivalent acceleration (68)/(70)."""
    rng = np.random.default_rng(7)
    lam, phi, kappa0, r, k, dt = 0.4, 0.05, 3.0, 1.5, 2.0, 1e-3
    law_ = make_controller(law, paper_nominal_dyn, lam=lam, phi=phi, kappa0=kappa0, r=r, k=k,
                           dt=dt, **BOUNDS)
    model, data = paper_nominal_dyn.model, paper_nominal_dyn.model.createData()
    for _ in range(20):
        q, v = rng.uniform(-1, 1, 2), rng.uniform(-2, 2, 2)
        rq, rv, ra = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        e, e_dot = q - rq, v - rv
        s = _surface(law, e, e_dot, lam)
        c_e = 1.0 if law == "tsmc-metric" else 1.0 + 2.0 * np.abs(e)
        a = ra - c_e * np.sign(e_dot) * np.abs(e_dot) ** (2 - GAMMA) / (lam * GAMMA)
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        norm = math.sqrt(s @ M @ s)
        eps_M = max(1 / law_.mu1 - 1, 1 - 1 / law_.mu2)
        u = (k + min(0.3 * np.linalg.norm(a), eps_M * math.sqrt(a @ M @ a))
             + 0.3 * (v @ v) + 3.0)
        gam = kappa0 * min(norm / math.sqrt(8.0), law_.S_star) ** (r - 1) + u / (norm + phi)
        expected = M @ a + pin.rnea(model, data, q, v, np.zeros(2)) - gam * M @ s
        tau = law_.compute_torque(0.0, q, v, Reference(rq, rv, ra))
        np.testing.assert_allclose(law_.s, s, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(tau, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("law", SIBLINGS)
def test_on_the_surface_the_closed_loop_follows_the_surface_ode(law, paper_robot):
    """Exact model, no limits, started on s = 0 at rest of the set point's velocity: e follows
    e_dot = -Sig^(1/gamma)(w/lam) to within the 1 ms hold's lag (physical: 1e-2 rad)."""
    lam, e0 = 0.5, np.array([0.3, -0.2])
    exact = Dynamics(paper_robot.model)
    law_ = make_controller(law, exact, lam=lam, phi="auto", dt=1e-3, edot_max=0.5,
                           **{**BOUNDS, "beta_M": 0.0, "beta_C": 0.0, "beta_g": 0.0,
                              "mu1": 1.0, "mu2": 1.0})
    q_d = np.array([0.5, 1.0])
    res = simulate(paper_robot, law_, Constant(q_d), duration=0.6, q0=q_d + e0,
                   v0=_on_surface_rate(law, e0, lam), tau_max=np.inf)
    ode = solve_ivp(lambda t, e: _on_surface_rate(law, e, lam), (0.0, 0.6), e0,
                    t_eval=res.t, rtol=1e-8, atol=1e-10)
    assert np.max(np.abs(res.e - ode.y.T)) < 1e-2
    assert np.max(np.abs(res.s)) < 2e-2  # it stays near the surface


@pytest.mark.parametrize("law", SIBLINGS)
def test_with_the_exact_model_and_no_limits_s_decays(law, paper_robot):
    exact = Dynamics(paper_robot.model)
    law_ = make_controller(law, exact, lam=0.5, phi="auto", dt=1e-3, **BOUNDS)
    q_d = np.array([0.5, 1.0])
    res = simulate(paper_robot, law_, Constant(q_d), duration=3.0, q0=q_d + [0.8, -0.6],
                   tau_max=np.inf)
    s = np.linalg.norm(res.s, axis=1)
    assert s[-1] < 1e-2 * s[0]
    assert np.all(s <= s[0] * 1.05)  # never grows past its start (5 %: the hold)
    assert np.linalg.norm(res.e[-1]) < 5e-3


@pytest.mark.parametrize("law", SIBLINGS)
def test_the_siblings_torque_respects_the_torque_box_and_the_rate_box(law, paper_robot,
                                                                     paper_nominal_dyn):
    rate, dt, lim = 2000.0, 1e-3, np.array([20.0, 8.0])
    law_ = make_controller(law, paper_nominal_dyn, lam=0.5, phi="auto", dt=dt, k=50.0,
                           torque_rate=rate, **BOUNDS)
    law_.set_torque_limits(lim)
    res = simulate(paper_robot, law_, Constant([0.5, 1.0]), duration=1.0, q0=[1.5, 0.0],
                   tau_max=lim)
    assert np.all(np.abs(res.tau_cmd) <= lim * (1 + 1e-12))
    steps = np.abs(np.diff(res.tau_cmd, axis=0))
    assert np.all(steps <= 0.9 * rate * dt * (1 + 1e-9))  # RATE_SHARE of the rate limit


@pytest.mark.parametrize("law", SIBLINGS)
def test_the_siblings_have_no_theorem_1(law, paper_nominal_dyn):
    law_ = make_controller(law, paper_nominal_dyn, **BOUNDS)
    assert not hasattr(law_, "convergence_time")
    assert law_.surface_slope() > 0


@pytest.mark.parametrize(("law", "gains", "message"), [
    ("tsmc-metric", {"m": 4}, r"m and n must be positive odd integers, got m=4, n=3"),
    ("tsmc-metric", {"m": 7}, r"m/n must be in \(1, 2\), got 7/3"),
    ("tsmc-metric", {"lam": 0.0}, r"lam must be in \(0, inf\), got 0.0"),
    ("ftsmc-metric", {"Gamma2": 2.5}, r"Gamma2 must be in \(1, 2\)"),
    ("ftsmc-metric", {"Gamma1": 1.5}, r"Gamma1 must exceed Gamma2 entry-wise"),
    ("ftsmc-metric", {"edot_max": -1.0}, r"edot_max must be in \(0, inf\), got -1.0"),
    ("tsmc-metric", {"K1": 2.0}, r"tsmc-metric has no gain 'K1'"),
])
def test_bad_sibling_gains_are_refused_with_the_value_and_the_range(law, gains, message,
                                                                   paper_nominal_dyn):
    with pytest.raises(InvalidGainError, match=message):
        make_controller(law, paper_nominal_dyn, **{**BOUNDS, **gains})
    assert issubclass(InvalidGainError, FixedTimeRobotError)


def test_the_siblings_are_registered_beside_the_paper_baselines():
    assert CONTROLLERS["tsmc-metric"] is TSMCMetric
    assert CONTROLLERS["ftsmc-metric"] is FTSMCMetric
    assert {"tsmc", "ftsmc", "fixed-tsmc-metric"} <= set(CONTROLLERS)


@pytest.mark.parametrize("law", SIBLINGS)
def test_a_sibling_round_trips_through_a_controller_file(law, tmp_path):
    gains = {"lam": 0.4, "phi": "auto", "k": 3.0, "edot_max": 0.5, "torque_rate": 5000.0}
    run = build_run("su2020_2dof", "paper-A", law, gains=gains, duration=0.5)
    robot, ctrl = run.robot, run.controller
    cf = ControllerFile(
        law=law, gains={k: v for k, v in ctrl.params.items() if k != "dt"},
        bounds=run.bounds.to_dict(),
        nominal={k: v for k, v in run.meta["nominal"].items() if k != "controller_file"},
        robot=robot.name, scenario=run.meta["scenario"],
        armature=np.asarray(robot.armature).tolist(),
        urdf_sha256=urdf_fingerprint(robot.urdf_path),
        nominal_sha256=model_fingerprint(run.nominal), dt=run.dt if hasattr(run, "dt") else
        1e-3)
    path = cf.save(tmp_path / "sibling.json")
    again = build_run(RunSpec("su2020_2dof", controller_file=str(path), duration=0.5))
    assert type(again.controller) is type(ctrl)
    assert again.controller.params == ctrl.params
    a, b = run.simulate(), again.simulate()
    np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-12)


@pytest.mark.parametrize(("law", "expected"), [
    ("fixed-tsmc-metric", ["fixed-tsmc-metric", "fixed-tsmc", "tsmc-metric", "ftsmc-metric",
                           "computed-torque-integral"]),
    ("fixed-tsmc", ["fixed-tsmc-metric", "fixed-tsmc", "tsmc", "ftsmc",
                    "computed-torque-integral"]),
])
def test_a_default_law_file_brings_the_siblings_in_place_of_the_constant_m0_baselines(law,
                                                                                      expected):
    from types import SimpleNamespace

    from fixedtime_robot.analysis.comparison import with_siblings

    laws = ["fixed-tsmc-metric", "fixed-tsmc", "tsmc", "ftsmc", "computed-torque-integral"]
    assert with_siblings(laws, SimpleNamespace(law=law)) == expected
    assert with_siblings(laws, None) == laws


def test_compare_says_which_gains_each_law_ran_with(tmp_path):
    from fixedtime_robot.analysis.comparison import compare

    cmp_ = compare("su2020_2dof", ["fixed-tsmc-metric", "tsmc-metric"], "paper-B",
                   duration=0.2, out=tmp_path)
    md = (tmp_path / "metrics.md").read_text()
    for law in ("fixed-tsmc-metric", "tsmc-metric"):
        assert f"- {law}: the scenario's defaults: " in md
        assert cmp_.tuning[law] in md
    assert "lam=1" in cmp_.tuning["tsmc-metric"] and "K1=2" in cmp_.tuning["fixed-tsmc-metric"]


def test_design_refuses_a_sibling_it_cannot_verify_in_one_line_that_says_why():
    from fixedtime_robot.design.common import InfeasibleTargetError
    from fixedtime_robot.design.target import design

    with pytest.raises(InfeasibleTargetError) as info:
        design("su2020_2dof", 0.1, law="tsmc-metric", verify_samples=4, bound_samples=256)
    text = str(info.value)
    assert "\n" not in text
    assert "no gains of tsmc-metric settle" in text and "no Theorem 1" in text
