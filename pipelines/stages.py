"""The Chapter 8 pipeline: stage definitions and their wiring to the analysis.

Stages (declared inputs → outputs; the configuration keys each uses are in
:data:`STAGE_KEYS`, the code each depends on in :data:`STAGE_CODE`):

per session     ``session/<sub>_<ses>``   the table recording + study.json → the session context
                                           (lab→table transform, apparatus, marker roles)
                ``calibration/<stem>``     one gaze-calibration recording + its session → the gains A and
                                           hold matrix M (gaze.fit_calibration), calibration.csv rows,
                                           its Table C.2 row (A/P1 cell, or the "end" check), Fig. C.4/C.5 data
                ``validation/<stem>``      one validation recording + the session's calibrations → its
                                           Table C.2 row (gaze.validate_gaze), Fig. C.5 head angles
per recording   ``recording/<stem>``       one juggling recording + its session + calibrations →
                                           impacts.parquet, cycles.parquet (juggle_analysis.recording:
                                           load → table frame → filtering → gaze → impacts → cycles → selection)
per study       ``database/study``         everything above → cycles.parquet, impacts.parquet, recordings.csv,
                                           calibration.csv, gaze_validation.csv
                ``examples/study``         two juggling recordings → examples/fig_8_2_{slow,fast}.parquet,
                                           examples/fig_c_4.parquet, examples/fig_c_5.parquet
                ``stats/study``            the database → stats/*.csv (juggle_analysis.stats.run_all_stats)
                ``report/study``           the published derivatives and the stats stage's tables →
                                           tables/, figures/, report.html, config.toml, provenance.json
                                           (juggle.reports.build_report)

Documented choices: a juggling block is served by the calibration given by
``gaze.calibration_assignment`` (session clock = seconds since the session's
first ``start_time``; a block's time is its start + half its length); a
validation recording by the calibration nearest in time (they are recorded
right after the beginning calibration). A failed calibration recording is
listed in recordings.csv and the session goes on with the others; a juggling
block whose session has no successful calibration gets NaN gaze columns (the
analysis's behaviour without a calibration), never made-up gains.

Where a piece of the analysis has not landed yet, its stage fails with a
:class:`StageUnavailable` error that says which function is missing; the
pipeline never substitutes anything for it.
"""

from __future__ import annotations

import importlib
import io
import os
import pickle
import tempfile
from dataclasses import dataclass, field, replace
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd

from .config import SCHEMA, PipelineConfig
from .runner import Runner, Task, make_executor

#: configuration keys used by each stage (dotted names, ``section.*`` = the whole section)
STAGE_KEYS = {
    "session": [],
    "calibration": ["filter.*", "gaze.*"],
    "validation": ["filter.*", "gaze.*"],
    "recording": ["filter.*", "impacts.*", "metrics.*", "selection.*", "gaze.*"],
    "database": [],
    "examples": ["filter.*", "metrics.*", "gaze.*", "examples.*"],
    "stats": ["stats.*"],
    "report": [f"{sec}.*" for sec in SCHEMA],  # the report records every value of the run (config.toml)
}
#: code each stage depends on (packages/modules whose source versions the cache)
STAGE_CODE = {
    "session": ["juggle_analysis", "juggle.pipelines.stages"],
    "calibration": ["juggle_analysis", "juggle.pipelines.stages"],
    "validation": ["juggle_analysis", "juggle.pipelines.stages"],
    "recording": ["juggle_analysis", "juggle.pipelines.stages"],
    "database": ["juggle.pipelines.stages"],
    "examples": ["juggle_analysis", "juggle.pipelines.stages"],
    "stats": ["juggle_analysis", "juggle.pipelines.stages"],
    "report": ["juggle_analysis", "juggle.reports", "juggle.pipelines.stages"],
}
STAGE_ORDER = ["session", "calibration", "validation", "recording", "database", "examples", "stats", "report"]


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


def _parquet(df: pd.DataFrame) -> bytes:
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return buf.getvalue()


def _read_parquet(b: bytes) -> pd.DataFrame:
    return pd.read_parquet(io.BytesIO(b))


def _concat_parquet(parts: list[bytes]) -> bytes:
    """Concatenate per-recording parquet tables (pyarrow, schemas unified) → one parquet file's bytes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = [pq.read_table(io.BytesIO(b)) for b in parts]
    tables = [t.replace_schema_metadata(None) for t in tables]
    try:
        table = pa.concat_tables(tables, promote_options="permissive")
    except (pa.ArrowInvalid, pa.ArrowTypeError):  # incompatible column types: let pandas unify them
        return _parquet(pd.concat([t.to_pandas() for t in tables], ignore_index=True))
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def _csv(df: pd.DataFrame) -> bytes:
    return df.to_csv(index=False, lineterminator="\n").encode()


# ----------------------------------------------------------------------------- task functions (top level)


def _analysis():
    return (
        importlib.import_module("juggle_analysis.recording")
        if _need("juggle_analysis.recording", "analyze_recording", "the per-recording analysis")
        else None
    )


def _gaze():
    _need("juggle_analysis.gaze", "fit_calibration", "the gaze calibration")
    return importlib.import_module("juggle_analysis.gaze")


def task_session(spec: dict, upstream: dict):
    """Per session: the SessionContext (lab→table transform from the table recording, apparatus, markers)."""
    from juggle_analysis.io import RecordingFormatError

    if spec["n_tables"] != 1:
        raise RecordingFormatError(
            spec["session_dir"], f"expected one table recording (task-table) in the session, found {spec['n_tables']}"
        )
    table = rebuild_recording(spec["table"])
    ctx_cls = _need("juggle_analysis.recording", "SessionContext", "the session context (table transform)")
    ctx = ctx_cls.from_table_recording(table.load_markers(), spec["study_meta"])
    t = ctx.transform
    return {"context.pkl": pickle.dumps(ctx, protocol=5)}, {
        "origin_mm": [round(float(x) * 1000, 3) for x in np.asarray(getattr(t, "origin", [np.nan] * 3)).ravel()[:3]]
    }


def _context(upstream: dict, sid: str):
    return pickle.loads(upstream[sid]["result"]["context.pkl"])


def _anthropometry(ctx, subject: str, gaze_cfg: dict):
    """Study anthropometry with the per-subject overrides (C.18/C.19 constants or explicit centres)."""
    anth = dict(ctx.anthropometry or {})
    ov = (gaze_cfg.get("gaze.eye_centres") or {}).get(str(subject), {})
    for k in ("eye_back_m", "eye_lateral_m"):
        if k in ov:
            anth[k] = ov[k]
    centres = {"left": tuple(ov["left"]), "right": tuple(ov["right"])} if "left" in ov else None
    return anth, centres


def _gaze_kwargs(values: dict) -> dict:
    keys = (
        "blink_margin_s",
        "saccade_velocity_dps",
        "saccade_margin_s",
        "saccade_pair_s",
        "max_eccentricity_deg",
        "derivative_window_s",
    )
    return {k: values[f"gaze.{k}"] for k in keys if f"gaze.{k}" in values}


def _pupils_on_markers(prep, acfg):
    """Filtered pupil pixels and validity on the Optotrak samples — exactly as
    ``juggle_analysis.recording.recording_gaze`` feeds ``compute_gaze``."""
    ra = _analysis()
    e = prep.eye
    left_xy, right_xy = ra.filtered_pupils(prep, acfg)

    def on_t(x):
        return np.interp(prep.t, e["t"], x, left=np.nan, right=np.nan)

    pl = np.stack([on_t(left_xy[:, 0]), on_t(left_xy[:, 1])], -1)
    pr = np.stack([on_t(right_xy[:, 0]), on_t(right_xy[:, 1])], -1)
    vl = (np.interp(prep.t, e["t"], e["valid_left"].astype(float), left=0, right=0) > 0.5) & np.isfinite(pl).all(1)
    vr = (np.interp(prep.t, e["t"], e["valid_right"].astype(float), left=0, right=0) > 0.5) & np.isfinite(pr).all(1)
    return pl, pr, vl, vr


def _prepare_gaze_recording(rec, ctx, values):
    """Load a calib recording → table frame, filtered (prepare_recording); head markers, target, pupils."""
    ra = _analysis()
    markers, eye, _ = rec.load_all()
    if eye is None:
        from juggle_analysis.io import RecordingFormatError

        raise RecordingFormatError(rec.paths.get("optotrak"), "calibration recording without eye data")
    prep = ra.prepare_recording(markers, eye, rec.sidecar, ctx, analysis_config(values))
    hm = ctx.markers["head"]
    tgt_label = rec.sidecar.get("target_marker", "target")
    if tgt_label not in prep.markers:
        from juggle_analysis.io import RecordingFormatError

        raise RecordingFormatError(rec.paths.get("optotrak"), f"no target marker {tgt_label!r}")
    return prep, [prep.markers[h] for h in hm], prep.markers[tgt_label]


def task_calibration(spec: dict, upstream: dict):
    """One calibration recording → CalibrationResult (C.14–C.17, C.B), calibration.csv rows, Fig. C.4 data."""
    rec = rebuild_recording(spec["recording"])
    g = _gaze()
    ctx = _context(upstream, spec["session_task"])
    values = spec["config"]
    prep, (ta, tb, tc), target = _prepare_gaze_recording(rec, ctx, values)
    anth, centres = _anthropometry(ctx, rec.subject, values)
    pl, pr, vl, vr = _pupils_on_markers(prep, analysis_config(values))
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
        **_gaze_kwargs(values),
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
        "calibration.pkl": pickle.dumps(_strip_samples(cal), protocol=5),
        "calibration_rows.parquet": _parquet(rows),
        "fig_c_4.parquet": _parquet(pd.concat(c4, ignore_index=True)),
    }
    # its own Table C.2 row: the A/P1 cell for the beginning calibration (evaluated with itself)
    if spec.get("check"):
        gdf = _analysis().recording_gaze(
            prep, replace(ctx, calibration=cal, anthropometry=anth), analysis_config(values)
        )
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
        files["validation_row.parquet"] = _parquet(row)
        files["head_angles.parquet"] = _parquet(_head_angles(gdf, prep, rec))
    return files, {"n_used": {e: int(c.n_used) for e, c in cal.eyes.items()}}


def _strip_samples(cal):
    """The calibration without its per-sample arrays (kept in fig_c_4 data): what the recordings need is
    A, the hold matrix M and the eye-centre settings; this keeps the payload sent with every block small."""
    eyes = {
        e: replace(c, used=np.zeros(0, bool), target_h=None, target_v=None, fitted_h=None, fitted_v=None)
        for e, c in cal.eyes.items()
    }
    return replace(cal, eyes=eyes)


def _head_angles(gdf, prep, rec) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "pattern": int(rec.sidecar["pattern"]),
            "time_s": prep.t,
            "theta_h_deg": gdf["head_theta_deg"].to_numpy(),
            "phi_h_deg": gdf["head_phi_deg"].to_numpy(),
            "psi_h_deg": gdf["head_psi_deg"].to_numpy(),
        }
    )


def _session_calibrations(upstream: dict, ids: list[str]) -> list:
    return [
        pickle.loads(upstream[c]["result"]["calibration.pkl"])
        for c in ids
        if c in upstream and upstream[c]["status"] == "ok"
    ]


def task_validation(spec: dict, upstream: dict):
    """One validation recording (C.2.3) → its Table C.2 row, with the calibration nearest in time among
    ``spec["calibration_tasks"]`` (all the session's; only the first one for the ``check = "end"`` row,
    the end-of-session calibration recording evaluated with the beginning calibration).
    """
    rec = rebuild_recording(spec["recording"])
    g = _gaze()
    ctx = _context(upstream, spec["session_task"])
    values = spec["config"]
    cals = _session_calibrations(upstream, spec["calibration_tasks"])
    if not cals:
        raise RuntimeError("no successful calibration in this session: the validation cannot be computed")
    prep, _, target = _prepare_gaze_recording(rec, ctx, values)
    anth, _ = _anthropometry(ctx, rec.subject, values)
    t_mid = spec["session_time_s"] + 0.5 * prep.t.size / prep.rate_hz
    cal = g.calibration_for_time(cals, t_mid, method="nearest")
    gdf = _analysis().recording_gaze(prep, replace(ctx, calibration=cal, anthropometry=anth), analysis_config(values))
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
    return {"validation_row.parquet": _parquet(row), "head_angles.parquet": _parquet(_head_angles(gdf, prep, rec))}


def _recording_context(spec, upstream):
    """The session context of a juggling block with its calibration (``gaze.calibration_assignment``)."""
    ctx = _context(upstream, spec["session_task"])
    values = spec["config"]
    cals = _session_calibrations(upstream, spec["calibration_tasks"])
    anth, _ = _anthropometry(ctx, spec["recording"]["subject"], values)
    cal = None
    if cals:
        g = _gaze()
        cal = g.calibration_for_time(cals, spec["session_time_s"], method=values["gaze.calibration_assignment"])
    return replace(ctx, calibration=cal, anthropometry=anth), len(cals)


def task_recording(spec: dict, upstream: dict):
    """Per juggling recording: ``analyze_recording`` → impacts.parquet, cycles.parquet."""
    rec = rebuild_recording(spec["recording"])  # a file the index rejected reports its own error first
    ra = _analysis()
    ctx, n_cal = _recording_context(spec, upstream)
    impacts, cycles = ra.analyze_recording(rec, ctx, analysis_config(spec["config"]))
    keys = {"subject": rec.subject, "session": rec.session, "run": rec.run}
    impacts = _with_keys(impacts, keys)
    cycles = _with_keys(cycles, keys)
    n_sel = int(cycles["selected"].sum()) if "selected" in cycles else 0
    return (
        {"impacts.parquet": _parquet(impacts), "cycles.parquet": _parquet(cycles)},
        {"n_impacts": len(impacts), "n_cycles": len(cycles), "n_selected": n_sel, "n_calibrations": n_cal},
    )


def _with_keys(df: pd.DataFrame, keys: dict) -> pd.DataFrame:
    df = df.copy()
    for i, (k, v) in enumerate(keys.items()):
        if k not in df.columns:
            df.insert(i, k, v)
    return df


REC_COLUMNS = ["subject", "session", "run", "task", "stem", "status", "error", "n_impacts", "n_cycles", "n_selected"]


def task_database(spec: dict, upstream: dict):
    """Per study: concatenate the per-recording tables; recordings.csv with every recording's status."""
    cyc, imp, rows, cal, val = [], [], [], [], []
    for tid in sorted(upstream):
        u = upstream[tid]
        stage, unit = tid.split("/", 1)
        meta = spec["units"][tid]
        row = {
            **{k: meta.get(k, "") for k in ("subject", "session", "run", "task")},
            "stem": unit,
            "status": u["status"],
            "error": u.get("error", ""),
            "n_impacts": 0,
            "n_cycles": 0,
            "n_selected": 0,
        }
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
        rows.append(
            {
                "subject": "",
                "session": "",
                "run": 0,
                "task": "",
                "stem": p["file"],
                "status": "failed",
                "error": p["error"],
                "n_impacts": 0,
                "n_cycles": 0,
                "n_selected": 0,
            }
        )
    for t in spec.get("tables", []):  # table recordings: their status is the session's
        u = upstream.get(t["session_task"], {})
        rows.append(
            {
                "subject": t["subject"],
                "session": t["session"],
                "run": t["run"],
                "task": "table",
                "stem": t["stem"],
                "status": u.get("status", "failed"),
                "error": u.get("error", ""),
                "n_impacts": 0,
                "n_cycles": 0,
                "n_selected": 0,
            }
        )
    rec = pd.DataFrame(rows, columns=REC_COLUMNS)
    rec = rec[~((rec["task"] == "session") & (rec["status"] == "ok"))]
    rec = rec.sort_values(["subject", "session", "task", "stem"], kind="stable").reset_index(drop=True)
    files = {"recordings.csv": _csv(rec)}
    if cyc:
        files["cycles.parquet"] = _concat_parquet(cyc)
        files["impacts.parquet"] = _concat_parquet(imp)
    if cal:
        files["calibration.csv"] = _csv(_read_parquet(_concat_parquet(cal)))
    if val:
        files["gaze_validation.csv"] = _csv(_read_parquet(_concat_parquet(val)))
    return files, {"n_ok": int((rec["status"] == "ok").sum()), "n_failed": int((rec["status"] != "ok").sum())}


def task_examples(spec: dict, upstream: dict):
    """Fig. 8.2 excerpts (slowest and fastest tempo, with vision) and the Fig. C.4/C.5 data."""
    ra = _analysis()
    files = {}
    values = spec["config"]
    for name, rspec in spec["fig_8_2"].items():
        rec = rebuild_recording(rspec["recording"])
        ctx, _ = _recording_context({**rspec, "config": values}, upstream)
        acfg = analysis_config(values)
        prep = ra.prepare_recording(rec.load_markers(), rec.load_eye(), rec.sidecar, ctx, acfg)
        dur = float(values["examples.excerpt_s"])
        t0 = min(float(values["examples.start_s"]), max(0.0, prep.t[-1] - dur)) if prep.t.size else 0.0
        # the gaze–table angle comes from recording_gaze when the block has a calibration
        df = ra.recording_timeseries(rec, ctx, acfg, t0=t0, duration_s=dur, prepared=prep)
        files[f"examples/fig_8_2_{name}.parquet"] = _parquet(
            _with_keys(df, {"subject": rec.subject, "session": rec.session, "run": rec.run})
        )
    c4 = spec.get("fig_c_4")
    if c4 and upstream.get(c4, {}).get("status") == "ok":
        files["examples/fig_c_4.parquet"] = upstream[c4]["result"]["fig_c_4.parquet"]
    parts = []
    for tid in spec.get("fig_c_5", []):
        u = upstream.get(tid, {})
        if u.get("status") == "ok" and "head_angles.parquet" in u["result"]:
            parts.append(_read_parquet(u["result"]["head_angles.parquet"]))
    if parts:
        files["examples/fig_c_5.parquet"] = _parquet(pd.concat(parts, ignore_index=True))
    return files


def task_stats(spec: dict, upstream: dict):
    """Every test of §8.2.3/§8.3 → stats/<name>.csv (juggle_analysis.stats.run_all_stats)."""
    run_all = _need("juggle_analysis.stats", "run_all_stats", "the study statistics")
    db = upstream["database/study"]["result"]
    if "cycles.parquet" not in db:
        raise RuntimeError("no recording was analysed successfully: nothing to run statistics on")
    cycles = _read_parquet(db["cycles.parquet"])
    tables = run_all(cycles, stats_config(spec["config"]))
    return {f"stats/{name}.csv": _csv(df) for name, df in sorted(tables.items())}


def task_report(spec: dict, upstream: dict):
    """Tables, figures and report.html (``juggle.reports.build_report``) from the published derivatives.

    The report draws the stats stage's tables (its CSV bytes, read as ``juggle report`` reads
    DERIV/stats) and records the run: config.toml (every configuration value, the file
    ``juggle run --config`` accepts) and provenance.json (software version, study, config digest).
    """
    import hashlib

    from juggle.reports import build_report
    from juggle.reports.inputs import provenance_text, read_stats

    from juggle_analysis import __version__

    from .config import PipelineConfig, to_toml

    config_text = to_toml(PipelineConfig(values=spec["config"], source="run"))
    digest = hashlib.sha256(config_text.encode("utf-8")).hexdigest()
    provenance = provenance_text(__version__, spec["study"]["name"], spec["study"]["path"], digest)
    stats_up = upstream.get("stats/study", {})
    tables = read_stats(stats_up["result"]) if stats_up.get("status") == "ok" else {}
    with tempfile.TemporaryDirectory(prefix="juggle-report-") as tmp:
        build_report(spec["deriv"], out_dir=tmp, stats=tables, config=config_text, provenance=provenance)
        files = {}
        for p in sorted(Path(tmp).rglob("*")):
            if p.is_file():
                files[p.relative_to(tmp).as_posix()] = p.read_bytes()
    return files


# ----------------------------------------------------------------------------- config adapters


ANALYSIS_SECTIONS = ("filter", "impacts", "metrics", "selection")
_NONE_WHEN_ZERO = {"filter.puck_cutoff_hz", "filter.other_cutoff_hz"}  # TOML has no null: 0 = not filtered


def analysis_config(values: dict):
    """The analysis's ``AnalysisConfig`` from the pipeline keys (``section.key`` → value).

    Sections [filter], [impacts], [metrics], [selection] map key for key onto
    ``AnalysisConfig.from_dict``; sections a stage does not use keep the
    analysis defaults (and do not enter that stage's cache key).
    """
    cls = _need("juggle_analysis.recording", "AnalysisConfig", "the analysis configuration")
    nested: dict = {}
    for k, v in values.items():
        sec, key = k.split(".", 1)
        if sec in ANALYSIS_SECTIONS:
            nested.setdefault(sec, {})[key] = None if (k in _NONE_WHEN_ZERO and v == 0) else v
    return cls.from_dict(nested)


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
        for s in STAGE_ORDER:
            c, n = st.get((s, "computed"), 0), st.get((s, "cached"), 0)
            if c or n:
                stages.append(f"  {s:10s} {c:5d} computed {n:5d} cached")
        lines = [
            f"juggle run: {summary['n_tasks']} tasks, {summary['n_computed']} computed, "
            f"{summary['n_cached']} cached, {len(summary['failed'])} failed, {wall_s:.1f} s"
        ]
        if summary["n_computed"] == 0:
            lines.append("  nothing to recompute: every stage is up to date")
        lines += stages
        failed = summary["failed"]
        if summary.get("problems"):
            lines.append(
                f"{len(summary['problems'])} file(s) of the study could not be indexed (listed in recordings.csv):"
            )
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


def _start(rec) -> datetime | None:
    try:
        return datetime.fromisoformat(rec.sidecar["start_time"])
    except (TypeError, KeyError, ValueError):
        return None


def _purpose(rec) -> str:
    """calibration | validation for a calib recording (sidecar ``purpose``; else A/P1 = calibration)."""
    p = (rec.sidecar or {}).get("purpose")
    if p in ("calibration", "validation"):
        return p
    return "calibration" if (rec.acq, rec.pattern) in (("A", 1), (None, None)) else "validation"


def build_pipeline(study_root: str | os.PathLike, deriv: str | os.PathLike, config: PipelineConfig) -> Pipeline:
    """Index STUDY and build the task graph (nothing is read beyond the index and the sidecars)."""
    from juggle_analysis.io import scan_study

    root = Path(study_root).resolve()
    deriv = Path(deriv).resolve()
    study = scan_study(root)
    meta_path = root / "study.json"
    in_recordings = {id(e) for r in study.recordings for e in r.errors}
    problems = [
        {"file": str(getattr(e, "path", "") or ""), "error": str(e)}
        for e in study.problems
        if id(e) not in in_recordings
    ]
    cfg_for = {s: config.subset(k) for s, k in STAGE_KEYS.items()}
    block_s = float(study.meta["design"]["block_s"])
    tasks: list[Task] = []
    units: dict[str, dict] = {}
    tables_meta = []
    fig_candidates = []
    first_session = None

    def files_of(r):
        return [p for p in r.paths.values() if p is not None]

    for subject, session in study.sessions():
        recs = study.find(subject=subject, session=session)
        tables = [r for r in recs if r.task == "table"]
        unit = _session_unit(subject, session)
        sid = f"session/{unit}"
        starts = [t for t in (_start(r) for r in recs if r.ok) if t is not None]
        t0 = min(starts) if starts else None

        def tsess(r, _t0=t0):
            t = _start(r)
            return 0.0 if (t is None or _t0 is None) else (t - _t0).total_seconds()

        units[sid] = {"subject": subject, "session": session, "run": 0, "task": "session"}
        tasks.append(
            Task(
                "session",
                unit,
                task_session,
                remote=True,
                spec={
                    "table": recording_spec(tables[0]) if len(tables) == 1 else None,
                    "study_meta": study.meta,
                    "n_tables": len(tables),
                    "session_dir": str(root / f"sub-{subject}" / f"ses-{session}"),
                },
                inputs=[meta_path] + [p for r in tables for p in files_of(r)],
                config=cfg_for["session"],
                code=STAGE_CODE["session"],
            )
        )
        for r in tables:
            tables_meta.append(
                {"subject": subject, "session": session, "run": r.run, "stem": r.stem, "session_task": sid}
            )
        calibs = sorted(
            [r for r in recs if r.task == "calib" and (not r.ok or _purpose(r) == "calibration")],
            key=lambda r: (tsess(r), r.run),
        )
        valids = [r for r in recs if r.task == "calib" and r.ok and _purpose(r) == "validation"]
        cal_ids = [f"calibration/{r.stem}" for r in calibs]
        for i, r in enumerate(calibs):
            tid = cal_ids[i]
            units[tid] = {"subject": r.subject, "session": r.session, "run": r.run, "task": "calib"}
            tasks.append(
                Task(
                    "calibration",
                    r.stem,
                    task_calibration,
                    remote=True,
                    spec={
                        "recording": recording_spec(r),
                        "session_task": sid,
                        "config": cfg_for["calibration"],
                        "session_time_s": tsess(r),
                        "check": "validation" if i == 0 else None,
                    },
                    inputs=[meta_path] + files_of(r),
                    config=cfg_for["calibration"],
                    code=STAGE_CODE["calibration"],
                    deps=[sid] if r.ok else [],
                )
            )
        val_ids = []
        for r in valids:
            tid = f"validation/{r.stem}"
            val_ids.append(tid)
            units[tid] = {"subject": r.subject, "session": r.session, "run": r.run, "task": "calib"}
            tasks.append(
                Task(
                    "validation",
                    r.stem,
                    task_validation,
                    remote=True,
                    spec={
                        "recording": recording_spec(r),
                        "session_task": sid,
                        "config": cfg_for["validation"],
                        "session_time_s": tsess(r),
                        "calibration_tasks": cal_ids,
                        "check": "validation",
                    },
                    inputs=[meta_path] + files_of(r),
                    config=cfg_for["validation"],
                    code=STAGE_CODE["validation"],
                    deps=[sid] + cal_ids,
                    required=[sid],
                )
            )
        if len(calibs) > 1 and calibs[-1].ok:  # Table C.2 "end" row: the last calibration with the first one
            r = calibs[-1]
            tid = f"validation/{r.stem}_end"
            units[tid] = {"subject": r.subject, "session": r.session, "run": r.run, "task": "calib"}
            tasks.append(
                Task(
                    "validation",
                    f"{r.stem}_end",
                    task_validation,
                    remote=True,
                    spec={
                        "recording": recording_spec(r),
                        "session_task": sid,
                        "config": cfg_for["validation"],
                        "session_time_s": tsess(r),
                        "calibration_tasks": cal_ids[:1],
                        "check": "end",
                    },
                    inputs=[meta_path] + files_of(r),
                    config=cfg_for["validation"],
                    code=STAGE_CODE["validation"],
                    deps=[sid, cal_ids[0]],
                    required=[sid, cal_ids[0]],
                )
            )
        if first_session is None:
            a_valid = {int(r.pattern): f"validation/{r.stem}" for r in valids if r.acq == "A" and r.pattern in (2, 3)}
            first_session = {
                "fig_c_4": cal_ids[0] if cal_ids else None,
                "fig_c_5": ([cal_ids[0]] if cal_ids else []) + [a_valid[k] for k in sorted(a_valid)],
            }
        for r in recs:
            if r.task != "juggle":
                continue
            tid = f"recording/{r.stem}"
            units[tid] = {"subject": r.subject, "session": r.session, "run": r.run, "task": r.task}
            rspec = {
                "recording": recording_spec(r),
                "session_task": sid,
                "calibration_tasks": cal_ids,
                "session_time_s": tsess(r) + 0.5 * block_s,
            }
            tasks.append(
                Task(
                    "recording",
                    r.stem,
                    task_recording,
                    remote=True,
                    spec={**rspec, "config": cfg_for["recording"]},
                    inputs=[meta_path] + files_of(r),
                    config=cfg_for["recording"],
                    code=STAGE_CODE["recording"],
                    # a file the index rejected reports its own error, not its session's
                    deps=([sid] + cal_ids) if r.ok else [],
                    required=[sid] if r.ok else [],
                )
            )
            if r.ok and r.sidecar and r.sidecar.get("vision"):
                fig_candidates.append((r, rspec))
    tasks.append(
        Task(
            "database",
            "study",
            task_database,
            publish=True,
            spec={"units": {t.id: units[t.id] for t in tasks}, "problems": problems, "tables": tables_meta},
            deps=[t.id for t in tasks],
            required=[],
            code=STAGE_CODE["database"],
        )
    )
    # Fig. 8.2: the first with-vision block at the slowest and at the fastest tempo (documented choice)
    fig = {}
    if fig_candidates:
        tempi = sorted({float(r.sidecar["tempo_ms"]) for r, _ in fig_candidates})
        for name, tempo in (("slow", tempi[-1]), ("fast", tempi[0])):
            fig[name] = next(sp for r, sp in fig_candidates if float(r.sidecar["tempo_ms"]) == tempo)
    ex_deps = {d for sp in fig.values() for d in [sp["session_task"]] + sp["calibration_tasks"]}
    fc = first_session or {"fig_c_4": None, "fig_c_5": []}
    ex_deps |= ({fc["fig_c_4"]} if fc["fig_c_4"] else set()) | set(fc["fig_c_5"])
    ex_inputs = [meta_path] + [Path(p) for sp in fig.values() for p in sp["recording"]["paths"].values() if p]
    tasks.append(
        Task(
            "examples",
            "study",
            task_examples,
            publish=True,
            spec={"fig_8_2": fig, "fig_c_4": fc["fig_c_4"], "fig_c_5": fc["fig_c_5"], "config": cfg_for["examples"]},
            inputs=ex_inputs,
            config=cfg_for["examples"],
            code=STAGE_CODE["examples"],
            deps=sorted(ex_deps),
            required=sorted({sp["session_task"] for sp in fig.values()}),
        )
    )
    tasks.append(
        Task(
            "stats",
            "study",
            task_stats,
            publish=True,
            spec={"config": cfg_for["stats"]},
            config=cfg_for["stats"],
            code=STAGE_CODE["stats"],
            deps=["database/study"],
        )
    )
    tasks.append(
        Task(
            "report",
            "study",
            task_report,
            publish=True,
            spec={
                "deriv": str(deriv),
                "config": cfg_for["report"],
                "study": {"name": str(study.meta.get("name", "")), "path": str(root)},
            },
            config=cfg_for["report"],
            code=STAGE_CODE["report"],
            deps=["database/study", "examples/study", "stats/study"],
            required=["database/study"],
        )
    )
    return Pipeline(study_root=root, deriv=deriv, config=config, tasks=tasks, problems=problems)


def skip_stages(pipe: Pipeline, skip) -> Pipeline:
    """Leave the tasks of the ``skip`` stages out of the graph (only stages nothing requires)."""
    if not skip:
        return pipe
    unknown = sorted(set(skip) - set(STAGE_ORDER))
    if unknown:
        raise ValueError(f"unknown stage(s) {unknown}; stages are {STAGE_ORDER}")
    dropped = {t.id for t in pipe.tasks if t.stage in skip}
    keep = [t for t in pipe.tasks if t.id not in dropped]
    bad = sorted({t.stage for t in keep for d in t.required_deps() if d in dropped})
    if bad:
        raise ValueError(f"cannot skip {sorted(set(skip))}: the stage(s) {bad} need them")
    for t in keep:
        t.deps = [d for d in t.deps if d not in dropped]
    pipe.tasks = keep
    return pipe


#: modules the local worker processes import once (fork-server preload)
WORKER_PRELOAD = [
    "numpy",
    "pandas",
    "scipy.signal",
    "pyarrow.parquet",
    "juggle_analysis.io",
    "juggle_analysis.recording",
    "juggle_analysis.gaze",
    "juggle.pipelines.stages",
]


def run_pipeline(
    pipe: Pipeline, jobs: int | None = None, scheduler=None, retry_failed=False, rehash=False, progress=True, skip=()
) -> dict:
    """Run a built pipeline with a local process pool (``jobs``) or a Dask cluster (``scheduler``)."""
    skip_stages(pipe, skip)
    runner = pipe.runner(retry_failed=retry_failed, rehash=rehash, progress=progress)
    plan = runner.plan()
    n_remote = sum(1 for st in plan if st.status == "pending" and st.task.remote)
    if scheduler is None and n_remote == 0:
        executor = make_executor(1)
    elif scheduler is None:
        executor = make_executor(
            min(jobs or os.cpu_count() or 1, n_remote) if (jobs or 0) != 1 else 1, preload=WORKER_PRELOAD
        )
    else:
        executor = make_executor(scheduler=scheduler, check_code=["juggle_analysis", "juggle.pipelines.stages"])
    try:
        summary = runner.run(executor)
    finally:
        executor.close()
    summary["failed_recordings"] = [s for s in summary["failed"] if s.task.stage == "recording"]
    summary["problems"] = pipe.problems
    return summary
