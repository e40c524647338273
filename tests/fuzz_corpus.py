"""Fuzz corpus of the study's readers: small valid files, deterministic mutations, the minimal reproducers.

``cases(root, n_per_kind, seed)`` writes the corpus under ``root`` and returns
one :class:`Case` per file: which reader reads it, the mutation applied and
whether the mutation must be refused (``must_refuse``: truncations, cut rows,
non-finite numbers, non-regular files…) or may legitimately be accepted (a
changed digit is still a valid file). :func:`classify` runs a case's reader
and names the outcome:

* ``clear error``      — :class:`RecordingFormatError` whose message names the file;
* ``accepted identical`` — read, and equal to the unmutated file's content;
* ``accepted changed`` — read, different, from a mutation that may be valid;
* ``accepted wrong``   — read although the mutation must be refused;
* ``other exception``  — any other exception, or an error that names no file.

Crashes and hangs are classified by the caller, which runs cases in a child
process (``benchmarks/fuzz_inputs.py``); the test suite runs the pure-Python
readers in-process and the native C3D reader through its isolation wrapper.
Run as a script to write a corpus folder: ``python tests/fuzz_corpus.py DIR``.
"""

from __future__ import annotations

import json
import os
import random
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from juggle_analysis.io import (
    EyeData,
    EyeSide,
    RecordingFormatError,
    read_events,
    read_eye,
    read_markers,
    read_participants,
    read_sidecar,
    read_study_json,
    write_eye,
)
from juggle_analysis.io.n3d import write_n3d
from juggle_analysis.io.ndi_tsv import write_ndi_tsv

sys.path.insert(0, str(Path(__file__).parent))
from pupil_export import write_export  # noqa: E402

LABELS = ["head_a", "head_b", "puck"]
N_FRAMES = 12
RATE = 200.0
PUPIL_RATE = 120.0  # the Pupil export's camera rate (pupil_export.write_export's default)


@dataclass
class Case:
    name: str
    path: Path
    reader: str  # sidecar | study | participants | eye | pupil | events | n3d | ndi | c3d
    mutation: str
    must_refuse: bool
    reference: object = None  # the parsed unmutated file


# ---------------------------------------------------------------------------- valid bases


def _xyz() -> np.ndarray:
    rng = np.random.default_rng(3)
    xyz = rng.normal(0.0, 0.3, (N_FRAMES, len(LABELS), 3))
    xyz[4, 1] = np.nan
    return xyz


def _sidecar() -> dict:
    return {
        "subject": "01",
        "session": "1",
        "task": "juggle",
        "run": 1,
        "markers": LABELS,
        "optotrak_rate_hz": RATE,
        "eye_rate_hz": RATE,
        "eye_offset_s": 0.004,
        "start_time": "2026-01-05T09:09:00",
        "tempo_ms": 600.0,
        "vision": True,
        "block": 1,
    }


def _study() -> dict:
    return {
        "apparatus": {
            "tilt_deg": 12.5,
            "restitution": 0.48,
            "puck_diameter_m": 0.072,
            "arm_length_m": 1.0,
            "pivot_x_m": [-0.05, 0.05],
            "optotrak_rate_hz": RATE,
            "eye_rate_hz": RATE,
        },
        "design": {
            "subjects": 2,
            "sessions": 1,
            "blocks_ms": [400.0, 1000.0],
            "block_s": 20.0,
            "calibrations_per_session": 3,
            "validation_protocol": True,
        },
    }


def _eye() -> EyeData:
    t = np.arange(N_FRAMES) / RATE + 0.004
    rng = np.random.default_rng(5)
    valid = np.ones(N_FRAMES, bool)
    valid[3] = False
    sides = {s: EyeSide(x=rng.normal(0, 20, N_FRAMES), y=rng.normal(0, 20, N_FRAMES), valid=valid.copy()) for s in "lr"}
    return EyeData(time_s=t, left=sides["l"], right=sides["r"], frame=np.arange(N_FRAMES))


def write_bases(root: Path) -> dict[str, Path]:
    """One valid file per reader under ``root/base``; returns {reader: path}."""
    d = root / "base"
    d.mkdir(parents=True, exist_ok=True)
    paths = {
        "sidecar": d / "sidecar.json",
        "study": d / "study.json",
        "participants": d / "participants.tsv",
        "eye": d / "x_eye.tsv",
        "pupil": d / "pupil_positions.csv",
        "events": d / "x_events.tsv",
        "n3d": d / "x_optotrak.n3d",
        "ndi": d / "x_optotrak.tsv",
    }
    paths["sidecar"].write_text(json.dumps(_sidecar(), indent=2))
    paths["study"].write_text(json.dumps(_study(), indent=2))
    paths["participants"].write_text("participant_id\tsex\tage\thandedness\nsub-01\tF\t24\tR\nsub-02\tM\t27\tL\n")
    write_eye(paths["eye"], _eye())
    write_export(paths["pupil"], np.random.default_rng(3), start=-0.5, duration=0.4, blinks=((-0.3, -0.27),))
    paths["events"].write_text("onset_s\ttype\n0.100000\tbeep\n0.700000\tbeep\n")
    write_n3d(paths["n3d"], _xyz(), RATE)
    write_ndi_tsv(paths["ndi"], LABELS, _xyz(), RATE)
    return paths


# ---------------------------------------------------------------------------- readers


def read(reader: str, path: Path):
    """Parse ``path`` with the reader of its kind; a comparable value."""
    if reader == "sidecar":
        return read_sidecar(path)
    if reader == "study":
        return read_study_json(path)
    if reader == "participants":
        return read_participants(path).to_dict("list")
    if reader == "eye":
        e = read_eye(path, rate_hz=RATE)
        return (e.time_s, e.left.x, e.left.y, e.left.valid, e.right.x, e.right.y, e.right.valid)
    if reader == "pupil":
        e = read_eye(path, rate_hz=PUPIL_RATE)
        return (e.time_s, e.left.x, e.left.y, e.left.valid, e.right.x, e.right.y, e.right.valid)
    if reader == "events":
        return read_events(path).to_dict("list")
    if reader in ("n3d", "ndi", "c3d"):
        m = read_markers(path, LABELS, expected_rate_hz=RATE)
        return (m.labels, m.rate_hz, m.xyz)
    raise AssertionError(reader)


def same(a, b) -> bool:
    """Equal parsed contents (NaN equal to NaN)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
            return False
        return bool(np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, float) and isinstance(b, float) and a != a and b != b:
        return True
    return a == b


def classify(case: Case) -> tuple[str, str]:
    """(outcome class, detail) of reading one case in this process."""
    try:
        got = read(case.reader, case.path)
    except RecordingFormatError as exc:
        if exc.path is None or Path(exc.path).name != case.path.name:
            return "other exception", f"error names {exc.path!r}, not the file: {exc}"
        return "clear error", exc.problem
    except Exception as exc:  # noqa: BLE001 — counted, that is the point of the corpus
        return "other exception", f"{type(exc).__name__}: {exc}"
    if same(got, case.reference):
        return ("accepted wrong" if case.must_refuse else "accepted identical"), ""
    return ("accepted wrong" if case.must_refuse else "accepted changed"), ""


# ---------------------------------------------------------------------------- mutations

TEXT_READERS = ("sidecar", "study", "participants", "eye", "pupil", "events", "ndi")
#: the Pupil export's columns the reader uses (timestamp, eye id, confidence, method, ellipse centre)
PUPIL_USED = (0, 2, 3, 7, 8, 9)
NON_FINITE = ("inf", "-inf", "Infinity", "-Infinity", "1e999", "-1e999", "NaN")


def _text_mutations(reader: str, text: str, rng: random.Random):
    """(name, new bytes, must_refuse) for a text file."""
    b = text.encode()
    lines = text.split("\n")
    cut = rng.randrange(1, max(2, len(b) - 1))
    yield "truncate", b[:cut], reader in ("sidecar", "study") or _cut_in_data(reader, text, cut)
    i = rng.randrange(len(b))
    yield "flip byte", b[:i] + bytes([rng.randrange(256)]) + b[i + 1 :], False
    yield "insert NUL", b[:i] + b"\0" + b[i:], reader in ("sidecar", "study")
    yield "invalid UTF-8", b[:i] + b"\xff\xfe" + b[i:], True
    if len(lines) > 2:
        j = rng.randrange(1, len(lines) - 1)
        # the eye table has no row count: without its last row it is a valid shorter table, any
        # other row missing is a gap in its frame numbers; the NDI export has a frame count
        last_row = max(k for k in range(len(lines)) if lines[k].strip())
        refuse_drop = reader == "ndi" or (reader == "eye" and j != last_row)
        yield "drop line", "\n".join(lines[:j] + lines[j + 1 :]).encode(), refuse_drop
        yield "duplicate line", "\n".join(lines[: j + 1] + lines[j:]).encode(), reader in ("eye", "ndi", "participants")
    yield "CRLF", text.replace("\n", "\r\n").encode(), False
    yield "empty", b"", True
    if reader in ("eye", "pupil", "events", "ndi"):
        yield from _numeric_mutations(reader, lines, rng)
    if reader in ("sidecar", "study"):
        yield from _json_mutations(reader, text, rng)


def _cut_in_data(reader: str, text: str, cut: int) -> bool:
    """A cut of a table that must be noticed: inside a row (not at a line end)."""
    if reader == "ndi":
        return True  # frame count in the header, trailing delimiter on every row
    if reader == "participants":
        return False
    if reader == "pupil":  # every row has the header's fields: a cut that loses one must be noticed
        rest = text[cut:].split("\n", 1)[0]
        return "," in rest
    # a table without a row count can lose whole rows undetected; a row cut short must be noticed
    # (a cut just before a line's newline leaves that row whole)
    at_line_end = text[cut - 1] == "\n" or text[cut] == "\n"
    return text[cut:].strip() != "" and not at_line_end


def _numeric_mutations(reader: str, lines: list[str], rng: random.Random):
    delim = "," if reader == "pupil" else "\t"
    first = 1 if reader in ("eye", "pupil", "events") else 5
    rows = [k for k in range(first, len(lines)) if lines[k].strip()]
    k = rng.choice(rows)
    cells = lines[k].split(delim)
    numeric = [c for c, v in enumerate(cells) if v.strip() and _is_number(v)]
    if reader == "events":
        numeric = [0]
    c = rng.choice(numeric)
    for token in rng.sample(NON_FINITE, 3):
        new = list(cells)
        new[c] = token
        mutated = lines[:k] + [delim.join(new)] + lines[k + 1 :]
        if reader == "pupil":  # the reader reads only its columns; any of those must be a finite number
            refuse = c in PUPIL_USED
        else:
            refuse = token != "NaN" or (reader in ("events",) or (reader == "eye" and c in (0, 1, 4, 7)))
        yield f"cell {token}", "\n".join(mutated).encode(), refuse
    new = list(cells)
    new[c] = "12abc"
    refuse = c in PUPIL_USED if reader == "pupil" else True
    yield "non-numeric cell", "\n".join(lines[:k] + [delim.join(new)] + lines[k + 1 :]).encode(), refuse
    if reader == "ndi":
        last = max(rows)
        cut_row = lines[last].rstrip(delim)
        cut_row = cut_row[: len(cut_row) - rng.randint(1, 4)]
        yield "cut inside the last cell", "\n".join(lines[:last] + [cut_row]).encode(), True


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _json_mutations(reader: str, text: str, rng: random.Random):
    obj = json.loads(text)
    sec = obj if reader == "sidecar" else obj[rng.choice(["apparatus", "design"])]
    key = rng.choice(sorted(k for k, v in sec.items() if isinstance(v, (int, float)) and not isinstance(v, bool)))
    for name, value, refuse in (
        ("huge number", "9" * 5000, True),
        ("1e999", "1e999", True),
        ("NaN", "NaN", True),
        ("negative", "-3", key != "eye_offset_s"),  # an eye clock may run behind the Optotrak's
        ("string", '"12"', True),
    ):
        yield f"{key} {name}", text.replace(f'"{key}": {json.dumps(sec[key])}', f'"{key}": {value}', 1).encode(), refuse
    yield "deep nesting", ("[" * 100_000 + "]" * 100_000).encode(), True
    yield "not an object", b"[1, 2, 3]", True
    yield "missing key", json.dumps({k: v for k, v in obj.items() if k != sorted(obj)[0]}).encode(), True


def _binary_mutations(reader: str, b: bytes, rng: random.Random):
    head = 256 if reader == "n3d" else 512
    yield "truncate", b[: rng.randrange(0, len(b) - 1)], True
    yield "truncate data", b[: len(b) - rng.randint(1, 12)], True
    i = rng.randrange(min(head, len(b)))
    yield "flip header byte", b[:i] + bytes([rng.randrange(256)]) + b[i + 1 :], False
    j = rng.randrange(head, len(b) - 4)
    yield "flip data byte", b[:j] + bytes([rng.randrange(256)]) + b[j + 1 :], False
    for value in (np.inf, -np.inf, 3.0e30):
        k = head + 4 * rng.randrange((len(b) - head) // 4)
        # n3d: a value below -1e25 (-inf included) is NDI's missing marker (SPEC §3), not an error
        refuse = not (reader == "n3d" and value < -1e25)
        yield f"data {value:g}", b[:k] + np.float32(value).tobytes() + b[k + 4 :], refuse
    yield "append bytes", b + bytes(rng.randrange(256) for _ in range(7)), True


# ---------------------------------------------------------------------------- the corpus


def cases(root: str | os.PathLike, n_per_kind: int = 8, seed: int = 0) -> list[Case]:
    """Write the corpus under ``root`` (``n_per_kind`` rounds of every mutation per reader)."""
    root = Path(root)
    bases = write_bases(root)
    refs = {r: read(r, p) for r, p in bases.items()}
    rng = random.Random(seed)
    out: list[Case] = []
    for reader, base in bases.items():
        raw = base.read_bytes()
        for rnd in range(n_per_kind):
            muts = (
                _text_mutations(reader, raw.decode(), rng)
                if reader in TEXT_READERS
                else _binary_mutations(reader, raw, rng)
            )
            for i, (name, data, refuse) in enumerate(muts):
                d = root / reader / f"{rnd:02d}_{i:02d}"
                d.mkdir(parents=True, exist_ok=True)
                p = d / base.name
                p.write_bytes(data)
                out.append(Case(f"{reader}/{rnd:02d}_{i:02d} {name}", p, reader, name, refuse, refs[reader]))
    out += reproducers(root / "reproducers", bases, refs)
    return out


def reproducers(root: Path, bases: dict[str, Path], refs: dict) -> list[Case]:
    """The minimal reproducers of the defects the readers were hardened against."""
    root.mkdir(parents=True, exist_ok=True)
    out = []

    def add(name, reader, data: bytes | None, refuse: bool, filename: str | None = None, ref=None):
        d = root / name.replace(" ", "_")
        d.mkdir(parents=True, exist_ok=True)
        p = d / (filename or bases[reader].name)
        if data is not None:
            p.write_bytes(data)
        out.append(Case(f"reproducer {name}", p, reader, name, refuse, refs[reader] if ref is None else ref))
        return p

    sc = _sidecar()
    tz = dict(sc, start_time="2026-01-05T09:09:00+00:00")
    add("start_time with a UTC offset", "sidecar", json.dumps(tz).encode(), False, ref=read_sidecar_dict(tz))
    add("deep nesting", "sidecar", ("[" * 50_000 + "]" * 50_000).encode(), True)
    add("5000-digit number", "sidecar", json.dumps(sc).replace('"run": 1', '"run": ' + "1" * 5000).encode(), True)
    fifo = add("FIFO sidecar", "sidecar", None, True)
    os.mkfifo(fifo)
    zero = add("eye symlink to dev zero", "eye", None, True)
    os.symlink("/dev/zero", zero)
    ndi = bases["ndi"].read_text()
    add("NDI cut inside its last cell", "ndi", ndi.rstrip("\n").rstrip("\t")[:-3].encode(), True)
    for token in ("inf", "1e999", "-Infinity"):
        lines = ndi.split("\n")
        cells = lines[7].split("\t")
        cells[2] = token
        lines[7] = "\t".join(cells)
        add(f"NDI cell {token}", "ndi", "\n".join(lines).encode(), True)
        eye = bases["eye"].read_text().split("\n")
        ecells = eye[2].split("\t")
        ecells[2] = token
        eye[2] = "\t".join(ecells)
        add(f"eye cell {token}", "eye", "\n".join(eye).encode(), True)
    study = _study()
    for sec, key, value in (("apparatus", "restitution", 5), ("design", "subjects", -3)):
        bad = json.loads(json.dumps(study))
        bad[sec][key] = value
        add(f"study.json {key} {value}", "study", json.dumps(bad).encode(), True, filename="study.json")
    part = "participant_id\tsex\tage\tage\thandedness\nsub-01\tF\t24\t25\tR\n"
    add("participants duplicate column", "participants", part.encode(), True)
    return out


def read_sidecar_dict(meta: dict) -> dict:
    from juggle_analysis.io import validate_sidecar

    return validate_sidecar(meta)


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "fuzz-corpus")
    made = cases(target)
    print(f"wrote {len(made)} cases under {target}")
