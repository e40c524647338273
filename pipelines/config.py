"""Pipeline configuration: the analysis configuration of ``juggle_analysis.config`` as TOML values.

The keys, their defaults, units, documentation and admissible values are the
dataclasses of :mod:`juggle_analysis.config`; ``pipelines/chapter8.toml`` is
generated from them (``python -m juggle.pipelines.config > pipelines/chapter8.toml``;
a test fails when the file and the dataclasses disagree) and is what
``juggle run --show-config`` prints. A user file only needs the keys it
changes; an unknown section or key, a wrong type or an out-of-range value is a
``ConfigError`` (a ``ValueError``) that names the file and the key (and
suggests the closest valid key when it looks like a typo).

Apparatus and design values are *not* here: the analysis reads them from the
study's ``study.json``. This file holds the analysis choices.

Keys are addressed as ``section.key`` (e.g. ``filter.arm_cutoff_hz``). Each
pipeline step declares which keys it uses (``CONFIG_KEYS`` in
``pipelines/steps/<step>.py``); changing a key recomputes only those steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from juggle_analysis import config as analysis_config
from juggle_analysis.config import ConfigError, Key

__all__ = [
    "ConfigError",
    "DEFAULT_CONFIG",
    "Key",
    "PipelineConfig",
    "SCHEMA",
    "chapter8_toml",
    "load_config",
    "to_toml",
]

#: the default configuration as a file (generated from the dataclasses: :func:`chapter8_toml`)
DEFAULT_CONFIG = Path(__file__).with_name("chapter8.toml")

#: section → key → :class:`~juggle_analysis.config.Key` (derived from the dataclasses)
SCHEMA: dict[str, dict[str, Key]] = analysis_config.schema()

HEADER = """\
juggle run — analysis configuration: the values of Ronsse's thesis, Chapter 8 (§8.2.2)
and Appendix C, and the documented defaults of the analysis where the thesis gives none.
A user file (juggle run --config FILE) only needs the keys it changes; an unknown or
mistyped key is an error that names it. Apparatus and design values come from study.json.
Each pipeline step uses only some sections: changing a key recomputes only the steps that use it.
Generated from juggle_analysis/config.py (python -m juggle.pipelines.config): edit the dataclasses there."""


@dataclass(frozen=True)
class PipelineConfig:
    """A validated configuration: ``values`` maps ``section.key`` to its (TOML) value."""

    values: dict
    source: str

    def __getitem__(self, dotted: str):
        return self.values[dotted]

    def subset(self, keys) -> dict:
        """The values of ``keys`` (dotted names or ``section.*``) as a flat dict."""
        out = {}
        for k in keys:
            if k.endswith(".*"):
                sec = k[:-2]
                out.update({kk: v for kk, v in self.values.items() if kk.startswith(sec + ".")})
            else:
                out[k] = self.values[k]
        return dict(sorted(out.items()))

    def section(self, name: str) -> dict:
        return {k.split(".", 1)[1]: v for k, v in self.values.items() if k.startswith(name + ".")}

    def analysis(self):
        """The :class:`juggle_analysis.config.AnalysisConfig` of these values."""
        return analysis_config.from_values(self.values)

    def to_toml(self) -> str:
        """Every key with its documentation and value: TOML that ``--config`` reads back to these values."""
        return analysis_config.to_toml(self.values, header=HEADER)


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> PipelineConfig:
    """The defaults, then ``path`` on top, then ``overrides`` (dotted keys).

    Raises ``ConfigError`` naming the file and key for anything unknown or invalid.
    """
    values, src = analysis_config.merged_values(path, overrides)
    return PipelineConfig(values=values, source=src if path is not None else str(DEFAULT_CONFIG))


def to_toml(config: PipelineConfig) -> str:
    """Every value of ``config`` as documented TOML that :func:`load_config` reads back to the same values."""
    return config.to_toml()


def chapter8_toml() -> str:
    """The text of ``pipelines/chapter8.toml``: the defaults, every key documented."""
    return analysis_config.to_toml(header=HEADER)


def describe() -> str:
    """Every key with its documentation."""
    lines = []
    for sec, keys in SCHEMA.items():
        lines.append(f"[{sec}]")
        for k, spec in keys.items():
            unit = f" ({spec.unit})" if spec.unit else ""
            lines.append(f"  {k}: {spec.doc}{unit}")
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover - writes the generated default file
    print(chapter8_toml(), end="")
