"""The gaze stages (calibration, validation, calibration per block) on recordings written through io.

The synthetic study (``juggle synth``) is extended with calibration and validation recordings
simulated by ``juggle.synthetic.headeye.simulate_calibration`` with planted gains A, written in the lab frame
of the session's table recording; the planted A go into truth/subjects.json. The pipeline must recover
them (issue 4 tolerances via ``juggle validate``) and write calibration.csv, gaze_validation.csv and the
Fig. C.4 / C.5 data.
"""

from __future__ import annotations

import io
import json
from datetime import datetime, timedelta

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

he = pytest.importorskip("juggle.synthetic.headeye")
pytest.importorskip("juggle_analysis.recording")

from juggle.pipelines.cli import main  # noqa: E402
from juggle.pipelines.validate import validate_derivatives  # noqa: E402

from juggle_analysis.io import EyeData, EyeSide, MarkerData, scan_study, write_eye, write_markers, write_sidecar  # noqa: E402
from juggle_analysis.recording import SessionContext  # noqa: E402

CALIBS = [  # (acq, pattern, run, purpose, minutes relative to the first juggling block)
    ("A", 1, 1, "calibration", -3.0),
    ("A", 1, 2, "calibration", 13.0),
    ("A", 1, 3, "calibration", 40.0),
    ("A", 2, 1, "validation", -2.0),
    ("A", 3, 1, "validation", -1.5),
    ("B", 1, 1, "validation", -1.0),
]


def add_calibration_recordings(root, seed=5, duration_s=8.0):
    st = scan_study(root)
    rng = np.random.default_rng(seed)
    truth = json.loads((root / "truth" / "subjects.json").read_text())
    tilt = st.meta["apparatus"]["tilt_deg"]
    anth = st.meta["anthropometry"]
    for subject, session in st.sessions():
        ctx = SessionContext.from_table_recording(st.find(subject, session, "table")[0].load_markers(), st.meta)
        R, o = ctx.transform.rotation, ctx.transform.origin
        t_first = min(datetime.fromisoformat(r.sidecar["start_time"]) for r in st.find(subject, session, "juggle"))
        p = he.draw_headeye_subject(rng)
        truth[f"sub-{subject}"]["eyes"] = {e: {"A": p["eyes"][e]["A"]} for e in ("left", "right")}
        ses = root / f"sub-{subject}" / f"ses-{session}"
        for acq, pat, run, purpose, minutes in CALIBS:
            res, tgt = he.simulate_calibration(
                p,
                rng,
                position=acq,
                pattern=pat,
                duration_s=20.0 if purpose == "calibration" else duration_s,
                hold_s=2.0 if purpose == "calibration" else 0.0,
                tilt_deg=tilt,
                anthropometry=anth,
            )
            heads = res.markers_with_dropouts()
            n = res.time_s.size
            table_xyz = np.stack(list(heads) + [np.broadcast_to(tgt, (n, 3))], 1)
            table_xyz = table_xyz + rng.normal(0, 1e-4, table_xyz.shape)
            lab = table_xyz @ R + o
            stem = f"sub-{subject}_ses-{session}_task-calib_acq-{acq}_pattern-{pat}_run-{run:02d}"
            labels = ["head_a", "head_b", "head_c", "target"]
            write_markers(ses / f"{stem}_optotrak.n3d", MarkerData(labels, 200.0, lab))
            write_eye(
                ses / f"{stem}_eye.tsv",
                EyeData(
                    res.time_s,
                    EyeSide(res.pupil_left_xy[:, 0], res.pupil_left_xy[:, 1], res.valid_left),
                    EyeSide(res.pupil_right_xy[:, 0], res.pupil_right_xy[:, 1], res.valid_right),
                ),
            )
            write_sidecar(
                ses / f"{stem}.json",
                {
                    "subject": subject,
                    "session": session,
                    "task": "calib",
                    "run": run,
                    "markers": labels,
                    "optotrak_rate_hz": 200.0,
                    "eye_rate_hz": 200.0,
                    "eye_offset_s": 0.0,
                    "start_time": (t_first + timedelta(minutes=minutes)).isoformat(),
                    "position": acq,
                    "pattern": pat,
                    "primary_hold_s": 2.0 if purpose == "calibration" else 0.0,
                    "target_marker": "target",
                    "purpose": purpose,
                },
            )
    (root / "truth" / "subjects.json").write_text(json.dumps(truth))
    return root


@pytest.fixture(scope="module")
def gaze_study(tmp_path_factory):
    root = tmp_path_factory.mktemp("g") / "study"
    r = CliRunner().invoke(
        main, ["synth", str(root), "--subjects", "1", "--sessions", "1", "--block-s", "6", "--seed", "4"]
    )
    assert r.exit_code == 0, r.output
    if list(root.rglob("*task-calib*")):
        return root  # the generator writes calibration recordings itself (planted A in truth/subjects.json)
    return add_calibration_recordings(root)


@pytest.fixture(scope="module")
def gaze_deriv(gaze_study, tmp_path_factory):
    deriv = tmp_path_factory.mktemp("gd") / "deriv"
    r = CliRunner().invoke(
        main,
        [
            "run",
            str(gaze_study),
            "--out",
            str(deriv),
            "--jobs",
            "2",
            "--no-progress",
            "--skip",
            "stats",
            "--skip",
            "report",
        ],
    )
    assert "calibration" in r.output, r.output
    return deriv


def test_calibration_and_validation_stages(gaze_study, gaze_deriv, tmp_path):
    deriv = gaze_deriv
    rec = pd.read_csv(deriv / "recordings.csv", dtype={"subject": str, "session": str})
    sidecars = [json.loads(p.read_text()) for p in sorted(gaze_study.rglob("*task-calib*.json"))]
    n_cal = sum(1 for sc in sidecars if sc["purpose"] == "calibration")
    valid = sorted((sc["position"], sc["pattern"]) for sc in sidecars if sc["purpose"] == "validation")
    assert n_cal == 3 and valid
    calib_rows = rec[rec["task"] == "calib"]
    assert len(calib_rows) == n_cal + len(valid) + 1  # + the "end" check of the last calibration
    assert (calib_rows["status"] == "ok").all(), calib_rows[["stem", "error"]].to_string()
    cal = pd.read_csv(deriv / "calibration.csv", dtype={"subject": str, "session": str})
    assert sorted(cal["run"].unique()) == [1, 2, 3] and set(cal["eye"]) == {"left", "right"}
    val = pd.read_csv(deriv / "gaze_validation.csv")
    assert sorted(zip(val["position"], val["pattern"], val["check"], strict=True)) == sorted(
        [("A", 1, "validation"), ("A", 1, "end")] + [(a, p, "validation") for a, p in valid]
    )
    c4 = pd.read_parquet(deriv / "examples" / "fig_c_4.parquet")
    assert list(c4.columns) == ["eye", "x_px", "y_px", "target_h", "target_v", "fitted_h", "fitted_v", "used"]
    c5 = pd.read_parquet(deriv / "examples" / "fig_c_5.parquet")
    assert sorted(c5["pattern"].unique()) == [1, 2, 3]
    # planted gains recovered within the issue-4 tolerances
    table = validate_derivatives(gaze_study, deriv).set_index("metric")
    for m in ("calibration.A_gain_max_rel_pct", "calibration.mapping_max_deg", "gaze_validation.dalpha_mean_max_deg"):
        assert table.loc[m, "n"] > 0 and table.loc[m, "pass"], (m, table.loc[m, "observed"])
    # changing a gaze key recomputes the gaze stages and the blocks, not the session context
    cfg = tmp_path / "g.toml"
    cfg.write_text("[gaze]\nsaccade_velocity_dps = 20.0\n")
    r = CliRunner().invoke(
        main,
        [
            "run",
            str(gaze_study),
            "--out",
            str(deriv),
            "--config",
            str(cfg),
            "--dry-run",
            "--skip",
            "stats",
            "--skip",
            "report",
        ],
    )
    lines = [ln.split()[0] for ln in r.output.splitlines()[1:] if ln.startswith("  ")]
    assert "session/sub-01_ses-1" not in lines
    assert {ln.split("/")[0] for ln in lines} == {"calibration", "validation", "recording", "database", "examples"}


def test_blocks_get_gaze_columns_from_the_session_calibration(gaze_deriv):
    rec = pd.read_csv(gaze_deriv / "recordings.csv", dtype={"subject": str, "session": str})
    juggle = rec[rec["task"] == "juggle"]
    assert (juggle["status"] == "ok").all(), juggle["error"].iloc[0]
    cyc = pd.read_parquet(gaze_deriv / "cycles.parquet")
    with_v = cyc[cyc["vision"] == "with"]
    assert np.isfinite(with_v["gaze_error_lt5_frac"]).mean() > 0.5


@pytest.mark.parametrize("assignment", ["nearest", "interpolate"])
def test_notebook_facade_gives_the_pipeline_rows(gaze_study, gaze_deriv, assignment, tmp_path):
    """ja.scan_study → ja.load_session → ja.analyze_recording gives exactly juggle run's rows for a
    recording: every column of cycles and impacts, the gaze metrics included."""
    import juggle_analysis as ja

    deriv = gaze_deriv
    if assignment != "nearest":  # the other calibration assignment, through --config and ja.load_config
        cfg_file = tmp_path / "c.toml"
        cfg_file.write_text(f'[gaze]\ncalibration_assignment = "{assignment}"\n')
        deriv = tmp_path / "deriv"
        r = CliRunner().invoke(
            main,
            ["run", str(gaze_study), "--out", str(deriv), "--config", str(cfg_file), "--jobs", "1", "--no-progress"]
            + ["--skip", "stats", "--skip", "report"],
        )
        assert r.exit_code == 0, r.output
        config = ja.load_config(cfg_file)
    else:
        config = ja.load_config()
    study = ja.scan_study(gaze_study)
    subject, session = study.sessions()[0]
    sess = ja.load_session(study, subject=subject, session=session, config=config)
    assert len(sess.calibrations) >= 2 and not sess.failed  # the study's calibrations were all fitted
    pipe_cyc = pd.read_parquet(deriv / "cycles.parquet")
    pipe_imp = pd.read_parquet(deriv / "impacts.parquet")
    recs = study.find(subject=subject, session=session, task="juggle")
    n_gaze = 0
    for rec in recs[:3]:
        impacts, cycles = ja.analyze_recording(rec, sess)
        want = pipe_cyc[_rows_of(pipe_cyc, rec)].reset_index(drop=True)
        got = pd.read_parquet(io.BytesIO(_parquet(cycles)))  # the pipeline's storage round trip
        assert list(got.columns) == list(want.columns)
        pd.testing.assert_frame_equal(got, want, check_exact=True)
        ikey = (
            (pipe_imp["subject"] == rec.subject) & (pipe_imp["session"] == rec.session) & (pipe_imp["run"] == rec.run)
        )
        pd.testing.assert_frame_equal(
            pd.read_parquet(io.BytesIO(_parquet(impacts))), pipe_imp[ikey].reset_index(drop=True), check_exact=True
        )
        gaze_cols = [c for c in cycles.columns if c.startswith("gaze_")]
        assert gaze_cols
        n_gaze += int(np.isfinite(cycles[gaze_cols].to_numpy(float)).any(axis=1).sum())
    assert n_gaze > 0  # the comparison covered real gaze values, not only NaN columns


def _rows_of(df, rec):
    return (df["subject"] == rec.subject) & (df["session"] == rec.session) & (df["run"] == rec.run)


def _parquet(df):
    b = io.BytesIO()
    df.to_parquet(b, index=False)
    return b.getvalue()
