"""The generic runner on toy stages: cache invalidation, executors, failures, resume, read-only inputs."""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import pandas as pd
import pytest
from juggle.pipelines.cache import atomic_write_bytes
from juggle.pipelines.executors import DaskExecutor, LocalProcessExecutor, SerialExecutor
from juggle.pipelines.runner import Runner, Task

# ----------------------------------------------------------------------------- toy stages
# top-level so that worker processes can import them (they are test doubles for the
# generic runner only; the shipped pipeline never uses them)


def toy_session(spec, upstream):
    """'table transform': the scale factor read from the session's table file."""
    scale = float(Path(spec["table"]).read_text().strip()) * spec["cfg"]["toy.gain"]
    return {"scale.json": json.dumps({"scale": scale}).encode()}


def toy_recording(spec, upstream):
    """'per recording': parse numbers, scale them, return a parquet table."""
    text = Path(spec["path"]).read_text()
    if "CORRUPT" in text:
        raise ValueError(f"{spec['path']}: corrupt recording")
    sess = next(v for k, v in upstream.items() if k.startswith("session/"))
    scale = json.loads(sess["result"]["scale.json"])["scale"]
    vals = [float(x) for x in text.split()]
    df = pd.DataFrame(
        {"stem": spec["stem"], "i": range(len(vals)), "value": [v * scale + spec["cfg"]["toy.offset"] for v in vals]}
    )
    buf = io.BytesIO()
    df.to_parquet(buf, index=False)
    return {"rows.parquet": buf.getvalue()}, {"n": len(vals)}


def toy_database(spec, upstream):
    frames, rows = [], []
    for tid in sorted(upstream):
        u = upstream[tid]
        if not tid.startswith("recording/"):
            continue
        if u["status"] == "ok":
            frames.append(pd.read_parquet(io.BytesIO(u["result"]["rows.parquet"])))
            rows.append({"recording": tid.split("/", 1)[1], "status": "ok", "error": ""})
        else:
            rows.append({"recording": tid.split("/", 1)[1], "status": "failed", "error": u["error"]})
    db = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    buf = io.BytesIO()
    db.to_parquet(buf, index=False)
    return {"all.parquet": buf.getvalue(), "recordings.csv": pd.DataFrame(rows).to_csv(index=False).encode()}


def toy_stats(spec, upstream):
    db = pd.read_parquet(io.BytesIO(upstream["database/study"]["result"]["all.parquet"]))
    q = spec["cfg"]["toy.quantile"]
    return {
        "stats/summary.csv": pd.DataFrame({"mean": [db["value"].mean()], "q": [db["value"].quantile(q)]})
        .to_csv(index=False)
        .encode()
    }


def make_study(root: Path, n_sessions=2, n_rec=3, corrupt=None):
    for s in range(n_sessions):
        d = root / f"ses-{s}"
        d.mkdir(parents=True, exist_ok=True)
        (d / "table.txt").write_text(f"{s + 1}\n")
        for r in range(n_rec):
            txt = " ".join(str(s * 100 + r * 10 + k) for k in range(50))
            if corrupt == (s, r):
                txt = "CORRUPT"
            (d / f"rec-{r}.txt").write_text(txt)
    return root


def toy_tasks(root: Path, cfg: dict) -> list[Task]:
    tasks, rec_ids = [], []
    for d in sorted(root.glob("ses-*")):
        sid = f"session/{d.name}"
        tasks.append(
            Task(
                "session",
                d.name,
                toy_session,
                spec={"table": str(d / "table.txt"), "cfg": {"toy.gain": cfg["toy.gain"]}},
                inputs=[d / "table.txt"],
                config={"toy.gain": cfg["toy.gain"]},
                code=["juggle.pipelines.runner"],
                remote=True,
            )
        )
        for f in sorted(d.glob("rec-*.txt")):
            unit = f"{d.name}_{f.stem}"
            c = {"toy.offset": cfg["toy.offset"]}
            tasks.append(
                Task(
                    "recording",
                    unit,
                    toy_recording,
                    spec={"path": str(f), "stem": unit, "cfg": c},
                    inputs=[f],
                    config=c,
                    code=["juggle.pipelines.runner"],
                    deps=[sid],
                    remote=True,
                )
            )
            rec_ids.append(f"recording/{unit}")
    tasks.append(Task("database", "study", toy_database, deps=rec_ids, required=[], publish=True))
    c = {"toy.quantile": cfg["toy.quantile"]}
    tasks.append(Task("stats", "study", toy_stats, spec={"cfg": c}, config=c, deps=["database/study"], publish=True))
    return tasks


CFG = {"toy.gain": 2.0, "toy.offset": 1.0, "toy.quantile": 0.5}


def run(root, deriv, cfg=CFG, executor=None, **kw):
    r = Runner(toy_tasks(root, cfg), deriv, protect=[root], progress=False, **kw)
    summ = r.run(executor or SerialExecutor())
    return r, summ


def computed(r):
    return sorted(st.task.id for st in r.states.values() if st.status != "cached")


def tree_digest(d: Path, skip=("cache",)) -> dict:
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(d.rglob("*"))
        if p.is_file() and p.relative_to(d).parts[0] not in skip
    }


# ----------------------------------------------------------------------------- tests


def test_cache_unchanged_file_changed_config_changed(tmp_path):
    root = make_study(tmp_path / "study")
    deriv = tmp_path / "deriv"
    r, s = run(root, deriv)
    assert s["n_computed"] == s["n_tasks"] == 2 + 6 + 2
    first = tree_digest(deriv)

    # unchanged: nothing recomputed
    r, s = run(root, deriv)
    assert s["n_computed"] == 0 and computed(r) == []
    assert tree_digest(deriv) == first

    # one raw file changed: that recording and the study stages only
    f = root / "ses-1" / "rec-2.txt"
    f.write_text(f.read_text() + " 7")
    r, s = run(root, deriv)
    assert computed(r) == ["database/study", "recording/ses-1_rec-2", "stats/study"]
    assert "input changed: rec-2.txt" in r.states["recording/ses-1_rec-2"].reason

    # one config value changed: only the stage that uses it
    r, s = run(root, deriv, cfg={**CFG, "toy.quantile": 0.9})
    assert computed(r) == ["stats/study"]
    assert "config toy.quantile: 0.5 → 0.9" in r.states["stats/study"].reason
    # a value used by every recording: recordings + downstream, not sessions
    r, s = run(root, deriv, cfg={**CFG, "toy.quantile": 0.9, "toy.offset": 3.0})
    assert [t for t in computed(r) if t.startswith("session")] == []
    assert len([t for t in computed(r) if t.startswith("recording")]) == 6


def test_dry_run_lists_what_and_why(tmp_path):
    root = make_study(tmp_path / "study")
    deriv = tmp_path / "deriv"
    run(root, deriv)
    (root / "ses-0" / "table.txt").write_text("5\n")
    r = Runner(toy_tasks(root, CFG), deriv, protect=[root], progress=False)
    plan = r.plan()
    todo = {st.task.id: st.reason for st in plan if st.status == "pending"}
    assert set(todo) == {
        "session/ses-0",
        "recording/ses-0_rec-0",
        "recording/ses-0_rec-1",
        "recording/ses-0_rec-2",
        "database/study",
        "stats/study",
    }
    assert todo["session/ses-0"].startswith("input changed")
    assert todo["recording/ses-0_rec-0"].startswith("upstream changed: session/ses-0")
    # planning wrote nothing but the hash memo
    m = json.loads((deriv / "cache" / "session" / "ses-0" / "manifest.json").read_text())
    assert m["inputs"][str(root / "ses-0" / "table.txt")] == hashlib.sha256(b"1\n").hexdigest()  # still the old entry
    r2, s = run(root, deriv)
    assert s["n_computed"] == 6


def test_local_processes_and_dask_identical(tmp_path):
    distributed = pytest.importorskip("distributed")
    root = make_study(tmp_path / "study")
    outs = {}
    ser, _ = run(root, tmp_path / "serial")
    outs["serial"] = tree_digest(tmp_path / "serial")
    ex = LocalProcessExecutor(2)
    try:
        run(root, tmp_path / "local", executor=ex)
    finally:
        ex.close()
    outs["local"] = tree_digest(tmp_path / "local")
    import sys

    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        ex = DaskExecutor(cluster.scheduler_address)
        try:
            r, s = run(root, tmp_path / "dask", executor=ex)
        finally:
            ex.close()
    cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    outs["dask"] = tree_digest(tmp_path / "dask")
    assert outs["serial"] == outs["local"] == outs["dask"]
    assert set(outs["serial"]) == {"all.parquet", "recordings.csv", "stats/summary.csv"}
    # cache entries identical too
    c = {k: tree_digest(tmp_path / k / "cache", skip=("file_hashes.json",)) for k in outs}
    strip = lambda d: {k: v for k, v in d.items() if not k.endswith("manifest.json")}  # noqa: E731
    assert strip(c["serial"]) == strip(c["local"]) == strip(c["dask"])


def test_corrupted_recording_among_good_ones(tmp_path):
    root = make_study(tmp_path / "study", corrupt=(1, 1))
    deriv = tmp_path / "deriv"
    ex = LocalProcessExecutor(2)
    try:
        r, s = run(root, deriv, executor=ex)
    finally:
        ex.close()
    assert [st.task.id for st in s["failed"]] == ["recording/ses-1_rec-1"]
    rec = pd.read_csv(deriv / "recordings.csv")
    assert (rec["status"] == "ok").sum() == 5
    bad = rec[rec["status"] == "failed"].iloc[0]
    assert bad["recording"] == "ses-1_rec-1" and "corrupt recording" in bad["error"]
    assert len(pd.read_parquet(deriv / "all.parquet")) == 5 * 50
    # an unchanged re-run does not retry the (cached) failure but still reports it
    r, s = run(root, deriv)
    assert s["n_computed"] == 0 and len(s["failed"]) == 1
    # fixing the file recomputes it and the study stages
    (root / "ses-1" / "rec-1.txt").write_text(" ".join(str(k) for k in range(50)))
    r, s = run(root, deriv)
    assert s["failed"] == [] and "recording/ses-1_rec-1" in computed(r)
    assert len(pd.read_parquet(deriv / "all.parquet")) == 6 * 50


class Interrupt(BaseException):
    pass


def test_interrupted_run_resumes(tmp_path, monkeypatch):
    root = make_study(tmp_path / "study")
    deriv = tmp_path / "deriv"
    clean = tmp_path / "clean"
    run(root, clean)
    n = {"k": 0}
    import juggle.pipelines.cache as C
    import juggle.pipelines.runner as R

    import juggle_analysis.io.files as F

    real = C.atomic_write_bytes

    def flaky(path, data, durable=True):
        n["k"] += 1
        if n["k"] == 7:  # die in the middle of writing the 7th file
            Path(str(path) + ".partial").write_bytes(data[: len(data) // 2])
            raise Interrupt()
        real(path, data, durable)

    for mod in (F, C, R):  # the writer, cache entries (cache), published files (runner)
        monkeypatch.setattr(mod, "atomic_write_bytes", flaky)
    with pytest.raises(Interrupt):
        run(root, deriv)
    for mod in (F, C, R):
        monkeypatch.setattr(mod, "atomic_write_bytes", real)
    done_before = [m.parent.name for m in (deriv / "cache").rglob("manifest.json")]
    assert 0 < len(done_before) < 10
    assert not (deriv / "all.parquet").exists()
    r, s = run(root, deriv)
    assert s["n_computed"] == 10 - len(done_before)
    a, b = tree_digest(deriv), tree_digest(clean)
    assert {k: v for k, v in a.items() if not k.endswith(".partial")} == b


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    p = tmp_path / "x.bin"
    atomic_write_bytes(p, b"old")

    with pytest.raises(TypeError):
        atomic_write_bytes(p, object())  # type: ignore[arg-type]
    assert p.read_bytes() == b"old"
    assert [q.name for q in tmp_path.iterdir()] == ["x.bin"]


def test_study_never_written_and_checksums_unchanged(tmp_path):
    root = make_study(tmp_path / "study")
    before = tree_digest(root, skip=())
    mtimes = {p: p.stat().st_mtime_ns for p in root.rglob("*")}
    run(root, tmp_path / "deriv")
    assert tree_digest(root, skip=()) == before
    assert {p: p.stat().st_mtime_ns for p in root.rglob("*")} == mtimes
    with pytest.raises(ValueError, match="read-only"):
        Runner(toy_tasks(root, CFG), root / "derivatives", protect=[root])


def toy_publish(spec, upstream):
    return {f"out/{name}.txt": name.encode() for name in spec["names"]}


def test_published_files_follow_the_result(tmp_path):
    deriv = tmp_path / "d"
    for names in (["a", "b"], ["a"], ["a", "c"]):
        Runner([Task("pub", "study", toy_publish, spec={"names": names}, publish=True)], deriv, progress=False).run()
        assert sorted(p.name for p in (deriv / "out").iterdir()) == [f"{n}.txt" for n in names]


def test_two_runs_on_one_deriv_are_refused(tmp_path):
    import fcntl

    root = make_study(tmp_path / "study", n_sessions=1, n_rec=1)
    (tmp_path / "deriv" / "cache").mkdir(parents=True)
    with open(tmp_path / "deriv" / "cache" / ".lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(RuntimeError, match="another `juggle run`"):
            run(root, tmp_path / "deriv")
    run(root, tmp_path / "deriv")  # released: fine
