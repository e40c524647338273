"""Step ``calibration``: one gaze-calibration recording + its session → the gains A and hold matrix M.

``gaze.fit_calibration`` (thesis C.14–C.17, C.B); the calibration.csv rows, the
Fig. C.4 data and, for the session's first calibration, its own Table C.2 row
(the A/P1 cell) and Fig. C.5 head angles.
"""

from __future__ import annotations

import pickle
from dataclasses import replace

import numpy as np
import pandas as pd

from . import _gaze as G
from ._common import COMMON, StudyIndex, analysis_config, parquet, rebuild_recording, recording_spec

NAME = "calibration"
CONFIG_KEYS = ("filter.*", "gaze.*")
CODE = ("juggle_analysis", __name__, COMMON, G.__name__)


def tasks(index: StudyIndex, earlier: list) -> list:
    out = []
    for s in index.sessions:
        for i, r in enumerate(s.calibrations):
            out.append(
                index.task(
                    __name__,
                    r.stem,
                    meta={"subject": r.subject, "session": r.session, "run": r.run, "task": "calib"},
                    remote=True,
                    spec={
                        "recording": recording_spec(r),
                        "session_task": s.task_id,
                        "config": index.step_config(__name__),
                        "session_time_s": s.time_s(r),
                        "check": "validation" if i == 0 else None,
                    },
                    inputs=[index.meta_path] + index.files_of(r),
                    deps=[s.task_id] if r.ok else [],
                )
            )
    return out


def run(spec: dict, upstream: dict):
    """One calibration recording → CalibrationResult (C.14–C.17, C.B), calibration.csv rows, Fig. C.4 data."""
    from juggle_analysis import gaze as g
    from juggle_analysis.recording import recording_gaze

    rec = rebuild_recording(spec["recording"])
    ctx = G.context(upstream, spec["session_task"])
    values = spec["config"]
    prep, (ta, tb, tc), target = G.prepare_gaze_recording(rec, ctx, values)
    anth, centres = G.anthropometry(ctx, rec.subject, values)
    pl, pr, vl, vr = G.pupils_on_markers(prep, analysis_config(values))
    t_mid = spec["session_time_s"] + 0.5 * prep.t.size / prep.rate_hz
    cal = g.fit_calibration(
        ta,
        tb,
        tc,
        target,
        pl,
        pr,
        vl,
        vr,
        prep.rate_hz,
        ctx.apparatus.tilt_deg,
        float(rec.sidecar.get("primary_hold_s", 0.0)),
        anth,
        centres,
        time_s=t_mid,
        **G.gaze_kwargs(values),
    )
    rows = g.calibration_rows(cal, subject=rec.subject, session=rec.session, run=rec.run)
    c4 = []
    for eye, ec in cal.eyes.items():
        c4.append(
            pd.DataFrame(
                {
                    "eye": eye,
                    "x_px": (pl if eye == "left" else pr)[:, 0],
                    "y_px": (pl if eye == "left" else pr)[:, 1],
                    "target_h": ec.target_h,
                    "target_v": ec.target_v,
                    "fitted_h": ec.fitted_h,
                    "fitted_v": ec.fitted_v,
                    "used": np.asarray(ec.used, bool),
                }
            )
        )
    files = {
        "calibration.pkl": pickle.dumps(G.strip_samples(cal), protocol=5),
        "calibration_rows.parquet": parquet(rows),
        "fig_c_4.parquet": parquet(pd.concat(c4, ignore_index=True)),
    }
    # its own Table C.2 row: the A/P1 cell for the beginning calibration (evaluated with itself)
    if spec.get("check"):
        gdf = recording_gaze(prep, replace(ctx, calibration=cal, anthropometry=anth), analysis_config(values))
        row = g.validate_gaze(
            gdf,
            target,
            ctx.apparatus.tilt_deg,
            prep.rate_hz,
            subject=rec.subject,
            session=rec.session,
            run=rec.run,
            position=rec.sidecar["position"],
            pattern=rec.sidecar["pattern"],
            check=spec["check"],
        )
        files["validation_row.parquet"] = parquet(row)
        files["head_angles.parquet"] = parquet(G.head_angles(gdf, prep, rec))
    return files, {"n_used": {e: int(c.n_used) for e, c in cal.eyes.items()}}
