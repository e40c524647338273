"""The one fabricated database of the test suite and the benchmarks (not shipped).

NOT science and not the human model of ``juggle.synthetic``: the cycle-level
variables are drawn directly from distributions whose parameters are the
planted truth, so that the statistics and the report can be checked against
known effects without running the pipeline.

* :func:`fabricate_cycles` — a cycle table (the columns of docs/outputs.md)
  and its planted truth. Planted (defaults follow the thesis's Chapter 8
  results):

  - modes with vision per subject x tempo (Table 8.2 of the thesis for 9
    subjects); without vision each subject is one step more synchronised;
    sync index ~ 0.9 / 0.5 / 0.1 (+0.04 without vision);
  - activity period 97 / 85 / 65 % (+2 without vision);
  - energy-loop slope (ΔV% on ΔE%) -1.07 with vision, -0.54 without, r -0.66 / -0.47;
    energy SD 19.5 % / 26 % of the mean (F-ratio ~ 1.8);
  - squared arm velocity higher in sustained modes, +600 (°/s)² without vision;
    impact acceleration -600 / -300 / -20 °/s² by mode, -150 more without vision;
  - flight time = tempo + noise; θ from the period-one orbit at r ≈ 0.58 m.

* :func:`write_fake_deriv` — a whole DERIV directory around that cycle table,
  as ``juggle run`` lays it out: cycles.parquet, impacts.parquet,
  recordings.csv (one failed recording whose error holds HTML-special
  characters), calibration.csv, gaze_validation.csv, examples/*.parquet, the
  statistics (stats/*.csv, from ``juggle_analysis.stats.run_all_stats`` with
  the configuration), config.toml and provenance.json.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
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


G_EFF = 9.81 * np.sin(np.radians(12.5))
FAILED_ERROR = 'sub-01/ses-1/x_optotrak.n3d: header claims <24000> frames & "1000" bytes'


def _orbit_theta_deg(tempo_ms: float, r_m: float = 0.58) -> float:
    """Impact angle of the period-one orbit, Δt = 2·sqrt(r·sinθ·tanθ/g) (thesis §5.2)."""
    return float(_theta_deg(np.array([tempo_ms / 1000.0]), np.array([r_m]), G_EFF)[0])


def _example_block(tempo_ms: int, sustained: bool, seed: int, duration_s=10.0, rate=200.0):
    """Arm angles/velocities, puck and gaze angles for a Fig. 8.2 excerpt."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, duration_s, 1 / rate) + 20.0
    half = tempo_ms / 1000.0
    th = _orbit_theta_deg(tempo_ms)
    phase = (t - t[0]) / half  # impacts at integer phases; even = left, odd = right
    puck = th * np.cos(np.pi * phase)  # left impacts at +θ
    if sustained:
        left = th + 8 * np.cos(np.pi * phase)
        right = -th + 8 * np.cos(np.pi * phase)
    else:
        frac = phase % 2.0
        bump = lambda c: np.where(np.abs(frac - c) < 0.35, np.cos(np.pi * (frac - c) / 0.7) ** 2, 0.0)  # noqa: E731
        left = th + 10 * bump(0.0) + 10 * np.where(frac > 1.65, np.cos(np.pi * (frac - 2.0) / 0.7) ** 2, 0)
        right = -th - 10 * bump(1.0)
    left = left + rng.normal(0, 0.002, t.size)
    right = right + rng.normal(0, 0.002, t.size)
    dl = np.gradient(left, t)
    dr = np.gradient(right, t)
    gaze = puck * 0.9 + rng.normal(0, 0.5, t.size)
    imp_t = t[0] + np.arange(0, duration_s / half) * half
    imp_arm = np.where(np.arange(imp_t.size) % 2 == 0, "left", "right")
    ex = pd.DataFrame(
        {
            "time_s": t,
            "arm_left_deg": left,
            "arm_right_deg": right,
            "puck_theta_deg": puck,
            "gaze_table_theta_deg": gaze,
            "arm_left_dps": dl,
            "arm_right_dps": dr,
            "rest_left": (np.abs(dl) < 5),
            "rest_right": (np.abs(dr) < 5),
        }
    )
    return ex, imp_t, imp_arm


def write_run_record(d: Path, cycles: pd.DataFrame, overrides: dict | None = None, study_name: str = "fabricated"):
    """stats/*.csv, config.toml and provenance.json of DERIV ``d`` as ``juggle run`` writes them.

    ``overrides`` are dotted configuration keys (``{"stats.ci_level": 0.8}``).
    Returns the statistics tables.
    """
    from juggle.pipelines.config import load_config, to_toml
    from juggle.pipelines.steps._common import stats_config
    from juggle.reports.inputs import provenance_text

    import juggle_analysis
    from juggle_analysis.stats import run_all_stats

    cfg = load_config(overrides=overrides)
    tables = run_all_stats(cycles, stats_config(cfg.values))
    (d / "stats").mkdir(parents=True, exist_ok=True)
    for name, df in sorted(tables.items()):
        (d / "stats" / f"{name}.csv").write_text(df.to_csv(index=False, lineterminator="\n"))
    text = to_toml(cfg)
    (d / "config.toml").write_text(text)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    (d / "provenance.json").write_text(
        provenance_text(juggle_analysis.__version__, study_name, f"/studies/{study_name}", digest)
    )
    return tables


def write_fake_deriv(  # noqa: C901
    path, n_subjects=3, sessions=2, cycles_per_recording=40, seed=0, examples=True, overrides=None, stats=True
):
    """Write a fabricated DERIV directory; return its Path.

    ``overrides``: configuration keys of the fabricated run (config.toml and the statistics);
    ``stats=False`` leaves stats/, config.toml and provenance.json out.
    """
    d = Path(path)
    d.mkdir(parents=True, exist_ok=True)
    cyc, _ = fabricate_cycles(n_subjects, sessions, cycles_per_recording, seed=seed)
    cyc.to_parquet(d / "cycles.parquet", index=False)
    if stats:
        write_run_record(d, cyc, overrides)

    rec = (
        cyc.groupby(["subject", "session", "run"], sort=True)
        .agg(n_impacts=("impact_index", "size"), n_selected=("selected", "sum"))
        .reset_index()
    )
    rec["task"] = "juggle"
    rec["stem"] = [
        f"sub-{a}_ses-{b}_task-juggle_run-{c:02d}" for a, b, c in zip(rec.subject, rec.session, rec.run, strict=True)
    ]
    rec["status"] = "ok"
    rec["error"] = ""
    rec["n_cycles"] = rec["n_impacts"]
    bad = pd.DataFrame(
        [
            {
                "subject": "01",
                "session": "1",
                "run": 13,
                "task": "juggle",
                "stem": "sub-01_ses-1_task-juggle_run-13",
                "status": "failed",
                "error": FAILED_ERROR,
                "n_impacts": 0,
                "n_cycles": 0,
                "n_selected": 0,
            }
        ]
    )
    rec = pd.concat([rec, bad], ignore_index=True)[
        ["subject", "session", "run", "task", "stem", "status", "error", "n_impacts", "n_cycles", "n_selected"]
    ]
    rec.to_csv(d / "recordings.csv", index=False)

    rng = np.random.default_rng(seed + 1)
    imp_rows = []
    for (s, ses, run), g in cyc.groupby(["subject", "session", "run"], sort=True):
        imp_rows.append(
            pd.DataFrame(
                {
                    "subject": s,
                    "session": ses,
                    "run": run,
                    "impact_index": g["impact_index"].to_numpy(),
                    "time_s": g["impact_time_s"].to_numpy(),
                    "arm": g["arm"].to_numpy(),
                    "theta_deg": g["theta_impact_deg"].to_numpy(),
                }
            )
        )

    if examples:
        ex_dir = d / "examples"
        ex_dir.mkdir(exist_ok=True)
        for name, tempo, sustained, run in (("slow", 1000, False, 91), ("fast", 400, True, 92)):
            ex, it, ia = _example_block(tempo, sustained, seed + run)
            ex.insert(0, "run", run)
            ex.insert(0, "session", "1")
            ex.insert(0, "subject", "02")
            ex.to_parquet(ex_dir / f"fig_8_2_{name}.parquet", index=False)
            imp_rows.append(
                pd.DataFrame(
                    {
                        "subject": "02",
                        "session": "1",
                        "run": run,
                        "impact_index": np.arange(it.size),
                        "time_s": it,
                        "arm": ia,
                        "theta_deg": np.nan,
                    }
                )
            )
        n = 4000
        tt = np.arange(n) / 200.0
        h_ang = np.radians(np.where((tt % 10) < 5, 20 * np.sin(2 * np.pi * tt / 5), 0))
        v_ang = np.radians(np.where((tt % 10) >= 5, 15 * np.sin(2 * np.pi * tt / 5), 0))
        parts = []
        for eye in ("left", "right"):
            th_h = np.sin(h_ang) * np.cos(v_ang)
            th_v = -np.sin(v_ang)
            parts.append(
                pd.DataFrame(
                    {
                        "eye": eye,
                        "x_px": th_h / 0.0076,
                        "y_px": th_v / 0.0089,
                        "target_h": th_h,
                        "target_v": th_v,
                        "fitted_h": th_h + rng.normal(0, 0.006, n),
                        "fitted_v": th_v + rng.normal(0, 0.007, n),
                        "used": rng.random(n) > 0.05,
                    }
                )
            )
        pd.concat(parts, ignore_index=True).to_parquet(ex_dir / "fig_c_4.parquet", index=False)
        parts = []
        for p in (1, 2, 3):
            tt = np.arange(0, 20, 1 / 200)
            if p == 1:
                th = np.where((tt % 10) < 5, 35 * np.sin(2 * np.pi * tt / 5), 0)
                ph = np.where((tt % 10) >= 5, 24 * np.sin(2 * np.pi * tt / 5), 0)
                ps = rng.normal(0, 1, tt.size)
            elif p == 2:
                th, ph, ps = (
                    28 * np.sin(2 * np.pi * tt / 4),
                    24 * np.cos(2 * np.pi * tt / 4),
                    5 * np.sin(2 * np.pi * tt / 8),
                )
            else:
                th, ph, ps = (
                    36 * np.sin(2 * np.pi * tt / 6),
                    23 * np.sin(4 * np.pi * tt / 6),
                    30 * np.sin(2 * np.pi * tt / 6),
                )
            th = th + 10.0
            th[(tt > 9) & (tt < 9.3)] = np.nan
            parts.append(
                pd.DataFrame({"pattern": p, "time_s": tt, "theta_h_deg": th, "phi_h_deg": ph, "psi_h_deg": ps})
            )
        pd.concat(parts, ignore_index=True).to_parquet(ex_dir / "fig_c_5.parquet", index=False)
    pd.concat(imp_rows, ignore_index=True).to_parquet(d / "impacts.parquet", index=False)

    cal = []
    for s in range(1, n_subjects + 1):
        for ses in range(1, sessions + 1):
            for run in (1, 2, 3):
                for eye in ("left", "right"):
                    cal.append(
                        {
                            "subject": f"{s:02d}",
                            "session": str(ses),
                            "run": run,
                            "eye": eye,
                            "a11": 0.0076 + rng.normal(0, 3e-4),
                            "a12": 0.0006,
                            "a13": -0.0005,
                            "a21": -0.0002,
                            "a22": 0.0089 + rng.normal(0, 3e-4),
                            "a23": -0.0013,
                            "theta_res_mean_deg": rng.normal(0, 0.03),
                            "theta_res_sd_deg": abs(rng.normal(0.6, 0.2)),
                            "phi_res_mean_deg": rng.normal(0, 0.01),
                            "phi_res_sd_deg": abs(rng.normal(0.6, 0.2)),
                        }
                    )
    pd.DataFrame(cal).to_csv(d / "calibration.csv", index=False)

    val = []
    for s in range(1, n_subjects + 1):
        for ses in range(1, sessions + 1):
            for pos in "ABCD":
                for pat in (1, 2, 3):
                    for eye in ("left", "right"):
                        val.append(
                            {
                                "subject": f"{s:02d}",
                                "session": str(ses),
                                "position": pos,
                                "pattern": pat,
                                "eye": eye,
                                "theta_h_min_deg": -35.0,
                                "theta_h_max_deg": 35.0,
                                "phi_h_min_deg": -24.0,
                                "phi_h_max_deg": 24.0,
                                "psi_h_min_deg": -4.0 * pat,
                                "psi_h_max_deg": 4.0 * pat,
                                "dtheta_mean_deg": rng.normal(0, 0.5),
                                "dtheta_sd_deg": abs(rng.normal(1, 0.3)),
                                "dphi_mean_deg": rng.normal(0, 0.5),
                                "dphi_sd_deg": abs(rng.normal(1, 0.3)),
                                "dalpha_mean_deg": abs(rng.normal(1.5, 0.5)),
                                "dalpha_sd_deg": abs(rng.normal(1, 0.3)),
                                "n": 2000,
                            }
                        )
    pd.DataFrame(val).to_csv(d / "gaze_validation.csv", index=False)
    return d
