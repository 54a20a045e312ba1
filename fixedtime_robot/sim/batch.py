r"""Many trajectories in lockstep: the sample-and-hold loop of :mod:`.simulator`, batched.

B copies of the closed loop step together: the controller is evaluated once on ``(B, n)``
arrays, and the plant's RK4 stages are Pinocchio's batched ABA (``abaInParallel`` on a
``ModelPool``). A trajectory that becomes non-finite, or whose error passes ``error_bound``, is
frozen and marked diverged; the others go on. Instead of full trajectories the batch keeps what
a campaign needs per trajectory: the settling time to each threshold (the first time after
which :math:`\|e\| \le \varepsilon` to the end), the largest and final error, and the number of
saturated samples. ``record=True`` also keeps the full ``q`` and ``tau`` (for tests).

The hot path (the ideal loop on a plant whose configuration is its coordinates): every step is
Pinocchio's parallel calls on preallocated C-contiguous ``(B, n)`` arrays (passed as their
``(n, B)`` column-major transposes, so nothing is copied) and numba kernels for everything else:
the law (:meth:`~fixedtime_robot.controllers.base.Controller.torque_rows`), the saturation and
the per-sample bookkeeping (:func:`sample_rows`), the RK4 stage sums and the finiteness and
error-bound check (:func:`~fixedtime_robot.sim.simulator.rk4_stage_rows`). On two or more threads
(and from 512 rows, as :class:`~fixedtime_robot.model.dynamics.Dynamics`) the law's kernels run in
parallel too (:attr:`~fixedtime_robot.jit.Kernel.parallel`); the bookkeeping and the RK4 sums,
a few ns per row, stay serial: a parallel region costs more than they do. Live rows stay
at the front of the buffers: a trajectory that stops is dropped by compacting them. With
``realism`` (or continuous joints) the loop is the generic one: the same steps in numpy, and
the realism's implicit friction after each period's RK4
(:meth:`~fixedtime_robot.sim.sensing.RealismState.friction_step`, rows-aware).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..controllers.base import Controller
from ..exceptions import InvalidArgumentError
from ..files.progress import Task, task
from ..jit import kernel
from ..model.disturbances import Disturbance
from ..model.dynamics import Dynamics
from ..model.robots import Robot
from ..trajectories import Reference, Trajectory
from .batch_result import BatchResult
from .envelope import Envelope, EnvelopeWatch
from .realism import Realism
from .sensing import start_realism
from .simulator import (
    check_memory,
    check_timing,
    rk4_hold,
    rk4_stage_rows,
    stage_disturbances,
    torque_limits,
)

__all__ = ["simulate_batch"]  # BatchResult: .batch_result (imported here too)

Array = NDArray[np.float64]


def simulate_batch(
    plant: Robot | Dynamics,
    controller: Controller,
    reference: Trajectory,
    *,
    duration: float,
    q0: ArrayLike,
    v0: ArrayLike | None = None,
    dt: float = 1e-3,
    substeps: int = 1,
    tau_max: ArrayLike | None = None,
    disturbance: Disturbance | None = None,
    error_bound: float | ArrayLike = np.inf,
    eps: Sequence[float] = (1e-2,),
    record: bool = False,
    threads: int = 1,
    hold: float | None = None,
    realism: Realism | Sequence[Realism] | str | None = None,
    envelope: Envelope | None = None,
    transient: float | None = None,
    fail_after: float | None = None,
) -> BatchResult:
    r"""Run B closed loops in lockstep.

    Args:
        plant: the true plant (a :class:`Robot` also gives the torque limits).
        controller: the law; it must accept ``(B, n)`` states (every bundled law does).
        reference: the desired trajectory, shared by all.
        duration: final time [s].
        q0: initial positions ``(B, n)``.
        v0: initial velocities ``(B, n)``, default 0.
        dt: control period [s].
        substeps: RK4 steps per period.
        tau_max: torque limits [N m], scalar or ``(n,)``; default the URDF's; ``inf`` for none.
        disturbance: d(t), shared by all.
        error_bound: freeze a trajectory, as diverged, when its ||e|| exceeds this (scalar or
            ``(B,)``).
        eps: settling thresholds.
        record: also keep ``q`` and ``tau`` at every sample (memory ``N B n``).
        threads: threads for the batched Pinocchio calls.
        hold: end the batch early once every live trajectory has stayed within every
            threshold for this long [s]; settling is then measured to that earlier end
            (``t_end``). None runs to ``duration``.
        realism: sensing, timing, actuation and unmodelled plant effects
            (:mod:`~fixedtime_robot.sim.realism`): one :class:`~fixedtime_robot.sim.realism.Realism`
            for all, one per trajectory (the same payload), or a profile name; None or
            ``"ideal"`` is the exact loop. ``tau`` then records the applied torque.
        envelope: the robot's envelope (:mod:`~fixedtime_robot.sim.envelope`): every sample
            goes through the run loop's watchdog and limiter (its torque limits replace
            ``tau_max`` where lower; the error bound is per trajectory the larger of the
            envelope's and 1.5 x its initial error, and ``error_bound`` still freezes a
            trajectory as diverged); a trajectory the watchdog stops is frozen and marked
            ``stopped``. The rate limit starts from the nominal gravity
            :math:`\hat g(q_0)`, as the run loop's. None: the torque limits only.
        transient: the start of the chattering's window [s] (default half the duration).
        fail_after: end the batch at its first proven failure, for a verification that
            needs every trajectory to pass: a trajectory diverged or stopped, or outside the
            threshold at a sample at or after this time [s] (``failed_at`` records
            when). None runs to ``duration`` (or ``hold``).

    Returns:
        The :class:`BatchResult`.

    Raises:
        InvalidArgumentError: bad shapes or timing.
    """
    dyn = Dynamics(plant.model, threads=threads)
    n = dyn.n
    N = check_timing(duration, dt, substeps)
    q = np.array(q0, dtype=float)
    if q.ndim != 2 or q.shape[1] != n:
        raise InvalidArgumentError(f"q0 must have shape (B, {n}), got {q.shape}")
    B = q.shape[0]
    check_memory(N, n, 3 + (2 * B if record else 0), "the batch")
    v = np.zeros_like(q) if v0 is None else np.array(v0, dtype=float).reshape(B, n)
    lim = torque_limits(plant, tau_max, n)
    bound = np.broadcast_to(np.asarray(error_bound, dtype=float), (B,)).copy()
    eps_a = np.asarray(eps, dtype=float)
    t = np.arange(N) * dt
    h = dt / substeps
    ref_all = reference(t)
    initial = np.linalg.norm(q - ref_all.q[0], axis=1)
    k_tr = int(math.ceil((0.5 * duration if transient is None else transient) / dt - 1e-9))
    watch = EnvelopeWatch(envelope, dyn.model, dt, lim, q, initial, controller, k_tr)
    lim = watch.tau_max
    d_all = stage_disturbances(disturbance, N, dt, substeps)
    # the first sample from which a trajectory outside the band is a proven failure (-1: none)
    if fail_after is not None and hold is not None:
        raise InvalidArgumentError("fail_after and hold end a batch early for opposite "
                                   "reasons: give one of them")
    k_fail = -1 if fail_after is None else int(math.ceil(fail_after / dt - 1e-9))

    active = np.ones(B, dtype=bool)
    last_out = np.full((B, eps_a.size), -1, dtype=np.int64)
    diverged_at = np.full(B, np.nan)
    max_err = np.zeros(B)
    final_err = np.full(B, np.nan)
    saturated = np.zeros(B, dtype=np.int64)
    last_sat = np.full(B, -1, dtype=np.int64)
    peak = np.zeros((B, n))
    q_rec = np.full((N, B, n), np.nan) if record else None
    tau_rec = np.full((N, B, n), np.nan) if record else None
    controller.reset()
    controller.set_torque_limits(lim)  # a law that allocates under them (fixed-tsmc-metric)
    fwd = dyn.forward_dynamics
    # ---- realism hook (None: the ideal loop): true plant with payload and friction ----
    rs = start_realism(realism, n, dt, model=dyn.model, tau_max=lim, substeps=substeps, q0=q,
                       v0=v, batch=B)
    if rs is not None:
        dyn, fwd = rs.plant(dyn)
    # ---- end realism hook ----
    if rs is None and dyn._identity:
        with task(f"simulate {B} runs of {controller.name}", total=N, unit="step") as bar:
            N = _fused(dyn, controller, ref_all, t, q, v, lim, bound, eps_a, h, substeps,
                       d_all, hold, threads, last_out, diverged_at, max_err, final_err,
                       saturated, last_sat, peak, active, q_rec, tau_rec, watch, k_fail,
                       bar=bar)
        return _result(N, t, dt, eps_a, last_out, active, diverged_at, initial, final_err,
                       max_err, saturated, last_sat, peak, q_rec, tau_rec, watch, k_fail)
    idx = np.arange(B)
    under = "" if rs is None else f" under {rs.name}"
    with task(f"simulate {B} runs of {controller.name}{under}", total=N, unit="step") as bar:
        N = _generic(N, t, dt, h, substeps, controller, ref_all, d_all, lim, bound, eps_a,
                     hold, record, q, v, idx, rs, fwd, watch, last_out, active, diverged_at,
                     max_err, final_err, saturated, last_sat, peak, q_rec, tau_rec, k_fail,
                     bar)
    return _result(N, t, dt, eps_a, last_out, active, diverged_at, initial, final_err, max_err,
                   saturated, last_sat, peak, q_rec, tau_rec, watch, k_fail)


def _generic(N: int, t: Array, dt: float, h: float, substeps: int, controller: Controller,
             ref_all: Reference, d_all: Array | None, lim: Array, bound: Array, eps_a: Array,
             hold: float | None, record: bool, q: Array, v: Array, idx: NDArray[np.int64],
             rs: Any, fwd: Any, watch: EnvelopeWatch, last_out: NDArray[np.int64],
             active: NDArray[np.bool_], diverged_at: Array, max_err: Array, final_err: Array,
             saturated: NDArray[np.int64], last_sat: NDArray[np.int64], peak: Array,
             q_rec: Array | None, tau_rec: Array | None, k_fail: int,
             bar: Task | None) -> int:
    """The generic loop of :func:`simulate_batch` (realism, continuous joints): fills the
    outputs in place and returns the number of samples run (``k_fail``: the first sample at
    which a trajectory outside a threshold ends the batch, and a stop at any sample
    does; -1: neither)."""
    B = q.shape[0]
    stride = max(1, N // 100)
    for k in range(N):
        if bar is not None and not k % stride:
            bar.update(min(stride, N - k))
        if not idx.size:
            break
        full = idx.size == B  # no trajectory has stopped: whole arrays, no fancy indexing
        qa, va = (q, v) if full else (q[idx], v[idx])
        rq = ref_all.q[k]
        ref = Reference(rq, ref_all.v[k], ref_all.a[k])
        qm, vm = (qa, va) if rs is None else rs.sense(k, qa, va, idx)  # realism: law's view
        tau_cmd = np.ascontiguousarray(controller.compute_torque(t[k], qm, vm, ref), float)
        tau = np.empty_like(tau_cmd)
        halt = watch.rows(k, qa, va, rq, tau_cmd, tau, idx)  # the watchdog, the limiters
        if rs is not None:  # realism: delay, DAC, actuator lag, torque noise
            tau = rs.actuate(k, tau, idx)
        # at a limit: clipped, or put there by the law's allocation (its torque or rate box)
        at_limit = np.any(np.abs(tau_cmd) >= lim, axis=1) | watch.allocated(tau_cmd.shape[0])
        saturated[idx] += at_limit
        last_sat[idx[at_limit]] = k
        peak[idx] = np.maximum(peak[idx], np.abs(tau_cmd))
        err = np.linalg.norm(qa - rq, axis=1)
        final_err[idx] = err
        max_err[idx] = np.maximum(max_err[idx], err)
        outside = err[:, None] > eps_a
        rows, cols = np.nonzero(outside)
        last_out[idx[rows], cols] = k
        if record:
            q_rec[k, idx], tau_rec[k, idx] = qa, tau
        if k == N - 1 or (0 <= k_fail <= k and rows.size):
            return k + 1
        if hold is not None and k * dt >= hold and \
                np.all(last_out[idx] <= k - int(round(hold / dt))):
            N = k + 1  # every live trajectory has been inside for `hold`: stop here
            break
        q_new, v_new = rk4_hold(fwd, qa, va, tau, h, substeps,
                                None if d_all is None else d_all[k])
        if rs is not None and rs.implicit:  # realism: the friction over the period
            q_new, v_new = rs.friction_step(qa, va, q_new, v_new, idx)
        ok = np.all(np.isfinite(q_new), axis=1) & np.all(np.isfinite(v_new), axis=1)
        ok &= np.linalg.norm(q_new - ref_all.q[k + 1], axis=1) <= bound[idx]
        if halt:
            ok &= watch.code[:idx.size] == 0
        if full and ok.all():
            q, v = q_new, v_new  # fresh arrays from rk4_hold
        else:
            q[idx[ok]], v[idx[ok]] = q_new[ok], v_new[ok]
        bad = idx[~ok]
        if bad.size:
            active[bad] = False
            diverged_at[bad] = t[k + 1]
            idx = idx[ok]
            controller.keep_rows(np.flatnonzero(ok))  # the law's per-row state, as the fused
            if k_fail >= 0:  # a failure: the verification's verdict is known
                return k + 1
    return N


def _result(N: int, t: Array, dt: float, eps_a: Array, last_out: NDArray[np.int64],
            active: NDArray[np.bool_], diverged_at: Array, initial: Array, final_err: Array,
            max_err: Array, saturated: NDArray[np.int64], last_sat: NDArray[np.int64],
            peak: Array, q_rec: Array | None, tau_rec: Array | None,
            watch: EnvelopeWatch, k_fail: int) -> BatchResult:
    failed_at = float(t[N - 1]) if k_fail >= 0 and N < t.size else float("nan")
    t = t[:N]
    settled_idx = last_out + 1
    settling = np.where(last_out >= N - 1, np.nan, t[np.minimum(settled_idx, N - 1)])
    diverged = ~active & ~watch.stopped
    settling[~active] = np.nan
    diverged_at = np.where(watch.stopped, np.nan, diverged_at)
    t_tr = min(watch.k_tr, N - 1) * dt
    span = float(t[-1]) - t_tr
    chat = np.where(active, watch.tv / span if span > 0 else np.nan, np.nan)
    return BatchResult(eps=eps_a, settling=settling, diverged=diverged, diverged_at=diverged_at,
                       initial_error=initial, final_error=final_err, max_error=max_err,
                       saturated=saturated,
                       last_saturated=np.where(last_sat >= 0, t[np.maximum(last_sat, 0)], np.nan),
                       peak_torque=peak, t_end=float(t[-1]), dt=dt,
                       q=None if q_rec is None else q_rec[:N],
                       tau=None if tau_rec is None else tau_rec[:N],
                       stopped=watch.stopped, stop_reason=watch.reason, stopped_at=watch.at,
                       peak_rate=watch.rate_peak / dt, chattering=chat, transient=t_tr,
                       failed_at=failed_at)


@kernel
def sample_rows(k: int, q: Array, rq: Array, tau_cmd: Array, lim: Array,
                idx: NDArray[np.int64], eps: Array, saturated: NDArray[np.int64],
                last_sat: NDArray[np.int64], peak: Array, final_err: Array, max_err: Array,
                last_out: NDArray[np.int64], allocated: NDArray[np.bool_]) -> int:
    r"""One sample's bookkeeping of every live row ``b`` (trajectory ``idx[b]``; the torque
    sent is :func:`~.envelope.envelope_rows`'): the count of samples at a limit
    (:math:`|\tau^{cmd}_i| \ge \tau_{max,i}`) and the last one, the peak
    :math:`|\tau^{cmd}|` per joint, :math:`\|e\| = \|q - q_d\|` as the final and the
    largest error, and ``last_out[., j] = k`` while :math:`\|e\| > \varepsilon_j`; a row
    with ``allocated[b]`` counts as at a limit.
    Serial (~30 ns a row, less than a parallel region's start).

    Returns:
        The latest sample at which a live row was outside a threshold (-1: none), for ``hold``.
    """
    n = q.shape[1]
    latest = -1
    for b in range(q.shape[0]):
        r = idx[b]
        over = allocated[b]  # the law's allocation put a joint at its box
        e2 = 0.0
        for i in range(n):
            x = tau_cmd[b, i]
            over |= abs(x) >= lim[i]  # at a limit: clipped, or put there by the law
            if not abs(x) <= peak[r, i]:  # np.maximum's rule: a nan is kept
                peak[r, i] = abs(x)
            e = q[b, i] - rq[i]
            e2 += e * e
        saturated[r] += over
        if over:
            last_sat[r] = k
        err = math.sqrt(e2)
        final_err[r] = err
        if not err <= max_err[r]:  # np.maximum's rule: a nan is kept
            max_err[r] = err
        for j in range(eps.shape[0]):
            if err > eps[j]:
                last_out[r, j] = k
            latest = max(latest, last_out[r, j])
    return latest


def _fused(dyn: Dynamics, controller: Controller, ref_all: Reference, t: Array, q0: Array,
           v0: Array, lim: Array, bound: Array, eps_a: Array, h: float, substeps: int,
           d_all: Array | None, hold: float | None, threads: int, last_out: NDArray[np.int64],
           diverged_at: Array, max_err: Array, final_err: Array, saturated: NDArray[np.int64],
           last_sat: NDArray[np.int64], peak: Array, active: NDArray[np.bool_],
           q_rec: Array | None, tau_rec: Array | None, watch: EnvelopeWatch, k_fail: int, *,
           bar: Task | None = None) -> int:
    """The hot path of :func:`simulate_batch` (module docstring); fills the outputs in place and
    returns the number of samples run (``bar``: the progress task, advanced every 1 %;
    ``k_fail`` as :func:`_generic`'s)."""
    N = t.size
    B, n = q0.shape
    dt = h * substeps
    RQ, RV, RA = (np.ascontiguousarray(x, dtype=float) for x in ref_all)
    # the state and the stage buffers, C-contiguous (B, n); live rows are [:m]
    Q, V = np.array(q0, dtype=float, order="C"), np.array(v0, dtype=float, order="C")
    TC, TAU, SS, QS, VS, AQ, AV, ACC = (np.empty((B, n)) for _ in range(8))
    U = np.empty((3, B, n)) if d_all is not None else None
    ok = np.ones(B, dtype=np.bool_)
    idx = np.arange(B)
    law, aba, stage = controller.torque_rows, dyn.aba_rows, rk4_stage_rows
    hold_steps = None if hold is None else int(round(hold / dt))
    m = B
    stride = max(1, N // 100)
    for k in range(N):
        if bar is not None and not k % stride:
            bar.update(min(stride, N - k))
        T = threads if m >= 512 else 1  # as Dynamics: small batches run on one thread
        q, v, tau = Q[:m], V[:m], TAU[:m]
        shape = (m, n)
        law(t[k], q, v, np.broadcast_to(RQ[k], shape), np.broadcast_to(RV[k], shape),
            np.broadcast_to(RA[k], shape), TC[:m], SS[:m], T)
        latest = sample_rows(k, q, RQ[k], TC[:m], lim, idx, eps_a, saturated, last_sat,
                             peak, final_err, max_err, last_out, watch.allocated(m))
        halt = watch.rows(k, q, v, RQ[k], TC[:m], tau, idx)  # the watchdog, the limiters
        if q_rec is not None and tau_rec is not None:
            q_rec[k, idx], tau_rec[k, idx] = q, tau
        if k == N - 1 or (0 <= k_fail <= k and latest == k):
            return k + 1
        if hold_steps is not None and k * dt >= hold and latest <= k - hold_steps:
            return k + 1  # every live trajectory has been inside for `hold`: stop here
        qs, vs, aq, av, a, okm = QS[:m], VS[:m], AQ[:m], AV[:m], ACC[:m], ok[:m]
        u0 = u1 = u2 = tau
        for j in range(substeps):
            if U is not None and d_all is not None:  # tau - d(t) at the stage times
                u0, u1, u2 = U[0, :m], U[1, :m], U[2, :m]
                for u, row in ((u0, 2 * j), (u1, 2 * j + 1), (u2, 2 * j + 2)):
                    np.subtract(tau, d_all[k, row], out=u)
            last = j == substeps - 1
            aba(q, v, u0, a, T)
            stage(0, h, q, v, a, qs, vs, aq, av, RQ[k + 1], bound, idx, okm, last)
            aba(qs, vs, u1, a, T)
            stage(1, h, q, v, a, qs, vs, aq, av, RQ[k + 1], bound, idx, okm, last)
            aba(qs, vs, u1, a, T)
            stage(2, h, q, v, a, qs, vs, aq, av, RQ[k + 1], bound, idx, okm, last)
            aba(qs, vs, u2, a, T)
            stage(3, h, q, v, a, qs, vs, aq, av, RQ[k + 1], bound, idx, okm, last)
        if halt:
            okm &= watch.code[:m] == 0
        if not okm.all():  # drop the rows that stopped: compact the live ones to the front
            keep = np.flatnonzero(okm)
            bad = idx[~okm]
            active[bad] = False
            diverged_at[bad] = t[k + 1]
            m = keep.size
            Q[:m], V[:m], idx = Q[keep], V[keep], idx[keep]
            controller.keep_rows(keep)
            if k_fail >= 0:  # a failure: the verification's verdict is known
                return k + 1
            if not m:  # all stopped: as the generic loop, the batch still spans the duration
                return N
    return N


def initial_conditions(q_d0: np.ndarray, scale: float, samples: int,
                       seed: int) -> np.ndarray:
    """``q_d0 + scale * u`` with ``u`` uniform on the unit sphere, ``(samples, n)``."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(samples, q_d0.size))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return q_d0 + scale * u
