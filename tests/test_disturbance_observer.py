"""The disturbance observer beside the law (fixedtime_robot.controllers.disturbance_observer):
what it estimates, its batched rows, its gains, the controller file's record of it, and the
run loop giving a law the robot's torque limits (issue 30)."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from fixedtime_robot import build_run
from fixedtime_robot.controllers.base import Controller
from fixedtime_robot.controllers.controller_file import ControllerFile
from fixedtime_robot.controllers.disturbance_observer import DisturbanceObserver
from fixedtime_robot.controllers.wrapped import WrappedLaw
from fixedtime_robot.design.profile import (
    HEAVY_LINK,
    OBSERVER_ARM_SHARE,
    OBSERVER_COUPLED,
    OBSERVER_GAIN_MAX,
    OBSERVER_LOWPASS,
    OBSERVER_NOISE_SHARE,
    observer_for,
)
from fixedtime_robot.exceptions import InvalidArgumentError
from fixedtime_robot.model.disturbances import Disturbance
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.noise import velocity_noise_bound
from fixedtime_robot.sim.realism import PROFILES
from fixedtime_robot.sim.simulator import simulate
from fixedtime_robot.trajectories import Constant
from tests.fuzz_inputs import base_documents
from tests.test_controller_schema import DESIGN, edited, write

DT = 1e-3
KP, KD = 100.0, 5.0  # the hold's PD: well damped under the 1 ms hold on two_link()


class Hold(Controller):
    """A PD hold about the reference with the nominal gravity, ``(n,)`` or ``(B, n)``."""

    name = "hold"

    def compute_torque(self, t, q, v, ref):
        q, v = np.asarray(q, float), np.asarray(v, float)
        self.s = np.zeros_like(q)
        return self.nominal.gravity(q) - KP * (q - ref.q) - KD * v


def two_link(mass: float = 1.0) -> pin.Model:
    """A planar 2-link arm under gravity (links of 0.5 m, ``mass`` kg each)."""
    model = pin.Model()
    parent, place = 0, pin.SE3.Identity()
    for i in range(2):
        j = model.addJoint(parent, pin.JointModelRY(), place, f"j{i}")
        model.appendBodyToJoint(j, pin.Inertia(mass, np.array([0.0, 0.0, 0.25]),
                                               np.diag([0.02, 0.02, 0.001])), pin.SE3.Identity())
        parent, place = j, pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5]))
    return model


def test_the_observer_recovers_the_torque_the_nominal_model_misses_within_its_lag():
    # the plant is 1.3x the nominal model: at rest the residual is the missing gravity
    nominal, plant = Dynamics(two_link(1.0)), Dynamics(two_link(1.3))
    q = np.array([0.4, -0.3])
    ctrl = DisturbanceObserver(Hold(nominal), gain=50.0, lowpass=None, dt=DT)
    res = simulate(plant, ctrl, Constant(q), duration=0.6, q0=q, dt=DT, tau_max=np.inf)
    q_end = res.q[-1]
    missing = plant.gravity(q_end) - nominal.gravity(q_end)  # what the plant needs beyond ĝ
    # after 30 lags (0.6 s at K_O = 50 1/s) the estimate is the missing torque (subtracted:
    # it is the disturbance's opposite) and the arm holds the reference
    law = nominal.gravity(q_end) - KP * res.e[-1] - KD * res.v[-1]  # the hold's own torque
    assert np.allclose(res.tau[-1] - law, missing, rtol=0.05, atol=0.01)
    assert np.linalg.norm(res.e[-1]) < 0.05 * np.linalg.norm(missing) / KP
    # without the observer the PD leaves the missing torque as a stuck error
    plain = simulate(plant, Hold(nominal), Constant(q), duration=0.6, q0=q, dt=DT,
                     tau_max=np.inf)
    assert np.linalg.norm(plain.e[-1]) > 0.5 * np.linalg.norm(missing) / KP  # ~ its static
    assert np.linalg.norm(plain.e[-1]) > 20 * np.linalg.norm(res.e[-1])


def test_batched_rows_match_one_arm_at_a_time_and_a_dropped_row_keeps_the_others_state():
    nominal = Dynamics(two_link())
    rng = np.random.default_rng(3)
    Q, V = rng.normal(size=(6, 3, 2)) * 0.3, rng.normal(size=(6, 3, 2))
    ref = Constant(np.zeros(2))
    batch = DisturbanceObserver(Hold(nominal), [40.0, 80.0], 30.0, DT)
    ones = [DisturbanceObserver(Hold(nominal), [40.0, 80.0], 30.0, DT) for _ in range(3)]
    for k in range(6):
        rows = batch.compute_torque(k * DT, Q[k], V[k], ref(k * DT))
        for b, one in enumerate(ones):
            assert np.allclose(rows[b], one.compute_torque(k * DT, Q[k, b], V[k, b],
                                                           ref(k * DT)), atol=1e-9)
    batch.keep_rows(np.array([2, 0]))
    after = batch.compute_torque(6 * DT, Q[5, [2, 0]], V[5, [2, 0]], ref(6 * DT))
    for b, row in zip((2, 0), after):
        assert np.allclose(row, ones[b].compute_torque(6 * DT, Q[5, b], V[5, b], ref(6 * DT)),
                           atol=1e-9)


class AddOutside(WrappedLaw):
    """A wrapper outside the observer that adds a torque ``f(t)`` after it (as the friction
    feedforward does), telling the law through its offset."""

    def __init__(self, law, f):
        super().__init__(law)
        if callable(f):
            self.f = f
        else:
            const = np.asarray(f, float)
            self.f = lambda t: const

    def compute_torque(self, t, q, v, ref):
        f = np.broadcast_to(self.f(t), np.shape(q))
        self.law.set_offset(f)
        tau = self.law.compute_torque(t, q, v, ref)
        self.law.set_offset(None)
        return tau + f


class Reversal(Disturbance):
    """A Coulomb-like torque ``d0`` that reverses at ``t0`` [s]: ``d0`` before, ``-d0`` after."""

    def __init__(self, d0, t0):
        super().__init__(len(d0))
        self.d0, self.t0 = np.asarray(d0, float), float(t0)

    def __call__(self, t):
        sign = np.where(np.asarray(t) < self.t0, 1.0, -1.0)
        return sign[..., None] * self.d0


def test_the_observer_estimates_what_an_outer_model_leaves_so_a_wrong_model_is_corrected():
    # on the exact model an outer torque f is a model of a disturbance the plant does not
    # have: the observer counts it in its model, not its command, so it reads f back as the
    # residual and cancels it, and the hold keeps no static error (had it counted f as
    # command, it would estimate nothing and the hold would keep K_P e = f)
    nominal = Dynamics(two_link())
    q = np.array([0.2, 0.1])
    f = np.array([1.0, -0.5])
    obs = DisturbanceObserver(Hold(nominal), 50.0, None, DT)
    res = simulate(nominal, AddOutside(obs, f), Constant(q), duration=2.0, q0=q, dt=DT,
                   tau_max=np.inf)
    plain = simulate(nominal, AddOutside(Hold(nominal), f), Constant(q), duration=2.0, q0=q,
                     dt=DT, tau_max=np.inf)
    assert np.allclose(KP * plain.e[-1], f, rtol=0.02)  # the wrong model, uncorrected
    assert np.linalg.norm(KP * res.e[-1]) < 0.02 * np.linalg.norm(f)


def test_a_friction_model_outside_the_observer_takes_a_reversal_at_once():
    # the plant's disturbance reverses (a Coulomb torque at a velocity reversal); a model of it
    # outside the observer cancels the step the sample it happens, and the observer, left
    # only the residual, adds no lag: the hold barely moves. The observer alone takes the
    # step a lag late, so the arm swings
    nominal = Dynamics(two_link())
    q = np.array([0.2, 0.1])
    d = Reversal(np.array([-1.0, 0.5]), 0.5)  # the plant's M qdd + C qd + g + d = tau
    both = simulate(nominal, AddOutside(DisturbanceObserver(Hold(nominal), 50.0, None, DT),
                                        d), Constant(q), duration=1.0, q0=q,
                    dt=DT, tau_max=np.inf, disturbance=d)
    alone = simulate(nominal, DisturbanceObserver(Hold(nominal), 50.0, None, DT), Constant(q),
                     duration=1.0, q0=q, dt=DT, tau_max=np.inf, disturbance=d)
    after = both.t >= 0.5
    swing = np.abs(alone.e[after]).max()
    assert swing > 0.1 * np.abs(d.d0).max() / KP  # the observer alone: a lag's swing
    assert np.abs(both.e[after]).max() < 0.05 * swing


@pytest.mark.parametrize("gain, lowpass, says", [
    (-1.0, None, r"gain K_O must be finite and >= 0 \[1/s\], got -1.0"),
    (np.inf, None, r"gain K_O must be"),
    ([1.0, 2.0, 3.0], None, r"must be one number or 2 each"),
    (10.0, 0.0, r"lowpass must be > 0 \[Hz\] \(or None\), got 0.0"),
    (10.0, "x", r"must be one number or 2 each"),
])
def test_bad_observer_gains_are_refused_naming_the_value(gain, lowpass, says):
    with pytest.raises(InvalidArgumentError, match=says):
        DisturbanceObserver(Hold(Dynamics(two_link())), gain, lowpass, DT)


def test_the_design_gives_the_heavy_links_one_gain_and_each_light_link_its_own():
    lab = PROFILES["lab"]
    inertia = np.array([1.4, 2.6, 0.9, 0.8, 0.02, 0.04, 0.005])  # a Panda's, roughly
    tau_max = np.array([87.0] * 4 + [12.0] * 3)
    o = observer_for(lab, DT, inertia, tau_max)
    K = np.array(o["gain"])
    eps_v = velocity_noise_bound(lab, DT, 7)
    noise = K * inertia * eps_v  # the noise torque each gain lets through [N m]
    heavy = inertia >= HEAVY_LINK * inertia.max()
    assert heavy.tolist() == [True] * 4 + [False] * 3
    # one gain on the heavy links: the worst of them exactly at its share
    assert np.all(K[heavy] == K[0])
    assert np.isclose((noise / tau_max)[heavy].max(), OBSERVER_ARM_SHARE, rtol=1e-3)
    # each light link at its own share, or the cap
    light = np.minimum(OBSERVER_NOISE_SHARE * tau_max / (inertia * eps_v), OBSERVER_GAIN_MAX)
    assert np.allclose(K[~heavy], light[~heavy], rtol=1e-3)
    assert K.max() <= OBSERVER_GAIN_MAX and K[-1] == OBSERVER_GAIN_MAX
    assert o["lowpass"] == OBSERVER_LOWPASS
    assert observer_for(None, DT, inertia, tau_max) is None


def test_strongly_coupled_joints_share_the_least_gain_of_their_group():
    """A Kinova-like inertia: joint 5 (light) coupled at 0.84 to joint 3 (heavy) takes the heavy
    links' gain; joints 1 and 4 (both light, coupled at 0.73) share the smaller of theirs;
    joint 6, coupled at 0.41 (under the threshold), keeps its own."""
    lab = PROFILES["lab"]
    d = np.array([0.01, 1.2, 0.26, 0.06, 0.02, 0.003])  # M_ii [kg m^2]
    c = np.eye(6)
    for i, j, x in ((2, 4, -0.84), (0, 3, 0.73), (3, 5, 0.41)):
        c[i, j] = c[j, i] = x
    M = np.sqrt(d)[:, None] * c * np.sqrt(d)[None, :]
    np.linalg.cholesky(M)  # a mass matrix: positive definite
    tau_max = np.array([40.0, 80.0, 40.0, 20.0, 20.0, 20.0])
    own = np.array(observer_for(lab, DT, d, tau_max)["gain"])  # the diagonal alone: no groups
    K = np.array(observer_for(lab, DT, M, tau_max)["gain"])
    assert 0.41 < OBSERVER_COUPLED <= 0.73
    assert K[1] == K[2] == K[4] == min(own[1], own[4]) < own[4]
    assert K[0] == K[3] == min(own[0], own[3]) < own[0]
    assert K[5] == own[5]
    assert np.all(K <= own)  # grouping only ever lowers a gain


@pytest.fixture(scope="module")
def base():
    doc = json.loads(base_documents()["controller.json"])
    doc["design"] = {**json.loads(json.dumps(DESIGN)),
                     "disturbance_observer": {"gain": [20.0, 200.0], "lowpass": 40.0}}
    return doc


def test_a_controller_file_with_an_observer_runs_the_law_inside_it(tmp_path, base):
    run = build_run("su2020_2dof", controller_file=ControllerFile.load(write(tmp_path, base)),
                    duration=0.01)
    chain, c = [], run.controller
    while c is not None:
        chain.append(type(c).__name__)
        c = c.__dict__.get("law")
    assert chain[:2] == ["FrictionFeedforward", "DisturbanceObserver"]
    obs = run.controller.law
    assert obs.K_O.tolist() == [20.0, 200.0] and obs.f_r.tolist() == [40.0, 40.0]
    assert run.meta["disturbance_observer"] == {"gain": [20.0, 200.0], "lowpass": 40.0}


@pytest.mark.parametrize("key, value, says", [
    ("design.disturbance_observer.gain", -1.0, r"disturbance_observer\.gain must be a finite "
     r"number >= 0"),
    ("design.disturbance_observer.gain", [1.0, 2.0, 3.0], r"disturbance_observer\.gain has 3 "
     r"values, armature 2"),
    ("design.disturbance_observer.lowpass", 600.0, r"disturbance_observer\.lowpass must be "
     r"below Nyquist, 500 Hz at dt = 0.001 s, got 600 Hz"),
    ("design.disturbance_observer", {"lowpass": 40.0}, r"disturbance_observer\.gain is "
     r"missing"),
    ("design.disturbance_observer.K", 1.0, r"unknown key design\.disturbance_observer\.K"),
])
def test_a_damaged_observer_in_a_controller_file_is_one_line(tmp_path, base, key, value, says):
    p = write(tmp_path, edited(base, key, value))
    with pytest.raises(InvalidArgumentError, match=says) as exc:
        ControllerFile.load(p)
    assert "\n" not in str(exc.value)
