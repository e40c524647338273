"""Eyes-closed sensorless sustained mode (synthetic.controller, thesis §3.4,
§8.4): rhythm-timed strokes, proportional energy feedback, deeper deceleration."""

import math

import numpy as np
import pytest

from synthetic.controller import Controller, steady_state
from synthetic.physics import Apparatus
from synthetic.subject import SubjectParams

T_MS = 600.0


def _ctl(vision, rhythm=1.0, accel_ratio=1.0, seed=0, **kw):
    app = Apparatus()
    subj = SubjectParams(switch_tempo_ms=5000.0, timing_noise_novision_s=0.0, timing_noise_vision_s=0.0,
                         motor_noise=0.0, motor_noise_novision=0.0, energy_noise_vision=0.0,
                         energy_noise_novision=0.0, aim_noise_deg=0.0, lapse_rate_vision=0.0,
                         lapse_rate_novision=0.0, rhythm_weight_novision=rhythm,
                         accel_ratio_novision=accel_ratio, **kw)
    ss = steady_state(app, subj.r_star_m, T_MS / 1000)
    beeps = np.arange(0.1, 30.0, T_MS / 1000)
    w = subj.sustained_weight(T_MS, vision)
    return Controller(app, subj, ss, vision, w, beeps, [] if not vision else [(0.0, 30.0)],
                      np.random.default_rng(seed)), ss, subj


def _perturbed_state(ss, scale):
    """The steady post-impact state leaving the left arm, its speed scaled."""
    return ss.point("left"), ss.out_velocity("left") * scale


@pytest.mark.parametrize("scale", [0.9, 1.1])
def test_eyes_closed_sustained_strokes_are_timed_by_the_rhythm(scale):
    ctl, ss, subj = _ctl(vision=False)
    assert ctl.rhythm_w == pytest.approx(ctl.w) and ctl.w > 0.99
    t_now = 5.0
    p, v = _perturbed_state(ss, scale)
    info = ctl.plan(t_now, p, v, "right", "left", v_pred=v)
    # one period after the heard impact, phase-locked to the beeps (metronome gain)
    beeps = ctl.beeps
    ph = t_now - beeps[np.argmin(np.abs(beeps - t_now))]
    t_rh = t_now + ctl.T - subj.metronome_gain * ph
    # the predicted contact of the perturbed puck differs from the rhythm's time
    tau = ctl._contact_fixed(p, v, info["mu_plan"], "right")
    assert abs(t_now + tau - t_rh) > 0.01
    assert info["t_pred"] == pytest.approx(t_rh, abs=1e-9)


def test_with_vision_strokes_follow_the_predicted_puck():
    ctl, ss, _ = _ctl(vision=True)
    assert ctl.rhythm_w == 0.0
    p, v = _perturbed_state(ss, 1.1)
    info = ctl.plan(5.0, p, v, "right", "left", v_pred=v)
    tau = ctl._contact_fixed(p, v, info["mu_plan"], "right")
    assert info["t_pred"] == pytest.approx(5.0 + tau, abs=1e-9)


def test_rhythm_weight_zero_is_the_predictive_plan():
    ctl, ss, _ = _ctl(vision=False, rhythm=0.0)
    p, v = _perturbed_state(ss, 0.9)
    info = ctl.plan(5.0, p, v, "right", "left", v_pred=v)
    tau = ctl._contact_fixed(p, v, info["mu_plan"], "right")
    assert info["t_pred"] == pytest.approx(5.0 + tau, abs=1e-9)


def test_eyes_closed_energy_feedback_is_proportional_with_the_subject_gain():
    """Sensorless speed: V = base (1 + G (E_hat / E* - 1)), independent of the
    deadbeat plan (thesis eq. 7.9 with the relative gain G)."""
    out = {}
    for scale in (0.95, 1.0, 1.05):
        ctl, ss, subj = _ctl(vision=False)
        p, v = _perturbed_state(ss, scale)
        info = ctl.plan(5.0, p, v, "right", "left", v_pred=v)
        E = ctl.g * p[1] + 0.5 * float(v @ v)
        base = ss.mu_dot * info["base_scale"]   # timing offset is zero on a first impact
        out[scale] = (info["v_plan"], base * (1 + subj.gain_novision * (E / ss.energy - 1)))
    for vp, expected in out.values():
        assert vp == pytest.approx(expected, rel=1e-9)
    assert out[1.05][0] < out[1.0][0] < out[0.95][0]


def test_eyes_closed_sustained_impact_is_deeper_in_the_deceleration():
    c1, ss, _ = _ctl(vision=False, accel_ratio=1.0)
    c2, _, _ = _ctl(vision=False, accel_ratio=1.3)
    cv, _, _ = _ctl(vision=True, accel_ratio=1.3)
    e, g = ss.e, c1.g
    gam = lambda phi, c: c.omega * c.omega * c.amp_star * math.sin(phi)   # |mu''| at impact
    assert cv.phi == pytest.approx(c1.phi)
    assert c2.phi > c1.phi
    # |mu''| at impact = accel factor x gamma_stat (eq. 4.20) in mu units
    ratio = gam(c2.phi, c2) / gam(c1.phi, c1)
    assert ratio == pytest.approx(1.3, rel=1e-9)
    # bounded inside the stable range of eq. 3.19
    c3, _, subj3 = _ctl(vision=False, accel_ratio=3.0)
    g_stat = (1 + e * e) / (1 + e) ** 2 * g * math.sin(ss.mu) / ss.s_contact
    assert gam(c3.phi, c3) / g_stat < 2.0


@pytest.mark.parametrize("scale", [0.5, 0.6])
def test_eyes_closed_speed_correction_saturates(scale):
    """A far-off predicted puck: the eyes-closed plan stays within the bound
    around the steady speed; the with-vision plan does not."""
    out = {}
    for vision in (False, True):
        ctl, ss, subj = _ctl(vision=vision, rhythm=0.0, speed_correction_limit_novision=0.3)
        p, v = _perturbed_state(ss, scale)
        info = ctl.plan(5.0, p, v, "right", "left", v_pred=v)
        out[vision] = info["v_plan"] / (ss.mu_dot * info["base_scale"]) - 1
    assert abs(out[False]) == pytest.approx(0.3, rel=1e-9)
    assert abs(out[True]) > 0.3
