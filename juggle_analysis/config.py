"""The analysis configuration: one dataclass per section, each key's value, unit and documentation.

:class:`AnalysisConfig` gathers the sections of the analysis:

========== ============================================ ==========================================
section    dataclass                                    used by
========== ============================================ ==========================================
filter     :class:`FilterConfig`                        every recording (§8.2.2)
impacts    :class:`~juggle_analysis.impacts.ImpactConfig`   impact detection
metrics    :class:`MetricsConfig`                       the activity criterion (§8.2.2)
selection  :class:`~juggle_analysis.selection.SelectionConfig` steady-state selection (§8.2.2)
gaze       :class:`GazeConfig`                          gaze calibration and its use (App. C)
stats      :class:`StatsConfig`                         the study statistics (§8.2.3, §8.3)
examples   :class:`ExamplesConfig`                      the Fig. 8.2 excerpts
========== ============================================ ==========================================

Each field's default is its value; its ``metadata`` (made by :func:`key`) holds
its documentation, unit and admissible range. Everything else is derived from
these dataclasses: the schema that validates a TOML file (:func:`schema`),
the default file ``chapter8.toml`` (:func:`to_toml`), ``juggle run
--show-config``. :func:`load_config` reads a TOML file of changes on top of
the defaults; an unknown section or key, a wrong type or an out-of-range
value is a :class:`ConfigError` that names the file and the key.

TOML has no null: the cut-offs that may be ``None`` (not filtered) are written
``0`` in a file.
"""

from __future__ import annotations

import difflib
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from ._fields import key
from .impacts import ImpactConfig
from .selection import SelectionConfig

__all__ = [
    "AnalysisConfig",
    "ConfigError",
    "ExamplesConfig",
    "FilterConfig",
    "GazeConfig",
    "ImpactConfig",
    "Key",
    "MetricsConfig",
    "SelectionConfig",
    "StatsConfig",
    "key",
    "load_config",
    "schema",
    "to_toml",
]


class ConfigError(ValueError):
    """A bad analysis configuration: names the file (or "override") and the key."""


# ----------------------------------------------------------------------------- the sections


@dataclass(frozen=True)
class FilterConfig:
    """Zero-phase Butterworth low-pass (§8.2.2): cut-offs in Hz (None = unfiltered).

    ``arm_impact_cutoff_hz`` and ``arm_activity_cutoff_hz`` are not in the thesis
    (set both to 10.0 to reproduce it exactly). Against noise-free synthetic
    truth, the 10-Hz arm signals underestimate the arm speed at impact of fast
    strokes (95th percentile error 4-6 % at 400 ms) and widen every stroke in the
    activity criterion (activity period +4 points on average, 8 at the 95th
    percentile); at 15 Hz these are 0.9 % and 1.2 / 3.7 points, the marker noise
    still far below the 5 °/s and 20 °/s² thresholds. The acceleration at impact
    too: at 10 Hz its sign is wrong for 13 % of the sustained eyes-closed impacts
    at 400 ms (noise-free synthetic arms, 945 impacts: 87.0 % agreement; 96.0 % at
    15 Hz; with vision 97.1 % against 99.8 %) -- the deceleration before impact is
    a feature shorter than the 10-Hz filter's impulse response.
    """

    head_cutoff_hz: float | None = key(
        48.0, "low-pass cut-off for the helmet markers, §8.2.2", "Hz", min=0, min_exclusive=True
    )
    eye_cutoff_hz: float | None = key(
        48.0, "low-pass cut-off for the pupil signals, §8.2.2", "Hz", min=0, min_exclusive=True
    )
    arm_cutoff_hz: float | None = key(
        10.0, "low-pass cut-off for the arm-tip markers, §8.2.2", "Hz", min=0, min_exclusive=True
    )
    arm_impact_cutoff_hz: float | None = key(
        15.0,
        "cut-off of the arm signals used for the arm speed and acceleration at impact"
        " (not in the thesis; 10 reproduces it: 10 Hz underestimates fast strokes and mis-signs"
        " 13 % of the eyes-closed 400-ms decelerations)",
        "Hz",
        min=0,
        min_exclusive=True,
    )
    arm_activity_cutoff_hz: float | None = key(
        15.0,
        "cut-off of the arm signals used for the activity period and rest flags (not in the thesis; 10 reproduces it)",
        "Hz",
        min=0,
        min_exclusive=True,
    )
    puck_cutoff_hz: float | None = key(
        None,
        "low-pass cut-off for the puck; 0 = not filtered (§8.2.2: the puck is not filtered)",
        "Hz",
        min=0,
        none_as_zero=True,
    )
    other_cutoff_hz: float | None = key(
        None,
        "cut-off for markers with no role (target, unknown labels); 0 = not filtered",
        "Hz",
        min=0,
        none_as_zero=True,
    )
    order: int = key(4, "Butterworth order per pass (forward–backward doubles it), second-order sections", min=1, max=8)
    max_gap_s: float = key(
        0.05, "gaps up to this long are bridged before filtering and put back as NaN after", "s", min=0
    )


@dataclass(frozen=True)
class MetricsConfig:
    """Activity criterion (§8.2.2): the arm moves when |v| > 5 °/s OR |a| > 20 °/s²."""

    rest_velocity_dps: float = key(5.0, "the arm is active when |v| > this … (§8.2.2)", "°/s", min=0)
    rest_acceleration_dps2: float = key(20.0, "… or when |a| > this (§8.2.2)", "°/s²", min=0)
    activity_min_burst_s: float = key(
        0.04, "active bursts shorter than this are noise; 0 = sample by sample (not in the thesis)", "s", min=0
    )


@dataclass(frozen=True)
class GazeConfig:
    """The session's gaze calibration (``gaze.fit_calibration`` keywords, App. C.2.2) and its use."""

    calibration_assignment: str = key(
        "nearest",
        "which calibration serves a juggling block: 'nearest' in time, or 'interpolate' "
        "A and M between the two around it (gaze.calibration_for_time)",
        choices=("nearest", "interpolate"),
    )
    blink_margin_s: float = key(0.05, "calibration samples this close to a blink are excluded", "s", min=0)
    saccade_velocity_dps: float = key(
        15.0,
        "calibration samples whose fixation-error velocity exceeds this are excluded (saccades)",
        "°/s",
        min=0,
        min_exclusive=True,
    )
    saccade_margin_s: float = key(0.02, "margin around an excluded saccade", "s", min=0)
    saccade_pair_s: float = key(0.5, "longest saccade–return pair (square-wave jerk) excluded as one event", "s", min=0)
    max_eccentricity_deg: float = key(
        40.0,
        "calibration samples with eye-in-head eccentricity above this are excluded",
        "°",
        min=0,
        min_exclusive=True,
    )
    derivative_window_s: float = key(
        0.045, "Savitzky–Golay window for the fixation-error velocity", "s", min=0, min_exclusive=True
    )
    eye_centres: dict = key(
        factory=dict,
        doc='per-subject eye centres, e.g. {"01" = {left = [x, y, z], right = [x, y, z]}} '
        "(m, corrected head frame, from the helmet centroid; geometry.eye_centres) or "
        '{"01" = {eye_back_m = 0.095, eye_lateral_m = 0.012}} (C.18/C.19 constants)',
        unit="m",
    )

    def fit_keywords(self) -> dict:
        """The keywords of :func:`juggle_analysis.gaze.fit_calibration` this section sets."""
        return {
            k: getattr(self, k)
            for k in (
                "blink_margin_s",
                "saccade_velocity_dps",
                "saccade_margin_s",
                "saccade_pair_s",
                "max_eccentricity_deg",
                "derivative_window_s",
            )
        }


@dataclass(frozen=True)
class StatsConfig:
    """The study statistics (``juggle_analysis.stats.run_all_stats``, §8.2.3, §8.3)."""

    alpha: float = key(0.05, "significance level of the tests", min=0, min_exclusive=True, max=1)
    ci_level: float = key(
        0.95, "confidence level of the condition means' intervals (95 %)", min=0, min_exclusive=True, max=0.999999
    )
    normalise_by: list = key(
        factory=lambda: ["subject", "tempo_ms", "vision"],
        doc="grouping for Δx% = (x − x̄)/x̄·100 in the energy loop: x̄ per these columns",
        item_choices=("subject", "tempo_ms", "vision"),
    )
    sync_threshold: float = key(
        0.7, "Table 8.2: a subject × tempo is synchronised when its mean sync index ≥ this", min=-1, max=1
    )
    decoupled_threshold: float = key(0.3, "… decoupled when ≤ this (else intermediate)", min=-1, max=1)
    tukey_variables: list = key(
        factory=lambda: ["flight_time_s", "theta_impact_deg", "arm_sq_velocity_dps2", "arm_acceleration_impact_dps2"],
        doc="cycle variables given Tukey HSD post hoc tests on the pooled cycles (Table 8.1, Figs 8.6, 8.7)",
    )
    mixed_model_variables: list = key(
        factory=lambda: [
            "flight_time_s",
            "theta_impact_deg",
            "sync_index",
            "activity_period_pct",
            "arm_sq_velocity_dps2",
            "arm_acceleration_impact_dps2",
        ],
        doc="cycle variables given a mixed model with a subject random effect",
    )
    lilliefors_pvalmethod: str = key(
        "table",
        "p-value method of the Lilliefors normality test (statsmodels; 'table' is bounded to [0.001, 0.2])",
        choices=("table", "approx"),
    )
    min_n: int = key(3, "minimum cycles per group for a test to be run", min=2)


@dataclass(frozen=True)
class ExamplesConfig:
    """The Fig. 8.2 excerpts (examples/fig_8_2_{slow,fast}.parquet)."""

    start_s: float = key(
        20.0, "start of the Fig. 8.2 excerpts within their block (clipped so the excerpt fits)", "s", min=0
    )
    excerpt_s: float = key(10.0, "length of the Fig. 8.2 excerpts", "s", min=0, min_exclusive=True)


@dataclass(frozen=True)
class AnalysisConfig:
    """Everything configurable in the analysis; the defaults are the thesis's values where it gives them.

    Examples
    --------
    >>> cfg = AnalysisConfig.from_dict({"filter": {"arm_cutoff_hz": 8.0}})
    >>> cfg.filter.arm_cutoff_hz, cfg.filter.head_cutoff_hz
    (8.0, 48.0)
    """

    filter: FilterConfig = field(default_factory=FilterConfig)
    impacts: ImpactConfig = field(default_factory=ImpactConfig)
    metrics: MetricsConfig = field(default_factory=MetricsConfig)
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    gaze: GazeConfig = field(default_factory=GazeConfig)
    stats: StatsConfig = field(default_factory=StatsConfig)
    examples: ExamplesConfig = field(default_factory=ExamplesConfig)

    @classmethod
    def from_dict(cls, d: dict | None) -> AnalysisConfig:
        """Build from a nested mapping ``{"filter": {...}, "impacts": {...}, ...}`` (values as in Python:
        ``None`` for not filtered); sections not given keep their defaults; unknown keys raise ValueError."""
        d = dict(d or {})
        kw = {}
        for f in fields(cls):
            sub = d.pop(f.name, None)
            default = f.default_factory()
            if sub is None:
                kw[f.name] = default
                continue
            names = {g.name for g in fields(default)}
            unknown = set(sub) - names
            if unknown:
                raise ValueError(f"unknown {f.name} configuration keys {sorted(unknown)}; known: {sorted(names)}")
            kw[f.name] = replace(default, **sub)
        if d:
            raise ValueError(f"unknown analysis configuration sections {sorted(d)}")
        return cls(**kw)

    def to_dict(self) -> dict:
        """``{section: {key: value}}`` (Python values: ``None`` for not filtered)."""
        return {
            f.name: {g.name: getattr(getattr(self, f.name), g.name) for g in fields(getattr(self, f.name))}
            for f in fields(self)
        }


# ----------------------------------------------------------------------------- the schema


@dataclass(frozen=True)
class Key:
    """One configuration key as the TOML validation sees it (derived from the dataclass field)."""

    section: str
    name: str
    type: type
    default: Any
    doc: str
    unit: str = ""
    choices: tuple | None = None
    min: float | None = None
    max: float | None = None
    min_exclusive: bool = False
    items: type | None = None
    item_choices: tuple | None = None
    none_as_zero: bool = False

    @property
    def dotted(self) -> str:
        return f"{self.section}.{self.name}"

    @property
    def toml_default(self):
        """The default as written in TOML (``None`` → 0 where that means not filtered)."""
        return 0.0 if (self.default is None and self.none_as_zero) else self.default


def _base_type(hint) -> tuple[type, type | None]:
    """(value type, element type of a list) of a field's type hint (``float | None`` → float)."""
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        hint = args[0]
    origin = typing.get_origin(hint) or hint
    if origin is list:
        inner = typing.get_args(hint)
        return list, (inner[0] if inner else str)
    return origin, None


def schema() -> dict[str, dict[str, Key]]:
    """Every key of :class:`AnalysisConfig`, by section, with its type, default and documentation."""
    out: dict[str, dict[str, Key]] = {}
    defaults = AnalysisConfig()
    for sec in fields(AnalysisConfig):
        sub = getattr(defaults, sec.name)
        hints = typing.get_type_hints(type(sub))
        keys = {}
        for f in fields(sub):
            m = f.metadata
            typ, items = _base_type(hints[f.name])
            keys[f.name] = Key(
                section=sec.name,
                name=f.name,
                type=typ,
                default=getattr(sub, f.name),
                doc=m.get("doc", ""),
                unit=m.get("unit", ""),
                choices=m.get("choices"),
                min=m.get("min"),
                max=m.get("max"),
                min_exclusive=m.get("min_exclusive", False),
                items=items,
                item_choices=m.get("item_choices"),
                none_as_zero=m.get("none_as_zero", False),
            )
        out[sec.name] = keys
    return out


# ----------------------------------------------------------------------------- TOML


def _suggest(word, options):
    m = difflib.get_close_matches(word, list(options), n=1, cutoff=0.6)
    return f" (did you mean {m[0]!r}?)" if m else ""


EYE_CENTRE_KEYS = {"eye_back_m", "eye_lateral_m", "left", "right"}


def _check_eye_centres(src: str, v: dict) -> dict:
    out = {}
    for subj, d in v.items():
        if not isinstance(d, dict):
            raise ConfigError(f"{src}: gaze.eye_centres.{subj} must be a table")
        for kk, vv in d.items():
            if kk not in EYE_CENTRE_KEYS:
                raise ConfigError(
                    f"{src}: unknown key gaze.eye_centres.{subj}.{kk}{_suggest(kk, EYE_CENTRE_KEYS)}; "
                    f"valid: {sorted(EYE_CENTRE_KEYS)}"
                )
            if kk in ("left", "right"):
                if not (
                    isinstance(vv, list)
                    and len(vv) == 3
                    and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in vv)
                ):
                    raise ConfigError(f"{src}: gaze.eye_centres.{subj}.{kk} must be [x, y, z] in metres")
            elif isinstance(vv, bool) or not isinstance(vv, (int, float)):
                raise ConfigError(f"{src}: gaze.eye_centres.{subj}.{kk} must be a number (m)")
        if ("left" in d) != ("right" in d):
            raise ConfigError(f"{src}: gaze.eye_centres.{subj} needs both left and right centres")
        if "left" in d and ({"eye_back_m", "eye_lateral_m"} & set(d)):
            raise ConfigError(
                f"{src}: gaze.eye_centres.{subj}: give either left/right centres or the "
                "eye_back_m/eye_lateral_m constants, not both"
            )
        out[str(subj)] = {kk: ([float(x) for x in vv] if isinstance(vv, list) else float(vv)) for kk, vv in d.items()}
    return dict(sorted(out.items()))


def check_value(src: str, spec: Key, v: Any):
    """``v`` validated against ``spec`` (ints promoted to float where a float is due); raises ConfigError."""
    dotted = spec.dotted
    types = (spec.type,)
    if spec.type is float and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    if isinstance(v, bool) and bool not in types:
        raise ConfigError(f"{src}: {dotted} must be {spec.type.__name__}, got {v!r}")
    if not isinstance(v, types):
        raise ConfigError(f"{src}: {dotted} must be {spec.type.__name__}, got {type(v).__name__} {v!r}")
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
        v = _check_eye_centres(src, v)
    return v


def flatten(src: str, doc: dict) -> dict:
    """A parsed TOML document → ``{"section.key": value}`` in TOML values, validated key by key."""
    sch = schema()
    out = {}
    for sec, body in doc.items():
        if sec not in sch:
            raise ConfigError(f"{src}: unknown section [{sec}]{_suggest(sec, sch)}; valid sections: {sorted(sch)}")
        if not isinstance(body, dict):
            raise ConfigError(f"{src}: [{sec}] must be a table")
        for k, v in body.items():
            if k not in sch[sec]:
                raise ConfigError(
                    f"{src}: unknown key {sec}.{k}{_suggest(k, sch[sec])}; valid keys of [{sec}]: {sorted(sch[sec])}"
                )
            out[f"{sec}.{k}"] = check_value(src, sch[sec][k], v)
    return out


def read_toml(path: str | Path) -> dict:
    """A TOML file's document; a missing or malformed file is a ConfigError naming it."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: configuration file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None


def default_values() -> dict:
    """``{"section.key": TOML value}`` of the defaults."""
    return {k.dotted: k.toml_default for sec in schema().values() for k in sec.values()}


def from_values(values: dict) -> AnalysisConfig:
    """An :class:`AnalysisConfig` from ``{"section.key": TOML value}`` (missing keys: defaults)."""
    sch = schema()
    nested: dict = {}
    for dotted, v in values.items():
        sec, k = dotted.split(".", 1)
        spec = sch[sec][k]
        nested.setdefault(sec, {})[k] = None if (spec.none_as_zero and v == 0) else v
    return AnalysisConfig.from_dict(nested)


def merged_values(path: str | Path | None = None, overrides: dict | None = None) -> tuple[dict, str]:
    """The defaults, then ``path``'s keys, then ``overrides`` (dotted keys), validated: (values, source)."""
    values = default_values()
    src = "defaults"
    if path is not None:
        values.update(flatten(str(path), read_toml(path)))
        src = str(path)
    sch = schema()
    for k, v in (overrides or {}).items():
        sec, _, name = k.partition(".")
        if sec not in sch or name not in sch[sec]:
            raise ConfigError(f"override: unknown key {k}{_suggest(k, list(values))}")
        values[k] = check_value("override", sch[sec][name], v)
    if values["stats.decoupled_threshold"] >= values["stats.sync_threshold"]:
        raise ConfigError(
            f"{src}: stats.decoupled_threshold ({values['stats.decoupled_threshold']}) must be below "
            f"stats.sync_threshold ({values['stats.sync_threshold']})"
        )
    return dict(sorted(values.items())), src


def load_config(path: str | Path | None = None, overrides: dict | None = None) -> AnalysisConfig:
    """The analysis configuration: the defaults, then the TOML file ``path``, then ``overrides``.

    Parameters
    ----------
    path : path-like, optional
        A TOML file with only the keys it changes (``[filter]\\narm_cutoff_hz = 8``).
    overrides : dict, optional
        ``{"section.key": value}`` applied last (TOML values: 0 for not filtered).

    Returns
    -------
    AnalysisConfig

    Raises
    ------
    ConfigError
        An unknown section or key, a wrong type or an out-of-range value; the
        message names the file and the key.

    Examples
    --------
    >>> cfg = load_config(overrides={"stats.ci_level": 0.9})
    >>> cfg.stats.ci_level, cfg.filter.arm_cutoff_hz
    (0.9, 10.0)
    """
    values, _ = merged_values(path, overrides)
    return from_values(values)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isfinite(v) and v == int(v) and abs(v) < 1e15:
            return f"{v:.1f}"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        if not v:
            return "{}"
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} as TOML")


def _toml_key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() and k.isascii() and not k.isdigit() else f'"{k}"'


def to_toml(values: dict | None = None, header: str = "") -> str:
    """A complete TOML configuration: every key, its value and its documentation (as comments).

    Parameters
    ----------
    values : dict, optional
        ``{"section.key": TOML value}`` (default: the defaults).
    header : str
        Comment lines put first.

    Returns
    -------
    str
        TOML that :func:`load_config` reads back to the same configuration.
    """
    values = default_values() if values is None else values
    lines = [f"# {h}".rstrip() for h in header.splitlines()] if header else []
    for sec, keys in schema().items():
        doc = (type(getattr(AnalysisConfig(), sec)).__doc__ or "").strip().splitlines()[0]
        lines += ["", f"[{sec}]  # {doc}"]
        for k in keys.values():
            unit = f" ({k.unit})" if k.unit else ""
            lines.append(f"# {k.doc}{unit}")
            lines.append(f"{k.name} = {_toml_value(values[k.dotted])}")
    return "\n".join(lines).lstrip("\n") + "\n"
