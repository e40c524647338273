"""The readers on the fuzz corpus (tests/fuzz_corpus.py): every case is a clear error or a correct read."""

from __future__ import annotations

import collections
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from juggle_analysis.io import RecordingFormatError, read_markers
from juggle_analysis.io.safe import check_input_file, duplicates, run_isolated

sys.path.insert(0, str(Path(__file__).parent))
import fuzz_corpus as F  # noqa: E402
from conftest import shared_dir  # noqa: E402


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return F.cases(tmp_path_factory.mktemp("fuzz"), n_per_kind=8, seed=0)


def test_corpus_every_case_is_a_clear_error_or_a_correct_read(corpus):
    assert len(corpus) > 300
    outcomes = collections.Counter()
    wrong = []
    for case in corpus:
        kind, detail = F.classify(case)
        outcomes[kind] += 1
        if kind in ("accepted wrong", "other exception"):
            wrong.append(f"{case.name}: {kind} {detail[:200]}")
    assert not wrong, "\n".join(wrong)
    # the corpus exercises both sides: refusals and valid variants (CRLF, changed digits)
    assert outcomes["clear error"] > 200 and outcomes["accepted identical"] > 20


@pytest.mark.parametrize(
    "name",
    [
        "reproducer deep nesting",
        "reproducer 5000-digit number",
        "reproducer FIFO sidecar",
        "reproducer eye symlink to dev zero",
        "reproducer NDI cut inside its last cell",
        "reproducer NDI cell inf",
        "reproducer NDI cell 1e999",
        "reproducer NDI cell -Infinity",
        "reproducer eye cell inf",
        "reproducer eye cell 1e999",
        "reproducer eye cell -Infinity",
        "reproducer study.json restitution 5",
        "reproducer study.json subjects -3",
        "reproducer participants duplicate column",
    ],
)
def test_reproducer_is_a_clear_error(corpus, name):
    case = next(c for c in corpus if c.name == name)
    kind, detail = F.classify(case)
    assert kind == "clear error", detail


def test_start_time_with_utc_offset_is_read_and_compares_in_utc(corpus):
    from juggle_analysis.io.sidecar import start_time_utc

    case = next(c for c in corpus if c.name == "reproducer start_time with a UTC offset")
    assert F.classify(case)[0] == "accepted identical"
    naive = start_time_utc({"start_time": "2026-01-05T09:09:00"})
    assert start_time_utc({"start_time": "2026-01-05T10:09:00+01:00"}) == naive
    assert start_time_utc({"start_time": "2026-01-05T09:09:00Z"}) == naive
    assert (start_time_utc({"start_time": "2026-01-05T09:10:00-00:00"}) - naive).total_seconds() == 60


def test_input_file_guard_refuses_fifo_device_and_oversize(tmp_path):
    fifo = tmp_path / "f.json"
    os.mkfifo(fifo)
    with pytest.raises(RecordingFormatError, match="FIFO"):
        check_input_file(fifo)
    link = tmp_path / "zero_eye.tsv"
    link.symlink_to("/dev/zero")
    with pytest.raises(RecordingFormatError, match="character device.*symlink to /dev/zero"):
        check_input_file(link)
    big = tmp_path / "big.tsv"
    big.write_bytes(b"x" * 1001)
    with pytest.raises(RecordingFormatError, match="exceeds the 1000-byte limit"):
        check_input_file(big, max_bytes=1000)
    assert check_input_file(big, max_bytes=2000) == 1001


def test_duplicate_labels_linear_on_32767_labels():
    labels = [f"m{i}" for i in range(32767)] + ["m5", "m77", "m5"]
    assert duplicates(labels) == ["m5", "m77"]
    assert duplicates(list("abc")) == []


# ---------------------------------------------------------------------------- native reader isolation


def _segfault():
    os.kill(os.getpid(), signal.SIGSEGV)


def _spin():
    while True:
        pass


def _raise_format(path):
    raise RecordingFormatError(path, "bad header")


def test_isolated_call_survives_a_crash_and_a_spin(tmp_path):
    p = tmp_path / "x.c3d"
    with pytest.raises(
        RecordingFormatError, match=r"x\.c3d: the reader crashed on this file \(was killed by signal SIGSEGV"
    ):
        run_isolated(_segfault, path=p, what="the reader")
    t0 = time.monotonic()
    with pytest.raises(RecordingFormatError, match=r"x\.c3d: the reader did not finish within 1 s"):
        run_isolated(_spin, path=p, what="the reader", timeout_s=1.0)
    assert time.monotonic() - t0 < 10
    with pytest.raises(RecordingFormatError, match=r"x\.c3d: bad header"):
        run_isolated(_raise_format, p, path=p, what="the reader")
    assert run_isolated(sum, [1, 2, 3], path=p, what="sum") == 6


def _patched_sample(tmp_path, name, patches) -> Path:
    root = shared_dir()
    src = None if root is None else root / "data" / "c3d" / "Eb015pi.c3d"
    if src is None or not src.is_file():
        pytest.skip("shared/data/c3d/Eb015pi.c3d not found")
    b = bytearray(src.read_bytes())
    for offset, value in patches:
        b[offset] = value
    p = tmp_path / name
    p.write_bytes(bytes(b))
    return p


def test_c3d_that_crashes_or_stalls_ezc3d_is_a_clear_error(tmp_path, monkeypatch):
    """Two corruptions of the C3D sample suite's Eb015pi.c3d found by benchmarks/fuzz_inputs.py:
    one segfaults ezc3d 1.7, the other keeps it busy for minutes."""
    monkeypatch.setenv("JUGGLE_READER_TIMEOUT_S", "5")
    crash = _patched_sample(tmp_path, "crash.c3d", [(792, 24), (1366, 252), (1626, 37)])
    with pytest.raises(RecordingFormatError) as info:
        read_markers(crash)
    assert info.value.path == str(crash)
    stall = _patched_sample(tmp_path, "stall.c3d", [(572, 12), (597, 245)])
    t0 = time.monotonic()
    with pytest.raises(RecordingFormatError) as info:
        read_markers(stall)
    assert info.value.path == str(stall)
    assert time.monotonic() - t0 < 30


def test_c3d_cut_in_half_is_refused(tmp_path):
    from juggle_analysis.io.c3d import write_c3d

    full = tmp_path / "full.c3d"
    xyz = F._xyz()
    write_c3d(full, F.LABELS, xyz, F.RATE)
    assert read_markers(full, F.LABELS).xyz.shape == xyz.shape
    half = tmp_path / "half.c3d"
    half.write_bytes(full.read_bytes()[: full.stat().st_size // 2 + 100])
    with pytest.raises(RecordingFormatError, match=r"half\.c3d: truncated C3D file: the header declares 12 frames"):
        read_markers(half, F.LABELS)
