"""Sensor models: Optotrak markers (noise, drop-outs, lab frame) and the
eye tracker (validity = eye open)."""

from __future__ import annotations

import math

import numpy as np


def lab_transform(cfg_sensors: dict, tilt_deg: float, rng: np.random.Generator):
    """Rotation R and origin o of the table frame in the Optotrak lab frame:
    x_lab = R @ x_table + o (metres). Lab axes: X = -G2, Y = G3 (up),
    Z = -G1 (from the table towards the camera side), rotated by a small
    per-session jitter about the vertical."""
    t = math.radians(tilt_deg)
    R = np.array([[1.0, 0.0, 0.0], [0.0, math.sin(t), math.cos(t)], [0.0, -math.cos(t), math.sin(t)]])
    j = math.radians(rng.normal(0, cfg_sensors["lab_jitter_deg"]))
    Ry = np.array([[math.cos(j), 0, math.sin(j)], [0, 1, 0], [-math.sin(j), 0, math.cos(j)]])
    o = np.asarray(cfg_sensors["lab_origin_m"], float) + rng.normal(0, cfg_sensors["lab_jitter_m"], 3)
    return Ry @ R, o


def to_lab(xyz_table: np.ndarray, R: np.ndarray, o: np.ndarray) -> np.ndarray:
    return xyz_table @ R.T + o


def optotrak(
    xyz_table: np.ndarray, R, o, cfg_sensors: dict, rate_hz: float, rng: np.random.Generator, dropouts: bool = True
) -> np.ndarray:
    """Noisy lab-frame positions (frames x markers x 3, m) with drop-out
    episodes (NaN); NaN inputs (hidden markers) stay NaN."""
    out = to_lab(xyz_table, R, o)
    out += rng.normal(0.0, cfg_sensors["optotrak_noise_mm"] * 1e-3, out.shape)
    if dropouts:
        n, m, _ = out.shape
        dur = n / rate_hz
        lo, hi = cfg_sensors["dropout_duration_s"]
        for j in range(m):
            k = rng.poisson(cfg_sensors["dropout_rate_hz"] * dur)
            starts = rng.uniform(0, dur, k)
            lens = rng.uniform(lo, hi, k)
            for s, L in zip(starts, lens, strict=True):
                out[int(s * rate_hz) : int((s + L) * rate_hz) + 1, j, :] = np.nan
    return out
