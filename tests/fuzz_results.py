"""Result files given to ``play``, controller-file sections and signals during ``run`` for the
fuzz suite (tests/test_fuzz.py, issue 34, item 10).

A result case damages a saved result (``result.npz``: times that are NaN, infinite, negative,
huge or not increasing, complex or text arrays, wrong shapes, a member header declaring more
than it holds, raw damage; ``result.json``: the mutations of tests/fuzz_inputs.py and its
robot's URDF made a special file) and hands it to ``play --html``. A section case mutates one
section of a valid controller file (design, friction_compensation, velocity_filter, arm,
bounds, gains, nominal, theorem1, ...) and hands it to ``simulate``. A signal case is a plan:
the signals sent to ``run --backend sim`` and when, after its backend started.
"""

from __future__ import annotations

import io
import json
import signal
import zipfile
from pathlib import Path

import numpy as np
from fuzz_inputs import RAW_VALUES, _edit, _paths, json_mutant
from hypothesis import strategies as st

ARRAYS = ("t", "q", "v", "q_des", "v_des", "a_des", "tau", "tau_cmd", "e", "s", "q_meas",
          "v_meas", "tau_max")


def arrays_of(npz: Path) -> dict[str, np.ndarray]:
    with np.load(npz) as z:
        return {k: z[k] for k in z.files}


@st.composite
def result_damage(draw, arrays: dict[str, np.ndarray], doc: dict) -> tuple[str, object]:
    """``("arrays", dict)`` to save as result.npz, ``("npz", bytes)`` for its raw bytes,
    ``("json", bytes)`` for result.json, or ``("urdf", kind)`` for the URDF it names."""
    how = draw(st.sampled_from(["t", "t", "t", "dtype", "dtype", "shape", "shape", "members",
                                "declared", "raw", "json", "json", "urdf"]))
    a = {k: v.copy() for k, v in arrays.items()}
    N = a["t"].size
    if how == "t":
        t = a["t"]
        kind = draw(st.sampled_from(["value", "value", "reverse", "repeat", "int", "2d",
                                     "empty", "one", "short", "shift"]))
        if kind == "value":
            t[draw(st.integers(0, N - 1))] = draw(st.sampled_from(
                [np.nan, np.inf, -np.inf, -1.0, -1e-300, 1e6, 1e300, 2e5, -0.0]))
        elif kind == "reverse":
            a["t"] = t[::-1].copy()
        elif kind == "repeat":
            k = draw(st.integers(1, N - 1))
            t[k] = t[k - 1]
        elif kind == "int":
            a["t"] = (t * 1000).astype(np.int64)
        elif kind == "2d":
            a["t"] = t.reshape(-1, 1)
        elif kind == "empty":
            a = {k: v[:0] if v.ndim and v.shape[0] == N else v for k, v in a.items()}
        elif kind == "one":
            a = {k: v[:1] if v.ndim and v.shape[0] == N else v for k, v in a.items()}
        elif kind == "short":
            a["t"] = t[:-1]
        else:
            a["t"] = t + draw(st.sampled_from([1.0, -1.0, 1e5, 1e-9]))
        return "arrays", a
    name = draw(st.sampled_from([k for k in ARRAYS if k != "t"]))
    if how == "dtype":
        v = a[name]
        kind = draw(st.sampled_from(["complex", "text", "bool", "float16", "object", "nan",
                                     "inf", "int", "bytes", "datetime", "structured"]))
        a[name] = {"complex": lambda: v + 1j, "text": lambda: np.full(v.shape, "x"),
                   "bool": lambda: v > 0, "float16": lambda: v.astype(np.float16),
                   "object": lambda: v.astype(object), "nan": lambda: v * np.nan,
                   "inf": lambda: v + np.inf, "int": lambda: v.astype(np.int32),
                   "bytes": lambda: np.full(v.shape, b"x"),
                   "datetime": lambda: np.zeros(v.shape, "datetime64[s]"),
                   "structured": lambda: np.zeros(v.shape, [("a", "f8"), ("b", "f8")])}[kind]()
        return "arrays", a
    if how == "shape":
        v = a[name]
        a[name] = draw(st.sampled_from([
            v[:-1], v[..., :1] if v.ndim > 1 else v[None], np.concatenate([v, v], axis=-1),
            v.reshape(-1), v[None], np.zeros((0,) + v.shape[1:]), np.float64(1.0),
            np.zeros(v.shape + (2,))]))
        return "arrays", a
    if how == "members":
        kind = draw(st.sampled_from(["missing", "extra", "no-save-id", "other-save-id"]))
        if kind == "missing":
            del a[name]
        elif kind == "extra":
            a[draw(st.sampled_from(["extra", "../x", "t2"]))] = np.zeros(3)
        elif kind == "no-save-id":
            a.pop("save_id", None)
        else:
            a["save_id"] = np.array("0" * 32)
        return "arrays", a
    if how == "declared":  # a member whose header declares more than it holds
        shape = draw(st.sampled_from([(400_000_000,), (2**40,), (N, 2**31), (-1,), (2**62, 4)]))
        return "npz", _declaring(a, name if name in a else "q", shape)
    if how == "raw":
        data = _npz_bytes(a)
        kind = draw(st.sampled_from(["cut", "flip", "empty", "text", "zip-text"]))
        if kind == "cut":
            return "npz", data[:draw(st.integers(0, len(data) - 1))]
        if kind == "flip":
            i = draw(st.integers(0, len(data) - 1))
            return "npz", data[:i] + bytes([data[i] ^ 0xFF]) + data[i + 1:]
        if kind == "empty":
            return "npz", b""
        if kind == "text":
            return "npz", b"PK\x03\x04 not a zip"
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            zf.writestr("t.npy", "not an array")
        return "npz", buf.getvalue()
    if how == "json":
        if draw(st.booleans()):
            return "json", draw(json_mutant(json.dumps(doc).encode()))
        path = draw(st.sampled_from([p for p in _paths(doc) if p and p[0] in (
            "robot", "dt", "duration", "samples", "tau_max", "q0", "save_id", "status")]))
        marker = json.dumps(_edit(doc, path, "__RAW__"))
        return "json", marker.replace('"__RAW__"', draw(st.sampled_from(RAW_VALUES))).encode()
    return "urdf", draw(st.sampled_from(["fifo", "dev-zero", "directory", "missing", "relative",
                                         "empty", "not-urdf", "other-arm"]))


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _declaring(arrays: dict[str, np.ndarray], name: str, shape: tuple) -> bytes:
    """An npz whose member ``name`` declares ``shape`` float64 but holds 64 bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for k, v in arrays.items():
            member = io.BytesIO()
            if k == name:
                header = {"descr": "<f8", "fortran_order": False, "shape": shape}
                np.lib.format.write_array_header_1_0(member, header)
                member.write(b"\0" * 64)
            else:
                np.lib.format.write_array(member, np.asanyarray(v))
            zf.writestr(f"{k}.npy", member.getvalue())
    return buf.getvalue()


def save_arrays(npz: Path, arrays: dict[str, np.ndarray]) -> None:
    """``arrays`` as ``npz`` (an object array pickled, as numpy writes it)."""
    with open(npz, "wb") as fh:
        np.savez(fh, **arrays)


# ----------------------------------------------------------------------------- controller files
#: the values a section's entry is set to: other types, non-finite (raw), out of range
SECTION_VALUES = [None, True, False, "x", "", "nan", -1, 0, -0.0, 1e-300, 1e300, -1e300, 2**70,
                  0.5, 2, 600.0, [], {}, [1.0], [1.0, 2.0, 3.0], [0.5, 0.5], ["a", "b"],
                  {"a": 1}, [None, 1]]


#: the sections whose keys are free (a key added there is no unknown key)
FREE_FORM = {("bounds", "raw"), ("bounds", "diagnostics"), ("bounds", "passivity", "raw"),
             ("bounds", "passivity", "diagnostics")}


def section_base(controller_json: bytes) -> dict:
    """The valid controller file with every section a file may have: the arm as it was built,
    and a design verified inside an envelope, for a realism profile."""
    doc = json.loads(controller_json)
    doc["arm"] = {"source": "fixedtime-robot", "joints": ["joint1", "joint2"],
                  "locked_joints": [], "armature_source": "urdf"}
    doc["design"] = {**doc["design"], "envelope": {"name": "franka", "error_bound": 0.5},
                     "realism": {"delay": 1}}
    return doc


def _sections(doc: dict) -> list[tuple]:
    """Every path of the controller file (lists: their first items)."""
    return [p for p in _paths(doc) if p]


@st.composite
def section_mutant(draw, base: dict) -> tuple[tuple, str, object, bytes]:
    """``(path, how, value, file bytes)``: one entry of one section set to another value
    (``value``), given a raw non-finite text (``raw``), deleted (``delete``), or a key added
    beside it (``unknown``)."""
    path = draw(st.sampled_from(_sections(base)))
    how = draw(st.sampled_from(["value", "value", "value", "raw", "delete", "unknown"]))
    if how == "value":
        value = draw(st.sampled_from(SECTION_VALUES))
        return path, how, value, json.dumps(_edit(base, path, value)).encode()
    if how == "raw":
        marker = json.dumps(_edit(base, path, "__RAW__"))
        text = draw(st.sampled_from(["NaN", "Infinity", "-Infinity", "1e400", "-1e400"]))
        return path, how, text, marker.replace('"__RAW__"', text).encode()
    if how == "delete":
        parent = _get(base, path[:-1])
        if isinstance(parent, list):  # an item of a list: one joint fewer
            return path, how, None, json.dumps(_edit(base, path[:-1], parent[1:])).encode()
        from fuzz_inputs import DELETE

        return path, how, None, json.dumps(_edit(base, path, DELETE)).encode()
    holder = path if isinstance(_get(base, path), dict) else path[:-1]
    if not isinstance(_get(base, holder), dict):
        holder = ()
    key = draw(st.sampled_from(["bogus", "Band", "velocity_filter_hz", "k0", "", " law"]))
    node = {**_get(base, holder), key: draw(st.sampled_from([1, "x", None, 0.01]))}
    return (*holder, key), how, None, json.dumps(_edit(base, holder, node) if holder
                                                 else node).encode()


def _get(doc, path: tuple):
    for k in path:
        doc = doc[k]
    return doc


def same(a, b) -> bool:
    """Equal values of the same JSON kind (True is not 1, "1" is not 1)."""
    if isinstance(a, bool) or isinstance(b, bool) or a is None or b is None:
        return type(a) is type(b) and a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a == b
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    return type(a) is type(b) and a == b


# ----------------------------------------------------------------------------- signals
SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT)


@st.composite
def signal_plan(draw) -> list[tuple[float, int]]:
    """The signals sent to a ``run`` and when [s] (each after the one before): one at a
    moment of the loop (at once, early, later), sometimes a second one during the stop."""
    first = draw(st.one_of(st.just(0.0), st.floats(0.0, 0.02), st.floats(0.0, 0.3)))
    plan = [(first, draw(st.sampled_from(SIGNALS)))]
    if draw(st.integers(0, 3)) == 0:
        plan.append((draw(st.floats(0.0, 0.1)), draw(st.sampled_from(SIGNALS))))
    return plan


def signal_name(sig: int) -> str:
    return "Ctrl-C" if sig == signal.SIGINT else signal.Signals(sig).name


def damage_urdf(d: Path, doc: dict, kind: str, other: Path) -> None:
    """The result in ``d`` names (as a URDF of its own, not a bundled arm) a URDF that is a
    special file, missing, not a URDF, or another arm's."""
    import os

    target = {"fifo": d / "arm.fifo", "dev-zero": "/dev/zero", "directory": d,
              "missing": d / "no-such.urdf", "relative": "su2020_2dof.urdf", "empty": "",
              "not-urdf": d / "not.urdf", "other-arm": other}[kind]
    if kind == "fifo":
        os.mkfifo(target)
    elif kind == "not-urdf":
        target.write_text("<robot name='x'><link></robot>")
    doc = {**doc, "robot": {**doc["robot"], "urdf": str(target), "source": "path"}}
    (d / "result.json").write_text(json.dumps(doc))
