"""The metric form (fixed-tsmc-metric): its allocation is the exact box QP and keeps the
feedback descending, Theorem 1's inequality holds along held runs at 1 ms and 0.1 ms, the held
loop's figure stays below 2, and it holds at 1 kHz with and without the torque limits."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fixedtime_robot import build_run
from fixedtime_robot.controllers.allocation import project_box
from fixedtime_robot.controllers.fixed_tsmc_passivity import passivity_phase1
from fixedtime_robot.controllers.theory import comparison_time, metric_reaching_coefficients
from fixedtime_robot.model.dynamics import Dynamics
from fixedtime_robot.sim.batch import initial_conditions, simulate_batch

SAMPLES = 1024  # bound samples: the campaigns' own bounds need not be the docs' 4096


@pytest.fixture(scope="module")
def panda_run():
    return build_run("panda", law="fixed-tsmc-metric", bound_samples=SAMPLES)


def _random_box_qp(rng):
    n = int(rng.integers(2, 8))
    A = rng.normal(size=(n, n))
    M = A @ A.T + 0.01 * np.eye(n) * 10 ** rng.uniform(-3, 1)
    return M, 10 ** rng.uniform(-1, 1, n), n


def test_the_allocation_is_the_exact_box_qp_in_the_inverse_inertia_metric():
    from scipy.optimize import minimize

    rng = np.random.default_rng(0)
    for _ in range(100):
        M, lim, n = _random_box_qp(rng)
        c = rng.normal(size=n) * 10 ** rng.uniform(-1, 2)
        tau = np.empty(n)
        project_box(np.triu(M), c, lim, tau)
        W = np.linalg.inv(M)

        def cost(x: np.ndarray, W: np.ndarray = W, c: np.ndarray = c) -> float:
            return 0.5 * (x - c) @ W @ (x - c)

        ref = minimize(cost, np.clip(c, -lim, lim), jac=lambda x, W=W, c=c: W @ (x - c),
                       bounds=list(zip(-lim, lim)), method="L-BFGS-B",
                       options=dict(ftol=1e-15, gtol=1e-13, maxiter=10000))
        assert np.all(np.abs(tau) <= lim)
        assert cost(tau) <= ref.fun + 1e-9 * max(ref.fun, 1.0)
        # KKT in acceleration form: da <= 0 at an upper bound, >= 0 at a lower one, 0 free
        da = W @ (tau - c)
        up, lo = tau >= lim * (1 - 1e-12), tau <= -lim * (1 - 1e-12)
        scale = np.abs(da).max() + 1e-12
        assert np.all(da[up] <= 1e-8 * scale) and np.all(da[lo] >= -1e-8 * scale)
        assert np.all(np.abs(da[~(up | lo)]) <= 1e-8 * scale)


def test_the_allocated_feedback_still_descends_when_the_feedforward_fits():
    """Lemma A: s^T (tau - tau_ff) <= -||tau - tau_ff||^2_{M^-1} / gamma <= 0."""
    rng = np.random.default_rng(3)
    for _ in range(300):
        M, lim, n = _random_box_qp(rng)
        ff = rng.uniform(-1, 1, n) * lim * 0.9
        s = rng.normal(size=n) * 10 ** rng.uniform(-2, 2)
        gam = 10 ** rng.uniform(-1, 3)
        tau = np.empty(n)
        project_box(np.triu(M), ff - gam * M @ s, lim, tau)
        d = tau - ff
        assert s @ d <= -(d @ np.linalg.solve(M, d)) / gam + 1e-9 * (1 + abs(s @ d))


def test_without_limits_the_law_is_the_unallocated_metric_torque_and_with_them_inside(
        panda_run):
    law = panda_run.controller
    rng = np.random.default_rng(1)
    B, n = 32, panda_run.robot.n
    q = panda_run.q0 + rng.normal(size=(B, n))
    v = 3 * rng.normal(size=(B, n))
    ref = panda_run.reference(0.4)
    law.set_torque_limits(np.inf)
    free = law.compute_torque(0.4, q, v, ref)
    assert not law.active.any()
    law.set_torque_limits(panda_run.tau_max)
    boxed = law.compute_torque(0.4, q, v, ref)
    assert np.all(np.abs(boxed) <= panda_run.tau_max) and law.active.any()
    inside = np.all(np.abs(free) <= panda_run.tau_max, axis=1)
    np.testing.assert_array_equal(boxed[inside], free[inside])
    for b in range(3):  # one arm at a time: the same torque as the batch
        np.testing.assert_allclose(law.compute_torque(0.4, q[b], v[b], ref), boxed[b],
                                   rtol=1e-12, atol=1e-10)


def test_the_held_figure_stays_below_two_for_any_sliding_variable(panda_run):
    """dt mu2 gamma(s) <= kappa + kappa_r < 2: the cap and the layer bound it at any ||s||."""
    law = panda_run.controller
    norms = np.logspace(-6, 8, 200)
    u_max = 1e6  # any switching gain: the auto layer scales with it
    phi = np.maximum(law.phi_min, u_max * law.mu2 * law.dt / law.kappa)
    gam = law.kappa0 * np.minimum(norms / math.sqrt(law.m_ref), law.S_star) ** (law.r - 1) \
        + u_max / (norms + phi)
    assert np.max(law.dt * law.mu2 * gam) <= law.kappa + law.kappa_r < 2.0


@pytest.mark.parametrize("h", [1e-3, 1e-4])
def test_theorem_1s_inequality_holds_along_a_held_run(panda_run, h):
    """V = 1/2 s^T M s (true M), the discontinuous law, no limits: over each held step of a
    decreasing V outside the chattering band, V_k - V_{k+1} >= h (a V^(1/2) + b V^q)."""
    run = dataclasses.replace(panda_run, dt=h)
    law = build_run(run.spec.replace(dt=h, gains={"phi": None})).controller
    a, b = metric_reaching_coefficients(k=law.k, kappa0=law.kappa0, r=law.r, mu1=law.mu1,
                                        m_ref=law.m_ref)
    q_exp = (law.r + 1) / 2
    plant, nom = Dynamics(run.robot.model), Dynamics(run.nominal)
    p = run.bounds.passivity
    worst = np.inf
    for q0 in initial_conditions(run.reference(0.0).q, 1.0, 2, 7):
        res = dataclasses.replace(run, controller=law, q0=q0, v0=run.reference(0.0).v).simulate(
            tau_max=np.full(run.robot.n, np.inf), duration=0.5)
        V = 0.5 * np.einsum("bi,bij,bj->b", res.s, plant.mass_matrix(res.q), res.s)
        u = np.empty(res.t.size)
        w = np.empty((5, run.robot.n))
        for k in range(res.t.size):  # the switching gain u, as the law computes it
            passivity_phase1(res.q[k], res.v[k], res.q_des[k], res.v_des[k], res.a_des[k],
                             law._G, law._S, *w)
            qr_dot, qr_ddot = w[1], w[2]
            Mh = nom.mass_matrix(res.q[k])
            u[k] = (law.k + min(law.beta_M * np.linalg.norm(qr_ddot),
                                law.eps_M * math.sqrt(qr_ddot @ Mh @ qr_ddot))
                    + law.beta_C * np.linalg.norm(res.v[k]) * np.linalg.norm(qr_dot)
                    + law.beta_g + law.beta_d)
        outside = V[:-1] > 10 * 0.5 * p.M_bar * (u[:-1] * h * p.mu2) ** 2
        assert outside.sum() > 20  # the check sees the reaching phase
        ratio = (V[:-1] - V[1:])[outside] / (h * (a * np.sqrt(V[1:]) + b * V[1:] ** q_exp)
                                             )[outside]
        worst = min(worst, float(ratio.min()))
    assert worst >= 1.0


def test_theorem_1s_time_is_the_exact_comparison_integral_and_under_4_s_on_panda(panda_run):
    from scipy.integrate import quad

    law = panda_run.controller
    a, b = metric_reaching_coefficients(k=law.k, kappa0=law.kappa0, r=law.r, mu1=law.mu1,
                                        m_ref=law.m_ref)
    q_exp = (law.r + 1) / 2
    numeric = quad(lambda V: 1 / (a * V ** 0.5 + b * V ** q_exp), 0, np.inf, limit=500)[0]
    T = law.convergence_time()
    assert T.Ts == pytest.approx(numeric, rel=1e-6)
    assert T.Ts == pytest.approx(float(comparison_time(a, 0.5, b, q_exp)), rel=1e-12)
    assert T.Ts < np.sqrt(2) / (law.k * np.sqrt(law.mu1)) + 2 / ((law.r - 1) * b)  # < Lemma 1
    assert T.T <= 4.0


@pytest.mark.parametrize("limits", [False, True])
def test_no_trajectory_diverges_at_1_khz_with_or_without_the_torque_limits(panda_run, limits):
    """The issue's divergence onset (1 rad, 5-15 % of directions): 0 of 40 here, and every
    trajectory settles by the time Theorem 1 states from its last sample at a limit."""
    run = panda_run
    ref0 = run.reference(0.0)
    q0 = np.vstack([initial_conditions(ref0.q, s, 20, 100 + i) for i, s in enumerate((1, 5))])
    res = simulate_batch(run.robot, run.controller, run.reference, duration=4.0, q0=q0,
                         v0=np.broadcast_to(ref0.v, q0.shape), dt=1e-3,
                         tau_max=None if limits else np.inf, error_bound=60.0,
                         eps=(run.controller.delta,), hold=0.5)
    T = run.controller.convergence_time().T
    st = res.settling[:, 0]
    assert not res.diverged.any() and np.isfinite(st).all()
    assert np.all(st <= np.nan_to_num(res.last_saturated, nan=0.0) + T)
    assert bool(np.isfinite(res.last_saturated).any()) == limits
