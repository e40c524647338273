"""Pupil Labs Core ``pupil_positions.csv`` files with the quirks of a real export, for the tests.

Columns and value formats follow Pupil Player's raw-data exporter
(``Pupil_Positions_Exporter``: ``csv.DictWriter`` over 34 columns,
``str(timestamp)``, ``None`` written as an empty cell): every camera frame
once per detector (``2d c++``, then ``pye3d 0.3.0 real-time`` with the 3-D
columns), the two eyes' cameras free-running at about 120 Hz with jitter and
an occasional dropped frame, rows in time order with the eyes interleaved,
low confidence during blinks, Pupil time negative at the start.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

COLUMNS = (
    "pupil_timestamp world_index eye_id confidence norm_pos_x norm_pos_y diameter method "
    "ellipse_center_x ellipse_center_y ellipse_axis_a ellipse_axis_b ellipse_angle "
    "diameter_3d model_confidence model_id sphere_center_x sphere_center_y sphere_center_z sphere_radius "
    "circle_3d_center_x circle_3d_center_y circle_3d_center_z circle_3d_normal_x circle_3d_normal_y "
    "circle_3d_normal_z circle_3d_radius theta phi projected_sphere_center_x projected_sphere_center_y "
    "projected_sphere_axis_a projected_sphere_axis_b projected_sphere_angle"
).split()
W, H = 192, 192  # eye-camera image (px)


def true_centre(eye_id: int, t):
    """The planted pupil centre (px) of each eye: different so a swapped eye shows."""
    t = np.asarray(t, float)
    if eye_id == 0:
        return 96 + 25 * np.sin(2 * np.pi * 0.7 * t), 90 + 12 * np.cos(2 * np.pi * 0.4 * t)
    return 100 - 18 * np.sin(2 * np.pi * 0.9 * t + 0.3), 85 + 10 * np.sin(2 * np.pi * 0.5 * t)


def camera_times(rng, start: float, duration: float, rate: float = 120.0, jitter_s: float = 0.0006, drop=0.01):
    """Free-running camera frame times: nominal interval, jitter, an occasional dropped frame."""
    n = int(duration * rate * 1.02)
    dt = 1.0 / rate + rng.normal(0.0, jitter_s, n)
    dt = np.where(rng.random(n) < drop, dt + 1.0 / rate, dt)
    t = start + np.cumsum(dt)
    return t[t < start + duration]


def blink_confidence(rng, t, blinks):
    """2-D confidence: high (0.8–1.0) except inside blinks (0.0–0.45)."""
    conf = rng.uniform(0.8, 1.0, t.size)
    for b0, b1 in blinks:
        inside = (t >= b0) & (t <= b1)
        conf[inside] = rng.uniform(0.0, 0.45, inside.sum())
    return conf


def write_export(path: Path, rng, *, start=-2.5, duration=4.0, rate=120.0, blinks=((-1.2, -1.05), (0.4, 0.62))):
    """Write a ``pupil_positions.csv``; returns ``{eye_id: (times, confidence_2d)}``."""
    rows, planted = [], {}
    for eye_id, offset in ((0, 0.0), (1, 0.0031)):
        t = camera_times(rng, start + offset, duration, rate)
        conf = blink_confidence(rng, t, blinks)
        planted[eye_id] = (t, conf)
        x, y = true_centre(eye_id, t)
        for k in range(t.size):
            ts = float(t[k])
            common = {"pupil_timestamp": str(ts), "world_index": int((ts - start) * 30), "eye_id": eye_id}
            a, b = 30.0 + rng.normal(0, 0.5), 27.0 + rng.normal(0, 0.5)
            two_d = {
                **common,
                "confidence": float(conf[k]),
                "norm_pos_x": float(x[k] / W),
                "norm_pos_y": float(1 - y[k] / H),
                "diameter": max(a, b),
                "method": "2d c++",
                "ellipse_center_x": float(x[k]),
                "ellipse_center_y": float(y[k]),
                "ellipse_axis_a": a,
                "ellipse_axis_b": b,
                "ellipse_angle": float(rng.uniform(-90, 90)),
            }
            # pye3d: its own (often higher) confidence and the projected 3-D circle's centre, a few px off
            cx, cy = float(x[k] + 4.0), float(y[k] - 3.0)
            three_d = {
                **common,
                "confidence": float(min(1.0, conf[k] + 0.5)),
                "norm_pos_x": cx / W,
                "norm_pos_y": 1 - cy / H,
                "diameter": max(a, b),
                "method": "pye3d 0.3.0 real-time",
                "ellipse_center_x": cx,
                "ellipse_center_y": cy,
                "ellipse_axis_a": a,
                "ellipse_axis_b": b,
                "ellipse_angle": 10.0,
                "diameter_3d": 3.9,
                "model_confidence": 1.0,
                "sphere_center_x": -1.5,
                "sphere_center_y": 2.0,
                "sphere_center_z": 42.0,
                "sphere_radius": 10.392,
                "circle_3d_center_x": 0.5,
                "circle_3d_center_y": 1.0,
                "circle_3d_center_z": 32.0,
                "circle_3d_normal_x": 0.1,
                "circle_3d_normal_y": -0.2,
                "circle_3d_normal_z": -0.97,
                "circle_3d_radius": 1.95,
                "theta": 1.77,
                "phi": -1.67,
                "projected_sphere_center_x": 90.0,
                "projected_sphere_center_y": 95.0,
                "projected_sphere_axis_a": 120.0,
                "projected_sphere_axis_b": 120.0,
                "projected_sphere_angle": 90.0,
            }
            rows.append((ts, eye_id, 0, two_d))
            rows.append((ts, eye_id, 1, three_d))
    rows.sort(key=lambda r: (r[0], r[1], r[2]))  # the exporter's time order, eyes interleaved
    with open(path, "w", encoding="utf-8", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=COLUMNS)
        w.writeheader()
        for *_, row in rows:
            w.writerow(row)
    return planted
