"""Energy-loop decomposition: the first-order passive model against the table's physics,
the bootstrap table's contract, and the estimator against the generator's counterfactual."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from juggle.synthetic.physics import PUSH, Apparatus, FixedArm, FunctionArm, Wiper, arm_frame, period_one_state
from juggle.synthetic.truth import energy_loop_truth

from juggle_analysis.frames import Apparatus as AnalysisApparatus
from juggle_analysis.stats import energy_loop
from juggle_analysis.stats.decomposition import (
    DECOMPOSITION_COLUMNS,
    arm_angle_at_contact,
    energy_loop_decomposition,
    passive_cycle_slopes,
    puck_position,
)
from juggle_analysis.stats.energy import normalised_energy_loop
from juggle_analysis.stats.tidy import make_config

APP = Apparatus()
AAPP = AnalysisApparatus()


def _quadratic_arm(mu0, t0, w, a, window_s=0.12):
    """mu0 + w dt + a dt²/2 for dt > -window_s (held before: the arm does not sweep round)."""

    def f(t):
        dt = np.maximum(np.asarray(t, float) - t0, -window_s)
        moving = np.asarray(t, float) - t0 > -window_s
        return mu0 + w * dt + 0.5 * a * dt * dt, np.where(moving, w + a * dt, 0.0), np.where(moving, a, 0.0)

    return FunctionArm(f)


def _impact(p0, v0, arms):
    ev = Wiper(APP, scan_dt=1e-3).next_event(0.0, p0, v0, arms, 1.2)
    assert ev.kind == "impact" and ev.side == "right"
    return ev


def _exact_dv_de(p0, v0, n0, arms, rel=1e-4):
    """Arm speed at the impact vs the flight's energy, by central differences (exact physics)."""
    energy = APP.g_eff * p0[1] + 0.5 * v0 @ v0
    out = []
    for s in (rel, -rel):
        b = v0 @ n0
        eps = -b + math.sqrt(b * b + 2 * s * energy)
        ev = _impact(p0, v0 + eps * n0, arms)
        out.append(math.degrees(PUSH["right"] * ev.mu_dot))
    return (out[0] - out[1]) / (2 * rel * energy)


def _cycle_rows(p0, ev, t_imp):
    """The two cycle-table rows (launch on the left arm, impact on the right) of a flight."""
    th = [abs(math.degrees(math.atan2(-p[0], p[1]))) for p in (p0, ev.p)]
    return pd.DataFrame(
        {
            "subject": "01",
            "session": "1",
            "run": 1,
            "impact_index": [0, 1],
            "arm": ["left", "right"],
            "theta_impact_deg": th,
            "r_impact_m": [float(np.hypot(*p0)), float(np.hypot(*ev.p))],
            "flight_time_s": [np.nan, t_imp],
            "arm_velocity_impact_dps": [np.nan, math.degrees(PUSH["right"] * ev.mu_dot)],
            "arm_acceleration_impact_dps2": [np.nan, math.degrees(PUSH["right"] * ev.mu_ddot)],
        }
    )


@pytest.mark.parametrize("theta_deg", [22.0, 40.0])
@pytest.mark.parametrize("w_dps,a_dps2", [(60.0, -800.0), (40.0, 500.0), (90.0, -2500.0), (50.0, 0.0)])
def test_first_order_model_matches_the_physics(theta_deg, w_dps, a_dps2):
    """Known arm acceleration and flight: a x dT/dE equals the exact central difference."""
    th = math.radians(theta_deg)
    p0, v0, T = period_one_state(APP, th, 0.45)
    _, n0 = arm_frame(th, "left")
    # the right arm pushes with mu_dot > 0 (PUSH = +1) and accelerates at a (°/s²)
    arms = {"left": FixedArm(th), "right": _quadratic_arm(-th, T, math.radians(w_dps), math.radians(a_dps2))}
    ev = _impact(p0, v0, arms)
    assert abs(ev.t - T) < 0.1  # the impact is in the quadratic stretch
    exact = _exact_dv_de(p0, v0, n0, arms)
    model = passive_cycle_slopes(_cycle_rows(p0, ev, ev.t), AAPP).to_numpy()
    assert math.isnan(model[0])  # no previous impact
    if a_dps2 == 0.0:
        assert model[1] == 0.0 and abs(exact) < 1e-3
    else:
        assert model[1] == pytest.approx(exact, rel=0.01)
        assert np.sign(model[1]) == np.sign(exact) != 0


def test_contact_geometry_inverts_the_physics():
    """puck_position / arm_angle_at_contact recover the arm angle of a constructed contact."""
    for side, mu in (("left", 0.5), ("right", -0.7)):
        u, n = arm_frame(mu, side)
        p = APP.pivot(side) + 0.4 * u + APP.radius * n
        th = abs(math.degrees(math.atan2(-p[0], p[1])))
        q = puck_position(np.array([th]), np.array([np.hypot(*p)]), np.array([side]))[0]
        assert q == pytest.approx(p, abs=1e-12)
        assert float(arm_angle_at_contact(q, APP.pivot(side), APP.radius, np.array(side))) == pytest.approx(mu)


def _fake_cycles(seed=0, subjects=3, n=60):
    """Cycles with a known passive part: constant accelerations and period-one geometry."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(subjects):
        for vis in ("with", "without"):
            for k in range(n):
                left = k % 2 == 0
                rows.append(
                    {
                        "subject": f"{s + 1:02d}",
                        "session": "1",
                        "run": 1 if vis == "with" else 2,
                        "tempo_ms": 600,
                        "vision": vis,
                        "impact_index": k,
                        "arm": "left" if left else "right",
                        "theta_impact_deg": 32.0 + rng.normal(0, 0.5),
                        "r_impact_m": 0.45 + rng.normal(0, 0.005),
                        "flight_time_s": 0.6 + rng.normal(0, 0.01),
                        "arm_velocity_impact_dps": 40 + rng.normal(0, 3),
                        "arm_acceleration_impact_dps2": -300.0 + rng.normal(0, 30),
                        "energy_midflight_m2s2": 1.0 + rng.normal(0, 0.05),
                        "selected": k > 0,
                    }
                )
    return pd.DataFrame(rows)


def test_decomposition_table_contract():
    c = _fake_cycles()
    d = energy_loop_decomposition(c, AAPP, n_boot=200, seed=3)
    assert list(d.columns) == DECOMPOSITION_COLUMNS
    assert set(d["level"]) == {"pooled_cycles", "subject"}
    assert (d.loc[d["level"] == "pooled_cycles", "subject"] == "").all()
    assert np.allclose(d["active_slope"], d["total_slope"] - d["passive_slope"])
    for part in ("total", "passive", "active"):
        sub = d[d["level"] == "subject"]
        assert (sub[f"{part}_slope_ci_low"] <= sub[f"{part}_slope"]).all()
        assert (sub[f"{part}_slope"] <= sub[f"{part}_slope_ci_high"]).all()
    # total = the §5 slope, same cycles and normalisation as stats/energy_loop.csv
    cfg = make_config()
    el = energy_loop(normalised_energy_loop(c[c["selected"]], cfg), cfg)
    el = el[el["level"] == "pooled_cycles"].set_index("vision")["slope"]
    pooled = d[d["level"] == "pooled_cycles"].set_index("vision")["total_slope"]
    assert pooled["with"] == pytest.approx(el["with"], rel=1e-12)
    # a decelerating arm at this geometry: the passive slope has a definite sign and is the same in both visions
    assert (np.sign(d["passive_slope"]) == np.sign(d["passive_slope"].iloc[0])).all()
    # deterministic for a seed, different for another
    again = energy_loop_decomposition(c, AAPP, n_boot=200, seed=3)
    pd.testing.assert_frame_equal(d, again)
    other = energy_loop_decomposition(c, AAPP, n_boot=200, seed=4)
    assert not np.allclose(other["total_slope_ci_low"], d["total_slope_ci_low"])


def test_truth_aggregation_matches_the_estimator_definition():
    """energy_loop_truth: the §5 OLS slope and the mean relative passive slope per cell."""
    rng = np.random.default_rng(1)
    e = 1 + rng.normal(0, 0.05, 50)
    v = 40 * (1 - 0.8 * (e - e.mean()) / e.mean()) + rng.normal(0, 0.3, 50)
    dv_de = rng.normal(-10.0, 1.0, 50)
    df = pd.DataFrame({"subject": "01", "tempo_ms": 400, "vision": "without", "energy": e, "arm_velocity": v})
    df["dv_de"] = dv_de
    t = energy_loop_truth(df)
    row = t[t["subject"] == "01"].iloc[0]
    de, dv = (e - e.mean()) / e.mean(), (v - v.mean()) / v.mean()
    assert row["total_slope"] == pytest.approx(np.polyfit(de, dv, 1)[0])
    assert row["passive_slope"] == pytest.approx(np.mean(dv_de) * e.mean() / v.mean())
    assert (t["subject"] == "").sum() == 1


def test_a_subject_with_too_few_cycles_still_enters_the_pooled_cell():
    """A subject cell under min_n selected cycles gets no row of its own, but its cycles are in
    the pooled cell: the pooled total slope is energy_loop.csv's pooled slope over every cycle, in
    the estimator and in the truth's aggregation alike."""
    cfg = make_config()
    c = _fake_cycles(subjects=3, n=60)
    few = (c["subject"] == "03") & (c["vision"] == "without") & (c["impact_index"] >= cfg["min_n"] - 1)
    c = c[~few].reset_index(drop=True)  # subject 03, eyes closed: min_n - 2 selected cycles
    d = energy_loop_decomposition(c, AAPP, n_boot=20, seed=3)
    wo = d[d["vision"] == "without"]
    assert set(wo.loc[wo["level"] == "subject", "subject"]) == {"01", "02"}
    pooled = wo[wo["level"] == "pooled_cycles"].iloc[0]
    el = energy_loop(normalised_energy_loop(c[c["selected"]], cfg), cfg)
    el = el[(el["level"] == "pooled_cycles") & (el["vision"] == "without")].iloc[0]
    assert pooled["total_slope"] == pytest.approx(el["slope"], rel=1e-12)
    assert pooled["n"] == int((c["selected"] & (c["vision"] == "without")).sum())
    # the truth's pooled row the same way
    rng = np.random.default_rng(2)
    rows = pd.DataFrame(
        {
            "subject": ["01"] * 40 + ["02"] * 2,
            "tempo_ms": 400,
            "vision": "without",
            "energy": 1 + rng.normal(0, 0.05, 42),
            "arm_velocity": 40 + rng.normal(0, 2, 42),
            "dv_de": rng.normal(-10.0, 1.0, 42),
        }
    )
    t = energy_loop_truth(rows)
    assert list(t["subject"]) == ["01", ""] and t.loc[t["subject"] == "", "n"].iloc[0] == 42


SMALL_DESIGN = {
    "design": {
        "subjects": 2,
        "sessions": 1,
        "blocks_ms": [400, 800],
        "block_s": 40.0,
        "calibrations_per_session": 0,
        "validation_protocol": False,
    },
    "sensors": {"headeye": "simple"},
}


@pytest.fixture(scope="module")
def analysed_study(tmp_path_factory):
    from juggle.pipelines import config as C
    from juggle.pipelines.pipeline import build_pipeline, run_pipeline
    from juggle.synthetic import write_study

    root = tmp_path_factory.mktemp("decomp")
    study, deriv = root / "study", root / "deriv"
    write_study(study, SMALL_DESIGN, seed=5, jobs=1)
    run_pipeline(build_pipeline(study, deriv, C.load_config(None)), jobs=1, progress=False, skip=("report",))
    return study, deriv


def test_truth_file_columns(analysed_study):
    study, _ = analysed_study
    t = pd.read_csv(study / "truth" / "energy_loop.tsv", sep="\t", dtype={"subject": str}, keep_default_na=False)
    assert list(t.columns[:5]) == ["subject", "tempo_ms", "vision", "total_slope", "passive_slope"]
    assert set(t["vision"]) == {"with", "without"} and set(t["tempo_ms"]) == {400, 800}
    assert (t["subject"] == "").sum() == 4  # one pooled row per tempo x vision


def test_first_order_model_on_the_true_cycles_is_the_counterfactual(analysed_study):
    """Model error alone: the estimator fed the noise-free truth cycles reproduces truth/energy_loop.tsv."""
    import glob
    import json

    study, _ = analysed_study
    app = json.loads((study / "study.json").read_text())["apparatus"]
    read = {"sep": "\t", "dtype": {"subject": str, "session": str}}
    tc = pd.concat([pd.read_csv(f, **read) for f in sorted(glob.glob(str(study / "truth" / "*juggle*_cycles.tsv")))])
    est = energy_loop_decomposition(tc, app, n_boot=10)
    truth = pd.read_csv(study / "truth" / "energy_loop.tsv", sep="\t", dtype={"subject": str}, keep_default_na=False)
    m = est.merge(truth, on=["subject", "tempo_ms", "vision"], suffixes=("", "_true"))
    assert len(m) == len(truth)
    assert np.abs(m["passive_slope"] - m["passive_slope_true"]).max() < 0.01
    assert np.abs(m["total_slope"] - m["total_slope_true"]).max() < 1e-6


def test_estimator_against_the_counterfactual(analysed_study):
    """On the pipeline's measured cycles (validate's energy_loop checks): the per-subject criterion
    and the pooled total slope.  The pooled passive criterion (±0.1) is measured on larger studies
    (docs/energy-loop-decomposition.md): with two subjects a pooled cell is the mean of two subject
    cells, whose errors come from the measured impact acceleration."""
    from juggle.pipelines.validate import compare_energy_loop

    study, deriv = analysed_study
    obs, notes = compare_energy_loop(study, deriv)
    assert not notes
    within, n_subj = obs["energy_loop.passive_subject_within_pct"]
    # the subject x tempo x vision cells of both files: 8 in this design, less a cell whose few
    # selected cycles (an eyes-closed 40-s block) give the decomposition no slope
    assert n_subj >= 7 and within >= 80.0
    assert obs["energy_loop.total_pooled_max_abs"][0] <= 0.1
    dec = pd.read_csv(deriv / "stats" / "energy_loop_decomposition.csv", dtype={"subject": str}, keep_default_na=False)
    assert list(dec.columns) == DECOMPOSITION_COLUMNS
    el = pd.read_csv(deriv / "stats" / "energy_loop.csv")
    el = el[el["level"] == "pooled_cycles"].set_index(["tempo_ms", "vision"])["slope"]
    pooled = dec[dec["level"] == "pooled_cycles"].set_index(["tempo_ms", "vision"])["total_slope"]
    assert np.allclose(pooled.sort_index().to_numpy(), el.sort_index().to_numpy(), rtol=1e-9)
