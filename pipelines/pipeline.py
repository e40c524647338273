"""The Chapter 8 pipeline: the steps' tasks for a study, run with the cached runner.

:func:`build_pipeline` indexes STUDY once (:class:`~.steps._common.StudyIndex`)
and asks each step of :data:`~.steps.STEPS`, in order, for its tasks;
:func:`run_pipeline` runs them (local process pool or Dask) and
:func:`skip_stages` leaves study-level steps out.

Documented choices (the steps): a juggling block is served by the calibration
given by ``gaze.calibration_assignment`` (session clock = seconds since the
session's first ``start_time``; a block's time is its start + half its length);
a validation recording by the calibration nearest in time. A failed
calibration recording is listed in recordings.csv and the session goes on with
the others; a juggling block whose session has no successful calibration gets
NaN gaze columns (the analysis's behaviour without a calibration), never
made-up gains.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from .config import ConfigError, PipelineConfig
from .executors import make_executor
from .runner import Runner, Task
from .steps import STEP_ORDER, STEPS
from .steps._common import StudyIndex

__all__ = ["Pipeline", "build_pipeline", "run_pipeline", "skip_stages", "WORKER_PRELOAD"]


@dataclass
class Pipeline:
    study_root: Path
    deriv: Path
    config: PipelineConfig
    tasks: list[Task]
    problems: list = field(default_factory=list)
    skipped: list = field(default_factory=list)  # stages left out of this run (--skip)

    def runner(self, **kw) -> Runner:
        return Runner(self.tasks, self.deriv, protect=[self.study_root], **kw)

    def format_summary(self, summary: dict, wall_s: float, logfile: Path | None = None) -> str:
        st = summary["by_stage"]
        stages = []
        for s in STEP_ORDER:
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
        if self.skipped:
            lines.append(
                f"skipped: {', '.join(self.skipped)} (not updated by this run: what they wrote in DERIV "
                "before, if anything, describes an earlier run)"
            )
        if rep.is_file() and "report" not in self.skipped:
            lines.append(f"report: {rep}")
        return "\n".join(lines)


def check_config_against_study(config: PipelineConfig, index: StudyIndex) -> None:
    """Refuse, in one message, configuration values the study's recordings cannot honour.

    Every low-pass cut-off ``filter.*_cutoff_hz`` (0 = not filtered) must lie
    below the Nyquist frequency (half the rate) of every recording it filters:
    ``filter.eye_cutoff_hz`` the eye-tracker rate, the others the Optotrak rate
    (``study.json`` and each indexed sidecar).

    Raises
    ------
    ConfigError
        Listing every value that does not fit.
    """
    meta = index.study.meta["apparatus"]
    rates = {"optotrak_rate_hz": [float(meta["optotrak_rate_hz"])], "eye_rate_hz": [float(meta["eye_rate_hz"])]}
    for rec in index.study.recordings:
        for k, v in rates.items():
            if rec.sidecar and k in rec.sidecar:
                v.append(float(rec.sidecar[k]))
    bad = []
    for key, value in sorted(config.values.items()):
        if not (key.startswith("filter.") and key.endswith("_cutoff_hz")) or not value:
            continue
        rate_key = "eye_rate_hz" if key.startswith("filter.eye_") else "optotrak_rate_hz"
        nyquist = min(rates[rate_key]) / 2.0
        if float(value) >= nyquist:
            bad.append(
                f"{key} = {float(value):g} Hz is not below {nyquist:g} Hz, half the lowest {rate_key} of the study"
            )
    if bad:
        raise ConfigError("the configuration does not fit the study: " + "; ".join(bad))


def build_pipeline(study_root: str | os.PathLike, deriv: str | os.PathLike, config: PipelineConfig) -> Pipeline:
    """Index STUDY, check the configuration against it, and build the task graph (nothing is read
    beyond the index and the sidecars; nothing is written)."""
    index = StudyIndex.build(study_root, deriv, config)
    check_config_against_study(config, index)
    tasks: list[Task] = []
    for step in STEPS:
        tasks += step.tasks(index, list(tasks))
    return Pipeline(study_root=index.root, deriv=index.deriv, config=config, tasks=tasks, problems=index.problems)


def skip_stages(pipe: Pipeline, skip, per_recording_ok: bool = False) -> Pipeline:
    """Leave the tasks of the ``skip`` steps out of the graph (only steps nothing requires).

    Per-recording steps are refused (the study's tables are built from every
    recording) unless ``per_recording_ok``: a caller that uses only tables those
    steps do not feed (``juggle power`` leaves out the gaze calibration and
    validation steps, whose results reach only the gaze columns and the gaze
    tables) may leave them out too.
    """
    if not skip:
        return pipe
    unknown = sorted(set(skip) - set(STEP_ORDER))
    if unknown:
        raise ValueError(f"unknown stage(s) {unknown}; stages are {STEP_ORDER}")
    per_recording = sorted({t.stage for t in pipe.tasks if t.remote} & set(skip))
    if per_recording and not per_recording_ok:
        remote = {t.stage for t in pipe.tasks if t.remote}
        required = {d.split("/", 1)[0] for t in pipe.tasks for d in t.required_deps()}
        present = {t.stage for t in pipe.tasks}
        study_level = [s for s in STEP_ORDER if s in present and s not in remote | required]
        raise ValueError(
            f"cannot skip {per_recording}: the study's results are built from every recording "
            f"(only the study-level stages {study_level} can be skipped)"
        )
    dropped = {t.id for t in pipe.tasks if t.stage in skip}
    keep = [t for t in pipe.tasks if t.id not in dropped]
    bad = sorted({t.stage for t in keep for d in t.required_deps() if d in dropped})
    if bad:
        raise ValueError(f"cannot skip {sorted(set(skip))}: the stage(s) {bad} need them")
    for t in keep:
        t.deps = [d for d in t.deps if d not in dropped]
    pipe.tasks = keep
    pipe.skipped = sorted(set(skip))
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
    "juggle.pipelines.steps",
]

#: code a Dask worker must share with this process (checked before sending it work)
WORKER_CODE = ["juggle_analysis", "juggle.pipelines.steps"]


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
        executor = make_executor(scheduler=scheduler, check_code=WORKER_CODE)
    try:
        summary = runner.run(executor)
    except BaseException:  # an interrupt or SIGTERM: no worker is left running
        executor.abort()
        raise
    executor.close()
    summary["failed_recordings"] = [s for s in summary["failed"] if s.task.stage == "recording"]
    summary["problems"] = pipe.problems
    return summary
