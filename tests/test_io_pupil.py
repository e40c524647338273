"""Pupil Labs Core exports through read_eye (SPEC §3): one regular clock, 2-D detector, confidence."""

from __future__ import annotations

import numpy as np
import pytest
from pupil_export import true_centre, write_export

from juggle_analysis.io import RecordingFormatError, read_eye

RATE = 120.0


@pytest.fixture(scope="module")
def export(tmp_path_factory):
    path = tmp_path_factory.mktemp("pupil") / "pupil_positions.csv"
    planted = write_export(path, np.random.default_rng(11))
    return path, planted


def _expected_valid(planted, eye_id, clock, threshold):
    """Brute force: a 2-D datum with confidence >= threshold within half a period of each clock time."""
    t, conf = planted[eye_id]
    tv = t[conf >= threshold]
    dist = np.abs(clock[:, None] - tv[None, :]).min(axis=1)
    return dist <= 0.5 / RATE + 1e-12


def _both_neighbours_valid(planted, eye_id, clock, threshold):
    t, conf = planted[eye_id]
    a = np.searchsorted(t, clock, side="right") - 1
    ok = (a >= 0) & (a + 1 < t.size)
    a = np.clip(a, 0, t.size - 2)
    return (
        ok
        & (conf[a] >= threshold)
        & (conf[a + 1] >= threshold)
        & (clock - t[a] <= 1 / RATE)
        & (t[a + 1] - clock <= 1 / RATE)
    )


def test_export_quirks_are_present(export):
    """The fixture is as awkward as a real export: interleaved, jittered, two detectors, negative time."""
    path, planted = export
    lines = path.read_text().splitlines()
    assert lines[0].startswith("pupil_timestamp,world_index,eye_id,confidence,norm_pos_x")
    rows = [ln.split(",") for ln in lines[1:]]
    methods = {r[7] for r in rows}
    assert methods == {"2d c++", "pye3d 0.3.0 real-time"}
    assert all(r[13] == "" for r in rows if r[7] == "2d c++")  # 3-D columns empty on 2-D rows
    eyes = [r[2] for r in rows if r[7] == "2d c++"]
    assert sum(a != b for a, b in zip(eyes, eyes[1:], strict=False)) > 100  # interleaved
    t0, _ = planted[0]
    assert t0[0] < 0
    d = np.diff(t0)
    assert d.std() > 3e-4 and d.max() > 1.5 / RATE  # jitter and dropped frames
    conf = planted[1][1]
    assert (conf < 0.6).sum() > 20  # blinks


def test_both_eyes_on_one_regular_clock(export):
    path, planted = export
    data = read_eye(path, rate_hz=RATE)
    t_first = min(planted[0][0][0], planted[1][0][0])
    t_last = max(planted[0][0][-1], planted[1][0][-1])
    n = int(np.floor((t_last - t_first) * RATE + 1e-9)) + 1
    assert data.n_frames == n
    np.testing.assert_allclose(data.time_s, t_first + np.arange(n) / RATE, rtol=0, atol=1e-12)
    assert data.time_s[0] < 0  # stays on the Pupil clock
    np.testing.assert_array_equal(data.frame, np.arange(n))


@pytest.mark.parametrize("threshold", [0.6, 0.3])
def test_validity_and_values(export, threshold):
    """Valid exactly where a confident 2-D datum lies within half a period; eye0 = right, eye1 = left."""
    path, planted = export
    data = read_eye(path, rate_hz=RATE, min_confidence=threshold)
    for eye_id, side in ((0, "right"), (1, "left")):
        s = data.eye(side)
        expected = _expected_valid(planted, eye_id, data.time_s, threshold)
        np.testing.assert_array_equal(s.valid, expected)
        assert 0.8 < expected.mean() < 0.99  # the blinks are invalid, the rest valid
        tx, ty = true_centre(eye_id, data.time_s)
        err = np.hypot(s.x - tx, s.y - ty)[s.valid]
        # nearest datum at worst: speed (< 115 px/s) x half a period
        assert err.max() < 115 * 0.5 / RATE
        # consecutive valid data around the sample: linear interpolation of a smooth path (< 0.02 px)
        both = _both_neighbours_valid(planted, eye_id, data.time_s, threshold) & s.valid
        assert both.mean() > 0.8
        assert np.hypot(s.x - tx, s.y - ty)[both].max() < 0.02
        assert np.isnan(s.x[~s.valid]).all()
    if threshold == 0.3:
        strict = read_eye(path, rate_hz=RATE)
        assert data.right.valid.sum() > strict.right.valid.sum()  # configurable


def test_rate_is_required_and_checked(export):
    path, _ = export
    with pytest.raises(RecordingFormatError, match="needs the nominal eye-tracker rate"):
        read_eye(path)
    with pytest.raises(RecordingFormatError, match=r"eye 0 \(right\)'s 2-D data come at 1[12]\d\.\d Hz.*200"):
        read_eye(path, rate_hz=200.0)


def test_bad_pupil_rows(tmp_path, export):
    src, _ = export
    lines = src.read_text().splitlines()
    row = lines[5].split(",")
    row[2] = "2"  # eye_id
    bad = lines[:5] + [",".join(row)] + lines[6:20]
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(bad) + "\n")
    with pytest.raises(RecordingFormatError, match="line 6: eye_id is 2"):
        read_eye(p, rate_hz=RATE)
    only3d = [lines[0]] + [ln for ln in lines[1:] if "pye3d" in ln]
    p.write_text("\n".join(only3d) + "\n")
    with pytest.raises(RecordingFormatError, match="no 2-D detector rows"):
        read_eye(p, rate_hz=RATE)


def _mutated(tmp_path, src, name, edit):
    lines = src.read_text().splitlines()
    k = next(i for i in range(40, len(lines)) if ",2d c++," in lines[i])  # a 2-D row inside the file
    lines = edit(lines, k)
    p = tmp_path / f"{name}.csv"
    p.write_text("\n".join(lines) + "\n")
    return p, k


def _cell(lines, k, col, value):
    row = lines[k].split(",")
    row[col] = value
    return lines[:k] + [",".join(row)] + lines[k + 1 :]


@pytest.mark.parametrize(
    ("name", "col", "value", "message"),
    [
        ("ts_inf", 0, "inf", "pupil_timestamp is not a finite number"),
        ("ts_far", 0, "1e9", "pupil_timestamp 1000000000.0 comes after that of its next 2-D datum"),
        ("ts_huge", 0, "1e300", "comes after that of its next 2-D datum"),
        ("x_inf", 8, "inf", "ellipse_center_x is not a finite number"),
        ("y_far", 9, "-3e30", r"ellipse_center_y is -3e\+30 px, beyond"),
    ],
)
def test_corrupted_pupil_cells_are_refused(tmp_path, export, name, col, value, message):
    # one corrupted cell of a 2-D row: a clear error naming its line, not a silently invalid sample
    # or (for a timestamp far off) a clock of 10^11 samples
    p, k = _mutated(tmp_path, export[0], name, lambda lines, k: _cell(lines, k, col, value))
    with pytest.raises(RecordingFormatError, match=rf"line {k + 1}: .*{message}"):
        read_eye(p, rate_hz=RATE)


def test_a_last_timestamp_far_off_is_refused(tmp_path, export):
    # in time order, but the clock would span 31 years: the span is checked against the data count
    def edit(lines, k):
        last = max(i for i in range(len(lines)) if ",2d c++," in lines[i])
        return _cell(lines, last, 0, "1e9")

    p, _ = _mutated(tmp_path, export[0], "last_far", edit)
    with pytest.raises(RecordingFormatError, match=r"2-D data span 1e\+09 s .*a timestamp far off"):
        read_eye(p, rate_hz=RATE)


def test_one_eye_far_off_the_other_is_refused(tmp_path, export):
    # each eye's own data in order and compact, but eye 1 shifted by a day: one clock of 10^7 samples
    def edit(lines, k):
        out = [lines[0]]
        for ln in lines[1:]:
            c = ln.split(",")
            if len(c) > 2 and c[2] == "1":
                c[0] = repr(float(c[0]) + 86400.0)
            out.append(",".join(c))
        return out

    p, _ = _mutated(tmp_path, export[0], "shifted", edit)
    with pytest.raises(RecordingFormatError, match=r"the two eyes' 2-D data span 8640\d s together"):
        read_eye(p, rate_hz=RATE)


@pytest.mark.parametrize("keep", [1, 8, 12])
def test_a_last_row_cut_short_is_refused(tmp_path, export, keep):
    # a file cut inside its last row: the CSV parser would fill the missing cells with blanks
    def edit(lines, k):
        last = lines[-1].split(",")
        return lines[:-1] + [",".join(last[:keep])]

    p, _ = _mutated(tmp_path, export[0], f"cut{keep}", edit)
    n = len(p.read_text().splitlines())
    with pytest.raises(
        RecordingFormatError, match=rf"line {n}: {keep} fields, the header has 34 \(the file is cut short\)"
    ):
        read_eye(p, rate_hz=RATE)


def test_a_row_with_other_fields_or_bytes_that_are_not_utf8_is_refused(tmp_path, export):
    # a short row inside the file, and bytes that are not UTF-8 in a column the reader does not use
    def short(lines, k):
        return lines[:k] + [",".join(lines[k].split(",")[:20])] + lines[k + 1 :]

    p, k = _mutated(tmp_path, export[0], "short", short)
    with pytest.raises(RecordingFormatError, match=rf"line {k + 1}: 20 fields, the header has 34"):
        read_eye(p, rate_hz=RATE)
    p, k = _mutated(tmp_path, export[0], "utf8", lambda lines, k: lines)
    raw = p.read_bytes()
    i = raw.index(b"2d c++", 100_000)  # past the first line's read-ahead
    p.write_bytes(raw[: i - 3] + b"\xff\xfe" + raw[i - 3 :])  # inside the diameter cell
    with pytest.raises(RecordingFormatError, match="not UTF-8 text"):
        read_eye(p, rate_hz=RATE)


def test_a_header_without_rows_is_refused(tmp_path, export):
    p = tmp_path / "head.csv"
    p.write_text(export[0].read_text().splitlines()[0][:-20])  # the header alone, cut
    with pytest.raises(RecordingFormatError, match="no data rows after the header"):
        read_eye(p, rate_hz=RATE)


def test_the_unmutated_export_still_reads(tmp_path, export):
    # the checks above pass a real export's own quirks (negative times, interleaved eyes, blinks)
    p, _ = _mutated(tmp_path, export[0], "same", lambda lines, k: lines)
    e = read_eye(p, rate_hz=RATE)
    assert e.time_s.size > 400 and e.left.valid.any() and e.right.valid.any()
