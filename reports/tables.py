"""Tables 8.1, 8.2, 8.3, C.1, C.2 as CSV and Markdown (SPEC §6), computed by ``juggle_analysis.stats``."""

from __future__ import annotations

import logging
from pathlib import Path

import pandas as pd

from ._files import atomic_write as _atomic_write
from ._files import write_csv as _write_csv
from .html import TableItem

log = logging.getLogger(__name__)

TABLES = [
    ("table_8_1", "Table 8.1 — mean flight time Δt and |θ| at impact per tempo × vision", "cycles"),
    (
        "table_8_2",
        "Table 8.2 — number of subjects per behaviour mode (synchronised / intermediate / decoupled) "
        "× tempo, with vision",
        "cycles",
    ),
    (
        "table_8_3",
        "Table 8.3 — puck energy at mid-flight [m²/s²], mean ± SD per tempo × vision, F-ratio var(without)/var(with)",
        "cycles",
    ),
    ("table_c_1", "Table C.1 — calibration residuals (mean, SD) per subject, eye and calibration [deg]", "calibration"),
    ("table_c_2", "Table C.2 — gaze validation errors per standing position × head pattern [deg]", "validation"),
]
SOURCE_FILES = {"cycles": "cycles.parquet", "calibration": "calibration.csv", "validation": "gaze_validation.csv"}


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
    stats_module,
    out_dir,
    cycles: pd.DataFrame,
    calibration: pd.DataFrame | None,
    validation: pd.DataFrame | None,
    config=None,
) -> list[TableItem]:
    """Compute each table with ``stats_module.table_*``, write ``tables/<name>.csv`` and ``.md``.

    ``config`` (the stats configuration) is passed to the cycle-based tables 8.1–8.3.

    A table whose input is absent, or whose computation fails, comes back with
    ``df=None`` and the reason (shown in the report in its place).
    """
    out = Path(out_dir)
    sources = {"cycles": cycles, "calibration": calibration, "validation": validation}
    items = []
    for name, title, src in TABLES:
        short = title.split(" —")[0]
        data = sources[src]
        if data is None:
            items.append(TableItem(name, title, None, f"{SOURCE_FILES[src]} is absent or unreadable: no {short}."))
            continue
        try:
            fn = getattr(stats_module, name)
            df = fn(data, config) if src == "cycles" and config is not None else fn(data)
        except Exception as exc:  # noqa: BLE001 - shown in the page
            log.exception("%s failed", name)
            items.append(TableItem(name, title, None, f"{short} could not be computed: {type(exc).__name__}: {exc}"))
            continue
        _write_csv(flatten(df), out / "tables" / f"{name}.csv")
        _atomic_write(out / "tables" / f"{name}.md", stats_module.to_markdown(df).rstrip("\n") + "\n")
        items.append(TableItem(name, title, df, None, [f"tables/{name}.csv", f"tables/{name}.md"]))
    return items
