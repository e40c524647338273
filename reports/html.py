"""report.html: one self-contained page (inline CSS, figures as data: URIs, no script, no fetch).

``render_report(report: ReportContent) -> str``. Every piece of text that comes
from the data (subject IDs, file names, error messages, table cells) goes
through ``html.escape``.
"""

from __future__ import annotations

import base64
import html
import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd


@dataclass
class TableItem:
    id: str
    title: str
    df: pd.DataFrame | None
    missing: str | None = None  # why the table is absent
    files: list[str] = field(default_factory=list)  # relative paths of its CSV/MD
    notes: list[str] = field(default_factory=list)  # the settings it depends on


@dataclass
class FigureItem:
    id: str
    title: str
    caption: str
    png: bytes | None
    missing: str | None = None
    notes: list[str] = field(default_factory=list)
    files: list[str] = field(default_factory=list)


@dataclass
class TestItem:
    name: str
    title: str
    sentences: list[tuple[str, str, str]]  # (group: "variable — test", level, sentence)
    file: str | None = None
    missing: str | None = None


@dataclass
class ReportContent:
    deriv_name: str
    summary: list[tuple[str, str]]
    inputs: list[tuple[str, str, str]]  # (file, status, note)
    recordings: pd.DataFrame | None
    recordings_missing: str | None
    cycles_per_condition: pd.DataFrame | None
    exclusion_reasons: pd.DataFrame | None
    tables: list[TableItem]
    figures: list[FigureItem]
    tests: list[TestItem]
    comparison: pd.DataFrame | None
    comparison_missing: str | None = None
    notes: list[str] = field(default_factory=list)
    sections: list[str] = field(default_factory=list)  # extra HTML sections, before the thesis comparison
    study_name: str = ""
    provenance: list[tuple[str, str]] = field(default_factory=list)  # (what, value): software, study, config
    settings: list[tuple[str, str]] = field(default_factory=list)  # the settings that shape the results
    config_values: list[tuple[str, str]] = field(default_factory=list)  # every key of config.toml


CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif;margin:0 auto;max-width:1100px;
padding:1em 2em;color:#222;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
h3{margin-top:1.4em}
table{border-collapse:collapse;margin:.5em 0 1em;font-size:.85em}
th,td{border:1px solid #ccc;padding:.2em .5em;text-align:right;vertical-align:top}
th{background:#f3f3f3}td.t,th.t{text-align:left}
tr.failed td{background:#fde8e8}
.missing{background:#fff6d8;border-left:4px solid #e0b000;padding:.4em .8em}
.note{color:#555;font-size:.9em}
figure{margin:1em 0 2em}figure img{max-width:100%;height:auto;border:1px solid #eee}
figcaption{font-size:.9em;color:#333;margin-top:.3em}
nav ul{columns:2}code{font-size:.9em}
.ok{color:#176117}.bad{color:#a01010;font-weight:bold}
table.thesis thead th{text-align:center}ul.tests li{margin:.15em 0}p.grp{font-weight:600;margin:.6em 0 .1em}.tw{overflow-x:auto;max-width:100%}
"""  # noqa: E501


def esc(x) -> str:
    """Escape any value for HTML text or attribute context."""
    return html.escape("" if x is None else str(x), quote=True)


def fmt(x, digits: int = 3) -> str:
    """A cell value as text: integers plain, floats to ``digits`` significant digits, NaN empty."""
    if x is None:
        return ""
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        if not math.isfinite(float(x)):
            return "" if math.isnan(float(x)) else str(x)
        v = float(x)
        if v == int(v) and abs(v) < 1e6:
            return str(int(v))
        if abs(v) >= 1000:
            return f"{v:.0f}"
        return f"{v:.{digits + 1}g}" if abs(v) >= 1 else f"{v:.{digits}g}"
    try:
        if pd.isna(x):
            return ""
    except (TypeError, ValueError):
        pass
    return str(x)


def df_html(df: pd.DataFrame, classes: str = "", row_class=None, text_cols=None) -> str:
    """A DataFrame as an escaped HTML table (index dropped)."""
    text_cols = set(
        text_cols or [c for c in df.columns if df[c].dtype == object or str(df[c].dtype) in ("str", "string")]
    )
    out = [f'<div class="tw"><table class="{esc(classes)}"><thead><tr>']
    out += [f'<th class="{"t" if c in text_cols else ""}">{esc(c)}</th>' for c in df.columns]
    out.append("</tr></thead><tbody>")
    for i, row in enumerate(df.itertuples(index=False)):
        rc = row_class(df.iloc[i]) if row_class else ""
        out.append(f'<tr class="{esc(rc)}">' if rc else "<tr>")
        for c, v in zip(df.columns, row, strict=True):
            cls = ' class="t"' if c in text_cols else ""
            out.append(f"<td{cls}>{esc(fmt(v))}</td>")
        out.append("</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def fmt_fixed(x, col=None) -> str:
    """Thesis-table number: p-values to 2 significant digits, else 2 decimals (1 from 100, 0 from 1000)."""
    last = col[-1] if isinstance(col, tuple) else col
    if isinstance(x, (float, np.floating)) and math.isfinite(float(x)) and not float(x).is_integer():
        v = float(x)
        if str(last) == "p":
            return f"{v:.2g}"
        d = 2 if abs(v) < 100 else 1 if abs(v) < 1000 else 0
        t = f"{v:.{d}f}"
        return "0" if t.strip("-0.") == "" else t
    return fmt(x)


def _label(x) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else str(x)


def table_html(df: pd.DataFrame) -> str:
    """A thesis-style table: its index as leading columns, MultiIndex headers as spanning rows."""
    idx_names = [_label(n) for n in df.index.names]
    show_index = not (isinstance(df.index, pd.RangeIndex) and not any(idx_names))
    n_idx = df.index.nlevels if show_index else 0
    cols = list(df.columns)
    levels = df.columns.nlevels
    out = ['<div class="tw"><table class="thesis"><thead>']
    for lv in range(levels):
        out.append("<tr>")
        if n_idx:
            if lv == levels - 1:
                out += [f'<th class="t">{esc(n)}</th>' for n in idx_names]
            else:
                out.append(f'<th colspan="{n_idx}"></th>')
        j = 0
        while j < len(cols):
            key = cols[j][: lv + 1] if levels > 1 else (cols[j],)
            k = j + 1
            while k < len(cols) and (cols[k][: lv + 1] if levels > 1 else (cols[k],)) == key and lv < levels - 1:
                k += 1
            lab = key[-1]
            span = f' colspan="{k - j}"' if k - j > 1 else ""
            out.append(f"<th{span}>{esc(_label(lab))}</th>")
            j = k
        out.append("</tr>")
    out.append("</thead><tbody>")
    prev = ()
    for i in range(len(df)):
        out.append("<tr>")
        if n_idx:
            lab = df.index[i] if isinstance(df.index[i], tuple) else (df.index[i],)
            same = True
            for li, x in enumerate(lab):
                same = same and li < len(prev) and prev[li] == x and li < len(lab) - 1
                out.append(f'<th class="t">{"" if same else esc(_label(x))}</th>')
            prev = lab
        out += [f"<td>{esc(fmt_fixed(v, c))}</td>" for v, c in zip(df.iloc[i].tolist(), cols, strict=True)]
        out.append("</tr>")
    out.append("</tbody></table></div>")
    return "".join(out)


def _missing(text: str) -> str:
    return f'<p class="missing">{esc(text)}</p>'


def _files(files) -> str:
    if not files:
        return ""
    return '<p class="note">Files: ' + ", ".join(f"<code>{esc(f)}</code>" for f in files) + "</p>"


def render_report(r: ReportContent) -> str:  # noqa: C901
    """The whole page as a string."""
    p = [
        '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        '<meta http-equiv="Content-Security-Policy" '
        "content=\"default-src 'none'; img-src data:; style-src 'unsafe-inline'\">",
        f"<title>Juggling report — {esc(r.study_name or r.deriv_name)}</title><style>{CSS}</style></head><body>",
    ]
    study = f"Study <b>{esc(r.study_name)}</b>, derivatives" if r.study_name else "Derivatives"
    p.append(
        f'<h1>Bimanual impact juggling — report</h1><p class="note">{study} <code>{esc(r.deriv_name)}</code>. '
        "Drawn from the derivatives and their statistics (<code>stats/*.csv</code>), never recomputed. Tables, "
        "figures and tests follow Ronsse's thesis, §8.3 and Appendix C.3. The files, their columns and units are "
        "described in docs/outputs.md, the settings in docs/configuration.md, the analysis choices in "
        "docs/analysis.md (juggle-analysis documentation).</p>"
    )
    p.append(
        "<nav><ul>"
        + "".join(
            f'<li><a href="#{a}">{esc(b)}</a></li>'
            for a, b in (
                ("summary", "Summary"),
                ("provenance", "Provenance and settings"),
                ("qc", "Quality control"),
                ("tables", "Tables"),
                ("figures", "Figures"),
                ("tests", "Statistical tests"),
                ("thesis", "Comparison with the thesis"),
            )
        )
        + "</ul></nav>"
    )

    p.append('<h2 id="summary">Summary</h2><table>')
    p += [f'<tr><th class="t">{esc(k)}</th><td class="t">{esc(v)}</td></tr>' for k, v in r.summary]
    p.append("</table>")
    for n in r.notes:
        p.append(f'<p class="note">{esc(n)}</p>')

    # ---------------------------------------------------------------- provenance
    p.append('<h2 id="provenance">Provenance and settings</h2><table>')
    p += [f'<tr><th class="t">{esc(k)}</th><td class="t">{esc(v)}</td></tr>' for k, v in r.provenance]
    p.append("</table><h3>Settings that shape the results</h3><table>")
    p += [f'<tr><th class="t">{esc(k)}</th><td class="t">{esc(v)}</td></tr>' for k, v in r.settings]
    p.append("</table>")
    if r.config_values:
        p.append(f"<details><summary>Every configuration value ({len(r.config_values)} keys)</summary><table>")
        p += [
            f'<tr><th class="t">{esc(k)}</th><td class="t"><code>{esc(v)}</code></td></tr>' for k, v in r.config_values
        ]
        p.append("</table></details>")

    # ---------------------------------------------------------------- QC
    p.append('<h2 id="qc">Quality control</h2><h3>Input files</h3>')
    p.append(df_html(pd.DataFrame(r.inputs, columns=["file", "status", "note"]), text_cols={"file", "status", "note"}))
    p.append("<h3>Recordings</h3>")
    if r.recordings is None:
        p.append(_missing(r.recordings_missing or "recordings.csv is absent"))
    else:
        rec = r.recordings
        st = rec["status"].astype(str) if "status" in rec.columns else pd.Series([], dtype=str)
        n_ok, n_bad = int((st == "ok").sum()), int((st != "ok").sum())
        cls = "ok" if n_bad == 0 else "bad"
        p.append(f'<p><span class="ok">{n_ok} recording(s) ok</span>, <span class="{cls}">{n_bad} failed</span>.</p>')
        if "task" in rec.columns and len(rec):
            by = rec.assign(status=st).groupby(["task", "status"], sort=True).size().unstack(fill_value=0)
            by = by.reset_index().rename_axis(None, axis=1)
            p.append(df_html(by, text_cols={"task"}))
        failed = rec[st != "ok"]
        if len(failed):
            p.append("<h3>Failed recordings</h3>")
            p.append(df_html(failed, classes="failed", row_class=lambda _r: "failed", text_cols=set(failed.columns)))
        p.append("<details><summary>All recordings</summary>")
        p.append(df_html(rec, row_class=lambda row: "failed" if str(row.get("status", "ok")) != "ok" else ""))
        p.append("</details>")
    p.append("<h3>Cycles kept per condition</h3>")
    if r.cycles_per_condition is not None:
        p.append(df_html(r.cycles_per_condition))
    p.append("<h3>Exclusion reasons</h3>")
    if r.exclusion_reasons is not None and len(r.exclusion_reasons):
        p.append(df_html(r.exclusion_reasons))
    else:
        p.append("<p>No cycle was excluded.</p>")

    # ---------------------------------------------------------------- tables
    p.append('<h2 id="tables">Tables</h2>')
    for t in r.tables:
        p.append(f'<h3 id="{esc(t.id)}">{esc(t.title)}</h3>')
        if t.df is None:
            p.append(_missing(t.missing or "not available"))
        else:
            p.append(table_html(t.df))
        for n in t.notes:
            p.append(f'<p class="note">{esc(n)}</p>')
        p.append(_files(t.files))

    # ---------------------------------------------------------------- figures
    p.append('<h2 id="figures">Figures</h2>')
    for f in r.figures:
        p.append(f'<h3 id="{esc(f.id)}">{esc(f.title)}</h3>')
        if f.png is None:
            p.append(_missing(f.missing or "not available"))
        else:
            b64 = base64.b64encode(f.png).decode("ascii")
            p.append(
                f'<figure><img class="figure" id="img-{esc(f.id)}" alt="{esc(f.title)}" '
                f'src="data:image/png;base64,{b64}"><figcaption>{esc(f.caption)}</figcaption></figure>'
            )
        for n in f.notes:
            p.append(_missing(n))
        p.append(_files(f.files))

    # ---------------------------------------------------------------- tests
    p.append('<h2 id="tests">Statistical tests</h2>')
    p.append(
        '<p class="note">Levels: <b>pooled_cycles</b> — tests on the pooled selected cycles, as the thesis ran '
        "them; <b>subject_means</b> — on the per-subject condition means; <b>mixed_model</b> — mixed model "
        "with a subject random effect.</p>"
    )
    for t in r.tests:
        p.append(f'<h3 id="test-{esc(t.name)}">{esc(t.title)}</h3>')
        if t.missing:
            p.append(_missing(t.missing))
        elif not t.sentences:
            p.append("<p>No rows.</p>")
        else:
            groups: dict[str, list] = {}
            for g, lv, text in t.sentences:
                groups.setdefault(g, []).append((lv, text))
            n = len(t.sentences)
            p.append(f"<details{' open' if n <= 40 else ''}><summary>{n} result(s) in {len(groups)} group(s)</summary>")
            for g, items in groups.items():
                if g:
                    p.append(f'<p class="grp">{esc(g)}</p>')
                p.append(
                    '<ul class="tests">'
                    + "".join(
                        f"<li>{('<i>' + esc(lv) + '</i> — ') if lv else ''}{esc(text)}</li>" for lv, text in items
                    )
                    + "</ul>"
                )
            p.append("</details>")
        if t.file:
            p.append(_files([t.file]))

    p.extend(r.sections)

    # ---------------------------------------------------------------- thesis
    p.append('<h2 id="thesis">Comparison with the thesis</h2>')
    if r.comparison is None:
        p.append(_missing(r.comparison_missing or "not available"))
    else:
        p.append(
            '<p class="note">Published values (Ronsse, Tables 8.1–8.3, Fig. 8.5, §8.3.3, §8.2.2) beside ours, '
            "computed on the selected cycles with the thesis's pooled-cycle definitions.</p>"
        )
        p.append(
            df_html(
                r.comparison,
                text_cols={"source", "quantity", "tempo_ms", "vision", "thesis", "difference", "ours_note"},
            )
        )
    p.append("</body></html>\n")
    return "\n".join(p)
