"""The real pipeline on tiny synthetic studies: cache invalidation, executors, failures, resume, demo."""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner
from juggle.pipelines.cli import main  # noqa: E402
from juggle.pipelines.config import load_config  # noqa: E402
from juggle.pipelines.executors import DaskExecutor, LocalProcessExecutor, SerialExecutor  # noqa: E402
from juggle.pipelines.pipeline import WORKER_CODE, build_pipeline  # noqa: E402
from juggle.pipelines.runner import Runner  # noqa: E402

STUDY_STAGES = {"stats", "report"}  # slow study-level stages, left out where a test does not need them


def digest(d: Path, skip=("cache", "juggle_run.log", "validation.csv")) -> dict:
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(d.rglob("*"))
        if p.is_file() and p.relative_to(d).parts[0] not in skip
    }


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    root = tmp_path_factory.mktemp("s") / "study"
    r = CliRunner().invoke(
        main, ["synth", str(root), "--subjects", "1", "--sessions", "1", "--block-s", "6", "--seed", "3"]
    )
    assert r.exit_code == 0, r.output
    return root


def copy_study(study, dest) -> Path:
    shutil.copytree(study, dest)
    return dest


def runner_for(study, deriv, overrides=None, skip=STUDY_STAGES, **kw):
    pipe = build_pipeline(study, deriv, load_config(overrides=overrides))
    pipe.tasks = [t for t in pipe.tasks if t.stage not in skip]
    return Runner(pipe.tasks, deriv, protect=[study], progress=False, **kw)


def computed(r):
    return sorted(st.task.id for st in r.states.values() if st.status != "cached")


def test_cache_unchanged_touched_changed_file_and_config(study, tmp_path):
    root = copy_study(study, tmp_path / "study")
    deriv = tmp_path / "deriv"
    r = runner_for(root, deriv)
    s = r.run(SerialExecutor())
    assert s["failed"] == [], [(f.task.id, f.error) for f in s["failed"]]
    n_rec = sum(1 for t in r.states if t.startswith("recording/"))
    assert n_rec == 12
    first = digest(deriv)
    # unchanged → nothing
    r = runner_for(root, deriv)
    assert r.run(SerialExecutor())["n_computed"] == 0
    # touched (new mtime, same bytes) → re-hashed, nothing recomputed: the key is the content
    ev = root / "sub-01" / "ses-1" / "sub-01_ses-1_task-juggle_run-05_events.tsv"
    ev.write_bytes(ev.read_bytes())
    r = runner_for(root, deriv)
    assert r.run(SerialExecutor())["n_computed"] == 0
    # one raw file changed → that recording + the study stages that depend on it
    lines = ev.read_text().splitlines(keepends=True)
    ev.write_text("".join(lines[:-1]))  # drop the last beep
    r = runner_for(root, deriv)
    r.run(SerialExecutor())
    assert computed(r) == ["database/study", "recording/sub-01_ses-1_task-juggle_run-05"]
    assert r.states["recording/sub-01_ses-1_task-juggle_run-05"].reason.startswith(
        "input changed: sub-01_ses-1_task-juggle_run-05_events.tsv"
    )
    # a selection value: recordings and the database, not the session
    r = runner_for(root, deriv, overrides={"selection.min_run": 5})
    r.run(SerialExecutor())
    c = computed(r)
    assert "session/sub-01_ses-1" not in c and len([x for x in c if x.startswith("recording/")]) == 12
    # a stats value: only the stats (and report) stages, and the derivatives' description
    # (dataset_description.json records the digest of the whole configuration)
    fast = {"selection.min_run": 5, "stats.tukey_variables": [], "stats.mixed_model_variables": []}
    runner_for(root, deriv, overrides=fast, skip={"report"}).run(SerialExecutor())
    r = runner_for(root, deriv, overrides={**fast, "stats.alpha": 0.01}, skip={"report"})
    plan = {st.task.id: st for st in r.plan()}
    assert [t for t, st in plan.items() if st.status != "cached"] == ["database/description", "stats/study"]
    assert "config stats.alpha: 0.05 → 0.01" in plan["stats/study"].reason
    assert set(first) <= set(digest(deriv))


def test_local_processes_and_dask_give_identical_outputs(study, tmp_path):
    distributed = pytest.importorskip("distributed")
    ex = LocalProcessExecutor(2)
    try:
        s1 = runner_for(study, tmp_path / "local").run(ex)
    finally:
        ex.close()
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None) as cl:
        ex = DaskExecutor(cl.scheduler_address, check_code=WORKER_CODE)
        try:
            s2 = runner_for(study, tmp_path / "dask").run(ex)
        finally:
            ex.close()
    assert s1["failed"] == [] and s2["failed"] == []
    a, b = digest(tmp_path / "local"), digest(tmp_path / "dask")
    assert a == b and {"cycles.parquet", "impacts.parquet", "recordings.csv"} <= set(a)


def test_corrupted_recording_among_good_ones_and_resume(study, tmp_path):
    root = copy_study(study, tmp_path / "study")
    bad = root / "sub-01" / "ses-1" / "sub-01_ses-1_task-juggle_run-03_optotrak.n3d"
    bad.write_bytes(bad.read_bytes()[: 256 + 1000])  # truncated data block
    before = digest(root, skip=())
    deriv = tmp_path / "deriv"
    r = CliRunner().invoke(
        main,
        ["run", str(root), "--out", str(deriv), "--jobs", "2", "--no-progress", "--skip", "stats", "--skip", "report"],
    )
    assert r.exit_code == 1, r.output
    assert "sub-01_ses-1_task-juggle_run-03" in r.output
    rec = pd.read_csv(deriv / "recordings.csv", dtype={"subject": str, "session": str}).set_index("stem")
    failed = rec[rec["status"] == "failed"]
    assert list(failed.index) == ["sub-01_ses-1_task-juggle_run-03"]
    assert "run-03_optotrak.n3d" in failed.iloc[0]["error"]
    assert (rec.loc[rec["task"] == "juggle", "status"] == "ok").sum() == 11
    cyc = pd.read_parquet(deriv / "cycles.parquet")
    assert 3 not in set(cyc["run"]) and len(set(cyc["run"])) == 11
    assert digest(root, skip=()) == before  # STUDY untouched (checksums)
    # interrupted run: drop some cache entries and a published file as a crash would leave them
    for m in list((deriv / "cache" / "recording").glob("*run-0[57]*/manifest.json")):
        m.unlink()
    (deriv / "cycles.parquet").unlink()
    r2 = CliRunner().invoke(
        main,
        ["run", str(root), "--out", str(deriv), "--jobs", "1", "--no-progress", "--skip", "stats", "--skip", "report"],
    )
    assert r2.exit_code == 1
    assert re.search(r"recording\s+2 computed\s+10 cached", r2.output), r2.output
    assert pd.read_parquet(deriv / "cycles.parquet").equals(cyc)


def _fast_stats(tmp_path) -> Path:
    p = tmp_path / "fast.toml"
    p.write_text("[stats]\ntukey_variables = []\nmixed_model_variables = []\n")
    return p


def test_demo_end_to_end_tiny(tmp_path):
    out = tmp_path / "demo"
    r = CliRunner().invoke(
        main,
        [
            "demo",
            "--out",
            str(out),
            "--subjects",
            "3",
            "--block-s",
            "5",
            "--no-progress",
            "--jobs",
            "2",
            "--config",
            str(_fast_stats(tmp_path)),
        ],
    )
    assert "report: " in r.output and "verdict:" in r.output, r.output
    deriv = out / "derivatives"
    assert (deriv / "report.html").is_file() and (deriv / "validation.csv").is_file()
    assert (deriv / "cycles.parquet").is_file() and list((deriv / "stats").glob("*.csv"))
    # stats/*.csv are the stats stage's tables (the report reads them, never rewrites them)
    cached = deriv / "cache" / "stats" / "study" / "files" / "stats"
    names = sorted(p.name for p in cached.glob("*.csv"))
    assert names and names == sorted(p.name for p in (deriv / "stats").glob("*.csv"))
    for name in names:
        assert (deriv / "stats" / name).read_bytes() == (cached / name).read_bytes()
    rep_files = deriv / "cache" / "report" / "study" / "files"
    assert (rep_files / "report.html").is_file() and not (rep_files / "stats").exists()
    assert (deriv / "config.toml").is_file() and (deriv / "provenance.json").is_file()
    val = pd.read_csv(deriv / "validation.csv")
    assert r.exit_code == (0 if val["pass"].all() else 1)
    assert ("verdict: PASS" in r.output) == bool(val["pass"].all())
    # a second demo reuses the study and the cache
    r2 = CliRunner().invoke(
        main,
        [
            "demo",
            "--out",
            str(out),
            "--subjects",
            "3",
            "--block-s",
            "5",
            "--no-progress",
            "--config",
            str(_fast_stats(tmp_path)),
        ],
    )
    assert "reused (same settings)" in r2.output and "nothing to recompute" in r2.output
