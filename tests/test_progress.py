"""Every command that may run for seconds shows progress on a terminal, and has --no-progress;
the Python API prints nothing of its own."""

from __future__ import annotations

import io
import re
import sys

import pytest

from fixedtime_robot import build_run
from fixedtime_robot.cli import main
from fixedtime_robot.cli.main import COMMANDS, build_parser
from fixedtime_robot.files import progress

BAR = re.compile(r"\d+%\|")  # tqdm's "45%|████      | 2048/4096"


class Terminal(io.StringIO):
    """A stderr that says it is a terminal (tqdm shows bars only on one)."""

    def isatty(self) -> bool:
        return True


def subcommands() -> dict:
    import argparse

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def test_every_command_has_no_progress():
    names = [c.__name__.rsplit(".", 1)[-1] for c in COMMANDS]
    assert len(names) == 11  # run's --no-progress: no live status line
    for name, parser in subcommands().items():
        assert any("--no-progress" in a.option_strings for a in parser._actions), name


@pytest.fixture
def terminal(monkeypatch):
    """Installs stderr as a terminal (in the test's own phase: pytest's capture resets sys.stderr
    between phases), with bars from the first update (no delay)."""
    monkeypatch.setattr(progress, "DELAY", 0.0)

    def install() -> Terminal:
        err = Terminal()
        monkeypatch.setattr(sys, "stderr", err)
        return err

    return install


@pytest.fixture
def paper_result(tmp_path_factory):
    d = tmp_path_factory.mktemp("paper")
    build_run("su2020_2dof", "paper-A", duration=1.0).simulate().save(d)
    return d


#: every command that ran for more than 2 s in the suite, with small arguments
LONG = {
    "robots": ["robots", "--all"],
    "info": ["info", "panda", "--bound-samples", "64"],
    "bounds": ["bounds", "panda", "--bound-samples", "64", "--json", "{tmp}/b.json"],
    "design": ["design", "su2020_2dof", "--T", "3", "--bound-samples", "64", "--out",
               "{tmp}/c.json"],
    "simulate": ["simulate", "su2020_2dof", "--duration", "2", "--no-plot", "--out",
                 "{tmp}/r"],
    "compare": ["compare", "su2020_2dof", "--laws", "fixed-tsmc,tsmc", "--duration", "1",
                "--out", "{tmp}/c"],
    "campaign": ["campaign", "su2020_2dof", "--laws", "fixed-tsmc", "--error-scales", "0.1",
                 "--initial-conditions", "2", "--saturation", "off", "--duration", "1",
                 "--workers", "1", "--out", "{tmp}/camp"],
    "play": ["play", "{paper}", "--html", "{tmp}/p.html", "--meshes", "shapes"],
}


@pytest.mark.parametrize("command", list(LONG))
def test_a_long_command_shows_progress_on_a_terminal_and_none_with_no_progress(
        command, terminal, tmp_path, paper_result):
    argv = [a.format(tmp=tmp_path, paper=paper_result) for a in LONG[command]]
    terminal = terminal()
    assert main(argv) == 0
    shown = terminal.getvalue()
    assert BAR.search(shown), shown[-400:]
    terminal.seek(0)
    terminal.truncate()
    quiet = [a.replace(str(tmp_path), str(tmp_path / "q")) for a in argv]
    assert main([*quiet, "--no-progress"]) == 0
    assert not BAR.search(terminal.getvalue()), terminal.getvalue()[-400:]


def test_no_bars_off_a_terminal_and_none_from_the_python_api(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(progress, "DELAY", 0.0)
    assert main(["simulate", "su2020_2dof", "--duration", "1", "--no-plot", "--out",
                 str(tmp_path / "r")]) == 0
    assert not BAR.search(capsys.readouterr().err)  # a pipe, a log: no bars
    err = Terminal()
    monkeypatch.setattr(sys, "stderr", err)
    build_run("su2020_2dof", "paper-A", duration=1.0).simulate()
    assert err.getvalue() == ""  # the API: nothing printed of its own


def test_a_task_counts_to_its_total_and_clears_its_line(terminal):
    terminal = terminal()
    with progress.reporting(bars=True):
        with progress.task("counting", total=10, unit="step") as bar:
            for _ in range(10):
                bar.update()
    shown = terminal.getvalue()
    assert shown.startswith("\rcounting:") and "/10 " in shown and "step" in shown
    last = shown.rstrip("\r").rsplit("\r", 1)[-1]
    assert shown.endswith("\r") and not last.strip()  # leave=False: the line is cleared
