"""scan_study on a hand-built study folder with deliberate mistakes (SPEC §3, §8)."""

import hashlib
import json

import numpy as np
import pandas as pd
import pytest

from juggle_analysis.io import (
    EyeData,
    EyeSide,
    MarkerData,
    RecordingFormatError,
    scan_study,
    write_events,
    write_eye,
    write_markers,
    write_participants,
    write_sidecar,
    write_study_json,
)

STUDY = {
    "name": "hand-built",
    "apparatus": {
        "tilt_deg": 12.5,
        "g_m_s2": 9.81,
        "restitution": 0.48,
        "puck_diameter_m": 0.072,
        "arm_length_m": 1.0,
        "pivot_x_m": [-0.05, 0.05],
        "optotrak_rate_hz": 200.0,
        "eye_rate_hz": 200.0,
    },
    "design": {
        "subjects": 1,
        "sessions": 1,
        "blocks_ms": [400, 600, 800, 800, 1000, 1000],
        "block_s": 1.0,
        "calibrations_per_session": 3,
        "validation_protocol": False,
    },
}
JUGGLE_MARKERS = ["head_a", "head_b", "head_c", "arm_left_tip", "arm_right_tip", "puck"]


def _write_recording(folder, stem, task, markers, frames=20, ext=".n3d", sidecar_over=None, eye=True, events=True):
    folder.mkdir(parents=True, exist_ok=True)
    sub, ses = stem.split("_")[0][4:], stem.split("_")[1][4:]
    run = int(stem.split("run-")[1][:2])
    sc = {
        "subject": sub,
        "session": ses,
        "task": task,
        "run": run,
        "markers": markers,
        "optotrak_rate_hz": 200.0,
        "eye_rate_hz": 200.0,
        "eye_offset_s": 0.01,
        "start_time": f"2026-01-01T10:{run:02d}:00",
    }
    if task == "juggle":
        sc.update(tempo_ms=400, vision=run % 2 == 1, block=(run + 1) // 2)
    if task == "calib":
        sc.update(position="A", pattern=1, target_marker="target", primary_hold_s=2.0)
    sc.update(sidecar_over or {})
    write_sidecar(folder / f"{stem}.json", sc)
    rng = np.random.default_rng(run)
    write_markers(
        folder / f"{stem}_optotrak{ext}", MarkerData(markers, 200.0, rng.normal(size=(frames, len(markers), 3)))
    )
    if eye and task != "table":

        def side():
            return EyeSide(x=rng.normal(size=frames), y=rng.normal(size=frames), valid=np.ones(frames, bool))

        write_eye(folder / f"{stem}_eye.tsv", EyeData(time_s=np.arange(frames) / 200.0, left=side(), right=side()))
    if events and task == "juggle":
        write_events(folder / f"{stem}_events.tsv", pd.DataFrame({"onset_s": [0.01, 0.05], "type": ["beep", "beep"]}))


@pytest.fixture()
def study(tmp_path):
    root = tmp_path / "study"
    root.mkdir()
    write_study_json(root / "study.json", STUDY)
    write_participants(
        root / "participants.tsv",
        pd.DataFrame({"participant_id": ["sub-01"], "sex": ["F"], "age": [25], "handedness": ["R"]}),
    )
    (root / "README").write_text("not a recording\n")
    (root / "truth").mkdir()
    (root / "truth" / "sub-01_ses-1_task-juggle_run-01_impacts.tsv").write_text("garbage")
    ses = root / "sub-01" / "ses-1"
    _write_recording(
        ses, "sub-01_ses-1_task-table_run-01", "table", ["table_pivot_left", "table_pivot_right", "table_top"]
    )
    _write_recording(
        ses, "sub-01_ses-1_task-calib_acq-A_pattern-1_run-01", "calib", ["head_a", "head_b", "head_c", "target"]
    )
    _write_recording(ses, "sub-01_ses-1_task-juggle_run-01", "juggle", JUGGLE_MARKERS)
    _write_recording(ses, "sub-01_ses-1_task-juggle_run-02", "juggle", JUGGLE_MARKERS, ext=".tsv")
    return root


def _digest(root):
    return {
        p.relative_to(root): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()
    }


def test_clean_study(study):
    before = _digest(study)
    s = scan_study(study)
    assert s.problems == []
    assert [r.stem for r in s.recordings] == [
        "sub-01_ses-1_task-calib_acq-A_pattern-1_run-01",
        "sub-01_ses-1_task-juggle_run-01",
        "sub-01_ses-1_task-juggle_run-02",
        "sub-01_ses-1_task-table_run-01",
    ]
    assert s.sessions() == [("01", "1")]
    juggle = s.find(task="juggle")
    assert [r.run for r in juggle] == [1, 2]
    assert juggle[0].sidecar["vision"] is True and juggle[1].sidecar["vision"] is False
    markers, eye, events = juggle[1].load_all()
    assert markers.labels == JUGGLE_MARKERS and eye.n_frames == 20 and len(events) == 2
    calib = s.find(task="calib")[0]
    assert calib.acq == "A" and calib.pattern == 1 and calib.paths["events"] is None
    assert [r.stem for r in s.find(subject="01", task="juggle", run=2)] == ["sub-01_ses-1_task-juggle_run-02"]
    assert s.find(task="calib", acq="A", pattern=1) == [calib] and s.find(task="calib", acq="B") == []
    with pytest.raises(TypeError, match="unknown entities"):
        s.find(runn=2)
    assert s.meta["anthropometry"]["eye_back_m"] == 0.09
    assert list(s.participants["participant_id"]) == ["sub-01"]
    assert _digest(study) == before  # never writes into the study


def _messages(s):
    return [str(e) for e in s.problems]


def test_missing_part(study):
    (study / "sub-01/ses-1/sub-01_ses-1_task-juggle_run-01_events.tsv").unlink()
    s = scan_study(study)
    rec = next(r for r in s.recordings if r.stem.endswith("juggle_run-01"))
    assert not rec.ok and "missing its events" in str(rec.errors[0])
    assert "sub-01_ses-1_task-juggle_run-01.json" in str(rec.errors[0])
    assert sum(r.ok for r in s.recordings) == 3  # the others are unaffected
    with pytest.raises(RecordingFormatError):
        rec.load_markers()


def test_two_files_claim_one_recording(study):
    ses = study / "sub-01/ses-1"
    write_markers(
        ses / "sub-01_ses-1_task-juggle_run-01_optotrak.c3d", MarkerData(JUGGLE_MARKERS, 200.0, np.zeros((20, 6, 3)))
    )
    msgs = _messages(scan_study(study))
    assert any("two files claim the same recording" in m and "optotrak.c3d" in m for m in msgs)


def test_unparseable_name_and_wrong_folder(study):
    (study / "sub-01/ses-1/sub-01_session1_juggle.n3d").write_bytes(b"")
    (study / "sub-02" / "ses-1").mkdir(parents=True)
    (study / "sub-02/ses-1/sub-01_ses-1_task-juggle_run-05.json").write_text("{}")
    msgs = _messages(scan_study(study))
    assert any("sub-01_session1_juggle.n3d" in m and "does not parse" in m for m in msgs)
    assert any("run-05.json" in m and "its name says sub-01/ses-1" in m for m in msgs)
    assert not any("README" in m or "truth" in m for m in msgs)


def test_sidecar_disagrees_with_file(study):
    ses = study / "sub-01/ses-1"
    stem = "sub-01_ses-1_task-juggle_run-03"
    _write_recording(
        ses, stem, "juggle", JUGGLE_MARKERS, sidecar_over={"optotrak_rate_hz": 100.0, "eye_rate_hz": 100.0}
    )
    _write_recording(ses, "sub-01_ses-1_task-juggle_run-04", "juggle", JUGGLE_MARKERS)
    # marker count: rewrite run-04's data with one marker fewer
    write_markers(
        ses / "sub-01_ses-1_task-juggle_run-04_optotrak.n3d",
        MarkerData(JUGGLE_MARKERS[:5], 200.0, np.zeros((20, 5, 3))),
    )
    msgs = _messages(scan_study(study))
    assert any(f"{stem}_optotrak.n3d" in m and "200 Hz but the sidecar says 100 Hz" in m for m in msgs)
    assert any("run-04_optotrak.n3d" in m and "holds 5 markers but the sidecar lists 6" in m for m in msgs)


def test_unknown_marker_and_tempo_outside_design(study):
    ses = study / "sub-01/ses-1"
    _write_recording(ses, "sub-01_ses-1_task-juggle_run-05", "juggle", JUGGLE_MARKERS[:5] + ["nose"])
    _write_recording(ses, "sub-01_ses-1_task-juggle_run-07", "juggle", JUGGLE_MARKERS, sidecar_over={"tempo_ms": 700})
    msgs = _messages(scan_study(study))
    assert any("run-05.json" in m and "unknown marker label(s) ['nose']" in m for m in msgs)
    assert any("run-07.json" in m and "tempo 700 ms is outside the design" in m for m in msgs)


def test_name_and_sidecar_disagree(study):
    ses = study / "sub-01/ses-1"
    _write_recording(ses, "sub-01_ses-1_task-juggle_run-09", "juggle", JUGGLE_MARKERS, sidecar_over={"run": 8})
    msgs = _messages(scan_study(study))
    assert any("run-09.json" in m and "sidecar run 8 disagrees with the file name" in m for m in msgs)


def test_eye_length_disagrees(study):
    ses = study / "sub-01/ses-1"
    stem = "sub-01_ses-1_task-juggle_run-01"

    def side():
        return EyeSide(x=np.zeros(50), y=np.zeros(50), valid=np.ones(50, bool))

    write_eye(ses / f"{stem}_eye.tsv", EyeData(time_s=np.arange(50) / 200.0, left=side(), right=side()))
    rec = scan_study(study).find(task="juggle")[0]
    with pytest.raises(RecordingFormatError, match="eye-tracker length 50 samples .* Optotrak length 20 frames"):
        rec.load_all()


def test_not_a_study(tmp_path):
    with pytest.raises(RecordingFormatError, match="no study.json"):
        scan_study(tmp_path)
    (tmp_path / "study.json").write_text(json.dumps({"apparatus": {}}))
    with pytest.raises(RecordingFormatError, match="apparatus is missing"):
        scan_study(tmp_path)
