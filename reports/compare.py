"""Our numbers beside the thesis's (``juggle.reports.thesis``).

``comparison(all_stats)`` takes ours from the tidy tables of
``juggle_analysis.stats.run_all_stats`` (``stats/*.csv``, pooled-cycle level,
as the thesis) and computes nothing itself: flight time and |θ| at impact and
the energy mean and SD are the ``condition_means`` rows (Tables 8.1, 8.3), the
mode counts the ``modes`` rows (Table 8.2, with the run's thresholds), the
F-ratio the ``f_ratio`` rows, the energy-loop slope and r the ``energy_loop``
rows (Fig. 8.5, with the run's normalisation), the gaze fractions and pursuit
gain with vision the n-weighted ``condition_means`` over the tempi (§8.3.3).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from juggle_analysis.stats import MODES

from . import thesis


def _key(df):
    t = df["tempo_ms"].map(lambda x: -1 if x is None or pd.isna(x) else int(x))
    v = df["vision"].map(lambda x: "" if x is None or pd.isna(x) else str(x))
    return df["quantity"].astype(str) + "|" + t.astype(str) + "|" + v


def from_stats(all_stats: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Our values, taken from the tidy tables of ``run_all_stats`` (pooled-cycle level, as the thesis).

    Columns: quantity, tempo_ms, vision, ours, ours_note.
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
    for mode in MODES:
        for t in tempi:
            n = int(((md["tempo_ms"] == t) & (md["mode"] == mode)).sum())
            add(f"n_subjects_{mode}", n, t, "with", f"of {int((md['tempo_ms'] == t).sum())} subjects")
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
    "n_subjects_synchronised": "subjects synchronised",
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


def comparison(all_stats: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Thesis beside ours: one row per published number (our value NaN when not in the statistics).

    Parameters
    ----------
    all_stats : dict of str to DataFrame
        The statistics tables (``stats/*.csv``).

    Returns
    -------
    DataFrame
        Columns: source, quantity, tempo_ms, vision, thesis (text), ours, difference, ours_note.
    ``difference`` is ours − thesis for point values, "within" / "outside" for ranges and bounds.
    """
    pub = thesis.published()
    o = from_stats(all_stats)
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
