"""A fabricated cycle table (SPEC §4.7 columns) with planted effects, for tests and benchmarks.

This is *not* the synthetic human model (package ``synthetic``): it draws the
cycle-level variables directly from distributions whose parameters are the
planted truth, so that the statistics can be checked against known effects.
Planted (defaults follow the thesis's Chapter 8 results):

* modes with vision per subject x tempo (Table 8.2 of the thesis for 9
  subjects); without vision each subject is one step more synchronised;
  sync index ~ 0.9 / 0.5 / 0.1 (+0.04 without vision);
* activity period 97 / 85 / 65 % (+2 without vision);
* energy-loop slope (ΔV% on ΔE%) -1.07 with vision, -0.54 without, r -0.66 / -0.47;
  energy SD 19.5 % / 26 % of the mean (F-ratio ~ 1.8);
* squared arm velocity higher in sustained modes, +600 (°/s)² without vision;
  impact acceleration -600 / -300 / -20 °/s² by mode, -150 more without vision;
* flight time = tempo + noise; θ from the period-one orbit at r ≈ 0.58 m.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

THESIS_MODES_9 = [  # with vision, tempi 400, 600, 800, 1000 ms (S = synchronised, I, D)
    "SSSS",
    "SSSS",
    "SSII",
    "SSID",
    "SSDD",
    "SSDD",
    "SIDD",
    "SIDD",
    "SDDD",
]
_NAME = {"S": "synchronised", "I": "intermediate", "D": "decoupled"}
_SHIFT = {"S": "S", "I": "S", "D": "I"}


def _theta_deg(dt_s: np.ndarray, r_m: np.ndarray, g_eff: float) -> np.ndarray:
    """|θ| of the period-one orbit with flight time dt and radius r: Δt = 2·sqrt(r·sinθ·tanθ/g)."""
    k = g_eff * dt_s**2 / (4 * r_m)  # sinθ·tanθ = (1 - c²)/c
    c = (-k + np.sqrt(k**2 + 4)) / 2
    return np.degrees(np.arccos(c))


def fabricate_cycles(
    n_subjects: int = 9,
    n_sessions: int = 4,
    cycles_per_run: int = 80,
    tempi: tuple = (400, 600, 800, 800, 1000, 1000),
    excluded_frac: float = 0.08,
    seed: int = 0,
    params: dict[str, Any] | None = None,
) -> tuple[pd.DataFrame, dict]:
    """Fabricated cycle table and its planted truth.

    Returns ``(cycles, truth)``; truth holds ``modes`` ({subject: {tempo: mode}}
    with vision), ``slope`` ({vision: slope}), ``r``, ``energy_cv`` and the other
    parameters.  Each session holds one block per entry of ``tempi`` (runs 2b-1
    with vision, 2b without); ``cycles_per_run`` rows per run, a fraction
    ``excluded_frac`` of them not selected (with a reason).
    """
    p = {
        "sync": {"S": 0.9, "I": 0.5, "D": 0.1},
        "sync_without": 0.04,
        "sync_sd": 0.08,
        "activity": {"S": 97.0, "I": 85.0, "D": 65.0},
        "activity_without": 2.0,
        "activity_sd": 4.0,
        "sqvel": {"S": 4000.0, "I": 3000.0, "D": 2000.0},
        "sqvel_without": 600.0,
        "acc": {"S": -600.0, "I": -300.0, "D": -20.0},
        "acc_without": -150.0,
        "acc_sd": 120.0,
        "slope": {"with": -1.07, "without": -0.54},
        "r": {"with": -0.66, "without": -0.47},
        "energy_mean": 1.95,
        "energy_cv": {"with": 0.195, "without": 0.26},
        "velocity_mean": 120.0,
        "r_mean": 0.58,
        "g_eff": 9.81 * np.sin(np.radians(12.5)),
        "flight_sd_s": 0.025,
    }
    if params:
        p.update(params)
    rng = np.random.default_rng(seed)
    utempi = sorted(set(tempi))
    subjects = [f"{i + 1:02d}" for i in range(n_subjects)]
    modes = {s: THESIS_MODES_9[i % len(THESIS_MODES_9)] for i, s in enumerate(subjects)}
    if len(utempi) != 4:  # spread the pattern over other designs: nearest of the four columns
        modes = {
            s: "".join(m[min(3, int(round(j * 3 / max(1, len(utempi) - 1))))] for j in range(len(utempi)))
            for s, m in modes.items()
        }
    parts = []
    for s in subjects:
        e_mean = p["energy_mean"] * (1 + 0.03 * rng.standard_normal())
        v_mean = p["velocity_mean"] * (1 + 0.05 * rng.standard_normal())
        for ses in range(1, n_sessions + 1):
            order = rng.permutation(len(tempi))
            for b, bi in enumerate(order, start=1):
                tempo = tempi[bi]
                mc = modes[s][utempi.index(tempo)]
                for vis in ("with", "without"):
                    run = 2 * b - 1 if vis == "with" else 2 * b
                    n = cycles_per_run
                    m = mc if vis == "with" else _SHIFT[mc]
                    wo = vis == "without"
                    dt = tempo / 1000.0 + 0.004 + p["flight_sd_s"] * rng.standard_normal(n)
                    dt = np.clip(dt, 0.1, None)
                    r = p["r_mean"] + 0.02 * rng.standard_normal(n)
                    theta = _theta_deg(dt, r, p["g_eff"])
                    sync = np.clip(p["sync"][m] + wo * p["sync_without"] + p["sync_sd"] * rng.standard_normal(n), -1, 1)
                    act = np.clip(
                        p["activity"][m] + wo * p["activity_without"] + p["activity_sd"] * rng.standard_normal(n),
                        0,
                        100,
                    )
                    sq = (
                        (p["sqvel"][m] + wo * p["sqvel_without"])
                        * (1 + (1000 - tempo) / 2000)
                        * np.exp(0.15 * rng.standard_normal(n))
                    )
                    acc = p["acc"][m] + wo * p["acc_without"] + p["acc_sd"] * rng.standard_normal(n)
                    se = 100 * p["energy_cv"][vis]
                    b_, r_ = p["slope"][vis], p["r"][vis]
                    dE = se * rng.standard_normal(n)
                    sig = abs(b_) * se * np.sqrt(1 / r_**2 - 1)
                    dV = b_ * dE + sig * rng.standard_normal(n)
                    energy = e_mean * (1 + dE / 100)
                    vel = v_mean * (1 + dV / 100)
                    sel = rng.random(n) >= excluded_frac
                    reason = np.where(
                        sel,
                        "",
                        rng.choice(
                            [
                                "flight time far from tempo",
                                "run shorter than 4 impacts",
                                "run start/end",
                                "eyes open; flight time far from tempo",
                            ],
                            size=n,
                        ),
                    )
                    parts.append(
                        pd.DataFrame(
                            {
                                "subject": s,
                                "session": str(ses),
                                "run": run,
                                "tempo_ms": tempo,
                                "vision": vis,
                                "impact_index": np.arange(n),
                                "impact_time_s": np.cumsum(dt),
                                "arm": np.where(np.arange(n) % 2 == 0, "left", "right"),
                                "flight_time_s": dt,
                                "theta_impact_deg": theta,
                                "r_impact_m": r,
                                "arm_velocity_impact_dps": vel,
                                "arm_acceleration_impact_dps2": acc,
                                "energy_midflight_m2s2": energy,
                                "sync_index": sync,
                                "activity_period_pct": act,
                                "arm_sq_velocity_dps2": sq,
                                "gaze_error_lt5_frac": np.nan
                                if wo
                                else np.clip(0.65 + 0.1 * rng.standard_normal(n), 0, 1),
                                "pursuit_gain_mid": np.nan if wo else 0.85 + 0.1 * rng.standard_normal(n),
                                "eyes_closed_frac": np.clip(
                                    (0.95 if wo else 0.02) + 0.02 * rng.standard_normal(n), 0, 1
                                ),
                                "selected": sel,
                                "exclusion_reason": reason,
                            }
                        )
                    )
    cycles = pd.concat(parts, ignore_index=True)
    truth = dict(p)
    truth["modes"] = {s: {t: _NAME[modes[s][j]] for j, t in enumerate(utempi)} for s in subjects}
    return cycles, truth
