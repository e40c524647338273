"""Summaries of a synthetic study's ground truth (truth/*_cycles.tsv): the
Chapter 8 tables computed on the *true* cycles, used by the tests and to
compare the generator with the thesis. The analysis pipeline computes the
same tables from the raw files; this module never reads them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from juggle_analysis.stats.modes import MODES, classify
from juggle_analysis.stats.tidy import DEFAULT_CONFIG


def load_truth_cycles(study) -> pd.DataFrame:
    files = sorted(Path(study, "truth").glob("*_cycles.tsv"))
    if not files:
        raise ValueError(f"no truth cycles in {study}/truth")
    dfs = [pd.read_csv(f, sep="\t", dtype={"subject": str, "session": str}) for f in files]
    # a recording without a cycle (the puck never juggled) has a header only, whose columns read as
    # text: leave it out so that the numbers stay numbers
    return pd.concat([d for d in dfs if len(d)] or dfs[:1], ignore_index=True)


def table_8_1(cyc: pd.DataFrame) -> pd.DataFrame:
    """Mean flight time (ms) and |theta| at impact (deg) per tempo x vision (selected cycles)."""
    s = cyc[cyc["selected"]]
    g = s.groupby(["tempo_ms", "vision"])
    return pd.DataFrame(
        {
            "flight_time_ms": g["flight_time_s"].mean() * 1000,
            "theta_impact_deg": g["theta_impact_deg"].mean(),
            "n": g.size(),
        }
    ).reset_index()


def table_8_2(cyc: pd.DataFrame, hi: float | None = None, lo: float | None = None) -> pd.DataFrame:
    """Subjects per behaviour (mean sync index, with vision, selected cycles) x tempo (SPEC §5);
    the modes of ``juggle_analysis.stats.modes.classify``, thresholds by default the analysis'."""
    hi = DEFAULT_CONFIG["sync_threshold"] if hi is None else hi
    lo = DEFAULT_CONFIG["decoupled_threshold"] if lo is None else lo
    s = cyc[cyc["selected"] & (cyc["vision"] == "with") & np.isfinite(cyc["sync_index"].to_numpy(float))]
    m = s.groupby(["subject", "tempo_ms"])["sync_index"].mean().reset_index()
    m["behaviour"] = [classify(x, hi, lo) for x in m["sync_index"]]
    t = m.groupby(["behaviour", "tempo_ms"]).size().unstack(fill_value=0)
    return t.reindex(list(MODES), fill_value=0)


def energy_loop(cyc: pd.DataFrame) -> pd.DataFrame:
    """Fig. 8.5 regressions: per tempo x vision, OLS slope of the relative arm
    velocity at impact k on the relative mid-flight energy of flight k-1 -> k,
    both normalised per subject x tempo x vision (SPEC §5), and r."""
    s = cyc[cyc["selected"]].copy()
    keys = ["subject", "tempo_ms", "vision"]
    for col, new in (("energy_midflight_m2s2", "dE"), ("arm_velocity_impact_dps", "dV")):
        mean = s.groupby(keys)[col].transform("mean")
        s[new] = (s[col] - mean) / mean * 100
    rows = []
    for (tempo, vis), g in s.groupby(["tempo_ms", "vision"]):
        x, y = g["dE"].to_numpy(float, na_value=np.nan), g["dV"].to_numpy(float, na_value=np.nan)
        ok = np.isfinite(x) & np.isfinite(y)  # as the analysis: cycles with finite energy and velocity
        if ok.sum() < 3:
            continue
        lr = stats.linregress(x[ok], y[ok])
        rows.append({"tempo_ms": tempo, "vision": vis, "slope": lr.slope, "r": lr.rvalue, "n": int(ok.sum())})
    return pd.DataFrame(rows)


def _relative_successive(cyc: pd.DataFrame) -> pd.DataFrame:
    """The selected cycles with ΔE%, ΔV%, ΔR% (from the subject x tempo x vision mean, as
    :func:`energy_loop`) and ``dE_next``, the ΔE% of the next flight when the next impact of the
    recording (impact index k + 1) is selected too (NaN otherwise)."""
    s = cyc[cyc["selected"].astype(bool)].copy()
    keys = ["subject", "tempo_ms", "vision"]
    cols = (("energy_midflight_m2s2", "dE"), ("arm_velocity_impact_dps", "dV"), ("r_impact_m", "dR"))
    for col, new in cols:
        mean = s.groupby(keys)[col].transform("mean")
        s[new] = (s[col] - mean) / mean * 100
    rec = ["subject", "session", "run"]
    s = s.sort_values([*rec, "impact_index"])
    nxt = s.groupby(rec)["impact_index"].shift(-1)
    s["dE_next"] = np.where(nxt == s["impact_index"] + 1, s.groupby(rec)["dE"].shift(-1), np.nan)
    return s


def energy_loop_kinematics(cyc: pd.DataFrame) -> pd.DataFrame:
    """What Fig. 8.5's slope is made of, per tempo x vision (selected cycles, the relative
    changes of :func:`energy_loop`: ΔX% from the subject x tempo x vision mean).

    The arm's angular speed V at impact k is its speed at the contact divided by the lever arm,
    and a flight with more energy ends further up the arm: ``radius_slope`` is the OLS slope of
    the impact radius's ΔR% (``r_impact_m``) on the flight's ΔE%, ``local_slope`` that of ΔV% + ΔR%
    (the linearised relative change of V·R, the arm's speed at the impact radius), so that
    ``slope`` = ``local_slope`` - ``radius_slope`` exactly (OLS is linear in the response).
    ``energy_lag1_r`` is the correlation of ΔE% between successive selected flights of a
    recording (impact indices k and k + 1): how long an energy error lasts.

    Returns
    -------
    pandas.DataFrame
        Columns tempo_ms, vision, slope, radius_slope, local_slope, r_radius (r of ΔR% on ΔE%),
        energy_lag1_r, n.

    Examples
    --------
    >>> import pandas as pd
    >>> d = pd.DataFrame({"subject": "01", "tempo_ms": 600, "vision": "with", "selected": True,
    ...     "run": 1, "session": "1", "impact_index": range(4),
    ...     "energy_midflight_m2s2": [1.0, 1.1, 0.9, 1.0], "r_impact_m": [0.5, 0.55, 0.45, 0.5],
    ...     "arm_velocity_impact_dps": [100.0, 90.0, 110.0, 100.0]})
    >>> round(float(energy_loop_kinematics(d)["local_slope"].iloc[0]), 6)
    0.0
    """
    s = _relative_successive(cyc)
    rows = []
    for (tempo, vis), g in s.groupby(["tempo_ms", "vision"]):
        g = g[np.isfinite(g[["dE", "dV", "dR"]].to_numpy(float)).all(axis=1)]
        if len(g) < 3:
            continue
        x = g["dE"].to_numpy(float)
        xc = x - x.mean()

        def ols(y, xc=xc):
            return float(xc @ (y - y.mean()) / (xc @ xc))

        dv, dr = g["dV"].to_numpy(float), g["dR"].to_numpy(float)
        pairs = g[["dE", "dE_next"]].dropna().to_numpy(float)
        lag1 = float(np.corrcoef(pairs.T)[0, 1]) if len(pairs) >= 3 else float("nan")
        rows.append(
            {
                "tempo_ms": tempo,
                "vision": vis,
                "slope": ols(dv),
                "radius_slope": ols(dr),
                "local_slope": ols(dv + dr),
                "r_radius": float(np.corrcoef(x, dr)[0, 1]),
                "energy_lag1_r": lag1,
                "n": len(g),
            }
        )
    return pd.DataFrame(rows)


def energy_return_map(cyc: pd.DataFrame) -> pd.DataFrame:
    """The energy loop as a linear map from one flight to the next, per tempo x vision (selected
    cycles, the relative changes of :func:`energy_loop`).

    Over the pairs of successive selected flights of a recording, the OLS fit (with intercept)

        ΔE%(k+1) = a · ΔE%(k) + b · ΔV%(k) + c · ΔR%(k) + const

    splits the next flight's energy into what the puck keeps when the arm meets it at the same
    angular speed and the same distance along the arm (``a``: chiefly the restitution of its
    incoming speed), what the arm's angular speed at the impact gives it (``b``) and what the
    impact's distance along the arm gives it (``c``: the lever arm and the contact's height). The
    arm's own scatter and the radius's scatter identify ``b`` and ``c``. With Fig. 8.5's slope g
    (ΔV% on ΔE%) and the radius slope ρ (ΔR% on ΔE%) of the same cycles, an energy error of one
    flight leaves ``lam`` = a + b·g + c·ρ of itself in the next (exactly the OLS slope of
    ΔE%(k+1) on ΔE%(k)): the loop damps it when |lam| < 1, and ``slope_at_unit_lam`` =
    (1 - a - c·ρ) / b is the Fig. 8.5 slope at which it stops doing so (for b > 0 a loop with a
    shallower slope does not hold the energy). docs/model-measurements.md section 13 measures these.

    Returns
    -------
    pandas.DataFrame
        Columns tempo_ms, vision, a, b, c, slope, radius_slope, lam, slope_at_unit_lam,
        resid_sd_pct (of the fit), energy_sd_pct, energy_lag1_r, n (pairs).

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> rng = np.random.default_rng(0)
    >>> n = 3000
    >>> de, dv, dr = np.zeros(n), rng.normal(0, 10, n), rng.normal(0, 5, n)
    >>> for k in range(n - 1):
    ...     de[k + 1] = 0.5 * de[k] + 0.4 * dv[k] + 0.8 * dr[k]
    ...     dv[k + 1] += -1.0 * de[k + 1]
    ...     dr[k + 1] += 0.9 * de[k + 1]
    >>> d = pd.DataFrame({"subject": "01", "session": "1", "run": 1, "impact_index": range(n),
    ...     "tempo_ms": 800, "vision": "with", "selected": True,
    ...     "energy_midflight_m2s2": 1.8 * (1 + de / 100), "r_impact_m": 0.55 * (1 + dr / 100),
    ...     "arm_velocity_impact_dps": 60 * (1 + dv / 100)})
    >>> m = energy_return_map(d).iloc[0]
    >>> [round(float(m[k]), 2) for k in ("a", "b", "c")]
    [0.5, 0.4, 0.8]
    """
    s = _relative_successive(cyc)
    rows = []
    for (tempo, vis), g in s.groupby(["tempo_ms", "vision"]):
        g = g[np.isfinite(g[["dE", "dV", "dR", "dE_next"]].to_numpy(float)).all(axis=1)]
        if len(g) < 6:
            continue
        e, v, r, y = (g[c].to_numpy(float) for c in ("dE", "dV", "dR", "dE_next"))
        X = np.column_stack([e, v, r, np.ones_like(e)])
        coef = np.linalg.lstsq(X, y, rcond=None)[0]
        a, b, c = (float(x) for x in coef[:3])
        resid = y - X @ coef
        ec = e - e.mean()
        slope = float(ec @ (v - v.mean()) / (ec @ ec))
        rho = float(ec @ (r - r.mean()) / (ec @ ec))
        rows.append(
            {
                "tempo_ms": tempo,
                "vision": vis,
                "a": a,
                "b": b,
                "c": c,
                "slope": slope,
                "radius_slope": rho,
                "lam": a + b * slope + c * rho,
                "slope_at_unit_lam": (1 - a - c * rho) / b if b != 0 else float("nan"),
                "resid_sd_pct": float(resid.std(ddof=4)),
                "energy_sd_pct": float(e.std(ddof=1)),
                "energy_lag1_r": float(np.corrcoef(e, y)[0, 1]),
                "n": len(g),
            }
        )
    return pd.DataFrame(rows)


def by_condition(cyc: pd.DataFrame) -> pd.DataFrame:
    """Means of the §4.7 metrics per tempo x vision (selected cycles)."""
    s = cyc[cyc["selected"]]
    cols = [
        "sync_index",
        "activity_period_pct",
        "arm_sq_velocity_dps2",
        "arm_acceleration_impact_dps2",
        "arm_velocity_impact_dps",
        "energy_midflight_m2s2",
        "r_impact_m",
    ]
    out = s.groupby(["tempo_ms", "vision"])[cols].mean()
    out["energy_sd"] = s.groupby(["tempo_ms", "vision"])["energy_midflight_m2s2"].std()
    out["selected"] = s.groupby(["tempo_ms", "vision"]).size()
    out["rows"] = cyc.groupby(["tempo_ms", "vision"]).size()
    return out.reset_index()
