"""`juggle bids`: the study as a BIDS dataset (motion + eye-tracking physio + events), and back in.

Independent checks: the motion and physio files are read here with pandas (exact float parsing)
and gzip, not with the module's readers; the official validator (bids-validator-deno) and pybids
judge the layout.
"""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

pytest.importorskip("juggle.synthetic.cli")

from juggle.pipelines.cli import main  # noqa: E402

from juggle_analysis.io import RecordingFormatError, scan_study  # noqa: E402
from juggle_analysis.io.bids import export_bids  # noqa: E402

DESIGN = """
[design]
blocks_ms = [400, 800]
calibrations_per_session = 1
validation_protocol = true
"""


def tree_digest(root: Path) -> dict:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in root.rglob("*") if p.is_file()
    }


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("bids")
    cfg = d / "design.toml"
    cfg.write_text(DESIGN)
    root = d / "study"
    args = ["synth", str(root), "--subjects", "2", "--sessions", "1", "--block-s", "6", "--seed", "5"]
    r = CliRunner().invoke(main, args + ["--config", str(cfg)])
    assert r.exit_code == 0, r.output
    return root


@pytest.fixture(scope="module")
def exported(study, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bids-out") / "bids"
    before = tree_digest(study)
    r = CliRunner().invoke(main, ["bids", str(study), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert tree_digest(study) == before, "juggle bids wrote into STUDY"
    return out


def parse_cells(text: str) -> np.ndarray:
    """A headerless numeric TSV, each cell through Python's float() (correctly rounded), n/a = NaN."""
    rows = [line.split("\t") for line in text.splitlines()]
    return np.array([[np.nan if c == "n/a" else float(c) for c in row] for row in rows], dtype=np.float64)


def motion_dir(root: Path, sub: str, ses: str) -> Path:
    return root / f"sub-{sub}" / f"ses-{ses}" / "motion"


def test_layout_and_sidecars(study, exported):
    dd = json.loads((exported / "dataset_description.json").read_text())
    assert dd["DatasetType"] == "raw" and dd["BIDSVersion"].startswith("1.1")
    meta = json.loads((study / "study.json").read_text())
    assert dd["JuggleAnalysis"]["study"] == meta  # apparatus and design, verbatim
    assert (exported / "README.md").is_file()
    parts = pd.read_csv(exported / "participants.tsv", sep="\t", dtype=str)
    assert list(parts["participant_id"]) == ["sub-01", "sub-02"]
    assert set(json.loads((exported / "participants.json").read_text())) >= {"sex", "age", "handedness"}
    md = motion_dir(exported, "01", "1")
    mj = json.loads((md / "sub-01_ses-1_task-juggle_tracksys-optotrak_run-01_motion.json").read_text())
    src = json.loads((study / "sub-01" / "ses-1" / "sub-01_ses-1_task-juggle_run-01.json").read_text())
    assert mj["SamplingFrequency"] == src["optotrak_rate_hz"]
    assert mj["Manufacturer"] == "Northern Digital Inc." and "Optotrak" in mj["TrackingSystemName"]
    assert mj["MissingValues"] == "n/a" and mj["POSChannelCount"] == 3 * len(src["markers"])
    assert mj["JuggleAnalysis"]["sidecar"] == src
    app = mj["JuggleAnalysis"]["apparatus"]
    assert app["tilt_deg"] == meta["apparatus"]["tilt_deg"] and app["pivot_x_m"] == meta["apparatus"]["pivot_x_m"]
    assert app["restitution"] == meta["apparatus"]["restitution"] and app["arm_length_m"] == 1.0
    ch = pd.read_csv(md / "sub-01_ses-1_task-juggle_tracksys-optotrak_run-01_channels.tsv", sep="\t", dtype=str)
    assert list(ch.columns) == ["name", "component", "type", "tracked_point", "units"]
    assert list(ch["tracked_point"]) == [m for m in src["markers"] for _ in range(3)]
    assert list(ch["component"]) == ["x", "y", "z"] * len(src["markers"])
    assert set(ch["type"]) == {"POS"} and set(ch["units"]) == {"m"}
    # calibration / validation: position and pattern in the acq entity and in the sidecar
    calib = json.loads((md / "sub-01_ses-1_task-calib_tracksys-optotrak_acq-B2_run-01_motion.json").read_text())
    assert calib["JuggleAnalysis"]["sidecar"]["position"] == "B" and calib["JuggleAnalysis"]["sidecar"]["pattern"] == 2
    assert (md / "sub-01_ses-1_task-table_tracksys-optotrak_run-01_motion.tsv").is_file()
    for eye, label in (("left", "eye1"), ("right", "eye2")):
        pj = json.loads((md / f"sub-01_ses-1_task-juggle_run-01_recording-{label}_physio.json").read_text())
        assert pj["PhysioType"] == "eyetrack" and pj["RecordedEye"] == eye
        assert pj["Columns"][:3] == ["timestamp", "x_coordinate", "y_coordinate"]
        assert pj["SamplingFrequency"] == src["eye_rate_hz"]


def test_values_round_trip_exactly(study, exported):
    s = scan_study(study)
    n_missing = 0
    for rec in s.recordings:
        assert rec.ok, rec.errors
        markers, eye, events = rec.load_all()
        ent = f"sub-{rec.subject}_ses-{rec.session}_task-{rec.task}_tracksys-optotrak"
        acq = f"_acq-{rec.sidecar['position']}{rec.sidecar['pattern']}" if rec.task == "calib" else ""
        run = f"_run-{rec.run:02d}"
        md = motion_dir(exported, rec.subject, rec.session)
        mt = md / f"{ent}{acq}{run}_motion.tsv"
        table = parse_cells(mt.read_text())
        want = markers.xyz.reshape(markers.n_frames, -1)
        assert table.shape == want.shape
        assert np.array_equal(table, want, equal_nan=True)  # exact, so well within 1 µm
        miss = np.isnan(want)
        if miss.any():
            n_missing += int(miss.sum())
            i, j = map(int, np.argwhere(miss)[0])
            assert mt.read_text().splitlines()[i].split("\t")[j] == "n/a"
        base = f"sub-{rec.subject}_ses-{rec.session}_task-{rec.task}{acq}{run}"
        if eye is not None:
            for side, label in (("left", "eye1"), ("right", "eye2")):
                raw = gzip.decompress((md / f"{base}_recording-{label}_physio.tsv.gz").read_bytes()).decode()
                ph = parse_cells(raw)
                e = eye.eye(side)
                assert np.array_equal(ph[:, 0], eye.time_s)
                assert np.array_equal(ph[:, 1], e.x, equal_nan=True) and np.array_equal(ph[:, 2], e.y, equal_nan=True)
                assert np.array_equal(np.isfinite(ph[:, 1]), e.valid)
        if events is not None:
            head, *rows = [ln.split("\t") for ln in (md / f"{base}_events.tsv").read_text().splitlines()]
            assert head == ["onset", "duration", "trial_type"]
            assert np.array_equal([float(r[0]) for r in rows], events["onset_s"].to_numpy())
            assert {r[2] for r in rows} == {"beep"} and {float(r[1]) for r in rows} == {0.0}
    assert n_missing > 0, "the synthetic study should have marker drop-outs to check n/a against"


def test_scan_study_reads_the_export_back(study, exported):
    a, b = scan_study(study), scan_study(exported)
    assert b.problems == []
    assert b.meta == a.meta
    assert [r.stem for r in b.recordings] == [r.stem for r in a.recordings]
    for ra, rb in zip(a.recordings, b.recordings, strict=True):
        assert (rb.subject, rb.session, rb.task, rb.run, rb.acq, rb.pattern) == (
            ra.subject,
            ra.session,
            ra.task,
            ra.run,
            ra.acq,
            ra.pattern,
        )
        assert rb.sidecar == ra.sidecar
        ma, ea, va = ra.load_all()
        mb, eb, vb = rb.load_all()
        assert mb.labels == ma.labels and mb.rate_hz == ma.rate_hz
        assert np.array_equal(mb.xyz, ma.xyz, equal_nan=True)
        assert (ea is None) == (eb is None) and (va is None) == (vb is None)
        if ea is not None:
            assert np.array_equal(eb.time_s, ea.time_s)
            for side in ("left", "right"):
                assert np.array_equal(eb.eye(side).x, ea.eye(side).x, equal_nan=True)
                assert np.array_equal(eb.eye(side).valid, ea.eye(side).valid)
        if va is not None:
            pd.testing.assert_frame_equal(vb.reset_index(drop=True), va.reset_index(drop=True), check_exact=True)


def _validator() -> str | None:
    exe = Path(sys.executable).with_name("bids-validator-deno")
    return str(exe) if exe.is_file() else shutil.which("bids-validator-deno")


def test_official_validator_reports_no_error(exported):
    exe = _validator()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("bids-validator-deno is a test extra and must be installed")
        pytest.skip("bids-validator-deno not installed")
    out = subprocess.run([exe, str(exported), "--format", "json"], capture_output=True, text=True, timeout=300)
    report = json.loads(out.stdout)
    issues = report["issues"]["issues"]
    errors = [i for i in issues if i["severity"] == "error"]
    assert errors == [], errors[:5]
    # the remaining warnings are the dataset-level ones a study cannot fill from its own metadata
    warned = {(i["code"], i.get("subCode")) for i in issues if i["severity"] == "warning"}
    assert {loc for i in issues for loc in [i.get("location")]} <= {"/dataset_description.json"}, warned
    assert report["summary"]["subjects"] and sorted(report["summary"]["subjects"]) == ["01", "02"]
    assert sorted(report["summary"]["tasks"]) == ["calib", "juggle", "table"]


def test_pybids_indexes_the_export(study, exported):
    bids = pytest.importorskip("bids")
    layout = bids.BIDSLayout(exported, validate=False, indexer=bids.BIDSLayoutIndexer(index_metadata=False))
    assert layout.get_subjects() == ["01", "02"]
    assert layout.get_sessions() == ["1"]
    assert layout.get_tasks() == ["calib", "juggle", "table"]
    s = scan_study(study)
    juggle_runs = sorted({r.run for r in s.recordings if r.task == "juggle"})
    assert layout.get_runs(task="juggle") == juggle_runs
    motion = layout.get(subject="01", task="juggle", suffix="motion", extension=".tsv")
    assert len(motion) == len(juggle_runs)
    eyes = layout.get(subject="01", task="juggle", suffix="physio", extension=".tsv.gz")
    assert len(eyes) == 2 * len(juggle_runs)
    assert {f.entities["tracksys"] for f in motion} == {"optotrak"} and {f.entities["datatype"] for f in motion} == {
        "motion"
    }
    assert sorted({f.entities["recording"] for f in eyes}) == ["eye1", "eye2"]
    calib = layout.get(subject="02", task="calib", suffix="motion", extension=".tsv")
    assert {f.entities["acquisition"] for f in calib} >= {"A1", "B2", "D3"}


def _pipeline(root: Path, deriv: Path):
    from juggle.pipelines.config import load_config
    from juggle.pipelines.executors import SerialExecutor
    from juggle.pipelines.pipeline import build_pipeline, skip_stages

    cfg = load_config()
    pipe = skip_stages(build_pipeline(root, deriv, cfg), ["examples", "stats", "report"])
    summary = pipe.runner(progress=False).run(SerialExecutor())
    assert summary["failed"] == [], [(f.task.id, f.error) for f in summary["failed"]]
    return cfg


def test_juggle_run_on_the_export_equals_run_on_the_study(study, exported, tmp_path):
    from juggle.pipelines.cache import canonical_json, sha256_bytes

    from juggle_analysis import __version__

    d1, d2 = tmp_path / "d-study", tmp_path / "d-bids"
    cfg = _pipeline(study, d1)
    _pipeline(exported, d2)
    c1, c2 = pd.read_parquet(d1 / "cycles.parquet"), pd.read_parquet(d2 / "cycles.parquet")
    assert len(c1) > 50 and c1["selected"].any()
    pd.testing.assert_frame_equal(c1, c2, check_exact=True)
    pd.testing.assert_frame_equal(
        pd.read_parquet(d1 / "impacts.parquet"), pd.read_parquet(d2 / "impacts.parquet"), check_exact=True
    )
    for name in ("recordings.csv", "calibration.csv", "gaze_validation.csv"):
        assert (d1 / name).read_bytes() == (d2 / name).read_bytes(), name
    # the derivatives describe themselves
    for deriv, src in ((d1, study), (d2, exported)):
        desc = json.loads((deriv / "dataset_description.json").read_text())
        assert desc["DatasetType"] == "derivative" and desc["BIDSVersion"]
        gen = desc["GeneratedBy"][0]
        assert gen["Name"] == "juggle-analysis" and gen["Version"] == __version__
        assert gen["ConfigurationDigest"] == "sha256:" + sha256_bytes(canonical_json(cfg.values).encode())
        assert desc["SourceDatasets"] == [{"URL": src.resolve().as_uri()}]
    exe = _validator()
    if exe is not None:  # the description alone passes the validator's schema for dataset_description.json
        only = tmp_path / "only-description"
        only.mkdir()
        shutil.copy(d2 / "dataset_description.json", only)
        out = subprocess.run([exe, str(only), "--format", "json"], capture_output=True, text=True, timeout=300)
        assert [i for i in json.loads(out.stdout)["issues"]["issues"] if i["severity"] == "error"] == []


def _copy(src: Path, dest: Path) -> Path:
    shutil.copytree(src, dest)
    return dest


def test_another_labs_dataset_with_a_label_map(exported, tmp_path):
    lab = _copy(exported, tmp_path / "lab")
    ours = scan_study(exported)
    rename = {"head_a": "Helmet1", "head_b": "Helmet2", "head_c": "Helmet3", "puck": "PuckIRED"}
    for ch in lab.rglob("*_channels.tsv"):
        df = pd.read_csv(ch, sep="\t", dtype=str)
        df["tracked_point"] = df["tracked_point"].replace(rename)
        df.to_csv(ch, sep="\t", index=False, lineterminator="\n")
    for mj in lab.rglob("*_motion.json"):  # a lab's sidecar lists no markers: channels.tsv does
        obj = json.loads(mj.read_text())
        obj["JuggleAnalysis"]["sidecar"].pop("markers")
        mj.write_text(json.dumps(obj))
    # without a label map: a clear error per recording naming the unknown labels
    s = scan_study(lab)
    assert s.problems and all("label_map" in str(e) for e in s.problems)
    assert "Helmet1" in str(s.problems[0])
    dd = lab / "dataset_description.json"
    obj = json.loads(dd.read_text())
    obj["JuggleAnalysis"]["label_map"] = {v: k for k, v in rename.items()}
    dd.write_text(json.dumps(obj))
    s = scan_study(lab)
    assert s.problems == []
    for ra, rb in zip(ours.recordings, s.recordings, strict=True):
        ma, mb = ra.load_markers(), rb.load_markers()
        assert mb.labels == ma.labels
        assert np.array_equal(mb.xyz, ma.xyz, equal_nan=True)


def test_sidecar_from_bids_fields_and_inheritance(exported, tmp_path):
    """A table recording whose _motion.json has no study keys: BIDS gives the rest (name, rate,
    channels, scans.tsv acq_time); a juggling block's tempo inherited from a top-level file."""
    lab = _copy(exported, tmp_path / "lab")
    ours = {r.stem: r for r in scan_study(exported).recordings}
    md = motion_dir(lab, "01", "1")
    tj = md / "sub-01_ses-1_task-table_tracksys-optotrak_run-01_motion.json"
    obj = json.loads(tj.read_text())
    del obj["JuggleAnalysis"]
    tj.write_text(json.dumps(obj))
    jj = md / "sub-01_ses-1_task-juggle_tracksys-optotrak_run-01_motion.json"
    obj = json.loads(jj.read_text())
    tempo = obj["JuggleAnalysis"]["sidecar"].pop("tempo_ms")
    jj.write_text(json.dumps(obj))
    (lab / "task-juggle_tracksys-optotrak_motion.json").write_text(
        json.dumps({"JuggleAnalysis": {"sidecar": {"tempo_ms": tempo + 1}}})  # the file's own value wins below
    )
    (lab / "sub-01" / "sub-01_task-juggle_tracksys-optotrak_motion.json").write_text(
        json.dumps({"JuggleAnalysis": {"sidecar": {"tempo_ms": tempo}}})
    )
    got = {r.stem: r for r in scan_study(lab).recordings}
    t = got["sub-01_ses-1_task-table_run-01"]
    assert t.ok, t.errors
    assert t.sidecar == ours["sub-01_ses-1_task-table_run-01"].sidecar
    j = got["sub-01_ses-1_task-juggle_run-01"]
    assert j.ok, j.errors
    assert j.sidecar["tempo_ms"] == tempo == ours["sub-01_ses-1_task-juggle_run-01"].sidecar["tempo_ms"]
    # sub-02's block keeps its own tempo: a file's own sidecar wins over the top-level one
    j2 = got["sub-02_ses-1_task-juggle_run-01"]
    assert j2.ok and j2.sidecar == ours["sub-02_ses-1_task-juggle_run-01"].sidecar


def test_bad_bids_input_is_reported(exported, tmp_path):
    lab = _copy(exported, tmp_path / "lab")
    mt = motion_dir(lab, "02", "1") / "sub-02_ses-1_task-juggle_tracksys-optotrak_run-02_motion.tsv"
    lines = mt.read_text().splitlines(keepends=True)
    lines[5] = "\t".join(lines[5].split("\t")[:-2]) + "\n"
    mt.write_text("".join(lines))
    s = scan_study(lab)
    rec = next(r for r in s.recordings if r.stem == "sub-02_ses-1_task-juggle_run-02")
    with pytest.raises(RecordingFormatError, match="malformed table") as exc:
        rec.load_markers()
    assert mt.name in str(exc.value)
    (motion_dir(lab, "01", "1") / "sub-01_ses-1_task-juggle_run-01_recording-eye1_physio.tsv.gz").unlink()
    (motion_dir(lab, "01", "1") / "sub-01_ses-1_task-juggle_run-01_recording-eye2_physio.tsv.gz").unlink()
    s = scan_study(lab)
    rec = next(r for r in s.recordings if r.stem == "sub-01_ses-1_task-juggle_run-01")
    assert not rec.ok and "eye-tracking" in str(rec.errors[0])
    dd = lab / "dataset_description.json"
    obj = json.loads(dd.read_text())
    del obj["JuggleAnalysis"]
    dd.write_text(json.dumps(obj))
    with pytest.raises(RecordingFormatError, match="JuggleAnalysis.study"):
        scan_study(lab)


def test_export_refuses_unsafe_targets(study, exported, tmp_path):
    with pytest.raises(RecordingFormatError, match="outside the study"):
        export_bids(study, study / "bids")
    with pytest.raises(RecordingFormatError, match="not empty"):
        export_bids(study, exported)
    r = CliRunner().invoke(main, ["bids", str(study), "--out", str(exported)])
    assert r.exit_code != 0 and "--force" in r.output
