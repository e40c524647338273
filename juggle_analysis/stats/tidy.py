"""Tidy result tables and the configuration of the study-level statistics.

Every statistical result is a row of a tidy table with at least the columns
:data:`TIDY_COLUMNS` (``docs/design.md``, "Derivatives"): one row per effect
or comparison.  ``level`` says on what the test was run:

* ``pooled_cycles`` -- every selected cycle is one observation (what the
  thesis ran in Statistica, §8.2.3; it ignores that cycles are nested in
  subjects, so its p-values are anti-conservative);
* ``subject_means`` -- one value per subject and condition (the cell mean of
  the subject's cycles), the repeated-measures analysis;
* ``mixed_model`` -- cycle-level data with a subject random intercept.

Unused string cells are ``""``, unused numeric cells NaN.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import pandas as pd

from ..config import StatsConfig

TIDY_COLUMNS = [
    "test",
    "level",
    "variable",
    "condition",
    "effect",
    "statistic",
    "statistic_name",
    "df1",
    "df2",
    "p",
    "effect_size",
    "effect_size_name",
    "n",
]
_STR_COLS = {"test", "level", "variable", "condition", "effect", "statistic_name", "effect_size_name"}
_NUM_COLS = [c for c in TIDY_COLUMNS if c not in _STR_COLS]

LEVELS = ("pooled_cycles", "subject_means", "mixed_model")

#: variables analysed by default (cycle-table columns, SPEC §4.7)
DEFAULT_VARIABLES = [
    "flight_time_s",
    "theta_impact_deg",
    "r_impact_m",
    "sync_index",
    "activity_period_pct",
    "arm_sq_velocity_dps2",
    "arm_velocity_impact_dps",
    "arm_acceleration_impact_dps2",
    "energy_midflight_m2s2",
    "gaze_error_lt5_frac",
    "pursuit_gain_mid",
]

DEFAULT_CONFIG: dict[str, Any] = {
    # cycle-table column names of the design
    "subject": "subject",
    "tempo": "tempo_ms",
    "vision": "vision",
    "vision_levels": ["with", "without"],  # order: reference first
    "variables": DEFAULT_VARIABLES,
    # variables tested with the parametric factorial / RM ANOVAs (the others are
    # tested non-parametrically only).  None = every variable.
    "anova_variables": None,
    # energy loop (SPEC §5, Fig. 8.5)
    "energy_variable": "energy_midflight_m2s2",
    "velocity_variable": "arm_velocity_impact_dps",
    # behaviour modes (Table 8.2)
    "mode_variable": "sync_index",
    "mode_vision": "with",
    # the configurable settings (alpha, ci_level, normalise_by, the mode thresholds, the post hoc and
    # mixed-model variables, lilliefors_pvalmethod, min_n): their defaults and docs are StatsConfig's
    **dataclasses.asdict(StatsConfig()),
}


def make_config(config: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """DEFAULT_CONFIG updated by ``config``; unknown keys raise ValueError."""
    cfg = copy.deepcopy(DEFAULT_CONFIG)
    if config:
        unknown = set(config) - set(cfg)
        if unknown:
            raise ValueError(f"unknown stats config key(s): {sorted(unknown)}; known: {sorted(cfg)}")
        cfg.update(copy.deepcopy(dict(config)))
    if not 0 < cfg["ci_level"] < 1:
        raise ValueError(f"ci_level must be in (0, 1), got {cfg['ci_level']}")
    if not cfg["decoupled_threshold"] < cfg["sync_threshold"]:
        raise ValueError("decoupled_threshold must be below sync_threshold")
    if len(cfg["vision_levels"]) != 2:
        raise ValueError("vision_levels must hold exactly two levels (with, without)")
    return cfg


def row(**kw: Any) -> dict[str, Any]:
    """One tidy row: the TIDY_COLUMNS filled with "" / NaN, then ``kw`` (extra keys kept)."""
    out: dict[str, Any] = {c: ("" if c in _STR_COLS else np.nan) for c in TIDY_COLUMNS}
    out.update(kw)
    return out


def frame(rows: Iterable[Mapping[str, Any]], extra: list[str] | None = None) -> pd.DataFrame:
    """Tidy DataFrame from rows; TIDY_COLUMNS first, then extra columns in first-seen order."""
    rows = list(rows)
    cols = list(TIDY_COLUMNS)
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    for k in extra or []:
        if k not in cols:
            cols.append(k)
    df = pd.DataFrame(rows, columns=cols)
    for c in _NUM_COLS:
        df[c] = pd.to_numeric(df[c], errors="coerce").astype(float)
    for c in _STR_COLS:
        df[c] = df[c].fillna("").astype(str)
    return df


def condition_label(**levels: Any) -> str:
    """``condition`` cell, e.g. ``"tempo_ms=400, vision=with"`` (None values skipped)."""
    return ", ".join(f"{k}={v}" for k, v in levels.items() if v is not None)


# ----------------------------------------------------------------------------- words

_STAT_SYMBOL = {
    "F": "F",
    "H": "H",
    "chi2": "χ²",
    "Q": "χ²",
    "t": "t",
    "W": "W",
    "D": "D",
    "slope": "b",
    "r": "r",
    "z": "z",
    "T": "t",
    "ratio": "F",
}
_ES_SYMBOL = {
    "np2": "η²p",
    "partial_eta2": "η²p",
    "eta2": "η²",
    "ng2": "η²G",
    "kendall_w": "W",
    "epsilon2": "ε²",
    "hedges_g": "g",
    "cohen_d": "d",
    "r": "r",
    "r2": "R²",
    "variance_ratio": "F-ratio",
    "rank_biserial": "r_rb",
}


def format_p(p: float) -> str:
    """APA-style p: "p < 0.001", else "p = 0.012"."""
    if p is None or not np.isfinite(p):
        return "p = n/a"
    if p < 0.001:
        return "p < 0.001"
    return f"p = {p:.3f}"


def _num(x: float) -> str:
    if x is None or not np.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    mag = abs(x)
    if mag >= 1000 or mag < 0.01:
        return f"{x:.3g}"
    if mag >= 100:
        return f"{x:.1f}"
    return f"{x:.3g}" if mag < 1 else f"{x:.2f}"


def _df(x: float) -> str:
    if x is None or not np.isfinite(x):
        return ""
    return str(int(round(x))) if abs(x - round(x)) < 1e-9 else f"{x:.1f}"


def describe(r: Mapping[str, Any] | pd.Series) -> str:  # noqa: C901
    """A tidy result row in words, e.g. ``"tempo_ms: F(3, 24) = 12.30, p < 0.001, η²p = 0.61"``.

    The label is the ``effect`` with the ``condition`` in parentheses (or
    ``"A vs B (condition)"`` for a pairwise comparison); the statistic symbol
    comes from ``statistic_name``; degrees of freedom are shown when present.
    """
    get = (lambda k: r.get(k, None)) if isinstance(r, Mapping) else (lambda k: r[k] if k in r.index else None)

    def s(k):
        x = get(k)
        return x if isinstance(x, str) and x else ""

    def finite(k):
        x = get(k)
        return isinstance(x, (int, float, np.number)) and np.isfinite(x)

    def where(keys=("subject", "tempo_ms", "vision")):
        lv = {}
        for k in keys:
            x = get(k)
            if x is None or (isinstance(x, float) and np.isnan(x)) or (isinstance(x, str) and not x.strip()):
                continue
            try:  # 400.0 or "400.0" -> 400
                lv[k] = int(float(x)) if k != "subject" and float(x).is_integer() else x
            except (TypeError, ValueError):
                lv[k] = x
        return condition_label(**lv)

    if not s("statistic_name") and finite("n_selected") and finite("n_total"):
        # a database_counts row
        n_sel, n_tot = int(get("n_selected")), int(get("n_total"))
        pct = f" ({100 * n_sel / n_tot:.1f} %)" if n_tot else ""
        n_rec = int(get("n_recordings")) if finite("n_recordings") else None
        rec = f", {n_rec} recording{'s' if n_rec != 1 else ''}" if n_rec is not None else ""
        return f"{where()}: {n_sel} of {n_tot} cycles selected{pct}{rec}"
    if not s("statistic_name") and s("reason") and finite("n"):
        # an exclusion_reasons row
        frac = f" ({100 * float(get('frac_of_excluded')):.1f} % of the excluded)" if finite("frac_of_excluded") else ""
        n = int(get("n"))
        return f"{s('reason')} ({where()}): {n} cycle{'s' if n != 1 else ''}{frac}"
    if not s("statistic_name") and finite("mean"):
        # a descriptive row (condition_means): "variable (tempo_ms=400, vision=with): mean = …, 95 % CI […]"
        cond = s("condition") or where(("tempo_ms", "vision"))
        label = s("variable") + (f" ({cond})" if cond else "")
        parts = [f"mean = {_num(float(get('mean')))}"]
        if finite("ci_low") and finite("ci_high"):
            lev = f"{100 * float(get('ci_level')):.0f} % " if finite("ci_level") else ""
            parts.append(f"{lev}CI [{_num(float(get('ci_low')))}, {_num(float(get('ci_high')))}]")
        if finite("n"):
            parts.append(f"n = {int(get('n'))}")
        return f"{label}: " + ", ".join(parts) if label else ", ".join(parts)

    if s("A") and s("B"):  # a pairwise comparison
        label = f"{s('A')} vs {s('B')}"
        if s("condition") and s("condition") not in label:
            label += f" ({s('condition')})"
    else:
        label = s("effect") or s("condition") or s("variable") or s("test")
        if s("effect") and s("condition"):
            label += f" ({s('condition')})"
    sname = s("statistic_name")
    sym = _STAT_SYMBOL.get(sname, sname or "stat")
    df1, df2 = get("df1"), get("df2")
    dfs = [d for d in (df1, df2) if d is not None and isinstance(d, (int, float)) and np.isfinite(d)]
    if sname in ("slope", "mean", "n"):  # descriptive statistics: no degrees of freedom shown
        dfs = []
    dft = f"({', '.join(_df(d) for d in dfs)})" if dfs else ""
    parts = [f"{sym}{dft} = {_num(float(get('statistic')))}" if get("statistic") is not None else sym]
    p = get("p")
    if p is not None and isinstance(p, (int, float)) and not math.isnan(p):
        parts.append(format_p(float(p)))
    es, esn = get("effect_size"), get("effect_size_name")
    if es is not None and isinstance(es, (int, float)) and np.isfinite(es) and esn:
        parts.append(f"{_ES_SYMBOL.get(esn, esn)} = {_num(float(es))}")
    n = get("n")
    if n is not None and isinstance(n, (int, float)) and np.isfinite(n):
        parts.append(f"n = {int(n)}")
    return f"{label}: " + ", ".join(parts) if label else ", ".join(parts)
