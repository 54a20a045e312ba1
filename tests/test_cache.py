"""Bounds are estimated once per arm and options: a second command reuses them from the cache
(keyed by the URDF, the models and the options), says so in one line, and runs bit for bit as a
fresh estimate would."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fixedtime_robot import build_run
from fixedtime_robot.cli import main
from fixedtime_robot.files.cache import cache_dir, read_cached, write_cached
from fixedtime_robot.sim import bounds_cache

TWO_LINK = """<robot name="{name}">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.2"/><mass value="{mass}"/>
    <inertia ixx="0.02" iyy="0.02" izz="0.005" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0 0 0.15"/><mass value="1.0"/>
    <inertia ixx="0.01" iyy="0.01" izz="0.002" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="40" velocity="3"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20"
    velocity="3"/></joint>
</robot>"""


def arm(tmp_path, mass=2.0, name="arm"):
    path = tmp_path / f"{name}.urdf"
    path.write_text(TWO_LINK.format(name=name, mass=mass))
    return path


def test_a_second_run_reuses_the_cached_bounds_and_simulates_bit_for_bit(own_cache, estimates,
                                                                          tmp_path):
    path = arm(tmp_path)
    first = build_run(path, "generic", bound_samples=64, duration=0.2)
    second = build_run(path, "generic", bound_samples=64, duration=0.2)
    assert len(estimates) == 1
    assert first.bounds.to_dict() == second.bounds.to_dict()
    a, b = first.simulate(), second.simulate()
    assert np.array_equal(a.q, b.q) and np.array_equal(a.tau, b.tau)
    files = list((own_cache / "bounds").glob("*.json"))
    assert len(files) == 1 and cache_dir("bounds") == own_cache / "bounds"


@pytest.mark.parametrize("change", [
    dict(bound_samples=128), dict(seed=1), dict(mass_scale=0.9), dict(armature=0.05),
    dict(lock_joints=["j2"]), "urdf"])
def test_the_cache_key_holds_the_urdf_the_models_and_the_options(own_cache, estimates, tmp_path,
                                                                 change):
    path = arm(tmp_path)
    build_run(path, "generic", bound_samples=64)
    if change == "urdf":  # the same file name, other bytes: another arm
        arm(tmp_path, mass=2.5)
        build_run(path, "generic", bound_samples=64)
    else:
        build_run(path, "generic", **{"bound_samples": 64, **change})
    assert len(estimates) == 2


def test_a_second_bounds_command_on_panda_says_in_one_line_that_it_reused_the_cache(
        own_cache, estimates, tmp_path, capsys):
    argv = ["bounds", "panda", "--bound-samples", "64", "--holdout", "0", "--no-progress"]
    assert main([*argv, "--json", str(tmp_path / "a.json")]) == 0
    first = capsys.readouterr().out
    assert main([*argv, "--json", str(tmp_path / "b.json")]) == 0
    second = capsys.readouterr().out
    said = [ln for ln in second.splitlines() if "reused" in ln]
    assert len(estimates) == 1 and "reused" not in first
    assert len(said) == 1 and said[0].startswith("fixedtime-robot: bounds for panda: reused the "
                                                 "estimate cached in ")
    assert str(own_cache / "bounds") in said[0] and "delete the file" in said[0]
    assert json.loads((tmp_path / "a.json").read_text()) == \
        json.loads((tmp_path / "b.json").read_text())


def test_a_second_info_reuses_the_bounds_and_the_inertia_spread(own_cache, estimates, tmp_path,
                                                                monkeypatch, capsys):
    spreads = []
    real = bounds_cache.inertia_spread
    monkeypatch.setattr(bounds_cache, "inertia_spread",
                        lambda *a, **kw: spreads.append(1) or real(*a, **kw))
    argv = ["info", str(arm(tmp_path)), "--bound-samples", "64"]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert main(argv) == 0
    second = capsys.readouterr().out
    assert len(estimates) == 1 and len(spreads) == 1
    assert [ln for ln in second.splitlines() if "reused" not in ln] == first.splitlines()
    assert sum("reused" in ln for ln in second.splitlines()) == 1


def test_an_unwritable_cache_is_skipped_and_the_run_still_builds(tmp_path, monkeypatch,
                                                                  estimates):
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("")
    monkeypatch.setenv("FIXEDTIME_ROBOT_CACHE", str(blocker))
    path = arm(tmp_path)
    a = build_run(path, "generic", bound_samples=64)
    b = build_run(path, "generic", bound_samples=64)
    assert len(estimates) == 2 and a.bounds.to_dict() == b.bounds.to_dict()


def test_a_damaged_or_foreign_cache_file_is_estimated_again(own_cache, estimates, tmp_path):
    path = arm(tmp_path)
    build_run(path, "generic", bound_samples=64)
    (stored,) = (own_cache / "bounds").glob("*.json")
    stored.write_text("{ not json")
    with pytest.warns(UserWarning, match=r"cache entry .* is not valid JSON"):
        build_run(path, "generic", bound_samples=64)
    assert len(estimates) == 2
    key = {"what": "x"}
    entry = write_cached("bounds", key, {"value": 1})
    assert read_cached("bounds", key).doc == {"value": 1}
    stored = json.loads(entry.path.read_text())
    entry.path.write_text(json.dumps({**stored, "key": {"what": "y"}}))
    with pytest.warns(UserWarning, match="stored under another key"):
        assert read_cached("bounds", key) is None  # stored under another key: not this one


def test_meshes_and_bounds_share_the_package_cache_directory(own_cache, tmp_path):
    import trimesh

    from fixedtime_robot.viz.meshes import simplified_mesh

    box = tmp_path / "box.stl"
    trimesh.creation.box((0.1, 0.2, 0.3)).export(box)
    parts = simplified_mesh(box)
    assert cache_dir() == own_cache
    assert parts and all(own_cache / "meshes" in p.path.parents for p in parts)
