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
    items: type | None = None  # element type of a list
    item_choices: tuple | None = None  # allowed elements of a list


# The schema. Defaults live in chapter8.toml (one source of truth for values);
# the test suite checks that every schema key is in the default file and vice versa.
SCHEMA: dict[str, dict[str, Key]] = {
    # [filter], [impacts], [metrics], [selection] are juggle_analysis.recording.AnalysisConfig
    # (AnalysisConfig.from_dict), key for key.
    "filter": {
        "head_cutoff_hz": Key(float, "low-pass cut-off for the helmet markers (Hz), §8.2.2", min=0, min_exclusive=True),
        "eye_cutoff_hz": Key(float, "low-pass cut-off for the pupil signals (Hz), §8.2.2", min=0, min_exclusive=True),
        "arm_cutoff_hz": Key(float, "low-pass cut-off for the arm-tip markers (Hz), §8.2.2", min=0, min_exclusive=True),
        "arm_impact_cutoff_hz": Key(
            float,
            "cut-off (Hz) of the arm signals used for the arm speed and acceleration at impact"
            " (not in the thesis; 10 reproduces it)",
            min=0,
            min_exclusive=True,
        ),
        "arm_activity_cutoff_hz": Key(
            float,
            "cut-off (Hz) of the arm signals used for the activity period and rest flags"
            " (not in the thesis; 10 reproduces it)",
            min=0,
            min_exclusive=True,
        ),
        "puck_cutoff_hz": Key(
            float, "low-pass cut-off for the puck (Hz); 0 = not filtered (§8.2.2: the puck is not filtered)", min=0
        ),
        "other_cutoff_hz": Key(
            float, "cut-off for markers with no role (target, unknown labels); 0 = not filtered", min=0
        ),
        "order": Key(
            int, "Butterworth order per pass (forward–backward doubles it), second-order sections", min=1, max=8
        ),
        "max_gap_s": Key(
            float, "gaps up to this long (s) are bridged before filtering and put back as NaN after", min=0
        ),
    },
    "impacts": {
        "window_samples": Key(int, "least-squares flight-fit window each side of a candidate (samples)", min=2),
        "min_dv_m_s": Key(float, "smallest puck velocity jump taken as an event (m/s)", min=0, min_exclusive=True),
        "z_threshold": Key(float, "velocity jump / its standard error needed for an event", min=0, min_exclusive=True),
        "min_fit_samples": Key(int, "fewer samples than this in a flight: coarse timing", min=2),
        "lost_gap_s": Key(
            float, "a puck gap longer than this (s) breaks the flight (puck lost)", min=0, min_exclusive=True
        ),
        "gap_min_samples": Key(int, "shorter tracking gaps (samples) are left to the kink detector", min=1),
        "contact_tol_m": Key(
            float, "|puck-to-arm distance − puck radius| for arm attribution (m)", min=0, min_exclusive=True
        ),
        "accel_tol_frac": Key(
            float, "bad_acceleration when |fitted a − (0, −g_eff)| > this × g_eff …", min=0, min_exclusive=True
        ),
        "accel_z": Key(float, "… and > this many standard errors", min=0),
        "fit_rms_factor": Key(float, "bad_fit when the known-g residual RMS > this × the marker noise σ", min=1),
        "merge_rms_factor": Key(
            float,
            "a cut is dropped when one free parabola fits both sides to this × σ (spurious impact)",
            min=0,
            min_exclusive=True,
        ),
        "wedge_margin_m": Key(float, "puck this far outside the wedge (m): dropped", min=0),
        "noise_floor_m": Key(float, "lower bound on the estimated marker noise σ (m)", min=0, min_exclusive=True),
    },
    "metrics": {
        "rest_velocity_dps": Key(float, "the arm is active when |v| > this (°/s) … (thesis §8.2.2)", min=0),
        "rest_acceleration_dps2": Key(float, "… or when |a| > this (°/s²)", min=0),
        "activity_min_burst_s": Key(
            float, "active bursts shorter than this (s) are noise; 0 = sample by sample (not in the thesis)", min=0
        ),
    },
    "selection": {
        "min_run": Key(int, "runs of successive normal impacts shorter than this are dropped (4, §8.2.2)", min=1),
        "drop_first": Key(int, "impacts dropped at the start of each run (2, §8.2.2)", min=0),
        "drop_last": Key(int, "impacts dropped at the end of each run (1, §8.2.2)", min=0),
        "eyes_closed_min_frac": Key(
            float,
            "without vision, keep flights with the eyes closed for more than this fraction (0.8, §8.2.2)",
            min=0,
            max=1,
        ),
        "flight_time_tol_frac": Key(
            float, "abnormal flight when |Δt − Δt*| > this × Δt* (not in the thesis)", min=0, min_exclusive=True
        ),
        "weak_stroke_frac": Key(
            float, "abnormal impact when the arm speed is below this × the block's median (not in the thesis)", min=0
        ),
        "require_eye_data_without_vision": Key(
            bool, "without vision, a recording without eye data cannot show closed eyes: its cycles are excluded"
        ),
    },
    # [gaze]: the session's calibration (juggle_analysis.gaze.fit_calibration keywords) and its use
    "gaze": {
        "calibration_assignment": Key(
            str,
            "which calibration serves a juggling block: 'nearest' in time, or 'interpolate' "
            "A and M between the two around it (gaze.calibration_for_time)",
            choices=("nearest", "interpolate"),
        ),
        "blink_margin_s": Key(float, "calibration samples this close to a blink are excluded (s)", min=0),
        "saccade_velocity_dps": Key(
            float,
            "calibration samples whose fixation-error velocity exceeds this (°/s) are excluded (saccades)",
            min=0,
            min_exclusive=True,
        ),
        "saccade_margin_s": Key(float, "margin around an excluded saccade (s)", min=0),
        "saccade_pair_s": Key(float, "longest saccade–return pair (square-wave jerk) excluded as one event (s)", min=0),
        "max_eccentricity_deg": Key(
            float,
            "calibration samples with eye-in-head eccentricity above this are excluded (°)",
            min=0,
            min_exclusive=True,
        ),
        "derivative_window_s": Key(
            float, "Savitzky–Golay window for the fixation-error velocity (s)", min=0, min_exclusive=True
        ),
        "eye_centres": Key(
            dict,
            'per-subject eye centres, e.g. {"01" = {left = [x, y, z], right = [x, y, z]}} '
            "(m, corrected head frame, from the helmet centroid; geometry.eye_centres) or "
            '{"01" = {eye_back_m = 0.095, eye_lateral_m = 0.012}} (C.18/C.19 constants)',
        ),
    },
    "stats": {  # passed to juggle_analysis.stats.run_all_stats (its DEFAULT_CONFIG keys)
        "alpha": Key(float, "significance level of the tests", min=0, min_exclusive=True, max=1),
        "ci_level": Key(
            float, "confidence level of the condition means' intervals (95 %)", min=0, min_exclusive=True, max=0.999999
        ),
        "normalise_by": Key(
            list,
            "grouping for Δx% = (x − x̄)/x̄·100 in the energy loop: x̄ per these columns (docs/analysis.md)",
            items=str,
            item_choices=("subject", "tempo_ms", "vision"),
        ),
        "sync_threshold": Key(
            float, "Table 8.2: a subject × tempo is synchronised when its mean sync index ≥ this", min=-1, max=1
        ),
        "decoupled_threshold": Key(float, "… decoupled when ≤ this (else intermediate)", min=-1, max=1),
        "tukey_variables": Key(list, "cycle variables given Tukey HSD post hoc tests on the pooled cycles", items=str),
        "mixed_model_variables": Key(
            list, "cycle variables given a mixed model with a subject random effect", items=str
        ),
        "lilliefors_pvalmethod": Key(
            str, "p-value method of the Lilliefors normality test (statsmodels)", choices=("table", "approx")
        ),
        "min_n": Key(int, "minimum cycles per group for a test to be run", min=2),
    },
    "examples": {
        "start_s": Key(
            float, "start (s) of the Fig. 8.2 excerpts within their block (clipped so the excerpt fits)", min=0
        ),
        "excerpt_s": Key(float, "length (s) of the Fig. 8.2 excerpts", min=0, min_exclusive=True),
    },
}

EYE_CENTRE_KEYS = {"eye_back_m", "eye_lateral_m", "left", "right"}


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


def _check_value(src: str, dotted: str, spec: Key, v: Any):  # noqa: C901
    types = spec.type if isinstance(spec.type, tuple) else (spec.type,)
    if float in types and isinstance(v, int) and not isinstance(v, bool):
        v = float(v)
    if isinstance(v, bool) and bool not in types:
        raise ConfigError(f"{src}: {dotted} must be {'/'.join(t.__name__ for t in types)}, got {v!r}")
    if not isinstance(v, types):
        raise ConfigError(
            f"{src}: {dotted} must be {'/'.join(t.__name__ for t in types)}, got {type(v).__name__} {v!r}"
        )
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
            out[str(subj)] = {
                kk: ([float(x) for x in vv] if isinstance(vv, list) else float(vv)) for kk, vv in d.items()
            }
        v = dict(sorted(out.items()))
    return v


def _flatten(src: str, doc: dict) -> dict:
    out = {}
    for sec, body in doc.items():
        if sec not in SCHEMA:
            raise ConfigError(
                f"{src}: unknown section [{sec}]{_suggest(sec, SCHEMA)}; valid sections: {sorted(SCHEMA)}"
            )
        if not isinstance(body, dict):
            raise ConfigError(f"{src}: [{sec}] must be a table")
        for k, v in body.items():
            if k not in SCHEMA[sec]:
                raise ConfigError(
                    f"{src}: unknown key {sec}.{k}{_suggest(k, SCHEMA[sec])}; "
                    f"valid keys of [{sec}]: {sorted(SCHEMA[sec])}"
                )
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
            raise ConfigError(
                f"override: unknown key {k}{_suggest(k, [f'{s}.{kk}' for s in SCHEMA for kk in SCHEMA[s]])}"
            )
        base[k] = _check_value("override", k, SCHEMA[sec][key], v)
    if base["stats.decoupled_threshold"] >= base["stats.sync_threshold"]:
        raise ConfigError(
            f"{src}: stats.decoupled_threshold ({base['stats.decoupled_threshold']}) must be below "
            f"stats.sync_threshold ({base['stats.sync_threshold']})"
        )
    return PipelineConfig(values=dict(sorted(base.items())), source=src)


def describe() -> str:
    """Every key with its documentation (for ``juggle run --help-config``)."""
    lines = []
    for sec, keys in SCHEMA.items():
        lines.append(f"[{sec}]")
        for k, spec in keys.items():
            lines.append(f"  {k}: {spec.doc}")
    return "\n".join(lines)


_BARE_KEY = __import__("re").compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(k: str) -> str:
    import json

    return k if _BARE_KEY.match(k) else json.dumps(k)


def _toml_value(v) -> str:
    import json

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(str(k))} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML form for {type(v).__name__} {v!r}")


def to_toml(config: PipelineConfig) -> str:
    """Every value of ``config`` as TOML that :func:`load_config` reads back to the same values.

    Sections and keys in schema order; ``juggle run`` writes it as DERIV/config.toml.
    """
    lines = [
        "# The analysis configuration of this run, every key (juggle run writes it; juggle report reads it).",
        "# `juggle run --config` accepts this file. The keys: docs/configuration.md.",
    ]
    for sec, keys in SCHEMA.items():
        lines += ["", f"[{sec}]"]
        lines += [f"{k} = {_toml_value(config.values[f'{sec}.{k}'])}" for k in keys]
    return "\n".join(lines) + "\n"
