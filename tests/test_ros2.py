"""The ``ros2`` backend end to end: the simulated robot node (python -m
fixedtime_robot.hardware.ros2_sim) and ``fixedtime-robot run --backend ros2`` in two processes
on loopback, with a domain id of their own. Skipped without the ``ros2`` extra, except under
CI=true, where .ci/run installs it and its absence fails (as tests/chromium.py does for
Chromium).

What is asserted: correctness (tracking within 2x of the sim backend, the stops, the refusals)
and loose rates; not latency, which a Python loop on two shared cores cannot promise."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.sim.results import SimulationResult
from fixedtime_robot.sim.spec import RunSpec

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning:lark.*")  # rosidl's parser

DT = 4e-3  # [s]: 250 Hz, what the simulated node can publish on two loaded cores
DURATION = 5.0  # [s] of robot time
#: a domain of this test's own (0-101 are the ids Fast DDS maps to ports without overlap)
DOMAIN = str(1 + os.getpid() % 100)
ENV = {**os.environ, "ROS_DOMAIN_ID": DOMAIN, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
       "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "PYTHONUNBUFFERED": "1"}


def need_ros2() -> None:
    """Skip without the extra; under CI=true its absence fails the test instead."""
    try:
        import rclpy  # noqa: F401
        import sensor_msgs.msg  # noqa: F401
        import std_msgs.msg  # noqa: F401
        import trajectory_msgs.msg  # noqa: F401
    except ImportError:
        if os.environ.get("CI") == "true":
            pytest.fail("the ros2 extra is not installed under CI=true: .ci/run must "
                        "pip install -e \".[ros2]\"")
        pytest.skip("the ros2 extra is not installed (pip install -e \".[ros2]\")")


def ros_env(monkeypatch: pytest.MonkeyPatch) -> None:
    """This process on the test's domain; what the backend sets is undone after the test."""
    for key, value in ENV.items():
        if key.startswith(("ROS_", "FASTDDS_")):
            monkeypatch.setenv(key, value)
    for key in ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE"):
        monkeypatch.delenv(key, raising=False)


def shm() -> set[str]:
    """Fast DDS's shared-memory segments now."""
    return {p.name for p in Path("/dev/shm").glob("*fastrtps_*")}


def ours() -> list[int]:
    """The processes (but this one) started with this test's ROS_DOMAIN_ID."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            env = (d / "environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"ROS_DOMAIN_ID={DOMAIN}".encode() in env:
            found.append(int(d.name))
    return found


@pytest.fixture(scope="module")
def panda_file(tmp_path_factory) -> str:
    """panda, designed at the node's rate (dt = 4 ms), T = 2.5 s, for a delay of 3 periods: the
    one of ros2_control's cycle (a command acts from the cycle after the state it answers) and
    up to two more when the answer misses cycles, as it does here under load (docs/hardware.md:
    a design for 2 periods tracked 2.6x worse than the sim once, at load 8). ``run --backend
    sim`` with this file runs with that delay too (the file's profile). T = 2 s is infeasible
    for this delay and 1 rad initial errors."""
    from fixedtime_robot.design.target import design
    from fixedtime_robot.sim.realism import Realism

    path = tmp_path_factory.mktemp("ros2") / "panda.json"
    return str(design("panda", 2.5, dt=DT, realism=Realism(delay=3), bound_samples=128,
                      verify=False).controller_file.save(path))


class Node:
    """The simulated robot node in its own process."""

    def __init__(self, panda_file: str, *args: str) -> None:
        need_ros2()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "fixedtime_robot.hardware.ros2_sim", "panda",
             "--controller-file", panda_file, *args], env=ENV, stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()
        assert line.startswith("READY /joint_states /effort_controller/commands 0.004"), \
            line + self.proc.stderr.read()

    def stop(self) -> dict[str, float]:
        """SIGTERM; the STOPPED line's figures."""
        self.proc.send_signal(signal.SIGTERM)
        out, err = self.proc.communicate(timeout=20)
        assert self.proc.returncode == 0, err
        line = out.strip().splitlines()[-1]
        assert line.startswith("STOPPED"), out + err
        return {k: float(v) for k, v in re.findall(r"(\w+)=([-\d.na]+)", line)}

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.communicate(timeout=20)


def udp_addresses(pids: list[int]) -> set[str]:
    """The local IPv4 addresses of the UDP sockets the processes ``pids`` hold."""
    inodes = set()
    for pid in pids:
        for fd in Path(f"/proc/{pid}/fd").iterdir():
            try:
                link = os.readlink(fd)
            except OSError:  # closed meanwhile
                continue
            if link.startswith("socket:["):
                inodes.add(link[8:-1])
    found = set()
    for line in Path("/proc/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes:
            raw = bytes.fromhex(fields[1].split(":")[0])[::-1]  # little-endian hex
            found.add(".".join(str(b) for b in raw))
    six = Path("/proc/net/udp6").read_text().splitlines()[1:] if Path("/proc/net/udp6").exists() \
        else []
    found |= {"ipv6" for line in six if line.split()[9] in inodes}
    return found


def cli(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "fixedtime_robot", "run", "panda",
                             "--backend", "ros2", *args], env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def until(p: subprocess.Popen, t: float) -> str:
    """Read ``p``'s stderr until its live status reaches robot time ``t`` [s] (or it ends).

    Returns what was read. The status comes every 0.5 s of robot time but not on the dot
    (0.496, 1.000, ... paced by the robot), so the time is compared as a number.
    """
    seen = []
    for line in p.stderr:
        seen.append(line)
        m = re.match(r"t +(\d+\.\d+) s", line)
        if m and float(m.group(1)) >= t:
            break
    return "".join(seen)


def test_panda_tracks_on_the_ros2_node_like_the_sim_backend_then_holds(panda_file, tmp_path,
                                                                      monkeypatch, capsys):
    """Tracking, the dry run, the hold, and a missing joint refused at connect."""
    from fixedtime_robot.hardware.backend import BackendError
    from fixedtime_robot.hardware.ros2 import Ros2Backend
    from fixedtime_robot.hardware.session import run_robot

    need_ros2()
    ros_env(monkeypatch)  # the dry run in this process, on the node's domain
    before = shm()
    load = os.getloadavg()
    # the mapping by name: the node names the joints in reverse order, with a finger extra
    node = Node(panda_file, "--reverse", "--extra-joint", "panda_finger_joint1")
    try:
        p = cli("--controller-file", panda_file, "--duration", str(DURATION), "--no-progress",
                "--deadline", "0.5", "--out", str(tmp_path / "run"))
        out, err = p.communicate(timeout=120)
        assert p.returncode == 0, out + err
        capsys.readouterr()
        code = main(["run", "panda", "--backend", "ros2", "--controller-file", panda_file,
                     "--dry-run", "--relative"])
        dout, derr = capsys.readouterr()
        # an arm joint the robot does not publish is refused at connect, naming it (and the
        # backend leaves no node behind)
        robot = RunSpec("panda").load_robot()
        missing = Ros2Backend([*robot.joint_names[:6], "panda_joint8"], DT, np.ones(7),
                              robot.model)
        with pytest.raises(BackendError, match="/joint_states has no joint 'panda_joint8' of "
                                               "the arm; it has panda_joint7, panda_joint6"):
            missing.connect()
        assert missing.ros is None
    finally:
        stats = node.stop()
    assert code == 0, dout + derr
    assert "nothing commanded" in dout and "panda_joint7" in dout and "rate_hz" in dout
    # the dry run sleeps a period between reads: it gets every state, or every other one
    step = re.search(r"robot time step ([\d.]+) ms", dout)
    assert step and float(step.group(1)) in (4.0, 8.0, 12.0), dout
    # held: the node's brakes came on after the hold command, the arm is still
    assert stats["brakes"] >= 1
    assert re.search(r"\|v\| <= 0 rad/s", dout), dout
    r = SimulationResult.load(tmp_path / "run")
    be = r.meta["backend"]
    # the same file, rate and duration on the sim backend (robot time: pace does not matter)
    sim = run_robot(RunSpec("panda", controller_file=panda_file), "sim", duration=DURATION,
                    pace=False).result
    rms, rms_sim = r.metrics.rms_after, sim.metrics.rms_after
    k = r.t.size
    published = int(round((r.t[-1] - r.t[0]) / DT)) + 1
    # what the backend wrote: the run's cycles, its safe stop and its hold
    written = k + SimulationResult.load(tmp_path / "run" / "stop").t.size + 1
    timing = np.load(tmp_path / "run" / "timing.npz")
    periods = timing["periods"] if "periods" in timing.files else np.array([np.nan])
    print(f"\nros2 e2e (load {load[0]:.2f}/{os.getloadavg()[0]:.2f}): node {stats['rate']:.1f} "
          f"Hz, backend {be['rate_hz']:.1f} Hz at connect, period p50 "
          f"{np.nanmedian(periods) * 1e3:.2f} ms; states read {k}/{published} "
          f"({1 - k / published:.1%} not read); commands {stats['commands']:.0f}/{written} "
          f"({1 - stats['commands'] / written:.1%} lost); late {stats['late']:.0f}; rtt p50 "
          f"{stats['rtt_p50']:.2f} ms p99 {stats['rtt_p99']:.2f} ms; RMS after 2 s "
          f"{rms * 1e3:.4f} mrad vs sim {rms_sim * 1e3:.4f} mrad; discovery "
          f"{be['discovery_s']:.2f} s")
    # reached its end (settled into the law's band or not: the sim run of this design does not)
    assert r.status in ("settled", "not-settled"), r.message
    assert r.t[-1] == pytest.approx(DURATION, abs=2 * DT)
    assert be["stamp_period_s"] == pytest.approx(DT, rel=1e-6)
    assert rms <= 2 * rms_sim, (rms, rms_sim)
    # loose rates: at least 40 % of the states read, 80 % of the commands received
    assert k >= 0.4 * published
    assert stats["commands"] >= 0.8 * written
    assert stats["rate"] > 100.0
    time.sleep(0.2)
    assert shm() <= before, f"left in /dev/shm: {sorted(shm() - before)}"
    assert ours() == []


def test_a_robot_node_that_dies_mid_run_stops_the_backend_on_its_deadline(panda_file,
                                                                         tmp_path):
    need_ros2()
    before = shm()
    node = Node(panda_file)
    try:
        p = cli("--controller-file", panda_file, "--duration", "30", "--deadline", "0.25",
                "--out", str(tmp_path / "run"))
        seen = until(p, 1.0)  # the live status: under way at 1 s of robot time
        # LOCALHOST, and the node a service: every socket of both on 127.0.0.1 (ros2_io.py)
        bound = udp_addresses(ours())
        node.kill()  # SIGKILL: no goodbye on the topics
        out, err = p.communicate(timeout=60)
        err = seen + err
    finally:
        node.kill()
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1, out + err
    assert bound and bound <= {"127.0.0.1"}, bound
    assert re.search(r"stopped \((deadline|stale-state)\)", err), err
    r = SimulationResult.load(tmp_path / "run")
    assert r.status == "safety-stop" and r.meta["safety"]["reason"] in ("deadline",
                                                                        "stale-state")
    # under way at 1 s (the status said so) and stopped long before its 30 s: the node can
    # die right after the status of t = 1.000 s, and then the record ends on that sample
    assert 1.0 <= r.t[-1] < 30.0 and r.metrics is not None
    assert "the robot stopped publishing" in r.meta["safety"]["note"]
    assert ours() == []
    # a killed node leaves Fast DDS's segments behind (docs/hardware.md): remove its own
    for name in shm() - before:
        Path("/dev/shm", name).unlink(missing_ok=True)


def test_a_robot_that_adds_gravity_then_sigint_mid_run_a_safe_stop_through_the_topics(
        panda_file, tmp_path):
    need_ros2()
    before = shm()
    # a hardware interface that adds g(q): the backend sends tau - g0(q)
    node = Node(panda_file, "--adds-gravity")
    try:
        p = cli("--controller-file", panda_file, "--duration", "30", "--deadline", "0.5",
                "--robot-adds-gravity", "--out", str(tmp_path / "run"))
        seen = until(p, 0.45)  # the live status: under way at about 0.5 s
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=60)
        err = seen + err
    finally:
        stats = node.stop()
    assert p.returncode == 130 and "interrupted (Ctrl-C)" in err, out + err
    assert "safe stop: at rest" in out, out
    r = SimulationResult.load(tmp_path / "run")
    assert r.status == "interrupted" and 0.45 <= r.t[-1] < 30
    assert r.meta["backend"]["adds"]["gravity"] is True
    # the node's own g(q) instead of the law's 0.8x one: RMS ||e|| after 0.3 s was 10 mrad
    # (80 mrad with gravity twice, the backend not told the robot adds it; measured)
    late = r.t > 0.3
    assert np.sqrt(np.mean(r.error_norm[late] ** 2)) < 0.03
    assert stats["brakes"] >= 1  # the node's command timeout after the hold
    time.sleep(0.2)
    assert shm() <= before, f"left in /dev/shm: {sorted(shm() - before)}"
    assert ours() == []


def test_a_joint_trajectory_topic_becomes_a_checked_joint_reference(monkeypatch):
    need_ros2()
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from fixedtime_robot.exceptions import FixedTimeRobotError
    from fixedtime_robot.hardware.ros2_io import RosNode, control_qos, reference_from_topic
    from fixedtime_robot.sim.build import build_run

    ros_env(monkeypatch)
    spec = RunSpec("panda")
    names = spec.load_robot().joint_names
    q0 = np.array([0.0, 0.1, 0.2, -1.3, 0.3, 2.2, 0.4])

    def trajectory(q1: np.ndarray) -> JointTrajectory:
        msg = JointTrajectory()
        msg.joint_names = ["panda_finger_joint1", *names[::-1]]  # any order, an extra joint
        for t, q in ((0.0, q0), (2.0, q1), (4.0, q0)):
            pt = JointTrajectoryPoint()
            pt.positions = [0.0, *q[::-1].tolist()]
            pt.time_from_start = Duration(sec=int(t), nanosec=0)
            msg.points.append(pt)
        return msg

    pub_node = RosNode("fixedtime_robot_test_reference")
    try:
        pub = pub_node.node.create_publisher(JointTrajectory, "/ref", control_qos(True))
        pub.publish(trajectory(q0 + 0.2))  # latched: the listener comes later
        ref = reference_from_topic("/ref", names, timeout=10.0)
        np.testing.assert_allclose(ref(2.0).q, q0 + 0.2, atol=1e-12)
        np.testing.assert_allclose(ref(0.0).q, q0, atol=1e-12)
        # the checks of a CSV reference: past joint 4's upper limit (-0.0698 rad) is refused
        bad_pub = pub_node.node.create_publisher(JointTrajectory, "/bad", control_qos(True))
        bad_pub.publish(trajectory(q0 + np.array([0, 0, 0, 1.5, 0, 0, 0])))
        bad = reference_from_topic("/bad", names, timeout=10.0)
        with pytest.raises(FixedTimeRobotError, match="leaves the joint limits: panda_joint4"):
            build_run(spec.replace(reference=bad))
        with pytest.raises(FixedTimeRobotError, match="no joint 'elbow'"):
            reference_from_topic("/ref", [*names[:3], "elbow"], timeout=10.0)
    finally:
        pub_node.close()


def test_run_backend_ros2_without_the_extra_is_refused_in_one_line(panda_file, monkeypatch,
                                                                   capsys):
    monkeypatch.setitem(sys.modules, "rclpy", None)  # as if not installed
    assert main(["run", "panda", "--controller-file", panda_file, "--backend", "ros2",
                 "--dry-run"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'pip install -e ".[ros2]"' in err[0] and "ros2" in err[0]


def test_importing_the_package_needs_no_ros_and_the_extra_pins_it():
    code = ("import sys, fixedtime_robot.cli.main, fixedtime_robot.hardware.registry as r; "
            "r.BACKENDS['ros2']; print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "False"
    import tomllib

    extras = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
                           )["project"]["optional-dependencies"]
    assert "ros-jazzy-rclpy[fastrtps]==7.1.6" in extras["ros2"]
    assert all("==" in d for d in extras["ros2"])
