"""build_report end to end on a fabricated DERIV: outputs, determinism, escaping, QC, settings, missing inputs."""

import base64
import hashlib
import re
import shutil

import pandas as pd
import pytest
from click.testing import CliRunner
from fabricate import FAILED_ERROR, write_fake_deriv
from juggle.reports import build_report, thesis

import juggle_analysis
from juggle_analysis.io.errors import RecordingFormatError

FIGS = ["fig_8_2", "fig_8_3", "fig_8_4", "fig_8_5", "fig_8_6", "fig_8_7", "fig_c_4", "fig_c_5"]
TABLES = ["table_8_1", "table_8_2", "table_8_3", "table_c_1", "table_c_2"]
#: a fabricated run with non-default settings (and the slow, optional tests left out)
OVERRIDES = {
    "stats.ci_level": 0.9,
    "stats.normalise_by": ["subject", "vision"],
    "stats.sync_threshold": 0.8,
    "stats.decoupled_threshold": 0.2,
    "stats.tukey_variables": [],
    "stats.mixed_model_variables": [],
}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = write_fake_deriv(
        tmp_path_factory.mktemp("deriv"), n_subjects=3, sessions=1, cycles_per_recording=30, overrides=OVERRIDES
    )
    # a hostile recording stem and subject-like text in recordings.csv
    rec = pd.read_csv(d / "recordings.csv", dtype=str, keep_default_na=False)
    rec.loc[len(rec)] = {
        **rec.iloc[-1].to_dict(),
        "stem": "sub-<img src=x onerror=alert(1)>",
        "run": "14",
        "error": "bad & <script>alert('x')</script>",
    }
    rec.to_csv(d / "recordings.csv", index=False)
    out1 = tmp_path_factory.mktemp("out1")
    out2 = tmp_path_factory.mktemp("out2")
    p1 = build_report(d, out1)
    p2 = build_report(d, out2)
    return d, out1, out2, p1, p2


def test_every_output_is_written(built):
    d, out, _, p, _ = built
    assert p == out / "report.html" and p.is_file()
    for t in TABLES:
        assert (out / "tables" / f"{t}.csv").stat().st_size > 0
        assert (out / "tables" / f"{t}.md").read_text().startswith("|")
    for f in FIGS:
        assert (out / "figures" / f"{f}.png").stat().st_size > 1000
        assert (out / "figures" / f"{f}.svg").read_text().lstrip().startswith("<?xml")
    assert not (out / "stats").exists()  # the statistics are read, never rewritten
    for f in ("config.toml", "provenance.json"):
        assert (out / f).read_bytes() == (d / f).read_bytes()
    assert not (d / "report.html").exists()  # --out respected: DERIV untouched


def test_identical_inputs_identical_files(built):
    _, out1, out2, _, _ = built
    files = sorted(q.relative_to(out1) for q in out1.rglob("*") if q.is_file())
    assert len(files) == 2 * len(TABLES) + 2 * len(FIGS) + 3  # + report.html, config.toml, provenance.json
    for rel in files:
        assert (out1 / rel).read_bytes() == (out2 / rel).read_bytes(), rel


def test_tables_lay_out_the_statistics(built):
    d, out = built[0], built[1]
    cm = pd.read_csv(d / "stats" / "condition_means.csv")
    cm = cm[(cm.level == "pooled_cycles") & (cm.variable == "flight_time_s")]
    t81 = pd.read_csv(out / "tables" / "table_8_1.csv").set_index("row")
    for r in cm.itertuples():
        col = f"{r.tempo_ms}ms {'with' if r.vision == 'with' else 'w.out'}"
        assert t81.loc["Δt [ms]", col] == r.mean * 1000
    modes = pd.read_csv(d / "stats" / "modes.csv")
    t82 = pd.read_csv(out / "tables" / "table_8_2.csv").set_index("mode")
    for (mode, tempo), n in modes.groupby(["mode", "tempo_ms"]).size().items():
        assert t82.loc[mode, f"{tempo}ms"] == n
    assert t82.to_numpy().sum() == len(modes)


def test_settings_show_where_they_apply(built):
    d, out, _, p, _ = built
    html = p.read_text()
    assert html.count("Mean ± 90 % confidence interval") == 3  # Figs 8.4, 8.6, 8.7 captions
    assert "mean ± 90 % CI" in html and "95 %" not in html
    assert "normalised per subject × vision ([stats] normalise_by)" in html
    assert "synchronised when ≥ 0.8, decoupled when ≤ 0.2" in html
    assert "Condition means ± CI" in html and "90 % CI [" in html  # the tests' sentences carry the level
    svg = (out / "figures" / "fig_8_4.svg").read_text()
    assert re.search(r"<text[^>]*>mean ± 90 % CI<", svg)
    # Fig. 8.5 prints the slopes and r of stats/energy_loop.csv, panel by panel
    el = pd.read_csv(d / "stats" / "energy_loop.csv")
    el = el[el.level == "pooled_cycles"]
    printed = re.findall(
        r"<text[^>]*>slope (-?[0-9.]+), r = (-?[0-9.]+)<", (out / "figures" / "fig_8_5.svg").read_text()
    )
    expect = [
        (f"{r.slope:.2f}", f"{r.r:.2f}")
        for v in ("with", "without")
        for r in el[el.vision == v].sort_values("tempo_ms").itertuples()
    ]
    assert printed == expect and len(expect) == 8


def test_provenance_is_recorded(built):
    d, _, _, p, _ = built
    html = p.read_text()
    digest = hashlib.sha256((d / "config.toml").read_bytes()).hexdigest()
    assert f"juggle-analysis {juggle_analysis.__version__}" in html
    assert f"SHA-256 {digest}" in html
    assert "Study <b>fabricated</b>" in html and "/studies/fabricated" in html
    assert "stats.normalise_by" in html and "<code>[&quot;subject&quot;, &quot;vision&quot;]</code>" in html


def test_inconsistent_run_record_is_said(tmp_path):
    d = write_fake_deriv(tmp_path / "d", n_subjects=3, sessions=1, cycles_per_recording=20, overrides=OVERRIDES)
    text = (d / "config.toml").read_text().replace("ci_level = 0.9", "ci_level = 0.95")
    html = build_report(d, tmp_path / "o", config=text).read_text()
    assert "holds intervals at ci_level [0.9], but config.toml says 0.95" in html
    assert "provenance.json records another configuration" in html


def test_html_is_self_contained_and_embeds_each_figure(built):
    _, out, _, p, _ = built
    html = p.read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", html)
    assert "<script" not in html.replace("&lt;script", "")
    imgs = re.findall(r'<img class="figure" id="img-([a-z0-9_]+)"[^>]*src="data:image/png;base64,([^"]+)"', html)
    assert [i for i, _ in imgs] == FIGS
    for fid, b64 in imgs:
        assert base64.b64decode(b64) == (out / "figures" / f"{fid}.png").read_bytes()


def test_user_text_is_escaped(built):
    html = built[3].read_text()
    assert "<img src=x" not in html and "<script>alert" not in html
    assert "sub-&lt;img src=x onerror=alert(1)&gt;" in html
    assert "bad &amp; &lt;script&gt;alert(&#x27;x&#x27;)&lt;/script&gt;" in html
    from html import escape

    assert escape(FAILED_ERROR) in html


def test_qc_section_counts(built):
    d, _, _, p, _ = built
    html = p.read_text()
    cyc = pd.read_parquet(d / "cycles.parquet")
    rec = pd.read_csv(d / "recordings.csv", dtype=str)
    n_bad = int((rec.status != "ok").sum())
    assert n_bad == 2
    assert f"{int((rec.status == 'ok').sum())} recording(s) ok" in html and f"{n_bad} failed" in html
    qc = html[html.index('id="qc"') : html.index('id="tables"')]
    g = cyc[cyc.tempo_ms == 800]
    g = g[g.vision == "without"]
    # the row "800 | without | cycles | selected | subjects | ..."
    assert re.search(
        rf"<td class=\"t\">800</td><td class=\"t\">without</td><td>{len(g)}</td><td>{int(g.selected.sum())}</td>", qc
    )
    for reason, n in cyc.loc[~cyc.selected, "exclusion_reason"].value_counts().items():
        assert re.search(rf"<td class=\"t\">{reason}</td><td>{n}</td>", qc), reason


def test_tests_are_written_in_words(built):
    html = built[3].read_text()
    sec = html[html.index('id="tests"') : html.index('id="thesis"')]
    assert re.search(r"tempo_ms: F\(3, \d+\) = [-0-9.e+]+, p (=|&lt;) [0-9.]+, η²p = ", sec)
    assert "pooled_cycles" in sec and "subject_means" in sec


def test_comparison_has_every_published_number_and_ours(built):
    d, _, _, p, _ = built
    html = p.read_text()
    sec = html[html.index('id="thesis"') :]
    pub = thesis.published()
    assert sec.count("<tr>") - 1 == len(pub)
    for (_t, _v), (dt, th) in thesis.TABLE_8_1.items():
        assert f'<td class="t">{dt:g}</td>' in sec and f'<td class="t">{th:g}</td>' in sec
    for _t, f in thesis.TABLE_8_3_F_RATIO.items():
        assert f'<td class="t">{f:g}</td>' in sec
    assert "-1.15 to -1" in sec and "≈ -0.66" in sec and "&gt; 0.63" in sec and "&gt; 0.8" in sec
    assert "not available" not in sec


def test_comparison_takes_our_values_from_the_statistics(built):
    """Cross-check of from_stats against plain pandas on the selected cycles (an independent computation)."""
    d = built[0]
    from juggle.reports.compare import from_stats
    from juggle.reports.inputs import read_stats

    cyc = pd.read_parquet(d / "cycles.parquet")
    sel = cyc[cyc.selected]
    ours = from_stats(read_stats(d)).set_index(["quantity", "tempo_ms", "vision"])["ours"]
    for (t, v), g in sel.groupby(["tempo_ms", "vision"]):
        assert ours[("flight_time_ms", t, v)] == pytest.approx(1000 * g.flight_time_s.mean(), rel=1e-12)
        assert ours[("energy_sd_m2s2", t, v)] == pytest.approx(g.energy_midflight_m2s2.std(ddof=1), rel=1e-12)
    m = sel[sel.vision == "with"].groupby(["subject", "tempo_ms"]).sync_index.mean()
    for t in sorted(sel.tempo_ms.unique()):
        mt = m.xs(t, level="tempo_ms")
        assert ours[("n_subjects_synchronised", t, "with")] == int((mt >= 0.8).sum())  # the configured threshold
        assert ours[("n_subjects_decoupled", t, "with")] == int((mt <= 0.2).sum())


def test_missing_optional_inputs_are_reported_in_place(tmp_path):
    d = write_fake_deriv(tmp_path / "d", n_subjects=3, sessions=1, cycles_per_recording=20, overrides=OVERRIDES)
    shutil.rmtree(d / "examples")
    shutil.rmtree(d / "stats")
    for f in ("calibration.csv", "impacts.parquet", "recordings.csv", "provenance.json"):
        (d / f).unlink()
    (d / "gaze_validation.csv").write_text('not,a\n"broken')  # unreadable
    html = build_report(d).read_text()
    assert "The comparison could not be made" in html
    for text in (
        "No statistics: stats/*.csv is absent",
        "Figure 8.2 not drawn",
        "Figure 8.4 not drawn: stats/condition_means.csv is absent",
        "Figure 8.5 not drawn: stats/energy_loop.csv is absent",
        "Figure C.4 not drawn",
        "Figure C.5 not drawn",
        "stats/*.csv is absent or unreadable: no Table 8.1",
        "calibration.csv is absent or unreadable: no Table C.1",
        "gaze_validation.csv is absent or unreadable: no Table C.2",
        "recordings.csv is absent or unreadable",
        "not recorded (provenance.json is absent)",
    ):
        assert text in html, text
    assert html.count('<img class="figure"') == 1  # Fig. 8.3: the cycle table's histograms
    assert re.search(r"examples/fig_c_4.parquet</td><td class=\"t\">absent", html)
    assert re.search(r"gaze_validation.csv</td><td class=\"t\">unreadable", html)


def test_missing_config_is_an_error(tmp_path):
    d = write_fake_deriv(tmp_path / "d", n_subjects=2, sessions=1, cycles_per_recording=10, examples=False, stats=False)
    with pytest.raises(RecordingFormatError, match="config.toml: the run's configuration is missing"):
        build_report(d)
    (d / "config.toml").write_text("[stats]\nalpha = 0.05\n")
    with pytest.raises(RecordingFormatError, match=r"\[stats\] lacks \['ci_level'"):
        build_report(d)


def test_missing_cycles_is_an_error(tmp_path):
    with pytest.raises(RecordingFormatError, match="cycles.parquet"):
        build_report(tmp_path)


def test_cli_report_command(tmp_path):
    from juggle.reports.cli import report

    r = CliRunner().invoke(report, [str(tmp_path)])
    assert r.exit_code != 0 and "cycles.parquet" in r.output


def test_cli_report_passes_deriv_and_out(tmp_path, monkeypatch):
    import juggle.reports.build
    from juggle.reports.cli import report

    seen = {}

    def fake(deriv, out=None):
        seen.update(deriv=deriv, out=out)
        return out / "report.html"

    monkeypatch.setattr(juggle.reports.build, "build_report", fake)
    r = CliRunner().invoke(report, [str(tmp_path), "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    assert seen == {"deriv": tmp_path, "out": tmp_path / "o"}
    assert r.output.strip() == str(tmp_path / "o" / "report.html")
