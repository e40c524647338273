"""What a power replicate leaves out does not change its findings.

A replicate is simulated without the ground-truth files and the calibration and
validation recordings, and analysed without the
gaze calibration/validation, examples, stats and report steps, computing only the
statistics tables the findings use (juggle.pipelines.power).  Checked here on a
small study with calibration and validation recordings: the other recordings are the
same bytes, the cycle table differs only in its gaze columns, the needed tables
equal the full stats step's (outside the gaze variables) and the findings are
identical.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

#: three subjects (the subject-level tests need them), two tempi, calibrations and validation
DESIGN = {
    "design": {
        "subjects": 3,
        "sessions": 1,
        "blocks_ms": [400, 1000],
        "block_s": 12.0,
        "calibrations_per_session": 2,
        "validation_protocol": True,
    },
    "sensors": {"calib_duration_s": 10.0},
}
GAZE_COLUMNS = ["gaze_error_lt5_frac", "pursuit_gain_mid"]


def _files(root):
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    from juggle.pipelines.power import analyse_replicate
    from juggle.synthetic import write_study
    from juggle.synthetic.config import load_defaults, merge

    root = tmp_path_factory.mktemp("power-skip")
    cfg = merge(load_defaults(), DESIGN)
    write_study(root / "full", cfg, seed=21, jobs=1)
    write_study(root / "lean", cfg, seed=21, jobs=1, truth=False, calibrations=False)
    full = analyse_replicate(root / "full", root / "deriv-full", skip=False)
    lean = analyse_replicate(root / "lean", root / "deriv-lean", skip=True)
    return root, full, lean


def test_recordings_are_the_same_bytes_without_truth_and_calibrations(studies):
    root = studies[0]
    full, lean = _files(root / "full"), _files(root / "lean")
    rec_full = {k: v for k, v in full.items() if not k.startswith("truth/") and "task-calib" not in k}
    rec_lean = {k: v for k, v in lean.items() if not k.startswith("truth/")}
    assert sum("task-calib" in k for k in full) >= 3 * 4  # the full study has calibration recordings
    assert not any("task-calib" in k for k in lean)
    assert sum("task-juggle" in k for k in rec_lean) == 3 * 4 * 4  # 3 subjects x 4 blocks x 4 files
    assert rec_full.keys() == rec_lean.keys()
    assert [k for k in rec_full if rec_full[k] != rec_lean[k]] == []
    assert "truth/energy_loop.tsv" in full and "truth/energy_loop.tsv" not in lean
    assert any(k.endswith("_cycles.tsv") for k in full) and not any(k.endswith("_cycles.tsv") for k in lean)


def test_cycle_tables_differ_only_in_the_gaze_columns(studies):
    root = studies[0]
    a = pd.read_parquet(root / "deriv-full" / "cycles.parquet")
    b = pd.read_parquet(root / "deriv-lean" / "cycles.parquet")
    # the calibrations served the full analysis (with vision), and were left out of the lean one
    assert np.isfinite(a[GAZE_COLUMNS].to_numpy(float)).any()
    assert not np.isfinite(b[GAZE_COLUMNS].to_numpy(float)).any()
    assert list(a.columns) == list(b.columns)
    pd.testing.assert_frame_equal(a.drop(columns=GAZE_COLUMNS), b.drop(columns=GAZE_COLUMNS))
    assert not (root / "deriv-lean" / "calibration.csv").exists()
    assert (root / "deriv-full" / "calibration.csv").exists()


def test_needed_tables_equal_the_stats_step_outside_the_gaze_variables(studies):
    from juggle.pipelines.power import NEEDED_TABLES

    _, full, lean = studies
    assert sorted(full) == sorted(lean) == sorted(NEEDED_TABLES)
    with_gaze = []
    for name in NEEDED_TABLES:
        a, b = full[name], lean[name]
        if "variable" in a.columns and a["variable"].isin(GAZE_COLUMNS).any():
            with_gaze.append(name)
            a = a[~a["variable"].isin(GAZE_COLUMNS)].reset_index(drop=True)
        assert len(a) > 0, name
        pd.testing.assert_frame_equal(a, b.reset_index(drop=True), check_exact=True, obj=name)
    assert "condition_means" in with_gaze  # the full analysis had gaze rows, the lean one has none


def test_findings_are_the_same(studies):
    from juggle_analysis.stats.power import detect_findings

    _, full, lean = studies
    a, b = detect_findings(full), detect_findings(lean)
    assert np.isfinite(a["p"].to_numpy(float)).sum() >= 8  # the tests could mostly be run
    pd.testing.assert_frame_equal(a, b, check_exact=True)


def test_needed_tables_are_the_stats_step_tables_of_the_same_cycles(studies):
    """run_all_stats(tables=...) on the full study's cycles = the full stats step's CSV files, gaze rows too."""
    from juggle.pipelines import config as C
    from juggle.pipelines.power import NEEDED_TABLES, needed_tables

    from juggle_analysis.stats import run_all_stats

    root, full, _ = studies
    again = needed_tables(root / "deriv-full", C.load_config(None))
    for name in NEEDED_TABLES:
        pd.testing.assert_frame_equal(again[name], full[name], check_exact=True, obj=name)
    cycles = pd.read_parquet(root / "deriv-full" / "cycles.parquet")
    assert sorted(run_all_stats(cycles, tables=["f_ratio", "energy_loop"])) == ["energy_loop", "f_ratio"]
    with pytest.raises(ValueError, match="unknown table"):
        run_all_stats(cycles, tables=["f_ratio", "no_such_table"])


def test_skipping_calibration_but_not_validation_is_refused(studies):
    from juggle.pipelines import config as C
    from juggle.pipelines.pipeline import build_pipeline, skip_stages

    root = studies[0]
    pipe = build_pipeline(root / "full", root / "deriv-plan", C.load_config(None))
    with pytest.raises(ValueError, match="cannot skip"):
        skip_stages(pipe, ["calibration"])  # per-recording steps: refused by default
    pipe = build_pipeline(root / "full", root / "deriv-plan", C.load_config(None))
    with pytest.raises(ValueError, match="validation"):
        skip_stages(pipe, ["calibration"], per_recording_ok=True)  # the validations need their calibration
