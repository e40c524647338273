"""`juggle power` cost: one replicate of a design, where its time goes, and the wall time of K replicates.

Usage: ``python benchmarks/bench_power.py [--sessions 4] [--block-s 120] [--replicates 20]
[--subjects 3,6,9] [--jobs 2] [--seed 0] [--skip-sweep] [--compare-skip] [--extrapolate-to K]``.
Defaults are the thesis design (9 subjects x 4 sessions x 12 recordings of 120 s, with calibrations).
Prints, with the 1-minute load average before and after each figure (the machine may be shared):

* one replicate at the largest size, in one process, as ``juggle power`` runs it (no ground-truth
  files and no calibration/validation recordings; the gaze calibration/validation, examples, stats
  and report steps left out; only the statistics tables the findings use): the simulation per
  kind of recording and the analysis per pipeline step (the steps' own times, from the cache
  manifests);
* ``--compare-skip``: the same replicate (same seed) the way that leaves nothing out (truth files
  written, every step but examples and report, every statistics table), its split, the ratio of
  the two in this run, and whether the two give the same findings;
* unless ``--skip-sweep``: the wall time of ``run_power`` with K replicates per size on ``--jobs``
  processes, the throughput, and (``--extrapolate-to``) the wall time of another K scaled from the
  measured one, labelled as an extrapolation.

Smaller ``--sessions`` / ``--block-s`` give a reduced design (say so when quoting the figures).
User documentation of the costs: docs/power.md.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from collections import defaultdict
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path

import pandas as pd

#: the generator's per-recording writers (timed separately; the rest of write_study is "other")
WRITERS = {"_write_juggle": "juggle", "_write_calib": "calib/validation", "_write_table_recording": "table"}


def _load() -> str:
    return f"load {os.getloadavg()[0]:.2f}"


@contextmanager
def _timed_writers(times: dict):
    """Time the generator's per-recording writers (same process: write_study(jobs=1))."""
    from juggle.synthetic import study as S

    saved = {name: getattr(S, name) for name in WRITERS}

    def wrap(name, fn):
        def timed(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                times[WRITERS[name]] += time.perf_counter() - t0

        return timed

    for name, fn in saved.items():
        setattr(S, name, wrap(name, fn))
    try:
        yield
    finally:
        for name, fn in saved.items():
            setattr(S, name, fn)


def _stage_times(deriv: Path) -> dict:
    """Seconds per pipeline step: the sum of its tasks' own times (cache manifests)."""
    by = defaultdict(float)
    for m in (deriv / "cache").rglob("manifest.json"):
        j = json.loads(m.read_text())
        by[j["task"].split("/", 1)[0]] += float(j.get("elapsed_s", 0.0))
    return dict(by)


def one_replicate(design: dict, n: int, seed: int, lean: bool, tmp: Path) -> dict:
    """Simulate and analyse one replicate; its times and findings."""
    from juggle.pipelines import config as C
    from juggle.pipelines.pipeline import build_pipeline, run_pipeline, skip_stages
    from juggle.pipelines.power import NEEDED_TABLES, SKIP_STAGES, needed_tables, replicate_design
    from juggle.synthetic import write_study

    from juggle_analysis.stats.power import detect_findings

    name = "lean" if lean else "full"
    study, deriv = tmp / f"study-{name}", tmp / f"deriv-{name}"
    sim = defaultdict(float)
    load0 = _load()
    t0 = time.perf_counter()
    with _timed_writers(sim):
        write_study(study, replicate_design(design, n), seed, jobs=1, truth=not lean, calibrations=not lean)
    t1 = time.perf_counter()
    sim["other"] = (t1 - t0) - sum(sim.values())
    config = C.load_config(None)
    pipe = build_pipeline(study, deriv, config)
    if lean:
        skip_stages(pipe, SKIP_STAGES, per_recording_ok=True)
    else:
        skip_stages(pipe, ("examples", "report"))
    run_pipeline(pipe, jobs=1, progress=False)
    t2 = time.perf_counter()
    if lean:
        tables = needed_tables(deriv, config)
    else:
        tables = {
            t: pd.read_csv(deriv / "stats" / f"{t}.csv", keep_default_na=False, na_values=[""]) for t in NEEDED_TABLES
        }
    t3 = time.perf_counter()
    stages = _stage_times(deriv)
    if lean:
        stages["needed stats tables"] = t3 - t2
    stages["runner overhead"] = (t3 - t1) - sum(stages.values())
    return {
        "name": name,
        "total": t3 - t0,
        "simulate": t1 - t0,
        "analyse": t3 - t1,
        "sim": dict(sim),
        "stages": stages,
        "findings": detect_findings(tables),
        "load": f"{load0} -> {_load()}",
    }


def _print_replicate(r: dict, n: int) -> None:
    how = (
        "as juggle power runs it (no truth files, no calib recordings; examples, stats, report left out)"
        if r["name"] == "lean"
        else "leaving nothing out (truth files, every step but examples/report, every stats table)"
    )
    print(f"one replicate, {n} subjects, 1 process, {how}:")
    print(f"  total {r['total']:.1f} s = simulate {r['simulate']:.1f} s + analyse {r['analyse']:.1f} s  [{r['load']}]")
    print("  simulate: " + ", ".join(f"{k} {v:.1f} s" for k, v in sorted(r["sim"].items(), key=lambda kv: -kv[1])))
    print("  analyse:  " + ", ".join(f"{k} {v:.1f} s" for k, v in sorted(r["stages"].items(), key=lambda kv: -kv[1])))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sessions", type=int, default=4)
    ap.add_argument("--block-s", type=float, default=120.0)
    ap.add_argument("--replicates", type=int, default=20)
    ap.add_argument("--subjects", default="3,6,9")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-sweep", action="store_true", help="only the one-replicate figures")
    ap.add_argument("--compare-skip", action="store_true", help="also time the replicate leaving nothing out")
    ap.add_argument("--extrapolate-to", type=int, default=None, help="scale the sweep's wall time to this K")
    args = ap.parse_args()

    from juggle.pipelines.power import run_power
    from juggle.synthetic.config import load_defaults, merge

    sizes = sorted(int(x) for x in args.subjects.split(","))
    design = merge(load_defaults(), {"design": {"sessions": args.sessions, "block_s": args.block_s}})
    d = design["design"]
    print(f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC, {os.cpu_count()} CPUs, {_load()}")
    print(
        f"design: {d['sessions']} session(s) x {2 * len(d['blocks_ms'])} recordings of {d['block_s']} s, "
        f"calibrations {d['calibrations_per_session']}, validation {d['validation_protocol']}"
    )
    n = max(sizes)
    with tempfile.TemporaryDirectory(prefix="bench-power-") as tmp:
        lean = one_replicate(design, n, args.seed, True, Path(tmp))
        shutil.rmtree(Path(tmp) / "study-lean", ignore_errors=True)  # disk: a thesis-size study is gigabytes
        _print_replicate(lean, n)
        if args.compare_skip:
            full = one_replicate(design, n, args.seed, False, Path(tmp))
            _print_replicate(full, n)
            same = lean["findings"].equals(full["findings"])
            print(
                f"ratio (this run, seed {args.seed}): leaving nothing out / as juggle power runs it = "
                f"{full['total'] / lean['total']:.2f} (simulate {full['simulate'] / lean['simulate']:.2f}, "
                f"analyse {full['analyse'] / lean['analyse']:.2f}); same findings: {same}"
            )
    if args.skip_sweep:
        return
    with tempfile.TemporaryDirectory(prefix="bench-power-sweep-") as tmp:
        load0 = _load()
        t0 = time.perf_counter()
        run_power(design, tmp, args.replicates, sizes, seed=args.seed, jobs=args.jobs, progress=True)
        wall = time.perf_counter() - t0
    k = args.replicates * len(sizes)
    print(
        f"K = {args.replicates} at {sizes} subjects ({k} studies), --jobs {args.jobs}: {wall:.1f} s wall "
        f"[{load0} -> {_load()}]"
    )
    print(f"throughput: {k / wall * 3600:.1f} studies/hour")
    if args.extrapolate_to:
        kt = args.extrapolate_to
        est = wall * kt / args.replicates
        per = lean["total"] * sum(sizes) / n / args.jobs
        print(
            f"extrapolated, not measured: K = {kt} at {sizes} subjects, --jobs {args.jobs}: "
            f"~ {est:.0f} s ({est / 3600:.1f} h) = the sweep's wall time x {kt}/{args.replicates}; "
            f"~ {kt * per:.0f} s ({kt * per / 3600:.1f} h) = K x the one-replicate time x sum(sizes)/{n} / jobs "
            "(cost taken as proportional to the subjects, the jobs as fully parallel)"
        )


if __name__ == "__main__":
    main()
