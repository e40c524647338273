"""Guards around untrusted input: what a reader may open, how much it reads, and isolation of native parsers.

Every reader of the study opens its file through :func:`check_input_file`,
which refuses anything that is not a regular file (a FIFO would block the
reader forever, a symlink to ``/dev/zero`` would feed it without end) and any
file larger than the cap of its kind.

Third-party native parsers (ezc3d for C3D) run through :func:`run_isolated`:
in a child process with a time limit, so a file that crashes the parser
(a segmentation fault) or sends it into an endless loop becomes a
:class:`RecordingFormatError` for that file instead of taking the run down.
The time limit is :data:`READER_TIMEOUT_S`, overridden by the environment
variable ``JUGGLE_READER_TIMEOUT_S`` (seconds; documented in docs/robustness.md).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import stat
import sys
import traceback
from collections import Counter
from collections.abc import Callable
from pathlib import Path

from .errors import RecordingFormatError

#: largest JSON / TSV metadata file a reader opens (sidecars, study.json, participants.tsv), bytes
MAX_METADATA_BYTES = 16 * 2**20
#: largest recording file a reader opens (marker, eye and event files), bytes
MAX_DATA_BYTES = 2 * 2**30
#: largest plausible marker coordinate, metres (the Optotrak's volume is a few metres across)
MAX_ABS_COORDINATE_M = 1000.0
#: largest plausible pupil-centre coordinate, eye-camera pixels (eye cameras are a few hundred pixels across)
MAX_ABS_PIXEL = 1.0e5
#: seconds a native parser may take on one file before the file is declared unreadable
READER_TIMEOUT_S = 30.0
TIMEOUT_ENV = "JUGGLE_READER_TIMEOUT_S"


def reader_timeout_s() -> float:
    """The time limit of an isolated reader call, seconds (:data:`READER_TIMEOUT_S` or ``$JUGGLE_READER_TIMEOUT_S``)."""
    raw = os.environ.get(TIMEOUT_ENV)
    if not raw:
        return READER_TIMEOUT_S
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"{TIMEOUT_ENV}={raw!r} is not a number of seconds") from None
    if not value > 0:
        raise ValueError(f"{TIMEOUT_ENV}={raw!r} must be a positive number of seconds")
    return value


def file_kind(mode: int) -> str:
    """A word for a non-regular file type (``FIFO``, ``character device`` …)."""
    for test, name in (
        (stat.S_ISFIFO, "FIFO (named pipe)"),
        (stat.S_ISCHR, "character device"),
        (stat.S_ISBLK, "block device"),
        (stat.S_ISSOCK, "socket"),
        (stat.S_ISDIR, "folder"),
    ):
        if test(mode):
            return name
    return "special file"


def check_input_file(path: str | os.PathLike, max_bytes: int = MAX_DATA_BYTES) -> int:
    """Check that ``path`` (after following symlinks) is a regular file of at most ``max_bytes``.

    Parameters
    ----------
    path : path-like
        The input file.
    max_bytes : int
        Largest accepted size, bytes.

    Returns
    -------
    int
        The file size, bytes.

    Raises
    ------
    RecordingFormatError
        Missing file, not a regular file (FIFO, device, socket, folder), or too large.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise RecordingFormatError(path, "no such file") from None
    except OSError as exc:
        raise RecordingFormatError(path, f"cannot read file: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        target = f" (a symlink to {os.path.realpath(path)})" if os.path.islink(path) else ""
        raise RecordingFormatError(path, f"not a regular file: a {file_kind(st.st_mode)}{target}")
    if st.st_size > max_bytes:
        raise RecordingFormatError(path, f"file of {st.st_size} bytes exceeds the {max_bytes}-byte limit of its kind")
    return st.st_size


def duplicates(values) -> list:
    """The values that occur more than once, sorted (linear time: a C3D may hold 32,767 labels)."""
    return sorted(v for v, n in Counter(values).items() if n > 1)


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def die_with_parent(parent_pid: int | None = None) -> None:
    """Ask the kernel to kill this process (SIGKILL) when its parent dies (Linux; a no-op elsewhere).

    Parameters
    ----------
    parent_pid : int, optional
        The parent expected: when the parent is already another process (it
        died before the request was made), exit at once.
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    except (OSError, AttributeError):
        return
    if parent_pid is not None and os.getppid() != parent_pid:
        os._exit(1)


def exit_when_gone(pid: int, poll_s: float = 1.0) -> None:
    """Exit this process (``os._exit``) as soon as process ``pid`` has ended, from a daemon thread.

    For a worker whose real parent is a fork server: the pipes it shares with
    the main process never signal the main process's death, so the worker
    watches it directly (a pidfd on Linux, polling elsewhere).

    Parameters
    ----------
    pid : int
        The process to outlive by no more than ``poll_s``.
    poll_s : float
        Polling period where pidfds are not available, seconds.
    """
    import threading

    def alive() -> bool:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True

    if not alive():
        os._exit(1)
    try:
        fd = os.pidfd_open(pid)
    except (AttributeError, OSError):
        fd = None

    def watch():
        import select
        import time

        if fd is not None:
            select.select([fd], [], [])  # readable when the process has ended
        else:
            while alive():
                time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name=f"exit-when-{pid}-ends", daemon=True).start()


def _child(conn, func: Callable, args: tuple, parent_pid: int) -> None:
    import faulthandler

    faulthandler.disable()  # a crash of the parser is reported by the parent, not dumped here
    die_with_parent(parent_pid)
    try:
        out = ("ok", func(*args))
    except RecordingFormatError as exc:
        out = ("format", exc.path, exc.problem)
    except Exception as exc:  # noqa: BLE001 — sent to the parent, which re-raises it
        out = ("error", f"{type(exc).__name__}: {exc}", traceback.format_exc())
    try:
        conn.send(out)
    finally:
        conn.close()


def _context():
    # fork is cheap (no re-import) and works inside pool workers; spawn where fork does not exist
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def run_isolated(func: Callable, *args, path: str | os.PathLike, what: str, timeout_s: float | None = None):
    """Call ``func(*args)`` in a child process with a time limit; return its result.

    Parameters
    ----------
    func : callable
        A top-level function (picklable under ``spawn``); its result must pickle.
    *args
        Its arguments.
    path : path-like
        The input file the call parses (named in the errors).
    what : str
        What the call does, for the messages (``"the C3D reader"``).
    timeout_s : float, optional
        Time limit, seconds (default :func:`reader_timeout_s`).

    Returns
    -------
    object
        ``func(*args)``.

    Raises
    ------
    RecordingFormatError
        When ``func`` raised it, when the child died (a crash of the native
        parser) or ran past the time limit (it is killed).
    RuntimeError
        When ``func`` raised another exception (its type and message kept).
    """
    timeout_s = reader_timeout_s() if timeout_s is None else float(timeout_s)
    ctx = _context()
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, func, args, os.getpid()), name=f"juggle-isolated-{Path(path).name}")
    proc.start()
    send.close()
    try:
        if not recv.poll(timeout_s):
            raise RecordingFormatError(
                path, f"{what} did not finish within {timeout_s:g} s (a truncated or corrupt file?); it was stopped"
            )
        try:
            out = recv.recv()
        except (EOFError, OSError):
            proc.join(5.0)
            code = proc.exitcode
            how = (
                f"was killed by signal {signal.Signals(-code).name}"
                if code is not None and code < 0 and -code in signal.Signals._value2member_map_
                else f"exited with code {code}"
            )
            raise RecordingFormatError(path, f"{what} crashed on this file ({how}): a corrupt file?") from None
    finally:
        recv.close()
        if proc.is_alive():
            proc.kill()
        proc.join()
    if out[0] == "ok":
        return out[1]
    if out[0] == "format":
        raise RecordingFormatError(out[1], out[2])
    raise RuntimeError(f"{what} failed on {path}: {out[1]}\n{out[2]}")
