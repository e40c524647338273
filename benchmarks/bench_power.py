"""`juggle power` cost: one replicate of a design, and the wall time of K replicates at 3/6/9 subjects.

Usage: ``python benchmarks/bench_power.py [--sessions 4] [--block-s 120] [--replicates 20]
[--subjects 3,6,9] [--jobs 2] [--skip-sweep]``. Defaults are the thesis design (9 subjects x 4 sessions
x 12 recordings of 120 s, with calibrations). Prints

* the wall time of one replicate (simulate + analyse, one process) at the largest size, split into
  the simulation and the analysis;
* the wall time of ``run_power`` with K replicates per size on ``--jobs`` processes (``--skip-sweep``
  leaves it out) and the replicate throughput.

Smaller ``--sessions`` / ``--block-s`` give a reduced design (say so when quoting the figures).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sessions", type=int, default=4)
    ap.add_argument("--block-s", type=float, default=120.0)
    ap.add_argument("--replicates", type=int, default=20)
    ap.add_argument("--subjects", default="3,6,9")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--skip-sweep", action="store_true")
    args = ap.parse_args()

    from juggle.pipelines import config as C
    from juggle.pipelines.pipeline import build_pipeline, run_pipeline
    from juggle.pipelines.power import SKIP_STAGES, run_power
    from juggle.synthetic import write_study
    from juggle.synthetic.config import load_defaults, merge

    sizes = [int(x) for x in args.subjects.split(",")]
    design = merge(load_defaults(), {"design": {"sessions": args.sessions, "block_s": args.block_s}})
    d = design["design"]
    print(
        f"design: {d['sessions']} session(s) x {2 * len(d['blocks_ms'])} recordings of {d['block_s']} s, "
        f"calibrations {d['calibrations_per_session']}, validation {d['validation_protocol']}"
    )
    with tempfile.TemporaryDirectory(prefix="bench-power-") as tmp:
        study, deriv = Path(tmp) / "study", Path(tmp) / "deriv"
        design["design"]["subjects"] = max(sizes)
        t0 = time.perf_counter()
        write_study(study, design, seed=0, jobs=1)
        t1 = time.perf_counter()
        run_pipeline(build_pipeline(study, deriv, C.load_config(None)), jobs=1, progress=False, skip=SKIP_STAGES)
        t2 = time.perf_counter()
        print(
            f"one replicate, {max(sizes)} subjects, 1 process: {t2 - t0:.1f} s "
            f"(simulate {t1 - t0:.1f} s, analyse {t2 - t1:.1f} s)"
        )
    if args.skip_sweep:
        return
    with tempfile.TemporaryDirectory(prefix="bench-power-sweep-") as tmp:
        t0 = time.perf_counter()
        run_power(design, tmp, args.replicates, sizes, seed=0, jobs=args.jobs, progress=True)
        wall = time.perf_counter() - t0
    n = args.replicates * len(sizes)
    print(f"K = {args.replicates} at {sizes} subjects ({n} studies), --jobs {args.jobs}: {wall:.1f} s wall")
    print(f"throughput: {n / wall * 3600:.1f} studies/hour")


if __name__ == "__main__":
    main()
