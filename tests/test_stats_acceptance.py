"""Acceptance (stats part) on a fabricated 9-subject study with the thesis's planted effects:
the statistics must recover the direction and significance of the thesis's findings."""

import functools
import itertools

import numpy as np
import pytest
from fabricate import _theta_deg, fabricate_cycles

from juggle_analysis.stats import run_all_stats, table_8_1, table_8_2, table_8_3

TEMPI = (400, 600, 800, 1000)


@functools.cache
def _study():
    cycles, truth = fabricate_cycles(n_subjects=9, n_sessions=2, cycles_per_run=12, seed=11)
    # the variables the acceptance criteria name (the other variables run the same code paths)
    res = run_all_stats(
        cycles,
        {
            "variables": [
                "flight_time_s",
                "theta_impact_deg",
                "sync_index",
                "activity_period_pct",
                "arm_sq_velocity_dps2",
                "arm_velocity_impact_dps",
                "arm_acceleration_impact_dps2",
                "energy_midflight_m2s2",
            ],
            "tukey_variables": ["arm_sq_velocity_dps2", "arm_acceleration_impact_dps2"],
            "mixed_model_variables": ["sync_index", "activity_period_pct"],
        },
    )
    return cycles, truth, res


def _means(res, var, level="pooled_cycles"):
    cm = res["condition_means"]
    cm = cm[(cm.variable == var) & (cm.level == level)]
    return {(int(r.tempo_ms), r.vision): r.mean for r in cm.itertuples()}


@pytest.mark.parametrize("var", ["sync_index", "activity_period_pct"])
def test_sync_and_activity_decrease_with_tempo_and_are_higher_without_vision(var):
    cycles, truth, res = _study()
    m = _means(res, var)
    for vis in ("with", "without"):
        seq = [m[(t, vis)] for t in TEMPI]
        assert all(a > b for a, b in itertools.pairwise(seq)), (vis, seq)
    for t in TEMPI:
        assert m[(t, "without")] > m[(t, "with")]
    kw = res["kruskal_wallis"]
    kw = kw[kw.variable == var]
    assert (kw[kw.effect == "tempo_ms"].p < 0.05).all()
    assert len(kw[kw.effect == "vision"]) == 4 and (kw[kw.effect == "vision"].p < 0.05).all()
    rm = res["rm_anova"]
    rm = rm[(rm.variable == var) & (rm.level == "subject_means")].set_index("effect")
    assert rm.loc["tempo_ms", "p"] < 0.01 and rm.loc["vision", "p"] < 0.01
    lmm = res["mixed_models"]
    lmm = lmm[(lmm.variable == var) & (lmm.statistic_name == "z")]
    assert (lmm.estimate > 0).all()


def test_energy_loop_slope_twice_as_steep_with_vision():
    cycles, truth, res = _study()
    el = res["energy_loop"]
    el = el[el.level == "pooled_cycles"]
    for t in TEMPI:
        w = el[(el.tempo_ms == t) & (el.vision == "with")].iloc[0]
        wo = el[(el.tempo_ms == t) & (el.vision == "without")].iloc[0]
        assert w.statistic < 0 and wo.statistic < 0 and w.p < 1e-4 and wo.p < 1e-4
        assert 1.4 < w.statistic / wo.statistic < 2.8
        assert w.r < wo.r < 0  # tighter with vision
    hs = res["homogeneity_of_slopes"]
    allt = hs[(hs.level == "pooled_cycles") & (hs.condition == "all tempi")].iloc[0]
    assert allt.p < 0.001
    assert allt.slope_ratio == pytest.approx(truth["slope"]["without"] / truth["slope"]["with"], abs=0.15)
    sub = hs[(hs.level == "subject_means") & (hs.effect == "vision")].iloc[0]
    assert sub.p < 0.001


def test_f_ratio_exceeds_one_at_every_tempo():
    cycles, truth, res = _study()
    fr = res["f_ratio"]
    fr = fr[fr.level == "pooled_cycles"]
    assert len(fr) == 4
    assert (fr.statistic > 1).all() and (fr.p < 0.01).all()
    t83 = table_8_3(res)
    for t in TEMPI:
        assert t83.loc["with vFB", (f"{t}ms", "F-r.")] == pytest.approx(fr.loc[fr.tempo_ms == t, "statistic"].iloc[0])
        assert t83.loc["without vFB", (f"{t}ms", "SD")] > t83.loc["with vFB", (f"{t}ms", "SD")]


def test_squared_arm_velocity_higher_without_vision_at_every_tempo():
    cycles, truth, res = _study()
    tk = res["posthoc_tukey"]
    tk = tk[(tk.variable == "arm_sq_velocity_dps2") & tk.comparison.str.startswith("vision within")]
    assert len(tk) == 4
    for r in tk.itertuples():
        assert r.p < 0.05
        mean_with = r.mean_A if r.A.endswith("|with") else r.mean_B
        mean_without = r.mean_B if r.A.endswith("|with") else r.mean_A
        assert mean_without > mean_with
    ph = res["posthoc_paired_holm"]
    ph = ph[(ph.variable == "arm_sq_velocity_dps2") & (ph.effect == "vision within tempo_ms")]
    assert ((ph.mean_B > ph.mean_A) & (ph.B == "without") & (ph.p < 0.05)).all() and len(ph) == 4


def test_impact_acceleration_more_negative_at_400_ms_and_without_vision():
    cycles, truth, res = _study()
    m = _means(res, "arm_acceleration_impact_dps2")
    for t in TEMPI[1:]:
        assert m[(400, "with")] < m[(t, "with")]
    for t in TEMPI:
        assert m[(t, "without")] < m[(t, "with")]
    tk = res["posthoc_tukey"]
    tk = tk[(tk.variable == "arm_acceleration_impact_dps2") & tk.comparison.str.startswith("vision within")]
    assert (tk.p < 0.05).all()
    rm = res["rm_anova"]
    rm = rm[(rm.variable == "arm_acceleration_impact_dps2") & (rm.level == "subject_means")].set_index("effect")
    assert (rm.p < 0.05).all()  # tempo, vision and their interaction (thesis Fig. 8.7)


def test_table_8_1_within_2_deg_and_3_percent_of_truth():
    cycles, truth, res = _study()
    t81 = table_8_1(res)
    for t in TEMPI:
        true_dt = t / 1000 + 0.004
        true_theta = float(_theta_deg(np.array(true_dt), np.array(truth["r_mean"]), truth["g_eff"]))
        for vfb in ("with", "w.out"):
            assert t81.loc["Δt [ms]", (f"{t}ms", vfb)] == pytest.approx(true_dt * 1000, rel=0.03)
            assert abs(t81.loc["θ_impact [deg]", (f"{t}ms", vfb)] - true_theta) < 2.0


def test_table_8_2_equals_planted_modes():
    cycles, truth, res = _study()
    t82 = table_8_2(res)
    for t in TEMPI:
        for mode in ("synchronised", "intermediate", "decoupled"):
            expect = sum(1 for s in truth["modes"] if truth["modes"][s][t] == mode)
            assert t82.loc[mode, f"{t}ms"] == expect
    # the thesis's Table 8.2
    assert t82.loc["synchronised"].tolist() == [9, 6, 2, 2]
    assert t82.loc["decoupled"].tolist() == [0, 1, 5, 6]
    modes = res["modes"]
    assert len(modes) == 36
    assert all(truth["modes"][r.subject][r.tempo_ms] == r.mode for r in modes.itertuples())
