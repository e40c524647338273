"""Calibration (C.2.2) and validation (C.3) on synthetic recordings of the head–eye model."""

import json

import numpy as np
import pandas as pd
import pytest
from juggle.synthetic import headeye as he

from juggle_analysis import gaze as gz

ANTH = {"eye_back_m": 0.09, "eye_lateral_m": 0.01}
TILT = 12.5
RATE = 200.0
OPTOTRAK_NOISE_M = 1e-4  # 0.1 mm, applied by the synth helper's sensor model in the real generator


def recording(p, rng, position="A", pattern=1, hold_s=3.0, noise=True, clock_s=0.0):
    res, tgt = he.simulate_calibration(
        p, rng, position, pattern, 20.0, RATE, hold_s, TILT, ANTH, noise=noise, clock_s=clock_s
    )
    ta, tb, tc = res.markers_with_dropouts()
    if noise:
        ta, tb, tc = (m + rng.normal(0, OPTOTRAK_NOISE_M, m.shape) for m in (ta, tb, tc))
    return res, tgt, ta, tb, tc


def fit(res, tgt, ta, tb, tc, hold_s=3.0, **kw):
    return gz.fit_calibration(
        ta,
        tb,
        tc,
        tgt,
        res.pupil_left_xy,
        res.pupil_right_xy,
        res.valid_left,
        res.valid_right,
        RATE,
        TILT,
        hold_s,
        ANTH,
        **kw,
    )


def rel_frobenius(A_fit, A_true):
    A_fit, A_true = np.asarray(A_fit)[:2], np.asarray(A_true)[:2]
    return np.linalg.norm(A_fit - A_true) / np.linalg.norm(A_true)


def mapping_error_deg(A_fit, A_true, half_range_deg=30.0):
    """Max angle between planted and recovered pupil→eye-in-head directions over ±range."""
    g = np.deg2rad(np.linspace(-half_range_deg, half_range_deg, 13))
    th, ph = np.meshgrid(g, g)
    p = np.stack([np.cos(th) * np.cos(ph), np.sin(th) * np.cos(ph), -np.sin(ph)], -1).reshape(-1, 3)
    xy = gz.pupil_from_direction(p, A_true)
    return np.rad2deg(gz.angle_between(gz.eye_in_head_direction(xy, A_fit), p)).max()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_A_recovered_within_3pct_with_exact_eye_centres(seed):
    p = he.draw_headeye_subject(
        np.random.default_rng(seed), {"eyes": {"centre_offset_sd_m": 0.0}, "helmet": {"led_cone_deg": [63.0, 65.0]}}
    )
    rng = np.random.default_rng(1000 + seed)
    res, tgt, ta, tb, tc = recording(p, rng)
    # the recording really holds the nuisances the fit must cope with
    assert (~res.valid_left).mean() > 0.005 and res.saccade.any()
    assert (~res.marker_visible).any()
    cal = fit(res, tgt, ta, tb, tc)
    for eye in ("left", "right"):
        A0 = p["eyes"][eye]["A"]
        assert rel_frobenius(cal.eyes[eye].A, A0) < 0.03
        c = cal.eyes[eye]
        # Table C.1 statistics: zero-mean residuals, SD of the order of the noise (tracker 0.1°)
        assert abs(c.resid_mean_theta_deg) < 0.05 and abs(c.resid_mean_phi_deg) < 0.05
        assert 0.05 < c.resid_sd_theta_deg < 0.5 and 0.05 < c.resid_sd_phi_deg < 0.5
        # blinks and saccades were excluded automatically
        assert not (c.used & ~(res.valid_left if eye == "left" else res.valid_right)).any()
        assert not (c.used & res.saccade).any()
    # the hold matrix is the planted helmet rotation (C.B)
    off = gz.fick_rotation(*np.deg2rad(p["helmet"]["offset_fick_deg"]))
    assert np.rad2deg(gz.angle_between(cal.hold[:, 0], off[:, 0])) < 0.05


def test_fit_without_robust_exclusion_is_worse():
    """The automatic exclusion matters: OLS on all valid samples is biased by the saccades."""
    p = he.draw_headeye_subject(
        np.random.default_rng(4),
        {"eyes": {"centre_offset_sd_m": 0.0}, "fixation": {"microsaccade_rate_hz": [0.8, 0.8]}},
    )
    rng = np.random.default_rng(44)
    res, tgt, ta, tb, tc = recording(p, rng)
    cal = fit(res, tgt, ta, tb, tc)
    ok = res.valid_left & np.isfinite(ta).all(1) & np.isfinite(tb).all(1) & np.isfinite(tc).all(1)
    M = gz.table_to_ground_matrix(TILT)
    d = gz.target_in_head(ta @ M.T, tb @ M.T, tc @ M.T, tgt @ M.T, cal.hold, ANTH)["left"]
    X = np.column_stack([res.pupil_left_xy, np.ones(len(ok))])[ok]
    A_ols = np.vstack([np.linalg.lstsq(X, d[ok, 1], rcond=None)[0], np.linalg.lstsq(X, d[ok, 2], rcond=None)[0]])
    A0 = p["eyes"]["left"]["A"]
    assert rel_frobenius(cal.eyes["left"].A, A0) < rel_frobenius(A_ols, A0)


@pytest.mark.parametrize("seed", [5, 6])
def test_displaced_eye_centres_mapping_within_half_degree(seed):
    p = he.draw_headeye_subject(np.random.default_rng(seed))
    off = np.array([p["eyes"][e]["centre_offset_m"] for e in ("left", "right")])
    assert np.abs(off).max() > 0.001  # centres really displaced by millimetres
    rng = np.random.default_rng(2000 + seed)
    cal = fit(*recording(p, rng))
    for eye in ("left", "right"):
        assert mapping_error_deg(cal.eyes[eye].A, p["eyes"][eye]["A"], 30.0) < 0.5


def _validation_rows(p, rng, noise, cal=None):
    if cal is None:
        cal = fit(*recording(p, rng, noise=noise))
    rows = []
    for pos in "ABCD":
        for pat in (1, 2, 3):
            res, tgt, ta, tb, tc = recording(p, rng, pos, pat, hold_s=0.0, noise=noise)
            g = gz.compute_gaze(
                ta, tb, tc, res.pupil_left_xy, res.pupil_right_xy, res.valid_left, res.valid_right, cal, TILT, ANTH
            )
            rows.append(gz.validate_gaze(g, tgt, TILT, RATE, subject="01", session="1", position=pos, pattern=pat))
    return cal, pd.concat(rows, ignore_index=True)


def test_validation_noise_free_below_0p2_deg():
    p = he.draw_headeye_subject(np.random.default_rng(8))
    _, rows = _validation_rows(p, np.random.default_rng(80), noise=False)
    for eye in ("left", "right"):
        assert (rows[f"{eye}_dalpha_mean_deg"] < 0.2).all(), rows[f"{eye}_dalpha_mean_deg"].max()
    t2 = gz.table_c2(rows)
    assert list(t2.index) == [(pos, f"P{k}") for pos in "ABCD" for k in (1, 2, 3)]


def test_validation_realistic_noise_and_tables():
    p = he.draw_headeye_subject(np.random.default_rng(9))
    rng = np.random.default_rng(90)
    cal, rows = _validation_rows(p, rng, noise=True)
    t2 = gz.table_c2(rows)
    for eye in ("left", "right"):
        m = t2[(f"Δ|α|_{eye}", "mean")]
        sd = t2[(f"Δθ_{eye}", "SD")]
        assert (m < 1.0).all()
        # Table C.1/C.2 SDs are 0.24–3.5°: ours are of that order (above the 0.1° tracker noise)
        assert ((sd > 0.1) & (sd < 2.0)).all()
        assert (t2[(f"Δθ_{eye}", "mean")].abs() < 0.5).all()
    # the thesis's final row: the end-of-session calibration recording checked with the first fit
    end = rows.query("position == 'A' and pattern == 1").assign(check="end")
    t2e = gz.table_c2(pd.concat([rows, end], ignore_index=True))
    assert len(t2e) == 13 and t2e.index[-1] == ("A", "P1 (end)")
    # Fig. C.4 data
    res0, _, *_ = recording(p, np.random.default_rng(91))
    fc4 = gz.calibration_samples(cal, res0.pupil_left_xy, res0.pupil_right_xy)
    assert list(fc4.columns) == ["eye", "x_px", "y_px", "target_h", "target_v", "fitted_h", "fitted_v", "used"]
    # the thesis's columns
    top = list(dict.fromkeys(c[0] for c in t2.columns))
    assert top == ["θ_h", "φ_h", "ψ_h", "Δθ_left", "Δφ_left", "Δ|α|_left", "Δθ_right", "Δφ_right", "Δ|α|_right"]
    # head ranges like Table C.2: ±35° yaw at A, shifted to the left at B, to the right at C; torsion in P3
    lo_b, hi_b = rows.query("position == 'B' and pattern == 1")[["head_theta_min_deg", "head_theta_max_deg"]].iloc[0]
    lo_c, hi_c = rows.query("position == 'C' and pattern == 1")[["head_theta_min_deg", "head_theta_max_deg"]].iloc[0]
    assert hi_b > 35 and lo_c < -35 and lo_b > -30 and hi_c < 30
    psi3 = rows.query("pattern == 3")["head_psi_max_deg"]
    psi1 = rows.query("pattern == 1")["head_psi_max_deg"]
    assert psi3.min() > 20 and psi1.max() < 12
    # Table C.1 with the thesis's rows (subject × θ/φ) and columns (calibration × eye × mean/SD)
    crow = pd.concat(
        [
            gz.calibration_rows(cal, subject="S1", session="1", calibration="first"),
            gz.calibration_rows(cal, subject="S1", session="1", calibration="second"),
        ]
    )
    t1 = gz.table_c1(crow, order=["first", "second"])
    assert list(t1.index) == [("S1", "θ"), ("S1", "φ")]
    assert t1.shape == (2, 8)
    assert t1.columns[0] == ("first", "Left eye [deg]", "mean")


def test_session_calibrations_drift_and_interpolation():
    p = he.draw_headeye_subject(np.random.default_rng(11), {"a_offset_drift_per_h": 0.01})
    rng = np.random.default_rng(110)
    times = [0.0, 1800.0, 3600.0]
    cals = []
    for t in times:
        c = fit(*recording(p, rng, clock_s=t))
        c.time_s = t
        cals.append(c)
    drift = gz.calibration_drift(cals, labels=["beginning", "middle", "end"])
    assert set(drift.columns) >= {"from_calibration", "to_calibration", "eye", "mean_drift_deg", "max_drift_deg"}
    # planted drift of the offsets over 30 min, in degrees
    for eye in ("left", "right"):
        planted = np.rad2deg(np.linalg.norm(p["a_offset_drift_per_h"][eye]) * 0.5)
        got = drift.query("eye == @eye and from_calibration == 'beginning'")["mean_drift_deg"].iloc[0]
        assert abs(got - planted) < 0.1 + 0.2 * planted
    # a block centred at 45 min: interpolation between middle and end; nearest takes one of them
    mid = gz.calibration_for_time(cals, 2700.0)
    A_expected = 0.5 * (cals[1].eyes["left"].A + cals[2].eyes["left"].A)
    np.testing.assert_allclose(mid.eyes["left"].A, A_expected)
    near = gz.calibration_for_time(cals, 2000.0, method="nearest")
    assert near is cals[1]
    A_true_at = np.array(p["eyes"]["left"]["A"])
    A_true_at[:, 2] += 0.75 * np.asarray(p["a_offset_drift_per_h"]["left"])
    assert mapping_error_deg(mid.eyes["left"].A, A_true_at, 20) < mapping_error_deg(
        cals[0].eyes["left"].A, A_true_at, 20
    )


def test_bad_inputs_raise():
    p = he.draw_headeye_subject(np.random.default_rng(12))
    rng = np.random.default_rng(120)
    res, tgt, ta, tb, tc = recording(p, rng)
    with pytest.raises(ValueError):
        fit(res, tgt, ta * np.nan, tb, tc)  # no valid hold sample
    with pytest.raises(ValueError):
        gz.fit_calibration(
            ta,
            tb,
            tc,
            np.zeros((5, 3)),
            res.pupil_left_xy,
            res.pupil_right_xy,
            res.valid_left,
            res.valid_right,
            RATE,
            TILT,
            3.0,
            ANTH,
        )


def test_subject_params_json_and_truth_keys():
    p = he.draw_headeye_subject(np.random.default_rng(13))
    s = json.loads(json.dumps({"sub-01": p}))
    A = np.array(s["sub-01"]["eyes"]["left"]["A"])
    assert A.shape == (2, 3)
    # magnitudes like C.20
    assert 0.006 < A[0, 0] < 0.01 and 0.006 < A[1, 1] < 0.01 and abs(A[0, 1]) < 0.002
    for k in ("helmet", "donders", "pursuit", "blinks", "head"):
        assert k in s["sub-01"]
