"""Eye-tracker calibration from a fixation recording (thesis C.2.2, C.3.1).

The subject fixates the target C while moving the head (pattern 1 at
position A, after a primary-position hold).  For each eye, the target
direction in the head frame C_f = R_hᵀ(C − E) (C.16) gives
(sin θ_tar cos φ_tar, −sin φ_tar) = (c_f2, c_f3)/|C_f| = rows 1–2 of A·(x, y, 1)
(C.14, C.15, C.17).  A is fitted per eye by a robust regression.

Automatic sample exclusion (the thesis did it by hand):
  1. invalid pupil samples, and ``blink_margin_s`` either side of each gap
     (the lid occludes the pupil before and after the tracker loses it);
  2. samples whose head markers or target are missing;
  3. pupils outside the detection range (``max_eccentricity_deg`` of the
     preliminary fit);
  4. saccades: the fixation error (fitted eye-in-head direction minus target
     direction) changes faster than ``saccade_velocity_dps`` (Savitzky–Golay
     derivative), dilated by ``saccade_margin_s``; two saccades less than
     ``saccade_pair_s`` apart (a square-wave jerk: away from the target and
     back) also exclude the off-target fixation between them;
  5. whatever outliers remain are down-weighted to zero by the Tukey-biweight
     M-estimator (statsmodels RLM, MAD scale).
Steps 3–5 are iterated twice from an initial ordinary least-squares fit.

Which calibration serves which juggling block (:func:`calibration_for_time`):
by default the gains A and the hold matrix M are interpolated linearly in
time between the two calibrations that bracket the block's mid-time (nearest
calibration outside the bracket); ``method="nearest"`` takes the closest.
Helmet slippage or camera drift is slow and roughly monotonic, so the
interpolation removes its linear part; :func:`calibration_drift` reports the
angular change of the pupil→direction mapping between calibrations.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from . import geometry as geo

__all__ = [
    "EyeCalibration",
    "CalibrationResult",
    "fit_calibration",
    "target_in_head",
    "calibration_for_time",
    "calibration_drift",
    "calibration_rows",
]


@dataclass
class EyeCalibration:
    """Calibration of one eye.

    A : (2, 3) gains of C.17 (rows 1–2; row 3 is (0, 0, 1)).
    resid_mean_theta_deg, resid_sd_theta_deg, resid_mean_phi_deg, resid_sd_phi_deg :
        θ_tar − θ_eih and φ_tar − φ_eih over the used samples (Table C.1).
    n_used : samples used; used : (N,) bool mask (weight > 0 after the robust fit).
    """

    A: np.ndarray
    resid_mean_theta_deg: float
    resid_sd_theta_deg: float
    resid_mean_phi_deg: float
    resid_sd_phi_deg: float
    n_used: int
    used: np.ndarray
    target_h: np.ndarray = field(repr=False, default=None)
    target_v: np.ndarray = field(repr=False, default=None)
    fitted_h: np.ndarray = field(repr=False, default=None)
    fitted_v: np.ndarray = field(repr=False, default=None)


@dataclass
class CalibrationResult:
    """Both eyes' gains, the primary-hold matrix M (C.B) and the options used."""

    eyes: dict
    hold: np.ndarray
    anthropometry: dict
    eye_centre_override: dict | None = None
    time_s: float | None = None  # when the calibration was recorded (session clock), if known

    def as_dict(self) -> dict:
        return {
            "eyes": {e: {"A": np.asarray(c.A).tolist()} for e, c in self.eyes.items()},
            "hold": np.asarray(self.hold).tolist(),
            "eye_centre_override": self.eye_centre_override,
        }


def target_in_head(ta_g, tb_g, tc_g, target_g, hold, anthropometry, override=None):
    """Unit target direction in the head frame for each eye (C.16), ground-frame inputs.

    Returns {"left": (N, 3), "right": (N, 3)}; (h, v) = components 2–3.
    """
    R = geo.corrected_head_rotation(ta_g, tb_g, tc_g, hold)
    el, er = geo.eye_centres(ta_g, tb_g, tc_g, hold=hold, anthropometry=anthropometry, override=override)
    tgt = np.broadcast_to(np.asarray(target_g, float), el.shape)
    out = {}
    for eye, e in (("left", el), ("right", er)):
        cf = np.einsum("nji,nj->ni", R, tgt - e)  # R_hᵀ (C − E)   (C.16)
        out[eye] = geo.unit(cf)
    return out


def _dilate(mask: np.ndarray, k: int) -> np.ndarray:
    if k <= 0 or not mask.any():
        return mask
    c = np.convolve(mask.astype(np.int32), np.ones(2 * k + 1, dtype=np.int32), mode="same")
    return c > 0


def _fill_short_gaps(mask: np.ndarray, max_gap: int) -> np.ndarray:
    """Also mark the samples between two marked runs that are at most ``max_gap`` apart."""
    if max_gap <= 0 or not mask.any():
        return mask
    m = mask.copy()
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)  # runs [start, end)
    for e, s2 in zip(ends[:-1], starts[1:], strict=True):
        if s2 - e <= max_gap:
            m[e:s2] = True
    return m


def _sg_derivative(x: np.ndarray, rate_hz: float, window: int) -> np.ndarray:
    """Savitzky–Golay first derivative (per second) of a signal with NaNs (NaN-propagating)."""
    from scipy.signal import savgol_coeffs

    w = max(5, window | 1)
    c = savgol_coeffs(w, 2, deriv=1, delta=1.0 / rate_hz, use="conv")
    xf = np.where(np.isfinite(x), x, 0.0)
    d = np.convolve(xf, c, mode="same")
    bad = np.convolve((~np.isfinite(x)).astype(float), np.ones(w), mode="same") > 0
    d[bad] = np.nan
    return d


def _robust_fit(X, y, norm, start=None):
    """Tukey-biweight (or other norm) M-estimate with statsmodels' RLM; (params, weights)."""
    import statsmodels.api as sm

    res = sm.RLM(y, X, M=norm).fit(maxiter=50, tol=1e-7, conv="coefs", start_params=start)
    return res.params, res.weights


def fit_calibration(
    ta,
    tb,
    tc,
    target,
    pupil_left_xy,
    pupil_right_xy,
    valid_left,
    valid_right,
    rate_hz,
    tilt_deg,
    hold_s,
    anthropometry,
    eye_centre_override=None,
    *,
    blink_margin_s=0.05,
    saccade_velocity_dps=15.0,
    saccade_margin_s=0.02,
    max_eccentricity_deg=40.0,
    derivative_window_s=0.045,
    saccade_pair_s=0.5,
    time_s=None,
):
    """Fit the gains A of both eyes from one calibration recording (C.14–C.17, C.B).

    Parameters
    ----------
    ta, tb, tc : (N, 3) helmet markers, table frame, metres (NaN = missing).
    target : (N, 3) or (3,) fixation target C, table frame, metres.
    pupil_left_xy, pupil_right_xy : (N, 2) pupil pixels; valid_left, valid_right : (N,) bool.
    rate_hz : sampling rate (Hz).  tilt_deg : table tilt (deg).
    hold_s : duration of the primary-position hold at the start (s); M is the
        mean measured head rotation over it (C.B).  ``hold_s = 0`` means no
        offset correction (M = I).
    anthropometry : {"eye_back_m", "eye_lateral_m"} for C.18–C.19;
    eye_centre_override : per-subject eye centres (see geometry.eye_centres).

    Returns
    -------
    CalibrationResult with ``eyes["left"|"right"]`` = EyeCalibration and ``hold`` = M.
    """
    import statsmodels.api as sm

    ta, tb, tc = (np.asarray(t, float) for t in (ta, tb, tc))
    n = ta.shape[0]
    rate_hz = float(rate_hz)
    if not rate_hz > 0:
        raise ValueError(f"rate_hz must be positive, got {rate_hz}")
    Mtg = geo.table_to_ground_matrix(tilt_deg)
    ga, gb, gc = ta @ Mtg.T, tb @ Mtg.T, tc @ Mtg.T
    tgt = np.asarray(target, float)
    if tgt.shape not in ((3,), (n, 3)):
        raise ValueError(f"target must have shape (3,) or ({n}, 3), got {tgt.shape}")
    tgt_g = np.broadcast_to(tgt, (n, 3)) @ Mtg.T

    n_hold = int(round(float(hold_s) * rate_hz))
    if n_hold > 0:
        hold = geo.hold_matrix(ga[:n_hold], gb[:n_hold], gc[:n_hold])
    else:
        hold = np.eye(3)

    cdir = target_in_head(ga, gb, gc, tgt_g, hold, anthropometry, eye_centre_override)
    k_blink = int(round(blink_margin_s * rate_hz))
    k_sacc = int(round(saccade_margin_s * rate_hz))
    win = int(round(derivative_window_s * rate_hz))
    eyes = {}
    for eye, xy, ok in (("left", pupil_left_xy, valid_left), ("right", pupil_right_xy, valid_right)):
        xy = np.asarray(xy, float)
        ok = np.asarray(ok, bool)
        if xy.shape != (n, 2) or ok.shape != (n,):
            raise ValueError(f"pupil/valid arrays of the {eye} eye must have {n} rows")
        h_t, v_t = cdir[eye][:, 1], cdir[eye][:, 2]
        base = ok & np.isfinite(xy).all(axis=1) & np.isfinite(h_t) & np.isfinite(v_t)
        base &= ~_dilate(~ok, k_blink)
        if base.sum() < 10:
            raise ValueError(f"{eye} eye: only {int(base.sum())} usable calibration samples")
        X = np.column_stack([xy[:, 0], xy[:, 1], np.ones(n)])
        sel = base.copy()
        ph = np.linalg.lstsq(X[sel], h_t[sel], rcond=None)[0]  # preliminary: OLS
        pv = np.linalg.lstsq(X[sel], v_t[sel], rcond=None)[0]
        wh = wv = None
        for _ in range(2):
            A = np.vstack([ph, pv])
            p = geo.eye_in_head_direction(xy, A)
            ecc = np.rad2deg(geo.angle_between(p, np.array([1.0, 0.0, 0.0])))
            # fixation error (rad, small-angle components) and its velocity
            err_h = p[:, 1] - h_t
            err_v = p[:, 2] - v_t
            eh = np.where(base, err_h, np.nan)
            ev = np.where(base, err_v, np.nan)
            vel = np.rad2deg(np.hypot(_sg_derivative(eh, rate_hz, win), _sg_derivative(ev, rate_hz, win)))
            sacc = _dilate(~(vel <= saccade_velocity_dps) & base, k_sacc)
            sacc = _fill_short_gaps(sacc, int(round(saccade_pair_s * rate_hz)))
            sel = base & ~sacc & (ecc <= max_eccentricity_deg)
            if sel.sum() < 10:
                raise ValueError(
                    f"{eye} eye: only {int(sel.sum())} calibration samples left after blink/saccade exclusion"
                )
            start = None if wh is None else (ph, pv)
            ph, wh = _robust_fit(X[sel], h_t[sel], sm.robust.norms.TukeyBiweight(), None if start is None else start[0])
            pv, wv = _robust_fit(X[sel], v_t[sel], sm.robust.norms.TukeyBiweight(), None if start is None else start[1])
        A = np.vstack([ph, pv])
        used = np.zeros(n, bool)
        idx = np.flatnonzero(sel)
        used[idx] = (wh > 0) & (wv > 0)
        p = geo.eye_in_head_direction(xy, A)
        th_e, ph_e = geo.direction_fick_angles(p)
        th_t, ph_t = geo.direction_fick_angles(cdir[eye])
        dth = np.rad2deg(th_t - th_e)[used]
        dph = np.rad2deg(ph_t - ph_e)[used]
        eyes[eye] = EyeCalibration(
            A=A,
            resid_mean_theta_deg=float(np.mean(dth)),
            resid_sd_theta_deg=float(np.std(dth, ddof=1)),
            resid_mean_phi_deg=float(np.mean(dph)),
            resid_sd_phi_deg=float(np.std(dph, ddof=1)),
            n_used=int(used.sum()),
            used=used,
            target_h=h_t,
            target_v=v_t,
            fitted_h=p[:, 1],
            fitted_v=p[:, 2],
        )
    return CalibrationResult(
        eyes=eyes, hold=hold, anthropometry=dict(anthropometry), eye_centre_override=eye_centre_override, time_s=time_s
    )


def calibration_rows(result: CalibrationResult, **keys) -> pd.DataFrame:
    """calibration.csv rows (SPEC §6): one per eye, with ``keys`` (subject, session, run…).

    Columns: keys, ``eye``, ``a11 … a23`` (C.17), ``theta_res_mean_deg``,
    ``theta_res_sd_deg``, ``phi_res_mean_deg``, ``phi_res_sd_deg`` (residuals of
    the fit, degrees), ``n_used``.
    """
    rows = []
    for eye, c in result.eyes.items():
        A = np.asarray(c.A)
        r = dict(keys)
        r.update(
            eye=eye,
            a11=A[0, 0],
            a12=A[0, 1],
            a13=A[0, 2],
            a21=A[1, 0],
            a22=A[1, 1],
            a23=A[1, 2],
            theta_res_mean_deg=c.resid_mean_theta_deg,
            theta_res_sd_deg=c.resid_sd_theta_deg,
            phi_res_mean_deg=c.resid_mean_phi_deg,
            phi_res_sd_deg=c.resid_sd_phi_deg,
            n_used=c.n_used,
        )
        rows.append(r)
    return pd.DataFrame(rows)


def calibration_for_time(calibrations, t_s: float, method: str = "interpolate") -> CalibrationResult:
    """The calibration that serves a block centred at session time ``t_s`` (s).

    ``calibrations``: CalibrationResult objects with ``time_s`` set (beginning,
    middle, end).  ``interpolate``: A and M linear in time between the two
    calibrations bracketing t_s (M re-projected on SO(3)); outside the
    bracket, the nearest.  ``nearest``: the closest in time.
    """
    cals = sorted(calibrations, key=lambda c: c.time_s)
    if not cals:
        raise ValueError("no calibration available")
    if any(c.time_s is None for c in cals):
        raise ValueError("every calibration needs time_s to be chosen by time")
    times = np.array([c.time_s for c in cals], float)
    if method == "nearest" or len(cals) == 1:
        return cals[int(np.argmin(np.abs(times - t_s)))]
    if method != "interpolate":
        raise ValueError(f"method must be 'interpolate' or 'nearest', got {method!r}")
    if t_s <= times[0]:
        return cals[0]
    if t_s >= times[-1]:
        return cals[-1]
    j = int(np.searchsorted(times, t_s))
    c0, c1 = cals[j - 1], cals[j]
    w = (t_s - times[j - 1]) / (times[j] - times[j - 1])
    eyes = {}
    for eye in c0.eyes:
        A = (1 - w) * np.asarray(c0.eyes[eye].A) + w * np.asarray(c1.eyes[eye].A)
        eyes[eye] = EyeCalibration(
            A=A,
            resid_mean_theta_deg=np.nan,
            resid_sd_theta_deg=np.nan,
            resid_mean_phi_deg=np.nan,
            resid_sd_phi_deg=np.nan,
            n_used=0,
            used=np.zeros(0, bool),
        )
    hold = geo._project_rotation((1 - w) * np.asarray(c0.hold) + w * np.asarray(c1.hold))
    return CalibrationResult(
        eyes=eyes,
        hold=hold,
        anthropometry=c0.anthropometry,
        eye_centre_override=c0.eye_centre_override,
        time_s=float(t_s),
    )


def _grid_pupils(A, half_range_deg=20.0, step_deg=5.0):
    g = np.deg2rad(np.arange(-half_range_deg, half_range_deg + 1e-9, step_deg))
    th, ph = np.meshgrid(g, g)
    p = np.stack([np.cos(th) * np.cos(ph), np.sin(th) * np.cos(ph), -np.sin(ph)], axis=-1).reshape(-1, 3)
    return geo.pupil_from_direction(p, A)


def calibration_drift(calibrations, labels=None, half_range_deg=20.0) -> pd.DataFrame:
    """Angular drift between successive calibrations, per eye.

    The pupil positions that the earlier calibration maps onto a grid of
    eye-in-head directions (±``half_range_deg``, 5° steps) are mapped through
    both calibrations; the table gives the mean and max angle (deg) between
    the two directions, plus the change of the primary-hold matrix (deg).
    """
    cals = list(calibrations)
    labels = labels or [str(i) for i in range(len(cals))]
    rows = []
    for i in range(len(cals) - 1):
        c0, c1 = cals[i], cals[i + 1]
        dM = np.rad2deg(np.arccos(np.clip((np.trace(np.asarray(c0.hold).T @ np.asarray(c1.hold)) - 1) / 2, -1, 1)))
        for eye in c0.eyes:
            A0, A1 = np.asarray(c0.eyes[eye].A), np.asarray(c1.eyes[eye].A)
            xy = _grid_pupils(A0, half_range_deg)
            d = np.rad2deg(geo.angle_between(geo.eye_in_head_direction(xy, A0), geo.eye_in_head_direction(xy, A1)))
            rows.append(
                dict(
                    from_calibration=labels[i],
                    to_calibration=labels[i + 1],
                    eye=eye,
                    mean_drift_deg=float(np.nanmean(d)),
                    max_drift_deg=float(np.nanmax(d)),
                    hold_change_deg=float(dM),
                )
            )
    return pd.DataFrame(rows)


def calibration_samples(result: CalibrationResult, pupil_left_xy, pupil_right_xy) -> pd.DataFrame:
    """Fig. C.4 data (design.md ``examples/fig_c_4.parquet``): per eye and sample
    ``eye, x_px, y_px, target_h, target_v, fitted_h, fitted_v, used`` with
    h = sinθ cosφ and v = −sinφ (C.17)."""
    parts = []
    for eye, xy in (("left", pupil_left_xy), ("right", pupil_right_xy)):
        c = result.eyes[eye]
        xy = np.asarray(xy, float)
        parts.append(
            pd.DataFrame(
                {
                    "eye": eye,
                    "x_px": xy[:, 0],
                    "y_px": xy[:, 1],
                    "target_h": c.target_h,
                    "target_v": c.target_v,
                    "fitted_h": c.fitted_h,
                    "fitted_v": c.fitted_v,
                    "used": c.used,
                }
            )
        )
    return pd.concat(parts, ignore_index=True)
