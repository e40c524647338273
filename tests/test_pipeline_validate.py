"""`juggle validate`: impact matching and the pass/fail table against planted errors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from juggle.pipelines.cli import main
from juggle.pipelines.validate import MATCH_WINDOW_S, TOLERANCES, match_times, validate_derivatives

A_TRUE = {
    "left": [[0.0076, 0.0006, -0.0005], [-0.0002, 0.0089, -0.0013]],
    "right": [[0.0074, -0.0004, 0.0007], [0.0003, 0.0091, 0.0010]],
}
CYCLE_COLS = [
    "theta_impact_deg",
    "r_impact_m",
    "flight_time_s",
    "arm_velocity_impact_dps",
    "energy_midflight_m2s2",
    "sync_index",
    "activity_period_pct",
    "arm_sq_velocity_dps2",
]


def _write_energy_loop(study, deriv, passive_err):
    """truth/energy_loop.tsv and the decomposition table, the latter off by ``passive_err``."""
    rows = [(s, 400, v, -0.8, 0.3) for s in ("01", "") for v in ("with", "without")]
    truth = pd.DataFrame(rows, columns=["subject", "tempo_ms", "vision", "total_slope", "passive_slope"])
    truth["n"] = 50
    truth.to_csv(study / "truth" / "energy_loop.tsv", sep="\t", index=False)
    dec = truth.assign(
        level=np.where(truth["subject"] == "", "pooled_cycles", "subject"),
        total_slope=truth["total_slope"] + 0.01,
        passive_slope=truth["passive_slope"] + passive_err,
    )
    dec["active_slope"] = dec["total_slope"] - dec["passive_slope"]
    (deriv / "stats").mkdir(exist_ok=True)
    dec.to_csv(deriv / "stats" / "energy_loop_decomposition.csv", index=False)


def make_pair(tmp_path, n=60, dt_s=0.0005, gain_err=0.005, seed=0, passive_err=0.05):
    rng = np.random.default_rng(seed)
    study, deriv = tmp_path / "study", tmp_path / "deriv"
    (study / "truth").mkdir(parents=True)
    deriv.mkdir()
    (deriv / "recordings.csv").write_text("subject,session,run,task,stem,status,error\n")
    json.dump(
        {"sub-01": {"eyes": {e: {"A": a} for e, a in A_TRUE.items()}}}, open(study / "truth" / "subjects.json", "w")
    )
    t = 0.4 * np.arange(n) + 1.0 + rng.normal(0, 0.01, n)
    truth = pd.DataFrame(
        {
            "subject": "01",
            "session": "1",
            "run": 1,
            "tempo_ms": 400,
            "vision": "with",
            "impact_index": np.arange(n),
            "impact_time_s": t,
            "arm": np.where(np.arange(n) % 2, "right", "left"),
            "flight_time_s": np.r_[np.nan, np.diff(t)],
            "theta_impact_deg": 21.6 + rng.normal(0, 1, n),
            "r_impact_m": 0.58 + rng.normal(0, 0.02, n),
            "arm_velocity_impact_dps": 60 + rng.normal(0, 5, n),
            "energy_midflight_m2s2": 1.3 + rng.normal(0, 0.05, n),
            "sync_index": rng.uniform(0.5, 1, n),
            "activity_period_pct": rng.uniform(40, 90, n),
            "arm_sq_velocity_dps2": 900 + rng.normal(0, 50, n),
            "mode": "sustained",
            "steady_state": (np.arange(n) >= 3) & (np.arange(n) < n - 2),
        }
    )
    truth.to_csv(study / "truth" / "sub-01_ses-1_task-juggle_run-01_cycles.tsv", sep="\t", index=False)
    der = truth.drop(columns=["mode", "steady_state"]).copy()
    der["impact_time_s"] = t + dt_s * rng.choice([-1, 1], n)
    der["flight_time_s"] = np.r_[np.nan, np.diff(der["impact_time_s"])]
    for c in CYCLE_COLS[:2] + CYCLE_COLS[3:]:
        der[c] = der[c] * (1 + rng.normal(0, 1e-4, n))
    der["selected"] = truth["steady_state"]
    der["exclusion_reason"] = np.where(der["selected"], "", "run edge")
    der.to_parquet(deriv / "cycles.parquet", index=False)
    rows = []
    for eye, a in A_TRUE.items():
        a = np.asarray(a) * (1 + gain_err)
        rows.append(
            {
                "subject": "01",
                "session": "1",
                "run": 1,
                "eye": eye,
                **{f"a{i + 1}{j + 1}": a[i, j] for i in range(2) for j in range(3)},
            }
        )
    pd.DataFrame(rows).to_csv(deriv / "calibration.csv", index=False)
    dth = 0.9 if gain_err > 0.03 else 0.2
    pd.DataFrame(
        [
            {
                "subject": "01",
                "session": "1",
                "position": pos,
                "pattern": 1,
                "check": "validation",
                "left_dalpha_mean_deg": 0.7,
                "right_dalpha_mean_deg": 0.5,
                "left_dtheta_mean_deg": -dth,
                "right_dtheta_mean_deg": 0.1,
            }
            for pos in "ABCD"
        ]
        + [
            {
                "subject": "01",
                "session": "1",
                "position": "A",
                "pattern": 1,
                "check": "end",
                "left_dalpha_mean_deg": 5.0,
                "right_dalpha_mean_deg": 5.0,
                "left_dtheta_mean_deg": 5.0,
                "right_dtheta_mean_deg": 5.0,
            }
        ]
    ).to_csv(deriv / "gaze_validation.csv", index=False)
    _write_energy_loop(study, deriv, passive_err)
    return study, deriv


def result(table, metric):
    r = table.set_index("metric").loc[metric]
    return float(r["observed"]), bool(r["pass"])


def test_all_pass_on_small_errors_and_cli_exit_zero(tmp_path):
    study, deriv = make_pair(tmp_path)
    table = validate_derivatives(study, deriv)
    assert list(table["metric"]) == [t.metric for t in TOLERANCES]
    assert table["pass"].all(), table[~table["pass"]]
    assert result(table, "impacts.timing_median_ms")[0] == pytest.approx(0.5, abs=1e-6)
    assert result(table, "calibration.A_gain_max_rel_pct")[0] == pytest.approx(0.5, rel=1e-6)
    assert result(table, "gaze_validation.dalpha_mean_max_deg") == (pytest.approx(0.7), True)
    assert (deriv / "validation.csv").is_file()
    r = CliRunner().invoke(main, ["validate", str(study), str(deriv)])
    assert r.exit_code == 0 and "PASS" in r.output and "impacts.recall" in r.output


def test_energy_loop_decomposition_checks(tmp_path):
    study, deriv = make_pair(tmp_path, passive_err=0.12)
    table = validate_derivatives(study, deriv)
    assert result(table, "energy_loop.passive_subject_within_pct") == (pytest.approx(100.0), True)
    assert result(table, "energy_loop.passive_pooled_max_abs") == (pytest.approx(0.12), False)
    assert result(table, "energy_loop.total_pooled_max_abs") == (pytest.approx(0.01), True)
    _write_energy_loop(study, deriv, 0.2)
    table = validate_derivatives(study, deriv)
    assert result(table, "energy_loop.passive_subject_within_pct") == (pytest.approx(0.0), False)
    (study / "truth" / "energy_loop.tsv").unlink()
    table = validate_derivatives(study, deriv)
    assert not table.set_index("metric").loc["energy_loop.passive_pooled_max_abs", "pass"]


def test_planted_faults_fail_the_right_rows(tmp_path):
    study, deriv = make_pair(tmp_path, dt_s=0.0015, gain_err=0.05)
    cyc = pd.read_parquet(deriv / "cycles.parquet")
    cyc = cyc.drop(index=[10, 20]).reset_index(drop=True)  # two steady impacts missed
    cyc.loc[5, "arm"] = "left" if cyc.loc[5, "arm"] == "right" else "right"  # one mis-attributed
    extra = cyc.iloc[[30]].copy()
    extra["impact_time_s"] += 0.2  # a false detection mid-flight
    extra["selected"] = True
    cyc = pd.concat([cyc, extra], ignore_index=True)
    cyc.to_parquet(deriv / "cycles.parquet", index=False)
    table = validate_derivatives(study, deriv)
    n_ss = 60 - 5
    assert result(table, "impacts.recall") == (pytest.approx(100 * (n_ss - 2) / n_ss), False)
    assert result(table, "impacts.precision") == (pytest.approx(100 * (n_ss - 2) / (n_ss - 1)), False)
    assert result(table, "impacts.timing_median_ms") == (pytest.approx(1.5, abs=1e-6), False)
    assert result(table, "impacts.arm_attribution")[1] is False
    assert result(table, "calibration.A_gain_max_rel_pct") == (pytest.approx(5.0, rel=1e-6), False)
    # a 5 % error of every element of A maps to ~2.5° over ±30°: fails the 0.5° mapping tolerance
    obs, ok = result(table, "calibration.mapping_max_deg")
    assert 2.0 < obs < 3.0 and not ok
    assert result(table, "gaze_validation.dtheta_mean_abs_max_deg") == (pytest.approx(0.9), False)
    assert result(table, "selection.selected_nonsteady_pct")[0] == pytest.approx(100 / (n_ss - 2 + 1))
    assert result(table, "impact.theta_p95_deg")[1] is True
    r = CliRunner().invoke(main, ["validate", str(study), str(deriv)])
    assert r.exit_code == 1 and "FAIL" in r.output


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 10), min_size=0, max_size=30), st.lists(st.floats(0, 10), min_size=0, max_size=30))
def test_match_times_is_mutual_nearest_within_window(d, t):
    pairs = match_times(np.array(d), np.array(t))
    d, t = np.array(d), np.array(t)
    assert len({i for i, _ in pairs}) == len(pairs) == len({j for _, j in pairs})
    for i, j in pairs:
        assert abs(d[i] - t[j]) < MATCH_WINDOW_S
        assert np.min(np.abs(t - d[i])) == abs(d[i] - t[j])  # j is nearest to i (ties allowed)
        assert np.min(np.abs(d - t[j])) == abs(d[i] - t[j])
