"""The one writer: nothing but a regular file (or nothing) is written over, before computing and
when writing; temporary files of dead writers are removed; workers die with their parent.

Devices and FIFOs are made in the test's temporary directory, never over a real device: a FIFO
with ``os.mkfifo`` and a character device (a clone of /dev/null, 1:3) with ``os.mknod``, which
needs root; without it the device cases skip.
"""

from __future__ import annotations

import os
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.exceptions import OutputPathError
from fixedtime_robot.files.outputs import (
    atomic_write_text,
    check_output_dir,
    check_output_file,
    commit_temps,
    remove_stale_temps,
    write_temp,
)
from fixedtime_robot.sim.build import build_run


def fifo(d: Path, name: str = "node") -> Path:
    os.mkfifo(d / name)
    return d / name


def char_device(d: Path, name: str = "node") -> Path:
    try:
        os.mknod(d / name, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # a /dev/null clone
    except PermissionError:
        pytest.skip("making a character device needs root")
    return d / name


def symlink_to_device(d: Path, name: str = "node") -> Path:
    char_device(d, "dev")
    os.symlink(d / "dev", d / name)
    return d / name


MAKERS = {"fifo": (fifo, stat.S_ISFIFO), "char device": (char_device, stat.S_ISCHR),
          "symlink to a device": (symlink_to_device, stat.S_ISCHR)}


@pytest.fixture(scope="module")
def result_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("result")
    build_run("su2020_2dof", "paper-B", duration=0.05).simulate().save(d)
    return d


#: every command's output option, with the rest of a command line that would otherwise run
COMMANDS = {
    "bounds --json": ["bounds", "su2020_2dof", "--bound-samples", "64", "--holdout", "0",
                      "--json", "@"],
    "design --out": ["design", "su2020_2dof", "--T", "5", "--bound-samples", "64", "--out",
                     "@"],
    "simulate --out": ["simulate", "su2020_2dof", "--duration", "0.05", "--out", "@"],
    "simulate --html": ["simulate", "su2020_2dof", "--duration", "0.05", "--no-plot",
                        "--out", "#out", "--html", "@"],
    "compare --out": ["compare", "su2020_2dof", "--duration", "0.05", "--out", "@"],
    "campaign --out": ["campaign", "su2020_2dof", "--initial-conditions", "2", "--duration",
                       "0.05", "--error-scales", "1", "--workers", "1", "--no-progress",
                       "--out", "@"],
    "reproduce --out": ["reproduce", "--out", "@"],
    "play --html": ["play", "#result", "--html", "@"],
}


@pytest.mark.parametrize("kind", sorted(MAKERS))
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_device_or_fifo_as_any_commands_output_exits_2_and_stays_what_it_was(
        tmp_path, capsys, result_dir, command, kind):
    make, is_kind = MAKERS[kind]
    node = make(tmp_path)
    argv = [str(node) if a == "@" else str(tmp_path / "out") if a == "#out"
            else str(result_dir) if a == "#result" else a for a in COMMANDS[command]]
    t0 = time.monotonic()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a regular file or a directory" in err[0], err
    assert is_kind(os.stat(node).st_mode)  # the node is untouched
    assert time.monotonic() - t0 < 30  # refused before computing (a run takes longer)


def test_a_fifo_inside_an_output_directory_is_refused_before_computing(tmp_path):
    fifo(tmp_path, "result.json")
    with pytest.raises(OutputPathError, match=r"result.json: is a FIFO"):
        check_output_dir(tmp_path, "--out", ["result.npz", "result.json"])


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_the_writer_itself_refuses_a_special_target_and_leaves_no_temporary_file(tmp_path,
                                                                                  kind):
    make, is_kind = MAKERS[kind]
    node = make(tmp_path)
    with pytest.raises(OutputPathError, match="not a regular file or a directory"):
        atomic_write_text(node, "x")
    assert is_kind(os.stat(node).st_mode)
    assert not list(tmp_path.glob(".*.tmp"))


def test_a_target_that_becomes_a_fifo_while_computing_is_refused_at_the_rename(tmp_path):
    target = tmp_path / "b.json"
    check_output_file(target, "--json")
    tmp = write_temp(target, lambda fh: fh.write(b"{}"))
    os.mkfifo(target)  # appears between the check and the rename
    with pytest.raises(OutputPathError, match="is a FIFO"):
        commit_temps([(tmp, target)])
    assert stat.S_ISFIFO(os.stat(target).st_mode) and not tmp.exists()


def test_a_symlink_loop_as_an_output_is_refused(tmp_path):
    os.symlink(tmp_path / "b", tmp_path / "a")
    os.symlink(tmp_path / "a", tmp_path / "b")
    with pytest.raises(OutputPathError, match="symlink loop"):
        check_output_file(tmp_path / "a", "--json")


def test_a_regular_file_and_a_symlink_to_one_are_still_written_over(tmp_path):
    (tmp_path / "real.json").write_text("old")
    os.symlink(tmp_path / "real.json", tmp_path / "link.json")
    for p in (tmp_path / "real.json", tmp_path / "link.json"):
        check_output_file(p, "--json")
        atomic_write_text(p, "new")
        assert p.read_text() == "new"


def test_a_writer_killed_mid_write_leaves_a_temporary_file_the_next_writer_removes(tmp_path):
    target = tmp_path / "bounds.json"
    code = textwrap.dedent(f"""
        import os, signal
        from pathlib import Path
        from fixedtime_robot.files.outputs import write_temp
        def killed(fh):
            fh.write(b"half")
            fh.flush()
            os.kill(os.getpid(), signal.SIGKILL)
        write_temp(Path({str(target)!r}), killed)
    """)
    proc = subprocess.run([sys.executable, "-c", code], timeout=120)
    assert proc.returncode == -signal.SIGKILL
    stale = list(tmp_path.glob(".bounds.json.*.tmp"))
    assert len(stale) == 1 and stale[0].read_bytes() == b"half"
    live = write_temp(target, lambda fh: fh.write(b"{}"))  # a live writer's file is kept
    assert not stale[0].exists() and live.exists()
    assert remove_stale_temps(target) == [] and live.exists()  # ours: never removed
    commit_temps([(live, target)])
    assert target.read_text() == "{}" and not list(tmp_path.glob(".*.tmp"))


# ----------------------------------------------------------------------------- orphans
def _alive(pid: int) -> bool:
    """Running (not gone, not a zombie waiting for its reaper)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            if ppid == pid:
                out.append(int(d.name))
    return out


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
def test_campaign_workers_die_within_10_s_of_a_sigkill_of_their_parent(tmp_path):
    code = textwrap.dedent("""
        from fixedtime_robot.analysis.campaign import run_campaign
        run_campaign("su2020_2dof", controllers=["fixed-tsmc"], error_scales=[1.0, 10.0],
                     samples=400, chunk=4, duration=40.0, hold=1e3, workers=2,
                     saturation=(False, True), progress=False)
    """)
    parent = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.2)
            workers = [p for p in _children(parent.pid) if _alive(p)]
            assert parent.poll() is None, "the campaign ended before its workers started"
        assert len(workers) >= 2, workers
        time.sleep(1.0)  # the workers are computing
        parent.send_signal(signal.SIGKILL)
        parent.wait(timeout=30)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 10 and any(map(_alive, workers)):
            time.sleep(0.1)
        survivors = [p for p in workers if _alive(p)]
        assert not survivors, f"workers {survivors} outlived their parent by 10 s"
    finally:
        for p in [parent.pid, *_children(parent.pid)]:
            try:
                os.kill(p, signal.SIGKILL)
            except ProcessLookupError:
                pass
        parent.wait(timeout=30)


def test_a_worker_ends_when_its_parent_ends_even_without_the_kernels_signal(tmp_path):
    """The watchdog thread alone (as off Linux): a grandchild whose parent exits ends too."""
    code = textwrap.dedent("""
        import os, sys, time
        pid = os.fork()
        if pid == 0:
            from fixedtime_robot.analysis import executor
            executor._PR_SET_PDEATHSIG = 0  # prctl option 0 is not the death signal: no-op
            executor.die_with_parent(poll=0.1)
            print(os.getpid(), flush=True)
            time.sleep(60)
            os._exit(0)
        time.sleep(3.0)
        os._exit(0)
    """)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    child = int(proc.stdout.readline())
    proc.wait(timeout=60)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 10 and _alive(child):
        time.sleep(0.1)
    assert not _alive(child)
