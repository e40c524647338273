"""Benchmark of `juggle synth`: a thesis-size study (9 subjects x 4 sessions x
12 recordings of 120 s, plus the table recordings) by default.

Prints the wall time, the CPU time (parent and workers), the simulated-seconds-per-second ratio, the peak
resident memory of the parent and of the worker processes, and the study's
size on disk. Usage: python benchmarks/bench_synth.py [--subjects N]
[--sessions N] [--block-s S] [--jobs J] [--out DIR]"""

from __future__ import annotations

import argparse
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from juggle.synthetic.config import load_config  # noqa: E402
from juggle.synthetic.study import write_study  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--subjects", type=int, default=9)
    ap.add_argument("--sessions", type=int, default=4)
    ap.add_argument("--block-s", type=float, default=120.0)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None, help="keep the study here (default: a temporary folder, removed)")
    a = ap.parse_args()
    cfg = load_config(None, subjects=a.subjects, sessions=a.sessions, block_s=a.block_s)
    out = Path(a.out) if a.out else Path(tempfile.mkdtemp(prefix="bench_synth_")) / "study"
    t0 = time.perf_counter()
    r0s, r0c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    write_study(out, cfg, a.seed, jobs=a.jobs)
    wall = time.perf_counter() - t0
    r1s, r1c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = sum(getattr(r1, f) - getattr(r0, f) for r0, r1 in ((r0s, r1s), (r0c, r1c)) for f in ("ru_utime", "ru_stime"))
    n_rec = a.subjects * a.sessions * 2 * len(cfg["design"]["blocks_ms"])
    sim_s = n_rec * a.block_s
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    self_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    child_mb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(
        f"study: {a.subjects} subjects x {a.sessions} sessions x {2 * len(cfg['design']['blocks_ms'])} "
        f"recordings of {a.block_s:g} s (+ {a.subjects * a.sessions} table recordings)"
    )
    print(f"wall time: {wall:.1f} s; CPU time (parent + workers, user + system): {cpu:.1f} s")
    print(f"simulated: {sim_s:.0f} s -> {sim_s / wall:.0f} simulated seconds per second")
    print(f"peak RSS: parent {self_mb:.0f} MiB, largest worker {child_mb:.0f} MiB")
    print(f"on disk: {size / 2**20:.0f} MiB")
    if not a.out:
        shutil.rmtree(out.parent)


if __name__ == "__main__":
    main()
