"""The one error type for bad input (SPEC §8)."""

from __future__ import annotations

import os


class RecordingFormatError(ValueError):
    """A malformed, truncated or inconsistent input file.

    The message always starts with the offending file's path, then says what
    is wrong, e.g. ``"sub-01/.../run-01_optotrak.n3d: header claims 24000 frames
    (1152000 bytes) but the file holds 1000 bytes of data"``.
    """

    def __init__(self, path: str | os.PathLike | None, problem: str):
        self.path = None if path is None else os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}" if self.path else problem)
