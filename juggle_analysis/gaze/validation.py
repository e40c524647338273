"""Validation of the gaze on fixation patterns (thesis C.3.2) and Tables C.1, C.2.

For a recording in which the subject fixates the target C, per eye and
sample: Δθ = θ_tar − θ_G, Δφ = φ_tar − φ_G (target and gaze Fick angles in the
ground frame, from the eye centre E; C.12–C.15) and Δ|α| = angle between the
line of sight P_G and C − E (C.21).  Samples with an invalid pupil (and a
``blink_margin_s`` around each gap) or missing head markers are excluded; by
default saccades are excluded too (fixation-error velocity above
``saccade_velocity_dps``), since the thesis's validation assumed continuous
fixation.  Set ``exclude_saccades=False`` to keep them.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import geometry as geo
from .calibration import _dilate, _sg_derivative

__all__ = ["validate_gaze", "gaze_errors", "table_c1", "table_c2"]


def gaze_errors(
    gaze_df: pd.DataFrame,
    target,
    tilt_deg,
    rate_hz,
    *,
    blink_margin_s=0.05,
    exclude_saccades=True,
    saccade_velocity_dps=15.0,
    saccade_margin_s=0.02,
    derivative_window_s=0.045,
) -> pd.DataFrame:
    """Per-sample errors of both eyes against the target (table frame, m).

    Columns: ``{eye}_dtheta_deg``, ``{eye}_dphi_deg``, ``{eye}_dalpha_deg`` and
    ``{eye}_used`` for eye in left, right.
    """
    n = len(gaze_df)
    tgt = np.broadcast_to(np.asarray(target, float), (n, 3))
    M = geo.table_to_ground_matrix(tilt_deg)
    tgt_g = tgt @ M.T
    out = {}
    kb = int(round(blink_margin_s * rate_hz))
    ks = int(round(saccade_margin_s * rate_hz))
    win = int(round(derivative_window_s * rate_hz))
    for eye in ("left", "right"):
        e = gaze_df[[f"{eye}_ex", f"{eye}_ey", f"{eye}_ez"]].to_numpy() @ M.T
        p = gaze_df[[f"{eye}_gx", f"{eye}_gy", f"{eye}_gz"]].to_numpy()
        c = tgt_g - e
        th_t, ph_t = geo.direction_fick_angles(c)
        th_g, ph_g = geo.direction_fick_angles(p)
        dth = np.rad2deg(np.angle(np.exp(1j * (th_t - th_g))))
        dph = np.rad2deg(ph_t - ph_g)
        dal = np.rad2deg(geo.angle_between(c, p))  # C.21
        ok = gaze_df[f"{eye}_valid"].to_numpy(bool) & np.isfinite(dal)
        ok &= ~_dilate(~gaze_df[f"{eye}_valid"].to_numpy(bool), kb)
        if exclude_saccades:
            vel = np.hypot(
                _sg_derivative(np.where(ok, dth, np.nan), rate_hz, win),
                _sg_derivative(np.where(ok, dph, np.nan), rate_hz, win),
            )
            ok &= ~_dilate(~(vel <= saccade_velocity_dps) & ok, ks)
        out[f"{eye}_dtheta_deg"] = np.where(ok, dth, np.nan)
        out[f"{eye}_dphi_deg"] = np.where(ok, dph, np.nan)
        out[f"{eye}_dalpha_deg"] = np.where(ok, dal, np.nan)
        out[f"{eye}_used"] = ok
    return pd.DataFrame(out, index=gaze_df.index)


def validate_gaze(gaze_df: pd.DataFrame, target, tilt_deg, rate_hz, **keys_and_options) -> pd.DataFrame:
    """One Table C.2 row for a validation recording (tidy, one row).

    ``gaze_df`` is :func:`compute_gaze` output; ``target`` the fixation target
    (table frame, (3,) or (N, 3)).  Keyword arguments named ``subject``,
    ``session``, ``run``, ``position``, ``pattern``, ``check`` (e.g.
    "calibration", "validation", "end") are copied into the row; the others go to
    :func:`gaze_errors`.  Columns: head angle min/max (deg), then for each eye
    and each of dtheta, dphi, dalpha: ``n``, ``mean``, ``sd`` (deg).
    """
    key_names = {"subject", "session", "run", "position", "pattern", "check", "recording"}
    keys = {k: v for k, v in keys_and_options.items() if k in key_names}
    opts = {k: v for k, v in keys_and_options.items() if k not in key_names}
    err = gaze_errors(gaze_df, target, tilt_deg, rate_hz, **opts)
    row = dict(keys)
    for a in ("theta", "phi", "psi"):
        x = gaze_df[f"head_{a}_deg"].to_numpy()
        row[f"head_{a}_min_deg"] = float(np.nanmin(x)) if np.isfinite(x).any() else np.nan
        row[f"head_{a}_max_deg"] = float(np.nanmax(x)) if np.isfinite(x).any() else np.nan
    for eye in ("left", "right"):
        for q in ("dtheta", "dphi", "dalpha"):
            x = err[f"{eye}_{q}_deg"].to_numpy()
            x = x[np.isfinite(x)]
            row[f"{eye}_{q}_n"] = int(x.size)
            row[f"{eye}_{q}_mean_deg"] = float(x.mean()) if x.size else np.nan
            row[f"{eye}_{q}_sd_deg"] = float(x.std(ddof=1)) if x.size > 1 else np.nan
    return pd.DataFrame([row])


def _pooled(n, mean, sd):
    """Pooled mean and SD of samples given per-group n, mean, SD."""
    n, mean, sd = (np.asarray(v, float) for v in (n, mean, sd))
    ok = (n > 1) & np.isfinite(mean) & np.isfinite(sd)
    n, mean, sd = n[ok], mean[ok], sd[ok]
    N = n.sum()
    if N < 2:
        return np.nan, np.nan
    m = np.sum(n * mean) / N
    ss = np.sum((n - 1) * sd**2 + n * (mean - m) ** 2)
    return float(m), float(np.sqrt(ss / (N - 1)))


def _range_label(lo, hi):
    lo, hi = float(np.round(lo)), float(np.round(hi))
    if abs(lo + hi) <= 0.15 * max(abs(lo), abs(hi), 1.0):
        return f"± {int(round((hi - lo) / 2))}"
    return f"{int(lo)}, {int(hi)}"


def table_c2(rows: pd.DataFrame) -> pd.DataFrame:
    """Table C.2 from :func:`validate_gaze` rows, pooled over subjects and sessions.

    Rows: position (A–D) × pattern (P1–P3), then a final "A P1" row for the
    rows whose ``check`` is "end" (the end-of-session calibration evaluated
    with the beginning one), if any.  Columns: θ_h, φ_h, ψ_h ranges (the mean
    over recordings of the min and max head angles, "± x" when symmetric),
    then (Δθ, Δφ, Δ|α|) × (left, right) × (mean, SD), degrees, pooled over
    samples.
    """
    if rows.empty:
        raise ValueError("no validation rows")
    rows = rows.copy()
    if "check" not in rows:
        rows["check"] = "validation"
    groups = []
    main = rows[rows["check"] != "end"]
    for (pos, pat), g in main.groupby(["position", "pattern"], sort=True):
        groups.append(((pos, f"P{int(pat)}"), g))
    end = rows[rows["check"] == "end"]
    for (pos, pat), g in end.groupby(["position", "pattern"], sort=True):
        groups.append(((pos, f"P{int(pat)} (end)"), g))
    cols = pd.MultiIndex.from_tuples(
        [("θ_h", ""), ("φ_h", ""), ("ψ_h", "")]
        + [(f"{q}_{eye}", s) for eye in ("left", "right") for q in ("Δθ", "Δφ", "Δ|α|") for s in ("mean", "SD")]
    )
    data, index = [], []
    for key, g in groups:
        r = []
        for a in ("theta", "phi", "psi"):
            r.append(_range_label(g[f"head_{a}_min_deg"].mean(), g[f"head_{a}_max_deg"].mean()))
        for eye in ("left", "right"):
            for q in ("dtheta", "dphi", "dalpha"):
                m, s = _pooled(g[f"{eye}_{q}_n"], g[f"{eye}_{q}_mean_deg"], g[f"{eye}_{q}_sd_deg"])
                r += [round(m, 2), round(s, 2)]
        data.append(r)
        index.append(key)
    return pd.DataFrame(data, index=pd.MultiIndex.from_tuples(index, names=["position", "pattern"]), columns=cols)


def table_c1(calib_rows: pd.DataFrame, order=None) -> pd.DataFrame:
    """Table C.1 from calibration rows (``calibration_rows`` output, with ``subject``,
    ``eye`` and a ``calibration`` label column, e.g. "first"/"second" or
    "beginning"/"middle"/"end").

    Rows: subject × (θ, φ); columns: calibration × (Left eye, Right eye) ×
    (mean, SD) of the residuals, degrees.  With several sessions per subject
    the residual means and SDs are averaged over sessions (SD as the root
    mean square).
    """
    if calib_rows.empty:
        raise ValueError("no calibration rows")
    labels = order or list(dict.fromkeys(calib_rows["calibration"]))
    subjects = sorted(calib_rows["subject"].unique(), key=str)
    cols = pd.MultiIndex.from_tuples(
        [(c, f"{e.capitalize()} eye [deg]", s) for c in labels for e in ("left", "right") for s in ("mean", "SD")]
    )
    data, index = [], []
    for sub in subjects:
        for ang, name in (("theta", "θ"), ("phi", "φ")):
            r = []
            for c in labels:
                for e in ("left", "right"):
                    g = calib_rows[
                        (calib_rows["subject"] == sub) & (calib_rows["calibration"] == c) & (calib_rows["eye"] == e)
                    ]
                    if g.empty:
                        r += [np.nan, np.nan]
                    else:
                        r += [
                            round(float(g[f"{ang}_res_mean_deg"].mean()), 2),
                            round(float(np.sqrt((g[f"{ang}_res_sd_deg"] ** 2).mean())), 2),
                        ]
            data.append(r)
            index.append((sub, name))
    return pd.DataFrame(data, index=pd.MultiIndex.from_tuples(index, names=["subject", "angle"]), columns=cols)
