"""Inertia repair on request (issue 32, item 3): --balance-inertia projects each non-physical
link inertia to the nearest physical one, says per link what changed and by how much, and a
controller file remembers it."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from fixedtime_robot import build_run
from fixedtime_robot.cli import main
from fixedtime_robot.controllers.controller_file import (
    ControllerFile,
    FingerprintMismatchError,
    model_fingerprint,
    urdf_fingerprint,
)
from fixedtime_robot.exceptions import InvalidArgumentError, NonPhysicalInertiaError
from fixedtime_robot.model.inertia_repair import balance_tensor, project_moments
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.model.urdf_checks import check_tensor

GIVEN = {"m1": 0.1, "m2": 10.0, "b0": 10.0, "b1": 1.0, "b2": 1.0}
LINK = ('<link name="{0}"><inertial><origin xyz="0 0 0.1" rpy="{2}"/><mass value="1"/>'
        '<inertia {1}/></inertial></link>')
JOINT = ('<joint name="{0}" type="revolute"><parent link="{1}"/><child link="{2}"/><origin '
         'xyz="0 0 0.2"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="10" '
         'velocity="5"/></joint>')
GOOD = 'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"'
#: allegro's link_11.0 as the URDF has it (principal moments [2e-6, 3e-6, 7e-6] rounded)
ALLEGRO = ('ixx="2.301e-06" ixy="0" ixz="0" iyy="3.485e-06" iyz="0" izz="7.266e-06"')


def arm(tmp_path: Path, l2: str = GOOD, base: str = GOOD, l2_link: str | None = None,
        rpy: str = "0.3 -0.2 0.5") -> Path:
    links = [LINK.format("base", base, "0 0 0"), LINK.format("l1", GOOD, "0 0 0"),
             l2_link or LINK.format("l2", l2, rpy)]
    body = "\n".join([*links, JOINT.format("j1", "base", "l1"), JOINT.format("j2", "l1", "l2")])
    p = tmp_path / "arm.urdf"
    p.write_text(f'<?xml version="1.0"?>\n<robot name="arm">\n{body}\n</robot>\n')
    return p


def in_cone(lam: np.ndarray, tol: float = 1e-12) -> bool:
    scale = tol * max(1.0, float(np.abs(lam).max()))
    return all(lam[i] + lam[j] >= lam[k] - scale for i, j, k in ((0, 1, 2), (0, 2, 1), (1, 2, 0)))


def test_the_projection_of_2_3_7_moves_each_moment_by_a_third_of_the_defect():
    np.testing.assert_allclose(project_moments([2.0, 3.0, 7.0]), [8 / 3, 11 / 3, 19 / 3],
                               rtol=1e-14)
    np.testing.assert_array_equal(project_moments([1.0, 2.0, 2.5]), [1.0, 2.0, 2.5])


def test_the_projection_is_the_nearest_point_of_the_cone_among_20000_seeded_ones():
    rng = np.random.default_rng(7)
    cone = rng.uniform(0, 1, (20000, 3))
    cone = cone[[in_cone(c) for c in cone]]
    for lam in rng.normal(0, 1, (40, 3)):
        p = project_moments(lam)
        assert in_cone(p)
        np.testing.assert_allclose(project_moments(p), p, atol=1e-15)  # idempotent
        assert np.linalg.norm(p - lam) <= np.min(np.linalg.norm(cone - lam, axis=1)) + 1e-12


def test_a_repaired_tensor_keeps_its_principal_axes_and_passes_the_check():
    rng = np.random.default_rng(3)
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    bad = R @ np.diag([2e-6, 3e-6, 7e-6]) @ R.T
    new, before, after = balance_tensor(bad)
    np.testing.assert_allclose(before, [2e-6, 3e-6, 7e-6], rtol=1e-9)
    np.testing.assert_allclose(R.T @ new @ R, np.diag(after), atol=1e-18)
    check_tensor(new, "repaired")  # raises on a tensor no rigid body has
    with pytest.raises(NonPhysicalInertiaError):
        check_tensor(bad, "bad")


def test_without_the_flag_the_refusal_names_it_in_one_line(tmp_path):
    with pytest.raises(NonPhysicalInertiaError, match=r"link 'l2' has principal moments .* "
                       r"triangle inequality .*--balance-inertia") as err:
        load_robot(arm(tmp_path, ALLEGRO))
    assert "\n" not in str(err.value)


def test_the_flag_repairs_the_link_and_says_how_much_of_the_inertia_about_its_joint(tmp_path):
    path = arm(tmp_path, ALLEGRO)
    with pytest.warns(UserWarning, match=r"link 'l2' had principal moments that break the "
                      r"triangle inequality: moments \[2\.301e-06, 3\.485e-06, 7\.266e-06\] -> "
                      r"\[2\.794e-06, 3\.97\de-06, 6\.773e-06\].*% of the inertia about joint "
                      r"'j2'"):
        robot = load_robot(path, balance_inertia=True)
    (r,) = robot.inertia_repairs
    assert robot.balance_inertia and r.defect == "triangle" and r.joint == "j2"
    body = robot.model.inertias[robot.model.getJointId("j2")]
    check_tensor(np.asarray(body.inertia), "l2")
    assert body.mass == pytest.approx(1.0) and np.allclose(body.lever, [0, 0, 0.1])
    # the change it states is dM_jj / M_jj at neutral, the URDF as Pinocchio reads it unrepaired
    raw = pin.buildModelFromUrdf(str(path))
    M0 = pin.crba(raw, raw.createData(), np.zeros(2))
    M1 = pin.crba(robot.model, robot.model.createData(), np.zeros(2))
    dM = np.abs(np.diag(M1) - np.diag(M0)) / np.diag(M1)
    assert r.relative == pytest.approx(dM.max(), rel=1e-9) and 0 < r.relative < 1e-3


def test_a_small_negative_moment_is_repaired_and_a_large_one_on_a_moving_link_refused(tmp_path):
    small = 'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="-1e-7"'
    with pytest.warns(UserWarning, match=r"link 'l2' had a negative principal moment"):
        robot = load_robot(arm(tmp_path, small), balance_inertia=True)
    assert robot.inertia_repairs[0].after[0] >= 0
    large = 'ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="-0.005"'
    with pytest.raises(NonPhysicalInertiaError, match=r"link 'l2' has a principal moment -0\.005 "
                       r"kg m\^2, more negative than --balance-inertia repairs on a moving link"):
        load_robot(arm(tmp_path, large), balance_inertia=True)
    with pytest.warns(UserWarning, match=r"link 'base' had a negative.*\(moves with no joint\)"):
        robot = load_robot(arm(tmp_path, base=large.replace("0.005", "0.02")),
                           balance_inertia=True)
    assert robot.inertia_repairs[0].relative == 0.0 and robot.inertia_repairs[0].joint is None


def test_a_massless_moving_leaf_is_given_a_small_inertia_and_m_is_no_longer_singular(tmp_path):
    path = arm(tmp_path, l2_link='<link name="l2"/>')
    with pytest.raises(NonPhysicalInertiaError, match="no mass and no inertia.*--balance-inertia"):
        load_robot(path)
    with pytest.warns(UserWarning, match=r"link 'l2' had no mass and no inertia on a moving leaf.*"
                      r"100 % of the inertia about joint 'j2'"):
        robot = load_robot(path, balance_inertia=True)
    M = pin.crba(robot.model, robot.model.createData(), np.zeros(2))
    lam = np.linalg.eigvalsh(np.triu(M) + np.triu(M, 1).T)
    assert lam[0] > 1e-6 * lam[-1]
    (r,) = robot.inertia_repairs
    assert r.defect == "massless" and r.mass == pytest.approx(1e-2)  # 1 % of the lightest body


def test_a_physical_arm_is_the_same_model_with_or_without_the_flag():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a, b = load_robot("panda"), load_robot("panda", balance_inertia=True)
    assert model_fingerprint(a.model) == model_fingerprint(b.model) and not b.inertia_repairs


def design_file(tmp_path: Path, robot: Path, **arm_options) -> Path:
    """A controller file made as `design` makes it (its nominal record holds the arm)."""
    run = build_run(str(robot), "generic", "fixed-tsmc", bounds=GIVEN, **arm_options)
    cf = ControllerFile(law="fixed-tsmc", gains={}, bounds=run.bounds.to_dict(),
                        nominal=dict(run.meta["nominal"]), robot=run.robot.name,
                        scenario="generic", armature=run.robot.armature.tolist(),
                        urdf_sha256=urdf_fingerprint(run.robot.urdf_path),
                        nominal_sha256=model_fingerprint(run.nominal), dt=1e-3,
                        source=str(robot))
    out = tmp_path / "designed.json"
    cf.save(out)
    return out


@pytest.mark.filterwarnings("ignore:.*--balance-inertia")
def test_a_design_with_the_repair_runs_later_without_the_flag_repeated(tmp_path, capsys):
    robot = arm(tmp_path, ALLEGRO)
    out = design_file(tmp_path, robot, balance_inertia=True)
    cf = ControllerFile.load(out)  # the schema knows the new keys
    assert cf.balance_inertia and cf.arm["inertia_repairs"][0]["link"] == "l2"
    assert cf.arm["inertia_repairs"][0]["defect"] == "triangle"
    run = build_run(str(robot), controller_file=out, duration=0.05)
    assert run.robot.balance_inertia and len(run.robot.inertia_repairs) == 1
    assert main(["simulate", str(robot), "--controller-file", str(out), "--duration", "0.05",
                 "--no-plot", "--out", str(tmp_path / "o")]) == 0
    doc = json.loads(out.read_text())
    doc["arm"]["inertia_repairs"][0]["surprise"] = 1
    out.write_text(json.dumps(doc))
    with pytest.raises(InvalidArgumentError, match="surprise"):
        ControllerFile.load(out)


@pytest.mark.filterwarnings("ignore:.*--balance-inertia")
def test_a_repair_the_file_did_not_make_is_named_as_the_cause(tmp_path):
    robot = arm(tmp_path, ALLEGRO)
    out = design_file(tmp_path, robot, balance_inertia=True)
    doc = json.loads(out.read_text())
    doc["arm"]["inertia_repairs"] = []
    out.write_text(json.dumps(doc))
    with pytest.raises(FingerprintMismatchError, match=r"designed with --balance-inertia "
                       r"\(repaired links: none\), this arm is loaded with it \(repaired links: "
                       r"l2\)"):
        build_run(str(robot), controller_file=out)


def test_robots_all_takes_the_flag_and_counts_the_arms_it_repairs(capsys):
    assert main(["robots", "--all", "--balance-inertia", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "allegro_left_hand             16  pass (4 link inertias repaired)" in out
    passed = int(out.strip().splitlines()[-1].split(" of ")[0])
    assert passed >= 60 and "after --balance-inertia" in out


def test_mujocos_plant_of_a_repaired_arm_has_pinocchios_mass_matrix(tmp_path):
    mujoco = pytest.importorskip("mujoco")
    from fixedtime_robot.model.mujoco_plant import mass_matrix, mujoco_model

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the repair's note
        robot = load_robot(arm(tmp_path, 'ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" '
                               'izz="0.01"'), balance_inertia=True)
    m = mujoco_model(robot)
    d = mujoco.MjData(m)
    d.qpos[:] = [0.4, -0.7]
    mujoco.mj_forward(m, d)
    M = pin.crba(robot.model, robot.model.createData(), np.array([0.4, -0.7]))
    np.testing.assert_allclose(mass_matrix(m, d), np.triu(M) + np.triu(M, 1).T, rtol=1e-10)


@pytest.mark.filterwarnings("ignore:.*--balance-inertia")
@pytest.mark.filterwarnings("ignore::UserWarning")
def test_a_design_with_a_lock_and_the_repair_runs_every_command_with_no_option_repeated(
        tmp_path, capsys):
    body = "\n".join([LINK.format("base", GOOD, "0 0 0"), LINK.format("l1", GOOD, "0 0 0"),
                      LINK.format("l2", ALLEGRO, "0.3 -0.2 0.5"), LINK.format("l3", GOOD, "0 0 0"),
                      JOINT.format("j1", "base", "l1"), JOINT.format("j2", "l1", "l2"),
                      JOINT.format("j3", "l2", "l3")])
    robot = tmp_path / "arm3.urdf"
    robot.write_text(f'<?xml version="1.0"?>\n<robot name="arm3">\n{body}\n</robot>\n')
    cf = tmp_path / "cf.json"
    assert main(["design", str(robot), "--T", "5", "--lock", "j3", "--balance-inertia",
                 "--bound-samples", "64", "--verify-samples", "8", "--no-progress",
                 "--out", str(cf)]) == 0
    capsys.readouterr()
    file = ["--controller-file", str(cf)]
    for argv in (["simulate", str(robot), *file, "--duration", "0.2", "--no-plot", "--out",
                  str(tmp_path / "sim")],
                 ["compare", str(robot), *file, "--duration", "0.2", "--out",
                  str(tmp_path / "cmp")],
                 ["campaign", str(robot), *file, "--initial-conditions", "2", "--error-scales",
                  "0.1", "--duration", "0.5", "--workers", "1", "--no-progress", "--out",
                  str(tmp_path / "camp")],
                 ["play", str(tmp_path / "sim"), "--html", "--meshes", "shapes"],
                 ["run", str(robot), *file, "--backend", "sim", "--relative", "--duration",
                  "0.2", "--no-progress", "--out", str(tmp_path / "run")]):
        code = main(argv)
        err = capsys.readouterr().err
        assert code in (0, 1) and "error" not in err, (argv[0], err)  # 1: a verdict, not input
    for d in ("sim", "run"):
        meta = result_meta(tmp_path / d)
        assert meta["robot"]["locked_joints"] == ["j3"] and meta["robot"]["n"] == 2, meta["robot"]
        assert meta["robot"]["balance_inertia"] is True
    assert (tmp_path / "sim" / "playback.html").is_file()


def result_meta(path: Path) -> dict:
    from fixedtime_robot.sim.results import SimulationResult

    return SimulationResult.load(path).meta
