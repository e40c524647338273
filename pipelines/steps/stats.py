"""Step ``stats``: the study database → every test of §8.2.3/§8.3 (stats/<name>.csv).

``juggle_analysis.stats.run_all_stats`` with the [stats] configuration; the report
step reads these CSV files (never a recomputation).
"""

from __future__ import annotations

from ._common import COMMON, StudyIndex, csv, read_parquet, stats_config

NAME = "stats"
CONFIG_KEYS = ("stats.*",)
CODE = ("juggle_analysis", __name__, COMMON)


def tasks(index: StudyIndex, earlier: list) -> list:
    return [
        index.task(
            __name__, "study", publish=True, spec={"config": index.step_config(__name__)}, deps=["database/study"]
        )
    ]


def run(spec: dict, upstream: dict):
    """Every test of §8.2.3/§8.3 → stats/<name>.csv (juggle_analysis.stats.run_all_stats)."""
    from juggle_analysis.stats import run_all_stats

    db = upstream["database/study"]["result"]
    if "cycles.parquet" not in db:
        raise RuntimeError("no recording was analysed successfully: nothing to run statistics on")
    cycles = read_parquet(db["cycles.parquet"])
    tables = run_all_stats(cycles, stats_config(spec["config"]))
    return {f"stats/{name}.csv": csv(df) for name, df in sorted(tables.items())}
