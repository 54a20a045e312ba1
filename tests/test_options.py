"""One meaning per option name: every command that builds a run takes the same option group,
with the same help, and renamed options are refused in one line that names the new one."""

from __future__ import annotations

import argparse
import re

import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.cli.common import HELP
from fixedtime_robot.cli.main import build_parser

#: the commands that build a run, and the options each must share
RUN_COMMANDS = ("info", "bounds", "design", "simulate", "compare", "campaign")
MODEL_GROUP = ("--armature", "--lock", "--package-dir", "--mass-scale", "--mass-uncertainty",
               "--uncertainty-set", "--seed", "--scenario", "--dt", "--bound-samples",
               "--controller-file")


def _subparsers() -> dict[str, argparse.ArgumentParser]:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(sub.choices)


def _options(p: argparse.ArgumentParser) -> dict[str, str]:
    return {s: " ".join((a.help or "").split()) for a in p._actions for s in a.option_strings
            if a.help != argparse.SUPPRESS}


def _shared_prefix(flag: str) -> str:
    """The part of the shared help every command says alike (law lists and defaults vary)."""
    return " ".join(HELP[flag].split("{laws}")[0].split())


@pytest.mark.parametrize("command", [*RUN_COMMANDS, "robots", "play", "reproduce"])
def test_every_command_answers_help_with_exit_0_and_lists_its_options(command, capsys):
    with pytest.raises(SystemExit) as stop:
        main([command, "--help"])
    out = capsys.readouterr().out
    assert stop.value.code == 0 and out.startswith("usage: fixedtime-robot " + command)
    for flag in _options(_subparsers()[command]):
        assert flag in out


@pytest.mark.parametrize("command", RUN_COMMANDS)
def test_every_command_that_builds_a_run_takes_the_whole_model_group(command):
    opts = _options(_subparsers()[command])
    missing = [f for f in MODEL_GROUP if f not in opts]
    assert not missing, f"{command} lacks {missing}"


def test_each_shared_option_has_the_same_help_in_every_command_that_has_it():
    seen: dict[str, set[str]] = {}
    for name, p in _subparsers().items():
        for flag, text in _options(p).items():
            if flag in HELP:
                assert text.startswith(_shared_prefix(flag)), (name, flag, text)
                seen.setdefault(flag, set()).add(name)
    assert {f for f, cmds in seen.items() if len(cmds) > 1} >= set(MODEL_GROUP)


def test_the_law_options_read_their_names_from_the_registry():
    from fixedtime_robot.controllers import CONTROLLERS

    text = _options(_subparsers()["simulate"])["--law"]
    assert all(name in text for name in CONTROLLERS)


@pytest.mark.parametrize("argv, new", [
    (["info", "panda", "--samples", "64"], "--bound-samples"),
    (["bounds", "panda", "--samples", "64"], "--bound-samples"),
    (["design", "panda", "--T", "5", "--out", "x.json", "--samples", "64"], "--bound-samples"),
    (["campaign", "panda", "--samples", "4"], "--initial-conditions"),
    (["simulate", "panda", "--controller", "tsmc"], "--law"),
    (["compare", "panda", "--controllers", "tsmc,ftsmc"], "--laws"),
    (["campaign", "panda", "--controllers", "tsmc"], "--laws"),
])
def test_a_renamed_option_is_refused_in_one_line_naming_the_new_one(argv, new, capsys):
    with pytest.raises(SystemExit) as stop:
        main(argv)
    err = capsys.readouterr().err.strip()
    assert stop.value.code == 2 and len(err.splitlines()) == 1
    assert re.search(rf"{argv[-2] if argv[-1] != argv[-2] else argv[-1]} was renamed: use "
                     rf".*{new}", err), err


def test_the_preconditioner_help_says_the_passivity_form_uses_no_D():
    text = _options(_subparsers()["bounds"])["--preconditioner"]
    assert "passivity form uses no D" in text
