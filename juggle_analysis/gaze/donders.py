"""Donders' surface of the head (Wijayasinghe et al., seed 004, eq. 8) — beyond the thesis.

Quaternion convention (seed 004, eq. 5): q = (q0, q1, q2, q3) with q1 the
component about the interaural axis (pitch, head H2), q2 about the vertical
axis (yaw, H3) and q3 about the naso-occipital axis (torsion, H1).  With this
mapping the Fick quaternion of Rz(θ)·Ry(φ) is exactly seed 004's eq. 5
(cos θ/2 cos φ/2, cos θ/2 sin φ/2, sin θ/2 cos φ/2, −sin θ/2 sin φ/2), so the
Fick strategy is q̄3 = −q̄1 q̄2 (eq. 7), i.e. 2h12 = −1 and the rest 0.

Eq. 8 on the scaled coordinates q̄_i = q_i/q0:
    q̄3 = h0 + 2h1 q̄1 + 2h2 q̄2 + h11 q̄1² + h22 q̄2² + 2h12 q̄1 q̄2,
fitted by ordinary least squares (the paper used the pseudo-inverse).  The
coefficients are reported as in seed 004's Table 1: h0, 2h1, 2h2, h11, h22, 2h12.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import geometry as geo

__all__ = ["COEFF_NAMES", "donders_quaternions", "fit_donders", "donders_residuals", "donders_torsion"]

COEFF_NAMES = ("h0", "2h1", "2h2", "h11", "h22", "2h12")


def donders_quaternions(theta, phi, psi) -> np.ndarray:
    """Unit quaternions (N, 4), seed-004 order (q0, q1, q2, q3), of R = Rz(θ)Ry(φ)Rx(ψ), radians.

    Sign fixed so that q0 ≥ 0.
    """
    from scipy.spatial.transform import Rotation

    R = geo.fick_rotation(theta, phi, psi)
    R = np.asarray(R).reshape(-1, 3, 3)
    q = np.full((R.shape[0], 4), np.nan)
    ok = np.isfinite(R).all(axis=(1, 2))
    if ok.any():
        xyzw = Rotation.from_matrix(R[ok]).as_quat()  # (x=H1, y=H2, z=H3, w)
        q[ok] = np.column_stack([xyzw[:, 3], xyzw[:, 1], xyzw[:, 2], xyzw[:, 0]])
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q


def _design(q1, q2):
    return np.column_stack([np.ones_like(q1), q1, q2, q1 * q1, q2 * q2, q1 * q2])


def donders_residuals(quaternions, coeffs) -> np.ndarray:
    """First-order orthogonal distance of each q̄ from the surface (NaN rows kept)."""
    q = np.asarray(quaternions, float)
    c = np.array([coeffs[k] for k in COEFF_NAMES]) if isinstance(coeffs, dict) else np.asarray(coeffs)
    qb = q[:, 1:] / q[:, :1]
    q1, q2, q3 = qb[:, 0], qb[:, 1], qb[:, 2]
    r = q3 - _design(q1, q2) @ c
    fx = c[1] + 2 * c[3] * q1 + c[5] * q2
    fy = c[2] + 2 * c[4] * q2 + c[5] * q1
    return r / np.sqrt(1.0 + fx * fx + fy * fy)


def fit_donders(quaternions):
    """Fit eq. 8 of seed 004 to head orientations.

    Parameters
    ----------
    quaternions : (N, 4) unit quaternions, order (q0, q1, q2, q3) as above
        (``donders_quaternions``); NaN rows are ignored.

    Returns
    -------
    (coeffs, rms) : coeffs a dict {"h0", "2h1", "2h2", "h11", "h22", "2h12"};
        rms the root-mean-square first-order orthogonal distance of the data
        from the surface in q̄ units (q̄ ≈ tan of half the rotation angle, so
        2·atan(rms) is an angle in rad).
    """
    q = np.asarray(quaternions, float)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError(f"quaternions must have shape (N, 4), got {q.shape}")
    ok = np.isfinite(q).all(axis=1) & (np.abs(q[:, 0]) > 1e-6)
    if ok.sum() < 6:
        raise ValueError(f"need at least 6 valid orientations to fit Donders' surface, got {int(ok.sum())}")
    q = q[ok]
    qb = q[:, 1:] / q[:, :1]
    X = _design(qb[:, 0], qb[:, 1])
    c, *_ = np.linalg.lstsq(X, qb[:, 2], rcond=None)
    coeffs = dict(zip(COEFF_NAMES, map(float, c), strict=True))
    d = donders_residuals(q, c)
    return coeffs, float(np.sqrt(np.mean(d * d)))


def donders_torsion(theta, phi, coeffs) -> np.ndarray:
    """Torsion ψ (rad) that puts Rz(θ)Ry(φ)Rx(ψ) on the surface (seed 004 eq. 10, solved here
    directly): with t = tan(ψ/2) the quaternion is q_f·(1, t, 0, 0) up to scale, and eq. 8
    multiplied by q0² is a quadratic in t; the root nearest 0 is taken.
    """
    c = np.array([coeffs[k] for k in COEFF_NAMES]) if isinstance(coeffs, dict) else np.asarray(coeffs, float)
    h0, h1x2, h2x2, h11, h22, h12x2 = c
    th, ph = np.broadcast_arrays(np.asarray(theta, float), np.asarray(phi, float))
    c1, s1, c2, s2 = np.cos(th / 2), np.sin(th / 2), np.cos(ph / 2), np.sin(ph / 2)
    w, x, y, z = c1 * c2, -s1 * s2, c1 * s2, s1 * c2  # q_f in (w, H1, H2, H3)
    # Q_i = a_i + t b_i in seed-004 order
    a = [w, y, z, x]
    b = [-x, z, -y, w]

    def prod(i, j):
        return (a[i] * a[j], a[i] * b[j] + b[i] * a[j], b[i] * b[j])

    terms = [
        (1.0, prod(0, 3)),
        (-h0, prod(0, 0)),
        (-h1x2, prod(0, 1)),
        (-h2x2, prod(0, 2)),
        (-h11, prod(1, 1)),
        (-h22, prod(2, 2)),
        (-h12x2, prod(1, 2)),
    ]
    k0 = sum(k * p[0] for k, p in terms)
    k1 = sum(k * p[1] for k, p in terms)
    k2 = sum(k * p[2] for k, p in terms)
    disc = k1 * k1 - 4 * k2 * k0
    with np.errstate(invalid="ignore", divide="ignore"):
        den = k1 + np.sign(k1) * np.sqrt(np.maximum(disc, 0.0))
        t = -2.0 * k0 / den
    t = np.where(disc >= 0, t, np.nan)
    return 2.0 * np.arctan(t)


def donders_table(rows) -> pd.DataFrame:
    """Tidy table of fitted surfaces: rows of dicts with subject, session, coeffs, rms."""
    out = []
    for r in rows:
        d = {k: v for k, v in r.items() if k not in ("coeffs",)}
        d.update(r["coeffs"])
        out.append(d)
    return pd.DataFrame(out)


def fit_donders_by_group(head_angles: pd.DataFrame, by=("subject", "session")) -> pd.DataFrame:
    """Donders' surface per group (default subject × session) from head Fick angles.

    ``head_angles`` has the ``by`` columns and ``head_theta_deg``, ``head_phi_deg``,
    ``head_psi_deg`` (e.g. compute_gaze output of a session's juggling and
    calibration pattern 1–2 recordings; pattern 3's deliberate torsion is off the
    surface and should be left out).  One row per group: the six coefficients,
    ``rms`` and ``n``.
    """
    rows = []
    for key, g in head_angles.groupby(list(by), sort=True):
        q = donders_quaternions(*np.deg2rad(g[["head_theta_deg", "head_phi_deg", "head_psi_deg"]].to_numpy().T))
        ok = np.isfinite(q).all(axis=1)
        r = dict(zip(by, key if isinstance(key, tuple) else (key,), strict=True))
        if ok.sum() >= 6:
            coeffs, rms = fit_donders(q)
            r.update(coeffs)
            r.update(rms=rms, n=int(ok.sum()))
        else:
            r.update({k: np.nan for k in COEFF_NAMES})
            r.update(rms=np.nan, n=int(ok.sum()))
        rows.append(r)
    return pd.DataFrame(rows)
