"""docs/gallery.md at a reduced size: ``scripts/gallery.py``'s rows of two of its arms (the
paper's arm and UR5 without rotor inertia, about 5 s of the full run's 200-470 s) regenerated
and compared with the committed table, and the "who wins" rows derived from them."""

from __future__ import annotations

from pathlib import Path

from docs_tables import Tol, assert_current, cells, checks_table, compare, script, table

ROOT = Path(__file__).resolve().parents[1]
DOC = "gallery.md"
#: the arms regenerated: (name, the armature argument) as the script's loop passes them
ARMS = (("su2020_2dof", None), ("ur5", None))
#: every arm's run is deterministic (the seeded bound samples, one fixed initial condition), so
#: a rerun gives the printed digits: the sampled c to one unit of its 4th decimal, a settling
#: instant to 2 samples (dt = 1 ms), 3-digit figures to one unit of their 3rd digit (1 %), the
#: 2-digit RMS after 2 s to 5 %, the peak to 1 percentage point, the saturated samples to 2
#: samples, the words (phi's range, the status) as they are.
COLUMNS: dict[str, Tol | str] = {
    "DOF": "same", "c scalar": Tol(abs=1e-4), "c diagonal": Tol(abs=1e-4),
    "c of the law": Tol(abs=1e-4), "Theorem 1 T [s]": Tol(rel=0.01), "phi": "same",
    "omega [rad/s]": Tol(rel=0.01), "t(1e-2) [s]": Tol(abs=0.002),
    "RMS after 2 s": Tol(rel=0.05), "chattering [N m/s]": Tol(rel=0.01),
    "RMS torque [N m]": Tol(rel=0.01), "peak / limit": Tol(abs=1.0),
    "saturated after 1 s": Tol(abs=2.0), "status": "same"}
#: the derived table picks laws by the rows' printed figures: the same words and figures
WINS = ("least error (RMS after 2 s)", "runner-up", "least RMS torque", "least chattering")


@checks_table("gallery/runs", "gallery/who-wins")
def test_the_gallery_rows_of_the_paper_arm_and_ur5_and_their_winners_are_current():
    gallery = script("gallery")
    rows = [r for name, armature in ARMS for r in gallery.rows_for(name, armature)]
    runs = table(DOC, "gallery/runs")
    problems = compare(runs, [[r[c] for c in runs.header] for r in rows],
                       ["arm", "rotor inertia", "law"], COLUMNS)
    # every law of each regenerated arm is in the committed table
    mine = {(r["arm"], r["rotor inertia"]) for r in rows}
    committed = [k for k in runs.keyed(["arm", "rotor inertia", "law"]) if k[:2] in mine]
    if len(committed) != len(rows):
        problems.append(f"{DOC} ({runs.id}): {len(committed)} rows for {sorted(mine)}, "
                        f"now {len(rows)}")
    wins = table(DOC, "gallery/who-wins")
    derived = [cells(line) for line in gallery.winners(rows).splitlines()[2:]]
    problems += compare(wins, derived, ["arm", "rotor inertia"], {c: "same" for c in WINS})
    assert_current(problems)
