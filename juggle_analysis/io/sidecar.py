"""Sidecar JSON (one per recording), ``study.json`` and ``participants.tsv`` (SPEC §3).

The sidecar schema is checked key by key: a missing key, a key of the wrong
type or a value outside its allowed set raises :class:`RecordingFormatError`.

Schema choices where SPEC is silent: ``eye_rate_hz`` and ``eye_offset_s`` are
required for the tasks that have eye data (``juggle``, ``calib``) and optional
for ``table``; ``target_marker`` defaults to ``"target"``; extra keys (e.g.
``purpose``, see docs/design.md) are allowed and kept. ``markers`` lists the
labels as the marker file has them; an optional ``label_map`` (written by
``juggle import``) renames them when the file is read, and the duplicate and
``target_marker`` checks apply to the renamed labels.
"""

from __future__ import annotations

import json
import math
import os
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

from .errors import RecordingFormatError
from .labels import duplicate_message, map_labels
from .safe import MAX_METADATA_BYTES, check_input_file, duplicates

TASKS = ("juggle", "calib", "table")
POSITIONS = ("A", "B", "C", "D")
PATTERNS = (1, 2, 3)

_NUMBER = "number"
_INT = "int"
_STR = "str"
_BOOL = "bool"
_LIST_STR = "list[str]"
_MAP_STR = "object of label strings"
_OBJECT = "object"

COMMON_KEYS = {
    "subject": _STR,
    "session": _STR,
    "task": _STR,
    "run": _INT,
    "markers": _LIST_STR,
    "optotrak_rate_hz": _NUMBER,
    "start_time": _STR,
}
EYE_KEYS = {"eye_rate_hz": _NUMBER, "eye_offset_s": _NUMBER}
TASK_KEYS = {
    "juggle": {"tempo_ms": _NUMBER, "vision": _BOOL, "block": _INT},
    "calib": {"position": _STR, "pattern": _INT, "primary_hold_s": _NUMBER},
    "table": {},
}
OPTIONAL_KEYS = {
    "target_marker": _STR,
    "purpose": _STR,
    "eye_rate_hz": _NUMBER,
    "eye_offset_s": _NUMBER,
    # the lab's marker labels -> the study's, applied when the marker file is read (juggle import)
    "label_map": _MAP_STR,
    # {part: {"path", "sha256"}}: where each file of an imported recording came from
    "sources": _OBJECT,
    # confidence a Pupil Labs 2-D pupil datum needs to count (read_eye's min_confidence)
    "eye_min_confidence": _NUMBER,
}


#: allowed closed ranges [low, high] of the sidecar's numbers (None: unbounded on that side)
SIDECAR_RANGES = {
    "run": (1, 9999),
    "optotrak_rate_hz": (1.0, 100_000.0),
    "eye_rate_hz": (1.0, 100_000.0),
    "eye_offset_s": (-86_400.0, 86_400.0),
    "tempo_ms": (50.0, 10_000.0),
    "block": (1, 9999),
    "primary_hold_s": (0.0, 3600.0),
}


def _check_ranges(sec: dict, ranges: dict, where: str, path) -> None:
    for key, (low, high) in ranges.items():
        if key not in sec:
            continue
        v = sec[key]
        if (low is not None and v < low) or (high is not None and v > high):
            lo = "−∞" if low is None else f"{low:g}"
            hi = "∞" if high is None else f"{high:g}"
            raise RecordingFormatError(path, f"{where} {key!r} is {v!r}, outside its range [{lo}, {hi}]")


def start_time_utc(sidecar: dict) -> datetime:
    """The sidecar's ``start_time`` as an aware UTC datetime.

    A time with a UTC offset (``…+02:00``, ``…Z``) is converted to UTC; a time
    without one is taken as UTC, so recordings of one session compare
    whichever way their times were written.

    Raises
    ------
    ValueError
        ``start_time`` is not ISO 8601.
    """
    t = datetime.fromisoformat(str(sidecar["start_time"]).replace("Z", "+00:00"))
    return t.replace(tzinfo=UTC) if t.tzinfo is None else t.astimezone(UTC)


def _type_ok(value, kind: str) -> bool:
    if kind == _BOOL:
        return isinstance(value, bool)
    if kind == _INT:
        return isinstance(value, int) and not isinstance(value, bool)
    if kind == _NUMBER:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if kind == _STR:
        return isinstance(value, str)
    if kind == _LIST_STR:
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    if kind == _MAP_STR:
        return isinstance(value, dict) and all(isinstance(k, str) and isinstance(v, str) for k, v in value.items())
    if kind == _OBJECT:
        return isinstance(value, dict)
    raise AssertionError(kind)


def validate_sidecar(meta: dict, path: str | os.PathLike | None = None) -> dict:  # noqa: C901
    """Check a sidecar dict against the schema; return a copy with defaults filled in."""
    if not isinstance(meta, dict):
        raise RecordingFormatError(path, "sidecar must be a JSON object")
    task = meta.get("task")
    if task not in TASKS:
        raise RecordingFormatError(path, f"sidecar key 'task' is {task!r}, expected one of {list(TASKS)}")
    required = dict(COMMON_KEYS)
    required.update(TASK_KEYS[task])
    if task in ("juggle", "calib"):
        required.update(EYE_KEYS)
    missing = [k for k in required if k not in meta]
    if missing:
        raise RecordingFormatError(path, f"sidecar is missing key(s) {missing}")
    for key, kind in {**OPTIONAL_KEYS, **required}.items():
        if key in meta and not _type_ok(meta[key], kind):
            raise RecordingFormatError(path, f"sidecar key {key!r} must be {kind}, got {meta[key]!r}")
    out = dict(meta)
    if not out["markers"]:
        raise RecordingFormatError(path, "sidecar 'markers' is empty")
    kept, labels = map_labels(out["markers"], out.get("label_map"))
    if duplicates(labels):
        raise RecordingFormatError(path, "sidecar 'markers': " + duplicate_message(out["markers"], kept, labels))
    _check_ranges(out, SIDECAR_RANGES, "sidecar", path)
    try:
        start_time_utc(out)
    except ValueError:
        raise RecordingFormatError(path, f"sidecar 'start_time' {out['start_time']!r} is not ISO 8601") from None
    if task == "calib":
        if out["position"] not in POSITIONS:
            raise RecordingFormatError(path, f"sidecar 'position' is {out['position']!r}, expected one of A–D")
        if out["pattern"] not in PATTERNS:
            raise RecordingFormatError(path, f"sidecar 'pattern' is {out['pattern']!r}, expected 1, 2 or 3")
        if out["primary_hold_s"] < 0:
            raise RecordingFormatError(path, "sidecar 'primary_hold_s' must be ≥ 0")
        out.setdefault("target_marker", "target")
        if out["target_marker"] not in labels:
            raise RecordingFormatError(
                path, f"target marker {out['target_marker']!r} is not among the markers {labels}"
            )
    if "eye_min_confidence" in out and not 0 <= out["eye_min_confidence"] <= 1:
        raise RecordingFormatError(
            path, f"sidecar 'eye_min_confidence' must be in [0, 1], got {out['eye_min_confidence']}"
        )
    return out


#: deepest nesting of arrays and objects accepted in a JSON metadata file
MAX_JSON_DEPTH = 32
#: most digits accepted in one JSON number
MAX_JSON_NUMBER_DIGITS = 40


def _json_depth(text: str) -> int:
    """Deepest bracket nesting outside strings (checked before parsing: no recursion)."""
    depth = best = 0
    in_str = esc = False
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            best = max(best, depth)
        elif ch in "]}":
            depth -= 1
    return best


def _parse_number(path: Path, kind: str, text: str):
    if len(text.lstrip("-").replace(".", "")) > MAX_JSON_NUMBER_DIGITS:
        raise RecordingFormatError(path, f"a JSON number of {len(text)} characters is too long ({text[:20]}…)")
    value = int(text) if kind == "int" else float(text)
    if isinstance(value, float) and not math.isfinite(value):
        raise RecordingFormatError(path, f"the JSON number {text[:20]} overflows a double")
    return value


def _bad_constant(path: Path, name: str):
    raise RecordingFormatError(path, f"{name} is not a JSON number")


def _read_json(path: Path) -> dict:
    check_input_file(path, MAX_METADATA_BYTES)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingFormatError(path, f"cannot read file ({exc})") from None
    if _json_depth(text) > MAX_JSON_DEPTH:
        raise RecordingFormatError(path, f"JSON nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        return json.loads(
            text,
            parse_int=lambda t: _parse_number(path, "int", t),
            parse_float=lambda t: _parse_number(path, "float", t),
            parse_constant=lambda t: _bad_constant(path, t),
        )
    except json.JSONDecodeError as exc:
        raise RecordingFormatError(path, f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None
    except RecursionError:
        raise RecordingFormatError(path, "JSON nested too deeply") from None


def read_sidecar(path: str | os.PathLike) -> dict:
    """Read and validate a recording's sidecar JSON."""
    path = Path(path)
    return validate_sidecar(_read_json(path), path)


def _dump(obj) -> str:
    return json.dumps(obj, indent=2, sort_keys=False, ensure_ascii=False) + "\n"


def write_sidecar(path: str | os.PathLike, meta: dict) -> None:
    """Validate and write a sidecar JSON (deterministic bytes)."""
    validate_sidecar(meta, path)
    Path(path).write_text(_dump(meta), encoding="utf-8")


# ---- study.json -------------------------------------------------------------------------------

APPARATUS_KEYS = {
    "tilt_deg": _NUMBER,
    "restitution": _NUMBER,
    "puck_diameter_m": _NUMBER,
    "arm_length_m": _NUMBER,
    "optotrak_rate_hz": _NUMBER,
    "eye_rate_hz": _NUMBER,
}
DESIGN_KEYS = {
    "subjects": _INT,
    "sessions": _INT,
    "blocks_ms": "list[number]",
    "block_s": _NUMBER,
    "calibrations_per_session": _INT,
    "validation_protocol": _BOOL,
}
#: allowed ranges of study.json's numbers: (low, high, low excluded)
APPARATUS_RANGES = {
    "tilt_deg": (0.0, 90.0, True),
    "restitution": (0.0, 1.0, True),  # a coefficient of restitution: 0 < e ≤ 1
    "puck_diameter_m": (0.0, 1.0, True),
    "arm_length_m": (0.0, 10.0, True),
    "optotrak_rate_hz": SIDECAR_RANGES["optotrak_rate_hz"] + (False,),
    "eye_rate_hz": SIDECAR_RANGES["eye_rate_hz"] + (False,),
    "g_m_s2": (0.0, 100.0, True),
}
DESIGN_RANGES = {
    "subjects": (1, 10_000, False),
    "sessions": (1, 1000, False),
    "block_s": (0.0, 86_400.0, True),
    "calibrations_per_session": (0, 100, False),
}
DEFAULT_MARKERS = {
    "head": ["head_a", "head_b", "head_c"],
    "arm_left_tip": "arm_left_tip",
    "arm_right_tip": "arm_right_tip",
    "puck": "puck",
    "target": "target",
    "table": ["table_pivot_left", "table_pivot_right", "table_top"],
}
DEFAULT_ANTHROPOMETRY = {"eye_back_m": 0.09, "eye_lateral_m": 0.01}  # thesis C.18, C.19


def known_marker_labels(meta: dict) -> set[str]:
    """Every marker label the study's ``markers`` section names."""
    out: set[str] = set()
    for v in meta["markers"].values():
        out.update([v] if isinstance(v, str) else v)
    return out


def _check_study_ranges(out: dict, path) -> None:
    """study.json's numbers within :data:`APPARATUS_RANGES`, :data:`DESIGN_RANGES` and the tempo range."""
    app = out["apparatus"]
    for section, ranges in (("apparatus", APPARATUS_RANGES), ("design", DESIGN_RANGES)):
        for k, (low, high, open_low) in ranges.items():
            v = out[section][k]
            if v < low or v > high or (open_low and v == low):
                bracket = "(" if open_low else "["
                raise RecordingFormatError(
                    path, f"study.json {section}.{k} is {v!r}, outside its range {bracket}{low:g}, {high:g}]"
                )
    if app["tilt_deg"] >= 90:
        raise RecordingFormatError(path, f"study.json apparatus.tilt_deg must be below 90, got {app['tilt_deg']}")
    lo, hi = SIDECAR_RANGES["tempo_ms"]
    bad = [t for t in out["design"]["blocks_ms"] if not lo <= t <= hi]
    if bad:
        raise RecordingFormatError(path, f"study.json design.blocks_ms {bad} outside [{lo:g}, {hi:g}] ms")


def validate_study_json(meta: dict, path: str | os.PathLike | None = None) -> dict:
    """Check study.json; return a copy with the documented defaults filled in
    (``apparatus.g_m_s2`` = 9.81, ``markers``, ``anthropometry``)."""
    if not isinstance(meta, dict):
        raise RecordingFormatError(path, "study.json must be a JSON object")
    out = json.loads(json.dumps(meta))
    for section, keys in (("apparatus", APPARATUS_KEYS), ("design", DESIGN_KEYS)):
        sec = out.get(section)
        if not isinstance(sec, dict):
            raise RecordingFormatError(path, f"study.json has no {section!r} object")
        missing = [k for k in keys if k not in sec]
        if missing:
            raise RecordingFormatError(path, f"study.json {section} is missing key(s) {missing}")
        for k, kind in keys.items():
            v = sec[k]
            if kind == "list[number]":
                ok = isinstance(v, list) and v and all(_type_ok(x, _NUMBER) and x > 0 for x in v)
            else:
                ok = _type_ok(v, kind)
            if not ok:
                raise RecordingFormatError(path, f"study.json {section}.{k} must be {kind}, got {v!r}")
    app = out["apparatus"]
    app.setdefault("g_m_s2", 9.81)
    piv = app.get("pivot_x_m")
    if not (isinstance(piv, list) and len(piv) == 2 and all(_type_ok(x, _NUMBER) for x in piv) and piv[0] < piv[1]):
        raise RecordingFormatError(
            path, f"study.json apparatus.pivot_x_m must be [left, right] with left < right, got {piv!r}"
        )
    if not _type_ok(app["g_m_s2"], _NUMBER):
        raise RecordingFormatError(path, f"study.json apparatus.g_m_s2 must be number, got {app['g_m_s2']!r}")
    _check_study_ranges(out, path)
    markers = out.setdefault("markers", json.loads(json.dumps(DEFAULT_MARKERS)))
    for k, default in DEFAULT_MARKERS.items():
        markers.setdefault(k, default)
    anth = out.setdefault("anthropometry", dict(DEFAULT_ANTHROPOMETRY))
    for k, v in DEFAULT_ANTHROPOMETRY.items():
        anth.setdefault(k, v)
    return out


def read_study_json(path: str | os.PathLike) -> dict:
    path = Path(path)
    if not path.is_file():
        raise RecordingFormatError(path, "no study.json: not a study folder")
    return validate_study_json(_read_json(path), path)


def write_study_json(path: str | os.PathLike, meta: dict) -> None:
    validate_study_json(meta, path)
    Path(path).write_text(_dump(meta), encoding="utf-8")


PARTICIPANT_COLUMNS = ["participant_id", "sex", "age", "handedness"]


def read_participants(path: str | os.PathLike) -> pd.DataFrame:
    """Read ``participants.tsv``: the SPEC columns, one row per participant (unique ids, unique column names)."""
    path = Path(path)
    check_input_file(path, MAX_METADATA_BYTES)
    try:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline().rstrip("\r\n").split("\t")
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingFormatError(path, f"cannot read participants table ({exc})") from None
    dup_cols = duplicates(header)
    if dup_cols:
        raise RecordingFormatError(path, f"duplicate column(s) {dup_cols} in the header")
    try:
        df = pd.read_csv(
            path,
            sep="\t",
            dtype={"participant_id": str, "sex": str, "handedness": str},
            keep_default_na=False,
            na_values=[""],
        )
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise RecordingFormatError(path, f"cannot read participants table ({str(exc).splitlines()[0]})") from None
    missing = [c for c in PARTICIPANT_COLUMNS if c not in df.columns]
    if missing:
        raise RecordingFormatError(path, f"missing column(s) {missing}")
    dup = sorted(set(df["participant_id"][df["participant_id"].duplicated()]))
    if dup:
        raise RecordingFormatError(path, f"duplicate participant_id {dup}")
    return df


def write_participants(path: str | os.PathLike, df: pd.DataFrame) -> None:
    df[PARTICIPANT_COLUMNS + [c for c in df.columns if c not in PARTICIPANT_COLUMNS]].to_csv(
        path, sep="\t", index=False, lineterminator="\n"
    )
