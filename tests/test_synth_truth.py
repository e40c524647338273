"""Truth steady_state / selected = SPEC §4.8 applied to the TRUE physical events."""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from juggle.synthetic.config import load_defaults
from juggle.synthetic.controller import simulate_recording
from juggle.synthetic.physics import Apparatus
from juggle.synthetic.subject import SubjectParams
from juggle.synthetic.truth import cycles_table

from juggle_analysis.selection import SelectionConfig, select_cycles


def test_truth_thresholds_are_the_analysis_defaults():
    cfg = load_defaults()["truth"]
    ana = dataclasses.asdict(SelectionConfig())
    for k, v in cfg.items():
        assert ana[k] == v, k
    assert set(cfg) <= set(ana)


def test_generator_anthropometry_is_the_analysis_default():
    """The simulated eye-centre constants written into study.json are the analysis's default ones."""
    from juggle.synthetic import config as cfgmod
    from juggle.synthetic.study import study_json

    from juggle_analysis.io.sidecar import DEFAULT_ANTHROPOMETRY

    cfg = cfgmod.load_defaults()
    assert cfg["headeye"]["anthropometry"] == DEFAULT_ANTHROPOMETRY
    assert study_json(cfg, "x")["anthropometry"] == DEFAULT_ANTHROPOMETRY


def _ideal_analyst_table(sim, cyc):
    """What an analyst with perfect data sees: every true arm impact with the
    label of the physical event (not the planned lapses)."""
    ev = sim.events
    pos = {id(e): m for m, e in enumerate(ev)}
    rows = []
    for k, imp in enumerate(sim.impacts):
        m = pos[id(imp)]
        prev = ev[m - 1]["kind"] if m > 0 else "none"
        nxt = ev[m + 1]["kind"] if m + 1 < len(ev) else "none"
        lab = []
        if prev == "launch":
            lab.append("relaunch")
        if imp["same_arm"] and prev == "impact":
            lab.append("same_arm")
        if nxt == "lost":
            lab.append("drop")
        rows.append(
            {
                "previous_event": {"impact": "arm", "frame": "frame", "launch": "frame"}.get(prev, "") if k > 0 else "",
                "abnormal": ";".join(lab),
            }
        )
    df = pd.DataFrame(rows)
    for c in ("flight_time_s", "arm_velocity_impact_dps", "eyes_closed_frac"):
        df[c] = cyc[c].to_numpy()
    return df


@pytest.mark.parametrize("tempo,vision,seed", [(400, True, 1), (600, False, 2), (1000, False, 3), (800, True, 4)])
def test_ideal_analyst_reproduces_truth_selection(tempo, vision, seed):
    subj = SubjectParams(lapse_rate_vision=0.08, lapse_rate_novision=0.08)
    sim = simulate_recording(Apparatus(), subj, tempo, vision, 60.0, np.random.default_rng(seed))
    cyc = cycles_table(sim, dict(subject="01", session="1", run=1, tempo_ms=tempo, vision=vision))
    sel = select_cycles(_ideal_analyst_table(sim, cyc), tempo, vision)
    assert cyc["selected"].sum() > 2
    np.testing.assert_array_equal(sel["selected"].to_numpy(), cyc["selected"].to_numpy())


def test_truth_exclusion_reasons_are_physical():
    sim = simulate_recording(
        Apparatus(), SubjectParams(lapse_rate_vision=0.1), 600, True, 60.0, np.random.default_rng(7)
    )
    cyc = cycles_table(sim, dict(subject="01", session="1", run=1, tempo_ms=600, vision=True))
    allowed = {
        "",
        "no_previous_impact",
        "drop",
        "relaunch",
        "previous_not_arm",
        "same_arm",
        "weak_stroke",
        "flight_time",
        "short_run",
        "run_start",
        "run_end",
    }
    assert set(cyc["exclusion_reason"]) <= allowed
    s = cyc[cyc["steady_state"]]
    assert ((s.flight_time_s - 0.6).abs() <= 0.4 * 0.6).all()
    assert (s.arm_velocity_impact_dps >= 0.5 * cyc.arm_velocity_impact_dps.median()).all()
    # a planned lapse (recorded at the impact where the next stroke was planned)
    # that left a physically normal stroke is a normal, steady impact
    lapse = np.flatnonzero([bool(i.get("lapse")) for i in sim.impacts])
    nxt = lapse[lapse + 1 < len(cyc)] + 1
    assert nxt.size and cyc["steady_state"].to_numpy()[nxt].any()


@pytest.mark.parametrize("tempo_ms,vision", [(400.0, True), (1000.0, False)])
def test_counterfactual_scanning_first_near_the_contact_is_the_whole_scan(tempo_ms, vision, monkeypatch):
    """The energy-loop counterfactual scans first up to a tenth of a flight past the real
    contact; on every impact of a recording it gives the whole scan's arm speeds bit for bit
    (the same NaNs: the perturbed puck meeting the other arm or nothing)."""
    import juggle.synthetic.truth as truth
    from juggle.synthetic.physics import Wiper

    sim = simulate_recording(Apparatus(), SubjectParams(), tempo_ms, vision, 25.0, np.random.default_rng(9))
    wiper = Wiper(sim.app, scan_dt=1e-3, scan_chunk_s=1.0)
    fast = [truth._perturbed_arm_speed(sim, wiper, k, r) for k in range(2, len(sim.impacts)) for r in (0.01, -0.01)]
    full_scan = Wiper.next_event

    def next_event(self, *a, scan_first_s=None, **kw):
        return full_scan(self, *a, **kw)

    monkeypatch.setattr(Wiper, "next_event", next_event)
    full = [truth._perturbed_arm_speed(sim, wiper, k, r) for k in range(2, len(sim.impacts)) for r in (0.01, -0.01)]
    fast, full = np.array(fast), np.array(full)
    assert len(full) > 30 and np.isfinite(full).mean() > 0.5
    np.testing.assert_array_equal(fast, full)  # the same floats, NaN where NaN
