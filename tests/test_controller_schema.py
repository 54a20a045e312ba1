"""One schema for the controller file, every section (issue 34, item 4); no silent
reinterpretation of a joint CSV or of options beside a controller file (item 5); and a
controller file that remembers the arm as it was built (issue 32, item 5)."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from fixedtime_robot import build_run
from fixedtime_robot.cli import main
from fixedtime_robot.controllers.controller_file import (
    ControllerFile,
    FingerprintMismatchError,
    model_fingerprint,
    urdf_fingerprint,
)
from fixedtime_robot.exceptions import FixedTimeRobotError, InvalidArgumentError
from fixedtime_robot.sim.scenarios import SCENARIOS
from tests.fuzz_inputs import base_documents
from tests.test_input_files import one_line  # the one error line of a refused command

GIVEN = {"m1": 0.1, "m2": 10.0, "b0": 10.0, "b1": 1.0, "b2": 1.0}
#: a design section as `design --realism lab` writes it (the keys the schema checks)
DESIGN = {"target_T": 5.0, "max_initial_error": 1.0, "band": 0.01, "T_verified": 1.4,
          "T_cert": 4.98, "T_cert_premise_held": False, "target_met_by": "T_verified",
          "velocity_filter": 25.0,
          "friction_compensation": {"viscous": 0.4, "coulomb": 0.8,
                                    "adaptation": {"time": 0.5, "error": 0.005, "range": 0.5,
                                                   "speeds": [0.66, 0.47]}}}


@pytest.fixture(scope="module")
def base():
    doc = json.loads(base_documents()["controller.json"])
    doc["design"] = json.loads(json.dumps(DESIGN))
    return doc


def write(tmp_path, doc, name="cf.json"):
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return p


def edited(doc, dotted, value):
    doc = json.loads(json.dumps(doc))
    *head, last = dotted.split(".")
    node = doc
    for k in head:
        node = node[k]
    if value is KeyError:
        del node[last]
    else:
        node[last] = value
    return doc


def test_the_base_file_with_every_section_loads_and_runs(tmp_path, base):
    cf = ControllerFile.load(write(tmp_path, base))
    assert cf.design["band"] == 0.01
    run = build_run("su2020_2dof", controller_file=cf, duration=0.01)
    assert run.meta["band"]["value"] == 0.01


@pytest.mark.parametrize("key, value, says", [
    # friction_compensation: present, numbers >= 0, the right length; true is not 1
    ("design.friction_compensation.coulomb", KeyError, r"friction_compensation\.coulomb is "
     r"missing"),
    ("design.friction_compensation.viscous", KeyError, r"viscous is missing"),
    ("design.friction_compensation", [0.4, 0.8], r"friction_compensation must be an object"),
    ("design.friction_compensation", "lab", r"friction_compensation must be an object"),
    ("design.friction_compensation", 1, r"friction_compensation must be an object"),
    ("design.friction_compensation.viscous", True, r"viscous must be a finite number >= 0, "
     r"or a list of them, one per joint, got True"),
    ("design.friction_compensation.coulomb", -0.8, r"coulomb must be"),
    ("design.friction_compensation.coulomb", [0.8, 0.8, 0.8], r"coulomb has 3 values, "
     r"armature 2"),
    ("design.friction_compensation.adaptation.range", 2, r"adaptation\.range must be"),
    # band, velocity_filter, T_verified: a string, a list, null, out of range
    ("design.band", "x", r"design\.band must be a band > 0 \[rad\], got 'x'"),
    ("design.band", [0.01], r"design\.band must be"),
    ("design.band", None, r"design\.band must be"),
    ("design.band", 0, r"design\.band must be"),
    ("design.band", 1e300, r"design\.band must be in \(0, 1\] rad \(the error bound, "
     r"design\.max_initial_error\), got 1e\+300"),
    ("design.velocity_filter", "x", r"velocity_filter must be a cut-off > 0"),
    ("design.velocity_filter", None, r"velocity_filter must be"),
    ("design.velocity_filter", 600.0, r"velocity_filter must be below Nyquist, 500 Hz at "
     r"dt = 0.001 s, got 600 Hz"),
    ("design.velocity_filter", [25.0], r"velocity_filter has 1 values, armature 2"),
    ("design.T_verified", "x", r"T_verified must be a finite time > 0 \[s\] \(or no key\)"),
    ("design.T_verified", [1.4], r"T_verified must be"),
    ("design.T_verified", None, r"T_verified must be"),
    ("design.T_verified", -1.0, r"T_verified must be"),
    ("design.envelope", {"name": "franka", "error_bound": "x"},
     r"design\.envelope\.error_bound must be a finite number > 0 or null"),
    ("design.envelope", {"name": "franka", "error_bound": 0.5, "reach": 1},
     r"unknown key design\.envelope\.reach"),
    ("design.envelope", {"name": "franka", "error_bound": 0.005},
     r"design\.band must be in \(0, 0\.005\] rad \(the error bound, "
     r"design\.envelope\.error_bound\), got 0\.01"),
    # the rest of the file
    ("armature", [0.0, 0.0, 0.0], r"speeds has 2 values, armature 3 \(one per joint\)"),
    ("urdf_sha256", None, r"urdf_sha256 must be .*got null; a null fingerprint would skip "
     r"the URDF check"),
    ("theorem1.T", "x", r"theorem1\.T must be"),
    ("nominal.mass_scale", 0, r"nominal\.mass_scale must be"),
    ("bounds.m3", 1.0, r"unknown key bounds\.m3"),
    ("design.bandd", 0.01, r"unknown key design\.bandd; the keys of design are "),
    ("colour", "red", r"unknown key colour; the keys here are format, law, "),
    ("arm", {"source": "path", "joints": ["joint1", "joint2"], "locked_joints": "joint2",
             "armature_source": "urdf"}, r"arm\.locked_joints must be"),
    ("arm", {"source": "path"}, r"arm\.joints is missing"),
])
def test_every_section_of_a_controller_file_is_checked_in_one_line(tmp_path, base, key, value,
                                                                    says):
    p = write(tmp_path, edited(base, key, value))
    with pytest.raises(InvalidArgumentError, match=says) as exc:
        ControllerFile.load(p)
    assert "\n" not in str(exc.value) and str(p) in str(exc.value)


def test_a_damaged_realism_in_the_design_is_one_line_naming_it(tmp_path, base):
    doc = edited(base, "design.realism", {"delay": -3})
    with pytest.raises(InvalidArgumentError, match=r"^controller file: design\.realism: "):
        build_run("su2020_2dof", controller_file=write(tmp_path, doc), duration=0.01)


def test_an_armature_of_the_wrong_length_is_refused_naming_the_joints(tmp_path, base):
    doc = edited(edited(base, "armature", [0.0, 0.0, 0.0]), "design", {})
    with pytest.raises(FingerprintMismatchError, match=r"designed for 3 movable joints, "
                       r"su2020_2dof moves 2 here \(joint1, joint2; locked: no joint\)"):
        build_run("su2020_2dof", controller_file=write(tmp_path, doc))


@pytest.mark.parametrize("key, value", [
    ("design.friction_compensation", "lab"), ("design.band", 1e300),
    ("design.velocity_filter", [1, 2, 3]), ("design.T_verified", None),
    ("urdf_sha256", None), ("design.friction_compensation.viscous", True),
])
def test_a_damaged_section_on_the_command_line_is_exit_2_in_one_line(tmp_path, base, capsys,
                                                                     key, value):
    p = write(tmp_path, edited(base, key, value))
    assert main(["simulate", "su2020_2dof", "--controller-file", str(p), "--duration", "0.01",
                 "--no-plot", "--out", str(tmp_path / "o")]) == 2
    assert f"controller file {p}" in one_line(capsys)


def test_a_gain_given_as_null_where_the_law_needs_a_number_is_named(tmp_path, base, capsys):
    gain = next(k for k, v in base["gains"].items() if isinstance(v, float))
    p = write(tmp_path, edited(base, f"gains.{gain}", None))
    assert main(["simulate", "su2020_2dof", "--controller-file", str(p), "--duration", "0.01",
                 "--no-plot", "--out", str(tmp_path / "o")]) == 2
    assert f"given null: {gain} (give a number)" in one_line(capsys)


@pytest.mark.parametrize("name", ["cf.json", "cf_lab.json", "cf_ct.json"])
@pytest.mark.slow
def test_what_design_writes_is_in_the_schema(tmp_path, name):
    """Every key `design` writes (the fixed-time law, with a profile, a baseline) loads."""
    extra = {"cf.json": [], "cf_lab.json": ["--realism", "lab"],
             "cf_ct.json": ["--law", "computed-torque"]}[name]
    out = tmp_path / name
    done = subprocess.run([sys.executable, "-m", "fixedtime_robot", "design", "su2020_2dof",
                           "--T", "5", *extra, "--verify-samples", "20", "--bound-samples",
                           "512", "--out", str(out), "--no-progress"],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    assert ControllerFile.load(out).arm == {}  # the default arm: nothing to remember


@pytest.mark.slow
def test_a_design_with_a_lock_and_an_armature_is_run_by_simulate_with_no_option_repeated(
        tmp_path):
    out = tmp_path / "cf.json"
    done = subprocess.run([sys.executable, "-m", "fixedtime_robot", "design", "su2020_2dof",
                           "--T", "5", "--lock", "joint2", "--armature", "0.05", "--scenario",
                           "generic", "--out", str(out), "--no-progress"],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    cf = ControllerFile.load(out)
    assert cf.arm == {"source": "fixedtime-robot", "joints": ["joint1"],
                      "locked_joints": ["joint2"], "armature_source": "argument"}
    assert main(["simulate", "su2020_2dof", "--controller-file", str(out), "--duration", "0.2",
                 "--no-plot", "--out", str(tmp_path / "sim")]) == 0


# ----------------------------------------------------------------------------- item 5
def csv(tmp_path, header, rows, name="ref.csv"):
    p = tmp_path / name
    p.write_text(header + "\n" + "\n".join(rows) + "\n")
    return p


ROWS = ["0,1.0,1.5", "0.5,1.2,1.3", "1,1.1,1.4"]


def test_a_joint_csv_with_a_column_that_names_no_joint_is_refused_naming_it(tmp_path,
                                                                            capsys):
    p = csv(tmp_path, "t,joint2,bar", ROWS)
    with pytest.raises(InvalidArgumentError, match=r"columns must name su2020_2dof's joints "
                       r"\(joint1, joint2\).*unknown columns \['bar'\], missing "
                       r"\['joint1'\]"):
        build_run("su2020_2dof", reference=p, bounds=GIVEN)
    assert main(["simulate", "su2020_2dof", "--reference", str(p), "--no-plot", "--out",
                 str(tmp_path / "o")]) == 2
    assert "unknown columns ['bar']" in one_line(capsys)


def test_a_permuted_joint_csv_is_matched_by_name(tmp_path):
    p = csv(tmp_path, "t,joint2,joint1", ROWS)
    run = build_run("su2020_2dof", reference=p, bounds=GIVEN)
    np.testing.assert_allclose(run.reference(np.array([0.0, 1.0])).q, [[1.5, 1.0], [1.4, 1.1]],
                               atol=1e-12)


def test_a_joint_csv_naming_a_subset_holds_the_others_and_says_so(tmp_path, capsys):
    p = csv(tmp_path, "t,joint2", ["0,1.5", "0.5,1.3", "1,1.4"])
    with pytest.warns(UserWarning, match=r"names 1 of su2020_2dof's 2 joints; the others are "
                      r"held at their start: joint1 = 0\.1 rad \(q0\)"):
        run = build_run("su2020_2dof", reference=p, bounds=GIVEN, q0=[0.1, 1.6])
    q = run.reference(np.linspace(0, 1, 5)).q
    np.testing.assert_allclose(q[:, 0], 0.1)
    np.testing.assert_allclose(q[[0, -1], 1], [1.5, 1.4])
    assert main(["simulate", "su2020_2dof", "--reference", str(p), "--no-plot", "--out",
                 str(tmp_path / "o")]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the others are held at their start: joint1 = " in err[0]


def test_bounds_beside_a_controller_file_are_refused_as_law_is(tmp_path, base, capsys):
    cf = write(tmp_path, base)
    bounds = tmp_path / "b.json"
    bounds.write_bytes(base_documents()["bounds.json"])
    for given in (str(bounds), "auto", "paper"):
        assert main(["simulate", "su2020_2dof", "--controller-file", str(cf), "--bounds", given,
                     "--no-plot", "--out", str(tmp_path / "o")]) == 2
        assert re.search(rf"fixes the bounds \(b0 = .*\).*; drop --bounds {re.escape(given)}",
                         one_line(capsys))
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- issue 32, 5
def design_file(tmp_path, **arm) -> ControllerFile:
    """A controller file made as `design` makes it, on the arm built with ``arm``."""
    run = build_run("su2020_2dof", "generic", "fixed-tsmc", bounds=GIVEN, **arm)
    cf = ControllerFile(law="fixed-tsmc", gains=dict(SCENARIOS["generic"].controllers.get(
        "fixed-tsmc", {})), bounds=run.bounds.to_dict(), nominal=dict(run.meta["nominal"]),
        robot="su2020_2dof", scenario="generic", armature=run.robot.armature.tolist(),
        urdf_sha256=urdf_fingerprint(run.robot.urdf_path),
        nominal_sha256=model_fingerprint(run.nominal), dt=1e-3, source="su2020_2dof")
    path = tmp_path / "designed.json"
    cf.save(path)
    return ControllerFile.load(path)


def test_a_design_with_a_lock_runs_later_without_repeating_it(tmp_path, capsys):
    cf = design_file(tmp_path, lock_joints=["joint2"])
    assert cf.arm["locked_joints"] == ["joint2"] and cf.arm["joints"] == ["joint1"]
    run = build_run("su2020_2dof", controller_file=tmp_path / "designed.json", duration=0.05)
    assert run.robot.locked_joints == ("joint2",) and run.robot.n == 1
    assert main(["simulate", "su2020_2dof", "--controller-file",
                 str(tmp_path / "designed.json"), "--duration", "0.05", "--no-plot", "--out",
                 str(tmp_path / "o")]) == 0


def test_the_own_loop_controller_rebuilds_the_arm_of_the_file(tmp_path):
    from fixedtime_robot.sim.loop import load_controller

    design_file(tmp_path, lock_joints=["joint2"], armature=0.05)
    ctrl = load_controller(tmp_path / "designed.json")
    assert ctrl.robot.locked_joints == ("joint2",)
    np.testing.assert_allclose(ctrl.robot.armature, [0.05])


def test_another_lock_beside_the_file_names_the_lock_not_the_armature(tmp_path, capsys):
    design_file(tmp_path, lock_joints=["joint2"])
    path = tmp_path / "designed.json"
    with pytest.raises(FingerprintMismatchError, match=r"designed with joint2 locked, this run "
                       r"locks no joint: drop --lock"):
        build_run("su2020_2dof", controller_file=path, lock_joints=[])
    assert main(["simulate", "su2020_2dof", "--controller-file", str(path), "--lock", "joint1",
                 "--no-plot", "--out", str(tmp_path / "o")]) == 2
    line = one_line(capsys)
    assert "designed with joint2 locked, this run locks joint1" in line
    assert "--armature" not in line


def test_a_file_without_its_locks_names_the_joints_not_the_armature(tmp_path):
    """A file written before it kept its arm: the mismatch still names the joints."""
    design_file(tmp_path, lock_joints=["joint2"])
    path = tmp_path / "designed.json"
    doc = json.loads(path.read_text())
    del doc["arm"]
    path.write_text(json.dumps(doc))
    with pytest.raises(FingerprintMismatchError, match=r"designed for 1 movable joints, "
                       r"su2020_2dof moves 2 here \(joint1, joint2; locked: no joint\): give "
                       r"the design's --lock"):
        build_run("su2020_2dof", controller_file=path)
    assert build_run("su2020_2dof", controller_file=path, lock_joints=["joint2"]).robot.n == 1


def test_a_design_with_an_armature_runs_later_with_it(tmp_path):
    cf = design_file(tmp_path, armature=0.05)
    assert cf.arm["armature_source"] == "argument"
    run = build_run("su2020_2dof", controller_file=tmp_path / "designed.json", duration=0.05)
    np.testing.assert_allclose(run.robot.armature, [0.05, 0.05])
    with pytest.raises(FingerprintMismatchError, match=r"designed with rotor inertia \[0\.05, "
                       r"0\.05\] kg m\^2, this arm has \[0\.07, 0\.07\] \(argument\): drop "
                       r"--armature"):
        build_run("su2020_2dof", controller_file=tmp_path / "designed.json", armature=0.07)


def test_the_file_records_the_arm_and_round_trips(tmp_path):
    cf = design_file(tmp_path, lock_joints=["joint2"])
    again = ControllerFile.load(cf.save(tmp_path / "again.json"))
    assert again.arm == cf.arm and "arm" not in again.nominal
    bad = write(tmp_path, edited(cf.to_dict(), "arm.armature_source", "guess"), "bad.json")
    with pytest.raises(FixedTimeRobotError, match=r"arm\.armature_source must be 'urdf'"):
        ControllerFile.load(bad)
