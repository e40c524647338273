"""Energy-loop decomposition: how much of the feedback gain is sensorless.

The energy-feedback gain of §5 (thesis §8.3.3, Fig. 8.5) is the slope of the
relative arm speed at impact k on the relative puck energy of the flight
k-1 -> k.  Part of that slope needs no reaction of the subject to the puck at
all (thesis §3.4, §4.2.2, §9.1): a puck with more energy flies a different
parabola, meets the arm at another time, and a decelerating arm is then
slower -- the arm's acceleration at impact acts as a feedback gain from the
impact time (eq. 4.1, the first element of B_BB).  This module splits

* ``total``   = the §5 slope (the same cycles and normalisation as
  ``stats/energy_loop.csv``);
* ``passive`` = the slope that the measured arm motion gives if the arm does
  not react to the puck: per cycle, d(arm speed at impact)/d(flight energy)
  = (arm acceleration at impact) x (dT/dE, the sensitivity of the impact time
  to the flight's energy), made relative with the same cell means as §5, and
  averaged over the cycles;
* ``active``  = total - passive: what the subject's closed-loop reaction adds.

dT/dE is the first-order (linearised) flight model: the flight k-1 -> k is
the parabola under g_eff through the two measured impact points in the
measured flight time; its energy is perturbed by a change of the launch
velocity along the normal of the launching arm (the direction an impact
changes it, eq. 5.2), and the contact condition with the impacting arm
(the puck edge on the arm line, the arm turning at its measured speed)
is linearised in time and in the perturbation (implicit-function theorem).
See ``docs/energy-loop-decomposition.md`` for the choice of this estimator
against a replay of the arm trajectories, measured on synthetic studies.

Confidence intervals are percentile bootstraps: over the cycles of a subject
cell, and over subjects (cluster bootstrap, each drawn subject's cycles
entering whole) for the pooled cells.  The generator is seeded
(``numpy.random.default_rng(seed)``) and the cells are visited in sorted
order, so the table is deterministic.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd

from ..frames import Apparatus
from .energy import DE, DV, normalised_energy_loop
from .tidy import make_config

#: columns of stats/energy_loop_decomposition.csv, in order
DECOMPOSITION_COLUMNS = [
    "level",
    "subject",
    "tempo_ms",
    "vision",
    "total_slope",
    "total_slope_ci_low",
    "total_slope_ci_high",
    "passive_slope",
    "passive_slope_ci_low",
    "passive_slope_ci_high",
    "active_slope",
    "active_slope_ci_low",
    "active_slope_ci_high",
    "n",
]

#: bootstrap defaults (resamples, seed)
DEFAULT_BOOTSTRAP = {"n_boot": 1000, "seed": 0}

PASSIVE = "passive_dv_de"  # per-cycle passive slope (relative, dimensionless)
_NSIGN = {"left": 1.0, "right": -1.0}  # arm normal into the wedge = NSIGN * (cos mu, sin mu)
_PUSH = {"left": -1.0, "right": 1.0}  # arm speed towards the puck = PUSH * mu_dot


def puck_position(theta_abs_deg, r_m, arm) -> np.ndarray:
    """Puck centre (x, y) in the table frame (m) from |theta| at impact, r and the arm.

    A puck on the left arm has x < 0 (SPEC §2: theta from +y, positive to the left).
    """
    th = np.deg2rad(np.asarray(theta_abs_deg, float))
    r = np.asarray(r_m, float)
    sgn = np.where(np.asarray(arm) == "left", -1.0, 1.0)
    return np.stack([sgn * r * np.sin(th), r * np.cos(th)], axis=-1)


def arm_angle_at_contact(p, pivot, radius_m, arm) -> np.ndarray:
    """Arm angle mu (rad, from +y, counter-clockwise) whose line is tangent to the puck at p.

    The puck edge touches the arm line: NSIGN (p - pivot)·(cos mu, sin mu) = radius, the
    puck inside the wedge: mu = phi + NSIGN asin(radius / |p - pivot|), phi the polar
    angle of p - pivot from +y.
    """
    d = np.asarray(p, float) - np.asarray(pivot, float)
    dist = np.hypot(d[..., 0], d[..., 1])
    phi = np.arctan2(-d[..., 0], d[..., 1])
    k = np.where(np.asarray(arm) == "left", 1.0, -1.0)
    return phi + k * np.arcsin(np.clip(radius_m / dist, -1.0, 1.0))


def flight_time_sensitivity(
    p_prev, arm_prev, p_imp, arm_imp, flight_s, arm_speed_dps, apparatus: Apparatus
) -> np.ndarray:
    """dT/dE: change of the impact time per unit change of the flight's energy (s per m²/s²).

    First-order flight model (thesis §4.2.2 linearisation; eq. 5.1 flight, eq. 5.2 impact
    direction).  The flight is the parabola under g_eff from ``p_prev`` (launch, on arm
    ``arm_prev``) to ``p_imp`` (impact, on ``arm_imp``) in ``flight_s``.  The launch
    velocity is perturbed by eps along the launching arm's normal n0, so the puck at time
    tau after launch is displaced by eps n0 tau and the energy changes by dE = (v0·n0) eps.
    The contact gap G(t, eps) = (p(t) + eps n0 tau - pivot)·n1(mu(t)) - radius vanishes at
    the impact; dT/deps = -(dG/deps)/(dG/dt) with dG/deps = T n0·n1 and dG/dt = v⁻·n1 +
    NSIGN s mu_dot (the puck's approach speed relative to the arm, s the contact distance).

    Parameters
    ----------
    p_prev, p_imp : array (n, 2)
        Puck centre at the launching and at the impacting contact (m, table frame).
    arm_prev, arm_imp : array of str (n,)
        ``"left"`` / ``"right"``.
    flight_s : array (n,)
        Flight time T (s).
    arm_speed_dps : array (n,)
        Speed of the impacting arm towards the puck at impact (°/s, SPEC §4.7 sign).
    apparatus : Apparatus
        g_eff, puck radius and pivots.

    Returns
    -------
    array (n,)
        dT/dE (s / (m²/s²)); NaN where the contact is grazing (no approach speed).
    """
    g = apparatus.g_eff
    rho = apparatus.puck_radius_m
    p0, p1 = np.asarray(p_prev, float), np.asarray(p_imp, float)
    T = np.asarray(flight_s, float)
    arm_prev, arm_imp = np.asarray(arm_prev), np.asarray(arm_imp)
    piv = {"left": apparatus.pivot_left_xy, "right": apparatus.pivot_right_xy}
    pv0 = np.where((arm_prev == "left")[:, None], piv["left"], piv["right"])
    pv1 = np.where((arm_imp == "left")[:, None], piv["left"], piv["right"])
    k0 = np.where(arm_prev == "left", 1.0, -1.0)
    k1 = np.where(arm_imp == "left", 1.0, -1.0)
    mu0 = arm_angle_at_contact(p0, pv0, rho, arm_prev)
    mu1 = arm_angle_at_contact(p1, pv1, rho, arm_imp)
    n0 = k0[:, None] * np.stack([np.cos(mu0), np.sin(mu0)], -1)
    n1 = k1[:, None] * np.stack([np.cos(mu1), np.sin(mu1)], -1)
    u1 = np.stack([-np.sin(mu1), np.cos(mu1)], -1)
    # the parabola through both points in T (eq. 5.1)
    v0 = (p1 - p0) / T[:, None] + np.stack([np.zeros_like(T), 0.5 * g * T], -1)
    v_minus = v0 - np.stack([np.zeros_like(T), g * T], -1)
    push1 = np.where(arm_imp == "left", -1.0, 1.0)
    mu_dot = push1 * np.deg2rad(np.asarray(arm_speed_dps, float))
    s = np.sum((p1 - pv1) * u1, -1)
    dg_dt = np.sum(v_minus * n1, -1) + k1 * s * mu_dot
    dg_deps = T * np.sum(n0 * n1, -1)
    de_deps = np.sum(v0 * n0, -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = -(dg_deps / dg_dt) / de_deps
    out[~np.isfinite(out) | (dg_dt >= 0) | (de_deps <= 0)] = np.nan
    return out


def passive_cycle_slopes(cycles: pd.DataFrame, apparatus: Apparatus) -> pd.Series:
    """Per impact row: d(arm speed at impact)/d(flight energy) of the unreacting arm (°/s per m²/s²).

    = arm acceleration at impact x dT/dE (:func:`flight_time_sensitivity`), the flight
    being the one that ends at this row's impact and starts at the previous impact of
    the same recording (``impact_index`` - 1).  NaN where there is no previous impact.
    """
    keys = ["subject", "session", "run"]
    c = cycles.reset_index(drop=True)
    prev = c[keys + ["impact_index", "theta_impact_deg", "r_impact_m", "arm"]].copy()
    prev["impact_index"] = prev["impact_index"] + 1
    m = c[keys + ["impact_index"]].merge(prev, on=keys + ["impact_index"], how="left", suffixes=("", "_prev"))
    ok = m["arm"].notna().to_numpy() & np.isfinite(c["flight_time_s"].to_numpy(float))
    out = np.full(len(c), np.nan)
    if ok.any():
        cc = c[ok]
        mm = m[ok]
        p0 = puck_position(mm["theta_impact_deg"], mm["r_impact_m"], mm["arm"].to_numpy())
        p1 = puck_position(cc["theta_impact_deg"], cc["r_impact_m"], cc["arm"].to_numpy())
        dtde = flight_time_sensitivity(
            p0,
            mm["arm"].to_numpy(),
            p1,
            cc["arm"].to_numpy(),
            cc["flight_time_s"].to_numpy(float),
            cc["arm_velocity_impact_dps"].to_numpy(float),
            apparatus,
        )
        out[ok] = cc["arm_acceleration_impact_dps2"].to_numpy(float) * dtde
    return pd.Series(out, index=cycles.index, name="passive_dv_de_dps_per_m2s2")


def _ols_slope(x: np.ndarray, y: np.ndarray) -> float:
    xc = x - x.mean()
    sxx = float(xc @ xc)
    return float(xc @ (y - y.mean()) / sxx) if sxx > 0 else np.nan


def _nanmean(p: np.ndarray) -> float:
    return float(np.nanmean(p)) if np.isfinite(p).any() else np.nan


def _triple(total: float, passive: float) -> tuple[float, float, float]:
    return total, passive, total - passive


def _ci(draws: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    a = (1 - level) / 2
    return np.nanquantile(draws, a, axis=0), np.nanquantile(draws, 1 - a, axis=0)


def _subject_boot(x, y, pas, n_boot, rng) -> np.ndarray:
    n = len(x)
    idx = rng.integers(0, n, size=(n_boot, n))
    xs, ys = x[idx], y[idx]
    xc = xs - xs.mean(1, keepdims=True)
    sxx = np.einsum("ij,ij->i", xc, xc)
    with np.errstate(divide="ignore", invalid="ignore"):
        tot = np.einsum("ij,ij->i", xc, ys - ys.mean(1, keepdims=True)) / sxx
    with np.errstate(invalid="ignore"):
        ps = np.nanmean(pas[idx], 1)
    return np.column_stack([tot, ps, tot - ps])


def _pooled_boot(groups: list[tuple[np.ndarray, np.ndarray, np.ndarray]], n_boot, rng) -> np.ndarray:
    k = len(groups)
    # per subject sufficient statistics: n, Σx, Σy, Σxx, Σxy, Σpassive
    st = np.array([[len(x), x.sum(), y.sum(), x @ x, x @ y, np.nansum(p), np.isfinite(p).sum()] for x, y, p in groups])
    pick = rng.integers(0, k, size=(n_boot, k))
    counts = np.stack([np.bincount(row, minlength=k) for row in pick]).astype(float)
    n, sx, sy, sxx, sxy, sp, npas = (counts @ st[:, j] for j in range(7))
    with np.errstate(divide="ignore", invalid="ignore"):
        tot = (sxy - sx * sy / n) / (sxx - sx * sx / n)
        ps = sp / npas
    return np.column_stack([tot, ps, tot - ps])


def _row(level, subject, tempo, vision, est, lo, hi, n) -> dict[str, Any]:
    out: dict[str, Any] = {"level": level, "subject": subject, "tempo_ms": int(tempo), "vision": vision}
    for j, name in enumerate(("total", "passive", "active")):
        out[f"{name}_slope"] = est[j]
        out[f"{name}_slope_ci_low"] = lo[j]
        out[f"{name}_slope_ci_high"] = hi[j]
    out["n"] = int(n)
    return out


def decomposition_cycles(
    cycles: pd.DataFrame, apparatus: Apparatus | Mapping[str, Any], config: Mapping[str, Any] | None = None
) -> pd.DataFrame:
    """The selected cycles of the §5 energy loop with DE, DV and the per-cycle passive slope.

    ``PASSIVE`` = passive d(arm speed)/d(energy) x (cell mean energy / cell mean arm
    speed), the cells those of ``normalise_by`` (the same relative units as DV/DE).
    Rows whose passive slope cannot be computed (grazing contact) keep NaN there.
    """
    cfg = make_config(config)
    app = apparatus if isinstance(apparatus, Apparatus) else Apparatus.from_dict(dict(apparatus))
    c = cycles.copy()
    c["_passive_raw"] = passive_cycle_slopes(c, app)
    sel = c[c["selected"].astype(bool)]
    loop = normalised_energy_loop(sel, cfg)
    e, v = cfg["energy_variable"], cfg["velocity_variable"]
    g = loop.groupby(list(cfg["normalise_by"]), sort=False, observed=True)
    loop[PASSIVE] = loop["_passive_raw"] * g[e].transform("mean") / g[v].transform("mean")
    return loop.drop(columns=["_passive_raw"])


def energy_loop_decomposition(
    cycles: pd.DataFrame,
    apparatus: Apparatus | Mapping[str, Any],
    config: Mapping[str, Any] | None = None,
    n_boot: int = DEFAULT_BOOTSTRAP["n_boot"],
    seed: int = DEFAULT_BOOTSTRAP["seed"],
) -> pd.DataFrame:
    """Total / passive / active energy-loop slopes per subject x tempo x vision and pooled.

    Parameters
    ----------
    cycles : DataFrame
        The cycle table (SPEC §4.7, every impact row; the ``selected`` rows are used and
        the previous impact of each supplies the flight's start).
    apparatus : Apparatus or dict
        study.json ``apparatus`` (tilt, g, puck diameter, pivots).
    config : dict, optional
        Stats configuration (:data:`tidy.DEFAULT_CONFIG` keys: ``normalise_by``,
        ``energy_variable``, ``velocity_variable``, ``ci_level``, ``min_n``, ...).
    n_boot : int
        Bootstrap resamples (cycles within a subject cell; subjects for pooled cells).
    seed : int
        Seed of the bootstrap generator.

    Returns
    -------
    DataFrame
        :data:`DECOMPOSITION_COLUMNS`; ``level`` = ``pooled_cycles`` (``subject`` empty) or
        ``subject``; slopes dimensionless (Δv% per ΔE%); ``n`` cycles.  ``total_slope`` is the
        §5 slope over the same cycles as energy_loop.csv (pooled: its ``pooled_cycles``
        slope); the passive slope averages the cycles where it is defined (not grazing).

    References
    ----------
    Ronsse (2007) §3.4 (eq. 3.19), §4.2.2 (eq. 4.1), §8.3.3 (Fig. 8.5), §9.1.
    """
    cfg = make_config(config)
    t, vis, s = cfg["tempo"], cfg["vision"], cfg["subject"]
    loop = decomposition_cycles(cycles, apparatus, cfg)
    rng = np.random.default_rng(seed)
    level = cfg["ci_level"]
    rows = []
    for (tempo, vv), gc in loop.groupby([t, vis], sort=True, observed=True):
        groups, subj_rows = [], []
        for subj, gs in gc.groupby(s, sort=True, observed=True):
            x, y, p = (gs[c].to_numpy(float) for c in (DE, DV, PASSIVE))
            # every subject's cycles enter the pooled cell (energy_loop.csv's pooled_cycles slope
            # pools them all); a subject cell of its own needs min_n of them
            groups.append((x, y, p))
            if len(x) < cfg["min_n"]:
                continue
            est = _triple(_ols_slope(x, y), _nanmean(p))
            lo, hi = _ci(_subject_boot(x, y, p, n_boot, rng), level)
            subj_rows.append(_row("subject", str(subj), tempo, vv, est, lo, hi, len(x)))
        x, y, p = (np.concatenate([gr[j] for gr in groups]) for j in range(3))
        if len(x) < cfg["min_n"]:
            continue
        est = _triple(_ols_slope(x, y), _nanmean(p))
        if len(groups) >= 2:
            lo, hi = _ci(_pooled_boot(groups, n_boot, rng), level)
        else:
            lo = hi = np.full(3, np.nan)
        rows.append(_row("pooled_cycles", "", tempo, vv, est, lo, hi, len(x)))
        rows.extend(subj_rows)
    return pd.DataFrame(rows, columns=DECOMPOSITION_COLUMNS)
