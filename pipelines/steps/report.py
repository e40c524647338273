"""Step ``report``: the published derivatives + the stats step's tables → tables/, figures/, report.html.

``juggle.reports.build_report`` draws what the stats step computed: the step hands it
the stats tables, never a recomputation.
"""

from __future__ import annotations

import importlib
import pickle
import tempfile
from pathlib import Path

from ._common import COMMON, StudyIndex, stats_config

NAME = "report"
CONFIG_KEYS = ("stats.*",)
CODE = ("juggle_analysis", "juggle.reports", __name__, COMMON)


def tasks(index: StudyIndex, earlier: list) -> list:
    return [
        index.task(
            __name__,
            "study",
            publish=True,
            spec={"deriv": str(index.deriv), "config": index.step_config(__name__)},
            deps=["database/study", "examples/study", "stats/study"],
            required=["database/study"],
        )
    ]


class _PrecomputedStats:
    """``juggle_analysis.stats`` with ``run_all_stats`` answered from the stats step's tables.

    ``juggle.reports.build_report`` takes a stats module and calls its
    ``run_all_stats``; this one returns the tables the stats step computed (and
    cached). Every other attribute is the real module's.
    """

    def __init__(self, module, tables: dict):
        self._module = module
        self._tables = tables

    def run_all_stats(self, cycles, config=None):
        return dict(self._tables)

    def __getattr__(self, name):
        return getattr(self._module, name)


def run(spec: dict, upstream: dict):
    """Tables, figures and report.html (``juggle.reports.build_report``) from the published derivatives."""
    from juggle.reports import build_report

    stats_up = upstream.get("stats/study", {})
    stats_module = None
    if stats_up.get("status") == "ok":
        stats_module = _PrecomputedStats(
            importlib.import_module("juggle_analysis.stats"), pickle.loads(stats_up["result"]["_stats.pkl"])
        )
    with tempfile.TemporaryDirectory(prefix="juggle-report-") as tmp:
        build_report(spec["deriv"], out_dir=tmp, config=stats_config(spec["config"]), stats_module=stats_module)
        files = {}
        for p in sorted(Path(tmp).rglob("*")):
            if p.is_file() and not p.relative_to(tmp).parts[0] == "stats":  # stats/ is the stats step's
                files[p.relative_to(tmp).as_posix()] = p.read_bytes()
    return files
