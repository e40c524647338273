"""Hypothesis tests of §8.2.3 / SPEC §5, each returning a tidy table (``tidy.TIDY_COLUMNS``).

The tests are the libraries' (pingouin, statsmodels, scipy); this module only
selects the data, runs them and reshapes their output.  Levels:

* pooled cycles (what the thesis ran): Lilliefors, Kruskal-Wallis, two-way
  factorial ANOVA (tempo x vision, cycles as observations), Tukey HSD, the
  F-ratio of variances (Table 8.3), the per-subject ANOVA of the sync index;
* subject means: two-way repeated-measures ANOVA (within tempo, vision) with
  paired post hoc t tests (Holm), Friedman tests, per-subject variance ratios;
* mixed model: cycle-level linear mixed model with a subject random intercept.
"""

from __future__ import annotations

import re
import warnings
from typing import Any

import numpy as np
import pandas as pd
import pingouin as pg
import statsmodels.formula.api as smf
from scipy import stats as sps
from statsmodels.stats.diagnostic import lilliefors as _lilliefors

from .tidy import condition_label, frame, row


class _quiet_pingouin(warnings.catch_warnings):
    """Silence pandas deprecation warnings raised inside pingouin 0.7 (pandas 3 ``inplace``)."""

    def __enter__(self):
        out = super().__enter__()
        warnings.filterwarnings("ignore", message="The inplace keyword")
        return out


def _finite(df: pd.DataFrame, var: str) -> pd.DataFrame:
    return df[np.isfinite(df[var].to_numpy(float))]


def _factors(d: pd.DataFrame, cfg: dict[str, Any]) -> list[str]:
    """The design factors (tempo, vision) that have more than one level in ``d``."""
    return [f for f in (cfg["tempo"], cfg["vision"]) if d[f].nunique() > 1]


def complete_design(df: pd.DataFrame, subject: str, within: list[str]) -> tuple[pd.DataFrame, list]:
    """The rows of a complete within-subject design, for a repeated-measures test.

    With two or more factors, the levels of the first factor (the tempo) at which some
    combination of the other factors' levels has no value in any subject are dropped first (a
    tempo at which no subject has an eyes-closed value cannot enter a tempo × vision design);
    then the subjects lacking any cell of the full factorial of the remaining levels are
    removed (listwise deletion).

    Returns
    -------
    (pandas.DataFrame, list)
        The rows kept, and the dropped levels of the first factor (sorted).

    Examples
    --------
    >>> d = pd.DataFrame({"s": [1, 1, 1, 2, 2, 2], "t": [4, 4, 10, 4, 4, 10], "v": ["a", "b", "a"] * 2})
    >>> rows, dropped = complete_design(d, "s", ["t", "v"])
    >>> rows["t"].unique().tolist(), dropped
    ([4], [10])
    """
    within = list(within)
    df = df.reset_index(drop=True)
    dropped: list = []
    if len(within) > 1:
        first, rest = within[0], within[1:]
        n_rest = int(np.prod([df[f].nunique() for f in rest]))
        combos = df[[first] + rest].drop_duplicates().groupby(first).size()
        dropped = sorted(combos.index[combos < n_rest].tolist())
        df = df[~df[first].isin(dropped)].reset_index(drop=True)
    u = df[[subject] + within].drop_duplicates()
    cells = int(np.prod([df[f].nunique() for f in within])) if len(df) else 0
    counts = u[subject].value_counts()
    keep = counts.index[counts == cells]
    return df[df[subject].isin(keep)].reset_index(drop=True), dropped


def complete_subjects(df: pd.DataFrame, subject: str, within: list[str]) -> pd.DataFrame:
    """The rows of :func:`complete_design` (a complete within-subject design: first-factor levels
    that lack a combination dropped, then listwise deletion of the subjects lacking a cell)."""
    return complete_design(df, subject, within)[0]


def dropped_levels_note(factor: str, dropped: list) -> str:
    """The ``condition`` of a test run without some levels of ``factor`` (empty when none)."""
    if not dropped:
        return ""
    fmt = [f"{x:g}" if isinstance(x, float | np.floating) else str(_py(x)) for x in dropped]
    levels = ", ".join(f"{factor}={x}" for x in fmt)
    return f"without {levels} (a cell empty in every subject)"


# ----------------------------------------------------------------------------- normality


def lilliefors_table(sel: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Lilliefors (Kolmogorov-Smirnov with estimated mean and SD) per variable x tempo x vision.

    statsmodels.stats.diagnostic.lilliefors; with the default ``pvalmethod="table"``
    p is clipped to [0.001, 0.2].  Extra column ``normal`` (p > alpha).
    """
    t, v = cfg["tempo"], cfg["vision"]
    rows = []
    for var in cfg["variables"]:
        if var not in sel.columns:
            continue
        d = _finite(sel, var)
        for (tempo, vis), g in d.groupby([t, v], sort=True, observed=True):
            x = g[var].to_numpy(float)
            if len(x) < max(cfg["min_n"], 5) or np.ptp(x) == 0:
                continue
            stat, p = _lilliefors(x, dist="norm", pvalmethod=cfg["lilliefors_pvalmethod"])
            rows.append(
                row(
                    test="Lilliefors",
                    level="pooled_cycles",
                    variable=var,
                    condition=condition_label(**{t: int(tempo), v: vis}),
                    statistic=float(stat),
                    statistic_name="D",
                    p=float(p),
                    n=len(x),
                    normal=bool(p > cfg["alpha"]),
                    **{t: int(tempo), v: vis},
                )
            )
    return frame(rows)


# ----------------------------------------------------------------------------- Kruskal-Wallis


def _both_directions(data: pd.DataFrame, cfg: dict[str, Any]):
    """The groups of the rank tests, in both directions (§8.2.3): tempo as the factor within each
    vision condition, vision as the factor within each tempo.

    Yields
    ------
    variable : str
    condition : str
        The fixed factor's level (``condition_label``).
    factor : str
        The factor tested.
    group : pandas.DataFrame
        The rows of that level with a finite ``variable``.
    """
    t, v = cfg["tempo"], cfg["vision"]
    for var in cfg["variables"]:
        if var not in data.columns:
            continue
        d = _finite(data, var)
        for fixed, factor in ((v, t), (t, v)):
            for lvl, g in d.groupby(fixed, sort=True, observed=True):
                yield var, condition_label(**{fixed: int(lvl) if fixed == t else lvl}), factor, g


def _rank_test_table(data: pd.DataFrame, cfg: dict[str, Any], test: str, level: str, run) -> pd.DataFrame:
    """One tidy row per group of :func:`_both_directions` for which ``run(group, variable,
    factor)`` returns the test's result fields (None: the group is skipped)."""
    rows = []
    for var, condition, factor, g in _both_directions(data, cfg):
        res = run(g, var, factor)
        if res is not None:
            rows.append(row(test=test, level=level, variable=var, condition=condition, effect=factor, **res))
    return frame(rows)


def kruskal_wallis_table(sel: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Kruskal-Wallis on the pooled cycles, in both directions (§8.2.3).

    Tempo as factor within each vision condition; vision as factor within each
    tempo.  scipy.stats.kruskal; effect size ε² = H / (n - 1).
    """

    def run(g, var, factor):
        groups = [
            gg[var].to_numpy(float) for _, gg in g.groupby(factor, sort=True, observed=True) if len(gg) >= cfg["min_n"]
        ]
        if len(groups) < 2:
            return None
        allx = np.concatenate(groups)
        if np.ptp(allx) == 0:
            return None
        h, p = sps.kruskal(*groups)
        n = len(allx)
        return dict(
            statistic=float(h),
            statistic_name="H",
            df1=len(groups) - 1,
            p=float(p),
            effect_size=float(h) / (n - 1),
            effect_size_name="epsilon2",
            n=n,
        )

    return _rank_test_table(sel, cfg, "Kruskal-Wallis", "pooled_cycles", run)


# ----------------------------------------------------------------------------- ANOVAs


def rm_anova_rows(
    data: pd.DataFrame, dv: str, within: list[str] | str, subject: str, variable: str | None = None, condition: str = ""
) -> list[dict]:
    """pingouin.rm_anova (detailed, partial η²) as tidy rows; one- or two-way, long format.

    ``p`` is the uncorrected p; ``p_gg`` (Greenhouse-Geisser) and ``eps`` are extra
    columns.  The design is made complete first (:func:`complete_design`: first-factor levels
    with an empty cell in every subject dropped, then subjects lacking a cell removed).
    """
    within = [within] if isinstance(within, str) else list(within)
    data = complete_subjects(data.dropna(subset=[dv]), subject, within)
    with _quiet_pingouin():
        aov = pg.rm_anova(
            data=data,
            dv=dv,
            within=within if len(within) > 1 else within[0],
            subject=subject,
            detailed=True,
            effsize="np2",
        )
    nsub = complete_subjects(data.dropna(subset=[dv]), subject, within)[subject].nunique()
    rows = []
    for r in aov.to_dict("records"):
        if r["Source"] == "Error" or not np.isfinite(r.get("F", np.nan)):
            continue
        df1 = r.get("ddof1", r.get("DF"))
        df2 = r.get("ddof2", np.nan)
        if not np.isfinite(df2):  # one-way detailed table: error df on the "Error" row
            df2 = float(aov.loc[aov["Source"] == "Error", "DF"].iloc[0])
        rows.append(
            row(
                test="repeated-measures ANOVA",
                level="subject_means",
                variable=variable or dv,
                condition=condition,
                effect=str(r["Source"]),
                statistic=float(r["F"]),
                statistic_name="F",
                df1=float(df1),
                df2=float(df2),
                p=float(r["p_unc"]),
                effect_size=float(r["np2"]),
                effect_size_name="np2",
                n=nsub,
                p_gg=float(r.get("p_GG_corr", r["p_unc"])),
                eps=float(r.get("eps", np.nan)),
            )
        )
    return rows


def factorial_anova_rows(
    data: pd.DataFrame, dv: str, between: list[str] | str, variable: str | None = None, condition: str = ""
) -> list[dict]:
    """Factorial ANOVA (Type II SS; statsmodels OLS + anova_lm) on independent observations.

    Effects are named like pingouin ("tempo_ms", "tempo_ms * vision"); effect size
    partial η² = SS_effect / (SS_effect + SS_residual).
    """
    from statsmodels.stats.anova import anova_lm

    between = [between] if isinstance(between, str) else list(between)
    # category columns without C(): patsy then takes its fast path (codes, no per-row loop)
    d = data[[dv] + between].dropna().astype({b: "category" for b in between})
    fit = smf.ols(f"{dv} ~ " + " * ".join(between), data=d).fit()
    tab = anova_lm(fit, typ=2)
    ss_res, df2 = float(tab.loc["Residual", "sum_sq"]), float(tab.loc["Residual", "df"])
    rows = []
    for name, r in tab.iterrows():
        if name == "Residual":
            continue
        eff = re.sub(r"C\((\w+)\)", r"\1", str(name)).replace(":", " * ")
        rows.append(
            row(
                test="factorial ANOVA (cycles as observations)",
                level="pooled_cycles",
                variable=variable or dv,
                condition=condition,
                effect=eff,
                statistic=float(r["F"]),
                statistic_name="F",
                df1=float(r["df"]),
                df2=df2,
                p=float(r["PR(>F)"]),
                effect_size=float(r["sum_sq"]) / (float(r["sum_sq"]) + ss_res),
                effect_size_name="np2",
                n=len(d),
            )
        )
    return rows


def _anova_vars(cfg):
    return cfg["anova_variables"] if cfg["anova_variables"] is not None else cfg["variables"]


def anova_table(sel: pd.DataFrame, sm: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Two-way (tempo x vision) ANOVAs per variable at both levels.

    ``subject_means``: repeated-measures ANOVA (within: tempo, vision) on the
    subject cell means (pingouin.rm_anova); ``pooled_cycles``: the thesis's
    factorial ANOVA with every cycle an observation (pingouin.anova).  A factor
    with one level in the data (e.g. gaze variables, vision only) is dropped.
    """
    s = cfg["subject"]
    rows = []
    for var in _anova_vars(cfg):
        if var not in sel.columns:
            continue
        d = _finite(sel, var)
        if d.empty:
            continue
        fac = _factors(d, cfg)
        if not fac:
            continue
        m, dropped = complete_design(_finite(sm, var), s, fac)
        if m[s].nunique() >= 2:
            rows += rm_anova_rows(m, var, fac, s, condition=dropped_levels_note(fac[0], dropped))
        rows += factorial_anova_rows(d, var, fac)
    return frame(rows)


def tukey_rows(
    data: pd.DataFrame, dv: str, between: str, variable: str | None = None, effect: str = "", condition: str = ""
) -> list[dict]:
    """pingouin.pairwise_tukey (Tukey-Kramer HSD) as tidy rows.

    statistic = T = diff / se (pingouin); the studentised range q = T·√2 is the
    extra column ``q``; df2 = n - k; p = Tukey-adjusted p; effect size Hedges' g.
    """
    with _quiet_pingouin():
        tk = pg.pairwise_tukey(data=data, dv=dv, between=between, effsize="hedges")
    n = int(data[dv].notna().sum())
    k = int(data.loc[data[dv].notna(), between].nunique())
    rows = []
    for r in tk.to_dict("records"):
        rows.append(
            row(
                test="Tukey HSD",
                level="pooled_cycles",
                variable=variable or dv,
                condition=condition,
                effect=effect or between,
                statistic=float(r["T"]),
                statistic_name="t",
                df2=float(n - k),
                p=float(r["p_tukey"]),
                effect_size=float(r["hedges"]),
                effect_size_name="hedges_g",
                n=n,
                A=str(r["A"]),
                B=str(r["B"]),
                mean_A=float(r["mean_A"]),
                mean_B=float(r["mean_B"]),
                diff=float(r["diff"]),
                se=float(r["se"]),
                q=float(r["T"]) * np.sqrt(2),
            )
        )
    return rows


def posthoc_tukey_table(sel: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Tukey HSD on the pooled cycles (§8.2.3): main effect of tempo, and all tempo x vision cells.

    Cell labels are ``"<tempo>|<vision>"``; the column ``comparison`` says whether a
    cell pair differs in vision at one tempo (``"vision within tempo_ms=400"``),
    in tempo within one vision condition, or in both (``"other"``).
    """
    t, v = cfg["tempo"], cfg["vision"]
    rows = []
    for var in cfg["tukey_variables"]:
        if var not in sel.columns:
            continue
        d = _finite(sel, var)
        fac = _factors(d, cfg)
        if t in fac:
            rows += tukey_rows(d, var, t, effect=t)
        if len(fac) == 2:
            dd = d.assign(_cell=d[t].astype(str) + "|" + d[v].astype(str))
            for r in tukey_rows(dd, var, "_cell", effect=f"{t} * {v}"):
                (ta, va), (tb, vb) = r["A"].split("|"), r["B"].split("|")
                if ta == tb:
                    r["comparison"] = f"{v} within {t}={ta}"
                elif va == vb:
                    r["comparison"] = f"{t} within {v}={va}"
                else:
                    r["comparison"] = "other"
                r["condition"] = r["comparison"]
                rows.append(r)
    return frame(rows)


def _paired_family(
    m: pd.DataFrame, var: str, subject: str, factor: str, fixed: str | None, fixed_levels: list | None
) -> list[dict]:
    """Paired t tests (scipy.stats.ttest_rel) of every pair of ``factor`` levels, within each
    level of ``fixed`` (or on the subject marginal means over the other factor when
    ``fixed`` is None); Holm-adjusted (pingouin.multicomp) over the whole family."""
    out = []
    blocks = [(None, m)] if fixed is None else [(lv, m[m[fixed] == lv]) for lv in fixed_levels]
    for lv, g in blocks:
        w = g.groupby([subject, factor], observed=True)[var].mean().unstack(factor).dropna()
        levels = list(w.columns)
        for i in range(len(levels)):
            for j in range(i + 1, len(levels)):
                x, y = w[levels[i]].to_numpy(float), w[levels[j]].to_numpy(float)
                if len(x) < 2:
                    continue
                tt = sps.ttest_rel(x, y)
                out.append(
                    {
                        "fixed_level": lv,
                        "A": levels[i],
                        "B": levels[j],
                        "T": float(tt.statistic),
                        "dof": len(x) - 1,
                        "p_unc": float(tt.pvalue),
                        "hedges": float(pg.compute_effsize(x, y, paired=True, eftype="hedges")),
                        "mean_A": float(x.mean()),
                        "mean_B": float(y.mean()),
                    }
                )
    if out:
        ps = np.array([r["p_unc"] for r in out])
        ok = np.isfinite(ps)
        adj = np.full_like(ps, np.nan)
        if ok.any():
            adj[ok] = pg.multicomp(ps[ok], method="holm")[1]
        for r, pa in zip(out, adj, strict=True):
            r["p_holm"] = float(pa)
    return out


def posthoc_paired_table(sm: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Paired t tests on the subject means with Holm correction (subject-level post hoc).

    Families (each Holm-corrected as a whole, like pingouin.pairwise_tests):
    tempo pairs on the subject marginal means over vision; vision (one pair);
    vision within each tempo (one family over the tempi); tempo pairs within
    each vision condition (one family).  Only subjects with every cell are used.
    p = Holm-adjusted p; extra columns p_unc, A, B, mean_A, mean_B.  (scipy.stats.ttest_rel
    + pingouin.multicomp; checked against pingouin.pairwise_tests in the tests.)
    """
    s, t, v = cfg["subject"], cfg["tempo"], cfg["vision"]
    rows = []
    for var in cfg["variables"]:
        if var not in sm.columns:
            continue
        m = _finite(sm, var)
        fac = _factors(m, cfg) if not m.empty else []
        if not fac:
            continue
        m = complete_subjects(m, s, fac)
        if m[s].nunique() < 2:
            continue
        fams = [(f, None, f) for f in fac]
        if len(fac) == 2:
            fams += [(v, t, f"{v} within {t}"), (t, v, f"{t} within {v}")]
        for factor, fixed, effect in fams:
            levels = sorted(m[fixed].unique()) if fixed else None
            for r in _paired_family(m, var, s, factor, fixed, levels):
                cond = condition_label(**{fixed: _py(r["fixed_level"])}) if fixed else ""
                rows.append(
                    row(
                        test="paired t test (Holm)",
                        level="subject_means",
                        variable=var,
                        condition=cond,
                        effect=effect,
                        statistic=r["T"],
                        statistic_name="t",
                        df1=r["dof"],
                        p=r["p_holm"],
                        effect_size=r["hedges"],
                        effect_size_name="hedges_g",
                        n=r["dof"] + 1,
                        A=str(r["A"]),
                        B=str(r["B"]),
                        mean_A=r["mean_A"],
                        mean_B=r["mean_B"],
                        p_unc=r["p_unc"],
                    )
                )
    return frame(rows)


def _py(x):
    return int(x) if isinstance(x, (np.integer, int)) else x


# ----------------------------------------------------------------------------- variances


def f_ratio_test(x_without: np.ndarray, x_with: np.ndarray) -> dict[str, float]:
    """Variance ratio F = s²_without / s²_with with df (n_wo - 1, n_w - 1) and scipy.stats.f p-values.

    ``p`` is two-sided (2·min(sf, cdf)); ``p_greater`` is one-sided (ratio > 1).
    """
    a, b = np.asarray(x_without, float), np.asarray(x_with, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    F = a.var(ddof=1) / b.var(ddof=1)
    d1, d2 = a.size - 1, b.size - 1
    sf, cdf = sps.f.sf(F, d1, d2), sps.f.cdf(F, d1, d2)
    return {
        "F": float(F),
        "df1": d1,
        "df2": d2,
        "p": float(min(1.0, 2 * min(sf, cdf))),
        "p_greater": float(sf),
        "n": a.size + b.size,
        "var_without": float(a.var(ddof=1)),
        "var_with": float(b.var(ddof=1)),
    }


def f_ratio_table(sel: pd.DataFrame, cfg: dict[str, Any], variable: str | None = None) -> pd.DataFrame:
    """Table 8.3's F-ratio per tempo: variance without / with vision of the mid-flight energy.

    ``pooled_cycles``: the thesis's ratio over all cycles (F test, scipy.stats.f).
    ``subject_means``: per-subject ratios; one-sample t test of log(ratio) against
    0 across subjects; effect_size = geometric-mean ratio.
    """
    var = variable or cfg["energy_variable"]
    s, t, v = cfg["subject"], cfg["tempo"], cfg["vision"]
    lw, lwo = cfg["vision_levels"]
    d = _finite(sel, var)
    rows = []
    for tempo, g in d.groupby(t, sort=True, observed=True):
        a, b = g.loc[g[v] == lwo, var].to_numpy(float), g.loc[g[v] == lw, var].to_numpy(float)
        if min(a.size, b.size) < cfg["min_n"]:
            continue
        f = f_ratio_test(a, b)
        rows.append(
            row(
                test="F-ratio of variances",
                level="pooled_cycles",
                variable=var,
                condition=condition_label(**{t: int(tempo)}),
                effect=f"{v}: {lwo} / {lw}",
                statistic=f["F"],
                statistic_name="F",
                df1=f["df1"],
                df2=f["df2"],
                p=f["p"],
                effect_size=f["F"],
                effect_size_name="variance_ratio",
                n=f["n"],
                p_greater=f["p_greater"],
                var_without=f["var_without"],
                var_with=f["var_with"],
                **{t: int(tempo)},
            )
        )
        logs = []
        for _, gs in g.groupby(s, sort=True, observed=True):
            a, b = gs.loc[gs[v] == lwo, var].to_numpy(float), gs.loc[gs[v] == lw, var].to_numpy(float)
            if min(a.size, b.size) >= cfg["min_n"]:
                logs.append(np.log(a.var(ddof=1) / b.var(ddof=1)))
        if len(logs) >= 2:
            tt = sps.ttest_1samp(logs, 0.0)
            rows.append(
                row(
                    test="per-subject variance ratios, t test of log ratio",
                    level="subject_means",
                    variable=var,
                    condition=condition_label(**{t: int(tempo)}),
                    effect=f"{v}: {lwo} / {lw}",
                    statistic=float(tt.statistic),
                    statistic_name="t",
                    df1=len(logs) - 1,
                    p=float(tt.pvalue),
                    effect_size=float(np.exp(np.mean(logs))),
                    effect_size_name="variance_ratio",
                    n=len(logs),
                    **{t: int(tempo)},
                )
            )
    return frame(rows)


# ----------------------------------------------------------------------------- per subject


def oneway_anova(data: pd.DataFrame, dv: str, between: str) -> dict[str, float]:
    """One-way between-groups ANOVA (pingouin.anova): F, df1, df2, p, η² (= partial η² one-way)."""
    with _quiet_pingouin():
        aov = pg.anova(data=data, dv=dv, between=between, detailed=True, effsize="np2")
    r = aov.iloc[0]
    return {
        "F": float(r["F"]),
        "df1": float(r["DF"]),
        "df2": float(aov.iloc[1]["DF"]),
        "p": float(r["p_unc"]),
        "eta2": float(r["np2"]),
    }


def per_subject_sync_anova(sel: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """One-way ANOVA of the sync index on tempo, per subject and vision condition (thesis §8.3.2:
    "the average synchronization index statistically decreased with the tempo for all nine subjects").

    Cycles are the observations.  Extra columns: trend_slope (OLS slope of the
    sync index on tempo, per 100 ms; negative = decreases with slower tempo),
    spearman_rho, mean_fastest, mean_slowest, decreases (p < alpha and slope < 0).
    """
    s, t, v = cfg["subject"], cfg["tempo"], cfg["vision"]
    var = cfg["mode_variable"]
    d = _finite(sel, var)
    rows = []
    for (sub, vis), g in d.groupby([s, v], sort=True, observed=True):
        g = g.groupby(t).filter(lambda x: len(x) >= cfg["min_n"])
        if g[t].nunique() < 2:
            continue
        a = oneway_anova(g, var, t)
        slope = float(sps.linregress(g[t].to_numpy(float) / 100.0, g[var].to_numpy(float)).slope)
        rho = float(sps.spearmanr(g[t], g[var]).statistic)
        means = g.groupby(t)[var].mean()
        rows.append(
            row(
                test="one-way ANOVA (cycles as observations)",
                level="pooled_cycles",
                variable=var,
                condition=condition_label(**{s: sub, v: vis}),
                effect=t,
                statistic=a["F"],
                statistic_name="F",
                df1=a["df1"],
                df2=a["df2"],
                p=a["p"],
                effect_size=a["eta2"],
                effect_size_name="eta2",
                n=len(g),
                **{s: sub, v: vis},
                trend_slope=slope,
                spearman_rho=rho,
                mean_fastest=float(means.iloc[0]),
                mean_slowest=float(means.iloc[-1]),
                decreases=bool(a["p"] < cfg["alpha"] and slope < 0),
            )
        )
    return frame(rows)


# ----------------------------------------------------------------------------- Friedman


def friedman_table(sm: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Friedman tests on the subject means (pingouin.friedman), both directions like the
    Kruskal-Wallis tests: tempo within each vision condition, vision within each tempo.

    Effect size Kendall's W.  With two levels (vision) Friedman's test is the sign test.
    """
    s = cfg["subject"]

    def run(g, var, factor):
        if g[factor].nunique() < 2:
            return None
        g = complete_subjects(g, s, [factor])
        if g[s].nunique() < 2:
            return None
        with _quiet_pingouin():
            r = pg.friedman(data=g, dv=var, within=factor, subject=s).iloc[0]
        return dict(
            statistic=float(r["Q"]),
            statistic_name="chi2",
            df1=float(r["ddof1"]),
            p=float(r["p_unc"]),
            effect_size=float(r["W"]),
            effect_size_name="kendall_w",
            n=int(g[s].nunique()),
        )

    return _rank_test_table(sm, cfg, "Friedman", "subject_means", run)


# ----------------------------------------------------------------------------- mixed models


def _wald(b: np.ndarray, V: np.ndarray, L: np.ndarray) -> tuple[float, int, float]:
    Lb = L @ b
    W = float(Lb @ np.linalg.solve(L @ V @ L.T, Lb))
    df = int(np.linalg.matrix_rank(L))
    return W, df, float(sps.chi2.sf(W, df))


def mixed_model_rows(
    data: pd.DataFrame,
    dv: str,
    factors: list[str],
    subject: str,
    vision: str | None = None,
    vision_levels: list[str] | None = None,
) -> list[dict]:
    """Linear mixed model ``dv ~ C(f1, Sum) * C(f2, Sum)`` with a random intercept per subject
    (statsmodels MixedLM, REML).

    One row per model term: Wald χ² test of the term's coefficients (sum-to-zero
    coding, so main effects are averaged over the other factor, like a Type III
    ANOVA; df = number of coefficients).  When ``vision`` is a factor, one row
    per level of the other factor with the simple effect ``without - with``
    (difference of the two fitted cell means; estimate, se, z test).  Extra
    columns: estimate, se, converged, subject_var, resid_var, n_subjects.
    """
    import patsy

    d = data[[dv, subject] + factors].dropna().copy()
    order = {}
    for f in factors:
        lv = list(vision_levels) if f == vision and vision_levels else sorted(d[f].unique())
        lv = [x for x in lv if x in set(d[f])]
        order[f] = lv
        d[f] = pd.Categorical(d[f].to_numpy(), categories=lv)
    rhs = " * ".join(f"C({f}, Sum)" for f in factors)
    model = smf.mixedlm(f"{dv} ~ {rhs}", data=d, groups=d[subject].to_numpy())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = model.fit(reml=True, method=["lbfgs", "powell"])
    names = list(fit.fe_params.index)
    b = fit.fe_params.to_numpy(float)
    V = fit.cov_params().loc[names, names].to_numpy(float)
    info = model.data.orig_exog.design_info
    rows = []
    n, nsub = len(d), d[subject].nunique()
    common = dict(
        converged=bool(fit.converged),
        subject_var=float(fit.cov_re.iloc[0, 0]),
        resid_var=float(fit.scale),
        n_subjects=nsub,
    )
    for term, sl in info.term_name_slices.items():
        if term == "Intercept":
            continue
        L = np.zeros((sl.stop - sl.start, len(b)))
        L[np.arange(sl.stop - sl.start), np.arange(sl.start, sl.stop)] = 1.0
        W, df, p = _wald(b, V, L)
        eff = re.sub(r"C\((\w+), Sum\)", r"\1", term).replace(":", " * ")
        rows.append(
            row(
                test="linear mixed model (subject random intercept), Wald χ²",
                level="mixed_model",
                variable=dv,
                effect=eff,
                statistic=W,
                statistic_name="chi2",
                df1=df,
                p=p,
                n=n,
                **common,
            )
        )
    if vision in factors and vision_levels and len(order[vision]) == 2:
        other = [f for f in factors if f != vision]
        levels = order[other[0]] if other else [None]
        for lvl in levels:
            cells = pd.DataFrame({vision: pd.Categorical(order[vision], categories=order[vision])})
            if other:
                cells[other[0]] = pd.Categorical([lvl, lvl], categories=order[other[0]])
            X = np.asarray(patsy.build_design_matrices([info], cells)[0])
            L = X[1] - X[0]
            est = float(L @ b)
            se = float(np.sqrt(L @ V @ L))
            z = est / se
            rows.append(
                row(
                    test="linear mixed model (subject random intercept), simple effect z",
                    level="mixed_model",
                    variable=dv,
                    condition=condition_label(**({other[0]: _py(lvl)} if other else {})),
                    effect=f"{vision}: {order[vision][1]} - {order[vision][0]}",
                    statistic=z,
                    statistic_name="z",
                    p=float(2 * sps.norm.sf(abs(z))),
                    n=n,
                    estimate=est,
                    se=se,
                    **common,
                )
            )
    return rows


def mixed_models_table(sel: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Cycle-level LMMs (tempo x vision fixed, subject random intercept) for cfg mixed_model_variables."""
    s, v = cfg["subject"], cfg["vision"]
    rows = []
    for var in cfg["mixed_model_variables"]:
        if var not in sel.columns:
            continue
        d = _finite(sel, var)
        fac = _factors(d, cfg)
        if not fac or d[s].nunique() < 2:
            continue
        rows += mixed_model_rows(d, var, fac, s, vision=v if v in fac else None, vision_levels=cfg["vision_levels"])
    return frame(rows)
