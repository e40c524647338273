"""The study index: walk a study folder, parse the BIDS-like names (SPEC §3), group each recording's files.

Problems are collected, not raised, so one bad recording never hides the
others: each :class:`Recording` carries its own ``errors``, and
``Study.problems`` lists every error (including files that could not be
grouped). Only a missing or invalid ``study.json`` is fatal.
"""

from __future__ import annotations

import dataclasses
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from .data import EyeData, MarkerData
from .errors import RecordingFormatError
from .eye import read_events, read_eye
from .markers import MARKER_EXTENSIONS, read_markers, read_markers_header
from .sidecar import known_marker_labels, read_participants, read_sidecar, read_study_json

NAME = re.compile(
    r"^sub-(?P<subject>[A-Za-z0-9]+)_ses-(?P<session>[A-Za-z0-9]+)_task-(?P<task>[A-Za-z0-9]+)"
    r"(?:_acq-(?P<acq>[A-Za-z0-9]+))?(?:_pattern-(?P<pattern>[0-9]+))?_run-(?P<run>[0-9]+)"
    r"(?:_(?P<suffix>optotrak|eye|events))?\.(?P<ext>[A-Za-z0-9]+)$"
)
PART_OF = {("optotrak", ext): "optotrak" for ext in (e[1:] for e in MARKER_EXTENSIONS)}
PART_OF.update({("eye", "tsv"): "eye", ("events", "tsv"): "events", (None, "json"): "sidecar"})
REQUIRED_PARTS = {
    "juggle": ("optotrak", "eye", "events", "sidecar"),
    "calib": ("optotrak", "eye", "sidecar"),
    "table": ("optotrak", "sidecar"),
}
IGNORED_DIRS = {"truth", "derivatives", "sourcedata", "code"}


@dataclass
class Recording:
    """One recording: its files, parsed name and validated sidecar."""

    subject: str
    session: str
    task: str
    run: int
    acq: str | None
    pattern: int | None
    stem: str
    paths: dict[str, Path | None]
    sidecar: dict | None = None
    errors: list[RecordingFormatError] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.errors

    def _check_ok(self):
        if self.errors:
            raise self.errors[0]

    def load_markers(self) -> MarkerData:
        self._check_ok()
        return read_markers(
            self.paths["optotrak"], self.sidecar["markers"], expected_rate_hz=self.sidecar["optotrak_rate_hz"]
        )

    def load_eye(self) -> EyeData | None:
        self._check_ok()
        p = self.paths.get("eye")
        return None if p is None else read_eye(p, rate_hz=self.sidecar.get("eye_rate_hz"))

    def load_events(self) -> pd.DataFrame | None:
        self._check_ok()
        p = self.paths.get("events")
        return None if p is None else read_events(p)

    def load_all(self) -> tuple[MarkerData, EyeData | None, pd.DataFrame | None]:
        """Markers, eye data and events, with the Optotrak / eye-tracker lengths checked against each other."""
        markers, eye, events = self.load_markers(), self.load_eye(), self.load_events()
        if eye is not None:
            dur_opto = markers.n_frames / markers.rate_hz
            dur_eye = eye.n_frames / self.sidecar["eye_rate_hz"]
            if abs(dur_opto - dur_eye) > 2.0 / min(markers.rate_hz, self.sidecar["eye_rate_hz"]):
                raise RecordingFormatError(
                    self.paths["eye"],
                    f"eye-tracker length {eye.n_frames} samples ({dur_eye:.3f} s) disagrees with the "
                    f"Optotrak length {markers.n_frames} frames ({dur_opto:.3f} s)",
                )
        return markers, eye, events


@dataclass
class Study:
    root: Path
    meta: dict
    participants: pd.DataFrame | None
    recordings: list[Recording]
    problems: list[RecordingFormatError]

    def sessions(self) -> list[tuple[str, str]]:
        return sorted({(r.subject, r.session) for r in self.recordings}, key=_natural_key)

    def find(self, subject: str | None = None, session: str | None = None, task: str | None = None, **entities):
        """The recordings whose entities match: ``subject``, ``session``, ``task`` and any other
        :class:`Recording` field (``run=2``, ``acq="A"``, ``pattern=1``); None matches anything.

        Examples
        --------
        >>> study.find(subject="01", session="1", task="juggle", run=3)  # doctest: +SKIP
        """
        known = {f.name for f in dataclasses.fields(Recording)}
        unknown = sorted(set(entities) - known)
        if unknown:
            raise TypeError(f"Study.find: unknown entities {unknown}; known: {sorted(known)}")
        want = {"subject": subject, "session": session, "task": task, **entities}
        return [r for r in self.recordings if all(v is None or getattr(r, k) == v for k, v in want.items())]


def _natural_key(x):
    parts = x if isinstance(x, tuple) else (x,)
    return tuple(int(p) if str(p).isdigit() else str(p) for p in parts)


def scan_study(path: str | os.PathLike) -> Study:  # noqa: C901
    """Index a study folder (SPEC §3). Never writes into it."""
    root = Path(path)
    if not root.is_dir():
        raise RecordingFormatError(root, "not a folder")
    meta = read_study_json(root / "study.json")
    problems: list[RecordingFormatError] = []
    participants = None
    ppath = root / "participants.tsv"
    if ppath.is_file():
        try:
            participants = read_participants(ppath)
        except RecordingFormatError as exc:
            problems.append(exc)
    else:
        problems.append(RecordingFormatError(ppath, "missing participants.tsv"))

    groups: dict[str, dict] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        rel = Path(dirpath).relative_to(root)
        dirnames[:] = sorted(
            d for d in dirnames if not d.startswith(".") and not (rel == Path(".") and d in IGNORED_DIRS)
        )
        for name in sorted(filenames):
            if not name.startswith("sub-"):
                continue  # README, study.json, … are not recordings
            fpath = Path(dirpath) / name
            m = NAME.match(name)
            if not m:
                problems.append(
                    RecordingFormatError(
                        fpath,
                        "file name does not parse as "
                        "sub-<id>_ses-<n>_task-<task>[_acq-<pos>][_pattern-<p>]_run-<nn>_<suffix>.<ext>",
                    )
                )
                continue
            g = m.groupdict()
            part = PART_OF.get((g["suffix"], g["ext"].lower()))
            if part is None:
                problems.append(
                    RecordingFormatError(
                        fpath, f"unknown recording file kind (suffix {g['suffix']!r}, extension {g['ext']!r})"
                    )
                )
                continue
            expected_dir = Path(f"sub-{g['subject']}") / f"ses-{g['session']}"
            if rel != expected_dir:
                problems.append(RecordingFormatError(fpath, f"file is in {rel}/ but its name says {expected_dir}/"))
                continue
            stem = re.sub(r"_(optotrak|eye|events)$", "", fpath.stem)
            grp = groups.setdefault(stem, {"g": g, "parts": {}, "errors": []})
            if part in grp["parts"]:
                grp["errors"].append(
                    RecordingFormatError(
                        fpath, f"two files claim the same recording {stem} ({grp['parts'][part].name} and {name})"
                    )
                )
                continue
            grp["parts"][part] = fpath

    known = known_marker_labels(meta)
    tempi = set(float(t) for t in meta["design"]["blocks_ms"])
    recordings = []
    for stem in sorted(groups, key=lambda s: _natural_key(s)):
        grp = groups[stem]
        g, parts, errors = grp["g"], grp["parts"], list(grp["errors"])
        rec = Recording(
            subject=g["subject"],
            session=g["session"],
            task=g["task"],
            run=int(g["run"]),
            acq=g["acq"],
            pattern=None if g["pattern"] is None else int(g["pattern"]),
            stem=stem,
            paths={k: parts.get(k) for k in ("optotrak", "eye", "events", "sidecar")},
        )
        anchor = parts.get("sidecar") or parts.get("optotrak") or next(iter(parts.values()))
        if rec.task not in REQUIRED_PARTS:
            errors.append(RecordingFormatError(anchor, f"unknown task {rec.task!r} (expected juggle, calib or table)"))
        else:
            missing = [p for p in REQUIRED_PARTS[rec.task] if p not in parts]
            if missing:
                errors.append(
                    RecordingFormatError(anchor, f"recording {stem} is missing its {', '.join(missing)} file(s)")
                )
        if "sidecar" in parts and not errors:
            try:
                rec.sidecar = read_sidecar(parts["sidecar"])
                errors.extend(_check_consistency(rec, known, tempi))
            except RecordingFormatError as exc:
                errors.append(exc)
        rec.errors = errors
        problems.extend(errors)
        recordings.append(rec)
    return Study(root=root, meta=meta, participants=participants, recordings=recordings, problems=problems)


def _check_consistency(rec: Recording, known: set[str], tempi: set[float]) -> list[RecordingFormatError]:
    """Sidecar against file name, study design and the marker file's header."""
    sc, side = rec.sidecar, rec.paths["sidecar"]
    errs = []
    for key, val in (("subject", rec.subject), ("session", rec.session), ("task", rec.task), ("run", rec.run)):
        if str(sc[key]) != str(val):
            errs.append(RecordingFormatError(side, f"sidecar {key} {sc[key]!r} disagrees with the file name ({val!r})"))
    if rec.task == "calib":
        if rec.acq is not None and sc["position"] != rec.acq:
            errs.append(RecordingFormatError(side, f"sidecar position {sc['position']!r} disagrees with acq-{rec.acq}"))
        if rec.pattern is not None and sc["pattern"] != rec.pattern:
            errs.append(
                RecordingFormatError(side, f"sidecar pattern {sc['pattern']} disagrees with pattern-{rec.pattern}")
            )
    if rec.task == "juggle" and float(sc["tempo_ms"]) not in tempi:
        errs.append(RecordingFormatError(side, f"tempo {sc['tempo_ms']} ms is outside the design {sorted(tempi)}"))
    unknown = [m for m in sc["markers"] if m not in known]
    if unknown:
        errs.append(RecordingFormatError(side, f"unknown marker label(s) {unknown}; study.json knows {sorted(known)}"))
    try:
        head = read_markers_header(rec.paths["optotrak"])
    except RecordingFormatError as exc:
        return errs + [exc]
    opto = rec.paths["optotrak"]
    if head["n_markers"] != len(sc["markers"]):
        errs.append(
            RecordingFormatError(
                opto, f"the file holds {head['n_markers']} markers but the sidecar lists {len(sc['markers'])}"
            )
        )
    elif head["labels"] is not None and head["labels"] != sc["markers"]:
        errs.append(
            RecordingFormatError(opto, f"marker labels {head['labels']} differ from the sidecar's {sc['markers']}")
        )
    if abs(head["rate_hz"] - sc["optotrak_rate_hz"]) > 1e-6 * sc["optotrak_rate_hz"]:
        errs.append(
            RecordingFormatError(
                opto, f"the file's rate is {head['rate_hz']:g} Hz but the sidecar says {sc['optotrak_rate_hz']:g} Hz"
            )
        )
    return errs
