"""NDI floating-point 3D files (``.n3d``), SPEC §3.

Layout (little-endian): a 256-byte header, then ``frames × items × subitems``
float32 values (x, y, z in mm). A value below −1e25 is a missing marker; NDI
writes −3.697314e28. Labels are not stored in the file.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

import numpy as np

from .errors import RecordingFormatError
from .safe import MAX_ABS_COORDINATE_M

#: uint8 file type; int16 items; int16 subitems; int32 frames; float32 frequency;
#: char[60] user comments; char[60] system comments; char[30] description;
#: int16 cutoff filter frequency; char[8] collection time; 2 bytes;
#: char[8] collection date; char[73] extended header.
HEADER = struct.Struct("<Bhhif60s60s30sh8s2s8s73s")
HEADER_SIZE = 256
FILE_TYPE = 32
MISSING = np.float32(-3.697314e28)
MISSING_THRESHOLD = -1e25
assert HEADER.size == HEADER_SIZE


def read_n3d_header(path: str | os.PathLike) -> dict:
    """Parse and check the header of an ``.n3d`` file (no data read).

    Returns a dict with ``items``, ``subitems``, ``frames``, ``rate_hz`` and the
    text fields. Raises :class:`RecordingFormatError` when the header is
    truncated, of the wrong type, or its counts disagree with the file size.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            raw = fh.read(HEADER_SIZE)
    except OSError as exc:
        raise RecordingFormatError(path, f"cannot read file: {exc.strerror or exc}") from None
    if len(raw) < HEADER_SIZE:
        raise RecordingFormatError(path, f"truncated n3d header: {len(raw)} bytes, need {HEADER_SIZE}")
    (ftype, items, subitems, frames, freq, user, system, desc, cutoff, ctime, _pad, cdate, ext) = HEADER.unpack(raw)
    if ftype != FILE_TYPE:
        raise RecordingFormatError(path, f"not an NDI 3D file: file type byte is {ftype}, expected {FILE_TYPE}")
    if items < 0 or frames < 0:
        raise RecordingFormatError(path, f"negative counts in header (items={items}, frames={frames})")
    if subitems != 3:
        raise RecordingFormatError(path, f"header says {subitems} subitems per marker, expected 3 (x, y, z)")
    if not (np.isfinite(freq) and freq > 0):
        raise RecordingFormatError(path, f"header frequency {freq} is not a positive number")
    expected = HEADER_SIZE + 4 * items * subitems * frames
    if size != expected:
        raise RecordingFormatError(
            path,
            f"header counts ({frames} frames × {items} markers × 3 float32 = {expected - HEADER_SIZE} bytes) "
            f"do not match the file size ({size - HEADER_SIZE} data bytes)"
            + ("; the file is truncated" if size < expected else ""),
        )

    def text(b: bytes) -> str:
        return b.split(b"\0", 1)[0].decode("latin-1").strip()

    return {
        "items": int(items),
        "subitems": int(subitems),
        "frames": int(frames),
        "rate_hz": float(freq),
        "user_comments": text(user),
        "system_comments": text(system),
        "description": text(desc),
        "cutoff_hz": int(cutoff),
        "collection_time": text(ctime),
        "collection_date": text(cdate),
    }


def read_n3d(path: str | os.PathLike) -> tuple[np.ndarray, float]:
    """Read an ``.n3d`` file: ``(xyz in metres, frames × items × 3 float64, rate_hz)``.

    Missing markers (values below −1e25) become NaN in all three coordinates.
    The header is checked against the file size before any data is allocated.
    Any other value must be a coordinate within ±``MAX_ABS_COORDINATE_M``: a NaN, an
    infinity or a larger value is a :class:`RecordingFormatError` naming the frame, the
    item and the axis, even in a sample that another of its coordinates marks missing.
    """
    head = read_n3d_header(path)
    n = head["frames"] * head["items"] * 3
    raw = np.fromfile(path, dtype="<f4", count=n, offset=HEADER_SIZE)
    missing = raw < MISSING_THRESHOLD
    with np.errstate(invalid="ignore"):
        bad = ~missing & ~(np.abs(raw) <= MAX_ABS_COORDINATE_M * 1e3)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        f, m, a = (int(k) for k in np.unravel_index(i, (head["frames"], head["items"], 3)))
        raise RecordingFormatError(
            path,
            f"frame {f + 1}, item {m + 1}, {'xyz'[a]}: value {float(raw[i])!r} mm is neither a coordinate "
            f"within ±{MAX_ABS_COORDINATE_M:g} m nor NDI's missing value (below −1e25)",
        )
    low = np.flatnonzero(missing)
    xyz = raw.astype(np.float64).reshape(head["frames"], head["items"], 3)
    xyz *= 1e-3
    if low.size:  # a missing coordinate makes the whole marker sample missing
        xyz.reshape(-1, 3)[low // 3] = np.nan
    return xyz, head["rate_hz"]


def _field(s: str, size: int) -> bytes:
    return s.encode("latin-1", "replace")[:size]


def write_n3d(
    path: str | os.PathLike,
    xyz_m: np.ndarray,
    rate_hz: float,
    *,
    description: str = "",
    user_comments: str = "",
    collection_time: str = "",
    collection_date: str = "",
) -> None:
    """Write metres (frames × markers × 3) as an ``.n3d`` file in mm, NaN → NDI's missing value."""
    xyz_m = np.asarray(xyz_m, dtype=np.float64)
    if xyz_m.ndim != 3 or xyz_m.shape[2] != 3:
        raise ValueError(f"xyz must be frames x markers x 3, got {xyz_m.shape}")
    frames, items, _ = xyz_m.shape
    if items > 32767:
        raise ValueError(f"{items} markers do not fit the int16 item count of an n3d header")
    header = HEADER.pack(
        FILE_TYPE,
        items,
        3,
        frames,
        float(rate_hz),
        _field(user_comments, 60),
        _field("juggle-analysis", 60),
        _field(description, 30),
        0,
        _field(collection_time, 8),
        b"\0\0",
        _field(collection_date, 8),
        b"",
    )
    data = (xyz_m * 1e3).astype("<f4")
    data[np.isnan(xyz_m).any(axis=2)] = MISSING
    with open(path, "wb") as fh:
        fh.write(header)
        fh.write(data.tobytes())
