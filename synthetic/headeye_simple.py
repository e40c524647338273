"""Simple head–eye model used until the gaze helper's ``juggle.synthetic.headeye``
is merged: a standing subject with a small head sway, looking at the middle
of the juggling area, eyes near the primary position (small fixational
drift), pupils through the inverse of C.17 with the subject's gains A.

Interface (the one ``study.py`` calls; ``simulate_headeye`` of the gaze
helper can replace it)::

    simulate_headeye_simple(t, puck_xyz, eyes_open, subject_eye, app, rng)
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


def table_to_ground(tilt_deg: float) -> np.ndarray:
    """Rotation whose rows are G1, G2, G3 expressed in the table frame:
    v_G = M @ v_table (SPEC §2: G1 horizontal towards the table, G2 to the
    subject's left, G3 up)."""
    t = math.radians(tilt_deg)
    G1 = np.array([0.0, math.cos(t), -math.sin(t)])
    G3 = np.array([0.0, math.sin(t), math.cos(t)])
    G2 = np.cross(G3, G1)
    return np.vstack([G1, G2, G3])


def draw_eye_params(rng: np.random.Generator) -> dict:
    """Per-subject eye gains A (magnitudes like C.20) and eye-centre offsets."""
    out = {}
    for side in ("left", "right"):
        A = np.array(
            [
                [rng.normal(0.0076, 0.0006), rng.normal(0.0, 0.0004), rng.normal(0.0, 0.002)],
                [rng.normal(0.0, 0.0004), rng.normal(0.0089, 0.0006), rng.normal(0.0, 0.002)],
            ]
        )
        out[side] = {"A": A.tolist(), "centre_offset_m": rng.normal(0, 0.003, 3).tolist()}
    out["helmet_offsets_m"] = rng.normal(0, 0.003, (3, 3)).tolist()
    out["head_home_m"] = [float(rng.normal(0, 0.02)), float(rng.normal(-0.28, 0.03)), float(rng.normal(0.52, 0.03))]
    return out


#: the simulated subjects' eye-centre constants (thesis C.18, C.19), written into study.json; the
#: analysis's default for a study without them is the same (tests/test_synth_truth.py checks it)
ANTHROPOMETRY = {"eye_back_m": 0.09, "eye_lateral_m": 0.01}


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def simulate_headeye_simple(
    t, puck_xyz, eyes_open, subject_eye: dict, app, rng, sway_mm: float = 4.0, anthropometry: dict | None = None
) -> dict:
    n = t.size
    anth = anthropometry or ANTHROPOMETRY
    M = table_to_ground(app.tilt_deg)
    G3_t = M[2]
    home = np.asarray(subject_eye["head_home_m"], float)

    # sway: sums of slow sinusoids (0.1-0.6 Hz)
    def slow(scale):
        out = np.zeros(n)
        for _ in range(3):
            f = rng.uniform(0.1, 0.6)
            out += scale / 3 * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
        return out

    centre = home[None, :] + np.stack([slow(sway_mm * 1e-3), slow(sway_mm * 1e-3), slow(0.5 * sway_mm * 1e-3)], 1)
    look = np.array([0.0, 0.45, 0.0]) + np.stack([slow(0.03), slow(0.03), np.zeros(n)], 1)
    H1 = _unit(look - centre)
    H2 = _unit(np.cross(G3_t[None, :], H1))
    H3 = np.cross(H1, H2)
    off = np.asarray(subject_eye["helmet_offsets_m"], float)
    base = np.array([[0.10, 0.0, -0.02], [0.09, -0.06, 0.04], [0.09, 0.06, 0.04]])  # a, b, c in (H1, H2, H3)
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
        th = np.radians(slow(1.5))
        ph = np.radians(slow(1.5))
        P_head = np.stack([np.cos(th) * np.cos(ph), np.sin(th) * np.cos(ph), -np.sin(ph)], 1)  # C.27
        dirs_t = P_head[:, :1] * H1 + P_head[:, 1:2] * H2 + P_head[:, 2:3] * H3
        gaze[side] = (dirs_t @ M.T, E)
        A = np.asarray(subject_eye[side]["A"], float)
        hv = np.stack([np.sin(th) * np.cos(ph), -np.sin(ph)], 1) - A[:, 2][None, :]
        xy = np.linalg.solve(A[:, :2], hv.T).T  # inverse of C.17 rows 1-2
        xy = xy + rng.normal(0, 0.1 / 0.45, xy.shape)  # ~0.1 deg tracker noise
        xy[~valid] = np.nan
        pupils[side] = (xy[:, 0], xy[:, 1])
    return {"head_markers": markers, "pupils": pupils, "valid": valid, "gaze": gaze, "ground": M}
