"""Synthetic head–eye model and eye-tracker sensor model (thesis App. C; seeds 003, 004).

Interface for the study generator (branch ``synth``)
----------------------------------------------------
``draw_headeye_subject(rng, config=None) -> dict``
    Planted, JSON-serialisable parameters of one subject (goes into
    ``truth/subjects.json`` under the subject id).  Keys: ``eyes`` →
    ``left``/``right`` → ``A`` (2×3 gains of C.17, pixels → (sinθcosφ, −sinφ)),
    ``centre_offset_m`` (true eye centre minus the C.18/C.19 one, head frame),
    ``centre_head_m`` (true eye centre, head frame, from the marker barycentre:
    usable as the analysis' ``eye_centre_override``); ``helmet`` (marker
    geometry, ``offset_fick_deg`` = helmet rotation on the head (C.B), LED
    normals and visibility cone); ``donders`` (seed 004 eq. 8 coefficients
    h0, 2h1, 2h2, h11, h22, 2h12, the Table 1 data set drawn, torsional scatter
    about the surface); ``pursuit`` (gain, lag, saccade threshold…); ``head``
    (following gains and time constant, sway); ``blinks``; ``fixation``
    (drift, micro-saccades); ``tracker`` (noise, range); ``calibration``
    (pattern amplitudes); ``a_offset_drift_per_h`` (slow drift of a13, a23).
    ``config`` overrides any default of ``DEFAULTS`` (same nested keys).

``simulate_headeye(time_s, target_xyz_table, subject_params, rng, eyes_open, tilt_deg,
                   anthropometry, *, stance_xyz_ground=None, noise=True, clock_s=0.0) -> HeadEyeResult``
    A juggling recording: the eyes pursue ``target_xyz_table`` (N, 3) (the
    puck, table frame, m; NaN rows — puck lost — are bridged linearly); the
    head follows it slowly.  ``eyes_open``: True
    (vision block: blinks are added), False (eyes closed, with occasional
    openings) or an (N,) bool array used as is.

``simulate_calibration(subject_params, rng, position="A", pattern=1, duration_s=20.0,
                       rate_hz=200.0, hold_s=3.0, tilt_deg=12.5, anthropometry=None, *,
                       noise=True, clock_s=0.0, layout=None) -> (HeadEyeResult, target_xyz_table)``
    A fixation recording (App. C.2.3): primary-position hold for ``hold_s``,
    then head pattern 1 (horizontal then vertical), 2 (circle) or 3 (∞ with
    torsion) at position A (1.3 m from the target), B/C (0.5 m right/left) or
    D (0.5 m closer).  ``target_xyz_table`` (3,) is the fixation-target marker.

``calibration_schedule(calibrations_per_session=3, validation_protocol=True, hold_s=3.0,
                       duration_s=20.0) -> list of dict``
    Which calibration/validation recordings a session holds and when (design.md
    names: run, position = acq, pattern, purpose, after_block, hold_s).

``HeadEyeResult`` fields (N samples): ``time_s``; ``head_a``, ``head_b``,
``head_c`` (N, 3) helmet markers, table frame, m, NOISE-FREE and complete;
``marker_visible`` (N, 3) bool (LED drop-outs at eccentric head orientations:
apply NaN where False); ``pupil_left_xy``, ``pupil_right_xy`` (N, 2) pixels
WITH tracker noise, NaN where invalid; ``valid_left``, ``valid_right``;
``los_left_g``, ``los_right_g``, ``los_cyc_g`` true unit lines of sight in G;
``eye_left_table``, ``eye_right_table`` true eye centres (table frame);
``head_fick_deg`` true head angles; ``eyes_open``, ``blink``, ``saccade``.
``truth_gaze_table()`` gives the SPEC/design ``truth/<stem>_gaze.tsv`` rows.
Optotrak noise and the lab-frame transform are the caller's (synth) job.

``noise=False`` switches off the sensor and fixation noise (tracker noise,
fixational drift and square-wave jerks, saccade landing errors, head wander,
sway and torsional scatter); blinks, LED drop-outs, the helmet offset and the
eye-centre displacements stay.  ``period_one_puck(tempo_s, duration_s, ...)`` is
an ideal period-one puck for tests and demos (not the generator's physics).

Frames and places: the ground frame G shares the table-frame origin.  While
juggling the cyclopean eye stands at ``stance_ground_m`` (default 0.45 m behind
and 0.55 m above the pivots); calibration stands A–D and the target come from
``calibration_layout`` (target at eye height, A 1.3 m away, B/C 0.5 m to the
right/left, D 0.5 m closer).  The head frame is the one the subject adopts in
the primary-position hold (``hold_posture_sd_deg`` = 0 by default; a non-zero
value rotates the reference, which the gains A then absorb to first order).

``clock_s`` is the session clock (s since the session's first calibration):
it drives the slow drift of the tracker offsets a13, a23 (helmet slippage),
so the beginning/middle/end calibrations differ slightly.  The planted ``A``
is the value at clock 0.

Model summary
-------------
Head: a rigid head rotating about a neck pivot (so rotations translate the
eyes), standing sway of a few mm.  Yaw and pitch follow the task (calibration
patterns; while juggling a slow, partial, low-pass following of the puck
direction — the oculocentric division of labour of seed 003: the eye does the
fast tracking).  Torsion puts the head on the subject's Donders surface
(seed 004 eq. 8, solved for ψ in the Fick/Tait–Bryan parametrisation, eq. 9–10)
plus a small slow scatter; pattern 3 adds a deliberate ±30° torsion.
Eyes: smooth pursuit with gain, latency, partial prediction along the flight
and anticipation of the reversal at the impacts (the subject makes them) on the
cyclopean direction to the target; catch-up saccades (main sequence,
minimum-jerk profile) when the retinal error seen one saccadic latency earlier
exceeds a threshold; vergence on the target distance.  During calibration
fixation: conjugate drift (Ornstein–Uhlenbeck, a few arc-minutes) and
square-wave jerks (0.6–1.5° away from the target and back).
Sensors: pupil pixels = inverse of C.1–C.2 with the subject's A, tracker
noise ~0.1° (Clarke et al.: 0.11° h, 0.09° v), detection range ±40°, blinks
invalid; helmet markers rotated by the helmet offset; LEDs visible only within
a cone about their normal as seen from the Optotrak.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.signal import lfilter, lfilter_zi

from juggle_analysis.gaze import geometry as geo
from juggle_analysis.gaze.donders import COEFF_NAMES, donders_torsion

from .headeye_simple import ANTHROPOMETRY

__all__ = [
    "DEFAULTS",
    "DONDERS_TABLE1",
    "HeadEyeResult",
    "draw_headeye_subject",
    "simulate_headeye",
    "simulate_calibration",
    "calibration_layout",
    "calibration_schedule",
    "period_one_puck",
    "PATTERN_NAMES",
]

# seed 004, Table 1: data set → (h0, 2h1, 2h2, h11, h22, 2h12)
DONDERS_TABLE1 = {
    2: (-0.0087, -0.0611, +0.0628, -0.1434, -0.0067, -2.2738),
    3: (-0.0129, -0.0680, -0.1032, +0.1626, -0.0015, -0.2548),
    4: (+0.0036, +0.0274, -0.0919, +0.2691, +0.1695, -0.4636),
    6: (-0.0010, -0.0201, +0.0148, +0.0151, -0.1667, -2.5346),
    8: (-0.0062, -0.0912, +0.2553, -0.4585, -0.1278, -1.0661),
    13: (+0.0094, -0.0312, +0.0262, +0.5694, +0.1996, -2.4467),
}

PATTERN_NAMES = {1: "horizontal then vertical", 2: "circle", 3: "infinity with torsion"}

DEFAULTS = {
    "helmet": {
        "half_width_m": 0.075,
        "height_m": 0.06,
        "offset_sd_deg": 3.0,
        "led_tilt_deg": 25.0,
        "led_cone_deg": [64.0, 72.0],
        "neck_pivot_head_m": [-0.17, 0.0, -0.12],
    },
    "eyes": {
        "gain_x": [0.0070, 0.0092],
        "gain_y": [0.0075, 0.0095],
        "camera_roll_sd_deg": 3.0,
        "shear_sd": 0.0003,
        "offset_sd": 0.0008,
        "centre_offset_sd_m": 0.002,
    },
    "tracker": {"noise_deg": [0.11, 0.09], "range_deg": 40.0},
    "a_offset_drift_per_h": 0.0015,  # SD of the per-hour drift of a13, a23 (≈0.1°/h)
    "donders": {"torsion_sd_deg": 0.6, "torsion_tau_s": 0.4, "coeff_jitter": 0.0},
    "pursuit": {
        "gain": [0.84, 0.95],
        "lag_s": [0.07, 0.11],
        "prediction": [0.5, 0.8],
        "anticipation": [0.4, 0.7],
        "position_gain_per_s": [0.0, 0.5],
        "saccade_threshold_deg": [1.5, 2.5],
        "saccade_latency_s": [0.08, 0.13],
        "refractory_s": 0.05,
        "landing_sd_frac": 0.08,
        "max_accel_dps2": 400.0,
    },
    "head": {
        "yaw_gain": [0.25, 0.45],
        "pitch_gain": [0.45, 0.65],
        "tau_s": [0.25, 0.45],
        "no_vision_gain_factor": 0.3,
        "wander_sd_deg": 1.0,
        "wander_tau_s": 2.0,
        "sway_sd_m": 0.003,
        "sway_tau_s": 1.5,
        "hold_posture_sd_deg": 0.0,
    },
    "blinks": {
        "rate_per_min": [8.0, 16.0],
        "duration_s": [0.10, 0.25],
        "closed_opening_rate_per_min": [0.5, 2.0],
        "closed_opening_s": [0.3, 1.2],
    },
    "fixation": {
        "drift_sd_deg": [0.03, 0.07],
        "drift_tau_s": 0.10,
        "microsaccade_rate_hz": [0.2, 0.5],
        "microsaccade_amp_deg": [0.6, 1.5],
        "square_wave_hold_s": [0.15, 0.35],
    },
    "calibration": {
        "yaw_amp_deg": [32.0, 37.0],
        "pitch_amp_deg": [20.0, 25.0],
        "circle_yaw_amp_deg": [26.0, 30.0],
        "inf_yaw_amp_deg": [33.0, 37.0],
        "inf_pitch_amp_deg": [20.0, 24.0],
        "inf_torsion_amp_deg": [26.0, 32.0],
        "mean_speed_dps": [22.0, 28.0],
        "centre_gain": 0.55,
    },
    "stance_ground_m": [-0.45, 0.0, 0.55],  # nominal cyclopean eye while juggling (G, from the table origin)
    "camera_ground_m": [2.6, 0.0, 2.3],  # Optotrak on the ceiling ~3 m in front of the subject
}


def _merge(base, over):
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _u(rng, lohi):
    lo, hi = lohi
    return float(rng.uniform(lo, hi))


def _local_markers(p):
    w, h = p["helmet"]["half_width_m"], p["helmet"]["height_m"]
    return np.array([[0.0, 0.0, -2 * h / 3], [0.0, -w, h / 3], [0.0, w, h / 3]])  # a, b, c


def _nominal_eyes(p, anthropometry):
    w, h = p["helmet"]["half_width_m"], p["helmet"]["height_m"]
    back, lat = anthropometry["eye_back_m"], anthropometry["eye_lateral_m"]
    # C.18/C.19 with B_T at the origin: (2B + T_c)/3 = T_c/3
    return {"left": np.array([-back, w / 3 + lat, h / 9]), "right": np.array([-back, -w / 3 - lat, h / 9])}


DEFAULT_ANTHROPOMETRY = ANTHROPOMETRY


def draw_headeye_subject(rng: np.random.Generator, config: dict | None = None) -> dict:
    """Draw one subject's planted head–eye parameters (JSON-serialisable dict)."""
    c = _merge(DEFAULTS, config)
    anth = c.get("anthropometry", DEFAULT_ANTHROPOMETRY)
    p = {"helmet": {}, "eyes": {}}
    hc = c["helmet"]
    p["helmet"] = {
        "half_width_m": hc["half_width_m"],
        "height_m": hc["height_m"],
        "offset_fick_deg": [float(x) for x in rng.normal(0, hc["offset_sd_deg"], 3)],
        "led_tilt_deg": hc["led_tilt_deg"],
        "led_cone_deg": _u(rng, hc["led_cone_deg"]),
        "neck_pivot_head_m": list(hc["neck_pivot_head_m"]),
    }
    nominal = _nominal_eyes(p, anth)
    ec = c["eyes"]
    for eye in ("left", "right"):
        gx, gy = _u(rng, ec["gain_x"]), _u(rng, ec["gain_y"])
        roll = np.deg2rad(rng.normal(0, ec["camera_roll_sd_deg"]))
        A2 = np.array([[gx * np.cos(roll), gx * np.sin(roll)], [-gy * np.sin(roll), gy * np.cos(roll)]])
        A2 = A2 + rng.normal(0, ec["shear_sd"], (2, 2))
        a3 = rng.normal(0, ec["offset_sd"], 2)
        A = np.column_stack([A2, a3])
        off = rng.normal(0, ec["centre_offset_sd_m"], 3)
        p["eyes"][eye] = {
            "A": A.tolist(),
            "centre_offset_m": off.tolist(),
            "centre_head_m": (nominal[eye] + off).tolist(),
        }
    p["anthropometry"] = dict(anth)
    p["tracker"] = {"noise_deg": list(c["tracker"]["noise_deg"]), "range_deg": c["tracker"]["range_deg"]}
    p["a_offset_drift_per_h"] = {
        e: [float(x) for x in rng.normal(0, c["a_offset_drift_per_h"], 2)] for e in ("left", "right")
    }
    ds = int(rng.choice(sorted(DONDERS_TABLE1)))
    coeffs = np.array(DONDERS_TABLE1[ds]) + rng.normal(0, c["donders"]["coeff_jitter"], 6)
    p["donders"] = {
        "dataset": ds,
        **dict(zip(COEFF_NAMES, map(float, coeffs), strict=True)),
        "torsion_sd_deg": c["donders"]["torsion_sd_deg"],
        "torsion_tau_s": c["donders"]["torsion_tau_s"],
    }
    pc = c["pursuit"]
    p["pursuit"] = {
        "gain": _u(rng, pc["gain"]),
        "lag_s": _u(rng, pc["lag_s"]),
        "prediction": _u(rng, pc["prediction"]),
        "anticipation": _u(rng, pc["anticipation"]),
        "position_gain_per_s": _u(rng, pc["position_gain_per_s"]),
        "saccade_threshold_deg": _u(rng, pc["saccade_threshold_deg"]),
        "saccade_latency_s": _u(rng, pc["saccade_latency_s"]),
        "max_accel_dps2": pc["max_accel_dps2"],
        "refractory_s": pc["refractory_s"],
        "landing_sd_frac": pc["landing_sd_frac"],
    }
    hd = c["head"]
    p["head"] = {
        "yaw_gain": _u(rng, hd["yaw_gain"]),
        "pitch_gain": _u(rng, hd["pitch_gain"]),
        "tau_s": _u(rng, hd["tau_s"]),
        "no_vision_gain_factor": hd["no_vision_gain_factor"],
        "wander_sd_deg": hd["wander_sd_deg"],
        "wander_tau_s": hd["wander_tau_s"],
        "sway_sd_m": hd["sway_sd_m"],
        "sway_tau_s": hd["sway_tau_s"],
        "hold_posture_sd_deg": hd["hold_posture_sd_deg"],
    }
    bc = c["blinks"]
    p["blinks"] = {
        "rate_per_min": _u(rng, bc["rate_per_min"]),
        "duration_s": list(bc["duration_s"]),
        "closed_opening_rate_per_min": _u(rng, bc["closed_opening_rate_per_min"]),
        "closed_opening_s": list(bc["closed_opening_s"]),
    }
    fc = c["fixation"]
    p["fixation"] = {
        "drift_sd_deg": _u(rng, fc["drift_sd_deg"]),
        "drift_tau_s": fc["drift_tau_s"],
        "microsaccade_rate_hz": _u(rng, fc["microsaccade_rate_hz"]),
        "microsaccade_amp_deg": list(fc["microsaccade_amp_deg"]),
        "square_wave_hold_s": list(fc["square_wave_hold_s"]),
    }
    cc = c["calibration"]
    p["calibration"] = {k: (_u(rng, v) if isinstance(v, list) else v) for k, v in cc.items()}
    p["stance_ground_m"] = list(c["stance_ground_m"])
    p["camera_ground_m"] = list(c["camera_ground_m"])
    return p


# --------------------------------------------------------------------------- result


@dataclass
class HeadEyeResult:
    time_s: np.ndarray
    head_a: np.ndarray
    head_b: np.ndarray
    head_c: np.ndarray
    marker_visible: np.ndarray
    pupil_left_xy: np.ndarray
    pupil_right_xy: np.ndarray
    valid_left: np.ndarray
    valid_right: np.ndarray
    los_left_g: np.ndarray
    los_right_g: np.ndarray
    los_cyc_g: np.ndarray
    eye_left_table: np.ndarray
    eye_right_table: np.ndarray
    head_fick_deg: np.ndarray
    eyes_open: np.ndarray
    blink: np.ndarray
    saccade: np.ndarray

    def markers_with_dropouts(self):
        """head_a/b/c with NaN where the LED was not visible."""
        out = []
        for i, m in enumerate((self.head_a, self.head_b, self.head_c)):
            m = m.copy()
            m[~self.marker_visible[:, i]] = np.nan
            out.append(m)
        return tuple(out)

    def truth_gaze_table(self) -> pd.DataFrame:
        """Long table: time_s, eye (left|right|cyclopean), gx, gy, gz (G), ex, ey, ez (table frame)."""
        cyc_e = 0.5 * (self.eye_left_table + self.eye_right_table)
        parts = []
        for eye, g, e in (
            ("left", self.los_left_g, self.eye_left_table),
            ("right", self.los_right_g, self.eye_right_table),
            ("cyclopean", self.los_cyc_g, cyc_e),
        ):
            parts.append(
                pd.DataFrame(
                    {
                        "time_s": self.time_s,
                        "eye": eye,
                        "gx": g[:, 0],
                        "gy": g[:, 1],
                        "gz": g[:, 2],
                        "ex": e[:, 0],
                        "ey": e[:, 1],
                        "ez": e[:, 2],
                    }
                )
            )
        return pd.concat(parts, ignore_index=True)


# --------------------------------------------------------------------------- processes


def _ou(rng, n, dt, sd, tau, dims=1):
    """Stationary Ornstein–Uhlenbeck samples (n, dims)."""
    if sd <= 0 or n == 0:
        return np.zeros((n, dims))
    a = np.exp(-dt / tau)
    w = rng.normal(0, sd * np.sqrt(1 - a * a), (n, dims))
    w[0] = rng.normal(0, sd, dims)
    return lfilter([1.0], [1.0, -a], w, axis=0)


def _events(rng, n, dt, rate_hz, dur_range):
    """Boolean mask of Poisson events with uniform durations."""
    mask = np.zeros(n, bool)
    if rate_hz <= 0:
        return mask
    t, T = 0.0, n * dt
    while True:
        t += rng.exponential(1.0 / rate_hz)
        if t >= T:
            break
        d = rng.uniform(*dur_range)
        mask[int(t / dt) : int((t + d) / dt) + 1] = True
        t += d
    return mask


def _lowpass2(x, dt, tau):
    """Critically damped 2nd-order low-pass (two first-order stages), started at x[0]."""
    a = np.exp(-dt / tau)
    b, den = [1 - a], [1, -a]
    zi = lfilter_zi(b, den)
    y, _ = lfilter(b, den, x, axis=0, zi=zi[:, None] * x[:1])
    y, _ = lfilter(b, den, y, axis=0, zi=zi[:, None] * x[:1])
    return y


def _rot_from_fick_deg(th, ph, ps):
    return geo.fick_rotation(np.deg2rad(th), np.deg2rad(ph), np.deg2rad(ps))


def _head_torsion_deg(p, th_deg, ph_deg, rng, dt, noise=True):
    d = p["donders"]
    coeffs = {k: d[k] for k in COEFF_NAMES}
    psi = np.rad2deg(donders_torsion(np.deg2rad(th_deg), np.deg2rad(ph_deg), coeffs))
    if noise:
        psi = psi + _ou(rng, th_deg.size, dt, d["torsion_sd_deg"], d["torsion_tau_s"])[:, 0]
    return psi


# --------------------------------------------------------------------------- rendering


def _render(
    p,
    time_s,
    R_true,
    pivot_g,
    los_fn,
    eyes_open,
    blink,
    saccade,
    rng,
    tilt_deg,
    anthropometry,
    noise,
    clock_s,
    head_fick_deg,
):
    """Markers, eye centres, pupils and validity from the head pose and the gaze.

    ``los_fn(el_g, er_g) -> (los_l, los_r, los_cyc)`` gives the true lines of sight (G).
    """
    n = time_s.size
    Mtg = geo.table_to_ground_matrix(tilt_deg)
    local = _local_markers(p)
    pivot_local = np.asarray(p["helmet"]["neck_pivot_head_m"], float)
    b_g = pivot_g - np.einsum("nij,j->ni", R_true, pivot_local)  # marker barycentre
    R_off = _rot_from_fick_deg(*p["helmet"]["offset_fick_deg"])
    R_mark = R_true @ R_off
    marks = [b_g + np.einsum("nij,j->ni", R_mark, local[i]) for i in range(3)]
    el = b_g + np.einsum("nij,j->ni", R_true, np.asarray(p["eyes"]["left"]["centre_head_m"]))
    er = b_g + np.einsum("nij,j->ni", R_true, np.asarray(p["eyes"]["right"]["centre_head_m"]))
    los_l, los_r, los_c = los_fn(el, er)

    # LED visibility: normal within a cone about the direction to the camera
    tilt = np.deg2rad(p["helmet"]["led_tilt_deg"])
    normals = np.array(
        [
            [np.cos(np.deg2rad(10)), 0, -np.sin(np.deg2rad(10))],
            [np.cos(tilt), -np.sin(tilt), 0.0],
            [np.cos(tilt), np.sin(tilt), 0.0],
        ]
    )
    cam = np.asarray(p["camera_ground_m"], float)
    cone = np.deg2rad(p["helmet"]["led_cone_deg"])
    vis = np.empty((n, 3), bool)
    for i in range(3):
        nw = np.einsum("nij,j->ni", R_mark, normals[i])
        vis[:, i] = geo.angle_between(nw, cam - marks[i]) < cone

    sd_h, sd_v = np.deg2rad(p["tracker"]["noise_deg"]) if noise else (0.0, 0.0)
    rng_lim = np.deg2rad(p["tracker"]["range_deg"])
    hours = float(clock_s) / 3600.0
    out = {}
    for eye, los in (("left", los_l), ("right", los_r)):
        ph = np.einsum("nji,nj->ni", R_true, los)  # eye-in-head (true head frame)
        th_e, ph_e = geo.direction_fick_angles(ph)
        ecc = geo.angle_between(ph, np.array([1.0, 0.0, 0.0]))
        th_m = th_e + rng.normal(0, sd_h, n) if sd_h > 0 else th_e
        ph_m = ph_e + rng.normal(0, sd_v, n) if sd_v > 0 else ph_e
        pm = np.column_stack([np.cos(th_m) * np.cos(ph_m), np.sin(th_m) * np.cos(ph_m), -np.sin(ph_m)])
        A = np.array(p["eyes"][eye]["A"], float)
        A[:, 2] += hours * np.asarray(p["a_offset_drift_per_h"][eye])
        xy = geo.pupil_from_direction(pm, A)
        valid = eyes_open & ~blink & (ecc <= rng_lim)
        xy[~valid] = np.nan
        out[eye] = (xy, valid)
    to_t = lambda v: v @ Mtg  # noqa: E731  (G → table: v_t = Mᵀ v_G)
    return HeadEyeResult(
        time_s=time_s,
        head_a=to_t(marks[0]),
        head_b=to_t(marks[1]),
        head_c=to_t(marks[2]),
        marker_visible=vis,
        pupil_left_xy=out["left"][0],
        pupil_right_xy=out["right"][0],
        valid_left=out["left"][1],
        valid_right=out["right"][1],
        los_left_g=los_l,
        los_right_g=los_r,
        los_cyc_g=los_c,
        eye_left_table=to_t(el),
        eye_right_table=to_t(er),
        head_fick_deg=head_fick_deg,
        eyes_open=eyes_open,
        blink=blink,
        saccade=saccade,
    )


def _pivot_for_eye(p, eye_g):
    """Neck-pivot position that puts the cyclopean eye at ``eye_g`` with the head in primary position."""
    cyc = 0.5 * (np.asarray(p["eyes"]["left"]["centre_head_m"]) + np.asarray(p["eyes"]["right"]["centre_head_m"]))
    return np.asarray(eye_g, float) - cyc + np.asarray(p["helmet"]["neck_pivot_head_m"], float)


def _sway(p, rng, n, dt, noise):
    if not noise:
        return np.zeros((n, 3))
    s = _ou(rng, n, dt, p["head"]["sway_sd_m"], p["head"]["sway_tau_s"], 3)
    s[:, 2] *= 0.3
    return s


# --------------------------------------------------------------------------- calibration


def calibration_layout(layout=None) -> dict:
    """Ground-frame positions (m): target C and the cyclopean eye at stands A–D (App. C.2.3)."""
    lay = {"target_ground_m": [0.85, 0.0, 0.55], "distance_m": 1.3, "lateral_m": 0.5, "closer_m": 0.5}
    lay.update(layout or {})
    c = np.asarray(lay["target_ground_m"], float)
    a = c - np.array([lay["distance_m"], 0.0, 0.0])
    stands = {
        "A": a,
        "B": a + [0.0, -lay["lateral_m"], 0.0],
        "C": a + [0.0, lay["lateral_m"], 0.0],
        "D": a + [lay["closer_m"], 0.0, 0.0],
    }
    return {"target": c, "stands": stands}


def _pattern_angles(p, pattern, t, centre_th, centre_ph):
    """Head yaw, pitch and extra torsion (deg) of the calibration patterns (t from pattern start).

    All three ramp in smoothly over the first second.
    """
    c = p["calibration"]
    T = t[-1] if t.size else 0.0
    ramp = np.clip(t / 1.0, 0, 1)
    ramp = ramp * ramp * (3 - 2 * ramp)
    extra = np.zeros_like(t)
    if pattern == 1:
        ay, ap = c["yaw_amp_deg"], c["pitch_amp_deg"]
        half = T / 2
        fy = c["mean_speed_dps"] / (4 * ay)
        fp = c["mean_speed_dps"] / (4 * ap)
        th = np.where(t < half, ay * np.sin(2 * np.pi * fy * t), 0.0)
        ph = np.where(t >= half, ap * np.sin(2 * np.pi * fp * np.clip(t - half, 0, None)), 0.0)
        env = np.clip(np.abs(t - half) / 0.8, 0, 1)  # smooth hand-over between the halves
        env = env * env * (3 - 2 * env)
        th, ph = th * env, ph * env
    elif pattern == 2:
        ay, ap = c["circle_yaw_amp_deg"], c["pitch_amp_deg"]
        w = np.deg2rad(c["mean_speed_dps"]) / np.deg2rad(np.sqrt((ay**2 + ap**2) / 2))
        th, ph = ay * np.sin(w * t), ap * np.cos(w * t)
    elif pattern == 3:
        ay, ap, at = c["inf_yaw_amp_deg"], c["inf_pitch_amp_deg"], c["inf_torsion_amp_deg"]
        w = np.deg2rad(c["mean_speed_dps"]) / np.deg2rad(np.sqrt((ay**2 + (2 * ap) ** 2) / 2))
        th, ph = ay * np.sin(w * t), ap * np.sin(2 * w * t)
        extra = at * np.sin(w * t)
    else:
        raise ValueError(f"pattern must be 1, 2 or 3, got {pattern}")
    return centre_th * ramp + th * ramp, centre_ph * ramp + ph * ramp, extra * ramp


def simulate_calibration(
    subject_params,
    rng,
    position="A",
    pattern=1,
    duration_s=20.0,
    rate_hz=200.0,
    hold_s=3.0,
    tilt_deg=12.5,
    anthropometry=None,
    *,
    noise=True,
    clock_s=0.0,
    layout=None,
):
    """Fixation recording of App. C.2.3; returns (HeadEyeResult, target_xyz_table (3,))."""
    p = subject_params
    if position not in ("A", "B", "C", "D"):
        raise ValueError(f"position must be A, B, C or D, got {position!r}")
    anthropometry = anthropometry or p.get("anthropometry", DEFAULT_ANTHROPOMETRY)
    dt = 1.0 / float(rate_hz)
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) * dt
    lay = calibration_layout(layout)
    C = lay["target"]
    stand = lay["stands"][position]
    pivot = _pivot_for_eye(p, stand) + _sway(p, rng, n, dt, noise)

    # head: hold in primary position, then the pattern around a centre turned towards the target
    d = C - stand
    az = np.rad2deg(np.arctan2(d[1], d[0]))
    el = np.rad2deg(-np.arcsin(d[2] / np.linalg.norm(d)))
    cg = p["calibration"]["centre_gain"]
    n_hold = min(int(round(hold_s * rate_hz)), n)
    tp = np.clip(t - hold_s, 0, None)
    th, ph, extra = _pattern_angles(p, int(pattern), tp, cg * az, cg * el)
    psi = _head_torsion_deg(p, th, ph, rng, dt, noise) + extra
    if n_hold > 0:
        # primary-position hold: head at identity up to a small posture error, then the pattern
        g = np.clip((t - hold_s) / 1.0, 0, 1)
        g = g * g * (3 - 2 * g)
        e0 = rng.normal(0, p["head"]["hold_posture_sd_deg"], 3) if noise else np.zeros(3)
        th = th + e0[0] * (1 - g)
        ph = ph + e0[1] * (1 - g)
        psi = psi * g + e0[2] * (1 - g)
    R = _rot_from_fick_deg(th, ph, psi)

    blink = _events(rng, n, dt, p["blinks"]["rate_per_min"] / 60.0, p["blinks"]["duration_s"])
    fx = p["fixation"]
    if noise:
        err = _ou(rng, n, dt, np.deg2rad(fx["drift_sd_deg"]), fx["drift_tau_s"], 2)
        sacc = np.zeros(n, bool)
        k = 0
        while True:
            # square-wave jerk: a small saccade away from the target, a short hold, a saccade back
            k += int(rng.exponential(1.0 / fx["microsaccade_rate_hz"]) / dt) + 1
            if k >= n:
                break
            amp = np.deg2rad(rng.uniform(*fx["microsaccade_amp_deg"]))
            ang = rng.uniform(0, 2 * np.pi)
            dur = int(round((0.021 + 0.0022 * np.rad2deg(amp)) / dt)) + 1
            hold = int(round(rng.uniform(*fx["square_wave_hold_s"]) / dt))
            prof = np.linspace(0, 1, dur + 1)[1:]
            prof = 10 * prof**3 - 15 * prof**4 + 6 * prof**5
            shape = np.concatenate([prof, np.ones(hold), 1 - prof])
            seg = slice(k, min(n, k + shape.size))
            err[seg] += shape[: seg.stop - seg.start, None] * (amp * np.array([np.cos(ang), np.sin(ang)]))
            sacc[k : min(n, k + dur)] = True
            sacc[min(n, k + dur + hold) : min(n, k + 2 * dur + hold)] = True
            k += shape.size
    else:
        err = np.zeros((n, 2))
        sacc = np.zeros(n, bool)

    def los_fn(el_g, er_g):
        out = []
        for e in (el_g, er_g):
            ph_ = np.einsum("nji,nj->ni", R, C - e)
            a_, b_ = geo.direction_fick_angles(ph_)
            a_, b_ = a_ + err[:, 0], b_ + err[:, 1]
            pe = np.column_stack([np.cos(a_) * np.cos(b_), np.sin(a_) * np.cos(b_), -np.sin(b_)])
            out.append(np.einsum("nij,nj->ni", R, pe))
        cyc = geo.unit(C - 0.5 * (el_g + er_g))
        return out[0], out[1], cyc

    res = _render(
        p,
        t,
        R,
        pivot,
        los_fn,
        np.ones(n, bool),
        blink,
        sacc,
        rng,
        tilt_deg,
        anthropometry,
        noise,
        clock_s,
        np.column_stack([th, ph, psi]),
    )
    return res, geo.ground_to_table(C, tilt_deg)


# --------------------------------------------------------------------------- juggling


def _pursuit(target_ang, dt, pp, rng, noise):
    """Cyclopean gaze angles (rad, (N, 2)) pursuing ``target_ang`` with catch-up saccades.

    Smooth pursuit: gaze velocity = gain · [(1 − α)(v_t + a_t·prediction·lag) evaluated
    ``lag`` earlier + α v_t now] + a weak position term.  The first part is a delayed
    velocity signal extrapolated along the flight by an internal model (target
    accelerations above ``max_accel_dps2`` — the impacts — are not extrapolated); the
    second, weighted by ``anticipation`` α, is the subject's anticipation of the puck's
    motion, including the reversal at the impacts the subject produces (efference copy).
    Catch-up saccades: when the retinal error seen
    ``saccade_latency_s`` earlier exceeds the threshold, a saccade (main sequence
    duration 21 ms + 2.2 ms/deg, minimum-jerk profile) lands where the delayed target
    estimate predicts the target at the saccade's end.
    """
    n = target_ang.shape[0]
    vel = np.gradient(target_ang, dt, axis=0)
    acc = np.gradient(vel, dt, axis=0)
    amax = np.deg2rad(pp.get("max_accel_dps2", 400.0))
    acc = np.where(np.linalg.norm(acc, axis=1, keepdims=True) > amax, 0.0, acc)
    lag = int(round(pp["lag_s"] / dt))
    lead_s = pp.get("prediction", 0.0) * pp["lag_s"]
    drive = vel + acc * lead_s
    slat = int(round(pp.get("saccade_latency_s", pp["lag_s"] + 0.05) / dt))
    gain, kp = pp["gain"], pp["position_gain_per_s"]
    anti = pp.get("anticipation", 0.0)
    thr = np.deg2rad(pp["saccade_threshold_deg"])
    refr = int(round(pp["refractory_s"] / dt))
    # the loop runs on Python floats (x and y separately): same arithmetic as the
    # vector form, without the per-sample numpy overhead
    tx, ty = target_ang[:, 0].tolist(), target_ang[:, 1].tolist()
    dx, dy = drive[:, 0].tolist(), drive[:, 1].tolist()
    vx, vy = vel[:, 0].tolist(), vel[:, 1].tolist()
    gx, gy = [0.0] * n, [0.0] * n
    gx[0], gy[0] = tx[0], ty[0]
    sacc = np.zeros(n, bool)
    s_left = 0
    s_prof = None
    s0x = s0y = svx = svy = 0.0
    since = refr
    k = 0
    hyp = math.hypot
    for i in range(1, n):
        if s_left > 0:
            gx[i] = s0x + svx * s_prof[k]
            gy[i] = s0y + svy * s_prof[k]
            k += 1
            s_left -= 1
            sacc[i] = True
            since = 0
            continue
        m = max(i - 1 - lag, 0)
        ex, ey = tx[m] - gx[m], ty[m] - gy[m]
        gx[i] = gx[i - 1] + dt * (gain * ((1 - anti) * dx[m] + anti * vx[i - 1]) + kp * ex)
        gy[i] = gy[i - 1] + dt * (gain * ((1 - anti) * dy[m] + anti * vy[i - 1]) + kp * ey)
        since += 1
        ms = max(i - 1 - slat, 0)
        if since > refr + slat and hyp(tx[ms] - gx[ms], ty[ms] - gy[ms]) > thr:
            estx = tx[m] + dx[m] * (i - m) * dt  # delayed estimate, extrapolated to now
            esty = ty[m] + dy[m] * (i - m) * dt
            amp0 = hyp(estx - gx[i], esty - gy[i])
            dur = 0.021 + 0.0022 * math.degrees(amp0)
            landx, landy = estx + dx[m] * dur, esty + dy[m] * dur
            if noise:
                ln = rng.normal(0, pp["landing_sd_frac"] * amp0, 2)
                landx, landy = landx + float(ln[0]), landy + float(ln[1])
            nd = max(int(round(dur / dt)), 2)
            pr = np.linspace(0, 1, nd + 1)[1:]
            s_prof = (10 * pr**3 - 15 * pr**4 + 6 * pr**5).tolist()
            s0x, s0y, svx, svy = gx[i], gy[i], landx - gx[i], landy - gy[i]
            s_left, k = nd, 0
    g = np.column_stack([np.asarray(gx), np.asarray(gy)])
    return g, sacc


def simulate_headeye(
    time_s,
    target_xyz_table,
    subject_params,
    rng,
    eyes_open,
    tilt_deg,
    anthropometry=None,
    *,
    stance_xyz_ground=None,
    noise=True,
    clock_s=0.0,
):
    """Juggling recording: eyes pursue the target, head follows slowly (see module docstring)."""
    p = subject_params
    anthropometry = anthropometry or p.get("anthropometry", DEFAULT_ANTHROPOMETRY)
    t = np.asarray(time_s, float)
    n = t.size
    if n < 2:
        raise ValueError("need at least 2 samples")
    dt = float(np.median(np.diff(t)))
    tgt = np.array(target_xyz_table, dtype=float)
    if tgt.shape != (n, 3):
        raise ValueError(f"target_xyz_table must have shape ({n}, 3), got {tgt.shape}")
    good = np.isfinite(tgt).all(axis=1)
    if not good.any():
        raise ValueError("target_xyz_table has no finite sample")
    if not good.all():  # puck not on the table (lost, relaunch): the gaze goes via the gap
        idx = np.arange(n)
        for j in range(3):
            tgt[:, j] = np.interp(idx, idx[good], tgt[good, j])
    tgt_g = geo.table_to_ground(tgt, tilt_deg)
    stance = np.asarray(stance_xyz_ground if stance_xyz_ground is not None else p["stance_ground_m"], float)

    # eyes open / blinks
    if np.ndim(eyes_open) == 0:
        if bool(eyes_open):
            open_ = np.ones(n, bool)
            blink = _events(rng, n, dt, p["blinks"]["rate_per_min"] / 60.0, p["blinks"]["duration_s"])
            vision = True
        else:
            open_ = _events(
                rng, n, dt, p["blinks"]["closed_opening_rate_per_min"] / 60.0, p["blinks"]["closed_opening_s"]
            )
            blink = np.zeros(n, bool)
            vision = False
    else:
        open_ = np.asarray(eyes_open, bool)
        if open_.shape != (n,):
            raise ValueError("eyes_open array must have one value per sample")
        blink = np.zeros(n, bool)
        vision = bool(open_.mean() > 0.5)

    # head follows the target direction seen from the nominal eye, low-pass and partial
    d0 = tgt_g - stance
    az, el = geo.direction_fick_angles(d0)
    hd = p["head"]
    fac = 1.0 if vision else hd["no_vision_gain_factor"]
    ang = np.column_stack([np.rad2deg(az), np.rad2deg(el)])
    lp = _lowpass2(ang, dt, hd["tau_s"])
    th = fac * hd["yaw_gain"] * lp[:, 0]
    ph = fac * hd["pitch_gain"] * lp[:, 1] + (1 - fac) * hd["pitch_gain"] * np.mean(lp[:, 1])
    if noise:
        wan = _ou(rng, n, dt, hd["wander_sd_deg"], hd["wander_tau_s"], 2)
        th, ph = th + wan[:, 0], ph + wan[:, 1]
    psi = _head_torsion_deg(p, th, ph, rng, dt, noise)
    R = _rot_from_fick_deg(th, ph, psi)
    pivot = _pivot_for_eye(p, stance) + _sway(p, rng, n, dt, noise)

    def los_fn(el_g, er_g):
        ec = 0.5 * (el_g + er_g)
        a, b = geo.direction_fick_angles(tgt_g - ec)
        tang = np.unwrap(np.column_stack([a, b]), axis=0)
        g, sacc_mask = _pursuit(tang, dt, p["pursuit"], rng, noise)
        los_fn.saccade = sacc_mask
        cyc = np.column_stack([np.cos(g[:, 0]) * np.cos(g[:, 1]), np.sin(g[:, 0]) * np.cos(g[:, 1]), -np.sin(g[:, 1])])
        dist = np.linalg.norm(tgt_g - ec, axis=1)
        fix = ec + cyc * dist[:, None]  # vergence on the target distance
        return geo.unit(fix - el_g), geo.unit(fix - er_g), cyc

    res = _render(
        p,
        t,
        R,
        pivot,
        los_fn,
        open_,
        blink,
        np.zeros(n, bool),
        rng,
        tilt_deg,
        anthropometry,
        noise,
        clock_s,
        np.column_stack([th, ph, psi]),
    )
    res.saccade = los_fn.saccade
    return res


def period_one_puck(tempo_s, duration_s, rate_hz=200.0, r_m=0.58, tilt_deg=12.5, g_m_s2=9.81, height_m=0.01):
    """An ideal period-one puck trajectory (table frame) for tests and demos of the gaze model.

    Impacts alternate between the right (+x) and left (−x) arm at radial distance
    ``r_m`` and angle θ with Δt = 2·sqrt(r sinθ tanθ / g_eff) (SPEC §1); in between,
    parabolic flights under g_eff = g sin τ.  Not the study generator's physics.
    Returns (time_s (N,), puck_xyz_table (N, 3), impact_times_s (K,)).
    """
    from scipy.optimize import brentq

    g = g_m_s2 * np.sin(np.deg2rad(tilt_deg))
    th = brentq(lambda a: 2 * np.sqrt(r_m * np.sin(a) * np.tan(a) / g) - tempo_s, 1e-4, 1.5)
    t = np.arange(int(round(duration_s * rate_hz))) / rate_hz
    imps = np.arange(0.0, duration_s + tempo_s, tempo_s)
    xyz = np.zeros((t.size, 3))
    xyz[:, 2] = height_m
    x0, y0, vy = r_m * np.sin(th), r_m * np.cos(th), g * tempo_s / 2
    for k in range(imps.size - 1):
        m = (t >= imps[k]) & (t < imps[k + 1])
        s = t[m] - imps[k]
        sgn = 1.0 if k % 2 == 0 else -1.0
        xyz[m, 0] = sgn * x0 * (1 - 2 * s / tempo_s)
        xyz[m, 1] = y0 + vy * s - 0.5 * g * s * s
    return t, xyz, imps[imps <= t[-1]]


def calibration_schedule(calibrations_per_session=3, validation_protocol=True, hold_s=3.0, duration_s=20.0):
    """The session's calibration/validation recordings (design.md naming), in recording order.

    Calibrations: pattern 1 at A after a primary hold, ``run`` 1…N at the
    beginning, (middle,) end of the session (``after_block``: 0 = before the first
    block, 3 = between blocks 3 and 4 of 6, 6 = after the last; for N ≠ 3 spread
    evenly).  With ``validation_protocol``, right after the first calibration:
    patterns 1–3 at positions A–D except A/1 (``run`` 1, no hold, purpose
    "validation"); the A/1 cell of Table C.2 is the first calibration itself.
    Each entry: dict(purpose, position, pattern, run, after_block, hold_s, duration_s).
    """
    n = int(calibrations_per_session)
    if n < 1:
        raise ValueError("calibrations_per_session must be at least 1")
    after = [0] if n == 1 else [int(round(6 * i / (n - 1))) for i in range(n)]
    out = []
    for i, b in enumerate(after):
        out.append(
            dict(
                purpose="calibration",
                position="A",
                pattern=1,
                run=i + 1,
                after_block=b,
                hold_s=float(hold_s),
                duration_s=float(duration_s),
            )
        )
        if i == 0 and validation_protocol:
            for pos in "ABCD":
                for pat in (1, 2, 3):
                    if (pos, pat) == ("A", 1):
                        continue
                    out.append(
                        dict(
                            purpose="validation",
                            position=pos,
                            pattern=pat,
                            run=1,
                            after_block=0,
                            hold_s=0.0,
                            duration_s=float(duration_s),
                        )
                    )
    return out
