"""One number grammar, stated ranges and bounded work (issue 34, items 5 and 6).

Numbers are ASCII decimals everywhere (command-line options, CSV cells, disturbance specs,
realism settings): no underscores, no hex, no other scripts' digits. Every numeric option has a
stated range, checked before any work; products that overflow (duration/dt x substeps, and a
campaign's trajectories x steps) are refused in one line naming the product and the cap. URDF
checks are linear in the tree's size, with a limit on links. A Dask address is ``tcp://``
only, and neither a stalled scheduler nor one without workers makes a campaign wait forever.
"""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from fixedtime_robot.analysis import executor
from fixedtime_robot.cli import main
from fixedtime_robot.exceptions import InvalidArgumentError, URDFParseError
from fixedtime_robot.model import urdf_checks
from fixedtime_robot.sim.simulator import MAX_PLANT_STEPS, check_work
from fixedtime_robot.validation import parse_float, parse_int


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's usage error
        code = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert "Traceback" not in "\n".join(err), err
    errors = [ln for ln in err if ln.startswith("fixedtime-robot: error: ")]
    return code, errors[0] if len(errors) == 1 else "\n".join(err)


# ----------------------------------------------------------------------------- the grammar
@pytest.mark.parametrize("text", ["1_0", "١", "٣.٥", "0x10", "1e", "", " ", "1 2", "+-1", "１",
                                  "1,5", "⁵", "1.2.3", "e5"])
def test_the_one_grammar_refuses_other_than_ascii_decimals(text):
    with pytest.raises(InvalidArgumentError, match="ASCII"):
        parse_float(text)
    with pytest.raises(ValueError):  # a ValueError too: float()'s callers keep working
        parse_int(text)


@pytest.mark.parametrize("text, value", [("1", 1.0), (" 2.5e-3 ", 2.5e-3), (".5", 0.5),
                                         ("5.", 5.0), ("-1E+2", -100.0), ("+3", 3.0)])
def test_the_one_grammar_reads_ascii_decimals(text, value):
    assert parse_float(text) == value


def test_integers_are_ascii_digits_only():
    assert parse_int(" 42 ") == 42 and parse_int("-7") == -7
    for bad in ("4.0", "1e3", "٤٢", "1_000"):
        with pytest.raises(InvalidArgumentError):
            parse_int(bad)


@pytest.mark.parametrize("argv", [
    ["simulate", "su2020_2dof", "--dt", "1_0e-3"],
    ["simulate", "su2020_2dof", "--duration", "1_0"],
    ["simulate", "su2020_2dof", "--seed", "١"],
    ["simulate", "su2020_2dof", "--bound-samples", "1_024"],
    ["simulate", "su2020_2dof", "--mass-scale", "٠.٩"],
    ["simulate", "su2020_2dof", "--q0", "1_0,0"],
    ["simulate", "su2020_2dof", "--armature", "١"],
    ["simulate", "su2020_2dof", "--gain", "K0=1_0"],
    ["simulate", "su2020_2dof", "--disturbance", "constant:1_0"],
    ["simulate", "su2020_2dof", "--disturbance", "sine:١,3"],
    ["simulate", "su2020_2dof", "--realism-set", "delay=1_0"],
    ["simulate", "su2020_2dof", "--realism-set", "viscous=٢"],
    ["design", "su2020_2dof", "--T", "1_0", "--out", "@d.json"],
    ["campaign", "su2020_2dof", "--initial-conditions", "1_0"],
    ["campaign", "su2020_2dof", "--error-scales", "0.1,1_0"],
    ["bounds", "su2020_2dof", "--margin", "0x1"],
])
def test_numbers_with_underscores_or_other_digits_are_refused_in_one_line(argv, capsys,
                                                                           tmp_path):
    argv = [str(tmp_path / a[1:]) if a.startswith("@") else a for a in argv]
    if argv[0] in ("simulate", "campaign"):
        argv += ["--out", str(tmp_path / "o")]
    code, err = run_cli(argv, capsys)
    assert code == 2 and err.startswith("fixedtime-robot: error: "), err
    assert not (tmp_path / "o").exists()


def test_a_csv_cell_in_arabic_indic_digits_is_refused(tmp_path, capsys):
    ref = tmp_path / "ref.csv"
    ref.write_text("t,joint1,joint2\n0,0,0\n١,0.1,0.1\n2,0.2,0.2\n", encoding="utf-8")
    code, err = run_cli(["simulate", "su2020_2dof", "--reference", str(ref), "--out",
                         str(tmp_path / "o")], capsys)
    assert code == 2 and "row 3" in err and "١" in err, err


# ----------------------------------------------------------------------------- stated ranges
@pytest.mark.parametrize("argv, says", [
    (["simulate", "su2020_2dof", "--mass-scale", "1e308"],
     r"--mass-scale: expected a finite number > 0 and <= 10,"),
    (["simulate", "su2020_2dof", "--armature", "1e308"],
     r"--armature expects rotor inertias >= 0 and <= 1e\+06"),
    (["bounds", "su2020_2dof", "--disturbance-bound", "1e308"],
     r"--disturbance-bound: .* >= 0 and <= 1e\+09 \[N m\]"),
    (["bounds", "su2020_2dof", "--bound-samples", "1" + "0" * 30],
     r"--bound-samples: expected an integer >= 1 and <= 10000000,"),
    (["simulate", "su2020_2dof", "--duration", "1e308"], r"--duration: .* > 0 and <= 1e\+06 \[s\]"),
    (["simulate", "su2020_2dof", "--dt", "1e-320"], r"--dt: .* >= 1e-06 and <= 1 \[s\]"),
    (["design", "su2020_2dof", "--T", "1e308", "--out", "@d.json"],
     r"--T: .* > 0 and <= 1e\+06 \[s\]"),
    (["design", "su2020_2dof", "--T", "5", "--max-initial-error", "1e308", "--out", "@d.json"],
     r"--max-initial-error: .* > 0 and <= 100 \[rad\]"),
    (["design", "su2020_2dof", "--T", "5", "--verify-samples", "1" + "0" * 30, "--out",
      "@d.json"], r"--verify-samples: expected an integer >= 1 and <= 100000,"),
    (["campaign", "su2020_2dof", "--initial-conditions", "1" + "0" * 30],
     r"--initial-conditions: expected an integer >= 1 and <= 1000000,"),
    (["campaign", "su2020_2dof", "--initial-conditions", "10000000"],
     r"--initial-conditions: expected an integer >= 1 and <= 1000000,"),
    (["campaign", "su2020_2dof", "--hold", "1e308"], r"--hold: .* >= 0 and <= 1e\+06 \[s\]"),
    (["simulate", "su2020_2dof", "--seed", "1" + "0" * 30], r"--seed: .* >= 0 and <= 4294967295,"),
    (["design", "su2020_2dof", "--T", "5", "--chattering", "1e308", "--out", "@d.json"],
     r"--chattering: .* > 0 and <= 1e\+09"),
    (["design", "su2020_2dof", "--T", "5", "--margin-hold", "5", "--out", "@d.json"],
     r"--margin-hold: .* > 0 and < 2,"),
    (["play", "@res", "--seconds", "1e308"], r"--seconds: .* > 0 and <= 1e\+06"),
    (["run", "su2020_2dof", "--controller-file", "@cf.json", "--rt-priority", "1000"],
     r"--rt-priority: .* >= 0 and <= 99,"),
    (["simulate", "su2020_2dof", "--settle-by", "1e308"],
     r"--settle-by: expected auto or a time > 0 \[s\], at most 1e\+06"),
])
def test_numbers_at_the_edge_are_refused_against_a_stated_range(argv, says, capsys, tmp_path):
    argv = [str(tmp_path / a[1:]) if a.startswith("@") else a for a in argv]
    if argv[0] in ("simulate", "campaign"):
        argv += ["--out", str(tmp_path / "o")]
    t0 = time.monotonic()
    code, err = run_cli(argv, capsys)
    assert code == 2 and re.search(says, err), err
    flag = re.match(r"--[a-zA-Z-]+", says).group(0)
    assert repr(argv[argv.index(flag) + 1]) in err, err  # the value given, and the range
    assert time.monotonic() - t0 < 20


@pytest.fixture(scope="module")
def paper_cf(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("cf") / "cf.json"
    assert main(["design", "su2020_2dof", "--T", "5", "--bound-samples", "64",
                 "--verify-samples", "8", "--no-progress", "--out", str(path)]) == 0
    return str(path)


@pytest.mark.parametrize("option, value, says", [
    ("--velocity-scale", "1e308", r"velocity_scale must be in \(0, 1\] .* or inf for none, got "
                                  r"1e\+308"),
    ("--velocity-scale", "5", r"velocity_scale must be in \(0, 1\] .*, got 5\.0"),
    ("--joint-margin", "1e308", r"the joint margin 1e\+308 leaves no room inside joint 1 "
                                r"\(joint1\)'s position limits \[-3\.14159, 3\.14159\]: give a "
                                r"margin below 3\.14159"),
    ("--torque-scale", "5", r"tau_scale must be in \(0, 1\], got 5\.0"),
])
def test_run_safety_options_out_of_their_range_are_one_line_before_any_motion(
        paper_cf, option, value, says, capsys, tmp_path):
    code, err = run_cli(["run", "su2020_2dof", "--controller-file", paper_cf, "--backend", "sim",
                         "--relative", "--duration", "0.05", "--no-progress", option, value,
                         "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and re.search(says, err), err
    assert "warning" not in err  # no overflow on the way (the check comes before the sums)
    assert not (tmp_path / "r").exists()  # refused before the run: nothing moved, no record


# ----------------------------------------------------------------------------- work caps
def test_substeps_times_steps_over_the_cap_is_refused_before_any_work(capsys, tmp_path):
    t0 = time.monotonic()
    code, err = run_cli(["simulate", "su2020_2dof", "--substeps", "10000", "--duration", "30",
                         "--out", str(tmp_path / "o")], capsys)
    assert code == 2, err
    assert "duration/dt x substeps = 30/0.001 x 10000 = 3e+08 plant steps" in err, err
    assert f"over the cap of {MAX_PLANT_STEPS:.3g}" in err, err
    assert time.monotonic() - t0 < 20 and not (tmp_path / "o").exists()


def test_a_campaign_over_its_work_cap_is_refused_naming_the_product(capsys, tmp_path):
    t0 = time.monotonic()
    code, err = run_cli(["campaign", "su2020_2dof", "--initial-conditions", "1000000",
                         "--no-progress", "--out", str(tmp_path / "c")], capsys)
    assert code == 2, err
    assert re.search(r"the campaign would take duration/dt x substeps = .* x 24000000 "
                     r"trajectories = .* trajectory steps, over the cap of 1e\+10", err), err
    assert time.monotonic() - t0 < 120


def test_a_design_whose_verification_is_over_the_work_cap_is_refused(capsys, tmp_path):
    t0 = time.monotonic()
    code, err = run_cli(["design", "su2020_2dof", "--T", "10000", "--verify-samples", "100000",
                         "--bound-samples", "64", "--out", str(tmp_path / "d.json")], capsys)
    assert code == 2, err
    assert re.search(r"the verification would take duration/dt x substeps = 10001/0.001 x 1 x "
                     r"100008 trajectories = 1e\+12 trajectory steps, over the cap of 1e\+10",
                     err), err
    assert time.monotonic() - t0 < 60 and not (tmp_path / "d.json").exists()


def test_the_work_check_is_in_floats_and_names_the_cap():
    assert check_work(30.0, 1e-3, 10) == pytest.approx(3e5)
    for args in [(1e308, 1e-320, 10_000), (1e6, 1e-6, 1), (float("inf"), 1e-3, 1)]:
        with pytest.raises(InvalidArgumentError, match="over the cap of 1e"):
            check_work(*args)


# ----------------------------------------------------------------------------- URDF trees
def chain(n: int) -> ET.Element:
    links = "".join(f'<link name="l{i}"/>' for i in range(n + 1))
    joints = "".join(f'<joint name="j{i}" type="revolute"><parent link="l{i - 1}"/>'
                     f'<child link="l{i}"/></joint>' for i in range(1, n + 1))
    return ET.fromstring(f'<robot name="c">{links}{joints}</robot>')


def test_check_tree_is_linear_in_the_trees_size(monkeypatch):
    monkeypatch.setattr(urdf_checks, "MAX_LINKS", 10**6)
    monkeypatch.setattr(urdf_checks, "MAX_MOVING_JOINTS", 10**6)
    root = chain(100_000)  # quadratic (and worse) before: hours
    t0 = time.monotonic()
    urdf_checks.check_tree(root, Path("chain.urdf"))
    assert time.monotonic() - t0 < 5.0


def test_a_loop_is_still_found_in_a_long_chain(monkeypatch):
    monkeypatch.setattr(urdf_checks, "MAX_LINKS", 10**6)
    monkeypatch.setattr(urdf_checks, "MAX_MOVING_JOINTS", 10**6)
    root = chain(20_000)
    ET.SubElement(root, "joint", name="back", type="revolute").extend([
        ET.Element("parent", link="l20000"), ET.Element("child", link="l0")])
    with pytest.raises(Exception, match="kinematic loop through joints"):
        urdf_checks.check_tree(root, Path("loop.urdf"))


def test_a_10000_link_chain_is_refused_at_once_by_the_link_limit(tmp_path, capsys):
    with pytest.raises(URDFParseError, match=r"10001 links and 10000 joints; at most 1000"):
        urdf_checks.check_tree(chain(10_000), Path("chain.urdf"))
    links = ['<link name="base"/>'] + [
        f'<link name="l{i}"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" '
        'iyy="0.01" iyz="0" izz="0.01"/></inertial></link>' for i in range(1, 10_001)]
    joints = [f'<joint name="j{i}" type="revolute"><parent link="{"base" if i == 1 else f"l{i-1}"}"'
              f'/><child link="l{i}"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" '
              'effort="1" velocity="1"/></joint>' for i in range(1, 10_001)]
    urdf = tmp_path / "chain10000.urdf"
    urdf.write_text('<?xml version="1.0"?>\n<robot name="c">' + "".join(links + joints)
                    + "</robot>\n")
    t0 = time.monotonic()
    code, err = run_cli(["info", str(urdf)], capsys)
    assert code == 2 and "at most 1000 of each are supported" in err, err
    assert time.monotonic() - t0 < 30  # was > 300 s


def test_a_chain_of_more_movable_joints_than_the_limit_is_refused_before_pinocchio(tmp_path,
                                                                                 capsys):
    # a 1000-joint chain took more memory than the machine has (Pinocchio's data grows as n^3)
    urdf = tmp_path / "chain200.urdf"
    root = chain(200)
    for link in root.findall("link")[1:]:
        ET.SubElement(link, "inertial").extend([ET.Element("mass", value="1"), ET.Element(
            "inertia", ixx="0.01", ixy="0", ixz="0", iyy="0.01", iyz="0", izz="0.01")])
    for joint in root.findall("joint"):
        joint.extend([ET.Element("axis", xyz="0 0 1"), ET.Element(
            "limit", lower="-1", upper="1", effort="1", velocity="1")])
    urdf.write_bytes(ET.tostring(root))
    t0 = time.monotonic()
    code, err = run_cli(["info", str(urdf)], capsys)
    assert code == 2 and "200 movable joints; at most 128 are supported" in err, err
    assert time.monotonic() - t0 < 10
    fixed = chain(600)  # fixed joints are frames: many of them are fine
    for joint in fixed.findall("joint"):
        joint.set("type", "fixed")
    urdf_checks.check_tree(fixed, Path("fixed.urdf"))


# ----------------------------------------------------------------------------- Dask
@pytest.mark.parametrize("address", ["tls://127.0.0.1:8786", "ws://127.0.0.1:8786",
                                     "inproc://x:1", "ucx://127.0.0.1:8786",
                                     "http://127.0.0.1:8786"])
def test_only_tcp_scheduler_addresses_are_accepted(address, capsys, tmp_path):
    code, err = run_cli(["campaign", "su2020_2dof", "--scheduler", address, "--out",
                         str(tmp_path / "c")], capsys)
    assert code == 2 and "only tcp:// is supported" in err and repr(address) in err, err


@pytest.mark.parametrize("address", ["tcp://127.0.0.1:99999", "tcp://127.0.0.1:" + "9" * 5000,
                                     "tcp://127.0.0.1:٨٧٨٦", "tcp://:8786"])
def test_malformed_tcp_addresses_are_one_line(address):
    with pytest.raises(InvalidArgumentError, match="expects tcp://HOST:PORT"):
        executor.check_scheduler(address, timeout=1.0)


def handshake_bytes() -> bytes:
    from distributed.comm.tcp import _add_frames_header
    from distributed.protocol.core import dumps

    frames, _, _ = _add_frames_header(dumps({"op": "handshake", "pickle-protocol": 5,
                                             "compression": None, "python": (3, 11, 0)}))
    return b"".join(bytes(f) for f in frames)


class Stalling:
    """A server that sends a Dask handshake on connect, then says nothing more."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.sock.settimeout(0.2)
        self.port, self.conns, self.alive = self.sock.getsockname()[1], [], True
        self.data = handshake_bytes()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while self.alive:
            try:
                c, _ = self.sock.accept()
            except OSError:
                continue
            self.conns.append(c)
            c.sendall(self.data)

    def close(self) -> None:
        self.alive = False
        self.thread.join(timeout=5)
        for c in self.conns:
            c.close()
        self.sock.close()


def test_a_scheduler_that_answers_then_stalls_is_one_line_within_the_bound(monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setattr(executor, "CONNECT_TIMEOUT", 2.0)
    server = Stalling()
    try:
        executor.check_scheduler(f"tcp://127.0.0.1:{server.port}", timeout=2.0)  # passes
        t0 = time.monotonic()
        with pytest.raises(InvalidArgumentError, match=r"did not complete the connection "
                           r"within 2 s"):
            executor.map_tasks(abs, [{}], 1, f"tcp://127.0.0.1:{server.port}", None)
        assert time.monotonic() - t0 < 30
    finally:
        server.close()


def test_a_scheduler_without_workers_is_one_line_within_the_bound(monkeypatch):
    pytest.importorskip("distributed")
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    proc = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                             "127.0.0.1", "--port", str(port), "--no-dashboard"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.2)
        monkeypatch.setattr(executor, "WORKER_WAIT", 2.0)
        t0 = time.monotonic()
        with pytest.raises(InvalidArgumentError, match=r"no Dask worker joined the scheduler "
                           r"at tcp://127.0.0.1:\d+ within 2 s"):
            executor.map_tasks(abs, [{}], 1, f"tcp://127.0.0.1:{port}", None)
        assert time.monotonic() - t0 < 30
    finally:
        proc.kill()
        proc.wait()
