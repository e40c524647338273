"""NDI First Principles text export (``.tsv`` / ``.csv``), SPEC §3.

::

    Number of frames: 500
    Frequency: 50
    Units: mm
    <blank>
    Frame\tBeam1 x\tBeam1 y\tBeam1 z\t...
    1\t486.618957520\t-560.735656738\t...\t        (one row per frame, trailing delimiter)

An empty cell is a missing value. Frames are numbered from 1.
"""

from __future__ import annotations

import io
import os
import re
from pathlib import Path

import numpy as np
import pandas as pd

from .errors import RecordingFormatError
from .safe import MAX_DATA_BYTES, check_input_file, duplicates

_PREAMBLE = (
    ("Number of frames", re.compile(r"^Number of frames:\s*(\d+)\s*$")),
    ("Frequency", re.compile(r"^Frequency:\s*([0-9.eE+-]+)\s*$")),
    ("Units", re.compile(r"^Units:\s*(\S+)\s*$")),
)
_UNIT_TO_M = {"mm": 1e-3, "m": 1.0, "cm": 1e-2}


def _delimiter(path: Path) -> str:
    return "," if path.suffix.lower() == ".csv" else "\t"


def _read_preamble(path: Path, lines: list[str]) -> tuple[int, float, float, list[str]]:
    if len(lines) < 5:
        raise RecordingFormatError(path, f"truncated NDI export: {len(lines)} lines, the header needs 5")
    values = []
    for i, (name, rx) in enumerate(_PREAMBLE):
        m = rx.match(lines[i].strip("\r"))
        if not m:
            raise RecordingFormatError(path, f"line {i + 1}: expected '{name}: …', got {lines[i][:60]!r}")
        values.append(m.group(1))
    n_frames = int(values[0])
    try:
        rate = float(values[1])
    except ValueError:
        raise RecordingFormatError(path, f"line 2: frequency {values[1]!r} is not a number") from None
    if not (np.isfinite(rate) and rate > 0):
        raise RecordingFormatError(path, f"line 2: frequency {rate} is not positive")
    unit = values[2]
    if unit not in _UNIT_TO_M:
        raise RecordingFormatError(path, f"line 3: unknown unit {unit!r} (expected one of {sorted(_UNIT_TO_M)})")
    if lines[3].strip("\r").strip():
        raise RecordingFormatError(path, f"line 4: expected a blank line, got {lines[3][:60]!r}")
    return n_frames, rate, _UNIT_TO_M[unit], values


def _parse_header(path: Path, line: str, delim: str) -> list[str]:
    cells = line.rstrip("\r\n").split(delim)
    if cells and cells[-1] == "":
        cells = cells[:-1]
    if not cells or cells[0] != "Frame":
        raise RecordingFormatError(path, f"line 5: the column header must start with 'Frame', got {line[:60]!r}")
    coords = cells[1:]
    if len(coords) % 3:
        raise RecordingFormatError(path, f"line 5: {len(coords)} coordinate columns is not a multiple of 3")
    labels = []
    for j in range(0, len(coords), 3):
        names = []
        for axis, cell in zip("xyz", coords[j : j + 3], strict=True):
            if not cell.endswith(f" {axis}"):
                raise RecordingFormatError(path, f"line 5: column {cell!r} should be '<marker> {axis}'")
            names.append(cell[:-2])
        if len(set(names)) != 1 or not names[0]:
            raise RecordingFormatError(path, f"line 5: columns {coords[j : j + 3]} are not x, y, z of one marker")
        labels.append(names[0])
    dup = duplicates(labels)
    if dup:
        raise RecordingFormatError(path, f"duplicate marker labels {dup}")
    return labels


def read_ndi_tsv_header(path: str | os.PathLike) -> dict:
    """Labels, rate and frame count from the header lines only."""
    path = Path(path)
    check_input_file(path, MAX_DATA_BYTES)
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            lines = [fh.readline() for _ in range(5)]
    except OSError as exc:
        raise RecordingFormatError(path, f"cannot read file: {exc.strerror or exc}") from None
    lines = [ln for ln in lines if ln != ""]
    n_frames, rate, _, _ = _read_preamble(path, lines)
    labels = _parse_header(path, lines[4], _delimiter(path))
    return {"labels": labels, "rate_hz": rate, "frames": n_frames}


def read_ndi_tsv(path: str | os.PathLike) -> tuple[list[str], np.ndarray, float]:
    """Read an NDI export: ``(labels, xyz in metres (frames × markers × 3), rate_hz)``."""
    path = Path(path)
    delim = _delimiter(path)
    check_input_file(path, MAX_DATA_BYTES)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError as exc:
        raise RecordingFormatError(path, f"not a text file ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise RecordingFormatError(path, f"cannot read file: {exc.strerror or exc}") from None
    head, body = _split_lines(text, 5)
    n_frames, rate, scale, _ = _read_preamble(path, head)
    if len(head) < 5:
        raise RecordingFormatError(path, "truncated NDI export: no column header")
    labels = _parse_header(path, head[4], delim)
    n_cols = 1 + 3 * len(labels)
    rows = [ln for ln in body.split("\n")]
    while rows and not rows[-1].strip("\r"):
        rows.pop()
    if len(rows) != n_frames:
        raise RecordingFormatError(path, f"header says {n_frames} frames but the file has {len(rows)} data rows")
    # Every row must have exactly n_cols cells, optionally followed by one trailing delimiter.
    counts = np.fromiter((r.rstrip("\r").count(delim) for r in rows), dtype=np.int64, count=len(rows))
    trailing = np.fromiter((r.rstrip("\r").endswith(delim) for r in rows), dtype=bool, count=len(rows))
    cells = counts + 1 - trailing
    bad = np.flatnonzero(cells != n_cols)
    if bad.size:
        i = int(bad[0])
        raise RecordingFormatError(
            path, f"line {i + 6}: ragged row with {int(cells[i])} cells, the header has {n_cols} columns"
        )
    if trailing.any() and not trailing.all():
        # an export ends every row with the delimiter: a row without it was cut inside its last cell
        i = int(np.flatnonzero(~trailing)[0])
        raise RecordingFormatError(
            path, f"line {i + 6}: row does not end with the delimiter as the others do (file cut inside this row?)"
        )
    if n_frames == 0:
        return labels, np.zeros((0, len(labels), 3)), rate
    try:
        table = pd.read_csv(
            io.StringIO("\n".join(rows)),
            sep=delim,
            header=None,
            usecols=range(n_cols),
            dtype=np.float64,
            engine="c",
            na_values=[""],
            keep_default_na=False,
        )
    except ValueError as exc:
        raise RecordingFormatError(path, f"non-numeric cell in the data rows ({exc})") from None
    values = table.to_numpy()
    inf = np.flatnonzero(np.isinf(values).any(axis=1))
    if inf.size:
        raise RecordingFormatError(path, f"line {int(inf[0]) + 6}: a cell is not a finite number")
    frame_no = values[:, 0]
    if np.isnan(frame_no).any() or not np.array_equal(frame_no, np.arange(1, n_frames + 1)):
        raise RecordingFormatError(path, "the Frame column must number the rows 1, 2, …, N")
    xyz = values[:, 1:].reshape(n_frames, len(labels), 3) * scale
    xyz[np.isnan(xyz).any(axis=2)] = np.nan
    return labels, xyz, rate


def _split_lines(text: str, n: int) -> tuple[list[str], str]:
    """The first ``n`` lines and the rest of the text."""
    head = []
    rest = text
    for _ in range(n):
        line, sep, rest = rest.partition("\n")
        if not sep and not line:
            break
        head.append(line)
        if not sep:
            rest = ""
            break
    return head, rest


def write_ndi_tsv(path: str | os.PathLike, labels: list[str], xyz_m: np.ndarray, rate_hz: float) -> None:
    """Write an NDI First Principles export (mm, 9 decimals, trailing delimiter, empty cell = missing)."""
    path = Path(path)
    delim = _delimiter(path)
    xyz_m = np.asarray(xyz_m, dtype=np.float64)
    n = xyz_m.shape[0]
    rate_txt = f"{rate_hz:g}"
    cols = ["Frame"] + [f"{lab} {a}" for lab in labels for a in "xyz"]
    header = f"Number of frames: {n}\nFrequency: {rate_txt}\nUnits: mm\n\n" + delim.join(cols) + "\n"
    mm = xyz_m.reshape(n, 3 * len(labels)) * 1e3
    df = pd.DataFrame(mm)
    df.insert(0, "Frame", np.arange(1, n + 1))
    df["_trail"] = ""
    body = df.to_csv(sep=delim, header=False, index=False, float_format="%.9f", na_rep="", lineterminator="\n")
    with open(path, "w", encoding="utf-8", newline="") as fh:
        fh.write(header)
        fh.write(body)
