"""The cycle database (SPEC §4.7-4.8): selection, counts, exclusion reasons, means.

The database of the thesis (§8.2.2) is the set of *selected* cycles of every
recording (31,997 pairs of flights and impacts in the thesis).  Everything
downstream uses ``selected`` rows only.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from scipy import stats as sps

from ..cycles import CYCLE_COLUMNS

#: the columns a cycle database must have: the cycle table (docs/outputs.md)
REQUIRED_COLUMNS = list(CYCLE_COLUMNS)


def check_cycles(cycles: pd.DataFrame, cfg: dict[str, Any]) -> None:
    """ValueError naming the problem when the cycle table cannot be analysed."""
    if not isinstance(cycles, pd.DataFrame):
        raise ValueError(f"cycles must be a pandas DataFrame, got {type(cycles).__name__}")
    need = {cfg["subject"], cfg["tempo"], cfg["vision"], "selected"}
    missing = sorted(need - set(cycles.columns))
    if missing:
        raise ValueError(f"cycle table lacks column(s) {missing} (docs/outputs.md, cycles.parquet)")
    if cycles["selected"].isna().any():
        raise ValueError("column 'selected' has missing values; it must be boolean (docs/outputs.md, cycles.parquet)")
    bad = set(cycles[cfg["vision"]].dropna().astype(str).unique()) - set(cfg["vision_levels"])
    if bad:
        raise ValueError(f"column {cfg['vision']!r} holds {sorted(bad)}; expected {cfg['vision_levels']}")


def _numbers_as_numbers(df: pd.DataFrame, keep: set) -> pd.DataFrame:
    """Columns of dtype object whose every value is a number (a table concatenated with an empty
    one, or read as text) as numeric columns; text columns and those in ``keep`` are left as
    they are. Lossless: a column with any non-numeric value is not touched."""
    for col in df.columns:
        if col in keep or not pd.api.types.is_object_dtype(df[col]):
            continue
        present = df[col].notna()
        if df[col][present].map(lambda x: isinstance(x, bool)).any():
            continue
        conv = pd.to_numeric(df[col], errors="coerce")
        if int(conv.notna().sum()) == int(present.sum()):
            df[col] = conv.astype(float)
    return df


def selected_cycles(cycles: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """The selected rows, with subject as str, tempo as int and vision as str (a new frame);
    numeric columns held as text (dtype object) become numeric."""
    sel = cycles.loc[cycles["selected"].astype(bool)].copy()
    sel = _numbers_as_numbers(sel, {cfg["subject"], cfg["tempo"], cfg["vision"], "selected", "session"})
    sel[cfg["subject"]] = sel[cfg["subject"]].astype(str)
    sel[cfg["tempo"]] = sel[cfg["tempo"]].astype(int)
    sel[cfg["vision"]] = sel[cfg["vision"]].astype(str)
    return sel.reset_index(drop=True)


def database_counts(cycles: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Cycles per subject x tempo x vision: n_total, n_selected, n_excluded, fraction selected.

    Columns: subject, tempo_ms, vision, n_recordings, n_total, n_selected, n_excluded,
    selected_frac.  The grand total is ``n_selected.sum()`` (thesis: 31,997).
    """
    s, t, v = cfg["subject"], cfg["tempo"], cfg["vision"]
    df = cycles[[c for c in (s, t, v, "session", "run", "selected") if c in cycles.columns]].copy()
    df[s] = df[s].astype(str)
    df["selected"] = df["selected"].astype(bool)
    keys = [s, t, v]
    g = df.groupby(keys, sort=True, observed=True)
    out = g["selected"].agg(n_total="size", n_selected="sum").reset_index()
    if {"session", "run"} <= set(df.columns):
        rec = g[["session", "run"]].apply(lambda x: len(x.drop_duplicates())).rename("n_recordings")
        out = out.merge(rec.reset_index(), on=keys)
    out["n_selected"] = out["n_selected"].astype(int)
    out["n_excluded"] = out["n_total"] - out["n_selected"]
    out["selected_frac"] = out["n_selected"] / out["n_total"]
    cols = (
        keys
        + [c for c in ("n_recordings",) if c in out.columns]
        + ["n_total", "n_selected", "n_excluded", "selected_frac"]
    )
    return out[cols]


def exclusion_reasons(cycles: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Counts of the exclusion reasons of the non-selected rows, per tempo x vision and overall.

    A row excluded for several reasons (``"a; b"``) counts once for each reason.
    Columns: reason, tempo_ms, vision, n, frac_of_excluded (within tempo x vision).
    Rows with tempo_ms/vision empty ("all") give the study totals.
    """
    t, v = cfg["tempo"], cfg["vision"]
    ex = cycles.loc[~cycles["selected"].astype(bool), [t, v, "exclusion_reason"]].copy()
    ex["exclusion_reason"] = ex["exclusion_reason"].fillna("").astype(str)
    ex["reason"] = ex["exclusion_reason"].str.split(";")
    ex = ex.explode("reason")
    ex["reason"] = ex["reason"].astype(str).str.strip().replace("", "(unspecified)")
    cols = ["reason", t, v, "n", "frac_of_excluded"]
    if ex.empty:
        return pd.DataFrame({c: pd.Series(dtype=float if c in ("n", "frac_of_excluded") else object) for c in cols})
    per = ex.groupby([t, v, "reason"], observed=True).size().rename("n").reset_index()
    n_ex = cycles.loc[~cycles["selected"].astype(bool)].groupby([t, v], observed=True).size()
    per["frac_of_excluded"] = per["n"] / n_ex.reindex(pd.MultiIndex.from_frame(per[[t, v]])).to_numpy()
    tot = ex.groupby("reason").size().rename("n").reset_index()
    tot["frac_of_excluded"] = tot["n"] / int((~cycles["selected"].astype(bool)).sum())
    tot[t] = "all"
    tot[v] = "all"
    per[t] = per[t].astype(str)
    out = pd.concat([per, tot], ignore_index=True)[cols]
    return out.sort_values(["reason", t, v], kind="stable").reset_index(drop=True)


def subject_means(sel: pd.DataFrame, variables: list[str], cfg: dict[str, Any]) -> pd.DataFrame:
    """Mean of each variable per subject x tempo x vision (long: one row per cell, columns = variables + n)."""
    s, t, v = cfg["subject"], cfg["tempo"], cfg["vision"]
    g = sel.groupby([s, t, v], sort=True, observed=True)
    m = g[variables].mean()
    m["n_cycles"] = g.size()
    return m.reset_index()


def mean_ci(x: np.ndarray, level: float) -> tuple[float, float, float, float, int]:
    """Mean, SD, and the t-based CI of the mean: (mean, sd, lo, hi, n) over finite values."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    n = x.size
    if n == 0:
        return (np.nan, np.nan, np.nan, np.nan, 0)
    m = float(x.mean())
    if n < 2:
        return (m, np.nan, np.nan, np.nan, n)
    sd = float(x.std(ddof=1))
    h = float(sps.t.ppf(0.5 + level / 2, n - 1)) * sd / np.sqrt(n)
    return (m, sd, m - h, m + h, n)


def condition_means(sel: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """Mean +/- CI (cfg ci_level, t-based) per variable x tempo x vision, at two levels.

    ``pooled_cycles``: over the cycles (Figs 8.4, 8.6, 8.7 of the thesis);
    ``subject_means``: over the subject cell means (n = subjects).
    Columns: variable, tempo_ms, vision, level, mean, sd, ci_low, ci_high, ci_level, n.
    """
    _s, t, v = cfg["subject"], cfg["tempo"], cfg["vision"]
    variables = [x for x in cfg["variables"] if x in sel.columns]
    sm = subject_means(sel, variables, cfg)
    rows = []
    lev = cfg["ci_level"]
    for (tempo, vis), g in sel.groupby([t, v], sort=True, observed=True):
        gs = sm[(sm[t] == tempo) & (sm[v] == vis)]
        for var in variables:
            for level, data in (("pooled_cycles", g[var]), ("subject_means", gs[var])):
                m, sd, lo, hi, n = mean_ci(data.to_numpy(float), lev)
                if n == 0:
                    continue
                rows.append(
                    {
                        "variable": var,
                        t: int(tempo),
                        v: vis,
                        "level": level,
                        "mean": m,
                        "sd": sd,
                        "ci_low": lo,
                        "ci_high": hi,
                        "ci_level": lev,
                        "n": n,
                    }
                )
    return pd.DataFrame(rows, columns=["variable", t, v, "level", "mean", "sd", "ci_low", "ci_high", "ci_level", "n"])
