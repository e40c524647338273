"""Flight gaze metrics (§8.3.3) and compute_gaze end to end on synthetic juggling."""

import numpy as np
import pandas as pd
import pytest
from juggle.synthetic import headeye as he

from juggle_analysis import gaze as gz

ANTH = {"eye_back_m": 0.09, "eye_lateral_m": 0.01}
TILT, RATE = 12.5, 200.0


def noisy(res, rng):
    return [m + rng.normal(0, 1e-4, m.shape) for m in res.markers_with_dropouts()]


@pytest.fixture(scope="module")
def subject_and_calibration():
    p = he.draw_headeye_subject(np.random.default_rng(21))
    rng = np.random.default_rng(210)
    res, tgt = he.simulate_calibration(p, rng, "A", 1, 20.0, RATE, 3.0, TILT, ANTH)
    a, b, c = noisy(res, rng)
    cal = gz.fit_calibration(
        a, b, c, tgt, res.pupil_left_xy, res.pupil_right_xy, res.valid_left, res.valid_right, RATE, TILT, 3.0, ANTH
    )
    return p, cal


@pytest.mark.parametrize("tempo", [0.4, 1.0])
def test_thesis_gaze_finding_holds_with_vision(subject_and_calibration, tempo):
    p, cal = subject_and_calibration
    rng = np.random.default_rng(int(tempo * 1000))
    t, puck, imps = he.period_one_puck(tempo, 24.0, RATE)
    res = he.simulate_headeye(t, puck, p, rng, True, TILT, ANTH)
    a, b, c = noisy(res, rng)
    g = gz.compute_gaze(
        a, b, c, res.pupil_left_xy, res.pupil_right_xy, res.valid_left, res.valid_right, cal, TILT, ANTH
    )
    m = gz.flight_gaze_metrics(t, g, puck, imps)
    assert list(m.index) == list(range(1, len(imps)))
    assert m["gaze_error_lt5_frac"].mean() > 0.60  # §8.3.3: > 63 % on average
    assert m["pursuit_gain_mid"].median() > 0.8  # §8.3.3: > 0.8 at mid-flight
    assert m["eyes_closed_frac"].mean() < 0.1  # blinks only
    # the analysis agrees with the truth: the measured cyclopean line of sight is within ~1° of it
    err = np.rad2deg(gz.angle_between(g[["cyc_gx", "cyc_gy", "cyc_gz"]].to_numpy(), res.los_cyc_g))
    assert np.nanmedian(err) < 1.0
    # the oculocentric division of labour (seed 003): the head moves far less than the gaze
    head_speed = np.nanmedian(np.abs(np.gradient(g["head_theta_deg"].to_numpy(), 1 / RATE)))
    gaze_speed = np.nanmedian(np.abs(np.gradient(g["cyc_theta_deg"].to_numpy(), 1 / RATE)))
    assert head_speed < 0.5 * gaze_speed
    # gaze–table intersection near the puck's angle on the table (Fig. 8.2)
    puck_theta = np.rad2deg(np.arctan2(-puck[:, 0], puck[:, 1]))
    d = np.abs(g["gaze_table_theta_deg"].to_numpy() - puck_theta)
    assert np.nanmedian(d) < 5.0


def test_eyes_closed_without_vision(subject_and_calibration):
    p, cal = subject_and_calibration
    rng = np.random.default_rng(7)
    t, puck, imps = he.period_one_puck(0.6, 20.0, RATE)
    res = he.simulate_headeye(t, puck, p, rng, False, TILT, ANTH)
    g = gz.compute_gaze(
        *noisy(res, rng), res.pupil_left_xy, res.pupil_right_xy, res.valid_left, res.valid_right, cal, TILT, ANTH
    )
    m = gz.flight_gaze_metrics(t, g, puck, imps)
    assert (m["eyes_closed_frac"] > 0.8).mean() > 0.8
    assert g["eyes_closed"].to_numpy().sum() == (~res.valid_left & ~res.valid_right).sum()


def _synthetic_gaze_df(eye, gaze_dir):
    n = len(gaze_dir)
    d = {f"cyc_{k}": np.full(n, v) for k, v in zip(("ex", "ey", "ez"), eye, strict=True)}
    d.update(cyc_tx=gaze_dir[:, 0], cyc_ty=gaze_dir[:, 1], cyc_tz=gaze_dir[:, 2])
    d["eyes_closed"] = np.zeros(n, bool)
    return pd.DataFrame(d)


def test_metrics_against_known_gain_and_error():
    """Puck circling the eye; gaze at half its azimuth → gain 0.5; gaze on it → gain 1."""
    t = np.arange(0, 4.0, 1 / RATE)
    eye = np.array([0.0, -0.4, 0.5])
    az = np.deg2rad(30) * np.sin(2 * np.pi * 0.5 * t)  # ±30°, flights between the extremes
    imps = (np.arange(5) + 0.5) * 1.0  # extremes of the sine: 0.5, 1.5, …
    rad = 0.9
    puck = eye + rad * np.column_stack([np.sin(az), np.cos(az), np.zeros_like(az)])
    on = _synthetic_gaze_df(eye, np.column_stack([np.sin(az), np.cos(az), np.zeros_like(az)]))
    m = gz.flight_gaze_metrics(t, on, puck, imps[imps < t[-1]])
    np.testing.assert_allclose(m["pursuit_gain_mid"], 1.0, atol=1e-3)
    np.testing.assert_allclose(m["gaze_error_lt5_frac"], 1.0)
    half = _synthetic_gaze_df(eye, np.column_stack([np.sin(az / 2), np.cos(az / 2), np.zeros_like(az)]))
    m = gz.flight_gaze_metrics(t, half, puck, imps[imps < t[-1]])
    np.testing.assert_allclose(m["pursuit_gain_mid"], 0.5, atol=1e-3)
    # fraction with |az/2| < 5°: the error is |az|/2 (deg), analytic fraction of the flight
    frac_expected = np.mean(np.abs(np.rad2deg(az[(t >= 0.5) & (t < 1.5)])) / 2 < 5)
    np.testing.assert_allclose(m["gaze_error_lt5_frac"].iloc[0], frac_expected, atol=0.01)


def test_helmet_led_dropout_gives_nan_not_a_wrong_angle(subject_and_calibration):
    p, cal = subject_and_calibration
    rng = np.random.default_rng(3)
    t, puck, _ = he.period_one_puck(0.8, 2.0, RATE)
    res = he.simulate_headeye(t, puck, p, rng, True, TILT, ANTH)
    a, b, c = res.head_a.copy(), res.head_b.copy(), res.head_c.copy()
    b[50:60] = np.nan
    g = gz.compute_gaze(
        a, b, c, res.pupil_left_xy, res.pupil_right_xy, res.valid_left, res.valid_right, cal, TILT, ANTH
    )
    cols = ["head_theta_deg", "left_gx", "right_gx", "cyc_gx", "table_x", "gaze_table_theta_deg"]
    assert g.loc[50:59, cols].isna().all().all()
    ok = res.valid_left & res.valid_right
    ok[50:60] = False
    assert g.loc[ok, cols].notna().all().all()
    assert not g.loc[50:59, "eyes_closed"].any() or not ok[50:60].any()


def test_compute_gaze_shape_errors(subject_and_calibration):
    _, cal = subject_and_calibration
    with pytest.raises(ValueError):
        gz.compute_gaze(
            np.zeros((5, 3)),
            np.zeros((5, 3)),
            np.zeros((4, 3)),
            np.zeros((5, 2)),
            np.zeros((5, 2)),
            np.ones(5, bool),
            np.ones(5, bool),
            cal,
            TILT,
            ANTH,
        )
