"""Every malformed input raises RecordingFormatError naming the file (SPEC §8)."""

import json
import struct
import tracemalloc

import numpy as np
import pytest

from juggle_analysis.io import (
    MarkerData,
    RecordingFormatError,
    read_events,
    read_eye,
    read_markers,
    read_sidecar,
    read_study_json,
    validate_sidecar,
    write_markers,
)
from juggle_analysis.io.n3d import HEADER, HEADER_SIZE


def _raises(path, match, fn, *args, **kw):
    with pytest.raises(RecordingFormatError, match=match) as info:
        fn(*args, **kw)
    assert str(path) in str(info.value), f"message does not name the file: {info.value}"
    assert isinstance(info.value, ValueError)
    return info.value


def _n3d(tmp_path, frames=10, items=2, name="x.n3d"):
    path = tmp_path / name
    write_markers(path, MarkerData([f"m{i}" for i in range(items)], 200.0, np.zeros((frames, items, 3))))
    return path


def test_n3d_truncated(tmp_path):
    path = _n3d(tmp_path)
    path.write_bytes(path.read_bytes()[:-5])
    _raises(path, "do not match the file size.*truncated", read_markers, path, labels=["m0", "m1"])


def test_n3d_header_shorter_than_256_bytes(tmp_path):
    path = tmp_path / "short.n3d"
    path.write_bytes(b"\x20" * 100)
    _raises(path, "truncated n3d header", read_markers, path, labels=["a"])


def test_n3d_huge_frame_count_does_not_allocate(tmp_path):
    path = _n3d(tmp_path)
    raw = bytearray(path.read_bytes())
    fields = list(HEADER.unpack(bytes(raw[:HEADER_SIZE])))
    fields[3] = 2_000_000_000  # frames claimed
    fields[1] = 30000
    raw[:HEADER_SIZE] = HEADER.pack(*fields)
    path.write_bytes(bytes(raw))
    tracemalloc.start()
    _raises(path, "do not match the file size", read_markers, path, labels=[f"m{i}" for i in range(30000)])
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 50e6


def test_n3d_wrong_type_and_subitems(tmp_path):
    path = _n3d(tmp_path)
    raw = bytearray(path.read_bytes())
    raw[0] = 7
    path.write_bytes(bytes(raw))
    _raises(path, "file type byte is 7", read_markers, path, labels=["m0", "m1"])
    raw[0] = 32
    raw[3:5] = struct.pack("<h", 4)
    path.write_bytes(bytes(raw))
    _raises(path, "4 subitems", read_markers, path, labels=["m0", "m1"])


def test_n3d_label_count_and_duplicates(tmp_path):
    path = _n3d(tmp_path)
    _raises(path, "holds 2 markers but 3 labels", read_markers, path, labels=["a", "b", "c"])
    with pytest.raises(ValueError, match="duplicate"):
        MarkerData(["a", "a"], 200.0, np.zeros((3, 2, 3)))


def test_n3d_without_labels_or_sidecar(tmp_path):
    path = _n3d(tmp_path)
    _raises(path, "no labels", read_markers, path)


def test_n3d_rate_disagrees_with_expected(tmp_path):
    path = _n3d(tmp_path)
    _raises(path, "200 Hz but the sidecar says 100 Hz", read_markers, path, labels=["m0", "m1"], expected_rate_hz=100.0)


TSV_HEAD = "Number of frames: 2\nFrequency: 50\nUnits: mm\n\nFrame\ta x\ta y\ta z\t\n"


@pytest.mark.parametrize(
    "body,match",
    [
        ("1\t1.0\t2.0\t3.0\t\n2\t1.0\t2.0\t\n", "ragged row"),
        ("1\t1.0\t2.0\t3.0\t\n2\t1.0\t2.0\t3.0\t4.0\t\n", "ragged row"),
        ("1\t1.0\tabc\t3.0\t\n2\t1.0\t2.0\t3.0\t\n", "non-numeric"),
        ("1\t1.0\t2.0\t3.0\t\n", "header says 2 frames but the file has 1"),
        ("1\t1.0\t2.0\t3.0\t\n3\t1.0\t2.0\t3.0\t\n", "Frame column"),
    ],
)
def test_tsv_bad_rows(tmp_path, body, match):
    path = tmp_path / "bad.tsv"
    path.write_text(TSV_HEAD + body)
    _raises(path, match, read_markers, path)


@pytest.mark.parametrize(
    "head,match",
    [
        ("Frames: 2\nFrequency: 50\nUnits: mm\n\nFrame\ta x\ta y\ta z\t\n", "Number of frames"),
        ("Number of frames: 2\nFrequency: fast\nUnits: mm\n\nFrame\ta x\ta y\ta z\t\n", "Frequency"),
        ("Number of frames: 2\nFrequency: 50\nUnits: furlongs\n\nFrame\ta x\ta y\ta z\t\n", "unknown unit"),
        ("Number of frames: 2\nFrequency: 50\nUnits: mm\n\nFrame\ta x\ta y\t\n", "multiple of 3"),
        ("Number of frames: 2\nFrequency: 50\nUnits: mm\n\nFrame\ta x\ta y\tb z\t\n", "not x, y, z of one marker"),
        (
            "Number of frames: 2\nFrequency: 50\nUnits: mm\n\nFrame\ta x\ta y\ta z\ta x\ta y\ta z\t\n",
            "duplicate marker",
        ),
        ("Number of frames: 2\nFrequency: 50\n", "truncated"),
    ],
)
def test_tsv_bad_header(tmp_path, head, match):
    path = tmp_path / "bad.tsv"
    path.write_text(head + "1\t1\t2\t3\t\n2\t1\t2\t3\t\n")
    _raises(path, match, read_markers, path)


def test_tsv_labels_differ_from_expected(tmp_path):
    path = tmp_path / "ok.tsv"
    path.write_text(TSV_HEAD + "1\t1\t2\t3\t\n2\t1\t2\t3\t\n")
    assert read_markers(path).labels == ["a"]
    _raises(path, "differ from the expected", read_markers, path, labels=["puck"])


def test_c3d_garbage(tmp_path):
    path = tmp_path / "bad.c3d"
    path.write_bytes(b"not a c3d file at all" * 10)
    _raises(path, "C3D", read_markers, path)


def test_unknown_extension(tmp_path):
    path = tmp_path / "x.xyz"
    path.write_text("")
    _raises(path, "unknown marker file extension", read_markers, path)


EYE_HEAD = "frame\ttime_s\tleft_x\tleft_y\tleft_valid\tright_x\tright_y\tright_valid\n"


@pytest.mark.parametrize(
    "text,match",
    [
        ("frame\ttime\tleft_x\n0\t0\t1\n", "columns are"),
        (EYE_HEAD + "0\t0.000\t1\t2\t1\t3\t4\t1\n1\t0.005\t1\t2\t1\t3\t4\n", "ragged row"),
        (EYE_HEAD + "0\t0.000\t1\t2\t1\t3\t4\t1\n1\t0.005\tx\t2\t1\t3\t4\t1\n", "malformed"),
        (EYE_HEAD + "0\t0.000\t\t\t1\t3\t4\t1\n", "valid but has no pupil"),
        (EYE_HEAD + "0\t0.000\t1\t2\t2\t3\t4\t1\n", "must be 0 or 1"),
        (EYE_HEAD + "0\t0.000\t1\t2\t1\t3\t4\t1\n2\t0.005\t1\t2\t1\t3\t4\t1\n", "without gaps"),
        (EYE_HEAD + "0\t0.010\t1\t2\t1\t3\t4\t1\n1\t0.005\t1\t2\t1\t3\t4\t1\n", "does not increase"),
        (EYE_HEAD + "0\t0.000\t1\t2\t1\t3\t4\t1\n1\t0.005\t1\t2\t1\t3e30\t4\t1\n", r"line 3: right_x is 3e\+30 px"),
        (EYE_HEAD + "0\t0.000\t1\t-2e5\t0\t3\t4\t1\n", r"line 2: left_y is -200000 px, beyond"),  # even if invalid
    ],
)
def test_eye_bad(tmp_path, text, match):
    path = tmp_path / "r_eye.tsv"
    path.write_text(text)
    _raises(path, match, read_eye, path)


def test_eye_rate_disagrees(tmp_path):
    path = tmp_path / "r_eye.tsv"
    path.write_text(EYE_HEAD + "".join(f"{i}\t{i * 0.01:.3f}\t1\t2\t1\t3\t4\t1\n" for i in range(5)))
    assert read_eye(path, rate_hz=100.0).n_frames == 5
    _raises(path, "100.000 Hz but the sidecar says 200 Hz", read_eye, path, rate_hz=200.0)


def test_events_bad(tmp_path):
    path = tmp_path / "r_events.tsv"
    path.write_text("onset_s\ttype\n0.5\tbeep\n0.9\tclap\n")
    _raises(path, "unknown event type", read_events, path)


def _sidecar(**over):
    base = {
        "subject": "01",
        "session": "1",
        "task": "juggle",
        "run": 1,
        "markers": ["puck"],
        "optotrak_rate_hz": 200.0,
        "eye_rate_hz": 200.0,
        "eye_offset_s": 0.0,
        "start_time": "2026-01-01T10:00:00",
        "tempo_ms": 400,
        "vision": True,
        "block": 1,
    }
    base.update(over)
    return {k: v for k, v in base.items() if v is not None}


@pytest.mark.parametrize(
    "over,match",
    [
        ({"tempo_ms": None}, r"missing key\(s\) \['tempo_ms'\]"),
        ({"vision": 1}, "'vision' must be bool"),
        ({"run": "1"}, "'run' must be int"),
        ({"task": "dance"}, "'task' is 'dance'"),
        ({"markers": ["puck", "puck"]}, "duplicate"),
        ({"start_time": "yesterday"}, "ISO 8601"),
        ({"optotrak_rate_hz": -1}, "outside its range"),
        ({"task": "calib", "position": "E", "pattern": 1, "primary_hold_s": 2.0}, "expected one of A–D"),
        ({"task": "calib", "position": "A", "pattern": 1, "primary_hold_s": 2.0}, "target marker 'target'"),
    ],
)
def test_sidecar_schema(tmp_path, over, match):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(_sidecar(**over)))
    _raises(path, match, read_sidecar, path)


def test_sidecar_valid_and_invalid_json(tmp_path):
    assert validate_sidecar(_sidecar())["tempo_ms"] == 400
    path = tmp_path / "s.json"
    path.write_text("{not json")
    _raises(path, "invalid JSON", read_sidecar, path)


def test_study_json_missing_key(tmp_path):
    path = tmp_path / "study.json"
    path.write_text(json.dumps({"apparatus": {"tilt_deg": 12.5}, "design": {}}))
    _raises(path, "apparatus is missing", read_study_json, path)
