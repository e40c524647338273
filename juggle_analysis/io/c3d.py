"""C3D files through ezc3d (the pyomeca project's maintained C3D reader/writer).

C3D stores points as float32 in the unit of ``POINT:UNITS`` (mm here); ezc3d
reports missing points as NaN.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import RecordingFormatError

_UNIT_TO_M = {"mm": 1e-3, "m": 1.0, "cm": 1e-2}


def read_c3d(path: str | os.PathLike) -> tuple[list[str], np.ndarray, float]:
    """Read a C3D file: ``(labels, xyz in metres (frames × markers × 3), rate_hz)``."""
    import ezc3d

    path = Path(path)
    if not path.is_file():
        raise RecordingFormatError(path, "no such file")
    try:
        c = ezc3d.c3d(os.fspath(path))
    except (OSError, RuntimeError, ValueError) as exc:
        raise RecordingFormatError(path, f"not a readable C3D file ({exc})") from None
    point = c["parameters"]["POINT"]
    labels = [str(s).strip() for s in point["LABELS"]["value"]]
    rate = float(point["RATE"]["value"][0])
    units = [str(u).strip() for u in point.get("UNITS", {}).get("value", ["mm"])] or ["mm"]
    if units[0] not in _UNIT_TO_M:
        raise RecordingFormatError(path, f"unknown POINT:UNITS {units[0]!r}")
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, markers, frames)
    if pts.shape[1] != len(labels):
        raise RecordingFormatError(path, f"{len(labels)} POINT:LABELS for {pts.shape[1]} points")
    dup = sorted({s for s in labels if labels.count(s) > 1})
    if dup:
        raise RecordingFormatError(path, f"duplicate marker labels {dup}")
    xyz = np.ascontiguousarray(pts[:3].transpose(2, 1, 0)) * _UNIT_TO_M[units[0]]
    xyz[np.isnan(xyz).any(axis=2)] = np.nan
    return labels, xyz, rate


def write_c3d(path: str | os.PathLike, labels: list[str], xyz_m: np.ndarray, rate_hz: float) -> None:
    """Write markers (metres) as a C3D file in mm; NaN is written as a missing point."""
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
