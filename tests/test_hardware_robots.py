"""The robot backends end to end without hardware: ``franka`` through pylibfranka against
franky-sim on 127.0.0.1 (skipped only when the ``franka-sim`` extra is absent), ``ur`` against a
faithful fake of ur_rtde's two interfaces (tests/fakes/fake_rtde.py)."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin
import pytest
from fakes import fake_rtde

from fixedtime_robot.cli import main
from fixedtime_robot.design.target import design
from fixedtime_robot.hardware.backend import BackendError, Compensation
from fixedtime_robot.hardware.loop import check_start, run_loop
from fixedtime_robot.hardware.safety import SafetyLimits
from fixedtime_robot.hardware.session import prepare
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.spec import RunSpec
from fixedtime_robot.trajectories import Sinusoid

HOST = "127.0.0.1"
UR = (fake_rtde.RTDEControlInterface, fake_rtde.RTDEReceiveInterface)


# ---------------------------------------------------------------- ur, against the fake
@pytest.fixture(scope="module")
def ur5_file(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("ur") / "ur5.json"
    d = design("ur5", 5.0, dt=2e-3, bound_samples=128, verify=False)
    return str(d.controller_file.save(path))


@pytest.fixture
def ur_robot(ur5_file):
    run, _ = prepare(RunSpec("ur5", controller_file=ur5_file), "ur", host=HOST, interfaces=UR)
    # one controller step per period: deterministic in robot time on a loaded machine
    robot = fake_rtde.FakeURController(HOST, model=run.robot.model, q0=run.q0, wall_clock=False)
    yield robot
    robot.close()


def _ur_run(ur5_file, duration=3.0, adds_gravity=True, **safety):
    run, be = prepare(RunSpec("ur5", controller_file=ur5_file), "ur", host=HOST, interfaces=UR)
    if not adds_gravity:  # a backend that forgets the controller adds g(q)
        be.adds = Compensation(gravity=False)
    be.connect()
    try:
        return run_loop(be, run.controller, run.reference, nominal=run.nominal,
                        model=run.robot.model, duration=duration,
                        safety=SafetyLimits(deadline=0.5, **safety))
    finally:
        be.close()


def test_the_ur_backend_tracks_through_the_rtde_fake_and_holds_with_stop_script(ur5_file,
                                                                               ur_robot):
    rr = _ur_run(ur5_file)
    r = rr.result
    assert rr.reason == "completed" and rr.exit_code == 0, r.message
    assert r.metrics.rms_after < 5e-3
    assert r.meta["backend"]["name"] == "ur" and r.meta["timing"]["paced_by"] == "robot"
    assert rr.stop is not None and np.abs(rr.stop.v[-1]).max() < 0.01
    assert ur_robot.events[-1][1] == "stopScript" and not ur_robot.program_running
    assert ur_robot.mode == "position"  # torque mode left: the robot holds


def test_the_ur_backend_subtracts_the_gravity_the_controller_adds(ur5_file, ur_robot):
    good = _ur_run(ur5_file, duration=1.0)
    ur_robot.q, ur_robot.v = good.result.q[0].copy(), np.zeros(6)  # start again
    ur_robot.program_running = True
    bad = _ur_run(ur5_file, duration=1.0, adds_gravity=False, error_bound=np.inf,
                  limit_time=np.inf, velocity_scale=np.inf)
    assert good.reason == "completed"
    # the sent torque is the law's less its g0(q): exactly
    g0 = Dynamics(prepare(RunSpec("ur5", controller_file=ur5_file), "ur", host=HOST,
                          interfaces=UR)[0].nominal)
    np.testing.assert_allclose(good.result.tau - good.tau_sent,
                               g0.gravity(good.result.q_meas), atol=1e-9)
    # with gravity twice (the law's and the controller's) the arm leaves the reference
    assert bad.result.error_norm[-1] > 10 * good.result.error_norm[-1]


def test_a_protective_stop_is_a_robot_error_reported_in_one_line(ur5_file, ur_robot):
    ur_robot.limits = np.full(6, 1.0)  # the first torque above 1 N m: a protective stop
    rr = _ur_run(ur5_file, duration=1.0)
    assert (rr.reason, rr.result.status, rr.exit_code) == ("robot-error", "safety-stop", 1)
    assert "protective stop" in rr.result.message and rr.stop is None


def test_the_ur_backend_refuses_an_unreachable_robot_in_one_line(ur5_file, capsys):
    run, be = prepare(RunSpec("ur5", controller_file=ur5_file), "ur", host="127.0.0.9",
                      interfaces=UR)
    with pytest.raises(BackendError, match="Could not connect to: 127.0.0.9 at 30004"):
        be.connect()


# ---------------------------------------------------------------- franka, on franky-sim
@pytest.fixture(scope="module")
def franky_sim():
    pytest.importorskip("pylibfranka")
    pytest.importorskip("franky_sim")
    proc = subprocess.Popen([sys.executable, "-m", "fixedtime_robot.hardware.franky_sim",
                             "--host", HOST], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"READY {HOST}"), line + proc.stderr.read()
        yield proc
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()


@pytest.fixture(scope="module")
def fr3(franky_sim, tmp_path_factory):
    from fixedtime_robot.hardware.franky_sim import FR3_ARMATURE, urdf_path

    spec = RunSpec(urdf_path(), armature=list(FR3_ARMATURE))
    path = tmp_path_factory.mktemp("fr3") / "fr3.json"
    # the passivity form, as docs/hardware.md measured it: the default law since issue 20
    # (fixed-tsmc-metric) rejects the doubled gravity of a backend that forgets it
    # (9.6x the error, not > 10x)
    design(spec, 5.0, law="fixed-tsmc-passivity", bound_samples=128,
           verify=False).controller_file.save(path)
    return spec.replace(controller_file=str(path)), str(path)


def _franka(spec, duration, adds_gravity=True, **safety):
    run, be = prepare(spec, "franka", host=HOST, realtime=False)
    if not adds_gravity:
        be.adds = Compensation(gravity=False)
    be.connect()
    try:
        # 0.2 rad sinusoids about where the arm is (joints 1, 2, 4, 6), 0.25-0.3 Hz
        start = be.read_state()
        ref = Sinusoid(start.q, [0.2, 0.2, 0.0, 0.2, 0.0, 0.2, 0.0],
                       2 * np.pi * np.linspace(0.25, 0.3, 7))
        check_start(ref, start.q, run.robot.model, SafetyLimits(), duration)
        rr = run_loop(be, run.controller, ref, nominal=run.nominal, model=run.robot.model,
                      duration=duration, safety=SafetyLimits(deadline=0.5, **safety))
        return rr, run, be.measured_torque(), np.array(be.last.q)
    finally:
        be.close()


def _gravity_with_the_hand(model: pin.Model, q: np.ndarray) -> np.ndarray:
    """franky-sim's g(q): the FR3 URDF plus its 0.73 kg hand at link8 (its RobotParameters)."""
    m = pin.Model(model)
    frame = m.frames[m.getFrameId("link8")]
    hand = pin.Inertia(0.73, np.array([-0.01, 0.0, 0.03]), np.diag([0.001, 0.0025, 0.0017]))
    m.inertias[frame.parentJoint] += frame.placement.act(hand)
    return pin.computeGeneralizedGravity(m, m.createData(), q)


def test_the_franka_backend_tracks_on_franky_sim_and_subtracts_the_gravity_it_adds(fr3):
    rr, run, (tau_j, tau_j_d), q_last = _franka(fr3[0], 2.0)
    r = rr.result
    assert rr.reason == "completed", r.message
    assert r.error_norm[-1] < 5e-3 and r.metrics.rms_after < 5e-3
    # the loop sends the law's torque less the law's g0(q), exactly
    np.testing.assert_allclose(r.tau - rr.tau_sent, Dynamics(run.nominal).gravity(r.q_meas),
                               atol=1e-9)
    # the simulated robot adds its own g(q) to what it is sent (float32 on the wire)
    added = tau_j - tau_j_d
    np.testing.assert_allclose(added, _gravity_with_the_hand(run.robot.model, q_last),
                               atol=2e-3)
    assert np.abs(added).max() > 10  # gravity, not noise
    # commanded torques reach the arm: it moved along the reference, 0.1 rad and more
    assert np.ptp(r.q, axis=0).max() > 0.1
    # without the subtraction the robot's g comes on top of the law's: the arm leaves
    bad, *_ = _franka(fr3[0], 1.0, adds_gravity=False, error_bound=np.inf, limit_time=np.inf,
                      velocity_scale=np.inf)
    assert bad.result.error_norm[-1] > 10 * rr.result.error_norm[1000]


def test_a_second_franka_client_is_refused_in_one_line_instead_of_hanging(fr3):
    import pylibfranka as plf

    first = plf.Robot(HOST, plf.RealtimeConfig.kIgnore)  # the one client franky-sim serves
    try:
        run, be = prepare(fr3[0], "franka", host=HOST, realtime=False, connect_timeout=2.0)
        t0 = time.perf_counter()
        with pytest.raises(BackendError, match="did not answer Connect within 2 s: another "
                                               "client is connected"):
            be.connect()
        assert time.perf_counter() - t0 < 10
    finally:
        del first
    time.sleep(0.5)  # franky-sim notices the first client left


def test_run_dry_run_reads_franky_sim_and_commands_nothing(fr3, capsys):
    spec, path = fr3
    args = ["run", spec.robot, "--armature", ",".join(map(str, spec.armature)),
            "--controller-file", path, "--backend", "franka", "--host", HOST,
            "--no-realtime", "--dry-run", "--relative"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "nothing commanded" in out and "robot time step 1 ms" in out


@pytest.mark.slow
def test_the_franka_backend_tracks_a_10_s_reference_on_franky_sim_then_stops_at_rest(fr3):
    rr, run, _, q_last = _franka(fr3[0], 10.0)
    r = rr.result
    assert rr.reason == "completed" and r.t[-1] == pytest.approx(10.0), r.message
    assert r.metrics.rms_after < 5e-3 and r.metrics.max_after < 1e-2
    stop = rr.stop
    assert np.abs(stop.v[0]).max() > 0.05  # it was moving when the stop began
    assert np.abs(stop.v[-1]).max() < 0.01 and stop.t[-1] - stop.t[0] < 3.0
    # held: the pose stays put after the hold
    run2, be = prepare(fr3[0], "franka", host=HOST, realtime=False)
    be.connect()
    try:
        q1 = be.read_state().q
        time.sleep(0.5)
        q2 = be.read_state().q
    finally:
        be.close()
    assert np.abs(q2 - q1).max() < 1e-3 and np.abs(q1 - q_last).max() < 1e-2
