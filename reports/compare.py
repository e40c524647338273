"""Our numbers beside the thesis's (``juggle.reports.thesis``).

``comparison(all_stats)`` takes ours from the tidy tables of
``juggle_analysis.stats.run_all_stats`` (pooled-cycle level, as the thesis).
``independent_values(selected)`` recomputes them here, without the stats
package, as a cross-check. Definitions follow SPEC §5 (the thesis's pooled-cycle statistics):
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
    m["mode"] = np.where(
        m["sync_index"] >= sync_min,
        "synchronized",
        np.where(m["sync_index"] <= decoupled_max, "decoupled", "intermediate"),
    )
    return m


def independent_values(cycles: pd.DataFrame, sync_min: float = 0.7, decoupled_max: float = 0.3) -> pd.DataFrame:
    """Our values computed here from the selected cycles, independently of ``juggle_analysis.stats``
    (a cross-check of it in the tests); layout quantity, tempo_ms, vision, ours, ours_note."""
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
        f, p, d1, d2 = f_ratio(
            g.loc[g["vision"] == "without", "energy_midflight_m2s2"],
            g.loc[g["vision"] == "with", "energy_midflight_m2s2"],
        )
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


def from_stats(all_stats: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Our values, taken from the tidy tables of ``run_all_stats`` (pooled-cycle level, as the thesis).

    Same layout as :func:`independent_values`.
    """
    rows = []

    def add(q, v, t=None, vis=None, extra=""):
        rows.append(
            {"quantity": q, "tempo_ms": None if t is None else int(t), "vision": vis, "ours": v, "ours_note": extra}
        )

    cm = all_stats["condition_means"]
    cm = cm[cm["level"] == "pooled_cycles"]
    for r in cm.itertuples(index=False):
        if r.variable == "flight_time_s":
            add("flight_time_ms", 1000.0 * r.mean, r.tempo_ms, r.vision)
        elif r.variable == "theta_impact_deg":
            add("theta_impact_deg", r.mean, r.tempo_ms, r.vision)
        elif r.variable == "energy_midflight_m2s2":
            add("energy_mean_m2s2", r.mean, r.tempo_ms, r.vision)
            add("energy_sd_m2s2", r.sd, r.tempo_ms, r.vision)
    for q in ("gaze_error_lt5_frac", "pursuit_gain_mid"):
        g = cm[(cm["variable"] == q) & (cm["vision"] == "with")]
        if len(g) and g["n"].sum() > 0:
            pooled = float((g["mean"] * g["n"]).sum() / g["n"].sum())
            per = ", ".join(f"{int(t)} ms: {m:.2f}" for t, m in zip(g["tempo_ms"], g["mean"], strict=True))
            add(q, pooled, None, "with", f"all tempi (n = {int(g['n'].sum())}); {per}")
    fr = all_stats["f_ratio"]
    fr = fr[fr["level"] == "pooled_cycles"]
    for r in fr.itertuples(index=False):
        p1 = getattr(r, "p_greater", np.nan)
        add(
            "energy_f_ratio",
            r.statistic,
            r.tempo_ms,
            None,
            f"F({int(r.df1)}, {int(r.df2)}), p = {r.p:.2g} (two-sided), p = {p1:.2g} (ratio > 1)",
        )
    md = all_stats["modes"]
    tempi = sorted(int(t) for t in md["tempo_ms"].unique())
    for mode_thesis, mode_ours in (
        ("synchronized", "synchronised"),
        ("intermediate", "intermediate"),
        ("decoupled", "decoupled"),
    ):
        for t in tempi:
            n = int(((md["tempo_ms"] == t) & (md["mode"] == mode_ours)).sum())
            add(f"n_subjects_{mode_thesis}", n, t, "with", f"of {int((md['tempo_ms'] == t).sum())} subjects")
    el = all_stats["energy_loop"]
    el = el[el["level"] == "pooled_cycles"]
    for r in el.itertuples(index=False):
        add(
            "energy_loop_slope",
            r.statistic,
            r.tempo_ms,
            r.vision,
            f"n = {int(r.n)}, p = {r.p:.2g}; reverse slope (ΔE on Δv) {r.reverse_slope:.3g}",
        )
        add("energy_loop_r", r.r, r.tempo_ms, r.vision)
    dc = all_stats["database_counts"]
    add("n_selected_cycles", int(dc["n_selected"].sum()))
    return pd.DataFrame(rows)


LABELS = {
    "flight_time_ms": "mean flight time Δt [ms]",
    "theta_impact_deg": "|θ| at impact [deg]",
    "n_subjects_synchronized": "subjects synchronised",
    "n_subjects_intermediate": "subjects intermediate",
    "n_subjects_decoupled": "subjects decoupled",
    "energy_mean_m2s2": "energy mean [m²/s²]",
    "energy_sd_m2s2": "energy SD [m²/s²]",
    "energy_f_ratio": "energy F-ratio var(without)/var(with)",
    "energy_loop_slope": "energy-loop slope (Δv % on ΔE %)",
    "energy_loop_r": "energy-loop r",
    "gaze_error_lt5_frac": "fraction of flight with gaze error < 5°",
    "pursuit_gain_mid": "pursuit gain at mid-flight",
    "n_selected_cycles": "selected cycles (database size)",
}


def comparison(all_stats: dict[str, pd.DataFrame] | None = None, selected: pd.DataFrame | None = None) -> pd.DataFrame:
    """Thesis beside ours: one row per published number (our value NaN when not computable).

    Our values come from ``all_stats`` (the tidy tables of ``run_all_stats``),
    or, when only ``selected`` is given, from :func:`independent_values`.
    Columns: source, quantity, tempo_ms, vision, thesis (text), ours, difference, ours_note.
    ``difference`` is ours − thesis for point values, "within" / "outside" for ranges and bounds.
    """
    pub = thesis.published()
    o = from_stats(all_stats) if all_stats is not None else independent_values(selected)
    o_map = dict(zip(_key(o), zip(o["ours"], o["ours_note"], strict=True), strict=True))
    out = []
    for key, r in zip(_key(pub), pub.itertuples(index=False), strict=True):
        val, note = o_map.get(key, (np.nan, "not available"))
        val = float(val) if val is not None and not pd.isna(val) else np.nan
        if pd.notna(r.value):
            txt = ("≈ " if r.quantity == "energy_loop_r" else "") + f"{r.value:g}"
            diff = f"{val - r.value:+.3g}" if np.isfinite(val) else ""
        elif pd.notna(r.low) and pd.notna(r.high):
            txt = f"{r.low:g} to {r.high:g}"
            diff = ("within" if r.low <= val <= r.high else "outside") if np.isfinite(val) else ""
        else:
            txt = f"> {r.low:g}"
            diff = ("within" if val > r.low else "outside") if np.isfinite(val) else ""
        out.append(
            {
                "source": r.source,
                "quantity": LABELS.get(r.quantity, r.quantity),
                "tempo_ms": "" if pd.isna(r.tempo_ms) else str(int(r.tempo_ms)),
                "vision": r.vision or "",
                "thesis": txt,
                "ours": val,
                "difference": diff,
                "ours_note": note,
            }
        )
    return pd.DataFrame(out)
