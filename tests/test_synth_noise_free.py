"""The planner's own stability, without noise: with every noise inside a block switched off
(``benchmarks/candidates/noise_free.toml``: the restitution spread, the subjects' estimate, timing,
motor and aiming noises, lapses), each block still starts from a perturbed throw, and a subject
that juggles the orbit must come back to it -- on every corner of the apparatus range. A planner
that is unstable without noise cannot be made steady by any choice of the noise levels
(docs/model-measurements.md, "The planner without noise")."""

import tomllib
from pathlib import Path

import pytest
from juggle.synthetic.sweep import CORNERS, FLIGHT_TOL, block_outcomes

ROOT = Path(__file__).resolve().parents[1]
TEMPI_MS = [500.0, 900.0]
# the sweep's flight-time target (on a new table the first block includes learning its e and g_eff), and
# at least 80 % of the impacts steady-state (the rest: the throw's transient)
MIN_STEADY = 0.8


@pytest.fixture(scope="module")
def noise_free():
    with open(ROOT / "benchmarks" / "candidates" / "noise_free.toml", "rb") as fh:
        over = tomllib.load(fh)
    # the planner and protocol of the defaults: the candidate also switches the near-pivot guard
    # and the familiarisation before a session off, as docs/model-measurements.md section 10 was measured
    over["controller"].pop("deadbeat_min_contact_frac")
    over["controller"].pop("familiarisation_s")  # and sessions that start from the prior
    return over


@pytest.fixture(scope="module", params=sorted(CORNERS))
def outcomes(request, noise_free):
    df = block_outcomes(CORNERS[request.param], TEMPI_MS, n_subjects=2, block_s=45.0, seed=3, overrides=noise_free)
    return request.param, df


def _bad(df):
    return df[~(df["flight_err"].abs() <= FLIGHT_TOL) | (df["steady_share"] < MIN_STEADY)]


def test_noise_free_candidate_switches_every_in_block_noise_off(noise_free):
    # the candidate is what the docstring says: every noise of the subjects and of the table at 0
    pop = noise_free["population"]
    for key in (
        "energy_noise_vision",
        "energy_noise_novision",
        "timing_noise_vision_s",
        "timing_noise_novision_s",
        "motor_noise",
        "motor_noise_novision",
        "aim_noise_deg",
        "lapse_rate_vision",
        "lapse_rate_novision",
    ):
        assert pop[key] == {"dist": "const", "value": 0.0}, key
    assert noise_free["physics"]["restitution_sd"] == 0.0
    assert noise_free["controller"]["ready_noise_deg"] == 0.0


def test_with_vision_the_noise_free_subject_returns_to_the_orbit_on_every_corner(outcomes):
    name, df = outcomes
    bad = _bad(df[df["vision"] == "with"])
    assert bad.empty, f"{name}: noise-free with-vision blocks off the orbit:\n{bad.round(3).to_string()}"


def test_eyes_closed_at_a_fast_tempo_the_noise_free_subject_returns_to_the_orbit(outcomes):
    name, df = outcomes
    bad = _bad(df[(df["vision"] == "without") & (df["tempo_ms"] == 500.0)])
    assert bad.empty, f"{name}: noise-free eyes-closed 500-ms blocks off the orbit:\n{bad.round(3).to_string()}"


@pytest.mark.xfail(
    strict=True,
    reason="without noise the eyes-closed loop does not hold the orbit at slow tempi: above an aperture of about "
    "45 deg it needs half the deadbeat correction or more, and the eyes-closed gain applies about a third "
    "(docs/model-measurements.md, 'The planner without noise')",
)
def test_eyes_closed_at_a_slow_tempo_the_noise_free_subject_returns_to_the_orbit(outcomes):
    name, df = outcomes
    bad = _bad(df[(df["vision"] == "without") & (df["tempo_ms"] == 900.0)])
    assert bad.empty, f"{name}: noise-free eyes-closed 900-ms blocks off the orbit:\n{bad.round(3).to_string()}"
