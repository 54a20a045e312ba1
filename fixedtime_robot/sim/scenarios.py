"""Named runs: robot + nominal model + reference + initial state + controller + gains + bounds.

The paper's runs (SPEC's table) are ``paper-A`` ... ``paper-E`` and ``paper-X`` on
``su2020_2dof``; ``generic`` fits any arm (a smooth reference inside the joint limits, about a
home its torque limits can hold, an initial offset, a 20% lighter nominal model, bounds
estimated by sampling, the diagonal preconditioner and the sampling-aware boundary layer).

>>> run = build_run("su2020_2dof", "paper-A")          # doctest: +SKIP
>>> result = run.simulate()                             # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..bounds import Bounds
from ..model.disturbances import Disturbance, PaperD1
from ..model.dynamics import Dynamics
from ..model.robots import Robot
from ..trajectories import ExperimentX, PaperSine72, PaperStep65, Sinusoid, Trajectory
from .feasibility import inverse_dynamics

__all__ = ["Scenario", "SCENARIOS", "default_scenario", "default_controllers", "PAPER_ROBOT",
           "PAPER_BOUNDS"]

PAPER_ROBOT = "su2020_2dof"

_FIXED_SIM = dict(delta=0.01, alpha=0.5, beta=1.2, r=1.2, k=1.0, K0=2.0, K1=2.0, K2=2.0)
# The paper's law on other arms: K0 in acceleration units, K0 = 2 M0 (FixedTSMC.from_bounds).
_FIXED_ARMS = {**{k: v for k, v in _FIXED_SIM.items() if k != "K0"}, "K0_per_inertia": 2.0,
               "K1": 8.0, "K2": 8.0}
_TSMC = dict(m=5, n=3, k1=4.0)
_FTSMC = dict(k1=1.0, k2=2.0, Gamma1=2.0, Gamma2=5.0 / 3.0)
#: the paper's rounded bounds (SPEC): m1 = 0.09, m2 = 0.2 (c = 0.3793), b0 = 12, b1 = 2.2, b2 = 2.8
PAPER_BOUNDS = Bounds.from_values(m1=0.09, m2=0.2, b0=12.0, b1=2.2, b2=2.8, robot=PAPER_ROBOT)
_CT = dict(Kp=100.0, Kd=20.0)
# The passivity form beside the paper's runs (for `compare`; the paper's law stays the default),
# on the paper's surface (K1 = K2 = 2, delta = 0.01): discontinuous in run A, the
# sampling-aware layer in the continuous runs.
_PASSIVITY_A: dict[str, Any] = dict(K1=2.0, K2=2.0, delta=0.01)
_PASSIVITY_C: dict[str, Any] = {**_PASSIVITY_A, "phi": "auto"}
#: the metric form's TSMC and FTSMC siblings (issue 31) where the metric form is continuous
_SIBLINGS_C: dict[str, Any] = {law: {"delta": 0.01, "phi": "auto"}
                               for law in ("tsmc-metric", "ftsmc-metric")}


@dataclass(frozen=True)
class Scenario:
    """A named run.

    Attributes:
        name: e.g. ``"paper-A"``.
        description: one line.
        reference: the trajectory, or a factory ``robot -> Trajectory`` for any arm.
        q0: initial positions, or None for the reference's start plus ``offset``.
        duration: final time [s].
        controllers: default gains per controller name; the first is the default law. Each
            law builds itself from these and the bounds (``Controller.from_bounds``).
        bounds: the paper's bound values (a :class:`Bounds` of mode ``"given"``), or None to
            estimate.
        disturbance: d(t), or None.
        gravity: False lays the arm in a horizontal plane (run X).
        tau_max: torque limits [N m] replacing the URDF's, or None.
        robot: the robot the scenario is written for (None = any).
        offset: initial offset [rad] from the reference for ``q0 = None``.
        mass_scale: nominal masses and inertias = true times this factor.
        preconditioner: ``"auto"`` (diagonal D) or None (the paper's scalar M0), for the
            paper's law's estimated bounds.
    """

    name: str
    description: str
    reference: Trajectory | Callable[[Robot], Trajectory]
    q0: tuple[float, ...] | None
    duration: float
    controllers: dict[str, dict[str, Any]]
    bounds: Bounds | None = None
    disturbance: Disturbance | None = None
    gravity: bool = True
    tau_max: tuple[float, ...] | None = None
    robot: str | None = PAPER_ROBOT
    offset: float = 0.1
    mass_scale: float = 0.8
    preconditioner: str | None = None

    def trajectory(self, robot: Robot) -> Trajectory:
        """The reference for ``robot``."""
        return self.reference if isinstance(self.reference, Trajectory) else self.reference(robot)


#: the share of a torque limit the generic reference may need on the true model (the rest is
#: the law's room to correct an error), and how many poses the search for a home tries
_TORQUE_SHARE = 0.8
_HOMES = 512


def _torque_ratio(robot: Robot, ref: Sinusoid, tau_max: np.ndarray, *, dt: float = 0.01) -> float:
    r"""The largest :math:`|\tau_i| / \tau_{\max,i}` the reference needs on the true model
    (inverse dynamics every ``dt`` over one period)."""
    tau = inverse_dynamics(robot.model, ref, np.arange(0.0, ref.period, dt))  # (N, n)
    return float(np.max(np.abs(tau) / tau_max))


def _torque_home(robot: Robot, ref: Sinusoid, tau_max: np.ndarray) -> Sinusoid:
    r"""The generic reference moved where the arm can hold it: where the mid-range home needs
    more than :data:`_TORQUE_SHARE` of a torque limit (a long arm held out against gravity,
    talos_left_arm, baxter), the home becomes the pose of least :math:`\max_i |g_i(q)| /
    \tau_{\max,i}` among seeded draws inside the inner half of the joint ranges, and the
    amplitudes halve until the reference fits (at most three times). Unchanged where it
    already fits, and kept as it is when nothing fits (the feasibility check then refuses it,
    naming the joint)."""
    if _torque_ratio(robot, ref, tau_max) <= _TORQUE_SHARE:
        return ref
    lo, hi = robot.position_limits
    mid, half = ref.home, np.where(np.isfinite(hi - lo), 0.25 * (hi - lo), np.pi / 2)
    rng = np.random.default_rng(0)
    plant = Dynamics(robot.model)
    homes = np.vstack([mid, mid + half * rng.uniform(-1.0, 1.0, (_HOMES, mid.size))])
    ratios = [float(np.max(np.abs(plant.gravity(h)) / tau_max)) for h in homes]
    home = homes[int(np.argmin(ratios))]
    for shrink in (1.0, 0.5, 0.25, 0.125):
        moved = Sinusoid(home, shrink * ref.amplitude, ref.frequency, ref.phase)
        if _torque_ratio(robot, moved, tau_max) <= _TORQUE_SHARE:
            return moved
    return ref


def _generic_reference(robot: Robot) -> Trajectory:
    """Sinusoids inside the joint limits, each at most half its joint's URDF velocity limit
    (kinova's 0.63 rad/s joints; the other half is the room a law needs to correct an error
    inside the velocity watchdog, ``design --envelope``), about a home the arm can hold inside
    its torque limits (:func:`_torque_home`)."""
    lo, hi = robot.position_limits
    ref = Sinusoid.inside_limits(lo, hi, fraction=0.3, max_amplitude=0.4, period=4.0)
    vlim = np.asarray(robot.model.velocityLimit, dtype=float)
    cap = np.where((vlim > 0) & np.isfinite(vlim), 0.5 * vlim / ref.frequency, np.inf)
    if np.any(ref.amplitude > cap):
        ref = Sinusoid(ref.home, np.minimum(ref.amplitude, cap), ref.frequency, ref.phase)
    tau_max = robot.effort_limit  # inf where the URDF gives none
    return _torque_home(robot, ref, tau_max) if np.any(np.isfinite(tau_max)) else ref


def _paper(name: str, description: str, reference: Trajectory, q0: tuple[float, ...],
           controllers: dict[str, dict[str, Any]], duration: float = 5.0, **kw: Any) -> Scenario:
    return Scenario(name, description, reference, q0, duration, controllers,
                    bounds=kw.pop("bounds", PAPER_BOUNDS), **kw)


_C = 0.005  # the paper's boundary layer phi
SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        _paper("paper-A", "run A (figs 2-4): reference (65), discontinuous laws (24)",
               PaperStep65(), (1.0, 1.5),
               {"fixed-tsmc": _FIXED_SIM, "tsmc": _TSMC, "ftsmc": _FTSMC,
                "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_A, "fixed-tsmc-metric": _PASSIVITY_A}),
        _paper("paper-B", "run B (figs 5-6): reference (65), continuous Fixed TSMC (60)",
               PaperStep65(), (1.0, 1.5),
               {"fixed-tsmc": {**_FIXED_SIM, "phi": _C}, "tsmc": {**_TSMC, "phi": _C},
                "ftsmc": {**_FTSMC, "phi": _C}, "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_C, "fixed-tsmc-metric": _PASSIVITY_C,
                **_SIBLINGS_C}),
        _paper("paper-C", "run C (figs 7-8): reference (65) from [3, 2.5] with d1, continuous",
               PaperStep65(), (3.0, 2.5),
               {"fixed-tsmc": {**_FIXED_SIM, "phi": _C}, "ftsmc": {**_FTSMC, "phi": _C},
                "tsmc": {**_TSMC, "phi": _C}, "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_C, "fixed-tsmc-metric": _PASSIVITY_C,
                **_SIBLINGS_C},
               disturbance=PaperD1()),
        _paper("paper-D", "run D (figs 9-10): as C with K0 = diag(5, 4)",
               PaperStep65(), (3.0, 2.5),
               {"fixed-tsmc": {**_FIXED_SIM, "K0": [5.0, 4.0], "phi": _C},
                "ftsmc": {**_FTSMC, "phi": _C}, "tsmc": {**_TSMC, "phi": _C},
                "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_C, "fixed-tsmc-metric": _PASSIVITY_C,
                **_SIBLINGS_C},
               disturbance=PaperD1()),
        _paper("paper-E", "run E (figs 11-13): reference (72) with d1, continuous",
               PaperSine72(), (1.0, 1.5),
               {"fixed-tsmc": {**_FIXED_SIM, "phi": _C}, "ftsmc": {**_FTSMC, "phi": _C},
                "tsmc": {**_TSMC, "phi": _C}, "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_C, "fixed-tsmc-metric": _PASSIVITY_C,
                **_SIBLINGS_C},
               disturbance=PaperD1(), duration=10.0),
        _paper("paper-X", "experiment (figs 17-20) replayed: horizontal plane, tau_max = 30 N m",
               ExperimentX(), (0.0, 0.0),
               {"fixed-tsmc": dict(delta=0.01, alpha=0.5, beta=1.2, r=1.5, k=1.0,
                                   K0=[4.0, 3.0], K1=2.0, K2=2.0, phi=_C),
                "tsmc": {**_TSMC, "phi": _C}, "ftsmc": {**_FTSMC, "k2": 3.0, "phi": _C},
                "computed-torque": _CT,
                "fixed-tsmc-passivity": _PASSIVITY_C, "fixed-tsmc-metric": _PASSIVITY_C,
                **_SIBLINGS_C},
               duration=10.0, gravity=False, tau_max=(30.0, 30.0),
               bounds=Bounds.from_values(m1=0.09, m2=0.2, c=0.5, b0=15.0, b1=3.0, b2=4.0,
                                         robot=PAPER_ROBOT)),
        Scenario("generic", "any arm: sinusoids inside the joint and torque limits, 0.1 rad "
                 "initial offset",
                 _generic_reference, None, 5.0,
                 {"fixed-tsmc-metric": {"phi": "auto"},
                  "fixed-tsmc-passivity": {"phi": "auto"},
                  "fixed-tsmc": {**_FIXED_ARMS, "phi": "auto"},
                  "tsmc": {**_TSMC, "tuning": "arm"}, "ftsmc": {**_FTSMC, "tuning": "arm"},
                  "computed-torque": {}, "tsmc-metric": {"phi": "auto"},
                  "ftsmc-metric": {"phi": "auto"}},
                 robot=None, preconditioner="auto"),
    )
}


def default_scenario(robot: str) -> str:
    """``paper-A`` on the paper's arm, ``generic`` on any other."""
    return "paper-A" if robot == PAPER_ROBOT else "generic"


def default_controllers(robot: str, *, campaign: bool = False) -> tuple[str, ...]:
    """The laws ``compare`` (or ``campaign``) runs by default, the default law first.

    The paper's arm keeps the paper's law first; every other arm leads with the metric form of
    the passivity form (``fixed-tsmc-metric``, ``docs/passivity_form.md``). ``compare`` shows
    the default law and the paper's (on the paper's arm, the passivity form) beside the
    baselines, and on every arm but the paper's also computed torque with integral action
    (``computed-torque-integral``: the model-based baseline a reviewer asks for); a campaign
    runs the default law and the baselines. The paper's arm keeps the paper's set (its runs,
    ``reproduce``, have their own fixed lists and do not read this).

    Args:
        robot: robot name (or URDF stem).
        campaign: the campaign's list rather than the comparison's.

    Returns:
        Registry names.
    """
    first, second = (("fixed-tsmc", "fixed-tsmc-passivity") if robot == PAPER_ROBOT
                     else ("fixed-tsmc-metric", "fixed-tsmc"))
    if campaign:
        return (first, "tsmc", "ftsmc")
    extra = () if robot == PAPER_ROBOT else ("computed-torque-integral",)
    return (first, second, "tsmc", "ftsmc", *extra)


