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
from datetime import datetime
from pathlib import Path

import pandas as pd

from .errors import RecordingFormatError
from .labels import duplicate_message, duplicates, map_labels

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
    for key in ("optotrak_rate_hz", "eye_rate_hz"):
        if key in out and out[key] <= 0:
            raise RecordingFormatError(path, f"sidecar {key!r} must be positive, got {out[key]}")
    if out["run"] < 1:
        raise RecordingFormatError(path, f"sidecar 'run' must be ≥ 1, got {out['run']}")
    try:
        datetime.fromisoformat(out["start_time"])
    except ValueError:
        raise RecordingFormatError(path, f"sidecar 'start_time' {out['start_time']!r} is not ISO 8601") from None
    if task == "juggle":
        if out["tempo_ms"] <= 0:
            raise RecordingFormatError(path, f"sidecar 'tempo_ms' must be positive, got {out['tempo_ms']}")
        if out["block"] < 1:
            raise RecordingFormatError(path, f"sidecar 'block' must be ≥ 1, got {out['block']}")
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


def _read_json(path: Path) -> dict:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingFormatError(path, f"cannot read file ({exc})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RecordingFormatError(path, f"invalid JSON: {exc.msg} at line {exc.lineno} column {exc.colno}") from None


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
    for k in ("restitution", "puck_diameter_m", "arm_length_m", "optotrak_rate_hz", "eye_rate_hz", "g_m_s2"):
        if not app[k] > 0:
            raise RecordingFormatError(path, f"study.json apparatus.{k} must be positive, got {app[k]}")
    if not 0 < app["tilt_deg"] < 90:
        raise RecordingFormatError(path, f"study.json apparatus.tilt_deg must be in (0, 90), got {app['tilt_deg']}")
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
    path = Path(path)
    try:
        df = pd.read_csv(
            path,
            sep="\t",
            dtype={"participant_id": str, "sex": str, "handedness": str},
            keep_default_na=False,
            na_values=[""],
        )
    except (OSError, ValueError, pd.errors.ParserError) as exc:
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
