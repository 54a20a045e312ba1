"""The one reader: every input file (URDF, controller file, bounds JSON, realism profile, CSVs)
is a regular file of bounded size, decoded alike, of bounded depth and checked by a schema;
its errors are one line naming the file, the key and the valid range. And the guards of the
model and of the own loop: no silent numbers, no NaN torque.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from fuzz_inputs import base_documents
from test_fuzz import BASE

from fixedtime_robot.cli import main
from fixedtime_robot.controllers.controller_file import ControllerFile
from fixedtime_robot.controllers.registry import CONTROLLERS
from fixedtime_robot.exceptions import (
    FixedTimeRobotError,
    InvalidArgumentError,
    InvalidBoundError,
    RobotNotFoundError,
    URDFParseError,
)
from fixedtime_robot.files.inputs import MAX_DEPTH, read_bytes, read_table
from fixedtime_robot.model.disturbances import parse_disturbance
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.sim.loop import LoopController, saturate
from fixedtime_robot.trajectories import Waypoints


def one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fixedtime-robot: error: "), err
    return err[0]


@pytest.fixture(scope="module")
def docs():
    return base_documents()


@pytest.fixture
def cf_path(tmp_path, docs):
    p = tmp_path / "controller.json"
    p.write_bytes(docs["controller.json"])
    return p


def edit_json(path, **changes):
    doc = json.loads(path.read_text())
    for dotted, value in changes.items():
        *head, last = dotted.split("__")
        node = doc
        for k in head:
            node = node[k]
        if value is KeyError:
            del node[last]
        else:
            node[last] = value
    path.write_text(json.dumps(doc))
    return path


# ----------------------------------------------------------------------------- special files
def test_fifo_and_dev_zero_inputs_are_refused_by_every_reader_without_blocking(tmp_path):
    """One interpreter reads a FIFO (no writer: a blocking open would wait forever) and a
    symlink to /dev/zero (never ends) with each reader; the subprocess has 120 s."""
    os.mkfifo(tmp_path / "pipe")
    code = textwrap.dedent(f"""
        import os, time
        from pathlib import Path
        from fixedtime_robot.bounds import Bounds
        from fixedtime_robot.controllers.controller_file import ControllerFile
        from fixedtime_robot.exceptions import FixedTimeRobotError
        from fixedtime_robot.model.disturbances import TabulatedDisturbance
        from fixedtime_robot.model.robots import load_robot
        from fixedtime_robot.sim.realism import resolve_realism
        from fixedtime_robot.trajectories import Waypoints
        d = Path({str(tmp_path)!r})
        readers = {{"urdf": load_robot, "controller": ControllerFile.load,
                    "bounds": Bounds.load, "realism": resolve_realism,
                    "reference": Waypoints.from_csv, "disturbance": TabulatedDisturbance.from_csv}}
        suffix = {{"urdf": ".urdf", "controller": ".json", "bounds": ".json",
                   "realism": ".json", "reference": ".csv", "disturbance": ".csv"}}
        for name, read in readers.items():
            for target in (d / "pipe", Path("/dev/zero")):
                link = d / f"{{name}}-{{target.name}}{{suffix[name]}}"
                os.symlink(target, link)
                t0 = time.monotonic()
                try:
                    read(str(link))
                    print("READ", name, target)
                except FixedTimeRobotError as exc:
                    print("refused", name, target.name, round(time.monotonic() - t0, 3), exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    lines = out.stdout.strip().splitlines()
    assert len(lines) == 12 and all(ln.startswith("refused") for ln in lines), out
    assert all(re.search(r"is a (FIFO \(named pipe\)|character device), not a regular", ln)
               for ln in lines), lines
    assert max(float(ln.split()[3]) for ln in lines) < 5.0, lines  # each at once


def test_a_urdf_that_is_a_fifo_or_a_symlink_loop_says_so(tmp_path):
    os.mkfifo(tmp_path / "arm.urdf")
    with pytest.raises(RobotNotFoundError, match=r"arm.urdf is a FIFO \(named pipe\)"):
        load_robot(tmp_path / "arm.urdf")
    os.symlink(tmp_path / "b.urdf", tmp_path / "a.urdf")
    os.symlink(tmp_path / "a.urdf", tmp_path / "b.urdf")
    with pytest.raises(RobotNotFoundError, match="symlink loop"):
        load_robot(tmp_path / "a.urdf")


def test_a_file_over_its_size_cap_is_refused_before_it_is_read(tmp_path):
    p = tmp_path / "big.json"
    p.write_bytes(b" " * 2048)
    with pytest.raises(InvalidArgumentError, match=r"more than the 0.0009765\d* MiB"):
        read_bytes(p, "controller file", max_bytes=1024)
    assert len(read_bytes(p, "controller file", max_bytes=4096)) == 2048


# ----------------------------------------------------------------------------- encodings
@pytest.mark.parametrize("encoding", ["utf-8", "utf-8-sig", "utf-16", "utf-32"])
def test_every_csv_reader_takes_utf8_with_or_without_a_bom_and_utf16_32_with_one(
        tmp_path, encoding):
    ref = tmp_path / "ref.csv"
    ref.write_bytes("t,joint1,joint2\n0,1,1.5\n1,1.2,1.3\n".encode(encoding))
    dist = tmp_path / "d.csv"
    dist.write_bytes("t,d1,d2\n0,0,1\n1,2,1\n".encode(encoding))
    w = Waypoints.from_csv(ref)
    assert w.names == ["joint1", "joint2"] and w.positions.tolist() == [[1, 1.5], [1.2, 1.3]]
    d = parse_disturbance(str(dist), 2)
    assert d.times.tolist() == [0, 1] and d.values.tolist() == [[0, 1], [2, 1]]


@pytest.mark.parametrize("blob, says", [
    ("t,jöint1\n0,1\n1,2\n".encode("latin-1"), r"is not UTF-8 text \(byte 0xf6 at offset 3\)"),
    (b"t,joint1\n0,1\x00\n1,2\n", r"is binary, not text \(a NUL byte at offset 12\)"),
])
def test_a_latin1_or_binary_csv_is_one_line_naming_the_byte(tmp_path, capsys, blob, says):
    for flag, name in (("--reference", "r.csv"), ("--disturbance", "d.csv")):
        (tmp_path / name).write_bytes(blob)
        assert main(["simulate", "su2020_2dof", flag, str(tmp_path / name), "--out",
                     str(tmp_path / "o")]) == 2
        assert re.search(says, one_line(capsys))


# ----------------------------------------------------------------------------- CSV tables
def test_a_repeated_column_is_refused_not_read_as_the_second(tmp_path, capsys):
    p = tmp_path / "r.csv"
    p.write_text("t,joint1,joint1\n0,1,1.5\n1,1.2,1.3\n")
    assert main(["simulate", "su2020_2dof", "--reference", str(p), "--out",
                 str(tmp_path / "o")]) == 2
    assert "names column 'joint1' more than once" in one_line(capsys)


def test_a_disturbance_csv_without_a_header_is_refused_never_read_one_row_short(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("0,5,5\n1,2,1\n2,0,-1\n")
    with pytest.raises(InvalidArgumentError, match=r"row 1 is numbers, not a header"):
        parse_disturbance(str(p), 2)
    p.write_text("t,d1,d2\n0,5,5\n1,2,1\n2,0,-1\n")
    assert parse_disturbance(str(p), 2).values[0].tolist() == [5, 5]  # the first row kept


@pytest.mark.parametrize("cell", ["1_000", "nan", "inf", "1e400", "0x10"])
def test_a_cell_that_is_not_a_finite_decimal_is_refused(tmp_path, cell):
    p = tmp_path / "t.csv"
    p.write_text(f"t,a\n0,1\n1,{cell}\n")
    with pytest.raises(InvalidArgumentError, match="row 3"):
        read_table(p, "reference file")


# ----------------------------------------------------------------------------- documents
@pytest.mark.parametrize("key, value, says", [
    ("gains", None, r"gains must be an object of gains, got None"),
    ("gains", [1], r"gains must be an object of gains, got \[1\]"),
    ("gains__K0", "big", r"gains.K0 must be a number, a list of numbers, \"auto\" or null, "
                         r"got 'big'"),
    ("gains__K0", True, r"gains.K0 must be .* got True"),
    ("nominal", "x", r"nominal must be an object of mass_scale"),
    ("nominal_sha256", 5, r"nominal_sha256 must be a SHA-256 fingerprint \(64 hex digits\)"),
    ("dt", "fast", r"dt must be the control period, a finite number > 0 \[s\], got 'fast'"),
    ("dt", 0, r"dt must be the control period, a finite number > 0 \[s\], got 0"),
    ("bounds__m1", -1, r"bounds.m1 must be a finite number > 0, got -1"),
    ("armature", ["a", 0], r"armature\[0\] must be a finite number >= 0"),
    ("law", KeyError, r"law is missing; it must be a registered law's name"),
    ("law", "pid", r"law must be one of computed-torque, .*, got 'pid'"),
])
def test_a_controller_file_value_of_the_wrong_type_or_range_names_file_key_and_range(
        cf_path, capsys, key, value, says):
    edit_json(cf_path, **{key: value})
    assert main(["simulate", "su2020_2dof", "--controller-file", str(cf_path), "--out",
                 str(cf_path.parent / "o")]) == 2
    line = one_line(capsys)
    assert str(cf_path) in line and re.search(says, line), line


@pytest.mark.parametrize("raw, says", [
    ('{"dt": NaN}', "NaN is not a finite number"), ('{"dt": 1e400}', "1e400 is not finite"),
    ("[" * 100_000 + "]" * 100_000, f"nested more than {MAX_DEPTH} levels deep"),
    ("[" * 40 + "]" * 40, f"nested more than {MAX_DEPTH} levels deep"),
])
def test_non_finite_numbers_and_deep_nesting_are_refused_in_every_document(tmp_path, raw,
                                                                           says):
    for name, read in (("c.json", ControllerFile.load), ("b.json", _bounds_load),
                       ("r.json", _realism)):
        (tmp_path / name).write_text(raw)
        with pytest.raises(FixedTimeRobotError, match=says):
            read(tmp_path / name)


def _bounds_load(p):
    from fixedtime_robot.bounds import Bounds

    return Bounds.load(p)


def _realism(p):
    from fixedtime_robot.sim.realism import resolve_realism

    return resolve_realism(str(p))


@pytest.mark.parametrize("text, says", [
    ('{"delay": "two"}', r"delay must be an integer >= 0, at most 1000000 \[samples\], got "
                         r"'two'"),
    ('{"dac_bits": 1.5}', r"dac_bits must be an integer in \[2, 64\] or null"),
    ('{"viscous": -1}', r"viscous must be finite and >= 0, got -1"),
])
def test_a_realism_file_value_of_the_wrong_type_is_one_line_naming_the_key(tmp_path, capsys,
                                                                           text, says):
    (tmp_path / "r.json").write_text(text)
    assert main(["simulate", "su2020_2dof", "--realism", str(tmp_path / "r.json"), "--out",
                 str(tmp_path / "o")]) == 2
    assert re.search(says, one_line(capsys))


def test_a_toml_date_and_a_bad_realism_set_are_one_line_errors(tmp_path, capsys):
    (tmp_path / "r.toml").write_text("delay = 1979-05-27\n")
    assert main(["simulate", "su2020_2dof", "--realism", str(tmp_path / "r.toml"), "--out",
                 str(tmp_path / "o")]) == 2
    assert "delay must be an integer" in one_line(capsys)
    assert main(["simulate", "su2020_2dof", "--realism-set", "delay=abc", "--out",
                 str(tmp_path / "o")]) == 2
    assert "delay must be an integer >= 0, at most 1000000 [samples], got 'abc'" in \
        one_line(capsys)


def test_bounds_json_without_a_fingerprint_is_refused_unless_its_values_are_given(
        tmp_path, capsys, docs):
    p = tmp_path / "b.json"
    doc = json.loads(docs["bounds.json"])
    doc.update(mode="known-plant", nominal_sha256=None)
    p.write_text(json.dumps(doc))
    argv = ["simulate", "su2020_2dof", "--bounds", str(p), "--duration", "0.01", "--no-plot",
            "--out", str(tmp_path / "o")]
    assert main(argv) == 2
    assert "no nominal_sha256" in one_line(capsys)
    doc["mode"] = "given"
    p.write_text(json.dumps(doc))
    assert main(argv) == 0
    with pytest.raises(InvalidBoundError, match=r"bounds file .*: c must be a finite number "
                                                r"in \[0, 1\), got 1"):
        _bounds_load(edit_json(p, c=1))


# ----------------------------------------------------------------------------- conflicts
@pytest.mark.parametrize("extra, says", [
    (["--law", "tsmc"], r"fixes the law \(fixed-tsmc\) and its gains; drop --law tsmc"),
    (["--gain", "K0=3"], r"drop --gain"), (["--phi", "0.1"], r"drop --phi"),
    (["--dt", "0.002"], r"designed for dt = 0.001 s, not 0.002: drop --dt"),
])
def test_an_option_a_controller_file_fixes_is_refused_in_one_line(cf_path, capsys, extra,
                                                                  says):
    assert main(["simulate", "su2020_2dof", "--controller-file", str(cf_path), *extra,
                 "--out", str(cf_path.parent / "o")]) == 2
    assert re.search(says, one_line(capsys))
    assert not (cf_path.parent / "o").exists()


def test_a_controller_files_period_is_the_runs_unless_dt_is_the_same(cf_path):
    edit_json(cf_path, dt=2e-3)
    assert build_run("su2020_2dof", controller_file=cf_path).dt == 2e-3
    assert build_run("su2020_2dof", controller_file=cf_path, dt=2e-3).dt == 2e-3
    with pytest.raises(InvalidArgumentError, match="designed for dt = 0.002 s, not 0.001"):
        build_run("su2020_2dof", controller_file=cf_path, dt=1e-3)


# ----------------------------------------------------------------------------- the URDF
def test_a_mass_of_1_000_is_refused_not_read_as_mass_0(tmp_path, capsys):
    p = tmp_path / "arm.urdf"
    p.write_text(BASE.replace('<mass value="2"/>', '<mass value="1_000"/>'))
    assert main(["info", str(p)]) == 2
    assert "link 'l1' <mass>: value='1_000' must be 1 number" in one_line(capsys)


def test_any_urdfdom_message_on_a_parsed_file_is_an_error(tmp_path):
    """A <visual> box of size "1 1 x": urdfdom drops the visual and says so; that is an error."""
    p = tmp_path / "arm.urdf"
    p.write_text(BASE.replace('<link name="base"/>', '<link name="base"><visual><geometry>'
                              '<box size="1 1 x"/></geometry></visual></link>'))
    with pytest.raises(URDFParseError, match=r"urdfdom dropped or changed data while parsing "
                                             r"it: Error: .*\[x\].*visual element"):
        load_robot(p)


@pytest.mark.parametrize("extension, says", [
    ('<fixedtime:gravity xmlns:fixedtime="urn:fixedtime-robot" xyz="down"/>',
     r"<fixedtime:gravity>: xyz='down' must be 3 numbers"),
    ('<fixedtime:gravity xmlns:fixedtime="urn:fixedtime-robot" xyz="0 -9.81"/>',
     r"xyz='0 -9.81' must be 3 numbers"),
    ('<fixedtime:gravity xmlns:fixedtime="urn:fixedtime-robot" xyz="0 0 nan"/>',
     r"is not finite"),
    ('<fixedtime:gravity xmlns:fixedtime="urn:fixedtime-robot" xyz="0 0 inf"/>',
     r"is not finite"),
    ("ROTOR heavy GEAR 1", r"<drake:rotor_inertia>: value='heavy' must be 1 number"),
    ("ROTOR 1e-4 GEAR 1e200", r"G\^2 J = .* kg m\^2 is beyond 1e\+06"),
    ("ROTOR -1 GEAR 1", r"rotor inertia -1 kg m\^2 and gear ratio 1 must be >= 0 and > 0"),
    ("ROTOR 1e-4 GEAR 0", r"gear ratio 0 must be >= 0 and > 0"),
])
def test_every_urdf_extension_value_is_validated(tmp_path, extension, says):
    if extension.startswith("ROTOR"):
        _, J, _, G = extension.split()
        extension = ('<transmission name="t1"><joint name="j1"/><actuator name="a1" '
                     'xmlns:drake="http://drake.mit.edu">'
                     f'<drake:rotor_inertia value="{J}"/><drake:gear_ratio value="{G}"/>'
                     '</actuator></transmission>')
    p = tmp_path / "arm.urdf"
    p.write_text(BASE.replace("</robot>", extension + "</robot>"))
    with pytest.raises(URDFParseError, match=says):
        load_robot(p)


def test_an_effort_limit_of_1e300_is_refused_and_the_lock_of_a_joint_twice(tmp_path, capsys):
    p = tmp_path / "arm.urdf"
    p.write_text(BASE.replace('effort="50"', 'effort="1e300"'))
    assert main(["info", str(p)]) == 2
    assert "effort limit 1e+300 is beyond 1e+09" in one_line(capsys)
    assert main(["info", "su2020_2dof", "--lock", "joint1", "--lock", "joint1"]) == 2
    assert "joint1" in one_line(capsys)


# ----------------------------------------------------------------------------- the own loop
@pytest.fixture(scope="module", params=sorted(CONTROLLERS))
def loop(request):
    run = build_run("su2020_2dof", "paper-A", request.param, duration=0.01)
    return LoopController(run.controller, run.tau_max, run.dt)


GOOD = dict(t=0.0, q=[1.0, 1.5], v=[0.0, 0.0], q_d=[1.0, 1.4], v_d=[0.0, 0.0], a_d=[0.0, 0.0])


@pytest.mark.parametrize("name", ["t", "q", "v", "q_d", "v_d", "a_d"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_the_own_loop_raises_the_packages_error_on_non_finite_input(loop, name, bad):
    args = dict(GOOD)
    args[name] = bad if name == "t" else [bad, 0.0]
    with pytest.raises(InvalidArgumentError, match=rf"{name} must be finite"):
        loop(**args)


@pytest.mark.parametrize("q", [[1e300, 0.0], [1e-300, 1e200], [0.0, 0.0]])
def test_the_own_loop_never_returns_a_non_finite_torque(loop, q):
    args = dict(GOOD, q=q)
    try:
        tau = loop(**args)
    except InvalidArgumentError as exc:
        assert "non-finite torque" in str(exc)
    else:
        assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= loop.tau_max)


@pytest.mark.parametrize("tau, tau_max, says", [
    ([np.nan, 1.0], [1.0, 1.0], "tau must be finite"),
    ([5.0, 1.0], [-1.0, 1.0], r"tau_max must be > 0 \(inf for no limit\), got \[-1.0, 1.0\]"),
    ([5.0, 1.0], [np.nan, 1.0], "tau_max must be > 0"),
    ([5.0, 1.0], [0.0, 1.0], "tau_max must be > 0"),
])
def test_saturate_refuses_nan_torque_and_limits_that_are_not_positive(tau, tau_max, says):
    with pytest.raises(InvalidArgumentError, match=says):
        saturate(tau, tau_max)
    assert saturate([5.0, -3.0], [2.0, np.inf]).tolist() == [2.0, -3.0]


# ----------------------------------------------------------------------------- the API
def test_compare_takes_one_law_as_text():
    import fixedtime_robot as ftr

    cmp_ = ftr.compare("su2020_2dof", "fixed-tsmc", duration=0.02)
    assert list(cmp_.results) == ["fixed-tsmc"]


WRONG_TYPES = {
    "dt text": lambda: build_run("su2020_2dof", dt="x"),
    "seed -1": lambda: build_run("su2020_2dof", seed=-1),
    "substeps 1e9": lambda: build_run("su2020_2dof", substeps=10**9),
    "q0 text": lambda: build_run("su2020_2dof", q0="ab"),
    "gain text": lambda: build_run("su2020_2dof", gains={"K0": "big"}),
    "armature text": lambda: build_run("su2020_2dof", armature="x"),
    "bounds int": lambda: build_run("su2020_2dof", bounds=5),
    "reference int": lambda: build_run("su2020_2dof", reference=5),
    "lock twice": lambda: build_run("su2020_2dof", lock_joints=["joint1", "joint1"]),
    "lock int": lambda: load_robot("su2020_2dof", lock_joints=5),
    "gravity text": lambda: load_robot("su2020_2dof", gravity="down"),
    "load armature text": lambda: load_robot("su2020_2dof", armature="x"),
    "waypoints text": lambda: Waypoints("ab", [[1.0]]),
    "simulate dt text": lambda: build_run("su2020_2dof", duration=0.01).simulate(dt="x"),
    "compare laws int": lambda: __import__("fixedtime_robot").compare("su2020_2dof", 5),
}


@pytest.mark.parametrize("call", list(WRONG_TYPES.values()), ids=list(WRONG_TYPES))
def test_api_calls_with_wrong_types_raise_the_packages_errors(call):
    with pytest.raises(FixedTimeRobotError):
        call()
