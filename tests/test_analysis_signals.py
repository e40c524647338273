"""Filtering and differentiation (SPEC §4.3), against analytic signals."""

import numpy as np
import pytest
from scipy import signal

from juggle_analysis.signals import butter_sos, central_difference, lowpass_zero_phase, second_difference

FS = 200.0


def phase_at(x, t, f):
    """Phase of the f-Hz component of x by projection (rad)."""
    z = np.sum(x * np.exp(-2j * np.pi * f * t))
    return np.angle(z)


def test_zero_phase_delayed_sinusoid_keeps_its_phase():
    t = np.arange(0, 4, 1 / FS)
    for f, cut in ((3.0, 10.0), (20.0, 48.0), (8.0, 10.0)):
        x = np.sin(2 * np.pi * f * (t - 0.0123))
        y = lowpass_zero_phase(x, FS, cut)
        core = slice(100, -100)
        assert abs(phase_at(y[core], t[core], f) - phase_at(x[core], t[core], f)) < 1e-3
        # and a one-pass filter of the same design does shift it (the test can fail)
        one = signal.sosfilt(butter_sos(4, cut, FS), x)
        assert abs(phase_at(one[core], t[core], f) - phase_at(x[core], t[core], f)) > 0.05


def test_magnitude_response():
    t = np.arange(0, 10, 1 / FS)
    core = slice(300, -300)

    def amp(y):
        return np.sqrt(2 * np.mean(y[core] ** 2))

    # cut-off: each Butterworth pass is -3 dB, forward-backward -6 dB (gain 0.5)
    y = lowpass_zero_phase(np.sin(2 * np.pi * 10 * t), FS, 10.0)
    assert amp(y) == pytest.approx(0.5, abs=0.01)
    y = lowpass_zero_phase(np.sin(2 * np.pi * 2 * t), FS, 10.0)
    assert amp(y) == pytest.approx(1.0, abs=1e-3)
    y = lowpass_zero_phase(np.sin(2 * np.pi * 40 * t), FS, 10.0)
    assert amp(y) < 1e-4


def test_short_gaps_bridged_and_restored_long_gaps_not_crossed():
    t = np.arange(0, 6, 1 / FS)
    x = np.sin(2 * np.pi * 1.0 * t)
    x[300:305] = np.nan  # 5 samples: bridged
    x[600:700] = np.nan  # 100 samples: a long gap
    x[700:] += 5.0  # a step hidden in the long gap
    y = lowpass_zero_phase(x, FS, 10.0, max_gap_samples=10)
    assert np.array_equal(np.isnan(y), np.isnan(x))
    ref = np.sin(2 * np.pi * 1.0 * t)
    assert np.nanmax(np.abs(y[250:350] - ref[250:350])) < 1e-3  # bridged gap: no artefact
    # each side of the long gap is filtered on its own: nothing leaks across it
    assert np.allclose(y[:600], lowpass_zero_phase(x[:600], FS, 10.0), equal_nan=True, atol=1e-12)
    assert np.allclose(y[700:], lowpass_zero_phase(x[700:], FS, 10.0), atol=1e-12)
    # multi-column input: NaN columns and full columns together
    X = np.stack([x, ref], 1)
    Y = lowpass_zero_phase(X, FS, 10.0, max_gap_samples=10)
    assert np.allclose(Y[:, 0], y, equal_nan=True)
    assert np.allclose(Y[:, 1], lowpass_zero_phase(ref, FS, 10.0))


def test_unfiltered_and_bad_cutoffs():
    x = np.random.default_rng(0).standard_normal(100)
    assert np.array_equal(lowpass_zero_phase(x, FS, None), x)
    with pytest.raises(ValueError, match="Nyquist"):
        lowpass_zero_phase(x, FS, 100.0)
    with pytest.raises(ValueError, match="positive"):
        lowpass_zero_phase(x, FS, -1.0)


def test_central_differences_against_analytic_derivatives():
    dt = 1 / FS
    t = np.arange(0, 2, dt)
    w = 2 * np.pi * 1.5
    x = np.sin(w * t)
    v = central_difference(x, dt)
    a = second_difference(x, dt)
    # truncation error of the 3-point formulas: w^3 dt^2 / 6 and w^4 dt^2 / 12
    assert np.max(np.abs(v[1:-1] - w * np.cos(w * t[1:-1]))) <= w**3 * dt**2 / 6 * 1.01
    assert np.max(np.abs(a[1:-1] + w**2 * np.sin(w * t[1:-1]))) <= w**4 * dt**2 / 12 * 1.01
    # exact for a parabola
    p = 3 + 2 * t - 0.5 * 2.1233 * t**2
    assert np.allclose(central_difference(p, dt)[1:-1], 2 - 2.1233 * t[1:-1])
    assert np.allclose(second_difference(p, dt), -2.1233)
    # vector-valued along axis 0
    X = np.stack([x, p], 1)
    assert np.allclose(central_difference(X, dt)[:, 0], v)


def test_fast_filtfilt_equals_scipy():
    from juggle_analysis.signals import sosfiltfilt_fast

    rng = np.random.default_rng(3)
    sos = butter_sos(4, 10.0, FS)
    for n, pad in ((500, 27), (20, 19), (9, 8)):
        x = rng.standard_normal((n, 3))
        assert np.allclose(sosfiltfilt_fast(sos, x, pad), signal.sosfiltfilt(sos, x, axis=0, padlen=pad), atol=1e-12)
