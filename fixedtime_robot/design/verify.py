r"""A design verified on the bench's terms: the held loop at the file's control period, inside
the robot's envelope, on the reference the user will run, over a stated set of initial errors
(and payloads).

**The set.** The initial errors cover the per-joint box :math:`|e_i(0)| \le E` (at rest
relative to the reference; each :math:`q_i(0)` clipped to the joint limits less the
envelope's margin, so no draw starts where the watchdog would stop it):

- its corners :math:`E\sigma`, :math:`\sigma \in \{-1, 1\}^n` (all :math:`2^n` up to
  :data:`MAX_CORNERS`, else that many drawn), and each joint alone at :math:`\pm E`;
- ``samples`` independent draws uniform on the box (:func:`verification_set`).

With a payload range, draw :math:`j` carries the payload level :math:`j \bmod L` of
:math:`L` levels evenly spaced over the range, ends included (a batch has one plant), and
every corner runs at both ends of the range.

**The envelope.** Every sample goes through the run loop's watchdog and limiter
(:mod:`~fixedtime_robot.sim.envelope`): torque limits, the torque-rate limit, the joint
position and velocity limits with the watchdog's margins, the error bound. A trajectory the
watchdog stops has failed.

**The horizon** is :math:`T` plus one period of the reference (its longest joint period), or
the reference's end plus :data:`PROFILE_TAIL` when it comes to rest (T plus
:data:`PROFILE_TAIL` for one that does neither, as the paper's (65), which converges to rest),
with no early end for a candidate that passes: a trajectory passes when it settles into the
band before :math:`T` and stays in it to the horizon's end, and, with a chattering budget, when
its sent torque's total variation per second after :math:`T` is within it. Its worst settling
time is :math:`T_{verified}`. Every trajectory must pass, so a verification ends at its first
proven failure (a trajectory diverged, stopped, or outside the band at a sample at or after
:math:`T`), after a probe of :data:`PROBE` corners over the whole horizon, which also ends it
when a corner is past the chattering budget: a failing candidate costs a fraction of a passing
one (``design`` under a profile screens up to a dozen).

**The statement.** By the scenario approach (Campi and Garatti), 0 failures in N independent
draws bound the probability that a draw from the same distribution fails by
:math:`\varepsilon = \ln(1/\beta)/N` at confidence :math:`1 - \beta`; when K candidates
were verified on the same draws and one kept, the union bound gives
:math:`\varepsilon = \ln(K/\beta)/N` (:func:`scenario_epsilon`; :math:`\beta = 10^{-3}`).

**A measured band.** A law with a disturbance observer has no formula for the band its noise
leaves it in (:mod:`~fixedtime_robot.controllers.disturbance_observer`). Its band is then
measured first, on the probe's corners alone (deterministic points, none of the N draws): the
smallest step of the ladder :math:`\varepsilon_0 \cdot` :data:`BAND_STEP` :math:`^k` (from
the sensing band :math:`\varepsilon_0` up to :data:`BAND_MAX`) that every corner settles
into by :data:`BAND_SHARE` :math:`T` and keeps to the horizon's end, one step up for margin;
where no step is held that early, the smallest held from :math:`T` on (a surface the velocity
limits keep slow: a Kinova's, whose 0.157 rad/s of room from 0.2 rad leave it a nominal
1.5 s to its sensing band alone; ``docs/design.md``).
The whole set is then verified into that band as above, so the statement over the draws
keeps its :math:`\varepsilon`.

Theorem 1 assumes no torque at a limit. The verification records, per trajectory, the last
sample at a limit (clipped by the simulator, or put at a bound of its torque or rate box by
the law's own allocation): where there is none on every trajectory, the premise of
:math:`T_{cert}` held.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any

import numpy as np

from ..model.dynamics import Dynamics
from ..model.payload import with_payload
from ..sim.batch import simulate_batch
from ..sim.batch_result import BatchResult
from ..sim.envelope import Envelope, bounded_limits
from ..sim.simulator import MAX_BATCH_STEPS, check_work

__all__ = ["verify_gains", "verification_set", "verification_horizon", "scenario_epsilon",
           "reaching_amplification", "stated_set", "BETA", "MAX_CORNERS", "PAYLOAD_LEVELS",
           "BAND_MAX", "BAND_STEP", "BAND_SHARE"]

#: the confidence parameter of the scenario statement: confidence 1 - BETA
BETA = 1e-3
#: past the reference's end (a reference that comes to rest) the horizon runs this long [s]
PROFILE_TAIL = 1.0
#: the most corners of the box verified (all 2^n up to this, n <= 7; else this many drawn)
MAX_CORNERS = 128
#: payload levels over a payload range (the draws cycle through them)
PAYLOAD_LEVELS = 4
#: corners the probe of a verification that ends at its first failure runs first (at the
#: payload range's ends), over the whole horizon: a failing candidate fails there for less
PROBE = 16
#: the widest band a measured band may be [rad]
BAND_MAX = 0.05
#: the ratio of the measured band's ladder
BAND_STEP = 1.25
#: the share of T by which every probe corner must be in a measured band's step
BAND_SHARE = 0.5
#: threads of the verification's batched Pinocchio calls (two cores: 1.9x on Panda)
THREADS = max(1, min(2, os.cpu_count() or 1))


def scenario_epsilon(N: int, beta: float = BETA, candidates: int = 1) -> float:
    r"""The failure probability that 0 failures in ``N`` independent draws bound at confidence
    :math:`1 - \beta`, for the one kept of ``candidates`` verified on the same draws:
    :math:`\varepsilon = \ln(K/\beta)/N` (from :math:`(1-\varepsilon)^N \le
    e^{-\varepsilon N} = \beta/K` and the union bound over the K candidates), at most 1: fewer
    than :math:`\ln(K/\beta)` draws bound nothing (a probability of 1)."""
    return min(1.0, math.log(max(int(candidates), 1) / beta) / N)


def _corners(n: int, rng: np.random.Generator) -> np.ndarray:
    """The sign vectors of the box's corners ``(C, n)`` (all, or MAX_CORNERS drawn)."""
    if 2 ** n <= MAX_CORNERS:
        return np.array([[1.0 if (c >> i) & 1 else -1.0 for i in range(n)]
                         for c in range(2 ** n)])
    return rng.choice([-1.0, 1.0], size=(MAX_CORNERS, n))


def verification_set(q_d0: np.ndarray, E: float, samples: int, seed: int,
                     lo: np.ndarray | None = None,
                     hi: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """The initial positions of :func:`verify_gains` (module docstring): the corners and each
    joint alone at +-E, then ``samples`` uniform draws on the box, clipped to ``[lo, hi]``
    [rad] ``(n,)`` when given; ``((C + 2n + samples, n), C + 2n)``."""
    n = q_d0.size
    rng = np.random.default_rng(seed)
    fixed = np.vstack([_corners(n, rng), np.eye(n), -np.eye(n)])
    draws = rng.uniform(-1.0, 1.0, size=(samples, n))
    q = q_d0 + E * np.vstack([fixed, draws])
    if lo is not None and hi is not None:
        q = np.clip(q, lo, hi)
    return q, fixed.shape[0]


def stated_set(E: float, samples: int, fixed: int, payload: Any = None,
               levels: int = 0) -> dict[str, Any]:
    """What a verification covers, JSON-ready: the box, its radius, the draws and the payloads."""
    out: dict[str, Any] = {
        "shape": "box", "radius": float(E), "norm": "per joint |e_i(0)| <= radius [rad]",
        "velocity": "at rest relative to the reference (e_dot(0) = 0)",
        "clipped": "to the joint limits less the envelope's joint margin",
        "draws": int(samples), "distribution": "uniform on the box", "fixed_points": int(fixed),
        "fixed": "the box's corners and each joint alone at +-radius"}
    if payload is not None:
        out["payload"] = {"low": float(payload[0]), "high": float(payload[1]),
                          "levels": int(levels), "frame": payload[2],
                          "distribution": f"the draws cycle through {levels} levels evenly "
                          "spaced over the range; the fixed points run at both ends"}
    return out


def verification_horizon(reference: Any, T: float, duration: float) -> float:
    """The verification's horizon [s] (module docstring): T plus one period of the reference,
    else its end (at least T) plus PROFILE_TAIL, else T plus PROFILE_TAIL (``duration``, the
    run's, is not used: a reference that neither repeats nor ends, as the paper's (65),
    converges to rest)."""
    period = getattr(reference, "period", None)
    if period is not None:
        return float(T + max(period, PROFILE_TAIL))
    end = getattr(reference, "end", None)
    if end is not None:
        return float(max(T, end) + PROFILE_TAIL)
    return float(T + PROFILE_TAIL)


def verify_gains(run: Any, controller: Any, T: float, E: float, *, samples: int = 200,
                 seed: int = 0, torque_limits: bool = True, realism: Any = None,
                 band: float | None = None, envelope: Envelope | None = None,
                 chattering: float | None = None, payload: Any = None,
                 candidates: int = 1, fail_fast: bool = True,
                 measure_band: bool = False) -> dict[str, Any]:
    """Simulate the held loop from the verification set (module docstring).

    Args:
        run: the :class:`~fixedtime_robot.sim.build.Run` (plant, reference, period).
        controller: the law with the gains to check.
        T: the target [s]: every trajectory must settle to the band before it.
        E: the half-width of the box of initial errors [rad].
        samples: independent draws (besides the fixed points).
        seed: their seed.
        torque_limits: with the run's torque limits (the bench), else none (Theorem 1's
            setting; the envelope is then left out too).
        realism: the profile the loop runs under (sensing, delay, actuators, friction), or
            None for the exact loop.
        band: the band [rad] every trajectory must settle into (default the law's delta).
        envelope: the robot's envelope (None: the URDF's torque limits only).
        chattering: the budget [N m/s] on the sent torque's total variation per second after
            T (None: not a condition; it is reported either way).
        payload: ``(low, high, frame)`` [kg]: the payload range the draws cover, or None.
        candidates: the candidates verified on the same draws so far, this one included (the
            union bound of epsilon).
        fail_fast: first run a probe of :data:`PROBE` corners (at the payload range's ends),
            and end each batch at its first proven failure (a trajectory diverged, stopped,
            or outside the band at or after T): the verdict is then known to be a failure and
            the counts are those of the rows run up to ``ended_at``. False runs every batch
            of the whole set out.
        measure_band: measure the band on the probe's corners first (module docstring),
            from ``band`` up; the whole set is then verified into it.

    Returns:
        ``passed``, ``initial_conditions`` (all), ``draws`` (N), ``epsilon`` and ``beta`` (the
        scenario statement), ``diverged``, ``stopped`` (by the watchdog) and ``stop_reasons``,
        ``unsettled``, ``over_budget`` (past the chattering budget), ``max_settling``
        (T_verified [s], nan when none settled), ``at_limit`` (trajectories with a sample at a
        torque limit or a bound of the law's box), ``premise_held`` (none), ``last_at_limit``
        [s] (nan when none), ``peak_torque_ratio`` (the largest requested torque over its
        limit, 0 without limits), ``peak_rate`` [N m/s] and ``chattering`` [N m/s] (the
        largest over the trajectories), ``chattering_budget``, ``horizon`` [s],
        ``torque_limits``, ``band`` [rad], ``realism`` (the profile's name, None for the
        exact loop), ``envelope``, ``set`` (the stated set, :func:`stated_set`),
        ``ended_at`` [s] (the first proven failure that ended the verification, nan when it
        ran out), with ``measure_band``, ``band_measured`` (the ladder, the probe's
        corners and their worst settling per step), and ``band_past_error`` (E [rad], failed)
        where the band is wider than the covered error.
    """
    ref0 = run.reference(0.0)
    lo, hi = bounded_limits(run.robot.model)
    margin = 0.0 if envelope is None else envelope.joint_margin
    q, fixed = verification_set(ref0.q, E, samples, seed, lo + margin, hi - margin)
    lim = np.asarray(run.tau_max, float) if torque_limits else np.full(run.robot.n, np.inf)
    env = envelope if torque_limits else None
    eps = float(controller.delta if band is None else band)
    horizon = verification_horizon(run.reference, T, run.duration)
    levels = [0.0] if payload is None else list(np.linspace(payload[0], payload[1],
                                                            PAYLOAD_LEVELS))
    check_work(horizon, run.dt, rows=q.shape[0] * max(1, candidates), cap=MAX_BATCH_STEPS,
               what="the verification")  # before any run: samples x horizon / dt, bounded

    def batch(rows: np.ndarray, m: float, eps_: tuple[float, ...] | None = None,
              fail: bool = fail_fast) -> BatchResult:
        """The rows ``rows`` of the set, with the payload ``m`` [kg], into ``eps_``."""
        plant, prof = run.robot, realism
        if m > 0 and realism is not None:
            prof = dataclasses.replace(realism, payload=float(m), payload_frame=payload[2])
        elif m > 0:
            plant = Dynamics(with_payload(run.robot.model, m, payload[2]))
        v0 = np.broadcast_to(ref0.v, (rows.size, ref0.v.size))
        return simulate_batch(plant, controller, run.reference, duration=horizon, q0=q[rows],
                              v0=v0, dt=run.dt, tau_max=lim, error_bound=10.0 * (E + 1.0),
                              eps=eps_ or (eps,), realism=prof, envelope=env, transient=T,
                              threads=THREADS, fail_after=T if fail else None)

    parts: list[BatchResult] = []
    C = fixed - 2 * q.shape[1]
    probe = np.arange(0, C, max(1, C // PROBE))
    ends = list(dict.fromkeys((levels[0], levels[-1])))
    measured: dict[str, Any] = {}
    if measure_band:  # the band from the probe's corners (module docstring)
        steps = max(1, int(np.floor(np.log(BAND_MAX / eps) / np.log(BAND_STEP) + 1e-9)))
        ladder = tuple(float(x) for x in eps * BAND_STEP ** np.arange(steps + 1))
        parts = [batch(probe, m, ladder, fail=False) for m in ends]
        res = _merge(parts)
        failed = res.diverged | res.stopped
        worst = [float(np.max(res.settling[:, k])) if not failed.any() else float("nan")
                 for k in range(len(ladder))]
        for share in (BAND_SHARE, 1.0):  # a step with one above it, by the share, else by T
            held = [k for k, w in enumerate(worst[:-1]) if w <= share * T]  # nan: False
            if held:
                break
        band_ok = bool(held)
        measured = {"ladder": list(ladder), "corners": int(res.size), "worst_settling": worst,
                    "share_of_T": share, "held": band_ok}
        k = held[0] + 1 if band_ok else len(ladder) - 1
        eps = float(ladder[k])
        if band_ok and not _over(res, chattering):
            parts = []  # the whole set decides, into the measured band
        else:  # no step holds, or a corner chatters past the budget: the probe's verdict
            res.eps, res.settling = res.eps[k:k + 1], res.settling[:, k:k + 1]
            parts = [res]
    elif fail_fast:  # the probe: a few corners at the payload's ends, cheap to fail on
        parts = [batch(probe, m) for m in ends]
        if not any(np.isfinite(p.failed_at) or _over(p, chattering) for p in parts):
            parts = []  # passed: the whole set decides
    if eps > E and not parts:  # the band alone fails it: the probe's figures, no more
        parts = [batch(probe, m) for m in ends]
    for j, m in enumerate(levels if not parts else []):
        rows = np.arange(fixed, q.shape[0])[(np.arange(q.shape[0] - fixed) % len(levels)) == j]
        if payload is None or j in (0, len(levels) - 1):  # the fixed points at both ends
            rows = np.concatenate([np.arange(fixed), rows])
        parts.append(batch(rows, m))
        if np.isfinite(parts[-1].failed_at):
            break  # a payload level failed: the verdict is known
    res = _merge(parts)
    out = _verdict(res, T, lim, eps, chattering, samples, candidates, horizon, torque_limits,
                   realism, env, stated_set(E, samples, fixed, payload, len(levels)
                                            if payload is not None else 0))
    if measure_band:
        out["passed"] = out["passed"] and band_ok
        out["band_measured"] = measured
    if eps > E:  # settled into a band wider than the set it starts from: not a convergence
        out["passed"], out["band_past_error"] = False, float(E)
    return out


def _over(res: BatchResult, budget: float | None) -> bool:
    """Some trajectory of ``res`` ran out its horizon past the chattering budget."""
    return budget is not None and bool(np.any(res.chattering > budget))


def _merge(parts: list[BatchResult]) -> BatchResult:
    """One result of the batches of a verification (their rows in order)."""
    if len(parts) == 1:
        return parts[0]
    first = parts[0]
    cat = {k: np.concatenate([getattr(p, k) for p in parts])
           for k, v in first.__dict__.items() if isinstance(v, np.ndarray) and k != "eps"
           and getattr(v, "ndim", 0) >= 1 and k not in ("q", "tau")}
    ended = [p.failed_at for p in parts if np.isfinite(p.failed_at)]
    return BatchResult(eps=first.eps, t_end=first.t_end, dt=first.dt,
                       transient=first.transient, failed_at=min(ended, default=float("nan")),
                       **cat)


def _verdict(res: BatchResult, T: float, lim: np.ndarray, eps: float,
             budget: float | None, samples: int, candidates: int, horizon: float,
             torque_limits: bool, realism: Any, env: Envelope | None,
             stated: dict[str, Any]) -> dict[str, Any]:
    """The record of :func:`verify_gains` from the merged batch."""
    st = res.settling[:, 0]
    failed = res.diverged | res.stopped
    unsettled = int((np.isnan(st) & ~failed).sum())
    worst = float(np.nanmax(st)) if np.isfinite(st).any() else float("nan")
    finite = np.isfinite(lim)
    ratio = float(np.max(res.peak_torque[:, finite] / lim[finite])) if finite.any() else 0.0
    chat = res.chattering[~failed]
    chat_max = float(np.nanmax(chat)) if np.isfinite(chat).any() else float("nan")
    over = int((chat > budget).sum()) if budget is not None else 0
    at_limit = int((res.saturated > 0).sum())
    last = res.last_saturated
    passed = bool(not failed.any() and not unsettled and worst < T and not over
                  and not np.isfinite(res.failed_at))
    return {"passed": passed, "initial_conditions": int(res.size), "draws": samples,
            "candidates": int(candidates), "epsilon": scenario_epsilon(samples, BETA,
                                                                       candidates),
            "beta": BETA, "diverged": int(res.diverged.sum()), "stopped": int(res.stopped.sum()),
            "stop_reasons": res.stop_reasons(), "unsettled": unsettled, "over_budget": over,
            "max_settling": worst, "at_limit": at_limit, "premise_held": at_limit == 0,
            "last_at_limit": float(np.nanmax(last)) if np.isfinite(last).any() else float("nan"),
            "peak_torque_ratio": ratio,
            "peak_rate": float(np.max(res.peak_rate[~failed])) if (~failed).any() else
            float("nan"),
            "chattering": chat_max, "chattering_budget": budget, "horizon": horizon,
            "torque_limits": bool(torque_limits), "band": eps,
            "realism": None if realism is None else realism.name,
            "envelope": None if env is None else env.to_dict(), "set": stated,
            "ended_at": float(res.failed_at)}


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
