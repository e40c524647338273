"""C3D files (SPEC §3), read with two maintained C3D libraries.

* Intel and DEC files are read with ``ezc3d`` (C++; the pyomeca community's
  reader, tolerant of the small header/parameter inconsistencies real
  systems write).
* SGI/MIPS (big-endian) files, which ezc3d refuses, are read with the ``c3d``
  package (py-c3d), which parses every processor type but reads frame by frame
  in Python (4–5 times slower than ezc3d on a 120-s recording,
  ``benchmarks/bench_c3d.py``) and rejects files whose header and parameters
  disagree.
* :func:`read_c3d_header` reads the parameter section alone with py-c3d (a
  few ms instead of a full read), and the whole file with ezc3d when py-c3d
  rejects it.

ezc3d returns the frames it found in a truncated file without a word and
loops on a file cut inside its parameter section: :func:`read_c3d` checks the
parameter section's length first and the frame count a file declares after.

Points are stored as integers scaled by ``POINT:SCALE`` or as float32
(negative scale) in the unit of ``POINT:UNITS`` (``mm``, ``cm`` or ``m``,
padded with spaces). A point whose residual word is negative is missing (NaN).
The first ``POINT:USED`` labels name the points (the standard lets ``LABELS``
be longer and continue in ``LABELS2``, ``LABELS3``…). Analog channels are
ignored.
"""

from __future__ import annotations

import io
import os
import struct
import warnings
from pathlib import Path

import numpy as np

from .errors import RecordingFormatError

UNIT_TO_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}
PROCESSORS = {84: "INTEL", 85: "DEC", 86: "MIPS"}


def _processor(path: Path) -> str | None:
    """The processor type the parameter section's 4th byte names (None when it names none).

    Also checks that the file holds the whole parameter section its first bytes
    announce: ezc3d loops forever on a file cut inside it.
    """
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            head = fh.read(2)
            if len(head) < 2 or head[1] != 0x50 or head[0] < 1:
                raise RecordingFormatError(path, "not a C3D file (its second byte is not the C3D key 0x50)")
            start = (head[0] - 1) * 512
            fh.seek(start)
            section = fh.read(4)
    except OSError as exc:
        raise RecordingFormatError(path, f"cannot read file: {exc.strerror or exc}") from None
    if len(section) < 4 or size < start + 512 * max(section[2], 1):
        raise RecordingFormatError(path, f"truncated C3D file: {size} bytes end inside the parameter section")
    return PROCESSORS.get(section[3])


def _declared_frames(path: Path, processor: str | None) -> int | None:
    """The number of frames the file declares, independently of the frames a library managed to read.

    py-c3d's count (header, ``TRIAL:ACTUAL_END_FIELD``, ``POINT:LONG_FRAMES``,
    ``POINT:FRAMES``) when it parses the file, else the header's first and last
    frame words (None when the 16-bit last frame is saturated by a long file).
    """
    try:
        return _py_c3d_header(path)["frames"]
    except (RecordingFormatError, ValueError, TypeError):
        pass
    with open(path, "rb") as fh:
        raw = fh.read(10)
    first, last = struct.unpack((">" if processor == "MIPS" else "<") + "HH", raw[6:10])
    return None if last >= 0xFFFF else last - first + 1


def _py_c3d_reader(path: Path, fh=None):
    """A py-c3d reader (header and parameters parsed, no frames read) over ``fh``, or the file's bytes."""
    import c3d

    try:
        if fh is None:
            fh = io.BytesIO(path.read_bytes())
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # py-c3d warns about absent analog data
            return c3d.Reader(fh)
    except Exception as exc:  # a third-party parser fails in many ways on a bad file
        raise RecordingFormatError(path, f"not a readable C3D file (c3d: {type(exc).__name__}: {exc})") from None


def _py_c3d_header(path: Path) -> dict:
    """Metadata through py-c3d, reading the parameter section only."""
    try:
        with open(path, "rb") as fh:
            return _py_c3d_meta(path, _py_c3d_reader(path, fh))
    except OSError as exc:
        raise RecordingFormatError(path, f"cannot read file: {exc.strerror or exc}") from None


def _py_c3d_strings(reader):
    def get(name: str) -> list[str] | None:
        p = reader.get(f"POINT:{name}")
        if p is None:
            return None
        return [p.string_value] if len(p.dimensions) <= 1 else [str(s) for s in p.string_array]

    return get


def _ezc3d_strings(c):
    point = c["parameters"]["POINT"]

    def get(name: str) -> list[str] | None:
        if name not in point:
            return None
        return [str(s) for s in point[name]["value"]]

    return get


def _point_meta(path: Path, strings, used: int, rate: float) -> dict:
    """Labels (the first USED), metres per file unit and rate from the POINT parameters."""
    if used <= 0:
        raise RecordingFormatError(path, "the C3D file holds no 3-D points (POINT:USED is 0)")
    if not (np.isfinite(rate) and rate > 0):
        raise RecordingFormatError(path, f"POINT:RATE is {rate}, not a positive rate")
    labels: list[str] = []
    for k in range(1, 100):
        chunk = strings("LABELS" if k == 1 else f"LABELS{k}")
        if chunk is None:
            break
        labels.extend(s.strip() for s in chunk)
    if len(labels) < used:
        raise RecordingFormatError(
            path, f"POINT:LABELS (with LABELS2…) name {len(labels)} points but POINT:USED is {used}"
        )
    units = strings("UNITS")
    if not units:
        raise RecordingFormatError(path, "no POINT:UNITS parameter: the unit of the points is unknown")
    unit = units[0].strip().lower()
    if unit not in UNIT_TO_M:
        raise RecordingFormatError(path, f"POINT:UNITS is {units[0]!r}; expected one of {sorted(UNIT_TO_M)}")
    return {"labels": labels[:used], "used": used, "rate_hz": float(rate), "to_m": UNIT_TO_M[unit]}


def _py_c3d_meta(path: Path, reader) -> dict:
    try:
        used, rate, frames = int(reader.point_used), float(reader.point_rate), int(reader.frame_count)
    except Exception as exc:
        raise RecordingFormatError(path, f"C3D POINT parameters unreadable ({type(exc).__name__}: {exc})") from None
    return {**_point_meta(path, _py_c3d_strings(reader), used, rate), "frames": frames}


def _ezc3d_read(path: Path) -> tuple[dict, np.ndarray]:
    """Metadata and points (file units, frames × points × 3, NaN where missing) through ezc3d."""
    import ezc3d

    try:
        c = ezc3d.c3d(os.fspath(path))
        point = c["parameters"]["POINT"]
        used = int(point["USED"]["value"][0])
        rate = float(point["RATE"]["value"][0]) if "RATE" in point else float(c["header"]["points"]["frame_rate"])
        pts = np.asarray(c["data"]["points"], dtype=np.float64)[:3].transpose(2, 1, 0)  # frames × points × 3
        residual = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)
    except Exception as exc:  # a third-party parser fails in many ways on a bad file
        raise RecordingFormatError(path, f"not a readable C3D file (ezc3d: {exc})") from None
    meta = {**_point_meta(path, _ezc3d_strings(c), used, rate), "frames": pts.shape[0]}
    if residual.size:
        pts[residual[0].T < 0] = np.nan
    return meta, np.ascontiguousarray(pts)


def _py_c3d_points(path: Path, reader) -> np.ndarray:
    """Points (file units, frames × points × 3, NaN where missing) through py-c3d."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            frames = [p[:, :4] for _, p, _ in reader.read_frames(copy=True)]
    except Exception as exc:
        raise RecordingFormatError(path, f"C3D frames unreadable (c3d: {type(exc).__name__}: {exc})") from None
    if not frames:
        return np.zeros((0, int(reader.point_used), 3))
    arr = np.stack(frames).astype(np.float64)
    pts = arr[:, :, :3]
    pts[arr[:, :, 3] < 0] = np.nan
    return np.ascontiguousarray(pts)


def read_c3d_header(path: str | os.PathLike, *, ezc3d_fallback: bool = True) -> dict:
    """Labels, rate and frame count of a C3D file, reading its parameters only.

    Parameters
    ----------
    path : path-like
        A C3D file.
    ezc3d_fallback : bool
        When py-c3d rejects the file (it is stricter about header/parameter
        agreement), read it whole with ezc3d; with False, raise py-c3d's error
        (py-c3d is pure Python: the call is then safe in-process).

    Returns
    -------
    dict
        ``labels`` (the first ``POINT:USED`` labels, stripped), ``rate_hz``,
        ``frames`` and ``processor`` (``"INTEL"``, ``"DEC"`` or ``"MIPS"``).
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingFormatError(path, "no such file")
    proc = _processor(path)
    try:
        meta = _py_c3d_header(path)
    except RecordingFormatError:
        if proc == "MIPS" or not ezc3d_fallback:
            raise
        meta, _ = _ezc3d_read(path)  # py-c3d is stricter than ezc3d on header/parameter agreement
    return {"labels": meta["labels"], "rate_hz": meta["rate_hz"], "frames": meta["frames"], "processor": proc}


def read_c3d(path: str | os.PathLike) -> tuple[list[str], np.ndarray, float]:
    """Read the 3-D points of a C3D file.

    Parameters
    ----------
    path : path-like
        A C3D file of any processor type (Intel, DEC, SGI/MIPS), integer or
        float storage.

    Returns
    -------
    labels : list of str
        The first ``POINT:USED`` labels (``LABELS`` then ``LABELS2``…), stripped
        of padding, in file order; duplicates are left for the caller to judge.
    xyz : ndarray, shape (frames, points, 3)
        Positions in metres (converted from ``POINT:UNITS``); NaN where the
        point's residual is negative (missing).
    rate_hz : float
        ``POINT:RATE``.

    Raises
    ------
    RecordingFormatError
        When the file is not a readable C3D file, has no points, fewer labels
        than points, or an unknown unit.
    """
    path = Path(path)
    if not path.is_file():
        raise RecordingFormatError(path, "no such file")
    proc = _processor(path)
    if proc == "MIPS":
        reader = _py_c3d_reader(path)
        meta = _py_c3d_meta(path, reader)
        pts = _py_c3d_points(path, reader)
        declared = meta["frames"]
    else:
        meta, pts = _ezc3d_read(path)
        declared = _declared_frames(path, proc)  # ezc3d shortens a truncated file silently
    if declared is not None and pts.shape[0] != declared:
        raise RecordingFormatError(
            path, f"the file declares {declared} frames but holds data for {pts.shape[0]} (truncated?)"
        )
    if pts.shape[1] != meta["used"]:
        raise RecordingFormatError(path, f"the data hold {pts.shape[1]} points but POINT:USED is {meta['used']}")
    pts *= meta["to_m"]
    pts[np.isnan(pts).any(axis=2)] = np.nan
    return meta["labels"], pts, meta["rate_hz"]


def write_c3d(path: str | os.PathLike, labels: list[str], xyz_m: np.ndarray, rate_hz: float) -> None:
    """Write markers (metres) as an Intel float C3D file in mm; NaN is written as a missing point."""
    import ezc3d

    xyz_m = np.asarray(xyz_m, dtype=np.float64)
    n, m, _ = xyz_m.shape
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [float(rate_hz)]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    pts = np.ones((4, m, n))
    pts[:3] = xyz_m.transpose(2, 1, 0) * 1e3
    c["data"]["points"] = pts
    c.write(os.fspath(path))
