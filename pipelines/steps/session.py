"""Step ``session``: per session, the table recording + study.json → the session context.

The context (``juggle_analysis.recording.SessionContext``) holds the lab→table
transform, the apparatus and the marker roles; every other step of the session
uses it.
"""

from __future__ import annotations

import pickle

import numpy as np

from ._common import COMMON, StudyIndex, rebuild_recording, recording_spec

NAME = "session"
CONFIG_KEYS = ()
CODE = ("juggle_analysis", __name__, COMMON)


def tasks(index: StudyIndex, earlier: list) -> list:
    out = []
    for s in index.sessions:
        tables = s.tables
        out.append(
            index.task(
                __name__,
                s.unit,
                meta={"subject": s.subject, "session": s.session, "run": 0, "task": "session"},
                remote=True,
                spec={
                    "table": recording_spec(tables[0]) if len(tables) == 1 else None,
                    "study_meta": index.study.meta,
                    "n_tables": len(tables),
                    "session_dir": str(index.root / f"sub-{s.subject}" / f"ses-{s.session}"),
                },
                inputs=[index.meta_path] + [p for r in tables for p in index.files_of(r)],
            )
        )
    return out


def run(spec: dict, upstream: dict):
    """The SessionContext (lab→table transform from the table recording, apparatus, markers)."""
    from juggle_analysis.io import RecordingFormatError
    from juggle_analysis.recording import SessionContext

    if spec["n_tables"] != 1:
        raise RecordingFormatError(
            spec["session_dir"], f"expected one table recording (task-table) in the session, found {spec['n_tables']}"
        )
    table = rebuild_recording(spec["table"])
    ctx = SessionContext.from_table_recording(table.load_markers(), spec["study_meta"])
    t = ctx.transform
    return {"context.pkl": pickle.dumps(ctx, protocol=5)}, {
        "origin_mm": [round(float(x) * 1000, 3) for x in np.asarray(getattr(t, "origin", [np.nan] * 3)).ravel()[:3]]
    }
