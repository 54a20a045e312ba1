"""Issue 30's flow on Panda at scale: a design inside the Franka's envelope, run on the sim
backend with the FCI's rate limit, and its claim checked on fresh draws from the stated set."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fixedtime_robot.cli import main
from fixedtime_robot.controllers.controller_file import ControllerFile
from fixedtime_robot.sim.results import SimulationResult

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def franka_file(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("franka") / "fr.json"
    assert main(["design", "panda", "--T", "2", "--envelope", "franka", "--out", str(out),
                 "--no-progress"]) == 0
    return out


@pytest.mark.parametrize("relative", [False, True])
def test_a_franka_envelope_design_runs_10_s_on_the_sim_backend_inside_the_rate(
        franka_file, tmp_path, relative):
    cf = ControllerFile.load(franka_file)
    d = cf.design
    out = tmp_path / "run"
    # the sim backend is paced to the wall clock: on CI's 2 cores shared by 4 workers a state
    # can come 20 ms late (the default deadline), which says nothing of the law; the envelope's
    # own checks (torque, rate, joint and velocity limits, error bound) stay as they are
    argv = ["run", "panda", "--backend", "sim", "--controller-file", str(franka_file),
            "--torque-rate", "1000", "--duration", "10", "--deadline", "1", "--out", str(out),
            "--no-progress"]
    assert main(argv + (["--relative"] if relative else [])) == 0
    r = SimulationResult.load(out)
    assert r.status == "settled" and r.meta["safety"]["reason"] == "completed"
    e = np.linalg.norm(r.e, axis=1)
    outside = np.flatnonzero(e > d["verification"]["band"])
    settled_at = r.t[outside[-1] + 1] if outside.size else 0.0
    assert settled_at <= d["T_verified"] + 5 * cf.dt  # and stayed settled to the end
    assert np.sqrt(np.mean(e[r.t >= d["target_T"]] ** 2)) <= 1e-2
    rate = np.abs(np.diff(r.tau, axis=0)) / cf.dt
    assert rate.max() <= 1000.0 + 1e-6  # every sample, every joint
    after = r.t[1:] >= d["target_T"]
    chattering = rate[after].sum() * cf.dt / (r.t[-1] - d["target_T"])
    assert chattering <= d["chattering_budget"]


def test_fresh_draws_from_the_stated_set_fail_no_more_than_the_files_epsilon(franka_file):
    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "fresh_draws.py"),
                           str(franka_file), "--draws", "300", "--seed", "3"],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "holds" in done.stdout.splitlines()[-1]
