"""Simple head–eye model (``sensors.headeye = "simple"``): a standing subject with a small head
sway, looking at the middle of the juggling area, eyes near the primary position (small fixational
drift), pupils through the inverse of C.17 with the subject's gains A. Its parameters are the
``[headeye_simple]`` table of ``synthetic/defaults.toml``.

Interface::

    simulate_headeye_simple(t, eyes_open, subject_eye, app, rng, sway_mm, anthropometry)
        -> dict(head_markers={label: (n, 3) table frame m},
                pupils={"left": (x, y), "right": (x, y)} px (NaN when closed),
                valid=bool (n,),
                gaze={"left": (dirs_G (n, 3), centres_table (n, 3)), "right": ...})

Head frame (C.3, C.7): H1 forward, H2 to the subject's left, H3 = H1 x H2.
Helmet: T_a lower centre, T_b right, T_c left (seen by the subject), so
H1 = unit((T_c - T_a) x (T_b - T_a)) and F = unit(T_c - T_b) = H2.
Eye centres: C.18/C.19 plus the subject's offsets (a few mm).
"""

from __future__ import annotations

import math

import numpy as np

from .config import load_defaults


def table_to_ground(tilt_deg: float) -> np.ndarray:
    """Rotation whose rows are G1, G2, G3 expressed in the table frame:
    v_G = M @ v_table (SPEC §2: G1 horizontal towards the table, G2 to the
    subject's left, G3 up)."""
    t = math.radians(tilt_deg)
    G1 = np.array([0.0, math.cos(t), -math.sin(t)])
    G3 = np.array([0.0, math.sin(t), math.cos(t)])
    G2 = np.cross(G3, G1)
    return np.vstack([G1, G2, G3])


def simple_defaults() -> dict:
    """The model's parameters: the ``[headeye_simple]`` table of ``synthetic/defaults.toml``."""
    return load_defaults()["headeye_simple"]


def draw_eye_params(rng: np.random.Generator, params: dict | None = None) -> dict:
    """Per-subject eye gains A (magnitudes like C.20) and eye-centre offsets; ``params``: the
    ``[headeye_simple]`` table (default :func:`simple_defaults`)."""
    c = simple_defaults() if params is None else params
    (gx, gy), g_sd, x_sd, o_sd = c["gain_mean"], c["gain_sd"], c["cross_sd"], c["offset_sd"]
    out = {}
    for side in ("left", "right"):
        A = np.array(
            [
                [rng.normal(gx, g_sd), rng.normal(0.0, x_sd), rng.normal(0.0, o_sd)],
                [rng.normal(0.0, x_sd), rng.normal(gy, g_sd), rng.normal(0.0, o_sd)],
            ]
        )
        out[side] = {"A": A.tolist(), "centre_offset_m": rng.normal(0, c["centre_offset_sd_m"], 3).tolist()}
    out["helmet_offsets_m"] = rng.normal(0, c["helmet_offset_sd_m"], (3, 3)).tolist()
    out["head_home_m"] = [
        float(rng.normal(m, sd)) for m, sd in zip(c["head_home_mean_m"], c["head_home_sd_m"], strict=True)
    ]
    return out


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def simulate_headeye_simple(
    t,
    eyes_open,
    subject_eye: dict,
    app,
    rng,
    sway_mm: float,
    anthropometry: dict,
    params: dict | None = None,
) -> dict:
    """One juggling recording's helmet markers, pupils and true gaze (module docstring).

    ``sway_mm``: the subject's head sway (mm); ``anthropometry``: eye_back_m, eye_lateral_m (m,
    C.18, C.19); ``params``: the ``[headeye_simple]`` table (default :func:`simple_defaults`).
    """
    c = simple_defaults() if params is None else params
    n = t.size
    anth = anthropometry
    M = table_to_ground(app.tilt_deg)
    G3_t = M[2]
    home = np.asarray(subject_eye["head_home_m"], float)

    # sway: sums of slow sinusoids
    f_lo, f_hi = c["sway_freq_hz"]
    k = int(c["sway_components"])

    def slow(scale):
        out = np.zeros(n)
        for _ in range(k):
            f = rng.uniform(f_lo, f_hi)
            out += scale / k * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
        return out

    sw = sway_mm * 1e-3
    centre = home[None, :] + np.stack([slow(sw), slow(sw), slow(c["sway_vertical_frac"] * sway_mm * 1e-3)], 1)
    wander = c["look_wander_m"]
    look = np.array(c["look_point_m"], float) + np.stack([slow(wander), slow(wander), np.zeros(n)], 1)
    H1 = _unit(look - centre)
    H2 = _unit(np.cross(G3_t[None, :], H1))
    H3 = np.cross(H1, H2)
    off = np.asarray(subject_eye["helmet_offsets_m"], float)
    base = np.array(c["helmet_markers_m"], float)  # a, b, c in (H1, H2, H3)
    markers = {}
    for lab, b, o in zip(("head_a", "head_b", "head_c"), base, off, strict=True):
        bb = b + o
        markers[lab] = centre + bb[0] * H1 + bb[1] * H2 + bb[2] * H3
    Ta, Tb, Tc = markers["head_a"], markers["head_b"], markers["head_c"]
    BT = (Ta + Tb + Tc) / 3
    F = _unit(Tc - Tb)
    h1 = _unit(np.cross(Tc - Ta, Tb - Ta))
    pupils, gaze = {}, {}
    valid = np.asarray(eyes_open, bool)
    for side in ("left", "right"):
        if side == "left":
            E = (2 * BT + Tc) / 3 - anth["eye_back_m"] * h1 + anth["eye_lateral_m"] * F
        else:
            E = (2 * BT + Tb) / 3 - anth["eye_back_m"] * h1 - anth["eye_lateral_m"] * F
        E = E + np.asarray(subject_eye[side]["centre_offset_m"], float)
        # eye-in-head Fick angles: small fixational drift around the primary position
        th = np.radians(slow(c["drift_deg"]))
        ph = np.radians(slow(c["drift_deg"]))
        P_head = np.stack([np.cos(th) * np.cos(ph), np.sin(th) * np.cos(ph), -np.sin(ph)], 1)  # C.27
        dirs_t = P_head[:, :1] * H1 + P_head[:, 1:2] * H2 + P_head[:, 2:3] * H3
        gaze[side] = (dirs_t @ M.T, E)
        A = np.asarray(subject_eye[side]["A"], float)
        hv = np.stack([np.sin(th) * np.cos(ph), -np.sin(ph)], 1) - A[:, 2][None, :]
        xy = np.linalg.solve(A[:, :2], hv.T).T  # inverse of C.17 rows 1-2
        xy = xy + rng.normal(0, c["tracker_noise_deg"] / c["deg_per_px"], xy.shape)
        xy[~valid] = np.nan
        pupils[side] = (xy[:, 0], xy[:, 1])
    return {"head_markers": markers, "pupils": pupils, "valid": valid, "gaze": gaze, "ground": M}
