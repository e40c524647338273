"""Our numbers beside the thesis's (``reports.thesis``), from the selected cycles.

Definitions follow SPEC §5 (the thesis's pooled-cycle statistics):
flight time and |θ| at impact are means over selected cycles per tempo × vision
(Table 8.1); modes count subjects whose mean with-vision sync index per tempo
is ≥ ``sync_min`` (synchronised), ≤ ``decoupled_max`` (decoupled), else
intermediate (Table 8.2); energy mean and SD per tempo × vision and the
F-ratio var(without)/var(with) with its one-sided p (Table 8.3); energy-loop
slope and r of Δ arm velocity on Δ energy, normalised per subject × tempo ×
vision (Fig. 8.5); means of the gaze fractions and pursuit gain with vision
(§8.3.3).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats as sps

from . import thesis
from .figures import energy_loop_deltas, fit_line


def f_ratio(x_without, x_with) -> tuple[float, float, int, int]:
    """var(without)/var(with), one-sided p for ratio > 1, and the two dfs."""
    a = np.asarray(x_without, float)
    b = np.asarray(x_with, float)
    a, b = a[np.isfinite(a)], b[np.isfinite(b)]
    if a.size < 2 or b.size < 2:
        return np.nan, np.nan, a.size - 1, b.size - 1
    f = a.var(ddof=1) / b.var(ddof=1)
    return float(f), float(sps.f.sf(f, a.size - 1, b.size - 1)), a.size - 1, b.size - 1


def modes(cycles: pd.DataFrame, sync_min: float = 0.7, decoupled_max: float = 0.3) -> pd.DataFrame:
    """Behaviour mode per subject × tempo from the mean with-vision sync index (SPEC §5)."""
    cv = cycles[cycles["vision"].astype(str) == "with"]
    m = cv.groupby(["subject", "tempo_ms"], sort=True)["sync_index"].mean().reset_index()
    m["mode"] = np.where(m["sync_index"] >= sync_min, "synchronized",
                         np.where(m["sync_index"] <= decoupled_max, "decoupled", "intermediate"))
    return m


def ours(cycles: pd.DataFrame, sync_min: float = 0.7, decoupled_max: float = 0.3) -> pd.DataFrame:
    """Our values in the layout of ``thesis.published()`` (quantity, tempo_ms, vision, value)."""
    rows = []

    def add(q, v, t=None, vis=None, extra=""):
        rows.append({"quantity": q, "tempo_ms": t, "vision": vis, "ours": v, "ours_note": extra})

    for (t, vis), g in cycles.groupby(["tempo_ms", "vision"], sort=True):
        t = int(t)
        add("flight_time_ms", 1000 * g["flight_time_s"].mean(), t, vis)
        add("theta_impact_deg", g["theta_impact_deg"].mean(), t, vis)
        add("energy_mean_m2s2", g["energy_midflight_m2s2"].mean(), t, vis)
        add("energy_sd_m2s2", g["energy_midflight_m2s2"].std(ddof=1), t, vis)
    for t, g in cycles.groupby("tempo_ms", sort=True):
        f, p, d1, d2 = f_ratio(g.loc[g["vision"] == "without", "energy_midflight_m2s2"],
                               g.loc[g["vision"] == "with", "energy_midflight_m2s2"])
        add("energy_f_ratio", f, int(t), None, f"F({d1}, {d2}), p = {p:.2g}")
    md = modes(cycles, sync_min, decoupled_max)
    for mode in ("synchronized", "intermediate", "decoupled"):
        for t in sorted(md["tempo_ms"].unique()):
            add(f"n_subjects_{mode}", int(((md["tempo_ms"] == t) & (md["mode"] == mode)).sum()), int(t), "with")
    d = energy_loop_deltas(cycles)
    for (t, vis), g in d.groupby(["tempo_ms", "vision"], sort=True):
        fl = fit_line(g["dE_pct"], g["dv_pct"])
        add("energy_loop_slope", fl["slope"], int(t), vis, f"n = {fl['n']}, p = {fl['p']:.2g}")
        add("energy_loop_r", fl["r"], int(t), vis)
    cv = cycles[cycles["vision"] == "with"]
    for q in ("gaze_error_lt5_frac", "pursuit_gain_mid"):
        if q in cv.columns:
            add(q, cv[q].mean(), None, "with", f"n = {int(cv[q].notna().sum())}")
    add("n_selected_cycles", int(len(cycles)))
    return pd.DataFrame(rows)


def _key(df):
    t = df["tempo_ms"].map(lambda x: -1 if x is None or pd.isna(x) else int(x))
    v = df["vision"].map(lambda x: "" if x is None or pd.isna(x) else str(x))
    return df["quantity"].astype(str) + "|" + t.astype(str) + "|" + v


def comparison(selected: pd.DataFrame, **kw) -> pd.DataFrame:
    """Thesis beside ours: one row per published number (our value NaN when not computable).

    Columns: quantity, tempo_ms, vision, thesis (text), ours, ours_note, source.
    """
    pub = thesis.published()
    o = ours(selected, **kw)
    o_map = dict(zip(_key(o), zip(o["ours"], o["ours_note"])))
    out = []
    for key, r in zip(_key(pub), pub.itertuples(index=False)):
        if pd.notna(r.value):
            txt = f"{r.value:g}"
            if r.quantity == "energy_loop_r" or r.quantity == "n_selected_cycles":
                txt = ("≈ " if r.quantity == "energy_loop_r" else "") + txt
        elif pd.notna(r.low) and pd.notna(r.high):
            txt = f"{r.low:g} to {r.high:g}"
        else:
            txt = f"> {r.low:g}"
        val, note = o_map.get(key, (np.nan, "not available"))
        out.append({"quantity": r.quantity, "tempo_ms": r.tempo_ms, "vision": r.vision, "thesis": txt,
                    "ours": val, "ours_note": note, "source": r.source})
    return pd.DataFrame(out)
