"""``build_report``: stats, tables, figures and report.html from a DERIV directory (SPEC §6).

Inputs (DERIV): cycles.parquet (required), and the optional impacts.parquet,
recordings.csv, calibration.csv, gaze_validation.csv, examples/*.parquet
(docs/design.md). An absent or unreadable optional file is said so in the
report in place of what it would have given (never silently omitted).

Outputs (``out_dir``, default DERIV): ``stats/<name>.csv`` (every tidy table of
``juggle_analysis.stats.run_all_stats``), ``tables/table_{8_1,8_2,8_3,c_1,c_2}.csv``
and ``.md``, ``figures/fig_{8_2..8_7,c_4,c_5}.png`` and ``.svg``, ``report.html``.
Identical inputs give identical files (no timestamps anywhere).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

from juggle_analysis.io.errors import RecordingFormatError

from . import decomposition as D
from . import figures as F
from ._files import atomic_write as _atomic_write
from ._files import write_csv as _write_csv
from .compare import comparison
from .html import FigureItem, ReportContent, TestItem, render_report
from .tables import write_tables

log = logging.getLogger(__name__)

OPTIONAL = {
    "impacts": "impacts.parquet",
    "recordings": "recordings.csv",
    "calibration": "calibration.csv",
    "validation": "gaze_validation.csv",
    "ex_slow": "examples/fig_8_2_slow.parquet",
    "ex_fast": "examples/fig_8_2_fast.parquet",
    "ex_c4": "examples/fig_c_4.parquet",
    "ex_c5": "examples/fig_c_5.parquet",
}

CAPTIONS = {
    D.FIG_ID: D.CAPTION,
    "fig_8_2": (
        "Figure 8.2 — typical slow and fast block",
        "Left: slow tempo; right: fast tempo (with vision). Top: right and left arm angles (red, blue; thick "
        "where the arm is at rest), puck angle θ (black) and the gaze–table intersection angle (gray); dotted "
        "vertical lines are impacts. Bottom: arm angular velocities; black dots mark the velocity peak around "
        "each impact. Angles from +y, counter-clockwise positive (SPEC §2).",
    ),
    "fig_8_3": (
        "Figure 8.3 — distributions of the synchronisation index per tempo",
        "Histograms of the sync index cos φ̂ of the selected cycles with vision, one panel per tempo "
        "(percentage of the cycles of that tempo).",
    ),
    "fig_8_4": (
        "Figure 8.4 — synchronisation index and activity period vs tempo",
        "Sync index (top) and activity period of the impacting arm (bottom) by tempo, with vision (black) "
        "and without (gray). Mean ± 95 % confidence interval of the mean over the pooled selected cycles.",
    ),
    "fig_8_5": (
        "Figure 8.5 — energy feedback loop",
        "Relative deviation of the arm velocity at impact k (Δv, %) against the relative deviation of the "
        "puck energy at mid-flight k−1→k (ΔE, %), normalised per subject × tempo × vision, one panel per "
        "tempo (columns) and vision condition (rows: with, without). Lines: OLS fits; the slope (the "
        "feedback gain from energy to arm velocity) and r are given above each panel. At most 4000 points "
        "are drawn per panel; the fits use every cycle.",
    ),
    "fig_8_6": (
        "Figure 8.6 — squared velocity of the impacting arm",
        "Mean of v² of the impacting arm over a complete arm cycle (two flights), by tempo, with vision "
        "(black) and without (gray). Mean ± 95 % CI.",
    ),
    "fig_8_7": (
        "Figure 8.7 — arm acceleration at impact",
        "Acceleration of the impacting arm at impact (negative = decelerating), by tempo, with vision "
        "(black) and without (gray). Mean ± 95 % CI.",
    ),
    "fig_c_4": (
        "Figure C.4 — calibration fit",
        "Target direction (dashed red) and calibrated eye-in-head direction (solid blue) of one calibration "
        "recording, θ (top) and φ (bottom), per eye; green: their difference. Samples excluded from the fit "
        "are left as gaps.",
    ),
    "fig_c_5": (
        "Figure C.5 — head motion of the three validation patterns",
        "Head Fick angles θ_h (blue, solid), φ_h (red, dash-dot) and ψ_h (green, dashed) for patterns 1 "
        "(horizontal then vertical), 2 (circle) and 3 (∞ with torsion).",
    ),
}

TEST_TITLES = {
    "database_counts": "Database counts",
    "exclusion_reasons": "Exclusion reasons",
    "lilliefors": "Normality (Lilliefors)",
    "kruskal_wallis": "Kruskal–Wallis tests",
    "rm_anova": "Repeated-measures ANOVA (tempo × vision)",
    "posthoc_tukey": "Post hoc: Tukey HSD",
    "posthoc_paired_holm": "Post hoc: paired comparisons (Holm)",
    "f_ratio": "F-ratio of energy variances (Table 8.3)",
    "energy_loop": "Energy feedback loop regressions (Fig. 8.5)",
    "homogeneity_of_slopes": "Homogeneity of slopes (ΔE × vision)",
    "per_subject_sync_anova": "Per-subject ANOVA of the sync index on tempo",
    "friedman": "Friedman tests (subject level)",
    "mixed_models": "Mixed models (subject random effect)",
    "condition_means": "Condition means ± 95 % CI",
    "modes": "Behaviour modes (Table 8.2)",
}


def _read_optional(path: Path):
    """(DataFrame or None, status, note)."""
    if not path.exists():
        return None, "absent", ""
    try:
        df = (
            pd.read_parquet(path)
            if path.suffix == ".parquet"
            else pd.read_csv(
                path, dtype={"subject": str, "session": str, "error": str}, keep_default_na=False, na_values=[""]
            )
        )
    except Exception as exc:  # noqa: BLE001 - reported in the page
        return None, "unreadable", f"{type(exc).__name__}: {exc}"
    return df, "ok", f"{len(df)} rows"


def load_deriv(deriv_dir) -> tuple[pd.DataFrame, dict, list]:
    """cycles (all rows), the optional tables (None when absent) and the input status rows."""
    d = Path(deriv_dir)
    cpath = d / "cycles.parquet"
    if not cpath.exists():
        raise RecordingFormatError(cpath, "cycles.parquet is missing: run `juggle run` first")
    try:
        cycles = pd.read_parquet(cpath)
    except Exception as exc:  # noqa: BLE001
        raise RecordingFormatError(cpath, f"cannot read: {exc}") from exc
    need = ["subject", "session", "run", "tempo_ms", "vision", "selected"]
    missing = [c for c in need if c not in cycles.columns]
    if missing:
        raise RecordingFormatError(cpath, f"missing columns {missing}")
    status = [("cycles.parquet", "ok", f"{len(cycles)} rows, {int(cycles['selected'].astype(bool).sum())} selected")]
    opt = {}
    for key, rel in OPTIONAL.items():
        df, st, note = _read_optional(d / rel)
        opt[key] = df
        status.append((rel, st, note))
    return cycles, opt, status


def _qc(cycles: pd.DataFrame):
    sel = cycles["selected"].astype(bool)
    g = cycles.assign(_sel=sel).groupby(["tempo_ms", "vision"], sort=True)
    per = g.agg(cycles=("_sel", "size"), selected=("_sel", "sum"), subjects=("subject", "nunique")).reset_index()
    per["selected_pct"] = 100.0 * per["selected"] / per["cycles"]
    tot = pd.DataFrame(
        [
            {
                "tempo_ms": "all",
                "vision": "all",
                "cycles": int(len(cycles)),
                "selected": int(sel.sum()),
                "subjects": int(cycles["subject"].nunique()),
                "selected_pct": 100.0 * sel.mean() if len(cycles) else np.nan,
            }
        ]
    )
    per = pd.concat([per.astype({"tempo_ms": object}), tot], ignore_index=True)
    excl = None
    if "exclusion_reason" in cycles.columns:
        r = cycles.loc[~sel, "exclusion_reason"].fillna("(no reason given)").astype(str)
        r = r.where(r.str.len() > 0, "(no reason given)")
        excl = r.value_counts().rename_axis("exclusion_reason").reset_index(name="cycles")
        excl = excl.sort_values(["cycles", "exclusion_reason"], ascending=[False, True], ignore_index=True)
        excl["pct_of_excluded"] = 100.0 * excl["cycles"] / max(int((~sel).sum()), 1)
    return per, excl


def _decomposition(all_stats: dict, deriv: Path, out: Path) -> pd.DataFrame | None:
    """The energy-loop decomposition table: from the stats (taken out of the generic test list) or
    DERIV/stats/energy_loop_decomposition.csv; written to OUT/stats/; None when neither has it."""
    rel = f"stats/{D.NAME}.csv"
    df = all_stats.pop(D.NAME, None)
    if df is None and (deriv / rel).is_file():
        try:
            df = pd.read_csv(deriv / rel, dtype={"subject": str}, keep_default_na=False, na_values=[""])
        except Exception:  # noqa: BLE001 - the section says it is missing
            log.exception("cannot read %s", rel)
            return None
    if df is not None and (out != deriv or not (deriv / rel).is_file()):
        _write_csv(df, out / rel)
    return df


def build_report(deriv_dir, out_dir=None, config=None, *, stats_module=None) -> Path:  # noqa: C901
    """Regenerate stats, tables, figures and report.html from DERIV; return the report.html path.

    ``config`` is passed to ``run_all_stats``. ``stats_module`` (default
    ``juggle_analysis.stats``) is the statistics implementation.
    """
    if stats_module is None:
        from juggle_analysis import stats as stats_module
    st = stats_module
    deriv = Path(deriv_dir)
    out = Path(out_dir) if out_dir is not None else deriv
    out.mkdir(parents=True, exist_ok=True)
    cycles, opt, inputs = load_deriv(deriv)
    selected = F.selected_cycles(cycles)
    notes = []

    # ------------------------------------------------------------- statistics
    tests: list[TestItem] = []
    try:
        all_stats = st.run_all_stats(cycles, config)
    except Exception as exc:  # noqa: BLE001 - shown in the page
        log.exception("run_all_stats failed")
        all_stats = {}
        notes.append(f"The statistics could not be computed: {type(exc).__name__}: {exc}")
    decomp = _decomposition(all_stats, deriv, out)
    for name in sorted(all_stats, key=lambda n: (list(TEST_TITLES).index(n) if n in TEST_TITLES else 99, n)):
        df = all_stats[name]
        rel = f"stats/{name}.csv"
        _write_csv(df, out / rel)
        sentences = []
        for _, row in df.iterrows():
            try:
                text = st.describe(row)
            except Exception as exc:  # noqa: BLE001
                text = f"(could not describe row: {exc})"
            cond = str(row.get("condition", "") or "")
            if cond and str(row.get("effect", "") or "") and not text.startswith(cond):
                text = f"[{cond}] {text}"
            group = " — ".join(x for x in (str(row.get("variable", "") or ""), str(row.get("test", "") or "")) if x)
            sentences.append((group, str(row.get("level", "") or ""), text))
        tests.append(TestItem(name=name, title=TEST_TITLES.get(name, name), sentences=sentences, file=rel))

    # ------------------------------------------------------------- tables
    tables = write_tables(st, out, cycles, opt["calibration"], opt["validation"], config)

    # ------------------------------------------------------------- figures
    figs: list[FigureItem] = []
    fig_dir = out / "figures"

    def add_fig(fid, build, extra_notes=()):
        title, caption = CAPTIONS[fid]
        try:
            res = build()
        except F.FigureUnavailable as exc:
            figs.append(FigureItem(fid, title, caption, None, f"{title.split(' —')[0]} not drawn: {exc}"))
            return None
        except Exception as exc:  # noqa: BLE001
            log.exception("%s failed", fid)
            figs.append(
                FigureItem(fid, title, caption, None, f"{title.split(' —')[0]} failed: {type(exc).__name__}: {exc}")
            )
            return None
        fig, more = res if isinstance(res, tuple) else (res, None)
        paths = F.save_figure(fig, fig_dir, fid)
        item_notes = list(extra_notes) + (more if isinstance(more, list) else [])
        figs.append(
            FigureItem(
                fid,
                title,
                caption,
                paths["png"].read_bytes(),
                None,
                item_notes,
                [f"figures/{fid}.png", f"figures/{fid}.svg"],
            )
        )
        return more

    add_fig("fig_8_2", lambda: F.fig_8_2(opt["ex_slow"], opt["ex_fast"], opt["impacts"]))
    add_fig("fig_8_3", lambda: F.fig_8_3(selected))
    add_fig("fig_8_4", lambda: F.fig_8_4(selected))
    add_fig("fig_8_5", lambda: F.fig_8_5(selected))
    add_fig("fig_8_6", lambda: F.fig_8_6(selected))
    add_fig("fig_8_7", lambda: F.fig_8_7(selected))

    def c4():
        if opt["ex_c4"] is None:
            raise F.FigureUnavailable("examples/fig_c_4.parquet is absent or unreadable")
        return F.fig_c_4(opt["ex_c4"])

    def c5():
        if opt["ex_c5"] is None:
            raise F.FigureUnavailable("examples/fig_c_5.parquet is absent or unreadable")
        return F.fig_c_5(opt["ex_c5"])

    add_fig("fig_c_4", c4)
    add_fig("fig_c_5", c5)
    if decomp is not None:
        add_fig(D.FIG_ID, lambda: D.figure(decomp))

    # ------------------------------------------------------------- QC, comparison, page
    per_cond, excl = _qc(cycles)
    comp, comp_missing = None, None
    if not all_stats:
        comp_missing = "The comparison could not be computed: no statistics (see the note at the top)."
    else:
        try:
            comp = comparison(all_stats)
        except Exception as exc:  # noqa: BLE001 - shown in the page
            log.exception("comparison failed")
            comp_missing = f"The comparison could not be computed: {type(exc).__name__}: {exc}"
    rec = opt["recordings"]
    summary = [
        ("subjects", str(cycles["subject"].nunique())),
        ("sessions", str(cycles[["subject", "session"]].drop_duplicates().shape[0])),
        ("cycles (all impacts)", str(len(cycles))),
        ("selected cycles", str(len(selected))),
    ]
    if rec is not None and "status" in rec.columns:
        summary.append(
            (
                "recordings ok / failed",
                f"{int((rec['status'].astype(str) == 'ok').sum())} / {int((rec['status'].astype(str) != 'ok').sum())}",
            )
        )
    content = ReportContent(
        deriv_name=str(deriv.name or deriv),
        summary=summary,
        inputs=inputs,
        recordings=rec,
        recordings_missing=None
        if rec is not None
        else "recordings.csv is absent or unreadable: no per-recording status.",
        cycles_per_condition=per_cond,
        exclusion_reasons=excl,
        tables=tables,
        figures=figs,
        tests=tests,
        comparison=comp,
        comparison_missing=comp_missing,
        notes=notes,
        sections=[D.section_html(decomp)] if decomp is not None else [],
    )
    path = out / "report.html"
    _atomic_write(path, render_report(content))
    return path
