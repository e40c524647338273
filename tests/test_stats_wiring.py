"""Each test of juggle_analysis.stats against an independent computation on a small fabricated database."""

import functools

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
import statsmodels.formula.api as smf
from fabricate import fabricate_cycles
from scipy import stats as sps
from statsmodels.stats.anova import AnovaRM

from juggle_analysis.stats import make_config, normalise, run_all_stats
from juggle_analysis.stats.database import selected_cycles, subject_means
from juggle_analysis.stats.energy import DE, DV, energy_loop, homogeneity_of_slopes, normalised_energy_loop
from juggle_analysis.stats.tests_anova import (
    anova_table,
    f_ratio_table,
    friedman_table,
    kruskal_wallis_table,
    lilliefors_table,
    mixed_model_rows,
    posthoc_paired_table,
    posthoc_tukey_table,
)
from juggle_analysis.stats.tidy import TIDY_COLUMNS, frame


@functools.cache
def _db():
    cycles, truth = fabricate_cycles(n_subjects=6, n_sessions=2, cycles_per_run=10, seed=3)
    cfg = make_config()
    sel = selected_cycles(cycles, cfg)
    return cycles, truth, cfg, sel


def _sm(var_list=None):
    cycles, truth, cfg, sel = _db()
    return subject_means(sel, var_list or cfg["variables"], cfg)


def test_energy_loop_slopes_match_numpy_polyfit():
    cycles, truth, cfg, sel = _db()
    tab = energy_loop(normalised_energy_loop(sel, cfg), cfg)
    pooled = tab[tab.level == "pooled_cycles"]
    assert len(pooled) == 8
    e, v = cfg["energy_variable"], cfg["velocity_variable"]
    for r in pooled.itertuples():
        g = sel[(sel.tempo_ms == r.tempo_ms) & (sel.vision == r.vision)].copy()
        # independent normalisation per subject (tempo and vision are fixed within g)
        de = g.groupby("subject")[e].transform(lambda x: (x - x.mean()) / x.mean() * 100).to_numpy()
        dv = g.groupby("subject")[v].transform(lambda x: (x - x.mean()) / x.mean() * 100).to_numpy()
        b, a = np.polyfit(de, dv, 1)
        assert r.statistic == pytest.approx(b, rel=1e-9)
        assert r.intercept == pytest.approx(a, abs=1e-9)
        assert r.reverse_slope == pytest.approx(np.polyfit(dv, de, 1)[0], rel=1e-9)
        assert r.r == pytest.approx(np.corrcoef(de, dv)[0, 1], rel=1e-9)
        ci = smf.ols("y ~ x", data=pd.DataFrame({"x": de, "y": dv})).fit().conf_int(0.05).loc["x"]
        assert (r.ci_low, r.ci_high) == pytest.approx((ci[0], ci[1]), rel=1e-9)
        assert r.slope == r.statistic
        # slope x reverse slope = r²
        assert r.statistic * r.reverse_slope == pytest.approx(r.r**2, rel=1e-9)
        assert r.n == len(g)


def test_normalise_is_relative_deviation_from_group_mean():
    df = pd.DataFrame({"g": ["a", "a", "b", "b"], "x": [1.0, 3.0, 10.0, 30.0]})
    out = normalise(df, ["x"], ["g"])
    assert out["d_x_pct"].tolist() == pytest.approx([-50, 50, -50, 50])
    with pytest.raises(ValueError, match="zero"):
        normalise(pd.DataFrame({"g": ["a", "a"], "x": [-1.0, 1.0]}), ["x"], ["g"])


def test_homogeneity_of_slopes_equals_nested_model_f_test():
    cycles, truth, cfg, sel = _db()
    loop = normalised_energy_loop(sel, cfg)
    tab = homogeneity_of_slopes(loop, cfg)
    r = tab[(tab.level == "pooled_cycles") & (tab.condition == "tempo_ms=600")].iloc[0]
    g = loop[loop.tempo_ms == 600]
    x, y, w = g[DE].to_numpy(), g[DV].to_numpy(), (g.vision == "without").to_numpy(float)
    one = np.ones_like(x)
    X0 = np.column_stack([one, x, w])  # common slope
    X1 = np.column_stack([one, x, w, x * w])  # separate slopes

    def rss(X):
        return float(np.sum((y - X @ np.linalg.lstsq(X, y, rcond=None)[0]) ** 2))

    F = (rss(X0) - rss(X1)) / (rss(X1) / (len(y) - 4))
    assert r.statistic == pytest.approx(F, rel=1e-8)
    assert (r.df1, r.df2) == (1, len(y) - 4)
    assert r.p == pytest.approx(sps.f.sf(F, 1, len(y) - 4), rel=1e-6)
    # planted: slope about half without vision
    assert r.slope_ratio == pytest.approx(0.5, abs=0.2)


def test_kruskal_wallis_matches_scipy_in_both_directions():
    cycles, truth, cfg, sel = _db()
    tab = kruskal_wallis_table(sel, cfg)
    var = "sync_index"
    r = tab[(tab.variable == var) & (tab.condition == "vision=without")].iloc[0]
    g = sel[sel.vision == "without"]
    ref = sps.kruskal(*[g.loc[g.tempo_ms == t, var] for t in (400, 600, 800, 1000)])
    assert r.effect == "tempo_ms" and r.df1 == 3
    assert r.statistic == pytest.approx(ref.statistic, rel=1e-12)
    assert r.p == pytest.approx(ref.pvalue, rel=1e-9)
    r = tab[(tab.variable == var) & (tab.condition == "tempo_ms=800")].iloc[0]
    g = sel[sel.tempo_ms == 800]
    ref = sps.kruskal(g.loc[g.vision == "with", var], g.loc[g.vision == "without", var])
    assert r.effect == "vision" and r.df1 == 1
    assert r.statistic == pytest.approx(ref.statistic, rel=1e-12)
    assert r.n == len(g)


def test_rm_anova_matches_statsmodels_anovarm_on_subject_means():
    cycles, truth, cfg, sel = _db()
    sm = _sm()
    tab = anova_table(sel, sm, cfg)
    for var in ("sync_index", "arm_sq_velocity_dps2"):
        ours = tab[(tab.variable == var) & (tab.level == "subject_means")].set_index("effect")
        ref = AnovaRM(sm, var, "subject", within=["tempo_ms", "vision"]).fit().anova_table
        ref.index = [i.replace(":", " * ") for i in ref.index]
        for eff in ("tempo_ms", "vision", "tempo_ms * vision"):
            assert ours.loc[eff, "statistic"] == pytest.approx(ref.loc[eff, "F Value"], rel=1e-8)
            assert ours.loc[eff, "p"] == pytest.approx(ref.loc[eff, "Pr > F"], rel=1e-6)
            assert (ours.loc[eff, "df1"], ours.loc[eff, "df2"]) == (ref.loc[eff, "Num DF"], ref.loc[eff, "Den DF"])
        assert (ours["n"] == 6).all()


def test_pooled_factorial_anova_matches_nested_model_type2_ss_and_pingouin():
    cycles, truth, cfg, sel = _db()
    tab = anova_table(sel, _sm(), cfg)
    var = "arm_acceleration_impact_dps2"
    ours = tab[(tab.variable == var) & (tab.level == "pooled_cycles")].set_index("effect")
    y = sel[var].to_numpy(float)
    T = pd.get_dummies(sel.tempo_ms, drop_first=True).to_numpy(float)
    W = (sel.vision == "without").to_numpy(float)[:, None]
    one = np.ones((len(y), 1))
    TW = T * W

    def rss(*blocks):
        return float(np.sum((y - (X := np.hstack(blocks)) @ np.linalg.lstsq(X, y, rcond=None)[0]) ** 2))

    rss_full = rss(one, T, W, TW)
    df_res = len(y) - 8
    ms_res = rss_full / df_res
    # Type II: each main effect adjusted for the other, the interaction for both
    F_t = (rss(one, W) - rss(one, T, W)) / 3 / ms_res
    F_v = (rss(one, T) - rss(one, T, W)) / 1 / ms_res
    F_tv = (rss(one, T, W) - rss_full) / 3 / ms_res
    assert ours.loc["tempo_ms", "statistic"] == pytest.approx(F_t, rel=1e-7)
    assert ours.loc["vision", "statistic"] == pytest.approx(F_v, rel=1e-7)
    assert ours.loc["tempo_ms * vision", "statistic"] == pytest.approx(F_tv, rel=1e-7)
    assert ours.loc["vision", "df2"] == df_res
    ref = pg.anova(data=sel, dv=var, between=["tempo_ms", "vision"], ss_type=2, effsize="np2").set_index("Source")
    for eff in ("tempo_ms", "vision", "tempo_ms * vision"):
        assert ours.loc[eff, "effect_size"] == pytest.approx(ref.loc[eff, "np2"], rel=1e-6)
        assert ours.loc[eff, "p"] == pytest.approx(ref.loc[eff, "p_unc"], rel=1e-6, abs=1e-300)


def test_tukey_cells_match_scipy_tukey_hsd():
    cycles, truth, cfg, sel = _db()
    tab = posthoc_tukey_table(sel, make_config({"tukey_variables": ["arm_sq_velocity_dps2"]}))
    cells = tab[tab.effect == "tempo_ms * vision"]
    assert len(cells) == 28
    labels = sorted(cells.A.tolist() + cells.B.tolist())
    labels = sorted(set(labels))
    groups = [sel.loc[(sel.tempo_ms.astype(str) + "|" + sel.vision) == lab, "arm_sq_velocity_dps2"] for lab in labels]
    ref = sps.tukey_hsd(*groups)
    for r in cells.itertuples():
        i, j = labels.index(r.A), labels.index(r.B)
        assert r.p == pytest.approx(ref.pvalue[i, j], abs=1e-5)
    within = cells[cells.comparison.str.startswith("vision within")]
    assert len(within) == 4


def test_paired_holm_matches_pingouin_pairwise_tests():
    cycles, truth, cfg, sel = _db()
    sm = _sm()
    var = "activity_period_pct"
    tab = posthoc_paired_table(sm, cfg)
    tab = tab[tab.variable == var]
    ref = pg.pairwise_tests(data=sm, dv=var, within=["tempo_ms", "vision"], subject="subject", padjust="holm")
    # vision within each tempo = pingouin's interaction rows (tempo fixed)
    inter = ref[ref.Contrast == "tempo_ms * vision"]
    ours = tab[tab.effect == "vision within tempo_ms"]
    assert len(ours) == len(inter) == 4
    for r in inter.itertuples():
        o = ours[ours.condition == f"tempo_ms={int(r.tempo_ms)}"].iloc[0]
        assert o.statistic == pytest.approx(r.T, rel=1e-9)
        assert o.p == pytest.approx(r.p_corr, rel=1e-9)
    # tempo main effect on marginal means, Holm over its 6 pairs
    main = ref[ref.Contrast == "tempo_ms"]
    ours = tab[tab.effect == "tempo_ms"]
    for r in main.itertuples():
        o = ours[(ours.A == str(r.A)) & (ours.B == str(r.B))].iloc[0]
        assert o.statistic == pytest.approx(r.T, rel=1e-9)
        assert o.p == pytest.approx(r.p_corr, rel=1e-9)
    ref2 = pg.pairwise_tests(data=sm, dv=var, within=["vision", "tempo_ms"], subject="subject", padjust="holm")
    inter2 = ref2[ref2.Contrast == "vision * tempo_ms"]
    ours = tab[tab.effect == "tempo_ms within vision"]
    assert len(ours) == len(inter2) == 12
    for r in inter2.itertuples():
        o = ours[(ours.condition == f"vision={r.vision}") & (ours.A == str(r.A)) & (ours.B == str(r.B))].iloc[0]
        assert o.p == pytest.approx(r.p_corr, rel=1e-9)


def test_f_ratio_p_matches_scipy_f_distribution():
    cycles, truth, cfg, sel = _db()
    tab = f_ratio_table(sel, cfg)
    pooled = tab[tab.level == "pooled_cycles"]
    assert len(pooled) == 4
    e = cfg["energy_variable"]
    for r in pooled.itertuples():
        a = sel.loc[(sel.tempo_ms == r.tempo_ms) & (sel.vision == "without"), e].to_numpy()
        b = sel.loc[(sel.tempo_ms == r.tempo_ms) & (sel.vision == "with"), e].to_numpy()
        F = np.var(a, ddof=1) / np.var(b, ddof=1)
        d1, d2 = len(a) - 1, len(b) - 1
        assert r.statistic == pytest.approx(F, rel=1e-12)
        assert (r.df1, r.df2) == (d1, d2)
        assert r.p_greater == pytest.approx(1 - sps.f.cdf(F, d1, d2), rel=1e-6, abs=1e-15)
        assert r.p == pytest.approx(min(1, 2 * min(sps.f.sf(F, d1, d2), sps.f.cdf(F, d1, d2))), rel=1e-9)


def test_lilliefors_statistic_is_ks_distance_with_estimated_parameters():
    cycles, truth, cfg, sel = _db()
    tab = lilliefors_table(sel, cfg)
    r = tab[(tab.variable == "arm_acceleration_impact_dps2") & (tab.condition == "tempo_ms=800, vision=with")].iloc[0]
    x = sel.loc[(sel.tempo_ms == 800) & (sel.vision == "with"), "arm_acceleration_impact_dps2"].to_numpy()
    D = sps.kstest(x, "norm", args=(x.mean(), x.std(ddof=1))).statistic
    assert r.statistic == pytest.approx(D, rel=1e-9)
    # a clearly non-normal sample is flagged, a normal one is not
    rng = np.random.default_rng(0)
    df = pd.DataFrame(
        {
            "subject": "01",
            "tempo_ms": 400,
            "vision": ["with"] * 300 + ["without"] * 300,
            "y": np.r_[rng.normal(size=300), rng.exponential(size=300)],
        }
    )
    t = lilliefors_table(df, make_config({"variables": ["y"]})).set_index("condition")
    assert t.loc["tempo_ms=400, vision=without", "p"] < 0.01
    assert t.loc["tempo_ms=400, vision=with", "p"] > 0.05


def test_friedman_matches_scipy_friedmanchisquare():
    cycles, truth, cfg, sel = _db()
    sm = _sm()
    tab = friedman_table(sm, cfg)
    r = tab[(tab.variable == "sync_index") & (tab.condition == "vision=with")].iloc[0]
    w = sm[sm.vision == "with"].pivot(index="subject", columns="tempo_ms", values="sync_index")
    ref = sps.friedmanchisquare(*[w[c] for c in w.columns])
    assert r.statistic == pytest.approx(ref.statistic, rel=1e-9)
    assert r.p == pytest.approx(ref.pvalue, rel=1e-9)
    assert r.df1 == 3 and r.n == 6


def test_mixed_model_recovers_planted_effects_and_wald_matches_statsmodels():
    rng = np.random.default_rng(5)
    rows = []
    for s in range(8):
        u = rng.normal(0, 2.0)
        for t, bt in ((400, 3.0), (800, 0.0), (1000, -1.0)):
            for vis, bv in (("with", 0.0), ("without", 1.5)):
                n = 40
                rows.append(
                    pd.DataFrame(
                        {
                            "subject": f"{s:02d}",
                            "tempo_ms": t,
                            "vision": vis,
                            "y": 10 + u + bt + bv + rng.normal(0, 1.0, n),
                        }
                    )
                )
    d = pd.concat(rows, ignore_index=True)
    tab = frame(
        mixed_model_rows(d, "y", ["tempo_ms", "vision"], "subject", vision="vision", vision_levels=["with", "without"])
    )
    simple = tab[tab.statistic_name == "z"].set_index("condition")
    for t in (400, 800, 1000):
        assert simple.loc[f"tempo_ms={t}", "estimate"] == pytest.approx(1.5, abs=0.25)
        assert simple.loc[f"tempo_ms={t}", "p"] < 1e-6
    terms = tab[tab.statistic_name == "chi2"].set_index("effect")
    assert terms.loc["tempo_ms", "df1"] == 2 and terms.loc["tempo_ms * vision", "df1"] == 2
    assert terms.loc["tempo_ms", "p"] < 1e-10
    assert terms.loc["tempo_ms * vision", "p"] > 0.001  # no planted interaction
    assert (terms["subject_var"].iloc[0]) == pytest.approx(4.0, rel=0.8)
    # Wald χ² of the vision term against statsmodels' own wald_test
    # vision main effect (sum coding: averaged over tempi): Wald χ² against statsmodels' own
    # wald_test on a treatment-coded fit of the same model, contrast = mean over tempi of the
    # without - with cell differences
    d2 = d.assign(tempo_ms=d.tempo_ms.astype(str))
    fit = smf.mixedlm("y ~ C(tempo_ms, Treatment('400')) * C(vision, Treatment('with'))", d2, groups=d2.subject).fit(
        reml=True, method=["lbfgs", "powell"]
    )
    names = list(fit.params.index)
    L = np.zeros((1, len(names)))
    L[0, names.index("C(vision, Treatment('with'))[T.without]")] = 1
    for t in ("800", "1000"):
        L[0, names.index(f"C(tempo_ms, Treatment('400'))[T.{t}]:C(vision, Treatment('with'))[T.without]")] = 1 / 3
    ref = fit.wald_test(L, scalar=True)
    assert terms.loc["vision", "statistic"] == pytest.approx(float(ref.statistic), rel=1e-3)
    # simple effect at 800 ms = the treatment-coded vision coefficient + its interaction
    est = (
        fit.params["C(vision, Treatment('with'))[T.without]"]
        + fit.params["C(tempo_ms, Treatment('400'))[T.800]:C(vision, Treatment('with'))[T.without]"]
    )
    assert simple.loc["tempo_ms=800", "estimate"] == pytest.approx(est, rel=1e-4)


def test_every_table_is_tidy_and_labelled():
    cycles, truth, cfg, sel = _db()
    res = run_all_stats(
        cycles,
        {
            "variables": [
                "sync_index",
                "arm_sq_velocity_dps2",
                "energy_midflight_m2s2",
                "arm_velocity_impact_dps",
                "gaze_error_lt5_frac",
            ],
            "tukey_variables": ["arm_sq_velocity_dps2"],
            "mixed_model_variables": ["sync_index", "gaze_error_lt5_frac"],
        },
    )
    for name, tab in res.items():
        if name in ("database_counts", "exclusion_reasons", "condition_means"):
            continue
        assert list(tab.columns[: len(TIDY_COLUMNS)]) == TIDY_COLUMNS, name
        assert len(tab) > 0, name
        assert set(tab["level"]) <= {"pooled_cycles", "subject_means", "mixed_model"}, name
        assert (tab["test"] != "").all(), name
        assert tab["p"].dropna().between(0, 1).all(), name
    assert set(res["rm_anova"]["level"]) == {"pooled_cycles", "subject_means"}
    # a with-vision-only variable (gaze) is analysed on tempo alone
    gz = res["rm_anova"][res["rm_anova"].variable == "gaze_error_lt5_frac"]
    assert set(gz.effect) == {"tempo_ms"}
    assert res["database_counts"]["n_selected"].sum() == int(cycles["selected"].sum())
    assert res["database_counts"]["n_total"].sum() == len(cycles)
    ex = res["exclusion_reasons"]
    tot = ex[ex.tempo_ms == "all"]
    # a row with two reasons ("a; b") counts for each
    n_reasons = cycles.loc[~cycles.selected, "exclusion_reason"].str.count(";").sum() + (~cycles.selected).sum()
    assert tot["n"].sum() == n_reasons
