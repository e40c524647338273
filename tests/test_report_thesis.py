"""The published numbers in reports.thesis against the thesis text itself (the transcription)."""

import re
from pathlib import Path

import pytest
from juggle.reports import thesis

THESIS = Path("/work/shared/seeds/001_3f46c8138d47d798.txt")


@pytest.fixture(scope="module")
def text():
    if not THESIS.exists():
        pytest.skip(f"thesis text not found at {THESIS}")
    return THESIS.read_text(encoding="utf-8")


def _row(text, start, label):
    """Numbers of the tab-separated row beginning with ``label`` after ``start``."""
    i = text.index(start)
    line = next(ln for ln in text[i:].splitlines() if ln.startswith(label))
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?", line[len(label) :])]


def test_table_8_1(text):
    dt = _row(text, "Table 8.1:", "Δt [ms]")
    th = _row(text, "Table 8.1:", "θ_{impact} [deg]")
    cells = [(t, v) for t in thesis.TEMPI_MS for v in ("with", "without")]
    assert [thesis.TABLE_8_1[c][0] for c in cells] == dt
    assert [thesis.TABLE_8_1[c][1] for c in cells] == th


def test_table_8_2(text):
    # the thesis's row labels spell "synchronized"; ours, in every output, "synchronised"
    for mode, label in (("synchronised", "synchronized"), ("intermediate", "intermediate"), ("decoupled", "decoupled")):
        assert [thesis.TABLE_8_2[mode][t] for t in thesis.TEMPI_MS] == _row(text, "Table 8.2:", label)
    # every tempo column counts the nine subjects
    assert all(sum(thesis.TABLE_8_2[m][t] for m in thesis.TABLE_8_2) == 9 for t in thesis.TEMPI_MS)


def test_table_8_3(text):
    w = _row(text, "Table 8.3:", "with vFB")
    wo = _row(text, "Table 8.3:", "without vFB")
    # with row: mean, SD, F-r. per tempo; without row: mean, SD per tempo
    for k, t in enumerate(thesis.TEMPI_MS):
        assert thesis.TABLE_8_3[(t, "with")] == tuple(w[3 * k : 3 * k + 2])
        assert thesis.TABLE_8_3_F_RATIO[t] == w[3 * k + 2]
        assert thesis.TABLE_8_3[(t, "without")] == tuple(wo[2 * k : 2 * k + 2])


def test_text_numbers(text):
    assert "between -1 and -1.15 in the presence of visual feedback" in text
    assert "between -0.49 and -0.59" in text
    assert "$r \\simeq -0.47$" in text and "$r \\simeq -0.66$" in text
    assert "more than 63% of the flight time" in text and "larger than 0.8 at mid-flight" in text
    assert "the database contained 31,997 pairs" in text
    assert thesis.FIG_8_5_SLOPE_RANGE == {"with": (-1.15, -1.0), "without": (-0.59, -0.49)}
    assert thesis.FIG_8_5_R == {"with": -0.66, "without": -0.47}
    assert thesis.N_SELECTED_CYCLES == 31997


def test_published_table_is_complete():
    pub = thesis.published()
    assert len(pub) == 16 + 12 + 16 + 4 + 8 + 8 + 2 + 1
    assert pub["source"].str.len().min() > 0
