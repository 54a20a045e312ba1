"""The live player listens on loopback only, and nothing of it survives SIGTERM or SIGINT.

Read from the operating system's socket table (/proc/net/tcp, /proc/net/tcp6), not from what
the program says about itself.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from fixedtime_robot.sim.build import build_run

pytestmark = pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc")

LISTEN = "0A"


def descendants(pid: int) -> set[int]:
    """``pid`` and every process below it, from /proc/*/stat."""
    parents: dict[int, int] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            parents[int(d.name)] = int(stat.rsplit(")", 1)[1].split()[1])
    tree, grew = {pid}, True
    while grew:
        new = {p for p, pp in parents.items() if pp in tree} - tree
        tree |= new
        grew = bool(new)
    return {p for p in tree if Path(f"/proc/{p}").exists()}


def socket_inodes(pids: set[int]) -> set[int]:
    out = set()
    for p in pids:
        try:
            for fd in Path(f"/proc/{p}/fd").iterdir():
                try:
                    target = os.readlink(fd)
                except OSError:
                    continue
                if target.startswith("socket:["):
                    out.add(int(target[8:-1]))
        except OSError:
            continue
    return out


def _address(hex_addr: str) -> str:
    ip, port = hex_addr.split(":")
    raw = bytes.fromhex(ip)
    if len(raw) == 4:
        return f"{'.'.join(str(b) for b in raw[::-1])}:{int(port, 16)}"
    words = [raw[i:i + 4][::-1].hex() for i in range(0, 16, 4)]  # each 32-bit word is LE
    return f"[{':'.join(w[i:i + 4] for w in words for i in (0, 4))}]:{int(port, 16)}"


def listening(inodes: set[int]) -> list[str]:
    """Local addresses of the LISTEN sockets among ``inodes``."""
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            f = line.split()
            if f[3] == LISTEN and int(f[9]) in inodes:
                out.append(_address(f[1]))
    return out


def loopback(addr: str) -> bool:
    return addr.startswith("127.0.0.1:") or addr.startswith(
        "[0000:0000:0000:0000:0000:0000:0000:0001]:")


@pytest.fixture(scope="module")
def result_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    build_run("su2020_2dof", "paper-B", duration=0.5).simulate().save(out)
    return out


def start_play(result_dir: Path) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "fixedtime_robot.cli", "play", str(result_dir),
                             "--seconds", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    line = proc.stdout.readline()  # "playing DIR at URL (Ctrl-C to stop)"
    if "playing" not in line:
        proc.kill()
        pytest.fail(f"play did not start: {line!r} {proc.stderr.read()}")
    return proc, line


def test_play_listens_only_on_loopback_per_the_os_socket_table(result_dir):
    proc, line = start_play(result_dir)
    try:
        addrs = listening(socket_inodes(descendants(proc.pid)))
        assert addrs, "play opened no listening socket"
        assert all(loopback(a) for a in addrs), addrs
        port = int(line.split("127.0.0.1:")[1].split("/")[0])
        assert f"127.0.0.1:{port}" in addrs
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/static/", timeout=10) as page:
            assert page.status == 200 and b"meshcat" in page.read().lower()
    finally:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_play_leaves_no_process_and_no_listening_socket(result_dir, sig):
    proc, _ = start_play(result_dir)
    tree = descendants(proc.pid)
    inodes = socket_inodes(tree)
    assert listening(inodes)
    proc.send_signal(sig)
    try:
        code = proc.wait(timeout=15)
    except subprocess.TimeoutExpired:
        proc.kill()
        pytest.fail("play did not stop within 15 s of the signal")
    assert code == 130, proc.stderr.read()
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() for p in tree):
        time.sleep(0.05)
    assert not [p for p in tree if Path(f"/proc/{p}").exists()]
    assert not listening(inodes)
    assert "Traceback" not in proc.stderr.read()


def test_serving_from_inside_a_running_asyncio_loop_works_like_jupyter_and_closes_its_port():
    import asyncio
    import threading

    from fixedtime_robot.viz.meshcat_server import SceneRecorder, recording_visualizer, serve_scene

    vis, recorder = recording_visualizer()
    assert isinstance(recorder, SceneRecorder)
    seen: dict[str, object] = {}

    def browse(url: str) -> None:  # a browser, while the server runs
        seen["page"] = urllib.request.urlopen(url, timeout=10).status
        seen["listening"] = listening(socket_inodes({os.getpid()}))

    def ready(url: str) -> None:
        threading.Thread(target=browse, args=(url,)).start()

    async def cell() -> str:  # a notebook cell runs inside the kernel's event loop
        return serve_scene(recorder, seconds=1.5, ready=ready)

    url = asyncio.run(cell())
    assert url.startswith("http://127.0.0.1:") and seen["page"] == 200
    assert seen["listening"] and all(loopback(a) for a in seen["listening"])
    port = url.split(":")[2].split("/")[0]
    assert not [a for a in listening(socket_inodes({os.getpid()})) if a.endswith(":" + port)]
