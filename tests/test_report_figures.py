"""Figure helpers of the report: statistics against scipy/numpy, determinism, missing data."""

import hashlib

import numpy as np
import pytest
from fabricate import fake_cycles
from juggle.reports import figures as F
from scipy import stats as sps


@pytest.fixture(scope="module")
def cycles():
    return F.selected_cycles(fake_cycles(n_subjects=2, sessions=1, cycles_per_recording=25, seed=3))


def test_mean_ci_matches_scipy_t_interval():
    x = np.random.default_rng(1).normal(5, 2, 37)
    m, h, n = F.mean_ci(np.r_[x, np.nan])
    lo, hi = sps.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=sps.sem(x))
    assert n == 37
    assert m == pytest.approx(x.mean())
    assert m - h == pytest.approx(lo) and m + h == pytest.approx(hi)


def test_condition_summary_per_cell(cycles):
    s = F.condition_summary(cycles, "sync_index")
    assert len(s) == 8
    g = cycles[(cycles.tempo_ms == 600) & (cycles.vision == "without")]["sync_index"]
    row = s[(s.tempo_ms == 600) & (s.vision == "without")].iloc[0]
    assert row["mean"] == pytest.approx(g.mean()) and row["n"] == len(g)


def test_energy_loop_deltas_zero_mean_and_slope_vs_polyfit(cycles):
    d = F.energy_loop_deltas(cycles)
    # normalised per subject x tempo x vision: every cell has zero mean deviation
    key = cycles.loc[d.index, ["subject", "tempo_ms", "vision"]]
    cell_means = d[["dE_pct", "dv_pct"]].groupby([key.subject, key.tempo_ms, key.vision]).mean()
    assert np.allclose(cell_means.to_numpy(), 0, atol=1e-9)
    g = d[(d.tempo_ms == 800) & (d.vision == "with")]
    fit = F.fit_line(g["dE_pct"], g["dv_pct"])
    slope, intercept = np.polyfit(g["dE_pct"], g["dv_pct"], 1)
    assert fit["slope"] == pytest.approx(slope) and fit["intercept"] == pytest.approx(intercept, abs=1e-9)
    assert fit["r"] == pytest.approx(np.corrcoef(g["dE_pct"], g["dv_pct"])[0, 1])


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


def test_figures_are_deterministic(tmp_path, cycles):
    paths = []
    for k in range(2):
        fig, _ = F.fig_8_5(cycles, max_points=300)
        paths.append(F.save_figure(fig, tmp_path / str(k), "fig_8_5"))
    for a, b in ((paths[0], paths[1]),):
        for ext in ("png", "svg"):
            assert hashlib.sha256(a[ext].read_bytes()).digest() == hashlib.sha256(b[ext].read_bytes()).digest()
    svg = paths[0]["svg"].read_text()
    assert "<dc:date>" not in svg
    assert paths[0]["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_fig_8_5_returns_one_fit_per_panel(cycles):
    fig, fits = F.fig_8_5(cycles)
    assert len(fits) == 8 and len(fig.axes) == 8
    # the planted gains of the fixture: about -1.05 with vision, -0.54 without
    assert fits[fits.vision == "with"]["slope"].mean() < fits[fits.vision == "without"]["slope"].mean() < 0


def test_missing_columns_and_data_raise_figure_unavailable(cycles):
    with pytest.raises(F.FigureUnavailable, match="sync_index"):
        F.fig_8_3(cycles.drop(columns=["sync_index"]))
    with pytest.raises(F.FigureUnavailable, match="no selected cycles with vision"):
        F.fig_8_3(cycles[cycles.vision == "without"])
    with pytest.raises(F.FigureUnavailable, match="both absent"):
        F.fig_8_2(None, None, None)


def test_fig_8_2_one_side_and_no_impacts_notes():
    from fabricate import _example_block

    ex, _, _ = _example_block(400, True, 0)
    fig, notes = F.fig_8_2(None, ex, None)
    assert any("fig_8_2_slow.parquet is absent" in n for n in notes)
    assert any("impact times unavailable" in n for n in notes)
    assert len(fig.axes) == 2
