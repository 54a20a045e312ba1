r"""A design verified on the bench's terms: the held loop at the file's control period, with the
URDF's torque limits on, from initial errors over the covered range.

The verification set is the reference's start plus

- each joint alone at :math:`\pm E` (the largest :math:`|s_i|` from rest), and
- ``samples`` independent draws :math:`e(0) = \rho u`, :math:`u` uniform on the unit sphere and
  :math:`\log_{10}\rho` uniform on :math:`[\log_{10}(E/100), \log_{10}E]`,

at rest relative to the reference. Every trajectory must settle to the law's :math:`\delta`
before the target T. Its worst settling time is :math:`T_{verified}`. By the scenario approach
(Campi and Garatti), 0 failures in N independent draws bound the probability that a draw from
the same distribution fails by :math:`\varepsilon = \ln(1/\beta)/N` at confidence
:math:`1 - \beta` (:func:`scenario_epsilon`; :math:`\beta = 10^{-3}` gives
:math:`\varepsilon = 6.9/N`).

Theorem 1 assumes no torque at a limit. The verification records, per trajectory, the last
sample at a limit (clipped by the simulator, or put there by the law's own allocation): where
there is none on every trajectory, the premise of :math:`T_{cert}` held.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model.dynamics import Dynamics
from ..sim.batch import simulate_batch

__all__ = ["verify_gains", "verification_set", "scenario_epsilon", "reaching_amplification",
           "BETA"]

#: the confidence parameter of the scenario statement: confidence 1 - BETA
BETA = 1e-3
#: under a realism profile the verification runs this long past T [s], to its end
PROFILE_TAIL = 1.0


def scenario_epsilon(N: int, beta: float = BETA) -> float:
    r"""The failure probability that 0 failures in ``N`` independent draws bound at confidence
    :math:`1 - \beta`: :math:`\varepsilon = \ln(1/\beta)/N` (from :math:`(1-\varepsilon)^N
    \le e^{-\varepsilon N} = \beta`)."""
    return math.log(1.0 / beta) / N


def verification_set(q_d0: np.ndarray, E: float, samples: int, seed: int) -> np.ndarray:
    """The initial positions of :func:`verify_gains`: ``2n`` corners, then ``samples`` draws
    (module docstring), ``(2n + samples, n)``."""
    n = q_d0.size
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(samples, n))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    rho = E * 10.0 ** rng.uniform(-2.0, 0.0, size=(samples, 1))
    return np.vstack([q_d0 + E * np.vstack([np.eye(n), -np.eye(n)]), q_d0 + rho * u])


def verify_gains(run: Any, controller: Any, T: float, E: float, *, samples: int = 200,
                 seed: int = 0, torque_limits: bool = True, realism: Any = None,
                 band: float | None = None) -> dict[str, Any]:
    """Simulate the held loop from the verification set (module docstring).

    Args:
        run: the :class:`~fixedtime_robot.sim.build.Run` (plant, reference, period).
        controller: the law with the gains to check.
        T: the target [s]: every trajectory must settle to the law's delta before it.
        E: the largest initial error [rad].
        samples: independent draws (besides the 2n corners).
        seed: their seed.
        torque_limits: with the run's torque limits (the bench), else none (Theorem 1's
            setting).
        realism: the profile the loop runs under (sensing, delay, actuators, friction), or
            None for the exact loop. Under a profile the batch runs to T + PROFILE_TAIL with
            no early end: a trajectory must settle before T and stay in the band to the end.
        band: the band [rad] every trajectory must settle into (default the law's delta).

    Returns:
        ``passed``, ``initial_conditions`` (all), ``draws`` (N), ``epsilon`` and ``beta`` (the
        scenario statement), ``diverged``, ``unsettled``, ``max_settling`` (T_verified [s], nan
        when none settled), ``at_limit`` (trajectories with a sample at a torque limit),
        ``premise_held`` (none), ``last_at_limit`` [s] (nan when none), ``peak_torque_ratio``
        (the largest requested torque over its limit, 0 without limits), ``torque_limits``,
        ``band`` [rad] and ``realism`` (the profile's name, None for the exact loop).
    """
    ref0 = run.reference(0.0)
    q = verification_set(ref0.q, E, samples, seed)
    lim = np.asarray(run.tau_max, float) if torque_limits else np.full(run.robot.n, np.inf)
    eps = float(controller.delta if band is None else band)
    # under a profile, friction and sensing can push a settled error out again (a stuck joint
    # at the reference's reversal): the whole horizon and a second beyond, no early end
    res = simulate_batch(run.robot, controller, run.reference,
                         duration=T if realism is None else T + PROFILE_TAIL, q0=q,
                         v0=np.broadcast_to(ref0.v, q.shape), dt=run.dt, tau_max=lim,
                         error_bound=10.0 * (E + 1.0), eps=(eps,),
                         hold=min(0.25, T / 4) if realism is None else None, realism=realism)
    st = res.settling[:, 0]
    unsettled = int((np.isnan(st) & ~res.diverged).sum())
    worst = float(np.nanmax(st)) if np.isfinite(st).any() else float("nan")
    finite = np.isfinite(lim)
    ratio = float(np.max(res.peak_torque[:, finite] / lim[finite])) if finite.any() else 0.0
    at_limit = int((res.saturated > 0).sum())
    last = res.last_saturated
    return {"passed": bool(not res.diverged.any() and not unsettled and worst < T),
            "initial_conditions": int(q.shape[0]), "draws": samples,
            "epsilon": scenario_epsilon(samples), "beta": BETA,
            "diverged": int(res.diverged.sum()), "unsettled": unsettled,
            "max_settling": worst, "at_limit": at_limit, "premise_held": at_limit == 0,
            "last_at_limit": float(np.nanmax(last)) if np.isfinite(last).any() else float("nan"),
            "peak_torque_ratio": ratio, "torque_limits": bool(torque_limits), "band": eps,
            "realism": None if realism is None else realism.name}


def reaching_amplification(run: Any, E: float, *, samples: int = 256, seed: int = 0,
                           margin: float = 1.1) -> float:
    r"""How much the passivity form's reaching term accelerates s: a sampled bound of
    :math:`\lambda_{\max}(M^{-1}(q)\operatorname{diag}\hat M(q))` near the reference.

    The reaching torque :math:`-\kappa_0\operatorname{diag}\hat M\,\operatorname{Sig}^r(s)`
    gives :math:`\dot s = -\kappa_0 M^{-1}\operatorname{diag}\hat M\,\operatorname{Sig}^r(s)
    + \dots`; the eigenvalues of :math:`M^{-1}\operatorname{diag}\hat M` are real, positive,
    and those of :math:`\mu_2` (:math:`M^{-1}\hat M`) only when :math:`\hat M` is diagonal. On
    arms with two joints whose axes align (Panda at :math:`q_2 \approx 0`: joints 1 and 3 in
    antiphase) it is 60-70 where :math:`\mu_2 = 0.84`. (The metric form's feedback acts through
    :math:`M^{-1}\hat M` instead, :math:`\mu_2`.)

    Args:
        run: the :class:`~fixedtime_robot.sim.build.Run` (true plant, nominal model, reference).
        E: the largest initial error [rad]: q = reference + E u (u on the unit sphere),
            clipped to the joint limits, and the reference itself.
        samples: configurations.
        seed: seed of the draw.
        margin: factor on the largest sampled value.

    Returns:
        The bound (>= 0).
    """
    plant, nom = Dynamics(run.robot.model), Dynamics(run.nominal)
    rng = np.random.default_rng(seed)
    t = rng.uniform(0.0, run.duration, samples)
    q_ref = run.reference(t).q
    u = rng.normal(size=q_ref.shape)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    lo, hi = run.robot.position_limits
    q = np.vstack([q_ref, np.clip(q_ref + E * rng.uniform(0, 1, (samples, 1)) * u, lo, hi)])
    M, Mh = plant.mass_matrix(q), nom.mass_matrix(q)
    d = np.sqrt(np.einsum("bii->bi", Mh))  # D^(1/2): D^(1/2) M^-1 D^(1/2) is symmetric
    S = d[:, :, None] * np.linalg.inv(M) * d[:, None, :]
    return margin * float(np.linalg.eigvalsh(S)[:, -1].max())
