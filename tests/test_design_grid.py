"""The design's gain grid: the surface's time to its layer, and the point a design takes
when Theorem 1 cannot meet its target under a profile."""

from __future__ import annotations

import numpy as np
import pytest

from fixedtime_robot.design.grid import (
    _G,
    _K,
    _K12,
    REACH_SHARE,
    layer_time,
    screen_grid,
    surface_grid,
)


@pytest.mark.parametrize(("alpha", "beta"), [(0.5, 2.0), (0.7, 1.2)])
def test_the_layer_time_is_the_surfaces_integral_from_the_covered_error_to_the_layer(alpha,
                                                                                      beta):
    E, delta = 0.2, 0.005
    t = layer_time(E, alpha, beta, delta)
    i1, lo, hi = int(np.argmin(abs(_K12 - 1.0))), 0, len(_K12) - 1
    # K2 negligible: dot e = -K1 e^alpha, from E to delta
    only_K1 = (E ** (1 - alpha) - delta ** (1 - alpha)) / ((1 - alpha) * _K12[i1])
    assert t[i1, lo] == pytest.approx(only_K1, rel=0.02)
    # K1 negligible: dot e = -K2 e^beta
    only_K2 = (delta ** (1 - beta) - E ** (1 - beta)) / ((beta - 1) * _K12[hi])
    assert t[lo, hi] == pytest.approx(only_K2, rel=0.05)
    assert np.all(np.diff(t, axis=0) < 0) and np.all(np.diff(t, axis=1) < 0)  # faster gains
    assert np.all(layer_time(delta, alpha, beta, delta) == 0.0)


def _grids():
    """A synthetic (k, g) grid: Ts falls and the effort rises with both gains."""
    kk, gg = np.meshgrid(_K, _G, indexing="ij")
    Ts = 1.0 / kk + 1.0 / gg
    K1, K2, s0, surf = surface_grid(0.2, 0.5, 2.0, 0.005)
    Te = 1.0 / K1 + 1.0 / K2
    return Ts, Te, s0, surf, (lambda s: kk + gg * s), gg


def test_under_a_pick_time_the_fallback_reaches_within_reach_max_at_the_least_effort():
    Ts, Te, s0, surf, effort, gain = _grids()
    pick = layer_time(0.2, 0.5, 2.0, 0.005)
    args = (Ts, Te, s0, surf, effort, gain, 2.0, 1e-3, 2.0, 1e9)
    _, smallest, (i, j, a, c) = screen_grid(0.0, *args, s_max=0.15, pick=pick, reach_max=0.3)
    assert s0[i, j] <= 0.15 and Ts[a, c] <= 0.3
    assert effort(s0[i, j])[a, c] == pytest.approx(effort(s0[i, j])[Ts <= 0.3].min())
    ok = s0 <= 0.15  # no quicker surface within the speed limit, with its own reaching
    assert pick[i, j] + Ts[a, c] <= pick[ok].min() + 0.3
    # a reach_max no gains meet: the surface's fastest reaching
    _, _, (_, _, a1, c1) = screen_grid(0.0, *args, s_max=0.15, pick=pick, reach_max=1e-6)
    assert Ts[a1, c1] == Ts.min()
    # without a pick time: Theorem 1's fastest point, the old rule
    _, smallest0, (i0, j0, a0, c0) = screen_grid(0.0, *args, s_max=0.15)
    assert smallest0 == smallest == pytest.approx(Ts[a0, c0] + Te[i0, j0])
    assert Ts[a0, c0] == Ts.min() and Ts[a, c] > Ts.min()


def _layer(law, E: float = 1.0) -> float:
    """The law's nominal sliding time from E to its layer [s], on a fine grid."""
    e = np.geomspace(law.delta, E, 4000)
    w = 1.0 / (float(np.max(law.K1)) * e ** law.alpha + float(np.max(law.K2)) * e ** law.beta)
    return float(np.sum(0.5 * (w[1:] + w[:-1]) * np.diff(e)))


def test_under_a_profile_a_failed_fastest_candidate_is_followed_by_the_gentle_one(monkeypatch):
    """su2020_2dof under a delay inside a rate limit: T_cert cannot meet 5 s, so the fallback
    verifies the fastest gains (the least T_cert) and, here every verification made to fail,
    then the gentle ones: no slower to their layer, reaching included, than the fastest's
    surface would be with a reaching of REACH_SHARE T."""
    from fixedtime_robot.design import fixed_time
    from fixedtime_robot.design.common import InfeasibleTargetError
    from fixedtime_robot.design.target import design
    from fixedtime_robot.sim.envelope import envelope_of
    from fixedtime_robot.sim.realism import Realism

    real, seen = fixed_time.verify_gains, []

    def failing(run, ctrl, T, E, **kw):
        law = ctrl
        while hasattr(law, "law"):
            law = law.law
        seen.append((T, law))
        return {**real(run, ctrl, T, E, **{**kw, "samples": 2}), "passed": False}

    monkeypatch.setattr(fixed_time, "verify_gains", failing)
    with pytest.raises(InfeasibleTargetError):
        design("su2020_2dof", 5.0, scenario="generic", law="fixed-tsmc-metric",
               realism=Realism(delay=1, encoder_counts=10000.0), verify_samples=10,
               bound_samples=512, envelope=envelope_of("urdf", 1000.0))
    candidates = [law for T, law in seen if T == 5.0]  # the others: the fastest, for longer
    assert len(candidates) >= 2 and len(candidates) % 2 == 0
    for fast, soft in zip(candidates[::2], candidates[1::2]):
        t_fast, t_soft = fast.convergence_time(), soft.convergence_time()
        assert t_fast.T <= t_soft.T  # by Theorem 1, the fastest
        assert (t_soft.Ts + _layer(soft)
                <= 1.01 * (max(t_fast.Ts, REACH_SHARE * 5.0) + _layer(fast)))
        same = (np.allclose(fast.K1, soft.K1) and np.allclose(fast.K2, soft.K2)
                and fast.beta == soft.beta and fast.kappa0 == soft.kappa0 and fast.k == soft.k)
        assert not same  # the same point is verified once
