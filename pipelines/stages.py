"""The Chapter 8 pipeline: stage definitions and their wiring to the analysis.

Stages (declared inputs → outputs; the configuration keys each uses are in
:data:`STAGE_KEYS`):

per session   ``session/<sub>_<ses>``      table recording + calibration/validation recordings + study.json
                                            → the session context (lab→table transform, calibrations),
                                              calibration.csv rows, gaze_validation.csv rows, Fig. C.4/C.5 data
per recording ``recording/<stem>``         one juggling recording's files + study.json + its session
                                            → impacts.parquet, cycles.parquet (load → table frame → filtering
                                              → gaze → impacts → cycles → selection, juggle_analysis.recording)
per study     ``database/study``           every recording and session → cycles.parquet, impacts.parquet,
                                              recordings.csv, calibration.csv, gaze_validation.csv
              ``examples/study``           database + the chosen recordings → examples/fig_8_2_*.parquet,
                                              examples/fig_c_4.parquet, examples/fig_c_5.parquet
              ``stats/study``              database → stats/*.csv (juggle_analysis.stats.run_all_stats)
              ``report/study``             everything → tables/, figures/, report.html (reports.build_report)

Where a piece of the analysis has not landed yet, its stage fails with a
:class:`StageUnavailable` error that says which function is missing; the
pipeline never substitutes anything for it.
"""

from __future__ import annotations

import importlib
import io
import json
import os
import pickle
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .config import PipelineConfig
from .runner import Runner, Task, make_executor

#: configuration keys used by each stage (dotted names, ``section.*`` = the whole section)
STAGE_KEYS = {
    "session": ["filter.*", "gaze.*"],
    "recording": ["filter.*", "impacts.*", "cycles.*", "selection.*", "gaze.*"],
    "database": [],
    "examples": ["filter.*", "examples.*"],
    "stats": ["stats.*"],
    "report": ["stats.*"],
}
#: code each stage depends on (packages/modules whose source versions the cache)
STAGE_CODE = {
    "session": ["juggle_analysis", "pipelines.stages"],
    "recording": ["juggle_analysis", "pipelines.stages"],
    "database": ["pipelines.stages"],
    "examples": ["juggle_analysis", "pipelines.stages"],
    "stats": ["juggle_analysis", "pipelines.stages"],
    "report": ["juggle_analysis", "reports", "pipelines.stages"],
}


class StageUnavailable(RuntimeError):
    """A stage whose analysis code has not been built yet."""


def _need(module: str, attr: str, what: str):
    try:
        mod = importlib.import_module(module)
    except ImportError as exc:
        if exc.name and (module == exc.name or module.startswith(exc.name + ".")):
            raise StageUnavailable(f"{what} is not available yet: {module} has not landed") from None
        raise
    try:
        return getattr(mod, attr)
    except AttributeError:
        raise StageUnavailable(f"{what} is not available yet: {module}.{attr} has not landed") from None


# ----------------------------------------------------------------------------- recording specs
# Workers get small picklable dicts and rebuild the io.Recording (its paths + sidecar).


def recording_spec(rec) -> dict:
    return {
        "subject": rec.subject, "session": rec.session, "task": rec.task, "run": rec.run, "acq": rec.acq,
        "pattern": rec.pattern, "stem": rec.stem,
        "paths": {k: (None if v is None else str(v)) for k, v in rec.paths.items()},
        "sidecar": rec.sidecar, "errors": [str(e) for e in rec.errors],
    }


def rebuild_recording(spec: dict):
    from juggle_analysis.io import Recording, RecordingFormatError

    if spec["errors"]:
        raise RecordingFormatError(None, spec["errors"][0])
    return Recording(subject=spec["subject"], session=spec["session"], task=spec["task"], run=spec["run"],
                     acq=spec["acq"], pattern=spec["pattern"], stem=spec["stem"],
                     paths={k: (None if v is None else Path(v)) for k, v in spec["paths"].items()},
                     sidecar=spec["sidecar"], errors=[])


def _parquet(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()


def _read_parquet(b: bytes) -> pd.DataFrame:
    return pd.read_parquet(io.BytesIO(b))


def _csv(df: pd.DataFrame) -> bytes:
    return df.to_csv(index=False, lineterminator="\n").encode()


# ----------------------------------------------------------------------------- task functions (top level)


def task_session(spec: dict, upstream: dict):
    """Per session: lab→table transform (table recording) and the gaze calibrations.

    Returns ``context.pkl`` (the analysis's SessionContext, pickled: internal to
    the cache), ``calibration.csv``, ``gaze_validation.csv`` rows and the
    Fig. C.4 / C.5 data of this session.
    """
    from juggle_analysis.io import RecordingFormatError

    if spec["n_tables"] != 1:
        raise RecordingFormatError(spec["session_dir"], f"expected one table recording (task-table) in the session, "
                                   f"found {spec['n_tables']}")
    table = rebuild_recording(spec["table"])
    calibs = [rebuild_recording(s) for s in spec["calibrations"]]
    build = _need("juggle_analysis.recording", "build_session_context",
                  "the per-session context (table transform + gaze calibration)")
    out = build(table, calibs, spec["study_meta"], analysis_config(spec["config"]))
    ctx, tables = out if isinstance(out, tuple) else (out, {})
    files = {"context.pkl": pickle.dumps(ctx, protocol=5)}
    for name, df in (tables or {}).items():
        files[f"{name}.parquet"] = _parquet(df)
    return files, {"n_calibrations": len(calibs)}


def task_recording(spec: dict, upstream: dict):
    """Per juggling recording: ``analyze_recording`` → impacts.parquet, cycles.parquet."""
    rec = rebuild_recording(spec["recording"])  # a file the index rejected reports its own error first
    analyze = _need("juggle_analysis.recording", "analyze_recording", "the per-recording analysis")
    sess = upstream[spec["session_task"]]["result"]
    ctx = pickle.loads(sess["context.pkl"])
    impacts, cycles = analyze(rec, ctx, analysis_config(spec["config"]))
    keys = {"subject": rec.subject, "session": rec.session, "run": rec.run}
    impacts = _with_keys(impacts, keys)
    cycles = _with_keys(cycles, keys)
    n_sel = int(cycles["selected"].sum()) if "selected" in cycles else 0
    return ({"impacts.parquet": _parquet(impacts), "cycles.parquet": _parquet(cycles)},
            {"n_impacts": len(impacts), "n_cycles": len(cycles), "n_selected": n_sel})


def _with_keys(df: pd.DataFrame, keys: dict) -> pd.DataFrame:
    df = df.copy()
    for i, (k, v) in enumerate(keys.items()):
        if k not in df.columns:
            df.insert(i, k, v)
    return df


def task_database(spec: dict, upstream: dict):
    """Per study: concatenate the per-recording tables; recordings.csv with every status."""
    cyc, imp, rows, cal, val = [], [], [], [], []
    for tid in sorted(upstream):
        u = upstream[tid]
        stage, unit = tid.split("/", 1)
        if stage == "recording":
            meta = spec["recordings"][unit]
            row = {"subject": meta["subject"], "session": meta["session"], "run": meta["run"], "task": meta["task"],
                   "stem": unit, "status": u["status"], "error": u.get("error", ""),
                   "n_impacts": 0, "n_cycles": 0, "n_selected": 0}
            if u["status"] == "ok":
                row.update({k: u["summary"].get(k, 0) for k in ("n_impacts", "n_cycles", "n_selected")})
                cyc.append(_read_parquet(u["result"]["cycles.parquet"]))
                imp.append(_read_parquet(u["result"]["impacts.parquet"]))
            rows.append(row)
        elif stage == "session":
            if u["status"] == "ok":
                r = u["result"]
                if "calibration.parquet" in r:
                    cal.append(_read_parquet(r["calibration.parquet"]))
                if "gaze_validation.parquet" in r:
                    val.append(_read_parquet(r["gaze_validation.parquet"]))
            else:  # the session's recordings fail with "upstream failed"; list the session's own error too
                meta = spec["sessions"][unit]
                rows.append({"subject": meta["subject"], "session": meta["session"], "run": 0, "task": "session",
                             "stem": unit, "status": "failed", "error": u.get("error", ""),
                             "n_impacts": 0, "n_cycles": 0, "n_selected": 0})
    for p in spec["problems"]:
        rows.append({"subject": "", "session": "", "run": 0, "task": "", "stem": p["file"], "status": "failed",
                     "error": p["error"], "n_impacts": 0, "n_cycles": 0, "n_selected": 0})
    rec = pd.DataFrame(rows, columns=["subject", "session", "run", "task", "stem", "status", "error",
                                      "n_impacts", "n_cycles", "n_selected"])
    files = {"recordings.csv": _csv(rec)}
    if cyc:
        files["cycles.parquet"] = _parquet(pd.concat(cyc, ignore_index=True))
        files["impacts.parquet"] = _parquet(pd.concat(imp, ignore_index=True))
    if cal:
        files["calibration.csv"] = _csv(pd.concat(cal, ignore_index=True))
    if val:
        files["gaze_validation.csv"] = _csv(pd.concat(val, ignore_index=True))
    return files, {"n_ok": int((rec["status"] == "ok").sum()), "n_failed": int((rec["status"] != "ok").sum())}


def task_examples(spec: dict, upstream: dict):
    """Fig. 8.2 excerpts (slowest and fastest tempo, with vision) and the Fig. C.4/C.5 data."""
    timeseries = _need("juggle_analysis.recording", "recording_timeseries", "the Fig. 8.2 excerpt")
    files = {}
    for name, rspec in spec["fig_8_2"].items():
        rec = rebuild_recording(rspec["recording"])
        ctx = pickle.loads(upstream[rspec["session_task"]]["result"]["context.pkl"])
        df = timeseries(rec, ctx, analysis_config(spec["config"]), duration_s=spec["config"]["examples.excerpt_s"])
        files[f"examples/fig_8_2_{name}.parquet"] = _parquet(_with_keys(df, {
            "subject": rec.subject, "session": rec.session, "run": rec.run}))
    if spec.get("fig_c_session"):
        r = upstream[spec["fig_c_session"]]["result"]
        for key in ("fig_c_4", "fig_c_5"):
            if f"{key}.parquet" in r:
                files[f"examples/{key}.parquet"] = r[f"{key}.parquet"]
    return files


def task_stats(spec: dict, upstream: dict):
    """Every test of §8.2.3/§8.3 → stats/<name>.csv (juggle_analysis.stats.run_all_stats)."""
    run_all = _need("juggle_analysis.stats", "run_all_stats", "the study statistics")
    db = upstream["database/study"]["result"]
    if "cycles.parquet" not in db:
        raise RuntimeError("no recording was analysed successfully: nothing to run statistics on")
    cycles = _read_parquet(db["cycles.parquet"])
    tables = run_all(cycles, stats_config(spec["config"]))
    files = {f"stats/{name}.csv": _csv(df) for name, df in sorted(tables.items())}
    files["_stats.pkl"] = pickle.dumps(dict(sorted(tables.items())), protocol=5)  # exact tables for the report
    return files


class _PrecomputedStats:
    """``juggle_analysis.stats`` with ``run_all_stats`` answered from the stats stage's tables.

    ``reports.build_report`` calls ``run_all_stats`` itself; the pipeline has
    already computed (and cached) them in the ``stats`` stage, so the report
    reuses them instead of recomputing. Every other attribute is the real module's.
    """

    def __init__(self, module, tables: dict):
        self._module = module
        self._tables = tables

    def run_all_stats(self, cycles, config=None):
        return dict(self._tables)

    def __getattr__(self, name):
        return getattr(self._module, name)


def task_report(spec: dict, upstream: dict):
    """Tables, figures and report.html (``reports.build_report``) from the published derivatives."""
    build_report = _need("reports", "build_report", "the report")
    stats_up = upstream.get("stats/study", {})
    stats_module = None
    if stats_up.get("status") == "ok":
        stats_module = _PrecomputedStats(importlib.import_module("juggle_analysis.stats"),
                                         pickle.loads(stats_up["result"]["_stats.pkl"]))
    with tempfile.TemporaryDirectory(prefix="juggle-report-") as tmp:
        build_report(spec["deriv"], out_dir=tmp, config=stats_config(spec["config"]), stats_module=stats_module)
        files = {}
        for p in sorted(Path(tmp).rglob("*")):
            if p.is_file() and not p.relative_to(tmp).parts[0] == "stats":  # stats/ is the stats stage's
                files[p.relative_to(tmp).as_posix()] = p.read_bytes()
    return files


# ----------------------------------------------------------------------------- config adapters


def analysis_config(values: dict):
    """The analysis's ``AnalysisConfig`` from the pipeline keys (``section.key`` → value)."""
    cls = _need("juggle_analysis.recording", "AnalysisConfig", "the analysis configuration")
    if hasattr(cls, "from_pipeline"):
        return cls.from_pipeline(values)
    return cls(**{k.replace(".", "_"): v for k, v in values.items() if not k.startswith("examples.")})


def stats_config(values: dict):
    return {k.split(".", 1)[1]: v for k, v in values.items() if k.startswith("stats.")}


# ----------------------------------------------------------------------------- building the graph


@dataclass
class Pipeline:
    study_root: Path
    deriv: Path
    config: PipelineConfig
    tasks: list[Task]
    problems: list = field(default_factory=list)

    def runner(self, **kw) -> Runner:
        return Runner(self.tasks, self.deriv, protect=[self.study_root], **kw)

    def format_summary(self, summary: dict, wall_s: float, logfile: Path | None = None) -> str:
        st = summary["by_stage"]
        stages = []
        for s in ("session", "recording", "database", "examples", "stats", "report"):
            c, n = st.get((s, "computed"), 0), st.get((s, "cached"), 0)
            if c or n:
                stages.append(f"  {s:10s} {c:5d} computed {n:5d} cached")
        lines = [f"juggle run: {summary['n_tasks']} tasks, {summary['n_computed']} computed, "
                 f"{summary['n_cached']} cached, {len(summary['failed'])} failed, {wall_s:.1f} s"]
        if summary["n_computed"] == 0:
            lines.append("  nothing to recompute: every stage is up to date")
        lines += stages
        failed = summary["failed"]
        if summary.get("problems"):
            lines.append(f"{len(summary['problems'])} file(s) of the study could not be indexed (listed in recordings.csv):")
            for p in summary["problems"][:10]:
                lines.append(f"  {p['error']}")
        if failed:
            lines.append("failed:")
            for s in failed[:20]:
                lines.append(f"  {s.task.id}: {s.error}")
            if len(failed) > 20:
                lines.append(f"  … {len(failed) - 20} more (see recordings.csv)")
        lines.append(f"outputs: {self.deriv}" + (f"   log: {logfile}" if logfile else ""))
        rep = self.deriv / "report.html"
        if rep.is_file():
            lines.append(f"report: {rep}")
        return "\n".join(lines)


def _session_unit(subject, session) -> str:
    return f"sub-{subject}_ses-{session}"


def build_pipeline(study_root: str | os.PathLike, deriv: str | os.PathLike, config: PipelineConfig) -> Pipeline:
    """Index STUDY and build the task graph (nothing is read beyond the index and sidecars)."""
    from juggle_analysis.io import scan_study

    root = Path(study_root).resolve()
    deriv = Path(deriv).resolve()
    study = scan_study(root)
    meta_path = root / "study.json"
    in_recordings = {id(e) for r in study.recordings for e in r.errors}
    problems = [{"file": str(getattr(e, "path", "") or ""), "error": str(e)} for e in study.problems
                if id(e) not in in_recordings]
    tasks: list[Task] = []
    rec_units, sess_units = {}, {}
    session_ids = {}
    cfg_for = {s: config.subset(k) for s, k in STAGE_KEYS.items()}
    fig_candidates = []
    for subject, session in study.sessions():
        recs = study.find(subject=subject, session=session)
        tables = [r for r in recs if r.task == "table"]
        calibs = [r for r in recs if r.task == "calib"]
        unit = _session_unit(subject, session)
        sid = f"session/{unit}"
        session_ids[(subject, session)] = sid
        sess_units[unit] = {"subject": subject, "session": session}
        inputs = [meta_path] + [p for r in tables + calibs for p in r.paths.values() if p is not None]
        tasks.append(Task(
            "session", unit, task_session, remote=True,
            spec={"table": recording_spec(tables[0]) if len(tables) == 1 else None,
                  "calibrations": [recording_spec(r) for r in calibs], "study_meta": study.meta,
                  "config": cfg_for["session"], "n_tables": len(tables),
                  "session_dir": str(root / f"sub-{subject}" / f"ses-{session}")},
            inputs=inputs, config=cfg_for["session"], code=STAGE_CODE["session"]))
        for r in recs:
            if r.task != "juggle":
                continue
            rec_units[r.stem] = {"subject": r.subject, "session": r.session, "run": r.run, "task": r.task}
            tasks.append(Task(
                "recording", r.stem, task_recording, remote=True,
                spec={"recording": recording_spec(r), "session_task": sid, "config": cfg_for["recording"]},
                inputs=[meta_path] + [p for p in r.paths.values() if p is not None],
                config=cfg_for["recording"], code=STAGE_CODE["recording"],
                deps=[sid] if r.ok else []))  # a bad file reports its own error, not its session's
            if r.ok and r.sidecar and r.sidecar.get("vision"):
                fig_candidates.append(r)
    rec_ids = [f"recording/{s}" for s in rec_units]
    sess_ids = [f"session/{u}" for u in sess_units]
    tasks.append(Task("database", "study", task_database, publish=True,
                      spec={"recordings": rec_units, "sessions": sess_units, "problems": problems},
                      deps=sess_ids + rec_ids, required=[], code=STAGE_CODE["database"]))
    # Fig. 8.2: the first with-vision block at the slowest and at the fastest tempo (documented choice)
    fig = {}
    if fig_candidates:
        tempi = sorted({float(r.sidecar["tempo_ms"]) for r in fig_candidates})
        for name, tempo in (("slow", tempi[-1]), ("fast", tempi[0])):
            r = next(x for x in fig_candidates if float(x.sidecar["tempo_ms"]) == tempo)
            fig[name] = {"recording": recording_spec(r), "session_task": session_ids[(r.subject, r.session)]}
    fig_inputs = [p for f in fig.values() for p in f["recording"]["paths"].values() if p is not None]
    fig_c_session = sess_ids[0] if sess_ids else None
    ex_cfg = cfg_for["examples"]
    tasks.append(Task("examples", "study", task_examples, publish=True,
                      spec={"fig_8_2": fig, "fig_c_session": fig_c_session, "config": ex_cfg},
                      inputs=[meta_path] + fig_inputs, config=ex_cfg, code=STAGE_CODE["examples"],
                      deps=sorted({f["session_task"] for f in fig.values()} | ({fig_c_session} if fig_c_session else set()))))
    tasks.append(Task("stats", "study", task_stats, publish=True, spec={"config": cfg_for["stats"]},
                      config=cfg_for["stats"], code=STAGE_CODE["stats"], deps=["database/study"]))
    tasks.append(Task("report", "study", task_report, publish=True,
                      spec={"deriv": str(deriv), "config": cfg_for["report"]},
                      config=cfg_for["report"], code=STAGE_CODE["report"],
                      deps=["database/study", "examples/study", "stats/study"], required=["database/study"]))
    return Pipeline(study_root=root, deriv=deriv, config=config, tasks=tasks, problems=problems)


def run_pipeline(pipe: Pipeline, jobs: int | None = None, scheduler=None, retry_failed=False, rehash=False,
                 progress=True) -> dict:
    """Run a built pipeline with a local process pool (``jobs``) or a Dask cluster (``scheduler``)."""
    runner = pipe.runner(retry_failed=retry_failed, rehash=rehash, progress=progress)
    plan = runner.plan()
    n_remote = sum(1 for st in plan if st.status == "pending" and st.task.remote)
    if scheduler is None and n_remote == 0:
        executor = make_executor(1)
    elif scheduler is None:
        executor = make_executor(min(jobs or os.cpu_count() or 1, n_remote) if (jobs or 0) != 1 else 1)
    else:
        executor = make_executor(scheduler=scheduler)
    try:
        summary = runner.run(executor)
    finally:
        executor.close()
    summary["failed_recordings"] = [s for s in summary["failed"] if s.task.stage == "recording"]
    summary["problems"] = pipe.problems
    return summary
