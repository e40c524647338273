"""Pipeline configuration: a TOML file, every key documented and validated on load.

The default is ``pipelines/chapter8.toml`` (the thesis's values). A user file
only needs the keys it changes; everything else takes the default. An unknown
section or key, a wrong type or an out-of-range value is a ``ConfigError``
(a ``ValueError``) that names the file and the key (and suggests the closest
valid key when it looks like a typo).

Apparatus and design values are *not* here: the analysis reads them from the
study's ``study.json`` (SPEC §7). This file holds the analysis choices.

Keys are addressed as ``section.key`` (e.g. ``filter.arm_cutoff_hz``). Each
pipeline stage declares which keys it uses (``STAGE_KEYS`` in
``pipelines/stages.py``); changing a key recomputes only those stages.
"""

from __future__ import annotations

import difflib
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DEFAULT_CONFIG = Path(__file__).with_name("chapter8.toml")


class ConfigError(ValueError):
    """A bad pipeline configuration file: names the file and the key."""


@dataclass(frozen=True)
class Key:
    type: type | tuple
    doc: str
    choices: tuple | None = None
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    items: type | None = None          # element type of a list
    item_choices: tuple | None = None  # allowed elements of a list


# The schema. Defaults live in chapter8.toml (one source of truth for values);
# the test suite checks that every schema key is in the default file and vice versa.
SCHEMA: dict[str, dict[str, Key]] = {
    "filter": {
        "head_eye_cutoff_hz": Key(float, "low-pass cut-off for head markers and eye signals (Hz), §8.2.2", min=0, min_exclusive=True),
        "arm_cutoff_hz": Key(float, "low-pass cut-off for the arm markers (Hz), §8.2.2; the puck is never filtered", min=0, min_exclusive=True),
        "order": Key(int, "Butterworth order of each pass (forward-backward doubles it), second-order sections", min=1, max=8),
        "max_gap_s": Key(float, "gaps up to this length (s) are bridged (cubic) before filtering and put back as NaN after", min=0),
    },
    "impacts": {
        "fit_window_s": Key(float, "length (s) of puck data fitted by a parabola on each side of a candidate impact", min=0, min_exclusive=True),
        "min_flight_s": Key(float, "shortest flight (s) accepted between two detected impacts", min=0),
        "velocity_jump_mps": Key(float, "puck velocity discontinuity (m/s) that marks an impact candidate", min=0, min_exclusive=True),
    },
    "cycles": {
        "activity_velocity_dps": Key(float, "arm active when |v| exceeds this (°/s), SPEC §4.7", min=0),
        "activity_acceleration_dps2": Key(float, "… or when |a| exceeds this (°/s²), SPEC §4.7", min=0),
        "gaze_error_deg": Key(float, "threshold (°) of the gaze–puck angle for gaze_error_lt5_frac", min=0, min_exclusive=True),
        "pursuit_window_frac": Key(float, "fraction of the flight, centred, for pursuit_gain_mid (1/5 in §8.2.2)", min=0, min_exclusive=True, max=1),
    },
    "selection": {
        "min_run": Key(int, "runs of successive normal impacts shorter than this are dropped (4 in §8.2.2)", min=1),
        "drop_first": Key(int, "impacts dropped at the start of each run (2)", min=0),
        "drop_last": Key(int, "impacts dropped at the end of each run (1)", min=0),
        "eyes_closed_min_frac": Key(float, "without vision, keep flights with the eyes closed for more than this fraction (0.8)", min=0, max=1),
        "flight_time_tolerance_frac": Key(float, "abnormal when |flight time − Δt*| > this × Δt*", min=0, min_exclusive=True),
        "gravity_tolerance_frac": Key(float, "abnormal when the fitted flight acceleration differs from g_eff by more than this fraction", min=0, min_exclusive=True),
    },
    "gaze": {
        "calibration_assignment": Key(str, "which calibration serves a juggling block: 'nearest' in time, or 'interpolate' the gains between the two around it", choices=("nearest", "interpolate")),
        "saccade_velocity_dps": Key(float, "calibration samples with eye velocity above this (°/s) are excluded (saccades)", min=0, min_exclusive=True),
        "robust_loss": Key(str, "loss of the calibration least-squares fit (scipy.optimize.least_squares)", choices=("linear", "soft_l1", "huber", "cauchy")),
        "robust_scale_deg": Key(float, "scale (°) of the robust loss", min=0, min_exclusive=True),
        "eye_centres": Key(dict, "per-subject overrides of the eye-centre constants, e.g. {\"01\" = {eye_back_m = 0.095}}: keys eye_back_m, eye_lateral_m (m), C.18/C.19"),
    },
    "stats": {  # passed to juggle_analysis.stats.run_all_stats (its DEFAULT_CONFIG keys)
        "alpha": Key(float, "significance level of the tests", min=0, min_exclusive=True, max=1),
        "ci_level": Key(float, "confidence level of the condition means' intervals (95 %)", min=0, min_exclusive=True, max=0.999999),
        "normalise_by": Key(list, "grouping for Δx% = (x − x̄)/x̄·100 in the energy loop (SPEC §5): x̄ per these columns",
                            items=str, item_choices=("subject", "tempo_ms", "vision")),
        "sync_threshold": Key(float, "Table 8.2: a subject × tempo is synchronised when its mean sync index ≥ this", min=-1, max=1),
        "decoupled_threshold": Key(float, "… decoupled when ≤ this (else intermediate)", min=-1, max=1),
        "tukey_variables": Key(list, "cycle variables given Tukey HSD post hoc tests on the pooled cycles", items=str),
        "mixed_model_variables": Key(list, "cycle variables given a mixed model with a subject random effect", items=str),
        "lilliefors_pvalmethod": Key(str, "p-value method of the Lilliefors normality test (statsmodels)", choices=("table", "approx")),
        "min_n": Key(int, "minimum cycles per group for a test to be run", min=2),
    },
    "examples": {
        "excerpt_s": Key(float, "length (s) of the Fig. 8.2 excerpts", min=0, min_exclusive=True),
    },
}

EYE_CENTRE_KEYS = {"eye_back_m", "eye_lateral_m"}


@dataclass(frozen=True)
class PipelineConfig:
    """A validated configuration: ``values`` maps ``section.key`` to its value."""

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


def _suggest(word, options):
    m = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean {m[0]!r}?)" if m else ""


def _check_value(src: str, dotted: str, spec: Key, v: Any):
    types = spec.type if isinstance(spec.type, tuple) else (spec.type,)
    if float in types and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    if isinstance(v, bool) and bool not in types:
        raise ConfigError(f"{src}: {dotted} must be {'/'.join(t.__name__ for t in types)}, got {v!r}")
    if not isinstance(v, types):
        raise ConfigError(f"{src}: {dotted} must be {'/'.join(t.__name__ for t in types)}, got {type(v).__name__} {v!r}")
    if spec.choices is not None and v not in spec.choices:
        raise ConfigError(f"{src}: {dotted} = {v!r} is not one of {list(spec.choices)}")
    if spec.min is not None and (v < spec.min or (spec.min_exclusive and v == spec.min)):
        raise ConfigError(f"{src}: {dotted} = {v!r} must be {'>' if spec.min_exclusive else '≥'} {spec.min}")
    if spec.max is not None and v > spec.max:
        raise ConfigError(f"{src}: {dotted} = {v!r} must be ≤ {spec.max}")
    if spec.items is not None:
        for x in v:
            if isinstance(x, bool) or not isinstance(x, spec.items):
                raise ConfigError(f"{src}: {dotted} must be a list of {spec.items.__name__}, got element {x!r}")
            if spec.item_choices is not None and x not in spec.item_choices:
                raise ConfigError(f"{src}: {dotted} element {x!r} is not one of {list(spec.item_choices)}")
        v = list(v)
    if dotted == "gaze.eye_centres":
        for subj, d in v.items():
            if not isinstance(d, dict):
                raise ConfigError(f"{src}: gaze.eye_centres.{subj} must be a table")
            for kk, vv in d.items():
                if kk not in EYE_CENTRE_KEYS:
                    raise ConfigError(f"{src}: unknown key gaze.eye_centres.{subj}.{kk}{_suggest(kk, EYE_CENTRE_KEYS)}; "
                                      f"valid: {sorted(EYE_CENTRE_KEYS)}")
                if isinstance(vv, bool) or not isinstance(vv, (int, float)):
                    raise ConfigError(f"{src}: gaze.eye_centres.{subj}.{kk} must be a number (m)")
        v = {str(s): {kk: float(vv) for kk, vv in d.items()} for s, d in v.items()}
    return v


def _flatten(src: str, doc: dict) -> dict:
    out = {}
    for sec, body in doc.items():
        if sec not in SCHEMA:
            raise ConfigError(f"{src}: unknown section [{sec}]{_suggest(sec, SCHEMA)}; valid sections: {sorted(SCHEMA)}")
        if not isinstance(body, dict):
            raise ConfigError(f"{src}: [{sec}] must be a table")
        for k, v in body.items():
            if k not in SCHEMA[sec]:
                raise ConfigError(f"{src}: unknown key {sec}.{k}{_suggest(k, SCHEMA[sec])}; "
                                  f"valid keys of [{sec}]: {sorted(SCHEMA[sec])}")
            out[f"{sec}.{k}"] = _check_value(src, f"{sec}.{k}", SCHEMA[sec][k], v)
    return out


def _read_toml(path: Path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: configuration file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> PipelineConfig:
    """Load the default configuration, then ``path`` on top, then ``overrides`` (dotted keys).

    Raises ``ConfigError`` naming the file and key for anything unknown or invalid.
    """
    base = _flatten(str(DEFAULT_CONFIG), _read_toml(DEFAULT_CONFIG))
    missing = [f"{s}.{k}" for s in SCHEMA for k in SCHEMA[s] if f"{s}.{k}" not in base]
    if missing:
        raise ConfigError(f"{DEFAULT_CONFIG}: default file lacks {missing}")
    src = str(DEFAULT_CONFIG)
    if path is not None:
        path = Path(path)
        base.update(_flatten(str(path), _read_toml(path)))
        src = str(path)
    for k, v in (overrides or {}).items():
        sec, _, key = k.partition(".")
        if sec not in SCHEMA or key not in SCHEMA[sec]:
            raise ConfigError(f"override: unknown key {k}{_suggest(k, [f'{s}.{kk}' for s in SCHEMA for kk in SCHEMA[s]])}")
        base[k] = _check_value("override", k, SCHEMA[sec][key], v)
    if base["stats.decoupled_threshold"] >= base["stats.sync_threshold"]:
        raise ConfigError(f"{src}: stats.decoupled_threshold ({base['stats.decoupled_threshold']}) must be below "
                          f"stats.sync_threshold ({base['stats.sync_threshold']})")
    return PipelineConfig(values=dict(sorted(base.items())), source=src)


def describe() -> str:
    """Every key with its documentation (for ``juggle run --help-config``)."""
    lines = []
    for sec, keys in SCHEMA.items():
        lines.append(f"[{sec}]")
        for k, spec in keys.items():
            lines.append(f"  {k}: {spec.doc}")
    return "\n".join(lines)
