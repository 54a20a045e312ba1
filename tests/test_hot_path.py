"""The hot path (issue 14) computes what the pre-rewrite code computed.

``tests/data/reference_runs.npz`` holds q, tau and s of runs recorded with the code before the
rewrite (``tests/data/make_reference_runs.py``), with each law's gains. Each case is rebuilt
with those gains and must agree to 1e-12 (relative to the signal's scale): the rewrite only
changed the order of a few sums (roundoff). Cases c5-c7 (Panda, generic: computed-torque, tsmc,
ftsmc) were re-recorded at issue 11 with the arm-tuned defaults of ``from_bounds`` (computed
torque at 30 rad/s, TSMC/FTSMC scaled with the sampling-aware layer), so that they anchor the
code paths the generic scenario now runs; the old fixed-layer path stays covered by the
paper's runs.
"""

from __future__ import annotations

import dataclasses
import json
from functools import cache
from pathlib import Path

import numpy as np
import pytest

from fixedtime_robot.controllers.registry import make_controller
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.build import build_run

DATA = np.load(Path(__file__).parent / "data" / "reference_runs.npz")
CASES = sorted({k.split("_")[0] for k in DATA.files}, key=lambda k: int(k[1:]))
STRIDE = 5
#: The baselines (69) take lambda_min(M0(q)) from LAPACK's eigvalsh, whose last bits depend on
#: memory alignment: the pre-rewrite code itself, rebuilt in a new process, reproduces its own
#: discontinuous tsmc/ftsmc runs only to ~1e-10 N m (measured 6.5e-11 on run A, 2.7e-10 on
#: Panda). Every other law must agree to 1e-12.
#: Run X's Fixed TSMC has the paper's thin layer (phi = 0.005): its gain u/phi multiplies a
#: roundoff in s, and a fresh machine (numpy 2.4.6, numba 0.68.1, pin 4.1.0; 2026-12-22)
#: measured 2.4e-12 N m on its torque, against 1e-12 where it was recorded.
TOLERANCE = {"tsmc": 1e-9, "ftsmc": 1e-9, ("paper-X", "fixed-tsmc"): 1e-11}


@cache
def _run(robot: str, scenario: str, law: str):
    # the paper's scenarios give each law its own nominal model; the arms share one
    return build_run(robot, scenario, law if robot == "su2020_2dof" else "fixed-tsmc",
                     bound_samples=256)  # the gains come from the file, not these bounds


def _case(key: str):
    robot, scenario, law, duration, params = json.loads(str(DATA[key + "_case"]))
    run = _run(robot, scenario, law)
    controller = make_controller(law, Dynamics(run.nominal), **params)
    return (robot, scenario, law), dataclasses.replace(run, controller=controller), duration


@pytest.mark.parametrize("key", CASES)
def test_a_run_equals_the_pre_rewrite_run_to_1e_12(key):
    label, run, duration = _case(key)
    res = run.simulate(duration=duration)
    assert res.ok, label
    for name in ("q", "tau", "s"):
        ref = DATA[f"{key}_{name}"]
        got = getattr(res, name)[::STRIDE]
        assert got.shape == ref.shape, (label, name)
        scale = max(1.0, float(np.max(np.abs(ref))))
        err = float(np.max(np.abs(got - ref)))
        tol = TOLERANCE.get(label[1:], TOLERANCE.get(label[2], 1e-12))
        assert err <= tol * scale, (label, name, err)
    want = json.loads(str(DATA[key + "_diag"]))
    got = res.meta["diagnostics"]
    assert set(got) == set(want), label
    for k, v in want.items():
        assert got[k] == pytest.approx(v, rel=1e-12), (label, k)


def test_numba_is_imported_only_when_a_law_first_runs():
    import subprocess
    import sys

    code = ("import sys; import fixedtime_robot.sim.simulator, "
            "fixedtime_robot.controllers.fixed_tsmc; "
            "print('numba' in sys.modules); from fixedtime_robot.controllers.functions import sig; "
            "sig(-2.0, 2.0); print('numba' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "True"]


def test_a_kernel_compiled_equals_its_own_python_source():
    from fixedtime_robot.controllers.fixed_tsmc import fixed_tsmc_row

    rng = np.random.default_rng(7)
    n = 4
    q, v, rq, rv, ra, nle = rng.normal(size=(6, n))
    G = np.abs(rng.normal(size=(6, n))) + 0.5
    S = np.array([0.5, 1.2, 1.3, 0.01, 3.0, 0.5, 0.3, 2.0])
    L = np.array([2.0, np.nan, 1e-4, 0.8, 1e-3])  # auto layer
    out = [(np.empty(n), np.empty(n), np.array([np.inf, 0.0, 0.0])) for _ in range(2)]
    u = [f(q, v, rq, rv, ra, nle, G, S, L, st, tau, s)
         for f, (tau, s, st) in zip((fixed_tsmc_row, fixed_tsmc_row.py_func), out)]
    assert u[0] == pytest.approx(u[1], rel=1e-14) and u[0] > 0
    for a, b in zip(out[0], out[1]):
        np.testing.assert_allclose(a, b, rtol=1e-14)
    assert out[0][2][0] <= out[0][2][1] and out[0][2][2] > 0  # the layer's figures were kept


CTI = np.load(Path(__file__).parent / "data" / "cti_reference.npz")


@pytest.mark.parametrize("robot,scenario", [("panda", None), ("su2020_2dof", "paper-C")])
def test_computed_torque_integral_as_a_kernel_equals_its_numpy_form_to_1e_12(robot, scenario):
    """``cti_reference.npz``: q, tau, s (every 5th sample of 1 s) recorded with the numpy form
    of the law, before it became the kernel ``cti_row``, with the gains it then placed at
    omega = 20 rad/s (given here: from_bounds now places them for the arm)."""
    run = build_run(robot, scenario, "computed-torque-integral", bound_samples=128,
                    duration=1.0, gains={"Kp": 1200.0, "Kd": 60.0, "Ki": 8000.0})
    res = run.simulate()
    key = f"{robot}_{scenario}"
    for name in ("q", "tau", "s"):
        ref = CTI[f"{key}_{name}"]
        got = getattr(res, name)[::STRIDE]
        assert got.shape == ref.shape
        scale = max(1.0, float(np.max(np.abs(ref))))
        assert float(np.max(np.abs(got - ref))) <= 1e-12 * scale, name
