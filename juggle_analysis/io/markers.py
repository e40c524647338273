"""Format-independent marker reading and writing (format chosen by extension)."""

from __future__ import annotations

import os
import re
import struct
from pathlib import Path

import numpy as np

from .c3d import read_c3d, read_c3d_header, write_c3d
from .data import MarkerData
from .errors import RecordingFormatError
from .labels import check_label_map, duplicate_message, map_labels
from .n3d import read_n3d, read_n3d_header, write_n3d
from .ndi_tsv import read_ndi_tsv, read_ndi_tsv_header, write_ndi_tsv
from .safe import MAX_ABS_COORDINATE_M, MAX_DATA_BYTES, check_input_file, duplicates, run_isolated

MARKER_EXTENSIONS = (".n3d", ".tsv", ".csv", ".c3d")
_SUFFIX = re.compile(r"_optotrak$")
_C3D_PROCESSORS = {84: "<", 85: "<", 86: ">"}  # Intel, DEC (little-endian words), SGI/MIPS (big-endian)


def _c3d_size_check(path: Path) -> None:
    """Refuse a C3D file shorter than its header's frame count needs (a cut file reads as a shorter one).

    The header (C3D standard, words 1–10) gives the parameter block, the point
    count, the analog samples per frame, the first and last frame, the scale
    factor (its sign: integer or float storage) and the first data block.
    Files of more than 65,535 frames keep their count elsewhere and are not
    checked here.
    """
    with open(path, "rb") as fh:
        head = fh.read(512)
        if len(head) < 512:
            raise RecordingFormatError(path, f"truncated C3D header: {len(head)} bytes, need 512")
        fh.seek((head[0] - 1) * 512 + 3 if head[0] >= 1 else 3)
        proc = fh.read(1)
    if head[1] != 0x50:
        raise RecordingFormatError(path, f"not a C3D file: header byte 2 is {head[1]}, expected 80")
    order = _C3D_PROCESSORS.get(proc[0] if proc else -1)
    if order is None:
        return  # the reader reports the unknown processor type
    points, analog, first, last = struct.unpack(order + "4H", head[2:10])
    # the scale factor (bytes 12-15): its sign bit is in byte 15 (IEEE little-endian), 13 (DEC: two
    # little-endian words, sign in the first) or 12 (IEEE big-endian); negative = float storage
    sign_byte = head[{84: 15, 85: 13, 86: 12}[proc[0]]]
    word = 4 if sign_byte & 0x80 else 2
    (data_start,) = struct.unpack(order + "H", head[16:18])
    if last == 0xFFFF or last < first or data_start < 1:
        return
    frames = last - first + 1
    need = (data_start - 1) * 512 + frames * (4 * points + analog) * word
    size = path.stat().st_size
    if size < need:
        raise RecordingFormatError(
            path,
            f"truncated C3D file: the header declares {frames} frames of {points} points and {analog} analog "
            f"samples ({need} bytes up to the end of the data) but the file holds {size} bytes",
        )


def _read_c3d_guarded(path: Path):
    """``read_c3d`` in a child process with a time limit, after the size checks (ezc3d is native code)."""
    check_input_file(path, MAX_DATA_BYTES)
    _c3d_size_check(path)
    return run_isolated(read_c3d, path, path=path, what="the C3D reader (ezc3d)")


def _read_c3d_header_guarded(path: Path) -> dict:
    """``read_c3d_header``: py-c3d (pure Python) in-process, else ezc3d in a child process with a time limit."""
    check_input_file(path, MAX_DATA_BYTES)
    _c3d_size_check(path)
    try:
        return read_c3d_header(path, ezc3d_fallback=False)
    except RecordingFormatError:
        return run_isolated(read_c3d_header, path, path=path, what="the C3D header reader (ezc3d)")


def _check_values(path: Path, labels: list[str], xyz: np.ndarray) -> None:
    """Every coordinate finite (NaN = missing) and within :data:`MAX_ABS_COORDINATE_M`."""
    with np.errstate(invalid="ignore"):
        bad = np.isinf(xyz) | (np.abs(xyz) > MAX_ABS_COORDINATE_M)
    if bad.any():
        f, m, a = (int(i[0]) for i in np.nonzero(bad))
        raise RecordingFormatError(
            path,
            f"frame {f + 1}, marker {labels[m]!r}, {'xyz'[a]}: coordinate {xyz[f, m, a]!r} m is not finite or "
            f"beyond ±{MAX_ABS_COORDINATE_M:g} m",
        )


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
    """``{"labels": list | None, "n_markers", "rate_hz", "frames"}`` read cheaply (no frames read).

    ``labels`` are the file's own labels (None for ``.n3d``), before any label map.
    """
    path = Path(path)
    ext = _ext(path)
    if ext == ".n3d":
        h = read_n3d_header(path)
        return {"labels": None, "n_markers": h["items"], "rate_hz": h["rate_hz"], "frames": h["frames"]}
    if ext in (".tsv", ".csv"):
        h = read_ndi_tsv_header(path)
        return {"labels": h["labels"], "n_markers": len(h["labels"]), "rate_hz": h["rate_hz"], "frames": h["frames"]}
    h = _read_c3d_header_guarded(path)
    return {"labels": h["labels"], "n_markers": len(h["labels"]), "rate_hz": h["rate_hz"], "frames": h["frames"]}


def read_markers(
    path: str | os.PathLike,
    labels: list[str] | None = None,
    *,
    expected_rate_hz: float | None = None,
    label_map: dict[str, str] | None = None,
) -> MarkerData:
    """Read a marker file (``.n3d``, NDI ``.tsv``/``.csv`` export, or ``.c3d``) into metres.

    Parameters
    ----------
    path : path-like
        The marker file; the format is chosen by the extension.
    labels : list of str, optional
        The file's labels. For ``.n3d`` (no labels in the file) they name the
        markers; when omitted they come from the recording's sidecar
        (``markers``). For labelled formats, when given, they must equal the
        file's labels.
    expected_rate_hz : float, optional
        Checked against the file's rate; by default the sidecar's
        ``optotrak_rate_hz`` when a sidecar sits beside the file.
    label_map : dict, optional
        ``{lab label: study label}`` applied after reading (see
        :mod:`juggle_analysis.io.labels`: ``"LABEL#k"`` keys name the k-th
        occurrence of a repeated label, an empty name drops the marker); by
        default the sidecar's ``label_map``.

    Returns
    -------
    MarkerData
        Positions in metres under the mapped labels.

    Raises
    ------
    RecordingFormatError
        For an unreadable file, labels that differ from ``labels``, labels
        duplicated after the map (the message lists the file's labels), or a
        rate that disagrees with ``expected_rate_hz``.
    """
    path = Path(path)
    ext = _ext(path)
    check_input_file(path, MAX_DATA_BYTES)
    sidecar = None
    side = sidecar_path_for(path)
    if side.is_file() and (labels is None or expected_rate_hz is None or label_map is None):
        from .sidecar import read_sidecar

        sidecar = read_sidecar(side)
    if label_map is None and sidecar is not None:
        label_map = sidecar.get("label_map")
    label_map = check_label_map(label_map, side if sidecar is not None else None)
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
        file_labels, xyz, rate = read_ndi_tsv(path) if ext in (".tsv", ".csv") else _read_c3d_guarded(path)
        if labels is None and sidecar is not None:
            labels = sidecar["markers"]
        if labels is not None and list(labels) != file_labels:
            raise RecordingFormatError(path, f"marker labels {file_labels} differ from the expected {list(labels)}")
    kept, mapped = map_labels(file_labels, label_map)
    if duplicates(mapped):
        raise RecordingFormatError(path, duplicate_message(file_labels, kept, mapped))
    if not mapped:
        raise RecordingFormatError(path, f"the label map drops every marker of the file (labels {file_labels})")
    _check_values(path, file_labels, xyz)
    if expected_rate_hz is None and sidecar is not None:
        expected_rate_hz = sidecar["optotrak_rate_hz"]
    if expected_rate_hz is not None and abs(rate - expected_rate_hz) > 1e-6 * expected_rate_hz:
        raise RecordingFormatError(path, f"the file's rate is {rate:g} Hz but the sidecar says {expected_rate_hz:g} Hz")
    if len(kept) != len(file_labels):
        xyz = np.ascontiguousarray(xyz[:, kept, :])
    return MarkerData(labels=mapped, rate_hz=rate, xyz=xyz)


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
