"""The content-hash cache of the pipeline: hashes, the file-hash index, cache entries, code versions.

A task's *cache key* is the SHA-256 of the canonical JSON (:func:`canonical_json`)
of its components: the raw input files' content hashes (:class:`FileHasher`),
the configuration values it uses, the code version of the modules it runs
(:func:`code_version`), its arguments and its upstream tasks' keys. A finished
task is stored as a cache entry (:class:`TaskCache`) under
``DERIV/cache/<stage>/<unit>/``: its files under ``files/``, then a
``manifest.json`` written last, each through the project's atomic writer
(:func:`atomic_write_bytes`, re-exported from :mod:`juggle_analysis.io.files`),
so an interrupted run leaves either a complete entry or none.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from juggle_analysis.io.files import atomic_write_bytes, atomic_write_text

__all__ = [
    "CACHE_DIRNAME",
    "HASH_INDEX",
    "MANIFEST",
    "FileHasher",
    "TaskCache",
    "atomic_write_bytes",
    "atomic_write_text",
    "canonical_json",
    "code_version",
    "diff_reason",
    "sha256_bytes",
    "sha256_file",
    "spec_fingerprint",
]

CACHE_DIRNAME = "cache"
MANIFEST = "manifest.json"
HASH_INDEX = "file_hashes.json"


# --------------------------------------------------------------------------- hashing


def canonical_json(obj: Any) -> str:
    """Deterministic JSON (sorted keys, no whitespace) used inside cache keys."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=_json_default)


def _json_default(o):
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    if hasattr(o, "item"):  # numpy scalar
        return o.item()
    if hasattr(o, "tolist"):
        return o.tolist()
    raise TypeError(f"not JSON serialisable in a cache key: {type(o).__name__}")


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | os.PathLike, chunk: int = 1 << 20) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while True:
            b = fh.read(chunk)
            if not b:
                break
            h.update(b)
    return h.hexdigest()


class FileHasher:
    """Content hashes of input files, memoised on (size, mtime_ns, inode).

    The key is always the SHA-256 of the bytes; the memo (``DERIV/cache/file_hashes.json``)
    only avoids re-reading a file whose size, modification time and inode are
    unchanged since it was last hashed. ``rehash=True`` ignores the memo.
    """

    def __init__(self, index_path: Path | None, rehash: bool = False):
        self.index_path = index_path
        self.memo: dict[str, list] = {}
        if index_path is not None and index_path.exists() and not rehash:
            try:
                self.memo = json.loads(index_path.read_text())
            except (OSError, ValueError):
                self.memo = {}
        self.dirty = False

    def __call__(self, path: str | os.PathLike) -> str:
        p = os.fspath(Path(path).resolve())
        st = os.stat(p)
        sig = [st.st_size, st.st_mtime_ns, st.st_ino]
        hit = self.memo.get(p)
        if hit is not None and hit[:3] == sig:
            return hit[3]
        digest = sha256_file(p)
        self.memo[p] = sig + [digest]
        self.dirty = True
        return digest

    def digest_only(self, path):
        """(resolved path, memo entry) without touching the memo (thread-safe part of ``__call__``)."""
        p = os.fspath(Path(path).resolve())
        st = os.stat(p)
        sig = [st.st_size, st.st_mtime_ns, st.st_ino]
        hit = self.memo.get(p)
        if hit is not None and hit[:3] == sig:
            return p, hit
        return p, sig + [sha256_file(p)]

    def record(self, p, entry):
        if self.memo.get(p) != entry:
            self.memo[p] = entry
            self.dirty = True

    def save(self):
        if self.index_path is not None and self.dirty:
            atomic_write_text(self.index_path, json.dumps(self.memo, sort_keys=True))
            self.dirty = False


_CODE_VERSION_MEMO: dict[str, str] = {}


def code_version(modules: Iterable[str]) -> str:
    """Code version of a set of modules/packages: package ``__version__`` + SHA-256 of their sources.

    A package name covers every ``.py`` file below it. Editing any of them
    changes the version, hence the cache key of every task that declares it.
    """
    modules = sorted(set(modules))
    memo_key = ",".join(modules)
    if memo_key in _CODE_VERSION_MEMO:
        return _CODE_VERSION_MEMO[memo_key]
    h = hashlib.sha256()
    for name in modules:
        h.update(name.encode())
        try:
            mod = importlib.import_module(name)
        except ImportError:
            h.update(b"<missing>")
            continue
        h.update(str(getattr(mod, "__version__", "")).encode())
        files: list[Path] = []
        if getattr(mod, "__path__", None):  # a package
            for d in mod.__path__:
                files += sorted(Path(d).rglob("*.py"))
        elif getattr(mod, "__file__", None):
            files.append(Path(mod.__file__))
        for f in files:
            h.update(f.name.encode())
            h.update(f.read_bytes())
    v = h.hexdigest()[:16]
    _CODE_VERSION_MEMO[memo_key] = v
    return v


def spec_fingerprint(spec: dict) -> str:
    """Short hash of a task's arguments (``"<opaque>"`` when they are not JSON-serialisable)."""
    try:
        return sha256_bytes(canonical_json(spec).encode())[:16]
    except TypeError:
        return "<opaque>"


# --------------------------------------------------------------------------- why a task runs


def _short(x, n=60):
    s = str(x)
    return s if len(s) <= n else s[: n - 1] + "…"


def diff_reason(old: dict | None, new: dict, status: str | None) -> str:
    """Human-readable reason why a task must be (re)computed."""
    if old is None:
        return "not computed yet"
    reasons = []
    if old.get("code") != new["code"]:
        reasons.append("code changed")
    oc, nc = old.get("config", {}), new["config"]
    for k in sorted(set(oc) | set(nc)):
        if oc.get(k, "<unset>") != nc.get(k, "<unset>"):
            reasons.append(f"config {k}: {_short(oc.get(k, '<unset>'))} → {_short(nc.get(k, '<unset>'))}")
    oi, ni = old.get("inputs", {}), new["inputs"]
    changed = [k for k in sorted(set(oi) | set(ni)) if oi.get(k) != ni.get(k)]
    if changed:
        names = ", ".join(Path(c).name for c in changed[:3])
        more = f" (+{len(changed) - 3} more)" if len(changed) > 3 else ""
        reasons.append(f"input changed: {names}{more}")
    od, nd = old.get("deps", {}), new["deps"]
    dchanged = [k for k in sorted(set(od) | set(nd)) if od.get(k) != nd.get(k)]
    if dchanged:
        more = f" (+{len(dchanged) - 1} more)" if len(dchanged) > 1 else ""
        reasons.append(f"upstream changed: {dchanged[0]}{more}")
    if not reasons and old.get("spec") != new.get("spec"):
        reasons.append("arguments changed")
    if not reasons and status == "failed":
        reasons.append("retrying a failed task")
    return "; ".join(reasons) or "cache entry incomplete"


# --------------------------------------------------------------------------- cache entries


def _check_rel(rel: str):
    p = Path(rel)
    if p.is_absolute() or ".." in p.parts:
        raise ValueError(f"task output path {rel!r} must be relative, inside DERIV")


class TaskCache:
    """The cache entries under ``root`` (``DERIV/cache``): one directory per ``<stage>/<unit>``.

    An entry is ``files/<relative path>`` (the task's result) and ``manifest.json``
    (key, status, error, summary, the files' hashes and the key's components),
    the manifest written last.
    """

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def entry_dir(self, stage: str, unit: str) -> Path:
        return self.root / stage / unit

    def read_manifest(self, stage: str, unit: str) -> dict | None:
        p = self.entry_dir(stage, unit) / MANIFEST
        try:
            return json.loads(p.read_text())
        except (OSError, ValueError):
            return None

    def complete(self, stage: str, unit: str, manifest: dict) -> bool:
        """Every file the manifest lists is present."""
        d = self.entry_dir(stage, unit)
        for rel, _digest in manifest.get("files", {}).items():
            if not (d / "files" / rel).is_file():
                return False
        return True

    def load_files(self, stage: str, unit: str) -> dict:
        """The entry's result ``{relative path: bytes}``."""
        m = self.read_manifest(stage, unit) or {}
        d = self.entry_dir(stage, unit) / "files"
        return {rel: (d / rel).read_bytes() for rel in m.get("files", {})}

    def store(self, stage: str, unit: str, manifest: dict, result: dict | None) -> dict:
        """Write ``result``'s files then ``manifest`` (with their hashes under ``files``); return the manifest."""
        d = self.entry_dir(stage, unit)
        files = {}
        for rel, data in sorted((result or {}).items()):
            _check_rel(rel)
            atomic_write_bytes(d / "files" / rel, data, durable=False)
            files[rel] = sha256_bytes(data)
        manifest = {**manifest, "files": files}
        atomic_write_text(
            d / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True, default=_json_default), durable=False
        )
        return manifest
