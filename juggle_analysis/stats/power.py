"""Detection of the Chapter 8 findings in one study's statistics, and power summaries.

A power analysis simulates many studies of a design and counts, per finding and
level of analysis, how often the study's statistics detect it (p < alpha and
the thesis's direction).  This module holds the part that is science: which
test decides each finding (:data:`FINDINGS`, :func:`detect_findings`) and the
binomial summary with Wilson score intervals (:func:`wilson_interval`,
:func:`power_table`).  User documentation: docs/power.md.

Findings (thesis §8.3) and the test that decides each (pooled_cycles | subject_means):

* ``energy_loop_vision``: ANCOVA ΔE × vision over all tempi (homogeneity of slopes) |
  RM-ANOVA of the per-subject slopes, vision effect; both with the slopes more negative
  with vision (mean over tempi);
* ``f_ratio``: F-ratio of the energy variances without/with > 1, one-sided, in every
  tempo | t test of the per-subject log variance ratios > 0, one-sided, in every tempo;
* ``sync_index_tempo``: Kruskal-Wallis on tempo, with vision | Friedman on tempo, with vision;
* ``activity_period_vision``, ``arm_sq_velocity_vision``: factorial ANOVA (cycles) |
  RM-ANOVA (subject means), vision effect, higher without vision;
* ``impact_accel_vision``: the same, more negative without vision.

A test that cannot be run (too few subjects or cycles: p is NaN) is not a detection.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import pandas as pd
from scipy import stats as sps

FINDINGS = [
    "energy_loop_vision",
    "f_ratio",
    "sync_index_tempo",
    "activity_period_vision",
    "arm_sq_velocity_vision",
    "impact_accel_vision",
]
LEVELS = ["pooled_cycles", "subject_means"]
POWER_COLUMNS = ["finding", "level", "subjects", "replicates", "detected", "power", "ci_low", "ci_high", "alpha"]

# finding -> (variable, sign of mean(without) - mean(with) the thesis found)
_VISION_MAIN = {
    "activity_period_vision": ("activity_period_pct", 1.0),
    "arm_sq_velocity_vision": ("arm_sq_velocity_dps2", 1.0),
    "impact_accel_vision": ("arm_acceleration_impact_dps2", -1.0),
}


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n.

    Parameters
    ----------
    k : int
        Successes (detections).
    n : int
        Trials (replicates), > 0.
    level : float
        Confidence level.

    Returns
    -------
    (low, high)

    References
    ----------
    Wilson, E. B. (1927). Probable inference, the law of succession, and statistical
    inference. JASA 22, 209-212.
    """
    if n <= 0:
        return (math.nan, math.nan)
    z = float(sps.norm.ppf(0.5 + level / 2))
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def _p(df: pd.DataFrame, **eq) -> float:
    m = np.ones(len(df), bool)
    for k, v in eq.items():
        m &= df[k].astype(str).to_numpy() == str(v)
    sub = df[m]
    return float(sub["p"].iloc[0]) if len(sub) == 1 else math.nan


def _vision_diff(cm: pd.DataFrame, variable: str, level: str) -> float:
    """mean over tempi of the condition mean without vision minus with vision."""
    d = cm[(cm["variable"] == variable) & (cm["level"] == level)]
    w = d.pivot_table(index="tempo_ms", columns="vision", values="mean")
    if not {"with", "without"} <= set(w.columns):
        return math.nan
    return float((w["without"] - w["with"]).mean())


def _energy_direction(el: pd.DataFrame, level: str) -> float:
    """mean over tempi of slope(with) - slope(without) (< 0: more negative with vision)."""
    d = el[el["level"] == level]
    w = d.pivot_table(index="tempo_ms", columns="vision", values="statistic")
    if not {"with", "without"} <= set(w.columns):
        return math.nan
    return float((w["with"] - w["without"]).mean())


def _every_tempo(fr: pd.DataFrame, level: str, alpha: float, tempi) -> float:
    """Largest one-sided p over the tempi (NaN when a tempo has no row)."""
    d = fr[fr["level"] == level]
    ps = []
    for t in tempi:
        r = d[d["tempo_ms"].astype(float) == float(t)]
        if len(r) != 1:
            return math.nan
        r = r.iloc[0]
        if level == "pooled_cycles":
            ps.append(float(r["p_greater"]))
        else:  # two-sided t test of the log ratios -> one-sided (ratio > 1)
            p2 = float(r["p"])
            ps.append(p2 / 2 if float(r["statistic"]) > 0 else 1 - p2 / 2)
    return max(ps) if ps else math.nan


def finding_p_values(tables: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Per finding x level: the deciding p-value and whether the direction is the thesis's.

    ``tables`` are the stats tables of one study (``run_all_stats`` names).  Returns
    columns finding, level, p, direction_ok.
    """
    hs, fr = tables["homogeneity_of_slopes"], tables["f_ratio"]
    rm, cm = tables["rm_anova"], tables["condition_means"]
    kw, fm, el = tables["kruskal_wallis"], tables["friedman"], tables["energy_loop"]
    tempi = sorted(set(cm["tempo_ms"].astype(float)))
    rows = []
    for level in LEVELS:
        if level == "pooled_cycles":
            p_el = _p(hs, level=level, condition="all tempi")
            p_sync = _p(kw, level=level, variable="sync_index", condition="vision=with", effect="tempo_ms")
        else:
            p_el = _p(hs, level=level, condition="all tempi", effect="vision")
            p_sync = _p(fm, level=level, variable="sync_index", condition="vision=with", effect="tempo_ms")
        rows.append(("energy_loop_vision", level, p_el, _energy_direction(el, level) < 0))
        rows.append(("f_ratio", level, _every_tempo(fr, level, 0.05, tempi), True))
        rows.append(("sync_index_tempo", level, p_sync, True))
        for name, (var, sign) in _VISION_MAIN.items():
            p = _p(rm, level=level, variable=var, effect="vision")
            rows.append((name, level, p, sign * _vision_diff(cm, var, level) > 0))
    return pd.DataFrame(rows, columns=["finding", "level", "p", "direction_ok"])


def detect_findings(tables: Mapping[str, pd.DataFrame], alpha: float = 0.05) -> pd.DataFrame:
    """:func:`finding_p_values` plus ``detected`` = p < alpha and the thesis's direction."""
    d = finding_p_values(tables)
    d["detected"] = (d["p"].to_numpy(float) < alpha) & d["direction_ok"].astype(bool).to_numpy()
    return d


def power_table(per_replicate: pd.DataFrame, alpha: float = 0.05, level: float = 0.95) -> pd.DataFrame:
    """power.csv from per-replicate detections (columns finding, level, subjects, replicate, detected).

    A replicate whose analysis failed counts as not detected (it is in ``replicates``).
    """
    rows = []
    order = {f: i for i, f in enumerate(FINDINGS)}
    keys = ["finding", "level", "subjects"]
    for (f, lv, n), g in per_replicate.groupby(keys, sort=False):
        k, m = int(g["detected"].astype(bool).sum()), len(g)
        lo, hi = wilson_interval(k, m, level)
        rows.append([f, lv, int(n), m, k, k / m, lo, hi, alpha])
    out = pd.DataFrame(rows, columns=POWER_COLUMNS)
    out["_o"] = out["finding"].map(order)
    out = out.sort_values(["_o", "level", "subjects"]).drop(columns="_o").reset_index(drop=True)
    return out
