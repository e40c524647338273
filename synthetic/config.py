"""Configuration of the generator: ``synthetic/defaults.toml`` deep-merged
with a user TOML file and command-line overrides (SPEC §7)."""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

DEFAULTS_PATH = Path(__file__).with_name("defaults.toml")
SECTIONS = (
    "apparatus",
    "design",
    "physics",
    "sensors",
    "population",
    "truth",
    "controller",
    "recording",
    "headeye",
    "headeye_simple",
)
# tables whose keys are fixed by defaults.toml (an unknown key is an error)
STRICT = ("apparatus", "design", "physics", "sensors", "truth", "controller", "recording", "headeye", "headeye_simple")
#: fewest metronome periods of the slowest tempo that one synthetic block must hold
MIN_BLOCK_PERIODS = 4


def load_defaults() -> dict:
    with open(DEFAULTS_PATH, "rb") as fh:
        return tomllib.load(fh)


def merge(base: dict, over: dict, path: str = "") -> dict:
    """Deep merge ``over`` into a copy of ``base``; unknown top-level tables
    and unknown keys of the ``STRICT`` tables are errors."""
    out = copy.deepcopy(base)
    for k, v in over.items():
        where = f"{path}{k}"
        if not path and k not in SECTIONS:
            raise ValueError(f"config: unknown table [{k}] (known: {', '.join(SECTIONS)})")
        if path and path.split(".")[0] in STRICT and k not in base:
            raise ValueError(f"config: unknown key {where}")
        if isinstance(v, dict) and isinstance(out.get(k), dict) and path.rstrip(".") != "population":
            out[k] = merge(out[k], v, where + ".")
        else:
            out[k] = copy.deepcopy(v)
    return out


def load_config(path: str | Path | None = None, **overrides) -> dict:
    """Defaults, then the TOML file at ``path``, then overrides given as
    ``subjects=``, ``sessions=``, ``block_s=`` (the CLI flags)."""
    cfg = load_defaults()
    if path is not None:
        with open(path, "rb") as fh:
            cfg = merge(cfg, tomllib.load(fh))
    for k, v in overrides.items():
        if v is None:
            continue
        if k not in cfg["design"]:
            raise ValueError(f"unknown design override {k!r}")
        cfg["design"][k] = v
    validate(cfg)
    return cfg


def validate(cfg: dict) -> None:
    d = cfg["design"]
    if int(d["subjects"]) < 1 or int(d["sessions"]) < 1:
        raise ValueError("design.subjects and design.sessions must be >= 1")
    if not d["blocks_ms"] or any(float(b) <= 0 for b in d["blocks_ms"]):
        raise ValueError("design.blocks_ms must be a non-empty list of positive tempi (ms)")
    if float(d["block_s"]) <= 0:
        raise ValueError("design.block_s must be positive")
    shortest = MIN_BLOCK_PERIODS * max(float(b) for b in d["blocks_ms"]) / 1000.0
    if float(d["block_s"]) < shortest:
        raise ValueError(
            f"design.block_s = {float(d['block_s']):g} s is too short: a block must hold at least "
            f"{MIN_BLOCK_PERIODS} metronome periods of its slowest tempo ({shortest:g} s)"
        )
    if float(cfg["physics"]["restitution_sd"]) < 0:
        raise ValueError("physics.restitution_sd must be >= 0")
    tr = cfg["truth"]
    for k in ("min_run", "drop_first", "drop_last"):
        if int(tr[k]) < 0:
            raise ValueError(f"truth.{k} must be >= 0")
    for k in ("eyes_closed_min_frac", "flight_time_tol_frac", "weak_stroke_frac"):
        if not 0 <= float(tr[k]) <= 1:
            raise ValueError(f"truth.{k} must be in [0, 1]")
