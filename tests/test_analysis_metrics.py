"""Cycle metrics against analytic values."""

import numpy as np
import pytest

from juggle_analysis.metrics import activity_period_pct, interval_integral, mean_square, puck_energy, sync_index

T = np.arange(0, 3, 0.005)


def bump(t, t0, d):
    """A smooth stroke: a sin² velocity bump of duration d starting at t0."""
    s = (t - t0) / d
    return np.where((s >= 0) & (s <= 1), np.sin(np.pi * s) ** 2, 0.0)


def test_sync_index_analytic_profiles():
    v = 40 * bump(T, 0.2, 0.5) - 25 * bump(T, 1.0, 0.4)
    # in step: +1
    assert sync_index(T, v, 0.7 * v, 0.0, 2.0)[0] == pytest.approx(1.0, abs=1e-12)
    # mirrored: -1
    assert sync_index(T, v, -2 * v, 0.0, 2.0)[0] == pytest.approx(-1.0, abs=1e-12)
    # non-overlapping strokes: 0
    vl = 40 * bump(T, 0.1, 0.4)
    vr = 40 * bump(T, 0.6, 0.4)
    assert sync_index(T, vl, vr, 0.0, 1.2)[0] == pytest.approx(0.0, abs=1e-12)
    # quarter-period shift of a sinusoid over whole periods: 0; same sinusoid: 1
    w = 2 * np.pi / 0.8
    si = sync_index(T, np.sin(w * T), np.cos(w * T), 0.4, 2.0)[0]
    assert si == pytest.approx(0.0, abs=1e-3)


def test_interval_integral_subsample_bounds():
    f = 3 * T + 1
    a, b = np.array([0.1234, 1.0]), np.array([0.9871, 2.5])
    exact = 1.5 * (b**2 - a**2) + (b - a)
    assert np.allclose(interval_integral(T, f, a, b), exact, rtol=1e-12)
    f2 = f.copy()
    f2[100] = np.nan  # t = 0.5
    got = interval_integral(T, f2, a, b)
    assert np.isnan(got[0]) and np.isclose(got[1], exact[1])
    assert np.isnan(interval_integral(T, f, [-1.0], [0.5])[0])  # outside the record


def test_activity_period_and_mean_square():
    # velocity 10 deg/s on [0.5, 1.0), else 0 (acceleration 0): the arm moves 50 % of [0.5, 1.5]
    v = np.where((T >= 0.5) & (T < 1.0), 10.0, 0.0)
    a = np.zeros_like(T)
    assert activity_period_pct(T, v, a, 0.5, 1.5)[0] == pytest.approx(50.0, abs=0.6)
    # acceleration alone also counts (OR criterion)
    a2 = np.where((T >= 1.0) & (T < 1.25), 30.0, 0.0)
    assert activity_period_pct(T, v, a2, 0.5, 1.5)[0] == pytest.approx(75.0, abs=1.0)
    # thresholds are strict and configurable
    assert activity_period_pct(T, v, a, 0.5, 1.5, v_threshold_dps=10.0)[0] == pytest.approx(0.0, abs=0.6)
    w = 2 * np.pi
    assert mean_square(T, 20 * np.sin(w * T), 0.0, 2.0)[0] == pytest.approx(200.0, rel=1e-4)


def test_puck_energy():
    assert puck_energy(0.5, np.array([0.3, 0.4]), 2.0) == pytest.approx(1.0 + 0.125)
