"""Stale-figure checks of the paper's runs and of the tables made from the same kind of runs:
docs/paper_reproduction.md (the claims and runs A-E, X), docs/boundary_layer.md (φ on the
paper's arm), docs/verdicts.md (the bound check's tolerance), docs/diagonal_preconditioner.md
(c per arm) and docs/hardware.md's delay table (``tests/docs_tables.py`` has the rules).

The paper's runs are single seeded trajectories at dt = 1 ms, 15 of them in 3 s of CPU: they are
regenerated at the docs' own size, once for the module, and feed the claims, the six run
tables and the boundary layer's rows at the paper's φ.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from docs_tables import (
    Tol,
    assert_current,
    checks_table,
    compare,
    number,
    numbers,
    paired,
    plain,
    read_tables,
    script,
    table,
)

from fixedtime_robot.analysis.reproduction import check_claims, run_all
from fixedtime_robot.sim.build import build_run


def _every_number(committed, regenerated, key: list[str], column: str, tol: Tol) -> list[str]:
    """Like :func:`compare` for a column of sentences: every number of the cell, in order."""
    problems, pairs = paired(committed, regenerated, key)
    for where, k, old, new in pairs:
        a, b = old[committed.column(column)], new[committed.column(column)]
        na, nb = numbers(a), numbers(b)
        if len(na) != len(nb) or not all(tol.accepts(x, y) for x, y in zip(na, nb)):
            problems.append(f"{where}: row {k}, {column!r}: docs say {a!r}, now {b!r} "
                            f"(tolerance {tol} on each number)")
    return problems


# ------------------------------------------------------------------ docs/paper_reproduction.md
@pytest.fixture(scope="module")
def paper_runs():
    """Every run of ``fixedtime-robot reproduce`` (15 simulations, dt = 1 ms, the docs' size)."""
    return run_all()


@pytest.fixture(scope="module")
def reproduction_tables(paper_runs, tmp_path_factory):
    """docs/paper_reproduction.md as ``python scripts/reproduce_paper.py --docs`` writes it now
    (figures aside), its tables by ID."""
    path = tmp_path_factory.mktemp("reproduction") / "paper_reproduction.md"
    path.write_text(script("reproduce_paper").docs_markdown(paper_runs, check_claims(paper_runs)))
    return {t.id: t for t in read_tables(path)}


#: seeded deterministic reruns of the same trajectories, to the digits printed: the settling
#: instants to 3 samples (dt = 1 ms), the verdict's instant (3 significant digits) to 5 ms plus
#: 3 samples, RMS, max and final ||e|| to 2 %, the chattering index 5 %, the peak torque to its
#: printed percent, the saturated fraction to 0.1 % of the samples (printed so; 3 samples of
#: 5000-10000 are 0.06 %), statuses the same
RUN_COLUMNS = {"status": "same", "verdict": Tol(abs=0.008), "t(1e-1)": Tol(abs=0.003),
               "t(1e-2)": Tol(abs=0.003), "t(1e-3)": Tol(abs=0.003),
               "RMS after": Tol(rel=0.02), "max after": Tol(rel=0.02),
               "final ‖e‖": Tol(rel=0.02), "peak τ / limit": Tol(abs=1.0),
               "chattering [N m/s]": Tol(rel=0.05), "saturated": Tol(abs=0.1)}
#: the claims' numbers are the runs' (settling instants, chattering, peaks, fractions): each
#: to 3 samples or 3 % (the run tables hold them tighter); every verdict the same
CLAIM_NUMBERS = Tol(rel=0.03, abs=0.003)
RUN_IDS = [f"paper_reproduction/run-{k}" for k in "ABCDEX"]


def reproduction_problems(tables) -> list[str]:
    """The disagreements of every table of docs/paper_reproduction.md with its regeneration."""
    doc = "paper_reproduction.md"
    claims = "paper_reproduction/claims"
    problems = compare(table(doc, claims), tables[claims], ["claim"], {"verdict": "same"})
    problems += _every_number(table(doc, claims), tables[claims], ["claim"], "measured",
                              CLAIM_NUMBERS)
    for id in RUN_IDS:
        problems += compare(table(doc, id), tables[id], ["controller"], RUN_COLUMNS)
    return problems


@checks_table("paper_reproduction/claims", "paper_reproduction/run-A",
              "paper_reproduction/run-B", "paper_reproduction/run-C",
              "paper_reproduction/run-D", "paper_reproduction/run-E",
              "paper_reproduction/run-X")
def test_the_paper_reproductions_claims_and_run_tables_are_current(reproduction_tables):
    assert set(reproduction_tables) == {"paper_reproduction/claims", *RUN_IDS}
    assert_current(reproduction_problems(reproduction_tables))


# ---------------------------------------------------------------------- docs/boundary_layer.md
#: the paper's φ = 0.005 is the scenario's: those rows are the reproduction's runs; `--phi auto`
#: reruns B, C and E (5 s, 5 s, 10 s at dt = 1 ms). Deterministic: t(1e-2) to 3 samples, RMS to
#: 2 % (printed to 3 digits), chattering 5 %, the auto layer's range to 2 % (printed to 2-3 digits)
LAYER_COLUMNS = {"t(1e-2)": Tol(abs=0.003), "RMS": Tol(rel=0.02),
                 "chattering": Tol(rel=0.05)}
LAYER_RANGE = Tol(rel=0.02)


def layer_rows(paper_runs, committed) -> tuple[list[list[str]], list[str]]:
    """The rows of the boundary layer's table, regenerated, and the disagreements of the auto
    layer's φ range (the φ cell is the row's key)."""
    rows, problems = [], []
    for r in committed.rows:
        run, phi = plain(r[0]), plain(r[1])
        if phi.startswith("auto"):
            res = build_run("su2020_2dof", f"paper-{run}", "fixed-tsmc",
                            gains={"phi": "auto"}).simulate()
            d = res.meta["diagnostics"]
            used = [d["phi_min_used"], d["phi_max_used"]]
            if not all(LAYER_RANGE.accepts(a, b) for a, b in zip(numbers(phi), used)):
                problems.append(f"{committed.path.name}:{committed.line} ({committed.id}): row "
                                f"{run}, the auto φ range: docs say {phi!r}, now [{used[0]:.3g}, "
                                f"{used[1]:.3g}] (tolerance {LAYER_RANGE})")
        else:
            res = paper_runs[run]["fixed-tsmc"]
            assert res.meta["gains"]["phi"] == number(phi)
        m = res.metrics
        rows.append([r[0], r[1], f"{m.settling[1e-2]:.3f}", f"{m.rms_after:.3g}",
                     f"{m.chattering:.3g}"])
    return rows, problems


@checks_table("boundary_layer/paper-arm")
def test_the_boundary_layer_table_of_the_paper_arm_is_current(paper_runs):
    committed = table("boundary_layer.md", "boundary_layer/paper-arm")
    rows, problems = layer_rows(paper_runs, committed)
    assert_current(problems + compare(committed, rows, ["run", "φ"], LAYER_COLUMNS))


# ---------------------------------------------------------------------------- docs/verdicts.md
LAWS = ("fixed-tsmc", "tsmc", "ftsmc", "computed-torque", "fixed-tsmc-passivity",
        "fixed-tsmc-metric")
#: the runs of each row that attain its maximum, in their first second: measured at full size
#: (paper-A and paper-X 5 and 10 s, substeps 1 and 4; Panda 5 s), the largest ratios are
#: paper-A's transients (computed-torque 2.19e-7 at t = 0.136 s; fixed-tsmc at 5 ms 6.05e-6 at
#: t = 0.525 s; Panda 4.91e-6 at t = 0.087 s); paper-X stays below 1e-9 at 1 ms and 2.3e-7 at
#: 5 ms, and 4 substeps give paper-A's ratios to 3 digits. So the reduced rerun's max is the
#: full one's, and it is compared to the 2 digits printed: 3 % (half a unit of the last digit)
VERDICT_COLUMNS = {"largest ratio": Tol(rel=0.03)}
VERDICT_ROWS = {"1 ms": ("su2020_2dof", "paper-A", LAWS, 1e-3),
                "5 ms": ("su2020_2dof", "paper-A", LAWS, 5e-3)}


def _ratio(robot: str, scenario: str | None, law: str | None, dt: float) -> float:
    """max_k ||d_k|| / max_k ||tau_k|| of an ideal run's first second (the verdict's estimate)."""
    from fixedtime_robot.sim.verdict import _disturbance

    res = build_run(robot, scenario, law, dt=dt, duration=1.0).simulate()
    peak = _disturbance(None, res.meta, res.t, res.q, res.v, res.tau)
    return peak.value / float(np.linalg.norm(res.tau, axis=1).max())


def verdict_rows(committed) -> list[list[str]]:
    rows = []
    for r in committed.rows:
        if plain(r[0]).startswith("Panda"):
            ratio = _ratio("panda", None, None, 1e-3)
        else:
            robot, scenario, laws, dt = VERDICT_ROWS[plain(r[1])]
            with warnings.catch_warnings():  # phi = 0.005 is thin at 5 ms: LayerGainWarning
                warnings.simplefilter("ignore")
                ratio = max(_ratio(robot, scenario, law, dt) for law in laws)
        rows.append([r[0], r[1], f"{ratio:.2g}"])
    return rows


@checks_table("verdicts/bound-check-tolerance")
def test_the_tolerance_of_the_bound_check_table_is_current():
    """``-s`` prints the regenerated table (the command named in docs/verdicts.md)."""
    committed = table("verdicts.md", "verdicts/bound-check-tolerance")
    rows = verdict_rows(committed)
    print("\n| runs | dt | largest ratio |\n|---|---|---|")
    print("\n".join(f"| {' | '.join(r)} |" for r in rows))
    assert_current(compare(committed, rows, ["runs", "dt"], VERDICT_COLUMNS))


# ----------------------------------------------------------- docs/diagonal_preconditioner.md
#: c of `fixedtime-robot info ROBOT --armature J` at its default 4096 samples, seed 0: the same
#: draws and the same Nelder-Mead run, so to the digits printed (3-4: 1e-3); the diagonal c
#: rests on an optimiser over the samples: 2e-3 (half a unit of the last digit, and the
#: optimiser's own scatter at 4096 samples, measured below 1e-3 run to run)
PRECONDITIONER_COLUMNS = {"c scalar": Tol(abs=1e-3), "c diagonal": Tol(abs=2e-3)}


@checks_table("diagonal_preconditioner/c-per-arm")
def test_the_scalar_and_diagonal_c_of_each_arm_are_current():
    from fixedtime_robot.bounds import inertia_spread
    from fixedtime_robot.model.robots import load_robot

    committed = table("diagonal_preconditioner.md", "diagonal_preconditioner/c-per-arm")
    rows = []
    for r in committed.rows:
        armature = 0.0 if plain(r[1]) == "none" else number(r[1])
        sp = inertia_spread(load_robot(plain(r[0]), armature=armature), samples=4096, seed=0)
        rows.append([r[0], r[1], f"{sp.c_scalar:.4g}", f"{sp.c_diagonal:.3g}"])
    assert_current(compare(committed, rows, ["arm", "rotor inertia"], PRECONDITIONER_COLUMNS))


# ---------------------------------------------------------------------------- docs/hardware.md
#: the table's designs, made as tests/test_ros2.py makes its own (``design(...)`` with 128 bound
#: samples and no verification: under a second each), and every cell: the sim backend's run of
#: the design's file under ``delay=d`` (5 s at dt = 4 ms, unpaced: the plant steps in robot time,
#: as ``fixedtime-robot run panda --backend sim`` paces the same steps to the wall clock).
#: Deterministic, so RMS ||e|| after 2 s to 2 % (printed to 3 digits), how a run stops the same
DELAY_DESIGNS = {"`--T 2` (no delay)": (2.0, 0), "`--T 2 --realism-set delay=2`": (2.0, 2),
                 "`--T 2.5 --realism-set delay=3` (the test's)": (2.5, 3)}
DELAY_CELL = Tol(rel=0.02)


def delay_cell(controller_file: Path, delay: int) -> str:
    """One cell of the delay table: RMS ||e|| after 2 s [mrad], or how the run stopped."""
    from fixedtime_robot.cli.run import _file_rate
    from fixedtime_robot.hardware.safety import SafetyLimits
    from fixedtime_robot.hardware.session import run_robot
    from fixedtime_robot.sim.realism import resolve_realism
    from fixedtime_robot.sim.spec import RunSpec

    spec = RunSpec("panda", controller_file=str(controller_file))
    rr = run_robot(spec, "sim", safety=_file_rate(spec, SafetyLimits()), pace=False,
                   feasible=True, realism=resolve_realism(None, {"delay": delay}))
    if rr.reason != "completed":
        return f"stops ({rr.reason.removesuffix('-limit')})"
    return f"{rr.result.metrics.rms_after * 1e3:.3g}"


def delay_rows(tmp_path) -> list[list[str]]:
    """Every row of the delay table: the cells up to a run's first stop (blank after it)."""
    from fixedtime_robot.design.target import design
    from fixedtime_robot.sim.realism import Realism

    rows = []
    for name, (T, delay) in DELAY_DESIGNS.items():
        path = tmp_path / f"panda-T{T:g}-delay{delay}.json"
        design("panda", T, dt=0.004, realism=Realism(delay=delay) if delay else None,
               bound_samples=128, verify=False).controller_file.save(path)
        cells: list[str] = []
        for d in range(7):
            stopped = any(c.startswith("stops") for c in cells)
            cells.append("" if stopped else delay_cell(path, d))
        cells[0] += " mrad" if not cells[0].startswith("stops") else ""
        rows.append([name, *cells])
    return rows


def delay_problems(committed, rows) -> list[str]:
    """Every cell of the delay table: a number to :data:`DELAY_CELL`; a stop or a blank the
    same."""
    problems, pairs = paired(committed, rows, ["design"])
    for where, k, old, new in pairs:
        for name, a, b in zip(committed.header[1:], old[1:], new[1:]):
            figures = not (math.isnan(number(a)) or math.isnan(number(b)))
            if not (DELAY_CELL.accepts(number(a), number(b)) if figures
                    else plain(a) == plain(b)):
                problems.append(f"{where}: row {k[0]!r}, d = {name.removeprefix('d = ')}: "
                                f"docs say {a!r}, now {b!r}"
                                + (f" (tolerance {DELAY_CELL})" if figures else ""))
    return problems


@checks_table("hardware/delay-designs")
def test_the_delay_table_of_the_hardware_guide_is_current(tmp_path):
    """``-s`` prints the regenerated table (the command named in docs/hardware.md)."""
    committed = table("hardware.md", "hardware/delay-designs")
    rows = delay_rows(tmp_path)
    print("\n| design | d = 0 | 1 | 2 | 3 | 4 | 5 | 6 |\n|---|---|---|---|---|---|---|---|")
    print("\n".join(f"| {' | '.join(r)} |" for r in rows))
    assert_current(delay_problems(committed, rows))
