"""The wrappers of juggle_analysis.stats against published reference datasets with known results.

* ``rm_anova2`` (shipped with pingouin; real-statistics.com "two within-subjects
  factors" example: Performance of 10 employees, Time (Pre/Post) x Metric
  (Action/Client/Product)).  Published: Time F(1, 9) = 33.85, Metric
  F(2, 18) = 26.96, Time x Metric F(2, 18) = 12.63.
* ``anova`` (shipped with pingouin; McClave & Dietrich 1991, pain threshold by
  hair colour, 19 subjects in 4 groups).  Published one-way ANOVA:
  F(3, 15) = 6.79, p = 0.0041, partial eta² = 0.576.
"""

import pingouin as pg
import pytest
from scipy import stats as sps
from statsmodels.stats.anova import AnovaRM

from juggle_analysis.stats import oneway_anova, rm_anova_rows, tukey_rows
from juggle_analysis.stats.tidy import frame


def test_two_way_rm_anova_reproduces_published_f_values():
    df = pg.read_dataset("rm_anova2")
    t = frame(rm_anova_rows(df, "Performance", ["Time", "Metric"], "Subject")).set_index("effect")
    published = {"Time": (33.85, 1, 9), "Metric": (26.96, 2, 18), "Time * Metric": (12.63, 2, 18)}
    for eff, (F, d1, d2) in published.items():
        assert t.loc[eff, "statistic"] == pytest.approx(F, abs=0.01)
        assert (t.loc[eff, "df1"], t.loc[eff, "df2"]) == (d1, d2)
        # p from the F distribution with those df (the wrapper reports the uncorrected p)
        assert t.loc[eff, "p"] == pytest.approx(sps.f.sf(t.loc[eff, "statistic"], d1, d2), rel=1e-9)
    assert (t["n"] == 10).all()
    assert (t["level"] == "subject_means").all()


def test_two_way_rm_anova_matches_statsmodels_anovarm_on_reference_data():
    df = pg.read_dataset("rm_anova2")
    ours = frame(rm_anova_rows(df, "Performance", ["Time", "Metric"], "Subject")).set_index("effect")
    sm = AnovaRM(df, "Performance", "Subject", within=["Time", "Metric"]).fit().anova_table
    sm.index = [i.replace(":", " * ") for i in sm.index]
    for eff in ours.index:
        assert ours.loc[eff, "statistic"] == pytest.approx(sm.loc[eff, "F Value"], rel=1e-9)
        assert ours.loc[eff, "p"] == pytest.approx(sm.loc[eff, "Pr > F"], rel=1e-6)
        assert ours.loc[eff, "df2"] == sm.loc[eff, "Den DF"]


def test_oneway_anova_reproduces_mcclave_dietrich_hair_colour():
    df = pg.read_dataset("anova")
    a = oneway_anova(df, "Pain threshold", "Hair color")
    assert a["F"] == pytest.approx(6.791, abs=0.001)
    assert (a["df1"], a["df2"]) == (3, 15)
    assert a["p"] == pytest.approx(0.0041, abs=0.0001)
    assert a["eta2"] == pytest.approx(0.576, abs=0.001)


def test_tukey_on_hair_colour_matches_scipy_tukey_hsd():
    df = pg.read_dataset("anova")
    rows = frame(tukey_rows(df, "Pain threshold", "Hair color"))
    levels = sorted(df["Hair color"].unique())
    groups = [df.loc[df["Hair color"] == lv, "Pain threshold"].to_numpy() for lv in levels]
    ref = sps.tukey_hsd(*groups)
    assert len(rows) == 6
    for r in rows.itertuples():
        i, j = levels.index(r.A), levels.index(r.B)
        assert r.p == pytest.approx(ref.pvalue[i, j], abs=1e-6)
        assert r.diff == pytest.approx(ref.statistic[i, j], rel=1e-9)
    # the two significant pairs of the textbook example
    sig = {frozenset((r.A, r.B)) for r in rows.itertuples() if r.p < 0.05}
    assert sig == {frozenset(("Dark Brunette", "Light Blond")), frozenset(("Light Blond", "Light Brunette"))}


def test_one_way_rm_anova_on_reference_matches_anovarm():
    df = pg.read_dataset("rm_anova2")
    d = df[df["Time"] == "Pre"]
    ours = frame(rm_anova_rows(d, "Performance", "Metric", "Subject")).iloc[0]
    sm = AnovaRM(d, "Performance", "Subject", within=["Metric"]).fit().anova_table.iloc[0]
    assert ours["statistic"] == pytest.approx(sm["F Value"], rel=1e-9)
    assert (ours["df1"], ours["df2"]) == (sm["Num DF"], sm["Den DF"])
