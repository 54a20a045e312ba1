r"""A design for a realism profile: what the bench's friction, actuators and sensors do to the
bounds, the reachable band and the hold limits (``design ROBOT --realism lab|industrial|FILE``).

**Bounds.** What the profile adds to the plant and the nominal model does not hold enters the
disturbance bound :math:`d_M` of every law's bounds (:math:`b_0` of the paper's law,
:math:`\beta_d` of the passivity and metric forms), as the norm of a per-joint bound
:math:`\bar d_i`, at the reference's speeds :math:`v_i = \max_t|\dot q_{d,i}(t)|`:

.. math::

    \bar d_i = \underbrace{|B_i - \hat B_i|\,v_i + |F_{c,i} - \hat F_{c,i}|}_{\text{friction
    (residual)}} + \underbrace{3\sigma_{\tau,i}}_{\text{torque noise}}
    + \underbrace{\tau_{\max,i}/2^{b}}_{\text{DAC}} + \underbrace{\max_t|\tau_{p,i}(t)|}_{
    \text{payload}}, \qquad d_M \mathrel{+}= \|\bar d\|_2

with :math:`\hat B, \hat F_c` the nominal friction model the profile gives the controller
(0: nothing known, the whole friction is a disturbance) and :math:`\tau_p` the payload's torque
along the reference (its RNEA with the payload minus without). A design adapts that model
online inside the box :math:`[(1-\rho)\hat\theta_0, (1+\rho)\hat\theta_0]`
(:mod:`~fixedtime_robot.controllers.friction_feedforward`, :math:`\rho` =
:data:`~fixedtime_robot.controllers.friction_feedforward.ADAPTATION`'s range), so the friction
term is the residual's largest value over the box,
:math:`\max(|B_i - (1-\rho)\hat B_i|, |(1+\rho)\hat B_i - B_i|)\,v_i` plus the same for
:math:`F_c`: the bound holds wherever the estimates go. The friction residual holds
away from the reference's velocity reversals; at a reversal the compensation's smooth sign
(:mod:`~fixedtime_robot.controllers.friction_feedforward`) and the plant's Coulomb sign
disagree for a moment by up to :math:`F_c + \hat F_c`: not covered, and the run's verdict
says so where it matters (the equivalent disturbance along the run).

**Sensing.** The law sees :math:`e^m = e + \epsilon_q` and :math:`\dot e^m = \dot e +
\epsilon_v` (:func:`~fixedtime_robot.sim.noise.sliding_noise_bound`); in the linear zone of
:math:`S_\alpha` the surface is :math:`\dot e = -\lambda e + s` with
:math:`\lambda_i = K_{1,i}\delta^{\alpha-1}`, so a sliding variable held to its sensing error
:math:`\delta s` leaves :math:`|e_i| \le \epsilon_{q,i} + |\delta s_i|/\lambda_i`. The
**reachable band** is

.. math:: \varepsilon = \max\big(\delta,\ \|\epsilon_q + \delta s/\lambda\|_2\big)

(:func:`sensing_band`), with :math:`\epsilon_v` the velocity error the law gets (through its
own velocity filter where it has one, below; the friction a stuck joint is left with is not in
the formula). The run is verified to settle into it, and ``simulate`` judges a run from the file
against it. On a joint whose noise torque would pass :data:`NOISE_TORQUE_SHARE` of its limit
(:func:`velocity_filter_for`), the design gives the law its own first-order velocity filter
at :data:`VELOCITY_FILTER`
(:class:`~fixedtime_robot.controllers.velocity_filter.VelocityFilter`) and fits the layer's
noise floor to the filtered noise. A **delay** of :math:`d` samples shrinks the hold limits
of the surface and the reaching term by :func:`~fixedtime_robot.sim.noise.delayed_kappa`'s factor
:math:`\sin(\pi/(2(2d+1)))`, as it does the layer's.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ..controllers import Controller
from ..controllers.friction_feedforward import ADAPTATION
from ..model.dynamics import Dynamics
from ..sim.noise import (
    position_error_bound,
    sliding_error_bounds,
    velocity_noise_bound,
)
from ..sim.realism import Realism
from ..sim.sensing import RealismState

__all__ = ["DEFAULT_BAND", "ProfileDisturbance", "profile_disturbance", "sensing_band",
           "hold_factor", "compensation_of", "reference_speeds", "profile_record",
           "velocity_filter_of_run", "velocity_filter_for", "VELOCITY_FILTER", "observer_for",
           "observer_of_run", "OBSERVER_COUPLED", "OBSERVER_GAIN_MAX", "OBSERVER_LOWPASS",
           "OBSERVER_NOISE_SHARE", "OBSERVER_ARM_SHARE", "HEAVY_LINK", "BenchAdditions",
           "bench_additions", "friction_dominated", "coupling_groups", "heavy_links",
           "OBSERVER_LAG", "start_inertia"]


@dataclass(frozen=True)
class ProfileDisturbance:
    """The per-joint disturbance bound a profile adds (module docstring), [N m] each ``(n,)``.

    Attributes:
        friction: friction not covered by the nominal model, at the reference's speeds.
        torque_noise: 3 sigma of the torque noise.
        dac: half the DAC's step.
        payload: the payload's largest torque along the reference.
        speeds: the reference's largest speed per joint [rad/s].
        total: :math:`\\|\\bar d\\|_2` [N m], what :math:`d_M` grows by.
    """

    friction: list[float]
    torque_noise: list[float]
    dac: list[float]
    payload: list[float]
    speeds: list[float]
    total: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return asdict(self)


def _joints(x: Any, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(x, dtype=float), (n,)).copy()


def _residual(true: Any, nominal: Any, rho: float | None, n: int) -> np.ndarray:
    r"""The largest :math:`|\theta - \hat\theta|` per joint over the model the law may hold:
    the identified :math:`\hat\theta_0`, or the adaptation's box
    :math:`[(1-\rho)\hat\theta_0, (1+\rho)\hat\theta_0]`."""
    theta, theta0 = _joints(true, n), _joints(nominal, n)
    if not rho:
        return np.abs(theta - theta0)
    return np.maximum(np.abs(theta - (1.0 - rho) * theta0), np.abs((1.0 + rho) * theta0 - theta))


def reference_speeds(reference: Any, duration: float, samples: int = 2001) -> np.ndarray:
    """The reference's largest speed per joint over ``[0, duration]`` [rad/s] ``(n,)``."""
    return np.abs(reference(np.linspace(0.0, duration, samples)).v).max(axis=0)


def profile_disturbance(realism: Realism, model: Any, reference: Any, duration: float,
                        tau_max: np.ndarray, *, adaptation_range: float | None = None,
                        samples: int = 2001) -> ProfileDisturbance:
    r"""The bound :math:`\bar d` the profile adds, per joint (module docstring).

    Args:
        realism: the profile.
        model: the true plant's Pinocchio model (the payload is added to a copy).
        reference: the run's reference (a :class:`~fixedtime_robot.trajectories.Trajectory`).
        duration: the run's length [s] (the reference is sampled over it).
        tau_max: torque limits [N m] ``(n,)`` (the DAC spans them).
        adaptation_range: :math:`\rho` of the compensation's adaptation (the residual is
            then the largest over its box), or None for the identified model as it is.
        samples: reference samples.

    Returns:
        The :class:`ProfileDisturbance`.
    """
    n = model.nv
    ref = reference(np.linspace(0.0, duration, samples))
    speeds = np.abs(ref.v).max(axis=0)  # reference_speeds, on the samples the payload needs
    fric = (_residual(realism.viscous, realism.nominal_viscous, adaptation_range, n) * speeds
            + _residual(realism.coulomb, realism.nominal_coulomb, adaptation_range, n))
    noise = 3.0 * _joints(realism.torque_noise, n)
    lim = np.asarray(tau_max, dtype=float)
    dac = np.zeros(n) if realism.dac_bits is None else np.where(
        np.isfinite(lim), lim / 2.0 ** realism.dac_bits, 0.0)
    payload = np.zeros(n)
    if realism.payload > 0:
        state = RealismState([Realism(payload=realism.payload,
                                      payload_frame=realism.payload_frame)], n, 1e-3,
                             model=model)
        loaded, _ = state.plant(Dynamics(model))
        plain = Dynamics(model)
        payload = np.abs(loaded.inverse_dynamics(ref.q, ref.v, ref.a)
                         - plain.inverse_dynamics(ref.q, ref.v, ref.a)).max(axis=0)
    total = fric + noise + dac + payload
    return ProfileDisturbance(fric.tolist(), noise.tolist(), dac.tolist(), payload.tolist(),
                              speeds.tolist(), float(np.linalg.norm(total)))


def hold_factor(realism: Realism | None) -> float:
    r"""The factor a delay of :math:`d` samples puts on the hold limits:
    :math:`\sin(\pi/(2(2d+1)))` (1 without delay)."""
    d = 0 if realism is None else realism.delay
    return float(np.sin(np.pi / (2 * (2 * d + 1))))


#: the band [rad] of a law without the surface (20) (the baselines' default tolerance)
DEFAULT_BAND = 1e-2


def sensing_band(realism: Realism | None, controller: Controller | None,
                 velocity_filter: Any = None) -> float:
    r"""The reachable band :math:`\varepsilon = \max(\delta, \|\epsilon_q +
    \delta s/\lambda\|_2)` [rad] of a law on the surface (20) under the profile's sensing
    (module docstring); the law's :math:`\delta` without a profile, and :data:`DEFAULT_BAND`
    for a law without the surface (or None).

    Args:
        realism: the profile, or None.
        controller: the law (its K1, alpha, delta, dt).
        velocity_filter: the controller's velocity filter [Hz], or None.

    Returns:
        The band [rad].
    """
    delta = float(getattr(controller, "delta", DEFAULT_BAND))
    if realism is None or not all(hasattr(controller, a) for a in ("K1", "alpha", "dt")):
        return delta
    n = controller.n
    K1 = _joints(controller.K1 if np.ndim(controller.K1) < 2 else np.diagonal(controller.K1),
                 n)
    lam = K1 * delta ** (controller.alpha - 1.0)
    ds = sliding_error_bounds(realism, controller.dt, K1=K1, alpha=controller.alpha,
                              delta=delta, n=n, filter_cutoff=velocity_filter)
    return float(max(delta, np.linalg.norm(position_error_bound(realism, n) + ds / lam)))


def compensation_of(realism: Realism | None, speeds: Any = None) -> dict[str, Any] | None:
    """The nominal friction model a law designed for ``realism`` adds, adapted online
    (:data:`~fixedtime_robot.controllers.friction_feedforward.ADAPTATION`, at the reference's
    largest ``speeds`` (n,) [rad/s]) when the speeds are given; or None (no nominal model)."""
    if realism is None or not realism.has_nominal_friction:
        return None
    as_list = (lambda x: list(x) if isinstance(x, tuple) else float(x))  # noqa: E731
    out: dict[str, Any] = {"viscous": as_list(realism.nominal_viscous),
                           "coulomb": as_list(realism.nominal_coulomb)}
    if speeds is not None:
        out["adaptation"] = {**ADAPTATION, "speeds": [float(x) for x in speeds]}
    return out


#: the controller's own velocity filter [Hz] a design adds on a joint whose noise torque
#: would pass NOISE_TORQUE_SHARE of its limit: the best cutoff of the equal-tuning grid in
#: docs/realism.md (10-25 Hz for all three laws on run X)
VELOCITY_FILTER = 25.0
#: the share of a joint's torque limit its noise torque may take before it is filtered
NOISE_TORQUE_SHARE = 0.1


def start_inertia(run: Any) -> np.ndarray:
    r"""The nominal :math:`\hat M(q_0)` [kg m^2] ``(n, n)`` of a
    :class:`~fixedtime_robot.sim.build.Run` at its start (what the design's additions are
    sized on)."""
    return Dynamics(run.nominal).mass_matrix(np.asarray(run.q0, float))


def velocity_filter_of_run(realism: Realism | None, run: Any) -> float | None:
    r""":func:`velocity_filter_for` of a :class:`~fixedtime_robot.sim.build.Run`: its period,
    its nominal :math:`\hat M_{ii}` at its start and its torque limits."""
    return velocity_filter_for(realism, run.dt, np.diagonal(start_inertia(run)), run.tau_max)


def velocity_filter_for(realism: Realism | None, dt: float, inertia: np.ndarray,
                        tau_max: np.ndarray) -> float | None:
    r"""The controller's velocity filter [Hz] on every joint, or None for none.

    The velocity is filtered at :data:`VELOCITY_FILTER` when some joint's noise torque at the
    layer's largest gain, :math:`\tau_{n,i} = (\kappa_d/dt)\,\hat M_{ii}\,\varepsilon_{v,i}`
    (:math:`\kappa_d` = 0.8 times :func:`hold_factor`, :math:`\varepsilon_v` the bench's
    velocity error bound), passes :data:`NOISE_TORQUE_SHARE` of its limit. Filtering only
    those joints was tried on Panda under ``lab``: its unfiltered wrist then tracked worse
    (RMS 1.1e-2 rad against 3.6e-3). A design whose verification fails with the filter is
    tried again without it (:func:`~fixedtime_robot.design.target.design`).

    Args:
        realism: the profile, or None.
        dt: control period [s].
        inertia: the nominal :math:`\hat M_{ii}` per joint [kg m^2] ``(n,)`` (at the start).
        tau_max: torque limits [N m] ``(n,)`` (inf: none).
    """
    if realism is None or realism.velocity != "difference":
        return None
    fc = realism.velocity_cutoff
    if fc is not None and fc <= VELOCITY_FILTER:
        return None
    n = len(inertia)
    noise = 0.8 * hold_factor(realism) / dt * np.asarray(inertia, float) \
        * velocity_noise_bound(realism, dt, n)
    if not np.any(noise > NOISE_TORQUE_SHARE * np.asarray(tau_max, float)):
        return None
    return VELOCITY_FILTER


#: the disturbance observer's largest gain K_O [1/s] (its lag, 5 ms, stays above the
#: period's and the profile's delay)
OBSERVER_GAIN_MAX = 200.0
#: the low-pass on the observer's estimate [Hz]
OBSERVER_LOWPASS = 40.0
#: the share of a joint's torque limit the observer's noise torque may take on a light link
OBSERVER_NOISE_SHARE = 0.1
#: ... and on the arm's heavy links, which share one gain (the worst of them at this share)
OBSERVER_ARM_SHARE = 0.25
#: joints coupled at least this much in the nominal inertia share one observer gain
OBSERVER_COUPLED = 0.7
#: a link is heavy (the arm's, not the wrist's) when its M̂_ii is at least this share of the
#: largest
HEAVY_LINK = 0.1


def observer_for(realism: Realism | None, dt: float, inertia: np.ndarray,
                 tau_max: np.ndarray) -> dict[str, Any] | None:
    r"""The disturbance observer a design for ``realism`` adds
    (:mod:`~fixedtime_robot.controllers.disturbance_observer`), or None without a profile.

    The observer's estimate carries the velocity noise as the torque
    :math:`K_{O,i}\hat M_{ii}\varepsilon_{v,i}` (:math:`\varepsilon_v` the bench's velocity
    error bound), so the noise keeps joint :math:`i` within a share :math:`s` of its limit at
    :math:`g_i(s) = s\,\tau_{\max,i}/(\hat M_{ii}\varepsilon_{v,i})`. With the inertia
    error the estimate's loop is :math:`\dot r = -K_O\hat M M^{-1} r + \dots`: stable for
    any inertia error when :math:`K_O` is one number, not when strongly coupled joints have
    different gains (a Panda's joints 1 and 3 are coupled at 0.98 in
    :math:`c_{ij} = \hat M_{ij}/\sqrt{\hat M_{ii}\hat M_{jj}}`; per-joint gains 22, 11, 34 and
    36 put its corners past the velocity limit with a 1.5 kg payload). So:

    - the arm's heavy links (:math:`\hat M_{ii} \ge` :data:`HEAVY_LINK` of the largest) share
      one gain, :math:`\min_i g_i(s_a)` with :math:`s_a` = :data:`OBSERVER_ARM_SHARE` (a gain
      of 11 1/s instead of 28 left 6 of 16 corners of a 3 kg Panda past its velocity limit);
    - the light links each get :math:`\min(g_i(s), K_{\max})`, :math:`s` =
      :data:`OBSERVER_NOISE_SHARE`, :math:`K_{\max}` = :data:`OBSERVER_GAIN_MAX` (200 instead
      of 95 on a Panda's joint 6 left 1.3e-2 rad RMS with 3 kg, against 5.4e-3);
    - joints coupled at :math:`|c_{ij}| \ge` :data:`OBSERVER_COUPLED` (with ``inertia`` the
      whole :math:`\hat M`) share the least gain of their group, the heavy links' group
      included (a Kinova's joint 5, :math:`\hat M_{55}` = 0.025 kg m^2, is coupled at 0.84 to
      joint 3: at 200 1/s beside the arm's 57, 4 of 29 of its design's verification draws in
      the exact loop, its velocity filter kept, passed the velocity limit within 35 ms; 1 with
      the group's 57);

    with a low-pass of :data:`OBSERVER_LOWPASS` on the estimate. On the bundled Panda under
    ``lab``: 28 1/s on joints 1-4, then 189, 95 and 200 (``docs/design.md``).

    Args:
        realism: the profile, or None.
        dt: control period [s].
        inertia: the nominal :math:`\hat M(q_0)` [kg m^2] ``(n, n)``, or its diagonal
            :math:`\hat M_{ii}` ``(n,)`` (no coupling groups then).
        tau_max: torque limits [N m] ``(n,)`` (inf: the gain's cap).
    """
    if realism is None:
        return None
    Mq = np.asarray(inertia, float)
    M = np.diagonal(Mq).copy() if Mq.ndim == 2 else Mq
    n = len(M)
    noise = M * velocity_noise_bound(realism, dt, n)
    lim = np.asarray(tau_max, float)

    def g(share: float) -> np.ndarray:
        return np.minimum(np.divide(share * lim, noise, out=np.full(n, OBSERVER_GAIN_MAX),
                                    where=(noise > 0) & np.isfinite(lim)), OBSERVER_GAIN_MAX)

    heavy = heavy_links(M)
    gain = np.where(heavy, g(OBSERVER_ARM_SHARE), g(OBSERVER_NOISE_SHARE))
    group = np.where(heavy, int(np.argmax(heavy)), np.arange(n))  # the heavy links: one group
    if Mq.ndim == 2:
        group = coupling_groups(Mq, group)
    gain = np.array([gain[group == group[i]].min() for i in range(n)])
    return {"gain": [float(round(x, 3)) for x in gain], "lowpass": OBSERVER_LOWPASS}


def heavy_links(inertia: np.ndarray) -> np.ndarray:
    r"""The arm's heavy links: :math:`\hat M_{ii} \ge` :data:`HEAVY_LINK` of the largest, a
    mask ``(n,)`` from the diagonal ``(n,)`` [kg m^2]."""
    M = np.asarray(inertia, float)
    return M >= HEAVY_LINK * M.max()


def coupling_groups(inertia: np.ndarray, group: np.ndarray | None = None) -> np.ndarray:
    r"""The joints' groups under coupling: ``group`` (default each joint its own) with every two
    joints coupled at :math:`|\hat M_{ij}|/\sqrt{\hat M_{ii}\hat M_{jj}} \ge`
    :data:`OBSERVER_COUPLED` merged, transitively.

    Args:
        inertia: the nominal :math:`\hat M(q_0)` [kg m^2] ``(n, n)``.
        group: a label per joint ``(n,)`` to start from (joints with one label are one group).

    Returns:
        A label per joint ``(n,)``: joints with one label are one group.
    """
    Mq = np.asarray(inertia, float)
    n = Mq.shape[0]
    out = np.arange(n) if group is None else np.array(group, dtype=int)
    d = np.sqrt(np.maximum(np.diagonal(Mq), np.finfo(float).tiny))
    coupled = np.abs(Mq) / np.outer(d, d) >= OBSERVER_COUPLED
    for i, j in zip(*np.nonzero(np.triu(coupled, 1))):  # merge the two groups
        out[out == out[j]] = out[i]
    return out


#: the observer's lag at its cap [s], :math:`1/K_{\max} + 1/(2\pi f_r)`: a joint whose
#: nominal viscous time constant :math:`\hat M_{ii}/\hat B_i` is shorter is
#: friction-dominated (:func:`friction_dominated`)
OBSERVER_LAG = 1.0 / OBSERVER_GAIN_MAX + 1.0 / (2.0 * np.pi * OBSERVER_LOWPASS)


def friction_dominated(realism: Realism | None, inertia: np.ndarray) -> np.ndarray:
    r"""The joints whose friction outweighs their inertia within the observer's lag:
    :math:`\hat M_{ii} < \hat B_i\,` :data:`OBSERVER_LAG` (:math:`\hat B` the profile's
    ``nominal_viscous``; none without one).

    On such a joint the law's :math:`\hat M`-scaled torque is far under the Coulomb level,
    and an observer that takes the friction for a disturbance compensates the damping a lag
    late: a positive feedback on a joint that settles within :math:`\hat M_{ii}/\hat B_i`.
    An xArm7's joint 7 (:math:`\hat M_{77}` = 1e-4 kg m^2, 0.25 ms under ``lab``) then sticks
    and slips through 0.5 rad; with the nominal friction at the law's :math:`\dot q_r`,
    adapted, instead of the observer, its error after 1 s was 7e-4 rad (``docs/design.md``).
    With the model in the observer's (:func:`bench_additions`) the observer sees only the
    model's error, and such a joint keeps one at the arm's gain.

    Args:
        realism: the profile, or None.
        inertia: the nominal :math:`\hat M_{ii}` [kg m^2] ``(n,)``.

    Returns:
        A mask ``(n,)``.
    """
    M = np.asarray(inertia, float)
    if realism is None:
        return np.zeros(M.shape, bool)
    B = np.broadcast_to(np.asarray(realism.nominal_viscous, float), M.shape)
    return (B > 0) & (M < B * OBSERVER_LAG)


def observer_of_run(realism: Realism | None, run: Any) -> dict[str, Any] | None:
    r""":func:`observer_for` of a :class:`~fixedtime_robot.sim.build.Run` (its period, its
    nominal :math:`\hat M` at its start, its torque limits)."""
    return observer_for(realism, run.dt, start_inertia(run), run.tau_max)


@dataclass(frozen=True)
class BenchAdditions:
    """What a design for a profile puts around the law (:func:`bench_additions`).

    Attributes:
        compensation: the nominal friction model in the feedforward
            (:func:`compensation_of`), or None.
        velocity_filter: the law's own velocity filter [Hz] (:func:`velocity_filter_for`), or
            None.
        observer: the disturbance observer (:func:`observer_for`), or None.
    """

    compensation: dict[str, Any] | None
    velocity_filter: float | None
    observer: dict[str, Any] | None


def bench_additions(realism: Realism | None, run: Any, *, velocity_filter: bool = True,
                    observer: bool = False) -> BenchAdditions:
    r"""The additions around the law of a design for ``realism`` on a
    :class:`~fixedtime_robot.sim.build.Run`: its velocity filter (``velocity_filter``), its
    disturbance observer (``observer``), and the profile's nominal friction in the
    feedforward, adapted.

    Beside an observer the friction model is taken at the law's :math:`\dot q_r`
    (``at="surface"``) on every joint, and the observer estimates only what the model leaves
    (:mod:`~fixedtime_robot.controllers.disturbance_observer`): the model takes each Coulomb
    reversal at once, the observer the residual and the payload's weight a lag later. Issue
    30's bench (``scripts/bench_acceptance.py``, 6 runs of 10 s per arm, ``docs/design.md``),
    RMS of ||e|| after T: a Kinova (0-1 kg) 1.3e-3 to 3.4e-3 rad; with the model on its
    friction-dominated joints and joint 5 alone, 1.1e-2 to 1.4e-2 from the scenario's start
    and 3.2e-2 to 3.3e-2 from ``--relative`` (joint 1, light and slowed by its coupling to the
    arm's 57 1/s, outrun by its reversals of 0.8 N m on 0.015 kg m^2), with joint 1 too
    6.3e-3 to 1.1e-2 (joints 3 and 5); a Panda (0-3 kg) 3.0e-3 to 6.2e-3 against
    5.1e-3 to 8.4e-3 with the observer alone; an xArm7 (0-1 kg) 1.5e-3 to 2.8e-3 against
    6.4e-3 to 7.9e-3 with the model on its friction-dominated joints alone.

    A friction-dominated joint (:func:`friction_dominated`) and every joint coupled to one
    (:func:`coupling_groups`) keep their observer at no more than the arm's gain (the heavy
    links'). On the friction-dominated joint an observer at the cap compensates the model's
    damping error a lag late; its neighbour's estimate carries the stick-slip through the
    coupling, and at the cap's 9 ms lag fed it back as the neighbour's own observer would (a
    Kinova's joint 1, coupled at 0.73 to its joint 4, on the 86 corners and draws of its
    design's verification set at 0 and 1 kg, before the model was in the observer's: past
    its velocity limit on 16 and 26 at 200 1/s, on 7 and 10 at the arm's 57 1/s). At the
    arm's gain the observer carries the payload's weight on those joints too: an xArm7's
    joint 5 left its band at 1 kg from ``--relative`` without it (gain 0). Without a nominal
    friction model the observer takes the whole friction."""
    M = start_inertia(run)
    comp = compensation_of(realism, reference_speeds(run.reference, run.duration))
    dob = observer_for(realism, run.dt, M, run.tau_max) if observer else None
    if dob is not None and comp is not None:
        d = np.diagonal(M)
        weak = friction_dominated(realism, d)
        group = coupling_groups(M)
        near = np.isin(group, group[weak])  # friction-dominated, or coupled to one
        arm = float(np.min(np.asarray(dob["gain"])[heavy_links(d)]))  # the arm's gain
        dob = {**dob, "gain": [min(g, arm) if c else g for g, c in zip(dob["gain"], near)]}
        comp = {**comp, "at": "surface"}
    vfilter = velocity_filter_for(realism, run.dt, np.diagonal(M), run.tau_max) \
        if velocity_filter else None
    return BenchAdditions(comp, vfilter, dob)


def profile_record(realism: Realism | None, compensation: dict[str, Any] | None,
                   band: float, velocity_filter: Any = None,
                   observer: dict[str, Any] | None = None) -> dict[str, Any]:
    """What a controller file's ``design`` records of the profile it was designed for: the
    profile's parameters, the band, the friction compensation, the velocity filter and the
    disturbance observer (empty without a profile)."""
    if realism is None:
        return {}
    return {"realism": realism.to_dict(), "band": float(band),
            **({"friction_compensation": compensation} if compensation else {}),
            **({"velocity_filter": velocity_filter} if velocity_filter else {}),
            **({"disturbance_observer": observer} if observer else {})}
