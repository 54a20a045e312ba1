"""Bounded work: limits on substeps and workers, a Dask handshake with a timeout, and bound
estimates whose cost is estimated first and refused when too long (a 50-DOF chain)."""

from __future__ import annotations

import re
import socket
import threading
import time
from pathlib import Path

import pytest

from fixedtime_robot.analysis.executor import MAX_WORKERS, check_scheduler
from fixedtime_robot.bounds.cost import MAX_ESTIMATE_SECONDS, estimate_seconds
from fixedtime_robot.cli import main
from fixedtime_robot.exceptions import InvalidArgumentError


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fixedtime-robot: error: "), err
    return err[0]


@pytest.mark.parametrize("argv, says", [
    (["simulate", "su2020_2dof", "--substeps", "1000000000"],
     r"--substeps: expected an integer in \[1, 10000\]"),
    (["campaign", "su2020_2dof", "--workers", "100000"],
     rf"workers must be an integer in \[1, {MAX_WORKERS}\]"),
])
def test_substeps_and_workers_have_upper_limits(argv, says, capsys, tmp_path):
    try:
        code = main([*argv, "--out", str(tmp_path / "o")])
    except SystemExit as exc:  # argparse's usage error
        code = exc.code
    assert code == 2
    assert re.search(says, one_line(capsys))


class Server:
    """A TCP server on 127.0.0.1 that is not Dask: ``silent`` accepts and says nothing,
    ``http`` answers like an HTTP server at once. It stops by itself after ``life`` s."""

    def __init__(self, kind: str, life: float = 30.0) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(4)
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.kind, self.until, self.conns = kind, time.monotonic() + life, []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        while time.monotonic() < self.until:
            try:
                c, _ = self.sock.accept()
            except OSError:
                continue
            self.conns.append(c)
            if self.kind == "http":
                c.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n")

    def close(self) -> None:
        self.until = 0.0
        self.thread.join(timeout=5)
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.mark.parametrize("kind, says", [("silent", r"no Dask handshake within 1 s"),
                                        ("http", r"not a Dask scheduler \(a first message")])
def test_a_scheduler_address_that_is_not_dask_is_refused_within_the_handshakes_timeout(
        kind, says):
    server = Server(kind)
    try:
        t0 = time.monotonic()
        with pytest.raises(InvalidArgumentError, match=says):
            check_scheduler(f"tcp://127.0.0.1:{server.port}", timeout=1.0)
        assert time.monotonic() - t0 < 10  # the timeout holds (a hang would not end)
    finally:
        server.close()


def chain_urdf(path: Path, n: int) -> Path:
    """A serial chain of ``n`` revolute joints, axes alternating z and y."""
    links = ['<link name="base"/>'] + [
        f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="1"/><inertia '
        'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.005"/></inertial></link>'
        for i in range(1, n + 1)]
    joints = [
        f'<joint name="j{i}" type="revolute"><parent link="{"base" if i == 1 else f"l{i-1}"}"/>'
        f'<child link="l{i}"/><origin xyz="0 0 0.1"/><axis xyz="{"0 0 1" if i % 2 else "0 1 0"}"/>'
        '<limit lower="-2" upper="2" effort="50" velocity="3"/></joint>' for i in range(1, n + 1)]
    path.write_text(f'<?xml version="1.0"?>\n<robot name="chain{n}">\n'
                    + "\n".join(links + joints) + "\n</robot>\n")
    return path


def test_info_on_a_50_dof_chain_is_refused_up_front_with_an_estimate(tmp_path, capsys):
    assert main(["info", str(chain_urdf(tmp_path / "chain50.urdf", 50))]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    m = re.search(r"this 50-DOF arm \(4096 samples\) would take about (\d+) min", err[0])
    assert m and int(m.group(1)) * 60 > MAX_ESTIMATE_SECONDS, err


def test_simulate_on_a_50_dof_chain_is_refused_before_estimating_its_bounds(tmp_path, capsys):
    assert main(["simulate", str(chain_urdf(tmp_path / "chain50.urdf", 50)), "--out",
                 str(tmp_path / "o")]) == 2
    assert "would take about" in one_line(capsys) and not (tmp_path / "o").exists()


def test_the_cost_estimate_grows_as_n_cubed_and_with_the_samples():
    assert estimate_seconds(20, 4096) / estimate_seconds(10, 4096) == pytest.approx(8.0)
    assert estimate_seconds(7, 2**16) > estimate_seconds(7, 4096)
    assert estimate_seconds(7, 4096, holdout=100_000) < MAX_ESTIMATE_SECONDS  # Panda's bounds
    assert estimate_seconds(20, 4096) < MAX_ESTIMATE_SECONDS < estimate_seconds(50, 4096)
