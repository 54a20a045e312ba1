"""Stored files for the fuzz suite (tests/test_fuzz.py, issue 34, item 10): bounds-cache
entries and mesh-cache parts, damaged the ways a disk, a crash or another hand damages them.

A bounds-cache case copies a pristine cache (what ``info`` or ``bounds`` wrote on the paper's
arm), damages one entry (its JSON, types, digests, key or layout; a FIFO, a device, symlinks, a
directory, a file past the size cap) and runs the command again on it. A mesh-cache case does
the same to the entry ``play --html`` made for an arm with a mesh (``parts.json`` naming paths
outside the entry, symlinks, bad colours, digests). The checks are in tests/fuzz_stage.py.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from hypothesis import strategies as st

#: values no number of a bounds document may take (with the digest made to match, the
#: schema must refuse them): text, null, lists, objects, booleans, negative numbers
INVALID = ["x", "", None, [], {}, [1.0], {"v": 1}, True, False, -1, -1e-300, -1e300]
#: raw JSON texts that are not finite numbers, put where a number goes
RAW = ["NaN", "Infinity", "-Infinity", "1e400", "-1e999", "[" * 40 + "]" * 40]


def _numbers(doc, prefix=()) -> list[tuple]:
    """Paths to the numbers of a document (lists: their first two items)."""
    if isinstance(doc, dict):
        return [p for k, v in doc.items() for p in _numbers(v, (*prefix, k))]
    if isinstance(doc, list):
        return [p for i, v in enumerate(doc[:2]) for p in _numbers(v, (*prefix, i))]
    return [prefix] if isinstance(doc, (int, float)) and not isinstance(doc, bool) else []


def _set(doc, path: tuple, value):
    doc = json.loads(json.dumps(doc))
    node = doc
    for k in path[:-1]:
        node = node[k]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


_DELETE = object()
#: the schema-checked numbers of each cached value (a value of INVALID there is refused even
#: with a matching digest; free-form parts such as diagnostics are left to the digest)
CHECKED = {"bounds": ["m1", "m2", "c", "b0", "b2", "baseline_b0", "baseline_b1",
                      "baseline_b2", "margin", "disturbance_bound", "samples", "seed"],
           "passivity bounds": ["beta_M", "beta_C", "beta_g", "beta_d", "mu1", "mu2", "M_bar",
                                "M_d", "nu"],
           "inertia spread": ["m1", "m2", "c_scalar", "c_diagonal", "samples"]}
#: the numbers each must have (deleting one of them is refused, digest matching or not)
REQUIRED = {"bounds": ["m1", "m2", "c", "b0", "b2"], "passivity bounds": CHECKED[
    "passivity bounds"], "inertia spread": CHECKED["inertia spread"]}


def _digest(doc) -> str:
    from fixedtime_robot.files.cache import content_digest

    return content_digest(doc)


@st.composite
def bounds_entry_damage(draw, entry: dict) -> tuple[str, object]:
    """A damage of one cache entry: ``("json", text)`` to write in its place, or
    ``("node", kind)`` for a special file (made by :func:`damage_entry`)."""
    what = entry["key"]["what"]
    value = entry["doc"]["value"]
    how = draw(st.sampled_from(["stale", "stale", "typed", "typed", "relation", "relation", "key",
                                "seconds", "layout", "raw", "raw", "same", "same", "node", "node"]))
    if how == "stale":  # any number changed, the stored digest left as it was
        path = draw(st.sampled_from(_numbers(value)))
        old = _get(value, path)
        new = draw(st.sampled_from([old * 0.5, old * 2 + 1, 0, -old, old + 1e-12]))
        e = {**entry, "doc": {**entry["doc"], "value": _set(value, path, new)}}
        return "json", json.dumps(e)
    if how == "typed":  # a schema-checked number of the wrong type or range, digest matching
        name = draw(st.sampled_from(CHECKED[what]))
        bad = draw(st.sampled_from([*INVALID, *([_DELETE] if name in REQUIRED[what] else []),
                                    *([1.5] if name in ("samples", "seed") else [])]))
        doc = {**entry["doc"], "value": _set(value, (name,), bad)}
        return "json", json.dumps({**entry, "doc": doc, "sha256": _digest(doc)})
    if how == "relation":  # of its schema, but no bound (digest matching): an inverted
        # interval (m1 or mu1 above its upper end), a spread's c that is not (m2 - m1)/(m1 + m2)
        low = "mu1" if "mu1" in value else "m1"
        v = {**value, low: value[low.replace("1", "2")] * draw(st.sampled_from([1.5, 3, 1e6]))}
        if "c_scalar" in value and draw(st.booleans()):
            v = {**value, "c_scalar": value["c_scalar"] * draw(st.sampled_from([0.5, 0.999]))}
        doc = {**entry["doc"], "value": v}
        return "json", json.dumps({**entry, "doc": doc, "sha256": _digest(doc)})
    if how == "seconds":
        doc = {**entry["doc"], "seconds": draw(st.sampled_from([-1.0, "fast", None, [1]]))}
        return "json", json.dumps({**entry, "doc": doc, "sha256": _digest(doc)})
    if how == "key":  # stored under another key, with or without its digest
        key = _set(entry["key"], draw(st.sampled_from(
            [("robot",), ("options", "samples"), ("options", "seed"), ("what",),
             ("code", "package"), ("plant",)])), draw(st.sampled_from(["other", 17, None])))
        fixed = draw(st.booleans())
        return "json", json.dumps({**entry, "key": key, **(
            {"key_sha256": _digest(key)} if fixed else {})})
    if how == "layout":
        e = draw(st.sampled_from([
            [entry], None, "entry", 3, {k: v for k, v in entry.items() if k != "sha256"},
            {k: v for k, v in entry.items() if k != "doc"}, {**entry, "more": 1},
            {**entry, "key_sha256": "0" * 64}, {**entry, "sha256": entry["sha256"].upper()},
            {**entry, "doc": entry["doc"]["value"], "sha256": _digest(entry["doc"]["value"])},
            {**entry, "doc": [entry["doc"]], "sha256": _digest([entry["doc"]])}]))
        return "json", json.dumps(e)
    text = json.dumps(entry)
    if how == "raw":
        kind = draw(st.sampled_from(["cut", "junk", "nonfinite", "empty", "binary", "latin1"]))
        if kind == "cut":
            return "json", text[:draw(st.integers(0, len(text) - 1))]
        if kind == "junk":
            i = draw(st.integers(0, len(text)))
            return "json", text[:i] + draw(st.sampled_from(["}", ",", "\x00", "{", "]"])) + text[i:]
        if kind == "nonfinite":
            path = ("doc", "value", *draw(st.sampled_from(_numbers(value))))
            marked = json.dumps(_set(entry, path, "__RAW__"))
            return "json", marked.replace('"__RAW__"', draw(st.sampled_from(RAW)))
        if kind == "empty":
            return "json", draw(st.sampled_from(["", " ", "\n", "{}", "null"]))
        if kind == "binary":
            return "bytes", b"\x00\xff\xfe" + text.encode() + b"\xff"
        return "bytes", text.replace('"', '"\xe9', 1).encode("latin-1")
    if how == "same":  # the same entry, written another way: must be reused as it is
        form = draw(st.sampled_from(["indent", "sorted", "bom", "utf16", "spaces", "ascii"]))
        if form == "indent":
            return "json", json.dumps(entry, indent=draw(st.integers(0, 4)))
        if form == "sorted":
            return "json", json.dumps(entry, sort_keys=True)
        if form == "bom":
            return "bytes", b"\xef\xbb\xbf" + text.encode()
        if form == "utf16":
            return "bytes", text.encode("utf-16")
        if form == "spaces":
            return "json", "\n  " + text + "\n\n"
        return "json", json.dumps(entry, ensure_ascii=True, separators=(",", ":"))
    return "node", draw(st.sampled_from(
        ["fifo", "dev-zero", "dev-null", "directory", "dangling", "loop", "link-intact",
         "link-tampered", "link-directory", "hardlink-intact", "sparse-huge", "padded-huge"]))


def _get(doc, path: tuple):
    for k in path:
        doc = doc[k]
    return doc


def damage_entry(path: Path, damage: tuple[str, object], outside: Path) -> bool | None:
    """Put the damage in place of the entry ``path`` (``outside``: a directory of files the
    entry may point at, which no case may change). Returns whether the entry, as a cache must
    read it, is still the intact entry (then it must be reused; None: either is right)."""
    sort, what = damage
    intact = json.loads(path.read_text())
    if sort in ("json", "bytes"):
        data = what.encode() if sort == "json" else what
        path.write_bytes(data)
        try:
            read = json.loads(data.decode("utf-16" if data[:2] == b"\xff\xfe" else "utf-8-sig"))
        except ValueError:
            return False
        if json.dumps(read, sort_keys=True) == json.dumps(intact, sort_keys=True):
            return True
        # equal as Python values but not as JSON (0 for 0.0): its digest may or may not match
        return None if read == intact else False
    intact_copy, tampered = outside / "intact.json", outside / "tampered.json"
    text = path.read_text()
    path.unlink()
    if what == "fifo":
        os.mkfifo(path)
    elif what in ("dev-zero", "dev-null"):
        os.symlink(f"/dev/{what[4:]}", path)
    elif what == "directory":
        path.mkdir()
        (path / "x.json").write_text(text)
    elif what == "dangling":
        os.symlink(outside / "no-such.json", path)
    elif what == "loop":
        os.symlink(path.with_suffix(".loop"), path)
        os.symlink(path, path.with_suffix(".loop"))
    elif what == "link-intact":
        os.symlink(intact_copy, path)
        return None  # a symlink to a regular file is followed: reused or ignored, both right
    elif what == "link-tampered":
        os.symlink(tampered, path)
    elif what == "link-directory":
        os.symlink(outside, path)
    elif what == "hardlink-intact":
        os.link(intact_copy, path)
        return None
    elif what == "sparse-huge":
        path.write_text(text)
        os.truncate(path, 17 * 2**20)  # zeros past the entry: past the 16 MiB cap
    else:  # the intact entry padded past the size cap
        with open(path, "w") as fh:
            fh.write(text)
            fh.write(" " * (16 * 2**20 + 1 - len(text)))
    return False


def outside_files(outside: Path, entry_text: str) -> None:
    """The files a damaged entry may point at: an intact copy, a tampered one."""
    outside.mkdir(parents=True, exist_ok=True)
    (outside / "intact.json").write_text(entry_text)
    e = json.loads(entry_text)
    value = e["doc"]["value"]
    first = _numbers(value)[0]
    e["doc"]["value"] = _set(value, first, _get(value, first) * 0.5)
    (outside / "tampered.json").write_text(json.dumps(e))


# ----------------------------------------------------------------------------- mesh cache
@st.composite
def mesh_entry_damage(draw, index: dict) -> tuple[str, object]:
    """A damage of a mesh-cache entry: ``("index", doc or text)`` for its ``parts.json``, or
    ``("node", kind)`` for its files (made by :func:`damage_mesh_entry`)."""
    part = index["parts"][0]
    how = draw(st.sampled_from(["file", "file", "colour", "colour", "field", "layout", "raw",
                                "same", "node", "node", "node"]))
    if how == "file":  # a part naming a file outside its entry (or not a part's name)
        name = draw(st.sampled_from(["../secret.stl", "../../secret.stl", "@secret",
                                     "part-0.stl/../../secret.stl", "./part-0.stl",
                                     "part-99.stl", "PART-0.stl", "part-0.stl\x00", "",
                                     "part-0.STL", "part--1.stl", "part-0.stl ", 0, None,
                                     ["part-0.stl"]]))
        return "index", {**index, "parts": [{**part, "file": name}, *index["parts"][1:]]}
    if how == "colour":
        colour = draw(st.sampled_from([[2, -1, 0, 1], [0.5, 0.5, 0.5], [1, 1, 1, 1, 1], "red",
                                       [True, 0, 0, 1], ["1", 0, 0, 1], [-0.0001, 0, 0, 1],
                                       [0, 0, 1.5, 1], {"r": 1}, 1, [], [[1, 0, 0, 1]]]))
        k = draw(st.integers(0, len(index["parts"]) - 1))
        parts = [dict(p) for p in index["parts"]]
        parts[k]["color"] = colour
        return "index", {**index, "parts": parts}
    if how == "field":
        key, value = draw(st.sampled_from([
            ("faces", -1), ("faces", "12"), ("faces", 1.5), ("faces", True), ("faces", None),
            ("sha256", "0" * 64), ("sha256", part["sha256"].upper()), ("sha256", ""),
            ("sha256", None), ("extra", 1)]))
        return "index", {**index, "parts": [{**part, key: value}, *index["parts"][1:]]}
    if how == "layout":
        return "index", draw(st.sampled_from([
            [], [index], None, 3, {**index, "parts": []}, {**index, "parts": part},
            {**index, "key": "0" * 24}, {**index, "key": 7}, {**index, "format": 99},
            {**index, "format": "1"}, {**index, "more": True},
            {k: v for k, v in index.items() if k != "key"},
            {**index, "parts": [{k: v for k, v in part.items() if k != "sha256"}]}]))
    text = json.dumps(index)
    if how == "raw":
        return "index", draw(st.sampled_from([
            text[:len(text) // 2], text.replace("]", "NaN]", 1), "", "\x00" * 8,
            "[" * 200 + "]" * 200, text + "}", text.replace('"', "'")]))
    if how == "same":
        return "same", draw(st.sampled_from([json.dumps(index, indent=2),
                                             json.dumps(index, sort_keys=True),
                                             "\ufeff" + text, text + "\n\n"]))
    return "node", draw(st.sampled_from(
        ["part-link-secret", "part-fifo", "part-directory", "part-missing", "part-changed",
         "part-cut", "part-hardlink-secret", "part-dev-zero", "index-fifo", "index-dev-zero",
         "index-directory", "index-missing", "index-huge", "index-link-intact",
         "root-link", "root-file", "root-fifo"]))


def damage_mesh_entry(root: Path, damage: tuple[str, object], outside: Path) -> bool | None:
    """Damage the entry directory ``root``; ``outside`` holds ``secret.stl`` and an intact
    copy of the index, which no case may change. Returns whether the entry must be reused
    (True), rebuilt after a one-line warning (False) or either (None)."""
    sort, what = damage
    index, part = root / "parts.json", root / "part-0.stl"
    secret = outside / "secret.stl"
    if sort == "same":
        index.write_text(what)
        return True
    if sort == "index":
        text = what if isinstance(what, str) else json.dumps(what)
        index.write_text(text.replace('"@secret"', json.dumps(str(secret))))
        return False
    if what.startswith("part-"):
        kind = what[5:]
        if kind == "changed":
            part.write_bytes(secret.read_bytes())
            return False
        if kind == "cut":
            part.write_bytes(part.read_bytes()[:100])
            return False
        part.unlink()
        if kind == "link-secret":
            os.symlink(secret, part)
        elif kind == "fifo":
            os.mkfifo(part)
        elif kind == "directory":
            part.mkdir()
        elif kind == "hardlink-secret":
            os.link(secret, part)
        elif kind == "dev-zero":
            os.symlink("/dev/zero", part)
        return False
    if what.startswith("index-"):
        kind = what[6:]
        if kind == "link-intact":
            index.unlink()
            os.symlink(outside / "parts.json", index)
            return None  # a symlink to a regular file is followed: reused or rebuilt
        if kind == "huge":
            with open(index, "a") as fh:
                fh.write(" " * (2**20 + 1))
            return False
        index.unlink()
        if kind == "fifo":
            os.mkfifo(index)
        elif kind == "dev-zero":
            os.symlink("/dev/zero", index)
        elif kind == "directory":
            index.mkdir()
        return False
    moved = outside / "moved-entry"
    if moved.exists():
        shutil.rmtree(moved)
    shutil.move(root, moved)
    if what == "root-link":
        os.symlink(moved, root)
    elif what == "root-file":
        root.write_text(json.dumps({"parts": []}))
    else:
        os.mkfifo(root)
    return False
