"""Fair baselines (issue 11): each baseline tuned for the arm by ``from_bounds``, and ``design``
giving the baselines their gains from a target time."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.cli.common import parse_gains as _parse_gains
from fixedtime_robot.controllers._bandwidth import held_radius, hold_bandwidth, torque_bandwidth
from fixedtime_robot.controllers.registry import make_controller_from_bounds
from fixedtime_robot.controllers.smc import fixed_time_sliding_time
from fixedtime_robot.design.baselines import reaching_time
from fixedtime_robot.design.common import InfeasibleTargetError
from fixedtime_robot.design.target import design
from fixedtime_robot.exceptions import InvalidBoundError, InvalidGainError
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.build import build_run

LAWS = ("fixed-tsmc-passivity", "fixed-tsmc", "tsmc", "ftsmc", "computed-torque",
        "computed-torque-integral")
BASELINES = ("tsmc", "ftsmc", "computed-torque-integral")
SAMPLES = 256


@pytest.fixture(scope="module")
def generic_runs():
    """The generic scenario (2.5 s) on two arms without rotor inertia, one set of bounds."""
    out = {}
    for arm in ("panda", "xarm7"):
        bounds = None
        for law in BASELINES:
            run = build_run(arm, "generic", law, bounds=bounds, bound_laws=LAWS,
                            bound_samples=SAMPLES, duration=2.5)
            bounds = run.bounds
            out[arm, law] = (run, run.simulate())
    return out


def _rms_after(res, t0: float) -> float:
    err = np.linalg.norm(res.e[res.t >= t0], axis=1)
    return float(np.sqrt(np.mean(err ** 2)))


def _saturated_after(res, t0: float) -> int:
    return int((np.any(np.abs(res.tau_cmd) > res.tau_max, axis=1) & (res.t >= t0)).sum())


@pytest.mark.parametrize("arm", ["panda", "xarm7"])
def test_the_integral_computed_torque_tracks_to_2e_3_rad_after_2_s(generic_runs, arm):
    _, res = generic_runs[arm, "computed-torque-integral"]
    assert res.ok  # it reached its end (settled into its band or not)
    assert _rms_after(res, 2.0) <= 2e-3  # measured 2.4e-4 (Panda), 7.0e-4 (xarm7) over 5 s
    assert _saturated_after(res, 1.0) == 0


@pytest.mark.parametrize("arm", ["panda", "xarm7"])
@pytest.mark.parametrize("law", ["tsmc", "ftsmc"])
def test_tsmc_and_ftsmc_do_not_chatter_nor_saturate_after_1_s(generic_runs, arm, law):
    run, res = generic_runs[arm, law]
    assert res.ok  # it reached its end (settled into its band or not)
    assert res.metrics.chattering <= 2000.0  # was 4.4e4 N m/s with phi = 0.05
    assert _saturated_after(res, 1.0) == 0
    assert _rms_after(res, 2.0) <= 0.03  # measured 1.1e-2 (Panda), 1.8e-2 (xarm7)
    # the sampling-aware layer kept dt (u/phi) m at its target kappa <= 0.9 at every sample
    d = run.controller.diagnostics()
    assert d["max_layer_gain"] <= run.controller.kappa * (1 + 1e-9)
    assert run.controller.kappa <= 0.9


def test_the_arm_tuning_scales_the_switching_term_by_the_nominal_inertia(generic_runs):
    run, _ = generic_runs["panda", "tsmc"]
    c = run.controller
    assert c.scaled and c.phi == "auto"
    rng = np.random.default_rng(3)
    q = run.q0 + rng.normal(0, 0.1, c.n)
    v = rng.normal(0, 0.5, c.n)
    s = rng.normal(0, 0.2, c.n)
    M = c.nominal.mass_matrix(q)
    lam_min = np.linalg.eigvalsh(M)[0]
    u_a = (c.b0 + c.b1 * np.linalg.norm(q) + c.b2 * v @ v) / lam_min + c.k1  # [rad/s^2]
    edot = max(c.edot_max, float(np.max(np.abs(v))))
    m = c.mu2 * c.lam * c.gamma * edot ** (c.gamma - 1)
    phi = max(c.phi_min, u_a * m * c.dt / c.kappa)
    want = -u_a * M @ (s / (np.abs(s) + phi))
    np.testing.assert_allclose(c.robust_term(q, v, s), want, rtol=1e-10)
    # b0 covers at least the static mismatch the passivity bounds give
    p = run.bounds.passivity
    assert c.b0 >= np.sqrt(p.mu2 * p.M_bar) * (p.beta_g + p.beta_d) * (1 - 1e-12)


def test_computed_torque_is_critically_damped_at_the_bandwidth_the_hold_allows():
    run = build_run("panda", "generic", "computed-torque", bound_samples=64)
    c = run.controller
    omega = float(np.sqrt(c.Kp[0]))
    assert omega == pytest.approx(30.0)  # the torque-limit cap 0.03/dt binds at 1 ms
    np.testing.assert_allclose(c.Kd ** 2, 4 * c.Kp)
    # an arm without effort limits gets the hold's own limit: stable at it, not 5% past it
    free = build_run("double_pendulum", "generic", "computed-torque", bound_samples=64)
    w = float(np.sqrt(free.controller.Kp[0]))
    assert w == pytest.approx(hold_bandwidth(1e-3, [1, 2]), rel=1e-9)
    assert held_radius(w, 1e-3, [1, 2], 2.0) <= 0.95 < held_radius(1.05 * w, 1e-3, [1, 2], 2.0)


def test_the_placed_bandwidth_is_above_the_no_saturation_one_and_none_binds_without_limits():
    panda = build_run("panda", "generic", "computed-torque", bound_samples=64)
    w = torque_bandwidth(Dynamics(panda.nominal), 0.1, 3.0)
    assert 5.0 < w < 30.0  # measured 8.2 rad/s: the 30 rad/s start saturates briefly
    free = build_run("double_pendulum", "generic", "computed-torque", bound_samples=64)
    assert torque_bandwidth(Dynamics(free.nominal), 0.1) == float("inf")


def test_the_tuning_words_pass_through_gain_and_other_words_do_not():
    assert _parse_gains(["tuning=given", "phi=0.05"]) == {"tuning": "given", "phi": 0.05}
    with pytest.raises(InvalidGainError, match=r"--gain phi: expected a number"):
        _parse_gains(["phi=arm"])


def test_the_bandwidth_cap_scales_with_the_control_period():
    for dt in (1e-3, 4e-3):
        run = build_run("ur5", "generic", "computed-torque-integral", dt=dt, bound_samples=64)
        assert float(np.sqrt(run.controller.Kp[0] / 3)) * dt == pytest.approx(0.03)


def test_bad_tuning_and_missing_mu2_are_refused_with_one_line():
    run = build_run("su2020_2dof", "paper-A", "tsmc")
    nom = Dynamics(run.nominal)
    with pytest.raises(InvalidGainError, match=r"tuning must be 'given' or 'arm', got 'fast'"):
        make_controller_from_bounds("tsmc", nom, run.bounds, dt=1e-3, tuning="fast")
    with pytest.raises(InvalidBoundError, match=r"tuning='arm' needs mu2"):
        make_controller_from_bounds("tsmc", nom, run.bounds, dt=1e-3, tuning="arm")
    with pytest.raises(InvalidGainError, match=r"phi='auto' needs lam_inv"):
        make_controller_from_bounds("ftsmc", nom, run.bounds, phi="auto", dt=1e-3,
                                    lam_inv=None)


def test_the_paper_runs_keep_the_papers_baseline_gains():
    for sc in ("paper-A", "paper-B"):
        c = build_run("su2020_2dof", sc, "tsmc").controller
        assert not c.scaled and c.phi in (None, 0.005)
        assert c.params["k1"] == 4.0 and "kappa" not in c.params


@pytest.fixture(scope="module")
def baseline_files(tmp_path_factory):
    out = {}
    d = tmp_path_factory.mktemp("baselines")
    for law in ("tsmc", "computed-torque-integral"):
        res = design("panda", 1.5, law=law, bound_samples=128)
        out[law] = (res, res.controller_file.save(d / f"{law}.json"))
    return out


def test_design_gives_tsmc_the_least_k1_whose_reaching_and_sliding_fit_the_target(
        baseline_files):
    d, _ = baseline_files["tsmc"]
    lam, k1 = d.gains["lam"], d.gains["k1"]
    t_s = lam ** 0.6 * 1.0 ** 0.4 / 0.4  # lambda^(1/gamma) E^(1-1/gamma) / (1 - 1/gamma)
    assert d.parts["sliding"] == pytest.approx(t_s)
    assert t_s == pytest.approx(fixed_time_sliding_time(7))  # matched to the Fixed TSMC's Te
    assert d.T <= 1.5 and d.smallest_T < d.T
    assert reaching_time(k1, 1.0, 5 / 3, lam=lam) + t_s <= 1.5
    assert reaching_time(k1 / 10 ** 0.05, 1.0, 5 / 3, lam=lam) + t_s > 1.5  # the previous k1


@pytest.mark.parametrize("law", ["tsmc", "computed-torque-integral"])
def test_a_baseline_controller_file_rebuilds_the_same_law(baseline_files, law):
    d, path = baseline_files[law]
    run = build_run("panda", controller_file=path)
    assert run.controller.name == law
    for k, v in d.gains.items():
        if k in run.controller.params:
            assert run.controller.params[k] == v, k
    assert json.loads(path.read_text())["design"]["predicted_T"] == pytest.approx(d.T)


@pytest.mark.parametrize("law, match", [
    ("ftsmc", r"ftsmc cannot reach T <= 0\.5 s from initial errors up to 1 rad: its sliding "
              r"phase alone takes 0\.9\d* s; the smallest feasible T is 0\.9\d* s"),
    ("computed-torque", r"computed-torque at the 30 rad/s the 0\.001 s hold and the torque "
                        r"limits allow settles 1 rad to 0\.005 rad in 0\.24\d* s > T = 0\.1 s"),
])
def test_an_infeasible_baseline_target_fails_with_one_line_and_exit_2(tmp_path, capsys, law,
                                                                       match):
    T = "0.5" if law == "ftsmc" else "0.1"
    code = main(["design", "panda", "--T", T, "--law", law, "--bound-samples", "64",
                 "--out", str(tmp_path / "c.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert re.search(match, err[0]), err[0]
    assert not (tmp_path / "c.json").exists()
    with pytest.raises(InfeasibleTargetError, match=match):
        design("panda", float(T), law=law, bound_samples=64)
