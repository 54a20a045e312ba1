"""Every refusal's advice works when followed (issue 32, item 4): on every robot of `robots
--all`, a refusal that names a way on (``--balance-inertia``, ``--lock J``, ``did you mean
NAME?``) is followed mechanically, and the next load passes or ends in another refusal."""

from __future__ import annotations

import re
import warnings

import pytest

from fixedtime_robot.exceptions import FixedTimeRobotError
from fixedtime_robot.model.catalogue import example_robot_names
from fixedtime_robot.model.robots import load_robot

#: what a refusal may advise, and how it is followed: (pattern, the next load's arguments)
ADVICE = (
    (re.compile(r"--balance-inertia"), lambda m, kw: {**kw, "balance_inertia": True}),
    (re.compile(r"did you mean (\S+?)\?"), lambda m, kw: {**kw, "robot": m.group(1)}),
    (re.compile(r"--lock (\S+)"), lambda m, kw: {
        **kw, "lock_joints": [*kw.get("lock_joints", ()), m.group(1).rstrip(",;:)")]}),
)


def refusal(**kw) -> str | None:
    """The one-line refusal of ``load_robot(**kw)``, or None when it loads."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the notes on loading are not refusals
        try:
            load_robot(kw.pop("robot"), **kw)
        except FixedTimeRobotError as exc:
            return " ".join(str(exc).split())
    return None


def follow(said: str, kw: dict) -> dict | None:
    """The next load's arguments by the first advice ``said`` gives that is not taken yet
    (None: it gives none; a flag it names that is already given explains, it does not advise)."""
    for pattern, apply in ADVICE:
        m = pattern.search(said)
        if m and apply(m, kw) != kw:
            return apply(m, kw)
    return None


def test_every_refusals_advice_followed_passes_or_ends_in_a_new_refusal():
    followed, passed, dead_ends = [], [], []
    for name in example_robot_names():
        kw = {"robot": name}
        said = refusal(**dict(kw))
        seen = set()
        while said is not None:
            assert said not in seen, f"{name}: the same refusal after following it: {said}"
            seen.add(said)
            nxt = follow(said, kw)
            if nxt is None:  # nothing to follow: it must not name a flag it does not explain
                assert not re.search(r"(?<![\w-])--(?!balance-inertia|lock)[a-z-]+", said), said
                dead_ends.append(name)
                break
            followed.append(name)
            kw = nxt
            said = refusal(**dict(kw))
        else:
            if name in followed:
                passed.append(name)
    # measured: of 68, 17 refused with advice (15 --balance-inertia, ur3 -> ur3_robot, icub ->
    # icub_reduced); 15 pass once it is followed, 2 end in a new refusal with no flag to follow
    # (a mimic of a joint that is not there; a moment beyond what the repair takes)
    assert len(set(followed)) >= 17 and len(passed) >= 15, (followed, passed, dead_ends)
    assert {"ur3", "icub", "allegro_left_hand", "anymal", "tiago"} <= set(passed)


@pytest.mark.parametrize("name, advice", [("ur3", "ur3_robot"),
                                          ("allegro_right_hand", "--balance-inertia")])
def test_the_refusals_users_meet_first_name_their_way_on(name, advice):
    said = refusal(robot=name)
    assert said is not None and advice in said
    assert refusal(**follow(said, {"robot": name})) is None
