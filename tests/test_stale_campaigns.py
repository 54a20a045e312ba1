"""The campaign tables of docs/fixed_time.md and docs/passivity_form.md, regenerated at a
reduced size and compared with the committed figures (``tests/docs_tables.py`` has the rules).

Each check reruns the first k of the docs' own seeded draws (a campaign draws scale i of its
list with ``seed + i`` and numpy's normal stream is prefix-stable, so the first k of 2000 draws
are the 2000-draw run's first k): a maximum over them is at most the docs' maximum, a median
lies near the docs' median within its sampling error, a count that is zero stays zero.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from docs_tables import (
    Table,
    Tol,
    assert_current,
    checks_table,
    compare,
    number,
    plain,
    script,
    table,
)

from fixedtime_robot.analysis import campaign as campaign_module

ROOT = Path(__file__).resolve().parents[1]


FT = script("fixed_time_campaign")
KHZ = script("khz_acceptance")

#: sliding-mode instants of the same seeded draws: a few samples of the 1 ms hold
INSTANT = 0.003
#: the campaign tables' columns at a reduced size: the maximum over the first k draws is at most
#: the docs' maximum over all of them (plus a few samples); the median of k draws lies within
#: its sampling error of the docs' (1.25 sd/sqrt(k); the cells checked are narrow, max/median
#: about 1.2, and their medians over 8-10 draws came within 0.4 % of the docs' on the paper's
#: arm (1-2 s) and within 4 ms on the 1 kHz arms (0.09 s, where 3 ms is 3 samples): 4 % + 3 ms
#: holds that, and a median edited by 7-10 % fails); unsettled and diverged counts are zero
#: exactly when the docs' are, the premise column reads the same
CAMPAIGN_COLUMNS = {"median [s]": Tol(rel=0.04, abs=INSTANT),
                    "max [s]": Tol(abs=INSTANT, side="at_most"),
                    "unsettled": Tol(), "diverged": Tol(), "max <= T": "same"}
CAMPAIGN_KEY = ["controller", "saturation", "||e(0)|| [rad]"]


@pytest.fixture
def same_draws(monkeypatch):
    """Run a subset of a campaign's scales on the docs' draws: ``run_campaign`` seeds the i-th
    scale of its list with ``seed + i``, so a subset is re-seeded by the scale's index in the
    docs' list (the arm's bounds and nominal model keep the run's own seed)."""
    original = campaign_module.campaign_initial_conditions

    def use(full_scales, subset):
        def drawn(q_d0, scale, samples, seed, model, **kw):
            seed = seed - list(subset).index(scale) + list(full_scales).index(scale)
            return original(q_d0, scale, samples, seed, model, **kw)
        monkeypatch.setattr(campaign_module, "campaign_initial_conditions", drawn)
    return use


def regenerate_campaign(same_draws, samples: int, scales, robot: str = "su2020_2dof",
                        **kw) -> tuple[Table, list[list[str]]]:
    """The docs' table of ``robot``'s campaign (fixed_time.md) and the rows of the same campaign
    rerun on the first ``samples`` of its draws at ``scales``, in one process."""
    args = FT.settings(robot, samples=samples, workers=1, khz=kw.pop("khz", False))
    committed = table("fixed_time.md", FT.table_id(args))
    same_draws(args.scales, scales)
    res = FT.campaign(args, progress=False, error_scales=tuple(scales), **kw)
    return committed, [[r[h] for h in committed.header] for r in res.rows()]


def check_campaign(committed: Table, rows: list[list[str]]) -> list[str]:
    # only the rows regenerated are compared; the sample count is the reduced one
    return compare(committed, rows, CAMPAIGN_KEY, CAMPAIGN_COLUMNS)


@checks_table("fixed_time/paper-arm")
def test_the_fixed_time_table_of_the_paper_arm_is_current(same_draws):
    # the theorem's rows: the Fixed TSMC without saturation at 1 and 100 rad (its level-off),
    # 10 of the 2000 draws each (the other cells run 4-40 s horizons each: minutes)
    committed, rows = regenerate_campaign(same_draws, 10, (1.0, 100.0),
                                          controllers=("fixed-tsmc",), saturation=(False,))
    assert len(rows) == 2
    assert_current(check_campaign(committed, rows))


@checks_table("fixed_time/panda-passivity")
def test_the_passivity_forms_campaign_on_panda_is_current(same_draws):
    # the smallest decade (below delta: the law keeps ||e|| <= delta from the start), on 2 of
    # its 2000 draws at the docs' 0.1 ms hold (each further decade costs 5 s of CPU: 3300 and
    # more steps of Panda at 0.1 ms)
    committed, rows = regenerate_campaign(same_draws, 2, (0.003,), robot="panda")
    assert len(rows) == 1
    assert_current(check_campaign(committed, rows))


def check_khz_campaign(same_draws, arm):
    # 0.1 rad without the torque limits (Theorem 1's setting; with them on, the cell's spread,
    # 0.09-0.21 s, leaves a median of 8 draws 15 % from the docs'), 8 of the 2500 draws (a
    # cell's cost is mostly the run's set-up: the bounds and the feasibility check)
    committed, rows = regenerate_campaign(same_draws, 8, (0.1,), robot=arm, khz=True,
                                          saturation=(False,))
    assert len(rows) == 1
    assert_current(check_campaign(committed, rows))


@checks_table("fixed_time/panda-khz")
def test_the_default_laws_1_khz_campaign_on_panda_is_current(same_draws):
    check_khz_campaign(same_draws, "panda")


@checks_table("fixed_time/xarm7-khz")
def test_the_default_laws_1_khz_campaign_on_xarm7_is_current(same_draws):
    check_khz_campaign(same_draws, "xarm7")


def _split_khz(rows: list[list[str]]) -> list[list[str]]:
    """The acceptance table's rows with each campaign cell ("failed/N, worst") and each pair
    ("a / b") split into columns of one figure each."""
    out = []
    for r in rows:
        off, on = ([c.strip() for c in cell.split(" / ")] for cell in (r[2], r[3]))
        rms, chat = r[4].split(" / "), r[6].split(" / ")
        new = [r[0], r[1]]
        for pair in (off, on):
            for c in pair:
                failed, worst = c.split(", ")
                new += [failed.split("/")[0], worst]
        out.append(new + [rms[0], rms[1], r[5], chat[0], chat[1]])
    return out


KHZ_HEADER = ["arm", "T_cert", "off auto failed", "off auto worst", "off none failed",
              "off none worst", "on auto failed", "on auto worst", "on none failed",
              "on none worst", "RMS on", "RMS off", "saturated", "chattering on",
              "chattering off"]
#: T_cert is computed, not sampled: its two printed digits. The tracking run is the same
#: deterministic run: RMS to its three printed digits, chattering (printed as integers) to 2 %
#: or half a unit, the saturated count exactly. The campaign cells run the first 2 of the 200
#: draws at the largest scale (5 rad, where the worst settling is): failures zero exactly when
#: the docs' are, the worst at most the docs'.
KHZ_COLUMNS = {"T_cert": Tol(abs=0.005), "RMS on": Tol(rel=0.01), "RMS off": Tol(rel=0.01),
               "saturated": Tol(), "chattering on": Tol(rel=0.02, abs=0.5),
               "chattering off": Tol(rel=0.02, abs=0.5),
               **{f"{s} {p} failed": Tol() for s in ("off", "on") for p in ("auto", "none")},
               **{f"{s} {p} worst": Tol(abs=INSTANT, side="at_most")
                  for s in ("off", "on") for p in ("auto", "none")}}


def khz_acceptance_split(committed: Table) -> Table:
    return Table(committed.path, committed.line, committed.id, committed.kind, KHZ_HEADER,
                 _split_khz(committed.rows), committed.preamble)


@checks_table("passivity_form/khz-acceptance")
def test_the_default_laws_acceptance_table_at_1_khz_is_current(same_draws):
    # so100, the arm whose cells settle soonest (the campaign's cost is its horizons), with 2
    # initial conditions at 5 rad instead of 200 at each of 5 scales, in this process; its
    # tracking runs in full
    committed = table("passivity_form.md", "passivity_form/khz-acceptance")
    law = "fixed-tsmc-metric"
    same_draws(KHZ.SCALES, (5.0,))
    camp = KHZ.campaign_rows("so100", 2, law, workers=1, scales=(5.0,))
    text = KHZ.table(camp, [KHZ.tracking_row("so100", law)], 2, law, float("nan"))
    rows = [[c for c in row.split(" | ")] for row in text.splitlines() if row.startswith("| so")]
    rows = [[plain(c.strip("| ")) for c in r] for r in rows]
    assert len(rows) == 1
    assert_current(compare(khz_acceptance_split(committed), _split_khz(rows), ["arm"],
                           KHZ_COLUMNS))


#: T_verified of the same design over a subset of its verification set (all 2n corners and
#: axis points of UR5, the first 8 of the 200 draws): at most the docs' (plus a few samples of
#: the 1 ms hold); the campaign's worst settling over the first 2 of its 200 draws likewise; the
#: settled count all of them exactly when the docs' are all
SIBLING_COLUMNS = {"T_verified": Tol(abs=INSTANT, side="at_most"),
                   "worst settling": Tol(abs=INSTANT, side="at_most")}


@checks_table("passivity_form/siblings")
def test_the_siblings_table_is_current(tmp_path):
    from fixedtime_robot.design.target import design

    committed = table("passivity_form.md", "passivity_form/siblings")
    arm, law, samples = "ur5", "tsmc-metric", 2
    d = design(arm, 2.0, law=law, verify_samples=8)
    path = d.controller_file.save(tmp_path / f"{law}.json")
    res = campaign_module.run_campaign(arm, controllers=[law], controller_file=str(path),
                                       samples=samples, error_scales=[1.0],
                                       saturation=(True,), workers=1)
    (cell,) = res.cells
    settled = int((np.isfinite(cell.settling) & ~np.asarray(cell.diverged)).sum())
    old = committed.keyed(["arm", "law"])[(arm, law)]
    all_settled = number(old[committed.column("campaign settled")]) == float(
        old[committed.column("campaign settled")].split("/")[1])
    problems = compare(committed, [[arm, law, f"{d.T_verified:.3f} s", "", f"{cell.max:.3f} s"]],
                       ["arm", "law"], SIBLING_COLUMNS)
    if (settled == samples) != all_settled:
        problems.append(f"{committed.path.name}:{committed.line} ({committed.id}): row "
                        f"{(arm, law)}, 'campaign settled': docs say {old[3]!r}, now "
                        f"{settled} / {samples}")
    assert_current(problems)
