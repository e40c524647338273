"""report.html in a real browser: headless Chromium (Debian's `chromium`), over the DevTools pipe.

Outside CI, skipped (with the reason) when no Chromium is installed; with
CI=true a missing Chromium is a failure (.ci/run installs it).
"""

import os

import pytest
from juggle.reports.chromium import check_page, find_chromium

CHROMIUM = find_chromium()
IN_CI = os.environ.get("CI", "").lower() in ("1", "true", "yes")


@pytest.fixture(scope="module")
def chromium():
    if CHROMIUM is None:
        if IN_CI:
            pytest.fail("CI=true but no Chromium found (apt-get install -y chromium); the browser test must run in CI")
        pytest.skip("no Chromium executable on PATH (Debian: apt-get install chromium); browser test skipped")
    return CHROMIUM


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from fabricate import write_fake_deriv
    from juggle.reports import build_report

    d = write_fake_deriv(tmp_path_factory.mktemp("deriv"), n_subjects=3, sessions=1, cycles_per_recording=20)
    return build_report(d)


def test_page_checker_detects_errors_and_broken_images(chromium, tmp_path):
    """Negative control: the checker must see a console error, an exception and a broken image."""
    page = tmp_path / "bad.html"
    page.write_text(
        '<!DOCTYPE html><html><body><img id="ok" src="data:image/gif;base64,'
        'R0lGODlhAQABAIAAAAAAAP///yH5BAEAAAAALAAAAAABAAEAAAIBRAA7"><img id="bad" src="nothere.png">'
        '<script>console.error("boom"); throw new Error("uncaught");</script></body></html>'
    )
    r = check_page(page, chromium=chromium)
    assert r.loaded
    assert any("boom" in e for e in r.console_errors)
    assert any("uncaught" in e for e in r.exceptions)
    imgs = {i["id"]: i for i in r.images}
    assert imgs["ok"]["naturalWidth"] == 1 and imgs["bad"]["naturalWidth"] == 0


def test_report_loads_without_errors_and_shows_every_figure(chromium, report):
    html = report.read_text()
    n_fig = html.count('<img class="figure"')
    assert n_fig == 8
    r = check_page(report, chromium=chromium)
    assert r.loaded
    assert r.errors == [], r.errors
    figs = [i for i in r.images if (i["id"] or "").startswith("img-fig_")]
    assert len(figs) == n_fig
    for i in figs:
        assert i["complete"] and i["naturalWidth"] > 100 and i["naturalHeight"] > 100, i
        assert i["visible"] and i["width"] > 100 and i["height"] > 50, i
    # offline: nothing but the page itself and its data: URIs is requested
    assert all(u == report.resolve().as_uri() or u.startswith("data:") for u in r.requests), r.requests
