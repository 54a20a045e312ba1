"""Fuzzing: mutated URDFs, bad argument lists and mutated input files end in one line and exit
2, or a physical model (or a run).

Hypothesis (derandomized, see conftest) mutates a valid arm's URDF (values, missing elements,
structure, its extensions, raw XML damage), builds bad command lines (bad values, options a
controller file fixes, special files as inputs, and a FIFO, a character device and symlinks
to them as outputs, all made in a temporary directory), and mutates valid input files (a
controller file, a bounds JSON, realism profiles, CSVs: tests/fuzz_inputs.py). Every case must
end in one of:

- a one-line error: a package error for a URDF; exit code 2 and a single
  ``fixedtime-robot: error:`` line, no traceback, for a command line;
- a model whose every mass, centre of mass and inertia is finite and physical, with a positive
  definite M(q);
- for a mutated input file that is still valid, a run that ends with exit code 0 or 1.

A special file given as an output is still what it was afterwards. A crash (any other
exception, or a dead interpreter such as a segfault) or a hang fails. The cases run in one
worker subprocess (tests/fuzz_worker.py), restarted after a crash or a hang. The suite's size
(URDF_CASES, ARGV_CASES, FILE_CASES) is what runs in about 3 minutes here; the last test
asserts the counts.

Issue 34's surfaces (tests/fuzz_surfaces.py; about 40 s): numbers outside the one grammar or
an option's stated range (numeric options, ``--disturbance`` specs, ``--realism-set`` values,
CSV cells), Dask addresses (other schemes, malformed ports, TCP servers that are not Dask), each
60 cases ending in exit code 2 and one line; and 120 requests to a live ``play`` server (foreign
``Host:`` and ``Origin``, websocket messages that are not JSON, oversized, abrupt closes), each
answered with its expected status while the server's stderr holds no traceback.

Issue 34, item 10 (tests/fuzz_stored.py, tests/fuzz_results.py, tests/fuzz_stage.py; about
60 s): damaged bounds-cache entries (JSON, types, digests, keys, layouts, FIFOs, symlinks,
files past the cap) end in a reuse of the intact entry or in one line saying it was ignored,
with the reference output either way (never a tampered value); damaged mesh-cache entries
(``parts.json`` naming files outside the entry, symlinked or FIFO parts, bad colours) give the
pristine cache's page and never open the secret file beside the entry; a controller file with
one section out of its schema is one line and exit 2, or runs as written; a damaged result
given to ``play`` is one line and exit 2, or a page; and SIGINT, SIGTERM, SIGHUP or SIGQUIT at
a generated moment of ``run --backend sim`` (the worker says when its loop has recorded a
sample) is exit 130, a safe stop at rest and a record SimulationResult.load reads. 60 cases
each (52 signals), every input file's SHA-256 the same before and after each case.
"""

from __future__ import annotations

import json
import os
import selectors
import shutil
import subprocess
import sys
from pathlib import Path

import fuzz_results
import fuzz_stage
import fuzz_stored
import fuzz_surfaces
import numpy as np
import pytest
from fuzz_argv import bad_argv, check_cli_reply
from fuzz_harness import Worker, digests, one_line_reply
from fuzz_inputs import READERS, base_documents, file_case, make_special_nodes, nodes_replaced
from fuzz_urdfs import BASE, apply, check_urdf_reply, mutation
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

#: an at-scale check (about 2 minutes): left out of the README's quick command
pytestmark = pytest.mark.slow
#: the paper's arm's URDF, an input of most cases
URDF = Path(__file__).resolve().parents[1] / "urdf" / "su2020_2dof.urdf"


@pytest.fixture(scope="module")
def worker():
    w = Worker()
    yield w
    w.stop()


# ----------------------------------------------------------------------------- URDFs
URDF_CASES = 1000
ARGV_CASES = 500
FILE_CASES = 260


@settings(max_examples=URDF_CASES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.lists(mutation(), min_size=1, max_size=3))
def test_mutated_urdfs_end_in_a_one_line_error_or_a_physical_model(worker, mutations):
    text = apply(mutations)
    check_urdf_reply(worker.run({"kind": "urdf", "text": text}), text)


def test_the_unmutated_fuzz_arm_loads_and_the_worker_survives_a_segfault(worker):
    reply = worker.run({"kind": "urdf", "text": BASE})
    assert reply == {"outcome": "model", "valid": True, "why": "", "n": 3}
    before = worker.restarts
    crash = worker.run({"kind": "segfault"})
    assert crash["outcome"] == "crash" and "exit code -11" in crash["traceback"]
    assert worker.run({"kind": "urdf", "text": BASE})["outcome"] == "model"
    assert worker.restarts == before + 1


# ----------------------------------------------------------------------------- command lines
MADE: dict = {}  # the special nodes the fixture directory holds: name -> the kind they keep


@pytest.fixture(scope="module")
def bases():
    return base_documents()


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory, bases):
    d = tmp_path_factory.mktemp("fuzzcli")
    (d / "file").write_text("x")
    (d / "list.json").write_text("[1]")
    (d / "null.json").write_text("null")
    (d / "bad.urdf").write_text("<robot name='x'><link></robot>")
    (d / "res").mkdir()
    (d / "controller.json").write_bytes(bases["controller.json"])
    MADE.update(make_special_nodes(d))
    return d



@settings(max_examples=ARGV_CASES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_bad_argument_lists_end_in_one_line_and_exit_code_2(worker, fixtures, data):
    argv = data.draw(bad_argv(fixtures))
    check_cli_reply(worker.run({"kind": "cli", "argv": argv}), argv)
    assert not nodes_replaced(fixtures, MADE), (argv, "a special file was replaced")


@settings(max_examples=FILE_CASES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_mutated_input_files_end_in_one_line_or_a_run(worker, fixtures, bases, data):
    name, blob = data.draw(file_case(bases))
    argv = [str(fixtures / a[1:]) if a.startswith("@") and a != "@@F" else a
            for a in READERS[name]]
    reply = worker.run({"kind": "cli", "argv": argv, "file": [name, blob.decode("latin-1")],
                        "sort": "file"})
    assert reply["outcome"] == "exit" and reply["code"] in (0, 1, 2), (reply, name, blob[:300])
    assert "Traceback" not in reply["stderr"], (reply, name, blob[:300])
    if reply["code"] == 2:
        errors = [ln for ln in reply["stderr"].splitlines()
                  if ln.startswith("fixedtime-robot: error: ")]
        assert len(errors) == 1, (reply, name, blob[:300])


def test_the_fuzz_ran_1000_urdfs_and_500_argument_lists_and_input_files(worker):
    # runs last in this module (pytest keeps file order): counts what the worker received
    if worker.kinds.get("urdf", 0) + worker.kinds.get("cli", 0) < 10:
        pytest.skip("selected without the fuzz tests above")
    assert worker.kinds.get("urdf", 0) >= 1000, worker.kinds
    assert worker.kinds.get("cli", 0) >= 500 and worker.files >= 250, worker.kinds


# ----------------------------------------------------------------------------- issue 34's surfaces
# numbers outside the one grammar or a stated range, Dask addresses, playback's server: each at
# least 50 generated cases (tests/fuzz_surfaces.py), exit code 2 and one line for every one
NUMBER_CASES = 60  # per surface: options, disturbance specs, realism settings, CSV cells
DASK_CASES = 60
PLAYBACK_CASES = 120
SURFACES: dict[str, int] = {}  # surface -> cases run


def _surface_argv(d: Path, argv: list[str]) -> list[str]:
    return [str(d / a[1:]) if a.startswith("@") and a != "@@F" else a for a in argv]


def _one_surface_case(worker, fixtures, surface: str, argv: list[str],
                      file: tuple[str, str] | None = None) -> None:
    SURFACES[surface] = SURFACES.get(surface, 0) + 1
    argv = _surface_argv(fixtures, argv)
    case = {"kind": "cli", "argv": argv}
    if file is not None:  # utf-8 bytes, carried as latin-1 text
        case.update(file=[file[0], file[1].encode("utf-8").decode("latin-1")], sort="file")
    check_cli_reply(worker.run(case), argv)
    assert not nodes_replaced(fixtures, MADE), (argv, "a special file was replaced")


_SURFACE_SETTINGS = settings(max_examples=NUMBER_CASES, deadline=None, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.function_scoped_fixture, HealthCheck.filter_too_much])


@_SURFACE_SETTINGS
@given(argv=fuzz_surfaces.numeric_option_argv())
def test_numeric_options_off_the_grammar_or_their_range_are_one_line(worker, fixtures, argv):
    _one_surface_case(worker, fixtures, "numeric options", argv)


@_SURFACE_SETTINGS
@given(argv=fuzz_surfaces.disturbance_argv())
def test_disturbance_specs_with_bad_numbers_are_one_line(worker, fixtures, argv):
    _one_surface_case(worker, fixtures, "disturbance specs", argv)


@_SURFACE_SETTINGS
@given(argv=fuzz_surfaces.realism_argv())
def test_realism_settings_with_bad_numbers_are_one_line(worker, fixtures, argv):
    _one_surface_case(worker, fixtures, "realism settings", argv)


@_SURFACE_SETTINGS
@given(case=fuzz_surfaces.csv_case())
def test_csv_cells_off_the_grammar_are_one_line(worker, fixtures, case):
    argv, text = case
    _one_surface_case(worker, fixtures, "CSV cells", argv, ("ref.csv", text))


@pytest.fixture(scope="module")
def fake_dask():
    servers = fuzz_surfaces.FakeServers()
    yield servers
    servers.close()


@settings(max_examples=DASK_CASES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_dask_addresses_that_are_not_a_tcp_scheduler_are_one_line(worker, fixtures, fake_dask,
                                                                 data):
    address = data.draw(fuzz_surfaces.dask_address(fake_dask.ports))
    _one_surface_case(worker, fixtures, "Dask addresses", fuzz_surfaces.dask_argv(address))


@pytest.fixture(scope="module")
def play_server(tmp_path_factory):
    """``fixedtime-robot play RESULT`` serving live in its own process (stderr to a file)."""
    import os
    import signal

    from fixedtime_robot.cli import main

    d = tmp_path_factory.mktemp("fuzzplay")
    assert main(["simulate", "su2020_2dof", "--duration", "0.2", "--no-plot", "--out",
                 str(d / "res")]) in (0, 1)
    err = open(d / "stderr", "w+")
    proc = subprocess.Popen([sys.executable, "-m", "fixedtime_robot.cli", "play", str(d / "res"),
                             "--seconds", "600"], stdout=subprocess.PIPE, stderr=err, text=True)
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    assert sel.select(120), "play did not start"
    line = proc.stdout.readline()
    port = int(line.split("127.0.0.1:")[1].split("/")[0])
    yield proc, port, err
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGINT)
    proc.wait(timeout=30)
    err.close()


@settings(max_examples=PLAYBACK_CASES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_playback_server_requests_get_their_status_and_no_traceback(play_server, data):
    proc, port, err = play_server
    req = data.draw(fuzz_surfaces.playback_request(port))
    SURFACES["playback requests"] = SURFACES.get("playback requests", 0) + 1
    code = fuzz_surfaces.send_request(req)  # a socket timeout (a hang) fails the case
    assert code in fuzz_surfaces.expected_status(req), (code, req)
    assert proc.poll() is None, "the server died"
    err.seek(0)
    text = err.read()
    assert "Traceback" not in text and all(ln.startswith("fixedtime-robot: ")
                                           for ln in text.splitlines() if ln.strip()), text[-2000:]


# ----------------------------------------------------------------------------- issue 34, item 10
# stored files (bounds-cache entries, mesh-cache parts), controller-file sections, results given
# to play, signals during run: each at least 50 generated cases (tests/fuzz_stored.py,
# tests/fuzz_results.py), and every input file the same afterwards (its SHA-256)
STORED_CASES = 60  # per surface: bounds-cache entries, mesh-cache parts, sections, results
SIGNAL_CASES = 52
_STORED_SETTINGS = settings(max_examples=STORED_CASES, deadline=None, suppress_health_check=[
    HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@pytest.fixture(scope="module")
def stage(worker, tmp_path_factory, bases):
    return fuzz_stage.build_stage(worker, tmp_path_factory.mktemp("fuzzstage"),
                                  bases["controller.json"])


def _count(surface: str) -> None:
    SURFACES[surface] = SURFACES.get(surface, 0) + 1


@_STORED_SETTINGS
@given(data=st.data())
def test_a_damaged_bounds_cache_entry_is_reused_intact_or_ignored_said_and_estimated_again(
        worker, stage, data):
    command = data.draw(st.sampled_from(sorted(stage.caches)))
    pristine, names, _ = stage.caches[command]
    cache = fuzz_stage.fresh(pristine, stage.d / "cache")
    entry = cache / "bounds" / data.draw(st.sampled_from(names))
    damage = data.draw(fuzz_stored.bounds_entry_damage(json.loads(entry.read_text())))
    outside = stage.d / "outside"
    fuzz_stored.outside_files(outside, entry.read_text())
    intact = fuzz_stored.damage_entry(entry, damage, outside)
    inputs = [outside, URDF]
    before = digests(*inputs)
    _count("bounds-cache entries")
    reply = worker.run({"kind": "cli", "argv": stage.argv(fuzz_stage.CACHE_COMMANDS[command]),
                        "env": {"FIXEDTIME_ROBOT_CACHE": str(cache)}})
    fuzz_stage.check_cache_reply(reply, stage, command, entry, intact)
    assert digests(*inputs) == before, "an input file changed"


@_STORED_SETTINGS
@given(data=st.data())
def test_a_damaged_mesh_cache_entry_gives_the_same_page_and_never_reads_outside_it(
        worker, stage, data):
    cache = fuzz_stage.fresh(stage.mesh_cache, stage.d / "mesh-cache")
    root = data.draw(st.sampled_from(fuzz_stage.entries(cache)))
    damage = data.draw(fuzz_stored.mesh_entry_damage(json.loads(
        (root / "parts.json").read_text())))
    outside = stage.d / "mesh-outside"
    if os.path.lexists(outside):
        shutil.rmtree(outside)
    outside.mkdir()
    (outside / "secret.stl").write_bytes(b"solid secret\nendsolid secret\n")
    shutil.copy(root / "parts.json", outside / "parts.json")
    intact = fuzz_stored.damage_mesh_entry(root, damage, outside)
    page = stage.d / "fuzz-page.html"
    page.unlink(missing_ok=True)
    inputs = [outside, *stage.mesh_inputs]
    before = digests(*inputs)
    _count("mesh-cache parts")
    reply = worker.run({"kind": "cli", "argv": ["play", str(stage.d / "mesh-res"), "--html",
                                                str(page)],
                        "env": {"FIXEDTIME_ROBOT_CACHE": str(cache)}, "audit": True})
    fuzz_stage.check_mesh_reply(reply, stage, page, root, outside / "secret.stl", intact)
    assert digests(*inputs) == before, "an input file changed"


@_STORED_SETTINGS
@given(data=st.data())
def test_a_controller_file_section_out_of_its_schema_is_one_line_or_runs_as_written(
        worker, stage, bases, data):
    from fixedtime_robot.controllers.controller_file import ControllerFile

    path, how, value, blob = data.draw(fuzz_results.section_mutant(
        fuzz_results.section_base(bases["controller.json"])))
    cf = stage.d / "section.json"
    cf.write_bytes(blob)
    before = digests(cf, URDF)
    _count("controller-file sections")
    reply = worker.run({"kind": "cli", "argv": [
        "simulate", "su2020_2dof", "--controller-file", str(cf), "--duration", "0.01",
        "--no-plot", "--out", str(stage.d / "section-out")]})
    one_line_reply(reply, (0, 1, 2))
    assert digests(cf, URDF) == before, "an input file changed"
    if reply["code"] != 2:  # it ran: as written, never read as something else
        assert how in ("value", "delete") or path[:-1] in fuzz_results.FREE_FORM, (path, reply)
        loaded = ControllerFile.load(cf).to_dict()
        if how == "value":
            assert fuzz_results.same(fuzz_results._get(loaded, path), value), (path, value)


@_STORED_SETTINGS
@given(data=st.data())
def test_a_damaged_result_given_to_play_is_one_line_or_a_page(worker, stage, data):
    d = fuzz_stage.fresh(stage.result, stage.d / "damaged-res")
    doc = json.loads((d / "result.json").read_text())
    sort, what = data.draw(fuzz_results.result_damage(
        fuzz_results.arrays_of(d / "result.npz"), doc))
    if sort == "arrays":
        fuzz_results.save_arrays(d / "result.npz", what)
    elif sort == "npz":
        (d / "result.npz").write_bytes(what)
    elif sort == "json":
        (d / "result.json").write_bytes(what)
    else:
        fuzz_results.damage_urdf(d, doc, what, stage.d / "mesh-res" / "arm.urdf")
    page = stage.d / "result-page.html"
    page.unlink(missing_ok=True)
    inputs = [d / "result.npz", d / "result.json", URDF]
    before = digests(*inputs)
    _count("result files for play")
    reply = worker.run({"kind": "cli", "argv": ["play", str(d), "--html", str(page)]})
    fuzz_stage.check_play_reply(reply, page)
    assert digests(*inputs) == before, "an input file changed"


@settings(max_examples=SIGNAL_CASES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(plan=fuzz_results.signal_plan())
def test_a_signal_during_run_is_a_safe_stop_at_rest_with_the_record_saved(worker, stage, plan):
    from fixedtime_robot.sim.results import SimulationResult

    out = stage.d / "run-out"
    if out.exists():
        shutil.rmtree(out)
    before = digests(stage.controller, URDF)
    _count("signals during run")
    reply = worker.run_signalled({"kind": "cli", "argv": [  # a loaded machine: a lax deadline
        "run", "su2020_2dof", "--backend", "sim", "--controller-file", str(stage.controller),
        "--duration", "60", "--relative", "--deadline", "0.5", "--out", str(out),
        "--no-progress"]}, plan)
    assert not reply.get("never_started"), reply
    one_line_reply(reply, (130,))
    assert f"saved in {out}" in reply["stderr"] and "safe stop: at rest" in reply["stdout"], reply
    record = SimulationResult.load(out)
    assert (record.status, record.meta["safety"]["reason"]) == ("interrupted", "interrupted")
    said = {fuzz_results.signal_name(sig) for k, (_, sig) in enumerate(plan)
            if k == 0 or plan[k][0] < 0.005}  # two at once: either may be the one caught
    assert record.meta["safety"]["detail"] in {f"interrupted ({s})" for s in said}, \
        record.meta["safety"]
    assert abs(SimulationResult.load(out / "stop").v[-1]).max() < 0.01
    assert digests(stage.controller, URDF) == before, "an input file changed"


@pytest.mark.parametrize("name, change", [
    ("q", lambda v: v.astype(np.float16)), ("q_des", lambda v: v.astype(np.float32)),
    ("q", lambda v: v * np.nan), ("q_des", lambda v: np.where(v > 1, np.inf, v))])
def test_the_results_the_fuzz_found_are_played_or_refused_in_one_line(worker, stage, name,
                                                                      change):
    # found by the fuzz: a float16 q reached Pinocchio (a traceback), a NaN one the camera's SVD
    d = fuzz_stage.fresh(stage.result, stage.d / "found-res")
    arrays = fuzz_results.arrays_of(d / "result.npz")
    fuzz_results.save_arrays(d / "result.npz", {**arrays, name: change(arrays[name])})
    page = stage.d / "found-page.html"
    page.unlink(missing_ok=True)
    reply = worker.run({"kind": "cli", "argv": ["play", str(d), "--html", str(page)]})
    fuzz_stage.check_play_reply(reply, page)
    finite = np.isfinite(change(arrays[name])).all()
    assert reply["code"] == (0 if finite else 2) and (finite or "is not finite" in
                                                     reply["stderr"]), reply


@pytest.mark.parametrize("what, change", [
    ("inertia spread", lambda v: {**v, "m1": 3 * v["m2"]}),
    ("inertia spread", lambda v: {**v, "c_scalar": 0.5 * v["c_scalar"]}),
    ("passivity bounds", lambda v: {**v, "mu1": 3 * v["mu2"]})])
def test_a_cached_spread_or_passivity_bound_that_is_no_bound_is_ignored(worker, stage, what,
                                                                          change):
    # its digest made to match: the relations, not the digest, refuse it (the spread's were
    # missing: info printed lambda(M^-1) in [0.59, 0.197])
    cache = fuzz_stage.fresh(stage.caches["info"][0], stage.d / "found-cache")
    (entry,) = [p for p in (cache / "bounds").glob("*.json")
                if json.loads(p.read_text())["key"]["what"] == what]
    e = json.loads(entry.read_text())
    doc = {**e["doc"], "value": change(e["doc"]["value"])}
    entry.write_text(json.dumps({**e, "doc": doc, "sha256": fuzz_stored._digest(doc)}))
    reply = worker.run({"kind": "cli", "argv": stage.argv(fuzz_stage.CACHE_COMMANDS["info"]),
                        "env": {"FIXEDTIME_ROBOT_CACHE": str(cache)}})
    fuzz_stage.check_cache_reply(reply, stage, "info", entry, False)


def test_a_signal_before_the_first_sample_of_run_still_leaves_a_loadable_record(
        stage, monkeypatch, capsys):
    """The moment the fuzz above leaves out: the signal lands between the backend's start and
    the loop's first recorded sample."""
    import signal

    from fixedtime_robot.cli import main
    from fixedtime_robot.hardware import plants
    from fixedtime_robot.sim.results import SimulationResult

    real, reads = plants.SimBackend.read_state, []

    def read_state(self):
        state = real(self)
        reads.append(1)
        if len(reads) == 2:  # the loop's first read (the first is the session's own)
            os.kill(os.getpid(), signal.SIGINT)
        return state

    monkeypatch.setattr(plants.SimBackend, "read_state", read_state)
    out = stage.d / "run-first"
    assert main(["run", "su2020_2dof", "--backend", "sim", "--controller-file",
                 str(stage.controller), "--duration", "60", "--relative", "--out", str(out),
                 "--no-progress"]) == 130
    capsys.readouterr()
    assert SimulationResult.load(out).t.size >= 1
    assert abs(SimulationResult.load(out / "stop").v[-1]).max() < 0.01


def test_the_fuzz_ran_50_cases_or_more_on_each_of_issue_34s_surfaces():
    # runs last in this module: counts the cases of the tests above, 0 tracebacks and hangs
    if not SURFACES:
        pytest.skip("selected without the surface fuzz tests above")
    print("cases per surface: " + ", ".join(f"{k} {v}" for k, v in SURFACES.items()))  # -s/-rP
    for surface in ("numeric options", "disturbance specs", "realism settings", "CSV cells",
                    "Dask addresses", "playback requests", "bounds-cache entries",
                    "mesh-cache parts", "controller-file sections", "result files for play",
                    "signals during run"):
        assert SURFACES.get(surface, 0) >= 50, SURFACES
