"""``juggle import`` (SPEC §10): a lab-style folder → a §3 study → the same results as the original."""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

from juggle_analysis.io import read_markers, scan_study, write_markers
from juggle_analysis.io.importer import ManifestError, import_study

pytest.importorskip("juggle.synthetic.cli")
from juggle.pipelines.cli import main  # noqa: E402

# the lab's names for our markers
LAB = {
    "head_a": "Helmet 1",
    "head_b": "Helmet 2",
    "head_c": "Helmet 3",
    "arm_left_tip": "L arm IRED",
    "arm_right_tip": "R arm IRED",
    "puck": "Puck",
    "target": "Target C",
    "table_pivot_left": "Pivot L",
    "table_pivot_right": "Pivot R",
    "table_top": "Table top",
}
SIDE_KEYS = {
    "juggle": ("tempo_ms", "vision", "block"),
    "calib": ("position", "pattern", "primary_hold_s", "purpose", "target_marker"),
    "table": (),
}


def _digests(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def _cell(key, value):
    if key == "vision":
        return "with" if value else "without"
    if key == "tempo_ms":
        return f"{value:g}"
    return str(value)


def make_lab_folder(study: Path, lab: Path) -> list[dict]:
    """The study as a lab keeps it: its own names, no sidecars, its own labels; returns the manifest rows.

    Sub-01's juggling markers become C3D files written with the lab's labels
    (float32 mm, as the .n3d files hold them); the other marker files stay
    .n3d, whose labels the manifest gives.
    """
    rows = []
    for rec in scan_study(study).recordings:
        sc = rec.sidecar
        where = lab / f"S{rec.subject}" / f"day{rec.session}"
        where.mkdir(parents=True, exist_ok=True)
        name = f"{rec.task}{rec.acq or ''}{rec.pattern or ''}_{rec.run}"
        base = {"subject": rec.subject, "session": rec.session, "task": rec.task, "run": rec.run}
        if rec.task == "calib":
            base.update(acq=rec.acq, pattern=rec.pattern)
        values = {"start_time": sc["start_time"], **{k: _cell(k, sc[k]) for k in SIDE_KEYS[rec.task] if k in sc}}
        if rec.task != "table":
            values["eye_offset_s"] = repr(sc["eye_offset_s"])
        values.pop("pattern", None)
        lab_labels = [LAB[m] for m in sc["markers"]]
        if rec.subject == "01" and rec.task == "juggle":
            data = read_markers(rec.paths["optotrak"])
            dest = where / f"{name}.c3d"
            write_markers(dest, type(data)([LAB[m] for m in data.labels], data.rate_hz, data.xyz))
            rows.append({**base, "kind": "optotrak", "path": str(dest.relative_to(lab)), **values})
        else:
            dest = where / f"{name}.n3d"
            shutil.copyfile(rec.paths["optotrak"], dest)
            rows.append(
                {
                    **base,
                    "kind": "optotrak",
                    "path": str(dest.relative_to(lab)),
                    "markers": ";".join(lab_labels),
                    **values,
                }
            )
        for kind in ("eye", "events"):
            if rec.paths.get(kind) is not None:
                dest = where / f"{name}_{kind}data.tsv"
                shutil.copyfile(rec.paths[kind], dest)
                rows.append({**base, "kind": kind, "path": str(dest.relative_to(lab))})
    return rows


def write_manifest(path: Path, rows: list[dict], extra_columns=()) -> None:
    cols = ["path", "kind", "subject", "session", "task", "acq", "pattern", "run", "tempo_ms", "vision", "block"]
    cols += ["purpose", "position", "primary_hold_s", "target_marker", "start_time", "eye_offset_s", "markers"]
    cols += list(extra_columns)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, restval="")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items()})


def write_config(path: Path, study: Path) -> None:
    meta = json.loads((study / "study.json").read_text())
    lines = ["[apparatus]"]
    for k, v in meta["apparatus"].items():
        if k != "g_m_s2":
            lines.append(f"{k} = {json.dumps(v)}")
    lines.append("[design]")
    for k, v in meta["design"].items():
        lines.append(f"{k} = {json.dumps(v)}")
    lines.append("[markers]")
    for ours, theirs in LAB.items():
        lines.append(f'"{theirs}" = "{ours}"')
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    root = tmp_path_factory.mktemp("import")
    (root / "synth.toml").write_text("[design]\nvalidation_protocol = false\n")
    res = CliRunner().invoke(
        main,
        ["synth", str(root / "orig"), "--subjects", "2", "--sessions", "1", "--block-s", "8", "--seed", "5"]
        + ["--config", str(root / "synth.toml")],
    )
    assert res.exit_code == 0, res.output
    lab = root / "lab"
    rows = make_lab_folder(root / "orig", lab)
    write_manifest(lab / "manifest.csv", rows)
    write_config(root / "study.toml", root / "orig")
    return {"root": root, "orig": root / "orig", "lab": lab, "rows": rows, "config": root / "study.toml"}


def _import(world, out, *args):
    return CliRunner().invoke(
        main, ["import", str(world["lab"] / "manifest.csv"), "--config", str(world["config"]), "--out", str(out), *args]
    )


def test_round_trip_gives_the_same_results(world):
    root, lab = world["root"], world["lab"]
    before = _digests(lab)
    res = _import(world, root / "imported")
    assert res.exit_code == 0, res.output
    imported = root / "imported"
    assert _digests(lab) == before  # the lab's folder untouched

    # every file's bytes unchanged, the sidecar names its source and checksum
    n_files = 0
    for rec in scan_study(imported).recordings:
        assert rec.ok, rec.errors
        for kind, src in rec.sidecar["sources"].items():
            assert hashlib.sha256((lab / src["path"]).read_bytes()).hexdigest() == src["sha256"]
            assert rec.paths[kind].read_bytes() == (lab / src["path"]).read_bytes()
            n_files += 1
        assert rec.sidecar["label_map"]["Helmet 1"] == "head_a"
    assert n_files == len(world["rows"])
    some = scan_study(imported).find(subject="01", task="juggle")[0]
    assert some.paths["optotrak"].suffix == ".c3d" and some.sidecar["markers"][0] == "Helmet 1"

    # run both; the results agree exactly, gaze included
    codes = []
    for study in ("orig", "imported"):
        res = CliRunner().invoke(
            main, ["run", str(root / study), "--out", str(root / f"{study}-d"), "--no-progress", "--skip", "report"]
        )
        assert res.exit_code in (0, 1), res.output  # 1: a study-level statistic of 2 subjects may fail
        codes.append(res.exit_code)
    assert codes[0] == codes[1]
    a, b = root / "orig-d", root / "imported-d"
    cycles_a, cycles_b = pd.read_parquet(a / "cycles.parquet"), pd.read_parquet(b / "cycles.parquet")
    assert len(cycles_a) > 50
    pd.testing.assert_frame_equal(cycles_a, cycles_b, check_exact=True)
    pd.testing.assert_frame_equal(pd.read_parquet(a / "impacts.parquet"), pd.read_parquet(b / "impacts.parquet"))
    gaze_cols = [c for c in cycles_a.columns if "gaze" in c]
    assert gaze_cols and cycles_a[gaze_cols].notna().any().any()
    cal_a, cal_b = pd.read_csv(a / "calibration.csv"), pd.read_csv(b / "calibration.csv")
    assert len(cal_a) > 0
    pd.testing.assert_frame_equal(cal_a, cal_b)
    assert _digests(lab) == before

    # re-import refused; --force replaces the study whole
    res = _import(world, imported)
    assert res.exit_code != 0 and "--force" in res.output
    (imported / "sub-01" / "stale.txt").write_text("left over")
    res = _import(world, imported, "--force")
    assert res.exit_code == 0, res.output
    assert not (imported / "sub-01" / "stale.txt").exists()


def test_link_hard_links_the_lab_files(world):
    out = world["root"] / "linked"
    res = _import(world, out, "--link")
    assert res.exit_code == 0, res.output
    rec = scan_study(out).find(subject="02", task="juggle")[0]
    src = world["lab"] / rec.sidecar["sources"]["optotrak"]["path"]
    assert rec.paths["optotrak"].stat().st_ino == src.stat().st_ino


def test_bad_manifest_every_problem_reported_nothing_written(world, tmp_path):
    rows = [dict(r) for r in world["rows"]]
    juggle = [i for i, r in enumerate(rows) if r["task"] == "juggle" and r["kind"] == "optotrak"]
    n3d_juggle = [i for i in juggle if rows[i]["path"].endswith(".n3d")]
    rows[juggle[0]]["path"] = "S01/day1/nowhere.c3d"  # missing file: row juggle[0] + 2
    rows[juggle[1]]["tempo_ms"] = "700"  # outside the design
    rows[juggle[2]]["vision"] = "sometimes"  # unknown value
    labels = rows[n3d_juggle[0]]["markers"].split(";")
    rows[n3d_juggle[0]]["markers"] = ";".join(["Helmet 9", *labels[1:]])  # a label the map does not cover
    rows.append(dict(rows[juggle[3]]))  # duplicate recording
    lab = world["lab"]
    manifest = lab / "bad_manifest.csv"
    write_manifest(manifest, rows, extra_columns=["comment"])
    out = tmp_path / "never"
    before = _digests(lab)
    res = CliRunner().invoke(main, ["import", str(manifest), "--config", str(world["config"]), "--out", str(out)])
    manifest.unlink()
    assert res.exit_code != 0
    assert not out.exists()
    text = res.output
    expected = [
        "row 1, comment: unknown column",
        f"row {juggle[0] + 2}, path: no such file",
        f"row {juggle[1] + 2}, tempo_ms: 700 ms is outside the design",
        f"row {juggle[2] + 2}, vision: 'sometimes' is not 'with' or 'without'",
        f"row {n3d_juggle[0] + 2}, markers: labels ['Helmet 9'] are neither study labels nor mapped",
        f"row {len(rows) + 1}, kind: duplicate recording: row {juggle[3] + 2} already gives the optotrak file",
    ]
    for line in expected:
        assert line in text, (line, text)
    assert "nothing was written" in text
    assert _digests(lab) == {k: v for k, v in before.items() if k != "bad_manifest.csv"}


def test_import_errors_directly(world, tmp_path):
    """The library call raises ManifestError with each problem's row and column."""
    rows = [dict(r) for r in world["rows"]]
    calib = next(i for i, r in enumerate(rows) if r["task"] == "calib" and r["kind"] == "optotrak")
    rows[calib]["start_time"] = "yesterday"
    rows[calib]["tempo_ms"] = "400"  # does not apply to a calibration
    manifest = world["lab"] / "other.tsv"
    cols = list(rows[0].keys() | {"markers", "start_time", "tempo_ms", "eye_offset_s"})
    with open(manifest, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=sorted(cols), delimiter="\t", restval="")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if v is None else v) for k, v in r.items() if k in cols})
    try:
        with pytest.raises(ManifestError) as exc:
            import_study(manifest, world["config"], tmp_path / "x")
    finally:
        manifest.unlink()
    got = {(p.row, p.column) for p in exc.value.problems}
    assert (calib + 2, "start_time") in got and (calib + 2, "tempo_ms") in got
    assert not (tmp_path / "x").exists()
    assert np.all([p.row is not None for p in exc.value.problems])


def test_readme_example_parses(tmp_path):
    """The README's manifest and configuration are what the import accepts (files aside)."""
    from juggle_analysis.io import importer

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    part = text[text.index("## Bringing your lab's recordings in") :]
    blocks = part.split("```")
    manifest = next(b for b in blocks if b.startswith("\npath,kind"))
    toml = next(b for b in blocks if b.startswith("toml\n"))[len("toml\n") :]
    (tmp_path / "study.toml").write_text(toml)
    meta, label_map, participants, problems = importer.load_import_config(tmp_path / "study.toml")
    assert problems == []
    assert label_map["M#2"] == "arm_right_tip" and label_map["Unlabeled"] == ""
    assert participants["01"]["handedness"] == "R"
    (tmp_path / "manifest.csv").write_text(manifest.lstrip("\n"))
    recs, problems = importer._parse_manifest(tmp_path / "manifest.csv", [400.0, 600.0, 800.0, 1000.0])
    # only the files are missing
    assert problems and all(p.column == "path" and "no such file" in p.message for p in problems)
    assert len(recs) == 3


def test_pupil_labs_export_imports_and_reads(world, tmp_path):
    """A calibration whose eye file is a Pupil Labs export: kept as *_eye.csv, read on the eye clock."""
    from pupil_export import write_export

    from juggle_analysis.io import MarkerData

    lab = tmp_path / "lab"
    lab.mkdir()
    labels = ["Helmet 1", "Helmet 2", "Helmet 3", "Target C"]
    rng = np.random.default_rng(2)
    write_markers(lab / "cal.n3d", MarkerData(labels, 200.0, rng.uniform(-1, 1, (400, 4, 3))))
    write_export(lab / "pupil_positions.csv", rng, start=-1.0, duration=2.0, rate=200.0, blinks=((0.2, 0.3),))
    base = {"subject": "07", "session": "2", "task": "calib", "acq": "A", "pattern": "1", "run": "1"}
    rows = [
        {**base, "kind": "optotrak", "path": "cal.n3d", "markers": ";".join(labels), "primary_hold_s": "3"},
        {**base, "kind": "eye", "path": "pupil_positions.csv", "start_time": "2024-03-01T09:00:00"},
        {**base, "kind": "eye", "path": "pupil_positions.csv", "eye_offset_s": "-0.5", "eye_min_confidence": "0.5"},
    ]
    one_eye_row = {**rows[1], "eye_offset_s": "-0.5", "eye_min_confidence": "0.5"}
    write_manifest(lab / "m.csv", [rows[0], one_eye_row], extra_columns=["eye_min_confidence"])
    out = tmp_path / "study"
    import_study(lab / "m.csv", world["config"], out)
    rec = scan_study(out).recordings[0]
    assert rec.ok, rec.errors
    assert rec.paths["eye"].name == "sub-07_ses-2_task-calib_acq-A_pattern-1_run-01_eye.csv"
    assert rec.paths["eye"].read_bytes() == (lab / "pupil_positions.csv").read_bytes()
    eye = rec.load_eye()
    assert eye.time_s[0] < 0 and np.allclose(np.diff(eye.time_s), 1 / 200.0)
    assert 0.8 < eye.right.valid.mean() < 1.0
    assert rec.sidecar["eye_min_confidence"] == 0.5 and rec.sidecar["eye_offset_s"] == -0.5
    from juggle_analysis.io import read_eye

    np.testing.assert_array_equal(eye.left.valid, read_eye(rec.paths["eye"], 200.0, min_confidence=0.5).left.valid)
    markers = rec.load_markers()
    assert markers.labels == ["head_a", "head_b", "head_c", "target"]
    # the duplicated eye row is reported as such
    write_manifest(lab / "m2.csv", rows, extra_columns=["eye_min_confidence"])
    with pytest.raises(ManifestError, match=r"row 4, kind: duplicate recording"):
        import_study(lab / "m2.csv", world["config"], tmp_path / "other")


def test_output_guards(world, tmp_path):
    """--force replaces only a study; the study may not land inside the lab's folder."""
    from juggle_analysis.io import RecordingFormatError

    other = tmp_path / "notes"
    other.mkdir()
    (other / "thesis.docx").write_text("precious")
    with pytest.raises(RecordingFormatError, match="not a study"):
        import_study(world["lab"] / "manifest.csv", world["config"], other, force=True)
    assert (other / "thesis.docx").read_text() == "precious"
    with pytest.raises(RecordingFormatError, match="inside the lab's folder"):
        import_study(world["lab"] / "manifest.csv", world["config"], world["lab"] / "study")
    assert not (world["lab"] / "study").exists()
