"""``run_all_stats``: every study-level result of SPEC §5 as named tidy tables."""

from __future__ import annotations

import time
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import pandas as pd

from .database import check_cycles, condition_means, database_counts, exclusion_reasons, selected_cycles, subject_means
from .energy import energy_loop, homogeneity_of_slopes, normalised_energy_loop
from .modes import modes_table
from .tests_anova import (
    anova_table,
    f_ratio_table,
    friedman_table,
    kruskal_wallis_table,
    lilliefors_table,
    mixed_models_table,
    per_subject_sync_anova,
    posthoc_paired_table,
    posthoc_tukey_table,
)
from .tidy import frame, make_config, row

#: names of the tables returned by run_all_stats (written as stats/<name>.csv)
TABLE_NAMES = [
    "database_counts",
    "exclusion_reasons",
    "energy_loop",
    "homogeneity_of_slopes",
    "lilliefors",
    "kruskal_wallis",
    "rm_anova",
    "posthoc_tukey",
    "posthoc_paired_holm",
    "f_ratio",
    "per_subject_sync_anova",
    "friedman",
    "mixed_models",
    "condition_means",
    "modes",
]


#: numerical failures that make a test impossible on the data at hand (not a defect of the code)
NOT_COMPUTABLE = (np.linalg.LinAlgError, ZeroDivisionError, FloatingPointError)


def not_computable(name: str, exc: BaseException, sel: pd.DataFrame, cfg: Mapping[str, Any]) -> pd.DataFrame:
    """A one-row tidy table saying that the test ``name`` could not be computed on this study, and why.

    Parameters
    ----------
    name : str
        The table (test) name.
    exc : Exception
        The numerical failure.
    sel : DataFrame
        The selected cycles (their subject count is reported in ``n``).
    cfg : mapping
        The statistics configuration (its ``subject`` column name).

    Returns
    -------
    DataFrame
        :data:`tidy.TIDY_COLUMNS` plus ``note`` (``"not computable: …"``); numbers NaN.
    """
    n_sub = int(sel[cfg["subject"]].nunique()) if cfg["subject"] in sel.columns else 0
    note = f"not computable on this study ({n_sub} subjects): {type(exc).__name__}: {exc}"
    return frame([row(test=name.replace("_", " "), n=float(n_sub), note=note)])


def run_all_stats(
    cycles: pd.DataFrame,
    config: Mapping[str, Any] | None = None,
    timings: dict[str, float] | None = None,
    tables: Iterable[str] | None = None,
) -> dict[str, pd.DataFrame]:
    """All statistics of the study from the cycle table (SPEC §4.7; the selected rows are used).

    ``config`` overrides :data:`tidy.DEFAULT_CONFIG` (unknown keys raise).  Returns
    {name: DataFrame} for :data:`TABLE_NAMES`.  ``rm_anova`` holds both the
    repeated-measures ANOVA on subject means (level ``subject_means``) and the
    thesis's factorial ANOVA on pooled cycles (level ``pooled_cycles``).  When
    ``timings`` is a dict it receives the seconds spent per table.  ``tables``
    (names of :data:`TABLE_NAMES`) computes only those: each table depends on the
    cycles and the configuration alone, so it is the same as in the full run.
    """
    wanted = set(TABLE_NAMES if tables is None else tables)
    unknown = sorted(wanted - set(TABLE_NAMES))
    if unknown:
        raise ValueError(f"run_all_stats: unknown table(s) {unknown}; tables are {TABLE_NAMES}")
    cfg = make_config(config)
    check_cycles(cycles, cfg)
    sel = selected_cycles(cycles, cfg)
    if sel.empty:
        raise ValueError("run_all_stats: the cycle table has no selected cycles")
    variables = [v for v in cfg["variables"] if v in sel.columns]
    cfg["variables"] = variables
    sm = subject_means(sel, variables, cfg)
    out: dict[str, pd.DataFrame] = {}
    clock = time.perf_counter

    def put(name, fn, *args):
        if name not in wanted:
            return
        t0 = clock()
        try:
            out[name] = fn(*args)
        except NOT_COMPUTABLE as exc:  # e.g. a singular covariance with too few subjects (a pilot study)
            out[name] = not_computable(name, exc, sel, cfg)
        if timings is not None:
            timings[name] = clock() - t0

    put("database_counts", database_counts, cycles, cfg)
    put("exclusion_reasons", exclusion_reasons, cycles, cfg)
    loop = normalised_energy_loop(sel, cfg) if wanted & {"energy_loop", "homogeneity_of_slopes"} else None
    put("energy_loop", energy_loop, loop, cfg)
    put("homogeneity_of_slopes", homogeneity_of_slopes, loop, cfg)
    put("lilliefors", lilliefors_table, sel, cfg)
    put("kruskal_wallis", kruskal_wallis_table, sel, cfg)
    put("rm_anova", anova_table, sel, sm, cfg)
    put("posthoc_tukey", posthoc_tukey_table, sel, cfg)
    put("posthoc_paired_holm", posthoc_paired_table, sm, cfg)
    put("f_ratio", f_ratio_table, sel, cfg)
    put("per_subject_sync_anova", per_subject_sync_anova, sel, cfg)
    put("friedman", friedman_table, sm, cfg)
    put("mixed_models", mixed_models_table, sel, cfg)
    put("condition_means", condition_means, sel, cfg)
    put("modes", modes_table, sel, cfg)
    return out
