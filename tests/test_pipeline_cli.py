"""`juggle run` on a hand-built study (io writers only), config validation, the lazy subcommands."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from juggle.pipelines.cli import main
from juggle.pipelines.config import DEFAULT_CONFIG as DEFAULT_FILE
from juggle.pipelines.config import SCHEMA, ConfigError, load_config

from juggle_analysis.io import (
    EyeData,
    EyeSide,
    MarkerData,
    write_events,
    write_eye,
    write_markers,
    write_participants,
    write_sidecar,
    write_study_json,
)

MARKERS_JUGGLE = ["head_a", "head_b", "head_c", "arm_left_tip", "arm_right_tip", "puck"]
STUDY_META = {
    "name": "tiny",
    "apparatus": {
        "tilt_deg": 12.5,
        "g_m_s2": 9.81,
        "restitution": 0.48,
        "puck_diameter_m": 0.072,
        "arm_length_m": 1.0,
        "pivot_x_m": [-0.05, 0.05],
        "optotrak_rate_hz": 200.0,
        "eye_rate_hz": 200.0,
    },
    "design": {
        "subjects": 1,
        "sessions": 1,
        "blocks_ms": [400, 1000],
        "block_s": 1.0,
        "calibrations_per_session": 1,
        "validation_protocol": False,
    },
}


def _sc(task, run, markers, **kw):
    d = {
        "subject": "01",
        "session": "1",
        "task": task,
        "run": run,
        "markers": markers,
        "optotrak_rate_hz": 200.0,
        "eye_rate_hz": 200.0,
        "eye_offset_s": 0.0,
        "start_time": f"2026-01-01T10:{run:02d}:00",
    }
    d.update(kw)
    return d


def build_tiny_study(root: Path, n=200, corrupt_run=None) -> Path:
    rng = np.random.default_rng(0)
    ses = root / "sub-01" / "ses-1"
    ses.mkdir(parents=True)
    write_study_json(root / "study.json", STUDY_META)
    write_participants(
        root / "participants.tsv",
        pd.DataFrame({"participant_id": ["sub-01"], "sex": ["F"], "age": [25], "handedness": ["R"]}),
    )
    stem = "sub-01_ses-1_task-table_run-01"
    tm = ["table_pivot_left", "table_pivot_right", "table_top"]
    write_markers(ses / f"{stem}_optotrak.n3d", MarkerData(tm, 200.0, rng.normal(size=(n, 3, 3))))
    write_sidecar(ses / f"{stem}.json", _sc("table", 1, tm))
    eye = EyeData(
        np.arange(n) / 200.0,
        EyeSide(rng.normal(size=n), rng.normal(size=n), np.ones(n, bool)),
        EyeSide(rng.normal(size=n), rng.normal(size=n), np.ones(n, bool)),
    )
    stem = "sub-01_ses-1_task-calib_acq-A_pattern-1_run-01"
    cm = ["head_a", "head_b", "head_c", "target"]
    write_markers(ses / f"{stem}_optotrak.n3d", MarkerData(cm, 200.0, rng.normal(size=(n, 4, 3))))
    write_eye(ses / f"{stem}_eye.tsv", eye)
    write_sidecar(
        ses / f"{stem}.json", _sc("calib", 1, cm, position="A", pattern=1, primary_hold_s=0.2, purpose="calibration")
    )
    for run, tempo, vision in ((1, 400, True), (2, 400, False), (3, 1000, True)):
        stem = f"sub-01_ses-1_task-juggle_run-{run:02d}"
        write_markers(ses / f"{stem}_optotrak.n3d", MarkerData(MARKERS_JUGGLE, 200.0, rng.normal(size=(n, 6, 3))))
        write_eye(ses / f"{stem}_eye.tsv", eye)
        write_events(ses / f"{stem}_events.tsv", pd.DataFrame({"onset_s": [0.1, 0.5], "type": ["beep", "beep"]}))
        write_sidecar(
            ses / f"{stem}.json",
            _sc("juggle", run, MARKERS_JUGGLE, tempo_ms=tempo, vision=vision, block=(run + 1) // 2),
        )
        if run == corrupt_run:
            p = ses / f"{stem}.json"
            p.write_text(p.read_text().replace('"tempo_ms": 400', '"tempo_ms": 450'))  # outside the design
    return root


def digest(d: Path) -> dict:
    return {
        str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.rglob("*")) if p.is_file()
    }


def test_config_defaults_documented_and_validated(tmp_path):
    cfg = load_config()
    assert set(cfg.values) == {f"{s}.{k}" for s in SCHEMA for k in SCHEMA[s]}
    text = (Path(__file__).parents[1] / "pipelines" / "chapter8.toml").read_text()
    lines = text.splitlines()
    for s in SCHEMA:  # every key of the default file is documented by the comment above it
        for k in SCHEMA[s]:
            i = next(i for i, ln in enumerate(lines) if ln.startswith(f"{k} ="))
            assert lines[i - 1].startswith("# ") and len(lines[i - 1]) > 10, k
    assert cfg["filter.arm_cutoff_hz"] == 10.0 and cfg["filter.head_cutoff_hz"] == 48.0
    assert cfg["selection.min_run"] == 4 and cfg["selection.eyes_closed_min_frac"] == 0.8
    bad = tmp_path / "bad.toml"
    for body, match in (
        ("[filter]\narm_cutof_hz = 8.0\n", r"filter\.arm_cutof_hz.*did you mean 'arm_cutoff_hz'"),
        ("[filtre]\n", r"unknown section \[filtre\].*did you mean 'filter'"),
        ("[filter]\narm_cutoff_hz = 'ten'\n", r"filter\.arm_cutoff_hz must be float"),
        ("[filter]\narm_cutoff_hz = -1.0\n", r"filter\.arm_cutoff_hz = -1\.0 must be >"),
        ("[gaze]\ncalibration_assignment = 'closest'\n", r"not one of"),
        ('[gaze]\neye_centres = { "01" = { eye_bak_m = 0.1 } }\n', r"eye_centres\.01\.eye_bak_m"),
        ("[stats]\ndecoupled_threshold = 0.8\n", r"decoupled_threshold .* must be below"),
        ("[stats]\nnormalise_by = ['subject', 'tempo']\n", r"'tempo' is not one of"),
        ("[filter\n", r"not valid TOML"),
    ):
        bad.write_text(body)
        with pytest.raises(ConfigError, match=match):
            load_config(bad)
    good = tmp_path / "good.toml"
    good.write_text("[filter]\narm_cutoff_hz = 8\n")
    assert load_config(good)["filter.arm_cutoff_hz"] == 8.0


def test_config_matches_the_analysis_and_gaze_parameters():
    """Every [filter]/[impacts]/[metrics]/[selection] key is an AnalysisConfig field with the same
    default; every [gaze] fit keyword is a fit_calibration keyword with the same default."""
    import dataclasses
    import inspect

    from juggle.pipelines.steps._common import analysis_config

    ra = pytest.importorskip("juggle_analysis.recording")
    cfg = load_config()
    ours = analysis_config(cfg.values)
    theirs = ra.AnalysisConfig()
    assert ours == theirs  # chapter8.toml carries exactly the analysis defaults
    for sec in ("filter", "impacts", "metrics", "selection"):
        names = {f.name for f in dataclasses.fields(getattr(theirs, sec))}
        assert set(cfg.section(sec)) == names, sec
    changed = analysis_config({**cfg.values, "filter.arm_cutoff_hz": 8.0, "selection.min_run": 5})
    assert changed.filter.arm_cutoff_hz == 8.0 and changed.selection.min_run == 5
    gaze = pytest.importorskip("juggle_analysis.gaze")
    sig = inspect.signature(gaze.fit_calibration).parameters
    for k, v in ours.gaze.fit_keywords().items():
        assert k in sig and sig[k].default == v, k


def test_cli_help_version_and_lazy_subcommands():
    r = CliRunner().invoke(main, ["--help"])
    assert r.exit_code == 0
    for c in ("run", "validate", "demo", "synth", "report"):
        assert c in r.output
    r = CliRunner().invoke(main, ["run", "--help"])
    assert "--scheduler" in r.output and "--jobs" in r.output and "--dry-run" in r.output


def test_run_bad_config_names_the_key(tmp_path):
    root = build_tiny_study(tmp_path / "study")
    bad = tmp_path / "c.toml"
    bad.write_text("[selection]\nmin_runs = 3\n")
    r = CliRunner().invoke(main, ["run", str(root), "--out", str(tmp_path / "d"), "--config", str(bad)])
    assert r.exit_code != 0 and "selection.min_runs" in r.output


def test_run_never_writes_study_and_refuses_out_inside(tmp_path):
    root = build_tiny_study(tmp_path / "study", corrupt_run=2)
    before = digest(root)
    r = CliRunner().invoke(main, ["run", str(root), "--out", str(root / "derivatives"), "--no-progress"])
    assert r.exit_code != 0 and "read-only" in r.output
    deriv = tmp_path / "deriv"
    r = CliRunner().invoke(
        main,
        ["run", str(root), "--out", str(deriv), "--jobs", "1", "--no-progress", "--skip", "stats", "--skip", "report"],
    )
    assert r.exit_code == 1  # some stage failed: truncated file, and pieces that have not landed
    assert digest(root) == before
    rec = pd.read_csv(deriv / "recordings.csv", dtype={"session": str, "subject": str})
    assert set(rec["stem"]) >= {f"sub-01_ses-1_task-juggle_run-0{k}" for k in (1, 2, 3)}
    bad = rec[rec["stem"] == "sub-01_ses-1_task-juggle_run-02"].iloc[0]
    assert bad["status"] == "failed" and "run-02.json" in bad["error"] and "450" in bad["error"]
    assert (deriv / "juggle_run.log").is_file()
    # a second run recomputes nothing and says so
    r = CliRunner().invoke(
        main,
        ["run", str(root), "--out", str(deriv), "--jobs", "1", "--no-progress", "--skip", "stats", "--skip", "report"],
    )
    assert "0 computed" in r.output and "up to date" in r.output
    r = CliRunner().invoke(
        main, ["run", str(root), "--out", str(deriv), "--dry-run", "--skip", "stats", "--skip", "report"]
    )
    assert r.exit_code == 0 and "0 of" in r.output


def test_subcommands_resolve_to_their_modules():
    """synth and report are the generator's and the reports' click commands, imported on first use."""
    import click
    from juggle.reports.cli import report
    from juggle.synthetic.cli import synth

    ctx = click.Context(main)
    assert main.get_command(ctx, "synth") is synth and main.get_command(ctx, "report") is report


def test_config_one_source_dataclasses_file_show_config_schema(tmp_path):
    """The dataclasses of juggle_analysis.config are the one source: chapter8.toml is generated from
    them, --show-config prints TOML that --config reads back to the same configuration, the schema's
    defaults are the dataclasses' and every key is documented."""
    import dataclasses

    from juggle.pipelines.config import chapter8_toml

    import juggle_analysis as ja
    from juggle_analysis.config import AnalysisConfig, from_values

    text = (Path(__file__).parents[1] / "pipelines" / "chapter8.toml").read_text()
    assert text == chapter8_toml(), "pipelines/chapter8.toml is stale: python -m juggle.pipelines.config"
    defaults = AnalysisConfig()
    assert ja.load_config() == defaults == from_values(load_config(DEFAULT_FILE).values)
    for sec, keys in SCHEMA.items():
        section = getattr(defaults, sec)
        assert set(keys) == {f.name for f in dataclasses.fields(section)}, sec
        for name, spec in keys.items():
            assert spec.doc, f"{sec}.{name} has no documentation"
            assert spec.default == getattr(section, name), f"{sec}.{name}"
    study = tmp_path / "s"
    study.mkdir()
    user = tmp_path / "user.toml"
    user.write_text('[stats]\nci_level = 0.8\nnormalise_by = ["subject"]\n[filter]\npuck_cutoff_hz = 30\n')
    for args, expect in (([], load_config()), (["--config", str(user)], load_config(user))):
        r = CliRunner().invoke(main, ["run", str(study), "--show-config", *args])
        assert r.exit_code == 0, r.output
        printed = tmp_path / "printed.toml"
        printed.write_text(r.output)
        back = load_config(printed)
        assert back.values == expect.values
        assert from_values(back.values) == from_values(expect.values)
    assert from_values(load_config(user).values).filter.puck_cutoff_hz == 30.0
    assert from_values(load_config().values).filter.puck_cutoff_hz is None  # 0 in TOML = not filtered
    bad = tmp_path / "bad.toml"
    bad.write_text(r.output.replace("ci_level =", "ci_levle ="))
    with pytest.raises(ConfigError, match=r"unknown key stats\.ci_levle"):
        load_config(bad)
