"""Apparatus sweep on the ground truth: the population juggles short blocks on
tables other than the default one, and each block's tempo keeping and steady
share are measured on the true cycles (``truth.cycles_table``). Used by the
test suite (a few corners) and by ``benchmarks/bench_apparatus_sweep.py``."""

from __future__ import annotations

import numpy as np
import pandas as pd

from .config import load_defaults, merge, validate
from .controller import ControllerParams, RecordingParams, simulate_recording
from .study import _rng, apparatus_from_config
from .subject import draw_population
from .truth import cycles_table

#: Corners of the apparatus range the population is tried on (``[apparatus]`` keys overriding the
#: defaults; tilt 8-16 deg, e 0.35-0.65, pivots +-3-7 cm, arms 0.8-1.2 m, Optotrak 100-500 Hz),
#: the default table first.
CORNERS = {
    "default": {},
    "steep_lively": {"tilt_deg": 16.0, "restitution": 0.65},
    "flat_wide_dead": {"tilt_deg": 8.0, "restitution": 0.35, "pivot_x_m": [-0.07, 0.07]},
    "short_arms_250hz": {"arm_length_m": 0.8, "optotrak_rate_hz": 250.0, "pivot_x_m": [-0.03, 0.03]},
    "long_narrow_steep_dead": {"arm_length_m": 1.2, "pivot_x_m": [-0.03, 0.03], "tilt_deg": 16.0, "restitution": 0.35},
}
#: Each block's targets: mean steady flight time within this fraction of the tempo ...
FLIGHT_TOL = 0.05
#: ... and at least this share of its impacts steady-state, with vision and eyes closed.
MIN_STEADY = {"with": 0.5, "without": 0.25}
#: Why a block loses the puck: the ``reason`` of its ``lost`` events (the table's physics: a
#: contact below the pivot or a fall out of the wedge, a contact beyond the arm's end; the
#: simulation: a puck stalled on an arm, a puck rattling low in the wedge picked up).
LOSS_REASONS = ("fell_out", "past_tip", "stall", "dead")
#: A loss "after a short flight" follows a flight shorter than this fraction of dt* (the puck's
#: energy run down).
SHORT_FLIGHT_FRAC = 0.6


def losses(sim) -> dict:
    """The losses of the puck in one recording, by reason.

    Returns
    -------
    dict
        ``losses`` (every ``lost`` event), ``losses_<reason>`` for each of :data:`LOSS_REASONS`, and
        ``losses_after_short_flight``: those whose last flight (from the event before the last
        impact to that impact) was shorter than :data:`SHORT_FLIGHT_FRAC` × dt*.

    Raises
    ------
    ValueError
        A ``lost`` event whose reason is not one of :data:`LOSS_REASONS`.
    """
    T = sim.tempo_ms / 1000.0
    out = {"losses": 0, **{f"losses_{r}": 0 for r in LOSS_REASONS}, "losses_after_short_flight": 0}
    prev_t, last_flight = None, None
    for ev in sim.events:
        kind = ev["kind"]
        if kind == "lost":
            if ev["reason"] not in LOSS_REASONS:
                raise ValueError(
                    f"lost event at t = {ev['t']} s: unknown reason {ev['reason']!r} (known: {LOSS_REASONS})"
                )
            out["losses"] += 1
            out[f"losses_{ev['reason']}"] += 1
            if last_flight is not None and last_flight < SHORT_FLIGHT_FRAC * T:
                out["losses_after_short_flight"] += 1
            prev_t, last_flight = None, None
            continue
        if kind == "impact" and prev_t is not None:
            last_flight = ev["t"] - prev_t
        prev_t = ev["t"]
    return out


def missed(outcomes: pd.DataFrame) -> pd.Series:
    """Which blocks of :func:`block_outcomes` miss a target: the mean steady flight time more
    than ``FLIGHT_TOL`` off the tempo (or no steady flight at all), or a steady share under
    ``MIN_STEADY`` of its vision condition (bool, one per row)."""
    off_tempo = ~(outcomes["flight_err"].abs() <= FLIGHT_TOL)
    return off_tempo | (outcomes["steady_share"] < outcomes["vision"].map(MIN_STEADY))


def _config(apparatus: dict, overrides: dict | None) -> dict:
    """The generator configuration of a sweep: the defaults, ``apparatus`` over the
    ``[apparatus]`` table, then ``overrides``; validated."""
    cfg = merge(load_defaults(), {"apparatus": dict(apparatus)})
    if overrides:
        cfg = merge(cfg, overrides)
    validate(cfg)
    return cfg


def simulate_blocks(
    apparatus: dict, tempi_ms, n_subjects: int = 3, block_s: float = 45.0, seed: int = 1, overrides: dict | None = None
):
    """Simulate, for each subject and tempo, a with-vision half then an
    eyes-closed half of ``block_s`` s on the apparatus ``apparatus`` (keys of
    the ``[apparatus]`` table overriding the defaults; ``overrides``: other
    tables of the generator configuration to merge). A subject's tempi are one
    session: its estimates of the table (e, g_eff) start where the familiarisation before the
    session leaves them (``controller.familiarised_table``) and carry
    over from block to block.

    Yields
    ------
    (meta, subject, sim, cycles)
        ``meta`` (subject, session, run, tempo_ms, vision), the subject's parameters,
        the recording's simulation and its true cycles (``truth.cycles_table``).
    """
    cfg = _config(apparatus, overrides)
    app = apparatus_from_config(cfg)
    params = ControllerParams.from_dict(cfg["controller"])
    recording = RecordingParams.from_dict(cfg["recording"])
    subjects = draw_population(cfg["population"], n_subjects, _rng(seed, 0))
    for i, subj in enumerate(subjects):
        table = None  # the subject's estimates of the table: familiarised at the start, then learned
        for k, tempo in enumerate(tempi_ms):
            learned = None if table is None else {"table0": table}
            for half, vision in enumerate((True, False)):
                rng = _rng(seed, 7, i, k, half)
                sim = simulate_recording(
                    app,
                    subj,
                    float(tempo),
                    vision,
                    block_s,
                    rng,
                    cfg["physics"]["restitution_sd"],
                    params=params,
                    recording=recording,
                    **(learned or {}),
                )
                learned = {
                    "base_scale0": sim.extra["base_scale"],
                    "timing_bias0": sim.extra["timing_bias"],
                    "table0": sim.extra["table"],
                }
                table = sim.extra["table"]
                meta = {
                    "subject": f"{i + 1:02d}",
                    "session": "1",
                    "run": 2 * k + 1 + half,
                    "tempo_ms": float(tempo),
                    "vision": vision,
                }
                yield meta, subj, sim, cycles_table(sim, meta, rules=cfg["truth"])


def block_outcomes(
    apparatus: dict, tempi_ms, n_subjects: int = 3, block_s: float = 45.0, seed: int = 1, overrides: dict | None = None
):
    """Tempo keeping and steady share of each block of :func:`simulate_blocks` (same arguments).

    Returns
    -------
    pandas.DataFrame
        One row per recording: subject, tempo_ms, vision, ``flight_err`` (mean
        steady flight time / tempo - 1), ``steady_share`` (steady-state
        impacts / impacts), ``n_impacts``; eyes closed, ``blind_steady_share`` (steady-state
        impacts among those whose flight had the eyes closed over the truth's
        ``eyes_closed_min_frac``; NaN with vision or without such flights) and
        ``eyes_open_frac`` (the share of the block with the eyes open); the block's losses of the
        puck (:func:`losses`).
    """
    rows = []
    closed_min = float(_config(apparatus, overrides)["truth"]["eyes_closed_min_frac"])
    for meta, _, sim, cyc in simulate_blocks(apparatus, tempi_ms, n_subjects, block_s, seed, overrides):
        tempo = meta["tempo_ms"]
        st = cyc[cyc["steady_state"].astype(bool)]
        ft = float(st["flight_time_s"].mean()) if len(st) else float("nan")
        blind = cyc["eyes_closed_frac"].to_numpy(float) > closed_min
        n_blind = int(blind.sum()) if not meta["vision"] else 0
        open_s = sum(b - a for a, b in sim.eyes_open)
        rows.append(
            {
                "subject": meta["subject"],
                "tempo_ms": tempo,
                "vision": "with" if meta["vision"] else "without",
                "flight_err": ft / (tempo / 1000.0) - 1.0,
                "steady_share": len(st) / max(len(cyc), 1),
                "n_impacts": len(cyc),
                "blind_steady_share": (
                    float((cyc["steady_state"].to_numpy(bool) & blind).sum() / n_blind) if n_blind else float("nan")
                ),
                "eyes_open_frac": open_s / sim.duration_s,
                **losses(sim),
            }
        )
    return pd.DataFrame(rows)


def impact_timing(sim, tempo_ms: float, tol_frac: float = 0.4) -> dict:
    """Planned against actual impact times of one recording (flights between the two arms).

    For each impact that follows a planned one on the other arm with a flight within
    ``tol_frac`` of the tempo: the actual impact time minus the planned one (``t_pred`` of
    the plan made at the previous impact, s) and the flight's relative error.

    Returns
    -------
    dict
        ``n``, ``hit_minus_plan_ms`` (mean), ``hit_minus_plan_sd_ms``, ``flight_err`` (mean
        flight / tempo - 1).
    """
    T = tempo_ms / 1000.0
    early, err = [], []
    for a, b in zip(sim.impacts[:-1], sim.impacts[1:], strict=True):
        if a["side"] == b["side"] or "t_pred" not in a:
            continue
        flight = b["t"] - a["t"]
        if abs(flight / T - 1.0) > tol_frac:
            continue
        early.append(b["t"] - a["t_pred"])
        err.append(flight / T - 1.0)
    if not early:
        return {
            "n": 0,
            "hit_minus_plan_ms": float("nan"),
            "hit_minus_plan_sd_ms": float("nan"),
            "flight_err": float("nan"),
        }
    e = np.asarray(early)
    return {
        "n": len(e),
        "hit_minus_plan_ms": 1000.0 * float(e.mean()),
        "hit_minus_plan_sd_ms": 1000.0 * float(e.std(ddof=1)) if len(e) > 1 else float("nan"),
        "flight_err": float(np.mean(err)),
    }
