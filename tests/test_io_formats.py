"""Round trips and the real NDI export for every marker/eye/event format (SPEC §3)."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from juggle_analysis.io import (
    EyeData,
    EyeSide,
    MarkerData,
    RecordingFormatError,
    read_events,
    read_eye,
    read_markers,
    write_events,
    write_eye,
    write_markers,
)
from juggle_analysis.io.n3d import HEADER, HEADER_SIZE, MISSING, read_n3d


def _markers(rng, frames=50, n=4, missing_frac=0.1):
    xyz = rng.uniform(-3.0, 3.0, size=(frames, n, 3))
    xyz[rng.random((frames, n)) < missing_frac] = np.nan
    return MarkerData(labels=[f"m{i}" for i in range(n)], rate_hz=200.0, xyz=xyz)


def test_real_ndi_export_reads_as_documented(ndi_export):
    data = read_markers(ndi_export)
    assert data.n_frames == 500
    assert data.rate_hz == 50.0
    assert len(data.labels) == 12 and data.labels[:2] == ["Beam1", "Beam2"]
    # SPEC §3: frame 7 of Beam2 (frames are numbered from 1 in the file)
    np.testing.assert_allclose(data["Beam2"][6] * 1e3, [349.382965088, -561.469482422, -2551.994140625], atol=1e-9)
    assert np.isfinite(data.xyz).all()
    np.testing.assert_allclose(data.time_s[:3], [0.0, 0.02, 0.04])


@pytest.mark.parametrize("ext", [".n3d", ".tsv", ".csv", ".c3d"])
def test_marker_round_trip(tmp_path, ext):
    rng = np.random.default_rng(1)
    data = _markers(rng)
    path = tmp_path / f"rec{ext}"
    write_markers(path, data)
    back = read_markers(path, labels=data.labels)
    assert back.labels == data.labels
    assert back.rate_hz == data.rate_hz
    assert back.xyz.dtype == np.float64
    np.testing.assert_array_equal(np.isnan(back.xyz), np.isnan(data.xyz))
    ok = ~np.isnan(data.xyz)
    # float32 in mm on disk (9 decimals in the text export)
    tol = 1e-9 if ext in (".tsv", ".csv") else np.abs(data.xyz[ok]).max() * 1e3 * 2**-23 * 1e-3
    np.testing.assert_allclose(back.xyz[ok], data.xyz[ok], rtol=0, atol=tol)


def test_real_export_round_trips_through_every_format(tmp_path, ndi_export):
    data = read_markers(ndi_export)
    for ext in (".n3d", ".c3d", ".tsv"):
        write_markers(tmp_path / f"x{ext}", data)
        back = read_markers(tmp_path / f"x{ext}", labels=data.labels)
        np.testing.assert_allclose(back.xyz, data.xyz, atol=1e-6)  # 1 µm: float32 at ~2.6 m


@settings(max_examples=30, deadline=None)
@given(
    xyz=arrays(
        np.float64,
        st.tuples(st.integers(0, 20), st.integers(1, 5), st.just(3)),
        elements=st.one_of(st.floats(-10.0, 10.0, width=32), st.just(np.nan)),
    ),
    rate=st.floats(1.0, 2000.0, width=32),
)
def test_n3d_round_trip_property(tmp_path_factory, xyz, rate):
    path = tmp_path_factory.mktemp("n3d") / "p.n3d"
    data = MarkerData([f"m{i}" for i in range(xyz.shape[1])], rate, xyz)
    write_markers(path, data)
    back = read_markers(path, labels=data.labels)
    assert back.rate_hz == pytest.approx(np.float32(rate))
    missing = np.isnan(xyz).any(axis=2)  # one missing coordinate makes the marker missing
    np.testing.assert_array_equal(np.isnan(back.xyz).all(axis=2), missing)
    expected = (xyz[~missing] * 1e3).astype(np.float32).astype(np.float64) * 1e-3
    np.testing.assert_array_equal(back.xyz[~missing], expected)


@settings(max_examples=20, deadline=None)
@given(
    xyz=arrays(
        np.float64,
        st.tuples(st.integers(0, 15), st.integers(1, 4), st.just(3)),
        elements=st.one_of(st.floats(-5.0, 5.0), st.just(np.nan)),
    )
)
def test_tsv_round_trip_property(tmp_path_factory, xyz):
    path = tmp_path_factory.mktemp("tsv") / "p.tsv"
    data = MarkerData([f"marker {i}" for i in range(xyz.shape[1])], 100.0, xyz)
    write_markers(path, data)
    back = read_markers(path)
    missing = np.isnan(xyz).any(axis=2)
    np.testing.assert_array_equal(np.isnan(back.xyz).all(axis=2), missing)
    np.testing.assert_allclose(back.xyz[~missing], xyz[~missing], atol=1e-12 + 5e-13)
    assert back.labels == data.labels


def test_n3d_header_layout_and_missing_sentinel(tmp_path):
    xyz = np.array([[[0.001, 0.002, 0.003], [np.nan, 0.0, 0.0]]])
    path = tmp_path / "h.n3d"
    write_markers(path, MarkerData(["a", "b"], 200.0, xyz))
    raw = path.read_bytes()
    assert len(raw) == HEADER_SIZE + 2 * 3 * 4
    ftype, items, subitems, frames, freq = HEADER.unpack(raw[:HEADER_SIZE])[:5]
    assert (ftype, items, subitems, frames, freq) == (32, 2, 3, 1, 200.0)
    vals = np.frombuffer(raw[HEADER_SIZE:], "<f4")
    np.testing.assert_allclose(vals[:3], [1.0, 2.0, 3.0], rtol=1e-7)
    assert (vals[3:] == MISSING).all()


@pytest.mark.parametrize(
    ("value", "sample"),
    [
        (np.inf, 0),  # a measured sample
        (np.nan, 0),
        (3.0e30, 0),
        (np.inf, 1),  # a sample whose other coordinates are NDI's missing value
        (np.nan, 1),
        (3.0e30, 1),
        (2.0e6, 1),  # 2 km: finite, but no coordinate of the Optotrak's volume
    ],
)
def test_n3d_value_that_is_neither_a_coordinate_nor_missing_is_refused(tmp_path, value, sample):
    # frame 1: marker a measured, marker b missing (three MISSING values)
    path = tmp_path / "v.n3d"
    write_markers(path, MarkerData(["a", "b"], 200.0, np.array([[[0.001, 0.002, 0.003], [np.nan] * 3]])))
    raw = bytearray(path.read_bytes())
    k = HEADER_SIZE + 4 * (3 * sample + 1)  # the y coordinate of marker a or b
    raw[k : k + 4] = np.float32(value).tobytes()
    path.write_bytes(bytes(raw))
    with pytest.raises(RecordingFormatError, match=rf"frame 1, item {sample + 1}, y: value .* mm is neither") as exc:
        read_n3d(path)
    assert exc.value.path is not None and Path(exc.value.path).name == "v.n3d"


def test_n3d_minus_infinity_and_large_negative_values_are_missing(tmp_path):
    # below -1e25 is NDI's missing marker, -inf included; one such coordinate makes the whole
    # sample missing; a large negative value above the threshold (-5e24 mm) is no coordinate
    path = tmp_path / "m.n3d"
    write_markers(path, MarkerData(["a"], 200.0, np.array([[[0.001, 0.002, 0.003]], [[0.004, 0.005, 0.006]]])))
    raw = bytearray(path.read_bytes())
    raw[HEADER_SIZE + 4 : HEADER_SIZE + 8] = np.float32(-np.inf).tobytes()
    raw[HEADER_SIZE + 12 : HEADER_SIZE + 16] = np.float32(-2.0e25).tobytes()
    path.write_bytes(bytes(raw))
    xyz, rate = read_n3d(path)
    assert rate == 200.0 and np.isnan(xyz).all()
    raw[HEADER_SIZE + 12 : HEADER_SIZE + 16] = np.float32(-5.0e24).tobytes()
    path.write_bytes(bytes(raw))
    with pytest.raises(RecordingFormatError, match="frame 2, item 1, x"):
        read_n3d(path)


def _eye(rng, n=100, rate=200.0):
    t = 3.25 + np.arange(n) / rate
    sides = []
    for _ in range(2):
        valid = rng.random(n) > 0.2
        sides.append(EyeSide(x=rng.normal(0, 40, n), y=rng.normal(0, 30, n), valid=valid))
    return EyeData(time_s=t, left=sides[0], right=sides[1])


def test_eye_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    eye = _eye(rng)
    path = tmp_path / "e_eye.tsv"
    write_eye(path, eye)
    back = read_eye(path, rate_hz=200.0)
    np.testing.assert_allclose(back.time_s, eye.time_s, atol=1e-6)
    for side in ("left", "right"):
        a, b = eye.eye(side), back.eye(side)
        np.testing.assert_array_equal(a.valid, b.valid)
        assert np.isnan(b.x[~b.valid]).all()
        np.testing.assert_allclose(b.x[b.valid], a.x[a.valid], atol=5e-5)
        np.testing.assert_allclose(b.y[b.valid], a.y[a.valid], atol=5e-5)
    header = path.read_text().splitlines()[0].split("\t")
    assert header == ["frame", "time_s", "left_x", "left_y", "left_valid", "right_x", "right_y", "right_valid"]


def test_events_round_trip(tmp_path):
    ev = pd.DataFrame({"onset_s": [0.5, 1.1, 1.7], "type": ["beep"] * 3})
    write_events(tmp_path / "e_events.tsv", ev)
    back = read_events(tmp_path / "e_events.tsv")
    np.testing.assert_allclose(back["onset_s"], ev["onset_s"])
    assert list(back["type"]) == ["beep"] * 3


def test_n3d_read_is_deterministic_bytes(tmp_path):
    rng = np.random.default_rng(3)
    data = _markers(rng)
    write_markers(tmp_path / "a.n3d", data)
    write_markers(tmp_path / "b.n3d", data)
    assert (tmp_path / "a.n3d").read_bytes() == (tmp_path / "b.n3d").read_bytes()
