"""build_report end to end on a fabricated DERIV: outputs, determinism, escaping, QC, missing inputs."""

import base64
import re
import shutil
import types

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from fabricate import FAILED_ERROR, write_fake_deriv
from juggle.reports import build_report, thesis
from juggle.reports.compare import independent_values

import juggle_analysis.stats as stats
from juggle_analysis.io.errors import RecordingFormatError

FIGS = ["fig_8_2", "fig_8_3", "fig_8_4", "fig_8_5", "fig_8_6", "fig_8_7", "fig_c_4", "fig_c_5"]
TABLES = ["table_8_1", "table_8_2", "table_8_3", "table_c_1", "table_c_2"]


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    d = write_fake_deriv(tmp_path_factory.mktemp("deriv"), n_subjects=3, sessions=1, cycles_per_recording=30)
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
    rec = _Recorded()
    p1 = build_report(d, out1, stats_module=rec)
    # the second build reuses the statistics of the first (run_all_stats is the stats package's own
    # concern and its slowest part): every file the report writes is still regenerated
    p2 = build_report(d, out2, stats_module=rec)
    assert rec.calls == 1
    return d, out1, out2, p1, p2


class _Recorded:
    """``juggle_analysis.stats``; ``run_all_stats`` is really run once, then answered from its tables."""

    def __init__(self):
        self._tables = None
        self.calls = 0

    def run_all_stats(self, cycles, config=None):
        if self._tables is None:
            self.calls += 1
            self._tables = stats.run_all_stats(cycles, config)
        return dict(self._tables)

    def __getattr__(self, name):
        return getattr(stats, name)


def test_every_output_is_written(built):
    d, out, _, p, _ = built
    assert p == out / "report.html" and p.is_file()
    for t in TABLES:
        assert (out / "tables" / f"{t}.csv").stat().st_size > 0
        assert (out / "tables" / f"{t}.md").read_text().startswith("|")
    for f in FIGS:
        assert (out / "figures" / f"{f}.png").stat().st_size > 1000
        assert (out / "figures" / f"{f}.svg").read_text().lstrip().startswith("<?xml")
    assert {q.stem for q in (out / "stats").glob("*.csv")} == set(stats.TABLE_NAMES)
    assert not (d / "report.html").exists()  # --out respected: DERIV untouched


def test_identical_inputs_identical_files(built):
    _, out1, out2, _, _ = built
    files = sorted(q.relative_to(out1) for q in out1.rglob("*") if q.is_file())
    assert len(files) > 30
    for rel in files:
        assert (out1 / rel).read_bytes() == (out2 / rel).read_bytes(), rel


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


def test_comparison_from_stats_agrees_with_independent_computation(built):
    d, out = built[0], built[1]
    from juggle.reports.compare import from_stats

    cyc = pd.read_parquet(d / "cycles.parquet")
    written = {q.stem: pd.read_csv(q, dtype={"vision": str, "mode": str}) for q in (out / "stats").glob("*.csv")}
    a = from_stats(written).set_index(["quantity", "tempo_ms", "vision"])["ours"]
    b = independent_values(cyc[cyc.selected]).set_index(["quantity", "tempo_ms", "vision"])["ours"]
    common = a.index.intersection(b.index)
    assert len(common) >= 60
    assert np.allclose(a[common].astype(float), b[common].astype(float), rtol=1e-9, equal_nan=True)


def test_missing_optional_inputs_are_reported_in_place(tmp_path):
    d = write_fake_deriv(tmp_path / "d", n_subjects=3, sessions=1, cycles_per_recording=20)
    shutil.rmtree(d / "examples")
    for f in ("calibration.csv", "impacts.parquet", "recordings.csv"):
        (d / f).unlink()
    (d / "gaze_validation.csv").write_text('not,a\n"broken')  # unreadable
    # the statistics are not what this test is about: tables from the real module, no tidy tests
    shim = types.SimpleNamespace(
        run_all_stats=lambda c, cfg=None: {},
        describe=stats.describe,
        to_markdown=stats.to_markdown,
        **{t: getattr(stats, t) for t in TABLES},
    )
    html = build_report(d, stats_module=shim).read_text()
    assert "The comparison could not be computed" in html
    for text in (
        "Figure 8.2 not drawn",
        "Figure C.4 not drawn",
        "Figure C.5 not drawn",
        "calibration.csv is absent or unreadable: no Table C.1",
        "gaze_validation.csv is absent or unreadable: no Table C.2",
        "recordings.csv is absent or unreadable",
    ):
        assert text in html, text
    assert html.count('<img class="figure"') == 5
    assert re.search(r"examples/fig_c_4.parquet</td><td class=\"t\">absent", html)
    assert re.search(r"gaze_validation.csv</td><td class=\"t\">unreadable", html)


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
