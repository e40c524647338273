"""Gaze geometry of thesis Appendix C, vectorised over samples.

Frames (SPEC §2): the *table frame* (x right, y up the slope, z away from the
table; origin midway between the pivots) and the *ground frame* G (G1
horizontal towards the table, G2 to the subject's left, G3 up).  G shares the
table frame's origin; ``table_to_ground_matrix`` is a pure rotation.

Fick angles (thesis C.A): θ horizontal (positive to the left), φ vertical
(positive down), ψ torsion (positive clockwise from the subject's view);
R = Rz(θ)·Ry(φ)·Rx(ψ) (C.8).  The head frame [H1, H2, H3] is H1 forward
(out of the face), H2 to the left, H3 up; a vector expressed in the head frame
is mapped to G by R_h.

Missing data: every function takes NaN rows (a helmet LED drop-out, a blink)
and returns NaN for them; no value is ever guessed.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "table_to_ground_matrix",
    "table_to_ground",
    "ground_to_table",
    "fick_rotation",
    "fick_angles_from_matrix",
    "direction_fick_angles",
    "head_axes",
    "head_rotation",
    "head_fick_angles",
    "hold_matrix",
    "corrected_head_rotation",
    "corrected_points",
    "eye_centres",
    "eye_in_head_direction",
    "eye_in_head_angles",
    "pupil_from_direction",
    "line_of_sight",
    "vergence_point",
    "table_intersection",
    "angle_between",
    "unit",
]


def _arr(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64)


def _cols(x) -> list:
    """Components [x[..., 0], x[..., 1], x[..., 2]] of vectors (..., 3)."""
    x = _arr(x)
    return [x[..., 0], x[..., 1], x[..., 2]]


def _vec(comps) -> np.ndarray:
    """Vectors (..., 3) from three component arrays (a view on a component-major copy)."""
    return np.moveaxis(np.stack(comps, axis=0), 0, -1)


def _matvec(R, v) -> np.ndarray:
    """R · v along the last axes: R (..., 3, 3) or (3, 3), v (..., 3); Σ_k R[i, k] v[k] in k order."""
    R, v = _arr(R), _arr(v)
    out = R[..., :, 0] * v[..., 0, None]
    out += R[..., :, 1] * v[..., 1, None]
    out += R[..., :, 2] * v[..., 2, None]
    return out


def _matmul_t(R, M) -> np.ndarray:
    """R · Mᵀ for rotations R (..., 3, 3) and one 3×3 matrix M: Σ_k R[i, k] M[j, k] in k order."""
    R, M = _arr(R), _arr(M)
    out = R[..., :, 0, None] * M[:, 0]
    out += R[..., :, 1, None] * M[:, 1]
    out += R[..., :, 2, None] * M[:, 2]
    return out


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _cross(u, v) -> list:
    return [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]


def _sub(u, v) -> list:
    return [u[0] - v[0], u[1] - v[1], u[2] - v[2]]


def unit(v: np.ndarray) -> np.ndarray:
    """Vectors divided by their norm along the last axis (zero → NaN)."""
    v = _arr(v)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = v / n
    out[~np.isfinite(out).all(axis=-1)] = np.nan
    return out


# --------------------------------------------------------------------------- frames


def table_to_ground_matrix(tilt_deg: float) -> np.ndarray:
    """Rotation M with v_G = M @ v_table (columns: table x, y, z in G).

    Table x (right) = −G2; table y (up the slope) = (cos τ, 0, sin τ);
    table z = x × y = (−sin τ, 0, cos τ).  SPEC §2.
    """
    tau = np.deg2rad(float(tilt_deg))
    if not np.isfinite(tau):
        raise ValueError(f"tilt_deg must be finite, got {tilt_deg}")
    c, s = np.cos(tau), np.sin(tau)
    return np.array([[0.0, c, -s], [-1.0, 0.0, 0.0], [0.0, s, c]])


def table_to_ground(xyz_table, tilt_deg: float) -> np.ndarray:
    """Positions or directions (..., 3) from the table frame to G (same origin)."""
    return _matvec(table_to_ground_matrix(tilt_deg), xyz_table)


def ground_to_table(xyz_ground, tilt_deg: float) -> np.ndarray:
    """Inverse of :func:`table_to_ground`."""
    return _matvec(table_to_ground_matrix(tilt_deg).T, xyz_ground)


# --------------------------------------------------------------------------- Fick


def fick_rotation(theta, phi, psi) -> np.ndarray:
    """Fick rotation R = Rz(θ)·Ry(φ)·Rx(ψ), radians, shape (..., 3, 3). Thesis C.8."""
    th, ph, ps = np.broadcast_arrays(_arr(theta), _arr(phi), _arr(psi))
    ct, st = np.cos(th), np.sin(th)
    cp, sp = np.cos(ph), np.sin(ph)
    cs, ss = np.cos(ps), np.sin(ps)
    R = np.empty(th.shape + (3, 3))
    R[..., 0, 0] = ct * cp
    R[..., 0, 1] = ct * sp * ss - st * cs
    R[..., 0, 2] = ct * sp * cs + st * ss
    R[..., 1, 0] = st * cp
    R[..., 1, 1] = st * sp * ss + ct * cs
    R[..., 1, 2] = st * sp * cs - ct * ss
    R[..., 2, 0] = -sp
    R[..., 2, 1] = cp * ss
    R[..., 2, 2] = cp * cs
    return R


def fick_angles_from_matrix(R) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(θ, φ, ψ) in radians of rotation matrices (..., 3, 3) (inverse of C.8)."""
    R = _arr(R)
    theta = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    phi = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    psi = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    return theta, phi, psi


def direction_fick_angles(p, normalise: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal and vertical Fick angles (rad) of direction vectors (..., 3).

    θ = atan2(p2, p1), φ = −asin(p3/|p|) (C.4–C.5, C.12–C.13, C.14–C.15).

    Parameters
    ----------
    p : array_like, (..., 3)
        Direction vectors (any length unless ``normalise`` is False).
    normalise : bool
        Divide ``p`` by its norm first.  False for vectors that are unit
        already (φ = −asin(p3), p3 clipped to [−1, 1]).

    Returns
    -------
    theta, phi : numpy.ndarray, (...)
        Horizontal and vertical Fick angles, radians.
    """
    p = unit(p) if normalise else _arr(p)
    return np.arctan2(p[..., 1], p[..., 0]), -np.arcsin(np.clip(p[..., 2], -1.0, 1.0))


# --------------------------------------------------------------------------- head


def head_axes(ta, tb, tc):
    """H1 (C.3), unit forehead vector F = unit(T_c − T_b) and barycentre B_T.

    T_a lower centre, T_b right, T_c left of the helmet (seen by the subject).
    SPEC §4.4: F = T_c − T_b (the "T_b − T_c" of C.B is a typo).
    """
    ta, tb, tc = _arr(ta), _arr(tb), _arr(tc)
    h1 = unit(np.cross(tc - ta, tb - ta))
    f = unit(tc - tb)
    b = (ta + tb + tc) / 3.0
    return h1, f, b


def head_fick_angles(ta, tb, tc, hold=None):
    """Head Fick angles (θ_h, φ_h, ψ_h), radians, from marker triplets (N, 3) in G.

    θ_h = atan2(h12, h11) (C.4), φ_h = −asin(h13) (C.5), ψ_h from the rotated
    forehead vector (C.7) with atan2.  ``hold`` (3×3, optional) is the matrix M
    measured in the primary-position hold; the angles are then those of
    R_h·Mᵀ (C.B, SPEC §4.4).
    """
    if hold is not None:
        return fick_angles_from_matrix(corrected_head_rotation(ta, tb, tc, hold))
    h1, f, _ = head_axes(ta, tb, tc)
    theta = np.arctan2(h1[..., 1], h1[..., 0])  # C.4
    phi = -np.arcsin(np.clip(h1[..., 2], -1.0, 1.0))  # C.5
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    num = ct * sp * f[..., 0] + st * sp * f[..., 1] + cp * f[..., 2]
    den = -st * f[..., 0] + ct * f[..., 1]
    psi = np.arctan2(num, den)  # C.7
    return theta, phi, psi


def head_rotation(ta, tb, tc) -> np.ndarray:
    """R_h (N, 3, 3) of the measured markers: columns H1, H2 = F, H3 = H1 × F.

    Identical to fick_rotation(*head_fick_angles(...)) (F ⟂ H1 by construction),
    computed without trigonometry.
    """
    h1, f, _ = head_axes(ta, tb, tc)
    f = unit(f - np.sum(f * h1, axis=-1, keepdims=True) * h1)  # exact ⟂ against rounding
    h3 = np.cross(h1, f)
    return np.stack([h1, f, h3], axis=-1)


def _project_rotation(S: np.ndarray) -> np.ndarray:
    """Nearest rotation matrix (Frobenius) to a 3×3 matrix."""
    U, _, Vt = np.linalg.svd(S)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ D @ Vt


def hold_matrix(ta, tb, tc, mask=None) -> np.ndarray:
    """M: mean measured head rotation over the primary-position hold (C.B).

    The chordal mean of R_h over the valid samples (``mask`` selects the hold),
    projected on SO(3).  Raises ValueError when no hold sample is valid.
    """
    R = head_rotation(ta, tb, tc)
    if mask is not None:
        R = R[np.asarray(mask, dtype=bool)]
    ok = np.isfinite(R).all(axis=(-1, -2))
    if not ok.any():
        raise ValueError("no valid head-marker sample in the primary-position hold")
    return _project_rotation(R[ok].mean(axis=0))


def corrected_head_rotation(ta, tb, tc, hold=None) -> np.ndarray:
    """True head orientation R_h·Mᵀ (C.30–C.32 read as the exact inverse, SPEC §4.4)."""
    R = head_rotation(ta, tb, tc)
    if hold is None:
        return R
    return _matmul_t(R, hold)


def corrected_points(ta, tb, tc, hold):
    """Virtually moved points T' = R_h Mᵀ R_hᵀ (T − B_T) + B_T (C.32 with Mᵀ)."""
    R = head_rotation(ta, tb, tc)
    Rc = _matmul_t(R, hold)
    b = (_arr(ta) + _arr(tb) + _arr(tc)) / 3.0
    return tuple(b + _matvec(Rc, _matvec(np.swapaxes(R, -1, -2), _arr(t) - b)) for t in (ta, tb, tc))


def eye_centres(ta, tb, tc, hold=None, anthropometry=None, override=None):
    """Eye centres (left, right), (N, 3) in the markers' frame (C.18, C.19).

    E_left = (2B_T + T_c')/3 − back·H1 + lateral·F, E_right = (2B_T + T_b')/3 −
    back·H1 − lateral·F, with the offset-corrected points T' and unit H1, F;
    ``anthropometry`` = {"eye_back_m": back, "eye_lateral_m": lateral} (m; study.json's, by
    default ``juggle_analysis.io.sidecar.DEFAULT_ANTHROPOMETRY``).
    ``override`` = {"left": (x, y, z), "right": (x, y, z)}: eye centres in the
    corrected head frame [H1, H2, H3], metres from B_T (per subject).
    """
    ta, tb, tc = _arr(ta), _arr(tb), _arr(tc)
    R_h = head_rotation(ta, tb, tc)
    R = R_h if hold is None else _matmul_t(R_h, hold)
    return _eye_centres(ta, tb, tc, R_h, R, anthropometry, override)


def _eye_centres(ta, tb, tc, R_h, R, anthropometry, override):
    """:func:`eye_centres` given the measured (R_h) and corrected (R) head rotations."""
    b = (ta + tb + tc) / 3.0
    if override is not None:
        res = {}
        for eye in ("left", "right"):
            off = _arr(override[eye])
            if off.shape != (3,):
                raise ValueError(f"eye_centre_override[{eye!r}] must be 3 numbers (m, head frame)")
            res[eye] = b + _matvec(R, np.broadcast_to(off, b.shape))
        return res["left"], res["right"]
    if anthropometry is None:
        raise ValueError("anthropometry (eye_back_m, eye_lateral_m) is required")
    back = float(anthropometry["eye_back_m"])
    lat = float(anthropometry["eye_lateral_m"])
    # (2B + T')/3 − back·H1 ± lat·F = B + R [R_hᵀ(T − B)/3 + (−back, ±lat, 0)]
    # with T' − B = R R_hᵀ (T − B) (C.32) and H1, F the columns of R     (C.18, C.19)
    R_ht = np.swapaxes(R_h, -1, -2)
    out = []
    for t, sign in ((tc, 1.0), (tb, -1.0)):
        local = _matvec(R_ht, t - b) / 3.0
        local[..., 0] -= back
        local[..., 1] += sign * lat
        out.append(b + _matvec(R, local))
    return out[0], out[1]


# --------------------------------------------------------------------------- eye


def eye_in_head_direction(pupil_xy, A) -> np.ndarray:
    """Unit eye-in-head vector P (N, 3) from pupil pixels and gains A (2×3).

    h = a11 x + a12 y + a13 = sin θ cos φ, v = a21 x + a22 y + a23 = −sin φ
    (C.1, C.2), so P = (cos θ cos φ, sin θ cos φ, −sin φ) = (√(1−h²−v²), h, v)
    (C.27 with r_p = 1).  NaN where the pupil is NaN or h² + v² > 1.
    """
    xy = _arr(pupil_xy)
    A = _arr(A)
    if A.shape not in ((2, 3), (3, 3)):
        raise ValueError(f"A must be 2x3 (or 3x3), got shape {A.shape}")
    h = A[0, 0] * xy[..., 0] + A[0, 1] * xy[..., 1] + A[0, 2]
    v = A[1, 0] * xy[..., 0] + A[1, 1] * xy[..., 1] + A[1, 2]
    with np.errstate(invalid="ignore"):
        p1 = np.sqrt(1.0 - h * h - v * v)
    return np.stack([p1, h, v], axis=-1)


def eye_in_head_angles(pupil_xy, A):
    """(θ_eih, φ_eih) radians (C.1, C.2)."""
    return direction_fick_angles(eye_in_head_direction(pupil_xy, A))


def pupil_from_direction(p_head, A) -> np.ndarray:
    """Inverse of C.1–C.2: pupil pixels (N, 2) that give eye-in-head directions p."""
    p = unit(p_head)
    A = _arr(A)
    hv = p[..., 1:3] - A[:2, 2]
    return hv @ np.linalg.inv(A[:2, :2]).T


def line_of_sight(R_head, p_head) -> np.ndarray:
    """Line of sight in G, P_G = R_h · P (C.8).

    Parameters
    ----------
    R_head : array_like, (..., 3, 3)
        Head orientation (corrected, :func:`corrected_head_rotation`).
    p_head : array_like, (..., 3)
        Eye-in-head directions (:func:`eye_in_head_direction`).

    Returns
    -------
    numpy.ndarray, (..., 3)
        R_h · P, row by row as Σ_k R[i, k] P[k] summed in k order.
    """
    return _matvec(R_head, p_head)


def vergence_point(e_l, p_l, e_r, p_r) -> np.ndarray:
    """Midpoint of the closest points of the two lines of sight (C.9–C.11).

    s_l = det(E_r − E_l, P_r, P_l × P_r)/|P_l × P_r|², s_r = det(E_r − E_l, P_l,
    P_l × P_r)/|P_l × P_r|²; NaN for (nearly) parallel lines (|P_l × P_r|² < 1e-12)
    and where any input is NaN.

    Parameters
    ----------
    e_l, e_r : array_like, (..., 3)
        Eye centres (m).
    p_l, p_r : array_like, (..., 3)
        Unit lines of sight, same frame.

    Returns
    -------
    numpy.ndarray, (..., 3)
        The vergence point (m), same frame.
    """
    el, pl, er, pr = (_cols(x) for x in (e_l, p_l, e_r, p_r))
    c = _cross(pl, pr)
    n2 = _dot(c, c)
    d = _sub(er, el)
    with np.errstate(invalid="ignore", divide="ignore"):
        s_l = _dot(_cross(d, pr), c) / n2  # det(d, P_r, c) = (d × P_r)·c
        s_r = _dot(_cross(d, pl), c) / n2
    par = ~(n2 >= 1e-12)
    s_l = np.where(par, np.nan, s_l)
    s_r = np.where(par, np.nan, s_r)
    return _vec([0.5 * (el[j] + pl[j] * s_l + er[j] + pr[j] * s_r) for j in range(3)])


def table_intersection(origin_table, dir_table) -> np.ndarray:
    """Point where the line origin + s·dir (s > 0) meets the table plane z = 0.

    Parameters
    ----------
    origin_table : array_like, (..., 3)
        Line origins, table frame (m).
    dir_table : array_like, (..., 3)
        Line directions, table frame.

    Returns
    -------
    numpy.ndarray, (..., 3)
        origin + s·dir with s = −origin_z / dir_z (m, table frame); NaN when
        s ≤ 0 (the line points away from the table) or is undefined.
    """
    o, d = _cols(origin_table), _cols(dir_table)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = -o[2] / d[2]
    s = np.where(s > 0, s, np.nan)
    return _vec([o[j] + s * d[j] for j in range(3)])


def angle_between(u, v) -> np.ndarray:
    """Angle (rad) between vectors (..., 3), robust near 0 (atan2 of |u×v|, u·v). C.21."""
    u, v = _arr(u), _arr(v)
    cr = np.linalg.norm(np.cross(u, v), axis=-1)
    dt = np.sum(u * v, axis=-1)
    return np.arctan2(cr, dt)


# --------------------------------------------------------------------------- per-sample gaze


def _calib_parts(calibration):
    """(A_left, A_right, hold, override) from a CalibrationResult or a plain dict."""
    if isinstance(calibration, dict):
        eyes = calibration["eyes"]
        a_l = _arr(eyes["left"]["A"])
        a_r = _arr(eyes["right"]["A"])
        return a_l, a_r, calibration.get("hold"), calibration.get("eye_centre_override")
    return (
        _arr(calibration.eyes["left"].A),
        _arr(calibration.eyes["right"].A),
        calibration.hold,
        getattr(calibration, "eye_centre_override", None),
    )


def _nan_quiet(fn):
    """Run ``fn`` with NaN/inf floating-point warnings off (NaN in, NaN out by design)."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with np.errstate(invalid="ignore", divide="ignore"):
            return fn(*args, **kwargs)

    return wrapper


def _combined_line_of_sight(e_l, p_l, ok_l, e_r, p_r, ok_r):
    """Cyclopean eye centre, combined unit line of sight and vergence point, (N, 3) each.

    The combined line of sight starts at the mid-point of the eye centres and points at
    the vergence point (C.9–C.11) when both eyes are valid and that point lies ahead of
    both eyes; otherwise it is the normalised sum of the valid eyes' lines of sight.  The
    vergence point is NaN where it is not ahead of both eyes.
    """
    vp = vergence_point(e_l, p_l, e_r, p_r)
    ahead = (np.sum((vp - e_l) * p_l, axis=-1) > 0) & (np.sum((vp - e_r) * p_r, axis=-1) > 0)
    centre = 0.5 * (e_l + e_r)
    towards = unit(vp - centre)
    both = ahead & np.isfinite(towards[:, 0])
    fallback = unit(np.where(ok_l[:, None], p_l, 0.0) + np.where(ok_r[:, None], p_r, 0.0))
    combined = np.where(both[:, None], towards, fallback)
    return centre, combined, np.where(ahead[:, None], vp, np.nan)


@_nan_quiet
def compute_gaze(
    ta, tb, tc, pupil_left_xy, pupil_right_xy, valid_left, valid_right, calibration, tilt_deg, anthropometry
):
    """Per-sample gaze of one recording (thesis C.2.1 "Summary of the procedure").

    Parameters
    ----------
    ta, tb, tc : (N, 3) helmet markers head_a/b/c, table frame, metres (NaN = missing).
    pupil_left_xy, pupil_right_xy : (N, 2) pupil centres, camera pixels.
    valid_left, valid_right : (N,) bool, pupil found.
    calibration : CalibrationResult (or {"eyes": {"left": {"A": ...}, ...}, "hold": M,
        "eye_centre_override": ...}); A maps pixels to eye-in-head direction (C.17).
    tilt_deg : table tilt τ (degrees).
    anthropometry : {"eye_back_m", "eye_lateral_m"} (C.18, C.19).

    Returns
    -------
    pandas.DataFrame, one row per sample, columns:
      head_theta_deg, head_phi_deg, head_psi_deg  (offset-corrected, C.4–C.7, C.B)
      for e in left, right, cyc (cyclopean = combined):
        {e}_ex, {e}_ey, {e}_ez        eye centre, table frame (m); cyc = midpoint
        {e}_gx, {e}_gy, {e}_gz        unit line of sight in G (C.8)
        {e}_tx, {e}_ty, {e}_tz        the same in the table frame
        {e}_theta_deg, {e}_phi_deg    gaze Fick angles in G (C.12, C.13)
      left/right also: {e}_eih_theta_deg, {e}_eih_phi_deg (C.1, C.2), {e}_valid
      verg_x, verg_y, verg_z          vergence point, table frame (C.9–C.11)
      table_x, table_y                cyclopean gaze ∩ table plane (table frame, m)
      gaze_table_theta_deg            atan2(−x, y) of that point (SPEC §2 convention)
      eyes_closed                     no valid pupil in either eye

    The combined line of sight starts at the mid-point of the eye centres and
    points at the vergence point when both eyes are valid and the vergence
    point lies ahead of both eyes; otherwise it is the normalised sum of the
    valid eyes' lines of sight (a single valid eye: that eye's line of sight).
    """
    import pandas as pd

    ta, tb, tc = (_arr(t) for t in (ta, tb, tc))
    n = ta.shape[0]
    for name, t in (("ta", ta), ("tb", tb), ("tc", tc)):
        if t.shape != (n, 3):
            raise ValueError(f"{name} must have shape (N, 3) = ({n}, 3), got {t.shape}")
    a_l, a_r, hold, override = _calib_parts(calibration)
    # markers to G, corrected head orientation R_h·Mᵀ, its Fick angles and the eye centres
    ga, gb, gc = (table_to_ground(t, tilt_deg) for t in (ta, tb, tc))
    R_h = head_rotation(ga, gb, gc)  # C.3
    R_c = R_h if hold is None else _matmul_t(R_h, hold)  # corrected_head_rotation (C.B)
    th, ph, ps = fick_angles_from_matrix(R_c)  # C.4, C.5, C.7 (corrected)
    e_l, e_r = _eye_centres(ga, gb, gc, R_h, R_c, anthropometry, override)  # eye_centres (C.18, C.19)
    eye = {"left": e_l, "right": e_r}

    out = {"head_theta_deg": np.rad2deg(th), "head_phi_deg": np.rad2deg(ph), "head_psi_deg": np.rad2deg(ps)}
    los = {}
    for e, xy, ok, A in (("left", pupil_left_xy, valid_left, a_l), ("right", pupil_right_xy, valid_right, a_r)):
        xy = _arr(xy)
        if xy.shape != (n, 2):
            raise ValueError(f"pupil_{e}_xy must have shape ({n}, 2), got {xy.shape}")
        ok = np.asarray(ok, dtype=bool)
        if ok.shape != (n,):
            raise ValueError(f"valid_{e} must have shape ({n},), got {ok.shape}")
        p_head = eye_in_head_direction(xy, A)  # C.1, C.2, C.27
        p_head[~ok] = np.nan
        th_e, ph_e = direction_fick_angles(p_head, normalise=False)
        out[f"{e}_eih_theta_deg"] = np.rad2deg(th_e)
        out[f"{e}_eih_phi_deg"] = np.rad2deg(ph_e)
        los[e] = line_of_sight(R_c, p_head)  # C.8
        fin = np.isfinite(los[e]).all(axis=-1)
        los[e][~fin] = np.nan
        out[f"{e}_valid"] = fin
    eye["cyc"], los["cyc"], verg = _combined_line_of_sight(
        eye["left"], los["left"], out["left_valid"], eye["right"], los["right"], out["right_valid"]
    )
    in_table = {}
    for e in ("left", "right", "cyc"):
        in_table[e] = ground_to_table(eye[e], tilt_deg), ground_to_table(los[e], tilt_deg)
        out[f"{e}_ex"], out[f"{e}_ey"], out[f"{e}_ez"] = in_table[e][0].T
        out[f"{e}_gx"], out[f"{e}_gy"], out[f"{e}_gz"] = los[e].T
        out[f"{e}_tx"], out[f"{e}_ty"], out[f"{e}_tz"] = in_table[e][1].T
        th_g, ph_g = direction_fick_angles(los[e], normalise=False)
        out[f"{e}_theta_deg"] = np.rad2deg(th_g)  # C.12
        out[f"{e}_phi_deg"] = np.rad2deg(ph_g)  # C.13
    out["verg_x"], out["verg_y"], out["verg_z"] = ground_to_table(verg, tilt_deg).T
    hit = table_intersection(*in_table["cyc"])
    out["table_x"], out["table_y"] = hit[:, 0], hit[:, 1]
    out["gaze_table_theta_deg"] = np.rad2deg(np.arctan2(-out["table_x"], out["table_y"]))
    out["eyes_closed"] = ~(np.asarray(valid_left, bool) | np.asarray(valid_right, bool))
    order = (
        ["head_theta_deg", "head_phi_deg", "head_psi_deg"]
        + [f"{e}_{k}" for e in ("left", "right") for k in ("eih_theta_deg", "eih_phi_deg", "valid")]
        + [
            f"{e}_{k}"
            for e in ("left", "right", "cyc")
            for k in ("ex", "ey", "ez", "gx", "gy", "gz", "tx", "ty", "tz", "theta_deg", "phi_deg")
        ]
        + ["verg_x", "verg_y", "verg_z", "table_x", "table_y", "gaze_table_theta_deg", "eyes_closed"]
    )
    return pd.DataFrame({k: out[k] for k in order})
