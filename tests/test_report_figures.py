"""Figure helpers of the report: drawn from the statistics tables, determinism, SVG text, missing data."""

import hashlib
import re

import numpy as np
import pandas as pd
import pytest
from fabricate import _example_block, fabricate_cycles
from juggle.reports import figures as F

from juggle_analysis.stats import energy_loop_points

TEMPI = (400, 600, 800, 1000)


@pytest.fixture(scope="module")
def cycles():
    return fabricate_cycles(n_subjects=2, n_sessions=1, cycles_per_run=25, seed=3)[0]


def _condition_means(level=0.8):
    """A hand-made stats/condition_means.csv: mean = tempo/100 (+1 without), CI from mean−1 to mean+2."""
    rows = []
    for var in ("sync_index", "activity_period_pct", "arm_sq_velocity_dps2", "arm_acceleration_impact_dps2"):
        for t in TEMPI:
            for v in ("with", "without"):
                m = t / 100 + (v == "without")
                for lev in ("pooled_cycles", "subject_means"):
                    rows.append(
                        dict(
                            variable=var,
                            tempo_ms=t,
                            vision=v,
                            level=lev,
                            mean=m if lev == "pooled_cycles" else -99.0,
                            sd=1.0,
                            ci_low=m - 1,
                            ci_high=m + 2,
                            ci_level=level,
                            n=10,
                        )
                    )
    return pd.DataFrame(rows)


def _fits():
    """A hand-made stats/energy_loop.csv: slopes no regression of the scatter would give."""
    rows = []
    for i, t in enumerate(TEMPI):
        for v, s in (("with", 0.111), ("without", 0.222)):
            rows.append(
                dict(
                    level="pooled_cycles",
                    tempo_ms=t,
                    vision=v,
                    slope=s + i,
                    intercept=0.0,
                    r=0.5 + i / 10,
                    p=0.01,
                    n=50,
                )
            )
            rows.append(
                dict(level="subject_means", tempo_ms=t, vision=v, slope=-9.0, intercept=np.nan, r=-0.9, p=0.5, n=2)
            )
    return pd.DataFrame(rows)


def _svg_texts(fig, tmp_path, stem):
    svg = F.save_figure(fig, tmp_path, stem)["svg"].read_text()
    return svg, re.findall(r"<text[^>]*>([^<]*)", svg)


def test_ci_plot_draws_the_table_and_prints_its_level(tmp_path):
    fig = F.fig_8_4(_condition_means(0.8))
    ax = fig.axes[0]
    assert ax.get_title() == "mean ± 80 % CI"
    line = ax.lines[0]  # with vision: x offset −8 ms, y = the table's pooled means
    assert np.allclose(line.get_xdata(), np.array(TEMPI) - 8)
    assert np.allclose(line.get_ydata(), np.array(TEMPI) / 100)
    # the error bars run from ci_low to ci_high (asymmetric), never a recomputed interval
    segs = ax.collections[0].get_segments()
    assert np.allclose([s[0][1] for s in segs], np.array(TEMPI) / 100 - 1)
    assert np.allclose([s[1][1] for s in segs], np.array(TEMPI) / 100 + 2)
    _, texts = _svg_texts(fig, tmp_path, "fig_8_4")
    assert "mean ± 80 % CI" in texts
    for build in (F.fig_8_6, F.fig_8_7):
        assert build(_condition_means(0.975)).axes[0].get_title() == "mean ± 97.5 % CI"


def test_mixed_ci_levels_are_refused():
    cm = _condition_means(0.8)
    cm.loc[0, "ci_level"] = 0.95
    with pytest.raises(F.FigureUnavailable, match="mixes CI levels"):
        F.fig_8_4(cm)


def test_fig_8_5_prints_the_table_slopes_over_the_configured_scatter(tmp_path, cycles):
    pts = energy_loop_points(cycles, {"normalise_by": ["subject"]})
    fig = F.fig_8_5(pts, _fits(), max_points=300)
    assert len(fig.axes) == 8
    titles = [a.get_title() for a in fig.axes]
    expect = [
        f"Δt* = {t} ms\nslope {s + i:.2f}, r = {0.5 + i / 10:.2f}" for s in (0.111, 0.222) for i, t in enumerate(TEMPI)
    ]
    assert titles == expect
    # the line drawn is the table's: y = intercept + slope·x
    xx, yy = fig.axes[0].lines[0].get_data()
    assert np.allclose(yy, 0.111 * xx)
    _, texts = _svg_texts(fig, tmp_path, "fig_8_5")
    assert [t for t in texts if t.startswith("slope")] == [e.split("\n")[1] for e in expect]


def test_svg_keeps_text_as_text(tmp_path, cycles):
    svg, texts = _svg_texts(F.fig_8_3(F.selected_cycles(cycles)), tmp_path, "fig_8_3")
    assert "cycles [%]" in texts
    assert "Δt* = 400 ms" in texts
    assert not re.search(r'<path id="DejaVu', svg) and 'xlink:href="#DejaVu' not in svg  # no glyph outlines


def test_figures_are_deterministic(tmp_path, cycles):
    pts = energy_loop_points(cycles)
    paths = [F.save_figure(F.fig_8_5(pts, _fits(), max_points=300), tmp_path / str(k), "fig_8_5") for k in range(2)]
    for ext in ("png", "svg"):
        assert (
            hashlib.sha256(paths[0][ext].read_bytes()).digest() == hashlib.sha256(paths[1][ext].read_bytes()).digest()
        )
    assert "<dc:date>" not in paths[0]["svg"].read_text()
    assert paths[0]["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_hv_to_deg_inverts_c17():
    th, ph = np.radians([12.0, -30.0]), np.radians([-5.0, 20.0])
    h, v = np.sin(th) * np.cos(ph), -np.sin(ph)
    t2, p2 = F._hv_to_deg(h, v)
    assert np.allclose(t2, [12.0, -30.0]) and np.allclose(p2, [-5.0, 20.0])


def test_velocity_peaks_find_sine_maxima():
    t = np.arange(0, 4, 0.005)
    v = 50 * np.sin(2 * np.pi * 0.5 * t)  # peaks at 0.5 s (+50) and 1.5 s (-50)...
    pt, pv = F._velocity_peaks(t, v, np.array([0.6, 1.4]), window_s=0.6)
    assert np.allclose(pt, [0.5, 1.5], atol=0.006)
    assert np.allclose(np.abs(pv), 50, atol=0.01)


def test_missing_columns_and_data_raise_figure_unavailable(cycles):
    sel = F.selected_cycles(cycles)
    with pytest.raises(F.FigureUnavailable, match="sync_index"):
        F.fig_8_3(sel.drop(columns=["sync_index"]))
    with pytest.raises(F.FigureUnavailable, match="no selected cycles with vision"):
        F.fig_8_3(sel[sel.vision == "without"])
    with pytest.raises(F.FigureUnavailable, match="both absent"):
        F.fig_8_2(None, None, None)
    with pytest.raises(F.FigureUnavailable, match="no pooled_cycles row of sync_index"):
        F.fig_8_4(_condition_means().query("variable != 'sync_index'"))
    with pytest.raises(F.FigureUnavailable, match="no pooled_cycles regression"):
        F.fig_8_5(energy_loop_points(cycles), _fits().query("level != 'pooled_cycles'"))


def test_fig_8_2_one_side_and_no_impacts_notes():
    ex, _, _ = _example_block(400, True, 0)
    fig, notes = F.fig_8_2(None, ex, None)
    assert any("fig_8_2_slow.parquet is absent" in n for n in notes)
    assert any("impact times unavailable" in n for n in notes)
    assert len(fig.axes) == 2
