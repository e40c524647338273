"""Impact detection (§8.2.2, SPEC §4.6): sub-sample impact times from parabolic
flight fits, arm attribution, per-impact kinematics and abnormal-event labels.

Method
------
1. *Candidates.* Between impacts the puck (table frame, unfiltered) follows a
   parabola with the known in-plane acceleration (0, −g_eff). The
   gravity-corrected position q = p + (0, ½ g_eff τ²) is then a straight line,
   and an impact is a kink of q. For every gap between samples i and i+1 the
   velocity of q is estimated by least squares over the ``window`` samples on
   each side (missing samples get zero weight); the jump |Δv| divided by its
   standard error (noise σ estimated robustly from second differences) is the
   kink statistic. Local maxima with |Δv| ≥ ``min_dv_m_s`` and a statistic and a
   prominence ≥ ``z_threshold`` are candidate impacts (the prominence rejects the
   plateau that a flight with another acceleration, e.g. a held puck, produces).
2. *Flights.* Candidates and long tracking gaps (> ``lost_gap_s``) cut
   the samples into flights. Each flight gets (a) a fit with the known
   gravity (position, velocity; used for the impact times and the energy) and
   (b) a free quadratic fit (its fitted acceleration is checked against g_eff).
   All fits are vectorised over flights (``np.bincount`` moment sums in a local
   time origin).
3. *Impact times.* Two neighbouring known-g parabolas differ by a linear
   function of time; the impact time is where that difference is smallest
   (least squares intersection; exact for noise-free data). If it falls
   outside its sample gap, the cut is moved by one sample and the fits are
   redone once. Flights too short to fit give a coarse time (the gap centre)
   and the label ``short_flight``.
4. *Attribution.* At the impact time the puck centre should be one puck radius
   from the line of one arm (arm angles from the filtered tip markers,
   interpolated): the arm with the smallest contact gap wins if that gap is
   within ``contact_tol_m`` and the contact point lies on the arm; otherwise
   the event is not an arm impact (``kind='frame'``). Arm-marker gaps shorter than
   ``lost_gap_s`` are interpolated for this attribution only (the arm speed and
   acceleration at such an impact stay NaN).
5. *Labels* (column ``abnormal``, ';'-separated, empty when normal):
   ``frame_contact`` (velocity jump away from the arms: table frame), ``relaunch``
   (a non-arm event after the puck was lost: hand throw), ``same_arm`` (the
   previous event was an impact on the same arm), ``drop`` (after this event
   the puck leaves the wedge or tracking is lost), ``bad_acceleration`` (the
   flight ending here has a fitted acceleration far from (0, −g_eff)),
   ``bad_fit`` (its residuals are far above the noise: e.g. an impact hidden in
   a gap), ``short_flight``, ``unattributed`` (arm angles missing).

Signs (SPEC §2, §4.7): ``arm_velocity_dps`` is the angular speed of the impacting
arm towards the puck (left arm: −μ̇, right arm: +μ̇), positive when pushing;
``arm_acceleration_dps2`` is its time derivative (negative = decelerating).
The coefficient of restitution is estimated from the normal relative
velocities before and after the impact (Newton's law, eq. 5.2), using the
arm's velocity at the contact point.

Event table columns: event_index, time_s, kind ('arm' | 'frame'), arm ('left' | 'right' | ''),
theta_deg (signed, SPEC §2), r_m, x_m, y_m (puck centre at impact, table frame), arm_angle_deg,
arm_angular_velocity_dps (signed μ̇), arm_velocity_dps, arm_acceleration_dps2 (towards the puck),
restitution, contact_gap_m, dv_m_s, vx/vy_in/out_m_s, flight_before_s, flight_before,
timing ('fit' | 'coarse'), abnormal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.lib.stride_tricks import sliding_window_view
from scipy.signal import find_peaks

from ._fields import key
from .frames import Apparatus, arm_direction, arm_normal, polar

__all__ = ["ImpactConfig", "ArmKinematics", "ImpactResult", "detect_impacts", "noise_sigma"]


@dataclass(frozen=True)
class ImpactConfig:
    """Impact-detection parameters (documented defaults; not from the thesis, which gives none)."""

    window_samples: int = key(8, "least-squares flight-fit window each side of a candidate", "samples", min=2)
    min_dv_m_s: float = key(0.05, "smallest puck velocity jump taken as an event", "m/s", min=0, min_exclusive=True)
    z_threshold: float = key(8.0, "velocity jump / its standard error needed for an event", min=0, min_exclusive=True)
    min_fit_samples: int = key(4, "fewer samples than this in a flight: coarse timing", "samples", min=2)
    lost_gap_s: float = key(
        0.4, "a puck gap longer than this breaks the flight (puck lost)", "s", min=0, min_exclusive=True
    )
    gap_min_samples: int = key(2, "shorter tracking gaps are left to the kink detector", "samples", min=1)
    contact_tol_m: float = key(
        0.02, "|puck-to-arm distance − puck radius| for arm attribution", "m", min=0, min_exclusive=True
    )
    accel_tol_frac: float = key(
        0.25, "bad_acceleration when |fitted a − (0, −g_eff)| > this × g_eff …", min=0, min_exclusive=True
    )
    accel_z: float = key(5.0, "… and > this many standard errors", min=0)
    fit_rms_factor: float = key(5.0, "bad_fit when the known-g residual RMS > this × the marker noise σ", min=1)
    wedge_margin_m: float = key(0.03, "puck this far outside the wedge: dropped", "m", min=0)
    noise_floor_m: float = key(1e-5, "lower bound on the estimated marker noise σ", "m", min=0, min_exclusive=True)
    merge_rms_factor: float = key(
        1.5,
        "a cut is dropped when one free parabola fits both sides to this × σ (spurious impact)",
        min=0,
        min_exclusive=True,
    )


@dataclass
class ArmKinematics:
    """Arm angles on the puck's time base (rad, rad/s, rad/s²), filtered (SPEC §4.5)."""

    mu_left: np.ndarray
    mu_right: np.ndarray
    dmu_left: np.ndarray
    dmu_right: np.ndarray
    ddmu_left: np.ndarray
    ddmu_right: np.ndarray


@dataclass
class ImpactResult:
    """``events``: one row per detected event (arm impacts and abnormal events).
    ``flights``: one row per flight (between cuts), with its fits; event j lies
    between flights ``flight_before`` and ``flight_before + 1``."""

    events: pd.DataFrame
    flights: pd.DataFrame
    sigma_m: float

    def flight_position(self, flight: np.ndarray, t: np.ndarray, g_eff: float):
        """Known-g parabola of ``flight`` (indices) at times ``t``: positions (n,2), velocities (n,2)."""
        f = self.flights.iloc[np.asarray(flight, dtype=int)]
        tau = np.asarray(t, dtype=float) - f["t_ref"].to_numpy()
        x = f["px"].to_numpy() + f["vx"].to_numpy() * tau
        y = f["py"].to_numpy() + f["vy"].to_numpy() * tau - 0.5 * g_eff * tau**2
        vx = f["vx"].to_numpy() + 0 * tau
        vy = f["vy"].to_numpy() - g_eff * tau
        return np.stack([x, y], -1), np.stack([vx, vy], -1)


def noise_sigma(xy: np.ndarray, floor: float = 1e-5) -> float:
    """Robust per-coordinate marker noise σ (m) from second differences (MAD; σ_d2 = √6 σ)."""
    d2 = xy[2:] - 2 * xy[1:-1] + xy[:-2]
    d2 = d2[np.isfinite(d2)]
    if d2.size == 0:
        return float(floor)
    return float(max(1.4826 * np.median(np.abs(d2)) / np.sqrt(6.0), floor))


def _window_slopes(q: np.ndarray, w: np.ndarray, n: int, dt: float):
    """Weighted LS slope (per coordinate) and D = Σw(τ−τ̄)² for every window of n samples."""
    tau = (np.arange(n) - 0.5 * (n - 1)) * dt
    W = sliding_window_view(w, n)  # (M, n)
    Q = sliding_window_view(q, n, axis=0)  # (M, 2, n)
    S0 = W.sum(1)
    S1 = W @ tau
    S2 = W @ (tau**2)
    Sq = np.einsum("mn,mcn->mc", W, Q)
    S1q = np.einsum("mn,mcn->mc", W * tau, Q)
    D = S2 - np.divide(S1**2, S0, out=np.zeros_like(S1), where=S0 > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = (S1q - (S1 / S0)[:, None] * Sq) / D[:, None]
    bad = (S0 < 3) | (D <= 0)
    slope[bad] = np.nan
    return slope, np.where(bad, np.nan, D)


def _segment_sums(f, cols, nflight):
    """Per-flight sums of the columns of ``cols`` (n, k); ``f`` sorted non-decreasing."""
    out = np.zeros((nflight, cols.shape[1]))
    if f.size == 0:
        return out
    starts = np.flatnonzero(np.concatenate([[True], np.diff(f) != 0]))
    out[f[starts]] = np.add.reduceat(cols, starts, axis=0)
    return out


def _fit_flights(t, xy, fid, nflight, g_eff, sigma):
    """Known-g and free-acceleration LS fits of every flight (vectorised moment sums).

    ``fid`` is non-decreasing over the samples it assigns (flights are time-ordered).
    """
    use = fid >= 0
    f = fid[use]
    tt = t[use]
    centre = np.nanmean(xy[use], axis=0) if use.any() else np.zeros(2)
    p = xy[use] - centre  # centred: moment sums stay well conditioned
    starts = np.flatnonzero(np.concatenate([[True], np.diff(f) != 0])) if f.size else np.zeros(0, int)
    ids = f[starts]
    cnt = np.zeros(nflight)
    cnt[ids] = np.diff(np.concatenate([starts, [f.size]]))
    tref = np.full(nflight, np.nan)
    if f.size:
        tref[ids] = np.add.reduceat(tt, starts) / cnt[ids]
    tau = tt - tref[f]
    X, Y = p[:, 0], p[:, 1]
    R = np.empty((11, f.size))  # rows: τ, τ², τ³, τ⁴, X, τX, τ²X, X², Y, τY, τ²Y ...
    R[0] = tau
    np.multiply(tau, tau, out=R[1])
    np.multiply(R[1], tau, out=R[2])
    np.multiply(R[1], R[1], out=R[3])
    R[4] = X
    np.multiply(tau, X, out=R[5])
    np.multiply(R[1], X, out=R[6])
    np.multiply(X, X, out=R[7])
    R[8] = Y
    np.multiply(tau, Y, out=R[9])
    np.multiply(R[1], Y, out=R[10])
    Msum = np.zeros((nflight, 12))
    if f.size:
        Msum[ids, :11] = np.add.reduceat(R, starts, axis=1).T
        Msum[ids, 11] = np.add.reduceat(Y * Y, starts)
    # the gravity-corrected qy = Y + ½ g τ²: its sums follow from the others
    hg = 0.5 * g_eff
    Sqy = Msum[:, 8] + hg * Msum[:, 1]
    S1qy = Msum[:, 9] + hg * Msum[:, 2]
    Sqyqy = Msum[:, 11] + 2 * hg * Msum[:, 10] + hg * hg * Msum[:, 3]
    M_ = np.column_stack(
        [
            Msum[:, 0],
            Msum[:, 1],
            Msum[:, 2],
            Msum[:, 3],
            Msum[:, 4],
            Msum[:, 5],
            Msum[:, 6],
            Msum[:, 7],
            Sqy,
            S1qy,
            Sqyqy,
            Msum[:, 8],
            Msum[:, 9],
            Msum[:, 10],
            Msum[:, 11],
        ]
    )
    S1, S2, S3, S4 = M_[:, 0], M_[:, 1], M_[:, 2], M_[:, 3]
    mom = {"x": (M_[:, 4], M_[:, 5], M_[:, 7]), "y": (M_[:, 8], M_[:, 9], M_[:, 10])}
    free_b = {"x": (M_[:, 4], M_[:, 5], M_[:, 6], M_[:, 7]), "y": (M_[:, 11], M_[:, 12], M_[:, 13], M_[:, 14])}
    out = {}
    with np.errstate(invalid="ignore", divide="ignore"):
        den = cnt * S2 - S1**2
        rss = np.zeros(nflight)
        for name in ("x", "y"):
            Sq, S1q, Sqq = mom[name]
            v = (cnt * S1q - S1 * Sq) / den
            a = (Sq - v * S1) / cnt
            out["p" + name] = a + centre[0 if name == "x" else 1]
            out["v" + name] = v
            rss += Sqq - a * Sq - v * S1q
        out["rms_m"] = np.sqrt(np.maximum(rss, 0) / np.maximum(2 * cnt - 4, 1))
        # free quadratic: coefficients c0 + c1 τ + c2 τ², acceleration 2 c2
        M = np.stack([np.stack([cnt, S1, S2], -1), np.stack([S1, S2, S3], -1), np.stack([S2, S3, S4], -1)], -2)
        ok = cnt >= 5
        if ok.any():
            ok[ok] = np.abs(np.linalg.det(M[ok])) > 1e-300
        acc = np.full((nflight, 2), np.nan)
        c0 = np.full((nflight, 2), np.nan)
        c1 = np.full((nflight, 2), np.nan)
        se = np.full(nflight, np.nan)
        rss_free = np.full(nflight, np.nan)
        if ok.any():
            Mi = np.linalg.inv(M[ok])
            rss_free[ok] = 0.0
            for c, name in enumerate(("x", "y")):
                Sq, S1q, S2q, Sqq = free_b[name]
                b = np.stack([Sq, S1q, S2q], -1)[ok]
                coef = np.einsum("fij,fj->fi", Mi, b)
                acc[ok, c] = 2 * coef[:, 2]
                c0[ok, c] = coef[:, 0]
                c1[ok, c] = coef[:, 1]
                rss_free[ok] += Sqq[ok] - np.sum(coef * b, -1)
            se[ok] = 2 * sigma * np.sqrt(Mi[:, 2, 2])
        out["rms_free_m"] = np.sqrt(np.maximum(rss_free, 0) / np.maximum(2 * cnt - 6, 1))
        out["px_free"], out["py_free"] = c0[:, 0] + centre[0], c0[:, 1] + centre[1]
        out["vx_free"], out["vy_free"] = c1[:, 0], c1[:, 1]
    out["ax_fit"] = acc[:, 0]
    out["ay_fit"] = acc[:, 1]
    out["acc_se"] = se
    out["n_samples"] = cnt.astype(int)
    out["t_ref"] = tref
    out["_mom"] = np.stack(
        [cnt, S1, S2, S3, S4, M_[:, 4], M_[:, 5], M_[:, 6], M_[:, 7], M_[:, 11], M_[:, 12], M_[:, 13], M_[:, 14]], -1
    )
    return out


def _merged_free_rms(fits, fa_idx, fb_idx):
    """RMS residual of one free quadratic fitted to flights fa_idx ∪ fb_idx (moment sums shifted
    to a common time origin: Σ(τ+δ)^k w = Σ_j C(k,j) δ^(k−j) Σ τ^j w)."""
    from math import comb

    mom = fits["_mom"]
    A, B = mom[fa_idx], mom[fb_idx]
    ta, tb = fits["t_ref"][fa_idx], fits["t_ref"][fb_idx]
    n = A[:, 0] + B[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        tn = (A[:, 0] * ta + B[:, 0] * tb) / n

    def shifted(Mm, d):
        S = [Mm[:, 0], Mm[:, 1], Mm[:, 2], Mm[:, 3], Mm[:, 4]]
        tau_k = [sum(comb(k, j) * d ** (k - j) * S[j] for j in range(k + 1)) for k in range(5)]
        outw = []
        for base in (5, 9):
            W = [Mm[:, base], Mm[:, base + 1], Mm[:, base + 2]]
            outw.append(
                [sum(comb(k, j) * d ** (k - j) * W[j] for j in range(k + 1)) for k in range(3)] + [Mm[:, base + 3]]
            )
        return tau_k, outw

    ka, wa = shifted(A, ta - tn)
    kb, wb = shifted(B, tb - tn)
    Sk = [x + y for x, y in zip(ka, kb, strict=True)]
    M = np.stack(
        [np.stack([Sk[0], Sk[1], Sk[2]], -1), np.stack([Sk[1], Sk[2], Sk[3]], -1), np.stack([Sk[2], Sk[3], Sk[4]], -1)],
        -2,
    )
    rss = np.zeros(n.size)
    ok = (n >= 6) & np.isfinite(M).all(axis=(1, 2))
    if ok.any():
        ok[ok] = np.abs(np.linalg.det(M[ok])) > 1e-300
    if ok.any():
        Mi = np.linalg.inv(M[ok])
        for c in range(2):
            b = np.stack([wa[c][0] + wb[c][0], wa[c][1] + wb[c][1], wa[c][2] + wb[c][2]], -1)[ok]
            coef = np.einsum("fij,fj->fi", Mi, b)
            rss[ok] += (wa[c][3] + wb[c][3])[ok] - np.sum(coef * b, -1)
    out = np.full(n.size, np.inf)
    out[ok] = np.sqrt(np.maximum(rss[ok], 0) / np.maximum(2 * n[ok] - 6, 1))
    return out, n


def _cuts_to_fid(N, ok, cut_after, lost_runs):
    """Flight id per sample: increments after each cut sample and at the end of each lost run."""
    inc = np.zeros(N + 1, dtype=np.int64)
    np.add.at(inc, np.asarray(cut_after, dtype=np.int64) + 1, 1)
    for _s, e in lost_runs:
        inc[e] += 1
    fid = np.cumsum(inc[:N])
    fid = np.where(ok, fid, -1)
    return fid


def detect_impacts(  # noqa: C901
    t: np.ndarray, puck_xy: np.ndarray, arms: ArmKinematics, apparatus: Apparatus, config: ImpactConfig = ImpactConfig()
) -> ImpactResult:
    """Detect and characterise puck events (module docstring).

    t : (N,) uniform sample times (s); puck_xy : (N, 2) table-frame puck centre (m), NaN missing;
    arms : arm kinematics on the same samples. Returns an ``ImpactResult``.
    """
    t = np.asarray(t, dtype=float)
    xy = np.asarray(puck_xy, dtype=float)[:, :2]
    N = t.shape[0]
    if xy.shape != (N, 2):
        raise ValueError(f"puck_xy must be ({N}, 2), got {xy.shape}")
    cfg = config
    g = apparatus.g_eff
    R = apparatus.puck_radius_m
    L = apparatus.arm_length_m
    piv = {"left": apparatus.pivot_left_xy, "right": apparatus.pivot_right_xy}
    dt = float(np.median(np.diff(t))) if N > 1 else 1.0
    ok = np.all(np.isfinite(xy), axis=1)
    n = int(cfg.window_samples)
    if ok.sum() < 2 * n + 2:
        raise ValueError(f"the puck is visible in only {int(ok.sum())} samples: no flights to analyse")

    tl = t - t[0]
    q = xy.copy()
    q[:, 1] = q[:, 1] + 0.5 * g * tl**2
    q0 = np.where(ok[:, None], q, 0.0)
    sigma = noise_sigma(xy, cfg.noise_floor_m)

    # 1. candidates: for gap i (between i and i+1): left window starts i-n+1, right window starts i+1
    slope, D = _window_slopes(q0, ok.astype(float), n, dt)
    M = slope.shape[0]
    stat = np.zeros(N - 1)
    dv = np.zeros(N - 1)
    gi = np.arange(n - 1, N - n)  # gaps with both windows inside
    if gi.size:
        dvv = slope[gi + 1] - slope[gi - n + 1]
        se = sigma * np.sqrt(1.0 / D[gi + 1] + 1.0 / D[gi - n + 1])
        mag = np.linalg.norm(dvv, axis=1)
        z = mag / (se * np.sqrt(2.0))
        good = np.isfinite(z) & ok[gi] & ok[gi + 1]
        stat[gi[good]] = z[good]
        dv[gi[good]] = mag[good]
    score = np.where(dv >= cfg.min_dv_m_s, stat, 0.0)
    # prominence (within ±4 windows), not only height: a flight with the wrong acceleration (a held
    # puck, an abnormal flight) gives a plateau of the statistic, a kink gives a peak
    peaks, _ = find_peaks(
        np.concatenate([[0.0], score, [0.0]]),
        height=cfg.z_threshold,
        distance=n,
        prominence=cfg.z_threshold,
        wlen=8 * n + 1,
    )
    cuts = peaks - 1
    del M

    # tracking: long NaN runs = puck lost (flight broken); shorter interior gaps may hide an impact,
    # so each becomes a candidate cut whose impact time is searched over the whole gap
    nan_s, nan_e = _runs(~ok)
    lost_n = int(round(cfg.lost_gap_s / dt))
    lost = [(s, e) for s, e in zip(nan_s, nan_e, strict=True) if (e - s) > lost_n]
    gaps = np.array(
        [
            (s, e)
            for s, e in zip(nan_s, nan_e, strict=True)
            if cfg.gap_min_samples <= (e - s) <= lost_n and s > 0 and e < N
        ],
        dtype=int,
    ).reshape(-1, 2)
    if gaps.size:
        # kink cuts next to a gap are replaced by the gap's cut
        near = np.zeros(cuts.size, dtype=bool)
        for gs, ge in gaps:
            near |= (cuts >= gs - 1 - n) & (cuts <= ge + n - 1)
        cuts = cuts[~near]
    lo_ext = np.concatenate([np.full(cuts.size, 1.5), np.full(len(gaps), float(n))])
    gap_lo = np.concatenate([cuts, gaps[:, 0] - 1])  # last valid sample before the window
    gap_hi = np.concatenate([cuts + 1, gaps[:, 1]])  # first valid sample after
    cuts = gap_lo.copy()
    order = np.argsort(cuts, kind="stable")
    cuts, lo_ext, gap_lo, gap_hi = cuts[order], lo_ext[order], gap_lo[order], gap_hi[order]

    def windows():
        return t[np.clip(gap_lo, 0, N - 1)] - lo_ext * dt, t[np.clip(gap_hi, 0, N - 1)] + lo_ext * dt

    # 2. spurious cuts: two neighbouring flights that one free quadratic fits to the noise level
    # (a gap with no impact in it; a flight flown with the wrong acceleration, which looks curved
    # after the gravity correction)
    fits = None
    for _ in range(12):
        fid = _cuts_to_fid(N, ok, cuts, lost)
        nfl = int(fid.max()) + 1 if (fid >= 0).any() else 0
        fb = _flight_at_or_before(fid, cuts)
        fa = _flight_at_or_after(fid, cuts + 1)
        fits = _fit_flights(t, xy, fid, nfl, g, sigma)
        merged_rms = np.full(cuts.size, np.inf)
        merged_n = np.zeros(cuts.size)
        sel = (fb >= 0) & (fa == fb + 1)
        if sel.any():
            merged_rms[sel], merged_n[sel] = _merged_free_rms(fits, fb[sel], fa[sel])
        spurious = (merged_rms <= cfg.merge_rms_factor * sigma) & (merged_n >= 2 * cfg.min_fit_samples)
        if not spurious.any():
            break
        # never merge two neighbours at once in one pass: drop only cuts whose left neighbour stays
        drop = spurious & ~np.concatenate([[False], spurious[:-1]])
        keep = ~drop
        cuts, lo_ext, gap_lo, gap_hi = cuts[keep], lo_ext[keep], gap_lo[keep], gap_hi[keep]
        fits = None

    # 3. flights and sub-sample times; cuts are moved to the sample before the intersection and
    # the fits redone (a few passes)
    for it in range(4):
        if fits is None:
            fid = _cuts_to_fid(N, ok, cuts, lost)
            nfl = int(fid.max()) + 1 if (fid >= 0).any() else 0
            fb = _flight_at_or_before(fid, cuts)
            fa = _flight_at_or_after(fid, cuts + 1)
            fits = _fit_flights(t, xy, fid, nfl, g, sigma)
        acc_dev = np.hypot(fits["ax_fit"], fits["ay_fit"] + g)
        bad_acc = (acc_dev > cfg.accel_tol_frac * g) & (acc_dev > cfg.accel_z * fits["acc_se"])
        free = np.nan_to_num(bad_acc, nan=0).astype(bool)
        wlo, whi = windows()
        tstar, coarse = _intersections(t, cuts, fb, fa, fits, g, cfg, dt, free, wlo, whi)
        if it == 3:
            break
        new = np.clip(np.searchsorted(t, tstar, side="right") - 1, 0, N - 2)
        new = np.where(coarse, cuts, new)
        if np.array_equal(new, cuts):
            break
        keep = np.concatenate([[True], np.diff(new) > 0])
        cuts, lo_ext, gap_lo, gap_hi = new[keep], lo_ext[keep], gap_lo[keep], gap_hi[keep]
        fits = None

    ne = cuts.size
    fits_df = pd.DataFrame({k: v for k, v in fits.items() if not k.startswith("_")})
    fits_df.index.name = "flight"
    # flight extents and outside-wedge flags
    valid_s = fid >= 0
    fidv = fid[valid_s]
    tv = t[valid_s]
    t_first = np.full(nfl, np.inf)
    t_last = np.full(nfl, -np.inf)
    if nfl:
        np.minimum.at(t_first, fidv, tv)
        np.maximum.at(t_last, fidv, tv)
    fits_df["t_first_s"] = t_first
    fits_df["t_last_s"] = t_last

    # positions at impact: mean of the two parabolas (or samples when coarse)
    p_b, v_b = _eval(fits, fb, tstar, g, free)
    p_a, v_a = _eval(fits, fa, tstar, g, free)
    pos = 0.5 * (p_b + p_a)
    cl = np.clip(cuts, 0, N - 2)
    lin = xy[cl] + (xy[cl + 1] - xy[cl]) * 0.5
    pos = np.where(coarse[:, None] | ~np.isfinite(pos), lin, pos)
    theta, r = polar(pos)

    # arm kinematics at impact (linear interpolation on the sample grid)
    def at(x):
        return np.interp(tstar, t, x) if ne else np.zeros(0)

    kin = {}
    for side in ("left", "right"):
        kin[side] = (
            at(_fill_gaps(getattr(arms, f"mu_{side}"), lost_n)),
            at(getattr(arms, f"dmu_{side}")),
            at(getattr(arms, f"ddmu_{side}")),
        )
    gaps = {}
    along = {}
    for side, sgn in (("left", 1.0), ("right", -1.0)):
        mu = kin[side][0]
        rel = pos - piv[side]
        gaps[side] = sgn * np.einsum("ij,ij->i", rel, arm_normal(mu)) - R
        along[side] = np.einsum("ij,ij->i", rel, arm_direction(mu))
    on_l = (along["left"] > -R) & (along["left"] < L + R)
    on_r = (along["right"] > -R) & (along["right"] < L + R)
    score_l = np.where(np.isfinite(gaps["left"]) & on_l, np.abs(gaps["left"]), np.inf)
    score_r = np.where(np.isfinite(gaps["right"]) & on_r, np.abs(gaps["right"]), np.inf)
    is_left = score_l <= score_r
    best = np.where(is_left, score_l, score_r)
    unattributed = ~np.isfinite(gaps["left"]) & ~np.isfinite(gaps["right"])
    is_arm = np.isfinite(best) & (best <= cfg.contact_tol_m)
    arm = np.where(is_arm, np.where(is_left, "left", "right"), "")
    mu = np.where(is_left, kin["left"][0], kin["right"][0])
    dmu = np.where(is_left, kin["left"][1], kin["right"][1])
    ddmu = np.where(is_left, kin["left"][2], kin["right"][2])
    towards = np.where(is_left, -1.0, 1.0)  # left arm pushes with μ decreasing
    speed = towards * dmu
    speed_rate = towards * ddmu

    # restitution: normal (into the wedge) relative velocities
    n_in = np.where(is_left[:, None], arm_normal(kin["left"][0]), -arm_normal(kin["right"][0]))
    pv = np.where(is_left[:, None], piv["left"], piv["right"])
    c = pos - R * n_in
    w = dmu[:, None] * np.stack([-(c[:, 1] - pv[:, 1]), c[:, 0] - pv[:, 0]], -1)
    vin = np.einsum("ij,ij->i", v_b - w, n_in)
    vout = np.einsum("ij,ij->i", v_a - w, n_in)
    with np.errstate(invalid="ignore", divide="ignore"):
        rest = np.where(is_arm & (vin < 0), -vout / vin, np.nan)

    # flight quality (residuals of the model used: known g, or free for bad-acceleration flights)
    rms_used = np.where(free, fits["rms_free_m"], fits["rms_m"])
    bad_fit = rms_used > cfg.fit_rms_factor * sigma
    outside = _outside_wedge(xy, fid, nfl, arms, apparatus, cfg)

    labels = [[] for _ in range(ne)]
    lost_state = False
    prev_arm = ""
    # flights that follow a tracking loss (their first sample ends a lost run)
    lost_after = {int(fid[e]) for s, e in lost if e < N and fid[e] >= 0}
    lost_before = {int(fid[s - 1]) for s, e in lost if s > 0 and fid[s - 1] >= 0}
    for j in range(ne):
        f_before, f_after = int(fb[j]), int(fa[j])
        if f_before in lost_after or (f_before >= 0 and outside[f_before]):
            lost_state = True
        if not is_arm[j]:
            if unattributed[j]:
                labels[j].append("unattributed")
            labels[j].append("relaunch" if lost_state else "frame_contact")
            prev_arm = ""
        else:
            lost_state = False
            if prev_arm == arm[j]:
                labels[j].append("same_arm")
            prev_arm = arm[j]
        if coarse[j]:
            labels[j].append("short_flight")
        if f_before >= 0:
            if bad_acc[f_before]:
                labels[j].append("bad_acceleration")
            if bad_fit[f_before]:
                labels[j].append("bad_fit")
        # drop: the flight after this event ends in a tracking loss, or leaves
        # the wedge and never comes back to a tracked event (a flight that
        # leaves past the arm tips and bounces off the table frame back into
        # play is a frame contact at its end, not a drop here)
        ends_lost = f_after in lost_before
        comes_back = j + 1 < ne and int(fb[j + 1]) == f_after and not ends_lost
        if f_after >= 0 and (ends_lost or (outside[f_after] and not comes_back)):
            labels[j].append("drop")

    tprev = np.concatenate([[np.nan], tstar[:-1]])
    ev = pd.DataFrame(
        {
            "event_index": np.arange(ne),
            "time_s": tstar,
            "kind": np.where(is_arm, "arm", "frame"),
            "arm": arm,
            "theta_deg": np.rad2deg(theta),
            "r_m": r,
            "x_m": pos[:, 0],
            "y_m": pos[:, 1],
            "arm_angle_deg": np.rad2deg(mu),
            "arm_angular_velocity_dps": np.rad2deg(dmu),
            "arm_velocity_dps": np.rad2deg(speed),
            "arm_acceleration_dps2": np.rad2deg(speed_rate),
            "restitution": rest,
            "contact_gap_m": np.where(is_left, gaps["left"], gaps["right"]),
            "dv_m_s": np.linalg.norm(v_a - v_b, axis=1),
            "vx_in_m_s": v_b[:, 0],
            "vy_in_m_s": v_b[:, 1],
            "vx_out_m_s": v_a[:, 0],
            "vy_out_m_s": v_a[:, 1],
            "flight_before_s": tstar - tprev,
            "flight_before": fb,
            "timing": np.where(coarse, "coarse", "fit"),
            "abnormal": [";".join(lab) for lab in labels],
        }
    )
    fits_df["acc_dev_m_s2"] = acc_dev
    fits_df["outside_wedge"] = outside
    return ImpactResult(ev, fits_df, sigma)


def _fill_gaps(x, max_len):
    """Arm angle with NaN runs of at most ``max_len`` samples interpolated linearly (attribution
    only: the kinematics at impact stay NaN when the arm marker is missing)."""
    bad = ~np.isfinite(x)
    if not bad.any() or bad.all():
        return x
    y = x.copy()
    idx = np.arange(x.size)
    s, e = _runs(bad)
    for a, b in zip(s, e, strict=True):
        if a > 0 and b < x.size and (b - a) <= max_len:
            y[a:b] = np.interp(idx[a:b], [a - 1, b], [x[a - 1], x[b]])
    return y


def _runs(mask):
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1)


def _flight_at_or_before(fid, idx):
    """Flight id of the last valid sample at or before each index (−1 if none)."""
    f = fid.copy()
    valid = f >= 0
    pos = np.where(valid, np.arange(f.size), -1)
    last = np.maximum.accumulate(pos)
    idx = np.asarray(idx, dtype=int)
    li = last[np.clip(idx, 0, f.size - 1)]
    return np.where(li >= 0, f[np.maximum(li, 0)], -1)


def _flight_at_or_after(fid, idx):
    f = fid
    n = f.size
    pos = np.where(f >= 0, np.arange(n), n)
    nxt = np.minimum.accumulate(pos[::-1])[::-1]
    idx = np.asarray(idx, dtype=int)
    ni = nxt[np.clip(idx, 0, n - 1)]
    return np.where(ni < n, f[np.minimum(ni, n - 1)], -1)


def _eval(fits, fl, tq, g, free=None):
    """Positions and velocities of flights ``fl`` at times ``tq``: known-g parabola, or the free
    quadratic where ``free[flight]`` is True."""
    fl = np.asarray(fl, dtype=int)
    okf = fl >= 0
    flc = np.where(okf, fl, 0)
    tau = tq - fits["t_ref"][flc]
    x = fits["px"][flc] + fits["vx"][flc] * tau
    y = fits["py"][flc] + fits["vy"][flc] * tau - 0.5 * g * tau**2
    vx = fits["vx"][flc] + 0.0 * tau
    vy = fits["vy"][flc] - g * tau
    if free is not None:
        fr = free[flc] & okf
        if fr.any():
            ax, ay = fits["ax_fit"][flc], fits["ay_fit"][flc]
            x = np.where(fr, fits["px_free"][flc] + fits["vx_free"][flc] * tau + 0.5 * ax * tau**2, x)
            y = np.where(fr, fits["py_free"][flc] + fits["vy_free"][flc] * tau + 0.5 * ay * tau**2, y)
            vx = np.where(fr, fits["vx_free"][flc] + ax * tau, vx)
            vy = np.where(fr, fits["vy_free"][flc] + ay * tau, vy)
    p = np.stack([x, y], -1)
    v = np.stack([vx, vy], -1)
    p[~okf] = np.nan
    v[~okf] = np.nan
    return p, v


def _intersections(t, cuts, fb, fa, fits, g, cfg, dt, free, wlo, whi):
    """Least-squares intersection of neighbouring flight fits.

    Two known-g parabolas differ by an exactly linear function of time (closed form). When a
    neighbour is modelled by its free quadratic (abnormal acceleration), the squared distance is
    minimised on a fine grid over the search window [wlo, whi] (the sample gap ± 1.5 samples, or a
    tracking gap ± the detection window), refined by a parabola through the minimum.
    """
    N = t.size
    c = np.clip(cuts, 0, N - 2)
    t1, t2 = t[c], t[c + 1]
    enough = (fb >= 0) & (fa >= 0)
    nb = np.where(fb >= 0, fits["n_samples"][np.maximum(fb, 0)], 0)
    na = np.where(fa >= 0, fits["n_samples"][np.maximum(fa, 0)], 0)
    enough &= (nb >= cfg.min_fit_samples) & (na >= cfg.min_fit_samples)
    pb1, _ = _eval(fits, fb, t1, g)
    pa1, _ = _eval(fits, fa, t1, g)
    pb2, _ = _eval(fits, fb, t2, g)
    pa2, _ = _eval(fits, fa, t2, g)
    D1 = pa1 - pb1
    beta = ((pa2 - pb2) - D1) / (t2 - t1)[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        ts = t1 - np.einsum("ij,ij->i", D1, beta) / np.einsum("ij,ij->i", beta, beta)
    fbc, fac = np.maximum(fb, 0), np.maximum(fa, 0)
    nonlin = enough & (free[fbc] | free[fac])
    if nonlin.any():
        k = np.flatnonzero(nonlin)
        grid = np.linspace(0.0, 1.0, 161)
        tg = wlo[k, None] + (whi - wlo)[k, None] * grid[None, :]
        fbk = np.repeat(fb[k], grid.size)
        fak = np.repeat(fa[k], grid.size)
        pbg, _ = _eval(fits, fbk, tg.ravel(), g, free)
        pag, _ = _eval(fits, fak, tg.ravel(), g, free)
        d2 = np.sum((pag - pbg) ** 2, -1).reshape(k.size, grid.size)
        j = np.clip(np.argmin(d2, 1), 1, grid.size - 2)
        rr = np.arange(k.size)
        ym, y0, yp = d2[rr, j - 1], d2[rr, j], d2[rr, j + 1]
        den = ym - 2 * y0 + yp
        with np.errstate(invalid="ignore", divide="ignore"):
            off = np.where(den > 0, 0.5 * (ym - yp) / den, 0.0)
        ts[k] = tg[rr, j] + np.clip(off, -1, 1) * (whi - wlo)[k] * (grid[1] - grid[0])
    coarse = ~enough | ~np.isfinite(ts)
    # an intersection far outside its gap is not trusted
    far = (ts < wlo) | (ts > whi)
    coarse |= far
    ts = np.where(coarse, 0.5 * (t1 + t2), ts)
    return ts, coarse


def _outside_wedge(xy, fid, nfl, arms, app, cfg):
    """Per flight: does any sample lie outside the wedge (beyond an arm, past the tips, below the pivots)?"""
    R, L, m = app.puck_radius_m, app.arm_length_m, cfg.wedge_margin_m
    out = np.zeros(xy.shape[0], dtype=bool)
    with np.errstate(invalid="ignore"):
        dl = np.einsum("ij,ij->i", xy - app.pivot_left_xy, arm_normal(arms.mu_left))
        dr = -np.einsum("ij,ij->i", xy - app.pivot_right_xy, arm_normal(arms.mu_right))
        r = np.hypot(xy[:, 0], xy[:, 1])
        out = (dl < -m) | (dr < -m) | (r > L + R + m) | (xy[:, 1] < -R - m)
    res = np.zeros(nfl, dtype=bool)
    sel = (fid >= 0) & out
    if sel.any():
        res[np.unique(fid[sel])] = True
    return res
