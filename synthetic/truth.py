"""Ground truth of a simulated recording (SPEC §9, docs/design.md).

Everything here is computed from the noise-free continuous trajectories of
the simulation: the true impacts (event-driven, exact times) and the
per-cycle values of SPEC §4.7 with the same names and definitions:

* ``flight_time_s`` = t_k - t_{k-1} (previous arm impact);
* ``theta_impact_deg`` |theta| of the puck centre at impact, ``r_impact_m``;
* ``arm_velocity_impact_dps`` speed of the impacting arm towards the puck
  (PUSH * mu_dot, positive when pushing), ``arm_acceleration_impact_dps2``
  its time derivative (negative = decelerating);
* ``energy_midflight_m2s2`` g_eff*y + |v|^2/2 at the middle of the flight;
* ``sync_index`` = int v_r v_l / sqrt(int v_r^2 int v_l^2) over the flight;
* ``activity_period_pct`` % of t_{k-2}..t_k with |v| > 5 deg/s OR
  |a| > 20 deg/s^2 (impacting arm); ``arm_sq_velocity_dps2`` mean v^2 there;
* ``gaze_error_lt5_frac``, ``pursuit_gain_mid`` from the true line of sight
  of the head-eye model; ``eyes_closed_frac`` fraction of the flight with the
  eyes closed (no valid pupil in either eye).

Integrals use a 500 Hz grid of the analytic arm trajectories (trapezoid).
``steady_state`` describes what happened physically, so that an ideal analyst
with perfect data reproduces it: SPEC §4.8's rules applied to the TRUE events,
with the thresholds of the config's [truth] table (the values of
``juggle_analysis.selection.SelectionConfig``'s defaults). Impact k is normal
when the flight k-1 -> k started at an arm impact (not a frame contact,
relaunch throw or the recording start), on the other arm, the puck is not lost
after it (drop), its arm speed is >= 50 % of the recording's median (a failed
stroke otherwise) and |dt - dt*| <= 40 % dt*. A planned lapse that leaves a
physically normal impact and flight is a normal impact. Runs of >= 4 normal
impacts, minus the first two and the last one, are steady. ``selected`` adds
the eyes-closed rule (> 80 % of the flight) for blocks without vision;
``exclusion_reason`` gives the first rule that excluded the row (names as in
juggle_analysis.selection).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from juggle_analysis.cycles import CYCLE_COLUMNS as ANALYSIS_CYCLE_COLUMNS
from juggle_analysis.metrics import cumulative_trapezoid

from .config import load_defaults
from .physics import PUSH, Wiper, arm_frame

FINE_HZ = 500.0
CYCLE_COLUMNS = [
    *ANALYSIS_CYCLE_COLUMNS,
    "mode",
    "steady_state",
]


def _next_event_kinds(sim) -> list:
    """Kind of the event after each arm impact ('impact', 'frame', 'lost',
    'launch' or 'none' at the end of the recording)."""
    out = []
    ev = sim.events
    idx = {id(e): m for m, e in enumerate(ev)}
    for imp in sim.impacts:
        m = idx.get(id(imp))
        out.append(ev[m + 1]["kind"] if m is not None and m + 1 < len(ev) else "none")
    return out


def sample_puck(sim, t):
    """Puck centre (x, y) in the table plane at times t (NaN while hidden or
    before the first launch)."""
    t = np.asarray(t, float)
    out = np.full((t.size, 2), np.nan)
    for seg in sim.segments:
        if seg.p0 is None:
            continue
        lo, hi = np.searchsorted(t, [seg.t0, seg.t1], "left")
        if hi <= lo:
            continue
        tau = t[lo:hi] - seg.t0
        out[lo:hi, 0] = seg.p0[0] + seg.v0[0] * tau
        out[lo:hi, 1] = seg.p0[1] + seg.v0[1] * tau - 0.5 * sim.app.g_eff * tau * tau
    return out


def puck_state_at(sim, t):
    """(p, v) of the puck at a scalar time t (None when hidden)."""
    for seg in sim.segments:
        if seg.t0 <= t < seg.t1 and seg.p0 is not None:
            tau = t - seg.t0
            g = sim.app.g_eff
            return (
                np.array([seg.p0[0] + seg.v0[0] * tau, seg.p0[1] + seg.v0[1] * tau - 0.5 * g * tau * tau]),
                np.array([seg.v0[0], seg.v0[1] - g * tau]),
            )
    return None


def impacts_table(sim) -> pd.DataFrame:
    """True arm impacts: SPEC §9 columns plus ``arm_angle_deg``, ``lapse``
    (the lapse planned at this impact for the following stroke; it may leave
    no physical trace), ``after`` (kind of the previous event: impact,
    launch, frame) and ``abnormal`` (same arm twice in a row, or not preceded
    by an arm impact; the full physical rules are in cycles_table)."""
    rows = []
    prev = "none"
    kinds = [(e["t"], e["kind"]) for e in sim.events]
    j = 0
    for i in sim.impacts:
        while j < len(kinds) and not (kinds[j][0] == i["t"] and kinds[j][1] == "impact"):
            prev = kinds[j][1]
            j += 1
        after = prev
        prev = "impact"
        j += 1
        i["abnormal"] = bool(i.get("same_arm") or after != "impact")
        i["after"] = after
        p = i["p"]
        rows.append(
            {
                "time_s": i["t"],
                "arm": i["side"],
                "theta_deg": math.degrees(math.atan2(-p[0], p[1])),
                "r_m": float(np.hypot(*p)),
                "arm_velocity_dps": math.degrees(PUSH[i["side"]] * i["mu_dot"]),
                "arm_acceleration_dps2": math.degrees(PUSH[i["side"]] * i["mu_ddot"]),
                "restitution": i["e"],
                "arm_angle_deg": math.degrees(i["mu"]),
                "lapse": i.get("lapse", ""),
                "after": i["after"],
                "abnormal": i["abnormal"],
            }
        )
    cols = [
        "time_s",
        "arm",
        "theta_deg",
        "r_m",
        "arm_velocity_dps",
        "arm_acceleration_dps2",
        "restitution",
        "arm_angle_deg",
        "lapse",
        "after",
        "abnormal",
    ]
    return pd.DataFrame(rows, columns=cols)


def _fine_integrals(sim, tf, eyes_valid):
    """Running integrals (trapezoid) on the fine grid ``tf`` of the arm-velocity products (deg²/s),
    the impacting arm's activity indicators and the eyes-closed indicator."""
    mL, vL, aL = sim.arms["left"].eval_array(tf)
    mR, vR, aR = sim.arms["right"].eval_array(tf)
    vLd, vRd = np.degrees(vL), np.degrees(vR)
    aLd, aRd = np.degrees(aL), np.degrees(aR)
    c = {
        "lr": cumulative_trapezoid(tf, vLd * vRd),
        "ll": cumulative_trapezoid(tf, vLd * vLd),
        "rr": cumulative_trapezoid(tf, vRd * vRd),
    }
    actL = ((np.abs(vLd) > 5) | (np.abs(aLd) > 20)).astype(float)
    actR = ((np.abs(vRd) > 5) | (np.abs(aRd) > 20)).astype(float)
    c["act_left"], c["act_right"] = cumulative_trapezoid(tf, actL), cumulative_trapezoid(tf, actR)
    if eyes_valid is None:
        open_ind = np.zeros(tf.size)
        for a, b in sim.eyes_open:
            lo, hi = np.searchsorted(tf, [a, b])
            open_ind[lo:hi] = 1.0
    else:
        te, me = eyes_valid
        idx = np.clip(np.searchsorted(te, tf, "right") - 1, 0, len(te) - 1)
        open_ind = np.asarray(me, float)[idx]
    c["closed"] = cumulative_trapezoid(tf, 1.0 - open_ind)
    return c


def _previous_event_kinds(sim) -> list[str]:
    """Per true arm impact, the kind of the event before it ('none' at the recording start)."""
    times = [e["t"] for e in sim.events]
    kinds = [e["kind"] for e in sim.events]
    prev_kind = []
    j = 0
    for i in sim.impacts:
        while j < len(times) and times[j] < i["t"]:
            j += 1
        kk = j - 1
        while kk >= 0 and times[kk] == i["t"] and kinds[kk] == "impact":
            kk -= 1
        prev_kind.append(kinds[kk] if kk >= 0 else "none")
    return prev_kind


def _cycle_row(sim, k, tk, side, tf, c) -> dict:
    """The SPEC §4.7 values of true impact ``k`` (module doc)."""
    imp = sim.impacts[k]

    def integral(cum, a, b):
        return np.interp(b, tf, cum) - np.interp(a, tf, cum)

    p = imp["p"]
    t1 = tk[k]
    t0 = tk[k - 1] if k >= 1 else np.nan
    tm2 = tk[k - 2] if k >= 2 else np.nan
    ft = t1 - t0
    row = {
        "impact_index": k,
        "impact_time_s": t1,
        "arm": side[k],
        "flight_time_s": ft,
        "theta_impact_deg": abs(math.degrees(math.atan2(-p[0], p[1]))),
        "r_impact_m": float(np.hypot(*p)),
        "arm_velocity_impact_dps": math.degrees(PUSH[side[k]] * imp["mu_dot"]),
        "arm_acceleration_impact_dps2": math.degrees(PUSH[side[k]] * imp["mu_ddot"]),
    }
    if k >= 1:
        st = puck_state_at(sim, 0.5 * (t0 + t1))
        row["energy_midflight_m2s2"] = (
            sim.app.g_eff * st[0][1] + 0.5 * float(st[1] @ st[1]) if st is not None else np.nan
        )
        den = math.sqrt(max(integral(c["rr"], t0, t1) * integral(c["ll"], t0, t1), 0.0))
        row["sync_index"] = integral(c["lr"], t0, t1) / den if den > 0 else np.nan
        row["eyes_closed_frac"] = integral(c["closed"], t0, t1) / ft if ft > 0 else np.nan
    else:
        row["energy_midflight_m2s2"] = row["sync_index"] = row["eyes_closed_frac"] = np.nan
    if k >= 2 and t1 > tm2:
        ca = c["act_left"] if side[k] == "left" else c["act_right"]
        cs = c["ll"] if side[k] == "left" else c["rr"]
        row["activity_period_pct"] = 100.0 * integral(ca, tm2, t1) / (t1 - tm2)
        row["arm_sq_velocity_dps2"] = integral(cs, tm2, t1) / (t1 - tm2)
    else:
        row["activity_period_pct"] = row["arm_sq_velocity_dps2"] = np.nan
    return row


def _exclusion_reasons(sim, df, rules) -> np.ndarray:
    """The first SPEC §4.8 rule that makes each true impact abnormal ('' = normal)."""
    imps = sim.impacts
    n = len(imps)
    T = sim.tempo_ms / 1000.0
    tol = float(rules["flight_time_tol_frac"])
    prev_kind = _previous_event_kinds(sim)
    next_kind = _next_event_kinds(sim)
    speed = df["arm_velocity_impact_dps"].to_numpy(float)
    med = float(np.nanmedian(speed)) if np.isfinite(speed).any() else np.nan
    weak = np.isfinite(speed) & (speed < float(rules["weak_stroke_frac"]) * med)
    ft_all = df["flight_time_s"].to_numpy(float)
    reason = np.full(n, "", dtype=object)
    for k, imp in enumerate(imps):
        if k == 0 or prev_kind[k] == "none":
            reason[k] = "no_previous_impact"
        elif next_kind[k] == "lost":
            reason[k] = "drop"
        elif prev_kind[k] == "launch":
            reason[k] = "relaunch"
        elif prev_kind[k] != "impact":
            reason[k] = "previous_not_arm"
        elif imp.get("same_arm"):
            reason[k] = "same_arm"
        elif weak[k]:
            reason[k] = "weak_stroke"
        elif not (np.isfinite(ft_all[k]) and abs(ft_all[k] - T) <= tol * T):
            reason[k] = "flight_time"
    return reason


def _steady_runs(reason: np.ndarray, rules) -> np.ndarray:
    """Steady impacts: runs of >= ``min_run`` normal impacts minus ``drop_first`` and
    ``drop_last``; the reasons of the others in a run are set (``short_run``, ``run_start``,
    ``run_end``) in place."""
    n = reason.size
    normal = reason == ""
    steady = np.zeros(n, bool)
    n_first, n_last, min_run = int(rules["drop_first"]), int(rules["drop_last"]), int(rules["min_run"])
    k = 0
    while k < n:
        if not normal[k]:
            k += 1
            continue
        j = k
        while j < n and normal[j]:
            j += 1
        if j - k < min_run:
            reason[k:j] = "short_run"
        else:
            reason[k : k + n_first] = "run_start"
            if n_last > 0:
                reason[j - n_last : j] = "run_end"
            steady[k + n_first : j - n_last] = True
        k = j
    return steady


def cycles_table(sim, meta: dict, gaze=None, eyes_valid=None, rules: dict | None = None) -> pd.DataFrame:
    """SPEC §4.7 rows, one per true arm impact (see module doc).

    Parameters
    ----------
    sim : RecordingSim
        The simulated recording.
    meta : dict
        subject, session, run, tempo_ms, vision (bool).
    gaze : callable, optional
        (t_array) -> (err_deg, gain) arrays for the gaze columns (NaN without it).
    eyes_valid : (t, mask), optional
        Samples at which a pupil is valid in either eye (default: the simulation's eyes-open
        intervals).
    rules : dict, optional
        The [truth] table of the generator config (default: that of ``synthetic/defaults.toml``).

    Returns
    -------
    pandas.DataFrame
        Columns :data:`CYCLE_COLUMNS`.
    """
    imps = sim.impacts
    n = len(imps)
    if n == 0:
        return pd.DataFrame(columns=CYCLE_COLUMNS)
    tk = np.array([i["t"] for i in imps], float)
    side = [i["side"] for i in imps]
    tf = np.arange(0.0, sim.duration_s + 1e-9, 1.0 / FINE_HZ)
    c = _fine_integrals(sim, tf, eyes_valid)
    df = pd.DataFrame([_cycle_row(sim, k, tk, side, tf, c) for k in range(n)])
    if gaze is not None and n > 1:
        g_err, g_gain = gaze(tk)
        df["gaze_error_lt5_frac"] = g_err
        df["pursuit_gain_mid"] = g_gain
    else:
        df["gaze_error_lt5_frac"] = np.nan
        df["pursuit_gain_mid"] = np.nan
    # normal impacts and steady state: SPEC §4.8 on the TRUE events (module doc)
    rules = dict(load_defaults()["truth"] if rules is None else rules)
    reason = _exclusion_reasons(sim, df, rules)
    steady = _steady_runs(reason, rules)
    df["steady_state"] = steady
    vision = bool(meta["vision"])
    closed_ok = df["eyes_closed_frac"].to_numpy() > float(rules["eyes_closed_min_frac"])
    sel = steady & (vision | closed_ok)
    reason[steady & ~sel] = "eyes_open"
    df["selected"] = sel
    df["exclusion_reason"] = reason.astype(str)
    df["mode"] = sim.mode
    for key in ("subject", "session", "run", "tempo_ms"):
        df[key] = meta[key]
    df["vision"] = "with" if vision else "without"
    return df[CYCLE_COLUMNS]


#: relative energy perturbation of the energy-loop counterfactual (± this fraction of E)
ENERGY_LOOP_DELTA = 0.01
ENERGY_LOOP_COLUMNS = ["subject", "tempo_ms", "vision", "total_slope", "passive_slope", "n"]


def _perturbed_arm_speed(sim, wiper, k: int, rel: float) -> float:
    """Speed of the impacting arm (°/s, PUSH sign) when flight k-1 -> k carries (1 + rel) E.

    The arms keep the trajectories the simulation gave them (the plan frozen: nothing
    re-plans between impact k-1 and the perturbed contact).  The energy changes through
    the launch velocity along the launching arm's normal (the direction an impact
    changes it, eq. 5.2): v0 + eps n0 with eps²/2 + (v0·n0) eps = rel E.  The perturbed
    puck is followed from mid-flight (past the launching arm); its contact comes within
    a few % of the flight of the real one, so the scan looks first up to a tenth of a
    flight past the real contact (the rest only when no contact lies there).  NaN when it
    does not meet the same arm.
    """
    prev, imp = sim.impacts[k - 1], sim.impacts[k]
    g = sim.app.g_eff
    p0, v0 = np.asarray(prev["p"], float), np.asarray(prev["v_plus"], float)
    _, n0 = arm_frame(prev["mu"], prev["side"])
    energy = g * p0[1] + 0.5 * float(v0 @ v0)
    b = float(v0 @ n0)
    eps = -b + math.sqrt(b * b + 2.0 * rel * energy)
    v1 = v0 + eps * n0
    tau = 0.5 * (imp["t"] - prev["t"])
    p_mid = p0 + v1 * tau + np.array([0.0, -0.5 * g * tau * tau])
    v_mid = v1 + np.array([0.0, -g * tau])
    ev = wiper.next_event(prev["t"] + tau, p_mid, v_mid, sim.arms, imp["t"] + tau, scan_first_s=1.2 * tau)
    if ev.kind != "impact" or ev.side != imp["side"]:
        return math.nan
    return math.degrees(PUSH[ev.side] * ev.mu_dot)


def energy_loop_cycles(sim, cycles: pd.DataFrame, delta: float = ENERGY_LOOP_DELTA) -> pd.DataFrame:
    """Counterfactual passive response of each selected cycle (SPEC §11 truth).

    For every selected (steady-state) row of ``cycles`` (:func:`cycles_table`): the
    flight's energy perturbed by ±``delta`` E with the arm plans frozen; returns the
    rows' subject, tempo_ms, vision, energy, arm velocity and ``dv_de`` = Δ(arm speed
    at the next impact) / ΔE (°/s per m²/s²).
    """
    wiper = Wiper(sim.app, scan_dt=1e-3, scan_chunk_s=1.0)
    sel = cycles[cycles["selected"].astype(bool)]
    rows = []
    for _, r in sel.iterrows():
        k = int(r["impact_index"])
        e = float(r["energy_midflight_m2s2"])
        hi = _perturbed_arm_speed(sim, wiper, k, delta)
        lo = _perturbed_arm_speed(sim, wiper, k, -delta)
        rows.append(
            {
                "subject": r["subject"],
                "tempo_ms": int(r["tempo_ms"]),
                "vision": r["vision"],
                "energy": e,
                "arm_velocity": float(r["arm_velocity_impact_dps"]),
                "dv_de": (hi - lo) / (2.0 * delta * e),
            }
        )
    return pd.DataFrame(rows, columns=["subject", "tempo_ms", "vision", "energy", "arm_velocity", "dv_de"])


def _slope(x: np.ndarray, y: np.ndarray) -> float:
    xc = x - x.mean()
    return float(xc @ (y - y.mean()) / (xc @ xc))


def energy_loop_truth(per_cycle: pd.DataFrame, min_n: int = 3) -> pd.DataFrame:
    """``truth/energy_loop.tsv`` from :func:`energy_loop_cycles` rows of the whole study.

    Per subject x tempo x vision (Δx% normalised by the cell means, SPEC §5):
    ``total_slope`` = OLS slope of Δv% on ΔE% of the noise-free cycles,
    ``passive_slope`` = mean over the cycles of dv_de x Ē / v̄ (the counterfactual,
    relative as in §5); pooled rows (``subject`` empty) per tempo x vision: the OLS
    slope over the pooled cycles of every subject (also those with fewer than ``min_n`` in the
    cell, which get no row of their own) and the mean of the pooled per-cycle passive slopes.
    ``n`` = cycles.
    """
    d = per_cycle.copy()
    cell = ["subject", "tempo_ms", "vision"]
    g = d.groupby(cell, sort=False)
    em, vm = g["energy"].transform("mean"), g["arm_velocity"].transform("mean")
    d["de"] = (d["energy"] - em) / em * 100.0
    d["dv"] = (d["arm_velocity"] - vm) / vm * 100.0
    d["pas"] = d["dv_de"] * em / vm
    rows = []
    for (tempo, vis), gc in d.groupby(["tempo_ms", "vision"], sort=True):
        for s, gs in gc.groupby("subject", sort=True):
            if len(gs) < min_n:
                continue
            x, y = gs["de"].to_numpy(float), gs["dv"].to_numpy(float)
            rows.append([s, int(tempo), vis, _slope(x, y), float(np.nanmean(gs["pas"])), len(gs)])
        # the pooled cell pools every subject's cycles, as Fig. 8.5's pooled slope does
        if len(gc) >= min_n:
            x, y = gc["de"].to_numpy(float), gc["dv"].to_numpy(float)
            rows.append(["", int(tempo), vis, _slope(x, y), float(np.nanmean(gc["pas"])), len(gc)])
    return pd.DataFrame(rows, columns=ENERGY_LOOP_COLUMNS)
