"""Report outputs written through the project's atomic writer (a reader never sees a half-written file)."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from juggle_analysis.io.files import atomic_write_text


def atomic_write(path: Path, text: str):
    """Write text to path through a temporary file and an atomic rename."""
    atomic_write_text(path, text, durable=False)


def write_csv(df: pd.DataFrame, path: Path):
    atomic_write(path, df.to_csv(index=False, lineterminator="\n"))
