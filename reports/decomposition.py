"""Report content of the energy-loop decomposition (stats/energy_loop_decomposition.csv).

Draws and words what the stats computed (``juggle_analysis.stats.decomposition``);
nothing is recomputed here.  User documentation: docs/energy-loop-decomposition.md.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from .html import df_html, esc

NAME = "energy_loop_decomposition"
FIG_ID = "fig_energy_loop_decomposition"
CAPTION = (
    "Energy-loop decomposition — total, passive and active gain",
    "Slope of Δv% (arm speed at impact) on ΔE% (puck energy of the flight before it), pooled over "
    "the selected cycles, per tempo, with vision (left) and without (right). Total: the Fig. 8.5 slope; "
    "passive: what the measured arm motion gives without any reaction to the puck (arm acceleration at "
    "impact × the change of the impact time with the flight's energy); active = total − passive. Bars: "
    "95 % bootstrap intervals over subjects. See docs/energy-loop-decomposition.md.",
)
_PARTS = (("total", "#444444"), ("passive", "#1f77b4"), ("active", "#d62728"))


def pooled(df: pd.DataFrame) -> pd.DataFrame:
    """The pooled rows, sorted by vision then tempo."""
    p = df[df["level"].astype(str) == "pooled_cycles"].copy()
    return p.sort_values(["vision", "tempo_ms"]).reset_index(drop=True)


def figure(df: pd.DataFrame) -> Figure:
    """Grouped bars of the pooled total / passive / active slopes with their CIs."""
    p = pooled(df)
    visions = [v for v in ("with", "without") if v in set(p["vision"].astype(str))]
    fig = Figure(figsize=(5.2 * max(len(visions), 1), 3.6), constrained_layout=True)
    axes = fig.subplots(1, max(len(visions), 1), sharey=True, squeeze=False)[0]
    for ax, vis in zip(axes, visions, strict=False):
        g = p[p["vision"].astype(str) == vis]
        x = np.arange(len(g))
        for j, (part, colour) in enumerate(_PARTS):
            est = g[f"{part}_slope"].to_numpy(float)
            lo = g[f"{part}_slope_ci_low"].to_numpy(float)
            hi = g[f"{part}_slope_ci_high"].to_numpy(float)
            err = np.vstack([est - lo, hi - est])
            ax.bar(x + (j - 1) * 0.26, est, 0.26, color=colour, label=part)
            ax.errorbar(x + (j - 1) * 0.26, est, yerr=np.where(np.isfinite(err), err, 0), fmt="none", ecolor="k", lw=1)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_xticks(x, [f"{int(t)}" for t in g["tempo_ms"]])
        ax.set_xlabel("tempo (ms)")
        ax.set_title(f"{vis} vision")
    axes[0].set_ylabel("slope Δv% / ΔE%")
    axes[0].legend(frameon=False, fontsize=8)
    return fig


def _ci(r, part) -> str:
    return f"{r[f'{part}_slope']:.2f} [{r[f'{part}_slope_ci_low']:.2f}, {r[f'{part}_slope_ci_high']:.2f}]"


def _share(r) -> str:
    tot, pas = float(r["total_slope"]), float(r["passive_slope"])
    if not (np.isfinite(tot) and np.isfinite(pas)) or tot == 0:
        return "undefined share"
    return f"{100.0 * pas / tot:.0f} % of the total"


def _kind(r) -> str:
    lo, hi = float(r["passive_slope_ci_low"]), float(r["passive_slope_ci_high"])
    if np.isfinite(lo) and lo > 0:
        return "positive (destabilising: the closed loop must more than cancel it)"
    if np.isfinite(hi) and hi < 0:
        return "negative (stabilising, sensorless)"
    return "not distinguishable from zero"


def sentences(df: pd.DataFrame) -> list[str]:
    """The answer in words, one sentence per pooled tempo × vision cell plus a summary."""
    p = pooled(df)
    out = []
    for _, r in p.iterrows():
        out.append(
            f"{int(r['tempo_ms'])} ms, {r['vision']} vision: total {_ci(r, 'total')}, passive {_ci(r, 'passive')} "
            f"({_share(r)}; {_kind(r)}), active {_ci(r, 'active')} (n = {int(r['n'])} cycles)."
        )
    wo = p[p["vision"].astype(str) == "without"]
    if len(wo):
        tot = wo["total_slope"].to_numpy(float)
        act = wo["active_slope"].to_numpy(float)
        pas = wo["passive_slope"].to_numpy(float)
        neg_pas = int(np.sum(wo["passive_slope_ci_high"].to_numpy(float) < 0))
        out.insert(
            0,
            f"Without vision, the total gain is {np.nanmin(tot):.2f} to {np.nanmax(tot):.2f} over the tempi; the "
            f"sensorless part (passive) is {np.nanmin(pas):.2f} to {np.nanmax(pas):.2f}, significantly negative in "
            f"{neg_pas} of {len(wo)} tempi, and the closed-loop part (active) {np.nanmin(act):.2f} to "
            f"{np.nanmax(act):.2f}: in this study the eyes-closed negative gain is "
            + (
                "mostly sensorless."
                if np.all(np.abs(pas) > np.abs(act))
                else "mostly closed-loop (hearing and feeling the impacts), not the arm's deceleration alone."
            ),
        )
    return out


def section_html(df: pd.DataFrame | None, missing: str | None = None) -> str:
    """The report section: the answer, the pooled table, the file."""
    h = ['<h2 id="decomposition">Energy-loop decomposition: sensorless and closed-loop gain</h2>']
    if df is None or not len(df):
        h.append(f'<div class="missing">{esc(missing or "stats/energy_loop_decomposition.csv is absent")}</div>')
        return "\n".join(h)
    h.append(
        '<p class="note">How much of the energy-feedback gain (Fig. 8.5) would the measured arm motion give '
        "with no reaction to the puck? Passive = arm acceleration at impact × the change of the impact time "
        "with the flight's energy (first-order flight model); active = total − passive. Brackets: 95 % "
        "bootstrap intervals (over subjects when pooled). Method: docs/energy-loop-decomposition.md.</p>"
    )
    h.append('<ul class="tests">' + "".join(f"<li>{esc(s)}</li>" for s in sentences(df)) + "</ul>")
    cols = ["tempo_ms", "vision", "total_slope", "passive_slope", "active_slope", "n"]
    h.append(df_html(pooled(df)[cols].round(3), text_cols={"vision"}))
    h.append(f'<p class="note">Files: <code>stats/{NAME}.csv</code> (per subject and pooled).</p>')
    return "\n".join(h)
