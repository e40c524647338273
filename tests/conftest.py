"""Shared test fixtures."""

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_dir() -> Path | None:
    """``../shared`` beside the checkout (or ``$JUGGLE_SHARED``); None when absent."""
    cand = Path(os.environ["JUGGLE_SHARED"]) if os.environ.get("JUGGLE_SHARED") else REPO.parent / "shared"
    return cand if cand.is_dir() else None


@pytest.fixture(scope="session")
def ndi_export() -> Path:
    """The real NDI First Principles export of ../shared/data (required in CI)."""
    root = shared_dir()
    path = None if root is None else root / "data" / "ndi-first-principles-export.tsv"
    if path is None or not path.is_file():
        if os.environ.get("CI"):
            pytest.fail(f"CI: the shared data folder is missing (looked for {REPO.parent / 'shared'})")
        pytest.skip("../shared/data/ndi-first-principles-export.tsv not found (set JUGGLE_SHARED)")
    return path
