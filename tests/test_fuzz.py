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
"""

from __future__ import annotations

import json
import selectors
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import fuzz_surfaces
import pytest
from fuzz_inputs import (
    READERS,
    SPECIAL_INPUTS,
    base_documents,
    file_case,
    make_special_nodes,
    nodes_replaced,
)
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

#: an at-scale check (about 2 minutes): left out of the README's quick command
pytestmark = pytest.mark.slow

WORKER = Path(__file__).with_name("fuzz_worker.py")
CASE_TIMEOUT = 30.0  # [s] a case slower than this is a hang


class Worker:
    """One interpreter that runs cases until it dies; restarted on demand."""

    def __init__(self) -> None:
        self.proc: subprocess.Popen | None = None
        self.log = tempfile.TemporaryFile()
        self.restarts = 0  # crashes and hangs: the next case starts a new worker
        self.cases = 0
        self.files = 0  # cases that carry an input file
        self.kinds: dict[str, int] = {}

    def _start(self) -> None:
        self.proc = subprocess.Popen([sys.executable, str(WORKER)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, stderr=self.log, text=True,
                                     bufsize=1)
        assert json.loads(self._read(60.0) or "{}").get("ready"), "fuzz worker did not start"

    def _read(self, timeout: float) -> str | None:
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        ready = sel.select(timeout)
        sel.close()
        return self.proc.stdout.readline() if ready else None

    def stop(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait()
            self.proc = None

    def run(self, case: dict) -> dict:
        if self.proc is not None and self.proc.poll() is not None:
            self.proc = None
        if self.proc is None:
            self._start()
        self.cases += 1
        self.kinds[case["kind"]] = self.kinds.get(case["kind"], 0) + 1
        self.files += case.get("sort") == "file"
        self.proc.stdin.write(json.dumps(case) + "\n")
        self.proc.stdin.flush()
        line = self._read(CASE_TIMEOUT)
        if line is None:
            self.stop()
            self.restarts += 1
            return {"outcome": "hang"}
        if not line:
            code = self.proc.wait()
            self.proc = None
            self.restarts += 1
            return {"outcome": "crash", "traceback": f"worker died with exit code {code}"}
        return json.loads(line)


@pytest.fixture(scope="module")
def worker():
    w = Worker()
    yield w
    w.stop()


# ----------------------------------------------------------------------------- URDFs
BASE = """<?xml version="1.0"?>
<robot name="fuzz">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="2"/>
    <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0 0 0.05" rpy="0 0 0"/><mass value="0.5"/>
    <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.002"/></inertial></link>
  <link name="tool"><inertial><origin xyz="0 0 0.02" rpy="0 0 0"/><mass value="0.2"/>
    <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="50" velocity="3"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit effort="30" velocity="3"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.3" effort="100" velocity="1"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="l3"/><child link="tool"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/></joint>
</robot>
"""
LINKS = ["base", "l1", "l2", "l3", "tool"]
JOINTS = ["j1", "j2", "j3", "tool_joint"]

# (element path below a link or joint, attribute)
VALUE_SITES = [
    ("link", "inertial/mass", "value"), ("link", "inertial/origin", "xyz"),
    ("link", "inertial/origin", "rpy"),
    *[("link", "inertial/inertia", k) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")],
    ("joint", "origin", "xyz"), ("joint", "origin", "rpy"), ("joint", "axis", "xyz"),
    *[("joint", "limit", k) for k in ("lower", "upper", "effort", "velocity")],
]
NUMBERS = ["nan", "-nan", "inf", "-inf", "-1", "0", "-0", "1e12", "1e-12", "1e309", "-1e12",
           "heavy", "", " ", "1 2", "1 2 3 4", "0 0 0", "1,2,3", "0x10", "1e", "+5", "3.5",
           "1_000", " 2 ", "2abc", "1e300", "1e200", "down", "0 -9.81", "0 0 nan"]
value = st.one_of(st.sampled_from(NUMBERS),
                  st.floats(allow_nan=True, allow_infinity=True).map(repr),
                  st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3)
                  .map(lambda v: " ".join(map(repr, v))))

LINK_PARTS = ["whole", "inertial", "inertial/mass", "inertial/inertia", "inertial/origin"]
JOINT_PARTS = ["whole", "origin", "axis", "limit", "parent", "child"]
JOINT_TYPES = ["floating", "planar", "fixed", "bogus", "continuous", "prismatic", "revolute", ""]


def find(root: ET.Element, kind: str, name: str) -> ET.Element | None:
    return next((e for e in root.findall(kind) if e.get("name") == name), None)


@st.composite
def mutation(draw) -> tuple:
    kind = draw(st.sampled_from(["value", "value", "value", "remove", "structure", "raw",
                                 "extension"]))
    if kind == "extension":  # fixedtime:gravity, drake:rotor_inertia and drake:gear_ratio
        return ("extension", draw(st.sampled_from(["gravity", "rotor", "gear"])),
                draw(st.sampled_from(JOINTS[:3])), draw(value))
    if kind == "value":
        site = draw(st.sampled_from(VALUE_SITES))
        owner = draw(st.sampled_from(LINKS[1:] if site[0] == "link" else JOINTS))
        return ("value", site, owner, draw(value))
    if kind == "remove":
        owner = draw(st.sampled_from(LINKS + JOINTS))
        return ("remove", owner, draw(st.sampled_from(
            LINK_PARTS if owner in LINKS else JOINT_PARTS)))
    if kind == "structure":
        what = draw(st.sampled_from(["loop", "type", "mimic", "dup-link", "dup-joint",
                                     "dangling", "second-root", "self", "root-tag"]))
        return ("structure", what, draw(st.sampled_from(LINKS)), draw(st.sampled_from(JOINTS)),
                draw(st.sampled_from(JOINT_TYPES)))
    return ("raw", draw(st.integers(0, len(BASE))), draw(st.sampled_from(["cut", "junk"])))


def apply(mutations: list[tuple]) -> str:
    root = ET.fromstring(BASE.split("?>", 1)[1])
    raw = None
    for m in mutations:
        if m[0] == "value":
            (owner_kind, sub, attr), owner, v = m[1], m[2], m[3]
            el = find(root, owner_kind, owner)
            target = el.find(sub) if el is not None else None
            if target is None and el is not None:
                target = ET.SubElement(el, sub.split("/")[-1]) if "/" not in sub else None
            if target is not None:
                target.set(attr, v)
        elif m[0] == "remove":
            el = find(root, "link", m[1]) or find(root, "joint", m[1])
            if el is None:
                continue
            if m[2] == "whole":
                root.remove(el)
                continue
            parent_path, _, leaf = m[2].rpartition("/")
            holder = el.find(parent_path) if parent_path else el
            child = holder.find(leaf) if holder is not None else None
            if child is not None:
                holder.remove(child)
        elif m[0] == "extension":
            add_extension(root, *m[1:])
        elif m[0] == "structure":
            what, link, joint, jtype = m[1:]
            j = find(root, "joint", joint)
            if what == "loop":
                ET.SubElement(root, "joint", name="loop", type="revolute").extend([
                    ET.Element("parent", link="tool"), ET.Element("child", link=link),
                    ET.Element("axis", xyz="1 0 0"),
                    ET.Element("limit", lower="-1", upper="1", effort="1", velocity="1")])
            elif what == "type" and j is not None:
                j.set("type", jtype)
            elif what == "mimic" and j is not None:
                ET.SubElement(j, "mimic", joint="j1", multiplier="1")
            elif what == "dup-link":
                root.append(ET.fromstring(f'<link name="{link}"/>'))
            elif what == "dup-joint" and j is not None:
                root.append(ET.fromstring(ET.tostring(j)))
            elif what == "dangling" and j is not None:
                j.find("child").set("link", "nowhere") if j.find("child") is not None else None
            elif what == "second-root":
                root.append(ET.fromstring('<link name="orphan"><inertial><mass value="1"/>'
                                          '<inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" '
                                          'izz="1"/></inertial></link>'))
            elif what == "self" and j is not None and j.find("child") is not None:
                j.find("child").set("link", j.find("parent").get("link"))
            elif what == "root-tag":
                root.tag = "robots"
        else:
            raw = m
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")
    if raw is not None:
        pos = raw[1] % max(len(text), 1)
        text = text[:pos] if raw[2] == "cut" else text[:pos] + "<<&junk>" + text[pos:]
    return text


def add_extension(root: ET.Element, what: str, joint: str, v: str) -> None:
    """An extension element with the value ``v``: gravity, or a transmission's rotor inertia
    (with a sound gear ratio) or gear ratio (with a sound rotor inertia)."""
    if what == "gravity":
        ET.SubElement(root, "{urn:fixedtime-robot}gravity", xyz=v)
        return
    tr = ET.SubElement(root, "transmission", name=f"t_{joint}")
    ET.SubElement(tr, "joint", name=joint)
    act = ET.SubElement(tr, "actuator", name=f"m_{joint}")
    ET.SubElement(act, "{http://drake.mit.edu}rotor_inertia",
                  value=v if what == "rotor" else "1e-4")
    ET.SubElement(act, "{http://drake.mit.edu}gear_ratio", value=v if what == "gear" else "50")


def check_urdf_reply(reply: dict, text: str) -> None:
    assert reply["outcome"] in ("error", "model"), (reply, text)
    if reply["outcome"] == "error":
        assert reply["message"].strip() and "\n" not in reply["message"].strip(), reply
    else:
        assert reply["valid"], (reply["why"], text)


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


RUN_BAD = [
    ("--gain", ["K0=abc", "K0=nan", "K0=inf", "K0=-1", "K0=5 4", "alpha=2", "alpha=nan",
                "beta=0", "k=-1", "K1=1e400", "phi=-1", "phi=wide", "delta=-1", "K0=1,,x",
                "K0", "=5"]),
    ("--q0", ["a,b", "nan,nan", "inf,0", "1", "1,2,3", "", ",", "1e400,0"]),
    ("--dt", ["0", "-1", "nan", "inf", "x", ""]),
    ("--substeps", ["0", "-1", "1.5", "x"]),
    ("--duration", ["0", "-1", "nan", "inf", "1e9", "x"]),
    ("--max-error", ["-1", "0", "nan", "-inf", "x"]),
    ("--mass-scale", ["0", "-1", "nan", "inf"]),
    ("--mass-uncertainty", ["1.5", "-0.1", "nan", "inf", "x"]),
    ("--scenario", ["paper-Z", "x", ""]),
    ("--bounds", ["/no/such.json", "@list.json", "@null.json", "@file"]),
    ("--armature", ["x", "-1", "nan", "1,2,3", "inf"]),
    ("--lock", ["nojoint", ""]),
    ("--phi", ["wide", "-1", "nan", "inf"]),
    ("--seed", ["x", "1.5", "-1"]),
    ("--bogus", ["1"]),
    ("--substeps", ["1000000000", "10001"]),
    ("--lock", [["joint1", "--lock", "joint1"]]),
    ("--disturbance", ["constant:nan", "constant:inf", "constant:1e400", "sine:nan,3",
                       "sine:1,1e400", "constant:", "@pipe.csv", "@zero.csv", "@link-fifo"]),
    ("--controller-file", [*SPECIAL_INPUTS, "@pipe.json", "@zero.json",
                           ["@controller.json", "--dt", "0.002"],
                           ["@controller.json", "--gain", "K0=3"],
                           ["@controller.json", "--phi", "0.1"],
                           ["@controller.json", "--mass-scale", "0.9"]]),
    ("--bounds", ["@pipe.json", "@zero.json", "@link-chr", "@loop-a", "@res"]),
    ("--realism", ["@pipe.json", "@pipe.toml", "@zero.json", "@zero.toml"]),
    ("--reference", ["@pipe.csv", "@zero.csv", "@link-fifo", "@loop-a", "@res"]),
    ("--realism-set", ["delay=abc", "delay=-1", "delay=1e300", "dac_bits=x", "viscous=nan",
                       "velocity=3", "bogus=1", "x"]),
]
#: output targets that are not results: each must be refused, and still be what it was
SPECIALS_OUT = ["@fifo", "@chr", "@link-chr", "@link-fifo", "@loop-a"]
BAD = {
    "simulate": [*RUN_BAD, ("--law", ["pid", "x", "", ["tsmc", "--controller-file",
                                                        "@controller.json"]]),
                 ("--out", ["@file", *SPECIALS_OUT]), ("--html", SPECIALS_OUT)],
    "compare": [*RUN_BAD, ("--laws", ["pid", "fixed-tsmc,x"]),
                ("--out", ["@file", *SPECIALS_OUT])],
    "design": [("--out", SPECIALS_OUT), ("--T", ["0", "-1", "nan", "x"]),
               ("--controller-file", SPECIAL_INPUTS), ("--lock", [["joint1", "--lock",
                                                                   "joint1"]])],
    "bounds": [("--bound-samples", ["0", "-1", "x"]), ("--holdout", ["-1", "x"]),
               ("--margin", ["-1", "nan", "inf"]), ("--disturbance-bound", ["-1", "nan"]),
               ("--gain", ["foo=2", "K0=abc", "n=3", "K0=5 4", "auto=1"]),
               ("--json", ["@res", *SPECIALS_OUT]), ("--mass-uncertainty", ["1.5", "nan"]),
               ("--preconditioner", ["x"]), ("--controller-file", SPECIAL_INPUTS)],
    "info": [("--bound-samples", ["0", "-5", "x"]), ("--armature", ["x", "-1"]),
             ("--lock", ["no", ["joint1", "--lock", "joint1"]]), ("--seed", ["-1"])],
    "play": [("--fps", ["0", "-1", "nan", "1000", "x"]), ("--seconds", ["0", "-1", "nan"]),
             ("--meshes", ["x"]), ("--html", ["@res", *SPECIALS_OUT]),
             ("--controller-file", SPECIAL_INPUTS)],
    "campaign": [("--error-scales", ["nan", "inf", "-1", "0", "x", "", "1,,nan"]),
                 ("--initial-conditions", ["0"]), ("--hold", ["-1", "nan"]),
                 ("--workers", ["0", "-1", "100000"]),
                 ("--chunk", ["0"]), ("--duration", ["0", "nan"]), ("--dt", ["0", "inf"]),
                 ("--saturation", ["x"]), ("--scheduler", ["tcp://127.0.0.1:9", "nonsense"]),
                 ("--laws", ["pid", ""]), ("--out", ["@file", *SPECIALS_OUT]),
                 ("--scenario", ["x"])],
    "reproduce": [("--out", SPECIALS_OUT), ("--realism", ["@pipe.json", "x"])],
}
BASE_ARGS = {
    "simulate": ["--duration", "0.01", "--no-plot"],
    "compare": ["--duration", "0.01"],
    "bounds": ["--bound-samples", "64", "--holdout", "0"],
    "info": ["--bound-samples", "16"],
    "play": [],
    "campaign": ["--initial-conditions", "2", "--duration", "0.05", "--error-scales", "1",
                 "--laws", "fixed-tsmc", "--saturation", "off", "--workers", "1",
                 "--no-progress"],
    "design": ["--T", "5", "--bound-samples", "64", "--out", "@design.json"],
    "reproduce": [],
}
robot_names = st.one_of(st.sampled_from(["/no/such.urdf", "@bad.urdf", "@res", "@file",
                                         "@pipe.urdf", "@zero.urdf", "@loop-a", "@fifo"]),
                        st.text(st.characters(blacklist_categories=("Cs",),
                                              blacklist_characters="\x00/"), max_size=12)
                        .map(lambda t: f"nobot-{t}"))


@st.composite
def bad_argv(draw, d: Path) -> list[str]:
    cmd = draw(st.sampled_from(sorted(BAD)))
    base = list(BASE_ARGS[cmd])
    if cmd == "play":
        head = [str(d / "nothing-here") if draw(st.booleans()) else str(d / "res")]
    else:
        head = [] if cmd == "reproduce" else ["su2020_2dof"]
    if cmd not in ("play", "reproduce") and draw(st.integers(0, 5)) == 0:
        head = [draw(robot_names)]  # a bad robot, with otherwise good options
        bad = []
    else:
        flag, values = draw(st.sampled_from(BAD[cmd]))
        v = draw(st.sampled_from(values))
        bad = [flag, *(v if isinstance(v, list) else [v])]
        if flag in base:  # argparse keeps the last value: drop the good one
            i = base.index(flag)
            del base[i:i + 2]
    if cmd in ("simulate", "compare", "campaign") and "--out" not in bad:
        base += ["--out", str(d / "out")]
    if cmd == "bounds" and "--json" not in bad:
        base += ["--json", str(d / "b.json")]
    if cmd == "play" and "--html" not in bad and head[0].endswith("res"):
        bad = bad or ["--fps", "0"]
    argv = [cmd, *head, *base, *bad]
    return [str(d / a[1:]) if a.startswith("@") else a for a in argv]


def check_cli_reply(reply: dict, argv: list[str]) -> None:
    assert reply["outcome"] == "exit", (reply, argv)
    err = reply["stderr"].strip().splitlines()
    assert reply["code"] == 2, (reply, argv)
    assert "Traceback" not in reply["stderr"], (reply, argv)
    errors = [ln for ln in err if ln.startswith("fixedtime-robot: error: ")]
    assert len(errors) == 1 and all(ln.startswith("fixedtime-robot: ") for ln in err), \
        (reply, argv)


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


def test_the_fuzz_ran_50_cases_or_more_on_each_of_issue_34s_surfaces():
    # runs last in this module: counts the cases of the tests above, 0 tracebacks and hangs
    if not SURFACES:
        pytest.skip("selected without the surface fuzz tests above")
    print(f"cases per surface: {SURFACES}")  # shown with -s / -rP
    for surface in ("numeric options", "disturbance specs", "realism settings", "CSV cells",
                    "Dask addresses", "playback requests"):
        assert SURFACES.get(surface, 0) >= 50, SURFACES
