"""Executors of the pipeline's per-recording tasks: serial, a local process pool, a Dask cluster.

Every executor runs :func:`execute_task` on ``(func, spec, upstream)`` items and
yields ``(task id, outcome)``; workers never write into DERIV (they return
bytes, the runner writes them), so the outputs are byte-identical whichever
executor ran the tasks. An executor-level failure (a killed worker) is reported
with status ``"crashed"`` and never cached.
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator

from .cache import code_version

__all__ = ["DaskExecutor", "LocalProcessExecutor", "SerialExecutor", "execute_task", "make_executor"]


# --------------------------------------------------------------------------- execution wrappers


def execute_task(func: Callable, spec: dict, upstream: dict) -> dict:
    """Run one task function and capture its outcome (the unit sent to executors).

    Returns ``{"status": "ok", "result": {path: bytes}, "summary": {...}, "elapsed_s": t}``
    or ``{"status": "failed", "error": "Type: message", "traceback": "..."}``.
    Never raises for an error inside ``func`` (a failure is data).
    """
    t0 = time.perf_counter()
    try:
        out = func(spec, upstream)
        summary: dict = {}
        if isinstance(out, tuple):
            out, summary = out
        if not isinstance(out, dict) or not all(isinstance(v, bytes) for v in out.values()):
            raise TypeError(f"task function {func.__qualname__} must return dict[str, bytes]")
        return {"status": "ok", "result": out, "summary": summary, "elapsed_s": time.perf_counter() - t0}
    except Exception as exc:  # noqa: BLE001 — recorded, never silent
        return {
            "status": "failed",
            "error": f"{type(exc).__name__}: {exc}",
            "traceback": traceback.format_exc(),
            "elapsed_s": time.perf_counter() - t0,
        }


# --------------------------------------------------------------------------- executors


class SerialExecutor:
    """Run tasks one after the other in this process (``--jobs 1``)."""

    name = "serial"

    def __init__(self):
        self.n_workers = 1

    def run(self, items: Iterable[tuple[str, Callable, dict, dict]]) -> Iterator[tuple[str, dict]]:
        for tid, func, spec, upstream in items:
            yield tid, execute_task(func, spec, upstream)

    def close(self):
        pass


class LocalProcessExecutor:
    """A pool of local worker processes (``--jobs N``); at most ``2·N`` tasks in flight."""

    name = "local"

    def __init__(self, jobs: int | None = None, preload: Iterable[str] = ()):
        import importlib.util
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self.n_workers = max(1, int(jobs or os.cpu_count() or 1))
        ctx = mp.get_context("forkserver" if sys.platform.startswith("linux") else "spawn")
        if ctx.get_start_method() == "forkserver" and preload:
            # the fork server imports the heavy modules once; every worker is forked from it
            ctx.set_forkserver_preload([m for m in preload if importlib.util.find_spec(m.split(".")[0])])
        self.pool = ProcessPoolExecutor(max_workers=self.n_workers, mp_context=ctx)

    def run(self, items):
        from concurrent.futures import FIRST_COMPLETED, wait

        items = iter(items)
        window = 2 * self.n_workers
        inflight: dict = {}
        exhausted = False
        while True:
            while not exhausted and len(inflight) < window:
                try:
                    tid, func, spec, upstream = next(items)
                except StopIteration:
                    exhausted = True
                    break
                inflight[self.pool.submit(execute_task, func, spec, upstream)] = tid
            if not inflight:
                return
            done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
            for fut in done:
                tid = inflight.pop(fut)
                try:
                    yield tid, fut.result()
                except Exception as exc:  # worker crashed: not cached
                    yield tid, {"status": "crashed", "error": f"worker crashed: {type(exc).__name__}: {exc}"}

    def close(self):
        self.pool.shutdown(wait=True, cancel_futures=True)


class DaskExecutor:
    """Send tasks to an existing Dask distributed cluster (``--scheduler ADDRESS``).

    ``address`` may also be a ``distributed.Client`` or a ``LocalCluster``.
    The workers must be able to import ``juggle_analysis``/``pipelines`` and
    read STUDY at the same path (shared file system). At most ``2·workers``
    tasks are in flight, so memory stays bounded.
    """

    name = "dask"

    def __init__(self, address, check_code: Iterable[str] = ()):
        from distributed import Client

        self._own = True
        if isinstance(address, Client):
            self.client, self._own = address, False
        else:
            try:
                self.client = Client(address, timeout="20s")
            except OSError as exc:
                raise RuntimeError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
        check_code = sorted(set(check_code))
        if check_code:
            mine = code_version(check_code)
            theirs = self.client.run(code_version, check_code)
            bad = {w: v for w, v in theirs.items() if v != mine}
            if bad:
                self.close()
                raise RuntimeError(
                    f"Dask worker(s) {sorted(bad)} run other code than this process "
                    f"({check_code}: {mine} here, {sorted(set(bad.values()))} there); "
                    "their results would not be identical: restart them from this checkout"
                )
        info = self.client.scheduler_info()
        workers = info.get("workers", {})
        self.n_workers = max(1, sum(int(w.get("nthreads", 1)) for w in workers.values()) or len(workers) or 1)

    def run(self, items):
        from distributed import as_completed

        items = iter(items)
        window = 2 * self.n_workers
        ac = as_completed()
        ids: dict = {}

        def submit_one():
            try:
                tid, func, spec, upstream = next(items)
            except StopIteration:
                return False
            fut = self.client.submit(
                execute_task, func, spec, upstream, pure=False, key=f"juggle-{tid}-{time.time_ns()}"
            )
            ids[fut.key] = tid
            ac.add(fut)
            return True

        n = 0
        while n < window and submit_one():
            n += 1
        for fut in ac:
            tid = ids.pop(fut.key)
            try:
                res = fut.result()
            except Exception as exc:  # KilledWorker etc.: not cached
                res = {"status": "crashed", "error": f"dask worker failed: {type(exc).__name__}: {exc}"}
            fut.release()
            yield tid, res
            submit_one()

    def close(self):
        if self._own:
            self.client.close()


def make_executor(jobs: int | None = None, scheduler=None, preload: Iterable[str] = (), check_code: Iterable[str] = ()):
    """``scheduler`` (address/Client) → Dask; ``jobs == 1`` → serial; else a local process pool."""
    if scheduler is not None:
        return DaskExecutor(scheduler, check_code=check_code)
    if jobs == 1:
        return SerialExecutor()
    return LocalProcessExecutor(jobs, preload=preload)
