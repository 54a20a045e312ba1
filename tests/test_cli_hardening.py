"""Bad input ends in one line and exit code 2, before any computation; results survive faults.

Also: Ctrl-C keeps and saves what was computed (exit 130), suspicious but legal input warns in
one line and runs, and the exit codes are documented in --help.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from test_robots import urdf
from test_server_binding import descendants

import fixedtime_robot.analysis.campaign as campaign_mod
import fixedtime_robot.sim.build as build_mod
from fixedtime_robot.cli import main
from fixedtime_robot.exceptions import CorruptResultError, ResultNotFoundError
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.results import SimulationResult

CLI = [sys.executable, "-m", "fixedtime_robot.cli"]


def run_main(argv):
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    errors = [ln for ln in err if ln.startswith("fixedtime-robot: error: ")]
    assert len(errors) == 1 and len(err) == 1, err
    return errors[0]


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    out = tmp_path_factory.mktemp("good")
    build_run("su2020_2dof", "paper-B", duration=0.3).simulate().save(out)
    return out


@pytest.fixture
def no_compute(monkeypatch):
    """Fail the test if a command gets as far as building a run or a campaign."""
    import fixedtime_robot.analysis.comparison as comparison_mod  # noqa: PLC0415 (imported before
    # the patch: a first import under it would bind the patched build_run for the whole session)

    def boom(*a, **k):
        raise AssertionError("computation started before the bad input was caught")
    monkeypatch.setattr(build_mod, "build_run", boom)
    monkeypatch.setattr(comparison_mod, "build_run", boom)
    monkeypatch.setattr(campaign_mod, "run_campaign", boom)


@pytest.mark.parametrize(("argv", "message"), [
    (["simulate", "su2020_2dof", "--gain", "K0=abc"], r"--gain K0: expected a number.*'abc'"),
    (["simulate", "su2020_2dof", "--gain", "K0=5 4"], r"--gain K0: expected a number.*'5 4'"),
    (["simulate", "su2020_2dof", "--phi", "wide"], r"--gain phi: expected a number.*'wide'"),
    (["simulate", "su2020_2dof", "--q0", "a,b"], r"--q0 expects a comma list of numbers"),
    (["simulate", "su2020_2dof", "--q0", "nan,nan"], r"--q0 expects finite numbers"),
    (["simulate", "su2020_2dof", "--max-error", "-1"], r"--max-error: expected a number > 0"),
    (["simulate", "su2020_2dof", "--max-error", "nan"], r"--max-error: expected a number > 0"),
    (["simulate", "su2020_2dof", "--duration", "inf"], r"--duration: expected a finite number"),
    (["bounds", "su2020_2dof", "--gain", "foo=2"], r"unknown gain\(s\) \['foo'\]"),
    (["bounds", "su2020_2dof", "--holdout", "-1"], r"--holdout: expected an integer >= 0"),
    (["info", "su2020_2dof", "--bound-samples", "0"], r"--bound-samples: expected an integer >= 1"),
    (["play", "x", "--fps", "0"], r"--fps: expected frames/s in \(0, 240\]"),
    (["campaign", "su2020_2dof", "--error-scales", "nan,1"], r"--error-scales expects finite"),
    (["campaign", "su2020_2dof", "--error-scales", "inf"], r"--error-scales expects finite"),
    (["campaign", "su2020_2dof", "--hold", "-1"], r"--hold: expected a finite number >= 0"),
    (["campaign", "su2020_2dof", "--workers", "-1"], r"--workers: expected an integer >= 1"),
    (["campaign", "su2020_2dof", "--scheduler", "tcp://127.0.0.1:9"],
     r"no Dask scheduler at tcp://127.0.0.1:9"),
])
def test_bad_values_are_one_line_errors_before_any_computation(argv, message, capsys,
                                                               no_compute, tmp_path):
    if argv[0] in ("simulate", "campaign"):
        argv = [*argv, "--out", str(tmp_path / "o")]
    assert run_main(argv) == 2
    assert re.search(message, one_line_error(capsys))


def test_campaign_scheduler_without_dask_says_how_to_install_it(monkeypatch, capsys, tmp_path,
                                                               no_compute):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    assert main(["campaign", "su2020_2dof", "--scheduler", "tcp://127.0.0.1:8786",
                 "--out", str(tmp_path / "c")]) == 2
    assert "pip install 'fixedtime-robot[dask]'" in one_line_error(capsys)


@pytest.mark.parametrize(("doc", "message"), [
    ("[1, 2]", r"a bounds JSON must be an object .* got \[1, 2\]"),
    ("null", r"a bounds JSON must be an object .* got null"),
])
def test_a_bounds_json_that_is_not_an_object_is_a_one_line_error(tmp_path, capsys, doc, message):
    (tmp_path / "b.json").write_text(doc)
    assert main(["simulate", "su2020_2dof", "--bounds", str(tmp_path / "b.json"), "--out",
                 str(tmp_path / "o"), "--no-plot"]) == 2
    assert re.search(message, one_line_error(capsys))


def test_a_huge_duration_is_refused_before_allocating(tmp_path, capsys):
    assert run_main(["simulate", "su2020_2dof", "--duration", "1e9", "--out",
                     str(tmp_path)]) == 2  # the option's stated range (issue 34)
    assert re.search(r"--duration: expected a finite number > 0 and <= 1e\+06 \[s\], got "
                     r"'1e9'", one_line_error(capsys))


def test_a_non_numeric_mass_in_a_urdf_is_a_one_line_error(tmp_path, capsys):
    body = ('<link name="base"/><link name="l1"><inertial><mass value="heavy"/>'
            '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>'
            '<joint name="j1" type="continuous"><parent link="base"/><child link="l1"/></joint>')
    assert main(["info", str(urdf(tmp_path, body))]) == 2
    assert "link 'l1' <mass>: value='heavy' must be 1 number" in one_line_error(capsys)


# ----------------------------------------------------------------------------- output paths
@pytest.mark.parametrize("command", [
    ["simulate", "su2020_2dof", "--out"], ["compare", "su2020_2dof", "--out"],
    ["reproduce", "--out"], ["campaign", "su2020_2dof", "--out"],
])
def test_an_out_that_is_a_regular_file_is_refused_before_computing(tmp_path, capsys, command,
                                                                   no_compute, monkeypatch):
    import fixedtime_robot.analysis.comparison as comparison
    import fixedtime_robot.analysis.reproduction as reproduction
    monkeypatch.setattr(comparison, "compare", build_mod.build_run)  # the boom
    monkeypatch.setattr(reproduction, "reproduce", build_mod.build_run)
    f = tmp_path / "file"
    f.write_text("keep me")
    assert main([*command, str(f)]) == 2
    assert "is a regular file, not a directory" in one_line_error(capsys)
    assert f.read_text() == "keep me"


def test_an_out_under_a_regular_file_is_refused(tmp_path, capsys, no_compute):
    (tmp_path / "file").write_text("x")
    assert main(["simulate", "su2020_2dof", "--out", str(tmp_path / "file" / "sub")]) == 2
    assert "is a regular file, not a directory" in one_line_error(capsys)


def test_a_result_file_name_taken_by_a_directory_is_refused(tmp_path, capsys, no_compute):
    (tmp_path / "result.json").mkdir()
    assert main(["simulate", "su2020_2dof", "--out", str(tmp_path)]) == 2
    assert "result.json is a directory" in one_line_error(capsys)


@pytest.mark.parametrize("argv", [["bounds", "su2020_2dof", "--json"], ["play", "R", "--html"]])
def test_a_file_option_that_names_a_directory_is_refused(tmp_path, capsys, argv, good):
    argv = [str(good) if a == "R" else a for a in argv]
    assert main([*argv, str(tmp_path)]) == 2
    assert "is a directory, not a file" in one_line_error(capsys)


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into a read-only directory")
def test_a_read_only_out_directory_is_refused(tmp_path, capsys, no_compute):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        assert main(["simulate", "su2020_2dof", "--out", str(ro / "r")]) == 2
        assert "cannot write in" in one_line_error(capsys)
    finally:
        ro.chmod(0o700)


# ----------------------------------------------------------------------------- atomic results
def test_a_full_disk_during_save_leaves_the_previous_result_whole(good, tmp_path, monkeypatch):
    d = tmp_path / "r"
    shutil.copytree(good, d)
    before = {p.name: p.read_bytes() for p in d.iterdir()}
    new = build_run("su2020_2dof", "paper-B", duration=0.2).simulate()

    def full_disk(fh, **arrays):
        fh.write(b"PK\x03\x04 half a zip")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", full_disk)
    with pytest.raises(OSError, match="No space left"):
        new.save(d)
    assert {p.name: p.read_bytes() for p in d.iterdir()} == before  # no temp file left either
    assert SimulationResult.load(d).t.size == SimulationResult.load(good).t.size


def test_a_json_from_another_save_is_refused_as_mismatched(good, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    shutil.copytree(good, a)
    build_run("su2020_2dof", "paper-B", duration=0.2).simulate().save(b)
    shutil.copy(b / "result.json", a / "result.json")
    with pytest.raises(CorruptResultError, match="come from different saves"):
        SimulationResult.load(a)


def damage(d: Path, how: str) -> None:
    npz = d / "result.npz"
    raw = npz.read_bytes()
    if how == "truncated":
        npz.write_bytes(raw[: len(raw) // 2])
    elif how == "crc":
        mid = len(raw) // 2
        npz.write_bytes(raw[:mid] + bytes([raw[mid] ^ 0xFF]) + raw[mid + 1:])
    elif how == "list-json":
        (d / "result.json").write_text("[1, 2, 3]")
    elif how == "shape":
        with np.load(npz) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["q"] = arrays["q"][:, :1]
        np.savez_compressed(npz, **arrays)


@pytest.mark.parametrize("how", ["truncated", "crc", "list-json", "shape"])
def test_play_on_a_damaged_result_is_a_one_line_error(good, tmp_path, capsys, how):
    d = tmp_path / "r"
    shutil.copytree(good, d)
    damage(d, how)
    with pytest.raises(ResultNotFoundError):  # CorruptResultError is one
        SimulationResult.load(d)
    assert main(["play", str(d), "--html", str(tmp_path / "p.html")]) == 2
    assert "damaged result" in one_line_error(capsys)


# ----------------------------------------------------------------------------- warnings
def test_q0_outside_the_joint_limits_warns_in_one_line_and_runs(tmp_path, capsys):
    assert main(["simulate", "su2020_2dof", "--q0", "4,1.5", "--duration", "0.05",
                 "--no-plot", "--out", str(tmp_path)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.match(
        r"fixedtime-robot: warning: q0 is outside the joint limits .* joint1: 4 not in", err[0])


def test_velocities_past_the_urdf_limits_warn_once_and_run(tmp_path, capsys):
    body = ('<link name="base"/><link name="l1"><inertial><origin xyz="0 0 0.1"/>'
            '<mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
            'izz="0.01"/></inertial></link><joint name="j1" type="revolute"><parent '
            'link="base"/><child link="l1"/><axis xyz="1 0 0"/><limit lower="-2" upper="2" '
            'effort="50" velocity="0.01"/></joint>')
    assert main(["simulate", str(urdf(tmp_path, body)), "--duration", "0.5", "--no-plot",
                 "--out", str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    hits = [ln for ln in err if "past its URDF velocity limit 0.01" in ln]
    assert len(hits) == 1 and hits[0].startswith("fixedtime-robot: warning: joint j1 moved")


def test_help_documents_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = " ".join(capsys.readouterr().out.split())
    for code in ("0 success", "1 the run diverged or left its error bound", "2 bad input",
                 "130 interrupted"):
        assert code in out


# ----------------------------------------------------------------------------- Ctrl-C
def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return 0.0


def default_sigint() -> None:
    """In the child, before exec: SIGINT back to its default. A shell that starts the suite in
    the background (``cmd &`` without job control) makes its children ignore SIGINT, and
    Python then installs no KeyboardInterrupt handler: a Ctrl-C test would test nothing."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def read_until(proc: subprocess.Popen, pattern: str, timeout: float) -> str:
    """Read the child's stderr until ``pattern`` matches (progress bars write no newline)."""
    import selectors

    text, deadline = "", time.monotonic() + timeout
    sel = selectors.DefaultSelector()
    sel.register(proc.stderr, selectors.EVENT_READ)
    while time.monotonic() < deadline and not re.search(pattern, text):
        if sel.select(0.2):
            chunk = os.read(proc.stderr.fileno(), 4096)
            if not chunk:
                break
            text += chunk.decode(errors="replace")
    sel.close()
    return text


def interrupt_in_the_loop(proc: subprocess.Popen) -> str:
    """SIGINT once a 1500 s run is in its loop; the child's stderr.

    The reference and the records (300 MB) are computed and allocated before the loop: once
    the memory stops growing, the 1 500 000-step loop runs."""
    history, deadline = [0.0], time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None and not (
            history[-1] > 200 and len(history) > 4 and len(set(history[-4:])) == 1):
        time.sleep(0.2)
        history.append(rss_mb(proc.pid))
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=60)[1]


def test_ctrl_c_during_simulate_saves_the_partial_result_and_exits_130(tmp_path):
    out = tmp_path / "r"
    proc = subprocess.Popen([*CLI, "simulate", "su2020_2dof", "--duration", "1500",
                             "--no-plot", "--out", str(out)], preexec_fn=default_sigint,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err = interrupt_in_the_loop(proc)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "saved the partial result" in err and "Traceback" not in err
    res = SimulationResult.load(out)
    assert res.status == "interrupted"
    assert 0 < res.t[-1] < 1500 and np.all(np.isfinite(res.q))
    assert res.message.startswith("interrupted at t = ")


def test_ctrl_c_during_compare_keeps_the_runs_computed_so_far_and_exits_130(tmp_path):
    out = tmp_path / "c"
    proc = subprocess.Popen([*CLI, "compare", "su2020_2dof", "--laws",
                             "computed-torque,fixed-tsmc", "--duration", "1500", "--out",
                             str(out)], preexec_fn=default_sigint, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    err = interrupt_in_the_loop(proc)  # in the first law's loop
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "saved the runs computed so far" in err
    res = SimulationResult.load(out / "computed-torque")
    assert res.status == "interrupted" and 0 < res.t[-1] < 1500
    assert np.all(np.isfinite(res.q))
    assert not (out / "fixed-tsmc").exists()  # the law after the interrupt did not run
    assert "computed-torque" in (out / "metrics.md").read_text()


def test_compare_stops_each_run_that_leaves_max_error_and_exits_1(tmp_path, capsys):
    rc = main(["compare", "su2020_2dof", "--laws", "fixed-tsmc,tsmc", "--max-error",
               "1e-6", "--duration", "0.5", "--out", str(tmp_path / "c")])
    assert rc == 1
    for law in ("fixed-tsmc", "tsmc"):
        res = SimulationResult.load(tmp_path / "c" / law)
        assert res.status == "error-bound" and res.t[-1] < 0.1


def test_ctrl_c_during_a_two_worker_campaign_returns_fast_and_saves_what_finished(tmp_path):
    out = tmp_path / "c"
    proc = subprocess.Popen([*CLI, "campaign", "su2020_2dof", "--laws", "fixed-tsmc",
                             "--error-scales", "0.1,1,10", "--initial-conditions", "60",
                             "--chunk", "2",
                             "--saturation", "off", "--duration", "4", "--workers", "2",
                             "--out", str(out)],
                            preexec_fn=default_sigint, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    seen = read_until(proc, r"\b([2-9]|[1-8]\d)/90\b", 120)  # the bar: a few tasks done
    assert re.search(r"\b([2-9]|[1-8]\d)/90\b", seen), seen
    tree = descendants(proc.pid)
    assert len(tree) >= 3  # the parent and its two workers
    proc.send_signal(signal.SIGINT)
    sent = time.monotonic()
    _, err = proc.communicate(timeout=30)
    took = time.monotonic() - sent
    err = err.decode(errors="replace")
    assert proc.returncode == 130, err
    assert took < 10.0, took  # it was 15-30 s, waiting for the running chunks
    assert "Traceback" not in err and "interrupted: saved the" in err
    md = (out / "campaign.md").read_text()
    assert "**Interrupted**" in md
    doc = json.loads((out / "campaign.json").read_text())
    assert 0 < doc["tasks_done"] < doc["tasks_total"] == 90
    time.sleep(0.5)
    assert not [p for p in tree if Path(f"/proc/{p}").exists()]


# ----------------------------------------------------------------------------- reports
def test_a_joint_without_a_torque_limit_is_reported_as_no_limit_not_0_percent():
    from fixedtime_robot.cli.simulate import summary as _summary

    res = build_run("su2020_2dof", "paper-B", duration=0.2).simulate(tau_max=np.inf)
    line = next(ln for ln in _summary(res).splitlines() if ln.startswith("peak |tau|"))
    assert line.endswith("([no limit, no limit] of the limits)"), line


def test_the_campaign_table_says_horizon_below_t_when_nothing_could_be_measured():
    from fixedtime_robot.analysis.campaign import CampaignResult, Cell

    unsettled = Cell("fixed-tsmc", False, 1.0, np.full(3, np.nan), np.zeros(3, bool))
    diverged = Cell("fixed-tsmc", False, 10.0, np.full(3, np.nan), np.array([True, 0, 0]))
    settled = Cell("fixed-tsmc", False, 0.1, np.array([0.5, 0.7, 0.6]), np.zeros(3, bool))
    T = {"fixed-tsmc": 5.0}
    short = CampaignResult("r", "s", 0.01, 2.0, 5.0, [unsettled, diverged, settled],
                           T_by_controller=T)
    assert [r["max <= T"] for r in short.rows()] == ["horizon < T", "NO", "yes"]
    long = CampaignResult("r", "s", 0.01, 9.0, 5.0, [unsettled], T_by_controller=T)
    assert long.rows()[0]["max <= T"] == "NO"


def test_play_with_missing_package_meshes_warns_once_and_draws_shapes(tmp_path, capsys):
    body = ('<link name="base"/><link name="l1"><inertial><origin xyz="0 0 0.1"/>'
            '<mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" '
            'izz="0.01"/></inertial><collision><geometry><mesh '
            'filename="package://nowhere/meshes/l1.stl"/></geometry></collision></link>'
            '<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>'
            '<axis xyz="1 0 0"/><limit lower="-2" upper="2" effort="50" velocity="5"/></joint>')
    fixed = dict(m1=0.1, m2=10.0, b0=1.0, b1=1.0, b2=1.0)
    build_run(urdf(tmp_path, body), "generic", "computed-torque", bounds=fixed,
              duration=0.1).simulate().save(tmp_path / "r")
    assert main(["play", str(tmp_path / "r"), "--html", str(tmp_path / "p.html"),
                 "--meshes", "collision"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot load the collision meshes" in err[0] and \
        "drawing simple shapes instead" in err[0]
    assert (tmp_path / "p.html").stat().st_size > 0.5e6
