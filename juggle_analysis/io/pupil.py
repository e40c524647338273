"""Pupil Labs Core ``pupil_positions.csv`` (Pupil Player's raw-data exporter), SPEC §3.

The export has one comma-separated row per pupil datum: ``pupil_timestamp``
(s, Pupil time, may be negative), ``world_index``, ``eye_id`` (0 = the
wearer's right eye, 1 = the left), ``confidence`` (0–1), ``norm_pos_x/y``,
``diameter``, ``method``, ``ellipse_center_x/y`` (pupil centre, eye-camera
pixels), ``ellipse_axis_a/b``, ``ellipse_angle``, then the 3-D model columns,
empty on 2-D rows. Each camera frame appears once per detector that ran
(``2d c++`` and ``pye3d <version> real-time``, or ``3d c++`` in older
versions), the two eyes' rows interleaved in time order; the two cameras are
not synchronised and their intervals wander.

:func:`read_pupil_positions` puts both eyes on one regular clock
``t_k = t_0 + k / rate`` (``t_0`` the first 2-D datum of either eye, the
nominal rate the sidecar's ``eye_rate_hz``), from the 2-D detector's rows
only (``method`` starting with ``2d``):

* sample k of an eye is valid when one of its 2-D data with confidence
  ≥ ``min_confidence`` lies within half a period of ``t_k``;
* its value is the linear interpolation between the eye's two consecutive
  2-D data around ``t_k`` when both are valid and each lies within one period
  of ``t_k``, else the nearest valid datum (blink edges, dropped frames).

``time_s`` stays on the Pupil clock: the sidecar's ``eye_offset_s`` (eye
clock minus Optotrak clock) converts it, as for the TSV format.

A corrupted export is a :class:`RecordingFormatError` naming the line where it
can: a row with other fields than the header, bytes that are not UTF-8, a used
cell that is not a finite number, an ellipse centre beyond ±``MAX_ABS_PIXEL``,
an eye's 2-D timestamps out of time order, or spans far longer than the data
(``MAX_PERIODS_PER_DATUM``).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path

import numpy as np
import pandas as pd

from .data import EyeData, EyeSide
from .errors import RecordingFormatError
from .safe import MAX_ABS_PIXEL

#: columns the reader needs; an export has more (3-D model, norm_pos, …)
PUPIL_COLUMNS = ["pupil_timestamp", "eye_id", "confidence", "method", "ellipse_center_x", "ellipse_center_y"]
#: the confidence above which Pupil Labs calls a datum useful (their exporter's default threshold)
PUPIL_MIN_CONFIDENCE = 0.6
#: each eye's measured camera rate may differ this much from the nominal rate
RATE_TOLERANCE = 0.10
EYE_OF_ID = {0: "right", 1: "left"}
#: the 2-D data of an eye may span at most this many clock periods per datum (plus a minute):
#: a longer span is a timestamp far off, whose clock would not fit in memory
MAX_PERIODS_PER_DATUM = 4.0


def is_pupil_header(line: str) -> bool:
    """Whether a file's first line is the header of a Pupil Player ``pupil_positions.csv``."""
    cols = [c.strip() for c in line.rstrip("\r\n").split(",")]
    return all(c in cols for c in PUPIL_COLUMNS)


def _read(path: Path) -> pd.DataFrame:
    try:
        df = pd.read_csv(
            path,
            usecols=PUPIL_COLUMNS,
            dtype={"method": str},
            keep_default_na=False,
            na_values=[""],
            engine="c",
        )
    except (OSError, ValueError, pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise RecordingFormatError(path, f"malformed Pupil Labs export ({str(exc).splitlines()[0]})") from None
    if df.empty:
        raise RecordingFormatError(path, "no data rows after the header")
    for col in ("pupil_timestamp", "eye_id", "confidence", "ellipse_center_x", "ellipse_center_y"):
        if not pd.api.types.is_numeric_dtype(df[col]):
            bad = pd.to_numeric(df[col], errors="coerce").isna() & df[col].notna()
            i = int(np.flatnonzero(bad.to_numpy())[0])
            raise RecordingFormatError(path, f"line {i + 2}: {col} is {df[col].iloc[i]!r}, not a number")
        v = df[col].to_numpy(float)
        inf = np.flatnonzero(np.isinf(v))
        if inf.size:
            raise RecordingFormatError(path, f"line {int(inf[0]) + 2}: {col} is not a finite number")
        with np.errstate(invalid="ignore"):
            far = np.flatnonzero(np.abs(v) > MAX_ABS_PIXEL) if col.startswith("ellipse_center") else []
        if len(far):
            i = int(far[0])
            raise RecordingFormatError(path, f"line {i + 2}: {col} is {v[i]:g} px, beyond ±{MAX_ABS_PIXEL:g} px")
    _check_rows(path)
    return df


def _check_rows(path: Path) -> None:
    """Every row has the header's fields (csv.DictWriter writes them all) and the file is UTF-8:
    the CSV parser would fill a row cut short with blank cells and skip the bytes of columns it
    does not read."""
    line = 1
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            rows = csv.reader(fh)
            n_head = len(next(rows, []))
            for line, row in enumerate(rows, start=2):
                if row and len(row) != n_head:
                    raise RecordingFormatError(
                        path,
                        f"line {line}: {len(row)} fields, the header has {n_head}"
                        + (" (the file is cut short)" if len(row) < n_head else ""),
                    )
    except UnicodeDecodeError:
        raise RecordingFormatError(path, f"not UTF-8 text (after line {line})") from None
    except csv.Error as exc:
        raise RecordingFormatError(path, f"line {line + 1}: malformed CSV ({exc})") from None


def _check(path: Path, df: pd.DataFrame) -> None:
    t = df["pupil_timestamp"].to_numpy(float)
    if np.isnan(t).any():
        i = int(np.flatnonzero(np.isnan(t))[0])
        raise RecordingFormatError(path, f"line {i + 2}: pupil_timestamp is missing")
    eye = df["eye_id"].to_numpy(float)
    if not np.isin(eye, (0, 1)).all():
        i = int(np.flatnonzero(~np.isin(eye, (0, 1)))[0])
        raise RecordingFormatError(path, f"line {i + 2}: eye_id is {eye[i]:g}; expected 0 (right eye) or 1 (left eye)")
    conf = df["confidence"].to_numpy(float)
    bad = ~((conf >= 0) & (conf <= 1))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise RecordingFormatError(path, f"line {i + 2}: confidence {conf[i]:g} is outside 0–1")
    if df["method"].isna().any():
        i = int(np.flatnonzero(df["method"].isna().to_numpy())[0])
        raise RecordingFormatError(path, f"line {i + 2}: empty method")


def _check_times(path: Path, df: pd.DataFrame, period: float) -> None:
    """Each eye's 2-D data come in time order (Pupil Player exports them so) and span no more than
    ``MAX_PERIODS_PER_DATUM`` periods per datum plus a minute: one corrupted timestamp otherwise
    stretches the output clock over years. The two eyes together, on their one clock, span no
    more than that of the eye with more data."""
    counts = []
    for eye_id in EYE_OF_ID:
        d = df[df["eye_id"] == eye_id]
        t = d["pupil_timestamp"].to_numpy(float)
        if t.size < 2:
            continue
        back = np.flatnonzero(np.diff(t) < 0)
        if back.size:
            i = back[0]
            line_a, line_b = int(d.index[i]) + 2, int(d.index[i + 1]) + 2
            raise RecordingFormatError(
                path,
                f"line {line_a}: eye {eye_id}'s pupil_timestamp {float(t[i])!r} comes after that of its next "
                f"2-D datum (line {line_b}, {float(t[i + 1])!r}): the export's rows are in time order",
            )
        span = float(t[-1] - t[0])
        if span / period > MAX_PERIODS_PER_DATUM * t.size + 60.0 / period:
            raise RecordingFormatError(
                path,
                f"eye {eye_id}'s {t.size} 2-D data span {span:.6g} s (lines {int(d.index[0]) + 2}-"
                f"{int(d.index[-1]) + 2}): a timestamp far off",
            )
        counts.append(t.size)
    t = df["pupil_timestamp"].to_numpy(float)
    span = float(t.max() - t.min()) if t.size else 0.0
    if counts and span / period > MAX_PERIODS_PER_DATUM * max(counts) + 60.0 / period:
        raise RecordingFormatError(
            path, f"the two eyes' 2-D data span {span:.6g} s together: one eye's timestamps are far off the other's"
        )


def _resample(t: np.ndarray, x: np.ndarray, y: np.ndarray, ok: np.ndarray, clock: np.ndarray, period: float):
    """One eye's 2-D data (sorted by time) onto ``clock``; see the module doc for the rule."""
    n = clock.size
    vx, vy, valid = np.full(n, np.nan), np.full(n, np.nan), np.zeros(n, bool)
    tv = t[ok]
    if tv.size == 0:
        return vx, vy, valid
    xv, yv = x[ok], y[ok]
    # nearest valid datum: validity and the fallback value
    j = np.clip(np.searchsorted(tv, clock), 1, tv.size - 1) if tv.size > 1 else np.zeros(n, int)
    if tv.size > 1:
        left_closer = (clock - tv[j - 1]) <= (tv[j] - clock)
        j = np.where(left_closer, j - 1, j)
    near = np.abs(tv[j] - clock) <= 0.5 * period * (1 + 1e-9)
    valid[near] = True
    vx[near], vy[near] = xv[j[near]], yv[j[near]]
    # consecutive 2-D data around t_k, both valid and within a period: interpolate
    a = np.searchsorted(t, clock, side="right") - 1
    b = a + 1
    inside = (a >= 0) & (b < t.size)
    a_, b_ = np.where(inside, a, 0), np.where(inside, b, 0)
    interp = (
        valid
        & inside
        & ok[a_]
        & ok[b_]
        & (clock - t[a_] <= period * (1 + 1e-9))
        & (t[b_] - clock <= period * (1 + 1e-9))
        & (t[b_] > t[a_])
    )
    w = np.where(interp, (clock - t[a_]) / np.where(interp, t[b_] - t[a_], 1.0), 0.0)
    vx[interp] = x[a_[interp]] + w[interp] * (x[b_[interp]] - x[a_[interp]])
    vy[interp] = y[a_[interp]] + w[interp] * (y[b_[interp]] - y[a_[interp]])
    return vx, vy, valid


def read_pupil_positions(
    path: str | os.PathLike, rate_hz: float | None, *, min_confidence: float = PUPIL_MIN_CONFIDENCE
) -> EyeData:
    """Read a Pupil Labs Core ``pupil_positions.csv`` onto a regular clock.

    Parameters
    ----------
    path : path-like
        The raw-data exporter's ``pupil_positions.csv`` (any file name).
    rate_hz : float
        The nominal eye-tracker rate (Hz), the sidecar's ``eye_rate_hz``: the
        rate of the output clock. Each eye's camera rate (median 2-D interval)
        must lie within 10 % of it.
    min_confidence : float, optional
        Confidence (0–1) a 2-D datum needs to count as a pupil; default 0.6.

    Returns
    -------
    EyeData
        ``time_s`` on the Pupil clock (s), ``right`` from ``eye_id`` 0,
        ``left`` from ``eye_id`` 1, pupil centres in eye-camera pixels
        (``ellipse_center_x/y``), NaN where invalid.

    Raises
    ------
    RecordingFormatError
        No rate given, malformed rows, no 2-D detector data, or a camera rate
        that disagrees with ``rate_hz``.
    """
    path = Path(path)
    if rate_hz is None or not rate_hz > 0:
        raise RecordingFormatError(
            path, "a Pupil Labs export needs the nominal eye-tracker rate (the sidecar's eye_rate_hz)"
        )
    if not 0 <= min_confidence <= 1:
        raise ValueError(f"min_confidence must be in [0, 1], got {min_confidence}")
    df = _read(path)
    _check(path, df)
    df = df[df["method"].str.strip().str.lower().str.startswith("2d")]
    if df.empty:
        raise RecordingFormatError(path, "no 2-D detector rows (method '2d …'): the pupil centres are unknown")
    period = 1.0 / float(rate_hz)
    _check_times(path, df, period)
    t_all = df["pupil_timestamp"].to_numpy(float)
    t0 = float(t_all.min())
    n = int(np.floor((float(t_all.max()) - t0) / period + 1e-9)) + 1
    clock = t0 + np.arange(n) * period
    sides = {}
    for eye_id, side in EYE_OF_ID.items():
        d = df[df["eye_id"] == eye_id].sort_values("pupil_timestamp", kind="stable")
        d = d[~d["pupil_timestamp"].duplicated(keep="first")]
        t = d["pupil_timestamp"].to_numpy(float)
        if t.size > 2:
            measured = 1.0 / float(np.median(np.diff(t)))
            if abs(measured - rate_hz) > RATE_TOLERANCE * rate_hz:
                raise RecordingFormatError(
                    path,
                    f"eye {eye_id} ({side})'s 2-D data come at {measured:.1f} Hz but the sidecar says "
                    f"eye_rate_hz = {rate_hz:g}",
                )
        x, y = d["ellipse_center_x"].to_numpy(float), d["ellipse_center_y"].to_numpy(float)
        ok = (d["confidence"].to_numpy(float) >= min_confidence) & np.isfinite(x) & np.isfinite(y)
        vx, vy, valid = _resample(t, x, y, ok, clock, period)
        sides[side] = EyeSide(x=vx, y=vy, valid=valid)
    return EyeData(time_s=clock, left=sides["left"], right=sides["right"])
