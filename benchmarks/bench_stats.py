"""Benchmark: run_all_stats on a thesis-size fabricated database (~32,000 selected cycles, 9 subjects).

Prints the wall time of the whole run and per table.  Budget: statistics
and the full report <= 30 s (this is the statistics part).  Never asserts timing.
The fabricated database is the test suite's (tests/fabricate.py).

    python benchmarks/bench_stats.py [--repeat N]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

from juggle_analysis.stats import run_all_stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from fabricate import fabricate_cycles  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--cycles-per-run", type=int, default=80)
    args = ap.parse_args()
    t0 = time.perf_counter()
    cycles, _ = fabricate_cycles(n_subjects=9, n_sessions=4, cycles_per_run=args.cycles_per_run, seed=1)
    t_fab = time.perf_counter() - t0
    print(f"python {platform.python_version()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    print(
        f"database: {len(cycles)} rows, {int(cycles['selected'].sum())} selected cycles, "
        f"{cycles['subject'].nunique()} subjects (fabricated in {t_fab:.2f} s)"
    )
    for i in range(args.repeat):
        timings: dict[str, float] = {}
        t0, c0 = time.perf_counter(), time.process_time()
        res = run_all_stats(cycles, timings=timings)
        total, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(
            f"run {i + 1}: run_all_stats {total:.2f} s wall, {cpu:.2f} s CPU (all threads), "
            f"{sum(len(t) for t in res.values())} result rows"
        )
        for name, sec in sorted(timings.items(), key=lambda x: -x[1]):
            print(f"  {name:24s} {sec:6.2f} s  ({len(res[name])} rows)")


if __name__ == "__main__":
    main()
