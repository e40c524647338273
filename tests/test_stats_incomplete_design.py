"""Repeated-measures tests on an incomplete design: a tempo at which no subject has an eyes-closed
value (e.g. every eyes-closed 1000-ms block too short to keep enough steady cycles) is left out of
the tempo x vision design, and says so, instead of failing the statistics of the whole study."""

import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from juggle_analysis.stats import rm_anova_rows, run_all_stats
from juggle_analysis.stats.tests_anova import complete_design
from juggle_analysis.stats.tidy import frame

sys.path.insert(0, str(Path(__file__).parent))
from fabricate import fabricate_cycles  # noqa: E402


def _cells(drop_1000_without: bool = True):
    rng = np.random.default_rng(4)
    rows = [
        {"subject": f"{s:02d}", "tempo_ms": t, "vision": v, "y": rng.normal(t / 100 + (v == "with"), 1.0)}
        for s in range(1, 7)
        for t in (400.0, 600.0, 1000.0)
        for v in ("with", "without")
        if not (drop_1000_without and t == 1000.0 and v == "without")
    ]
    # subject 06 also lacks a cell at 600 ms: removed listwise
    return pd.DataFrame(
        [r for r in rows if not (r["subject"] == "06" and r["tempo_ms"] == 600.0 and r["vision"] == "with")]
    )


def test_complete_design_drops_the_tempo_then_the_subject():
    kept, dropped = complete_design(_cells(), "subject", ["tempo_ms", "vision"])
    assert dropped == [1000.0]
    assert sorted(kept["tempo_ms"].unique()) == [400.0, 600.0]
    assert sorted(kept["subject"].unique()) == ["01", "02", "03", "04", "05"]
    # a complete design: nothing dropped but the subject lacking a cell
    kept, dropped = complete_design(_cells(False), "subject", ["tempo_ms", "vision"])
    assert dropped == [] and sorted(kept["tempo_ms"].unique()) == [400.0, 600.0, 1000.0]
    assert kept["subject"].nunique() == 5


def test_rm_anova_on_an_incomplete_design_is_that_of_its_complete_part():
    d = _cells()
    ours = frame(rm_anova_rows(d, "y", ["tempo_ms", "vision"], "subject"))
    kept = d[(d["tempo_ms"] != 1000.0) & (d["subject"] != "06")]
    ref = frame(rm_anova_rows(kept, "y", ["tempo_ms", "vision"], "subject"))
    np.testing.assert_allclose(ours["statistic"].to_numpy(), ref["statistic"].to_numpy(), rtol=1e-12)
    assert set(ours["n"]) == {5}


def test_the_study_s_statistics_survive_a_tempo_without_eyes_closed_cycles():
    cyc, _ = fabricate_cycles(n_subjects=4, n_sessions=1, cycles_per_run=30, seed=2)
    gone = (cyc["tempo_ms"] == 1000) & (cyc["vision"] == "without")
    cyc.loc[gone, "selected"] = False
    cyc.loc[gone, "exclusion_reason"] = "flight_time"
    out = run_all_stats(cyc)
    hs = out["homogeneity_of_slopes"]
    sub = hs[hs["level"] == "subject_means"]
    assert len(sub) > 0 and sub["p"].notna().all()
    assert set(sub["condition"]) == {"without tempo_ms=1000 (a cell empty in every subject)"}
    rm = out["rm_anova"]
    rs = rm[rm["level"] == "subject_means"]
    assert rs["p"].notna().any() and rs["condition"].str.contains("tempo_ms=1000").any()


def test_a_study_with_one_tempo_tests_the_slopes_by_vision_alone():
    """With one tempo the per-subject slopes' RM-ANOVA is one-way (vision): it equals pingouin's
    one-way test on the same slopes."""
    import pingouin as pg

    cyc, _ = fabricate_cycles(n_subjects=4, n_sessions=1, cycles_per_run=30, tempi=(800,), seed=3)
    hs = run_all_stats(cyc, tables=["homogeneity_of_slopes"])["homogeneity_of_slopes"]
    sub = hs[hs["level"] == "subject_means"]
    assert list(sub["effect"]) == ["vision"] and sub["p"].notna().all()
    sel = cyc[cyc["selected"]]
    from juggle_analysis.stats.energy import normalised_energy_loop
    from juggle_analysis.stats.tidy import make_config

    loop = normalised_energy_loop(sel, make_config())
    per = (
        loop.groupby(["subject", "vision"])
        .apply(lambda g: np.polyfit(g["d_energy_pct"], g["d_velocity_pct"], 1)[0], include_groups=False)
        .rename("slope")
        .reset_index()
    )
    ref = pg.rm_anova(data=per, dv="slope", within="vision", subject="subject", detailed=True)
    assert sub["statistic"].iloc[0] == pytest.approx(float(ref.loc[0, "F"]), rel=1e-9)
    assert (sub["df1"].iloc[0], sub["df2"].iloc[0]) == (1.0, 3.0)
