"""Reference frames (SPEC §2): lab → table transform, polar puck coordinates,
arm angles, and the ground frame G used for gaze (Appendix C).

Conventions (SPEC §2): table frame origin midway between the arm pivots, x in
the table plane, horizontal, to the subject's right; y in the plane, up the
slope; z = x × y (away from the table). Angles in the table plane are measured
from +y, counter-clockwise positive seen from +z: θ = atan2(−x, y).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "TableTransform",
    "table_transform_from_points",
    "table_transform_from_markers",
    "polar",
    "arm_angle",
    "arm_direction",
    "arm_normal",
    "ground_frame",
    "Apparatus",
]


@dataclass(frozen=True)
class TableTransform:
    """Rigid lab → table transform: ``p_table = R @ (p_lab - origin)``.

    Attributes
    ----------
    rotation : (3, 3) array; its rows are the table axes x, y, z in lab coordinates.
    origin : (3,) array; the table origin (pivot midpoint) in lab coordinates (m).
    """

    rotation: np.ndarray
    origin: np.ndarray

    def __post_init__(self):
        R = np.asarray(self.rotation, dtype=float)
        o = np.asarray(self.origin, dtype=float)
        if R.shape != (3, 3) or o.shape != (3,):
            raise ValueError("rotation must be 3x3 and origin a 3-vector")
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
            raise ValueError("rotation must be a proper rotation matrix")
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "origin", o)

    @classmethod
    def identity(cls) -> TableTransform:
        return cls(np.eye(3), np.zeros(3))

    def apply(self, xyz_lab: np.ndarray) -> np.ndarray:
        """Lab positions (..., 3), metres → table frame (..., 3), metres. NaN stays NaN."""
        xyz_lab = np.asarray(xyz_lab, dtype=float)
        return (xyz_lab - self.origin) @ self.rotation.T

    def apply_vector(self, v_lab: np.ndarray) -> np.ndarray:
        """Rotate free vectors (no translation)."""
        return np.asarray(v_lab, dtype=float) @ self.rotation.T


def _robust_point(p: np.ndarray, name: str) -> np.ndarray:
    p = np.asarray(p, dtype=float)
    if p.ndim == 1:
        p = p[None, :]
    if p.shape[-1] != 3:
        raise ValueError(f"{name}: expected (..., 3) positions, got {p.shape}")
    p = p.reshape(-1, 3)
    ok = np.all(np.isfinite(p), axis=1)
    if not ok.any():
        raise ValueError(f"table marker {name!r} is never visible in the table recording")
    return np.median(p[ok], axis=0)


def table_transform_from_points(
    pivot_left, pivot_right, table_top, pivot_x_m=None, pivot_tolerance_m: float = 0.01
) -> TableTransform:
    """Transform from the three table markers (lab frame, metres; (3,) or (frames, 3)).

    Static recordings are reduced to the per-marker median over visible frames.
    origin = pivot midpoint; x = unit(pivot_right − pivot_left); y = the component
    of (table_top − origin) orthogonal to x, normalised; z = x × y (SPEC §2).

    ``pivot_x_m`` (study.json, optional): the pivots' nominal x in the table frame. The measured
    pivot distance must agree within ``pivot_tolerance_m`` (else ValueError); if the nominal
    values are not symmetric, the origin is shifted along x so that the pivots sit at them
    (SPEC §2's "midway" is then read as the apparatus's own origin).
    """
    pl = _robust_point(pivot_left, "pivot_left")
    pr = _robust_point(pivot_right, "pivot_right")
    tt = _robust_point(table_top, "table_top")
    origin = 0.5 * (pl + pr)
    x = pr - pl
    nx = np.linalg.norm(x)
    if nx < 1e-6:
        raise ValueError("table pivots coincide: cannot build the table frame")
    x = x / nx
    w = tt - origin
    y = w - (w @ x) * x
    ny = np.linalg.norm(y)
    if ny < 1e-6:
        raise ValueError("table_top lies on the pivot axis: cannot build the table frame")
    y = y / ny
    z = np.cross(x, y)
    if pivot_x_m is not None:
        px = [float(v) for v in pivot_x_m]
        if abs(nx - (px[1] - px[0])) > pivot_tolerance_m:
            raise ValueError(
                f"the table recording puts the pivots {nx:.4f} m apart but study.json's pivot_x_m "
                f"{px} says {px[1] - px[0]:.4f} m"
            )
        origin = origin - 0.5 * (px[0] + px[1]) * x
    return TableTransform(np.vstack([x, y, z]), origin)


def table_transform_from_markers(
    markers, labels=("table_pivot_left", "table_pivot_right", "table_top"), pivot_x_m=None
) -> TableTransform:
    """Transform from a session's static table recording (a ``MarkerData``, metres)."""
    missing = [lab for lab in labels if lab not in markers]
    if missing:
        raise ValueError(f"table recording lacks markers {missing}; it has {list(markers.labels)}")
    return table_transform_from_points(*(markers[lab] for lab in labels), pivot_x_m=pivot_x_m)


def polar(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Polar angle θ = atan2(−x, y) (rad, from +y, CCW positive) and radius r (m) in the table plane."""
    xy = np.asarray(xy, dtype=float)
    return np.arctan2(-xy[..., 0], xy[..., 1]), np.hypot(xy[..., 0], xy[..., 1])


def arm_angle(tip_xy: np.ndarray, pivot_xy) -> np.ndarray:
    """Arm angle μ = atan2(−(tip−pivot)_x, (tip−pivot)_y) (rad), SPEC §2."""
    d = np.asarray(tip_xy, dtype=float)[..., :2] - np.asarray(pivot_xy, dtype=float)[:2]
    return np.arctan2(-d[..., 0], d[..., 1])


def arm_direction(mu: np.ndarray) -> np.ndarray:
    """Unit vector along an arm of angle μ (pivot → tip): (−sin μ, cos μ)."""
    mu = np.asarray(mu, dtype=float)
    return np.stack([-np.sin(mu), np.cos(mu)], axis=-1)


def arm_normal(mu: np.ndarray) -> np.ndarray:
    """Unit normal (cos μ, sin μ): direction of decreasing μ (clockwise side of the arm)."""
    mu = np.asarray(mu, dtype=float)
    return np.stack([np.cos(mu), np.sin(mu)], axis=-1)


def ground_frame(tilt_deg: float) -> np.ndarray:
    """Ground frame G in table coordinates: rows G1, G2, G3 (SPEC §2, Appendix C).

    G3 vertical up, G1 horizontal towards the table (horizontal projection of
    table +y), G2 = G3 × G1 (subject's left). With tilt τ:
    G1 = (0, cos τ, −sin τ), G2 = (−1, 0, 0), G3 = (0, sin τ, cos τ).
    ``v_G = ground_frame(τ) @ v_table``.
    """
    t = np.deg2rad(float(tilt_deg))
    g1 = np.array([0.0, np.cos(t), -np.sin(t)])
    g3 = np.array([0.0, np.sin(t), np.cos(t)])
    g2 = np.cross(g3, g1)
    return np.vstack([g1, g2, g3])


@dataclass(frozen=True)
class Apparatus:
    """Apparatus values (study.json ``apparatus``, SPEC §1/§7); the defaults are the thesis's."""

    tilt_deg: float = 12.5
    g_m_s2: float = 9.81
    restitution: float = 0.48
    puck_diameter_m: float = 0.072
    arm_length_m: float = 1.0
    pivot_x_m: tuple = (-0.05, 0.05)
    optotrak_rate_hz: float = 200.0
    eye_rate_hz: float = 200.0

    @classmethod
    def from_dict(cls, d: dict | None) -> Apparatus:
        d = dict(d or {})
        known = {f for f in cls.__dataclass_fields__}
        kw = {k: v for k, v in d.items() if k in known}
        if "pivot_x_m" in kw:
            kw["pivot_x_m"] = tuple(float(v) for v in kw["pivot_x_m"])
            if len(kw["pivot_x_m"]) != 2:
                raise ValueError(f"pivot_x_m must hold two values (left, right), got {d['pivot_x_m']}")
        return cls(**kw)

    @property
    def g_eff(self) -> float:
        """In-plane gravity g·sin τ (m/s², §5.2)."""
        return float(self.g_m_s2 * np.sin(np.deg2rad(self.tilt_deg)))

    @property
    def puck_radius_m(self) -> float:
        return 0.5 * float(self.puck_diameter_m)

    @property
    def pivot_left_xy(self) -> np.ndarray:
        return np.array([float(self.pivot_x_m[0]), 0.0])

    @property
    def pivot_right_xy(self) -> np.ndarray:
        return np.array([float(self.pivot_x_m[1]), 0.0])
