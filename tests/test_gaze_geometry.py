"""Appendix C geometry against independent computations (scipy rotations, least squares)."""

import numpy as np
from scipy.spatial.transform import Rotation

from juggle_analysis.gaze import donders
from juggle_analysis.gaze import geometry as geo

RNG = np.random.default_rng(20240501)

# helmet markers in the head frame (H1 fwd, H2 left, H3 up), relative to their barycentre
W, H = 0.075, 0.06
LOCAL = {"a": np.array([0.0, 0.0, -2 * H / 3]), "b": np.array([0.0, -W, H / 3]), "c": np.array([0.0, W, H / 3])}


def markers(R, origin):
    """Marker triplets for rotations R (N,3,3) with barycentre at origin (N,3)."""
    return tuple(origin + np.einsum("nij,j->ni", R, LOCAL[k]) for k in "abc")


def test_fick_rotation_matches_scipy():
    n = 200
    ang = RNG.uniform(-np.pi, np.pi, size=(n, 3))
    ang[:, 1] = RNG.uniform(-np.pi / 2, np.pi / 2, n)
    R = geo.fick_rotation(ang[:, 0], ang[:, 1], ang[:, 2])
    ref = Rotation.from_euler("ZYX", ang).as_matrix()
    np.testing.assert_allclose(R, ref, atol=1e-12)
    th, ph, ps = geo.fick_angles_from_matrix(R)
    np.testing.assert_allclose(np.column_stack([th, ph, ps]), ang, atol=1e-9)


def test_head_fick_angles_recover_planted():
    n = 500
    th = RNG.uniform(-np.deg2rad(60), np.deg2rad(60), n)
    ph = RNG.uniform(-np.deg2rad(45), np.deg2rad(45), n)
    ps = RNG.uniform(-np.deg2rad(35), np.deg2rad(35), n)
    R = Rotation.from_euler("ZYX", np.column_stack([th, ph, ps])).as_matrix()
    ta, tb, tc = markers(R, RNG.normal(0, 1, (n, 3)))
    got = geo.head_fick_angles(ta, tb, tc)
    np.testing.assert_allclose(np.column_stack(got), np.column_stack([th, ph, ps]), atol=1e-10)
    np.testing.assert_allclose(geo.head_rotation(ta, tb, tc), R, atol=1e-12)


def test_nan_in_nan_out():
    R = np.repeat(np.eye(3)[None], 4, axis=0)
    ta, tb, tc = markers(R, np.zeros((4, 3)))
    tb = tb.copy()
    tb[2] = np.nan
    th, ph, ps = geo.head_fick_angles(ta, tb, tc)
    assert np.isnan([th[2], ph[2], ps[2]]).all() and np.isfinite(th[[0, 1, 3]]).all()
    el, er = geo.eye_centres(ta, tb, tc, anthropometry={"eye_back_m": 0.09, "eye_lateral_m": 0.01})
    assert np.isnan(el[2]).all() and np.isfinite(el[[0, 1, 3]]).all()


def test_offset_correction_zero_on_hold_and_exact_angles_elsewhere():
    off = Rotation.from_euler("ZYX", np.deg2rad([4.0, -3.0, 5.0])).as_matrix()
    n_hold = 50
    # hold: true head = identity, helmet rotated by off about its barycentre
    Rh = np.repeat(off[None], n_hold, axis=0)
    ha, hb, hc = markers(Rh, np.tile([0.1, 0.2, 1.5], (n_hold, 1)))
    M = geo.hold_matrix(ha, hb, hc)
    np.testing.assert_allclose(M, off, atol=1e-12)
    got = np.column_stack(geo.head_fick_angles(ha, hb, hc, hold=M))
    np.testing.assert_allclose(got, 0.0, atol=1e-12)
    # a known head rotation
    true = np.deg2rad([[25.0, -15.0, 10.0], [-40.0, 30.0, -20.0]])
    Rt = Rotation.from_euler("ZYX", true).as_matrix()
    ta, tb, tc = markers(Rt @ off, np.zeros((2, 3)))
    got = np.column_stack(geo.head_fick_angles(ta, tb, tc, hold=M))
    np.testing.assert_allclose(got, true, atol=1e-12)
    # without the correction the angles are wrong by degrees
    raw = np.column_stack(geo.head_fick_angles(ta, tb, tc))
    assert np.max(np.abs(raw - true)) > np.deg2rad(2)


def test_eye_centres_c18_c19_and_override():
    R = Rotation.from_euler("ZYX", [[0.3, -0.2, 0.1]]).as_matrix()
    o = np.array([[0.5, -0.1, 1.2]])
    ta, tb, tc = markers(R, o)
    el, er = geo.eye_centres(ta, tb, tc, anthropometry={"eye_back_m": 0.09, "eye_lateral_m": 0.01})
    # in the head frame: left eye 0.09 behind, W/3 + 0.01 to the left, H/9 up
    loc_l = R[0].T @ (el[0] - o[0])
    loc_r = R[0].T @ (er[0] - o[0])
    np.testing.assert_allclose(loc_l, [-0.09, W / 3 + 0.01, H / 9], atol=1e-12)
    np.testing.assert_allclose(loc_r, [-0.09, -W / 3 - 0.01, H / 9], atol=1e-12)
    assert 0.06 < np.linalg.norm(el - er) < 0.08  # interocular distance ~0.07 m (C.3.1)
    ov = {"left": [-0.1, 0.03, 0.0], "right": [-0.1, -0.031, 0.002]}
    el2, er2 = geo.eye_centres(ta, tb, tc, override=ov)
    np.testing.assert_allclose(R[0].T @ (el2[0] - o[0]), ov["left"], atol=1e-12)
    np.testing.assert_allclose(R[0].T @ (er2[0] - o[0]), ov["right"], atol=1e-12)


def test_eye_in_head_roundtrip_and_c1_c2():
    A = np.array([[0.0076, 0.0006, -0.0005], [-0.0002, 0.0089, -0.0013]])  # C.20
    n = 300
    th = RNG.uniform(-0.6, 0.6, n)
    ph = RNG.uniform(-0.5, 0.5, n)
    p = np.column_stack([np.cos(th) * np.cos(ph), np.sin(th) * np.cos(ph), -np.sin(ph)])
    xy = geo.pupil_from_direction(p, A)
    np.testing.assert_allclose(geo.eye_in_head_direction(xy, A), p, atol=1e-12)
    # C.1, C.2 written out literally
    x, y = xy[:, 0], xy[:, 1]
    phi = np.arcsin(-A[1, 0] * x - A[1, 1] * y - A[1, 2])
    theta = np.arcsin((A[0, 0] * x + A[0, 1] * y + A[0, 2]) / np.cos(phi))
    t2, p2 = geo.eye_in_head_angles(xy, A)
    np.testing.assert_allclose(t2, theta, atol=1e-12)
    np.testing.assert_allclose(p2, phi, atol=1e-12)


def test_vergence_matches_least_squares_closest_points():
    n = 100
    el = RNG.normal(0, 0.05, (n, 3))
    er = el + np.array([0.0, -0.065, 0.0]) + RNG.normal(0, 0.003, (n, 3))
    pl = geo.unit(RNG.normal([1, 0, 0], 0.3, (n, 3)))
    pr = geo.unit(RNG.normal([1, 0, 0], 0.3, (n, 3)))
    v = geo.vergence_point(el, pl, er, pr)
    for i in range(n):
        # minimise |(el + s pl) − (er + u pr)|² over (s, u) by least squares
        M = np.column_stack([pl[i], -pr[i]])
        (s, u), *_ = np.linalg.lstsq(M, er[i] - el[i], rcond=None)
        mid = 0.5 * (el[i] + s * pl[i] + er[i] + u * pr[i])
        np.testing.assert_allclose(v[i], mid, atol=1e-9)


def test_vergence_point_nan_for_parallel_or_missing_lines():
    e_l, e_r = np.array([[0.0, 0.03, 0.0]] * 3), np.array([[0.0, -0.03, 0.0]] * 3)
    p = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [np.nan, 0.0, 0.0]])
    q = geo.unit(np.array([[1.0, 0.0, 0.0], [1.0, 0.2, 0.0], [1.0, 0.0, 0.0]]))
    v = geo.vergence_point(e_l, p, e_r, q)
    assert np.isnan(v[0]).all()  # parallel (C.9–C.11 undefined)
    np.testing.assert_allclose(v[1], [0.3, 0.03, 0.0], atol=1e-12)  # the right line meets y = 0.03 at x = 0.06/0.2
    assert np.isnan(v[2]).all()


def test_line_of_sight_and_unit_direction_angles_match_scipy():
    n = 200
    ang = np.column_stack([RNG.uniform(-1.0, 1.0, n), RNG.uniform(-0.6, 0.6, n), RNG.uniform(-0.5, 0.5, n)])
    R = Rotation.from_euler("ZYX", ang)
    p = geo.unit(RNG.normal([1, 0, 0], 0.3, (n, 3)))
    pg = geo.line_of_sight(R.as_matrix(), p)  # C.8
    np.testing.assert_allclose(pg, R.apply(p), atol=1e-15)
    # angles of unit vectors without renormalising: those of the rotation that brings G1 onto them
    d = Rotation.from_euler("ZY", ang[:, :2]).apply([1.0, 0.0, 0.0])
    th, ph = geo.direction_fick_angles(d, normalise=False)
    np.testing.assert_allclose(np.column_stack([th, ph]), ang[:, :2], atol=1e-12)
    # the option matters only for non-unit vectors
    th2, ph2 = geo.direction_fick_angles(2.0 * d, normalise=True)
    np.testing.assert_allclose(np.column_stack([th2, ph2]), ang[:, :2], atol=1e-12)
    _, ph3 = geo.direction_fick_angles(0.5 * d, normalise=False)
    assert not np.allclose(ph3, ang[:, 1], atol=1e-3)


def test_table_to_ground_frame():
    M = geo.table_to_ground_matrix(12.5)
    np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-15)
    assert np.isclose(np.linalg.det(M), 1.0)
    # in-plane gravity direction (−y table) has a downward G3 and a towards-the-subject G1 component
    g = M @ [0, -1, 0]
    assert g[2] < 0 and g[0] < 0 and abs(g[1]) < 1e-15
    # table x (right) is −G2
    np.testing.assert_allclose(M @ [1, 0, 0], [0, -1, 0])
    # gravity (−G3) projected on the table plane has length sin τ (SPEC §1 g_eff)
    gt = M.T @ [0, 0, -1]
    assert np.isclose(np.hypot(gt[0], gt[1]), np.sin(np.deg2rad(12.5)))


def test_table_intersection_and_angle():
    o = np.array([[0.0, -0.3, 0.5]])
    target = np.array([[-0.2, 0.5, 0.0]])
    hit = geo.table_intersection(o, geo.unit(target - o))
    np.testing.assert_allclose(hit, target, atol=1e-12)
    assert np.isnan(geo.table_intersection(o, np.array([[0, 0, 1.0]]))).all()
    assert np.isclose(geo.angle_between([1, 0, 0], [1, 1e-9, 0]), 1e-9, rtol=1e-6)


def test_donders_quaternion_convention_and_fick_strategy():
    th = RNG.uniform(-0.6, 0.6, 50)
    ph = RNG.uniform(-0.4, 0.4, 50)
    q = donders.donders_quaternions(th, ph, np.zeros(50))
    # seed 004 eq. 5
    ref = np.column_stack(
        [
            np.cos(th / 2) * np.cos(ph / 2),
            np.cos(th / 2) * np.sin(ph / 2),
            np.sin(th / 2) * np.cos(ph / 2),
            -np.sin(th / 2) * np.sin(ph / 2),
        ]
    )
    np.testing.assert_allclose(q, ref, atol=1e-12)
    coeffs, rms = donders.fit_donders(q)
    np.testing.assert_allclose([coeffs[k] for k in donders.COEFF_NAMES], [0, 0, 0, 0, 0, -1], atol=1e-10)
    assert rms < 1e-12


def test_donders_torsion_puts_orientation_on_surface():
    c = dict(
        zip(donders.COEFF_NAMES, [-0.0087, -0.0611, 0.0628, -0.1434, -0.0067, -2.2738], strict=True)
    )  # Table 1, set 2
    th = RNG.uniform(-0.6, 0.6, 200)
    ph = RNG.uniform(-0.45, 0.45, 200)
    ps = donders.donders_torsion(th, ph, c)
    q = donders.donders_quaternions(th, ph, ps)
    assert np.max(np.abs(donders.donders_residuals(q, c))) < 1e-12
    got, rms = donders.fit_donders(q)
    np.testing.assert_allclose([got[k] for k in donders.COEFF_NAMES], [c[k] for k in donders.COEFF_NAMES], atol=1e-9)


def test_eye_centres_with_hold_follow_c18_c19_on_moved_points():
    """E = (2B + T')/3 ∓ ... with T' the offset-corrected points (C.18, C.19, C.32), written out."""
    n = 40
    off = Rotation.from_euler("ZYX", np.deg2rad([3.0, -4.0, 6.0])).as_matrix()
    R = Rotation.from_euler("ZYX", RNG.uniform(-0.5, 0.5, (n, 3))).as_matrix() @ off
    ta, tb, tc = markers(R, RNG.normal([0.3, 0.0, 1.4], 0.05, (n, 3)))
    back, lat = 0.085, 0.012
    el, er = geo.eye_centres(ta, tb, tc, hold=off, anthropometry={"eye_back_m": back, "eye_lateral_m": lat})
    Rc = R @ off.T  # the true head orientation (corrected_head_rotation, C.B)
    np.testing.assert_allclose(geo.corrected_head_rotation(ta, tb, tc, off), Rc, atol=1e-12)
    b = (ta + tb + tc) / 3
    tbp, tcp = (b + np.einsum("nij,njk,nk->ni", Rc, np.swapaxes(R, 1, 2), t - b) for t in (tb, tc))
    np.testing.assert_allclose(geo.corrected_points(ta, tb, tc, off)[1], tbp, atol=1e-12)
    h1, f = Rc[:, :, 0], Rc[:, :, 1]
    np.testing.assert_allclose(el, (2 * b + tcp) / 3 - back * h1 + lat * f, atol=1e-12)
    np.testing.assert_allclose(er, (2 * b + tbp) / 3 - back * h1 - lat * f, atol=1e-12)
    # the moved points are the markers of the true head orientation: H/9 up, W/3 aside
    np.testing.assert_allclose(
        np.einsum("nji,nj->ni", Rc, el - b), np.tile([-back, W / 3 + lat, H / 9], (n, 1)), atol=1e-12
    )


def test_compute_gaze_composes_appendix_c_steps_and_recovers_planted_head():
    """compute_gaze's columns are the step-by-step Appendix C functions, in the right frames."""
    n = 300
    tilt = 12.5
    G = geo.table_to_ground_matrix(tilt)
    true = np.column_stack([RNG.uniform(-0.6, 0.6, n), RNG.uniform(-0.4, 0.4, n), RNG.uniform(-0.3, 0.3, n)])
    off = Rotation.from_euler("ZYX", np.deg2rad([3.0, -2.0, 4.0])).as_matrix()
    R = Rotation.from_euler("ZYX", true).as_matrix() @ off
    ga, gb, gc = markers(R, RNG.normal([-0.4, 0, 0.5], 0.01, (n, 3)))
    ta, tb, tc = (x @ G for x in (ga, gb, gc))
    A = {
        "left": np.array([[0.0076, 0.0006, -0.0005], [-0.0002, 0.0089, -0.0013]]),
        "right": np.array([[0.0081, -0.0004, 0.0003], [0.0003, 0.0085, 0.0009]]),
    }
    xy = {e: RNG.uniform(-40, 40, (n, 2)) for e in A}
    ok = {e: RNG.uniform(size=n) > 0.1 for e in A}
    anth = {"eye_back_m": 0.09, "eye_lateral_m": 0.01}
    cal = {"eyes": {e: {"A": A[e]} for e in A}, "hold": off}
    g = geo.compute_gaze(ta, tb, tc, xy["left"], xy["right"], ok["left"], ok["right"], cal, tilt, anth)
    th, ph, ps = geo.head_fick_angles(ga, gb, gc, hold=off)
    np.testing.assert_allclose(
        g[["head_theta_deg", "head_phi_deg", "head_psi_deg"]].to_numpy(),
        np.rad2deg(np.column_stack([th, ph, ps])),
        atol=1e-9,
    )
    np.testing.assert_allclose(np.rad2deg(np.column_stack([th, ph, ps])), np.rad2deg(true), atol=1e-9)
    el, er = geo.eye_centres(ga, gb, gc, hold=off, anthropometry=anth)
    Rc = geo.corrected_head_rotation(ga, gb, gc, off)
    for eye, e in (("left", el), ("right", er)):
        np.testing.assert_allclose(g[[f"{eye}_ex", f"{eye}_ey", f"{eye}_ez"]].to_numpy(), e @ G, atol=1e-12)
        pg = geo.line_of_sight(Rc, geo.eye_in_head_direction(xy[eye], A[eye]))
        pg[~ok[eye]] = np.nan
        np.testing.assert_allclose(g[[f"{eye}_gx", f"{eye}_gy", f"{eye}_gz"]].to_numpy(), pg, atol=1e-12)
        tg, pp = geo.direction_fick_angles(pg)
        np.testing.assert_allclose(g[f"{eye}_theta_deg"], np.rad2deg(tg), atol=1e-9)
        np.testing.assert_allclose(g[f"{eye}_phi_deg"], np.rad2deg(pp), atol=1e-9)
    both = ok["left"] & ok["right"]
    v = geo.vergence_point(
        el, g[["left_gx", "left_gy", "left_gz"]].to_numpy(), er, g[["right_gx", "right_gy", "right_gz"]].to_numpy()
    )
    ahead = (
        both
        & (np.sum((v - el) * g[["left_gx", "left_gy", "left_gz"]].to_numpy(), 1) > 0)
        & (np.sum((v - er) * g[["right_gx", "right_gy", "right_gz"]].to_numpy(), 1) > 0)
    )
    np.testing.assert_allclose(g.loc[ahead, ["verg_x", "verg_y", "verg_z"]].to_numpy(), (v @ G)[ahead], atol=1e-9)
    assert (g["eyes_closed"] == ~(ok["left"] | ok["right"])).all()
