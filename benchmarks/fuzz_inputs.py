"""Fuzz the study's readers with many corrupted inputs; print counts per outcome class.

Every case is read in a child process with a time limit, so a crash or an
endless loop of a reader is counted, not suffered:

* ``clear error``        — RecordingFormatError naming the file;
* ``accepted identical`` — read, equal to the unmutated file;
* ``accepted changed``   — read, different, from a mutation that may be valid (a changed digit);
* ``accepted wrong``     — read although the mutation must be refused (truncation, non-finite …);
* ``other exception``    — any other exception (or an error naming no file);
* ``crash``              — the child died (signal);
* ``hang``               — the child ran past the time limit.

The cases are those of ``tests/fuzz_corpus.py`` (more rounds than the test
suite runs), plus random mutations of the C3D sample files of
``shared/data/c3d`` read through ``read_markers`` (whose isolation turns a
crash of ezc3d into a clear error: the counts say whether it does).

    python benchmarks/fuzz_inputs.py --rounds 40 --c3d 200 --timeout 20
"""

from __future__ import annotations

import argparse
import collections
import multiprocessing as mp
import os
import random
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))

import fuzz_corpus as F  # noqa: E402

CLASSES = (
    "clear error",
    "accepted identical",
    "accepted changed",
    "accepted wrong",
    "other exception",
    "crash",
    "hang",
)


def _worker(case, conn):
    try:
        conn.send(F.classify(case))
    except Exception as exc:  # noqa: BLE001
        conn.send(("other exception", f"{type(exc).__name__}: {exc}"))


def run_case(case, timeout_s: float) -> tuple[str, str]:
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_worker, args=(case, send))
    p.start()
    send.close()
    try:
        if not recv.poll(timeout_s):
            p.kill()
            return "hang", f"no answer within {timeout_s:g} s"
        try:
            return recv.recv()
        except EOFError:
            p.join()
            return "crash", f"exit code {p.exitcode}"
    finally:
        if p.is_alive():
            p.kill()
        p.join()


def c3d_cases(root: Path, n: int, seed: int) -> list:
    """Random mutations of the C3D sample suite (shared/data/c3d): truncations and header/parameter bytes."""
    shared = REPO.parent / "shared" / "data" / "c3d"
    samples = sorted(shared.glob("*.c3d")) if shared.is_dir() else []
    if not samples:
        return []
    rng = random.Random(seed)
    out = []
    for i in range(n):
        src = rng.choice(samples)
        b = bytearray(src.read_bytes())
        kind = rng.choice(["truncate", "header byte", "parameter bytes"])
        if kind == "truncate":
            b = b[: rng.randrange(len(b))]
        elif kind == "header byte":
            b[rng.randrange(512)] = rng.randrange(256)
        else:
            for _ in range(rng.randint(1, 3)):
                b[rng.randrange(512, min(len(b), 4 * 512))] = rng.randrange(256)
        d = root / "c3d" / f"{i:04d}"
        d.mkdir(parents=True)
        p = d / src.name
        p.write_bytes(bytes(b))
        # a truncated file must be refused unless the cut lies in the padding after the data (the
        # file then reads as the original: compared in classify_c3d); a changed byte may leave a
        # valid file
        ref = str(src) if kind == "truncate" else None
        out.append(F.Case(f"c3d/{i:04d} {kind} of {src.name}", p, "c3d-any", kind, kind == "truncate", ref))
    return out


def classify_c3d(case) -> tuple[str, str]:
    from juggle_analysis.io import RecordingFormatError, read_markers

    try:
        got = read_markers(case.path)
    except RecordingFormatError as exc:
        ok = exc.path is not None and Path(exc.path).name == case.path.name
        return ("clear error", exc.problem) if ok else ("other exception", str(exc))
    except Exception as exc:  # noqa: BLE001
        return "other exception", f"{type(exc).__name__}: {exc}"
    if case.reference is not None:  # a truncation: harmless only if it cut nothing but padding
        orig = read_markers(case.reference)
        if F.same((got.labels, got.rate_hz, got.xyz), (orig.labels, orig.rate_hz, orig.xyz)):
            return "accepted identical", ""
    return ("accepted wrong" if case.must_refuse else "accepted changed"), ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rounds", type=int, default=40, help="rounds of every mutation per reader")
    ap.add_argument("--c3d", type=int, default=100, help="random C3D mutations")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--timeout", type=float, default=30.0, help="seconds per case before it counts as a hang")
    ap.add_argument("--show", type=int, default=5, help="examples printed per bad class")
    a = ap.parse_args(argv)
    os.environ["JUGGLE_READER_TIMEOUT_S"] = str(a.timeout)  # the C3D guard's own limit
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        cases = F.cases(root, n_per_kind=a.rounds, seed=a.seed) + c3d_cases(root, a.c3d, a.seed)
        counts: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
        examples = collections.defaultdict(list)
        t0 = time.perf_counter()
        for case in cases:
            if case.reader == "c3d-any":
                case.reader = "c3d"
                kind, detail = run_case_c3d(case, a.timeout)
            else:
                kind, detail = run_case(case, a.timeout)
            counts[case.reader][kind] += 1
            if kind in ("accepted wrong", "other exception", "crash", "hang"):
                examples[kind].append(f"{case.name}: {detail[:160]}")
        wall = time.perf_counter() - t0
    total = collections.Counter()
    print(f"{len(cases)} cases in {wall:.1f} s ({a.rounds} rounds, {a.c3d} C3D, seed {a.seed})")
    print(f"{'reader':14s}" + "".join(f"{c:>20s}" for c in CLASSES))
    for reader in sorted(counts):
        total.update(counts[reader])
        print(f"{reader:14s}" + "".join(f"{counts[reader][c]:20d}" for c in CLASSES))
    print(f"{'all':14s}" + "".join(f"{total[c]:20d}" for c in CLASSES))
    for kind, ex in examples.items():
        print(f"\n{kind}:")
        for line in ex[: a.show]:
            print(f"  {line}")
    return 0 if not any(total[c] for c in ("accepted wrong", "other exception", "crash", "hang")) else 1


def _worker_c3d(case, conn):
    try:
        conn.send(classify_c3d(case))
    except Exception as exc:  # noqa: BLE001
        conn.send(("other exception", f"{type(exc).__name__}: {exc}"))


def run_case_c3d(case, timeout_s: float) -> tuple[str, str]:
    ctx = mp.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    p = ctx.Process(target=_worker_c3d, args=(case, send))
    p.start()
    send.close()
    try:
        # the reader's own time limit must answer first; twice it is a hang of the guard itself
        if not recv.poll(2 * timeout_s + 10):
            p.kill()
            return "hang", f"no answer within {2 * timeout_s + 10:g} s"
        try:
            return recv.recv()
        except EOFError:
            p.join()
            return "crash", f"exit code {p.exitcode}"
    finally:
        if p.is_alive():
            p.kill()
        p.join()


if __name__ == "__main__":
    sys.exit(main())
