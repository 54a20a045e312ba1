"""References through waypoints or from a CSV, disturbances given by name or table, and the
command line's --reference and --disturbance."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.exceptions import InvalidArgumentError
from fixedtime_robot.model.disturbances import (
    ConstantDisturbance,
    PaperD1,
    SineDisturbance,
    TabulatedDisturbance,
    disturbance_from_dict,
    parse_disturbance,
)
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.sim.build import build_run
from fixedtime_robot.trajectories import Waypoints, trajectory_from_dict

PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
#: 5 waypoints inside Panda's limits, 0.5 s apart
PANDA_WAYPOINTS = np.array([
    [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.7],
    [0.2, 0.15, -0.1, -1.7, 0.15, 1.65, 0.55],
    [0.35, -0.1, 0.1, -1.9, -0.15, 1.8, 0.85],
    [0.1, 0.05, 0.15, -1.6, 0.05, 1.6, 0.6],
    [0.0, 0.0, 0.0, -1.5, 0.0, 1.5, 0.7],
])
PANDA_TIMES = np.array([0.0, 0.5, 1.0, 1.5, 2.0])


def write_csv(path, times, positions, names=PANDA_JOINTS, extra=None):
    header = ["t", *names, *(extra or {}).keys()]
    cols = [times[:, None], positions, *[np.asarray(v) for v in (extra or {}).values()]]
    rows = np.hstack([c if c.ndim == 2 else c[:, None] for c in cols])
    path.write_text(",".join(header) + "\n"
                    + "\n".join(",".join(f"{x:.10g}" for x in r) for r in rows) + "\n")
    return path


def knot_jumps(ref, knots, eps=1e-7):
    """Largest jump of q, v and a across the inner knots."""
    lo, hi = ref(knots - eps), ref(knots + eps)
    return [float(np.abs(h - l).max()) for l, h in zip(lo, hi)]


@pytest.mark.parametrize("kind", Waypoints.KINDS)
def test_a_waypoint_reference_through_5_panda_points_is_c2_at_the_knots(kind):
    ref = Waypoints(PANDA_TIMES, PANDA_WAYPOINTS, kind=kind)
    np.testing.assert_allclose(ref(PANDA_TIMES).q, PANDA_WAYPOINTS, atol=1e-12)
    jq, jv, ja = knot_jumps(ref, PANDA_TIMES[1:-1])
    assert jq < 1e-5 and jv < 1e-4 and ja < 1e-3, (jq, jv, ja)
    # v and a are the derivatives of q (central differences away from the knots)
    t = np.linspace(0.05, 1.95, 96)  # steps of 0.02 s, never on a knot
    h = 1e-5
    np.testing.assert_allclose(ref(t).v, (ref(t + h).q - ref(t - h).q) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(ref(t).a, (ref(t + h).v - ref(t - h).v) / (2 * h), atol=1e-4)
    # at rest at both ends, and held there
    for t_end in (0.0, 2.0, 3.0):
        r = ref(t_end)
        assert np.abs(r.v).max() < 1e-12 and np.abs(r.a).max() < 1e-9
    np.testing.assert_allclose(ref(3.0).q, PANDA_WAYPOINTS[-1], atol=1e-12)
    lo, hi = load_robot("panda").position_limits
    q = ref(np.linspace(0, 2, 401)).q
    assert np.all(q > lo) and np.all(q < hi)


def test_a_piecewise_cubic_through_the_same_points_would_fail_the_c2_check():
    from scipy.interpolate import BPoly

    v = np.gradient(PANDA_WAYPOINTS, PANDA_TIMES, axis=0)
    cubic = BPoly.from_derivatives(PANDA_TIMES, np.stack([PANDA_WAYPOINTS, v], 1))
    acc = cubic.derivative(2)
    k = PANDA_TIMES[1:-1]
    assert np.abs(acc(k + 1e-7) - acc(k - 1e-7)).max() > 0.1  # the check can fail


def test_the_spline_passes_inner_waypoints_while_min_jerk_stops_at_them():
    spline = Waypoints(PANDA_TIMES, PANDA_WAYPOINTS)
    stop = Waypoints(PANDA_TIMES, PANDA_WAYPOINTS, kind="min-jerk")
    assert np.abs(spline(PANDA_TIMES[1:-1]).v).max() > 0.1
    assert np.abs(stop(PANDA_TIMES[1:-1]).v).max() < 1e-12


def test_given_velocities_and_accelerations_are_matched_at_every_knot():
    t = np.linspace(0.0, 2.0, 41)
    q = np.stack([np.sin(t), 0.5 * np.cos(2 * t)], 1)
    v = np.stack([np.cos(t), -np.sin(2 * t)], 1)
    a = np.stack([-np.sin(t), -2 * np.cos(2 * t)], 1)
    ref = Waypoints(t, q, velocities=v, accelerations=a)
    r = ref(t)
    np.testing.assert_allclose(r.v, v, atol=1e-12)
    np.testing.assert_allclose(r.a, a, atol=1e-12)
    mid = 0.5 * (t[1:] + t[:-1])  # and in between, a quintic Hermite is close to the truth
    np.testing.assert_allclose(ref(mid).a[:, 0], -np.sin(mid), atol=1e-5)


def test_to_dict_round_trips_through_json():
    ref = Waypoints(PANDA_TIMES, PANDA_WAYPOINTS, kind="min-jerk", names=PANDA_JOINTS,
                    source="w.csv")
    back = trajectory_from_dict(json.loads(json.dumps(ref.to_dict())))
    t = np.linspace(-0.5, 2.5, 301)
    for a, b in zip(ref(t), back(t)):
        np.testing.assert_array_equal(a, b)
    assert back.to_dict() == ref.to_dict()


def test_a_csv_reference_reads_positions_and_optional_derivatives(tmp_path):
    t = np.linspace(0.0, 1.0, 11)
    q = np.stack([t**2, -t], 1)
    p = write_csv(tmp_path / "r.csv", t, q, names=["j1", "j2"],
                  extra={"v_j1": 2 * t, "v_j2": -np.ones_like(t), "a_j1": 2 + 0 * t,
                         "a_j2": 0 * t})
    ref = Waypoints.from_csv(p)
    assert ref.names == ["j1", "j2"] and ref.source == str(p)
    np.testing.assert_allclose(ref(0.55).q, [0.55**2, -0.55], atol=1e-12)  # exact quintic
    np.testing.assert_allclose(ref(0.55).a, [2.0, 0.0], atol=1e-9)
    only_q = Waypoints.from_csv(write_csv(tmp_path / "q.csv", t, q, names=["j1", "j2"]))
    assert only_q.velocities is None and abs(only_q(1.0).v).max() < 1e-12


@pytest.mark.parametrize("text, match", [
    ("x,j1\n0,1\n1,2\n", "first column must be the time"),
    ("t,j1\n0,1\n1,a\n", "row 3 is not all numbers"),
    ("t,j1\n0,1\n1\n", "row 3 has 1 values, the header has 2"),
    ("t,j1\n0,1\n0,2\n", "strictly increasing"),
    ("t,j1,v_j1,v_j2\n0,1,0,0\n1,2,0,0\n", r"\['v_j2'\] name no joint column"),
    ("t,j1,j2,v_j1\n0,1,0,0\n1,2,0,0\n", r"velocity columns missing: \['v_j2'\]"),
    ("t,j1\n0,1\n", "at least 2 rows"),
])
def test_a_malformed_csv_is_refused_saying_what_is_wrong(tmp_path, text, match):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    with pytest.raises(InvalidArgumentError, match=match):
        Waypoints.from_csv(p)


def test_columns_named_after_the_joints_are_matched_by_name(tmp_path):
    order = [6, 0, 1, 2, 3, 4, 5]
    p = write_csv(tmp_path / "w.csv", PANDA_TIMES, PANDA_WAYPOINTS[:, order],
                  names=[PANDA_JOINTS[i] for i in order])
    run = build_run("panda", reference=p, bounds={"m1": 0.1, "m2": 10.0, "b0": 10.0,
                                                  "b1": 1.0, "b2": 1.0})
    np.testing.assert_allclose(run.reference(PANDA_TIMES).q, PANDA_WAYPOINTS, atol=1e-12)
    assert run.duration == 2.0  # to the last waypoint
    lo, hi = run.robot.position_limits
    np.testing.assert_allclose(run.q0, np.clip(PANDA_WAYPOINTS[0] + 0.1, lo, hi))
    desc = run.meta["scenario_description"]
    assert "sinusoids" not in desc and "5 waypoints from" in desc and "disturbance: none" in desc


def test_a_reference_outside_the_joint_limits_is_refused(tmp_path):
    far = PANDA_WAYPOINTS.copy()
    far[2, 3] = 0.5  # panda_joint4 is limited to [-3.07, -0.07]
    p = write_csv(tmp_path / "far.csv", PANDA_TIMES, far)
    with pytest.raises(InvalidArgumentError, match=r"panda_joint4 reaches 0\.5.* outside"):
        build_run("panda", reference=p, bounds={"m1": 0.1, "m2": 10.0, "b0": 10.0,
                                                "b1": 1.0, "b2": 1.0})
    with pytest.raises(InvalidArgumentError, match="2 joint columns, panda has 7"):
        build_run("panda", reference=Waypoints([0, 1], [[0, 0], [0.1, 0.1]]),
                  bounds={"m1": 0.1, "m2": 10.0, "b0": 10.0, "b1": 1.0, "b2": 1.0})


def test_simulate_panda_with_a_waypoint_csv_tracks_it_and_records_it(tmp_path, capsys):
    csv = write_csv(tmp_path / "waypoints.csv", PANDA_TIMES, PANDA_WAYPOINTS)
    out = tmp_path / "run"
    assert main(["simulate", "panda", "--reference", str(csv), "--out", str(out),
                 "--no-plot"]) == 0
    doc = json.loads((out / "result.json").read_text())
    assert doc["controller"] == "fixed-tsmc-metric"  # the default law on arms
    ref = doc["reference"]
    assert ref["type"] == "waypoints" and ref["source"] == str(csv)
    np.testing.assert_allclose(ref["positions"], PANDA_WAYPOINTS)
    assert "sinusoids" not in doc["scenario_description"]
    rebuilt = trajectory_from_dict(ref)
    z = np.load(out / "result.npz")
    np.testing.assert_allclose(z["q_des"], rebuilt(z["t"]).q, atol=1e-12)
    e = np.linalg.norm(z["e"], axis=1)
    assert z["t"][-1] == pytest.approx(2.0)
    # it tracks: from 0.26 rad at t = 0 to within 0.03 rad after the first second
    assert e[0] > 0.2 and e[z["t"] >= 1.0].max() < 0.03, (e[0], e[z["t"] >= 1.0].max())


@pytest.mark.parametrize("spec, cls, bound", [
    ("paper", PaperD1, 2.918), ("constant:1,2", ConstantDisturbance, np.sqrt(5)),
    ("constant:0.5", ConstantDisturbance, 0.5 * np.sqrt(2)),
    ("sine:0.5,3", SineDisturbance, 0.5 * np.sqrt(2)), ("sine:1;2,3;4", SineDisturbance,
                                                         np.sqrt(5)),
])
def test_disturbances_by_name_have_their_bounds_and_round_trip(spec, cls, bound):
    d = parse_disturbance(spec, 2)
    assert isinstance(d, cls) and d.bound == pytest.approx(bound, rel=1e-3)
    t = np.linspace(0, 10, 2001)
    assert np.linalg.norm(d(t), axis=1).max() <= d.bound * (1 + 1e-9)
    back = disturbance_from_dict(json.loads(json.dumps(d.to_dict())))
    np.testing.assert_array_equal(back(t), d(t))


def test_a_tabulated_disturbance_interpolates_and_holds_its_ends(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("t,d1,d2\n0,0,1\n1,2,1\n2,0,-1\n")
    d = parse_disturbance(str(p), 2)
    assert isinstance(d, TabulatedDisturbance)
    np.testing.assert_allclose(d(np.array([0.5, 1.5, 5.0])), [[1, 1], [1, 0], [0, -1]])
    assert d.bound == pytest.approx(np.sqrt(5))


@pytest.mark.parametrize("spec, match", [
    ("wind", "unknown disturbance 'wind'"), ("constant:a", "'a' is not a number list"),
    ("constant:1,2,3", "one value or 2"), ("sine:1", "sine needs amplitude and frequency"),
    ("nothere.csv", "disturbance file not found"),
])
def test_a_bad_disturbance_is_a_clear_error(spec, match):
    with pytest.raises(InvalidArgumentError, match=match):
        parse_disturbance(spec, 2)
    assert parse_disturbance("none", 2) is None


def test_the_paper_disturbance_on_a_7_dof_arm_is_refused():
    with pytest.raises(InvalidArgumentError, match="acts on 2 joints, the robot has 7"):
        parse_disturbance("paper", 7)


def test_simulate_with_a_disturbance_records_it_and_feels_it(tmp_path):
    runs = {}
    for spec in ("none", "constant:3,-2"):
        out = tmp_path / spec.replace(":", "_")
        assert main(["simulate", "su2020_2dof", "--scenario", "paper-B", "--duration", "1",
                     "--disturbance", spec, "--out", str(out), "--no-plot"]) == 0
        runs[spec] = (json.loads((out / "result.json").read_text()), np.load(out / "result.npz"))
    doc, z = runs["constant:3,-2"]
    assert doc["disturbance"] == {"type": "constant", "n": 2, "value": [3.0, -2.0]}
    assert doc["disturbance_bound"] == pytest.approx(np.sqrt(13))
    assert "disturbance: constant" in doc["scenario_description"]
    assert runs["none"][0]["disturbance"] is None
    assert np.abs(z["tau"] - runs["none"][1]["tau"]).max() > 0.5  # the law reacts to d


def test_compare_takes_the_reference_and_the_disturbance_too(tmp_path):
    csv = write_csv(tmp_path / "w.csv", np.array([0.0, 0.5, 1.0]),
                    np.array([[1.0, 1.5], [1.2, 1.3], [1.1, 1.4]]), names=["joint1", "joint2"])
    out = tmp_path / "cmp"
    assert main(["compare", "su2020_2dof", "--laws", "fixed-tsmc,tsmc", "--reference",
                 str(csv), "--disturbance", "sine:0.5,3", "--out", str(out)]) == 0
    for c in ("fixed-tsmc", "tsmc"):
        doc = json.loads((out / c / "result.json").read_text())
        assert doc["reference"]["type"] == "waypoints" and doc["disturbance"]["type"] == "sine"


def test_a_bad_reference_file_on_the_command_line_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,j1\n0,1\n1,x\n")
    for path, says in ((tmp_path / "none.csv", "reference file not found"),
                       (bad, "row 3 is not all numbers")):
        assert main(["simulate", "panda", "--reference", str(path), "--out",
                     str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
    assert not (tmp_path / "r").exists()  # refused before anything ran
