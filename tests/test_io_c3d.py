"""C3D files written by other systems and every variant of the standard (SPEC §3).

Expected values come from ``tests/c3d_bytes.py``, a tiny parse of the files'
header and data bytes that uses neither C3D library the reader relies on.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from c3d_bytes import decode_points, encode_c3d
from conftest import shared_dir

from juggle_analysis.io import MarkerData, RecordingFormatError, read_markers, read_markers_header
from juggle_analysis.io import c3d as C3D


@pytest.fixture(scope="module")
def samples() -> Path:
    root = shared_dir()
    path = None if root is None else root / "data" / "c3d"
    if path is None or not (path / "sgi_int.c3d").is_file():
        if os.environ.get("CI"):
            pytest.fail("CI: ../shared/data/c3d is missing")
        pytest.skip("../shared/data/c3d not found (set JUGGLE_SHARED)")
    return path


# (file, frame index, point index, label, mm) read with tests/c3d_bytes.decode_points; NaN = missing
SAMPLE_POINTS = [
    ("Eb015pi.c3d", 0, 0, "RFT1", [248.58334074169397, 226.83334009349346, 37.41666778177023]),
    ("Eb015pi.c3d", 0, 22, "PV1", [np.nan] * 3),
    ("Eb015pi.c3d", 200, 22, "PV1", [323.58334297686815, 650.2500193789601, 954.1666951030493]),
    ("Eb015pi.c3d", 449, 25, "pv4", [np.nan] * 3),
    ("Eb015pi.c3d", 200, 25, "pv4", [26.000000774860382, 884.9166930392385, 940.000028014183]),
    ("pc_real.c3d", 0, 6, "RTH1", [411.36907958984375, -143.4027557373047, 632.0968627929688]),
    ("pc_real.c3d", 88, 35, "LFA3", [-26.431095123291016, 2280.385009765625, 984.1365356445312]),
    ("pc_real.c3d", 0, 35, "LFA3", [np.nan] * 3),
    ("sgi_int.c3d", 44, 6, "RTH1", [431.61417335271835, 1105.8883021473885, 664.4327632784843]),
    ("sgi_int.c3d", 88, 35, "LFA3", [-26.431095957756042, 2280.384981036186, 984.136551618576]),
]
SAMPLE_SHAPES = {"Eb015pi.c3d": (450, 26, 226), "pc_real.c3d": (89, 36, 228), "sgi_int.c3d": (89, 36, 228)}


@pytest.mark.parametrize("name", sorted(SAMPLE_SHAPES))
def test_sample_suite_files_read(samples, name):
    """LABELS longer than USED (48 for 26, 75 for 36) and the SGI/MIPS file read; every point as the bytes say."""
    path = samples / name
    labels, xyz, rate = C3D.read_c3d(path)
    frames, points, missing = SAMPLE_SHAPES[name]
    assert xyz.shape == (frames, points, 3) and len(labels) == points and rate == 50.0
    assert int(np.isnan(xyz[..., 0]).sum()) == missing
    indep = decode_points(path.read_bytes())
    np.testing.assert_array_equal(np.isnan(xyz), np.isnan(indep["xyz"]))
    # float32 arithmetic of the scaled integers: 1e-4 mm at 2 m
    np.testing.assert_allclose(xyz * 1e3, indep["xyz"], rtol=0, atol=2e-4)
    for fname, i, j, label, mm in SAMPLE_POINTS:
        if fname == name:
            assert labels[j] == label
            np.testing.assert_allclose(xyz[i, j] * 1e3, mm, rtol=0, atol=2e-4)
    head = C3D.read_c3d_header(path)
    assert head["labels"] == labels and head["rate_hz"] == rate and head["frames"] == frames


def test_pc_real_and_sgi_int_are_the_same_trial(samples):
    """Sample02 stored as PC float and as SGI integer: the same points within the integer scale."""
    la, a, ra = C3D.read_c3d(samples / "pc_real.c3d")
    lb, b, rb = C3D.read_c3d(samples / "sgi_int.c3d")
    assert la == lb and ra == rb
    np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
    scale_m = abs(decode_points((samples / "sgi_int.c3d").read_bytes())["scale"]) * 1e-3
    assert scale_m == pytest.approx(0.28118e-3, rel=1e-4)
    assert np.nanmax(np.abs(a - b)) <= scale_m


def test_sample_through_read_markers(samples):
    data = read_markers(samples / "Eb015pi.c3d")
    assert data.labels[:3] == ["RFT1", "RFT2", "RFT3"] and data.n_frames == 450
    head = read_markers_header(samples / "sgi_int.c3d")
    assert head["n_markers"] == 36 and head["labels"][6] == "RTH1" and head["rate_hz"] == 50.0


def test_both_libraries_agree_on_intel_files(samples):
    """The ezc3d path (Intel, DEC) and the py-c3d path (SGI) give the same points on one file."""
    for name in ("Eb015pi.c3d", "pc_real.c3d"):
        path = samples / name
        meta, a = C3D._ezc3d_read(path)
        reader = C3D._py_c3d_reader(path)
        assert C3D._py_c3d_meta(path, reader)["labels"] == meta["labels"]
        b = C3D._py_c3d_points(path, reader)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        np.testing.assert_allclose(a, b, rtol=0, atol=2e-4)


def _points(rng, frames=6, n=3):
    return rng.uniform(-1500.0, 2500.0, size=(frames, n, 3))


@pytest.mark.parametrize("processor", ["intel", "dec", "mips"])
@pytest.mark.parametrize("storage", ["float", "int"])
@pytest.mark.parametrize("units", ["mm  ", "cm", "m   "])
def test_every_processor_storage_and_unit(tmp_path, processor, storage, units):
    rng = np.random.default_rng(3)
    to_m = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}[units.strip()]
    pts = _points(rng) / (to_m * 1e3)  # the same physical positions in the file's unit
    scale = -1.0 if storage == "float" else 0.1e-3 / to_m  # integers of 0.1 mm
    residual = np.ones(pts.shape[:2])
    residual[1, 2] = -1.0  # a missing point
    residual[4, 0] = -1.0
    raw = encode_c3d(
        pts,
        ["p0", "p1", "p2", "spare1", "spare2"],  # LABELS longer than USED
        processor=processor,
        scale=scale,
        units=units,
        residual=residual,
        labels_per_param=2,  # LABELS, LABELS2, LABELS3
        analog_channels=2,  # ignored, must not shift the points
    )
    path = tmp_path / f"x_{processor}.c3d"
    path.write_bytes(raw)
    labels, xyz, rate = C3D.read_c3d(path)
    assert labels == ["p0", "p1", "p2"] and rate == 100.0
    expected = pts * to_m
    expected[residual < 0] = np.nan
    np.testing.assert_array_equal(np.isnan(xyz), np.isnan(expected))
    # half an integer step (0.05 mm), or float32 rounding
    tol = 0.05e-3 + 1e-6 if storage == "int" else 1e-6 * np.abs(expected[~np.isnan(expected)]).max()
    np.testing.assert_allclose(xyz, expected, rtol=0, atol=tol)
    assert C3D.read_c3d_header(path)["processor"] == {"intel": "INTEL", "dec": "DEC", "mips": "MIPS"}[processor]


def test_duplicate_labels_are_an_error_listing_them_unless_a_map_renames(tmp_path):
    rng = np.random.default_rng(4)
    pts = _points(rng, n=4)
    path = tmp_path / "dup.c3d"
    path.write_bytes(encode_c3d(pts, ["M", "puck", "M", "*"], processor="mips"))
    with pytest.raises(RecordingFormatError, match=r"duplicate marker labels 'M'.*\['M', 'puck', 'M', '\*'\]"):
        read_markers(path)
    data = read_markers(path, label_map={"M#1": "arm_left_tip", "M#2": "arm_right_tip", "*": ""})
    assert data.labels == ["arm_left_tip", "puck", "arm_right_tip"]
    np.testing.assert_allclose(data["arm_right_tip"] * 1e3, pts[:, 2], atol=1e-3)
    # two lab labels renamed to one study label: also a duplicate, with both sources named
    with pytest.raises(RecordingFormatError, match=r"'puck' \(from \['M', 'puck'\]\)"):
        read_markers(path, label_map={"M#1": "puck", "M#2": "x", "*": ""})


def test_label_map_applies_to_every_marker_format(tmp_path):
    rng = np.random.default_rng(5)
    data = MarkerData(["Helmet 1", "Helmet 2", "Puck IRED"], 200.0, rng.uniform(-1, 1, (10, 3, 3)))
    lab_map = {"Helmet 1": "head_a", "Helmet 2": "head_b", "Puck IRED": "puck"}
    for ext in (".n3d", ".tsv", ".csv", ".c3d"):
        from juggle_analysis.io import write_markers

        path = tmp_path / f"m{ext}"
        write_markers(path, data)
        back = read_markers(path, labels=data.labels, label_map=lab_map)
        assert back.labels == ["head_a", "head_b", "puck"], ext
        np.testing.assert_allclose(back.xyz, data.xyz, atol=1e-6)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"labels": ["a"]}, r"name 1 points but POINT:USED is 2"),
        ({"units": "inch"}, r"POINT:UNITS is 'inch'"),
    ],
)
def test_bad_c3d_parameters(tmp_path, kwargs, match):
    args = {"labels": ["a", "b"], **kwargs}
    path = tmp_path / "bad.c3d"
    path.write_bytes(encode_c3d(np.zeros((3, 2, 3)), args.pop("labels"), **args))
    with pytest.raises(RecordingFormatError, match=match) as exc:
        C3D.read_c3d(path)
    assert str(path) in str(exc.value)


@pytest.mark.parametrize("processor", ["intel", "dec", "mips"])
def test_truncated_files(tmp_path, processor):
    """ezc3d returns the frames it found in a cut file: the declared count catches it."""
    good = encode_c3d(np.ones((50, 2, 3)), ["a", "b"], processor=processor, analog_channels=1)
    path = tmp_path / "cut.c3d"
    path.write_bytes(good[:1500])  # 11 of 50 frames
    with pytest.raises(RecordingFormatError, match=r"declares 50 frames but holds data for 1\d \(truncated"):
        C3D.read_c3d(path)
    path.write_bytes(good[:700])  # inside the parameter section
    with pytest.raises(RecordingFormatError, match=str(path)):
        C3D.read_c3d(path)


def test_foreign_file(tmp_path):
    path = tmp_path / "x.c3d"
    path.write_bytes(b"\x02\x50" + b"\xff" * 1500)  # the C3D key over garbage
    with pytest.raises(RecordingFormatError, match="C3D"):
        C3D.read_c3d(path)
    path.write_bytes(b"PK\x03\x04" + b"\0" * 600)
    with pytest.raises(RecordingFormatError, match="not a C3D file"):
        read_markers_header(path)


def test_file_py_c3d_rejects_but_ezc3d_reads(tmp_path):
    """py-c3d asserts header/parameter agreement (ANALOG:RATE set without analog channels here): the header
    then comes from ezc3d, as the points do."""
    raw = bytearray(encode_c3d(np.full((4, 2, 3), 7.0), ["a", "b"], analog_channels=1))
    # the header now says no analog samples per frame while ANALOG:RATE stays 200 Hz
    raw[4:6] = b"\0\0"
    raw[18:20] = b"\0\0"
    path = tmp_path / "odd.c3d"
    path.write_bytes(bytes(raw))
    with pytest.raises(RecordingFormatError, match="c3d: AssertionError"):
        C3D.read_c3d_header(path, ezc3d_fallback=False)
    head = read_markers_header(path)
    assert head["labels"] == ["a", "b"] and head["rate_hz"] == 100.0
