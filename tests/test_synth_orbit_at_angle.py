"""The period-one orbit of a given flight time and impact angle (``steady_state_at_angle``), the
inverse of ``steady_state`` used to ask what the thesis's Table 8.1 implies for Table 8.3."""

import dataclasses
import math

import pytest
from juggle.synthetic.config import load_defaults
from juggle.synthetic.controller import steady_state, steady_state_at_angle
from juggle.synthetic.study import apparatus_from_config


@pytest.fixture(scope="module")
def app():
    return apparatus_from_config(load_defaults())


@pytest.mark.parametrize(("tempo_s", "theta_deg"), [(0.4, 21.6), (0.8, 42.5), (1.0, 51.5), (0.6, 60.0)])
def test_ideal_wedge_energy_is_thesis_eq_6_12(app, tempo_s, theta_deg):
    # pivots at the origin and a point puck: the thesis's wedge billiard, whose period-one orbit
    # has dt* = (2 alpha / g) sqrt(2 E* / (3 + alpha^2)), alpha = tan(theta)  (# thesis eq. 6.12)
    ideal = dataclasses.replace(app, pivot_x_m=(0.0, 0.0), puck_diameter_m=1e-9)
    th = math.radians(theta_deg)
    alpha, g = math.tan(th), ideal.g_eff
    e_612 = g * g * tempo_s * tempo_s * (3 + alpha * alpha) / (8 * alpha * alpha)
    ss = steady_state_at_angle(ideal, th, tempo_s)
    assert ss.energy == pytest.approx(e_612, rel=1e-7)
    assert math.degrees(ss.theta_c) == pytest.approx(theta_deg, abs=1e-9)
    # on the ideal wedge the puck meets the arm on its own line: the arm angle is the polar angle
    assert math.degrees(ss.mu) == pytest.approx(theta_deg, abs=1e-6)


@pytest.mark.parametrize("table", [{}, {"tilt_deg": 16.0, "pivot_x_m": (-0.07, 0.07)}, {"arm_length_m": 0.8}])
@pytest.mark.parametrize("tempo_s", [0.4, 0.65, 1.1])
def test_inverts_steady_state_on_other_tables(app, table, tempo_s):
    a = dataclasses.replace(app, **table)
    r = 0.56 * a.arm_length_m
    ss = steady_state(a, r, tempo_s)
    back = steady_state_at_angle(a, ss.theta_c, tempo_s)
    assert back.r_c == pytest.approx(r, abs=1e-9)
    assert back.energy == pytest.approx(ss.energy, rel=1e-9)


def test_pivot_offset_and_puck_radius_raise_the_energy_at_fast_tempi(app):
    # the same flight time and impact angle on the real table (pivots +-5 cm, 72-mm puck) is an
    # orbit further up the arms than on the ideal wedge, so more energy (Table 8.1 at 400 ms)
    ideal = dataclasses.replace(app, pivot_x_m=(0.0, 0.0), puck_diameter_m=1e-9)
    th = math.radians(21.6)
    assert steady_state_at_angle(app, th, 0.412).energy > 1.05 * steady_state_at_angle(ideal, th, 0.412).energy


def test_an_angle_no_orbit_reaches_is_refused(app):
    with pytest.raises(ValueError, match="no period-one orbit"):
        steady_state_at_angle(app, math.radians(89.0), 0.4)
