"""The energy-feedback loop (thesis §8.3.3, Fig. 8.5; SPEC §5).

Per tempo x vision, the OLS slope of the relative arm velocity at impact k
(response) on the relative puck energy at mid-flight k-1 -> k (predictor) is
the feedback gain (thesis: -1 to -1.15 with vision, -0.49 to -0.59 without,
r ~ -0.66 and -0.47).  Both are normalised as Δx% = (x - x̄)/x̄·100 (thesis
§8.3.3), the mean x̄ taken per ``normalise_by`` cell (default subject x tempo x
vision, so between-subject and between-condition offsets do not enter the
slope).  The reverse slope (energy on velocity, the reading of the Fig. 8.5
caption) is reported beside it.  "Homogeneity of slopes" is the ΔE x vision
interaction of an ANCOVA (Statistica's module, §8.2.3).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
import statsmodels.formula.api as smf
from scipy import stats as sps
from statsmodels.stats.anova import anova_lm

from .tidy import condition_label, frame, row

DE = "d_energy_pct"
DV = "d_velocity_pct"


def normalise(df: pd.DataFrame, columns: list[str], by: list[str]) -> pd.DataFrame:
    """Δx% = (x - x̄)/x̄ * 100 per ``by`` group for each column (thesis §8.3.3).

    Returns a new frame with ``d_<column>_pct`` added.  A group whose mean is
    zero or not finite cannot be normalised: ValueError.
    """
    missing = [c for c in list(columns) + list(by) if c not in df.columns]
    if missing:
        raise ValueError(f"normalise: missing column(s) {missing}")
    out = df.copy()
    g = out.groupby(list(by), sort=False, observed=True)
    for c in columns:
        mean = g[c].transform("mean")
        bad = ~np.isfinite(mean) | (mean == 0)
        if bool(bad.any()):
            keys = out.loc[bad, list(by)].drop_duplicates().head(3).to_dict("records")
            raise ValueError(f"normalise: mean of {c!r} is zero or undefined in group(s) {keys}")
        out[f"d_{c}_pct"] = (out[c] - mean) / mean * 100.0
    return out


def normalised_energy_loop(sel: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """The selected cycles with finite energy and velocity, plus DE and DV (the Δ% columns)."""
    e, v = cfg["energy_variable"], cfg["velocity_variable"]
    d = sel[np.isfinite(sel[e]) & np.isfinite(sel[v])]
    d = normalise(d, [e, v], list(cfg["normalise_by"]))
    return d.rename(columns={f"d_{e}_pct": DE, f"d_{v}_pct": DV})


def ols_fit(x: np.ndarray, y: np.ndarray, ci_level: float) -> dict[str, float]:
    """OLS of y on x (scipy.stats.linregress) with the t-based CI of the slope."""
    res = sps.linregress(x, y)
    n = len(x)
    q = float(sps.t.ppf(0.5 + ci_level / 2, n - 2))
    return {
        "slope": float(res.slope),
        "intercept": float(res.intercept),
        "r": float(res.rvalue),
        "p": float(res.pvalue),
        "slope_se": float(res.stderr),
        "ci_low": float(res.slope - q * res.stderr),
        "ci_high": float(res.slope + q * res.stderr),
        "n": n,
    }


def energy_loop(loop: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Fig. 8.5 regressions per tempo x vision.

    ``pooled_cycles`` rows: OLS of ΔV% on ΔE% over the cycles; statistic = slope,
    df1 = n - 2 (the t test of the slope), p, effect_size = r, extra columns
    slope (= statistic), intercept, slope_se, ci_low, ci_high, reverse_slope (ΔE% on ΔV%),
    reverse_intercept, reverse_ci_low, reverse_ci_high, reverse_p.
    ``subject_means`` rows: the per-subject slopes summarised -- statistic = their
    mean, ci_low/ci_high its t CI, p of a one-sample t test against 0
    (df1 = subjects - 1), effect_size = mean per-subject r.
    """
    t, vis, s = cfg["tempo"], cfg["vision"], cfg["subject"]
    lev = cfg["ci_level"]
    rows = []
    variable = f"{DV} ~ {DE}"
    for (tempo, vv), g in loop.groupby([t, vis], sort=True, observed=True):
        if len(g) < cfg["min_n"]:
            continue
        x, y = g[DE].to_numpy(float), g[DV].to_numpy(float)
        f = ols_fit(x, y, lev)
        rv = ols_fit(y, x, lev)
        rows.append(
            row(
                test="OLS regression",
                level="pooled_cycles",
                variable=variable,
                condition=condition_label(**{t: int(tempo), vis: vv}),
                effect="slope",
                statistic=f["slope"],
                statistic_name="slope",
                df1=f["n"] - 2,
                p=f["p"],
                effect_size=f["r"],
                effect_size_name="r",
                n=f["n"],
                **{t: int(tempo), vis: vv},
                slope=f["slope"],
                intercept=f["intercept"],
                slope_se=f["slope_se"],
                ci_low=f["ci_low"],
                ci_high=f["ci_high"],
                r=f["r"],
                reverse_slope=rv["slope"],
                reverse_intercept=rv["intercept"],
                reverse_ci_low=rv["ci_low"],
                reverse_ci_high=rv["ci_high"],
                reverse_p=rv["p"],
            )
        )
        per = []
        for _, gs in g.groupby(s, sort=True, observed=True):
            if len(gs) >= cfg["min_n"]:
                fs = ols_fit(gs[DE].to_numpy(float), gs[DV].to_numpy(float), lev)
                per.append((fs["slope"], fs["r"]))
        if len(per) >= 2:
            sl = np.array([p[0] for p in per])
            tt = sps.ttest_1samp(sl, 0.0)
            h = float(sps.t.ppf(0.5 + lev / 2, len(sl) - 1)) * sl.std(ddof=1) / np.sqrt(len(sl))
            rows.append(
                row(
                    test="per-subject OLS slopes, one-sample t test",
                    level="subject_means",
                    variable=variable,
                    condition=condition_label(**{t: int(tempo), vis: vv}),
                    effect="slope",
                    statistic=float(sl.mean()),
                    statistic_name="slope",
                    df1=len(sl) - 1,
                    p=float(tt.pvalue),
                    effect_size=float(np.mean([p[1] for p in per])),
                    effect_size_name="r",
                    n=len(sl),
                    **{t: int(tempo), vis: vv},
                    ci_low=float(sl.mean() - h),
                    ci_high=float(sl.mean() + h),
                    r=float(np.mean([p[1] for p in per])),
                    t_statistic=float(tt.statistic),
                )
            )
    return frame(rows)


def _ancova_interaction(d: pd.DataFrame, formula: str, term: str) -> dict[str, float]:
    fit = smf.ols(formula, data=d).fit()
    tab = anova_lm(fit, typ=2)
    ss, ss_res = float(tab.loc[term, "sum_sq"]), float(tab.loc["Residual", "sum_sq"])
    return {
        "F": float(tab.loc[term, "F"]),
        "df1": float(tab.loc[term, "df"]),
        "df2": float(tab.loc["Residual", "df"]),
        "p": float(tab.loc[term, "PR(>F)"]),
        "np2": ss / (ss + ss_res),
        "n": int(fit.nobs),
    }


def homogeneity_of_slopes(loop: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Does the energy-loop slope depend on vision?  (thesis Fig. 8.5 caption: p < 0.0001)

    ``pooled_cycles``: the ΔE x vision interaction F test of the ANCOVA
    ``ΔV ~ ΔE * vision`` per tempo, and over all tempi ``ΔV ~ ΔE * vision + ΔE * tempo``
    (tempo-specific slopes allowed; condition "all tempi").  Extra columns:
    slope_with, slope_without, slope_ratio (without / with).
    ``subject_means``: two-way RM-ANOVA (pingouin) of the per-subject slopes,
    within tempo x vision; the vision row is the subject-level test.
    """
    t, vis, s = cfg["tempo"], cfg["vision"], cfg["subject"]
    lw, lwo = cfg["vision_levels"]
    d = loop[[s, t, vis, DE, DV]].rename(columns={t: "tempo", vis: "vision", s: "subject"})
    # categorical factors, used without C() in the formulas: patsy's fast path
    d = d.astype({"tempo": "category", "vision": "category"})
    rows = []

    def slopes(g):
        out = {}
        for lvl in (lw, lwo):
            gg = g[g["vision"] == lvl]
            out[lvl] = float(sps.linregress(gg[DE], gg[DV]).slope) if len(gg) >= cfg["min_n"] else np.nan
        return out

    for tempo, g in d.groupby("tempo", sort=True):
        if g["vision"].nunique() < 2 or len(g) < 2 * cfg["min_n"]:
            continue
        a = _ancova_interaction(g, f"{DV} ~ {DE} * vision", f"{DE}:vision")
        sl = slopes(g)
        rows.append(
            row(
                test="homogeneity of slopes (ANCOVA ΔE × vision)",
                level="pooled_cycles",
                variable=f"{DV} ~ {DE}",
                condition=condition_label(**{t: int(tempo)}),
                effect=f"{DE} × {vis}",
                statistic=a["F"],
                statistic_name="F",
                df1=a["df1"],
                df2=a["df2"],
                p=a["p"],
                effect_size=a["np2"],
                effect_size_name="np2",
                n=a["n"],
                slope_with=sl[lw],
                slope_without=sl[lwo],
                slope_ratio=sl[lwo] / sl[lw],
            )
        )
    if d["vision"].nunique() == 2 and len(d) >= 2 * cfg["min_n"]:
        if d["tempo"].nunique() > 1:
            formula = f"{DV} ~ {DE} * vision + {DE} * tempo"
        else:
            formula = f"{DV} ~ {DE} * vision"
        a = _ancova_interaction(d, formula, f"{DE}:vision")
        sl = slopes(d)
        rows.append(
            row(
                test="homogeneity of slopes (ANCOVA ΔE × vision)",
                level="pooled_cycles",
                variable=f"{DV} ~ {DE}",
                condition="all tempi",
                effect=f"{DE} × {vis}",
                statistic=a["F"],
                statistic_name="F",
                df1=a["df1"],
                df2=a["df2"],
                p=a["p"],
                effect_size=a["np2"],
                effect_size_name="np2",
                n=a["n"],
                slope_with=sl[lw],
                slope_without=sl[lwo],
                slope_ratio=sl[lwo] / sl[lw],
            )
        )
    # subject level: per-subject slopes, RM-ANOVA within tempo x vision
    per = []
    for (sub, tempo, vv), g in d.groupby(["subject", "tempo", "vision"], sort=True):
        if len(g) >= cfg["min_n"]:
            per.append(
                {"subject": sub, "tempo": tempo, "vision": vv, "slope": float(sps.linregress(g[DE], g[DV]).slope)}
            )
    per = pd.DataFrame(per)
    if not per.empty and per["vision"].nunique() == 2:
        from .tests_anova import complete_design, dropped_levels_note, rm_anova_rows

        per, dropped = complete_design(per.dropna(), "subject", ["tempo", "vision"])
        cond = dropped_levels_note(t, dropped) or "all tempi"
        if per["subject"].nunique() >= 2:
            # one- or two-way: a study (or what is left of it) with one tempo tests vision alone
            within = ["tempo", "vision"] if per["tempo"].nunique() > 1 else ["vision"]
            for r in rm_anova_rows(per, "slope", within, "subject", variable=f"slope({DV} ~ {DE})", condition=cond):
                r.pop("p_gg", None)
                r.pop("eps", None)
                r["test"] = "RM-ANOVA of per-subject slopes"
                r["effect"] = str(r["effect"]).replace("tempo", t).replace("vision", vis)
                rows.append(r)
    return frame(rows)


def energy_loop_points(cycles: pd.DataFrame, config: dict[str, Any] | None = None) -> pd.DataFrame:
    """The Fig. 8.5 scatter: one row per selected cycle with finite energy and velocity.

    Columns: subject, session, run, tempo_ms, vision, impact_index, d_energy_pct (ΔE%),
    d_velocity_pct (ΔV%), normalised per ``normalise_by`` exactly as in :func:`energy_loop`.
    """
    from .database import check_cycles, selected_cycles
    from .tidy import make_config

    cfg = make_config(config)
    check_cycles(cycles, cfg)
    loop = normalised_energy_loop(selected_cycles(cycles, cfg), cfg)
    keep = [
        c for c in (cfg["subject"], "session", "run", cfg["tempo"], cfg["vision"], "impact_index") if c in loop.columns
    ]
    return loop[keep + [DE, DV]].reset_index(drop=True)
