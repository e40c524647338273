"""A fabricated DERIV directory for the report's tests and benchmark.

NOT science: plausible numbers with planted effects (tempo sets flight time and
impact angle; sync index high at fast tempi and bimodal at slow ones; higher
sync, activity, squared velocity and more negative acceleration without
vision; energy-loop gain ≈ −1.05 with vision, ≈ −0.54 without; energy variance
larger without vision), in the SPEC §6 / docs/design.md layout, so that the
report can be built and checked without running the pipeline.

``write_fake_deriv(path, n_subjects=3, cycles_per_recording=40, seed=0)``
writes cycles.parquet, impacts.parquet, recordings.csv (one failed
recording whose error holds HTML-special characters), calibration.csv,
gaze_validation.csv and examples/*.parquet.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

TEMPI_MS = (400, 600, 800, 1000)
BLOCKS_MS = (400, 600, 800, 800, 1000, 1000)
G_EFF = 9.81 * np.sin(np.radians(12.5))
FAILED_ERROR = 'sub-01/ses-1/x_optotrak.n3d: header claims <24000> frames & "1000" bytes'


def _theta_deg(tempo_ms: float, r_m: float = 0.58) -> float:
    """Impact angle of the period-one orbit, Δt = 2·sqrt(r·sinθ·tanθ/g) (SPEC §1)."""
    from scipy.optimize import brentq

    dt = tempo_ms / 1000.0
    f = lambda th: 2.0 * np.sqrt(r_m * np.sin(th) * np.tan(th) / G_EFF) - dt  # noqa: E731
    return float(np.degrees(brentq(f, 1e-3, np.radians(80))))


def fake_cycles(n_subjects=3, sessions=2, cycles_per_recording=40, seed=0, selected_frac=0.8):
    """The cycle table (SPEC §4.7 columns) with planted effects."""
    rng = np.random.default_rng(seed)
    rows = []
    theta_of = {t: _theta_deg(t) for t in TEMPI_MS}
    for s in range(1, n_subjects + 1):
        subject = f"{s:02d}"
        switch = rng.uniform(550, 1100)  # subject's switching tempo (ms), with vision
        for ses in range(1, sessions + 1):
            order = rng.permutation(BLOCKS_MS)
            for b, tempo in enumerate(order, start=1):
                for vision, run in (("with", 2 * b - 1), ("without", 2 * b)):
                    sw = switch + (250 if vision == "without" else 0)
                    sync_mean = 0.92 if tempo < sw - 150 else (0.5 if tempo < sw + 50 else 0.06)
                    n = cycles_per_recording
                    k = np.arange(n)
                    t = np.cumsum(rng.normal(tempo / 1000.0, 0.02, n)) + 2.0
                    sd_e = 0.20 if vision == "with" else 0.28
                    gain = -1.05 if vision == "with" else -0.54
                    noise = 0.239 if vision == "with" else 0.284
                    de = rng.normal(0, sd_e, n)
                    dv = gain * de + rng.normal(0, noise, n)
                    e_mean = 1.93
                    v_mean = 60.0 + 0.02 * tempo
                    sync = np.clip(rng.normal(sync_mean, 0.08, n), -1, 1)
                    act = np.clip(100 - (1 - sync) * 45 + rng.normal(0, 4, n), 0, 100)
                    sqv = (2500 + 4000 * sync + (800 if vision == "without" else 0)) * rng.lognormal(0, 0.1, n)
                    acc = -3000 * sync + rng.normal(0, 600, n) - (500 if vision == "without" else 0)
                    sel = rng.random(n) < selected_frac
                    reason = np.where(sel, "", rng.choice(["run_start", "run_end", "flight_time", "eyes_open"], n))
                    rows.append(
                        pd.DataFrame(
                            {
                                "subject": subject,
                                "session": str(ses),
                                "run": run,
                                "tempo_ms": int(tempo),
                                "vision": vision,
                                "impact_index": k,
                                "impact_time_s": t,
                                "arm": np.where(k % 2 == 0, "left", "right"),
                                "flight_time_s": np.r_[np.nan, np.diff(t)],
                                "theta_impact_deg": theta_of[int(tempo)] + rng.normal(0, 1.5, n),
                                "r_impact_m": rng.normal(0.58, 0.03, n),
                                "arm_velocity_impact_dps": v_mean * (1 + dv),
                                "arm_acceleration_impact_dps2": acc,
                                "energy_midflight_m2s2": e_mean * (1 + de),
                                "sync_index": sync,
                                "activity_period_pct": act,
                                "arm_sq_velocity_dps2": sqv,
                                "gaze_error_lt5_frac": np.clip(rng.normal(0.65, 0.1, n), 0, 1)
                                if vision == "with"
                                else np.nan,
                                "pursuit_gain_mid": rng.normal(0.85, 0.15, n) if vision == "with" else np.nan,
                                "eyes_closed_frac": rng.uniform(0, 0.05, n)
                                if vision == "with"
                                else rng.uniform(0.8, 1.0, n),
                                "selected": sel,
                                "exclusion_reason": reason,
                            }
                        )
                    )
    cyc = pd.concat(rows, ignore_index=True)
    # first flight of each recording has no flight time: never selected
    first = cyc["impact_index"] == 0
    cyc.loc[first, "selected"] = False
    cyc.loc[first, "exclusion_reason"] = "run_start"
    return cyc


def _example_block(tempo_ms: int, sustained: bool, seed: int, duration_s=10.0, rate=200.0):
    """Arm angles/velocities, puck and gaze angles for a Fig. 8.2 excerpt."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, duration_s, 1 / rate) + 20.0
    half = tempo_ms / 1000.0
    th = _theta_deg(tempo_ms)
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


def write_fake_deriv(path, n_subjects=3, sessions=2, cycles_per_recording=40, seed=0, examples=True):  # noqa: C901
    """Write a fabricated DERIV directory; return its Path."""
    d = Path(path)
    d.mkdir(parents=True, exist_ok=True)
    cyc = fake_cycles(n_subjects, sessions, cycles_per_recording, seed)
    cyc.to_parquet(d / "cycles.parquet", index=False)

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
