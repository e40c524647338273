"""analyze_recording end to end on simulated lab-frame recordings (exact truth)."""

import numpy as np
import pytest
from test_analysis_simhelpers import make_recording, match_events, simulate

from juggle_analysis.cycles import CYCLE_COLUMNS
from juggle_analysis.frames import Apparatus
from juggle_analysis.recording import (
    AnalysisConfig,
    NoPuckError,
    SessionContext,
    analyze_recording,
    prepare_recording,
    recording_timeseries,
)

CASES = [
    (Apparatus(), 0.4, "sustained", 11, True),
    (Apparatus(), 1.0, "intermittent", 12, True),
    (Apparatus(tilt_deg=9.0, restitution=0.6, pivot_x_m=(-0.08, 0.08)), 0.6, "sustained", 13, False),
    (Apparatus(tilt_deg=15.0, restitution=0.42, pivot_x_m=(-0.04, 0.06)), 0.8, "intermittent", 14, True),
]


@pytest.fixture(scope="module")
def runs():
    out = []
    for app, tempo, mode, seed, vision in CASES:
        sim = simulate(app, tempo_s=tempo, n_impacts=40, mode=mode, seed=seed)
        rec, ctx = make_recording(sim, app, tempo * 1000, vision=vision, seed=seed)
        imp, cyc = analyze_recording(rec, ctx)
        out.append((sim, rec, ctx, imp, cyc, vision))
    return out


def test_columns_and_one_row_per_impact(runs):
    for sim, rec, _ctx, imp, cyc, vision in runs:
        assert list(cyc.columns[: len(CYCLE_COLUMNS)]) == CYCLE_COLUMNS
        assert len(cyc) == len(sim["truth"])
        assert set(cyc["arm"]) == {"left", "right"}
        assert (cyc["vision"] == ("with" if vision else "without")).all()
        assert cyc["tempo_ms"].iloc[0] == rec.sidecar["tempo_ms"]
        assert {"subject", "session", "run", "time_s", "arm", "kind", "abnormal"} <= set(imp.columns)
        # excluded rows all carry a reason, kept rows none
        assert ((cyc["exclusion_reason"] == "") == cyc["selected"]).all()
        assert np.isnan(cyc["gaze_error_lt5_frac"]).all()  # no calibration given


def test_cycle_metrics_against_truth(runs):
    for sim, _rec, _ctx, _imp, cyc, _vision in runs:
        tc = sim["cycles"]
        idx, d = match_events(cyc["impact_time_s"].to_numpy(), tc["impact_time_s"].to_numpy())
        assert np.all(d < 1e-3)
        m = cyc.iloc[idx].reset_index(drop=True)
        sel = slice(2, None)  # rows with a full t_{k-2}..t_k window in the truth

        def rel(c):
            return np.abs(m[c][sel] / tc[c][sel] - 1)

        def ab(c):
            return np.abs(m[c][sel] - tc[c][sel])

        assert np.percentile(rel("energy_midflight_m2s2"), 95) <= 0.01
        assert np.percentile(ab("sync_index"), 95) <= 0.05
        assert np.percentile(ab("activity_period_pct"), 95) <= 5.0
        assert np.percentile(rel("arm_sq_velocity_dps2"), 95) <= 0.05
        assert np.percentile(ab("flight_time_s"), 95) <= 0.002
        assert np.percentile(np.abs(m["theta_impact_deg"] - np.abs(sim["truth"]["theta_deg"])), 95) <= 0.3


def test_selection_keeps_the_steady_state(runs):
    for _sim, _rec, _ctx, _imp, cyc, vision in runs:
        # one uninterrupted steady run: all but the first event, two run starts and the run end
        # (and, without vision, the flights with open eyes) are kept
        kept = cyc["selected"].to_numpy()
        if vision:
            assert kept.sum() == len(cyc) - 4
        else:
            assert kept.sum() >= 0.5 * (len(cyc) - 4)
            assert set(cyc["exclusion_reason"]) <= {"", "no_previous_impact", "run_start", "run_end", "eyes_open"}
            assert (cyc.loc[kept, "eyes_closed_frac"] > 0.8).all()


def test_eyes_closed_fraction_from_validity():
    app = Apparatus()
    sim = simulate(app, tempo_s=0.6, n_impacts=16, mode="sustained", seed=21)
    rec, ctx = make_recording(sim, app, 600, vision=False, seed=21, eye_closed_open_frac=0.0)
    # open the eyes (both valid) during the 9th flight only
    ed = rec.load_eye()
    t8, t9 = sim["truth"]["time_s"][8], sim["truth"]["time_s"][9]
    half = (ed.time_s >= t8) & (ed.time_s < 0.5 * (t8 + t9))
    for side in (ed.left, ed.right):
        side.valid[half] = True
    _, cyc = analyze_recording(rec, ctx)
    i9 = int(np.argmin(np.abs(cyc["impact_time_s"] - t9)))
    assert cyc["eyes_closed_frac"][i9] == pytest.approx(0.5, abs=0.02)
    assert cyc["exclusion_reason"][i9] == "eyes_open"
    others = np.delete(cyc["eyes_closed_frac"].to_numpy()[1:], i9 - 1)
    assert np.allclose(others, 1.0)


def test_no_puck_is_a_clean_error():
    app = Apparatus()
    sim = simulate(app, tempo_s=0.6, n_impacts=6, seed=3)
    rec, ctx = make_recording(sim, app, 600, seed=3)
    ctx2 = SessionContext(transform=ctx.transform, apparatus=app, markers={**ctx.markers, "puck": "not_there"})
    with pytest.raises(NoPuckError, match="no puck marker 'not_there'"):
        analyze_recording(rec, ctx2)


def test_config_from_dict():
    cfg = AnalysisConfig.from_dict({"filter": {"arm_cutoff_hz": 8.0}, "selection": {"min_run": 5}})
    assert cfg.filter.arm_cutoff_hz == 8.0 and cfg.filter.head_cutoff_hz == 48.0 and cfg.selection.min_run == 5
    assert AnalysisConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown filter"):
        AnalysisConfig.from_dict({"filter": {"arm_cut": 8.0}})
    with pytest.raises(ValueError, match="sections"):
        AnalysisConfig.from_dict({"filtr": {}})


def test_timeseries_excerpt():
    app = Apparatus()
    sim = simulate(app, tempo_s=1.0, n_impacts=12, mode="intermittent", seed=4)
    rec, ctx = make_recording(sim, app, 1000, seed=4)
    df = recording_timeseries(rec, ctx, t0=2.0, duration_s=5.0)
    assert list(df.columns) == [
        "time_s",
        "arm_left_deg",
        "arm_right_deg",
        "puck_theta_deg",
        "gaze_table_theta_deg",
        "arm_left_dps",
        "arm_right_dps",
        "rest_left",
        "rest_right",
    ]
    assert df["time_s"].iloc[0] == pytest.approx(2.0) and len(df) == 1000
    mu_true = np.rad2deg(sim["arms"]["left"](df["time_s"].to_numpy())[0])
    assert np.max(np.abs(df["arm_left_deg"] - mu_true)) < 0.05
    # intermittent strokes: the arms rest part of the time, and rest means slow
    assert 0.1 < df["rest_left"].mean() < 0.9
    assert (df.loc[df["rest_left"], "arm_left_dps"].abs() <= 5).all()


def test_gaze_stage_is_wired_when_a_calibration_is_given():
    app = Apparatus()
    sim = simulate(app, tempo_s=0.6, n_impacts=10, mode="sustained", seed=31)
    rec, ctx = make_recording(sim, app, 600, vision=True, seed=31)
    A = np.array([[0.002, 0.0, -0.6], [0.0, -0.002, 0.4]])  # pixels → (sinθcosφ, −sinφ), C.17
    ctx.calibration = {"eyes": {"left": {"A": A}, "right": {"A": A}}, "hold": np.eye(3)}
    ctx.anthropometry = {"eye_back_m": 0.09, "eye_lateral_m": 0.01}
    _, cyc = analyze_recording(rec, ctx)
    assert np.isnan(cyc["gaze_error_lt5_frac"].iloc[0])  # no flight before the first impact
    g = cyc["gaze_error_lt5_frac"].iloc[1:]
    assert g.notna().all() and ((g >= 0) & (g <= 1)).all()
    ts = recording_timeseries(rec, ctx, t0=1.0, duration_s=2.0)
    assert ts["gaze_table_theta_deg"].notna().any()
    # without calibration the gaze columns are NaN but the eyes-closed fraction is still there
    ctx.calibration = None
    _, cyc2 = analyze_recording(rec, ctx)
    assert cyc2["gaze_error_lt5_frac"].isna().all() and (cyc2["eyes_closed_frac"].iloc[1:] == 0).all()


def test_prepared_signals_are_lazy_and_filtered_per_role():
    from juggle_analysis.signals import lowpass_zero_phase

    app = Apparatus()
    sim = simulate(app, tempo_s=0.6, n_impacts=8, seed=41)
    rec, ctx = make_recording(sim, app, 600, seed=41)
    ed = rec.load_eye()
    ed.left.x[100:104] = np.nan  # a blink
    ed.left.valid[100:104] = False
    prep = prepare_recording(rec.load_markers(), ed, rec.sidecar, ctx)
    raw = ctx.transform.apply(rec.load_markers()["head_a"])
    assert np.allclose(prep.markers["head_a"], lowpass_zero_phase(raw, 200.0, 48.0), equal_nan=True)
    assert np.allclose(prep.markers["puck"], ctx.transform.apply(rec.load_markers()["puck"]))  # unfiltered
    lx = prep.eye["left_xy"]
    assert np.isnan(lx[100:104, 0]).all() and np.isfinite(lx[:100]).all()
    assert np.allclose(
        lx, lowpass_zero_phase(np.stack([ed.left.x, ed.left.y], -1), 200.0, 48.0, max_gap_samples=10), equal_nan=True
    )
