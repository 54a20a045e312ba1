"""The stage of the fuzz suite's stored-file, result, section and signal cases
(tests/test_fuzz.py): the pristine caches and reference outputs they are compared with, made
once by the fuzz worker, and the checks of each case's reply."""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
from fuzz_harness import one_line_reply

#: an arm with two visual meshes (a plain STL and a PLY of two colours)
MESH_ARM = """<robot name="meshy">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.2"/><mass value="2.0"/>
    <inertia ixx="0.02" iyy="0.02" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="box.stl"/></geometry></visual></link>
  <link name="l2"><inertial><origin xyz="0 0 0.15"/><mass value="1.0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><geometry><mesh filename="two.ply" scale="0.5 0.5 0.5"/></geometry></visual></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="40" velocity="3"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20"
    velocity="3"/></joint>
</robot>"""
#: the commands whose bounds-cache entries are damaged (``@`` is the stage directory)
CACHE_COMMANDS = {
    "info": ["info", "su2020_2dof", "--bound-samples", "16"],
    "bounds": ["bounds", "su2020_2dof", "--bound-samples", "16", "--holdout", "0",
               "--law", "fixed-tsmc-passivity", "--no-progress", "--json", "@bounds-out.json"],
}


_UUID = re.compile(rb"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
_BLOB = re.compile(r"base64,([A-Za-z0-9+/=]+)")


def page_content(html: bytes) -> tuple[str, list[bytes]]:
    """A playback page as what it shows: the viewer around its scene, and the scene's
    commands (decoded, their random object ids blanked)."""
    text = html.decode()
    return (_BLOB.sub("", text), [_UUID.sub(b"u" * 36, base64.b64decode(b))
                                  for b in _BLOB.findall(text)])


class Stage:
    """What the cases start from, in the directory ``d``."""

    def __init__(self, d: Path) -> None:
        self.d = d
        self.caches: dict = {}  # command -> (pristine cache, entry names, reference stdout)
        self.bounds_json: dict | None = None  # bounds' --json on the pristine cache
        self.mesh_cache: Path | None = None
        self.mesh_page: tuple = ()  # page_content of play --html on the pristine cache
        self.mesh_inputs: list[Path] = []
        self.result: Path | None = None  # the paper's arm's result
        self.controller: Path | None = None  # a controller file for run

    def __repr__(self) -> str:  # what hypothesis prints of a failing case: not the pages
        return f"Stage({str(self.d)!r})"

    def argv(self, argv: list[str]) -> list[str]:
        return [str(self.d / a[1:]) if a.startswith("@") else a for a in argv]


def _kept(stdout: str) -> list[str]:
    """A command's output without its cache notes and the paths they name."""
    return [ln for ln in stdout.splitlines() if "reused the estimate cached in" not in ln]


def _run(worker, argv: list[str], cache: Path, **case) -> dict:
    return worker.run({"kind": "cli", "argv": argv, "env": {"FIXEDTIME_ROBOT_CACHE": str(cache)},
                       **case})


def build_stage(worker, d: Path, controller_json: bytes) -> Stage:
    """The pristine caches (what each command stores on a fresh cache), the mesh arm's result
    and page, the paper's arm's result and a controller file for ``run``."""
    import trimesh

    s = Stage(d)
    for name, argv in CACHE_COMMANDS.items():
        cache = d / f"pristine-{name}"
        reply = _run(worker, s.argv(argv), cache)
        assert reply.get("code") == 0, reply
        names = sorted(p.name for p in (cache / "bounds").glob("*.json"))
        assert names, reply
        s.caches[name] = (cache, names, _kept(reply["stdout"]))
    s.bounds_json = json.loads((d / "bounds-out.json").read_text())
    arm = d / "arm"
    arm.mkdir()
    trimesh.creation.box((0.1, 0.1, 0.4)).export(arm / "box.stl")
    two = trimesh.creation.icosphere(subdivisions=1)
    colours = np.zeros((len(two.faces), 4), np.uint8)
    colours[: len(two.faces) // 2] = [200, 30, 30, 255]
    colours[len(two.faces) // 2:] = [30, 30, 200, 255]
    two.visual.face_colors = colours
    two.export(arm / "two.ply")
    (arm / "arm.urdf").write_text(MESH_ARM)
    reply = _run(worker, ["simulate", str(arm / "arm.urdf"), "--duration", "0.05",
                          "--no-plot", "--bound-samples", "16", "--out", str(d / "mesh-res")],
                 d / "scratch-cache")
    assert reply.get("code") in (0, 1), reply
    s.mesh_cache = d / "pristine-meshes"
    pages = []
    for _ in range(2):  # made, then from the cache: the same page
        reply = _run(worker, ["play", str(d / "mesh-res"), "--html", str(d / "page.html")],
                     s.mesh_cache)
        assert reply.get("code") == 0 and "warning" not in reply["stderr"], reply
        pages.append(page_content((d / "page.html").read_bytes()))
    assert pages[0] == pages[1]
    s.mesh_page = pages[0]
    assert len(entries(s.mesh_cache)) == 2
    s.mesh_inputs = [arm, d / "mesh-res" / "result.npz", d / "mesh-res" / "result.json"]
    reply = _run(worker, ["simulate", "su2020_2dof", "--scenario", "paper-B", "--duration",
                          "0.2", "--no-plot", "--out", str(d / "res0")], d / "scratch-cache")
    assert reply.get("code") in (0, 1), reply
    s.result = d / "res0"
    s.controller = d / "run.json"
    s.controller.write_bytes(controller_json)
    return s


def entries(cache: Path) -> list[Path]:
    """The entries of a mesh cache."""
    return sorted(p for p in (cache / "meshes").iterdir() if not p.name.startswith("."))


def fresh(pristine: Path, where: Path) -> Path:
    """A copy of ``pristine`` at ``where`` (what was there removed)."""
    if os.path.lexists(where):
        shutil.rmtree(where)
    shutil.copytree(pristine, where, symlinks=True)
    return where


# ----------------------------------------------------------------------------- checks
def check_cache_reply(reply: dict, stage: Stage, command: str, entry: Path,
                      intact: bool | None) -> None:
    """The command ran (exit 0) with the reference output: an intact entry reused, a damaged
    one ignored in one line naming it, and estimated again (the same output)."""
    err = one_line_reply(reply, (0,))
    notes = [ln for ln in err if "cache entry" in ln]
    said = [ln for ln in notes if str(entry) in ln]
    assert notes == said, reply  # no other entry was refused
    if intact is True:
        assert not said, reply
    elif intact is False:
        assert len(said) == 1 and "computing it again" in said[0] and \
            said[0].startswith("fixedtime-robot: warning: "), reply
    assert _kept(reply["stdout"]) == stage.caches[command][2], reply  # never a tampered value
    if command == "bounds":
        assert json.loads((stage.d / "bounds-out.json").read_text()) == stage.bounds_json


def check_mesh_reply(reply: dict, stage: Stage, page: Path, root: Path, secret: Path,
                     intact: bool | None) -> None:
    """The same page as from the pristine cache; an intact entry reused, a damaged one said
    in one line; the secret outside the entry never opened."""
    err = one_line_reply(reply, (0,))
    said = [ln for ln in err if "mesh cache entry" in ln]
    assert len(err) == len(said), reply
    if intact is True:
        assert not said, reply
    elif intact is False:
        assert len(said) == 1 and str(root) in said[0] and "ignored" in said[0], reply
    shown = page_content(page.read_bytes())
    assert shown == stage.mesh_page, "a page unlike the pristine cache's"
    assert not any(b"secret" in blob for blob in shown[1]), "a file outside the entry shown"
    opened = {os.path.realpath(p) for p in reply["opened"]}
    assert os.path.realpath(secret) not in opened, "read a file outside the entry"


def check_play_reply(reply: dict, page: Path) -> None:
    """One line and exit 2 (and no page), or a page."""
    one_line_reply(reply, (0, 2))
    if reply["code"] == 2:
        assert not page.exists(), reply
    else:
        assert page.stat().st_size > 0 and "wrote " in reply["stdout"], reply
