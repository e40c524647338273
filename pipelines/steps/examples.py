"""Step ``examples``: the Fig. 8.2 excerpts and the Fig. C.4/C.5 data.

Fig. 8.2: the first with-vision block at the slowest and at the fastest tempo
(examples/fig_8_2_{slow,fast}.parquet). Fig. C.4: the first session's first
calibration; Fig. C.5: its head angles and those of the A/P2, A/P3 validations.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from ._common import COMMON, StudyIndex, parquet, read_parquet, with_keys
from .recording import block, block_spec

NAME = "examples"
CONFIG_KEYS = ("filter.*", "metrics.*", "gaze.*", "examples.*")
CODE = ("juggle_analysis", __name__, COMMON, "juggle.pipelines.steps.recording")


def _figure_blocks(index: StudyIndex) -> dict:
    """Fig. 8.2: the first with-vision block at the slowest and at the fastest tempo (documented choice)."""
    candidates = [
        (r, block_spec(index, s, r))
        for s in index.sessions
        for r in s.juggling
        if r.ok and r.sidecar and r.sidecar.get("vision")
    ]
    fig = {}
    if candidates:
        tempi = sorted({float(r.sidecar["tempo_ms"]) for r, _ in candidates})
        for name, tempo in (("slow", tempi[-1]), ("fast", tempi[0])):
            fig[name] = next(sp for r, sp in candidates if float(r.sidecar["tempo_ms"]) == tempo)
    return fig


def _appendix_c_tasks(index: StudyIndex) -> tuple[str | None, list[str]]:
    """Fig. C.4 (the first session's first calibration) and Fig. C.5 (it + the A/P2, A/P3 validations)."""
    if not index.sessions:
        return None, []
    s = index.sessions[0]
    cal_ids = s.calibration_ids
    a_valid = {int(r.pattern): f"validation/{r.stem}" for r in s.validations if r.acq == "A" and r.pattern in (2, 3)}
    return (cal_ids[0] if cal_ids else None), ([cal_ids[0]] if cal_ids else []) + [a_valid[k] for k in sorted(a_valid)]


def tasks(index: StudyIndex, earlier: list) -> list:
    fig = _figure_blocks(index)
    c4, c5 = _appendix_c_tasks(index)
    deps = {d for sp in fig.values() for d in [sp["session_task"]] + sp["calibration_tasks"]}
    deps |= ({c4} if c4 else set()) | set(c5)
    inputs = [index.meta_path] + [Path(p) for sp in fig.values() for p in sp["recording"]["paths"].values() if p]
    return [
        index.task(
            __name__,
            "study",
            publish=True,
            spec={"fig_8_2": fig, "fig_c_4": c4, "fig_c_5": c5, "config": index.step_config(__name__)},
            inputs=inputs,
            deps=sorted(deps),
            required=sorted({sp["session_task"] for sp in fig.values()}),
        )
    ]


def run(spec: dict, upstream: dict):
    """Fig. 8.2 excerpts (slowest and fastest tempo, with vision) and the Fig. C.4/C.5 data."""
    from juggle_analysis import recording as ra

    files = {}
    values = spec["config"]
    for name, rspec in spec["fig_8_2"].items():
        rec, ctx, acfg, _ = block({**rspec, "config": values}, upstream)
        prep = ra.prepare_recording(rec.load_markers(), rec.load_eye(), rec.sidecar, ctx, acfg)
        dur = float(values["examples.excerpt_s"])
        t0 = min(float(values["examples.start_s"]), max(0.0, prep.t[-1] - dur)) if prep.t.size else 0.0
        # the gaze–table angle comes from recording_gaze when the block has a calibration
        df = ra.recording_timeseries(rec, ctx, acfg, t0=t0, duration_s=dur, prepared=prep)
        files[f"examples/fig_8_2_{name}.parquet"] = parquet(
            with_keys(df, {"subject": rec.subject, "session": rec.session, "run": rec.run})
        )
    c4 = spec.get("fig_c_4")
    if c4 and upstream.get(c4, {}).get("status") == "ok":
        files["examples/fig_c_4.parquet"] = upstream[c4]["result"]["fig_c_4.parquet"]
    parts = []
    for tid in spec.get("fig_c_5", []):
        u = upstream.get(tid, {})
        if u.get("status") == "ok" and "head_angles.parquet" in u["result"]:
            parts.append(read_parquet(u["result"]["head_angles.parquet"]))
    if parts:
        files["examples/fig_c_5.parquet"] = parquet(pd.concat(parts, ignore_index=True))
    return files
