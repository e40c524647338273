"""What the pipeline steps share: the study index, recording specs, table bytes, config adapters.

A step module (``pipelines/steps/<name>.py``) declares

* ``NAME``         its name (a directory under ``DERIV/cache``),
* ``CONFIG_KEYS``  the configuration keys it uses (dotted names, ``section.*`` = a
  whole section): only these enter its cache key,
* ``CODE``         the modules whose source versions its cache entries,
* ``tasks(index, earlier)`` the :class:`~juggle.pipelines.runner.Task` list it makes
  for a study (``index`` a :class:`StudyIndex`, ``earlier`` the tasks of the
  steps before it),
* ``run(spec, upstream)`` its one run function (top level: worker processes
  import it).

The index is built once per study (:meth:`StudyIndex.build`); it reads only the
file names, study.json and the sidecars.
"""

from __future__ import annotations

import importlib
import io
import pickle
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import pandas as pd

from juggle_analysis.session import calibration_recordings, recording_purpose, session_start, session_time_s

from ..config import PipelineConfig
from ..runner import Task

#: the module every step shares (part of each step's code version)
COMMON = __name__


# ----------------------------------------------------------------------------- recording specs
# Workers get small picklable dicts and rebuild the io.Recording (its paths + sidecar).


def recording_spec(rec) -> dict:
    return {
        "subject": rec.subject,
        "session": rec.session,
        "task": rec.task,
        "run": rec.run,
        "acq": rec.acq,
        "pattern": rec.pattern,
        "stem": rec.stem,
        "paths": {k: (None if v is None else str(v)) for k, v in rec.paths.items()},
        "sidecar": rec.sidecar,
        "errors": [str(e) for e in rec.errors],
    }


def rebuild_recording(spec: dict):
    from juggle_analysis.io import Recording, RecordingFormatError

    if spec["errors"]:
        raise RecordingFormatError(None, spec["errors"][0])
    return Recording(
        subject=spec["subject"],
        session=spec["session"],
        task=spec["task"],
        run=spec["run"],
        acq=spec["acq"],
        pattern=spec["pattern"],
        stem=spec["stem"],
        paths={k: (None if v is None else Path(v)) for k, v in spec["paths"].items()},
        sidecar=spec["sidecar"],
        errors=[],
    )


# ----------------------------------------------------------------------------- table bytes


def parquet(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()


def read_parquet(b: bytes) -> pd.DataFrame:
    return pd.read_parquet(io.BytesIO(b))


def concat_parquet(parts: list[bytes]) -> bytes:
    """Concatenate per-recording parquet tables (pyarrow, schemas unified) → one parquet file's bytes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = [pq.read_table(io.BytesIO(b)) for b in parts]
    tables = [t.replace_schema_metadata(None) for t in tables]
    try:
        table = pa.concat_tables(tables, promote_options="permissive")
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # incompatible column types: let pandas unify them
        return parquet(pd.concat([t.to_pandas() for t in tables], ignore_index=True))
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def csv(df: pd.DataFrame) -> bytes:
    return df.to_csv(index=False, lineterminator="\n").encode()


def with_keys(df: pd.DataFrame, keys: dict) -> pd.DataFrame:
    df = df.copy()
    for i, (k, v) in enumerate(keys.items()):
        if k not in df.columns:
            df.insert(i, k, v)
    return df


# ----------------------------------------------------------------------------- config adapters


def analysis_config(values: dict):
    """The analysis's ``AnalysisConfig`` from the pipeline keys (``section.key`` → TOML value).

    Sections a step does not use keep the analysis defaults (and do not enter
    that step's cache key).
    """
    from juggle_analysis.config import from_values

    return from_values(values)


def stats_config(values: dict):
    return {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("stats.")}


# ----------------------------------------------------------------------------- the study index


def session_unit(subject, session) -> str:
    return f"sub-{subject}_ses-{session}"


@dataclass
class SessionIndex:
    """One session of the study: its recordings, classified, and its clock."""

    subject: str
    session: str
    recordings: list
    t0: datetime | None

    @property
    def unit(self) -> str:
        return session_unit(self.subject, self.session)

    @property
    def task_id(self) -> str:
        return f"session/{self.unit}"

    def time_s(self, rec) -> float:
        """Session clock (``juggle_analysis.session.session_time_s``)."""
        return session_time_s(rec, self.t0)

    @property
    def tables(self) -> list:
        return [r for r in self.recordings if r.task == "table"]

    @property
    def calibrations(self) -> list:
        """Calibration recordings (and unreadable calib files), in session time order."""
        return calibration_recordings(self.recordings, self.t0)

    @property
    def calibration_ids(self) -> list[str]:
        return [f"calibration/{r.stem}" for r in self.calibrations]

    @property
    def validations(self) -> list:
        return [r for r in self.recordings if r.task == "calib" and r.ok and recording_purpose(r) == "validation"]

    @property
    def juggling(self) -> list:
        return [r for r in self.recordings if r.task == "juggle"]


@dataclass
class StudyIndex:
    """The study as the steps see it: recordings by session, the config, the unindexable files."""

    root: Path
    deriv: Path
    config: PipelineConfig
    study: object
    sessions: list[SessionIndex]
    problems: list
    units: dict = field(default_factory=dict)  # task id → {subject, session, run, task} (recordings.csv)

    @property
    def meta_path(self) -> Path:
        return self.root / "study.json"

    @property
    def block_s(self) -> float:
        return float(self.study.meta["design"]["block_s"])

    @classmethod
    def build(cls, study_root, deriv, config: PipelineConfig) -> StudyIndex:
        from juggle_analysis.io import scan_study

        root = Path(study_root).resolve()
        study = scan_study(root)
        in_recordings = {id(e) for r in study.recordings for e in r.errors}
        problems = [
            {"file": str(getattr(e, "path", "") or ""), "error": str(e)}
            for e in study.problems
            if id(e) not in in_recordings
        ]
        sessions = []
        for subject, session in study.sessions():
            recs = study.find(subject=subject, session=session)
            sessions.append(SessionIndex(subject, session, recs, session_start(recs)))
        return cls(root, Path(deriv).resolve(), config, study, sessions, problems)

    def files_of(self, rec) -> list:
        return [p for p in rec.paths.values() if p is not None]

    def task(self, step_module: str, unit: str, spec: dict, meta: dict | None = None, **kw) -> Task:
        """A task of the step ``step_module`` (its module name) for ``unit``: its name, run function,
        config keys and code from the step module; ``meta`` = the unit's recordings.csv keys."""
        step = importlib.import_module(step_module)
        t = Task(
            step.NAME,
            unit,
            step.run,
            spec=spec,
            config=self.config.subset(step.CONFIG_KEYS),
            code=list(step.CODE),
            **kw,
        )
        if meta is not None:
            self.units[t.id] = meta
        return t

    def step_config(self, step_module: str) -> dict:
        return self.config.subset(importlib.import_module(step_module).CONFIG_KEYS)


# ----------------------------------------------------------------------------- upstream results


def session_context(upstream: dict, sid: str):
    """The session step's context (``juggle_analysis.recording.SessionContext``)."""
    return pickle.loads(upstream[sid]["result"]["context.pkl"])


def session_calibrations(upstream: dict, ids: list[str]) -> list:
    """The session's successful calibrations (``gaze.CalibrationResult``), in the order of ``ids``."""
    return [
        pickle.loads(upstream[c]["result"]["calibration.pkl"])
        for c in ids
        if c in upstream and upstream[c]["status"] == "ok"
    ]
