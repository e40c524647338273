"""Per-cycle metrics (§8.2.2, §8.3; SPEC §4.7): synchronisation index, activity
period, mean squared arm velocity, puck energy, fractions of an interval.

All interval functions take sampled signals on a time grid ``t`` and arrays of
interval bounds ``t0``, ``t1`` (seconds, vectorised over intervals). Integrals
integrate the piecewise-linear interpolant of the samples exactly (the
trapezoidal rule, with sub-sample interval bounds honoured). An interval containing a NaN sample gives NaN.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "cumulative_trapezoid",
    "interval_integral",
    "interval_mean",
    "interval_fraction",
    "sync_index",
    "activity_mask",
    "activity_period_pct",
    "mean_square",
    "puck_energy",
]


def cumulative_trapezoid(t: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Running integral of ``f`` over ``t`` by the trapezoidal rule, starting at 0.

    Parameters
    ----------
    t : (N,) ndarray
        Sample times (s), increasing.
    f : (N,) ndarray
        Samples of the integrand.

    Returns
    -------
    (N,) ndarray
        c[i] = ∫_{t[0]}^{t[i]} f dt of the piecewise-linear interpolant (units of f times s); the
        same values as ``scipy.integrate.cumulative_trapezoid(f, t, initial=0)``.
    """
    c = np.empty_like(f, dtype=float)
    c[0] = 0.0
    c[1:] = np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))
    return c


def interval_integral(t, f, t0, t1):
    """∫_{t0}^{t1} f dt for each interval (trapezoid, see module docstring); NaN if f is NaN inside."""
    t = np.asarray(t, dtype=float)
    f = np.asarray(f, dtype=float)
    t0 = np.atleast_1d(np.asarray(t0, dtype=float))
    t1 = np.atleast_1d(np.asarray(t1, dtype=float))
    bad = ~np.isfinite(f)
    c = cumulative_trapezoid(t, np.where(bad, 0.0, f))
    cb = np.concatenate([[0], np.cumsum(bad)])
    fz = np.where(bad, 0.0, f)

    def running(x):
        # integral from t[0] to x of the piecewise-linear interpolant of f (exact)
        i = np.clip(np.searchsorted(t, x, side="right") - 1, 0, t.size - 2)
        h = t[i + 1] - t[i]
        u = x - t[i]
        slope = (fz[i + 1] - fz[i]) / h
        return c[i] + fz[i] * u + 0.5 * slope * u * u

    out = running(np.where(np.isfinite(t1), t1, t[0])) - running(np.where(np.isfinite(t0), t0, t[0]))
    # samples that influence [t0, t1]: from the one at/before t0 to the one at/after t1
    i0 = np.clip(np.searchsorted(t, t0, side="right") - 1, 0, t.size - 1)
    i1 = np.clip(np.searchsorted(t, t1, side="left"), 0, t.size - 1)
    nbad = cb[i1 + 1] - cb[i0]
    invalid = (nbad > 0) | ~np.isfinite(t0) | ~np.isfinite(t1) | (t0 < t[0]) | (t1 > t[-1]) | (t1 < t0)
    return np.where(invalid, np.nan, out)


def interval_mean(t, f, t0, t1):
    """Time average of f over each interval."""
    t0 = np.asarray(t0, dtype=float)
    t1 = np.asarray(t1, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        return interval_integral(t, f, t0, t1) / (t1 - t0)


def interval_fraction(t, mask, t0, t1):
    """Fraction of each interval during which a boolean signal is True (float mask; NaN = unknown)."""
    return interval_mean(t, np.asarray(mask, dtype=float), t0, t1)


def sync_index(t, v_left, v_right, t0, t1):
    """Synchronisation index cos φ̂ = ∫v_r·v_l / sqrt(∫v_r² ∫v_l²) over [t0, t1] (§8.2.2).

    +1 for identical (same-sign) velocity profiles, 0 for non-overlapping
    strokes, −1 for mirrored ones. NaN when either arm is perfectly still.
    """
    num = interval_integral(t, np.asarray(v_left) * np.asarray(v_right), t0, t1)
    dl = interval_integral(t, np.asarray(v_left) ** 2, t0, t1)
    dr = interval_integral(t, np.asarray(v_right) ** 2, t0, t1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return num / np.sqrt(dl * dr)


def activity_mask(v_dps, a_dps2, v_threshold_dps=5.0, a_threshold_dps2=20.0, min_burst_samples=0):
    """Arm moving (§8.2.2): |v| > 5 °/s OR |a| > 20 °/s² (thresholds configurable). NaN where unknown.

    ``min_burst_samples`` > 0: active runs shorter than that many samples are set to rest (they
    are noise: a real stroke lasts far longer); 0 applies the thesis criterion sample by sample.
    """
    v = np.asarray(v_dps, dtype=float)
    a = np.asarray(a_dps2, dtype=float)
    active = (np.abs(v) > v_threshold_dps) | (np.abs(a) > a_threshold_dps2)
    if min_burst_samples > 0:
        d = np.diff(np.concatenate([[0], active.astype(np.int8), [0]]))
        starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
        short = (stops - starts) < min_burst_samples
        for s0, e0 in zip(starts[short], stops[short], strict=True):
            active[s0:e0] = False
    m = active.astype(float)
    m[~(np.isfinite(v) & np.isfinite(a))] = np.nan
    return m


def activity_period_pct(t, v_dps, a_dps2, t0, t1, v_threshold_dps=5.0, a_threshold_dps2=20.0, min_burst_samples=0):
    """Activity period (%) of an arm over [t0, t1] (§8.2.2; the cycle t_{k−2}…t_k)."""
    return 100.0 * interval_fraction(
        t, activity_mask(v_dps, a_dps2, v_threshold_dps, a_threshold_dps2, min_burst_samples), t0, t1
    )


def mean_square(t, v, t0, t1):
    """Mean of v² over each interval (Fig. 8.6 energy-expense proxy, units of v²)."""
    return interval_mean(t, np.asarray(v, dtype=float) ** 2, t0, t1)


def puck_energy(y_m, v_xy_m_s, g_eff):
    """Puck mechanical energy per unit mass g_eff·y + ½|v|² (m²/s², reference y = 0; SPEC §4.7)."""
    v = np.asarray(v_xy_m_s, dtype=float)
    return g_eff * np.asarray(y_m, dtype=float) + 0.5 * np.sum(v * v, axis=-1)
