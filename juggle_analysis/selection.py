"""Steady-state selection of cycles (§8.2.2, SPEC §4.8).

Rules, applied in this order; each excluded row gets the first reason that applies:

1. ``no_previous_impact``: the first event of the recording (no flight k−1→k).
2. abnormal impact or flight: the first label of the row's ``abnormal`` column
   (``frame_contact``, ``relaunch``, ``same_arm``, ``drop``, ``bad_acceleration``,
   ``bad_fit``, ``short_flight``, ``unattributed``; see ``juggle_analysis.impacts``).
3. ``previous_not_arm``: the flight k−1→k started at a non-arm event (frame contact, relaunch).
4. ``weak_stroke``: the arm speed at impact is below ``weak_stroke_frac`` (50 %) of the
   recording's median arm speed at impact (a failed stroke: a resting or barely moving arm;
   not in the thesis, which excludes "abnormal impacts" without a definition).
   ``flight_time``: |Δt − Δt*| > ``flight_time_tol_frac``·Δt* (far from the tempo).
5. runs: rows passing 1–4 form runs of successive impacts; a run shorter than
   ``min_run`` (4) gives ``short_run``; in each kept run the first ``drop_first`` (2)
   give ``run_start`` and the last ``drop_last`` (1) gives ``run_end``.
6. ``eyes_open`` (blocks without vision): the eyes were closed for at most
   ``eyes_closed_min_frac`` (80 %) of the flight; ``no_eye_data`` when that
   fraction is unknown. This rule is applied after the run trimming (the thesis
   selected steady-state cycles first, then kept those with closed eyes), so
   it does not split runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._fields import key

__all__ = ["SelectionConfig", "select_cycles"]


@dataclass(frozen=True)
class SelectionConfig:
    """Selection rules (§8.2.2 values where the thesis gives them)."""

    min_run: int = key(4, "runs of successive normal impacts shorter than this are dropped (§8.2.2)", "impacts", min=1)
    drop_first: int = key(2, "impacts dropped at the start of each run (§8.2.2)", "impacts", min=0)
    drop_last: int = key(1, "impacts dropped at the end of each run (§8.2.2)", "impacts", min=0)
    eyes_closed_min_frac: float = key(
        0.8, "without vision, keep flights with the eyes closed for more than this fraction (§8.2.2)", min=0, max=1
    )
    flight_time_tol_frac: float = key(
        0.4, "abnormal flight when |Δt − Δt*| > this × Δt* (not in the thesis)", min=0, min_exclusive=True
    )
    weak_stroke_frac: float = key(
        0.5, "abnormal impact when the arm speed is below this × the block's median (not in the thesis)", min=0
    )
    require_eye_data_without_vision: bool = key(
        True, "without vision, a recording without eye data cannot show closed eyes: its cycles are excluded"
    )


def select_cycles(
    cycles: pd.DataFrame, tempo_ms: float, vision: bool, config: SelectionConfig = SelectionConfig()
) -> pd.DataFrame:
    """Return a copy of ``cycles`` with ``selected`` (bool) and ``exclusion_reason`` (str, '' if kept).

    Needs the columns ``flight_time_s``, ``abnormal``, ``arm_velocity_impact_dps`` (optional),
    ``previous_event`` (kind of event k−1:
    'arm', 'frame' or '' when none) and, without vision, ``eyes_closed_frac``. Rows must be in time order.
    """
    c = cycles.copy()
    n = len(c)
    reason = np.full(n, "", dtype=object)
    prev = c["previous_event"].astype(str).to_numpy() if n else np.array([], dtype=str)
    ab = c["abnormal"].fillna("").astype(str).to_numpy() if n else np.array([], dtype=str)
    ft = c["flight_time_s"].to_numpy(dtype=float) if n else np.array([])
    tempo_s = float(tempo_ms) / 1000.0
    if n and "arm_velocity_impact_dps" in c and config.weak_stroke_frac > 0:
        sp = c["arm_velocity_impact_dps"].to_numpy(dtype=float)
        med = np.nanmedian(sp) if np.isfinite(sp).any() else np.nan
        weak = np.isfinite(sp) & (sp < config.weak_stroke_frac * med)
    else:
        weak = np.zeros(n, dtype=bool)
    for i in range(n):
        if prev[i] in ("", "nan", "none"):
            reason[i] = "no_previous_impact"
        elif ab[i]:
            reason[i] = ab[i].split(";")[0]
        elif prev[i] != "arm":
            reason[i] = "previous_not_arm"
        elif weak[i]:
            reason[i] = "weak_stroke"
        elif not (np.isfinite(ft[i]) and abs(ft[i] - tempo_s) <= config.flight_time_tol_frac * tempo_s):
            reason[i] = "flight_time"
    normal = reason == ""
    # runs of successive normal rows
    m = np.concatenate([[False], normal, [False]]).astype(np.int8)
    d = np.diff(m)
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    for s, e in zip(starts, stops, strict=True):
        if e - s < config.min_run:
            reason[s:e] = "short_run"
            continue
        reason[s : s + config.drop_first] = "run_start"
        if config.drop_last > 0:
            reason[e - config.drop_last : e] = "run_end"
    if not vision and n:
        ec = c["eyes_closed_frac"].to_numpy(dtype=float)
        keep = reason == ""
        unknown = ~np.isfinite(ec)
        if config.require_eye_data_without_vision:
            reason[keep & unknown] = "no_eye_data"
        reason[keep & ~unknown & ~(ec > config.eyes_closed_min_frac)] = "eyes_open"
    c["selected"] = reason == ""
    c["exclusion_reason"] = pd.array(reason.astype(str), dtype="str") if n else pd.array([], dtype="str")
    return c
