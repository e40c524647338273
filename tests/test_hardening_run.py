"""`juggle run` on a small study with bad inputs, damaged caches, signals and refused commands (SPEC §8).

One clean run of a 2-subject, 1-session study with 20-s blocks is the reference;
every bad input is put into a copy of it (one recording per defect) and run
once, from a copy of the clean derivatives (only what changed is recomputed):
each bad recording, or a study-level problem row, is in recordings.csv naming
the file and the reason, the run exits 1, and every other recording's results
equal the clean run's.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from juggle_analysis.io import read_markers
from juggle_analysis.io.c3d import write_c3d
from juggle_analysis.io.ndi_tsv import write_ndi_tsv

sys.path.insert(0, str(Path(__file__).parent))
from conftest import shared_dir  # noqa: E402

JUGGLE = str(Path(sys.executable).with_name("juggle"))
SES = "sub-{s}/ses-1/sub-{s}_ses-1_task-juggle_run-{r:02d}"


def juggle(*args, env=None, timeout=900) -> subprocess.CompletedProcess:
    e = dict(os.environ, **(env or {}))
    return subprocess.run([JUGGLE, *map(str, args)], capture_output=True, text=True, timeout=timeout, env=e)


def tree_digest(d: Path) -> dict:
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        for p in sorted(d.rglob("*"))
    }


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    base = tmp_path_factory.mktemp("clean")
    study, deriv = base / "study", base / "deriv"
    r = juggle("synth", study, "--subjects", 2, "--sessions", 1, "--block-s", 20, "--seed", 0)
    assert r.returncode == 0, r.stderr
    r = juggle("run", study, "--out", deriv, "--no-progress")
    assert r.returncode == 0, r.stdout + r.stderr
    return study, deriv


def copy_clean(clean, dest: Path) -> tuple[Path, Path]:
    study, deriv = clean
    shutil.copytree(study, dest / "study", symlinks=True)
    shutil.copytree(deriv, dest / "deriv", symlinks=True)
    return dest / "study", dest / "deriv"


def cycles_without(deriv: Path, drop: set[tuple[str, int]]) -> pd.DataFrame:
    c = pd.read_parquet(deriv / "cycles.parquet")
    keep = ~pd.Series([(s, int(r)) in drop for s, r in zip(c["subject"], c["run"], strict=True)], index=c.index)
    return c[keep].sort_values(["subject", "run", "impact_index"]).reset_index(drop=True)


# ---------------------------------------------------------------------------- the bad inputs


def _sidecar(study, s, r) -> Path:
    return study / (SES.format(s=s, r=r) + ".json")


def _edit_json(path: Path, text_edit):
    path.write_text(text_edit(path.read_text()))


def _to_ndi(study, s, r) -> Path:
    n3d = study / (SES.format(s=s, r=r) + "_optotrak.n3d")
    labels = json.loads(_sidecar(study, s, r).read_text())["markers"]
    m = read_markers(n3d, labels)
    n3d.unlink()
    tsv = n3d.with_suffix(".tsv")
    write_ndi_tsv(tsv, m.labels, m.xyz, m.rate_hz)
    return tsv


def _to_c3d(study, s, r) -> Path:
    n3d = study / (SES.format(s=s, r=r) + "_optotrak.n3d")
    labels = json.loads(_sidecar(study, s, r).read_text())["markers"]
    m = read_markers(n3d, labels)
    n3d.unlink()
    c3d = n3d.with_suffix(".c3d")
    write_c3d(c3d, m.labels, m.xyz, m.rate_hz)
    return c3d


def _set_eye_cell(path: Path, line: int, col: int, token: str):
    lines = path.read_text().split("\n")
    cells = lines[line].split("\t")
    cells[col] = token
    lines[line] = "\t".join(cells)
    path.write_text("\n".join(lines))


def break_study(study: Path, outside: Path) -> dict[str, tuple[str, str]]:
    """One defect per recording; returns {stem: (file name the error must name, reason fragment)}."""
    bad = {}

    def stem(s, r):
        return Path(SES.format(s=s, r=r)).name

    # a subject folder that is a symlink (data on another disk) must be read like any other
    shutil.move(study / "sub-02", outside / "sub-02")
    (study / "sub-02").symlink_to(outside / "sub-02", target_is_directory=True)
    # run-01: a start_time with a UTC offset is valid ISO 8601 and must not change anything
    _edit_json(_sidecar(study, "01", 1), lambda t: t.replace('"2026-01-05T09:09:00"', '"2026-01-05T09:09:00+00:00"'))
    assert "+00:00" in _sidecar(study, "01", 1).read_text()
    p = _sidecar(study, "01", 2)
    _edit_json(p, lambda t: t.replace("{", '{"note": ' + "[" * 20000 + "]" * 20000 + ",", 1))
    bad[stem("01", 2)] = (p.name, "nested deeper")
    p = _sidecar(study, "01", 3)
    _edit_json(p, lambda t: t.replace("{", '{"note": ' + "7" * 5000 + ",", 1))
    bad[stem("01", 3)] = (p.name, "too long")
    p = _sidecar(study, "01", 4)
    p.unlink()
    os.mkfifo(p)
    bad[stem("01", 4)] = (p.name, "FIFO")
    p = study / (SES.format(s="01", r=5) + "_eye.tsv")
    p.unlink()
    p.symlink_to("/dev/zero")
    bad[stem("01", 5)] = (p.name, "character device")
    p = _to_ndi(study, "01", 6)
    p.write_text(p.read_text().rstrip("\n").rstrip("\t")[:-3])
    bad[stem("01", 6)] = (p.name, "row")
    p = study / (SES.format(s="01", r=7) + "_eye.tsv")
    _set_eye_cell(p, 30, 2, "inf")
    bad[stem("01", 7)] = (p.name, "not a finite number")
    p = _to_ndi(study, "01", 8)
    lines = p.read_text().split("\n")
    cells = lines[20].split("\t")
    cells[3] = "1e999"
    lines[20] = "\t".join(cells)
    p.write_text("\n".join(lines))
    bad[stem("01", 8)] = (p.name, "not a finite number")
    p = _sidecar(study, "01", 9)
    meta = json.loads(p.read_text())
    meta["eye_offset_s"] = 500.0
    p.write_text(json.dumps(meta, indent=2))
    bad[stem("01", 9)] = (p.name, "eye_offset_s 500")
    p = _to_c3d(study, "01", 10)
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])
    bad[stem("01", 10)] = (p.name, "truncated C3D file")
    p = study / (SES.format(s="02", r=1) + "_eye.tsv")
    _set_eye_cell(p, 40, 5, "-Infinity")
    bad[stem("02", 1)] = (p.name, "not a finite number")
    sample = None if shared_dir() is None else shared_dir() / "data" / "c3d" / "Eb015pi.c3d"
    if sample is not None and sample.is_file():  # two corruptions that crash or stall ezc3d (test_fuzz_corpus)
        for r, patches in ((2, [(792, 24), (1366, 252), (1626, 37)]), (3, [(572, 12), (597, 245)])):
            n3d = study / (SES.format(s="02", r=r) + "_optotrak.n3d")
            n3d.unlink()
            b = bytearray(sample.read_bytes())
            for off, v in patches:
                b[off] = v
            n3d.with_suffix(".c3d").write_bytes(bytes(b))
            bad[stem("02", r)] = (n3d.with_suffix(".c3d").name, "")
    # a study-level problem: participants.tsv with a duplicate column
    part = study / "participants.tsv"
    lines = part.read_text().split("\n")
    lines = [ln + ("\tage" if i == 0 else "\t25") if ln else ln for i, ln in enumerate(lines)]
    part.write_text("\n".join(lines))
    return bad


def test_bad_inputs_each_reported_others_unchanged(clean, tmp_path):
    study, deriv = copy_clean(clean, tmp_path)
    (tmp_path / "elsewhere").mkdir()
    bad = break_study(study, tmp_path / "elsewhere")
    before = tree_digest(tmp_path / "elsewhere") | tree_digest(study)
    t0 = time.monotonic()
    r = juggle("run", study, "--out", deriv, "--no-progress", env={"JUGGLE_READER_TIMEOUT_S": "10"}, timeout=900)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    assert time.monotonic() - t0 < 600
    rec = pd.read_csv(deriv / "recordings.csv", dtype=str, keep_default_na=False)
    by_stem = rec.set_index("stem")
    for stem, (fname, reason) in bad.items():
        row = by_stem.loc[stem]
        assert row["status"] == "failed", (stem, row.to_dict())
        assert fname in row["error"] and reason in row["error"], (stem, row["error"])
    problem = rec[rec["stem"].str.endswith("participants.tsv")]
    assert len(problem) == 1 and "duplicate column(s) ['age']" in problem["error"].iloc[0]
    others = rec[~rec["stem"].isin(bad) & ~rec["stem"].str.endswith("participants.tsv")]
    assert (others["status"] == "ok").all(), others[others["status"] != "ok"].to_dict("records")
    clean_rec = pd.read_csv(clean[1] / "recordings.csv", dtype=str, keep_default_na=False).set_index("stem")
    for _, row in others.iterrows():
        assert row.to_dict() == {"stem": row["stem"], **clean_rec.loc[row["stem"]].to_dict()}
    drop = {(stem[4:6], int(stem.rsplit("run-", 1)[1])) for stem in bad}
    pd.testing.assert_frame_equal(cycles_without(deriv, drop), cycles_without(clean[1], drop))
    assert (deriv / "calibration.csv").read_bytes() == (clean[1] / "calibration.csv").read_bytes()
    assert (deriv / "report.html").is_file()
    # raw data never written to (the FIFO and the symlink were not opened)
    assert tree_digest(tmp_path / "elsewhere") | tree_digest(study) == before


@pytest.mark.parametrize(
    "section,key,value", [("apparatus", "restitution", 5), ("design", "subjects", -3), ("apparatus", "tilt_deg", 95)]
)
def test_study_json_out_of_range_is_one_clear_error(clean, tmp_path, section, key, value):
    study = tmp_path / "study"
    shutil.copytree(clean[0], study)
    meta = json.loads((study / "study.json").read_text())
    meta[section][key] = value
    (study / "study.json").write_text(json.dumps(meta))
    r = juggle("run", study, "--out", tmp_path / "d", "--no-progress")
    assert r.returncode == 1
    assert f"study.json: study.json {section}.{key} is {value}, outside its range" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "d" / "cache").exists()


def test_cutoff_above_nyquist_refused_before_any_work(clean, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[filter]\narm_cutoff_hz = 150.0\neye_cutoff_hz = 120.0\n")
    for extra in (["--dry-run"], []):
        r = juggle("run", clean[0], "--out", tmp_path / "d", "--config", cfg, "--no-progress", *extra)
        assert r.returncode == 1
        msg = [ln for ln in r.stderr.splitlines() if "does not fit the study" in ln]
        assert len(msg) == 1, r.stderr
        assert "filter.arm_cutoff_hz = 150 Hz is not below 100 Hz" in msg[0]
        assert "filter.eye_cutoff_hz = 120 Hz is not below 100 Hz" in msg[0]
        assert not (tmp_path / "d" / "cache").exists()


def test_study_inside_the_cache_folder_is_refused_untouched(clean, tmp_path):
    study = tmp_path / "out" / "cache"
    shutil.copytree(clean[0], study)
    before = tree_digest(study)
    r = juggle("run", study, "--out", tmp_path / "out", "--no-progress")
    assert r.returncode == 1 and "where the run keeps its cache" in r.stderr
    assert tree_digest(study) == before  # no .lock, no file_hashes.json


def test_damaged_cache_entry_recomputed_and_named(clean, tmp_path):
    _, deriv = copy_clean(clean, tmp_path)
    study = clean[0]  # the same study path: the cache keys match, only the damaged entry is recomputed
    stem = Path(SES.format(s="01", r=3)).name
    damaged = deriv / "cache" / "recording" / stem / "files" / "cycles.parquet"
    damaged.write_bytes(b"")
    leftover = deriv / "cache" / "recording" / stem / "files" / ".cycles.parquet.x1y2.tmp"
    leftover.write_bytes(b"partial")  # what a killed run leaves
    r = juggle("run", study, "--out", deriv, "--dry-run")
    assert r.returncode == 0
    line = next(ln for ln in r.stdout.splitlines() if f"recording/{stem}" in ln)
    assert "cache entry damaged" in line and str(damaged) in line and "0 bytes" in line
    r = juggle("run", study, "--out", deriv, "--no-progress")
    assert r.returncode == 0, r.stdout + r.stderr
    assert (deriv / "cycles.parquet").read_bytes() == (clean[1] / "cycles.parquet").read_bytes()
    assert damaged.read_bytes() == (clean[1] / damaged.relative_to(deriv)).read_bytes()
    assert not leftover.exists()
    assert not list((deriv / "cache").rglob("*.tmp"))


def test_skip_recording_refused_outputs_kept(clean, tmp_path):
    _, deriv = copy_clean(clean, tmp_path)
    study = clean[0]
    before = tree_digest(deriv)
    r = juggle("run", study, "--out", deriv, "--skip", "recording", "--no-progress")
    assert r.returncode == 1 and "cannot skip ['recording']" in r.stderr
    after = tree_digest(deriv)
    after.pop("juggle_run.log"), before.pop("juggle_run.log")
    assert after == before
    r = juggle("run", study, "--out", deriv, "--skip", "report", "--no-progress")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "report:" not in r.stdout and "skipped: report" in r.stdout


# ---------------------------------------------------------------------------- signals


def _session_members(sid: int) -> list[str]:
    out = subprocess.run(["ps", "-e", "-o", "pid=,sid=,args="], capture_output=True, text=True).stdout
    return [ln for ln in out.splitlines() if ln.split() and int(ln.split()[1]) == sid]


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_killing_the_run_leaves_no_process(clean, tmp_path, sig):
    deriv = tmp_path / "d"
    p = subprocess.Popen(
        [JUGGLE, "run", str(clean[0]), "--out", str(deriv), "--no-progress", "--jobs", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        t0 = time.monotonic()
        log = deriv / "juggle_run.log"
        while time.monotonic() - t0 < 300:  # until the workers are busy with recordings
            if log.is_file() and "submit recording/" in log.read_text():
                break
            assert p.poll() is None
            time.sleep(0.2)
        assert len(_session_members(p.pid)) >= 3  # the run, its fork server and workers
        p.send_signal(sig)
        p.wait(timeout=60)
        deadline = time.monotonic() + 20
        while _session_members(p.pid) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert _session_members(p.pid) == []
        assert p.stdout.read() is not None  # nobody holds the caller's stdout any more: EOF
        assert p.returncode == (-signal.SIGKILL if sig == signal.SIGKILL else 128 + signal.SIGTERM)
    finally:
        for line in _session_members(p.pid):
            os.kill(int(line.split()[0]), signal.SIGKILL)
    # the next run cleans up after the killed one and completes
    r = juggle("run", clean[0], "--out", deriv, "--no-progress", "--skip", "report", "--skip", "examples")
    assert r.returncode == 0, r.stdout + r.stderr
    assert not list((deriv / "cache").rglob("*.tmp"))


# ---------------------------------------------------------------------------- juggle synth refusals


def test_synth_refuses_to_write_over_a_study_or_a_folder(clean, tmp_path):
    study = tmp_path / "study"
    shutil.copytree(clean[0], study)
    before = tree_digest(study)
    r = juggle("synth", study, "--subjects", 1, "--sessions", 1, "--block-s", 6)
    assert r.returncode == 1 and "is not empty" in r.stderr and "--force" in r.stderr
    assert tree_digest(study) == before
    other = tmp_path / "notes"
    other.mkdir()
    (other / "todo.txt").write_text("mine")
    r = juggle("synth", other, "--subjects", 1, "--sessions", 1, "--block-s", 6)
    assert r.returncode == 1 and "is not empty (todo.txt)" in r.stderr
    assert sorted(p.name for p in other.iterdir()) == ["todo.txt"]
    # --force replaces a synthetic study whole: no stale subject is left behind
    r = juggle("synth", study, "--subjects", 1, "--sessions", 1, "--block-s", 6, "--force")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in study.glob("sub-*")) == ["sub-01"]
    assert json.loads((study / "study.json").read_text())["design"]["subjects"] == 1
    real = tmp_path / "real"
    real.mkdir()
    (real / "study.json").write_text("{}")
    r = juggle("synth", real, "--force", "--subjects", 1, "--sessions", 1, "--block-s", 6)
    assert r.returncode == 1 and "not synthetic" in r.stderr
    assert (real / "study.json").read_text() == "{}"


@pytest.mark.parametrize(
    "args,config,message",
    [
        (["--jobs", "0"], None, "0 is not in the range x>=1"),
        (["--block-s", "1"], None, "design.block_s = 1 s is too short"),
        ([], "[population]\nbogus = 1\n", "population: unknown parameter 'bogus'"),
        ([], "[design]\nblock_s = -5.0\n", "design.block_s must be positive"),
    ],
)
def test_synth_refuses_bad_settings_before_writing(tmp_path, args, config, message):
    extra = []
    if config:
        (tmp_path / "c.toml").write_text(config)
        extra = ["--config", tmp_path / "c.toml"]
    r = juggle("synth", tmp_path / "new", "--subjects", 1, "--sessions", 1, *args, *extra)
    assert r.returncode == 2 and message in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "new").exists()


# ---------------------------------------------------------------------------- a pilot study


def test_pilot_statistic_that_cannot_be_computed_is_marked_and_reported(clean, tmp_path, monkeypatch):
    """A singular covariance (too few subjects) makes a test not computable: marked, the report still built."""
    import pingouin as pg
    from juggle.reports.build import build_report

    from juggle_analysis.stats import run as stats_run

    def singular(*a, **k):
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(pg, "rm_anova", singular)
    out = stats_run.run_all_stats(pd.read_parquet(clean[1] / "cycles.parquet"))
    rm = out["rm_anova"]
    assert len(rm) == 1 and rm["note"].iloc[0].startswith("not computable on this study (2 subjects): LinAlgError")
    assert np.isnan(rm["p"].iloc[0])
    assert len(out["friedman"]) > 0 and out["friedman"]["p"].notna().any()  # the others computed
    deriv = tmp_path / "deriv"
    shutil.copytree(clean[1], deriv, ignore=shutil.ignore_patterns("cache"))
    rm.to_csv(deriv / "stats" / "rm_anova.csv", index=False)
    html = Path(build_report(deriv, tmp_path / "report")).read_text()
    assert "not computable on this study (2 subjects)" in html
