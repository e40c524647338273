"""Behaviour modes (thesis §8.3.2, Table 8.2; SPEC §5).

Per subject x tempo (with vision by default): synchronised if the subject's mean
sync index over the selected cycles is >= ``sync_threshold`` (0.7), decoupled
if <= ``decoupled_threshold`` (0.3), else intermediate.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from .tidy import condition_label, frame, row

MODES = ("synchronised", "intermediate", "decoupled")


def classify(mean_sync: float, sync_threshold: float = 0.7, decoupled_threshold: float = 0.3) -> str:
    """Mode of one mean sync index (thresholds inclusive)."""
    if not np.isfinite(mean_sync):
        raise ValueError("classify: mean sync index is not finite")
    if mean_sync >= sync_threshold:
        return "synchronised"
    if mean_sync <= decoupled_threshold:
        return "decoupled"
    return "intermediate"


def modes_table(sel: pd.DataFrame, cfg: dict[str, Any]) -> pd.DataFrame:
    """One tidy row per subject x tempo: statistic = mean sync index, extra column ``mode``.

    Also columns subject, tempo_ms, vision, sd, n.
    """
    s, t, v = cfg["subject"], cfg["tempo"], cfg["vision"]
    var = cfg["mode_variable"]
    d = sel[(sel[v] == cfg["mode_vision"]) & np.isfinite(sel[var].to_numpy(float))]
    rows = []
    for (sub, tempo), g in d.groupby([s, t], sort=True, observed=True):
        m = float(g[var].mean())
        rows.append(
            row(
                test="behaviour mode (mean sync index)",
                level="subject_means",
                variable=var,
                condition=condition_label(**{s: sub, t: int(tempo), v: cfg["mode_vision"]}),
                statistic=m,
                statistic_name="mean",
                n=len(g),
                **{s: sub, t: int(tempo), v: cfg["mode_vision"]},
                sd=float(g[var].std(ddof=1)) if len(g) > 1 else np.nan,
                mode=classify(m, cfg["sync_threshold"], cfg["decoupled_threshold"]),
            )
        )
    return frame(rows)
