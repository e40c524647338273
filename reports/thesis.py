"""The thesis's published numbers (Ronsse, Chapter 8 and Appendix C), for the comparison.

Every entry names where it was printed. Units as in docs/outputs.md (energies in
m²/s², the thesis's "10⁶ mm²/s²"; times in ms; angles in degrees).
``published()`` returns them as one tidy table with columns
``quantity, tempo_ms, vision, value, low, high, source`` (``low``/``high``
for values the thesis gives only as a range).
"""

from __future__ import annotations

import pandas as pd

TEMPI_MS = (400, 600, 800, 1000)

# Table 8.1: mean flight time Δt [ms] and |θ| at impact [deg] per tempo × vision.
TABLE_8_1 = {
    (400, "with"): (412, 21.6),
    (400, "without"): (406, 22.1),
    (600, "with"): (600, 31.9),
    (600, "without"): (599, 32.2),
    (800, "with"): (806, 42.5),
    (800, "without"): (805, 42.3),
    (1000, "with"): (997, 51.5),
    (1000, "without"): (977, 49.9),
}

# Table 8.2: number of subjects per behaviour mode × tempo (with vision).
TABLE_8_2 = {
    "synchronised": {400: 9, 600: 6, 800: 2, 1000: 2},
    "intermediate": {400: 0, 600: 2, 800: 2, 1000: 1},
    "decoupled": {400: 0, 600: 1, 800: 5, 1000: 6},
}

# Table 8.3: puck energy at mid-flight, mean and SD [m²/s²] per tempo × vision; F-ratio per tempo.
TABLE_8_3 = {
    (400, "with"): (2.01, 0.40),
    (400, "without"): (1.97, 0.56),
    (600, "with"): (1.90, 0.37),
    (600, "without"): (1.85, 0.50),
    (800, "with"): (1.92, 0.38),
    (800, "without"): (1.89, 0.49),
    (1000, "with"): (1.93, 0.38),
    (1000, "without"): (1.94, 0.47),
}
TABLE_8_3_F_RATIO = {400: 1.67, 600: 1.86, 800: 1.66, 1000: 1.56}  # var(without)/var(with), all p < 0.01

# §8.3.3 / Fig. 8.5: energy-loop slopes (Δ arm velocity on Δ energy) and r, given as ranges in the text.
FIG_8_5_SLOPE_RANGE = {"with": (-1.15, -1.00), "without": (-0.59, -0.49)}
FIG_8_5_R = {"with": -0.66, "without": -0.47}

# §8.3.3 gaze tracking (with vision, regardless of tempo).
GAZE_LT5_FRAC_MIN = 0.63  # gaze within 5° of the puck during "more than 63 %" of the flight, on average
PURSUIT_GAIN_MID_MIN = 0.8  # pursuit gain at mid-flight "on average larger than 0.8"

# §8.2.2: size of the selected database.
N_SELECTED_CYCLES = 31997

# Appendix C.3.1, eq. C.20 and Fig. C.4 (left eye, S2): calibration residuals [deg].
FIG_C_4_RESIDUALS = {"theta_mean": 0.01, "theta_sd": 0.35, "phi_mean": 0.0, "phi_sd": 0.43}
# Table C.2: "the average absolute error is always less than 3.5 deg".
TABLE_C_2_MAX_ABS_ERROR_DEG = 3.5


def published() -> pd.DataFrame:
    """Every published number above as one tidy table."""
    rows = []

    def add(quantity, value, source, tempo=None, vision=None, low=None, high=None):
        rows.append(
            {
                "quantity": quantity,
                "tempo_ms": tempo,
                "vision": vision,
                "value": value,
                "low": low,
                "high": high,
                "source": source,
            }
        )

    for (t, v), (dt, th) in TABLE_8_1.items():
        add("flight_time_ms", dt, "Table 8.1", t, v)
        add("theta_impact_deg", th, "Table 8.1", t, v)
    for mode, d in TABLE_8_2.items():
        for t, n in d.items():
            add(f"n_subjects_{mode}", n, "Table 8.2", t, "with")
    for (t, v), (m, sd) in TABLE_8_3.items():
        add("energy_mean_m2s2", m, "Table 8.3", t, v)
        add("energy_sd_m2s2", sd, "Table 8.3", t, v)
    for t, f in TABLE_8_3_F_RATIO.items():
        add("energy_f_ratio", f, "Table 8.3 (p < 0.01)", t, None)
    for v, (lo, hi) in FIG_8_5_SLOPE_RANGE.items():
        for t in TEMPI_MS:
            add("energy_loop_slope", None, "Fig. 8.5 / §8.3.3 (range over tempi)", t, v, lo, hi)
    for v, r in FIG_8_5_R.items():
        for t in TEMPI_MS:
            add("energy_loop_r", r, "Fig. 8.5 / §8.3.3 (≈, all tempi)", t, v)
    add("gaze_error_lt5_frac", None, "§8.3.3 (> 63 % of the flight, on average)", None, "with", GAZE_LT5_FRAC_MIN, None)
    add("pursuit_gain_mid", None, "§8.3.3 (> 0.8 at mid-flight, on average)", None, "with", PURSUIT_GAIN_MID_MIN, None)
    add("n_selected_cycles", N_SELECTED_CYCLES, "§8.2.2", None, None)
    return pd.DataFrame(rows, columns=["quantity", "tempo_ms", "vision", "value", "low", "high", "source"])
