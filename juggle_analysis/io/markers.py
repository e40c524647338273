"""Format-independent marker reading and writing (format chosen by extension)."""

from __future__ import annotations

import os
import re
from pathlib import Path

from .c3d import read_c3d, write_c3d
from .data import MarkerData
from .errors import RecordingFormatError
from .n3d import read_n3d, read_n3d_header, write_n3d
from .ndi_tsv import read_ndi_tsv, read_ndi_tsv_header, write_ndi_tsv

MARKER_EXTENSIONS = (".n3d", ".tsv", ".csv", ".c3d")
_SUFFIX = re.compile(r"_optotrak$")


def sidecar_path_for(path: str | os.PathLike) -> Path:
    """The sidecar JSON of a recording file: its stem without ``_optotrak``/``_eye``/``_events``."""
    path = Path(path)
    stem = re.sub(r"_(optotrak|eye|events)$", "", path.stem)
    return path.with_name(stem + ".json")


def _ext(path: Path) -> str:
    ext = path.suffix.lower()
    if ext not in MARKER_EXTENSIONS:
        raise RecordingFormatError(path, f"unknown marker file extension {ext!r} (expected one of {MARKER_EXTENSIONS})")
    return ext


def read_markers_header(path: str | os.PathLike) -> dict:
    """``{"labels": list | None, "n_markers", "rate_hz", "frames"}`` read cheaply (whole file for C3D)."""
    path = Path(path)
    ext = _ext(path)
    if ext == ".n3d":
        h = read_n3d_header(path)
        return {"labels": None, "n_markers": h["items"], "rate_hz": h["rate_hz"], "frames": h["frames"]}
    if ext in (".tsv", ".csv"):
        h = read_ndi_tsv_header(path)
        return {"labels": h["labels"], "n_markers": len(h["labels"]), "rate_hz": h["rate_hz"], "frames": h["frames"]}
    labels, xyz, rate = read_c3d(path)
    return {"labels": labels, "n_markers": len(labels), "rate_hz": rate, "frames": xyz.shape[0]}


def read_markers(
    path: str | os.PathLike, labels: list[str] | None = None, *, expected_rate_hz: float | None = None
) -> MarkerData:
    """Read a marker file (``.n3d``, NDI ``.tsv``/``.csv`` export, or ``.c3d``) into metres.

    For ``.n3d`` (no labels in the file) the labels come from ``labels`` or,
    when omitted, from the recording's sidecar (``markers``). For labelled
    formats ``labels``, when given, must equal the file's labels. The rate is
    checked against ``expected_rate_hz`` (or the sidecar's ``optotrak_rate_hz``
    when a sidecar sits beside the file).
    """
    path = Path(path)
    ext = _ext(path)
    if not path.is_file():
        raise RecordingFormatError(path, "no such file")
    sidecar = None
    side = sidecar_path_for(path)
    if side.is_file() and (labels is None or expected_rate_hz is None):
        from .sidecar import read_sidecar

        sidecar = read_sidecar(side)
    if ext == ".n3d":
        xyz, rate = read_n3d(path)
        if labels is None:
            if sidecar is None:
                raise RecordingFormatError(
                    path, "an .n3d file has no labels: pass labels= or put its sidecar JSON beside it"
                )
            labels = sidecar["markers"]
        labels = list(labels)
        if len(labels) != xyz.shape[1]:
            raise RecordingFormatError(
                path, f"the file holds {xyz.shape[1]} markers but {len(labels)} labels were given"
            )
        file_labels = labels
    else:
        file_labels, xyz, rate = read_ndi_tsv(path) if ext in (".tsv", ".csv") else read_c3d(path)
        if labels is None and sidecar is not None:
            labels = sidecar["markers"]
        if labels is not None and list(labels) != file_labels:
            raise RecordingFormatError(path, f"marker labels {file_labels} differ from the expected {list(labels)}")
    dup = sorted({s for s in file_labels if file_labels.count(s) > 1})
    if dup:
        raise RecordingFormatError(path, f"duplicate marker labels {dup}")
    if expected_rate_hz is None and sidecar is not None:
        expected_rate_hz = sidecar["optotrak_rate_hz"]
    if expected_rate_hz is not None and abs(rate - expected_rate_hz) > 1e-6 * expected_rate_hz:
        raise RecordingFormatError(path, f"the file's rate is {rate:g} Hz but the sidecar says {expected_rate_hz:g} Hz")
    return MarkerData(labels=file_labels, rate_hz=rate, xyz=xyz)


def write_markers(path: str | os.PathLike, data: MarkerData, **n3d_fields) -> None:
    """Write ``data`` in the format of the extension (mm on disk)."""
    path = Path(path)
    ext = _ext(path)
    if ext == ".n3d":
        write_n3d(path, data.xyz, data.rate_hz, **n3d_fields)
    elif ext in (".tsv", ".csv"):
        write_ndi_tsv(path, data.labels, data.xyz, data.rate_hz)
    else:
        write_c3d(path, data.labels, data.xyz, data.rate_hz)
