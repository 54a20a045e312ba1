"""Playback's server and pages (issue 34, item 8): it answers only its own ``Host:`` (the
loopback address and name it serves) and websockets only from its own origin (a DNS-rebinding
page with ``Host=Origin=evil.example.com:7000`` gets no 101); a viewer that disconnects or
sends a message that is not JSON is one line on stderr, never a traceback; a long run's page
is capped in frames, and a URDF with too many visuals is refused in one line.
"""

from __future__ import annotations

import os
import socket
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from fixedtime_robot.exceptions import InvalidArgumentError
from fixedtime_robot.viz import playback
from fixedtime_robot.viz.meshcat_server import recording_visualizer, serve_scene

KEY = "dGhlIHNhbXBsZSBub25jZQ=="


class Served:
    """A recorded scene (``boxes`` objects) served from a thread for ``seconds``."""

    def __init__(self, boxes: int = 5, seconds: float = 20.0) -> None:
        import meshcat.geometry as mg

        vis, self.recorder = recording_visualizer()
        for k in range(boxes):
            vis[f"/box{k}"].set_object(mg.Mesh(mg.Box([0.1, 0.2, 0.3 + k * 1e-3])))
        self.url: str | None = None
        got = threading.Event()

        def ready(url: str) -> None:
            self.url = url
            got.set()

        self.thread = threading.Thread(target=serve_scene, args=(self.recorder,),
                                       kwargs={"seconds": seconds, "ready": ready},
                                       daemon=True)
        self.thread.start()
        assert got.wait(20), "the server did not start"
        self.port = int(self.url.split(":")[2].split("/")[0])

    def request(self, head: str, *, read: bool = True, timeout: float = 5.0) -> bytes:
        """Send ``head`` (an HTTP request's lines, no final blank line); the reply's bytes."""
        s = socket.create_connection(("127.0.0.1", self.port), timeout=timeout)
        try:
            s.sendall((head + "\r\n\r\n").encode())
            return s.recv(65536) if read else b""
        finally:
            s.close()

    def stop(self) -> None:
        self.thread.join(timeout=30)


def http(path: str, host: str) -> str:
    return f"GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close"


def upgrade(host: str, origin: str | None) -> str:
    lines = ["GET / HTTP/1.1", f"Host: {host}", "Upgrade: websocket", "Connection: Upgrade",
             f"Sec-WebSocket-Key: {KEY}", "Sec-WebSocket-Version: 13"]
    if origin is not None:
        lines.append(f"Origin: {origin}")
    return "\r\n".join(lines)


def status(reply: bytes) -> int:
    return int(reply.split(b" ", 2)[1]) if reply.startswith(b"HTTP/1.1 ") else -1


def frame(payload: bytes, opcode: int = 1) -> bytes:
    """One masked client frame (payload < 126 bytes)."""
    mask = os.urandom(4)
    return (bytes([0x80 | opcode, 0x80 | len(payload)]) + mask
            + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))


@pytest.fixture(scope="module")
def served():
    s = Served(seconds=25.0)
    yield s
    s.stop()


def test_only_the_loopback_address_and_name_it_serves_are_answered(served):
    p = served.port
    for host in (f"127.0.0.1:{p}", f"localhost:{p}"):
        assert status(served.request(http("/static/", host))) == 200, host
    for host in ("evil.example.com:7000", f"evil.example.com:{p}", "127.0.0.1:1", "", "[::1]"):
        assert status(served.request(http("/static/", host))) == 403, host


def test_a_dns_rebinding_websocket_gets_no_101(served):
    p = served.port
    evil = "evil.example.com:7000"
    assert status(served.request(upgrade(evil, f"http://{evil}"))) == 403
    assert status(served.request(upgrade(evil, None))) == 403
    for origin in (f"http://{evil}", "null", f"https://127.0.0.1:{p}", f"http://127.0.0.1:{p}.x",
                   f"http://localhost:{p + 1}"):
        assert status(served.request(upgrade(f"127.0.0.1:{p}", origin))) == 403, origin
    for host in (f"127.0.0.1:{p}", f"localhost:{p}"):
        assert status(served.request(upgrade(host, f"http://{host}"))) == 101, host


def ws_open(port: int) -> socket.socket:
    s = socket.create_connection(("127.0.0.1", port), timeout=5)
    s.sendall((upgrade(f"127.0.0.1:{port}", f"http://127.0.0.1:{port}") + "\r\n\r\n").encode())
    assert status(s.recv(4096)) == 101
    return s


def test_a_disconnect_and_a_message_that_is_not_json_are_one_line_each(capfd):
    served = Served(boxes=400, seconds=8.0)  # a scene of 400 messages, cut short
    try:
        capfd.readouterr()
        for _ in range(3):
            s = ws_open(served.port)
            s.close()  # at once: the scene is still being sent
        s = ws_open(served.port)
        s.sendall(frame(b"{not json"))
        s.sendall(frame(b"\xff\xfe", opcode=2))  # a binary message, not JSON either
        time.sleep(1.0)
        s.close()
        time.sleep(1.5)
    finally:
        served.stop()
    err = capfd.readouterr().err
    assert "Traceback" not in err and "Error" not in err.replace("Error)", ""), err[-3000:]
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert all(ln.startswith("fixedtime-robot: play: ") for ln in lines), lines
    assert sum("disconnected" in ln for ln in lines) == 4, lines
    assert sum("not JSON" in ln for ln in lines) == 2, lines


class FakeRecording:
    """A recording whose robot is a URDF file, ``t`` up to ``end`` s."""

    def __init__(self, urdf: Path, end: float, n: int = 1, samples: int = 2001) -> None:
        self.t = np.linspace(0.0, end, samples)
        self.q = np.sin(self.t[:, None] * np.arange(1, n + 1) / max(end, 1.0))
        self.q_des = self.q.copy()
        self.e = self.q - self.q_des
        self.tau = np.zeros_like(self.q)
        self.tau_max = np.full(n, np.inf)
        self.status = "settled"
        self.meta = {"robot": {"name": urdf.stem, "source": "path", "urdf": str(urdf),
                               "package_dirs": [], "locked_joints": []}}


def one_joint(path: Path, visuals: int) -> Path:
    vis = ('<visual><origin xyz="0 0 0.05"/><geometry><box size="0.01 0.01 0.01"/>'
           '</geometry></visual>')
    path.write_text(f"""<?xml version="1.0"?>
<robot name="{path.stem}"><link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="2"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial>{vis * visuals}
  </link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="50" velocity="3"/></joint>
</robot>
""")
    return path


def test_a_3000_s_run_is_capped_in_frames_and_says_so(tmp_path):
    rec = FakeRecording(one_joint(tmp_path / "arm1.urdf", 0), 3000.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        html = playback.playback_html(rec, fps=30.0, meshes="shapes", ghost=True)
        frames = playback._frames(rec, 30.0)
    said = [str(w.message) for w in caught if "frames" in str(w.message)]
    assert len(said) == 2 and said[0] == said[1], said  # the page's, and the check's below
    assert f"over the cap of {playback.MAX_FRAMES}" in said[0], said
    assert "90001 frames" in said[0] and "played at 2 fps" in said[0], said
    assert len(html) < 15e6, len(html)  # 5.4 MB (the 90001 frames were 139 MB on an arm)
    assert len(frames) <= playback.MAX_FRAMES
    assert playback.frame_rate(rec, 30.0) == pytest.approx((playback.MAX_FRAMES - 1) / 3000)
    short = FakeRecording(tmp_path / "arm1.urdf", 10.0)
    assert playback.frame_rate(short, 30.0) == 30.0 and len(playback._frames(short, 30)) == 301


def test_a_urdf_with_200000_visuals_is_refused_in_one_line_at_once(tmp_path):
    rec = FakeRecording(one_joint(tmp_path / "bigvis.urdf", 200_000), 1.0)
    t0 = time.monotonic()
    with pytest.raises(InvalidArgumentError, match=r"more than 5000 <visual> elements, over "
                       r"the cap of 5000 a playback draws; use --meshes shapes"):
        playback.playback_html(rec, fps=30.0, meshes="visual")
    assert time.monotonic() - t0 < 60  # was > 180 s
    with pytest.raises(InvalidArgumentError, match="<collision>"):
        playback._check_geometry_count(_with_collisions(tmp_path / "bigcol.urdf", 6000),
                                       "collision")
    assert playback.load_scene(rec, meshes="shapes").source == "shapes"


def _with_collisions(path: Path, count: int) -> Path:
    col = '<collision><geometry><box size="0.01 0.01 0.01"/></geometry></collision>'
    text = one_joint(path, 0).read_text().replace("</inertial>", "</inertial>" + col * count)
    path.write_text(text)
    return path
