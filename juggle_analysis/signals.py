"""Signal conditioning (§8.2.2, SPEC §4.3): zero-phase low-pass filtering that is
NaN-aware, and central-difference derivatives.

The thesis filtered head/eye signals at 48 Hz and the arm markers at 10 Hz with
"a zero-phased digital filter (autoregressive, forward and backward)". Here:
a Butterworth low-pass of order ``order`` in second-order sections, run forward
and backward (``scipy.signal.sosfiltfilt``); the effective order doubles and the
cut-off is the −6 dB point (−3 dB of each pass).

Missing data (NaN): gaps of at most ``max_gap_samples`` consecutive samples are
bridged by cubic Hermite interpolation (end slopes from the neighbouring samples)
before filtering and set back to NaN after;
longer gaps split the signal into segments that are filtered separately (no
filter ever runs across a long gap). Segments too short for the filter's
default padding use a shorter padding; segments shorter than
``min_segment_samples`` are set to NaN (not left unfiltered).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import signal as _sig

__all__ = [
    "butter_sos",
    "sosfiltfilt_fast",
    "lowpass_zero_phase",
    "central_difference",
    "second_difference",
    "nan_runs",
]


@lru_cache(maxsize=64)
def _butter_sos_cached(order: int, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    return _sig.butter(order, cutoff_hz, btype="low", fs=rate_hz, output="sos")


@lru_cache(maxsize=64)
def _sos_zi_cached(key: bytes, n_sections: int) -> np.ndarray:
    return _sig.sosfilt_zi(np.frombuffer(key).reshape(n_sections, 6))


def sosfiltfilt_fast(sos: np.ndarray, x: np.ndarray, padlen: int) -> np.ndarray:
    """Forward–backward ``sosfilt`` along axis 0 with odd extension of ``padlen`` samples —
    the same computation as ``scipy.signal.sosfiltfilt(sos, x, axis=0, padlen=padlen)``
    (tested equal), with the initial-condition matrix cached (segments are many and short)."""
    zi = _sos_zi_cached(np.ascontiguousarray(sos).tobytes(), sos.shape[0])
    zi = zi.reshape(zi.shape + (1,) * (x.ndim - 1))
    if padlen > 0:
        left = 2 * x[0] - x[padlen:0:-1]
        right = 2 * x[-1] - x[-2 : -padlen - 2 : -1]
        ext = np.concatenate([left, x, right], axis=0)
    else:
        ext = x
    y, _ = _sig.sosfilt(sos, ext, axis=0, zi=zi * ext[0])
    y = y[::-1]
    y, _ = _sig.sosfilt(sos, y, axis=0, zi=zi * y[0])
    y = y[::-1]
    return y[padlen : ext.shape[0] - padlen] if padlen > 0 else y


def butter_sos(order: int, cutoff_hz: float, rate_hz: float) -> np.ndarray:
    """Butterworth low-pass in second-order sections; ValueError if the cut-off is not below Nyquist."""
    if not (cutoff_hz > 0):
        raise ValueError(f"cut-off must be positive, got {cutoff_hz} Hz")
    if cutoff_hz >= 0.5 * rate_hz:
        raise ValueError(
            f"cut-off {cutoff_hz} Hz is not below the Nyquist frequency {0.5 * rate_hz} Hz "
            f"of a {rate_hz} Hz signal; configure a lower cut-off"
        )
    if int(order) < 1:
        raise ValueError(f"filter order must be >= 1, got {order}")
    return _butter_sos_cached(int(order), float(cutoff_hz), float(rate_hz))


def nan_runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start and stop (exclusive) indices of the runs of True in a 1-D boolean mask."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def _filter_group(X: np.ndarray, sos: np.ndarray, max_gap: int, min_seg: int) -> np.ndarray:
    """Filter columns (N, k) that share one NaN pattern (see module docstring)."""
    N = X.shape[0]
    nan = ~np.isfinite(X[:, 0])
    out = np.full_like(X, np.nan)
    if nan.all():
        return out
    starts, stops = nan_runs(nan)
    Y = X.copy()
    long_gap = np.zeros(N, dtype=bool)
    for s, e in zip(starts, stops, strict=True):
        if s > 0 and e < N and (e - s) <= max_gap:
            # cubic Hermite bridge between the neighbours of the gap, with their one-sided
            # slopes (a linear bridge would put kinks, i.e. acceleration spikes, at its ends)
            h = e - s + 1.0
            x0, x1 = X[s - 1], X[e]
            v0 = X[s - 1] - X[s - 2] if s >= 2 and np.isfinite(X[s - 2, 0]) else (x1 - x0) / h
            v1 = X[e + 1] - X[e] if e + 1 < N and np.isfinite(X[e + 1, 0]) else (x1 - x0) / h
            u = ((np.arange(s, e) - (s - 1)) / h)[:, None]
            h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
            Y[s:e] = h00 * x0 + h10 * h * v0 + h01 * x1 + h11 * h * v1
        else:
            long_gap[s:e] = True
    seg_s, seg_e = nan_runs(~long_gap)
    padlen_default = 3 * (2 * sos.shape[0] + 1)
    for s, e in zip(seg_s, seg_e, strict=True):
        n = e - s
        if n < min_seg:
            continue
        out[s:e] = sosfiltfilt_fast(sos, Y[s:e], min(padlen_default, n - 1))
    out[nan] = np.nan
    return out


def lowpass_zero_phase(
    x: np.ndarray,
    rate_hz: float,
    cutoff_hz: float | None,
    order: int = 4,
    max_gap_samples: int = 10,
    min_segment_samples: int = 8,
) -> np.ndarray:
    """Zero-phase low-pass along axis 0 (time), NaN-aware (module docstring).

    x : (N,) or (N, ...) array. ``cutoff_hz=None`` returns a copy unfiltered.
    Columns are grouped by their NaN pattern (e.g. the x, y, z of one marker) and each group is
    filtered in one vectorised call per segment.
    """
    x = np.asarray(x, dtype=float)
    if cutoff_hz is None:
        return x.copy()
    sos = butter_sos(order, cutoff_hz, rate_hz)
    shape = x.shape
    X = x.reshape(shape[0], -1)
    out = np.empty_like(X)
    finite = np.isfinite(X)
    groups: dict = {}
    for j in range(X.shape[1]):
        groups.setdefault(finite[:, j].tobytes(), []).append(j)
    for cols in groups.values():
        out[:, cols] = _filter_group(X[:, cols], sos, int(max_gap_samples), int(min_segment_samples))
    return out.reshape(shape)


def central_difference(x: np.ndarray, dt: float) -> np.ndarray:
    """First derivative along axis 0 by central differences (x[i+1] − x[i−1]) / 2dt.

    One-sided differences at the two ends; NaN propagates to neighbours.
    """
    x = np.asarray(x, dtype=float)
    d = np.empty_like(x)
    if x.shape[0] < 2:
        d[...] = np.nan
        return d
    d[1:-1] = (x[2:] - x[:-2]) / (2.0 * dt)
    d[0] = (x[1] - x[0]) / dt
    d[-1] = (x[-1] - x[-2]) / dt
    return d


def second_difference(x: np.ndarray, dt: float) -> np.ndarray:
    """Second derivative along axis 0 by the central difference (x[i+1] − 2x[i] + x[i−1]) / dt².

    The end values repeat their neighbours'; NaN propagates.
    """
    x = np.asarray(x, dtype=float)
    d = np.empty_like(x)
    if x.shape[0] < 3:
        d[...] = np.nan
        return d
    d[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) / (dt * dt)
    d[0] = d[1]
    d[-1] = d[-2]
    return d
