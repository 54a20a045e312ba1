"""Input files and output targets for the fuzz suite (tests/test_fuzz.py).

Valid base files (a controller file, a bounds JSON, realism profiles in JSON and TOML, a
reference and a disturbance CSV), mutated by Hypothesis: values of the wrong type or out of
range, keys removed or added, deep nesting, non-finite numbers, other encodings, binary bytes,
raw damage. Each mutant is handed to the command that reads it; and special files (a FIFO, a
character device, a symlink to one, a symlink loop), made in the test's temporary directory,
are handed as inputs and as outputs.
"""

from __future__ import annotations

import copy
import json
import os
import stat
from pathlib import Path

from hypothesis import strategies as st

#: special nodes made in the fixture directory: name -> the kind they must still be afterwards
SPECIAL = {"fifo": stat.S_ISFIFO, "chr": stat.S_ISCHR, "link-chr": stat.S_ISCHR,
           "link-fifo": stat.S_ISFIFO}


def make_special_nodes(d: Path) -> dict[str, object]:
    """A FIFO, a character device (a /dev/null clone, 1:3; only if permitted), symlinks to
    them and a symlink loop, in ``d``; never a real device. Returns the kinds made."""
    os.mkfifo(d / "fifo")
    made: dict[str, object] = {"fifo": stat.S_ISFIFO, "link-fifo": stat.S_ISFIFO}
    os.symlink(d / "fifo", d / "link-fifo")
    try:
        os.mknod(d / "chr", 0o666 | stat.S_IFCHR, os.makedev(1, 3))
        os.symlink(d / "chr", d / "link-chr")
        made.update({"chr": stat.S_ISCHR, "link-chr": stat.S_ISCHR})
    except (PermissionError, OSError):
        pass  # not root: FIFOs and symlinks only
    os.symlink(d / "loop-b", d / "loop-a")
    os.symlink(d / "loop-a", d / "loop-b")
    for suffix in (".json", ".toml", ".csv", ".urdf"):  # what each reader takes by its name
        os.mkfifo(d / f"pipe{suffix}")
        os.symlink("/dev/zero", d / f"zero{suffix}")  # read only: /dev/zero never ends
        made[f"pipe{suffix}"] = stat.S_ISFIFO
    return made


def nodes_replaced(d: Path, made: dict[str, object]) -> list[str]:
    """The special nodes that are no longer what they were (written over)."""
    return [name for name, test in made.items() if not test(os.stat(d / name).st_mode)]


def base_documents() -> dict[str, bytes]:
    """Valid input files for the paper's arm, made without a design run (about 1 s)."""
    import fixedtime_robot as ftr
    from fixedtime_robot.controllers.controller_file import (
        ControllerFile,
        model_fingerprint,
        urdf_fingerprint,
    )
    from fixedtime_robot.sim.realism import PROFILES
    from fixedtime_robot.sim.scenarios import SCENARIOS

    run = ftr.build_run("su2020_2dof", "paper-A", duration=0.01)
    bounds = run.bounds.to_dict()
    bounds["nominal_sha256"] = model_fingerprint(run.nominal)
    cf = ControllerFile(law="fixed-tsmc", gains=dict(SCENARIOS["paper-A"].controllers[
        "fixed-tsmc"]), bounds=bounds, nominal=dict(run.meta["nominal"]), robot="su2020_2dof",
        scenario="paper-A", armature=run.robot.armature.tolist(),
        urdf_sha256=urdf_fingerprint(run.robot.urdf_path),
        nominal_sha256=bounds["nominal_sha256"], dt=1e-3, source="su2020_2dof",
        design={"target_T": 5.0, "max_initial_error": 1.0, "band": 0.01, "T_verified": 1.4,
                "T_cert": 4.98, "T_cert_premise_held": False, "target_met_by": "T_verified",
                "velocity_filter": 25.0,  # every section a design writes, for the mutations
                "friction_compensation": {"viscous": 0.4, "coulomb": 0.8, "adaptation": {
                    "time": 0.5, "error": 0.005, "range": 0.5, "speeds": [0.66, 0.47]}},
                "disturbance_observer": {"gain": [30.0, 200.0], "lowpass": 40.0}})
    lab = {k: v for k, v in PROFILES["lab"].to_dict().items() if v is not None}
    toml = "\n".join(f"{k} = {json.dumps(v)}" for k, v in lab.items()) + "\n"
    return {"controller.json": json.dumps(cf.to_dict()).encode(),
            "bounds.json": json.dumps(bounds).encode(),
            "realism.json": json.dumps(lab).encode(), "realism.toml": toml.encode(),
            "reference.csv": b"t,joint1,joint2\n0,1,1.5\n0.5,1.2,1.3\n1,1.1,1.4\n",
            "disturbance.csv": b"t,d1,d2\n0,0,1\n1,2,1\n2,0,-1\n"}


#: how each file is read: the command line around it (@@F is the mutant, @ a fixture path)
READERS = {
    "controller.json": ["bounds", "su2020_2dof", "--controller-file", "@@F", "--json",
                        "@out.json"],
    "bounds.json": ["simulate", "su2020_2dof", "--bounds", "@@F", "--duration", "0.01",
                    "--no-plot", "--out", "@out"],
    "realism.json": ["simulate", "su2020_2dof", "--realism", "@@F", "--duration", "0.01",
                     "--no-plot", "--out", "@out"],
    "realism.toml": ["simulate", "su2020_2dof", "--realism", "@@F", "--duration", "0.01",
                     "--no-plot", "--out", "@out"],
    "reference.csv": ["simulate", "su2020_2dof", "--reference", "@@F", "--duration", "0.01",
                      "--no-plot", "--out", "@out"],
    "disturbance.csv": ["simulate", "su2020_2dof", "--disturbance", "@@F", "--duration",
                        "0.01", "--no-plot", "--out", "@out"],
}

BAD_VALUES = [None, True, False, "x", "", -1, 0, 1e300, -1e300, [], {}, [1, 2], ["a"],
              {"a": 1}, 2**70, 0.5, "auto", "nan"]
#: raw texts that are not finite JSON numbers, put where a value goes
RAW_VALUES = ["NaN", "Infinity", "-Infinity", "1e400", "-1e400", "[" * 50 + "]" * 50,
              "1" * 5000]


def _paths(doc: object, prefix: tuple = ()) -> list[tuple]:
    out = [prefix]
    if isinstance(doc, dict):
        for k, v in doc.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc[:3]):
            out += _paths(v, (*prefix, i))
    return out


def _edit(doc: object, path: tuple, value: object) -> object:
    """A copy of ``doc`` with the value at ``path`` replaced (``DELETE``: removed)."""
    if not path:
        return doc if value is DELETE else value
    doc = copy.deepcopy(doc)
    node = doc
    for k in path[:-1]:
        node = node[k]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


DELETE = object()


@st.composite
def json_mutant(draw, base: bytes) -> bytes:
    doc = json.loads(base)
    path = draw(st.sampled_from(_paths(doc)))
    how = draw(st.sampled_from(["value", "value", "raw", "delete", "add"]))
    if how == "value":
        return json.dumps(_edit(doc, path, draw(st.sampled_from(BAD_VALUES)))).encode()
    if how == "delete":
        return json.dumps(_edit(doc, path, DELETE)).encode()
    if how == "add" and isinstance(doc, dict):
        return json.dumps({**doc, draw(st.sampled_from(["bogus", "K0", ""])): 1}).encode()
    marker = "__RAW__"
    text = json.dumps(_edit(doc, path, marker))
    return text.replace(json.dumps(marker), draw(st.sampled_from(RAW_VALUES))).encode()


@st.composite
def text_mutant(draw, base: bytes) -> bytes:
    """CSV or TOML damage: a cell, a header, a row; other encodings; binary."""
    lines = base.decode().splitlines()
    how = draw(st.sampled_from(["cell", "cell", "header", "drop-header", "repeat", "row",
                                "encoding", "binary", "cut"]))
    if how in ("cell", "header"):
        i = 0 if how == "header" else draw(st.integers(0, len(lines) - 1))
        sep = "," if "," in lines[i] else "="
        parts = lines[i].split(sep)
        j = draw(st.integers(0, len(parts) - 1))
        parts[j] = draw(st.sampled_from(["nan", "inf", "1_000", "x", "", "1e400", "0x10",
                                         '"', "t", "\ufefft", "é", "1,2", "[" * 40]))
        lines[i] = sep.join(parts)
    elif how == "drop-header":
        lines = lines[1:]
    elif how == "repeat":  # a column named twice, or a row repeated
        lines[0] = lines[0] + "," + lines[0].split(",")[-1] if "," in lines[0] else lines[0]
        lines[1:] = [ln + "," + ln.split(",")[-1] for ln in lines[1:]]
    elif how == "row":
        lines.insert(draw(st.integers(1, len(lines))), draw(st.sampled_from(
            ["1", "1,2,3,4,5", "", "#", "2,2,2", "-1,0,0"])))
    text = "\n".join(lines) + "\n"
    if how == "encoding":
        enc = draw(st.sampled_from(["utf-16", "latin-1-accent", "utf-8-sig", "cp1252"]))
        if enc == "latin-1-accent":
            return text.replace("t", "t\u00e9", 1).encode("latin-1")
        return text.encode(enc)
    if how == "binary":
        return b"\x00\xff\xfe" + text.encode() + b"\x00"
    if how == "cut":
        return text.encode()[: draw(st.integers(0, len(text)))]
    return text.encode()


def file_case(bases: dict[str, bytes]):
    """A strategy: ``(name, mutant bytes)`` for one of the base files."""
    def mutate(name: str):
        m = json_mutant(bases[name]) if name.endswith(".json") else text_mutant(bases[name])
        return m.map(lambda data: (name, data))
    return st.sampled_from(sorted(bases)).flatmap(mutate)


#: special inputs: a FIFO, a symlink to a device or to a FIFO, a symlink loop, a directory
SPECIAL_INPUTS = ["@fifo", "@link-fifo", "@link-chr", "@loop-a", "@res"]
#: options that name an output file or directory, per command (with what they need besides)
OUTPUT_TARGETS = {
    "bounds": ["--json"], "design": ["--out"], "simulate": ["--out", "--html"],
    "compare": ["--out"], "campaign": ["--out"], "play": ["--html"], "reproduce": ["--out"],
}
