"""Issue 34, items 1, 2, 7 and 9: no output may be an input (symlinks and hard links
included), a dangling symlink or an unmakeable directory is refused up front, every signal that
ends a session runs the safe stop and saves the record, a full disk is one line naming the path
(and a run's record goes to a named fallback), and a re-run into the same ``--out`` replaces
the whole previous result."""

from __future__ import annotations

import errno
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from test_cli_hardening import read_until  # tests/ is on sys.path

from fixedtime_robot.cli import main
from fixedtime_robot.design.target import design
from fixedtime_robot.exceptions import OutputPathError
from fixedtime_robot.files import outputs
from fixedtime_robot.files.manifest import MANIFEST
from fixedtime_robot.hardware import loop
from fixedtime_robot.hardware.session import run_robot
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.sim.results import SimulationResult
from fixedtime_robot.sim.spec import RunSpec

CLI = [sys.executable, "-m", "fixedtime_robot.cli"]
SIGNALS = (signal.SIGHUP, signal.SIGQUIT, signal.SIGTERM, signal.SIGINT)


def digest(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def one_error_line(err: str) -> str:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("fixedtime-robot: error: "), err
    return lines[0]


@pytest.fixture(scope="module")
def panda_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cf") / "panda.json"
    d = design("panda", 5.0, law="fixed-tsmc-passivity", bound_samples=128, verify=False)
    return Path(d.controller_file.save(path))


@pytest.fixture()
def arm(tmp_path) -> Path:
    """A copy of the paper's arm's URDF, as a user's file."""
    return Path(shutil.copy(load_robot("su2020_2dof").urdf_path, tmp_path / "arm.urdf"))


# ------------------------------------------------------------- 1. no output is an input
def test_design_out_onto_its_own_urdf_is_refused_and_the_urdf_is_kept(arm, capsys):
    before = digest(arm)
    assert main(["design", str(arm), "--T", "30", "--out", str(arm)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"--out {arm}: is the input ROBOT {arm}" in line and "choose another" in line
    assert digest(arm) == before


def test_simulate_html_onto_its_urdf_is_refused_before_the_run(arm, tmp_path, capsys):
    before = digest(arm)
    assert main(["simulate", str(arm), "--duration", "0.1", "--out", str(tmp_path / "r"),
                 "--html", str(arm)]) == 2
    assert f"--html {arm}: is the input ROBOT" in one_error_line(capsys.readouterr().err)
    assert digest(arm) == before and not (tmp_path / "r").exists()  # nothing ran


def test_bounds_json_onto_the_controller_file_is_refused(panda_file, tmp_path, capsys):
    cf = Path(shutil.copy(panda_file, tmp_path / "cf.json"))
    before = digest(cf)
    assert main(["bounds", "panda", "--controller-file", str(cf), "--json", str(cf)]) == 2
    assert f"is the input --controller-file {cf}" in one_error_line(capsys.readouterr().err)
    assert digest(cf) == before


@pytest.mark.parametrize("link", ["symlink", "hard link"])
def test_a_link_to_an_input_is_refused_as_the_input_itself(arm, tmp_path, capsys, link):
    other = tmp_path / "other.json"
    (os.symlink if link == "symlink" else os.link)(arm, other)
    before = digest(arm)
    assert main(["design", str(arm), "--T", "30", "--out", str(other)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"is the input ROBOT {arm} (the same file, through a link)" in line
    assert digest(arm) == before


def test_a_result_directory_whose_file_is_an_input_is_refused(panda_file, tmp_path, capsys):
    out = tmp_path / "D"
    out.mkdir()
    cf = Path(shutil.copy(panda_file, out / "result.json"))  # run would write result.json
    before = digest(cf)
    assert main(["run", "panda", "--controller-file", str(cf), "--duration", "0.2",
                 "--out", str(out), "--no-progress"]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"{cf}: is the input --controller-file {cf}" in line
    assert digest(cf) == before and not (out / "timing.npz").exists()


def test_the_writer_itself_refuses_an_input_declared_as_read(arm):
    with outputs.reading([("ROBOT", arm)]), pytest.raises(OutputPathError, match="the input"):
        outputs.atomic_write_text(arm, "not a URDF")
    outputs.atomic_write_text(arm, "<robot/>")  # outside the command, a plain file
    assert arm.read_text() == "<robot/>"


@pytest.mark.parametrize("command", ["simulate", "run", "bounds"])
def test_a_dangling_symlink_as_the_output_is_refused_up_front(panda_file, tmp_path, capsys,
                                                              command):
    dangling = tmp_path / "gone"
    os.symlink(tmp_path / "nowhere" / "x", dangling)
    argv = {"simulate": ["simulate", "panda", "--duration", "0.1", "--out", str(dangling)],
            "run": ["run", "panda", "--controller-file", str(panda_file), "--duration", "0.1",
                    "--out", str(dangling)],
            "bounds": ["bounds", "panda", "--bound-samples", "16", "--json", str(dangling)]}
    started = time.monotonic()
    assert main(argv[command]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"{dangling} is a dangling symlink (to {tmp_path / 'nowhere' / 'x'})" in line
    assert time.monotonic() - started < 5  # before any work: no run, no estimate


def test_a_missing_directory_that_cannot_be_made_is_refused_up_front(tmp_path, capsys):
    long = tmp_path / ("x" * 300) / "r"
    assert main(["simulate", "panda", "--duration", "0.1", "--out", str(long)]) == 2
    assert "longer than 255 bytes" in one_error_line(capsys.readouterr().err)
    (tmp_path / "file").write_text("a file")
    assert main(["simulate", "panda", "--duration", "0.1", "--out",
                 str(tmp_path / "file" / "r")]) == 2
    assert "is a regular file, not a directory" in one_error_line(capsys.readouterr().err)


# ----------------------------------------------------------------------- 7. a full disk
def _full_disk_under(monkeypatch, root: Path) -> None:
    """Every fsync of a file under ``root`` fails as on a full disk."""
    real = os.fsync

    def fsync(fd: int) -> None:
        if os.readlink(f"/proc/self/fd/{fd}").startswith(str(root)):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd)

    monkeypatch.setattr(os, "fsync", fsync)


def test_a_full_disk_is_one_line_naming_the_path_and_leaves_no_temporary_file(
        tmp_path, monkeypatch, capsys):
    out = tmp_path / "r"
    _full_disk_under(monkeypatch, tmp_path)
    assert main(["simulate", "panda", "--duration", "0.1", "--no-plot", "--out",
                 str(out)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert f"cannot write {out / 'result.npz'}: No space left on device" in line
    assert "free some space" in line
    assert [p.name for p in out.iterdir()] == []  # no temporary file, no half result


def test_a_full_disk_under_bounds_json_keeps_the_previous_file(tmp_path, monkeypatch,
                                                               capsys):
    out = tmp_path / "b.json"
    out.write_text("{}\n")
    _full_disk_under(monkeypatch, tmp_path)
    assert main(["bounds", "su2020_2dof", "--bound-samples", "64", "--holdout", "0",
                 "--json", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"error: cannot write {out}: No space left on device" in err
    assert "Traceback" not in err and out.read_text() == "{}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.json"]


def test_a_run_whose_out_is_full_saves_its_record_in_a_named_fallback(panda_file, tmp_path,
                                                                      monkeypatch, capsys):
    out, spare = tmp_path / "full" / "r", tmp_path / "spare"
    spare.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(spare))
    _full_disk_under(monkeypatch, tmp_path / "full")
    assert main(["run", "panda", "--controller-file", str(panda_file), "--duration", "0.3",
                 "--out", str(out), "--no-progress"]) == 2
    cap = capsys.readouterr()
    saved = [p for p in spare.iterdir() if p.name.startswith("r-")]
    assert len(saved) == 1, cap.err
    line = next(x for x in cap.err.splitlines() if "error" in x)
    assert f"cannot write {out}" in line and "No space left on device" in line
    assert f"the record was saved in {saved[0]} instead" in line
    res = SimulationResult.load(saved[0])
    assert res.t.size == 301 and (saved[0] / "timing.npz").is_file()
    assert f"wrote {saved[0]}/result.npz" in cap.out


# ------------------------------------------------------- 9. a re-run replaces the result
def test_a_second_simulate_into_the_same_out_leaves_no_file_of_the_first(tmp_path, capsys):
    out = tmp_path / "r"
    out.mkdir()
    (out / "notes.txt").write_text("the user's own")
    assert main(["simulate", "panda", "--duration", "0.2", "--out", str(out), "--html"]) == 0
    assert {"result.png", "playback.html"} <= {p.name for p in out.iterdir()}
    assert main(["simulate", "su2020_2dof", "--duration", "0.2", "--out", str(out),
                 "--no-plot"]) == 0
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "notes.txt", "result.json",
                                                     "result.npz"]
    assert SimulationResult.load(out).meta["robot"]["name"] == "su2020_2dof"


def test_a_second_compare_into_the_same_out_leaves_no_old_law_folder(tmp_path):
    out = tmp_path / "c"
    assert main(["compare", "su2020_2dof", "--laws", "fixed-tsmc,tsmc", "--duration", "0.2",
                 "--out", str(out)]) == 0
    assert (out / "fixed-tsmc" / "result.npz").is_file()
    assert main(["compare", "su2020_2dof", "--laws", "tsmc", "--duration", "0.2", "--out",
                 str(out)]) == 0
    assert not (out / "fixed-tsmc").exists() and (out / "tsmc" / "result.npz").is_file()
    assert "fixed-tsmc" not in (out / "metrics.md").read_text().replace("fixed-tsmc-", "")


def test_a_second_run_into_the_same_out_replaces_the_first(panda_file, tmp_path, capsys):
    out = tmp_path / "r"
    argv = ["run", "panda", "--controller-file", str(panda_file), "--out", str(out),
            "--no-progress"]
    assert main([*argv, "--duration", "0.3"]) == 0
    first = json.loads((out / "result.json").read_text())["save_id"]
    assert main([*argv, "--duration", "0.2"]) == 0, capsys.readouterr().err
    assert json.loads((out / "result.json").read_text())["save_id"] != first
    assert SimulationResult.load(out).t.size == 201
    assert SimulationResult.load(out / "stop").meta["safety"]["reason"] == "completed"


def test_reproduce_into_a_result_directory_replaces_that_result_and_keeps_the_users_files(
        tmp_path, capsys):
    out = tmp_path / "r"
    out.mkdir()
    (out / "notes.txt").write_text("the user's own")
    assert main(["simulate", "su2020_2dof", "--duration", "0.1", "--out", str(out)]) == 0
    assert main(["reproduce", "--out", str(out), "--no-progress"]) == 0
    names = {p.name for p in out.iterdir()}
    assert not names & {"result.npz", "result.json", "result.png"}  # simulate's result went
    assert {"notes.txt", "report.md", "fig02.png", MANIFEST} <= names
    listed = json.loads((out / MANIFEST).read_text())
    assert listed["written_by"] == "fixedtime-robot reproduce" and "report.md" in listed["files"]


def test_a_page_play_wrote_into_a_result_goes_with_that_result(tmp_path):
    out = tmp_path / "r"
    assert main(["simulate", "su2020_2dof", "--duration", "0.1", "--no-plot", "--out",
                 str(out)]) == 0
    assert main(["play", str(out), "--html", "--meshes", "shapes"]) == 0
    assert (out / "playback.html").is_file()
    assert main(["simulate", "su2020_2dof", "--duration", "0.1", "--no-plot", "--out",
                 str(out)]) == 0
    assert not (out / "playback.html").exists()  # the page of the first result


def test_a_directory_written_before_manifests_loses_only_the_commands_own_names(tmp_path):
    out = tmp_path / "r"
    out.mkdir()
    for name in ("result.png", "playback.html", "mine.png"):
        (out / name).write_text("old")
    assert main(["simulate", "su2020_2dof", "--duration", "0.1", "--no-plot", "--out",
                 str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "mine.png", "result.json",
                                                     "result.npz"]


def test_a_manifest_never_removes_a_file_through_a_symlinked_folder(tmp_path):
    out, elsewhere = tmp_path / "r", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (elsewhere / "thesis.tex").write_text("mine")
    (out / "law").symlink_to(elsewhere, target_is_directory=True)
    (out / MANIFEST).write_text(json.dumps({"files": ["law/thesis.tex", "../x", "/etc/hosts"]}))
    assert main(["simulate", "su2020_2dof", "--duration", "0.1", "--no-plot", "--out",
                 str(out)]) == 0
    assert (elsewhere / "thesis.tex").read_text() == "mine"


# ------------------------------------------------------ 2. the safe stop reaches rest
def _stop_after(robot: str, path: Path, duration: float, **kw) -> tuple[dict, np.ndarray]:
    if not path.exists():
        design(robot, 5.0, bound_samples=128, verify=False).controller_file.save(path)
    rr = run_robot(RunSpec(robot, controller_file=str(path), duration=duration), "sim",
                   pace=False, **kw)
    return rr.result.meta["safety"], rr.stop.v


@pytest.mark.parametrize("duration", [2.0, 10.0])
def test_the_safe_stop_reaches_rest_on_ur3_robot_where_it_held_anyway(tmp_path_factory,
                                                                      duration):
    path = tmp_path_factory.getbasetemp() / "ur3_robot.json"
    st, v = _stop_after("ur3_robot", path, duration)
    # damping alone drifted at T dg / M ~ 0.7 rad/s under the nominal model's gravity error
    # and never came under the hold velocity: "not at rest after 3 s: held anyway"
    assert st["note"] == "at rest", st["note"]
    assert st["v_start"] > 0.6 and np.abs(v[-1]).max() < 0.01 and st["duration"] < 2.0


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["su2020_2dof", "panda", "ur5", "ur10", "z1", "xarm7",
                                   "so100", "double_pendulum", "double_pendulum_continuous"])
def test_the_safe_stop_reaches_rest_on_every_bundled_arm(tmp_path, robot):
    for duration in (1.0, 3.0):
        st, v = _stop_after(robot, tmp_path / "cf.json", duration,
                            relative=robot == "su2020_2dof")
        assert st["note"] == "at rest", (duration, st["note"])
        assert np.abs(v[-1]).max() < 0.01 and st["duration"] < 2.0


def test_a_stop_that_cannot_reach_rest_says_why_not_held_anyway():
    slow = loop.SafetyLimits(stop_timeout=0.2)
    v = np.array([0.0, 0.3, 0.0])
    assert loop._not_at_rest(slow, v, 0.5, 0.0, True) == (
        "not at rest after 0.2 s: joint 2 still at 0.3 rad/s, because the stop torque was at "
        "the robot's torque limits 50% of the time: the arm needs more torque to stop than "
        "the robot gives; the backend holds it now")
    assert "torque-rate limit held the stop torque back 30%" in loop._not_at_rest(
        slow, v, 0.0, 0.3, True)
    assert "held anyway" not in loop._not_at_rest(slow, v, 0.0, 0.0, True)


# ------------------------------------------------- 2. every signal runs the safe stop
def default_signals() -> None:
    """In the child: the four signals back to their defaults (a suite started under nohup or
    in the background would hand them on ignored, and an ignored signal stays ignored)."""
    for sig in SIGNALS:
        signal.signal(sig, signal.SIG_DFL)


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_each_signal_during_run_is_a_safe_stop_at_rest_with_the_record_saved(
        panda_file, tmp_path, sig):
    out = tmp_path / "r"
    proc = subprocess.Popen([*CLI, "run", "panda", "--controller-file", str(panda_file),
                             "--duration", "60", "--out", str(out), "--deadline", "0.5"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=default_signals)
    try:
        seen = read_until(proc, r"t +\d+\.\d+ s", 120)  # the live status: the loop runs
        assert re.search(r"t +\d+\.\d+ s", seen), seen
        proc.send_signal(sig)
        stdout, stderr = (x.decode() for x in proc.communicate(timeout=60))
    finally:
        proc.kill()
    name = "Ctrl-C" if sig == signal.SIGINT else signal.Signals(sig).name
    assert proc.returncode == 130, stdout + stderr
    assert "Traceback" not in stderr and f"saved in {out}" in stderr
    doc = json.loads((out / "result.json").read_text())
    assert (doc["status"], doc["safety"]["reason"]) == ("interrupted", "interrupted")
    assert doc["safety"]["detail"] == f"interrupted ({name})"
    assert 0 < doc["samples"] < 60001
    stop = SimulationResult.load(out / "stop")
    assert np.abs(stop.v[-1]).max() < 0.01
    assert "safe stop: at rest" in stdout


@pytest.mark.parametrize("when", ["start", "first read"])
def test_a_signal_while_torque_control_starts_still_stops_safely_and_saves_one_sample(
        panda_file, tmp_path, monkeypatch, capsys, when):
    from fixedtime_robot.hardware import plants

    start, read, reads = plants.SimBackend.start, plants.SimBackend.read_state, []

    def started(self):
        start(self)
        if when == "start":  # inside backend.start(): before the loop's first read
            os.kill(os.getpid(), signal.SIGTERM)

    def read_state(self):
        reads.append(1)
        st = read(self)
        if when == "first read" and len(reads) == 2:  # the loop's first read (1: connect's)
            os.kill(os.getpid(), signal.SIGTERM)
        return st

    monkeypatch.setattr(plants.SimBackend, "start", started)
    monkeypatch.setattr(plants.SimBackend, "read_state", read_state)
    out = tmp_path / "r"
    assert main(["run", "panda", "--controller-file", str(panda_file), "--duration", "60",
                 "--out", str(out), "--no-progress"]) == 130
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err and "interrupted (SIGTERM)" in cap.err
    r = SimulationResult.load(out)  # one sample: the state the signal found, nothing commanded
    assert r.t.size == 1 and r.status == "interrupted" and np.all(np.isfinite(r.q))
    assert np.abs(SimulationResult.load(out / "stop").v[-1]).max() < 0.01
    assert "safe stop: at rest" in cap.out


def test_a_signal_while_run_reports_does_not_cut_the_report_short(panda_file, tmp_path,
                                                                    monkeypatch, capsys):
    from fixedtime_robot.cli import simulate as simulate_cli

    real = simulate_cli.summary

    def summary(res):
        os.kill(os.getpid(), signal.SIGTERM)  # the robot holds, the record is written
        return real(res)

    monkeypatch.setattr(simulate_cli, "summary", summary)  # run imports it from there
    out = tmp_path / "r"
    code = main(["run", "panda", "--controller-file", str(panda_file), "--duration", "0.2",
                 "--out", str(out), "--no-progress"])
    cap = capsys.readouterr()
    assert code in (0, 1) and "interrupted" not in cap.err, cap.err  # the run had ended
    assert f"wrote {out}/result.npz" in cap.out
    assert cap.out.rstrip().splitlines()[-1].startswith(("settled", "not settled")), cap.out
    assert SimulationResult.load(out).t.size == 201


def test_sighup_to_a_campaigns_group_keeps_the_finished_tasks_as_sigterm_does(tmp_path):
    out = tmp_path / "c"
    proc = subprocess.Popen([*CLI, "campaign", "su2020_2dof", "--laws", "fixed-tsmc",
                             "--error-scales", "0.1,1,10", "--initial-conditions", "60",
                             "--chunk", "2", "--saturation", "off", "--duration", "4",
                             "--workers", "2", "--out", str(out)],
                            preexec_fn=default_signals, start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        seen = read_until(proc, r"\b([2-9]|[1-8]\d)/90\b", 120)  # the bar: a few tasks done
        assert re.search(r"\b([2-9]|[1-8]\d)/90\b", seen), seen
        os.killpg(proc.pid, signal.SIGHUP)  # a closed terminal: the parent and its workers
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    err = err.decode(errors="replace")
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted: saved the" in err
    doc = json.loads((out / "campaign.json").read_text())
    assert 0 < doc["tasks_done"] < doc["tasks_total"] == 90
    assert "**Interrupted**" in (out / "campaign.md").read_text()
