"""Benchmark: statistics + full report for a thesis-size fabricated database.

9 subjects x 4 sessions x 12 recordings, ~32,000 selected cycles (the thesis
held 31,997), the test suite's fabricated database (tests/fabricate.py) with its
statistics, config.toml and provenance.json. Prints the timings; asserts nothing. Run:
    python benchmarks/bench_report.py [--keep DIR]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", type=Path, default=None, help="write DERIV and the report here (kept)")
    ap.add_argument("--cycles-per-recording", type=int, default=94)
    args = ap.parse_args()

    from fabricate import fabricate_cycles, write_run_record
    from juggle.reports import build_report

    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        t0 = time.perf_counter()
        d = root / "deriv"
        d.mkdir(parents=True, exist_ok=True)
        cyc, _ = fabricate_cycles(9, 4, args.cycles_per_recording, seed=1)
        cyc.to_parquet(d / "cycles.parquet", index=False)
        t_fab = time.perf_counter() - t0
        n_sel = int(cyc["selected"].sum())
        t0 = time.perf_counter()
        write_run_record(d, cyc)
        t_stats = time.perf_counter() - t0
        t0 = time.perf_counter()
        path = build_report(d, root / "report")
        t_report = time.perf_counter() - t0
        size = path.stat().st_size
    print(
        f"database: {len(cyc)} cycles, {n_sel} selected, {cyc['subject'].nunique()} subjects "
        f"(fabricated in {t_fab:.1f} s)"
    )
    print(f"run_all_stats + stats/*.csv: {t_stats:.1f} s (the statistics step of juggle run)")
    print(
        f"build_report (tables + 8 figures x PNG/SVG + report.html, from stats/*.csv): {t_report:.1f} s "
        f"(target <= 30 s); report.html {size / 1e6:.1f} MB"
    )


if __name__ == "__main__":
    main()
