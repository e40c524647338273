"""The study-level stages on a fabricated database: stats → report, and the explicit 'not available' errors."""

from __future__ import annotations

import pickle

import pandas as pd
import pytest

from pipelines import stages as S
from pipelines.config import load_config


@pytest.fixture(scope="module")
def fake_deriv(tmp_path_factory):
    fabricate = pytest.importorskip("reports.fabricate")
    d = tmp_path_factory.mktemp("deriv")
    fabricate.write_fake_deriv(d, n_subjects=3, sessions=1, cycles_per_recording=25)
    return d


FAST = {"stats.tukey_variables": [], "stats.mixed_model_variables": []}


def test_stats_stage_uses_the_configured_keys(fake_deriv):
    cfg = load_config(overrides=FAST)
    values = cfg.subset(S.STAGE_KEYS["stats"])
    assert set(values) == {k for k in cfg.values if k.startswith("stats.")}
    from juggle_analysis.stats import DEFAULT_CONFIG

    assert set(S.stats_config(values)) <= set(DEFAULT_CONFIG)  # every pipeline key is one run_all_stats knows
    up = {"database/study": {"status": "ok", "result": {"cycles.parquet": (fake_deriv / "cycles.parquet").read_bytes()}}}
    out = S.task_stats({"config": values}, up)
    tables = pickle.loads(out["_stats.pkl"])
    assert set(out) == {f"stats/{n}.csv" for n in tables} | {"_stats.pkl"}
    for name, df in tables.items():
        assert out[f"stats/{name}.csv"] == df.to_csv(index=False, lineterminator="\n").encode()

    # the report stage reuses these tables: break run_all_stats and the report still has them
    import juggle_analysis.stats as jst

    for rel, b in out.items():
        if not rel.startswith("_"):
            (fake_deriv / rel).parent.mkdir(parents=True, exist_ok=True)
            (fake_deriv / rel).write_bytes(b)
    orig = jst.run_all_stats
    jst.run_all_stats = lambda *a, **k: (_ for _ in ()).throw(AssertionError("recomputed"))
    try:
        rep = S.task_report({"deriv": str(fake_deriv), "config": values}, {"stats/study": {"status": "ok", "result": out}})
    finally:
        jst.run_all_stats = orig
    assert "report.html" in rep and not any(k.startswith("stats/") for k in rep)
    assert "recomputed" not in rep["report.html"].decode()
    assert any(k.startswith("figures/") for k in rep) and "tables/table_8_1.csv" in rep


def test_missing_analysis_is_an_explicit_error(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "juggle_analysis.recording", None)  # import raises ImportError
    spec = {"subject": "01", "session": "1", "task": "juggle", "run": 1, "acq": None, "pattern": None,
            "stem": "sub-01_ses-1_task-juggle_run-01", "paths": {}, "sidecar": {}, "errors": []}
    with pytest.raises(S.StageUnavailable, match="per-recording analysis is not available yet"):
        S.task_recording({"recording": spec, "session_task": "session/x", "config": {}}, {})
    from pipelines.runner import execute_task

    res = execute_task(S.task_recording, {"recording": spec, "session_task": "session/x", "config": {}}, {})
    assert res["status"] == "failed" and "StageUnavailable" in res["error"]


def test_database_stage_lists_failures_and_concatenates():
    def pq(df):
        import io

        b = io.BytesIO()
        df.to_parquet(b, index=False)
        return b.getvalue()

    cyc = pd.DataFrame({"subject": "01", "session": "1", "run": 1, "impact_time_s": [1.0, 1.4], "selected": [True, False]})
    imp = pd.DataFrame({"subject": "01", "session": "1", "run": 1, "time_s": [1.0, 1.4]})
    up = {"recording/a": {"status": "ok", "result": {"cycles.parquet": pq(cyc), "impacts.parquet": pq(imp)},
                          "summary": {"n_impacts": 2, "n_cycles": 2, "n_selected": 1}},
          "recording/b": {"status": "failed", "error": "RecordingFormatError: x.n3d: truncated", "summary": {}},
          "session/s": {"status": "ok", "result": {}, "summary": {}}}
    spec = {"units": {"recording/a": {"subject": "01", "session": "1", "run": 1, "task": "juggle"},
                      "recording/b": {"subject": "01", "session": "1", "run": 2, "task": "juggle"},
                      "session/s": {"subject": "01", "session": "1", "run": 0, "task": "session"}},
            "problems": [{"file": "junk.txt", "error": "junk.txt: file name does not parse"}],
            "tables": [{"subject": "01", "session": "1", "run": 1, "stem": "t", "session_task": "session/s"}]}
    files, summ = S.task_database(spec, up)
    import io

    rec = pd.read_csv(io.BytesIO(files["recordings.csv"]), dtype={"subject": str, "session": str})
    rec = rec.set_index("stem")
    assert rec.loc["a", "status"] == "ok" and rec.loc["a", "n_selected"] == 1
    assert rec.loc["b", "status"] == "failed" and "truncated" in rec.loc["b", "error"]
    assert rec.loc["junk.txt", "status"] == "failed" and rec.loc["t", "status"] == "ok"
    assert "s" not in rec.index  # a session that worked is not a row
    assert len(pd.read_parquet(io.BytesIO(files["cycles.parquet"]))) == 2
    assert summ == {"n_ok": 2, "n_failed": 2}
