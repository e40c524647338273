"""The figures of thesis §8.3 and Appendix C.3, drawn from the statistics and the derivatives.

Every ``fig_*`` function takes tidy tables and returns a matplotlib Figure
(Agg backend, no pyplot global state). The numbers a figure prints or draws as
a summary (means, confidence intervals, regression lines, slopes, r) come from
the statistics tables (``stats/*.csv``: ``condition_means``, ``energy_loop``);
only the raw distributions (Fig. 8.3 histograms, Fig. 8.5 scatter) come from
the cycle table. ``save_figure`` writes PNG and SVG deterministically (fixed
``svg.hashsalt``, no dates in the metadata); SVG text stays text
(``svg.fonttype = 'none'``), editable for publication.

Conventions (thesis): with vision black, without vision gray; error bars are
the mean ± the confidence interval of the mean at the run's ``ci_level``
(Student t, pooled selected cycles, as in the thesis's Statistica plots);
angles in degrees, angular velocities in °/s.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from juggle_analysis.io.files import atomic_write_bytes

VISION_STYLE = {
    "with": dict(color="black", label="with vision", marker="o"),
    "without": dict(color="0.55", label="without vision", marker="s"),
}
RC = {
    "svg.hashsalt": "juggle-report",
    "svg.fonttype": "none",
    "font.size": 9,
    "axes.titlesize": 9,
    "axes.labelsize": 9,
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "figure.dpi": 100,
}
PNG_DPI = 150


def _styled(fn):
    """Run a figure builder under the report's rcParams (sizes apply at artist creation)."""
    import functools

    @functools.wraps(fn)
    def wrapper(*a, **k):
        with matplotlib.rc_context(RC):
            return fn(*a, **k)

    return wrapper


class FigureUnavailable(Exception):
    """The data a figure needs is absent; the message says what is missing."""


def _new(figsize) -> Figure:
    fig = Figure(figsize=figsize, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, out_dir, stem: str) -> dict[str, Path]:
    """Write ``<stem>.png`` (150 dpi) and ``<stem>.svg``; return their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"png": out / f"{stem}.png", "svg": out / f"{stem}.svg"}
    data = {"png": io.BytesIO(), "svg": io.BytesIO()}
    with matplotlib.rc_context(RC):
        fig.savefig(data["png"], format="png", dpi=PNG_DPI, metadata={"Software": None})
        engine = fig.get_layout_engine()
        fig.set_layout_engine("none")  # keep the layout of the PNG: same geometry, half the time
        fig.savefig(data["svg"], format="svg", metadata={"Date": None, "Creator": None})
        fig.set_layout_engine(engine)
    for k in paths:
        atomic_write_bytes(paths[k], data[k].getvalue(), durable=False)
    return paths


def ci_percent(level: float) -> str:
    """A confidence level as the figures and the report print it: 0.95 -> "95 %", 0.975 -> "97.5 %"."""
    return f"{100 * float(level):g} %"


def pooled_condition_means(condition_means: pd.DataFrame, variable: str) -> tuple[pd.DataFrame, float]:
    """The ``pooled_cycles`` rows of ``stats/condition_means.csv`` for ``variable``, and their CI level.

    Returns (rows with tempo_ms, vision, mean, ci_low, ci_high, n; the ``ci_level``).
    FigureUnavailable when the table has no row for it or mixes CI levels.
    """
    _require(
        condition_means,
        ["variable", "level", "tempo_ms", "vision", "mean", "ci_low", "ci_high", "ci_level"],
        "stats/condition_means.csv",
    )
    cm = condition_means[
        (condition_means["variable"] == variable) & (condition_means["level"] == "pooled_cycles")
    ].copy()
    if cm.empty:
        raise FigureUnavailable(f"stats/condition_means.csv has no pooled_cycles row of {variable}")
    levels = sorted(set(cm["ci_level"].astype(float)))
    if len(levels) != 1:
        raise FigureUnavailable(f"stats/condition_means.csv mixes CI levels {levels} for {variable}")
    cm["tempo_ms"] = cm["tempo_ms"].astype(int)
    cm["vision"] = cm["vision"].astype(str)
    return cm, levels[0]


def selected_cycles(cycles: pd.DataFrame) -> pd.DataFrame:
    """The steady-state cycles (``selected`` true)."""
    return cycles[cycles["selected"].astype(bool)]


def _tempi(cycles) -> list[int]:
    return sorted(int(t) for t in pd.unique(cycles["tempo_ms"]))


def _require(df, cols, what):
    missing = [c for c in cols if c not in df.columns]
    if missing:
        raise FigureUnavailable(f"{what}: missing columns {missing}")
    if len(df) == 0:
        raise FigureUnavailable(f"{what}: no selected cycles")


# --------------------------------------------------------------------------- Fig. 8.2


def _velocity_peaks(t, v, impacts_t, window_s):
    """Time and value of max |v| from window_s/2 before to window_s/4 after each impact (Fig. 8.2 black dots).

    The window leans before the impact: the stroke's peak precedes or meets it.
    """
    out_t, out_v = [], []
    for ti in impacts_t:
        m = (t >= ti - window_s / 2) & (t <= ti + window_s / 4)
        if not m.any():
            continue
        idx = np.flatnonzero(m)
        j = idx[np.nanargmax(np.abs(v[idx]))]
        out_t.append(t[j])
        out_v.append(v[j])
    return np.asarray(out_t), np.asarray(out_v)


def _impacts_for(example: pd.DataFrame, impacts: pd.DataFrame | None):
    """Impacts (time_s, arm) of the example's recording within its time span, or None."""
    if impacts is None or not {"subject", "session", "run"} <= set(example.columns):
        return None
    tcol = "time_s" if "time_s" in impacts.columns else "impact_time_s" if "impact_time_s" in impacts.columns else None
    if tcol is None:
        return None
    key = example.iloc[0]
    m = (
        (impacts["subject"].astype(str) == str(key["subject"]))
        & (impacts["session"].astype(str) == str(key["session"]))
        & (impacts["run"].astype(int) == int(key["run"]))
    )
    t0, t1 = example["time_s"].min(), example["time_s"].max()
    sub = impacts[m]
    sub = sub[(sub[tcol] >= t0) & (sub[tcol] <= t1)]
    arm = sub["arm"].astype(str).to_numpy() if "arm" in sub.columns else np.array(["?"] * len(sub))
    return sub[tcol].to_numpy(dtype=float), arm


@_styled
def fig_8_2(  # noqa: C901
    slow: pd.DataFrame | None, fast: pd.DataFrame | None, impacts: pd.DataFrame | None
) -> tuple[Figure, list[str]]:
    """Typical slow (left) and fast (right) block: angles (top), arm velocities (bottom).

    Returns the figure and notes (e.g. which parts were unavailable).
    """
    notes = []
    cols = ["time_s", "arm_left_deg", "arm_right_deg", "puck_theta_deg", "arm_left_dps", "arm_right_dps"]
    panels = []
    for name, ex in (("slow", slow), ("fast", fast)):
        if ex is None:
            notes.append(f"examples/fig_8_2_{name}.parquet is absent: {name}-tempo panel not drawn")
            continue
        _require(ex, cols, f"examples/fig_8_2_{name}.parquet")
        panels.append((name, ex.sort_values("time_s")))
    if not panels:
        raise FigureUnavailable("examples/fig_8_2_slow.parquet and fig_8_2_fast.parquet are both absent")
    fig = _new((7.2, 5.0))
    axes = fig.subplots(2, len(panels), sharex="col", squeeze=False)
    for j, (name, ex) in enumerate(panels):
        t = ex["time_s"].to_numpy(float)
        t_rel = t - t[0]
        ax, axv = axes[0, j], axes[1, j]
        title = f"{'slow' if name == 'slow' else 'fast'} tempo"
        if {"subject", "session", "run"} <= set(ex.columns):
            k0 = ex.iloc[0]
            title = f"sub-{k0['subject']} ses-{k0['session']} run-{int(k0['run']):02d}: " + title
        if "tempo_ms" in ex.columns:
            title += f" (Δt* = {int(ex['tempo_ms'].iloc[0])} ms)"
        imp = _impacts_for(ex, impacts)
        if imp is not None and len(imp[0]) > 1:
            title += f", Δt ≈ {1000 * np.median(np.diff(imp[0])):.0f} ms"
        ax.set_title(title)
        for side, color in (("right", "tab:red"), ("left", "tab:blue")):
            y = ex[f"arm_{side}_deg"].to_numpy(float)
            ax.plot(t_rel, y, color=color, lw=0.9, label=f"{side} arm")
            rest_col = f"rest_{side}"
            if rest_col in ex.columns:
                yr = np.where(ex[rest_col].to_numpy(bool), y, np.nan)
                ax.plot(t_rel, yr, color=color, lw=3.0, alpha=0.8, solid_capstyle="butt")
        ax.plot(t_rel, ex["puck_theta_deg"].to_numpy(float), color="black", lw=0.9, label="puck θ")
        gz = ex["gaze_table_theta_deg"].to_numpy(float) if "gaze_table_theta_deg" in ex.columns else None
        if gz is not None and np.isfinite(gz).any():
            ax.plot(t_rel, gz, color="0.6", lw=0.9, label="gaze on table θ")
        else:
            notes.append(f"{name} example: no gaze–table angle (column absent or all missing): gray curve not drawn")
        for side, color in (("right", "tab:red"), ("left", "tab:blue")):
            axv.plot(t_rel, ex[f"arm_{side}_dps"].to_numpy(float), color=color, lw=0.9, label=f"{side} arm")
        if imp is None:
            notes.append(f"{name} example: impact times unavailable (no matching rows in impacts.parquet)")
        else:
            ti, arms = imp
            for x in ti - t[0]:
                ax.axvline(x, color="0.3", lw=0.5, ls=":")
                axv.axvline(x, color="0.3", lw=0.5, ls=":")
            win = float(np.median(np.diff(ti))) if len(ti) > 1 else 0.5
            for side in ("left", "right"):
                sel = ti[arms == side]
                pt, pv = _velocity_peaks(t, ex[f"arm_{side}_dps"].to_numpy(float), sel, win)
                axv.plot(
                    pt - t[0], pv, "o", color="black", ms=3, zorder=5, label="velocity peak" if side == "left" else None
                )
        ax.set_ylabel("angle [deg]")
        axv.set_ylabel("arm velocity [deg/s]")
        axv.set_xlabel("time [s]")
    _handles, labels = {}, {}
    for a in axes.ravel():
        for h, lab in zip(*a.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                labels[lab] = h
    if any("rest" in c for c in panels[0][1].columns):
        from matplotlib.lines import Line2D

        labels["arm at rest (thick)"] = Line2D([], [], color="0.4", lw=3.0)
    if not any(n.endswith("impact times unavailable (no matching rows in impacts.parquet)") for n in notes):
        from matplotlib.lines import Line2D

        labels["impact"] = Line2D([], [], color="0.3", lw=0.5, ls=":")
    fig.legend(list(labels.values()), list(labels.keys()), loc="outside lower center", ncols=4, frameon=False)
    return fig, notes


# --------------------------------------------------------------------------- Fig. 8.3


@_styled
def fig_8_3(cycles: pd.DataFrame) -> Figure:
    """Sync-index histograms per tempo, with-vision selected cycles only."""
    _require(cycles, ["tempo_ms", "vision", "sync_index"], "Fig. 8.3")
    cv = cycles[cycles["vision"].astype(str) == "with"]
    if len(cv) == 0:
        raise FigureUnavailable("Fig. 8.3: no selected cycles with vision")
    tempi = _tempi(cv)
    fig = _new((7.2, 2.3))
    axes = fig.subplots(1, len(tempi), sharey=True, squeeze=False)[0]
    bins = np.linspace(-1, 1, 41)
    for ax, tempo in zip(axes, tempi, strict=True):
        x = cv.loc[cv["tempo_ms"] == tempo, "sync_index"].to_numpy(float)
        x = x[np.isfinite(x)]
        w = np.full(x.size, 100.0 / max(x.size, 1))
        ax.hist(x, bins=bins, weights=w, color="0.3", edgecolor="white", linewidth=0.3)
        ax.set_title(f"Δt* = {tempo} ms\n(n = {x.size})")
        ax.set_xlabel(r"sync index $\cos\hat{\phi}$ [–]")
        ax.set_xlim(-1.08, 1.08)
        ax.set_xticks([-1, -0.5, 0, 0.5, 1], ["−1", "", "0", "", "1"])
    axes[0].set_ylabel("cycles [%]")
    return fig


# --------------------------------------------------------------------------- Fig. 8.4, 8.6, 8.7


def _ci_plot(ax, condition_means, variable, ylabel) -> float:
    """Mean ± CI per tempo by vision from ``stats/condition_means.csv``; returns the CI level."""
    cm, level = pooled_condition_means(condition_means, variable)
    tempi = _tempi(cm)
    for vision in ("with", "without"):
        s = cm[cm["vision"] == vision].set_index("tempo_ms").reindex(tempi)
        st = VISION_STYLE[vision]
        off = -8 if vision == "with" else 8
        ax.errorbar(
            np.asarray(tempi) + off,
            s["mean"],
            yerr=np.vstack([s["mean"] - s["ci_low"], s["ci_high"] - s["mean"]]),
            color=st["color"],
            marker=st["marker"],
            ms=4,
            lw=1.0,
            capsize=3,
            label=st["label"],
        )
    ax.set_xticks(tempi)
    ax.set_xlabel("tempo Δt* [ms]")
    ax.set_ylabel(ylabel)
    return level


@_styled
def fig_8_4(condition_means: pd.DataFrame) -> Figure:
    """Sync index (top) and activity period (bottom) vs tempo by vision, mean ± CI.

    Parameters
    ----------
    condition_means : DataFrame
        ``stats/condition_means.csv`` (its ``pooled_cycles`` rows of ``sync_index`` [–] and
        ``activity_period_pct`` [%]; the interval is its ``ci_level``).
    """
    fig = _new((3.8, 4.6))
    a1, a2 = fig.subplots(2, 1, sharex=True)
    level = _ci_plot(a1, condition_means, "sync_index", r"sync index $\cos\hat{\phi}$ [–]")
    _ci_plot(a2, condition_means, "activity_period_pct", "activity period [% of cycle]")
    a1.set_xlabel("")
    a1.legend(frameon=False, loc="best")
    a1.set_title(f"mean ± {ci_percent(level)} CI")
    return fig


@_styled
def fig_8_6(condition_means: pd.DataFrame) -> Figure:
    """Mean squared velocity of the impacting arm over a cycle [(°/s)²], mean ± CI (``stats/condition_means.csv``)."""
    fig = _new((3.8, 2.8))
    ax = fig.subplots()
    level = _ci_plot(ax, condition_means, "arm_sq_velocity_dps2", "mean squared arm velocity [(deg/s)²]")
    ax.legend(frameon=False, loc="best")
    ax.set_title(f"mean ± {ci_percent(level)} CI")
    return fig


@_styled
def fig_8_7(condition_means: pd.DataFrame) -> Figure:
    """Arm acceleration at impact [°/s²], mean ± CI (negative = decelerating; ``stats/condition_means.csv``)."""
    fig = _new((3.8, 2.8))
    ax = fig.subplots()
    level = _ci_plot(ax, condition_means, "arm_acceleration_impact_dps2", "arm acceleration at impact [deg/s²]")
    ax.axhline(0, color="0.7", lw=0.6, zorder=0)
    ax.legend(frameon=False, loc="best")
    ax.set_title(f"mean ± {ci_percent(level)} CI")
    return fig


# --------------------------------------------------------------------------- Fig. 8.5

DE, DV = "d_energy_pct", "d_velocity_pct"


def energy_loop_fits(energy_loop: pd.DataFrame) -> pd.DataFrame:
    """The ``pooled_cycles`` rows of ``stats/energy_loop.csv``: tempo_ms, vision, slope, intercept, r, p, n."""
    need = ["level", "tempo_ms", "vision", "slope", "intercept", "r", "p", "n"]
    _require(energy_loop, need, "stats/energy_loop.csv")
    el = energy_loop[energy_loop["level"] == "pooled_cycles"]
    out = el[need[1:]].copy()
    out["tempo_ms"] = out["tempo_ms"].astype(int)
    out["vision"] = out["vision"].astype(str)
    return out.reset_index(drop=True)


@_styled
def fig_8_5(points: pd.DataFrame, energy_loop: pd.DataFrame, max_points: int = 4000) -> Figure:
    """Energy loop: Δ arm velocity at impact k vs Δ energy at mid-flight k−1→k, per tempo (columns) × vision (rows).

    Parameters
    ----------
    points : DataFrame
        The scatter, ``juggle_analysis.stats.energy_loop_points`` of the cycle table with the
        run's configuration: tempo_ms, vision, d_energy_pct (ΔE, %), d_velocity_pct (Δv, %).
    energy_loop : DataFrame
        ``stats/energy_loop.csv``: the lines, slopes and r printed are its ``pooled_cycles`` rows.
    max_points : int
        At most this many points are drawn per panel (a fixed, seeded subsample).
    """
    _require(points, ["tempo_ms", "vision", DE, DV], "Fig. 8.5 points")
    fits = energy_loop_fits(energy_loop)
    if fits.empty:
        raise FigureUnavailable("stats/energy_loop.csv has no pooled_cycles regression")
    tempi = sorted(set(_tempi(points)) | set(_tempi(fits)))
    fig = _new((7.2, 4.6))
    axes = fig.subplots(2, len(tempi), sharex=True, sharey=True, squeeze=False)
    rng = np.random.default_rng(0)
    lim = np.nanpercentile(np.abs(np.r_[points[DE], points[DV]]), 99.5)
    for i, vision in enumerate(("with", "without")):
        for j, tempo in enumerate(tempi):
            ax = axes[i, j]
            g = points[(points["vision"].astype(str) == vision) & (points["tempo_ms"].astype(int) == tempo)]
            x, y = g[DE].to_numpy(float), g[DV].to_numpy(float)
            if x.size > max_points:
                k = rng.choice(x.size, max_points, replace=False)
                x, y = x[k], y[k]
            ax.scatter(x, y, s=2, color=VISION_STYLE[vision]["color"], alpha=0.35, linewidths=0, rasterized=True)
            f = fits[(fits["tempo_ms"] == tempo) & (fits["vision"] == vision)]
            if len(f):
                f = f.iloc[0]
                xx = np.array([-lim, lim])
                ax.plot(
                    xx, f["intercept"] + f["slope"] * xx, color="tab:red" if vision == "with" else "tab:orange", lw=1.2
                )
                ax.set_title(f"Δt* = {tempo} ms\nslope {f['slope']:.2f}, r = {f['r']:.2f}", fontsize=8)
            else:
                ax.set_title(f"Δt* = {tempo} ms\nno regression", fontsize=8)
            if j == 0:
                ax.set_ylabel(f"{vision} vision", fontweight="bold")
            ax.axhline(0, color="0.8", lw=0.5, zorder=0)
            ax.axvline(0, color="0.8", lw=0.5, zorder=0)
    fig.supxlabel("Δ puck energy at mid-flight k−1→k [%]", fontsize=9)
    fig.supylabel("Δ arm velocity at impact k [%]", fontsize=9)
    axes[0, 0].set_xlim(-lim, lim)
    axes[0, 0].set_ylim(-lim, lim)
    return fig


# --------------------------------------------------------------------------- Fig. C.4, C.5


def _hv_to_deg(h, v):
    """(sinθ·cosφ, −sinφ) → (θ, φ) in degrees (thesis C.17)."""
    phi = np.arcsin(np.clip(-np.asarray(v, float), -1, 1))
    theta = np.arcsin(np.clip(np.asarray(h, float) / np.cos(phi), -1, 1))
    return np.degrees(theta), np.degrees(phi)


@_styled
def fig_c_4(fit: pd.DataFrame) -> Figure:
    """Calibration fit: target (dashed red) vs calibrated eye-in-head angle (solid blue), error (green).

    Samples not used in the fit are drawn as gaps. The x axis is ``time_s`` when
    the file has it, else the sample index.
    """
    _require(fit, ["eye", "target_h", "target_v", "fitted_h", "fitted_v"], "examples/fig_c_4.parquet")
    eyes = [e for e in ("left", "right") if (fit["eye"].astype(str) == e).any()]
    fig = _new((7.2, 4.0))
    axes = fig.subplots(2, len(eyes), sharex=True, squeeze=False)
    for j, eye in enumerate(eyes):
        g = fit[fit["eye"].astype(str) == eye]
        has_t = "time_s" in g.columns
        t = g["time_s"].to_numpy(float) if has_t else np.arange(len(g), dtype=float)
        used = g["used"].to_numpy(bool) if "used" in g.columns else np.ones(len(g), bool)
        th_t, ph_t = _hv_to_deg(g["target_h"], g["target_v"])
        th_f, ph_f = _hv_to_deg(g["fitted_h"], g["fitted_v"])
        for i, (tar, fitv, name) in enumerate(((th_t, th_f, "θ"), (ph_t, ph_f, "φ"))):
            ax = axes[i, j]
            tar = np.where(used, tar, np.nan)
            fitv = np.where(used, fitv, np.nan)
            ax.plot(t, fitv, color="tab:blue", lw=0.9, label="eye after calibration")
            ax.plot(t, tar, color="tab:red", lw=0.9, ls="--", label="target")
            ax.plot(t, tar - fitv, color="tab:green", lw=0.9, label="error")
            err = tar - fitv
            ax.set_title(f"{eye} eye, {name}: error {np.nanmean(err):.2f} ± {np.nanstd(err, ddof=1):.2f} deg")
            ax.set_ylabel(f"{name} [deg]")
            if i == 1:
                ax.set_xlabel("time [s]" if has_t else "sample")
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncols=3, frameon=False)
    return fig


@_styled
def fig_c_5(head: pd.DataFrame) -> Figure:
    """Head Fick angles θ_h (blue solid), φ_h (red dash-dot), ψ_h (green dashed) of the three patterns."""
    _require(head, ["pattern", "time_s", "theta_h_deg", "phi_h_deg", "psi_h_deg"], "examples/fig_c_5.parquet")
    pats = sorted(int(p) for p in pd.unique(head["pattern"]))
    fig = _new((6.0, 1.9 * len(pats) + 0.4))
    axes = fig.subplots(len(pats), 1, sharex=False, squeeze=False)[:, 0]
    for ax, p in zip(axes, pats, strict=True):
        g = head[head["pattern"].astype(int) == p].sort_values("time_s")
        t = g["time_s"].to_numpy(float)
        t = t - t[0]
        ax.plot(t, g["theta_h_deg"], color="tab:blue", lw=1.0, ls="-", label=r"$\theta_h$")
        ax.plot(t, g["phi_h_deg"], color="tab:red", lw=1.0, ls="-.", label=r"$\phi_h$")
        ax.plot(t, g["psi_h_deg"], color="tab:green", lw=1.0, ls="--", label=r"$\psi_h$")
        ax.set_title(f"pattern {p}")
        ax.set_ylabel("head angle [deg]")
    axes[-1].set_xlabel("time [s]")
    h, lab = axes[0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncols=3, frameon=False)
    return fig
