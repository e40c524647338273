"""Synthetic subjects: the parameters of one person and the population they
are drawn from.

Every parameter of :class:`SubjectParams` is planted (written to
``truth/subjects.json``). The population (``[population]`` table of the
config, defaults in ``synthetic/defaults.toml``) gives for each parameter a
distribution ``{dist = "normal"|"lognormal"|"uniform"|"const", ...}``.
Subjects are drawn by *stratified* (Latin-hypercube) sampling: with N
subjects, parameter p of subject i is the quantile (pi_p(i) + U)/N of its
distribution, pi_p a random permutation — a representative sample of the
population even for N = 9 (documented choice; ``sampling = "random"``
draws independently instead).

Switching tempo (§8.3.2, §9.3, Fig. 9.2): the subject's weight on the
sustained (CPG) mode at tempo T (ms) is
``w = 1 / (1 + exp((T - T_switch) / band))`` with T_switch larger (a slower
tempo) without vision: ``T_switch_novision = T_switch + shift``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np
from scipy import stats


@dataclass
class SubjectParams:
    """One subject's planted parameters (units in names; see defaults.toml)."""

    r_star_m: float = 0.58  # preferred radial impact distance of the puck centre
    switch_tempo_ms: float = 720.0  # switching tempo with vision (sustained below it)
    switch_shift_novision_ms: float = 250.0
    switch_band_ms: float = 35.0
    gain_vision: float = -0.875  # energy loop: relative gain (d speed/speed per dE/E along the orbits)
    gain_novision: float = -0.6
    energy_noise_vision: float = 0.10  # SD of the relative energy estimate error
    energy_noise_novision: float = 0.08
    timing_noise_vision_s: float = 0.010
    timing_noise_novision_s: float = 0.022
    motor_noise: float = 0.13  # SD of the relative arm-speed execution error (with vision)
    motor_noise_novision: float = 0.14  # the same without vision (no visual guidance of the stroke)
    aim_noise_deg: float = 0.6
    aim_gain: float = 0.5
    aim_gain_novision: float = 0.5  # the same when the eyes were closed during the flight
    metronome_gain: float = 0.5
    steady_learn_tau_s: float = 10.0  # time constant of the steady-arm-speed learning (s)
    steady_learn_tau_novision_s: float = 40.0  # the same when the eyes were closed during the flight
    timing_adapt_gain: float = 0.05  # impact-timing loop: integral gain on the flight-time error
    replan_delay_s: float = 0.08  # sensorimotor delay before a re-planned sinusoid takes over
    stroke_duration_s: float = 0.30  # discrete stroke (minimum-jerk) duration
    return_duration_s: float = 0.40
    return_pause_s: float = 0.06
    impact_phase_deg: float = 12.0  # sustained mode: impact phase after the arm's velocity peak
    lapse_rate_vision: float = 0.02  # lapses per impact
    lapse_rate_novision: float = 0.035
    relaunch_pause_s: float = 3.0
    head_sway_mm: float = 4.0
    blink_rate_hz: float = 0.3
    peek_rate_hz: float = 0.06
    peek_duration_s: float = 0.5
    rhythm_weight_novision: float = 0.0  # eyes closed: share of the sustained plan timed by the rhythm (sensorless)
    accel_ratio_novision: float = 1.0  # eyes closed: tan(impact phase) / the with-vision one
    speed_correction_limit_novision: float = 10.0  # eyes closed: bound of |V - steady speed| / steady speed
    aim_coupling: float = 0.0  # sustained: share of a re-aim the other arm's centre follows (with vision)
    aim_coupling_novision: float = 0.0  # the same, eyes closed
    # (last of the numeric fields: the population draws them in this order, so a new one goes at the end)
    aperture_adapt_gain: float = 0.0  # eyes closed: impact-timing loop on the aim (rad per relative flight-time error)
    handedness: str = "R"
    sex: str = "F"
    age: int = 25

    def sustained_weight(self, tempo_ms: float, vision: bool) -> float:
        ts = self.switch_tempo_ms + (0.0 if vision else self.switch_shift_novision_ms)
        z = (tempo_ms - ts) / max(self.switch_band_ms, 1e-6)
        return float(1.0 / (1.0 + math.exp(min(max(z, -60), 60))))

    def to_dict(self) -> dict:
        return asdict(self)


_NUMERIC = [f.name for f in fields(SubjectParams) if f.type in ("float", float)]


#: the keys each distribution of the population table needs
_DIST_KEYS = {
    "const": ("value",),
    "normal": ("mean", "sd"),
    "lognormal": ("median", "sigma"),
    "uniform": ("low", "high"),
}


def _check_spec(spec: dict, name: str) -> None:
    """Refuse a distribution that cannot be drawn from (a clear error, not NaN parameters)."""
    if not isinstance(spec, dict):
        raise ValueError(f"population.{name}: expected a table {{dist = ..., ...}}, got {spec!r}")
    dist = spec.get("dist", "const")
    if dist not in _DIST_KEYS:
        raise ValueError(f"population.{name}: unknown dist {dist!r} (one of {', '.join(_DIST_KEYS)})")
    for key in (*_DIST_KEYS[dist], *(k for k in ("offset", "min", "max") if k in spec)):
        if key not in spec:
            raise ValueError(f"population.{name}: dist = {dist!r} needs {key!r}")
        v = spec[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"population.{name}: {key} must be a finite number, got {v!r}")
    if dist == "normal" and not spec["sd"] > 0:
        raise ValueError(f"population.{name}: sd must be > 0 (got {spec['sd']}; a fixed value is dist = 'const')")
    if dist == "lognormal" and spec["sigma"] < 0:
        raise ValueError(f"population.{name}: sigma must be >= 0 (got {spec['sigma']})")
    if dist == "uniform" and not spec["high"] >= spec["low"]:
        raise ValueError(f"population.{name}: high ({spec['high']}) must be >= low ({spec['low']})")
    if "min" in spec and "max" in spec and not spec["max"] >= spec["min"]:
        raise ValueError(f"population.{name}: max ({spec['max']}) must be >= min ({spec['min']})")


def _ppf(spec: dict, q: np.ndarray, name: str) -> np.ndarray:
    _check_spec(spec, name)
    dist = spec.get("dist", "const")
    if dist == "const":
        return np.full(q.shape, float(spec["value"]))
    if dist == "normal":
        x = stats.norm.ppf(q, loc=spec["mean"], scale=spec["sd"])
    elif dist == "lognormal":
        # offset + median * exp(sigma * z)
        x = spec.get("offset", 0.0) + spec["median"] * np.exp(spec["sigma"] * stats.norm.ppf(q))
    else:  # uniform
        x = spec["low"] + q * (spec["high"] - spec["low"])
    lo, hi = spec.get("min", -np.inf), spec.get("max", np.inf)
    return np.clip(x, lo, hi)


def draw_population(pop: dict, n: int, rng: np.random.Generator) -> list[SubjectParams]:
    """Draw n subjects from the population table (see module doc)."""
    sampling = pop.get("sampling", "stratified")
    known = {f.name for f in fields(SubjectParams)}
    for k in pop:
        if k not in known and k not in ("sampling", "left_handed_fraction", "female_fraction", "age"):
            raise ValueError(f"population: unknown parameter {k!r}")
    cols = {}
    for name in _NUMERIC:
        spec = pop.get(name)
        if spec is None:
            continue
        if sampling == "stratified":
            q = (rng.permutation(n) + rng.uniform(0.05, 0.95, n)) / n
        elif sampling == "random":
            q = rng.uniform(0.0005, 0.9995, n)
        else:
            raise ValueError(f"population.sampling must be 'stratified' or 'random', got {sampling!r}")
        cols[name] = _ppf(spec, q, name)
    left = int(round(pop.get("left_handed_fraction", 2 / 9) * n))
    female = int(round(pop.get("female_fraction", 4 / 9) * n))
    hand = rng.permutation(["L"] * left + ["R"] * (n - left))
    sex = rng.permutation(["F"] * female + ["M"] * (n - female))
    age_lo, age_hi = pop.get("age", [23, 28])
    out = []
    for i in range(n):
        kw = {k: float(v[i]) for k, v in cols.items()}
        out.append(
            SubjectParams(**kw, handedness=str(hand[i]), sex=str(sex[i]), age=int(rng.integers(age_lo, age_hi + 1)))
        )
    return out
