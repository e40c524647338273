"""Step ``calibration``: one gaze-calibration recording + its session → the gains A and hold matrix M.

``gaze.fit_calibration`` (thesis C.14–C.17, C.B); the calibration.csv rows, the
Fig. C.4 data and, for the session's first calibration, its own Table C.2 row
(the A/P1 cell) and Fig. C.5 head angles.
"""

from __future__ import annotations

import pickle

from ._common import (
    COMMON,
    StudyIndex,
    analysis_config,
    parquet,
    rebuild_recording,
    recording_spec,
    session_context,
)

NAME = "calibration"
CONFIG_KEYS = ("filter.*", "gaze.*")
CODE = ("juggle_analysis", __name__, COMMON)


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
    from juggle_analysis.session import fit_recording_calibration, validate_fit, without_samples

    rec = rebuild_recording(spec["recording"])
    cfg = analysis_config(spec["config"])
    fit = fit_recording_calibration(rec, session_context(upstream, spec["session_task"]), cfg, spec["session_time_s"])
    cal = fit.calibration
    rows = g.calibration_rows(cal, subject=rec.subject, session=rec.session, run=rec.run)
    files = {
        "calibration.pkl": pickle.dumps(without_samples(cal), protocol=5),
        "calibration_rows.parquet": parquet(rows),
        "fig_c_4.parquet": parquet(fit.samples),
    }
    # its own Table C.2 row: the A/P1 cell for the beginning calibration (evaluated with itself)
    if spec.get("check"):
        row, angles = validate_fit(rec, fit, cfg, check=spec["check"])
        files["validation_row.parquet"] = parquet(row)
        files["head_angles.parquet"] = parquet(angles)
    return files, {"n_used": {e: int(c.n_used) for e, c in cal.eyes.items()}}
