"""Benchmark of `juggle synth`: a thesis-size study (9 subjects x 4 sessions x
12 recordings of 120 s, plus the table recordings) by default.

Prints the wall time, the CPU time (parent and workers), the simulated-seconds-per-second ratio, the peak
resident memory of the parent and of the worker processes, and the study's
size on disk. Usage: python benchmarks/bench_synth.py [--subjects N]
[--sessions N] [--block-s S] [--jobs J] [--out DIR]

``--against REV`` times this checkout against another revision of the repository
in the same run instead: the same study is written by each in turn (``--repeats``
pairs, alternating, each a fresh process on its own copy of the code: the revision
is checked out in a temporary git worktree), and the script prints every wall and
CPU time, the medians, the ratio this / REV and whether the two studies are
byte-identical. REV must have the ``juggle`` package layout (``juggle.synthetic``)."""

from __future__ import annotations

import argparse
import filecmp
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from juggle.synthetic.config import load_config  # noqa: E402
from juggle.synthetic.study import write_study  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
#: import name -> folder of a checkout (pyproject.toml's package-dir)
PACKAGES = {"juggle/synthetic": "synthetic", "juggle/pipelines": "pipelines", "juggle/reports": "reports"}
CHILD = (
    "import sys; from pathlib import Path; "
    "from juggle.synthetic.config import load_config; from juggle.synthetic.study import write_study; "
    "cfg = load_config(None, subjects=int(sys.argv[2]), sessions=int(sys.argv[3]), block_s=float(sys.argv[4])); "
    "write_study(Path(sys.argv[1]), cfg, int(sys.argv[6]), jobs=None if sys.argv[5] == 'None' else int(sys.argv[5]))"
)


def _site(checkout: Path, where: Path) -> Path:
    """A folder that, first on PYTHONPATH, makes ``checkout``'s code the imported one."""
    (where / "juggle").mkdir(parents=True)
    for name, folder in PACKAGES.items():
        (where / name).symlink_to(checkout / folder, target_is_directory=True)
    (where / "juggle_analysis").symlink_to(checkout / "juggle_analysis", target_is_directory=True)
    return where


def _timed_study(site: Path, out: Path, a) -> tuple[float, float]:
    """Wall and CPU time (s) of one study written by a fresh process importing from ``site``."""
    shutil.rmtree(out, ignore_errors=True)
    env = dict(os.environ, PYTHONPATH=str(site))
    args = [str(out), str(a.subjects), str(a.sessions), str(a.block_s), str(a.jobs), str(a.seed)]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", CHILD, *args], env=env, check=True, cwd=site)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)


def _differing_files(a: Path, b: Path) -> list[str]:
    """Relative paths whose bytes differ between two study folders (or exist in one only)."""
    fa = {p.relative_to(a) for p in a.rglob("*") if p.is_file()}
    fb = {p.relative_to(b) for p in b.rglob("*") if p.is_file()}
    diff = sorted(str(p) for p in fa ^ fb)
    diff += sorted(str(p) for p in fa & fb if not filecmp.cmp(a / p, b / p, shallow=False))
    return diff


def against(a) -> None:
    """This checkout against revision ``a.against``, alternating, in one run."""
    with tempfile.TemporaryDirectory(prefix="bench_synth_vs_") as tmp:
        tmp = Path(tmp)
        base = tmp / "base"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-q", str(base), a.against], check=True)
        try:
            sites = {"this": _site(REPO, tmp / "site_this"), a.against: _site(base, tmp / "site_base")}
            times = {k: [] for k in sites}
            for i in range(a.repeats):
                for k, site in sites.items():
                    wall, cpu = _timed_study(site, tmp / f"study_{'this' if k == 'this' else 'base'}", a)
                    times[k].append((wall, cpu))
                    print(f"run {i + 1} {k}: wall {wall:.1f} s, CPU {cpu:.1f} s", flush=True)
            med = {k: tuple(statistics.median(x[j] for x in v) for j in (0, 1)) for k, v in times.items()}
            for k, (w, c) in med.items():
                print(f"median {k}: wall {w:.1f} s, CPU {c:.1f} s")
            print(
                f"ratio this / {a.against}: wall {med['this'][0] / med[a.against][0]:.3f}, "
                f"CPU {med['this'][1] / med[a.against][1]:.3f} (medians of {a.repeats} alternating runs)"
            )
            diff = _differing_files(tmp / "study_this", tmp / "study_base")
            print("studies byte-identical" if not diff else f"studies differ in {len(diff)} files, e.g. {diff[:3]}")
        finally:
            subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(base)], check=False)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--subjects", type=int, default=9)
    ap.add_argument("--sessions", type=int, default=4)
    ap.add_argument("--block-s", type=float, default=120.0)
    ap.add_argument("--jobs", type=int, default=None)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", default=None, help="keep the study here (default: a temporary folder, removed)")
    ap.add_argument("--against", default=None, help="time this checkout against this git revision, in one run")
    ap.add_argument("--repeats", type=int, default=3, help="with --against: alternating pairs of runs")
    a = ap.parse_args()
    if a.against:
        against(a)
        return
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
