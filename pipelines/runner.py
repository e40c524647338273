"""Generic cached stage runner: tasks, planning, running, publishing, progress.

The model (after MNE-BIDS-Pipeline): the pipeline is a DAG of *tasks*; each task
is one stage applied to one unit (a session, a recording, the study). A task
declares

* ``inputs``  — the raw files it reads (keyed by their bytes),
* ``config``  — the configuration values it uses (only those; a change to any
  other key does not touch it),
* ``code``    — the code version of the modules it runs,
* ``deps``    — upstream tasks (keyed by their own keys, Make-style),

and its *cache key* is the SHA-256 of all four. A task's result is a dict
``{relative path: bytes}`` (small tables as parquet/CSV/JSON bytes), stored
under ``DERIV/cache/<stage>/<unit>/`` with a ``manifest.json`` written last
(temp file + ``os.replace``), so an interrupted run leaves either a complete
entry or none and the next run resumes where it stopped.

Task functions are top-level (picklable) functions ``func(spec, upstream)``:
``spec`` is a small picklable dict (paths, config values), ``upstream`` maps a
dependency's task id to its result (dict of bytes) and status. Workers never
write into DERIV: they return bytes and the main process writes them, so the
outputs are byte-identical whichever executor ran the task (serial, local
process pool, Dask distributed).

A task that raises is *failed*: the error is recorded (and cached under the
same key, so an unchanged re-run does not retry it unless ``retry_failed``);
downstream tasks that *require* it fail with an explanatory error, those that
only *collect* it (the study database) go on without it. Executor-level
failures (a killed worker, an interrupt) are never cached.
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from .cache import (
    CACHE_DIRNAME,
    HASH_INDEX,
    FileHasher,
    TaskCache,
    atomic_write_bytes,
    atomic_write_text,
    canonical_json,
    code_version,
    diff_reason,
    sha256_bytes,
    spec_fingerprint,
)
from .executors import SerialExecutor, execute_task

log = logging.getLogger("juggle.pipeline")


# --------------------------------------------------------------------------- tasks


@dataclass
class Task:
    """One stage applied to one unit.

    Parameters
    ----------
    stage : str
        Stage name (``table_transform``, ``recording`` …), a directory under the cache.
    unit : str
        Unit name (session ``sub-01_ses-1``, a recording stem, ``study``).
    func : callable
        Top-level function ``func(spec, upstream) -> dict[str, bytes]`` (or
        ``(dict, summary)``); must be importable by workers.
    spec : dict
        Small picklable arguments (paths as strings, config values).
    inputs : list of paths
        Raw files whose bytes key the task.
    config : dict
        The configuration values the task uses (dotted key → value).
    code : list of str
        Modules/packages whose source versions the task.
    deps : list of str
        Upstream task ids; ``required`` ones must have succeeded.
    remote : bool
        Heavy per-recording work: sent to the executor. Otherwise run in the
        main process (study-level stages).
    publish : bool
        Copy the result's files into DERIV (relative paths) after success;
        names starting with ``_`` stay in the cache only.
    """

    stage: str
    unit: str
    func: Callable
    spec: dict = field(default_factory=dict)
    inputs: list = field(default_factory=list)
    config: dict = field(default_factory=dict)
    code: list = field(default_factory=list)
    deps: list = field(default_factory=list)
    required: list | None = None  # None = all deps required
    remote: bool = False
    publish: bool = False
    label: str = ""

    @property
    def id(self) -> str:
        return f"{self.stage}/{self.unit}"

    def required_deps(self) -> list[str]:
        return list(self.deps) if self.required is None else list(self.required)


@dataclass
class TaskState:
    """What the runner knows about one task in this run."""

    task: Task
    key: str = ""
    components: dict = field(default_factory=dict)
    status: str = "pending"  # pending | cached | ok | failed
    reason: str = ""
    error: str = ""
    summary: dict = field(default_factory=dict)
    elapsed_s: float = 0.0
    result: dict | None = None  # loaded lazily


# --------------------------------------------------------------------------- the runner


class Runner:
    """Plan and run a task graph with caching under ``deriv/cache``.

    Parameters
    ----------
    tasks : list of Task
        In any order; dependencies must be in the list.
    deriv : path
        The derivatives directory (created).
    protect : list of paths
        Directories that must never be written to (STUDY); any attempt is a bug
        and raises.
    """

    def __init__(
        self,
        tasks: list[Task],
        deriv: str | os.PathLike,
        protect: Iterable = (),
        retry_failed: bool = False,
        rehash: bool = False,
        progress: bool = True,
    ):
        self.deriv = Path(deriv).resolve()
        self.cache = self.deriv / CACHE_DIRNAME
        self.protect = [Path(p).resolve() for p in protect]
        for p in self.protect:
            if self.deriv == p or p in self.deriv.parents:
                raise ValueError(
                    f"the output directory {self.deriv} is inside the study {p}; "
                    "STUDY is read-only: choose --out outside it"
                )
        self.retry_failed = retry_failed
        self.progress = progress
        self.hasher = FileHasher(self.cache / HASH_INDEX, rehash=rehash)
        self.entries = TaskCache(self.cache)
        self.states: dict[str, TaskState] = {}
        for t in tasks:
            if t.id in self.states:
                raise ValueError(f"duplicate task {t.id}")
            self.states[t.id] = TaskState(t)
        for s in self.states.values():
            for d in s.task.deps:
                if d not in self.states:
                    raise ValueError(f"task {s.task.id} depends on unknown task {d}")
        self.order = self._toposort()

    # ---------------------------------------------------------------- graph
    def _toposort(self) -> list[str]:
        order, mark = [], {}

        def visit(tid, stack=()):
            m = mark.get(tid)
            if m == 2:
                return
            if m == 1:
                raise ValueError(f"dependency cycle through {tid}")
            mark[tid] = 1
            for d in self.states[tid].task.deps:
                visit(d)
            mark[tid] = 2
            order.append(tid)

        for tid in self.states:
            visit(tid)
        return order

    def _entry_dir(self, task: Task) -> Path:
        return self.entries.entry_dir(task.stage, task.unit)

    def _read_manifest(self, task: Task) -> dict | None:
        return self.entries.read_manifest(task.stage, task.unit)

    # ---------------------------------------------------------------- planning
    def plan(self) -> list[TaskState]:
        """Compute every task's key and decide cached vs to-compute (with the reason)."""
        will_run: set[str] = set()
        self._prehash()
        for tid in self.order:
            st = self.states[tid]
            t = st.task
            inputs = {}
            for p in t.inputs:
                p = Path(p)
                try:
                    inputs[str(p)] = self.hasher(p)
                except FileNotFoundError:
                    inputs[str(p)] = "<missing>"
            comps = {
                "stage": t.stage,
                "unit": t.unit,
                "code": code_version(t.code) if t.code else "",
                "config": {k: t.config[k] for k in sorted(t.config)},
                "inputs": inputs,
                "deps": {d: self.states[d].key for d in t.deps},
                "spec": spec_fingerprint(t.spec),
            }
            st.components = comps
            st.key = sha256_bytes(canonical_json(comps).encode())
            old = self._read_manifest(t)
            ok_files = old is not None and old.get("key") == st.key and self._entry_complete(t, old)
            if ok_files and old.get("status") == "failed" and self.retry_failed:
                ok_files = False
            upstream_runs = [d for d in t.deps if d in will_run]
            if ok_files and upstream_runs:
                ok_files = False
            if ok_files:
                st.status = "cached"
                st.reason = "up to date" + (" (failed before)" if old.get("status") == "failed" else "")
                st.error = old.get("error", "")
                st.summary = old.get("summary", {})
                st.elapsed_s = old.get("elapsed_s", 0.0)
                st.cached_status = old.get("status")
            else:
                st.status = "pending"
                if old is not None and old.get("key") == st.key and upstream_runs:
                    st.reason = f"upstream to be recomputed: {upstream_runs[0]}" + (
                        f" (+{len(upstream_runs) - 1} more)" if len(upstream_runs) > 1 else ""
                    )
                else:
                    st.reason = diff_reason(old, comps, old.get("status") if old else None)
                will_run.add(tid)
        self.hasher.save()
        return [self.states[t] for t in self.order]

    def _prehash(self, threads: int = 4):
        """Hash every input file once, in a few threads (hashlib releases the GIL on large buffers)."""
        from concurrent.futures import ThreadPoolExecutor

        paths = sorted({str(Path(p)) for st in self.states.values() for p in st.task.inputs})

        def one(p):
            try:
                return p, self.hasher.digest_only(p)
            except FileNotFoundError:
                return p, None

        with ThreadPoolExecutor(max_workers=threads) as pool:
            for _p, res in pool.map(one, paths):
                if res is not None:
                    self.hasher.record(*res)

    def _entry_complete(self, task: Task, manifest: dict) -> bool:
        return self.entries.complete(task.stage, task.unit, manifest)

    # ---------------------------------------------------------------- results
    def load_result(self, tid: str) -> dict:
        st = self.states[tid]
        if st.result is not None:
            return st.result
        st.result = self.entries.load_files(st.task.stage, st.task.unit)
        return st.result

    def _final_status(self, st: TaskState) -> str:
        if st.status == "cached":
            return getattr(st, "cached_status", "ok")
        return st.status

    def _upstream(self, st: TaskState) -> tuple[dict, str | None]:
        """Upstream payload for a task, or the error if a required dep failed."""
        up = {}
        for d in st.task.deps:
            ds = self.states[d]
            status = self._final_status(ds)
            if status == "ok":
                up[d] = {"status": "ok", "result": self.load_result(d), "summary": ds.summary}
            else:
                if d in st.task.required_deps():
                    return {}, f"upstream {d} failed: {ds.error}"
                up[d] = {"status": "failed", "error": ds.error, "summary": ds.summary}
        return up, None

    def _store(self, st: TaskState, outcome: dict):
        """Write a finished task's files then its manifest (atomically, manifest last)."""
        t = st.task
        self._check_not_protected(self._entry_dir(t))
        manifest = {
            "key": st.key,
            "status": outcome["status"],
            "task": t.id,
            "error": outcome.get("error", ""),
            "summary": outcome.get("summary", {}),
            "elapsed_s": round(float(outcome.get("elapsed_s", 0.0)), 4),
            **{k: st.components[k] for k in ("code", "config", "inputs", "deps", "spec")},
        }
        self.entries.store(t.stage, t.unit, manifest, outcome["result"] if outcome["status"] == "ok" else None)
        st.status = outcome["status"]
        st.error = outcome.get("error", "")
        st.summary = outcome.get("summary", {})
        st.elapsed_s = float(outcome.get("elapsed_s", 0.0))
        st.result = outcome.get("result") if st.status == "ok" else None

    def _check_not_protected(self, path: Path):
        path = Path(path).resolve()
        for p in self.protect:
            if path == p or p in path.parents:
                raise RuntimeError(f"refusing to write {path}: inside the read-only study {p}")

    def publish(self, st: TaskState):
        """Copy a published task's files into DERIV when absent or different; remove the files it
        published before and no longer produces (``cache/<stage>/<unit>/published.json``)."""
        if not st.task.publish or self._final_status(st) != "ok":
            return
        record = self._entry_dir(st.task) / "published.json"
        try:
            before = set(json.loads(record.read_text()))
        except (OSError, ValueError):
            before = set()
        now = []
        for rel, data in sorted(self.load_result(st.task.id).items()):
            if rel.startswith("_"):
                continue  # internal to the cache (e.g. pickled tables), never published
            now.append(rel)
            target = self.deriv / rel
            self._check_not_protected(target)
            if target.is_file() and target.stat().st_size == len(data) and target.read_bytes() == data:
                continue
            atomic_write_bytes(target, data)
        for rel in sorted(before - set(now)):
            stale = self.deriv / rel
            if stale.is_file():
                self._check_not_protected(stale)
                stale.unlink()
                log.info("removed stale output %s (no longer produced by %s)", rel, st.task.id)
        if set(now) != before:
            atomic_write_text(record, json.dumps(now))

    # ---------------------------------------------------------------- run
    def run(self, executor=None, on_event: Callable | None = None) -> dict:
        """Plan, then run everything not cached. Returns a summary dict.

        Remote tasks (``task.remote``) go to ``executor`` (default serial) in
        dependency waves; the others run here, in dependency order.
        """
        lock = self._lock()
        try:
            return self._run(executor, on_event)
        finally:
            lock.close()

    def _lock(self):
        """An exclusive lock on DERIV/cache (two runs must not write the same derivatives)."""
        import fcntl

        self.cache.mkdir(parents=True, exist_ok=True)
        fh = open(self.cache / ".lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            raise RuntimeError(f"another `juggle run` is writing {self.deriv} (lock {self.cache / '.lock'})") from None
        fh.write(str(os.getpid()))
        fh.flush()
        return fh

    def _run(self, executor, on_event):
        self.plan()
        executor = executor or SerialExecutor()
        t0 = time.perf_counter()
        bars = _Progress(self, enabled=self.progress)
        try:
            pending = [tid for tid in self.order if self.states[tid].status == "pending"]
            done: set[str] = {tid for tid in self.order if self.states[tid].status == "cached"}
            while pending:
                # tasks whose deps are all settled
                ready = [tid for tid in pending if all(d in done for d in self.states[tid].task.deps)]
                if not ready:
                    raise RuntimeError(f"scheduling deadlock; pending {pending[:5]}")
                remote = [tid for tid in ready if self.states[tid].task.remote]
                local = [tid for tid in ready if not self.states[tid].task.remote]
                if remote:
                    self._run_remote(remote, executor, bars, on_event)
                    done.update(remote)
                    pending = [p for p in pending if p not in set(remote)]
                    continue
                tid = local[0]
                st = self.states[tid]
                bars.stage(st.task.stage)
                up, err = self._upstream(st)
                if err:
                    outcome = {"status": "failed", "error": err}
                else:
                    log.info("run %s (%s)", tid, st.reason)
                    outcome = execute_task(st.task.func, st.task.spec, up)
                self._finish(st, outcome, bars, on_event)
                done.add(tid)
                pending.remove(tid)
            for tid in self.order:
                self.publish(self.states[tid])
        finally:
            bars.close()
            if executor is not None:
                pass
        return self.summary(time.perf_counter() - t0)

    def _run_remote(self, tids, executor, bars, on_event):
        def items():
            for tid in tids:
                st = self.states[tid]
                up, err = self._upstream(st)
                if err:
                    self._finish(st, {"status": "failed", "error": err}, bars, on_event)
                    continue
                log.info("submit %s (%s)", tid, st.reason)
                bars.stage(st.task.stage)
                yield tid, st.task.func, st.task.spec, up

        for tid, outcome in executor.run(items()):
            self._finish(self.states[tid], outcome, bars, on_event)

    def _finish(self, st: TaskState, outcome: dict, bars, on_event):
        if outcome["status"] == "crashed":  # not cached: the next run retries
            st.status, st.error = "failed", outcome["error"]
            st.crashed = True
        else:
            self._store(st, outcome)
        if st.status == "failed":
            log.error("FAILED %s: %s", st.task.id, st.error)
            tb = outcome.get("traceback")
            if tb:
                log.debug("%s", tb)
        else:
            log.info("done %s in %.2f s", st.task.id, st.elapsed_s)
            self.publish(st)  # downstream stages (the report) read the published files
        bars.update(st)
        if on_event:
            on_event(st)

    def summary(self, wall_s: float = 0.0) -> dict:
        by = {}
        for st in self.states.values():
            key = (st.task.stage, "cached" if st.status == "cached" else "computed")
            by[key] = by.get(key, 0) + 1
        failed = [st for st in self.states.values() if self._final_status(st) == "failed"]
        computed = [st for st in self.states.values() if st.status != "cached"]
        return {
            "wall_s": wall_s,
            "n_tasks": len(self.states),
            "n_computed": len(computed),
            "n_cached": len(self.states) - len(computed),
            "failed": failed,
            "by_stage": by,
        }


class _Progress:
    """tqdm bar on stderr over the tasks to compute; the postfix shows the recordings done / failed /
    left and the stage currently running."""

    def __init__(self, runner: Runner, enabled: bool = True, unit_stage: str = "recording"):
        self.enabled = enabled
        self.bar = None
        if not enabled:
            return
        from tqdm.auto import tqdm

        todo = [s for s in runner.states.values() if s.status == "pending"]
        self.unit_stage = unit_stage
        self.rec_total = sum(1 for s in todo if s.task.stage == unit_stage)
        self.rec_ok = self.rec_failed = 0
        tty = getattr(sys.stderr, "isatty", lambda: False)()
        # on a terminal the bar redraws in place; in a log file, one line every 10 s is enough
        self.bar = tqdm(
            total=len(todo),
            file=sys.stderr,
            unit="task",
            dynamic_ncols=True,
            desc="juggle run",
            disable=not todo,
            leave=True,
            mininterval=0.1 if tty else 10.0,
        )
        self.cur = ""

    def stage(self, name):
        if self.bar is not None and name != self.cur:
            self.cur = name
            self._post()

    def _post(self):
        left = self.rec_total - self.rec_ok - self.rec_failed
        self.bar.set_postfix_str(
            f"recordings {self.rec_ok} done, {self.rec_failed} failed, {left} left | stage {self.cur}", refresh=True
        )

    def update(self, st):
        if self.bar is None:
            return
        if st.task.stage == self.unit_stage:
            if st.status == "failed":
                self.rec_failed += 1
            else:
                self.rec_ok += 1
        self._post()
        self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()
