"""docs/tutorial_own_arm.md runs end to end: its code blocks are extracted and executed."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest

from fixedtime_robot.cli import main

TUTORIAL = Path(__file__).resolve().parents[1] / "docs" / "tutorial_own_arm.md"


def blocks(text: str) -> list[tuple[str, str]]:
    """(language, code) of every fenced block, in order."""
    return re.findall(r"^```(\w+)\n(.*?)^```", text, flags=re.S | re.M)


@pytest.mark.slow  # ~25 s: every step of the tutorial, poses and playback included
def test_the_tutorial_runs_from_its_own_markdown(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    found = blocks(TUTORIAL.read_text())
    langs = [lang for lang, _ in found]
    assert langs.count("python") == 3 and langs.count("bash") >= 10
    namespace: dict = {}
    commands = []
    for lang, code in found:
        if lang == "python":
            exec(compile(code, str(TUTORIAL), "exec"), namespace)
            continue
        for line in code.strip().splitlines():
            argv = shlex.split(line)
            assert argv[0] == "fixedtime-robot", line
            commands.append(argv[1])
            assert main(argv[1:]) == 0, line
    assert commands[:4] == ["info", "bounds", "design", "bounds"]
    assert {"simulate", "compare", "campaign", "play"} <= set(commands)
    # the same T from the file everywhere
    T = json.loads(Path("controller.json").read_text())["theorem1"]["T"]
    assert T <= 3.0
    assert json.loads(Path("bounds_cf.json").read_text())["theorem1"]["T"] == pytest.approx(
        T, abs=1e-12)
    assert json.loads(Path("run/result.json").read_text())["theorem1"]["T"] == pytest.approx(
        T, abs=1e-12)
    assert Path("run.html").stat().st_size > 10_000
    # the poses: tracked by the tool frame to well under a millimetre after the transient
    task = json.loads(Path("taskrun/result.json").read_text())
    assert task["reference"]["task"]["frame"] == "tool"
    assert task["metrics"]["tool_position_max"] < 1e-3
    assert Path("taskrun.html").stat().st_size > 10_000
    # the hand-written loop tracked the arm
    assert namespace["final_error"] < 1e-2
    assert json.loads(Path("controller.json").read_text())["armature"] == pytest.approx(
        [0.1, 0.1, 0.1])


def test_the_tutorials_own_loop_runs_verbatim_on_kinova_with_pinocchios_q(tmp_path,
                                                                          monkeypatch):
    """The loop of section 6, as written, on an arm with continuous joints (nq = 9, nv = 6)."""
    monkeypatch.chdir(tmp_path)
    assert main(["design", "kinova", "--T", "5", "--bound-samples", "256", "--no-progress",
                 "--out", "controller.json"]) == 0
    lang, loop = next(b for b in blocks(TUTORIAL.read_text())
                      if "pin.aba(model, data, q, v, tau)" in b[1])  # section 6's loop
    assert lang == "python"
    namespace: dict = {}
    exec(compile(loop, str(TUTORIAL), "exec"), namespace)
    model, ctrl = namespace["model"], namespace["ctrl"]
    assert (model.nq, model.nv) == (9, 6) and namespace["q"].shape == (9,)
    assert ctrl.diagnostics()["forms"]["q"].startswith("Pinocchio's configuration (nq = 9")
    assert namespace["final_error"] < 1e-2
