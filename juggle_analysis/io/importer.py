"""``juggle import``: a lab's own folder and a manifest → a study in the SPEC §3 layout (SPEC §10).

The manifest (CSV or TSV, one row per file) names each file (``path``,
relative to the manifest's folder), its ``kind`` (``optotrak`` | ``eye`` |
``events``) and the recording it belongs to (``subject``, ``session``,
``task``, ``run``, and ``acq``/``pattern`` for calibrations), plus the sidecar
values the files do not carry (``tempo_ms``, ``vision`` = with | without,
``block``, ``purpose``, ``start_time``, ``eye_offset_s``, ``markers`` for
``.n3d`` files, and any other sidecar key as a column of the same name). The
rows of one recording may spread its values over several rows; given values
must agree. The study configuration (TOML) holds ``[apparatus]`` and
``[design]`` (the tables of ``juggle synth --config``), ``[markers]``, the map
from the lab's marker labels to the study's (``"Helmet 1" = "head_a"``; see
:mod:`juggle_analysis.io.labels` for ``"LABEL#k"`` keys and dropping a marker
with ``""``), and optionally ``[participants]`` (``"01" = {sex = "F", age = 24,
handedness = "R"}``).

Everything is checked before anything is written: every problem is collected
as (row, column, what is wrong) — row 1 is the header line, the first file row
is row 2 — and raised together as :class:`ManifestError`. The output holds
study.json, participants.tsv and, per recording, its files under the §3 names
with their bytes unchanged (copied, or hard-linked), and a sidecar with every
§3 key, the label map and each source file's path and SHA-256. The lab's
folder is never written to; an existing output is replaced whole only with
``force``.
"""

from __future__ import annotations

import csv
import hashlib
import math
import os
import re
import shutil
import tempfile
import tomllib
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import pandas as pd

from .errors import RecordingFormatError
from .eye import EVENT_COLUMNS, EYE_COLUMNS
from .labels import duplicate_message, map_labels
from .markers import MARKER_EXTENSIONS, read_markers_header
from .pupil import is_pupil_header
from .safe import duplicates
from .sidecar import (
    DEFAULT_ANTHROPOMETRY,
    DEFAULT_MARKERS,
    PARTICIPANT_COLUMNS,
    POSITIONS,
    TASKS,
    known_marker_labels,
    validate_study_json,
    write_participants,
    write_sidecar,
    write_study_json,
)

KINDS = ("optotrak", "eye", "events")
REQUIRED_COLUMNS = ("path", "kind", "subject", "session", "task", "run")
#: recording-level columns: name -> (parse kind, tasks it applies to)
VALUE_COLUMNS = {
    "acq": ("position", ("calib",)),
    "pattern": ("pattern", ("calib",)),
    "position": ("position", ("calib",)),
    "tempo_ms": ("number", ("juggle",)),
    "vision": ("vision", ("juggle",)),
    "block": ("int", ("juggle",)),
    "purpose": ("purpose", ("calib",)),
    "primary_hold_s": ("number", ("calib",)),
    "target_marker": ("str", ("calib",)),
    "start_time": ("time", TASKS),
    "eye_offset_s": ("number", TASKS),
    "optotrak_rate_hz": ("number", TASKS),
    "eye_rate_hz": ("number", TASKS),
    "eye_min_confidence": ("number", ("juggle", "calib")),
}
FILE_COLUMNS = ("markers",)
KNOWN_COLUMNS = (*REQUIRED_COLUMNS, *VALUE_COLUMNS, *FILE_COLUMNS)
PARTS = {"juggle": ("optotrak", "eye", "events"), "calib": ("optotrak", "eye"), "table": ("optotrak",)}
NEEDED = {
    "juggle": ("start_time", "eye_offset_s", "tempo_ms", "vision", "block"),
    "calib": ("start_time", "eye_offset_s", "position", "pattern", "primary_hold_s"),
    "table": ("start_time",),
}
CONFIG_TABLES = ("apparatus", "design", "markers", "participants", "anthropometry")
_ID = re.compile(r"^[A-Za-z0-9]+$")
_WHAT = {"number": "a number", "int": "a whole number (1, 2, …)", "time": "an ISO 8601 time (2024-03-01T09:30:00)"}


@dataclass(frozen=True)
class Problem:
    """One thing wrong with the manifest or the configuration."""

    row: int | None
    column: str | None
    message: str

    def __str__(self) -> str:
        where = ", ".join(p for p in (f"row {self.row}" if self.row else "", self.column or "") if p)
        return f"{where}: {self.message}" if where else self.message


class ManifestError(RecordingFormatError):
    """Every problem of a manifest (and its configuration), raised together; nothing was written."""

    def __init__(self, path, problems: list[Problem]):
        self.problems = list(problems)
        lines = [f"{len(self.problems)} problem(s); nothing was written:"] + [f"  {p}" for p in self.problems]
        super().__init__(path, "\n".join(lines))


@dataclass
class _Recording:
    key: tuple
    rows: list[int]
    files: dict[str, tuple[int, Path, str]] = field(default_factory=dict)  # kind -> (row, path, as written)
    values: dict[str, tuple[int, object]] = field(default_factory=dict)  # column -> (row, value)
    markers: tuple[int, list[str]] | None = None

    @property
    def subject(self):
        return self.key[0]

    @property
    def session(self):
        return self.key[1]

    @property
    def task(self):
        return self.key[2]

    @property
    def run(self):
        return self.key[5]

    def value(self, column, default=None):
        return self.values[column][1] if column in self.values else default

    def stem(self) -> str:
        acq, pattern = self.key[3], self.key[4]
        s = f"sub-{self.subject}_ses-{self.session}_task-{self.task}"
        if acq:
            s += f"_acq-{acq}"
        if pattern:
            s += f"_pattern-{pattern}"
        return s + f"_run-{self.run:02d}"


# ----------------------------------------------------------------------------- configuration


def load_import_config(path: str | os.PathLike) -> tuple[dict, dict[str, str], dict, list[Problem]]:
    """Read STUDY.toml: ``(study.json dict, label map, participants, problems)``.

    Parameters
    ----------
    path : path-like
        TOML with ``[apparatus]``, ``[design]`` (SPEC §7), ``[markers]`` (lab
        label → study label) and optionally ``[participants]`` and
        ``[anthropometry]``.

    Returns
    -------
    tuple
        The study.json content (not yet validated against the manifest), the
        label map, ``{subject id: {sex, age, handedness}}`` and the problems
        found (row None, column = the TOML key).
    """
    path = Path(path)
    problems: list[Problem] = []
    try:
        with open(path, "rb") as fh:
            cfg = tomllib.load(fh)
    except OSError as exc:
        raise RecordingFormatError(path, f"cannot read the study configuration ({exc.strerror or exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise RecordingFormatError(path, f"not valid TOML ({exc})") from None
    for k in cfg:
        if k not in CONFIG_TABLES:
            problems.append(Problem(None, f"[{k}]", f"unknown table (known: {', '.join(CONFIG_TABLES)})"))
    label_map = cfg.get("markers", {})
    known = known_marker_labels({"markers": DEFAULT_MARKERS})
    if not isinstance(label_map, dict):
        problems.append(Problem(None, "[markers]", "must be a table of lab label = study label"))
        label_map = {}
    for lab, ours in label_map.items():
        if not isinstance(ours, str) or (ours != "" and ours not in known):
            problems.append(
                Problem(None, f"[markers] {lab!r}", f"maps to {ours!r}, not a study label ({', '.join(sorted(known))})")
            )
    meta = {
        "name": f"imported study ({path.stem})",
        "apparatus": dict(cfg.get("apparatus", {})),
        "design": dict(cfg.get("design", {})),
        "markers": {k: (list(v) if isinstance(v, list) else v) for k, v in DEFAULT_MARKERS.items()},
        "anthropometry": {**DEFAULT_ANTHROPOMETRY, **cfg.get("anthropometry", {})},
    }
    participants = cfg.get("participants", {})
    return meta, {str(k): v for k, v in label_map.items() if isinstance(v, str)}, participants, problems


# ----------------------------------------------------------------------------- manifest parsing


def _parse(kind: str, raw: str, design_tempi: list[float]):
    """A cell's value, or raise ValueError with what is wrong."""
    if kind == "str":
        return raw
    if kind == "number":
        v = float(raw)
        if not math.isfinite(v):
            raise ValueError(f"{raw!r} is not a finite number")
        return v
    if kind == "int":
        v = int(raw)
        if v < 1:
            raise ValueError(f"{raw!r} must be 1 or more")
        return v
    if kind == "pattern":
        if raw not in ("1", "2", "3"):
            raise ValueError(f"{raw!r} is not a pattern (1, 2 or 3)")
        return int(raw)
    if kind == "position":
        if raw not in POSITIONS:
            raise ValueError(f"{raw!r} is not a position (A, B, C or D)")
        return raw
    if kind == "vision":
        if raw not in ("with", "without"):
            raise ValueError(f"{raw!r} is not 'with' or 'without'")
        return raw == "with"
    if kind == "purpose":
        if raw not in ("calibration", "validation"):
            raise ValueError(f"{raw!r} is not 'calibration' or 'validation'")
        return raw
    if kind == "time":
        datetime.fromisoformat(raw)
        return raw
    raise AssertionError(kind)


def _read_rows(path: Path) -> tuple[list[str], list[tuple[int, dict, bool]]]:
    """Header and ``(row number, {column: cell}, more cells than columns)`` of each non-blank row."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise RecordingFormatError(path, f"cannot read the manifest ({exc})") from None
    first = text.split("\n", 1)[0]
    delim = "\t" if path.suffix.lower() == ".tsv" or ("\t" in first and "," not in first) else ","
    reader = csv.reader(text.splitlines(), delimiter=delim)
    try:
        header = [h.strip() for h in next(reader)]
    except StopIteration:
        raise RecordingFormatError(path, "the manifest is empty") from None
    rows = []
    for i, cells in enumerate(reader, start=2):
        if not any(c.strip() for c in cells):
            continue
        extra = len(cells) > len(header) and any(c.strip() for c in cells[len(header) :])
        cells = [c.strip() for c in cells] + [""] * (len(header) - len(cells))
        rows.append((i, dict(zip(header, cells, strict=False)), extra))
    return header, rows


def _check_header(header: list[str]) -> list[Problem]:
    problems = []
    for col in header:
        if col not in KNOWN_COLUMNS:
            problems.append(Problem(1, col or "(empty)", f"unknown column (known: {', '.join(KNOWN_COLUMNS)})"))
    for col in duplicates(header):
        problems.append(Problem(1, col, "column given twice"))
    for col in REQUIRED_COLUMNS:
        if col not in header:
            problems.append(Problem(1, col, "missing column"))
    return problems


def _recording_key(i: int, row: dict, problems: list[Problem]) -> tuple | None:
    ok = True
    ids = {}
    for col, prefix in (("subject", "sub-"), ("session", "ses-")):
        v = row.get(col, "")
        v = v[len(prefix) :] if v.startswith(prefix) else v
        if not _ID.match(v):
            problems.append(Problem(i, col, f"{row.get(col, '')!r} is not a {col} id (letters and digits)"))
            ok = False
        ids[col] = v
    task = row.get("task", "")
    if task not in TASKS:
        problems.append(Problem(i, "task", f"{task!r} is not a task ({', '.join(TASKS)})"))
        ok = False
    try:
        run = _parse("int", row.get("run", ""), [])
    except ValueError:
        problems.append(Problem(i, "run", f"{row.get('run', '')!r} is not a run number (1, 2, …)"))
        ok = False
    acq = row.get("acq", "") or (row.get("position", "") if task == "calib" else "")
    pattern = row.get("pattern", "")
    if not ok:
        return None
    return (
        ids["subject"],
        ids["session"],
        task,
        acq or None,
        int(pattern) if pattern in ("1", "2", "3") else None,
        run,
    )


def _file_part(i: int, row: dict, root: Path, problems: list[Problem]) -> tuple[str, Path] | None:
    kind = row.get("kind", "")
    if kind not in KINDS:
        problems.append(Problem(i, "kind", f"{kind!r} is not a file kind ({', '.join(KINDS)})"))
        return None
    raw = row.get("path", "")
    if not raw:
        problems.append(Problem(i, "path", "empty"))
        return None
    src = (root / raw).resolve()
    if not src.is_file():
        problems.append(Problem(i, "path", f"no such file: {src}"))
        return None
    ext = src.suffix.lower()
    allowed = {"optotrak": MARKER_EXTENSIONS, "eye": (".tsv", ".csv"), "events": (".tsv",)}[kind]
    if ext not in allowed:
        problems.append(Problem(i, "path", f"a {kind} file must end in {' or '.join(allowed)}, not {ext or '(none)'}"))
        return None
    return kind, src


def _parse_manifest(path: Path, tempi: list[float]) -> tuple[dict[tuple, _Recording], list[Problem]]:
    header, rows = _read_rows(path)
    problems = _check_header(header)
    root = path.parent
    recs: dict[tuple, _Recording] = {}
    for i, row, extra in rows:
        if extra:
            problems.append(Problem(i, None, f"more cells than the {len(header)} columns"))
        key = _recording_key(i, row, problems)
        part = _file_part(i, row, root, problems)
        if key is None:
            continue
        rec = recs.setdefault(key, _Recording(key=key, rows=[]))
        rec.rows.append(i)
        if part is not None:
            kind, src = part
            if kind in rec.files:
                problems.append(
                    Problem(
                        i,
                        "kind",
                        f"duplicate recording: row {rec.files[kind][0]} already gives the {kind} file of {rec.stem()}",
                    )
                )
            else:
                rec.files[kind] = (i, src, row["path"])
        if row.get("markers"):
            labels = [s.strip() for s in row["markers"].split(";")]
            if row.get("kind") != "optotrak":
                problems.append(Problem(i, "markers", "markers belong on the optotrak row"))
            elif any(not s for s in labels):
                problems.append(Problem(i, "markers", "an empty label (labels are separated by ';')"))
            else:
                rec.markers = (i, labels)
        _row_values(i, row, rec, tempi, problems)
    return recs, problems


def _row_values(i: int, row: dict, rec: _Recording, tempi: list[float], problems: list[Problem]) -> None:
    for col, (kind, tasks) in VALUE_COLUMNS.items():
        raw = row.get(col, "")
        if raw == "":
            continue
        if rec.task not in tasks:
            problems.append(Problem(i, col, f"does not apply to task {rec.task} (only {', '.join(tasks)})"))
            continue
        try:
            value = _parse(kind, raw, tempi)
        except ValueError as exc:
            msg = str(exc) if str(exc).startswith("'") else f"{raw!r} is not {_WHAT[kind]}"
            problems.append(Problem(i, col, msg))
            continue
        if col == "tempo_ms" and value not in tempi:
            problems.append(Problem(i, col, f"{raw} ms is outside the design's tempi {sorted(set(tempi))}"))
            continue
        if col == "acq":
            col = "position"
        if col in rec.values and rec.values[col][1] != value:
            j, other = rec.values[col]
            problems.append(Problem(i, col, f"{raw!r} disagrees with row {j} ({other!r}) of the same recording"))
            continue
        rec.values.setdefault(col, (i, value))


# ----------------------------------------------------------------------------- checks against the files


def _check_recording(rec: _Recording, label_map: dict, known: set, apparatus: dict, problems: list[Problem]) -> None:
    first = rec.rows[0]
    for kind in PARTS[rec.task]:
        if kind not in rec.files:
            problems.append(Problem(first, "kind", f"{rec.stem()} has no {kind} file"))
    for kind in rec.files:
        if kind not in PARTS[rec.task]:
            problems.append(Problem(rec.files[kind][0], "kind", f"a {rec.task} recording has no {kind} file"))
    for col in NEEDED[rec.task]:
        if col not in rec.values:
            problems.append(Problem(first, col, f"missing: {rec.stem()} needs {col}"))
    if rec.task == "calib" and rec.key[4] is None:
        problems.append(Problem(first, "pattern", f"missing: {rec.stem()} needs pattern"))
    if "eye" in rec.files:
        _check_eye_file(rec, problems)
    if "events" in rec.files:
        row, src, _ = rec.files["events"]
        if _first_line(src).rstrip("\r\n").split("\t") != EVENT_COLUMNS:
            problems.append(Problem(row, "path", f"{src} is not an events file (header {'/'.join(EVENT_COLUMNS)})"))
    if "optotrak" in rec.files:
        _check_marker_file(rec, label_map, known, apparatus, problems)


def _first_line(path: Path) -> str:
    try:
        with open(path, encoding="utf-8", errors="replace") as fh:
            return fh.readline(65536)
    except OSError:
        return ""


def _eye_format(src: Path) -> str | None:
    line = _first_line(src)
    if is_pupil_header(line):
        return "pupil"
    if line.rstrip("\r\n").split("\t") == EYE_COLUMNS:
        return "tsv"
    return None


def _check_eye_file(rec: _Recording, problems: list[Problem]) -> None:
    row, src, _ = rec.files["eye"]
    if _eye_format(src) is None:
        problems.append(
            Problem(row, "path", f"{src} is neither an eye-tracker TSV nor a Pupil Labs pupil_positions.csv export")
        )


def _check_marker_file(rec, label_map, known, apparatus, problems) -> None:
    row, src, _ = rec.files["optotrak"]
    try:
        head = read_markers_header(src)
    except RecordingFormatError as exc:
        problems.append(Problem(row, "path", exc.problem))
        return
    given = rec.markers[1] if rec.markers else None
    if head["labels"] is None:
        if given is None:
            problems.append(Problem(row, "markers", "an .n3d file carries no labels: list them (';'-separated)"))
            return
        if len(given) != head["n_markers"]:
            problems.append(Problem(row, "markers", f"{len(given)} labels for the file's {head['n_markers']} markers"))
            return
        labels = given
    else:
        labels = head["labels"]
        if given is not None and given != labels:
            problems.append(Problem(row, "markers", f"{given} differ from the file's labels {labels}"))
    rec.markers = (row, labels)
    kept, mapped = map_labels(labels, label_map)
    uncovered = [lab for lab, m in zip((labels[i] for i in kept), mapped, strict=True) if m not in known]
    if uncovered:
        problems.append(
            Problem(
                row,
                "markers",
                f"labels {uncovered} are neither study labels nor mapped to one by the configuration's [markers]",
            )
        )
    elif duplicates(mapped):
        problems.append(Problem(row, "markers", duplicate_message(labels, kept, mapped)))
    target = rec.value("target_marker", "target")
    if rec.task == "calib" and target not in mapped:
        problems.append(Problem(row, "markers", f"no {target!r} marker (the calibration target) after the map"))
    rate = rec.value("optotrak_rate_hz", apparatus.get("optotrak_rate_hz"))
    if rate is not None and abs(head["rate_hz"] - rate) > 1e-6 * rate:
        problems.append(Problem(row, "path", f"the file's rate is {head['rate_hz']:g} Hz, the study's {rate:g} Hz"))


# ----------------------------------------------------------------------------- writing


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _sidecar(rec: _Recording, apparatus: dict, label_map: dict, sources: dict) -> dict:
    task = rec.task
    meta = {
        "subject": rec.subject,
        "session": rec.session,
        "task": task,
        "run": rec.run,
        "markers": rec.markers[1],
        "optotrak_rate_hz": float(rec.value("optotrak_rate_hz", apparatus["optotrak_rate_hz"])),
    }
    if task != "table":
        meta["eye_rate_hz"] = float(rec.value("eye_rate_hz", apparatus["eye_rate_hz"]))
        meta["eye_offset_s"] = rec.value("eye_offset_s")
    meta["start_time"] = rec.value("start_time")
    if task == "juggle":
        meta.update(tempo_ms=rec.value("tempo_ms"), vision=rec.value("vision"), block=rec.value("block"))
    if task == "calib":
        meta.update(
            position=rec.value("position"),
            pattern=rec.key[4],
            target_marker=rec.value("target_marker", "target"),
            primary_hold_s=rec.value("primary_hold_s"),
        )
        if "purpose" in rec.values:
            meta["purpose"] = rec.value("purpose")
    if "eye_min_confidence" in rec.values:
        meta["eye_min_confidence"] = rec.value("eye_min_confidence")
    meta["label_map"] = dict(label_map)
    meta["sources"] = sources
    return meta


def _dest_name(rec: _Recording, kind: str, src: Path) -> str:
    stem = rec.stem()
    if kind == "optotrak":
        return f"{stem}_optotrak{src.suffix.lower()}"
    if kind == "eye":
        return f"{stem}_eye.csv" if _eye_format(src) == "pupil" else f"{stem}_eye.tsv"
    return f"{stem}_events.tsv"


def _place(src: Path, dest: Path, link: bool) -> None:
    if link:
        try:
            os.link(src, dest)
        except OSError as exc:
            raise RecordingFormatError(
                src, f"cannot hard-link into {dest.parent} ({exc.strerror}); import without --link"
            ) from None
    else:
        shutil.copyfile(src, dest)


def _write(tmp: Path, meta: dict, participants: pd.DataFrame, recs, label_map, link: bool) -> int:
    write_study_json(tmp / "study.json", meta)
    write_participants(tmp / "participants.tsv", participants)
    n = 0
    for rec in recs:
        folder = tmp / f"sub-{rec.subject}" / f"ses-{rec.session}"
        folder.mkdir(parents=True, exist_ok=True)
        sources = {}
        for kind, (_row, src, as_written) in sorted(rec.files.items()):
            sources[kind] = {"path": as_written, "sha256": _sha256(src)}
            _place(src, folder / _dest_name(rec, kind, src), link)
            n += 1
        write_sidecar(folder / f"{rec.stem()}.json", _sidecar(rec, meta["apparatus"], label_map, sources))
    return n


def _participants_table(subjects: list[str], given: dict) -> pd.DataFrame:
    rows = []
    for s in subjects:
        info = given.get(s, given.get(f"sub-{s}", {}))
        rows.append({"participant_id": f"sub-{s}", **{c: info.get(c, "n/a") for c in PARTICIPANT_COLUMNS[1:]}})
    return pd.DataFrame(rows, columns=PARTICIPANT_COLUMNS)


def _check_output(out: Path, sources: list[Path], manifest_dir: Path, force: bool) -> None:
    if out == manifest_dir or manifest_dir in out.parents:
        raise RecordingFormatError(out, "the study would be written inside the lab's folder, which stays untouched")
    if out.exists() and not out.is_dir():
        raise RecordingFormatError(out, "exists and is not a folder")
    if out.is_dir() and any(out.iterdir()):
        if not force:
            raise RecordingFormatError(out, "already exists: pass --force to replace it whole")
        if not (out / "study.json").is_file():
            raise RecordingFormatError(out, "is not a study (no study.json): --force replaces only a study")
        inside = [s for s in sources if out in s.parents]
        if inside:
            raise RecordingFormatError(out, f"holds source files of the manifest ({inside[0]}): it cannot be replaced")


def import_study(
    manifest: str | os.PathLike, config: str | os.PathLike, out: str | os.PathLike, *, link=False, force=False
) -> dict:
    """Build a SPEC §3 study at ``out`` from a lab's folder described by ``manifest``.

    Parameters
    ----------
    manifest : path-like
        CSV or TSV, one row per file (see the module doc and README,
        "Bringing your lab's recordings in").
    config : path-like
        The study configuration TOML (``[apparatus]``, ``[design]``,
        ``[markers]``).
    out : path-like
        The study folder to create.
    link : bool
        Hard-link the files instead of copying them (same file system).
    force : bool
        Replace an existing study at ``out`` whole.

    Returns
    -------
    dict
        ``{"recordings": n, "files": n, "out": Path}``.

    Raises
    ------
    ManifestError
        Every problem of the manifest and configuration (row, column, what);
        nothing is written.
    RecordingFormatError
        An unreadable manifest or configuration, or an output that may not be
        written.
    """
    manifest, out = Path(manifest).resolve(), Path(out).resolve()
    meta, label_map, given_participants, problems = load_import_config(config)
    design = meta["design"]
    tempi = [float(t) for t in design.get("blocks_ms", [])] if isinstance(design.get("blocks_ms"), list) else []
    recs, manifest_problems = _parse_manifest(manifest, tempi)
    problems += manifest_problems
    subjects = sorted({r.subject for r in recs.values()})
    design.setdefault("subjects", len(subjects))
    design.setdefault(
        "sessions", max((len({r.session for r in recs.values() if r.subject == s}) for s in subjects), default=1)
    )
    try:
        meta = validate_study_json(meta, Path(config))
    except RecordingFormatError as exc:
        problems.append(Problem(None, "configuration", exc.problem))
        raise ManifestError(manifest, problems) from None
    known = known_marker_labels(meta)
    for rec in recs.values():
        _check_recording(rec, label_map, known, meta["apparatus"], problems)
    if not recs and not problems:
        problems.append(Problem(None, None, "the manifest lists no files"))
    if problems:
        raise ManifestError(manifest, sorted(problems, key=lambda p: (p.row or 0, p.column or "")))
    sources = [src for r in recs.values() for (_, src, _) in r.files.values()]
    _check_output(out, sources, manifest.parent, force)
    meta["import"] = {"manifest": str(manifest), "manifest_sha256": _sha256(manifest), "label_map": label_map}
    order = sorted(recs.values(), key=lambda r: r.stem())
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.importing-", dir=out.parent))
    try:
        n = _write(tmp, meta, _participants_table(subjects, given_participants), order, label_map, link)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.replaced-", dir=out.parent))
            out.rename(old / out.name)
            tmp.rename(out)
            shutil.rmtree(old)
        else:
            tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"recordings": len(order), "files": n, "out": out}
