"""Step ``database``: every per-session and per-recording result → the study's tables.

cycles.parquet, impacts.parquet (the recordings' tables concatenated),
recordings.csv (every recording's status, failures included), calibration.csv,
gaze_validation.csv. It *collects* its upstream tasks: a failed one is a row of
recordings.csv, never the end of the run.
"""

from __future__ import annotations

import pandas as pd

from ._common import COMMON, StudyIndex, concat_parquet, csv, read_parquet

NAME = "database"
CONFIG_KEYS = ()
CODE = (__name__, COMMON)

REC_COLUMNS = ["subject", "session", "run", "task", "stem", "status", "error", "n_impacts", "n_cycles", "n_selected"]


def tasks(index: StudyIndex, earlier: list) -> list:
    tables = [
        {"subject": s.subject, "session": s.session, "run": r.run, "stem": r.stem, "session_task": s.task_id}
        for s in index.sessions
        for r in s.tables
    ]
    return [
        index.task(
            __name__,
            "study",
            publish=True,
            spec={"units": {t.id: index.units[t.id] for t in earlier}, "problems": index.problems, "tables": tables},
            deps=[t.id for t in earlier],
            required=[],
        )
    ]


def _row(meta: dict, stem: str, status: str, error: str, task: str | None = None) -> dict:
    return {
        **{k: meta.get(k, "") for k in ("subject", "session", "run", "task")},
        **({"task": task} if task is not None else {}),
        "stem": stem,
        "status": status,
        "error": error,
        "n_impacts": 0,
        "n_cycles": 0,
        "n_selected": 0,
    }


def run(spec: dict, upstream: dict):
    """Concatenate the per-recording tables; recordings.csv with every recording's status."""
    cyc, imp, rows, cal, val = [], [], [], [], []
    for tid in sorted(upstream):
        u = upstream[tid]
        stage, unit = tid.split("/", 1)
        row = _row(spec["units"][tid], unit, u["status"], u.get("error", ""))
        if u["status"] == "ok":
            r = u["result"]
            if stage == "recording":
                row.update({k: u["summary"].get(k, 0) for k in ("n_impacts", "n_cycles", "n_selected")})
                cyc.append(r["cycles.parquet"])
                imp.append(r["impacts.parquet"])
            if "calibration_rows.parquet" in r:
                cal.append(r["calibration_rows.parquet"])
            if "validation_row.parquet" in r:
                val.append(r["validation_row.parquet"])
            if stage == "session":
                continue  # a session that worked is not a recording row (its table recording is listed below)
        rows.append(row)
    for p in spec["problems"]:
        rows.append(_row({"subject": "", "session": "", "run": 0, "task": ""}, p["file"], "failed", p["error"]))
    for t in spec.get("tables", []):  # table recordings: their status is the session's
        u = upstream.get(t["session_task"], {})
        rows.append(_row(t, t["stem"], u.get("status", "failed"), u.get("error", ""), task="table"))
    rec = pd.DataFrame(rows, columns=REC_COLUMNS)
    rec = rec[~((rec["task"] == "session") & (rec["status"] == "ok"))]
    rec = rec.sort_values(["subject", "session", "task", "stem"], kind="stable").reset_index(drop=True)
    files = {"recordings.csv": csv(rec)}
    if cyc:
        files["cycles.parquet"] = concat_parquet(cyc)
        files["impacts.parquet"] = concat_parquet(imp)
    if cal:
        files["calibration.csv"] = csv(read_parquet(concat_parquet(cal)))
    if val:
        files["gaze_validation.csv"] = csv(read_parquet(concat_parquet(val)))
    return files, {"n_ok": int((rec["status"] == "ok").sum()), "n_failed": int((rec["status"] != "ok").sum())}
