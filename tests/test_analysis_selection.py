"""Steady-state selection rules (SPEC §4.8) on hand-made cycle tables."""

import numpy as np
import pandas as pd

from juggle_analysis.selection import SelectionConfig, select_cycles


def table(n, tempo=0.6, abnormal=None, prev=None, ft=None, closed=None):
    return pd.DataFrame(
        {
            "flight_time_s": ft if ft is not None else np.full(n, tempo),
            "abnormal": abnormal if abnormal is not None else [""] * n,
            "previous_event": prev if prev is not None else ["arm"] * n,
            "eyes_closed_frac": closed if closed is not None else np.ones(n),
        }
    )


def test_run_trimming_and_short_runs():
    ab = [""] * 12
    ab[7] = "same_arm"
    prev = ["arm"] * 12
    prev[0] = ""
    c = select_cycles(table(12, abnormal=ab, prev=prev), 600, True)
    r = c["exclusion_reason"].tolist()
    # row 0 first event; run 1..6 (6 rows): drop 1, 2 and 6; row 7 abnormal; run 8..11 (4 rows): keep 10
    assert r == [
        "no_previous_impact",
        "run_start",
        "run_start",
        "",
        "",
        "",
        "run_end",
        "same_arm",
        "run_start",
        "run_start",
        "",
        "run_end",
    ]
    assert c["selected"].tolist() == [x == "" for x in r]
    c = select_cycles(table(3), 600, True)
    assert (c["exclusion_reason"] == "short_run").all()


def test_flight_time_and_previous_event_rules():
    ft = np.full(10, 0.6)
    ft[4] = 0.95
    prev = ["arm"] * 10
    prev[8] = "frame"
    c = select_cycles(table(10, ft=ft, prev=prev), 600, True)
    assert c["exclusion_reason"][4] == "flight_time"
    assert c["exclusion_reason"][8] == "previous_not_arm"
    # rows 0-3 form a 4-run: 0,1 start, 3 end, 2 kept
    assert c["selected"].tolist()[:4] == [False, False, True, False]
    c = select_cycles(table(10, ft=ft, prev=prev), 600, True, SelectionConfig(flight_time_tol_frac=0.7))
    assert c["exclusion_reason"][4] != "flight_time"


def test_weak_stroke_rule():
    t = table(10)
    t["arm_velocity_impact_dps"] = [50, 48, 52, 49, 20, 51, 50, 47, 53, 50.0]
    c = select_cycles(t, 600, True)
    assert c["exclusion_reason"][4] == "weak_stroke"
    assert select_cycles(t, 600, True, SelectionConfig(weak_stroke_frac=0.3))["exclusion_reason"][4] != "weak_stroke"


def test_eyes_closed_rule_without_vision_only():
    closed = np.array([1, 1, 1, 0.5, 0.85, 0.8, np.nan, 1, 1, 1])
    c = select_cycles(table(10, closed=closed), 600, False)
    r = c["exclusion_reason"].tolist()
    assert r[3] == "eyes_open" and r[5] == "eyes_open" and r[4] == "" and r[6] == "no_eye_data"
    assert r[:2] == ["run_start", "run_start"] and r[-1] == "run_end"
    c = select_cycles(table(10, closed=closed), 600, True)
    assert c["selected"].sum() == 7
