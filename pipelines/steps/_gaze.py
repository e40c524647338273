"""Gaze helpers shared by the calibration, validation, recording and examples steps."""

from __future__ import annotations

import pickle
from dataclasses import replace

import numpy as np
import pandas as pd

from ._common import analysis_config


def context(upstream: dict, sid: str):
    return pickle.loads(upstream[sid]["result"]["context.pkl"])


def anthropometry(ctx, subject: str, gaze_cfg: dict):
    """Study anthropometry with the per-subject overrides (C.18/C.19 constants or explicit centres)."""
    anth = dict(ctx.anthropometry or {})
    ov = (gaze_cfg.get("gaze.eye_centres") or {}).get(str(subject), {})
    for k in ("eye_back_m", "eye_lateral_m"):
        if k in ov:
            anth[k] = ov[k]
    centres = {"left": tuple(ov["left"]), "right": tuple(ov["right"])} if "left" in ov else None
    return anth, centres


def gaze_kwargs(values: dict) -> dict:
    keys = (
        "blink_margin_s",
        "saccade_velocity_dps",
        "saccade_margin_s",
        "saccade_pair_s",
        "max_eccentricity_deg",
        "derivative_window_s",
    )
    return {k: values[f"gaze.{k}"] for k in keys if f"gaze.{k}" in values}


def pupils_on_markers(prep, acfg):
    """Filtered pupil pixels and validity on the Optotrak samples — exactly as
    ``juggle_analysis.recording.recording_gaze`` feeds ``compute_gaze``."""
    from juggle_analysis import recording as ra

    e = prep.eye
    left_xy, right_xy = ra.filtered_pupils(prep, acfg)

    def on_t(x):
        return np.interp(prep.t, e["t"], x, left=np.nan, right=np.nan)

    pl = np.stack([on_t(left_xy[:, 0]), on_t(left_xy[:, 1])], -1)
    pr = np.stack([on_t(right_xy[:, 0]), on_t(right_xy[:, 1])], -1)
    vl = (np.interp(prep.t, e["t"], e["valid_left"].astype(float), left=0, right=0) > 0.5) & np.isfinite(pl).all(1)
    vr = (np.interp(prep.t, e["t"], e["valid_right"].astype(float), left=0, right=0) > 0.5) & np.isfinite(pr).all(1)
    return pl, pr, vl, vr


def prepare_gaze_recording(rec, ctx, values):
    """Load a calib recording → table frame, filtered (prepare_recording); head markers, target, pupils."""
    from juggle_analysis import recording as ra
    from juggle_analysis.io import RecordingFormatError

    markers, eye, _ = rec.load_all()
    if eye is None:
        raise RecordingFormatError(rec.paths.get("optotrak"), "calibration recording without eye data")
    prep = ra.prepare_recording(markers, eye, rec.sidecar, ctx, analysis_config(values))
    hm = ctx.markers["head"]
    tgt_label = rec.sidecar.get("target_marker", "target")
    if tgt_label not in prep.markers:
        raise RecordingFormatError(rec.paths.get("optotrak"), f"no target marker {tgt_label!r}")
    return prep, [prep.markers[h] for h in hm], prep.markers[tgt_label]


def strip_samples(cal):
    """The calibration without its per-sample arrays (kept in fig_c_4 data): what the recordings need is
    A, the hold matrix M and the eye-centre settings; this keeps the payload sent with every block small."""
    eyes = {
        e: replace(c, used=np.zeros(0, bool), target_h=None, target_v=None, fitted_h=None, fitted_v=None)
        for e, c in cal.eyes.items()
    }
    return replace(cal, eyes=eyes)


def head_angles(gdf, prep, rec) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "pattern": int(rec.sidecar["pattern"]),
            "time_s": prep.t,
            "theta_h_deg": gdf["head_theta_deg"].to_numpy(),
            "phi_h_deg": gdf["head_phi_deg"].to_numpy(),
            "psi_h_deg": gdf["head_psi_deg"].to_numpy(),
        }
    )


def session_calibrations(upstream: dict, ids: list[str]) -> list:
    return [
        pickle.loads(upstream[c]["result"]["calibration.pkl"])
        for c in ids
        if c in upstream and upstream[c]["status"] == "ok"
    ]


def recording_context(spec, upstream):
    """The session context of a juggling block with its calibration (``gaze.calibration_assignment``)."""
    from juggle_analysis import gaze as g

    ctx = context(upstream, spec["session_task"])
    values = spec["config"]
    cals = session_calibrations(upstream, spec["calibration_tasks"])
    anth, _ = anthropometry(ctx, spec["recording"]["subject"], values)
    cal = None
    if cals:
        cal = g.calibration_for_time(cals, spec["session_time_s"], method=values["gaze.calibration_assignment"])
    return replace(ctx, calibration=cal, anthropometry=anth), len(cals)
