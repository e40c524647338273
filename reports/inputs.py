"""What the report reads besides the derivatives' data: the statistics, the run's configuration, its provenance.

* ``stats/<name>.csv`` — the tidy tables of ``juggle_analysis.stats.run_all_stats``
  as ``juggle run`` wrote them (:func:`read_stats`). The report draws its numbers
  from them and never recomputes them.
* ``config.toml`` — the configuration of the run (every analysis key; the file
  ``juggle run --config`` accepts), read by :func:`read_config`. Its SHA-256 is
  the configuration digest shown in report.html.
* ``provenance.json`` — the software version and the study of the run
  (:func:`read_provenance`).

``juggle report`` rewrites these two files with the bytes it read, so that a
report directory written elsewhere (``--out``) is complete on its own.
"""

from __future__ import annotations

import hashlib
import io
import json
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from juggle_analysis.io.errors import RecordingFormatError

CONFIG_FILE = "config.toml"
PROVENANCE_FILE = "provenance.json"
STATS_DIR = "stats"

#: string columns of the tidy tables (an empty cell is "", not missing)
_TIDY_STR = ("test", "level", "variable", "condition", "effect", "statistic_name", "effect_size_name")
#: columns read as text whatever they hold ("01" stays "01"; "all" rows keep tempo_ms text)
_TEXT = {"subject": str, "session": str, "mode": str, "vision": str, "reason": str}


def parse_stats_csv(data: bytes, name: str) -> pd.DataFrame:
    """One ``stats/<name>.csv`` (its bytes) as a DataFrame; string cells "" where empty."""
    try:
        df = pd.read_csv(io.BytesIO(data), dtype=_TEXT, keep_default_na=False, na_values=[""])
    except Exception as exc:  # noqa: BLE001 - re-raised with the file name
        raise RecordingFormatError(Path(STATS_DIR) / f"{name}.csv", f"cannot read: {exc}") from exc
    for c in (*_TIDY_STR, *_TEXT):
        if c in df.columns:
            df[c] = pd.Series(["" if pd.isna(x) else str(x) for x in df[c]], index=df.index, dtype=object)
    return df


def read_stats(source) -> dict[str, pd.DataFrame]:
    """The statistics tables, by name.

    Parameters
    ----------
    source : path or mapping
        A DERIV directory (its ``stats/*.csv`` are read) or a mapping of
        ``"stats/<name>.csv"`` (or ``"<name>.csv"``) to the file's bytes.

    Returns
    -------
    dict of str to DataFrame
        Empty when there are no statistics (the report then says so).
    """
    if isinstance(source, Mapping):
        items = {Path(k).name: v for k, v in source.items() if str(k).endswith(".csv")}
    else:
        d = Path(source) / STATS_DIR
        items = {p.name: p.read_bytes() for p in sorted(d.glob("*.csv"))} if d.is_dir() else {}
    return {name[: -len(".csv")]: parse_stats_csv(data, name[: -len(".csv")]) for name, data in sorted(items.items())}


@dataclass(frozen=True)
class RunConfig:
    """The configuration of a run as recorded in DERIV/config.toml.

    ``text`` is the file's content, ``values`` its sections (``{"stats": {"ci_level": 0.95, …}, …}``).
    """

    text: str
    values: dict

    @property
    def digest(self) -> str:
        """SHA-256 (hex) of the file's UTF-8 bytes."""
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()

    def section(self, name: str) -> dict:
        return dict(self.values.get(name, {}))

    @property
    def stats(self) -> dict:
        """The ``[stats]`` section (``juggle_analysis.stats`` configuration keys)."""
        return self.section("stats")

    def flat(self) -> list[tuple[str, object]]:
        """(``section.key``, value) for every key, in file order."""
        return [(f"{s}.{k}", v) for s, body in self.values.items() for k, v in body.items()]


def parse_config(text: str, source: str = CONFIG_FILE) -> RunConfig:
    """A RunConfig from TOML text; RecordingFormatError naming ``source`` when it is not valid TOML."""
    try:
        values = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise RecordingFormatError(source, f"not valid TOML: {exc}") from None
    for sec, body in values.items():
        if not isinstance(body, dict):
            raise RecordingFormatError(source, f"{sec} must be a table ([{sec}])")
    return RunConfig(text=text, values=values)


def read_config(deriv) -> RunConfig:
    """DERIV/config.toml, written by ``juggle run``; a clear error when it is absent."""
    path = Path(deriv) / CONFIG_FILE
    if not path.is_file():
        raise RecordingFormatError(
            path,
            "the run's configuration is missing: `juggle run` writes it (see docs/outputs.md); "
            "rerun `juggle run` on the study to create it",
        )
    return parse_config(path.read_text(encoding="utf-8"), str(path))


@dataclass(frozen=True)
class Provenance:
    """DERIV/provenance.json: ``text`` (the file) and ``values`` (software, version, study, config_sha256)."""

    text: str
    values: dict

    @property
    def study_name(self) -> str:
        return str((self.values.get("study") or {}).get("name", ""))

    @property
    def study_path(self) -> str:
        return str((self.values.get("study") or {}).get("path", ""))

    @property
    def version(self) -> str:
        return str(self.values.get("version", ""))

    @property
    def config_sha256(self) -> str:
        return str(self.values.get("config_sha256", ""))


def provenance_text(version: str, study_name: str, study_path: str, config_sha256: str) -> str:
    """The provenance.json text of a run (sorted keys, one trailing newline)."""
    doc = {
        "config_sha256": config_sha256,
        "software": "juggle-analysis",
        "study": {"name": study_name, "path": study_path},
        "version": version,
    }
    return json.dumps(doc, indent=2, sort_keys=True, ensure_ascii=False) + "\n"


def parse_provenance(text: str, source: str = PROVENANCE_FILE) -> Provenance:
    try:
        values = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RecordingFormatError(source, f"not valid JSON: {exc}") from None
    if not isinstance(values, dict):
        raise RecordingFormatError(source, "must hold a JSON object")
    return Provenance(text=text, values=values)


def read_provenance(deriv) -> Provenance | None:
    """DERIV/provenance.json, or None when absent (the report then says the study is not recorded)."""
    path = Path(deriv) / PROVENANCE_FILE
    if not path.is_file():
        return None
    return parse_provenance(path.read_text(encoding="utf-8"), str(path))
