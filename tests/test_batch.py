"""The batched simulator and the fixed-time campaign."""

from __future__ import annotations

import numpy as np
import pytest

from fixedtime_robot.analysis.campaign import run_campaign
from fixedtime_robot.cli import main
from fixedtime_robot.controllers.registry import CONTROLLERS
from fixedtime_robot.sim.batch import initial_conditions, simulate_batch
from fixedtime_robot.sim.batch_result import BatchResult
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.simulator import simulate


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_the_batch_equals_the_single_simulator_to_1e_9(name, rng):
    run = build_run("su2020_2dof", "paper-C", name, duration=1.0)  # continuous, with d1
    q0 = run.q0 + rng.normal(size=(4, 2)) * 0.5
    batch = simulate_batch(run.robot, run.controller, run.reference, duration=1.0, q0=q0,
                           disturbance=run.disturbance, record=True, substeps=2)
    for i in range(4):
        one = simulate(run.robot, run.controller, run.reference, duration=1.0, q0=q0[i],
                       disturbance=run.disturbance, substeps=2)
        np.testing.assert_allclose(batch.q[:, i], one.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(batch.tau[:, i], one.tau, rtol=0, atol=1e-9)
        np.testing.assert_allclose(batch.settling[i, 0], one.metrics.settling[1e-2], atol=1e-12)
        assert batch.saturated[i] == int(np.any(np.abs(one.tau_cmd) >= one.tau_max, 1).sum())


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_the_fused_batch_on_two_threads_equals_the_single_simulator_to_1e_9(name, rng):
    """512 rows (the size from which the batch uses its threads): parallel kernels and
    Pinocchio's OpenMP; two rows are checked against the single simulator, and the whole
    batch against the same batch on one thread (bit for bit, the layer's figures included)."""
    import os

    from fixedtime_robot import jit

    T = 0.05
    run = build_run("su2020_2dof", "paper-C", name, duration=T)  # continuous, with d1
    q0 = run.q0 + rng.normal(size=(512, 2)) * 0.3
    kw = dict(duration=T, q0=q0, disturbance=run.disturbance, record=True)
    two = simulate_batch(run.robot, run.controller, run.reference, threads=2, **kw)
    diag_two = run.controller.diagnostics()
    assert jit._parallel_pid == os.getpid()  # the law's parallel kernel ran
    one = simulate_batch(run.robot, run.controller, run.reference, threads=1, **kw)
    assert run.controller.diagnostics() == diag_two
    for key in ("q", "tau", "settling", "max_error", "final_error", "saturated"):
        np.testing.assert_array_equal(getattr(two, key), getattr(one, key), err_msg=key)
    for i in (0, 511):
        single = simulate(run.robot, run.controller, run.reference, duration=T, q0=q0[i],
                          disturbance=run.disturbance)
        np.testing.assert_allclose(two.q[:, i], single.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(two.tau[:, i], single.tau, rtol=0, atol=1e-9)
        assert two.max_error[i] == pytest.approx(np.linalg.norm(single.e, axis=1).max(),
                                                 abs=1e-9)


def test_the_batch_keeps_the_layer_figures_of_every_row_on_two_threads(rng):
    """The auto layer's min/max phi and largest layer gain, kept per chunk and folded, equal
    those of the rows run one by one."""
    run = build_run("su2020_2dof", "generic", "fixed-tsmc", duration=0.05)
    q0 = run.q0 + rng.normal(size=(512, 2)) * 0.3
    simulate_batch(run.robot, run.controller, run.reference, duration=0.05, q0=q0, threads=2)
    got = run.controller.diagnostics()
    lo, hi, gain = np.inf, 0.0, 0.0
    for i in (0, 100, 511):
        simulate(run.robot, run.controller, run.reference, duration=0.05, q0=q0[i])
        d = run.controller.diagnostics()
        lo, hi, gain = min(lo, d["phi_min_used"]), max(hi, d["phi_max_used"]), max(
            gain, d["max_layer_gain"])
    assert got["phi_min_used"] <= lo and got["phi_max_used"] >= hi
    assert got["max_layer_gain"] >= gain * (1 - 1e-12)
    assert got["phi_min_used"] < got["phi_max_used"]


@pytest.mark.parametrize("threads", [1, 2])
def test_the_integral_state_follows_its_rows_when_a_trajectory_stops(threads, rng):
    """computed-torque-integral keeps one integral state per row; when a row stops, the batch
    drops it and the others keep theirs (each equals its single run)."""
    run = build_run("su2020_2dof", "paper-A", "computed-torque-integral", duration=0.5)
    B = 512 if threads == 2 else 4
    q0 = run.reference(0.0).q + rng.normal(size=(B, 2)) * 0.01  # the integrator runs at once
    v0 = np.zeros((B, 2))
    v0[1] = [5.0, -5.0]  # row 1 leaves its error bound after a few steps
    bound = np.full(B, np.inf)
    bound[1] = 0.05
    res = simulate_batch(run.robot, run.controller, run.reference, duration=0.5, q0=q0, v0=v0,
                         error_bound=bound, record=True, threads=threads)
    assert res.diverged.tolist()[:3] == [False, True, False] and res.diverged.sum() == 1
    assert 0.002 < res.diverged_at[1] < 0.05
    for i in (0, 2, B - 1):
        one = simulate(run.robot, run.controller, run.reference, duration=0.5, q0=q0[i])
        np.testing.assert_allclose(res.q[:, i], one.q, rtol=0, atol=1e-9)
        np.testing.assert_allclose(res.tau[:, i], one.tau, rtol=0, atol=1e-9)
    assert np.any(run.controller._z != 0.0)  # the integrator ran in this last single run


def test_a_diverging_trajectory_is_frozen_and_never_counted_as_settled(rng):
    run = build_run("su2020_2dof", "paper-A", "fixed-tsmc")
    q0 = initial_conditions(run.reference(0.0).q, 1.0, 3, 0)
    q0 = np.vstack([q0, run.reference(0.0).q + [400.0, -400.0]])  # past the hold's stability
    res = simulate_batch(run.robot, run.controller, run.reference, duration=3.0, q0=q0,
                         tau_max=np.inf, error_bound=5000.0)
    assert res.diverged.tolist() == [False, False, False, True]
    assert np.isnan(res.settling[3, 0]) and np.isfinite(res.diverged_at[3])
    assert np.all(res.settling[:3, 0] < 1.5)


def test_batch_results_save_and_load(tmp_path, rng):
    run = build_run("su2020_2dof", "paper-B", duration=0.5)
    res = simulate_batch(run.robot, run.controller, run.reference, duration=0.5,
                         q0=run.q0 + rng.normal(size=(3, 2)) * 0.1)
    back = BatchResult.load(res.save(tmp_path / "b.npz"))
    np.testing.assert_array_equal(back.settling, res.settling)
    assert back.t_end == res.t_end and back.q is None


def test_hold_ends_the_batch_early_without_changing_the_settling_times(rng):
    run = build_run("su2020_2dof", "paper-A")
    q0 = initial_conditions(run.reference(0.0).q, 1.0, 8, 3)
    full = simulate_batch(run.robot, run.controller, run.reference, duration=5.0, q0=q0)
    early = simulate_batch(run.robot, run.controller, run.reference, duration=5.0, q0=q0,
                           hold=1.0)
    assert early.t_end < full.t_end
    np.testing.assert_array_equal(early.settling, full.settling)


@pytest.mark.parametrize("realism", [None, "lab"])  # the fused loop and the generic one
def test_a_batch_that_must_all_pass_ends_at_its_first_failure_and_not_before(realism, rng,
                                                                             tmp_path):
    run = build_run("su2020_2dof", "paper-A")
    q0 = initial_conditions(run.reference(0.0).q, 1.0, 6, 3)
    full = simulate_batch(run.robot, run.controller, run.reference, duration=4.0, q0=q0,
                          realism=realism)
    settled = full.settling[:, 0]
    assert np.all(np.isfinite(settled))
    T_pass, T_fail = float(settled.max()) + 0.1, float(np.median(settled))
    passing = simulate_batch(run.robot, run.controller, run.reference, duration=4.0, q0=q0,
                             realism=realism, fail_after=T_pass)
    assert np.isnan(passing.failed_at) and passing.t_end == full.t_end
    np.testing.assert_array_equal(passing.settling, full.settling)
    failing = simulate_batch(run.robot, run.controller, run.reference, duration=4.0, q0=q0,
                             realism=realism, fail_after=T_fail)
    # it ends at the first sample at or after T_fail with a trajectory outside the band
    assert failing.failed_at == failing.t_end
    assert T_fail - 1e-9 <= failing.t_end <= T_fail + 2 * full.dt
    assert np.isnan(failing.settling[:, 0]).sum() == (settled > failing.t_end).sum() > 0
    assert BatchResult.load(failing.save(tmp_path / "b.npz")).failed_at == failing.failed_at


def test_a_batch_that_must_all_pass_ends_at_the_first_divergence():
    run = build_run("su2020_2dof", "paper-A", "fixed-tsmc")
    q0 = np.vstack([run.reference(0.0).q + 0.5, run.reference(0.0).q + [400.0, -400.0]])
    res = simulate_batch(run.robot, run.controller, run.reference, duration=3.0, q0=q0,
                         tau_max=np.inf, error_bound=5000.0, fail_after=2.0)
    assert res.diverged.tolist() == [False, True]
    assert res.t_end == res.failed_at and res.t_end < res.diverged_at[1] + 2 * res.dt < 2.0


@pytest.fixture(scope="module")
def campaign():
    # Theorem 1's setting: any initial error, no joint stops (not clipped to the limits)
    return run_campaign("su2020_2dof", controllers=("fixed-tsmc", "tsmc", "ftsmc"),
                        error_scales=(0.01, 0.1, 1.0, 10.0, 100.0), samples=24,
                        saturation=(False,), workers=2, chunk=12, seed=7, inside_limits=False,
                        duration=10.0)  # runs out: long enough for the finite-time laws


@pytest.mark.slow
def test_fixed_tsmc_never_exceeds_theorem_1_over_four_decades(campaign):
    cells = [c for c in campaign.cells if c.controller == "fixed-tsmc"]
    assert max(c.scale for c in cells) / min(c.scale for c in cells) >= 1e4
    assert campaign.T == pytest.approx(28.32, abs=0.01)
    for c in cells:
        assert c.n_diverged == 0 and c.n_unsettled == 0
        assert c.max <= campaign.T


@pytest.mark.slow
def test_fixed_tsmc_never_exceeds_theorem_1_on_ten_thousand_initial_conditions():
    """Issue 7's acceptance as stated: 10^4 initial conditions over four decades, no saturation."""
    res = run_campaign("su2020_2dof", controllers=("fixed-tsmc",),
                       error_scales=(0.01, 0.1, 1.0, 10.0, 100.0), samples=2000,
                       saturation=(False,), workers=2, chunk=1000, seed=11,
                       inside_limits=False, duration=4.0)  # runs out: settled = stays to 4 s
    assert sum(c.samples for c in res.cells) == 10_000
    assert all(c.n_diverged == 0 and c.n_unsettled == 0 for c in res.cells)
    assert max(c.max for c in res.cells) <= res.T
    assert res.growth("fixed-tsmc", 10.0, 100.0) < 0.10


@pytest.mark.slow
def test_fixed_tsmc_settling_levels_off_while_finite_time_laws_grow(campaign):
    fixed = campaign.growth("fixed-tsmc", 10.0, 100.0)
    assert fixed < 0.10
    assert campaign.growth("tsmc", 10.0, 100.0) > 0.5  # measured +150%
    assert campaign.growth("ftsmc", 10.0, 100.0) > 0.2  # measured +33%
    # reference values of an independent implementation: 1.05 s, 1.77 s, 1.87 s
    assert campaign.cell("fixed-tsmc", 1.0, False).max == pytest.approx(1.05, abs=0.05)
    assert campaign.cell("fixed-tsmc", 100.0, False).max == pytest.approx(1.87, abs=0.1)


def test_a_campaign_past_the_holds_stability_reports_divergence():
    res = run_campaign("su2020_2dof", controllers=("fixed-tsmc",), error_scales=(1000.0,),
                       samples=6, saturation=(False,), workers=1, duration=3.0,
                       inside_limits=False)  # past the joint range: Theorem 1's setting
    cell = res.cell("fixed-tsmc", 1000.0, False)
    assert cell.n_diverged + cell.n_unsettled == 6
    assert not np.isfinite(cell.max) and np.all(np.isnan(cell.settling))
    assert "NO" in res.rows()[0]["max <= T"]


def test_a_small_campaign_runs_on_a_real_dask_local_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        res = run_campaign("su2020_2dof", controllers=("fixed-tsmc",), error_scales=(0.1, 1.0),
                           samples=8, chunk=4, saturation=(False,),
                           scheduler=cluster.scheduler_address, seed=1)
    local = run_campaign("su2020_2dof", controllers=("fixed-tsmc",), error_scales=(0.1, 1.0),
                         samples=8, chunk=4, saturation=(False,), workers=1, seed=1)
    for a, b in zip(res.cells, local.cells):
        np.testing.assert_array_equal(a.settling, b.settling)


def test_campaign_cli_writes_table_plot_and_raw_times(tmp_path, capsys):
    code = main(["campaign", "su2020_2dof", "--laws", "fixed-tsmc", "--error-scales",
                 "0.1,10", "--initial-conditions", "4", "--saturation", "off", "--workers", "1",
                 "--no-progress", "--out", str(tmp_path)])
    assert code == 0
    for name in ("campaign.md", "campaign.csv", "settling.png", "settling.npz"):
        assert (tmp_path / name).is_file()
    assert "fixed-tsmc: T_cert = 28.32 s (Theorem 1" in capsys.readouterr().out


def test_campaign_progress_is_reported():
    seen = []
    run_campaign("su2020_2dof", controllers=("fixed-tsmc",), error_scales=(0.1,), samples=4,
                 chunk=2, saturation=(False,), workers=1, progress=lambda d, t: seen.append(d))
    assert seen == [1, 2]


def test_with_the_torque_limits_the_default_horizon_leaves_room_for_the_saturated_phase():
    """T_cert holds from a trajectory's last sample at a torque limit: the saturated runs get
    3 T + hold, the others T + hold, and each at least T plus one period of the reference (the
    batch runs out its horizon: no early end)."""
    kw = dict(controllers=["fixed-tsmc"], error_scales=[0.1], samples=2, workers=1, hold=0.5)
    off = run_campaign("su2020_2dof", saturation=(False,), **kw)
    both = run_campaign("su2020_2dof", saturation=(False, True), **kw)
    T = off.T_by_controller["fixed-tsmc"]
    from fixedtime_robot.design.verify import verification_horizon
    from fixedtime_robot.sim.build import build_run

    run = build_run("su2020_2dof")
    seen = verification_horizon(run.reference, T, run.duration)
    assert seen >= T + 1.0
    assert off.duration == pytest.approx(max(T + 1.0, seen))
    assert both.duration == pytest.approx(max(3 * T + 1.0, seen))
    assert all(c.n_unsettled == 0 and c.max < T for c in both.cells)
