"""The study-level steps on a fabricated database: stats → report, database; the steps' declarations."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from juggle.pipelines import steps as S
from juggle.pipelines.config import load_config
from juggle.pipelines.steps import database, report
from juggle.pipelines.steps._common import stats_config


@pytest.fixture(scope="module")
def fake_deriv(tmp_path_factory):
    from fabricate import write_fake_deriv

    d = tmp_path_factory.mktemp("deriv")
    write_fake_deriv(d, n_subjects=3, sessions=1, cycles_per_recording=25, stats=False)
    return d


FAST = {"stats.tukey_variables": [], "stats.mixed_model_variables": []}


def test_stats_stage_keys_are_run_all_stats_keys():
    cfg = load_config(overrides=FAST)
    values = cfg.subset(S.STEP_KEYS["stats"])
    assert set(values) == {k for k in cfg.values if k.startswith("stats.")}
    import juggle_analysis.stats as st

    assert set(stats_config(values)) <= set(st.DEFAULT_CONFIG)  # every pipeline key is one run_all_stats knows
    merged = st.make_config(stats_config(load_config().subset(S.STEP_KEYS["stats"])))
    for k, v in stats_config(load_config().subset(S.STEP_KEYS["stats"])).items():
        assert st.DEFAULT_CONFIG[k] == v == merged[k], k  # chapter8.toml carries the stats defaults


def test_report_reads_the_stats_tables_and_records_the_run(fake_deriv, monkeypatch):
    """The report stage hands build_report the stats stage's CSVs (parsed as juggle report parses
    DERIV/stats), the whole configuration as TOML and the provenance; it recomputes nothing."""
    import hashlib
    import json
    import tomllib

    import juggle.reports.build as rb

    seen = {}

    def fake_build_report(deriv_dir, out_dir=None, *, stats=None, config=None, provenance=None):
        seen.update(stats=stats, config=config, provenance=provenance)
        (Path(out_dir) / "report.html").write_text("<html></html>")

    monkeypatch.setattr("juggle.reports.build_report", fake_build_report)
    csv = b"test,level,statistic,mode,subject\nbehaviour mode,subject_means,0.9,synchronised,01\n"
    cfg = load_config(overrides={"stats.ci_level": 0.8}).subset(S.STEP_KEYS["report"])
    assert set(cfg) == set(load_config().values)  # the report records every key
    out = report.run(
        {"deriv": str(fake_deriv), "config": cfg, "study": {"name": "demo", "path": "/data/demo"}},
        {"stats/study": {"status": "ok", "result": {"stats/modes.csv": csv}}},
    )
    assert set(out) == {"report.html"}
    assert set(seen["stats"]) == {"modes"} and seen["stats"]["modes"]["subject"].tolist() == ["01"]
    values = tomllib.loads(seen["config"])
    assert values["stats"]["ci_level"] == 0.8 and set(values) == {k.split(".")[0] for k in cfg}
    prov = json.loads(seen["provenance"])
    assert prov["study"] == {"name": "demo", "path": "/data/demo"}
    assert prov["config_sha256"] == hashlib.sha256(seen["config"].encode()).hexdigest()
    assert rb.build_report is not fake_build_report


def test_every_step_declares_its_keys_code_tasks_and_run():
    """The pipeline is the tuple of step modules; each names its config keys, code, tasks and run."""
    import importlib

    from juggle.pipelines.config import SCHEMA

    assert S.STEP_ORDER == [
        "session", "calibration", "validation", "recording", "database", "examples", "stats", "report"
    ]  # fmt: skip
    sections = set(SCHEMA)
    for step in S.STEPS:
        assert step.NAME == step.__name__.rsplit(".", 1)[1]
        assert callable(step.tasks) and callable(step.run)
        for k in step.CONFIG_KEYS:
            sec, key = k.split(".", 1)
            assert sec in sections and (key == "*" or key in SCHEMA[sec]), (step.NAME, k)
        for m in step.CODE:
            importlib.import_module(m)  # a module that does not exist would version nothing
        assert step.__name__ in step.CODE  # editing the step recomputes it


def test_database_stage_lists_failures_and_concatenates():
    def pq(df):
        import io

        b = io.BytesIO()
        df.to_parquet(b, index=False)
        return b.getvalue()

    cyc = pd.DataFrame(
        {"subject": "01", "session": "1", "run": 1, "impact_time_s": [1.0, 1.4], "selected": [True, False]}
    )
    imp = pd.DataFrame({"subject": "01", "session": "1", "run": 1, "time_s": [1.0, 1.4]})
    up = {
        "recording/a": {
            "status": "ok",
            "result": {"cycles.parquet": pq(cyc), "impacts.parquet": pq(imp)},
            "summary": {"n_impacts": 2, "n_cycles": 2, "n_selected": 1},
        },
        "recording/b": {"status": "failed", "error": "RecordingFormatError: x.n3d: truncated", "summary": {}},
        "session/s": {"status": "ok", "result": {}, "summary": {}},
    }
    spec = {
        "units": {
            "recording/a": {"subject": "01", "session": "1", "run": 1, "task": "juggle"},
            "recording/b": {"subject": "01", "session": "1", "run": 2, "task": "juggle"},
            "session/s": {"subject": "01", "session": "1", "run": 0, "task": "session"},
        },
        "problems": [{"file": "junk.txt", "error": "junk.txt: file name does not parse"}],
        "tables": [{"subject": "01", "session": "1", "run": 1, "stem": "t", "session_task": "session/s"}],
    }
    files, summ = database.run(spec, up)
    import io

    rec = pd.read_csv(io.BytesIO(files["recordings.csv"]), dtype={"subject": str, "session": str})
    rec = rec.set_index("stem")
    assert rec.loc["a", "status"] == "ok" and rec.loc["a", "n_selected"] == 1
    assert rec.loc["b", "status"] == "failed" and "truncated" in rec.loc["b", "error"]
    assert rec.loc["junk.txt", "status"] == "failed" and rec.loc["t", "status"] == "ok"
    assert "s" not in rec.index  # a session that worked is not a row
    assert len(pd.read_parquet(io.BytesIO(files["cycles.parquet"]))) == 2
    assert summ == {"n_ok": 2, "n_failed": 2}
