"""000 eq. (25): positive-work efficiency against closed forms."""
import math

import numpy as np
import pytest

from modal_jump.core.efficiency import (
    EfficiencyMeter, efficiency, joint_power, motor_power, positive_work,
    positive_work_interval)


def test_sinusoid_positive_work_per_period_closed_form():
    # P = A sin(w t): int_0^T max(P, 0) = int_0^{pi/w} A sin = 2 A / w per period.
    # Trapezoid error on a smooth half-wave is O(h^2) ~ (w h)^2 / 12 relative.
    A, w = 3.0, 2.0 * math.pi * 2.5
    periods = 4
    t = np.linspace(0.0, periods * 2 * math.pi / w, 40001)
    p = A * np.sin(w * t)
    h = t[1] - t[0]
    W = positive_work(p, t)
    np.testing.assert_allclose(W, periods * 2 * A / w, rtol=(w * h) ** 2)
    # The scalar-step signature gives the same number.
    np.testing.assert_allclose(positive_work(p, h), W, rtol=1e-12)


def test_positive_and_negative_power_do_not_cancel():
    # Net work of a full sine period is 0; positive work is not.
    A, w = 1.0, 1.0
    t = np.linspace(0.0, 2 * math.pi, 20001)
    p = A * np.sin(w * t)
    assert abs(np.trapezoid(p, t)) < 1e-9
    np.testing.assert_allclose(positive_work(p, t), 2.0, rtol=1e-6)
    # Negating the signal changes nothing (symmetric), a pure negative signal gives 0.
    np.testing.assert_allclose(positive_work(-p, t), 2.0, rtol=1e-6)
    assert positive_work(-np.abs(p), t) == 0.0


def test_piecewise_linear_power_is_integrated_exactly_across_zero_crossings():
    # P goes 2 -> -2 over 1 s: the positive triangle is 0.5 * 0.5 s * 2 W = 0.5 J exactly,
    # where trapz(max(P, 0)) would give 1 J.
    np.testing.assert_allclose(positive_work([2.0, -2.0], [0.0, 1.0]), 0.5, rtol=1e-15)
    np.testing.assert_allclose(positive_work([-1.0, 3.0], 2.0), 2.0 * 9 / 8, rtol=1e-15)
    np.testing.assert_allclose(positive_work([0.0, 4.0, 0.0], 1.0), 4.0, rtol=1e-15)
    # Vectorised interval rule agrees with a scalar loop on random data.
    rng = np.random.default_rng(3)
    p0, p1, h = rng.normal(size=200), rng.normal(size=200), rng.uniform(0, 1, 200)
    ref = []
    for a, b, hh in zip(p0, p1, h):
        if a >= 0 and b >= 0:
            ref.append(0.5 * hh * (a + b))
        elif a <= 0 and b <= 0:
            ref.append(0.0)
        else:
            pp = max(a, b)
            ref.append(hh * pp * (pp / (abs(a) + abs(b))) / 2)  # base x height / 2
    np.testing.assert_allclose(positive_work_interval(p0, p1, h), ref, rtol=1e-13, atol=0)


def test_powers_are_dot_products_per_sample():
    rng = np.random.default_rng(0)
    dq, dth, tau = rng.normal(size=(3, 50, 2))
    np.testing.assert_allclose(joint_power(dq, tau), np.sum(dq * tau, axis=1), rtol=1e-14)
    np.testing.assert_allclose(motor_power(dth, tau), np.sum(dth * tau, axis=1), rtol=1e-14)
    with pytest.raises(ValueError, match='same'):
        joint_power(dq[:, :1], tau)
    with pytest.raises(ValueError, match='non-finite'):
        motor_power(np.full((2, 2), np.nan), tau[:2])


def test_linear_sea_oscillation_efficiency_closed_form():
    # Series-elastic joint, tau = k (theta - q).  Motor theta = a sin(wt), link
    # q = b sin(wt + phi).  P_j = dq tau, P_m = dtheta tau.  Check eta against a fine
    # independent quadrature of the same integrands (scipy-free: 1e6-point midpoint sums).
    k, a, b, w, phi = 2.0, 0.1, 0.3, 7.0, 0.4
    T = 2 * math.pi / w
    t = np.linspace(0.0, T, 20001)
    th, dth = a * np.sin(w * t), a * w * np.cos(w * t)
    q, dq = b * np.sin(w * t + phi), b * w * np.cos(w * t + phi)
    tau = k * (th - q)
    res = efficiency(joint_power(dq[:, None], tau[:, None]),
                     motor_power(dth[:, None], tau[:, None]), t)
    s = (np.arange(1_000_000) + 0.5) * T / 1_000_000
    tau_s = k * (a * np.sin(w * s) - b * np.sin(w * s + phi))
    wj = np.sum(np.maximum(b * w * np.cos(w * s + phi) * tau_s, 0)) * T / s.size
    wm = np.sum(np.maximum(a * w * np.cos(w * s) * tau_s, 0)) * T / s.size
    np.testing.assert_allclose(res.positive_joint_work, wj, rtol=1e-6)
    np.testing.assert_allclose(res.positive_motor_work, wm, rtol=1e-6)
    np.testing.assert_allclose(res.eta, wj / wm, rtol=2e-6)
    np.testing.assert_allclose(res.duration, T, rtol=1e-12)
    assert res.eta > 1.0  # resonant link amplitude > motor amplitude: springs pay back


def test_passive_spring_with_fixed_motor_gives_nan_not_inf():
    # Motors held: thetadot = 0 -> P_m = 0 -> W_m = 0 -> eta undefined -> nan (documented).
    t = np.linspace(0.0, 1.0, 1001)
    q = 0.2 * np.sin(6 * t)
    tau = 2.0 * (0.0 - q)
    res = efficiency(joint_power((1.2 * np.cos(6 * t))[:, None], tau[:, None]),
                     np.zeros_like(t), t)
    assert res.positive_motor_work == 0.0
    assert res.positive_joint_work > 0.0
    assert math.isnan(res.eta)


def test_bad_input_raises():
    with pytest.raises(ValueError, match='non-finite'):
        positive_work([0.0, np.inf], 0.1)
    with pytest.raises(ValueError, match='dt'):
        positive_work([0.0, 1.0], 0.0)
    with pytest.raises(ValueError, match='non-decreasing'):
        positive_work([0.0, 1.0, 2.0], [0.0, 1.0, 0.5])
    with pytest.raises(ValueError, match='one time per'):
        positive_work([0.0, 1.0], [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match='equal length'):
        efficiency([1.0, 2.0], [1.0], 0.1)


def test_meter_matches_batch_per_cycle_and_window():
    # Streaming figures equal the batch function on the same samples (same rule).
    rng = np.random.default_rng(7)
    dt = 1e-3
    t = np.arange(0, 3.0, dt)
    pj = np.sin(9 * t) + 0.3 * rng.normal(size=t.size)
    pm = 0.5 * np.sin(9 * t + 1.0) + 0.1
    meter = EfficiencyMeter(window=0.5)
    touchdowns = {1000, 1700, 2600}
    cycles = []
    for i in range(t.size):
        meter.add_power(t[i], pj[i], pm[i])
        if i in touchdowns:
            c = meter.mark_cycle(t[i])
            if c is not None:
                cycles.append((c, i))
    assert [c.index for c, _ in cycles] == [0, 1]
    for (c, i_end), i_start in zip(cycles, (1000, 1700)):
        ref = efficiency(pj[i_start:i_end + 1], pm[i_start:i_end + 1], t[i_start:i_end + 1])
        np.testing.assert_allclose(c.positive_joint_work, ref.positive_joint_work, rtol=1e-12)
        np.testing.assert_allclose(c.positive_motor_work, ref.positive_motor_work, rtol=1e-12)
        np.testing.assert_allclose(c.eta, ref.eta, rtol=1e-12)
        np.testing.assert_allclose(c.duration, t[i_end] - t[i_start], rtol=1e-12)
    win = meter.window_figures()
    n = int(round(0.5 / dt))
    ref = efficiency(pj[-n - 1:], pm[-n - 1:], t[-n - 1:])
    np.testing.assert_allclose(win.duration, 0.5, rtol=1e-9)
    np.testing.assert_allclose(win.positive_joint_work, ref.positive_joint_work, rtol=1e-9)
    np.testing.assert_allclose(win.eta, ref.eta, rtol=1e-9)


def test_meter_refuses_bad_samples_and_skips_gaps():
    m = EfficiencyMeter(window=1.0, max_gap=0.05)
    m.add_power(0.0, 1.0, 1.0)
    with pytest.raises(ValueError, match='non-finite'):
        m.add_power(0.001, math.nan, 1.0)
    with pytest.raises(ValueError, match='backwards'):
        m.add_power(-1.0, 1.0, 1.0)
    m.add_power(1.0, 1.0, 1.0)  # 1 s gap: not integrated
    assert m.gaps == 1 and m.window_figures().positive_joint_work == 0.0
    with pytest.raises(ValueError, match='window'):
        EfficiencyMeter(window=0.0)


def test_meter_tuple_samples_equal_array_samples():
    """The nodes' scalar path (tuples of floats) integrates the same powers as the array
    path: same products summed in joint order, so equal to rounding (1e-13 relative).
    """
    rng = np.random.default_rng(3)
    a = EfficiencyMeter(window=0.5, min_motor_work=1e-9, max_gap=0.1)
    b = EfficiencyMeter(window=0.5, min_motor_work=1e-9, max_gap=0.1)
    for k in range(2000):
        dq, dth, tau = rng.normal(size=(3, 4))
        a.add_sample(k * 1e-3, dq, dth, tau)
        b.add_sample(k * 1e-3, tuple(dq.tolist()), tuple(dth.tolist()), tuple(tau.tolist()))
        if k % 400 == 399:
            a.mark_cycle(k * 1e-3)
            b.mark_cycle(k * 1e-3)
    wa, wb = a.window_figures(), b.window_figures()
    assert wb.positive_joint_work == pytest.approx(wa.positive_joint_work, rel=1e-13)
    assert wb.positive_motor_work == pytest.approx(wa.positive_motor_work, rel=1e-13)
    assert b.last_cycle.eta == pytest.approx(a.last_cycle.eta, rel=1e-13)
    with pytest.raises(ValueError):
        b.add_sample(3.0, (1.0, 2.0), (1.0,), (1.0, 2.0))
    with pytest.raises(ValueError):
        b.add_sample(3.0, (math.nan,), (1.0,), (1.0,))
