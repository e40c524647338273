"""Step ``report``: the published derivatives + the stats step's tables → tables/, figures/, report.html.

``juggle.reports.build_report`` draws what the stats step computed: the step hands it
the stats step's CSV files (parsed as ``juggle report`` parses DERIV/stats, so both
write the same bytes), never a recomputation. The step also records the run:
``config.toml`` (every configuration value, a file ``juggle run --config`` accepts)
and ``provenance.json`` (software version, study, configuration digest).
"""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

from juggle_analysis import config as analysis_config

from ..config import SCHEMA
from ._common import COMMON, StudyIndex

#: the first lines of DERIV/config.toml
RUN_HEADER = """\
The analysis configuration of this run, every key (written by juggle run, read by juggle report).
`juggle run --config` accepts this file, so the run can be repeated. The keys: docs/configuration.md."""

NAME = "report"
#: every key: the report records the run's whole configuration (config.toml)
CONFIG_KEYS = tuple(f"{sec}.*" for sec in SCHEMA)
CODE = ("juggle_analysis", "juggle.reports", __name__, COMMON)


def tasks(index: StudyIndex, earlier: list) -> list:
    study = {"name": str(index.study.meta.get("name", "")), "path": str(index.root)}
    return [
        index.task(
            __name__,
            "study",
            publish=True,
            spec={"deriv": str(index.deriv), "config": index.step_config(__name__), "study": study},
            deps=["database/study", "examples/study", "stats/study"],
            required=["database/study"],
        )
    ]


def run(spec: dict, upstream: dict):
    """Tables, figures, report.html, config.toml and provenance.json (``juggle.reports.build_report``)."""
    from juggle.reports import build_report
    from juggle.reports.inputs import provenance_text, read_stats

    from juggle_analysis import __version__

    config_text = analysis_config.to_toml(spec["config"], header=RUN_HEADER)
    digest = hashlib.sha256(config_text.encode("utf-8")).hexdigest()
    provenance = provenance_text(__version__, spec["study"]["name"], spec["study"]["path"], digest)
    stats_up = upstream.get("stats/study", {})
    tables = read_stats(stats_up["result"]) if stats_up.get("status") == "ok" else {}
    with tempfile.TemporaryDirectory(prefix="juggle-report-") as tmp:
        build_report(spec["deriv"], out_dir=tmp, stats=tables, config=config_text, provenance=provenance)
        return {p.relative_to(tmp).as_posix(): p.read_bytes() for p in sorted(Path(tmp).rglob("*")) if p.is_file()}
