"""Step ``validation``: one validation recording + the session's calibrations → its Table C.2 row.

``gaze.validate_gaze`` (thesis C.2.3) with the calibration nearest in time, and
the Fig. C.5 head angles. The session's last calibration recording, evaluated
with the first calibration, gives the ``check = "end"`` row.
"""

from __future__ import annotations

from dataclasses import replace

from . import _gaze as G
from ._common import COMMON, StudyIndex, analysis_config, parquet, rebuild_recording, recording_spec

NAME = "validation"
CONFIG_KEYS = ("filter.*", "gaze.*")
CODE = ("juggle_analysis", __name__, COMMON, G.__name__)


def tasks(index: StudyIndex, earlier: list) -> list:
    out = []
    for s in index.sessions:
        calibs, cal_ids = s.calibrations, s.calibration_ids

        def validation_task(r, unit, cal_tasks, check, required, s=s):
            return index.task(
                __name__,
                unit,
                meta={"subject": r.subject, "session": r.session, "run": r.run, "task": "calib"},
                remote=True,
                spec={
                    "recording": recording_spec(r),
                    "session_task": s.task_id,
                    "config": index.step_config(__name__),
                    "session_time_s": s.time_s(r),
                    "calibration_tasks": cal_tasks,
                    "check": check,
                },
                inputs=[index.meta_path] + index.files_of(r),
                deps=[s.task_id] + cal_tasks,
                required=required,
            )

        for r in s.validations:
            out.append(validation_task(r, r.stem, cal_ids, "validation", [s.task_id]))
        if len(calibs) > 1 and calibs[-1].ok:  # Table C.2 "end" row: the last calibration with the first one
            r = calibs[-1]
            out.append(validation_task(r, f"{r.stem}_end", cal_ids[:1], "end", [s.task_id, cal_ids[0]]))
    return out


def run(spec: dict, upstream: dict):
    """One validation recording (C.2.3) → its Table C.2 row, with the calibration nearest in time among
    ``spec["calibration_tasks"]`` (all the session's; only the first one for the ``check = "end"`` row,
    the end-of-session calibration recording evaluated with the beginning calibration).
    """
    from juggle_analysis import gaze as g
    from juggle_analysis.recording import recording_gaze

    rec = rebuild_recording(spec["recording"])
    ctx = G.context(upstream, spec["session_task"])
    values = spec["config"]
    cals = G.session_calibrations(upstream, spec["calibration_tasks"])
    if not cals:
        raise RuntimeError("no successful calibration in this session: the validation cannot be computed")
    prep, _, target = G.prepare_gaze_recording(rec, ctx, values)
    anth, _ = G.anthropometry(ctx, rec.subject, values)
    t_mid = spec["session_time_s"] + 0.5 * prep.t.size / prep.rate_hz
    cal = g.calibration_for_time(cals, t_mid, method="nearest")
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
    return {"validation_row.parquet": parquet(row), "head_angles.parquet": parquet(G.head_angles(gdf, prep, rec))}
