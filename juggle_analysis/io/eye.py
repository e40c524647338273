"""Eye-tracker pupil files and metronome ``*_events.tsv`` (SPEC §3).

:func:`read_eye` reads the study's ``*_eye.tsv`` and Pupil Labs Core
``pupil_positions.csv`` exports (:mod:`juggle_analysis.io.pupil`), told apart
by their header line.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pacsv

from .data import EyeData, EyeSide
from .errors import RecordingFormatError
from .pupil import PUPIL_MIN_CONFIDENCE, is_pupil_header, read_pupil_positions
from .safe import MAX_ABS_PIXEL, MAX_DATA_BYTES, check_input_file

EYE_COLUMNS = ["frame", "time_s", "left_x", "left_y", "left_valid", "right_x", "right_y", "right_valid"]
EVENT_COLUMNS = ["onset_s", "type"]
EVENT_TYPES = {"beep"}


def _read_table(path: Path, columns: list[str], dtypes: dict) -> pd.DataFrame:
    check_input_file(path, MAX_DATA_BYTES)
    try:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline().rstrip("\r\n").split("\t")
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingFormatError(path, f"cannot read file ({exc})") from None
    if header != columns:
        raise RecordingFormatError(path, f"columns are {header}, expected {columns}")
    try:
        df = pd.read_csv(path, sep="\t", dtype=dtypes, keep_default_na=False, na_values=[""], engine="c")
    except (ValueError, pd.errors.ParserError) as exc:
        raise RecordingFormatError(path, f"malformed rows ({str(exc).splitlines()[0]})") from None
    # pandas fills short rows with NaN: detect ragged rows from the raw text.
    with open(path, encoding="utf-8") as fh:
        counts = np.array([ln.rstrip("\r\n").count("\t") for ln in fh if ln.strip()], dtype=np.int64)
    bad = np.flatnonzero(counts != len(columns) - 1)
    if bad.size:
        raise RecordingFormatError(
            path, f"line {int(bad[0]) + 1}: ragged row with {int(counts[bad[0]]) + 1} cells, expected {len(columns)}"
        )
    for col, kind in dtypes.items():
        if kind is np.float64:
            inf = np.flatnonzero(np.isinf(df[col].to_numpy()))
            if inf.size:
                raise RecordingFormatError(path, f"line {int(inf[0]) + 2}: {col} is not a finite number")
    return df


def _check_pixels(path: Path, columns: dict) -> None:
    """Pupil centres (eye-camera pixels) within ±``MAX_ABS_PIXEL`` (NaN = no pupil)."""
    for col, v in columns.items():
        with np.errstate(invalid="ignore"):
            bad = np.flatnonzero(np.abs(v) > MAX_ABS_PIXEL)
        if bad.size:
            raise RecordingFormatError(
                path, f"line {int(bad[0]) + 2}: {col} is {float(v[bad[0]]):g} px, beyond ±{MAX_ABS_PIXEL:g} px"
            )


def _first_line(path: Path) -> str:
    check_input_file(path, MAX_DATA_BYTES)
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.readline()
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingFormatError(path, f"cannot read file ({exc})") from None


def read_eye(
    path: str | os.PathLike, rate_hz: float | None = None, *, min_confidence: float = PUPIL_MIN_CONFIDENCE
) -> EyeData:
    """Read an eye-tracker file: pupil centres (camera pixels), NaN where invalid.

    Parameters
    ----------
    path : path-like
        A ``*_eye.tsv`` (SPEC §3 columns) or a Pupil Labs Core
        ``pupil_positions.csv`` export, recognised by its header.
    rate_hz : float, optional
        The sidecar's ``eye_rate_hz``. For ``*_eye.tsv`` it is checked against
        the sample times (within 1 %); a Pupil Labs export needs it: both eyes
        are put on one clock at this rate.
    min_confidence : float, optional
        Pupil Labs only: the confidence (0–1) a 2-D datum needs to be valid.

    Returns
    -------
    EyeData
        ``time_s`` on the eye tracker's clock (s).
    """
    path = Path(path)
    if is_pupil_header(_first_line(path)):
        return read_pupil_positions(path, rate_hz, min_confidence=min_confidence)
    num = {c: np.float64 for c in EYE_COLUMNS}
    df = _read_table(path, EYE_COLUMNS, num)
    for col in ("frame", "time_s", "left_valid", "right_valid"):
        if df[col].isna().any():
            i = int(np.flatnonzero(df[col].isna().to_numpy())[0])
            raise RecordingFormatError(path, f"line {i + 2}: empty {col}")
    frame = df["frame"].to_numpy()
    if not np.array_equal(frame, np.arange(len(df))):
        raise RecordingFormatError(path, "the frame column must count 0, 1, 2, … without gaps")
    t = df["time_s"].to_numpy()
    if len(t) > 1 and not (np.diff(t) > 0).all():
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise RecordingFormatError(path, f"line {i + 3}: time_s does not increase")
    sides = {}
    for side in ("left", "right"):
        valid = df[f"{side}_valid"].to_numpy()
        if not np.isin(valid, (0, 1)).all():
            raise RecordingFormatError(path, f"{side}_valid must be 0 or 1")
        x, y = df[f"{side}_x"].to_numpy(), df[f"{side}_y"].to_numpy()
        _check_pixels(path, {f"{side}_x": x, f"{side}_y": y})
        missing = (np.isnan(x) | np.isnan(y)) & (valid == 1)
        if missing.any():
            i = int(np.flatnonzero(missing)[0])
            raise RecordingFormatError(path, f"line {i + 2}: {side} eye is valid but has no pupil position")
        sides[side] = EyeSide(x=x.copy(), y=y.copy(), valid=valid == 1)
    if rate_hz is not None and len(t) > 1:
        measured = (len(t) - 1) / (t[-1] - t[0])
        if abs(measured - rate_hz) > 0.01 * rate_hz:
            raise RecordingFormatError(path, f"sample times give {measured:.3f} Hz but the sidecar says {rate_hz:g} Hz")
    return EyeData(time_s=t, left=sides["left"], right=sides["right"], frame=frame.astype(np.int64))


def write_eye(path: str | os.PathLike, data: EyeData) -> None:
    """Write ``*_eye.tsv`` (pixels rounded to 4 decimals, times to 1 µs; x, y empty where invalid).

    Values are rounded in numpy and printed by pyarrow's C++ CSV writer
    (shortest round-trip formatting, so a whole pixel prints as ``-24``),
    six times faster than pandas' ``to_csv`` on a 120-s recording.
    """
    cols = {"frame": pa.array(np.asarray(data.frame, np.int64)), "time_s": pa.array(np.round(data.time_s, 6))}
    for side in ("left", "right"):
        s = data.eye(side)
        valid = np.asarray(s.valid, bool)
        for k, arr in (("x", np.round(s.x, 4)), ("y", np.round(s.y, 4))):
            cols[f"{side}_{k}"] = pa.array(arr, mask=~valid | np.isnan(arr))  # empty, never "nan"
        cols[f"{side}_valid"] = pa.array(valid.astype(np.int64))
    with open(path, "wb") as fh:
        fh.write(("\t".join(cols) + "\n").encode())
        pacsv.write_csv(
            pa.table(cols), fh, pacsv.WriteOptions(include_header=False, delimiter="\t", quoting_style="none")
        )


def read_events(path: str | os.PathLike) -> pd.DataFrame:
    """Read ``*_events.tsv`` (``onset_s`` on the Optotrak clock, ``type``)."""
    path = Path(path)
    df = _read_table(path, EVENT_COLUMNS, {"onset_s": np.float64, "type": str})
    if df["onset_s"].isna().any():
        raise RecordingFormatError(path, "empty onset_s")
    unknown = sorted(set(df["type"].astype(str)) - EVENT_TYPES)
    if unknown:
        raise RecordingFormatError(path, f"unknown event type(s) {unknown}; known: {sorted(EVENT_TYPES)}")
    if len(df) > 1 and not (np.diff(df["onset_s"].to_numpy()) >= 0).all():
        raise RecordingFormatError(path, "onset_s is not sorted")
    return df.astype({"type": str})


def write_events(path: str | os.PathLike, events: pd.DataFrame) -> None:
    """Write ``*_events.tsv``."""
    df = pd.DataFrame({"onset_s": events["onset_s"].map("{:.6f}".format), "type": events["type"].astype(str)})
    df.to_csv(path, sep="\t", index=False, lineterminator="\n")
