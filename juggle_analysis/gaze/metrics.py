"""Gaze metrics of the juggling flights (thesis §8.3.3; SPEC §4.7 columns).

For the flight k−1 → k (indexed by the impact k that ends it), from the
combined (cyclopean) line of sight of :func:`compute_gaze`:

* ``gaze_error_lt5_frac``: fraction of the flight's samples with a valid gaze
  in which the angle between the line of sight and the vector from the
  cyclopean eye to the puck (C.16, C.21) is below ``threshold_deg`` (5°).
  NaN when fewer than half the flight's samples have a valid gaze.
* ``pursuit_gain_mid``: in the middle fifth of the flight, the gain of the
  gaze angular velocity on the puck's angular velocity, both seen from the
  cyclopean eye in the ground-fixed frame centred on the eye (the subject's
  frame): ω = u × du/dt for the unit gaze and eye→puck directions u
  (Savitzky–Golay derivative over ``derivative_window_s``).  The gain is the
  projection Σ ω_g·ω_t / Σ |ω_t|² (least-squares slope through the origin of
  the gaze velocity on the target velocity, 3-D).  Saccade samples
  (|ω_g − ω_t| > ``saccade_dps``, dilated by 20 ms) are removed first
  ("desaccaded" pursuit gain).  NaN when under half the window remains.
* ``eyes_closed_frac``: fraction of the flight's samples with no valid pupil in
  either eye.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import geometry as geo
from .calibration import _dilate

__all__ = ["flight_gaze_metrics", "gaze_puck_angle", "angular_velocity"]


def _sg_deriv_vec(u, dt, window):
    from scipy.signal import savgol_coeffs

    w = max(5, window | 1)
    c = savgol_coeffs(w, 2, deriv=1, delta=dt, use="conv")
    out = np.empty_like(u)
    bad = ~np.isfinite(u).all(axis=1)
    uf = np.where(bad[:, None], 0.0, u)
    for j in range(u.shape[1]):
        out[:, j] = np.convolve(uf[:, j], c, mode="same")
    badd = np.convolve(bad.astype(float), np.ones(w), mode="same") > 0
    out[badd] = np.nan
    return out


def angular_velocity(u, time_s, window_s=0.03) -> np.ndarray:
    """Angular velocity ω = u × du/dt (rad/s, (N, 3)) of unit directions u sampled uniformly."""
    t = np.asarray(time_s, float)
    dt = float(np.median(np.diff(t)))
    u = geo.unit(u)
    du = _sg_deriv_vec(u, dt, int(round(window_s / dt)))
    return np.cross(u, du)


def gaze_puck_angle(gaze_df: pd.DataFrame, puck_xyz_table) -> np.ndarray:
    """Angle (deg) between the cyclopean line of sight and eye → puck, per sample."""
    g = gaze_df[["cyc_tx", "cyc_ty", "cyc_tz"]].to_numpy()
    e = gaze_df[["cyc_ex", "cyc_ey", "cyc_ez"]].to_numpy()
    return np.rad2deg(geo.angle_between(g, np.asarray(puck_xyz_table, float) - e))


def flight_gaze_metrics(
    time_s,
    gaze_df: pd.DataFrame,
    puck_xyz_table,
    impact_times_s,
    *,
    threshold_deg=5.0,
    derivative_window_s=0.03,
    saccade_dps=50.0,
    mid_fraction=0.2,
) -> pd.DataFrame:
    """One row per flight k−1 → k, indexed by ``impact_index`` k (1 … K−1; impacts numbered 0…K−1).

    Parameters: ``time_s`` (N,) sample times (s, same clock as the impact
    times); ``gaze_df`` from :func:`compute_gaze`; ``puck_xyz_table`` (N, 3)
    puck centre (table frame, m); ``impact_times_s`` (K,) sorted.
    Columns: flight_start_s, flight_end_s, gaze_error_lt5_frac, pursuit_gain_mid,
    eyes_closed_frac.
    """
    t = np.asarray(time_s, float)
    puck = np.asarray(puck_xyz_table, float)
    imp = np.asarray(impact_times_s, float)
    if len(gaze_df) != t.size or puck.shape != (t.size, 3):
        raise ValueError("time_s, gaze_df and puck_xyz_table must have one row per sample")
    if imp.size and np.any(np.diff(imp) <= 0):
        raise ValueError("impact_times_s must be strictly increasing")
    ang = gaze_puck_angle(gaze_df, puck)
    g = gaze_df[["cyc_tx", "cyc_ty", "cyc_tz"]].to_numpy()
    e = gaze_df[["cyc_ex", "cyc_ey", "cyc_ez"]].to_numpy()
    wg = angular_velocity(g, t, derivative_window_s)
    wt = angular_velocity(puck - e, t, derivative_window_s)
    dt = float(np.median(np.diff(t)))
    sacc = np.rad2deg(np.linalg.norm(wg - wt, axis=1)) > saccade_dps
    sacc = _dilate(sacc, int(round(0.02 / dt)))
    closed = gaze_df["eyes_closed"].to_numpy(bool)
    if np.any(np.diff(t) <= 0):
        raise ValueError("time_s must be strictly increasing")
    fin = np.isfinite(ang)
    wok = np.isfinite(wg).all(axis=1) & np.isfinite(wt).all(axis=1) & ~sacc
    dotp = np.where(wok, np.sum(wg * wt, axis=1), 0.0)
    tt = np.where(wok, np.sum(wt * wt, axis=1), 0.0)
    # cumulative sums give every flight's sums in O(1)
    c_n_fin = np.concatenate([[0], np.cumsum(fin)])
    c_lt = np.concatenate([[0], np.cumsum(fin & (np.where(fin, ang, np.inf) < threshold_deg))])
    c_closed = np.concatenate([[0], np.cumsum(closed)])
    c_ok = np.concatenate([[0], np.cumsum(wok)])
    c_dot = np.concatenate([[0], np.cumsum(dotp)])
    c_tt = np.concatenate([[0], np.cumsum(tt)])
    rows = []
    for k in range(1, imp.size):
        t0, t1 = imp[k - 1], imp[k]
        i0, i1 = np.searchsorted(t, [t0, t1], side="left")  # samples t0 <= t < t1
        nm = int(i1 - i0)
        r = dict(
            impact_index=k,
            flight_start_s=t0,
            flight_end_s=t1,
            gaze_error_lt5_frac=np.nan,
            pursuit_gain_mid=np.nan,
            eyes_closed_frac=np.nan,
        )
        if nm > 0:
            nf = c_n_fin[i1] - c_n_fin[i0]
            if nf >= 0.5 * nm:
                r["gaze_error_lt5_frac"] = float((c_lt[i1] - c_lt[i0]) / nf)
            r["eyes_closed_frac"] = float((c_closed[i1] - c_closed[i0]) / nm)
            tm = 0.5 * (t0 + t1)
            half = 0.5 * mid_fraction * (t1 - t0)
            j0 = np.searchsorted(t, tm - half, side="left")
            j1 = np.searchsorted(t, tm + half, side="right")  # tm − half <= t <= tm + half
            nw = int(j1 - j0)
            nok = c_ok[j1] - c_ok[j0]
            den = c_tt[j1] - c_tt[j0]
            if nw > 0 and nok >= 0.5 * nw and den > 0:
                r["pursuit_gain_mid"] = float((c_dot[j1] - c_dot[j0]) / den)
        rows.append(r)
    return (
        pd.DataFrame(rows).set_index("impact_index")
        if rows
        else pd.DataFrame(
            columns=["flight_start_s", "flight_end_s", "gaze_error_lt5_frac", "pursuit_gain_mid", "eyes_closed_frac"]
        ).rename_axis("impact_index")
    )
