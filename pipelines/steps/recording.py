"""Step ``recording``: one juggling recording + its session + calibrations → impacts and cycles.

``juggle_analysis.recording.analyze_recording``: load → table frame → filtering
→ gaze → impacts → cycles → selection. A block is served by the calibration
given by ``gaze.calibration_assignment`` at its mid-time on the session clock;
a block whose session has no successful calibration gets NaN gaze columns.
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

NAME = "recording"
CONFIG_KEYS = ("filter.*", "impacts.*", "metrics.*", "selection.*", "gaze.*")
CODE = ("juggle_analysis", __name__, COMMON)


def block_spec(index: StudyIndex, s, r) -> dict:
    """What a juggling block's analysis needs besides the config (shared with the examples step)."""
    return {
        "recording": recording_spec(r),
        "session_task": s.task_id,
        "calibration_tasks": s.calibration_ids,
        "session_time_s": s.time_s(r) + 0.5 * index.block_s,
    }


def tasks(index: StudyIndex, earlier: list) -> list:
    out = []
    for s in index.sessions:
        for r in s.juggling:
            out.append(
                index.task(
                    __name__,
                    r.stem,
                    meta={"subject": r.subject, "session": r.session, "run": r.run, "task": r.task},
                    remote=True,
                    spec={**block_spec(index, s, r), "config": index.step_config(__name__)},
                    inputs=[index.meta_path] + index.files_of(r),
                    # a file the index rejected reports its own error, not its session's
                    deps=([s.task_id] + s.calibration_ids) if r.ok else [],
                    required=[s.task_id] if r.ok else [],
                )
            )
    return out


def block(spec: dict, upstream: dict):
    """The recording, its serving context and the number of the session's successful calibrations."""
    from juggle_analysis.session import block_context

    rec = rebuild_recording(spec["recording"])  # a file the index rejected reports its own error first
    cals = session_calibrations(upstream, spec["calibration_tasks"])
    ctx = session_context(upstream, spec["session_task"])
    cfg = analysis_config(spec["config"])
    return rec, block_context(ctx, cals, rec.subject, spec["session_time_s"], cfg), cfg, len(cals)


def run(spec: dict, upstream: dict):
    """Per juggling recording: ``juggle_analysis.analyze_recording`` → impacts.parquet, cycles.parquet."""
    from juggle_analysis.session import analyze_recording

    rec, ctx, cfg, n_cal = block(spec, upstream)
    impacts, cycles = analyze_recording(rec, ctx, cfg)
    n_sel = int(cycles["selected"].sum()) if "selected" in cycles else 0
    return (
        {"impacts.parquet": parquet(impacts), "cycles.parquet": parquet(cycles)},
        {"n_impacts": len(impacts), "n_cycles": len(cycles), "n_selected": n_sel, "n_calibrations": n_cal},
    )
