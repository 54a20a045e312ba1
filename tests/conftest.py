"""Shared fixtures: the paper's arm, its closed form (61)-(64), and a seeded generator.

The suite keeps its own cache directory (bounds, meshes): a fresh one per session, removed at
its end, so it neither reads nor fills the user's ``~/.cache/fixedtime-robot``; set
``FIXEDTIME_ROBOT_CACHE`` to keep one across sessions. Subprocesses inherit it.
"""

from __future__ import annotations

import os
import shutil
import tempfile

import numpy as np
import pytest
from hypothesis import settings

from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.model.uncertainty import perturb_model
from fixedtime_robot.sim import bounds_cache

_OWN_CACHE = None
if not os.environ.get("FIXEDTIME_ROBOT_CACHE"):
    _OWN_CACHE = os.environ["FIXEDTIME_ROBOT_CACHE"] = tempfile.mkdtemp(
        prefix="fixedtime-robot-tests-")


def pytest_sessionfinish(session, exitstatus):
    if _OWN_CACHE is not None:
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)


#: the longest modules of the slow part (measured, longest first): pytest-xdist's ``--dist
#: loadfile`` hands out files in collection order, so these start first and the short ones fill
#: in around them (collected in name order, the two longest came last: the run's tail waited on
#: them with a core idle)
LONGEST_FIRST = ("test_design.py", "test_profile_design.py", "test_batch.py",
                 "test_envelope_acceptance.py", "test_passivity.py", "test_design_campaign.py",
                 "test_docs.py", "test_fuzz.py")


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: the rest keep


# Seed every generator: hypothesis draws the same examples on every run.
settings.register_profile("seeded", derandomize=True)
settings.load_profile("seeded")

P = dict(m1=0.5, m2=1.5, r1=1.0, r2=0.8, J1=5.0, J2=5.0, g=9.8)


def closed_form(q, qd, m1=P["m1"], m2=P["m2"], r1=P["r1"], r2=P["r2"], J1=P["J1"],
                J2=P["J2"], g=P["g"]):
    """M(q), C(q, qd) and g(q) of the paper's arm, (61)-(64)."""
    p1 = (m1 + m2) * r1**2 + m2 * r2**2 + J1
    p2 = m2 * r1 * r2
    p3 = m2 * r2**2
    p4 = p3 + J2
    p5 = (m1 + m2) * r1 * g
    p6 = m2 * r2 * g
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    M = np.array([[p1 + 2 * p2 * c2, p3 + p2 * c2], [p3 + p2 * c2, p4]])
    C = np.array([[-p2 * s2 * qd[1], -p2 * s2 * (qd[0] + qd[1])], [p2 * s2 * qd[0], 0.0]])
    G = np.array([p5 * np.cos(q[0]) + p6 * np.cos(q[0] + q[1]), p6 * np.cos(q[0] + q[1])])
    return M, C, G


@pytest.fixture(scope="session")
def paper_robot():
    return load_robot("su2020_2dof")


@pytest.fixture(scope="session")
def paper_nominal(paper_robot):
    return perturb_model(paper_robot.model, mass_scale=0.8)


@pytest.fixture(scope="session")
def paper_nominal_dyn(paper_nominal):
    return Dynamics(paper_nominal)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def own_cache(tmp_path, monkeypatch):
    """A fresh, empty cache directory for this test."""
    monkeypatch.setenv("FIXEDTIME_ROBOT_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture
def estimates(monkeypatch):
    """Counts the estimates actually made (not read from the cache)."""
    made = []
    real = bounds_cache.estimate_bounds

    def counting(*args, **kw):
        made.append(kw.get("samples"))
        return real(*args, **kw)

    monkeypatch.setattr(bounds_cache, "estimate_bounds", counting)
    return made
