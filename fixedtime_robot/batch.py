r"""Many trajectories in lockstep: the sample-and-hold loop of :mod:`.simulator`, batched.

B copies of the closed loop step together: the controller is evaluated once on ``(B, n)``
arrays, and the plant's RK4 stages are Pinocchio's batched ABA (``abaInParallel`` on a
``ModelPool``). A trajectory that becomes non-finite, or whose error passes ``error_bound``, is
frozen and marked diverged; the others go on. Instead of full trajectories the batch keeps what
a campaign needs per trajectory: the settling time to each threshold (the first time after
which :math:`\|e\| \le \varepsilon` to the end), the largest and final error, and the number of
saturated samples. ``record=True`` also keeps the full ``q`` and ``tau`` (for tests).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .controllers.base import Controller
from .disturbances import Disturbance
from .dynamics import Dynamics
from .exceptions import InvalidArgumentError
from .realism import Realism, start_realism
from .robots import Robot
from .simulator import check_memory, check_timing, rk4_hold, stage_disturbances, torque_limits
from .trajectories import Reference, Trajectory

__all__ = ["BatchResult", "simulate_batch"]

Array = NDArray[np.float64]


@dataclass
class BatchResult:
    """Per-trajectory outcomes of a batch.

    Attributes:
        eps: settling thresholds ``(E,)``.
        settling: time [s] to stay within each threshold, ``(B, E)``; nan when not settled by
            the end, or diverged.
        diverged: ``(B,)`` True where the state became non-finite or passed the error bound.
        diverged_at: time [s] of divergence ``(B,)``, nan where none.
        initial_error: ||e(0)|| ``(B,)``.
        final_error: ||e|| at the last finite sample ``(B,)``.
        max_error: largest ||e|| ``(B,)``.
        saturated: number of saturated samples ``(B,)``.
        t_end: final time [s].
        dt: control period [s].
        q: full positions ``(N, B, n)`` when recorded, else None.
        tau: full applied torques ``(N, B, n)`` when recorded, else None.
        meta: anything the caller wants kept.
    """

    eps: Array
    settling: Array
    diverged: NDArray[np.bool_]
    diverged_at: Array
    initial_error: Array
    final_error: Array
    max_error: Array
    saturated: NDArray[np.int64]
    t_end: float
    dt: float
    q: Array | None = None
    tau: Array | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def size(self) -> int:
        """Number of trajectories B."""
        return int(self.diverged.size)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the arrays to an ``.npz`` file (meta is not kept)."""
        p = Path(path)
        arrays = {k: v for k, v in self.__dict__.items() if isinstance(v, np.ndarray)}
        np.savez_compressed(p, t_end=self.t_end, dt=self.dt, **arrays)
        return p

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> BatchResult:
        """Read a file written by :meth:`save`."""
        with np.load(path) as z:
            d = {k: z[k] for k in z.files}
        return cls(**{k: (float(v) if k in ("t_end", "dt") else v) for k, v in d.items()})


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
) -> BatchResult:
    """Run B closed loops in lockstep.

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
            (:mod:`~fixedtime_robot.realism`): one :class:`~fixedtime_robot.realism.Realism`
            for all, one per trajectory (the same payload), or a profile name; None or
            ``"ideal"`` is the exact loop. ``tau`` then records the applied torque.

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
    d_all = stage_disturbances(disturbance, N, dt, substeps)

    active = np.ones(B, dtype=bool)
    last_out = np.full((B, eps_a.size), -1, dtype=np.int64)
    diverged_at = np.full(B, np.nan)
    max_err = np.zeros(B)
    final_err = np.full(B, np.nan)
    saturated = np.zeros(B, dtype=np.int64)
    initial = np.linalg.norm(q - ref_all.q[0], axis=1)
    q_rec = np.full((N, B, n), np.nan) if record else None
    tau_rec = np.full((N, B, n), np.nan) if record else None
    controller.reset()
    fwd = dyn.forward_dynamics
    # ---- realism hook (None: the ideal loop): true plant with payload and friction ----
    rs = start_realism(realism, n, dt, model=dyn.model, tau_max=lim, substeps=substeps, q0=q,
                       v0=v, batch=B)
    if rs is not None:
        dyn, fwd = rs.plant(dyn)
    # ---- end realism hook ----
    idx = np.arange(B)
    for k in range(N):
        if not idx.size:
            break
        full = idx.size == B  # no trajectory has stopped: whole arrays, no fancy indexing
        qa, va = (q, v) if full else (q[idx], v[idx])
        rq = ref_all.q[k]
        ref = Reference(rq, ref_all.v[k], ref_all.a[k])
        qm, vm = (qa, va) if rs is None else rs.sense(k, qa, va, idx)  # realism: law's view
        tau_cmd = controller.compute_torque(t[k], qm, vm, ref)
        tau = np.clip(tau_cmd, -lim, lim)
        if rs is not None:  # realism: delay, DAC, actuator lag, torque noise
            tau = rs.actuate(k, tau, idx)
        saturated[idx] += np.any(np.abs(tau_cmd) > lim, axis=1)
        err = np.linalg.norm(qa - rq, axis=1)
        final_err[idx] = err
        max_err[idx] = np.maximum(max_err[idx], err)
        outside = err[:, None] > eps_a
        rows, cols = np.nonzero(outside)
        last_out[idx[rows], cols] = k
        if record:
            q_rec[k, idx], tau_rec[k, idx] = qa, tau
        if k == N - 1:
            break
        if hold is not None and k * dt >= hold and \
                np.all(last_out[idx] <= k - int(round(hold / dt))):
            N = k + 1  # every live trajectory has been inside for `hold`: stop here
            break
        q_new, v_new = rk4_hold(fwd, qa, va, tau, h, substeps,
                                None if d_all is None else d_all[k])
        ok = np.all(np.isfinite(q_new), axis=1) & np.all(np.isfinite(v_new), axis=1)
        ok &= np.linalg.norm(q_new - ref_all.q[k + 1], axis=1) <= bound[idx]
        if full and ok.all():
            q, v = q_new, v_new  # fresh arrays from rk4_hold
        else:
            q[idx[ok]], v[idx[ok]] = q_new[ok], v_new[ok]
        bad = idx[~ok]
        if bad.size:
            active[bad] = False
            diverged_at[bad] = t[k + 1]
            idx = idx[ok]
    t = t[:N]
    settled_idx = last_out + 1
    settling = np.where(last_out >= N - 1, np.nan, t[np.minimum(settled_idx, N - 1)])
    diverged = ~active
    settling[diverged] = np.nan
    return BatchResult(eps=eps_a, settling=settling, diverged=diverged, diverged_at=diverged_at,
                       initial_error=initial, final_error=final_err, max_error=max_err,
                       saturated=saturated, t_end=float(t[-1]), dt=dt,
                       q=None if q_rec is None else q_rec[:N],
                       tau=None if tau_rec is None else tau_rec[:N])
