"""Stored files are inputs (issue 34, item 3): the bounds cache, the mesh cache and result files
are read through the one size-capped reader, only regular files, checked by the same schema
code as a user's files; an entry that does not match is ignored, said in one line and made
again, never trusted."""

from __future__ import annotations

import io
import json
import os
import re
import shutil
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest

from fixedtime_robot import build_run
from fixedtime_robot.cli import main
from fixedtime_robot.exceptions import (
    CorruptResultError,
    InvalidArgumentError,
    ResultNotFoundError,
)
from fixedtime_robot.files import cache as cache_mod
from fixedtime_robot.files.cache import CacheEntryWarning, cache_dir, content_digest
from fixedtime_robot.sim.results import SimulationResult
from tests.test_cache import arm


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fixedtime-robot: error: "), err
    return err[0]


def entry(own_cache) -> Path:
    (path,) = (own_cache / "bounds").glob("*.json")
    return path


def rewrite(path: Path, change, *, digest: bool) -> None:
    """Edit a cache entry's document; ``digest``: store the new document's digest too (the
    schema, not the digest, must then refuse it)."""
    stored = json.loads(path.read_text())
    stored["doc"] = change(stored["doc"])
    if digest:
        stored["sha256"] = content_digest(stored["doc"])
    path.write_text(json.dumps(stored))


def build(path):
    return build_run(path, "generic", bound_samples=64)


# ----------------------------------------------------------------------------- bounds cache
def test_a_tampered_entry_is_ignored_said_and_estimated_again(own_cache, estimates, tmp_path):
    path = arm(tmp_path)
    fresh = build(path).bounds.to_dict()

    def tamper(doc):
        doc["value"]["b0"] *= 1e-6
        if doc["value"].get("passivity"):
            for k in ("beta_M", "beta_C", "beta_g", "beta_d"):
                doc["value"]["passivity"][k] = 0.0
        return doc

    rewrite(entry(own_cache), tamper, digest=False)  # the key intact
    with pytest.warns(CacheEntryWarning, match=r"cache entry .* ignored \(its digest does not "
                      r"match its content\); computing it again"):
        again = build(path).bounds.to_dict()
    assert len(estimates) == 2 and again["b0"] == fresh["b0"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the entry written again is trusted, silently
        assert build(path).bounds.to_dict()["b0"] == fresh["b0"] and len(estimates) == 2


def test_a_tampered_entry_on_the_command_line_is_one_stderr_line_and_the_command_runs(
        own_cache, estimates, tmp_path, capsys):
    argv = ["bounds", str(arm(tmp_path)), "--bound-samples", "64", "--holdout", "0",
            "--no-progress"]
    assert main([*argv, "--json", str(tmp_path / "a.json")]) == 0
    rewrite(entry(own_cache), lambda d: {**d, "value": {**d["value"], "b0": 1e-9}},
            digest=False)
    capsys.readouterr()
    assert main([*argv, "--json", str(tmp_path / "b.json")]) == 0
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fixedtime-robot: warning: cache entry "), err
    assert "digest does not match" in err[0] and "reused" not in captured.out
    assert json.loads((tmp_path / "a.json").read_text())["b0"] == \
        json.loads((tmp_path / "b.json").read_text())["b0"]


@pytest.mark.parametrize("damage", [
    lambda d: [1, 2], lambda d: "bounds", lambda d: None,
    lambda d: {**d, "value": [1, 2]}, lambda d: {**d, "value": "x"}, lambda d: {**d, "value": None},
    lambda d: {**d, "value": {k: v for k, v in d["value"].items() if k != "m1"}},
    lambda d: {**d, "value": {**d["value"], "m1": "0.5"}},
    lambda d: {**d, "value": {**d["value"], "m1": 1e6}},  # m1 > m2: Bounds' own relations
    lambda d: {**d, "value": {**d["value"], "extra": 1}},
    lambda d: {k: v for k, v in d.items() if k != "value"},
], ids=["list", "string", "null", "value-list", "value-string", "value-null", "no-m1",
        "text-m1", "m1-above-m2", "extra-key", "no-value"])
@pytest.mark.parametrize("digest", [True, False], ids=["digest-updated", "digest-stale"])
def test_structural_damage_is_ignored_and_estimated_again_never_a_traceback(
        own_cache, estimates, tmp_path, damage, digest):
    path = arm(tmp_path)
    fresh = build(path).bounds.to_dict()
    rewrite(entry(own_cache), damage, digest=digest)
    with pytest.warns(CacheEntryWarning, match="ignored"):
        again = build(path).bounds.to_dict()
    assert len(estimates) == 2 and again["m1"] == fresh["m1"]


@pytest.mark.parametrize("layout", [
    lambda e: [e], lambda e: {k: v for k, v in e.items() if k != "sha256"},
    lambda e: {**e, "more": 1}, lambda e: {**e, "key_sha256": "0" * 64},
])
def test_an_entry_not_of_the_cache_layout_is_ignored(own_cache, estimates, tmp_path, layout):
    path = arm(tmp_path)
    build(path)
    p = entry(own_cache)
    p.write_text(json.dumps(layout(json.loads(p.read_text()))))
    with pytest.warns(CacheEntryWarning, match="ignored"):
        build(path)
    assert len(estimates) == 2


def _finishes(fn, seconds=120.0) -> bool:
    done = threading.Event()

    def run():
        try:
            fn()
        finally:
            done.set()

    threading.Thread(target=run, daemon=True).start()  # a hang leaves only this thread
    return done.wait(seconds)


@pytest.mark.parametrize("kind", ["fifo", "dev-zero"])
def test_a_fifo_or_dev_zero_entry_is_not_read(own_cache, estimates, tmp_path, kind):
    path = arm(tmp_path)
    build(path)
    p = entry(own_cache)
    p.unlink()
    if kind == "fifo":
        os.mkfifo(p)
    else:
        os.symlink("/dev/zero", p)
    caught = []

    def again():
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            build(path)
        caught.extend(w)

    assert _finishes(again), "the cache read hung"
    said = [str(w.message) for w in caught if issubclass(w.category, CacheEntryWarning)]
    assert len(estimates) == 2 and len(said) == 1
    assert ("FIFO" if kind == "fifo" else "character device") in said[0]


def test_a_cache_path_whose_user_does_not_exist_is_a_one_line_error(monkeypatch, tmp_path,
                                                                    capsys):
    monkeypatch.setenv("FIXEDTIME_ROBOT_CACHE", "~nouser-fixedtime-robot/cache")
    with pytest.raises(InvalidArgumentError, match=r"FIXEDTIME_ROBOT_CACHE=~nouser-fixedtime-"
                       r"robot/cache: ~nouser-fixedtime-robot names no home directory"):
        cache_dir("bounds")
    assert main(["bounds", str(arm(tmp_path)), "--bound-samples", "64", "--holdout", "0",
                 "--json", str(tmp_path / "b.json"), "--no-progress"]) == 2
    assert "set FIXEDTIME_ROBOT_CACHE to an absolute path" in one_line(capsys)


def test_without_a_home_the_cache_is_private_or_none(monkeypatch, tmp_path):
    for name in ("FIXEDTIME_ROBOT_CACHE", "XDG_CACHE_HOME"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(Path, "home", classmethod(lambda cls: (_ for _ in ()).throw(
        RuntimeError("Could not determine home directory"))))
    monkeypatch.setattr(cache_mod.tempfile, "gettempdir", lambda: str(tmp_path))
    top = cache_dir()
    assert top == tmp_path / f"fixedtime-robot-{os.getuid()}"
    assert top.stat().st_mode & 0o777 == 0o700
    os.chmod(top, 0o777)  # another user could plant entries: no cache at all
    assert cache_dir() is None and cache_dir("bounds") is None
    os.rmdir(top)
    os.symlink(tmp_path, top)  # a planted link: none either
    assert cache_dir() is None


# ----------------------------------------------------------------------------- mesh cache
@pytest.fixture
def box(tmp_path):
    import trimesh

    path = tmp_path / "box.stl"
    trimesh.creation.box((0.1, 0.2, 0.3)).export(path)
    return path


def mesh_entry(own_cache) -> Path:
    (root,) = [p for p in (own_cache / "meshes").iterdir() if not p.name.startswith(".")]
    return root


def _index(root: Path, change) -> None:
    doc = json.loads((root / "parts.json").read_text())
    (root / "parts.json").write_text(json.dumps(change(doc)))


@pytest.mark.parametrize("how", ["escape", "absolute", "symlink", "colour", "colour-text",
                                 "digest", "index-list", "fifo-part"])
def test_mesh_cache_parts_stay_inside_their_entry(own_cache, box, tmp_path, how):
    from fixedtime_robot.viz.meshes import simplified_mesh

    secret = tmp_path / "secret.stl"
    secret.write_bytes(b"solid secret\nendsolid secret\n")
    first = simplified_mesh(box)
    root = mesh_entry(own_cache)
    part = root / "part-0.stl"
    if how == "escape":
        _index(root, lambda d: {**d, "parts": [{**d["parts"][0], "file": "../../secret.stl"}]})
    elif how == "absolute":
        _index(root, lambda d: {**d, "parts": [{**d["parts"][0], "file": str(secret)}]})
    elif how == "symlink":
        part.unlink()
        os.symlink(secret, part)
    elif how == "colour":
        _index(root, lambda d: {**d, "parts": [{**d["parts"][0], "color": [2, -1, 0]}]})
    elif how == "colour-text":
        _index(root, lambda d: {**d, "parts": [{**d["parts"][0], "color": "red"}]})
    elif how == "digest":
        part.write_bytes(secret.read_bytes())
    elif how == "index-list":
        (root / "parts.json").write_text("[]")
    else:
        part.unlink()
        os.mkfifo(part)
    with pytest.warns(CacheEntryWarning, match=r"mesh cache entry .* ignored"):
        parts = simplified_mesh(box)
    assert [p.faces for p in parts] == [p.faces for p in first]
    for p in parts:
        assert p.path.parent == root and not p.path.is_symlink() and p.path.is_file()
        assert b"secret" not in p.path.read_bytes()
        assert p.color is None or all(0 <= c <= 1 for c in p.color)


def test_an_unwritable_mesh_cache_never_falls_back_to_a_shared_directory(tmp_path, box,
                                                                          monkeypatch):
    from fixedtime_robot.viz import meshes

    shared = tmp_path / "tmp"
    shared.mkdir()
    monkeypatch.setattr(meshes.tempfile, "gettempdir", lambda: str(shared))
    (shared / "fixedtime-robot-meshes").mkdir()  # the old shared path another user could plant
    parts = meshes.simplified_mesh(box, cache=Path("/proc/no-cache-here"))
    own = shared / f"fixedtime-robot-{os.getuid()}"
    assert all(own in p.path.parents for p in parts) and own.stat().st_mode & 0o777 == 0o700
    assert not any((shared / "fixedtime-robot-meshes").iterdir())
    shutil.rmtree(own)
    own.mkdir(mode=0o777)
    os.chmod(own, 0o777)  # not private: no cache, so the mesh is drawn as a shape instead
    with pytest.raises(OSError, match="no mesh cache can be written"):
        meshes.simplified_mesh(box, cache=Path("/proc/no-cache-here"))


# ----------------------------------------------------------------------------- results
@pytest.fixture(scope="module")
def good(tmp_path_factory):
    d = tmp_path_factory.mktemp("good")
    build_run("su2020_2dof", "paper-B", duration=0.2).simulate().save(d)
    return d


def arrays_of(d: Path) -> dict[str, np.ndarray]:
    with np.load(d / "result.npz") as z:
        return {k: z[k] for k in z.files}


def resave(d: Path, **changes) -> None:
    arrays = {**arrays_of(d), **changes}
    np.savez_compressed(d / "result.npz", **arrays)


def copy(good: Path, tmp_path: Path) -> Path:
    d = tmp_path / "r"
    shutil.copytree(good, d)
    return d


def test_a_zip_bomb_is_refused_from_its_headers_before_any_array_is_allocated(
        good, tmp_path, monkeypatch):
    """A member that declares more than the cap (a 3 MB npz declaring 3.2 GB, scaled down
    here by lowering the cap) is refused before numpy reads an array."""
    from fixedtime_robot.files import npz

    d = copy(good, tmp_path)
    resave(d, q=np.zeros((arrays_of(d)["t"].size, 2)), extra=np.zeros(2**21))  # 16 MiB of 0s
    assert (d / "result.npz").stat().st_size < 2**20
    reads = []
    real = np.lib.format.read_array
    monkeypatch.setattr(np.lib.format, "read_array", lambda *a, **k: reads.append(1) or
                        real(*a, **k))
    monkeypatch.setattr(npz, "MAX_ARRAY_BYTES", 8 * 2**20)
    with pytest.raises(CorruptResultError, match=r"declares 16 MiB of arrays, more than the 8 "
                       r"MiB .* refused before loading"):
        SimulationResult.load(d)
    assert reads == []


def test_a_header_that_declares_more_than_its_member_holds_is_refused(good, tmp_path,
                                                                      monkeypatch):
    """The zip-bomb shape: an .npy header declaring 3.2 GB in a member of a few bytes."""
    import zipfile

    d = copy(good, tmp_path)
    arrays = arrays_of(d)
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False,
                                               "shape": (400_000_000,)})
    with zipfile.ZipFile(d / "result.npz", "w", zipfile.ZIP_DEFLATED) as zf:
        for k, a in arrays.items():
            if k == "t":
                zf.writestr("t.npy", buf.getvalue() + b"\0" * 64)
            else:
                out = io.BytesIO()
                np.lib.format.write_array(out, a)
                zf.writestr(f"{k}.npy", out.getvalue())
    reads = []
    real = np.lib.format.read_array
    monkeypatch.setattr(np.lib.format, "read_array", lambda *a, **k: reads.append(1) or
                        real(*a, **k))
    with pytest.raises(CorruptResultError, match=r"t declares \(400000000,\) float64 "
                       r"\(3200000000 bytes\) in a member of"):
        SimulationResult.load(d)
    assert reads == []


@pytest.mark.parametrize("how, says", [
    ("t-huge", r"t\[-1\] = 1e\+07 s is past the 100000 s a result may last"),
    ("t-nan", r"t\[3\] = nan is not a finite time"),
    ("t-inf", r"t\[3\] = inf is not a finite time"),
    ("t-negative", r"t\[0\] = -1 s is negative"),
    ("t-back", r"times must increase, got t\[3\] = .* then t\[4\]"),
    ("q-complex", r"q is of dtype complex128, not real numbers"),
    ("q-text", r"q is of dtype <U1, not real numbers"),
    ("package-dirs-int", r"robot\.package_dirs must be a list of strings, got 3"),
    ("package-dirs-item", r"robot\.package_dirs\[0\] must be a string, got 3"),
    ("robot-string", r"robot must be an object describing the robot"),
])
def test_a_damaged_result_given_to_play_is_a_one_line_error(good, tmp_path, capsys, how, says):
    d = copy(good, tmp_path)
    t = arrays_of(d)["t"].copy()
    if how.startswith("t-"):
        if how == "t-huge":
            t[-1] = 1e7
        elif how == "t-nan":
            t[3] = np.nan
        elif how == "t-inf":
            t[3] = np.inf
        elif how == "t-negative":
            t[0] = -1.0
        else:
            t[4] = t[3]
        resave(d, t=t)
    elif how == "q-complex":
        resave(d, q=arrays_of(d)["q"] + 1j)
    elif how == "q-text":
        resave(d, q=np.full(arrays_of(d)["q"].shape, "x"))
    else:
        doc = json.loads((d / "result.json").read_text())
        doc["robot"] = {"package-dirs-int": {**doc["robot"], "package_dirs": 3},
                        "package-dirs-item": {**doc["robot"], "package_dirs": [3]},
                        "robot-string": "su2020_2dof"}[how]
        (d / "result.json").write_text(json.dumps(doc))
    with pytest.raises(CorruptResultError, match=says):
        SimulationResult.load(d)
    assert main(["play", str(d), "--html", str(tmp_path / "p.html")]) == 2
    line = one_line(capsys)
    assert "damaged result" in line and re.search(says, line)
    assert not (tmp_path / "p.html").exists()


@pytest.mark.parametrize("name", ["result.npz", "result.json"])
@pytest.mark.parametrize("kind", ["fifo", "dev-zero"])
def test_a_result_file_that_is_a_fifo_or_dev_zero_is_not_read(good, tmp_path, name, kind):
    d = copy(good, tmp_path)
    (d / name).unlink()
    if kind == "fifo":
        os.mkfifo(d / name)
    else:
        os.symlink("/dev/zero", d / name)
    caught = []

    def load():
        try:
            SimulationResult.load(d)
        except ResultNotFoundError as exc:  # CorruptResultError is one
            caught.append(exc)

    assert _finishes(load, 60.0), "reading the result hung"
    assert len(caught) == 1 and "\n" not in str(caught[0])


def test_a_good_result_still_loads_with_every_array(good):
    res = SimulationResult.load(good)
    assert res.t.size > 10 and res.q.dtype == np.float64 and res.q_meas.shape == res.q.shape

