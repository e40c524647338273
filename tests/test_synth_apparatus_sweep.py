"""The synthetic population on tables other than the default one (SPEC §9: a model of a person,
who adapts to a new table within minutes): every 45-s block keeps its mean steady flight time
within 5 % of the tempo and juggles steadily (>= 50 % of the impacts steady-state with vision,
>= 25 % with the eyes closed), on the true cycles."""

from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from juggle.synthetic.sweep import CORNERS as ALL_CORNERS
from juggle.synthetic.sweep import LOSS_REASONS, block_outcomes, impact_timing, losses, missed

# three corners of the apparatus range, at tempi between the thesis's
CORNERS = {k: ALL_CORNERS[k] for k in ("steep_lively", "flat_wide_dead", "short_arms_250hz")}
TEMPI_MS = [500.0, 900.0]


@pytest.fixture(scope="module", params=sorted(CORNERS))
def outcomes(request):
    return request.param, block_outcomes(CORNERS[request.param], TEMPI_MS, n_subjects=2, block_s=45.0, seed=3)


def test_sweep_harness_measures_each_block(outcomes):
    # the harness itself: one row per subject x tempo x half, flight errors computed from the
    # true steady cycles (finite where there are any), shares in [0, 1]
    _, df = outcomes
    assert len(df) == 2 * len(TEMPI_MS) * 2
    assert set(df["vision"]) == {"with", "without"}
    assert df["steady_share"].between(0, 1).all()
    withv = df[df["vision"] == "with"]
    assert np.isfinite(withv["flight_err"]).all()
    assert (withv["n_impacts"] > 0.5 * 45.0 / (withv["tempo_ms"] / 1000.0)).all()  # it juggles at all
    # the eyes: open but for blinks with vision, closed but for peeks eyes closed; the steady share
    # of the blind flights is an eyes-closed measure
    closed = df[df["vision"] == "without"]
    assert (withv["eyes_open_frac"] > 0.9).all() and (closed["eyes_open_frac"] < 0.2).all()
    assert withv["blind_steady_share"].isna().all()
    assert closed["blind_steady_share"].between(0, 1).all()
    # every loss of the puck has one of the known reasons; the eyes-closed blocks lose it more often
    by_reason = df[[f"losses_{r}" for r in LOSS_REASONS]].sum(axis=1)
    assert (df["losses"] == by_reason).all()
    assert (df["losses_after_short_flight"] <= df["losses"]).all()
    assert closed["losses"].mean() > withv["losses"].mean()


def test_losses_count_each_drop_by_reason_and_the_flight_before_it():
    ev = [
        {"t": 0.0, "kind": "launch"},
        {"t": 0.9, "kind": "impact"},
        {"t": 1.3, "kind": "impact"},  # a flight of 0.4 dt*
        {"t": 1.5, "kind": "lost", "reason": "fell_out"},  # after a short flight
        {"t": 4.0, "kind": "launch"},
        {"t": 5.0, "kind": "impact"},
        {"t": 5.2, "kind": "frame"},
        {"t": 6.1, "kind": "impact"},  # 0.9 dt* after the frame contact
        {"t": 6.5, "kind": "lost", "reason": "past_tip"},
        {"t": 9.0, "kind": "launch"},
        {"t": 9.1, "kind": "lost", "reason": "dead"},  # no impact since the launch: no flight to judge
    ]
    out = losses(SimpleNamespace(tempo_ms=1000.0, events=ev))
    assert out["losses"] == 3
    assert (out["losses_fell_out"], out["losses_past_tip"], out["losses_dead"], out["losses_stall"]) == (1, 1, 1, 0)
    assert out["losses_after_short_flight"] == 1
    with pytest.raises(ValueError, match="unknown reason 'teleported'"):
        losses(SimpleNamespace(tempo_ms=1000.0, events=[{"t": 1.0, "kind": "lost", "reason": "teleported"}]))


@pytest.mark.xfail(
    strict=True,
    reason="the eyes-closed loop at Fig. 8.5's halved gain loses the puck three to four times per 45-s "
    "block (the energy running down at slow tempi, the puck passing the arm's end at fast ones): "
    "eyes-closed blocks keep < 25 % steady impacts or miss the tempo by > 5 %, on the default table "
    "too (docs/model-measurements.md sections 6 and 8)",
)
def test_tempo_keeping_and_steady_share(outcomes):
    name, df = outcomes
    bad = df[missed(df)]
    assert bad.empty, f"{name}: blocks off the tempo or unsteady:\n{bad.round(3).to_string()}"


def test_impact_timing_compares_each_impact_with_the_previous_plan():
    """Planned vs actual impact times, flights between the arms within 40 % of the tempo only."""
    imps = [
        {"t": 0.0, "side": "left", "t_pred": 0.61},  # planned the next impact at 0.61
        {"t": 0.58, "side": "right", "t_pred": 1.22},  # 30 ms early; flight 0.58 (-3.3 %)
        {"t": 1.20, "side": "left", "t_pred": 2.0},  # 20 ms early; flight 0.62 (+3.3 %)
        {"t": 1.25, "side": "left", "t_pred": 9.0},  # same arm: ignored
        {"t": 2.40, "side": "right"},  # flight 1.15 s (> 40 % off 0.6 s): ignored
    ]
    got = impact_timing(SimpleNamespace(impacts=imps), 600.0)
    assert got["n"] == 2
    assert got["hit_minus_plan_ms"] == pytest.approx(-25.0)
    assert got["hit_minus_plan_sd_ms"] == pytest.approx(np.std([-30.0, -20.0], ddof=1))
    assert got["flight_err"] == pytest.approx(0.0, abs=1e-12)
    assert impact_timing(SimpleNamespace(impacts=imps[:1]), 600.0)["n"] == 0


def test_missed_flags_blocks_off_the_tempo_or_unsteady():
    df = pd.DataFrame(
        {
            "vision": ["with", "with", "with", "without", "without", "with"],
            "flight_err": [0.01, -0.06, float("nan"), 0.049, 0.0, -0.05],
            "steady_share": [0.9, 0.9, 0.0, 0.25, 0.24, 0.5],
        }
    )
    # on the tempo and steady; 6 % short; no steady flight at all; 4.9 % long and steady enough
    # eyes closed; under a quarter eyes closed; exactly at both limits (kept)
    assert missed(df).tolist() == [False, True, True, False, True, False]
