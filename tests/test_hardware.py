"""The hardware path without a robot: the sim and MuJoCo backends, the loop's recording, every
watchdog trigger ending in a safe stop, the registry and the optional extras."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.controllers.registry import CONTROLLERS
from fixedtime_robot.design.target import design
from fixedtime_robot.exceptions import FixedTimeRobotError, InvalidArgumentError
from fixedtime_robot.hardware.backend import BackendNotInstalledError, RobotState
from fixedtime_robot.hardware.loop import run_loop
from fixedtime_robot.hardware.registry import BACKENDS, make_backend
from fixedtime_robot.hardware.safety import SafetyLimits
from fixedtime_robot.hardware.session import prepare, run_robot
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.results import SimulationResult
from fixedtime_robot.sim.spec import RunSpec

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def panda_file(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("hw") / "panda.json"
    d = design("panda", 5.0, law="fixed-tsmc-passivity", bound_samples=128, verify=False)
    return str(d.controller_file.save(path))


def _spec(panda_file: str, duration: float = 1.0, **kw) -> RunSpec:
    return RunSpec("panda", controller_file=panda_file, duration=duration, **kw)


@pytest.mark.parametrize("law", list(CONTROLLERS))
def test_every_law_through_the_sim_backend_repeats_simulate_sample_for_sample(law):
    run = build_run("su2020_2dof", "paper-B", law, duration=1.0)
    sim = run.simulate()
    be = make_backend("sim", run)
    be.connect()
    rr = run_loop(be, run.controller, run.reference, nominal=run.nominal,
                  model=run.robot.model, duration=1.0, pace=False,
                  safety=SafetyLimits(error_bound=np.inf, joint_margin=0.0,
                                      limit_time=np.inf))
    r = rr.result
    assert rr.reason == "completed" and r.t.shape == sim.t.shape
    assert r.status == sim.status and r.verdict.line() == sim.verdict.line()  # judged alike
    np.testing.assert_allclose(r.q, sim.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.tau, sim.tau, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r.q_des, sim.q_des, rtol=0, atol=1e-12)
    assert r.metrics.rms_after == pytest.approx(sim.metrics.rms_after, rel=1e-9)


@pytest.mark.parametrize("realism", ["lab", "industrial"])
def test_the_sim_backend_with_a_realism_profile_repeats_simulate_with_it(realism):
    run = build_run("su2020_2dof", "paper-B", "fixed-tsmc", duration=1.0, realism=realism)
    sim = run.simulate()
    be = make_backend("sim", run)
    be.connect()
    rr = run_loop(be, run.controller, run.reference, nominal=run.nominal,
                  model=run.robot.model, duration=1.0, pace=False,
                  safety=SafetyLimits(error_bound=np.inf, joint_margin=0.0,
                                      limit_time=np.inf))
    r = rr.result
    assert r.meta["backend"]["realism"]["name"] == realism
    np.testing.assert_array_equal(r.q, sim.q)  # the same noise draws, delays and friction
    np.testing.assert_array_equal(r.q_meas, sim.q_meas)
    np.testing.assert_array_equal(r.tau, sim.tau)
    assert np.abs(r.q_meas - r.q).max() > 0  # the law saw the encoders, not the truth


def test_a_paced_sim_run_under_a_profile_is_not_stopped_at_its_first_cycle(panda_file):
    """The simulated robot loads its realism's kernels at connect (~60 ms, past the 20 ms
    deadline when the first cycle did it)."""
    rr = run_robot(_spec(panda_file, 0.3, realism="lab"), "sim")
    assert rr.reason != "deadline"
    assert rr.result.t[-1] > 0.25  # it ran (the law under lab may still be stopped later)


def test_a_robot_run_is_saved_in_simulates_format_and_play_plot_metrics_read_it(panda_file,
                                                                               tmp_path):
    rr = run_robot(_spec(panda_file), "sim", pace=False)
    rr.save(tmp_path)
    back = SimulationResult.load(tmp_path)
    stop = SimulationResult.load(tmp_path / "stop")
    np.testing.assert_array_equal(back.q, rr.result.q)
    assert back.status == rr.result.status in ("settled", "not-settled")
    assert back.verdict == rr.result.verdict and back.meta["backend"]["name"] == "sim"
    assert back.meta["timing"]["cycles"] == back.t.size == 1001
    assert back.meta["safety"]["reason"] == "completed"
    assert np.abs(stop.v[-1]).max() < 0.01 and stop.q_des[0] == pytest.approx(stop.q_des[-1])
    fig = back.plot()
    assert len(fig.axes) >= 3
    from fixedtime_robot.viz.playback import write_html

    page = write_html(back, tmp_path / "p.html", meshes="shapes")
    assert page.stat().st_size > 10_000
    timing = np.load(tmp_path / "timing.npz")
    assert timing["tau_sent"].shape == back.tau.shape


def test_run_sim_at_1khz_tracks_as_simulate_does_and_prints_the_timing_report(panda_file,
                                                                            tmp_path, capsys):
    duration = 4.0
    assert main(["run", "panda", "--backend", "sim", "--controller-file", panda_file,
                 "--duration", str(duration), "--out", str(tmp_path / "r"), "--no-progress",
                 "--deadline", "0.5"]) == 0  # a shared machine: stalls of 20 ms happen
    out = capsys.readouterr().out
    assert "timing (4001 cycles at 1 ms, paced by the loop" in out
    assert re.search(r"period p50 [\d.]+, p99 [\d.]+, max [\d.]+ ms", out)
    assert re.search(r"overruns \(> 1.5 dt\): \d+", out)
    robot = SimulationResult.load(tmp_path / "r")
    sim = build_run(_spec(panda_file, duration)).simulate()
    assert robot.metrics.rms_after == pytest.approx(sim.metrics.rms_after, rel=0.10)
    assert robot.meta["timing"]["period_ms"]["p50"] == pytest.approx(1.0, abs=0.2)


def test_the_mujoco_backend_tracks_as_the_sim_backend_does_within_10_percent(panda_file):
    pytest.importorskip("mujoco")
    rs = run_robot(_spec(panda_file, 4.0), "sim", pace=False)
    rm = run_robot(_spec(panda_file, 4.0), "mujoco", pace=False)
    assert rs.reason == rm.reason == "completed"
    assert rm.result.metrics.rms_after == pytest.approx(rs.result.metrics.rms_after, rel=0.10)
    assert rm.result.meta["backend"]["name"] == "mujoco"
    assert np.abs(rm.result.q - rs.result.q).max() < 1e-3  # two engines, one arm


class Faulty:
    """A real backend with one fault from cycle ``at`` on: a stale clock, NaN, a slow read, a
    motor without torque for 0.3 s, or a Ctrl-C."""

    def __init__(self, inner, fault: str, at: int) -> None:
        self.inner, self.fault, self.at, self.k = inner, fault, at, 0
        for name in ("name", "n", "period", "adds", "limits"):
            setattr(self, name, getattr(inner, name))
        self.paced = fault == "slow-read"  # a paced backend: the deadline applies unpaced

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def read_state(self) -> RobotState:
        st = self.inner.read_state()
        self.k += 1
        if self.k < self.at:
            return st
        if self.fault == "stale":
            return st._replace(t=self.at * self.period)
        if self.fault == "nan":
            return st._replace(q=np.full(self.n, np.nan))
        if self.fault == "slow-read" and self.k == self.at:
            time.sleep(0.06)
        if self.fault == "ctrl-c" and self.k == self.at:
            raise KeyboardInterrupt
        return st

    def write_torque(self, tau) -> None:
        dead = self.fault == "dead-motor" and self.at <= self.k < self.at + 300  # for 0.3 s
        self.inner.write_torque(np.zeros(self.n) if dead else tau)


TRIGGERS = {  # reason: (fault, safety, status, exit code)
    "stale-state": ("stale", {}, "safety-stop", 1),
    "deadline": ("slow-read", {}, "safety-stop", 1),
    "non-finite": ("nan", {}, "diverged", 1),
    "velocity-limit": (None, {"velocity_scale": 0.1}, "safety-stop", 1),
    "torque-rate": (None, {"dtau_max": 50.0}, "safety-stop", 1),
    "torque-limit": (None, {"tau_scale": 0.3}, "safety-stop", 1),
    "error-bound": ("dead-motor", {"error_bound": 0.3, "limit_time": np.inf}, "error-bound", 1),
    "interrupted": ("ctrl-c", {}, "interrupted", 130),
}


@pytest.mark.parametrize("reason", list(TRIGGERS))
def test_each_watchdog_trigger_ends_in_a_safe_stop_with_its_reason_and_exit_code(
        panda_file, reason):
    fault, limits, status, code = TRIGGERS[reason]
    run, be = prepare(_spec(panda_file), "sim")
    be.connect()
    if fault is not None:
        be = Faulty(be, fault, 300)
    rr = run_loop(be, run.controller, run.reference, nominal=run.nominal,
                  model=run.robot.model, duration=1.0, pace=False,
                  safety=SafetyLimits(**limits))
    r = rr.result
    assert (rr.reason, r.status, rr.exit_code) == (reason, status, code), r.message
    assert r.meta["safety"]["reason"] == reason and reason in r.message
    assert 0 < r.t.size < 1001  # what ran before the stop is kept
    if reason == "non-finite":
        assert r.meta["safety"]["note"].startswith("the state was not finite")
        return
    assert rr.stop is not None and np.abs(rr.stop.v[-1]).max() < 0.01  # at rest, then held
    assert r.meta["safety"]["note"] == "at rest"


def test_a_reference_that_comes_within_the_joint_margin_is_a_joint_limit_stop(panda_file,
                                                                              tmp_path):
    lo, hi = build_run(_spec(panda_file)).robot.position_limits
    q_start = np.array([0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.0])
    q_end = q_start.copy()
    q_end[0] = hi[0] - 0.005  # inside the URDF's limit, within the 0.01 rad margin
    csv = tmp_path / "ref.csv"
    csv.write_text("t," + ",".join(f"panda_joint{i}" for i in range(1, 8)) + "\n"
                   + "\n".join(f"{t}," + ",".join(map(str, q)) for t, q in
                               ((0.0, q_start), (4.0, q_end))) + "\n")
    rr = run_robot(_spec(panda_file, 4.0, reference=str(csv)), "sim", pace=False)
    assert (rr.reason, rr.result.status, rr.exit_code) == ("joint-limit", "safety-stop", 1)
    assert "joint 1" in rr.result.message and np.abs(rr.stop.v[-1]).max() < 0.01


def test_ctrl_c_on_the_command_line_is_a_safe_stop_that_saves_and_exits_130(panda_file,
                                                                            tmp_path):
    out = tmp_path / "r"
    proc = subprocess.Popen([sys.executable, "-m", "fixedtime_robot.cli", "run", "panda",
                             "--controller-file", panda_file, "--duration", "60", "--out",
                             str(out), "--deadline", "0.5"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()  # the first live status line: the loop runs
        assert line.startswith("t "), line + proc.stderr.read()
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, stdout + stderr
    doc = json.loads((out / "result.json").read_text())
    assert doc["status"] == "interrupted" and doc["safety"]["reason"] == "interrupted"
    stop = SimulationResult.load(out / "stop")
    assert np.abs(stop.v[-1]).max() < 0.01
    assert "safe stop: at rest" in stdout


def test_a_robot_far_from_the_reference_start_is_refused_before_anything_moves(panda_file):
    spec = _spec(panda_file, q0=[0.5, 0.2, 0.3, -1.2, 0.4, 2.3, 0.5])
    with pytest.raises(InvalidArgumentError, match="from the reference's start.*--relative"):
        run_robot(spec, "sim", pace=False)
    rr = run_robot(spec, "sim", pace=False, relative=True)  # moved to start there
    assert rr.reason == "completed"
    assert rr.result.q_des[0] == pytest.approx(rr.result.q[0])


def test_a_backend_of_ones_own_registers_and_a_period_not_the_files_is_refused(
        monkeypatch, capsys):
    from fixedtime_robot.hardware import registry
    from fixedtime_robot.hardware.plants import SimBackend

    monkeypatch.setattr(registry, "BACKENDS", dict(BACKENDS))

    @registry.register_backend("sim-2ms", "the package's plant at 2 ms")
    def sim_2ms(run):
        return SimBackend(run.robot, 2e-3, q0=run.q0)

    run = build_run("su2020_2dof", "paper-B", duration=1.0)  # dt = 1 ms
    with pytest.raises(InvalidArgumentError, match=r"runs at 2 ms, the controller file was "
                                                   r"designed for dt = 1 ms; .* --dt 0.002"):
        registry.make_backend("sim-2ms", run)
    with pytest.raises(InvalidArgumentError, match="takes no --host"):
        registry.make_backend("sim", run, host="127.0.0.1")
    with pytest.raises(FixedTimeRobotError, match="unknown backend 'kuka'; choose one of sim"):
        registry.make_backend("kuka", run)
    with pytest.raises(ValueError, match="already registered"):
        registry.register_backend("sim-2ms", "another")(lambda run: None)


@pytest.mark.parametrize("backend, module, extra", [("franka", "pylibfranka", "franka"),
                                                    ("ur", "rtde_control", "ur")])
def test_a_missing_extra_is_refused_in_one_line_that_names_the_pip_command(
        backend, module, extra, monkeypatch, capsys, panda_file):
    from fixedtime_robot.hardware.franka import FrankaBackend
    from fixedtime_robot.hardware.ur import URBackend

    monkeypatch.setitem(sys.modules, module, None)  # as if not installed
    be = (FrankaBackend if backend == "franka" else URBackend)("127.0.0.1")
    with pytest.raises(BackendNotInstalledError, match=rf'pip install -e "\.\[{extra}\]"'):
        be.connect()
    if backend == "franka":  # the command line says it in one line, exit 2
        assert main(["run", "panda", "--controller-file", panda_file, "--backend", "franka",
                     "--host", "127.0.0.1", "--dry-run"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and 'pip install -e ".[franka]"' in err[0]


def test_the_base_install_imports_no_driver_and_the_extras_pin_them():
    code = ("import sys, fixedtime_robot.cli.main, fixedtime_robot.hardware.registry as r; "
            "r.BACKENDS; print(sorted(m for m in ('pylibfranka', 'rtde_control', 'mujoco', "
            "'franky_sim') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    base = " ".join(project["dependencies"])
    assert not any(d in base for d in ("pylibfranka", "ur-rtde", "franky", "mujoco"))
    extras = project["optional-dependencies"]
    assert any(d.startswith("pylibfranka==") for d in extras["franka"])
    assert any(d.startswith("ur-rtde==") for d in extras["ur"])
    assert any(d.startswith("franky-sim==") for d in extras["franka-sim"])
    assert set(BACKENDS) == {"sim", "mujoco", "franka", "ur", "ros2"}


def test_bad_safety_values_are_refused_naming_the_value_and_the_range():
    for field, bad in (("deadline", 0.0), ("tau_scale", 1.5), ("stale_cycles", 0),
                       ("stop_time", float("inf")), ("dtau_max", -1.0)):
        with pytest.raises(FixedTimeRobotError, match=field):
            SafetyLimits(**{field: bad})


def test_run_prints_the_verdict_last_and_exits_1_when_not_settled_by_settle_by(panda_file,
                                                                               tmp_path, capsys):
    args = ["run", "panda", "--backend", "sim", "--controller-file", panda_file, "--duration",
            "0.5", "--no-progress", "--deadline", "0.5"]
    assert main([*args, "--out", str(tmp_path / "a"), "--settle-by", "auto"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    back = SimulationResult.load(tmp_path / "a")
    assert back.status == "settled" and out[-1] == back.verdict.line()
    assert out[-2].startswith(f"wrote {tmp_path / 'a'}/result.npz")
    assert main([*args, "--out", str(tmp_path / "b"), "--settle-by", "0.01"]) == 1
    err = capsys.readouterr().err
    assert "not settled by 0.01 s (--settle-by 0.01): settled at " in err


def test_the_run_loop_gives_an_allocating_law_the_robots_torque_limits(tmp_path):
    # the metric form keeps its torque inside the limits it is given: the run loop gives it
    # the backend's (x tau_scale), as simulate does, so a run at 40 % of Panda's torque is not
    # the law asking past them for 50 cycles (the torque-limit stop of the passivity form,
    # which does not allocate, in the trigger test above)
    path = design("panda", 5.0, bound_samples=128, verify=False).controller_file.save(
        tmp_path / "metric.json")
    run, be = prepare(_spec(str(path)), "sim")
    assert run.controller.name == "fixed-tsmc-metric"
    be.connect()
    rr = run_loop(be, run.controller, run.reference, nominal=run.nominal,
                  model=run.robot.model, duration=1.0, pace=False,
                  safety=SafetyLimits(tau_scale=0.4))
    lim = 0.4 * np.asarray(be.limits.tau_max, float)
    assert rr.reason == "completed", rr.result.message
    assert np.all(np.abs(rr.result.tau_cmd) <= lim * (1 + 1e-9))
    assert np.isclose(np.abs(rr.result.tau_cmd).max(axis=0) / lim, 1.0, atol=1e-6).any()
