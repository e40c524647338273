"""``build_report``: tables, figures and report.html from a DERIV directory.

The report shows what the statistics computed: every number it prints comes
from the statistics tables (``stats/*.csv``, written by ``juggle run``) and is
never recomputed; the cycle table gives only the raw distributions (Fig. 8.3
histograms, Fig. 8.5 scatter, quality control). The settings that shape the
results (the confidence level, the energy-loop normalisation, the Table 8.2
thresholds) come from the run's configuration (``config.toml``) and are
printed wherever they apply.

Inputs (DERIV, described in docs/outputs.md): cycles.parquet and config.toml
(required), stats/*.csv, provenance.json, and the optional impacts.parquet,
recordings.csv, calibration.csv, gaze_validation.csv, examples/*.parquet. An
absent or unreadable optional file is said so in the report in place of what
it would have given (never silently omitted).

Outputs (``out_dir``, default DERIV): ``tables/table_{8_1,8_2,8_3,c_1,c_2}.csv``
and ``.md``, ``figures/fig_{8_2..8_7,c_4,c_5}.png`` and ``.svg``, ``report.html``,
and config.toml / provenance.json with the bytes read. Identical inputs give
identical files (no timestamps anywhere).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pandas as pd

import juggle_analysis
from juggle_analysis import stats as st
from juggle_analysis.io.errors import RecordingFormatError

from . import decomposition as D
from . import figures as F
from ._files import atomic_write as _atomic_write
from .compare import comparison
from .html import FigureItem, ReportContent, TestItem, render_report
from .inputs import (
    CONFIG_FILE,
    PROVENANCE_FILE,
    Provenance,
    RunConfig,
    parse_config,
    parse_provenance,
    read_config,
    read_provenance,
    read_stats,
)
from .tables import table_notes, write_tables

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

#: the [stats] keys the report prints (each must be in config.toml)
REPORT_KEYS = ("ci_level", "normalise_by", "sync_threshold", "decoupled_threshold")
_GROUP_WORDS = {"subject": "subject", "tempo_ms": "tempo", "vision": "vision"}


def normalisation_words(normalise_by) -> str:
    """``["subject", "tempo_ms", "vision"]`` -> "subject × tempo × vision" (the energy-loop mean cells)."""
    return " × ".join(_GROUP_WORDS.get(str(c), str(c)) for c in normalise_by) or "(no grouping)"


def captions(stats_config: dict) -> dict[str, tuple[str, str]]:
    """Title and caption of each figure, with the run's settings where they apply."""
    ci = F.ci_percent(stats_config["ci_level"])
    norm = normalisation_words(stats_config["normalise_by"])
    means = (
        f"Mean ± {ci} confidence interval of the mean over the pooled selected cycles "
        "(stats/condition_means.csv; [stats] ci_level)."
    )
    return {
        D.FIG_ID: D.CAPTION,
        "fig_8_2": (
            "Figure 8.2 — typical slow and fast block",
            "Left: slow tempo; right: fast tempo (with vision). Top: right and left arm angles (red, blue; thick "
            "where the arm is at rest), puck angle θ (black) and the gaze–table intersection angle (gray); dotted "
            "vertical lines are impacts. Bottom: arm angular velocities; black dots mark the velocity peak around "
            "each impact. Angles from +y, counter-clockwise positive (docs/outputs.md, conventions).",
        ),
        "fig_8_3": (
            "Figure 8.3 — distributions of the synchronisation index per tempo",
            "Histograms of the sync index cos φ̂ of the selected cycles with vision, one panel per tempo "
            "(percentage of the cycles of that tempo).",
        ),
        "fig_8_4": (
            "Figure 8.4 — synchronisation index and activity period vs tempo",
            "Sync index (top) and activity period of the impacting arm (bottom) by tempo, with vision (black) "
            f"and without (gray). {means}",
        ),
        "fig_8_5": (
            "Figure 8.5 — energy feedback loop",
            "Relative deviation of the arm velocity at impact k (Δv, %) against the relative deviation of the "
            f"puck energy at mid-flight k−1→k (ΔE, %), normalised per {norm} ([stats] normalise_by), one panel "
            "per tempo (columns) and vision condition (rows: with, without). Lines, slopes and r: the OLS fits "
            "of stats/energy_loop.csv (the slope is the feedback gain from energy to arm velocity). At most 4000 "
            "points are drawn per panel; the fits use every cycle.",
        ),
        "fig_8_6": (
            "Figure 8.6 — squared velocity of the impacting arm",
            "Mean of v² of the impacting arm over a complete arm cycle (two flights), by tempo, with vision "
            f"(black) and without (gray). {means}",
        ),
        "fig_8_7": (
            "Figure 8.7 — arm acceleration at impact",
            "Acceleration of the impacting arm at impact (negative = decelerating), by tempo, with vision "
            f"(black) and without (gray). {means}",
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
    "condition_means": "Condition means ± CI",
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


def run_settings(run_config: RunConfig) -> dict:
    """The validated ``[stats]`` configuration of the run (``juggle_analysis.stats.make_config``).

    Every key of :data:`REPORT_KEYS` must be in config.toml: the report prints them and
    never assumes a default for a run that did not record it.
    """
    section = run_config.stats
    missing = [k for k in REPORT_KEYS if k not in section]
    if missing:
        raise RecordingFormatError(CONFIG_FILE, f"[stats] lacks {missing} (see docs/configuration.md)")
    try:
        return st.make_config(section)
    except ValueError as exc:
        raise RecordingFormatError(CONFIG_FILE, f"[stats]: {exc}") from None


def _consistency_notes(all_stats: dict, scfg: dict, run_config: RunConfig, prov: Provenance | None) -> list[str]:
    """Say so when the statistics, the configuration and the provenance are not from the same run."""
    notes = []
    cm = all_stats.get("condition_means")
    if cm is not None and "ci_level" in cm.columns and len(cm):
        levels = sorted(set(cm["ci_level"].astype(float)))
        if levels != [float(scfg["ci_level"])]:
            notes.append(
                f"stats/condition_means.csv holds intervals at ci_level {levels}, but config.toml says "
                f"{scfg['ci_level']:g}: the statistics and the configuration are not from the same run "
                "(rerun `juggle run`)."
            )
    if prov is not None and prov.config_sha256 and prov.config_sha256 != run_config.digest:
        notes.append(
            "provenance.json records another configuration (SHA-256 "
            f"{prov.config_sha256[:12]}…) than config.toml ({run_config.digest[:12]}…)."
        )
    return notes


def _test_items(all_stats: dict) -> list[TestItem]:
    tests: list[TestItem] = []
    for name in sorted(all_stats, key=lambda n: (list(TEST_TITLES).index(n) if n in TEST_TITLES else 99, n)):
        df = all_stats[name]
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
        tests.append(
            TestItem(name=name, title=TEST_TITLES.get(name, name), sentences=sentences, file=f"stats/{name}.csv")
        )
    return tests


def _stats_table(all_stats: dict, name: str) -> pd.DataFrame:
    if name not in all_stats:
        raise F.FigureUnavailable(f"stats/{name}.csv is absent")
    return all_stats[name]


def _figures(
    out: Path, cycles: pd.DataFrame, opt: dict, all_stats: dict, scfg: dict, decomp: pd.DataFrame | None = None
) -> list[FigureItem]:
    figs: list[FigureItem] = []
    fig_dir = out / "figures"
    caps = captions(scfg)
    selected = F.selected_cycles(cycles)

    def add_fig(fid, build):
        title, caption = caps[fid]
        short = title.split(" —")[0]
        try:
            res = build()
        except F.FigureUnavailable as exc:
            figs.append(FigureItem(fid, title, caption, None, f"{short} not drawn: {exc}"))
            return
        except Exception as exc:  # noqa: BLE001
            log.exception("%s failed", fid)
            figs.append(FigureItem(fid, title, caption, None, f"{short} failed: {type(exc).__name__}: {exc}"))
            return
        fig, more = res if isinstance(res, tuple) else (res, [])
        paths = F.save_figure(fig, fig_dir, fid)
        files = [f"figures/{fid}.png", f"figures/{fid}.svg"]
        figs.append(FigureItem(fid, title, caption, paths["png"].read_bytes(), None, list(more), files))

    def points():
        try:
            return st.energy_loop_points(cycles, scfg)
        except ValueError as exc:
            raise F.FigureUnavailable(f"the energy-loop points cannot be normalised: {exc}") from None

    def example(key, rel, fn):
        if opt[key] is None:
            raise F.FigureUnavailable(f"{rel} is absent or unreadable")
        return fn(opt[key])

    add_fig("fig_8_2", lambda: F.fig_8_2(opt["ex_slow"], opt["ex_fast"], opt["impacts"]))
    add_fig("fig_8_3", lambda: F.fig_8_3(selected))
    add_fig("fig_8_4", lambda: F.fig_8_4(_stats_table(all_stats, "condition_means")))
    add_fig("fig_8_5", lambda: F.fig_8_5(points(), _stats_table(all_stats, "energy_loop")))
    add_fig("fig_8_6", lambda: F.fig_8_6(_stats_table(all_stats, "condition_means")))
    add_fig("fig_8_7", lambda: F.fig_8_7(_stats_table(all_stats, "condition_means")))
    add_fig("fig_c_4", lambda: example("ex_c4", "examples/fig_c_4.parquet", F.fig_c_4))
    add_fig("fig_c_5", lambda: example("ex_c5", "examples/fig_c_5.parquet", F.fig_c_5))
    if decomp is not None:
        add_fig(D.FIG_ID, lambda: D.figure(decomp))
    return figs


def _provenance_rows(run_config: RunConfig, prov: Provenance | None) -> list[tuple[str, str]]:
    rows = [("report written by", f"juggle-analysis {juggle_analysis.__version__}")]
    if prov is None:
        rows.append(("study", f"not recorded ({PROVENANCE_FILE} is absent)"))
    else:
        rows.append(("analysis run by", f"juggle-analysis {prov.version}" if prov.version else "not recorded"))
        where = f" ({prov.study_path})" if prov.study_path else ""
        rows.append(("study", f"{prov.study_name or '(unnamed)'}{where}"))
    rows.append(("configuration", f"{CONFIG_FILE}, SHA-256 {run_config.digest}"))
    return rows


def _settings_rows(scfg: dict) -> list[tuple[str, str]]:
    return [
        ("[stats] ci_level", f"{scfg['ci_level']:g} (condition means: mean ± {F.ci_percent(scfg['ci_level'])} CI)"),
        (
            "[stats] normalise_by",
            f"{_toml_value(list(scfg['normalise_by']))} (energy loop: Δx% per "
            f"{normalisation_words(scfg['normalise_by'])})",
        ),
        ("[stats] sync_threshold", f"{scfg['sync_threshold']:g} (Table 8.2: synchronised when mean sync index ≥ it)"),
        ("[stats] decoupled_threshold", f"{scfg['decoupled_threshold']:g} (Table 8.2: decoupled when ≤ it)"),
        ("[stats] alpha", f"{scfg['alpha']:g} (significance level)"),
    ]


def _summary_rows(cycles: pd.DataFrame, rec: pd.DataFrame | None) -> list[tuple[str, str]]:
    sel = cycles["selected"].astype(bool)
    summary = [
        ("subjects", str(cycles["subject"].nunique())),
        ("sessions", str(cycles[["subject", "session"]].drop_duplicates().shape[0])),
        ("cycles (all impacts)", str(len(cycles))),
        ("selected cycles", str(int(sel.sum()))),
    ]
    if rec is not None and "status" in rec.columns:
        ok = rec["status"].astype(str) == "ok"
        summary.append(("recordings ok / failed", f"{int(ok.sum())} / {int((~ok).sum())}"))
    return summary


def _resolve_inputs(deriv: Path, stats, config, provenance):
    """(statistics, RunConfig, Provenance or None) from the arguments, else from DERIV."""
    all_stats = read_stats(deriv) if stats is None else dict(stats)
    if config is None:
        run_config = read_config(deriv)
    elif isinstance(config, RunConfig):
        run_config = config
    else:
        run_config = parse_config(str(config))
    if provenance is None:
        prov = read_provenance(deriv)
    elif isinstance(provenance, Provenance):
        prov = provenance
    else:
        prov = parse_provenance(str(provenance))
    return all_stats, run_config, prov


def build_report(deriv_dir, out_dir=None, *, stats=None, config=None, provenance=None) -> Path:
    """Tables, figures and report.html from the derivatives and their statistics; return the report.html path.

    Parameters
    ----------
    deriv_dir : path
        The derivatives (``juggle run --out``).
    out_dir : path, optional
        Where to write (default ``deriv_dir``).
    stats : mapping of str to DataFrame, optional
        The statistics tables by name; default: read ``deriv_dir/stats/*.csv``
        (:func:`juggle.reports.inputs.read_stats`).
    config : str or RunConfig, optional
        The run's configuration (config.toml text); default: read ``deriv_dir/config.toml``.
    provenance : str or Provenance, optional
        The run's provenance.json text; default: read ``deriv_dir/provenance.json`` (optional).

    Raises
    ------
    RecordingFormatError
        cycles.parquet or config.toml is missing or unreadable.
    """
    deriv = Path(deriv_dir)
    out = Path(out_dir) if out_dir is not None else deriv
    out.mkdir(parents=True, exist_ok=True)
    cycles, opt, inputs = load_deriv(deriv)
    all_stats, run_config, prov = _resolve_inputs(deriv, stats, config, provenance)
    scfg = run_settings(run_config)
    # the energy-loop decomposition has its own figure and section, not a place in the test list
    decomp = all_stats.pop(D.NAME, None)
    inputs.append(("stats/*.csv", "ok" if all_stats else "absent", f"{len(all_stats)} tables"))
    inputs.append((CONFIG_FILE, "ok", f"SHA-256 {run_config.digest[:12]}…"))
    inputs.append((PROVENANCE_FILE, "ok" if prov is not None else "absent", ""))
    notes = [] if all_stats else ["No statistics: stats/*.csv is absent (the statistics step of `juggle run` failed)."]
    notes += _consistency_notes(all_stats, scfg, run_config, prov)

    tables = write_tables(out, all_stats, opt["calibration"], opt["validation"], table_notes(scfg))
    figs = _figures(out, cycles, opt, all_stats, scfg, decomp)

    per_cond, excl = _qc(cycles)
    comp, comp_missing = None, None
    if not all_stats:
        comp_missing = "The comparison could not be made: no statistics (see the note at the top)."
    else:
        try:
            comp = comparison(all_stats)
        except Exception as exc:  # noqa: BLE001 - shown in the page
            log.exception("comparison failed")
            comp_missing = f"The comparison could not be made: {type(exc).__name__}: {exc}"
    rec = opt["recordings"]
    content = ReportContent(
        deriv_name=str(deriv.name or deriv),
        summary=_summary_rows(cycles, rec),
        inputs=inputs,
        recordings=rec,
        recordings_missing=None
        if rec is not None
        else "recordings.csv is absent or unreadable: no per-recording status.",
        cycles_per_condition=per_cond,
        exclusion_reasons=excl,
        tables=tables,
        figures=figs,
        tests=_test_items(all_stats),
        comparison=comp,
        comparison_missing=comp_missing,
        notes=notes,
        study_name=prov.study_name if prov is not None else "",
        provenance=_provenance_rows(run_config, prov),
        settings=_settings_rows(scfg),
        config_values=[(k, _toml_value(v)) for k, v in run_config.flat()],
        sections=[D.section_html(decomp)] if decomp is not None else [],
    )
    _atomic_write(out / CONFIG_FILE, run_config.text)
    if prov is not None:
        _atomic_write(out / PROVENANCE_FILE, prov.text)
    path = out / "report.html"
    _atomic_write(path, render_report(content))
    return path


def _toml_value(v) -> str:
    """A configuration value as it reads in config.toml."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return repr(v)
