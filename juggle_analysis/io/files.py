"""The project's one atomic file writer (a reader never sees a half-written file).

Every output of the project (derivative tables, figures, the report, the
pipeline's cache entries) is written through :func:`atomic_write_bytes`: the
bytes go to a temporary file in the target's directory, which is then renamed
over the target with :func:`os.replace`. An interrupted process leaves either
the old file or the new one, never a partial one.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def atomic_write_bytes(path: str | os.PathLike, data: bytes, durable: bool = True) -> None:
    """Write ``data`` to ``path`` atomically (temporary file + :func:`os.replace`).

    Parameters
    ----------
    path : path-like
        Target file; its parent directories are created.
    data : bytes
        The complete new content.
    durable : bool
        Also ``fsync`` the data before the rename, so the new file survives a
        power cut. Cache entries skip it (a lost entry is only recomputed).

    Notes
    -----
    The file gets the permissions a plain ``open(path, "w")`` would give it
    (``0o666`` minus the umask), not the ``0o600`` of :func:`tempfile.mkstemp`.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> atomic_write_bytes(d / "sub" / "a.bin", b"abc")
    >>> (d / "sub" / "a.bin").read_bytes()
    b'abc'
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            if durable:
                os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike, text: str, durable: bool = True) -> None:
    """Write ``text`` (UTF-8, newlines untranslated) to ``path`` atomically; see :func:`atomic_write_bytes`."""
    atomic_write_bytes(path, text.encode("utf-8"), durable=durable)
