"""Step ``validation``: one validation recording + the session's calibrations → its Table C.2 row.

``gaze.validate_gaze`` (thesis C.2.3) with the calibration nearest in time, and
the Fig. C.5 head angles. The session's last calibration recording, evaluated
with the first calibration, gives the ``check = "end"`` row.
"""

from __future__ import annotations

from ._common import (
    COMMON,
    StudyIndex,
    analysis_config,
    parquet,
    rebuild_recording,
    recording_spec,
    session_calibrations,
    session_context,
)

NAME = "validation"
CONFIG_KEYS = ("filter.*", "gaze.*")
CODE = ("juggle_analysis", __name__, COMMON)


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
    from juggle_analysis.session import validate_recording

    rec = rebuild_recording(spec["recording"])
    row, angles = validate_recording(
        rec,
        session_context(upstream, spec["session_task"]),
        session_calibrations(upstream, spec["calibration_tasks"]),
        analysis_config(spec["config"]),
        spec["session_time_s"],
        check=spec["check"],
    )
    return {"validation_row.parquet": parquet(row), "head_angles.parquet": parquet(angles)}
