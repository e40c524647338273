"""A study as a BIDS dataset (motion, BIDS ≥ 1.9; eye tracking, BIDS 1.10), and back.

Layout written by :func:`export_bids` (and read by :func:`scan_bids`)::

    DIR/
      dataset_description.json   BIDS fields + "JuggleAnalysis": {"study": <study.json>}
      participants.tsv, participants.json, README
      sub-01/ses-1/
        sub-01_ses-1_scans.tsv   filename, acq_time (the sidecar's start_time)
        motion/
          sub-01_ses-1_task-juggle_tracksys-optotrak_run-01_motion.tsv    one column per channel, no header
          sub-01_ses-1_task-juggle_tracksys-optotrak_run-01_channels.tsv  name, component, type, tracked_point, units
          sub-01_ses-1_task-juggle_tracksys-optotrak_run-01_motion.json   BIDS fields + "JuggleAnalysis"
          sub-01_ses-1_task-juggle_run-01_events.tsv                       onset, duration, trial_type
          sub-01_ses-1_task-juggle_run-01_recording-eye1_physio.tsv.gz    left eye: timestamp, x, y
          sub-01_ses-1_task-juggle_run-01_recording-eye1_physio.json
          sub-01_ses-1_task-juggle_run-01_recording-eye2_physio.tsv.gz    right eye
          sub-01_ses-1_task-calib_tracksys-optotrak_acq-A1_run-01_motion.tsv   position A, pattern 1
          sub-01_ses-1_task-table_tracksys-optotrak_run-01_motion.tsv

Conventions (the user documentation is ``docs/bids.md``):

* **Entities.** ``task`` is the study's task (``juggle``, ``calib``, ``table``);
  ``tracksys-optotrak`` names the Optotrak; a calibration or validation
  recording's position and pattern are the ``acq`` label (``acq-A1`` = position
  A, pattern 1; BIDS labels are alphanumeric, so the two are joined); ``run`` is
  the study's run; the eyes are ``recording-eye1`` (left) and
  ``recording-eye2`` (right), each file saying so in ``RecordedEye``.
* **Values.** Positions are written in metres and every number with the
  shortest text that reads back as the same float64 (so a column equals the
  recording's samples exactly, not only to 1 µm); a missing marker or an
  eye sample without a pupil is ``n/a``. The eye ``timestamp`` is the eye
  tracker's clock in seconds; ``StartTime`` is the first eye sample on the
  Optotrak clock (the motion file's first sample is 0 s). Event onsets are on
  the Optotrak clock, as in the study.
* **Study metadata.** The apparatus and design (``study.json``) are in
  ``dataset_description.json`` under ``JuggleAnalysis.study``, and repeated in
  each ``_motion.json`` (``JuggleAnalysis.apparatus``, ``.design``) beside the
  recording's own sidecar (``JuggleAnalysis.sidecar``: tempo, vision, block,
  position, pattern, target marker, primary hold, clock offset, start time…).
* **Another lab's dataset** laid out the same way reads too: its sidecar keys
  may come from ``_motion.json`` files higher in the tree (BIDS inheritance),
  what BIDS itself says (rates, subject, session, run, start time from
  ``scans.tsv``, markers from ``channels.tsv``) fills the rest, and a label map
  ``JuggleAnalysis.label_map`` (dataset level, or in a ``_motion.json``) turns
  its ``tracked_point`` labels into the study's marker labels.
"""

from __future__ import annotations

import gzip
import io
import json
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pacsv

from .data import EyeData, EyeSide, MarkerData
from .errors import RecordingFormatError
from .sidecar import known_marker_labels, validate_sidecar, validate_study_json

#: the BIDS version the export follows (eye tracking as physio recordings: BIDS 1.10)
BIDS_VERSION = "1.10.0"
#: the ``tracksys`` label of the Optotrak
TRACKSYS = "optotrak"
#: the key under which the study's own metadata sits in BIDS JSON files
NAMESPACE = "JuggleAnalysis"
#: eye → ``recording`` label (BIDS eye tracking: eye1 is the left eye, eye2 the right)
EYE_RECORDINGS = {"left": "eye1", "right": "eye2"}
MISSING = "n/a"
#: filename entities in BIDS order (key in the name, key in our dicts)
ENTITY_ORDER = (
    ("sub", "subject"),
    ("ses", "session"),
    ("task", "task"),
    ("tracksys", "tracksys"),
    ("acq", "acq"),
    ("run", "run"),
    ("recording", "recording"),
)
_ENTITY_KEY = dict(ENTITY_ORDER)
_ACQ = re.compile(r"^(?P<position>[A-D])(?P<pattern>[1-3])$")
_LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001}
_TIME_UNITS = {"s": 1.0, "ms": 0.001}
_COMPONENTS = ("x", "y", "z")
TASK_DESCRIPTIONS = {
    "juggle": "Bimanual impact juggling: a puck juggled between two hand-held arms on a tilted air-hockey "
    "table, to the beat of a metronome, with vision or with the eyes closed.",
    "calib": "Gaze calibration or validation: fixating a target IRED while the head moves in a pattern.",
    "table": "Static recording of the table markers (pivots and mid-line), defining the table frame.",
}
TASK_INSTRUCTIONS = {
    "juggle": "Keep the puck bouncing between the two arms, one flight per metronome beat.",
    "calib": "Stand still, look straight ahead, then keep fixating the target while moving the head as shown.",
    "table": "No participant task (the table markers only).",
}


# ----------------------------------------------------------------------------- names


def bids_name(entities: dict, suffix: str, ext: str) -> str:
    """A BIDS file name from ``entities`` (keys ``subject``, ``session``, ``task``, ``tracksys``,
    ``acq``, ``run``, ``recording``; None or absent = left out), in the standard's entity order."""
    parts = [f"{key}-{entities[name]}" for key, name in ENTITY_ORDER if entities.get(name) not in (None, "")]
    return "_".join(parts + [suffix]) + ext


def parse_bids_name(name: str, require_subject: bool = True) -> tuple[dict, str, str] | None:
    """``(entities, suffix, extension)`` of a BIDS file name, or None when it is not one."""
    m = re.match(r"^(?P<body>[^.]+)(?P<ext>\..+)$", name)
    if not m:
        return None
    *pairs, suffix = m["body"].split("_")
    entities = {}
    for p in pairs:
        key, sep, value = p.partition("-")
        if not sep or not value or key not in _ENTITY_KEY or not value.isalnum():
            return None
        entities[_ENTITY_KEY[key]] = value
    if require_subject and "subject" not in entities:
        return None
    return entities, suffix, m["ext"]


def recording_entities(rec) -> dict:
    """The BIDS entities of one study recording (its acq label joins position and pattern)."""
    sc = rec.sidecar
    acq = rec.acq
    if rec.task == "calib" and sc.get("position") is not None and sc.get("pattern") is not None:
        acq = f"{sc['position']}{sc['pattern']}"
    run = re.search(r"_run-([0-9]+)", rec.stem)
    return {
        "subject": rec.subject,
        "session": rec.session,
        "task": rec.task,
        "tracksys": TRACKSYS,
        "acq": acq,
        "run": run.group(1) if run else f"{rec.run:02d}",
    }


def _study_stem(ent: dict, position: str | None, pattern: int | None) -> str:
    """The study-layout stem (SPEC §3 names) of a BIDS recording."""
    stem = f"sub-{ent['subject']}_ses-{ent['session']}_task-{ent['task']}"
    if position is not None and pattern is not None:
        stem += f"_acq-{position}_pattern-{pattern}"
    elif ent.get("acq"):
        stem += f"_acq-{ent['acq']}"
    return stem + f"_run-{ent.get('run', '01')}"


# ----------------------------------------------------------------------------- writing


def _dump_json(obj) -> str:
    return json.dumps(obj, indent=2, ensure_ascii=False) + "\n"


def _tsv_bytes(columns: dict, header: bool) -> bytes:
    """Tab-separated text of ``columns`` (name → array); NaN / masked as ``n/a``; floats in their
    shortest round-trip form (pyarrow's C++ writer)."""
    arrays = {}
    for k, v in columns.items():
        v = np.asarray(v) if not isinstance(v, pa.Array) else v
        if isinstance(v, np.ndarray) and v.dtype.kind == "f":
            v = pa.array(v, mask=np.isnan(v))
        arrays[k] = v if isinstance(v, pa.Array) else pa.array(v)
    buf = io.BytesIO()
    if header:
        buf.write(("\t".join(arrays) + "\n").encode())
    if arrays and len(next(iter(arrays.values()))):
        opts = pacsv.WriteOptions(include_header=False, delimiter="\t", quoting_style="none", null_string=MISSING)
        pacsv.write_csv(pa.table(arrays), buf, opts)
    return buf.getvalue()


def _gzip_bytes(data: bytes) -> bytes:
    """gzip with no name and no time stamp, so equal data give equal bytes."""
    buf = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0) as gz:
        gz.write(data)
    return buf.getvalue()


def motion_tables(markers: MarkerData) -> tuple[bytes, bytes]:
    """``(motion.tsv, channels.tsv)`` bytes of a marker recording (metres; missing = ``n/a``)."""
    cols, names = {}, []
    for j, label in enumerate(markers.labels):
        for k, comp in enumerate(_COMPONENTS):
            name = f"{label}_{comp}"
            names.append((name, comp, label))
            cols[name] = markers.xyz[:, j, k]
    channels = {
        "name": [n for n, _, _ in names],
        "component": [c for _, c, _ in names],
        "type": ["POS"] * len(names),
        "tracked_point": [t for _, _, t in names],
        "units": ["m"] * len(names),
    }
    return _tsv_bytes(cols, header=False), _tsv_bytes(channels, header=True)


def motion_sidecar(rec, markers: MarkerData, meta: dict) -> dict:
    """``_motion.json`` of a recording: the BIDS motion fields and the study's own keys."""
    sc = rec.sidecar
    n = len(markers.labels)
    return {
        "TaskName": rec.task,
        "TaskDescription": TASK_DESCRIPTIONS.get(rec.task, rec.task),
        "SamplingFrequency": markers.rate_hz,
        "Manufacturer": "Northern Digital Inc.",
        "ManufacturersModelName": "Optotrak",
        "TrackingSystemName": "Optotrak 3D motion capture (infrared markers)",
        "DeviceSerialNumber": MISSING,
        "SoftwareVersions": MISSING,
        "InstitutionName": MISSING,
        "InstitutionAddress": MISSING,
        "InstitutionalDepartmentName": MISSING,
        "Instructions": TASK_INSTRUCTIONS.get(rec.task, MISSING),
        "MissingValues": MISSING,
        # the rate the Optotrak stored in its file header: the files carry no per-sample time stamps
        "SamplingFrequencyEffective": markers.rate_hz,
        "MotionChannelCount": 3 * n,
        "POSChannelCount": 3 * n,
        **{f"{kind}ChannelCount": 0 for kind in ("ACCEL", "ANGACCEL", "GYRO", "JNTANG", "LATENCY", "MAGN", "MISC")},
        **{f"{kind}ChannelCount": 0 for kind in ("ORNT", "VEL")},
        "TrackedPointsCount": n,
        "RecordingDuration": markers.n_frames / markers.rate_hz,
        "SubjectArtefactDescription": MISSING,
        NAMESPACE: {
            "sidecar": sc,
            "apparatus": meta["apparatus"],
            "design": meta["design"],
            "frame": "Optotrak lab frame; the session's table recording defines the table frame",
        },
    }


def eye_physio(eye: EyeData, side: str, sc: dict) -> tuple[bytes, dict]:
    """``(physio.tsv.gz bytes, physio.json)`` of one eye: pupil centre in eye-camera pixels."""
    s = eye.eye(side)
    data = _tsv_bytes({"timestamp": eye.time_s, "x_coordinate": s.x, "y_coordinate": s.y}, header=False)
    offset = float(sc.get("eye_offset_s", 0.0))
    t0 = float(eye.time_s[0]) if eye.n_frames else 0.0
    meta = {
        "TaskName": str(sc.get("task", MISSING)),
        "PhysioType": "eyetrack",
        "SamplingFrequency": float(sc.get("eye_rate_hz", 0.0)),
        "StartTime": t0 - offset,
        "Columns": ["timestamp", "x_coordinate", "y_coordinate"],
        "RecordedEye": side,
        "SampleCoordinateSystem": "eye-in-head",
        "EyeTrackingMethod": "video pupil tracking (head-mounted eye cameras)",
        "timestamp": {"Description": "eye-tracker clock", "Units": "s"},
        "x_coordinate": {"Description": "pupil centre in the eye camera, x; n/a when no pupil", "Units": "pixel"},
        "y_coordinate": {"Description": "pupil centre in the eye camera, y; n/a when no pupil", "Units": "pixel"},
        NAMESPACE: {"eye_offset_s": offset, "eye_offset_description": "eye-tracker clock minus Optotrak clock (s)"},
    }
    return _gzip_bytes(data), meta


def events_table(events: pd.DataFrame) -> bytes:
    """``events.tsv`` (``onset`` on the Optotrak clock, ``duration``, ``trial_type``) of a table with
    ``onset_s``, ``type`` and optionally ``duration_s`` (default 0: an impulse, as a beep)."""
    onset = np.asarray(events["onset_s"], dtype=np.float64)
    dur = np.asarray(events["duration_s"], dtype=np.float64) if "duration_s" in events else np.zeros_like(onset)
    kind = pa.array([str(t) for t in events["type"]], type=pa.string())
    return _tsv_bytes({"onset": onset, "duration": dur, "trial_type": kind}, header=True)


def _task_events(rec, events: pd.DataFrame | None) -> pd.DataFrame:
    """The events of a recording: the metronome beeps (juggle), the primary-position hold (calib),
    none (table)."""
    if events is not None:
        return pd.DataFrame({"onset_s": events["onset_s"], "duration_s": 0.0, "type": events["type"]})
    if rec.task == "calib":
        return pd.DataFrame(
            {"onset_s": [0.0], "duration_s": [float(rec.sidecar["primary_hold_s"])], "type": ["primary_hold"]}
        )
    return pd.DataFrame({"onset_s": [], "duration_s": [], "type": []})


EVENTS_JSON = {
    "onset": {"Description": "time of the metronome beep on the Optotrak clock", "Units": "s"},
    "duration": {"Description": "beeps are modelled as impulses", "Units": "s"},
    "trial_type": {
        "Description": "event kind",
        "Levels": {
            "beep": "metronome beep (one per flight at the tempo)",
            "primary_hold": "calibration: the head held in the primary position, looking straight ahead",
        },
    },
    "StimulusPresentation": {"SoftwareName": "metronome", "OperatingSystem": MISSING},
}
PARTICIPANTS_JSON = {
    "participant_id": {"Description": "participant identifier"},
    "sex": {"Description": "sex", "Levels": {"M": "male", "F": "female", "O": "other"}},
    "age": {"Description": "age", "Units": "year"},
    "handedness": {"Description": "handedness", "Levels": {"R": "right", "L": "left", "A": "ambidextrous"}},
}


def _readme(meta: dict) -> str:
    app, des = meta["apparatus"], meta["design"]
    return (
        f"# {meta.get('name', 'juggling study')}\n\n"
        "Bimanual impact juggling (R. Ronsse, Chapter 8 and Appendix C): a puck juggled between two\n"
        "hand-held arms on a tilted air-hockey table, recorded with an Optotrak (motion/, "
        "tracksys-optotrak)\nand a head-mounted eye tracker (recording-eye1 = left eye, "
        "recording-eye2 = right eye).\n\n"
        f"Apparatus: table tilt {app['tilt_deg']} deg, coefficient of restitution {app['restitution']}, "
        f"arm length {app['arm_length_m']} m,\narm pivots at x = {app['pivot_x_m']} m, puck diameter "
        f"{app['puck_diameter_m']} m.\n"
        f"Design: tempi {des['blocks_ms']} ms, blocks of {des['block_s']} s (with vision, then eyes closed), "
        f"{des['calibrations_per_session']} gaze calibrations per session.\n\n"
        "Tasks: juggle (one block half), calib (gaze calibration / validation: acq-<position><pattern>),\n"
        "table (static table markers). Every _motion.json holds the recording's own metadata under\n"
        '"JuggleAnalysis"; dataset_description.json holds the apparatus and design.\n'
        "Written by `juggle bids`; `juggle run` reads this folder directly.\n"
    )


@dataclass
class ExportResult:
    """What :func:`export_bids` wrote: recordings exported and those skipped (with the error)."""

    out: Path
    exported: list[str] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)


def _check_out(study_root: Path, out: Path, force: bool) -> None:
    s, o = study_root.resolve(), out.resolve()
    if o == s or s in o.parents or o in s.parents:
        raise RecordingFormatError(out, f"the BIDS folder must be outside the study {s} (and not contain it)")
    if o.exists() and (not o.is_dir() or any(o.iterdir())) and not force:
        raise RecordingFormatError(out, "exists and is not empty (use --force to replace it whole)")


def _description(meta: dict, study_json: dict) -> dict:
    from .. import __version__

    return {
        "Name": str(meta.get("name", "juggling study")),
        "BIDSVersion": BIDS_VERSION,
        "DatasetType": "raw",
        "GeneratedBy": [
            {
                "Name": "juggle-analysis",
                "Version": __version__,
                "Description": "juggle bids: study layout to BIDS (motion + eye-tracking physio)",
            }
        ],
        **({"Authors": [str(a) for a in meta["authors"]]} if isinstance(meta.get("authors"), list) else {}),
        **({"License": str(meta["license"])} if meta.get("license") else {}),
        NAMESPACE: {"study": study_json},
    }


def export_bids(study_root: str | os.PathLike, out: str | os.PathLike, *, force: bool = False) -> ExportResult:
    """Write a study (SPEC §3 layout) as a raw BIDS dataset in ``out``; the study is only read.

    Parameters
    ----------
    study_root : path
        The study folder (``study.json``, ``sub-*/ses-*/…``).
    out : path
        The BIDS folder to write (outside the study). Written in a temporary folder beside it and
        moved in place at the end; an existing non-empty ``out`` is refused unless ``force``.
    force : bool
        Replace an existing ``out`` whole.

    Returns
    -------
    ExportResult
        Recordings exported (study stems) and those skipped with the reason (a recording that does
        not load is reported, never fatal).
    """
    from .study import scan_study

    study_root, out = Path(study_root), Path(out)
    _check_out(study_root, out, force)
    study = scan_study(study_root)
    raw_json = json.loads(study.meta_path.read_text(encoding="utf-8"))
    if study.meta_path.name == "dataset_description.json":  # re-exporting a BIDS dataset
        raw_json = raw_json[NAMESPACE]["study"]
    tmp = out.parent / f".{out.name}.tmp-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    result = ExportResult(out=out)
    try:
        _write_dataset(study, raw_json, tmp, result)
        if out.exists():
            shutil.rmtree(out)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return result


def _write_dataset(study, study_json: dict, root: Path, result: ExportResult) -> None:
    meta = study.meta
    (root / "dataset_description.json").write_text(_dump_json(_description(meta, study_json)), encoding="utf-8")
    (root / "README.md").write_text(_readme(meta), encoding="utf-8")
    if study.participants is not None:
        df = study.participants
        text = df.to_csv(sep="\t", index=False, lineterminator="\n", na_rep=MISSING)
        (root / "participants.tsv").write_text(text, encoding="utf-8")
        pj = {c: PARTICIPANTS_JSON.get(c, {"Description": c}) for c in df.columns}
        (root / "participants.json").write_text(_dump_json(pj), encoding="utf-8")
    for rec in study.recordings:
        if rec.errors:
            result.skipped.append((rec.stem, str(rec.errors[0])))
            continue
        try:
            _write_recording(rec, meta, root)
        except RecordingFormatError as exc:
            result.skipped.append((rec.stem, str(exc)))
            continue
        result.exported.append(rec.stem)
    _write_scans(study, root, set(result.exported))
    for p in study.problems:
        if not any(p is e for r in study.recordings for e in r.errors):
            result.skipped.append((str(getattr(p, "path", "") or ""), str(p)))


def _write_recording(rec, meta: dict, root: Path) -> None:
    markers, eye, events = rec.load_all()
    ent = recording_entities(rec)
    d = root / f"sub-{rec.subject}" / f"ses-{rec.session}" / "motion"
    d.mkdir(parents=True, exist_ok=True)
    motion, channels = motion_tables(markers)
    (d / bids_name(ent, "motion", ".tsv")).write_bytes(motion)
    (d / bids_name(ent, "channels", ".tsv")).write_bytes(channels)
    (d / bids_name(ent, "motion", ".json")).write_text(_dump_json(motion_sidecar(rec, markers, meta)), "utf-8")
    # one events file (no tracksys) serves the motion and the eye-tracking files of the recording
    ev_ent = {**ent, "tracksys": None}
    (d / bids_name(ev_ent, "events", ".tsv")).write_bytes(events_table(_task_events(rec, events)))
    (d / bids_name(ev_ent, "events", ".json")).write_text(_dump_json(EVENTS_JSON), "utf-8")
    if eye is not None:
        eye_ent = {**ent, "tracksys": None}
        for side, label in EYE_RECORDINGS.items():
            data, pj = eye_physio(eye, side, rec.sidecar)
            (d / bids_name({**eye_ent, "recording": label}, "physio", ".tsv.gz")).write_bytes(data)
            (d / bids_name({**eye_ent, "recording": label}, "physio", ".json")).write_text(_dump_json(pj), "utf-8")


def _write_scans(study, root: Path, exported: set[str]) -> None:
    """Per session ``scans.tsv``: each motion file and its acquisition time (the sidecar's start_time)."""
    by_session: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for rec in study.recordings:
        if rec.stem not in exported:
            continue
        name = "motion/" + bids_name(recording_entities(rec), "motion", ".tsv")
        by_session.setdefault((rec.subject, rec.session), []).append((name, str(rec.sidecar["start_time"])))
    for (sub, ses), rows in sorted(by_session.items()):
        rows.sort()
        text = "filename\tacq_time\n" + "".join(f"{n}\t{t}\n" for n, t in rows)
        (root / f"sub-{sub}" / f"ses-{ses}" / f"sub-{sub}_ses-{ses}_scans.tsv").write_text(text, "utf-8")


# ----------------------------------------------------------------------------- reading


def is_bids_dataset(root: str | os.PathLike) -> bool:
    """A folder is read as BIDS when it holds ``dataset_description.json``."""
    return (Path(root) / "dataset_description.json").is_file()


def _read_json(path: Path) -> dict:
    from .sidecar import _read_json as read

    obj = read(path)
    if not isinstance(obj, dict):
        raise RecordingFormatError(path, "must hold a JSON object")
    return obj


def _merge(base: dict, top: dict) -> dict:
    """``top`` over ``base``; nested objects are merged key by key."""
    out = dict(base)
    for k, v in top.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _inherited_json(root: Path, data_file: Path, entities: dict, suffix: str) -> tuple[dict, list[Path]]:
    """The metadata of ``data_file`` by BIDS inheritance: every ``*_<suffix>.json`` from the dataset
    root down to the file's folder whose entities are all the file's own, merged top-down (the most
    specific wins). Returns the merged object and the files it came from."""
    rel = data_file.parent.relative_to(root)
    dirs = [root] + [root.joinpath(*rel.parts[: i + 1]) for i in range(len(rel.parts))]
    merged, used = {}, []
    for d in dirs:
        found = []
        for j in d.glob(f"*_{suffix}.json"):
            parsed = parse_bids_name(j.name, require_subject=False)
            if parsed is None or parsed[1] != suffix:
                continue
            ent = parsed[0]
            if all(entities.get(k) == v for k, v in ent.items()):
                found.append((len(ent), j.name, j))
        for _, _, j in sorted(found):
            merged = _merge(merged, _read_json(j))
            used.append(j)
    return merged, used


def _read_numeric_tsv(path: Path, n_columns: int | None, header: bool, types: dict | None = None) -> pa.Table:
    """A TSV (or .tsv.gz) read exactly (pyarrow parses every float to the nearest double); ``n/a`` is missing."""
    if not path.is_file():
        raise RecordingFormatError(path, "no such file")
    read = pacsv.ReadOptions(autogenerate_column_names=not header)
    if not header and n_columns is not None:
        read = pacsv.ReadOptions(column_names=[f"c{i}" for i in range(n_columns)])
        types = {f"c{i}": pa.float64() for i in range(n_columns)}
    conv = pacsv.ConvertOptions(null_values=[MISSING, ""], strings_can_be_null=False, column_types=types or {})
    try:
        return pacsv.read_csv(path, read, pacsv.ParseOptions(delimiter="\t"), conv)
    except (pa.ArrowInvalid, OSError, EOFError) as exc:
        raise RecordingFormatError(path, f"malformed table ({str(exc).splitlines()[0]})") from None


def _channels(path: Path, label_map: dict) -> tuple[list[str], list[tuple[int, int, int]], list[float]]:
    """Marker labels (mapped), the (column, marker, axis) of every POS channel and their scale to metres."""
    if not path.is_file():
        raise RecordingFormatError(path, "no such file (every _motion.tsv needs its _channels.tsv)")
    try:
        df = pd.read_csv(path, sep="\t", dtype=str, keep_default_na=False)
    except (ValueError, pd.errors.ParserError) as exc:
        raise RecordingFormatError(path, f"malformed table ({str(exc).splitlines()[0]})") from None
    missing = [c for c in ("name", "component", "type", "tracked_point", "units") if c not in df.columns]
    if missing:
        raise RecordingFormatError(path, f"missing column(s) {missing}")
    labels: list[str] = []
    where, scale = [], []
    for i, row in df.iterrows():
        if row["type"] != "POS":
            continue  # orientation, latency … channels are not marker positions
        if row["component"] not in _COMPONENTS:
            raise RecordingFormatError(
                path, f"line {i + 2}: POS channel component {row['component']!r}, expected x/y/z"
            )
        if row["units"] not in _LENGTH_UNITS:
            raise RecordingFormatError(
                path, f"line {i + 2}: units {row['units']!r}, expected one of {list(_LENGTH_UNITS)}"
            )
        label = str(label_map.get(row["tracked_point"], row["tracked_point"]))
        if label not in labels:
            labels.append(label)
        where.append((int(i), labels.index(label), _COMPONENTS.index(row["component"])))
        scale.append(_LENGTH_UNITS[row["units"]])
    seen = {(m, k) for _, m, k in where}
    if len(seen) != len(where) or len(seen) != 3 * len(labels):
        raise RecordingFormatError(path, "every tracked point needs exactly one POS channel per axis x, y, z")
    return labels, where, scale


def read_motion(path: str | os.PathLike, sidecar: dict) -> MarkerData:
    """Read a BIDS ``_motion.tsv`` (columns as its ``_channels.tsv`` rows) into metres.

    Parameters
    ----------
    path : path
        The ``*_motion.tsv`` file; its ``*_channels.tsv`` sits beside it.
    sidecar : dict
        The recording's sidecar (``markers``, ``optotrak_rate_hz``, optional ``label_map`` from the
        lab's ``tracked_point`` labels to the study's).

    Returns
    -------
    MarkerData
        Positions in metres (NaN where ``n/a``), labels in the sidecar's order.
    """
    path = Path(path)
    parsed = parse_bids_name(path.name)
    chan = path.with_name(bids_name(parsed[0], "channels", ".tsv")) if parsed else path
    labels, where, scale = _channels(chan, sidecar.get("label_map") or {})
    n_cols = len(pd.read_csv(chan, sep="\t", dtype=str, keep_default_na=False))
    table = _read_numeric_tsv(path, n_cols, header=False)
    xyz = np.full((table.num_rows, len(labels), 3), np.nan)
    for (col, m, k), s in zip(where, scale, strict=True):
        v = table.column(col).to_numpy(zero_copy_only=False).astype(np.float64)
        xyz[:, m, k] = v if s == 1.0 else v * s
    if labels != list(sidecar["markers"]):
        raise RecordingFormatError(
            chan, f"tracked points {labels} differ from the sidecar's markers {sidecar['markers']}"
        )
    return MarkerData(labels=labels, rate_hz=float(sidecar["optotrak_rate_hz"]), xyz=xyz)


def _physio_json(path: Path) -> Path:
    return path.with_name(path.name[: -len(".tsv.gz")] + ".json")


def _read_one_eye(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    meta = _read_json(_physio_json(path))
    cols = meta.get("Columns")
    if not (isinstance(cols, list) and cols[:3] == ["timestamp", "x_coordinate", "y_coordinate"]):
        raise RecordingFormatError(
            _physio_json(path), f"Columns must start timestamp, x_coordinate, y_coordinate: {cols}"
        )
    unit = (meta.get("timestamp") or {}).get("Units", "s")
    if unit not in _TIME_UNITS:
        raise RecordingFormatError(_physio_json(path), f"timestamp Units {unit!r}, expected one of {list(_TIME_UNITS)}")
    t = _read_numeric_tsv(path, len(cols), header=False)
    ts, x, y = (t.column(i).to_numpy(zero_copy_only=False).astype(np.float64) for i in range(3))
    if np.isnan(ts).any():
        raise RecordingFormatError(path, f"line {int(np.flatnonzero(np.isnan(ts))[0]) + 1}: no timestamp")
    return ts * _TIME_UNITS[unit] if unit != "s" else ts, x, y


def read_eye_physio(left: Path | None, right: Path | None, rate_hz: float | None = None) -> EyeData:
    """Read the BIDS eye-tracking physio files of the two eyes into one :class:`EyeData`.

    Parameters
    ----------
    left, right : path or None
        ``*_recording-eye1_physio.tsv.gz`` (left) and ``…eye2…`` (right); a missing eye is all
        invalid. Both eyes must share their time stamps.
    rate_hz : float, optional
        Expected rate (Hz), checked against the time stamps (within 1 %).

    Returns
    -------
    EyeData
        ``time_s`` on the eye-tracker clock; a sample is valid where x and y are both present.
    """
    got = {side: _read_one_eye(Path(p)) for side, p in (("left", left), ("right", right)) if p is not None}
    if not got:
        raise RecordingFormatError(None, "no eye-tracking file")
    t = next(iter(got.values()))[0]
    if len(got) == 2 and not np.array_equal(got["left"][0], got["right"][0]):
        raise RecordingFormatError(right, "the two eyes' timestamps differ (one eye-tracker clock expected)")
    if len(t) > 1 and not (np.diff(t) > 0).all():
        raise RecordingFormatError(left or right, "timestamp does not increase")
    if rate_hz is not None and len(t) > 1:
        measured = (len(t) - 1) / (t[-1] - t[0])
        if abs(measured - rate_hz) > 0.01 * rate_hz:
            raise RecordingFormatError(
                left or right, f"time stamps give {measured:.3f} Hz, SamplingFrequency {rate_hz:g} Hz"
            )
    sides = {}
    for side in ("left", "right"):
        if side in got:
            _, x, y = got[side]
        else:
            x = y = np.full(len(t), np.nan)
        sides[side] = EyeSide(x=x, y=y, valid=np.isfinite(x) & np.isfinite(y))
    return EyeData(time_s=t, left=sides["left"], right=sides["right"])


def read_events_bids(path: str | os.PathLike) -> pd.DataFrame:
    """Read a BIDS ``_events.tsv`` (``onset``, ``duration``, ``trial_type``) as the study's events
    (``onset_s`` on the Optotrak clock, ``type``)."""
    from .eye import EVENT_TYPES

    path = Path(path)
    t = _read_numeric_tsv(path, None, header=True, types={"onset": pa.float64(), "trial_type": pa.string()})
    missing = [c for c in ("onset", "duration", "trial_type") if c not in t.column_names]
    if missing:
        raise RecordingFormatError(path, f"missing column(s) {missing}")
    onset = t.column("onset").to_numpy(zero_copy_only=False).astype(np.float64)
    kind = [str(v) for v in t.column("trial_type").to_pylist()]
    if np.isnan(onset).any():
        raise RecordingFormatError(path, "empty onset")
    unknown = sorted(set(kind) - EVENT_TYPES)
    if unknown:
        raise RecordingFormatError(path, f"unknown trial_type(s) {unknown}; known: {sorted(EVENT_TYPES)}")
    if len(onset) > 1 and not (np.diff(onset) >= 0).all():
        raise RecordingFormatError(path, "onset is not sorted")
    return pd.DataFrame({"onset_s": onset, "type": kind})


def load_part(rec, part: str):
    """Load one part (``markers`` | ``eye`` | ``events``) of a recording indexed by :func:`scan_bids`."""
    if part == "markers":
        return read_motion(rec.paths["optotrak"], rec.sidecar)
    if part == "eye":
        if rec.paths.get("eye") is None:
            return None
        return read_eye_physio(rec.paths.get("eye_left"), rec.paths.get("eye_right"), rec.sidecar.get("eye_rate_hz"))
    p = rec.paths.get("events")
    return None if p is None else read_events_bids(p)


def _read_participants(path: Path, problems: list) -> pd.DataFrame | None:
    from .sidecar import PARTICIPANT_COLUMNS

    if not path.is_file():
        problems.append(RecordingFormatError(path, "missing participants.tsv"))
        return None
    try:
        df = pd.read_csv(path, sep="\t", dtype=str, keep_default_na=False, na_values=[MISSING])
    except (ValueError, pd.errors.ParserError) as exc:
        problems.append(RecordingFormatError(path, f"cannot read participants table ({str(exc).splitlines()[0]})"))
        return None
    for c in PARTICIPANT_COLUMNS:
        if c not in df.columns:
            df[c] = np.nan  # BIDS recommends these columns; it does not require them
    if "age" in df.columns:
        df["age"] = pd.to_numeric(df["age"], errors="coerce")
    return df


def _scans(session_dir: Path) -> dict[str, str]:
    out = {}
    for p in session_dir.glob("*_scans.tsv"):
        try:
            df = pd.read_csv(p, sep="\t", dtype=str, keep_default_na=False)
        except (ValueError, pd.errors.ParserError):
            continue
        if {"filename", "acq_time"} <= set(df.columns):
            out.update(dict(zip(df["filename"], df["acq_time"], strict=True)))
    return out


def _eye_files(folder: Path, ent: dict) -> tuple[dict[str, Path], list[RecordingFormatError]]:
    """The eye-tracking physio files of a recording, by eye (``RecordedEye`` decides)."""
    found: dict[str, Path] = {}
    errors = []
    for tracksys in dict.fromkeys((ent.get("tracksys"), None)):  # named with the tracksys entity, or without
        base = bids_name({**ent, "tracksys": tracksys}, "", "")[:-1]
        for p in sorted(folder.glob(f"{base}_recording-*_physio.tsv.gz")):
            try:
                meta = _read_json(_physio_json(p))
            except RecordingFormatError as exc:
                errors.append(exc)
                continue
            if meta.get("PhysioType") != "eyetrack":
                continue
            eye = meta.get("RecordedEye")
            if eye not in EYE_RECORDINGS:
                errors.append(RecordingFormatError(_physio_json(p), f"RecordedEye {eye!r}, expected left or right"))
            elif eye in found:
                errors.append(RecordingFormatError(p, f"a second {eye}-eye file for the recording ({found[eye].name})"))
            else:
                found[eye] = p
    return found, errors


def _derived_sidecar(ent: dict, motion_meta: dict, eyes: dict[str, Path], start_time: str | None) -> dict:
    """The sidecar keys BIDS itself gives (rates, names, clock offset, start time, position/pattern)."""
    out: dict = {
        "subject": ent["subject"],
        "session": ent["session"],
        "task": ent["task"],
        "run": int(ent.get("run", "1")),
    }
    if "SamplingFrequency" in motion_meta:
        out["optotrak_rate_hz"] = motion_meta["SamplingFrequency"]
    if start_time:
        out["start_time"] = start_time
    m = _ACQ.match(ent.get("acq") or "")
    if ent["task"] == "calib" and m:
        out["position"], out["pattern"] = m["position"], int(m["pattern"])
    for p in eyes.values():
        pj = _read_json(_physio_json(p))
        out.setdefault("eye_rate_hz", pj.get("SamplingFrequency"))
        offset = (pj.get(NAMESPACE) or {}).get("eye_offset_s")
        if offset is None and "StartTime" in pj:
            first, _, _ = _read_one_eye(p)
            offset = float(first[0]) - float(pj["StartTime"]) if len(first) else 0.0
        if offset is not None:
            out.setdefault("eye_offset_s", offset)
    return out


def _bids_recording(root: Path, motion: Path, meta: dict, dataset_label_map: dict, scans: dict):  # noqa: C901
    from .study import Recording

    parsed = parse_bids_name(motion.name)
    if parsed is None or parsed[2] != ".tsv" or parsed[1] != "motion":
        return None, RecordingFormatError(motion, "file name does not parse as a BIDS _motion.tsv name")
    ent = parsed[0]
    folder = motion.parent
    errors: list[RecordingFormatError] = []
    expected = Path(f"sub-{ent['subject']}") / f"ses-{ent.get('session')}" / "motion"
    if folder.relative_to(root) != expected:
        errors.append(
            RecordingFormatError(motion, f"file is in {folder.relative_to(root)}/ but its name says {expected}/")
        )
    paths: dict[str, Path | None] = {
        "optotrak": motion,
        "channels": folder / bids_name(ent, "channels", ".tsv"),
        "sidecar": folder / bids_name(ent, "motion", ".json"),
        "events": None,
        "eye": None,
        "eye_left": None,
        "eye_right": None,
    }
    for tracksys in (None, ent.get("tracksys")):  # the metronome drives the juggling blocks only
        ev = folder / bids_name({**ent, "tracksys": tracksys}, "events", ".tsv")
        if paths["events"] is None and ev.is_file() and ent["task"] == "juggle":
            paths["events"] = ev
    eyes, eye_errors = _eye_files(folder, ent)
    errors += eye_errors
    for side, p in eyes.items():
        paths[f"eye_{side}"] = p
        paths[f"eye_{side}_json"] = _physio_json(p)
    paths["eye"] = paths["eye_left"] or paths["eye_right"]
    sc = None
    try:
        motion_meta, used = _inherited_json(root, motion, ent, "motion")
        for i, j in enumerate(u for u in used if u != paths["sidecar"]):
            paths[f"inherited_{i}"] = j
        ns = motion_meta.get(NAMESPACE) or {}
        label_map = {**dataset_label_map, **(ns.get("label_map") or {})}
        start = scans.get(f"motion/{motion.name}")
        sc = {**_derived_sidecar(ent, motion_meta, eyes, start), **(ns.get("sidecar") or {})}
        labels, _, _ = _channels(paths["channels"], label_map)
        sc.setdefault("markers", labels)
        if label_map:
            sc["label_map"] = label_map
        sc = validate_sidecar(sc, paths["sidecar"])
        errors += _check_bids_consistency(ent, sc, motion_meta, labels, meta, paths)
    except RecordingFormatError as exc:
        errors.append(exc)
    position, pattern = (sc.get("position"), sc.get("pattern")) if sc and ent["task"] == "calib" else (None, None)
    rec = Recording(
        subject=ent["subject"],
        session=str(ent.get("session")),
        task=ent["task"],
        run=int(ent.get("run", "1")),
        acq=position if position is not None else ent.get("acq"),
        pattern=pattern,
        stem=_study_stem(ent, position, pattern),
        paths=paths,
        sidecar=sc if not errors else None,
        errors=errors,
    )
    return rec, None


def _check_bids_consistency(ent, sc, motion_meta, labels, meta, paths) -> list[RecordingFormatError]:
    side = paths["sidecar"]
    errs = []
    for key in ("subject", "session", "task"):
        if str(sc[key]) != str(ent.get(key)):
            errs.append(
                RecordingFormatError(side, f"sidecar {key} {sc[key]!r} disagrees with the file name ({ent.get(key)!r})")
            )
    if "run" in ent and sc["run"] != int(ent["run"]):
        errs.append(RecordingFormatError(side, f"sidecar run {sc['run']} disagrees with run-{ent['run']}"))
    if list(sc["markers"]) != labels:
        errs.append(
            RecordingFormatError(
                paths["channels"], f"tracked points {labels} differ from the sidecar's markers {sc['markers']}"
            )
        )
    unknown = [m for m in labels if m not in known_marker_labels(meta)]
    if unknown:
        errs.append(
            RecordingFormatError(
                paths["channels"],
                f"unknown marker label(s) {unknown}: give a JuggleAnalysis.label_map (see docs/bids.md)",
            )
        )
    rate = motion_meta.get("SamplingFrequency")
    if rate is None or abs(float(rate) - sc["optotrak_rate_hz"]) > 1e-6 * sc["optotrak_rate_hz"]:
        errs.append(
            RecordingFormatError(
                side, f"SamplingFrequency {rate} disagrees with optotrak_rate_hz {sc['optotrak_rate_hz']}"
            )
        )
    if sc["task"] == "juggle" and float(sc["tempo_ms"]) not in {float(t) for t in meta["design"]["blocks_ms"]}:
        errs.append(
            RecordingFormatError(side, f"tempo {sc['tempo_ms']} ms is outside the design {meta['design']['blocks_ms']}")
        )
    need = {"juggle": ("eye", "events"), "calib": ("eye",), "table": ()}.get(sc["task"], ())
    missing = [p for p in need if paths.get(p) is None]
    if missing:
        names = {"eye": "eye-tracking physio (recording-eye1/eye2)", "events": "_events.tsv"}
        errs.append(
            RecordingFormatError(
                paths["optotrak"], f"recording is missing its {', '.join(names[m] for m in missing)} file(s)"
            )
        )
    return errs


def scan_bids(path: str | os.PathLike):
    """Index a BIDS dataset laid out as :func:`export_bids` writes it (see the module docs).

    Parameters
    ----------
    path : path
        The dataset root (``dataset_description.json`` with ``JuggleAnalysis.study``).

    Returns
    -------
    Study
        Recordings with study-layout stems and sidecars, so the pipeline runs on it unchanged;
        problems collected per recording, never raised (only a missing or invalid
        ``dataset_description.json`` is fatal).
    """
    from .study import Study, _natural_key

    root = Path(path)
    dd_path = root / "dataset_description.json"
    dd = _read_json(dd_path)
    ns = dd.get(NAMESPACE)
    if not isinstance(ns, dict) or not isinstance(ns.get("study"), dict):
        raise RecordingFormatError(
            dd_path, f"has no {NAMESPACE}.study object (the apparatus and design, as in study.json); see docs/bids.md"
        )
    meta = validate_study_json(ns["study"], dd_path)
    label_map = ns.get("label_map") or {}
    problems: list[RecordingFormatError] = []
    participants = _read_participants(root / "participants.tsv", problems)
    recordings = []
    for p in sorted(root.glob("sub-*/motion/*_motion.tsv")):
        problems.append(RecordingFormatError(p, "recordings must be in session folders (sub-<id>/ses-<n>/motion/)"))
    scans_by_dir: dict[Path, dict] = {}
    for motion in sorted(root.glob("sub-*/ses-*/motion/*_motion.tsv")):
        sdir = motion.parent.parent
        if sdir not in scans_by_dir:
            scans_by_dir[sdir] = _scans(sdir)
        rec, err = _bids_recording(root, motion, meta, label_map, scans_by_dir[sdir])
        if err is not None:
            problems.append(err)
            continue
        problems.extend(rec.errors)
        recordings.append(rec)
    seen: dict[str, Path] = {}
    for rec in recordings:
        if rec.stem in seen:
            err = RecordingFormatError(
                rec.paths["optotrak"], f"two files claim the same recording {rec.stem} ({seen[rec.stem].name})"
            )
            rec.errors.append(err)
            rec.sidecar = None
            problems.append(err)
        seen.setdefault(rec.stem, rec.paths["optotrak"])
    recordings.sort(key=lambda r: _natural_key(r.stem))
    return Study(
        root=root, meta=meta, participants=participants, recordings=recordings, problems=problems, meta_path=dd_path
    )


# ----------------------------------------------------------------------------- derivatives


def derivative_description(study_root: str | os.PathLike, meta_path: str | os.PathLike, config_digest: str) -> dict:
    """``DERIV/dataset_description.json``: the derivatives as a BIDS derivative dataset.

    Parameters
    ----------
    study_root : path
        The analysed study (a study folder or a BIDS dataset).
    meta_path : path
        The file that holds the study's metadata (``study.json`` or ``dataset_description.json``).
    config_digest : str
        SHA-256 (hex) of the analysis configuration's values, as the pipeline serialises them.

    Returns
    -------
    dict
        ``Name``, ``BIDSVersion``, ``DatasetType`` = ``derivative``, ``GeneratedBy`` (``juggle-analysis``,
        its version, the configuration digest) and ``SourceDatasets`` (the study's location, and
        its DOI and version when its own ``dataset_description.json`` gives them).
    """
    from .. import __version__

    root = Path(study_root).resolve()
    meta_path = Path(meta_path)
    try:
        src = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        src = {}
    is_bids = meta_path.name == "dataset_description.json"
    name = src.get("Name") if is_bids else src.get("name")
    source = {"URL": root.as_uri()}
    if is_bids and src.get("DatasetDOI"):
        source["DOI"] = str(src["DatasetDOI"])
    if is_bids and src.get("DatasetVersion"):
        source["Version"] = str(src["DatasetVersion"])
    return {
        "Name": f"juggle-analysis derivatives of {name or root.name}",
        "BIDSVersion": BIDS_VERSION,
        "DatasetType": "derivative",
        "GeneratedBy": [
            {
                "Name": "juggle-analysis",
                "Version": __version__,
                "Description": "juggle run: cycle and impact tables, gaze calibration and validation, "
                f"statistics, tables, figures and report; analysis configuration sha256:{config_digest}",
                "ConfigurationDigest": f"sha256:{config_digest}",
            }
        ],
        "SourceDatasets": [source],
    }
