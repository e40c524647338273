"""Tables 8.1, 8.2, 8.3, C.1, C.2 as CSV and Markdown (layout: ``juggle_analysis.stats.table_*``).

Tables 8.1–8.3 lay out the statistics tables (``stats/*.csv``), so they always
agree with them; Tables C.1 and C.2 summarise calibration.csv and
gaze_validation.csv. The column meanings are in docs/outputs.md.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from pathlib import Path

import pandas as pd

from juggle_analysis import stats as st

from ._files import atomic_write as _atomic_write
from ._files import write_csv as _write_csv
from .html import TableItem

log = logging.getLogger(__name__)

TABLES = [
    ("table_8_1", "Table 8.1 — mean flight time Δt and |θ| at impact per tempo × vision", "stats"),
    (
        "table_8_2",
        "Table 8.2 — number of subjects per behaviour mode (synchronised / intermediate / decoupled) "
        "× tempo, with vision",
        "stats",
    ),
    (
        "table_8_3",
        "Table 8.3 — puck energy at mid-flight [m²/s²], mean ± SD per tempo × vision, F-ratio var(without)/var(with)",
        "stats",
    ),
    ("table_c_1", "Table C.1 — calibration residuals (mean, SD) per subject, eye and calibration [deg]", "calibration"),
    ("table_c_2", "Table C.2 — gaze validation errors per standing position × head pattern [deg]", "validation"),
]
SOURCE_FILES = {"stats": "stats/*.csv", "calibration": "calibration.csv", "validation": "gaze_validation.csv"}


def table_notes(stats_config: Mapping) -> dict[str, list[str]]:
    """The settings each table depends on, in words (from the run's ``[stats]`` configuration)."""
    return {
        "table_8_1": ["Means over the pooled selected cycles (the thesis's averaging across all subjects)."],
        "table_8_2": [
            f"Mode of a subject at a tempo, from the mean sync index of its selected cycles with vision: "
            f"synchronised when ≥ {stats_config['sync_threshold']:g}, decoupled when "
            f"≤ {stats_config['decoupled_threshold']:g}, intermediate in between "
            "([stats] sync_threshold, decoupled_threshold)."
        ],
        "table_8_3": [
            "Mean and SD over the pooled selected cycles; F-r. = variance without / with vision, "
            "p two-sided (stats/f_ratio.csv also gives the one-sided p for a ratio > 1)."
        ],
    }


def flatten(df: pd.DataFrame) -> pd.DataFrame:
    """Index levels as leading columns, MultiIndex column labels joined by a space ("400ms with")."""
    d = df.copy()
    if d.columns.nlevels > 1:
        d.columns = [" ".join(str(x) for x in c if str(x) != "").strip() for c in d.columns]
    if not isinstance(d.index, pd.RangeIndex) or any(n is not None for n in d.index.names):
        names = [
            n if n not in (None, "") else ("row" if d.index.nlevels == 1 else f"level_{i}")
            for i, n in enumerate(d.index.names)
        ]
        d.index = d.index.set_names(names)
        d = d.reset_index()
    return d


def write_tables(
    out_dir,
    stats: Mapping[str, pd.DataFrame],
    calibration: pd.DataFrame | None,
    validation: pd.DataFrame | None,
    notes: Mapping[str, list[str]] | None = None,
) -> list[TableItem]:
    """Lay out each table, write ``tables/<name>.csv`` and ``.md``; return the report's items.

    Parameters
    ----------
    out_dir : path
        The report's output directory.
    stats : mapping of str to DataFrame
        The statistics tables (``stats/*.csv``) Tables 8.1–8.3 are laid out from.
    calibration, validation : DataFrame or None
        calibration.csv and gaze_validation.csv (Tables C.1, C.2).
    notes : mapping of table name to list of str
        Settings shown under each table (:func:`table_notes`).

    A table whose input is absent, or whose layout fails, comes back with
    ``df=None`` and the reason (shown in the report in its place).
    """
    out = Path(out_dir)
    sources = {"stats": stats or None, "calibration": calibration, "validation": validation}
    items = []
    for name, title, src in TABLES:
        short = title.split(" —")[0]
        data = sources[src]
        tnotes = list((notes or {}).get(name, []))
        if data is None:
            items.append(TableItem(name, title, None, f"{SOURCE_FILES[src]} is absent or unreadable: no {short}."))
            continue
        try:
            df = getattr(st, name)(data)
        except Exception as exc:  # noqa: BLE001 - shown in the page
            log.exception("%s failed", name)
            items.append(TableItem(name, title, None, f"{short} could not be laid out: {type(exc).__name__}: {exc}"))
            continue
        _write_csv(flatten(df), out / "tables" / f"{name}.csv")
        _atomic_write(out / "tables" / f"{name}.md", st.to_markdown(df).rstrip("\n") + "\n")
        items.append(TableItem(name, title, df, None, [f"tables/{name}.csv", f"tables/{name}.md"], tnotes))
    return items
