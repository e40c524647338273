"""Step ``stats``: the study database → every test of §8.2.3/§8.3 (stats/<name>.csv).

``juggle_analysis.stats.run_all_stats`` with the [stats] configuration, and the
energy-loop decomposition (``juggle_analysis.stats.decomposition``, which needs the
study.json apparatus: study.json is an input of the task); the report step reads
these CSV files (never a recomputation).
"""

from __future__ import annotations

from ._common import COMMON, StudyIndex, csv, read_parquet, stats_config

NAME = "stats"
CONFIG_KEYS = ("stats.*",)
CODE = ("juggle_analysis", __name__, COMMON)


def tasks(index: StudyIndex, earlier: list) -> list:
    return [
        index.task(
            __name__,
            "study",
            publish=True,
            spec={"config": index.step_config(__name__), "apparatus": dict(index.study.meta.get("apparatus", {}))},
            inputs=[index.meta_path],
            deps=["database/study"],
        )
    ]


def run(spec: dict, upstream: dict):
    """Every test of §8.2.3/§8.3 → stats/<name>.csv (juggle_analysis.stats.run_all_stats)."""
    from juggle_analysis.stats import run_all_stats
    from juggle_analysis.stats.decomposition import energy_loop_decomposition

    db = upstream["database/study"]["result"]
    if "cycles.parquet" not in db:
        raise RuntimeError("no recording was analysed successfully: nothing to run statistics on")
    cycles = read_parquet(db["cycles.parquet"])
    tables = run_all_stats(cycles, stats_config(spec["config"]))
    tables["energy_loop_decomposition"] = energy_loop_decomposition(
        cycles, spec.get("apparatus") or {}, stats_config(spec["config"])
    )
    return {f"stats/{name}.csv": csv(df) for name, df in sorted(tables.items())}
