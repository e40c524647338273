"""`juggle run` on a thesis-size synthetic study: cold and warm wall time, peak memory, per-recording cost.

Usage: ``python benchmarks/bench_pipeline.py [--study DIR] [--subjects 9] [--sessions 4] [--block-s 120]
[--jobs 2] [--keep]``. The study is written once with ``juggle synth`` (not timed) unless ``--study`` points at
an existing one. Prints (targets of the pipeline issue in brackets, never asserted):

* cold ``juggle run --jobs N`` wall time [≤ 120 s with --jobs 2] and peak memory of the whole process tree
  (main + workers, summed RSS sampled every 0.1 s) [≤ 2 GiB];
* warm re-run wall time (nothing changed) [≤ 5 s];
* the per-recording time (median of the recording tasks' own time, from the cache manifests) and its ratio
  to the floor of the per-recording analysis issue: reading the block's files plus one 4th-order 10-Hz
  ``sosfiltfilt`` pass over all its channels (benchmarks/bench_analysis.py's definition).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _tree_rss(pid: int) -> int:
    """Summed RSS (bytes) of a process and all its descendants (from /proc)."""
    import psutil

    try:
        p = psutil.Process(pid)
        procs = [p] + p.children(recursive=True)
    except psutil.NoSuchProcess:
        return 0
    total = 0
    for q in procs:
        try:
            total += q.memory_info().rss
        except psutil.NoSuchProcess:
            pass
    return total


def run_measured(cmd: list[str], env: dict) -> tuple[float, int, int]:
    """Run ``cmd``; return (wall s, peak summed RSS bytes, exit status)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    peak = [0]
    done = threading.Event()

    def sample():
        while not done.is_set():
            peak[0] = max(peak[0], _tree_rss(proc.pid))
            time.sleep(0.1)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    out, _ = proc.communicate()
    wall = time.perf_counter() - t0
    done.set()
    th.join()
    tail = "\n".join(out.strip().splitlines()[-12:])
    print(tail)
    return wall, peak[0], proc.returncode


def floor_s(study: Path, n: int = 5) -> float:
    """Median over ``n`` juggling recordings of: read markers + eye file, one sosfiltfilt over all channels."""
    from scipy import signal

    from juggle_analysis.io import scan_study

    recs = scan_study(study).find(task="juggle")[:n]
    times = []
    for rec in recs:
        t0 = time.perf_counter()
        md = rec.load_markers()
        eye = rec.load_eye()
        sos = signal.butter(4, 10.0, fs=md.rate_hz, output="sos")
        x = np.nan_to_num(md.xyz.reshape(md.n_frames, -1))
        signal.sosfiltfilt(sos, x, axis=0)
        if eye is not None:
            e = np.nan_to_num(np.column_stack([eye.left.x, eye.left.y, eye.right.x, eye.right.y]))
            signal.sosfiltfilt(sos, e, axis=0)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", type=Path, default=None)
    ap.add_argument("--subjects", type=int, default=9)
    ap.add_argument("--sessions", type=int, default=4)
    ap.add_argument("--block-s", type=float, default=120.0)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--keep", action="store_true", help="keep the temporary folders")
    a = ap.parse_args(argv)
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    juggle = [sys.executable, "-m", "juggle.pipelines.cli"]
    tmp = Path(tempfile.mkdtemp(prefix="bench-pipeline-"))
    study = a.study
    if study is None or not (study / "study.json").is_file():
        study = study or tmp / "study"
        print(f"writing the study ({a.subjects} × {a.sessions} × 12 blocks of {a.block_s:g} s) → {study}")
        t0 = time.perf_counter()
        subprocess.run(
            juggle
            + [
                "synth",
                str(study),
                "--subjects",
                str(a.subjects),
                "--sessions",
                str(a.sessions),
                "--block-s",
                str(a.block_s),
                "--seed",
                str(a.seed),
                "--jobs",
                str(a.jobs),
            ],
            env=env,
            check=True,
            stdout=subprocess.DEVNULL,
        )
        print(f"  synth: {time.perf_counter() - t0:.1f} s (not part of the benchmark)")
    meta = json.loads((study / "study.json").read_text())
    n_files = sum(1 for _ in study.rglob("*") if _.is_file())
    size = sum(p.stat().st_size for p in study.rglob("*") if p.is_file())
    print(
        f"study: {study}  ({meta['design']['subjects']} subjects × {meta['design']['sessions']} sessions, "
        f"block {meta['design']['block_s']:g} s; {n_files} files, {size / 2**30:.2f} GiB)"
    )
    deriv = tmp / "deriv"
    cmd = juggle + ["run", str(study), "--out", str(deriv), "--jobs", str(a.jobs), "--no-progress"]
    print(f"\n== cold: {' '.join(cmd[2:])}")
    cold, peak, rc = run_measured(cmd, env)
    print("\n== warm re-run")
    warm, peak_w, rc_w = run_measured(cmd, env)
    man = [json.loads(p.read_text()) for p in (deriv / "cache" / "recording").glob("*/manifest.json")]
    rec_t = np.array([m["elapsed_s"] for m in man if m["status"] == "ok"])
    stage_t = {}
    for d in sorted((deriv / "cache").iterdir()):
        if d.is_dir():
            stage_t[d.name] = sum(json.loads(p.read_text()).get("elapsed_s", 0.0) for p in d.glob("*/manifest.json"))
    fl = floor_s(study)
    print("\n== results")
    print(f"cold run (--jobs {a.jobs}):  {cold:7.1f} s   [target ≤ 120 s]   exit {rc}")
    print(f"peak memory (tree RSS):     {peak / 2**30:7.2f} GiB [target ≤ 2 GiB]")
    print(f"warm re-run:                {warm:7.2f} s   [target ≤ 5 s]     exit {rc_w}")
    if rec_t.size:
        print(
            f"per recording: median {np.median(rec_t) * 1000:.0f} ms, p95 {np.percentile(rec_t, 95) * 1000:.0f} ms "
            f"over {rec_t.size} recordings (gaze included)"
        )
        print(f"floor (read + one sosfiltfilt pass): {fl * 1000:.0f} ms → ratio {np.median(rec_t) / fl:.1f}")
    print("CPU time by stage (s, summed over tasks): " + ", ".join(f"{k} {v:.1f}" for k, v in stage_t.items()))
    if not a.keep:
        shutil.rmtree(tmp, ignore_errors=True)
    else:
        print(f"kept: {tmp}")


if __name__ == "__main__":
    main()
