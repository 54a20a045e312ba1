"""Prototypes of issue 14's lean hot path, timed beside today's loop, MuJoCo and the floors.

Run: ``python benchmarks/prototype_hot_path.py [--rounds 9] [--no-numba] [--no-mujoco]``
(MuJoCo from ``.[bench]``; numba from ``pip install numba``; each part is skipped without it).

NOT the package: these are measured sketches for the rewrite, on Panda (rotor inertia 0.1 kg m^2,
the ``generic`` scenario, Fixed TSMC with ``phi="auto"`` and the auto preconditioner D, dt = 1 ms,
one RK4 substep). Each variant is checked against the package's own result before it is timed.

Single trajectory, µs per sample (the closed-loop step), medians of interleaved rounds:

- ``package``: today's ``simulate()`` loop;
- ``lean numpy``: the same arithmetic in the same order, so the same bits: buffers allocated
  once, ``out=`` ufuncs, Pinocchio on its own data without the ``Dynamics`` wrapper, reference
  and record rows as pre-built views, no ``Reference`` per step, ``np.add.reduce`` instead of
  ``np.sum``, the auto layer's min/max diagnostics computed once from the recorded ``u``;
- ``lean numpy, dots``: as above with the three reductions as dot products and RK4 on the
  stacked state ``x = [q, v]`` (fewer calls, roundoff-level differences);
- ``numba``: the law (with saturation and recording) as one ``@njit(cache=True)`` kernel, and
  one kernel per RK4 stage combination; Pinocchio still called from Python between them;
- ``MuJoCo``: RK4 + a numpy PD (as in bench_vs_mujoco.py); ``bare Pinocchio``: 4 aba + 1 rnea.

Batch, B trajectories in lockstep, µs per trajectory-step:

- ``package``: today's ``simulate_batch`` (settling bookkeeping, no recording);
- ``lean numpy``: one (B, n) buffer per stage, Pinocchio's parallel calls writing into
  transposed views (no copies), no fancy indexing while every trajectory is alive, the same
  bookkeeping (saturation count, error norms, settling index);
- ``numba``: the batched law as one kernel (serial loop over B);
- ``floor``: 4 ``abaInParallel`` per step on the same arrays; also 1 ``rneaInParallel``.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from types import SimpleNamespace

import numpy as np
import pinocchio as pin

from fixedtime_robot.model.robots import load_robot
from fixedtime_robot.sim.batch import simulate_batch
from fixedtime_robot.sim.build import Run, build_run

ARMATURE = 0.1
#: where the numba kernels' module and cache are written (outside the repository)
NUMBA_DIR = os.path.join(tempfile.gettempdir(), "fixedtime_robot_numba_prototype")


# --------------------------------------------------------------------------- parameters
def law_params(run: Run) -> SimpleNamespace:
    """The Fixed-TSMC gains of ``run`` (generic scenario: phi = "auto"), as plain values."""
    c = run.controller
    assert c.name == "fixed-tsmc" and c.phi == "auto"
    return SimpleNamespace(
        K0=c.K0, nK0=-c.K0, K1=c.K1, K2=c.K2, bK2=c.beta * c.K2, M0=c.M0, D=c.D,
        sqrtD=c._sqrtD, am1=c.alpha - 1.0, alpha=c.alpha, bm1=c.beta - 1.0, r=c.r,
        delta=c.delta, kb0=c.k + c.b0, b2=c.b2, c=c.c, one_c=1.0 - c.c, m2=c.m2, dt=c.dt,
        kappa=c.kappa, phi_min=c.phi_min, lim=np.asarray(run.tau_max, float),
    )


# --------------------------------------------------------------------------- lean numpy, single
class LeanSingle:
    """One trajectory: buffers once, same operation order as FixedTSMC + rk4_hold."""

    def __init__(self, run: Run, N: int, dots: bool = False) -> None:
        self.P = law_params(run)
        self.run, self.N, self.dots = run, N, dots
        n = run.robot.n
        self.model, self.data = run.robot.model, run.robot.model.createData()
        self.nmodel = run.nominal
        self.ndata = self.nmodel.createData()
        t = np.arange(N) * run.dt
        ref = run.reference(t)
        self.rq, self.rv, self.ra = list(ref.q), list(ref.v), list(ref.a)
        self.rec = {k: np.full((N, n), np.nan) for k in ("q", "v", "tau", "tau_cmd", "s")}
        self.u = np.full(N, np.nan)
        self.rows = {k: list(v) for k, v in self.rec.items()}
        z = lambda: np.empty(n)  # noqa: E731
        self.b = SimpleNamespace(e=z(), ed=z(), ax=z(), p=z(), S=z(), F=z(), h=z(), s=z(),
                                 t1=z(), t2=z(), t3=z(), tau0=z(), g=z(), sg=z(), w=z(),
                                 q2=z(), v2=z(), q3=z(), v3=z(), q4=z(), v4=z(), T=z(),
                                 acc=z(), acc2=np.empty(2 * n), fac=z(), outer=np.empty(n, bool),
                                 zero=np.zeros(n),
                                 X=np.empty(2 * n), Xs=np.empty((4, 2 * n)),
                                 K=np.empty((4, 2 * n)))
        self.w_rk4 = np.array([1.0, 2.0, 2.0, 1.0])

    def torque(self, k: int, q: np.ndarray, v: np.ndarray) -> None:
        P, b = self.P, self.b
        e = np.subtract(q, self.rq[k], out=b.e)
        ed = np.subtract(v, self.rv[k], out=b.ed)
        ax = np.abs(e, out=b.ax)
        outer = np.greater_equal(ax, P.delta, out=b.outer)
        p = np.power(np.maximum(ax, P.delta, out=b.p), P.am1, out=b.p)  # = slope inside
        S = np.multiply(p, e, out=b.S)  # s_alpha(e) (13)-(14)
        b.fac.fill(1.0)
        np.copyto(b.fac, P.alpha, where=outer)
        F = np.multiply(b.fac, p, out=b.F)  # f_alpha(e) (15)-(16)
        h = np.power(ax, P.bm1, out=b.h)  # H_beta(e)
        s = np.add(ed, np.multiply(P.K1, S, out=b.t1), out=self.rows["s"][k])  # (20)
        s += np.multiply(np.multiply(P.K2, h, out=b.t2), e, out=b.t2)
        nle = pin.rnea(self.nmodel, self.ndata, q, v, b.zero)
        tau0 = np.add(np.multiply(P.M0, self.ra[k], out=b.tau0), nle, out=b.tau0)  # (22)
        g = np.add(np.multiply(P.K1, F, out=b.g), np.multiply(P.bK2, h, out=b.t1), out=b.g)
        sg = np.sign(s, out=b.sg)
        sg *= np.power(np.abs(s, out=b.t3), P.r, out=b.t3)  # sig^r(s)
        tau1 = np.multiply(P.nK0, sg, out=b.t1)
        tau1 -= np.multiply(np.multiply(P.M0, g, out=b.t2), ed, out=b.t2)  # (23)
        if self.dots:
            v_sq = v @ v
            w = np.divide(np.add(tau0, tau1, out=b.w), P.sqrtD, out=b.w)
            tau01 = math.sqrt(w @ w)
            np.multiply(P.D, s, out=b.t3)
            s_D = math.sqrt(b.t3 @ s)
        else:
            v_sq = np.add.reduce(np.multiply(v, v, out=b.t3))
            w = np.divide(np.add(tau0, tau1, out=b.w), P.sqrtD, out=b.w)
            tau01 = math.sqrt(np.add.reduce(np.multiply(w, w, out=b.t3)))
            s_D = math.sqrt(np.add.reduce(np.multiply(np.multiply(P.D, s, out=b.t3), s,
                                                      out=b.t3)))
        u = (P.kb0 + P.b2 * v_sq + P.c * tau01) / P.one_c  # (25)
        phi = max(P.phi_min, u * P.m2 * P.dt / P.kappa)
        den = s_D + phi
        tau_cmd = self.rows["tau_cmd"][k]
        np.add(tau0, tau1, out=tau_cmd)
        # (24)/(60): -u D s / (||s||_D + phi)
        tau_cmd += np.multiply(np.multiply(-u, P.D, out=b.t2), np.divide(s, den, out=b.t3),
                               out=b.t2)
        self.u[k] = u
        np.minimum(np.maximum(tau_cmd, -P.lim, out=self.rows["tau"][k]), P.lim,
                   out=self.rows["tau"][k])

    def rk4(self, q: np.ndarray, v: np.ndarray, tau: np.ndarray, q_out: np.ndarray,
            v_out: np.ndarray) -> None:
        m, d, b = self.model, self.data, self.b
        h = self.run.dt
        hh, h6 = 0.5 * h, h / 6.0
        aba, mul, add = pin.aba, np.multiply, np.add
        if self.dots:
            n = q.size
            X, Xs, K = b.X, b.Xs, b.K
            X[:n], X[n:] = q, v
            K[0, :n] = v
            K[0, n:] = aba(m, d, q, v, tau)
            for j, c in ((1, hh), (2, hh), (3, h)):
                add(X, mul(K[j - 1], c, out=Xs[j]), out=Xs[j])
                K[j, :n] = Xs[j, n:]
                K[j, n:] = aba(m, d, Xs[j, :n], Xs[j, n:], tau)
            X += mul(self.w_rk4 @ K, h6, out=b.acc2)
            q_out[:], v_out[:] = X[:n], X[n:]
            return
        T = b.T
        a1 = aba(m, d, q, v, tau)
        q2 = add(q, mul(v, hh, out=T), out=b.q2)
        v2 = add(v, mul(a1, hh, out=T), out=b.v2)
        a2 = aba(m, d, q2, v2, tau)
        q3 = add(q, mul(v2, hh, out=T), out=b.q3)
        v3 = add(v, mul(a2, hh, out=T), out=b.v3)
        a3 = aba(m, d, q3, v3, tau)
        q4 = add(q, mul(v3, h, out=T), out=b.q4)
        v4 = add(v, mul(a3, h, out=T), out=b.v4)
        a4 = aba(m, d, q4, v4, tau)
        acc = b.acc
        add(v, mul(v2, 2.0, out=T), out=acc)
        acc += mul(v3, 2.0, out=T)
        acc += v4
        add(q, mul(acc, h6, out=acc), out=q_out)
        add(a1, mul(a2, 2.0, out=T), out=acc)
        acc += mul(a3, 2.0, out=T)
        acc += a4
        add(v, mul(acc, h6, out=acc), out=v_out)

    def simulate(self) -> float:
        """Run; returns µs per sample of the loop."""
        Q, V, TAU = self.rows["q"], self.rows["v"], self.rows["tau"]
        Q[0][:], V[0][:] = self.run.q0, self.run.v0
        N = self.N
        t0 = time.perf_counter()
        for k in range(N):
            self.torque(k, Q[k], V[k])
            if not math.isfinite(np.add.reduce(self.rows["tau_cmd"][k])):
                raise FloatingPointError(k)
            if k == N - 1:
                break
            self.rk4(Q[k], V[k], TAU[k], Q[k + 1], V[k + 1])
            if not math.isfinite(np.add.reduce(Q[k + 1]) + np.add.reduce(V[k + 1])):
                raise FloatingPointError(k)
        return (time.perf_counter() - t0) / N * 1e6

    def diagnostics(self) -> dict[str, float]:
        """The auto layer's range and largest layer gain, from the recorded u, after the run."""
        P = self.P
        phi = np.maximum(P.phi_min, self.u * P.m2 * P.dt / P.kappa)
        return {"phi_min_used": float(phi.min()), "phi_max_used": float(phi.max()),
                "max_layer_gain": float(np.max(P.dt * self.u / phi * P.m2))}


# --------------------------------------------------------------------------- numba
NUMBA_SOURCE = '''
import math
import numpy as np
from numba import njit


@njit(cache=True)
def fixed_tsmc(q, v, rq, rv, ra, nle, G, S, tau_cmd, tau, s_out):
    """Fixed TSMC (20)-(25), phi = auto, one arm, with saturation; returns u."""
    n = q.shape[0]
    K0, K1, K2, M0, D, sqrtD, lim = G[0], G[1], G[2], G[3], G[4], G[5], G[6]
    alpha, beta, r, delta = S[0], S[1], S[2], S[3]
    kb0, b2, c, m2, dt, kappa, phi_min = S[4], S[5], S[6], S[7], S[8], S[9], S[10]
    slope = delta ** (alpha - 1.0)
    v_sq = 0.0
    w_sq = 0.0
    sD_sq = 0.0
    for i in range(n):
        e = q[i] - rq[i]
        ed = v[i] - rv[i]
        ax = abs(e)
        if ax >= delta:
            p = ax ** (alpha - 1.0)
            Sa, F = p * e, alpha * p
        else:
            Sa, F = slope * e, slope
        h = ax ** (beta - 1.0)
        s = ed + K1[i] * Sa + K2[i] * h * e
        tau0 = M0[i] * ra[i] + nle[i]
        gain = K1[i] * F + beta * K2[i] * h
        sig = math.copysign(abs(s) ** r, s) if s != 0.0 else 0.0
        tau1 = -K0[i] * sig - M0[i] * gain * ed
        s_out[i] = s
        tau_cmd[i] = tau0 + tau1
        v_sq += v[i] * v[i]
        w = (tau0 + tau1) / sqrtD[i]
        w_sq += w * w
        sD_sq += D[i] * s * s
    u = (kb0 + b2 * v_sq + c * math.sqrt(w_sq)) / (1.0 - c)
    phi = max(phi_min, u * m2 * dt / kappa)
    den = math.sqrt(sD_sq) + phi
    total = 0.0
    for i in range(n):
        tau_cmd[i] += -u * D[i] * (s_out[i] / den)
        tau[i] = min(max(tau_cmd[i], -lim[i]), lim[i])
        total += tau_cmd[i]
    return u if math.isfinite(total) else math.nan


@njit(cache=True)
def rk4_stage(j, q, v, a, A, Xs, h, q_out, v_out):
    """After the j-th ABA (a): the next stage's (q, v) into Xs[j + 1], or the step's end."""
    n = q.shape[0]
    A[j, :] = a
    if j < 3:
        c = 0.5 * h if j < 2 else h
        for i in range(n):
            vj = v[i] if j == 0 else Xs[j, n + i]
            Xs[j + 1, i] = q[i] + c * vj
            Xs[j + 1, n + i] = v[i] + c * a[i]
        return True
    h6 = h / 6.0
    ok = True
    for i in range(n):
        q_out[i] = q[i] + h6 * (v[i] + 2.0 * Xs[1, n + i] + 2.0 * Xs[2, n + i] + Xs[3, n + i])
        v_out[i] = v[i] + h6 * (A[0, i] + 2.0 * A[1, i] + 2.0 * A[2, i] + A[3, i])
        ok = ok and math.isfinite(q_out[i]) and math.isfinite(v_out[i])
    return ok


@njit(cache=True)
def fixed_tsmc_batch(q, v, rq, rv, ra, nle, G, S, tau_cmd, tau, s_out, u_out):
    """The same law on (B, n) arrays, serial over B."""
    for b in range(q.shape[0]):
        u_out[b] = fixed_tsmc(q[b], v[b], rq, rv, ra, nle[b], G, S, tau_cmd[b], tau[b],
                              s_out[b])


@njit(cache=True)
def empty(q, v, rq, rv, ra, nle, G, S, tau_cmd, tau, s_out):
    """The same arguments, no work: the call overhead."""
    return 0.0


@njit(cache=True)
def empty3(k, rec, ws):
    """Three arguments (a step index, a record array, a workspace), no work."""
    return 0.0
'''


def load_numba_kernels(cache_dir: str) -> SimpleNamespace:
    """Write the kernels to a module under ``cache_dir`` (numba caches next to it); import."""
    os.makedirs(cache_dir, exist_ok=True)
    path = os.path.join(cache_dir, "hot_path_kernels.py")
    if not os.path.exists(path) or open(path).read() != NUMBA_SOURCE:
        with open(path, "w") as f:
            f.write(NUMBA_SOURCE)
    sys.path.insert(0, cache_dir)
    import hot_path_kernels  # noqa: PLC0415

    return SimpleNamespace(**{k: getattr(hot_path_kernels, k) for k in
                              ("fixed_tsmc", "rk4_stage", "fixed_tsmc_batch", "empty",
                                                "empty3")})


class NumbaSingle(LeanSingle):
    """The law and the RK4 stage combinations as numba kernels; Pinocchio from Python."""

    def __init__(self, run: Run, N: int, kernels: SimpleNamespace) -> None:
        super().__init__(run, N)
        P = self.P
        self.k = kernels
        self.G = np.ascontiguousarray(np.stack([P.K0, P.K1, P.K2, P.M0, P.D, P.sqrtD, P.lim]))
        self.S = np.array([P.alpha, P.bm1 + 1.0, P.r, P.delta, P.kb0, P.b2, P.c, P.m2, P.dt,
                           P.kappa, P.phi_min])
        n = run.robot.n
        self.A, self.Xs = np.empty((4, n)), np.empty((4, 2 * n))
        self.stage_q = [self.Xs[j, :n] for j in range(4)]
        self.stage_v = [self.Xs[j, n:] for j in range(4)]

    def simulate(self) -> float:
        Q, V, TAU, TC, SS = (self.rows[k] for k in ("q", "v", "tau", "tau_cmd", "s"))
        Q[0][:], V[0][:] = self.run.q0, self.run.v0
        N, h = self.N, self.run.dt
        m, d, nm, nd = self.model, self.data, self.nmodel, self.ndata
        law, stage, aba, rnea = self.k.fixed_tsmc, self.k.rk4_stage, pin.aba, pin.rnea
        rq, rv, ra, G, S, A, Xs, zero = self.rq, self.rv, self.ra, self.G, self.S, self.A, \
            self.Xs, self.b.zero
        sq, sv, u = self.stage_q, self.stage_v, self.u
        t0 = time.perf_counter()
        for k in range(N):
            q, v, tau = Q[k], V[k], TAU[k]
            uk = law(q, v, rq[k], rv[k], ra[k], rnea(nm, nd, q, v, zero), G, S, TC[k], tau,
                     SS[k])
            if uk != uk:
                raise FloatingPointError(k)
            u[k] = uk
            if k == N - 1:
                break
            stage(0, q, v, aba(m, d, q, v, tau), A, Xs, h, Q[k + 1], V[k + 1])
            stage(1, q, v, aba(m, d, sq[1], sv[1], tau), A, Xs, h, Q[k + 1], V[k + 1])
            stage(2, q, v, aba(m, d, sq[2], sv[2], tau), A, Xs, h, Q[k + 1], V[k + 1])
            if not stage(3, q, v, aba(m, d, sq[3], sv[3], tau), A, Xs, h, Q[k + 1],
                         V[k + 1]):
                raise FloatingPointError(k)
        return (time.perf_counter() - t0) / N * 1e6


# --------------------------------------------------------------------------- batch
class LeanBatch:
    """B trajectories: (B, n) stage buffers, parallel Pinocchio into transposed views."""

    def __init__(self, run: Run, q0: np.ndarray, N: int, threads: int,
                 kernels: SimpleNamespace | None = None) -> None:
        self.P = law_params(run)
        self.run, self.N, self.threads, self.k = run, N, threads, kernels
        B, n = q0.shape
        self.q0 = q0
        self.pool = pin.ModelPool(run.robot.model, threads)
        self.npool = pin.ModelPool(run.nominal, threads)
        ref = run.reference(np.arange(N) * run.dt)
        self.rq, self.rv, self.ra = list(ref.q), list(ref.v), list(ref.a)
        z = lambda: np.empty((B, n))  # noqa: E731
        self.b = SimpleNamespace(**{k: z() for k in (
            "q", "v", "e", "ed", "ax", "p", "S", "F", "h", "s", "t1", "t2", "t3", "tau0", "g",
            "sg", "w", "tau_cmd", "tau", "nle", "T", "acc", "fac")})
        self.b.outer = np.empty((B, n), bool)
        self.b.zero = np.zeros((B, n))
        self.Qs, self.Vs, self.As = np.empty((4, B, n)), np.empty((4, B, n)), np.empty((4, B, n))
        self.r1 = lambda: np.empty((B, 1))  # noqa: E731
        self.u = np.empty(B)
        if kernels is not None:
            P = self.P
            self.G = np.ascontiguousarray(np.stack([P.K0, P.K1, P.K2, P.M0, P.D, P.sqrtD,
                                                    P.lim]))
            self.S = np.array([P.alpha, P.bm1 + 1.0, P.r, P.delta, P.kb0, P.b2, P.c, P.m2,
                               P.dt, P.kappa, P.phi_min])

    def torque(self, k: int, q: np.ndarray, v: np.ndarray) -> None:
        P, b = self.P, self.b
        pin.rneaInParallel(self.threads, self.npool, q.T, v.T, b.zero.T, b.nle.T)
        if self.k is not None:
            self.k.fixed_tsmc_batch(q, v, self.rq[k], self.rv[k], self.ra[k], b.nle, self.G,
                                    self.S, b.tau_cmd, b.tau, b.s, self.u)
            return
        e = np.subtract(q, self.rq[k], out=b.e)
        ed = np.subtract(v, self.rv[k], out=b.ed)
        ax = np.abs(e, out=b.ax)
        outer = np.greater_equal(ax, P.delta, out=b.outer)
        p = np.power(np.maximum(ax, P.delta, out=b.p), P.am1, out=b.p)
        S = np.multiply(p, e, out=b.S)
        b.fac.fill(1.0)
        np.copyto(b.fac, P.alpha, where=outer)
        F = np.multiply(b.fac, p, out=b.F)
        h = np.power(ax, P.bm1, out=b.h)
        s = np.add(ed, np.multiply(P.K1, S, out=b.t1), out=b.s)
        s += np.multiply(np.multiply(P.K2, h, out=b.t2), e, out=b.t2)
        tau0 = np.add(np.multiply(P.M0, self.ra[k], out=b.tau0), b.nle, out=b.tau0)
        g = np.add(np.multiply(P.K1, F, out=b.g), np.multiply(P.bK2, h, out=b.t1), out=b.g)
        sg = np.sign(s, out=b.sg)
        sg *= np.power(np.abs(s, out=b.t3), P.r, out=b.t3)
        tau1 = np.multiply(P.nK0, sg, out=b.t1)
        tau1 -= np.multiply(np.multiply(P.M0, g, out=b.t2), ed, out=b.t2)
        add_r = np.add.reduce
        v_sq = add_r(np.multiply(v, v, out=b.t3), axis=1, keepdims=True)
        w = np.divide(np.add(tau0, tau1, out=b.w), P.sqrtD, out=b.w)
        tau01 = np.sqrt(add_r(np.multiply(w, w, out=b.t3), axis=1, keepdims=True))
        s_D = np.sqrt(add_r(np.multiply(np.multiply(P.D, s, out=b.t3), s, out=b.t3), axis=1,
                            keepdims=True))
        u = (P.kb0 + P.b2 * v_sq + P.c * tau01) / P.one_c
        phi = np.maximum(P.phi_min, u * P.m2 * P.dt / P.kappa)
        np.add(tau0, tau1, out=b.tau_cmd)
        b.tau_cmd += np.multiply(np.multiply(-u, P.D, out=b.t2),
                                 np.divide(s, s_D + phi, out=b.t3), out=b.t2)
        np.minimum(np.maximum(b.tau_cmd, -P.lim, out=b.tau), P.lim, out=b.tau)

    def rk4(self) -> None:
        b, Qs, Vs, As = self.b, self.Qs, self.Vs, self.As
        h = self.run.dt
        hh, h6 = 0.5 * h, h / 6.0
        th, pool, tau = self.threads, self.pool, b.tau
        mul, add, T = np.multiply, np.add, b.T
        pin.abaInParallel(th, pool, b.q.T, b.v.T, tau.T, As[0].T)
        for j, c in ((1, hh), (2, hh), (3, h)):
            add(b.q, mul(b.v if j == 1 else Vs[j - 1], c, out=T), out=Qs[j])
            add(b.v, mul(As[j - 1], c, out=T), out=Vs[j])
            pin.abaInParallel(th, pool, Qs[j].T, Vs[j].T, tau.T, As[j].T)
        acc = b.acc
        add(b.v, mul(Vs[1], 2.0, out=T), out=acc)
        acc += mul(Vs[2], 2.0, out=T)
        acc += Vs[3]
        b.q += mul(acc, h6, out=acc)
        add(As[0], mul(As[1], 2.0, out=T), out=acc)
        acc += mul(As[2], 2.0, out=T)
        acc += As[3]
        b.v += mul(acc, h6, out=acc)

    def simulate(self, record: bool = False) -> tuple[float, np.ndarray | None]:
        """Run; µs per trajectory-step, and the recorded q (N, B, n) if asked."""
        b, N, lim = self.b, self.N, self.P.lim
        B = self.q0.shape[0]
        b.q[:], b.v[:] = self.q0, 0.0
        eps = 1e-2
        last_out = np.full(B, -1)
        max_err, saturated = np.zeros(B), np.zeros(B, np.int64)
        err = np.empty(B)
        q_rec = np.empty((N, B, b.q.shape[1])) if record else None
        t0 = time.perf_counter()
        for k in range(N):
            self.torque(k, b.q, b.v)
            saturated += np.any(np.abs(b.tau_cmd, out=b.T) > lim, axis=1)
            np.subtract(b.q, self.rq[k], out=b.T)
            np.sqrt(np.add.reduce(np.multiply(b.T, b.T, out=b.T), axis=1), out=err)
            np.maximum(max_err, err, out=max_err)
            last_out[err > eps] = k
            if record:
                q_rec[k] = b.q
            if k == N - 1:
                break
            self.rk4()
            if not math.isfinite(np.add.reduce(b.q, axis=None) + np.add.reduce(b.v, axis=None)):
                raise FloatingPointError("a trajectory diverged: the slow path is not sketched")
        return (time.perf_counter() - t0) / (N * B) * 1e6, q_rec


def floor_loop(run: Run, q0: np.ndarray, N: int, threads: int) -> Callable[[], tuple[float,
                                                                                      float]]:
    """4 abaInParallel per step (the floor), and 1 rneaInParallel, µs per trajectory-step."""
    B, n = q0.shape
    pool, npool = pin.ModelPool(run.robot.model, threads), pin.ModelPool(run.nominal, threads)
    q, v, tau, out = q0.copy(), np.zeros((B, n)), np.zeros((B, n)), np.empty((B, n))

    def timed() -> tuple[float, float]:
        t0 = time.perf_counter()
        for _ in range(N):
            for _ in range(4):
                pin.abaInParallel(threads, pool, q.T, v.T, tau.T, out.T)
        t1 = time.perf_counter()
        for _ in range(N):
            pin.rneaInParallel(threads, npool, q.T, v.T, tau.T, out.T)
        t2 = time.perf_counter()
        return (t1 - t0) / (N * B) * 1e6, (t2 - t1) / (N * B) * 1e6

    return timed


# --------------------------------------------------------------------------- helpers
def package_single(run: Run) -> Callable[[], float]:
    def timed() -> float:
        res = run.simulate()
        return res.meta["wall_time"] / res.t.size * 1e6

    return timed


def package_batch(run: Run, q0: np.ndarray, duration: float, threads: int) -> Callable[[],
                                                                                       float]:
    steps = int(round(duration / run.dt)) + 1

    def timed() -> float:
        t0 = time.perf_counter()
        simulate_batch(run.robot, run.controller, run.reference, duration=duration, q0=q0,
                       tau_max=run.tau_max, threads=threads)
        return (time.perf_counter() - t0) / (steps * q0.shape[0]) * 1e6

    return timed


def numba_costs(cache_dir: str) -> dict[str, float]:
    """Compile time (a fresh cache) and cached load time, each in a new process [s]."""
    code = ("import time, sys; t0 = time.perf_counter(); sys.argv = ['x']; "
            f"import numpy as np; sys.path.insert(0, {cache_dir!r}); import hot_path_kernels as h; "
            "q = np.zeros(7); G = np.ones((7, 7)); S = np.full(11, 0.5); "
            "h.fixed_tsmc(q, q, q, q, q, q, G, S, q.copy(), q.copy(), q.copy()); "
            "print(time.perf_counter() - t0)")
    out = {}
    for label in ("compile (empty cache)", "load from cache"):
        if label.startswith("compile"):
            pyc = os.path.join(cache_dir, "__pycache__")
            for f in os.listdir(pyc) if os.path.isdir(pyc) else []:
                if f.startswith("hot_path_kernels") and f.endswith((".nbi", ".nbc")):
                    os.remove(os.path.join(pyc, f))
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True)
        out[label] = float(r.stdout.strip().splitlines()[-1])
    r = subprocess.run([sys.executable, "-c", "import time; t0 = time.perf_counter(); "
                        "import numba; print(time.perf_counter() - t0)"],
                       capture_output=True, text=True, check=True)
    out["import numba"] = float(r.stdout.strip())
    return out


def interleave(loops: dict[str, Callable[[], float]], rounds: int) -> dict[str, float]:
    for f in loops.values():
        f()
    samples: dict[str, list[float]] = {k: [] for k in loops}
    for _ in range(rounds):
        for k, f in loops.items():
            samples[k].append(f())
    return {k: statistics.median(v) for k, v in samples.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=9)
    p.add_argument("--duration", type=float, default=0.5, help="single run [s]")
    p.add_argument("--B", type=int, default=1000)
    p.add_argument("--batch-duration", type=float, default=0.05, help="batched run [s]")
    p.add_argument("--no-numba", action="store_true")
    p.add_argument("--no-mujoco", action="store_true")
    args = p.parse_args()

    robot = load_robot("panda", armature=ARMATURE)
    run = build_run(robot, "generic", "fixed-tsmc", duration=args.duration)
    N = int(round(args.duration / run.dt)) + 1
    ref_res = run.simulate()
    kernels = None
    if not args.no_numba:
        try:
            import numba  # noqa: F401, PLC0415

            kernels = load_numba_kernels(NUMBA_DIR)
        except ImportError:
            print("numba not installed: its variants are skipped (pip install numba)")

    # ---- single: correctness first
    variants: dict[str, LeanSingle] = {"lean numpy": LeanSingle(run, N),
                                       "lean numpy, dots": LeanSingle(run, N, dots=True)}
    if kernels is not None:
        variants["numba"] = NumbaSingle(run, N, kernels)
    print(f"panda, fixed-tsmc (generic, phi auto), {N} samples; difference from the package:")
    for name, var in variants.items():
        var.simulate()
        diffs = {k: float(np.abs(var.rec[k] - getattr(ref_res, k)).max())
                 for k in ("q", "tau", "s")}
        print(f"  {name:<18} max |dq| {diffs['q']:.3g}, |dtau| {diffs['tau']:.3g}, "
              f"|ds| {diffs['s']:.3g}")
    diag, mine = ref_res.meta["diagnostics"], variants["lean numpy"].diagnostics()
    print("  diagnostics from the recorded u equal the per-step ones: "
          f"{all(diag[k] == mine[k] for k in mine)}")

    loops: dict[str, Callable[[], float]] = {"package simulate()": package_single(run)}
    loops.update({name: var.simulate for name, var in variants.items()})
    if not args.no_mujoco:
        try:
            sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
            from bench_vs_mujoco import bare_pinocchio_loop, mujoco_pd_loop  # noqa: PLC0415

            loops["MuJoCo RK4 + numpy PD"] = mujoco_pd_loop(robot, run, N)
            loops["bare Pinocchio 4 aba + rnea"] = bare_pinocchio_loop(robot, N)
        except ImportError:
            print("MuJoCo not installed: its loop is skipped (pip install -e '.[bench]')")
    if "bare Pinocchio 4 aba + rnea" not in loops:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from bench_vs_mujoco import bare_pinocchio_loop  # noqa: PLC0415

        loops["bare Pinocchio 4 aba + rnea"] = bare_pinocchio_loop(robot, N)
    if kernels is not None:
        nv = NumbaSingle(run, N, kernels)
        q = np.zeros(7)

        def overhead() -> float:
            f, a = kernels.empty, (q, q, q, q, q, q, nv.G, nv.S, q, q, q)
            t0 = time.perf_counter()
            for _ in range(N):
                f(*a)
            return (time.perf_counter() - t0) / N * 1e6

        loops["numba: empty 11-argument call"] = overhead
        rec3, ws3 = np.zeros((N, 5, 7)), np.zeros((8, 14))

        def overhead3() -> float:
            f = kernels.empty3
            t0 = time.perf_counter()
            for k in range(N):
                f(k, rec3, ws3)
            return (time.perf_counter() - t0) / N * 1e6

        loops["numba: empty 3-argument call"] = overhead3
    med = interleave(loops, args.rounds)
    mj = med.get("MuJoCo RK4 + numpy PD", float("nan"))
    bare = med["bare Pinocchio 4 aba + rnea"]
    print(f"\nsingle, median of {args.rounds} interleaved rounds: "
          f"{'us/step':>8} {'/MuJoCo':>8} {'/bare pin':>10}")
    for name, us in med.items():
        print(f"  {name:<36} {us:8.2f} {us / mj:8.2f} {us / bare:10.2f}")
    print("  targets: <= 3 x MuJoCo, <= 2.5 x bare Pinocchio")
    if kernels is not None:
        costs = numba_costs(NUMBA_DIR)
        print("  numba, new process: " + ", ".join(f"{k} {v:.2f} s" for k, v in costs.items()))

    # ---- batch
    rng = np.random.default_rng(0)
    q0 = run.q0 + 0.05 * rng.normal(size=(args.B, robot.n))
    Nb = int(round(args.batch_duration / run.dt)) + 1
    check = LeanBatch(run, q0[:50], Nb, 1)
    _, q_lean = check.simulate(record=True)
    ref_b = simulate_batch(robot, run.controller, run.reference, duration=args.batch_duration,
                           q0=q0[:50], tau_max=run.tau_max, record=True)
    print(f"\nbatch, lean numpy vs simulate_batch, 50 trajectories: max |dq| "
          f"{np.abs(q_lean - ref_b.q).max():.3g}")
    if kernels is not None:
        _, q_nb = LeanBatch(run, q0[:50], Nb, 1, kernels).simulate(record=True)
        print(f"batch, numba vs simulate_batch: max |dq| {np.abs(q_nb - ref_b.q).max():.3g}")
    for threads in (1, 2):
        floor = floor_loop(run, q0, Nb, threads)
        last: dict[str, float] = {}

        def aba_floor(floor=floor, last=last) -> float:
            last["aba"], last["rnea"] = floor()
            return last["aba"]

        bl: dict[str, Callable[[], float]] = {
            "package simulate_batch": package_batch(run, q0, args.batch_duration, threads),
            "lean numpy": lambda th=threads: LeanBatch(run, q0, Nb, th).simulate()[0],
            "floor: 4 x abaInParallel": aba_floor,
            "1 x rneaInParallel": lambda last=last: last["rnea"],
        }
        if kernels is not None:
            bl["numba law"] = lambda th=threads: LeanBatch(run, q0, Nb, th, kernels).simulate()[0]
        medb = interleave(bl, args.rounds)
        fl = medb["floor: 4 x abaInParallel"]
        print(f"\nbatch, B = {args.B}, {threads} thread(s), {Nb} steps, median of "
              f"{args.rounds}: {'us/traj-step':>13} {'/floor':>7}")
        for name, us in medb.items():
            print(f"  {name:<28} {us:13.3f} {us / fl:7.3f}")
        print(f"  target: <= {1.15 if threads == 1 else 1.25} x floor")


if __name__ == "__main__":
    main()
