"""Command filter (fc.laws.command_filter): linear response vs scipy, derivative consistency, limits."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import signal

from fc.laws.command_filter import FilterState, command_filter_step, sqrt_controller

DT = 1e-3
fin = lambda lo, hi: st.floats(lo, hi, allow_nan=False, allow_infinity=False)  # noqa: E731


def run(target, wn, n, dt=DT, x0=0.0, **kw):
    s = FilterState(x0)
    vals, rates, accs = [s.value], [s.rate], [s.accel]
    for _ in range(n):
        s = command_filter_step(s, target, wn, dt, **kw)
        vals.append(s.value)
        rates.append(s.rate)
        accs.append(s.accel)
    return np.array(vals), np.array(rates), np.array(accs)


def scipy_step(wn, zeta, step, t, x0=0.0):
    den = [1.0, 2 * zeta * wn, wn * wn]
    _, y, _ = signal.lsim(signal.lti([wn * wn], den), np.full_like(t, step - x0), t)
    _, yd, _ = signal.lsim(signal.lti([wn * wn, 0.0], den), np.full_like(t, step - x0), t)
    return x0 + y, yd


@pytest.mark.parametrize("wn", [2.0, 4.0, 25.0])
@pytest.mark.parametrize("zeta", [1.0, 0.7])
@pytest.mark.parametrize("x0,step", [(0.0, 1.0), (2.0, -3.0)])
def test_unlimited_step_response_matches_scipy(wn, zeta, x0, step):
    n = 2000  # 2 s
    t = np.arange(n + 1) * DT
    vals, rates, _ = run(step, wn, n, zeta=zeta, x0=x0)
    y, yd = scipy_step(wn, zeta, step, t, x0)
    span = abs(step - x0)
    assert np.max(np.abs(vals - y)) <= 1e-2 * span
    assert np.max(np.abs(rates - yd)) <= 1.5e-2 * np.max(np.abs(yd))


def test_discretisation_error_is_first_order():
    t_end, wn = 2.0, 25.0
    errs = []
    for dt in (1e-3, 5e-4):
        n = int(round(t_end / dt))
        t = np.arange(n + 1) * dt
        vals, _, _ = run(1.0, wn, n, dt=dt)
        y, _ = scipy_step(wn, 1.0, 1.0, t)
        errs.append(np.max(np.abs(vals - y)))
    assert 0.4 < errs[1] / errs[0] < 0.6


def test_outputs_are_consistent_derivatives():
    vals, rates, accs = run(1.0, 10.0, 2000, zeta=0.8)
    # semi-implicit Euler: value_{k+1} = value_k + rate_{k+1}·dt, rate_{k+1} = rate_k + accel_{k+1}·dt
    np.testing.assert_allclose(np.diff(vals) / DT, rates[1:], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(np.diff(rates) / DT, accs[1:], rtol=1e-9, atol=1e-6)
    # and the accel is the linear filter's ωn²·(target - x) - 2ζωn·ẋ at the previous state
    expected = 100.0 * (1.0 - vals[:-1]) - 2 * 0.8 * 10.0 * rates[:-1]
    np.testing.assert_allclose(accs[1:], expected, rtol=1e-12, atol=1e-9)


def test_at_rest_on_target_stays():
    s = command_filter_step(FilterState(1.5), 1.5, 25.0, DT)
    assert (s.value, s.rate, s.accel) == (1.5, 0.0, 0.0)
    ref = s.as_reference()
    assert (ref.value, ref.rate, ref.accel) == (1.5, 0.0, 0.0)


def test_sqrt_controller_shape():
    k, a = 2.0, 8.0
    lin = a / k ** 2                                   # 2.0
    assert sqrt_controller(1.0, k, a) == pytest.approx(2.0)
    assert sqrt_controller(-1.0, k, a) == pytest.approx(-2.0)
    assert sqrt_controller(5.0, k, a) == pytest.approx(math.sqrt(2 * a * (5.0 - lin / 2)))
    assert sqrt_controller(-5.0, k, a) == pytest.approx(-math.sqrt(2 * a * (5.0 - lin / 2)))
    # continuous at the junction
    assert sqrt_controller(lin + 1e-9, k, a) == pytest.approx(sqrt_controller(lin, k, a), abs=1e-6)
    assert sqrt_controller(5.0, k, math.inf) == 10.0


@settings(max_examples=25, deadline=None)
@given(step=fin(-10, 10).filter(lambda s: abs(s) > 1e-3), wn=fin(2, 40), a_lim=fin(0.5, 50))
def test_accel_limit_respected_and_target_reached(step, wn, a_lim):
    # travel: accelerate at a until the braking curve (built at a/2) is met, at a third of
    # the step, then brake at a/2: sqrt(6·|step|/a) in all; then a linear tail of ~2/ωn
    t_end = math.sqrt(6.0 * abs(step) / a_lim) + 30.0 / wn + 1.0
    vals, rates, accs = run(step, wn, int(t_end / DT), accel_limit=a_lim)
    assert np.max(np.abs(accs)) <= a_lim * (1 + 1e-12)
    assert vals[-1] == pytest.approx(step, abs=1e-4 * abs(step) + 1e-9)
    assert abs(rates[-1]) <= 1e-3 * abs(step) + 1e-9


def test_accel_limited_filter_does_not_overshoot():
    worst = 0.0
    for wn in (4.0, 25.0):
        for a_lim in (0.5, 2.0, 10.0, 100.0):
            for step in (0.1, 1.0, 5.0):
                vals, _, _ = run(step, wn, 15000, accel_limit=a_lim)
                worst = max(worst, (vals.max() - step) / step)
    assert worst <= 0.01, f"overshoot {100 * worst:.2f} % of the step"


@settings(max_examples=25, deadline=None)
@given(step=fin(-10, 10), wn=fin(1, 60), r_lim=fin(0.05, 5), zeta=fin(0.6, 1.5))
def test_rate_limit_respected(step, wn, r_lim, zeta):
    _, rates, _ = run(step, wn, 3000, rate_limit=r_lim, zeta=zeta)
    assert np.max(np.abs(rates)) <= r_lim * (1 + 1e-12)


def test_rate_limit_is_reached_on_a_large_step():
    vals, rates, _ = run(10.0, 10.0, 3000, rate_limit=1.0)
    assert np.max(rates) == pytest.approx(1.0, rel=1e-6)
    # in cruise the value moves at the limit rate
    assert vals[2000] - vals[1000] == pytest.approx(1.0, rel=1e-6)
