"""The realism layer: off it is today's simulator bit for bit; on, each part does what it says."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pinocchio as pin
import pytest

from fixedtime_robot.controllers.base import Controller
from fixedtime_robot.controllers.registry import make_controller
from fixedtime_robot.exceptions import InvalidArgumentError, UnknownNameError
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.batch import simulate_batch
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.noise import velocity_noise_bound
from fixedtime_robot.sim.realism import LEVANT_ACCURACY, PROFILES, Realism, resolve_realism
from fixedtime_robot.sim.results import SimulationResult
from fixedtime_robot.sim.sensing import start_realism
from fixedtime_robot.sim.simulator import simulate
from fixedtime_robot.trajectories import Constant

ARRAYS = ("q", "v", "tau", "tau_cmd", "e", "s")


def assert_identical(a, b):
    for k in ARRAYS:
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.status == b.status


# ------------------------------------------------------------------ off = today, bit for bit
@pytest.mark.parametrize(("robot", "scenario", "duration"), [
    ("su2020_2dof", "paper-A", None), ("su2020_2dof", "paper-X", None),
    ("panda", "generic", 2.0)])
@pytest.mark.slow
def test_ideal_and_identity_realism_are_bit_for_bit_todays_simulator(robot, scenario, duration):
    run = build_run(robot, scenario, "fixed-tsmc", duration=duration)
    none = run.simulate()
    assert_identical(none, run.simulate(realism="ideal"))
    # every parameter at its identity value, through the realism code path
    identity = run.simulate(realism=Realism())
    assert "realism" in identity.meta
    assert_identical(none, identity)
    assert np.array_equal(identity.q_meas, none.q) and np.array_equal(identity.v_meas, none.v)


def test_the_batch_with_ideal_or_identity_realism_is_bit_for_bit_the_batch_without(rng):
    run = build_run("su2020_2dof", "paper-X", "tsmc", duration=1.0)
    q0 = rng.normal(size=(3, 2)) * 0.2
    kw = dict(duration=1.0, q0=q0, record=True, tau_max=run.tau_max)
    ref = simulate_batch(run.robot, run.controller, run.reference, **kw)
    for realism in ("ideal", Realism(), [Realism()] * 3):
        other = simulate_batch(run.robot, run.controller, run.reference, realism=realism, **kw)
        assert np.array_equal(ref.q, other.q) and np.array_equal(ref.tau, other.tau)


def test_the_batch_under_lab_equals_the_single_simulator_under_lab_to_1e_9(rng):
    run = build_run("su2020_2dof", "paper-X", "fixed-tsmc", duration=0.5)
    q0 = rng.normal(size=(3, 2)) * 0.1
    batch = simulate_batch(run.robot, run.controller, run.reference, duration=0.5, q0=q0,
                           tau_max=run.tau_max, record=True, realism="lab")
    for i in range(3):
        one = simulate(run.robot, run.controller, run.reference, duration=0.5, q0=q0[i],
                       tau_max=run.tau_max, realism="lab")
        np.testing.assert_allclose(batch.q[:, i], one.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(batch.tau[:, i], one.tau, rtol=0, atol=1e-9)


# ------------------------------------------------------------------ what the law sees
class Spy(Controller):
    """Computed torque that records every (q, v) it is given."""

    name = "spy"

    def __init__(self, nominal):
        super().__init__(nominal)
        self.inner = make_controller("computed-torque", nominal)
        self.seen: list[tuple[np.ndarray, np.ndarray]] = []

    def compute_torque(self, t, q, v, ref):
        self.seen.append((np.array(q), np.array(v)))
        out = self.inner.compute_torque(t, q, v, ref)
        self.s = self.inner.s
        return out


@pytest.mark.parametrize("counts", [2**10, 10_000, 2**16])
def test_with_quantisation_the_controllers_positions_are_multiples_of_the_quantum(counts):
    run = build_run("su2020_2dof", "paper-X", "fixed-tsmc", duration=0.3)
    spy = Spy(run.controller.nominal)
    res = simulate(run.robot, spy, run.reference, duration=0.3, q0=[0.3, -0.3],
                   tau_max=run.tau_max,
                   realism=Realism(encoder_counts=counts, position_noise=1e-4))
    quantum = 2 * np.pi / counts
    q_seen = np.array([q for q, _ in spy.seen])
    ratio = q_seen / quantum
    np.testing.assert_allclose(ratio, np.round(ratio), rtol=0, atol=1e-6)
    assert np.all(np.abs(q_seen - res.q) <= quantum / 2 + 4.5e-4)  # + 4.5 sigma of noise
    np.testing.assert_array_equal(res.q_meas, q_seen)
    assert len(np.unique(q_seen[:, 0])) > 5  # it moved through several counts


def test_a_prismatic_joint_is_quantised_by_its_step_in_metres():
    model = pin.Model()
    j = model.addJoint(0, pin.JointModelPZ(), pin.SE3.Identity(), "slide")
    model.appendBodyToJoint(j, pin.Inertia.FromSphere(2.0, 0.1), pin.SE3.Identity())
    model.gravity.linear = np.zeros(3)
    dyn = Dynamics(model)
    spy = Spy(dyn)
    simulate(dyn, spy, Constant([0.3]), duration=0.2, q0=[0.0],
             realism=Realism(encoder_counts=16, prismatic_step=1e-3))
    q_seen = np.array([q for q, _ in spy.seen])[:, 0]
    np.testing.assert_allclose(q_seen / 1e-3, np.round(q_seen / 1e-3), atol=1e-9)
    assert q_seen.max() > 0.01  # moving, seen in millimetres, not in 2 pi / 16


@pytest.mark.parametrize("d", [1, 3])
def test_with_a_delay_of_d_samples_the_applied_torque_is_the_command_from_d_samples_before(d):
    run = build_run("su2020_2dof", "paper-X", "fixed-tsmc", duration=0.5)
    res = run.simulate(realism=Realism(delay=d))
    sat = np.clip(res.tau_cmd, -res.tau_max, res.tau_max)
    np.testing.assert_array_equal(res.tau[d:], sat[:-d])
    np.testing.assert_array_equal(res.tau[:d], 0.0)
    assert np.abs(res.tau_cmd[0]).max() > 0  # the law did ask for a torque at k = 0


def test_dac_quantisation_puts_every_applied_torque_on_the_dac_grid():
    run = build_run("su2020_2dof", "paper-X", "tsmc", duration=0.5)
    res = run.simulate(realism=Realism(dac_bits=8))
    quantum = 2 * res.tau_max / 2**8
    np.testing.assert_allclose(res.tau / quantum, np.round(res.tau / quantum), atol=1e-9)
    assert np.abs(res.tau - np.clip(res.tau_cmd, -30, 30)).max() <= quantum.max() / 2 + 1e-12


def test_the_actuator_lag_is_a_first_order_filter_of_the_command():
    run = build_run("su2020_2dof", "paper-X", "ftsmc", duration=0.3)
    res = run.simulate(realism=Realism(actuator_lag=5e-3))
    a = 1 - np.exp(-1e-3 / 5e-3)
    sat = np.clip(res.tau_cmd, -30, 30)
    y = np.zeros(2)
    for k in range(res.t.size):
        y = y + a * (sat[k] - y)
        np.testing.assert_allclose(res.tau[k], y, atol=1e-12)


class Zero(Controller):
    name = "zero"

    def compute_torque(self, t, q, v, ref):
        self.s = np.zeros_like(q)
        return np.zeros_like(q)


@pytest.mark.parametrize("friction", [dict(viscous=0.5), dict(coulomb=1.0),
                                      dict(viscous=0.2, coulomb=0.5, coulomb_velocity=0.2)])
def test_friction_dissipates_the_energy_of_a_moving_arm_with_zero_torque(friction):
    run = build_run("su2020_2dof", "paper-X", duration=2.0)  # horizontal: energy is kinetic
    model = run.robot.model
    data = model.createData()

    def energy(res):
        return np.array([pin.computeKineticEnergy(model, data, q, v)
                         for q, v in zip(res.q, res.v)])

    kw = dict(duration=2.0, q0=[0.0, 0.5], v0=[2.0, -1.5], tau_max=np.inf, substeps=2)
    free = energy(simulate(run.robot, Zero(run.controller.nominal), run.reference, **kw))
    rubbed = energy(simulate(run.robot, Zero(run.controller.nominal), run.reference,
                             realism=Realism(**friction), **kw))
    assert np.ptp(free) / free[0] < 1e-8  # no friction: the RK4 arm keeps its energy
    assert np.all(np.diff(rubbed) < 0)  # with friction it decreases at every step
    assert rubbed[-1] < 0.9 * rubbed[0]


def test_a_too_stiff_smooth_friction_for_the_rk4_step_is_refused_with_the_fix():
    run = build_run("su2020_2dof", "paper-X", duration=0.1)
    with pytest.raises(InvalidArgumentError, match=r"friction too stiff .*substeps >= \d+"):
        run.simulate(realism=Realism(coulomb=5.0, coulomb_velocity=1e-4,
                                     friction_model="smooth"))


def test_a_payload_loads_the_true_plant_only():
    run = build_run("su2020_2dof", "paper-X", "fixed-tsmc", duration=1.0)
    dyn = Dynamics(run.robot.model)
    state = start_realism(Realism(payload=2.0), 2, 1e-3, model=run.robot.model)
    heavy, _ = state.plant(dyn)
    q = np.array([0.3, 0.4])
    dM = heavy.mass_matrix(q) - dyn.mass_matrix(q)
    # a point mass at the tool, r2 = 0.8 m past joint 2 and 1.0 m + 0.8 m ... from joint 1
    assert dM[1, 1] == pytest.approx(2.0 * 0.8**2)
    assert np.linalg.eigvalsh(dM).min() >= -1e-12
    light = run.simulate()
    loaded = run.simulate(realism=Realism(payload=2.0))
    assert loaded.ok and not np.array_equal(light.q, loaded.q)
    assert np.abs(loaded.e).max() < 0.05  # still tracks: the laws are robust to it


# ------------------------------------------------------------------ velocity estimators
def _estimate(realism, f, fdot, dt, T):
    state = start_realism(realism, 1, dt, q0=[f(0.0)], v0=[fdot(0.0)])
    t = np.arange(int(round(T / dt))) * dt
    est = np.array([state.sense(k, np.array([f(tk)]), np.array([fdot(tk)]))[1][0]
                    for k, tk in enumerate(t)])
    return t, est, fdot(t)


@pytest.mark.parametrize("dt", [1e-3, 1e-4])
def test_levant_recovers_a_sinusoid_from_quantised_positions_within_its_accuracy(dt):
    r"""|z1 - f'| <= a (sqrt(eps L) + L tau) (Levant 1998, 2003), eps = Delta/2, a = 2."""
    A, w = 1.0, 2 * np.pi
    L = 2 * A * w**2  # a Lipschitz constant of f' (twice the true one)
    errors = {}
    for counts in (2**10, 2**13, 2**16):
        realism = Realism(encoder_counts=counts, velocity="levant", levant_L=L)
        t, est, true = _estimate(realism, lambda x: A * np.sin(w * x),
                                 lambda x: A * w * np.cos(w * x), dt, 3.0)
        err = np.abs(est - true)[t >= 1.0].max()  # after the differentiator's convergence
        eps = np.pi / counts
        bound = LEVANT_ACCURACY * (np.sqrt(eps * L) + L * dt)
        assert err <= bound, (counts, err, bound)
        assert err <= velocity_noise_bound(realism, dt)[0]
        errors[counts] = err
    if dt == 1e-4:  # L tau small: the error follows eps^(1/2); 64x finer -> about 8x smaller
        assert 4.0 < errors[2**10] / errors[2**16] < 10.0


def test_the_filtered_difference_stays_within_its_quantisation_bound_a_delta_over_dt():
    realism = Realism(encoder_counts=2**12, velocity="difference", velocity_cutoff=100.0)
    t, est, true = _estimate(realism, lambda x: 0.5 * np.sin(3 * x),
                             lambda x: 1.5 * np.cos(3 * x), 1e-3, 2.0)
    lag = 1.5 * 9 / (2 * np.pi * 100.0)  # |f''| / (2 pi fc): the filter's lag error
    assert np.abs(est - true).max() <= velocity_noise_bound(realism, 1e-3)[0] + lag
    raw = Realism(encoder_counts=2**12, velocity="difference")
    _, est_raw, _ = _estimate(raw, lambda x: 0.5 * np.sin(3 * x),
                              lambda x: 1.5 * np.cos(3 * x), 1e-3, 2.0)
    assert np.std(est_raw - true) > 2 * np.std(est - true)  # the filter does filter (2.6x)


def test_noise_is_seeded_and_the_seed_changes_it():
    run = build_run("su2020_2dof", "paper-X", "tsmc", duration=0.3)
    noisy = Realism(position_noise=1e-4, torque_noise=0.05, jitter=1e-5, seed=3)
    a, b = run.simulate(realism=noisy), run.simulate(realism=noisy)
    c = run.simulate(realism=dataclasses.replace(noisy, seed=4))
    assert np.array_equal(a.q_meas, b.q_meas) and np.array_equal(a.tau, b.tau)
    assert not np.array_equal(a.q_meas, c.q_meas)
    assert np.all(np.abs(a.tau) <= 30.0)  # the amplifier's limit holds with noise too


# ------------------------------------------------------------------ profiles and files
def test_profiles_files_and_overrides_resolve(tmp_path):
    assert resolve_realism(None) is None and resolve_realism("ideal") is None
    lab = resolve_realism("lab")
    assert lab.encoder_counts == 10_000 and lab.delay == 1 and lab.velocity == "difference"
    assert resolve_realism("industrial").encoder_counts == 2**20
    assert resolve_realism("lab", {"delay": 2}).delay == 2
    assert resolve_realism("ideal", {"delay": 2}) == Realism(delay=2)
    (tmp_path / "r.json").write_text(json.dumps({"profile": "lab", "viscous": [0.1, 0.2]}))
    from_json = resolve_realism(tmp_path / "r.json")
    assert from_json.viscous == (0.1, 0.2) and from_json.encoder_counts == 10_000
    (tmp_path / "r.toml").write_text('encoder_counts = 4096\nvelocity = "levant"\n')
    assert resolve_realism(str(tmp_path / "r.toml")) == Realism(encoder_counts=4096,
                                                                velocity="levant")
    assert Realism.from_dict(lab.to_dict()) == lab
    assert "delay=1" in lab.describe() and PROFILES["ideal"].describe().endswith("ideal")


@pytest.mark.parametrize(("spec", "error", "message"), [
    ("bench", UnknownNameError, "unknown realism profile 'bench'"),
    ({"delays": 1}, UnknownNameError, "unknown realism parameter 'delays'"),
    ({"delay": 1.5}, InvalidArgumentError,
     r"delay must be an integer >= 0, at most 1000000 \[samples\], got 1.5"),
    ({"velocity": "kalman"}, InvalidArgumentError, "velocity must be one of true, difference"),
    ({"encoder_counts": 0}, InvalidArgumentError, r"encoder_counts must be finite and > 0"),
    ({"viscous": -1}, InvalidArgumentError, r"viscous must be finite and >= 0"),
    ({"dac_bits": 1}, InvalidArgumentError, r"dac_bits must be an integer in \[2, 64\]"),
    ("nofile.json", InvalidArgumentError, "realism file not found"),
])
def test_bad_realism_parameters_are_rejected_with_the_valid_range(spec, error, message):
    with pytest.raises(error, match=message):
        resolve_realism(spec)


def test_a_per_joint_parameter_of_the_wrong_length_is_refused():
    run = build_run("su2020_2dof", "paper-X", duration=0.1)
    with pytest.raises(InvalidArgumentError, match="viscous has 3 entries, the arm has 2"):
        run.simulate(realism=Realism(viscous=(0.1, 0.2, 0.3)))


# ------------------------------------------------------------------ results
def test_results_record_measured_and_true_states_and_old_files_still_load(tmp_path):
    res = build_run("su2020_2dof", "paper-X", "tsmc", duration=0.5).simulate(realism="lab")
    assert not np.array_equal(res.q_meas, res.q)
    np.testing.assert_array_equal(res.e, res.q - res.q_des)  # metrics on the true error
    res.save(tmp_path / "new")
    back = SimulationResult.load(tmp_path / "new")
    np.testing.assert_array_equal(back.q_meas, res.q_meas)
    np.testing.assert_array_equal(back.v_meas, res.v_meas)
    assert back.meta["realism"]["encoder_counts"] == 10_000
    # a result written before q_meas existed
    old = tmp_path / "old"
    res.save(old)
    with np.load(old / "result.npz") as z:
        arrays = {k: z[k] for k in z.files if k not in ("q_meas", "v_meas")}
    np.savez_compressed(old / "result.npz", **arrays)
    legacy = SimulationResult.load(old)
    np.testing.assert_array_equal(legacy.q_meas, legacy.q)


# ------------------------------------------------------------------ command line and campaign
def test_simulate_cli_takes_a_profile_and_single_parameters(tmp_path, capsys):
    from fixedtime_robot.cli import main

    out = tmp_path / "x"
    assert main(["simulate", "su2020_2dof", "--scenario", "paper-X", "--duration", "0.5",
                 "--realism", "lab", "--realism-set", "delay=2", "--realism-set",
                 "encoder_counts=40000", "--out", str(out), "--no-plot"]) == 0
    assert "the metrics above are on the true error" in capsys.readouterr().out
    res = SimulationResult.load(out)
    assert res.meta["realism"]["delay"] == 2 and res.meta["realism"]["encoder_counts"] == 40000
    assert res.meta["realism"]["velocity_cutoff"] == 100.0  # the rest is lab's
    ratio = res.q_meas / (2 * np.pi / 40000)
    np.testing.assert_allclose(ratio, np.round(ratio), atol=1e-6)


@pytest.mark.parametrize(("argv", "message"), [
    (["--realism", "bench"], "unknown realism profile 'bench'"),
    (["--realism-set", "delay"], "--realism-set expects NAME=VALUE"),
    (["--realism-set", "delay=-1"], "delay must be an integer >= 0"),
])
def test_bad_realism_on_the_command_line_is_one_line_and_exit_2(argv, message, capsys):
    from fixedtime_robot.cli import main

    assert main(["simulate", "su2020_2dof", "--no-plot", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err


def test_compare_under_realism_says_so_and_applies_it_to_every_law(tmp_path):
    from fixedtime_robot.analysis.comparison import compare

    cmp_ = compare("su2020_2dof", ["fixed-tsmc", "tsmc"], "paper-X", out=tmp_path,
                   duration=0.3, realism="lab")
    assert all(r.meta["realism"]["encoder_counts"] == 10_000 for r in cmp_.results.values())
    assert "Realism lab" in (tmp_path / "metrics.md").read_text()


def test_campaign_cli_under_lab_labels_theorem_1_as_outside_its_setting(tmp_path, capsys):
    from fixedtime_robot.cli import main

    assert main(["campaign", "su2020_2dof", "--laws", "fixed-tsmc", "--error-scales",
                 "0.1", "--initial-conditions", "2", "--saturation", "both", "--workers", "1",
                 "--duration", "3", "--no-progress", "--realism", "lab",
                 "--out", str(tmp_path)]) == 0
    md = (tmp_path / "campaign.md").read_text()
    assert "outside Theorem 1's setting" in md
    rows = [line for line in md.splitlines() if line.startswith("| fixed-tsmc")]
    assert len(rows) == 2 and all("(outside Thm 1: realism)" in r for r in rows)
    assert all("| 0 | 0 |" in r for r in rows)  # settled, none diverged


# ------------------------------------------------------------------ phi="auto" under sensing
@pytest.mark.parametrize("d", [0, 1, 2, 3])
def test_the_delayed_layer_limit_is_where_the_sampled_loop_loses_stability(d):
    from fixedtime_robot.sim.noise import delayed_kappa

    limit = 2 * delayed_kappa(1.0, d)  # 2 sin(pi / (2 (2d + 1)))
    for g, stable in ((0.98 * limit, True), (1.02 * limit, False)):
        poly = np.zeros(d + 2)
        poly[0], poly[1], poly[-1] = 1.0, -1.0, g  # z^(d+1) - z^d + g
        if d == 0:
            poly = np.array([1.0, g - 1.0])
        assert (np.abs(np.roots(poly)).max() < 1.0) == stable
    assert delayed_kappa(0.8, 0) == pytest.approx(0.8)
    assert delayed_kappa(0.8, 1) == pytest.approx(0.4)


def test_phi_auto_under_realism_widens_its_floor_to_the_sensing_noise_and_slows_for_delay():
    from fixedtime_robot.sim.noise import sliding_noise_bound

    ideal = build_run("su2020_2dof", "generic", "fixed-tsmc", bound_samples=256)
    lab = build_run("su2020_2dof", "generic", "fixed-tsmc", bound_samples=256, realism="lab")
    c = lab.controller
    floor = sliding_noise_bound(PROFILES["lab"], 1e-3, K1=c.K1, alpha=c.alpha, delta=c.delta,
                                D=c.D, n=2)
    # the filtered difference at 100 Hz: a Delta / dt = 0.467 * 2 pi / 1e4 / 1e-3 = 0.29 rad/s
    a = 1 - np.exp(-2 * np.pi * 100 * 1e-3)
    ds = a * 2 * np.pi / 1e4 / 1e-3 + c.K1 * c.delta ** (c.alpha - 1) * np.pi / 1e4
    assert a * 2 * np.pi / 1e4 / 1e-3 == pytest.approx(0.2931, rel=1e-3)
    assert floor == pytest.approx(np.sqrt(np.sum(c.D * ds**2)), rel=1e-9)
    assert c.phi_min == pytest.approx(floor) and ideal.controller.phi_min == 1e-4
    assert c.kappa == pytest.approx(0.4) and ideal.controller.kappa == 0.8
    assert lab.meta["realism_layer"] == {"phi_min": c.phi_min, "kappa": c.kappa}
    fixed = build_run("su2020_2dof", "paper-X", "fixed-tsmc", realism="lab").controller
    assert fixed.phi == 0.005 and fixed.kappa == 0.8  # a fixed layer is left alone


def test_reproduce_runs_take_the_same_realism_for_every_law():
    from fixedtime_robot.analysis.reproduction import run_all

    runs = run_all({"X": ("paper-X", ("tsmc",))}, realism="lab")
    for res in runs["X"].values():
        assert res.meta["realism"] == PROFILES["lab"].to_dict()
        assert not np.array_equal(res.q_meas, res.q)


@pytest.mark.parametrize("law", ["fixed-tsmc", "fixed-tsmc-passivity"])
def test_the_sensing_aware_layer_is_the_layer_the_law_runs_with(law):
    """sensing_layer changes kappa and phi_min after the law is built: the run must use them,
    exactly as a law built with those values from the start (it once kept its kernels' packed
    copy of the layer, and the adaptation was silently lost)."""
    adapted = build_run("panda", "generic", law, realism="industrial", bound_samples=256,
                        duration=0.3)
    layer = adapted.controller.layer
    assert adapted.meta["realism_layer"]["kappa"] == layer.kappa < 0.8  # one-sample delay
    assert layer.packed()[2:4].tolist() == [layer.phi_min, layer.kappa]
    given = build_run("panda", "generic", law, bound_samples=256, duration=0.3,
                      gains={"kappa": layer.kappa, "phi_min": layer.phi_min})
    plain = build_run("panda", "generic", law, bound_samples=256, duration=0.3)
    bench = adapted.realism
    a, g = adapted.simulate(), given.simulate(realism=bench)
    p = plain.simulate(realism=bench)  # the same bench, the layer not adapted
    np.testing.assert_array_equal(a.tau, g.tau)
    assert float(np.max(np.abs(a.tau - p.tau))) > 1e-6
