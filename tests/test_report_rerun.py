"""`juggle report` after `juggle run --config`: the same bytes, the configured values, the stats' numbers.

A tiny synthetic study (2 subjects, 1 session, 20-s blocks) is analysed with a non-default
confidence level, energy-loop normalisation and Table 8.2 threshold; `juggle report` on the
derivatives must rewrite exactly what `juggle run` wrote (it recomputes nothing) and both
must show the configured values.
"""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

pytest.importorskip("juggle.synthetic.cli")
pytest.importorskip("juggle_analysis.recording")

from juggle.pipelines.cli import main  # noqa: E402

import juggle_analysis  # noqa: E402

CONFIG = """
[stats]
ci_level = 0.8
normalise_by = ["subject"]
sync_threshold = 0.6
decoupled_threshold = 0.25
tukey_variables = []
mixed_model_variables = []
"""
REPORT_FILES = ("report.html", "config.toml", "provenance.json", "tables", "figures")


def _files(d: Path) -> dict[str, str]:
    out = {}
    for name in REPORT_FILES:
        p = d / name
        for q in sorted(p.rglob("*")) if p.is_dir() else [p]:
            if q.is_file():
                out[str(q.relative_to(d))] = hashlib.sha256(q.read_bytes()).hexdigest()
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("rerun")
    study = tmp / "study"
    r = CliRunner().invoke(
        main, ["synth", str(study), "--subjects", "2", "--sessions", "1", "--block-s", "20", "--seed", "5"]
    )
    assert r.exit_code == 0, r.output
    cfg = tmp / "analysis.toml"
    cfg.write_text(CONFIG)
    deriv = tmp / "deriv"
    r = CliRunner().invoke(
        main, ["run", str(study), "--out", str(deriv), "--config", str(cfg), "--no-progress", "--jobs", "2"]
    )
    assert (deriv / "report.html").is_file(), r.output
    before = _files(deriv)
    return study, deriv, before


def test_report_rewrites_the_bytes_juggle_run_wrote(run, tmp_path):
    _, deriv, before = run
    assert len(before) > 20
    r = CliRunner().invoke(main, ["report", str(deriv)])
    assert r.exit_code == 0, r.output
    assert _files(deriv) == before
    # and into another directory: the same files, config.toml and provenance.json included
    r = CliRunner().invoke(main, ["report", str(deriv), "--out", str(tmp_path / "elsewhere")])
    assert r.exit_code == 0, r.output
    assert _files(tmp_path / "elsewhere") == before


def test_config_toml_is_the_runs_configuration_and_a_valid_config_file(run):
    from juggle.pipelines.config import load_config

    _, deriv, _ = run
    cfg = load_config(deriv / "config.toml")  # juggle run --config accepts it
    assert cfg["stats.ci_level"] == 0.8 and cfg["stats.normalise_by"] == ["subject"]
    assert cfg["stats.sync_threshold"] == 0.6 and cfg["stats.decoupled_threshold"] == 0.25
    assert cfg.values == load_config(overrides={}).values | {
        k: v for k, v in cfg.values.items() if k.startswith("stats.")
    }


def test_configured_values_show_in_figures_tables_and_html(run):
    _, deriv, _ = run
    html = (deriv / "report.html").read_text()
    assert "mean ± 80 % CI" in html and "95 % CI" not in html
    assert "normalised per subject ([stats] normalise_by)" in html
    assert "synchronised when ≥ 0.6, decoupled when ≤ 0.25" in html
    for fid in ("fig_8_4", "fig_8_6", "fig_8_7"):
        svg = (deriv / "figures" / f"{fid}.svg").read_text()
        assert re.search(r"<text[^>]*>mean ± 80 % CI<", svg), fid
    cm = pd.read_csv(deriv / "stats" / "condition_means.csv")
    assert set(cm["ci_level"]) == {0.8}


def test_table_8_2_counts_the_configured_modes(run):
    _, deriv, _ = run
    cyc = pd.read_parquet(deriv / "cycles.parquet")
    sel = cyc[cyc["selected"] & (cyc["vision"] == "with")]
    means = sel.groupby(["subject", "tempo_ms"])["sync_index"].mean()
    t82 = pd.read_csv(deriv / "tables" / "table_8_2.csv").set_index("mode")
    for tempo in sorted(means.index.get_level_values("tempo_ms").unique()):
        m = means.xs(tempo, level="tempo_ms")
        assert t82.loc["synchronised", f"{int(tempo)}ms"] == int((m >= 0.6).sum())
        assert t82.loc["decoupled", f"{int(tempo)}ms"] == int((m <= 0.25).sum())


def test_fig_8_5_prints_the_slopes_of_energy_loop_csv(run):
    _, deriv, _ = run
    el = pd.read_csv(deriv / "stats" / "energy_loop.csv")
    el = el[el["level"] == "pooled_cycles"]
    svg = (deriv / "figures" / "fig_8_5.svg").read_text()
    printed = re.findall(r"<text[^>]*>slope (-?[0-9.]+), r = (-?[0-9.]+)<", svg)
    tempi = sorted(el["tempo_ms"].unique())
    expect = []
    for vision in ("with", "without"):
        for t in tempi:
            row = el[(el["tempo_ms"] == t) & (el["vision"] == vision)].iloc[0]
            expect.append((f"{row['slope']:.2f}", f"{row['r']:.2f}"))
    assert printed == expect
    # the normalisation matters: per subject only, the slopes are not the default's
    from juggle_analysis.stats import run_all_stats

    default = run_all_stats(
        pd.read_parquet(deriv / "cycles.parquet"), {"tukey_variables": [], "mixed_model_variables": []}
    )["energy_loop"]
    default = default[default["level"] == "pooled_cycles"]
    assert any(f"{a:.2f}" != f"{b:.2f}" for a, b in zip(el["slope"], default["slope"], strict=True))


def test_html_records_version_config_digest_and_study(run):
    study, deriv, _ = run
    html = (deriv / "report.html").read_text()
    digest = hashlib.sha256((deriv / "config.toml").read_bytes()).hexdigest()
    name = __import__("json").loads((study / "study.json").read_text())["name"]
    assert f"juggle-analysis {juggle_analysis.__version__}" in html
    assert digest in html
    assert name and f"Study <b>{name}</b>" in html and str(study.resolve()) in html
    assert "<code>0.8</code>" in html  # every configuration value is listed


def test_svg_text_is_text(run):
    _, deriv, _ = run
    for svg in (deriv / "figures").glob("*.svg"):
        s = svg.read_text()
        assert "<text" in s and 'xlink:href="#DejaVu' not in s, svg.name
