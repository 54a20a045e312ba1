"""The nonlinear functions (13)-(19)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fixedtime_robot.controllers.functions import f_alpha, h_beta, s_alpha, sig

alphas = st.floats(0.05, 0.95)
deltas = st.floats(1e-3, 1.0)


@settings(max_examples=200, deadline=None)
@given(alpha=alphas, delta=deltas)
def test_s_alpha_is_continuous_at_plus_and_minus_delta(alpha, delta):
    eps = 1e-10 * delta
    for x in (delta, -delta):
        left, right = s_alpha(x - eps, alpha, delta), s_alpha(x + eps, alpha, delta)
        assert abs(left - right) < 1e-6 * max(1.0, abs(left))
        assert s_alpha(x, alpha, delta) == pytest.approx(np.sign(x) * delta**alpha)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-100, 100), alpha=alphas, delta=deltas)
def test_s_alpha_is_odd(x, alpha, delta):
    assert s_alpha(-x, alpha, delta) == pytest.approx(-s_alpha(x, alpha, delta), abs=1e-15)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-50, 50), alpha=alphas, delta=deltas)
def test_f_alpha_is_the_numerical_derivative_of_s_alpha_away_from_delta(x, alpha, delta):
    h = 1e-6 * max(delta, 1e-3)
    if abs(abs(x) - delta) < 10 * h or abs(x) < 10 * h:
        return
    numeric = (s_alpha(x + h, alpha, delta) - s_alpha(x - h, alpha, delta)) / (2 * h)
    assert f_alpha(x, alpha, delta) == pytest.approx(numeric, rel=1e-4, abs=1e-8)


@settings(max_examples=100, deadline=None)
@given(x=st.floats(-1e3, 1e3), alpha=alphas, delta=deltas)
def test_f_alpha_is_bounded_by_delta_to_the_alpha_minus_one(x, alpha, delta):
    assert 0 < f_alpha(x, alpha, delta) <= delta ** (alpha - 1) * (1 + 1e-12)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-1e3, 1e3), beta=st.floats(1.0, 3.0))
def test_sig_is_odd(x, beta):
    assert sig(-x, beta) == pytest.approx(-sig(x, beta))


@settings(max_examples=200, deadline=None)
@given(x=st.floats(1e-3, 1e2), lam=st.floats(0.1, 10.0), beta=st.floats(1.0, 3.0))
def test_sig_power_law_holds(x, lam, beta):
    # sig^b(l x) = l^b sig^b(x) for l > 0, and sig^b(x) sig^(1/b)... reduces to |x|^b sgn x
    assert sig(lam * x, beta) == pytest.approx(lam**beta * sig(x, beta), rel=1e-12)
    assert sig(sig(x, beta), 1.0 / beta) == pytest.approx(x, rel=1e-12)


def test_h_beta_is_sig_derivative_over_beta():
    x = np.linspace(0.1, 3.0, 50)
    beta, h = 1.7, 1e-6
    numeric = (sig(x + h, beta) - sig(x - h, beta)) / (2 * h)
    np.testing.assert_allclose(beta * h_beta(x, beta), numeric, rtol=1e-6)


def test_functions_act_elementwise_without_mutating_input():
    x = np.array([[-2.0, -0.001, 0.0], [0.001, 0.5, 3.0]])
    before = x.copy()
    out = s_alpha(x, 0.5, 0.01)
    assert out.shape == x.shape
    np.testing.assert_array_equal(x, before)
    assert out[0, 2] == 0.0 and sig(0.0, 1.5) == 0.0


@settings(max_examples=100, deadline=None)
@given(x=st.lists(st.floats(-50, 50), min_size=1, max_size=8), alpha=alphas, delta=deltas)
def test_the_one_pass_form_equals_s_alpha_and_f_alpha(x, alpha, delta):
    from fixedtime_robot.controllers.functions import s_and_f_alpha

    s, f = s_and_f_alpha(np.array(x), alpha, delta)
    np.testing.assert_allclose(s, s_alpha(np.array(x), alpha, delta), rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(f, f_alpha(np.array(x), alpha, delta), rtol=1e-12)
