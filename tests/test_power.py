"""juggle power: Wilson intervals, finding detection, a tiny design end to end, executors."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from statsmodels.stats.proportion import proportion_confint

from juggle_analysis.stats.power import FINDINGS, LEVELS, POWER_COLUMNS, power_table, wilson_interval

TINY = {
    "design": {
        "subjects": 2,
        "sessions": 1,
        "blocks_ms": [400, 1000],
        "block_s": 15.0,
        "calibrations_per_session": 0,
        "validation_protocol": False,
    },
    "sensors": {"headeye": "simple"},
}


@pytest.mark.parametrize("k,n", [(0, 20), (3, 20), (11, 20), (20, 20), (1, 1), (7, 50)])
def test_wilson_against_statsmodels(k, n):
    lo, hi = proportion_confint(k, n, alpha=0.05, method="wilson")
    assert wilson_interval(k, n) == pytest.approx((lo, hi), abs=1e-12)


def test_wilson_known_value():
    # 8/10 at 95 %: Wilson (1927) score interval 0.4902 .. 0.9433
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)


def test_power_table_counts():
    per = pd.DataFrame(
        [
            {"finding": f, "level": lv, "subjects": n, "replicate": r, "detected": (r < n)}
            for f in FINDINGS
            for lv in LEVELS
            for n in (3, 6)
            for r in range(10)
        ]
    )
    p = power_table(per)
    assert list(p.columns) == POWER_COLUMNS
    assert len(p) == len(FINDINGS) * len(LEVELS) * 2
    six = p[p["subjects"] == 6]
    assert (six["detected"] == 6).all() and np.allclose(six["power"], 0.6)
    assert (p["replicates"] == 10).all() and (p["alpha"] == 0.05).all()


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    from juggle.pipelines.power import run_power
    from juggle.synthetic.config import load_defaults, merge

    out = tmp_path_factory.mktemp("power-serial")
    cfg = merge(load_defaults(), TINY)
    run_power(cfg, out, replicates=2, subjects=[2], seed=11, jobs=1, progress=False)
    return cfg, out


def test_tiny_design_end_to_end(serial_run):
    _, out = serial_run
    p = pd.read_csv(out / "power.csv")
    assert list(p.columns) == POWER_COLUMNS
    assert set(p["finding"]) == set(FINDINGS) and set(p["level"]) == set(LEVELS)
    assert (p["replicates"] == 2).all()
    assert ((p["ci_low"] <= p["power"]) & (p["power"] <= p["ci_high"])).all()
    rep = pd.read_csv(out / "replicates.csv")
    assert (rep["status"] == "ok").all()
    assert sorted(set(rep["seed"])) == [11, 12]
    # every pooled test could be run on these studies, and detection = p < alpha and direction
    pooled = rep[rep["level"] == "pooled_cycles"]
    assert np.isfinite(pooled["p"]).all()
    assert (rep["detected"] == ((rep["p"] < 0.05) & rep["direction_ok"])).all()
    # power.csv counts replicates.csv
    counts = rep.groupby(["finding", "level"])["detected"].sum()
    assert (
        p.set_index(["finding", "level"])["detected"] == counts.reindex(p.set_index(["finding", "level"]).index)
    ).all()
    assert (out / "power.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "power" in (out / "power.html").read_text()
    assert not list(out.glob("replicates/*"))  # streamed: nothing kept


def test_same_power_csv_on_a_dask_cluster(serial_run, tmp_path):
    distributed = pytest.importorskip("distributed")
    from juggle.pipelines.power import run_power

    cfg, serial_out = serial_run
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as lc:
        with distributed.Client(lc) as client:
            run_power(cfg, tmp_path, replicates=2, subjects=[2], seed=11, scheduler=client, progress=False)
    assert (tmp_path / "power.csv").read_bytes() == (serial_out / "power.csv").read_bytes()
    assert (tmp_path / "replicates.csv").read_bytes() == (serial_out / "replicates.csv").read_bytes()
