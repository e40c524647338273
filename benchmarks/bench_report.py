"""Benchmark: statistics + full report for a thesis-size fabricated database.

9 subjects x 4 sessions x 12 recordings, ~32,000 selected cycles (the thesis
held 31,997). Prints the timings; asserts nothing. Run:
    PYTHONPATH=. python benchmarks/bench_report.py [--keep DIR]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import pandas as pd


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", type=Path, default=None, help="write DERIV and the report here (kept)")
    ap.add_argument("--cycles-per-recording", type=int, default=94)
    args = ap.parse_args()

    from juggle.reports import build_report
    from juggle.reports.fabricate import write_fake_deriv

    from juggle_analysis import stats

    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        t0 = time.perf_counter()
        d = write_fake_deriv(
            root / "deriv", n_subjects=9, sessions=4, cycles_per_recording=args.cycles_per_recording, seed=1
        )
        t_fab = time.perf_counter() - t0
        cyc = pd.read_parquet(d / "cycles.parquet")
        n_sel = int(cyc["selected"].sum())
        timings: dict[str, float] = {}
        t0 = time.perf_counter()
        stats.run_all_stats(cyc, timings=timings)
        t_stats = time.perf_counter() - t0
        t0 = time.perf_counter()
        path = build_report(d, root / "report")
        t_report = time.perf_counter() - t0
        size = path.stat().st_size
    print(
        f"database: {len(cyc)} cycles, {n_sel} selected, {cyc['subject'].nunique()} subjects "
        f"(fabricated in {t_fab:.1f} s)"
    )
    print(
        f"run_all_stats alone: {t_stats:.1f} s; slowest: "
        + ", ".join(f"{k} {v:.1f} s" for k, v in sorted(timings.items(), key=lambda kv: -kv[1])[:4])
    )
    print(
        f"build_report (stats + tables + 8 figures x PNG/SVG + report.html): {t_report:.1f} s "
        f"(target <= 30 s); report.html {size / 1e6:.1f} MB"
    )


if __name__ == "__main__":
    main()
