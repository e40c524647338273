"""The cycle table (SPEC §4.7): one row per arm impact k, i.e. the pair
(flight k−1→k, impact k), with every required column.

Choices written down here:
* Rows are the arm impacts (``kind == 'arm'``) of the event table; non-arm
  events (frame contacts, relaunch throws) are in the impact table only, and
  make the next arm impact's row abnormal (``previous_event``).
  ``impact_index`` is the row's ``event_index`` in the impact table.
* t_{k−1}, t_{k−2} are the times of the previous one and two events of any
  kind; ``previous_event`` is the kind of event k−1 ('arm', 'frame', 'lost'
  when tracking was lost during the flight, '' for the first event).
* The energy at mid-flight is evaluated on the flight's known-g parabola fit
  (the puck is not filtered), at (t_{k−1} + t_k)/2.
* Sync index and squared velocity use the filtered arm angular velocities
  (°/s, 10 Hz by default, central differences); the activity period uses the
  signals given for it (see ``recording.FilterConfig.arm_activity_cutoff_hz``).
* ``eyes_closed_frac`` is the fraction of the eye-tracker samples (on the
  Optotrak clock) in [t_{k−1}, t_k] with no valid pupil in either eye.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .metrics import activity_period_pct, mean_square, puck_energy, sync_index

__all__ = ["CYCLE_COLUMNS", "build_cycle_table", "eyes_closed_fraction"]

CYCLE_COLUMNS = [
    "subject",
    "session",
    "run",
    "tempo_ms",
    "vision",
    "impact_index",
    "impact_time_s",
    "arm",
    "flight_time_s",
    "theta_impact_deg",
    "r_impact_m",
    "arm_velocity_impact_dps",
    "arm_acceleration_impact_dps2",
    "energy_midflight_m2s2",
    "sync_index",
    "activity_period_pct",
    "arm_sq_velocity_dps2",
    "gaze_error_lt5_frac",
    "pursuit_gain_mid",
    "eyes_closed_frac",
    "selected",
    "exclusion_reason",
]


def eyes_closed_fraction(t_eye_s, valid_left, valid_right, t0, t1):
    """Fraction of eye samples with t0 ≤ t < t1 where neither pupil is valid; NaN when there are none."""
    t_eye_s = np.asarray(t_eye_s, dtype=float)
    closed = ~(np.asarray(valid_left, bool) | np.asarray(valid_right, bool))
    cum = np.concatenate([[0], np.cumsum(closed)])
    t0 = np.asarray(t0, dtype=float)
    t1 = np.asarray(t1, dtype=float)
    ok = np.isfinite(t0) & np.isfinite(t1)
    i0 = np.searchsorted(t_eye_s, np.where(ok, t0, 0.0), side="left")
    i1 = np.searchsorted(t_eye_s, np.where(ok, t1, 0.0), side="left")
    n = i1 - i0
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = (cum[i1] - cum[i0]) / n
    return np.where(ok & (n > 0), frac, np.nan)


def build_cycle_table(
    impacts,
    t,
    arm_v_dps: dict,
    arm_a_dps2: dict,
    g_eff: float,
    meta: dict,
    eye=None,
    gaze_metrics: pd.DataFrame | None = None,
    rest_velocity_dps: float = 5.0,
    rest_acceleration_dps2: float = 20.0,
    activity_v_dps: dict | None = None,
    activity_a_dps2: dict | None = None,
    activity_min_burst_samples: int = 0,
) -> pd.DataFrame:
    """Cycle rows (without the selection columns' values, filled by ``selection.select_cycles``).

    impacts : ``ImpactResult``; t : sample times (s); arm_v_dps / arm_a_dps2 : {'left', 'right'} →
    signed angular velocity (°/s) / acceleration (°/s²) on ``t``; meta : subject, session, run,
    tempo_ms, vision (bool); eye : None or (t_eye_on_optotrak_clock, valid_left, valid_right);
    gaze_metrics : None or one row per event (aligned with ``impacts.events``) with
    ``gaze_error_lt5_frac`` and ``pursuit_gain_mid``; activity_v_dps / activity_a_dps2 : the
    signals the activity criterion is applied to (default: arm_v_dps / arm_a_dps2).
    """
    av = activity_v_dps or arm_v_dps
    aa = activity_a_dps2 or arm_a_dps2
    ev = impacts.events
    te = ev["time_s"].to_numpy()
    ne = te.size
    t_prev = np.concatenate([[np.nan], te[:-1]]) if ne else te
    t_prev2 = np.concatenate([[np.nan, np.nan], te[:-2]])[:ne] if ne else te
    fb = ev["flight_before"].to_numpy()
    contiguous = np.concatenate([[False], np.diff(fb) == 1]) if ne else np.zeros(0, bool)
    kind = ev["kind"].astype(str).to_numpy()
    prev_kind = np.concatenate([[""], kind[:-1]]) if ne else kind
    prev_kind = np.where(contiguous | (prev_kind == ""), prev_kind, "lost")

    # energy at mid-flight on the known-g parabola of the flight before impact k
    tmid = 0.5 * (t_prev + te)
    fl = impacts.flights
    okf = (fb >= 0) & contiguous
    energy = np.full(ne, np.nan)
    if okf.any():
        pos, vel = impacts.flight_position(fb[okf], tmid[okf], g_eff)
        energy[okf] = puck_energy(pos[:, 1], vel, g_eff)
        good_fit = fl["n_samples"].to_numpy()[fb[okf]] >= 3
        energy[np.flatnonzero(okf)[~good_fit]] = np.nan

    si = sync_index(t, arm_v_dps["left"], arm_v_dps["right"], t_prev, te)
    act = np.full(ne, np.nan)
    sq = np.full(ne, np.nan)
    arm = ev["arm"].astype(str).to_numpy()
    for side in ("left", "right"):
        m = arm == side
        if m.any():
            act[m] = activity_period_pct(
                t,
                av[side],
                aa[side],
                t_prev2[m],
                te[m],
                rest_velocity_dps,
                rest_acceleration_dps2,
                activity_min_burst_samples,
            )
            sq[m] = mean_square(t, arm_v_dps[side], t_prev2[m], te[m])
    if eye is not None:
        closed = eyes_closed_fraction(eye[0], eye[1], eye[2], t_prev, te)
    else:
        closed = np.full(ne, np.nan)
    if gaze_metrics is not None:
        if len(gaze_metrics) != ne:
            raise ValueError(f"gaze metrics have {len(gaze_metrics)} rows for {ne} events")
        gerr = gaze_metrics["gaze_error_lt5_frac"].to_numpy(dtype=float)
        gain = gaze_metrics["pursuit_gain_mid"].to_numpy(dtype=float)
    else:
        gerr = np.full(ne, np.nan)
        gain = np.full(ne, np.nan)

    out = pd.DataFrame(
        {
            "subject": meta.get("subject"),
            "session": meta.get("session"),
            "run": meta.get("run"),
            "tempo_ms": meta.get("tempo_ms"),
            "vision": "with" if meta.get("vision") else "without",
            "impact_index": ev["event_index"].to_numpy(),
            "impact_time_s": te,
            "arm": arm,
            "flight_time_s": te - t_prev,
            "theta_impact_deg": np.abs(ev["theta_deg"].to_numpy()),
            "r_impact_m": ev["r_m"].to_numpy(),
            "arm_velocity_impact_dps": ev["arm_velocity_dps"].to_numpy(),
            "arm_acceleration_impact_dps2": ev["arm_acceleration_dps2"].to_numpy(),
            "energy_midflight_m2s2": energy,
            "sync_index": si,
            "activity_period_pct": act,
            "arm_sq_velocity_dps2": sq,
            "gaze_error_lt5_frac": gerr,
            "pursuit_gain_mid": gain,
            "eyes_closed_frac": closed,
            "restitution": ev["restitution"].to_numpy(),
            "abnormal": ev["abnormal"].to_numpy(),
            "previous_event": prev_kind,
        }
    )
    out = out[kind == "arm"].reset_index(drop=True)
    return out
