"""The wedge under open-loop sinusoidal actuation (synthetic.sensorless, thesis §6.5): the arms'
sinusoids, the orbit as a fixed point of the event-driven physics, and the sensorless stability
against the thesis's Proposition 3 and Fig. 6.5 (stable in a band of decelerations above 45°)."""

import math

import numpy as np
import pytest
from juggle.synthetic.controller import _gamma_stat, steady_state, steady_state_at_angle
from juggle.synthetic.physics import Apparatus
from juggle.synthetic.sensorless import holds_perturbation, open_loop_run, sinusoidal_arms

APP = Apparatus()
R_STAR = 0.56


def _ss(tempo_ms):
    return steady_state(APP, R_STAR, tempo_ms / 1000)


@pytest.mark.parametrize("k", [0.5, 2.5])
def test_arms_meet_the_orbit_with_its_speed_and_the_asked_deceleration(k):
    ss = _ss(1000)
    arms, a, phi = sinusoidal_arms(ss, k)
    g = _gamma_stat(ss)
    for side, t_hit, sign in (("left", 0.0, 1.0), ("right", ss.tempo_s, -1.0)):
        mu, mu_dot, mu_ddot = (float(x) for x in arms[side].eval(t_hit))
        assert mu == pytest.approx(sign * ss.mu, abs=1e-12)
        # pushing (the left arm's angle decreases, the right's increases), decelerating
        assert mu_dot == pytest.approx(-sign * ss.mu_dot, rel=1e-12)
        assert mu_ddot == pytest.approx(sign * k * g, rel=1e-12)
    assert math.tan(phi) == pytest.approx(k * g / (math.pi / ss.tempo_s * ss.mu_dot), rel=1e-12)
    # the period is two flights: the left arm is back at the orbit's angle 2 dt* later
    assert float(arms["left"].eval(2 * ss.tempo_s)[0]) == pytest.approx(ss.mu, abs=1e-12)


def test_a_rising_impact_is_refused():
    with pytest.raises(ValueError, match="accel_factor"):
        sinusoidal_arms(_ss(600), 0.0)


@pytest.mark.parametrize("tempo_ms", [400, 650, 1000])
def test_the_orbit_is_a_fixed_point_of_the_event_driven_physics(tempo_ms):
    """steady_state (pivots, puck radius, eq. 6.9) against the root-finding simulator: the
    unperturbed puck keeps the tempo to 1e-6 relative for 20 impacts."""
    ss = _ss(tempo_ms)
    run = open_loop_run(APP, ss, 2.5, 1.0, 20)
    assert run.end == ""
    np.testing.assert_allclose(run.flight_times_s, ss.tempo_s, rtol=1e-6)


def test_below_45_deg_a_band_of_decelerations_holds_the_orbit():
    """650 ms, theta* 35 deg: a 1 % faster or slower puck comes back over 60 impacts in a band of
    decelerations (Fig. 6.5 (a)); a rising impact is never stable (eq. 3.19)."""
    ss = _ss(650)
    assert math.degrees(ss.theta_c) < 45
    held = [k for k in (0.5, 1.0, 1.5, 2.0, 2.5, 3.0) if holds_perturbation(APP, ss, k, 0.01)]
    assert {1.5, 2.0, 2.5} <= set(held)


def test_above_45_deg_only_a_deep_deceleration_holds_the_orbit():
    """1000 ms, theta* 50 deg, where the fixed elastic wedge's orbit is exponentially unstable
    (Proposition 3): the open-loop sinusoid with the deceleration of the model's eyes-closed
    sustained mode (about half gamma_stat) loses a 1 % perturbed puck; 2.5 gamma_stat brings it
    back (the sensorless stabilisation of §6.5), but not from 8 %."""
    ss = _ss(1000)
    assert math.degrees(ss.theta_c) > 45
    shallow = open_loop_run(APP, ss, 0.5, 1.01, 60)
    assert shallow.end != "" and not shallow.holds(ss.tempo_s)
    assert holds_perturbation(APP, ss, 2.5, 0.01)
    assert not holds_perturbation(APP, ss, 2.5, 0.08)


def test_the_restitution_spread_defeats_the_open_loop_orbit():
    """With the table's per-impact spread of e (SD 0.04) the stabilised 1000-ms orbit of the
    previous test loses the puck within a 45-s block in every one of three runs, though without
    the spread it keeps it."""
    ss = _ss(1000)
    assert open_loop_run(APP, ss, 2.5, 1.0, 45).end == ""
    for i in range(3):
        run = open_loop_run(APP, ss, 2.5, 1.0, 45, restitution_sd=0.04, rng=np.random.default_rng(i))
        assert run.end != "", f"run {i} kept the puck for 45 impacts"


def _ideal(e):
    """The ideal wedge of §6.2: pivots at the origin, a 2-mm puck, long arms, a far frame."""
    return Apparatus(
        restitution=e, pivot_x_m=(0.0, 0.0), puck_diameter_m=0.002, arm_length_m=5.0,
        frame_half_width_m=9.0, frame_top_m=9.0,
    )  # fmt: skip


@pytest.mark.parametrize("theta_deg", [30.0, 45.0])
def test_on_the_ideal_wedge_with_a_lively_puck_the_band_is_the_bouncing_balls(theta_deg):
    """e = 0.9 (arm amplitudes 1-12 deg over the band): the open-loop band is the bouncing ball's
    (0, 2) gamma_stat of eq. 3.19, as the thesis finds the rotational wedge's stability region
    close to the double bouncing ball's for a lively puck (§6.5.2, Fig. 6.6)."""
    app = _ideal(0.9)
    ss = steady_state_at_angle(app, math.radians(theta_deg), 0.6)
    for k in (0.1, 1.9):
        assert holds_perturbation(app, ss, k, 0.005, 120), k
    assert not holds_perturbation(app, ss, 2.1, 0.005, 120)


def test_a_deader_puck_loses_the_band_at_a_wide_aperture():
    """55 deg on the ideal wedge: with e = 0.9 a band of decelerations holds the orbit, with
    e = 0.48 none does (§6.5.1: a lower e shrinks the stability region towards narrower wedges)."""
    grid = (1.0, 1.5, 1.9, 2.5, 3.0)
    held = {}
    for e in (0.9, 0.48):
        app = _ideal(e)
        ss = steady_state_at_angle(app, math.radians(55.0), 1.0)
        held[e] = [k for k in grid if holds_perturbation(app, ss, k, 0.005, 120)]
    assert held[0.9] and not held[0.48]
