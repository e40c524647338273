"""Apparatus sweep on the ground truth: the population juggles short blocks on
tables other than the default one, and each block's tempo keeping and steady
share are measured on the true cycles (``truth.cycles_table``). Used by the
test suite (a few corners) and by ``benchmarks/bench_apparatus_sweep.py``."""

from __future__ import annotations

import pandas as pd

from .config import load_defaults, merge, validate
from .controller import ControllerParams, RecordingParams, simulate_recording
from .study import _rng, apparatus_from_config
from .subject import draw_population
from .truth import cycles_table


def block_outcomes(
    apparatus: dict, tempi_ms, n_subjects: int = 3, block_s: float = 45.0, seed: int = 1, overrides: dict | None = None
):
    """Simulate, for each subject and tempo, a with-vision half then an
    eyes-closed half of ``block_s`` s on the apparatus ``apparatus`` (keys of
    the ``[apparatus]`` table overriding the defaults; ``overrides``: other
    tables of the generator configuration to merge), and summarise each
    recording's true cycles. A subject's tempi are one session: its estimates of the
    table (e, g_eff) start from the prior and carry over from block to block.

    Returns
    -------
    pandas.DataFrame
        One row per recording: subject, tempo_ms, vision, ``flight_err`` (mean
        steady flight time / tempo - 1), ``steady_share`` (steady-state
        impacts / impacts), ``n_impacts``.
    """
    cfg = merge(load_defaults(), {"apparatus": dict(apparatus)})
    if overrides:
        cfg = merge(cfg, overrides)
    validate(cfg)
    app = apparatus_from_config(cfg)
    params = ControllerParams.from_dict(cfg["controller"])
    recording = RecordingParams.from_dict(cfg["recording"])
    subjects = draw_population(cfg["population"], n_subjects, _rng(seed, 0))
    rows = []
    for i, subj in enumerate(subjects):
        table = None  # the subject's estimates of the table: the prior at the start, then learned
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
                cyc = cycles_table(sim, meta, rules=cfg["truth"])
                st = cyc[cyc["steady_state"].astype(bool)]
                ft = float(st["flight_time_s"].mean()) if len(st) else float("nan")
                rows.append(
                    {
                        "subject": meta["subject"],
                        "tempo_ms": float(tempo),
                        "vision": "with" if vision else "without",
                        "flight_err": ft / (tempo / 1000.0) - 1.0,
                        "steady_share": len(st) / max(len(cyc), 1),
                        "n_impacts": len(cyc),
                    }
                )
    return pd.DataFrame(rows)
