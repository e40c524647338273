"""The synthetic head–eye model: sensors invert C.1–C.2, helmet offset, Donders, drop-outs, truth."""

import numpy as np
from juggle.synthetic import headeye as he

from juggle_analysis import gaze as gz

ANTH = {"eye_back_m": 0.09, "eye_lateral_m": 0.01}
TILT, RATE = 12.5, 200.0


def test_pupils_are_inverse_of_c1_c2_and_markers_carry_the_helmet_offset():
    p = he.draw_headeye_subject(np.random.default_rng(31))
    rng = np.random.default_rng(310)
    res, tgt = he.simulate_calibration(p, rng, "B", 2, 10.0, RATE, 0.0, TILT, ANTH, noise=False)
    G = gz.table_to_ground_matrix(TILT)
    R_true = gz.fick_rotation(*np.deg2rad(res.head_fick_deg.T))
    for eye, xy, ok, los in (
        ("left", res.pupil_left_xy, res.valid_left, res.los_left_g),
        ("right", res.pupil_right_xy, res.valid_right, res.los_right_g),
    ):
        p_head = gz.eye_in_head_direction(xy[ok], p["eyes"][eye]["A"])
        expected = np.einsum("nji,nj->ni", R_true[ok], los[ok])
        np.testing.assert_allclose(p_head, expected, atol=1e-9)
        # noise-free fixation: the line of sight passes through the target
        e = res.eye_left_table if eye == "left" else res.eye_right_table
        ang = gz.angle_between(los, (tgt - e) @ G.T)
        assert np.rad2deg(ang).max() < 1e-6
    # measured orientation = true orientation · helmet offset (C.B); corrected by Mᵀ
    off = gz.fick_rotation(*np.deg2rad(p["helmet"]["offset_fick_deg"]))
    R_meas = gz.head_rotation(res.head_a @ G.T, res.head_b @ G.T, res.head_c @ G.T)
    np.testing.assert_allclose(R_meas, R_true @ off, atol=1e-12)
    # eye centres: planted offsets from C.18/C.19, reproduced by the override
    el, er = gz.eye_centres(
        res.head_a @ G.T,
        res.head_b @ G.T,
        res.head_c @ G.T,
        hold=off,
        override={e: p["eyes"][e]["centre_head_m"] for e in ("left", "right")},
    )
    np.testing.assert_allclose(el @ G, res.eye_left_table, atol=1e-12)
    el_nom, _ = gz.eye_centres(res.head_a @ G.T, res.head_b @ G.T, res.head_c @ G.T, hold=off, anthropometry=ANTH)
    d = np.linalg.norm(el_nom @ G - res.eye_left_table, axis=1)
    np.testing.assert_allclose(d, np.linalg.norm(p["eyes"]["left"]["centre_offset_m"]), atol=1e-12)


def test_tracker_noise_magnitude():
    p = he.draw_headeye_subject(np.random.default_rng(32))
    rng = np.random.default_rng(320)
    res, _ = he.simulate_calibration(p, rng, "A", 1, 10.0, RATE, 0.0, TILT, ANTH, noise=True)
    R_true = gz.fick_rotation(*np.deg2rad(res.head_fick_deg.T))
    ok = res.valid_left
    th_m, ph_m = gz.eye_in_head_angles(res.pupil_left_xy[ok], p["eyes"]["left"]["A"])
    th_t, ph_t = gz.direction_fick_angles(np.einsum("nji,nj->ni", R_true[ok], res.los_left_g[ok]))
    sd = np.rad2deg([np.std(th_m - th_t), np.std(ph_m - ph_t)])
    np.testing.assert_allclose(sd, p["tracker"]["noise_deg"], rtol=0.1)


def test_head_on_donders_surface_and_patterns():
    p = he.draw_headeye_subject(np.random.default_rng(33))
    rng = np.random.default_rng(330)
    res, _ = he.simulate_calibration(p, rng, "A", 2, 20.0, RATE, 0.0, TILT, ANTH)
    q = gz.donders_quaternions(*np.deg2rad(res.head_fick_deg.T))
    c = {k: p["donders"][k] for k in gz.COEFF_NAMES}
    d = gz.donders_residuals(q, c)
    sigma = np.deg2rad(p["donders"]["torsion_sd_deg"]) / 2
    assert np.sqrt(np.mean(d**2)) < 2 * sigma
    # pattern 2 is a circle of ~±28° yaw, ±24° pitch at ~25 °/s
    th, ph = res.head_fick_deg[:, 0], res.head_fick_deg[:, 1]
    assert 20 < th.max() < 35 and 18 < ph.max() < 27
    speed = np.hypot(np.gradient(th, 1 / RATE), np.gradient(ph, 1 / RATE))[int(RATE) :]  # after the ramp
    assert 18 < speed.mean() < 32
    # pattern 3 has deliberate torsion far off the surface
    res3, _ = he.simulate_calibration(p, rng, "A", 3, 20.0, RATE, 0.0, TILT, ANTH)
    assert np.abs(res3.head_fick_deg[:, 2]).max() > 20


def test_led_dropouts_at_eccentric_orientations():
    p = he.draw_headeye_subject(np.random.default_rng(34), {"helmet": {"led_cone_deg": [64.0, 64.0]}})
    rng = np.random.default_rng(340)
    res, _ = he.simulate_calibration(p, rng, "C", 1, 20.0, RATE, 0.0, TILT, ANTH)
    vis = res.marker_visible.all(axis=1)
    ecc = np.abs(res.head_fick_deg[:, 0])
    assert vis[ecc < 10].mean() > vis[ecc > 30].mean()
    assert 0.5 < vis.mean() < 1.0


def test_eyes_closed_block_has_occasional_openings_and_truth_table():
    p = he.draw_headeye_subject(np.random.default_rng(35), {"blinks": {"closed_opening_rate_per_min": [6.0, 6.0]}})
    rng = np.random.default_rng(350)
    t, puck, _ = he.period_one_puck(1.0, 60.0, RATE)
    res = he.simulate_headeye(t, puck, p, rng, False, TILT, ANTH)
    open_frac = res.valid_left.mean()
    assert 0.0 < open_frac < 0.2
    runs = np.sum(np.diff(res.valid_left.astype(int)) == 1)
    assert runs >= 2
    tab = res.truth_gaze_table()
    assert list(tab.columns) == ["time_s", "eye", "gx", "gy", "gz", "ex", "ey", "ez"]
    assert set(tab["eye"]) == {"left", "right", "cyclopean"}
    np.testing.assert_allclose(np.linalg.norm(tab[["gx", "gy", "gz"]].to_numpy(), axis=1), 1.0)


def test_vergence_on_the_target():
    p = he.draw_headeye_subject(np.random.default_rng(36))
    rng = np.random.default_rng(360)
    t, puck, _ = he.period_one_puck(0.8, 4.0, RATE)
    res = he.simulate_headeye(t, puck, p, rng, True, TILT, ANTH, noise=False)
    G = gz.table_to_ground_matrix(TILT)
    v = gz.vergence_point(res.eye_left_table @ G.T, res.los_left_g, res.eye_right_table @ G.T, res.los_right_g)
    ec = 0.5 * (res.eye_left_table + res.eye_right_table) @ G.T
    # the vergence distance is the eye–puck distance
    np.testing.assert_allclose(np.linalg.norm(v - ec, axis=1), np.linalg.norm(puck @ G.T - ec, axis=1), rtol=1e-6)


def test_calibration_schedule_follows_design():
    s = he.calibration_schedule(3, True)
    cal = [r for r in s if r["purpose"] == "calibration"]
    val = [r for r in s if r["purpose"] == "validation"]
    assert [(r["run"], r["after_block"]) for r in cal] == [(1, 0), (2, 3), (3, 6)]
    assert all(r["position"] == "A" and r["pattern"] == 1 and r["hold_s"] > 0 for r in cal)
    assert len(val) == 11 and ("A", 1) not in {(r["position"], r["pattern"]) for r in val}
    assert s.index(val[0]) == 1  # right after the beginning calibration
    assert len(he.calibration_schedule(3, False)) == 3
