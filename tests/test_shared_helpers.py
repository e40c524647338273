"""The helpers that the library and the generator share: the cumulative trapezoid, the run-length
helper, one loop for both directions of the rank tests, one modes function."""

import numpy as np
import pandas as pd
import pytest
from juggle.synthetic import summary
from juggle.synthetic import truth as synth_truth
from scipy import integrate
from scipy import stats as sps

from juggle_analysis import impacts, metrics
from juggle_analysis.signals import nan_runs
from juggle_analysis.stats import make_config
from juggle_analysis.stats.tests_anova import friedman_table, kruskal_wallis_table


def test_cumulative_trapezoid_equals_scipy_and_is_the_generators():
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.001, 0.01, 500))
    f = np.sin(7 * t) + rng.normal(0, 0.1, t.size)
    np.testing.assert_allclose(
        metrics.cumulative_trapezoid(t, f), integrate.cumulative_trapezoid(f, t, initial=0), rtol=1e-13, atol=1e-15
    )
    assert synth_truth.cumulative_trapezoid is metrics.cumulative_trapezoid


def test_one_run_length_helper():
    s, e = nan_runs(np.array([1, 1, 0, 0, 1, 0, 1, 1, 1], bool))
    assert s.tolist() == [0, 4, 6] and e.tolist() == [2, 5, 9]
    assert not hasattr(impacts, "_runs")
    assert impacts.nan_runs is nan_runs


def _cells(seed=0, n_sub=5):
    """Cycles of a complete design: subjects x tempo (4) x vision (2), 6 cycles per cell."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(n_sub):
        for t in (400, 600, 800, 1000):
            for v in ("with", "without"):
                for _ in range(6):
                    rows.append(
                        {
                            "subject": f"{s + 1:02d}",
                            "tempo_ms": t,
                            "vision": v,
                            "sync_index": rng.normal(0.5 + t / 4000 + (v == "with") * 0.1, 0.1),
                        }
                    )
    return pd.DataFrame(rows)


def test_rank_tests_run_both_directions_with_the_same_groups():
    cfg = make_config({"variables": ["sync_index"]})
    sel = _cells()
    kw = kruskal_wallis_table(sel, cfg)
    sm = sel.groupby(["subject", "tempo_ms", "vision"], as_index=False)["sync_index"].mean()
    fr = friedman_table(sm, cfg)
    for tab in (kw, fr):
        assert sorted(tab["effect"]) == ["tempo_ms"] * 2 + ["vision"] * 4  # within each vision; within each tempo
    k = kw[(kw.effect == "vision") & (kw.condition.str.contains("600"))].iloc[0]
    g = sel[sel.tempo_ms == 600]
    ref = sps.kruskal(g.loc[g.vision == "with", "sync_index"], g.loc[g.vision == "without", "sync_index"])
    assert k.statistic == pytest.approx(ref.statistic) and k.p == pytest.approx(ref.pvalue)
    f = fr[(fr.effect == "tempo_ms") & (fr.condition.str.contains("without"))].iloc[0]
    w = sm[sm.vision == "without"].pivot(index="subject", columns="tempo_ms", values="sync_index")
    ref = sps.friedmanchisquare(*[w[c] for c in w.columns])
    assert f.statistic == pytest.approx(ref.statistic) and f.p == pytest.approx(ref.pvalue)


def test_generator_table_8_2_uses_the_librarys_modes_and_thresholds():
    cyc = pd.DataFrame(
        {
            "subject": ["01", "01", "02", "03", "04", "04"],
            "tempo_ms": [400] * 6,
            "vision": ["with"] * 6,
            "selected": [True] * 6,
            "sync_index": [0.7, 0.7, 0.3, 0.5, 0.9, np.nan],  # thresholds inclusive; NaN ignored
        }
    )
    t = summary.table_8_2(cyc)
    assert t[400].to_dict() == {"synchronised": 2, "intermediate": 1, "decoupled": 1}
    t = summary.table_8_2(cyc, hi=0.95)
    assert t[400].to_dict() == {"synchronised": 0, "intermediate": 3, "decoupled": 1}
