"""Thesis table layouts, Markdown, describe(), modes thresholds and bad input."""

import numpy as np
import pandas as pd
import pytest
import scipy.stats as sps
from fabricate import fabricate_cycles

from juggle_analysis.stats import (
    classify,
    describe,
    make_config,
    run_all_stats,
    table_8_1,
    table_8_2,
    table_c_1,
    table_c_2,
    to_markdown,
)
from juggle_analysis.stats.tidy import row


def _small():
    return fabricate_cycles(n_subjects=3, n_sessions=1, cycles_per_run=8, seed=2)[0]


def test_table_8_1_layout_and_values():
    cy = _small()
    t = table_8_1(run_all_stats(cy))
    assert list(t.index) == ["Δt [ms]", "θ_impact [deg]"]
    assert list(t.columns) == [(f"{x}ms", v) for x in (400, 600, 800, 1000) for v in ("with", "w.out")]
    sel = cy[cy.selected]
    g = sel[(sel.tempo_ms == 800) & (sel.vision == "without")]
    assert t.loc["Δt [ms]", ("800ms", "w.out")] == pytest.approx(g.flight_time_s.mean() * 1000)
    assert t.loc["θ_impact [deg]", ("800ms", "w.out")] == pytest.approx(g.theta_impact_deg.abs().mean())


def test_classify_thresholds_are_inclusive_and_configurable():
    assert classify(0.7) == "synchronised" and classify(0.3) == "decoupled"
    assert classify(0.69) == "intermediate" and classify(0.31) == "intermediate"
    assert classify(0.6, sync_threshold=0.6, decoupled_threshold=0.2) == "synchronised"
    with pytest.raises(ValueError):
        classify(np.nan)


def test_table_8_2_counts_subjects_with_configurable_thresholds():
    cy = _small()
    t = table_8_2(run_all_stats(cy))
    assert list(t.index) == ["synchronised", "intermediate", "decoupled"]
    assert (t.sum(axis=0) == 3).all()
    # everything synchronised when the threshold is below every mean
    t2 = table_8_2(run_all_stats(cy, {"sync_threshold": -0.5, "decoupled_threshold": -0.9}))
    assert (t2.loc["synchronised"] == 3).all()


def test_table_8_2_refuses_an_unknown_mode():
    modes = pd.DataFrame({"tempo_ms": [400], "mode": ["synchronized"]})
    with pytest.raises(ValueError, match="unknown mode 'synchronized'"):
        table_8_2({"modes": modes})


def test_to_markdown_renders_multiindex_nan_and_pipes():
    df = pd.DataFrame(
        [[1.234, np.nan], [2.0, 3.5]],
        index=pd.MultiIndex.from_tuples([("A", "P1"), ("A", "P2")], names=["position", "pattern"]),
        columns=pd.MultiIndex.from_tuples([("Δ|α|", "mean"), ("Δ|α|", "SD")]),
    )
    md = to_markdown(df, digits=2)
    lines = md.strip().splitlines()
    assert lines[0] == "| position | pattern | Δ\\|α\\| mean | Δ\\|α\\| SD |"
    assert lines[1] == "|---|---|---|---|"
    assert lines[2] == "| A | P1 | 1.23 |  |"
    assert lines[3] == "|  | P2 | 2 | 3.5 |"  # repeated group label blanked
    assert all(l.count("|") - l.count("\\|") == 5 for l in lines)


def test_describe_formats_results_in_words():
    r = row(
        effect="tempo",
        statistic=12.3,
        statistic_name="F",
        df1=3,
        df2=24,
        p=0.0004,
        effect_size=0.612,
        effect_size_name="np2",
    )
    assert describe(r) == "tempo: F(3, 24) = 12.30, p < 0.001, η²p = 0.612"
    r = row(condition="tempo_ms=400", statistic=1.67, statistic_name="F", df1=2000, df2=2100, p=0.0123)
    assert describe(pd.Series(r)) == "tempo_ms=400: F(2000, 2100) = 1.67, p = 0.012"
    r = row(effect="vision", statistic=9.0, statistic_name="chi2", df1=1, p=0.0027, n=9)
    assert describe(r) == "vision: χ²(1) = 9.00, p = 0.003, n = 9"
    r = row(
        effect="tempo_ms",
        condition="vision=with",
        statistic=51.2,
        statistic_name="H",
        df1=3,
        p=2e-9,
        effect_size=0.31,
        effect_size_name="epsilon2",
    )
    assert describe(r) == "tempo_ms (vision=with): H(3) = 51.20, p < 0.001, ε² = 0.31"
    r = dict(
        row(
            effect="vision within tempo_ms",
            condition="tempo_ms=400",
            statistic=-4.59,
            statistic_name="t",
            df1=8,
            p=0.0236,
            effect_size=-1.2,
            effect_size_name="hedges_g",
        ),
        A="with",
        B="without",
    )
    assert describe(r) == "with vs without (tempo_ms=400): t(8) = -4.59, p = 0.024, g = -1.20"
    r = row(
        effect="slope",
        condition="tempo_ms=400, vision=with",
        statistic=-1.077,
        statistic_name="slope",
        df1=2655,
        p=1e-300,
        effect_size=-0.66,
        effect_size_name="r",
        n=2657,
    )
    assert describe(r) == "slope (tempo_ms=400, vision=with): b = -1.08, p < 0.001, r = -0.66, n = 2657"


def test_table_c_1_layout_and_session_pooling():
    rows = []
    for ses, off in (("1", 0.0), ("2", 0.2)):
        for run in (1, 2):
            for eye in ("left", "right"):
                rows.append(
                    {
                        "subject": "01",
                        "session": ses,
                        "run": run,
                        "eye": eye,
                        "theta_res_mean_deg": 0.1 * run + off,
                        "theta_res_sd_deg": 0.3 if ses == "1" else 0.4,
                        "phi_res_mean_deg": 0.0,
                        "phi_res_sd_deg": 0.5,
                    }
                )
    cal = pd.DataFrame(rows)
    t = table_c_1(cal)
    assert list(t.index) == [("S1", "θ"), ("S1", "ϕ")]
    assert t.columns[0] == ("first calibration", "Left eye [deg]", "mean")
    assert t.columns.get_level_values(0).unique().tolist() == ["first calibration", "second calibration"]
    assert t.loc[("S1", "θ"), ("second calibration", "Right eye [deg]", "mean")] == pytest.approx(0.3)
    assert t.loc[("S1", "θ"), ("first calibration", "Left eye [deg]", "SD")] == pytest.approx(
        np.sqrt((0.09 + 0.16) / 2)
    )
    tb = table_c_1(cal, by_session=True)
    assert len(tb) == 4
    with pytest.raises(ValueError, match="lacks"):
        table_c_1(cal.drop(columns=["phi_res_sd_deg"]))


def test_table_c_2_pools_subjects_exactly():
    rng = np.random.default_rng(1)
    rows, raw = [], {}
    for sub in ("01", "02", "03"):
        for eye in ("left", "right"):
            n = int(rng.integers(50, 200))
            x = {q: rng.normal(rng.normal(0, 0.5), 1.0, n) for q in ("dtheta", "dphi", "dalpha")}
            raw.setdefault(eye, []).append(x)
            rows.append(
                {
                    "subject": sub,
                    "session": "1",
                    "position": "B",
                    "pattern": 2,
                    "eye": eye,
                    "n": n,
                    **{f"{q}_mean_deg": v.mean() for q, v in x.items()},
                    **{f"{q}_sd_deg": v.std(ddof=1) for q, v in x.items()},
                }
            )
    t = table_c_2(pd.DataFrame(rows))
    assert list(t.index) == [("B", "P2")]
    for eye in ("left", "right"):
        allx = np.concatenate([x["dalpha"] for x in raw[eye]])
        assert t.loc[("B", "P2"), (f"Δ|α|_{eye}", "mean")] == pytest.approx(allx.mean(), rel=1e-12)
        assert t.loc[("B", "P2"), (f"Δ|α|_{eye}", "SD")] == pytest.approx(allx.std(ddof=1), rel=1e-12)
    assert [c for c in t.columns][:2] == [("Δθ_left", "mean"), ("Δθ_left", "SD")]


def test_bad_input_raises_clear_errors():
    cy = _small()
    with pytest.raises(ValueError, match="lacks column"):
        run_all_stats(cy.drop(columns=["vision"]))
    with pytest.raises(ValueError, match="unknown stats config"):
        make_config({"sync_treshold": 0.7})
    with pytest.raises(ValueError, match="holds"):
        run_all_stats(cy.assign(vision="open"))
    with pytest.raises(ValueError, match="missing values"):
        run_all_stats(cy.assign(selected=cy.selected.astype(object).where(cy.index > 0, None)))
    with pytest.raises(ValueError, match="no selected"):
        run_all_stats(cy.assign(selected=False))


def test_normalise_by_is_configurable():
    from juggle_analysis.stats import energy_loop, normalised_energy_loop, selected_cycles

    cy = _small()
    out = []
    for by in (["subject", "tempo_ms", "vision"], ["tempo_ms", "vision"]):
        cfg = make_config({"normalise_by": by})
        loop = normalised_energy_loop(selected_cycles(cy, cfg), cfg)
        # the normalised values average to zero in every normalisation cell
        assert np.allclose(loop.groupby(by)["d_energy_pct"].mean(), 0, atol=1e-9)
        el = energy_loop(loop, cfg)
        out.append(el[el.level == "pooled_cycles"].statistic.to_numpy())
    assert out[0].shape == out[1].shape == (8,) and not np.allclose(out[0], out[1])


def test_energy_loop_points_reproduce_the_regression_slopes():
    from juggle_analysis.stats import energy_loop_points

    cy = _small()
    pts = energy_loop_points(cy)
    assert len(pts) == int(cy.selected.sum())
    el = run_all_stats(
        cy, {"variables": ["energy_midflight_m2s2"], "tukey_variables": [], "mixed_model_variables": []}
    )["energy_loop"]
    r = el[(el.level == "pooled_cycles") & (el.tempo_ms == 600) & (el.vision == "without")].iloc[0]
    g = pts[(pts.tempo_ms == 600) & (pts.vision == "without")]
    assert np.polyfit(g.d_energy_pct, g.d_velocity_pct, 1)[0] == pytest.approx(r.statistic, rel=1e-9)


def test_to_markdown_never_rounds_a_p_value_to_zero():
    df = pd.DataFrame(
        {("400ms", "F-r."): [1.67], ("400ms", "p"): [1e-40], ("600ms", "p"): [0.0123]}, index=["with vFB"]
    )
    md = to_markdown(df)
    assert "< 0.001" in md and "0.012" in md
    assert "| 0 |" not in md and "| 0.0 |" not in md


def test_describe_condition_means_row_gives_the_mean_ci_and_condition():
    cyc = pd.DataFrame(
        {
            "subject": ["01", "01", "02", "02"],
            "session": "1",
            "tempo_ms": 400.0,
            "vision": "with",
            "selected": True,
            "activity_period_pct": [99.0, 98.0, 97.0, 96.0],
        }
    )
    cfg = make_config({"variables": ["activity_period_pct"]})
    from juggle_analysis.stats import condition_means

    cm = condition_means(cyc, cfg)
    pooled = cm[cm["level"] == "pooled_cycles"].iloc[0]
    h = sps.t.ppf(0.975, 3) * np.std([99.0, 98.0, 97.0, 96.0], ddof=1) / 2
    assert describe(pooled) == (
        f"activity_period_pct (tempo_ms=400, vision=with): mean = 97.50, "
        f"95 % CI [{97.5 - h:.2f}, {97.5 + h:.2f}], n = 4"
    )
    one = cm[cm["level"] == "subject_means"].iloc[0]
    assert describe(one).endswith("n = 2") and "mean = 97.50" in describe(one)


def test_describe_database_counts_and_exclusion_rows():
    from juggle_analysis.stats import database_counts, exclusion_reasons

    cyc = pd.DataFrame(
        {
            "subject": ["01"] * 4,
            "session": "1",
            "run": 1,
            "tempo_ms": 600.0,
            "vision": "without",
            "selected": [True, True, True, False],
            "exclusion_reason": ["", "", "", "flight_time"],
            "activity_period_pct": 99.0,
        }
    )
    cfg = make_config()
    dc = database_counts(cyc, cfg).iloc[0]
    assert describe(dc) == "subject=01, tempo_ms=600, vision=without: 3 of 4 cycles selected (75.0 %), 1 recording"
    ex = exclusion_reasons(cyc, cfg)
    assert describe(ex.iloc[0]) == "flight_time (tempo_ms=600, vision=without): 1 cycle (100.0 % of the excluded)"


def test_a_table_whose_numbers_are_text_gives_the_same_statistics():
    """A cycle table concatenated with an empty one (or read as text) holds its numbers in
    columns of dtype object; the statistics are those of the typed table, and the text
    columns stay text."""
    cy = _small()
    obj = pd.concat([cy.iloc[:0].astype(object), cy], ignore_index=True)
    assert all(pd.api.types.is_object_dtype(d) for d in obj.dtypes)
    cfg = {"variables": ["energy_midflight_m2s2"], "tukey_variables": [], "mixed_model_variables": []}
    typed, text = run_all_stats(cy, cfg), run_all_stats(obj, cfg)
    assert set(typed) == set(text)
    for key in typed:
        if isinstance(typed[key], pd.DataFrame):
            pd.testing.assert_frame_equal(typed[key], text[key], check_dtype=False, obj=key)
    from juggle_analysis.stats import selected_cycles

    arm = pd.Series(np.where(obj.index % 2, "left", "right"), dtype=object)
    sel = selected_cycles(obj.assign(arm=arm), make_config())
    assert sel["energy_midflight_m2s2"].dtype.kind == "f"
    assert pd.api.types.is_object_dtype(sel["arm"])
    assert sel["arm"].tolist() == arm[obj["selected"].astype(bool)].tolist()
