"""Each job of ``Controller.plan`` (aim, timing, learning, flight-time loop, energy loop, lapses)
on a constructed case, and the [controller] table of defaults.toml against ControllerParams."""

import dataclasses
import math
import tomllib

import numpy as np
import pytest
from juggle.synthetic import config as cfgmod
from juggle.synthetic.controller import (
    Controller,
    ControllerParams,
    error_dependent_fraction,
    preferred_distance,
    steady_state,
)
from juggle.synthetic.physics import Apparatus
from juggle.synthetic.subject import SubjectParams

T_MS = 600.0
QUIET = dict(
    timing_noise_novision_s=0.0,
    timing_noise_vision_s=0.0,
    motor_noise=0.0,
    motor_noise_novision=0.0,
    energy_noise_vision=0.0,
    energy_noise_novision=0.0,
    aim_noise_deg=0.0,
    lapse_rate_vision=0.0,
    lapse_rate_novision=0.0,
)


def _ctl(vision=True, params=None, eyes_open=None, app=None, **kw):
    app = Apparatus() if app is None else app
    subj = SubjectParams(**{**QUIET, **kw})
    prm = ControllerParams.defaults() if params is None else params
    ss = steady_state(app, preferred_distance(subj.r_star_m, T_MS / 1000, vision, prm), T_MS / 1000)
    beeps = np.arange(0.1, 30.0, T_MS / 1000)
    eo = eyes_open if eyes_open is not None else ([(0.0, 30.0)] if vision else [])
    w = subj.sustained_weight(T_MS, vision)
    return Controller(app, subj, ss, vision, w, beeps, eo, np.random.default_rng(0), params=params), ss


def test_controller_table_and_params_have_the_same_keys():
    with open(cfgmod.DEFAULTS_PATH, "rb") as fh:
        table = tomllib.load(fh)["controller"]
    assert set(table) == {f.name for f in dataclasses.fields(ControllerParams)}
    prm = ControllerParams.defaults()
    assert prm.lapse_kinds == ("mistimed", "weak", "frozen") and sum(prm.lapse_probabilities) == pytest.approx(1.0)


def test_controller_params_reject_unknown_and_missing_keys():
    d = cfgmod.load_defaults()["controller"]
    with pytest.raises(ValueError, match="unknown keys \\['bogus'\\]"):
        ControllerParams.from_dict({**d, "bogus": 1})
    with pytest.raises(ValueError, match="missing keys \\['aim_limit_deg'\\]"):
        ControllerParams.from_dict({k: v for k, v in d.items() if k != "aim_limit_deg"})
    with pytest.raises(ValueError, match="unknown key controller.bogus"):
        cfgmod.merge(cfgmod.load_defaults(), {"controller": {"bogus": 1}})


def test_eyes_open_during_a_flight_uses_the_window_and_fraction():
    # eyes open only during the second half of the first half-tempo window
    c, ss = _ctl(eyes_open=[(0.2, 0.3)])  # window [0, 0.3): open 1/3 of it
    assert not c._eyes_open_during(0.0)
    wide = dataclasses.replace(ControllerParams.defaults(), vision_open_frac=0.3)
    c2, _ = _ctl(eyes_open=[(0.2, 0.3)], params=wide)
    assert c2._eyes_open_during(0.0)


def test_aim_is_clipped_to_the_limit_around_the_steady_angle():
    prm = dataclasses.replace(ControllerParams.defaults(), aim_limit_deg=0.5)
    c, ss = _ctl(params=prm, aim_gain=1.0)
    p, v = ss.point("left"), ss.out_velocity("left") * 1.15  # too fast: the deadbeat aim moves far
    _, mu_free, _, _, _ = _ctl(aim_gain=1.0)[0]._plan_aim(p, v, "right", True, ss.tempo_s)
    _, mu_imp, _, bias, tau = c._plan_aim(p, v, "right", True, ss.tempo_s)
    mu_s = ss.arm_angle("right")
    assert abs(mu_free - mu_s) > math.radians(0.5)  # the limit matters here
    assert abs(mu_imp - mu_s) == pytest.approx(math.radians(0.5), rel=1e-12)
    assert bias == 0.0 and tau > 0


def test_timing_follows_the_rhythm_only_in_the_sensorless_mode():
    c, ss = _ctl(vision=False, rhythm_weight_novision=1.0, switch_tempo_ms=5000.0)
    t_now, tau = 1.0, 0.5
    assert c._plan_timing(t_now, tau, False, rhythm=False) == pytest.approx(t_now + tau)
    t_rh = t_now + c.T - c.subj.metronome_gain * c._phase_error(t_now)
    assert c._plan_timing(t_now, tau, False, rhythm=True) == pytest.approx(
        t_now + tau + c.rhythm_w * (t_rh - t_now - tau)
    )


def test_learning_moves_the_steady_speed_towards_the_clipped_target():
    c, ss = _ctl()
    rate = min(c.T / c.subj.steady_learn_tau_s, 1.0)
    c._learn_steady_speed(plan=(0.0, 0.0, 0.0), V_d=10.0 * ss.mu_dot, vis=True)  # clipped to 2.0
    assert c.base_scale == pytest.approx(1.0 + rate * (2.0 - 1.0))
    c.base_scale = 1.39
    c._learn_steady_speed(plan=(0.0, 0.0, 0.0), V_d=2.0 * ss.mu_dot, vis=True)
    assert c.base_scale == 1.4  # base_scale_range
    before = c.base_scale
    c._learn_steady_speed(plan=None, V_d=0.0, vis=True)  # no plan: nothing learned
    assert c.base_scale == before


def test_flight_time_loop_speeds_up_after_a_short_eyes_closed_flight_only():
    c, ss = _ctl(vision=False, timing_adapt_gain=0.05, aperture_adapt_gain=0.01)
    c._adapt_to_flight_times(0.0, "left", vis=False)  # first impact: nothing to compare
    assert c.timing_bias == 0.0 and c.closed_last
    c._adapt_to_flight_times(c.T * 0.9, "right", vis=True)  # a short flight flown eyes closed
    assert c.timing_bias == pytest.approx(0.05 * abs(c.S_t) * 0.1 * c.T)
    assert c.aim_bias == pytest.approx(0.01 * 0.1)
    b = c.timing_bias
    c._adapt_to_flight_times(c.T * 1.7, "left", vis=True)  # flown with the eyes open: not used
    assert c.timing_bias == b
    c._adapt_to_flight_times(c.T * 1.7 + 2 * c.T, "right", vis=True)  # off by > 40 %: ignored
    assert c.timing_bias == b


def test_energy_loop_applies_the_subjects_gain_around_the_steady_speed():
    c, ss = _ctl()
    E = ss.energy
    assert c._energy_loop(E, E, ss.mu_dot, "right", rhythm=False) == pytest.approx(ss.mu_dot)
    more = c._energy_loop(E, 1.05 * E, ss.mu_dot, "right", rhythm=False)
    assert more < ss.mu_dot  # more energy estimated: a slower arm (G < 0)


def test_error_dependent_fraction_rises_from_kappa_towards_one():
    assert error_dependent_fraction(0.3, 0.5, 0.0) == 0.3  # off
    assert error_dependent_fraction(0.3, 0.2, 0.2) == pytest.approx(0.65)  # halfway at the scale
    assert error_dependent_fraction(0.3, -0.2, 0.2) == error_dependent_fraction(0.3, 0.2, 0.2)
    f = [error_dependent_fraction(0.3, d, 0.2, 2.0) for d in (0.0, 0.05, 0.1, 0.4, 2.0)]
    assert f[0] == pytest.approx(0.3) and all(np.diff(f) > 0) and 0.98 < f[-1] < 1.0
    # a steeper rise: less at half the scale, more at twice it
    assert error_dependent_fraction(0.3, 0.1, 0.2, 4.0) < error_dependent_fraction(0.3, 0.1, 0.2, 2.0)
    assert error_dependent_fraction(0.3, 0.4, 0.2, 4.0) > error_dependent_fraction(0.3, 0.4, 0.2, 2.0)


@pytest.mark.parametrize("d", [0.03, 0.1, 0.25])
def test_eyes_closed_energy_loop_corrects_large_errors_more(d):
    """With ``energy_gain_error_scale_novision`` the eyes-closed correction of an estimated energy
    error d is the linear loop's times error_dependent_fraction(kappa, d) / kappa; with vision,
    or with the scale at 0, it is the linear loop's."""
    on = dataclasses.replace(ControllerParams.defaults(), energy_gain_error_scale_novision=0.1)
    kw = dict(speed_correction_limit_novision=10.0)  # no saturation here
    c0, ss = _ctl(vision=False, **kw)
    c1, _ = _ctl(vision=False, params=on, **kw)
    E = ss.energy
    dev0 = c0._energy_loop(E, (1 + d) * E, ss.mu_dot, "right", rhythm=False) - ss.mu_dot
    dev1 = c1._energy_loop(E, (1 + d) * E, ss.mu_dot, "right", rhythm=False) - ss.mu_dot
    kappa = min(max(c0.subj.gain_novision / c0.S_db, 0.0), 1.0)
    assert 0.0 < kappa < 1.0 and dev0 < 0.0
    assert dev1 / dev0 == pytest.approx(error_dependent_fraction(kappa, d, 0.1) / kappa, rel=1e-9)
    assert dev1 / dev0 > 1.0
    v0, _ = _ctl(vision=True)
    v1, _ = _ctl(vision=True, params=on)
    assert v1._energy_loop(E, (1 + d) * E, ss.mu_dot, "right", rhythm=False) == v0._energy_loop(
        E, (1 + d) * E, ss.mu_dot, "right", rhythm=False
    )


def test_eyes_closed_lever_arm_keeps_the_steady_speed_at_the_contact():
    """With ``lever_arm_novision`` = 1 a contact planned 20 % further up the arm than the steady one
    lowers the eyes-closed steady angular speed by 1/1.2 (the speed at the contact kept), around
    which the energy loop then applies its fraction kappa; at 0, or with vision, nothing changes."""
    on = dataclasses.replace(ControllerParams.defaults(), lever_arm_novision=1.0)
    kw = dict(speed_correction_limit_novision=10.0)
    c0, ss = _ctl(vision=False, **kw)
    c1, _ = _ctl(vision=False, params=on, **kw)
    E, V_d = ss.energy, ss.mu_dot
    for c in (c0, c1):
        c.s_plan = 1.2 * ss.s_contact
    kappa = min(max(c1.subj.gain_novision / c1.S_db, 0.0), 1.0)
    base = ss.mu_dot / 1.2
    assert c0._energy_loop(E, E, V_d, "right", rhythm=False) == pytest.approx(ss.mu_dot, rel=1e-12)
    assert c1._energy_loop(E, E, V_d, "right", rhythm=False) == pytest.approx(base + kappa * (V_d - base), rel=1e-12)
    # with a dead zone of 0.1 (ln units) only the part of ln(1.2) beyond it scales the speed
    dz = dataclasses.replace(on, lever_arm_deadzone_novision=0.1)
    c2, _ = _ctl(vision=False, params=dz, **kw)
    c2.s_plan = 1.2 * ss.s_contact
    base2 = ss.mu_dot * math.exp(-(math.log(1.2) - 0.1))
    assert c2._energy_loop(E, E, V_d, "right", rhythm=False) == pytest.approx(base2 + kappa * (V_d - base2), rel=1e-12)
    c2.s_plan = 1.05 * ss.s_contact  # inside the dead zone: unchanged
    assert c2._energy_loop(E, E, V_d, "right", rhythm=False) == pytest.approx(ss.mu_dot, rel=1e-12)
    v1, ssv = _ctl(vision=True, params=on)  # with vision the subject's own orbit (its impact distance)
    v1.s_plan = 1.2 * ssv.s_contact
    assert v1._energy_loop(ssv.energy, ssv.energy, ssv.mu_dot, "right", rhythm=False) == pytest.approx(
        ssv.mu_dot, rel=1e-12
    )
    d = {f.name: getattr(on, f.name) for f in dataclasses.fields(ControllerParams)}
    for key in (
        "lever_arm_novision",
        "lever_arm_deadzone_novision",
        "aim_noise_factor_novision",
        "energy_linearisation_min_speed_frac",
        "deadbeat_min_contact_frac",
    ):
        with pytest.raises(ValueError, match=key):
            ControllerParams.from_dict({**d, key: -0.5})


def test_eyes_closed_aperture_proportional_terms():
    """Eyes closed, the aperture's proportional terms widen the planned arm angle by gain x error
    degrees (reference table: k_aperture = 1): a flight heard 10 % short with
    ``aperture_flight_gain_novision`` = 10 widens it by 1°, an energy estimate 20 % high with
    ``aperture_energy_gain_novision`` = 5 by another 1°; with the gains at 0, or with vision,
    nothing changes. The heard error is that of the impact-timing loop's flights only."""
    on = dataclasses.replace(
        ControllerParams.defaults(), aperture_flight_gain_novision=10.0, aperture_energy_gain_novision=5.0
    )
    c0, ss = _ctl(vision=False)
    c1, _ = _ctl(vision=False, params=on)
    assert c1.k_aperture == 1.0
    p, v = ss.point("left"), ss.out_velocity("left")
    mu_s = ss.arm_angle("right")
    for c in (c0, c1):
        c.heard_flight_err, c.energy_err = 0.1, 0.2
    mu0 = c0._plan_aim(p, v, "right", False, ss.tempo_s)[1]
    mu1 = c1._plan_aim(p, v, "right", False, ss.tempo_s)[1]
    assert (mu1 - mu0) * math.copysign(1.0, mu_s) == pytest.approx(math.radians(2.0), rel=1e-9)
    c1.energy_err = 0.0
    mu2 = c1._plan_aim(p, v, "right", False, ss.tempo_s)[1]
    assert (mu2 - mu0) * math.copysign(1.0, mu_s) == pytest.approx(math.radians(1.0), rel=1e-9)
    v1, _ = _ctl(vision=True, params=on)
    v0, _ = _ctl(vision=True)
    v1.heard_flight_err, v1.energy_err = 0.1, 0.2
    assert v1._plan_aim(p, v, "right", True, ss.tempo_s)[1] == v0._plan_aim(p, v, "right", True, ss.tempo_s)[1]
    # the heard error: a flight 0.1 dt* short after an eyes-closed flight from an impact; none after
    # a launch, after a seen flight, or off by more than the loop's tolerance
    T = ss.tempo_s
    c1.last_t, c1.closed_last = 1.0, True
    assert c1._heard_flight_error(1.0 + 0.9 * T, "left") == pytest.approx(0.1, rel=1e-9)
    assert c1._heard_flight_error(1.0 + 0.9 * T, None) == 0.0
    assert c1._heard_flight_error(1.0 + (1 + c1.prm.timing_flight_tol_frac + 0.01) * T, "left") == 0.0
    c1.closed_last = False
    assert c1._heard_flight_error(1.0 + 0.9 * T, "left") == 0.0


def test_energy_estimate_error_acts_through_a_bounded_sensitivity():
    """The estimate's error moves the deadbeat speed by dV/dE ∝ 1 / (incoming speed at the steady
    impact point): for a puck whose energy is below that point's potential energy the incoming
    speed is 0 and, at ``energy_linearisation_min_speed_frac`` = 0, an error of 10 % (the
    with-vision estimate's SD) asks for tens of times the steady speed; with the floor at
    0.5 x |v*| the same error moves the speed by a few % of it, and a puck on the orbit is not
    affected."""
    kw = dict(speed_correction_limit_novision=10.0)
    c0, ss = _ctl(vision=True, **kw)
    floor = dataclasses.replace(ControllerParams.defaults(), energy_linearisation_min_speed_frac=0.5)
    c1, _ = _ctl(vision=True, params=floor, **kw)
    E_low = 0.9 * c0.g * ss.point("right")[1]  # below the steady impact point's potential energy
    kappa = min(max(c0.subj.gain_vision / c0.S_kappa, 0.0), 1.0)
    dev0 = c0._energy_loop(E_low, 1.1 * E_low, ss.mu_dot, "right", rhythm=False) - ss.mu_dot
    dev1 = c1._energy_loop(E_low, 1.1 * E_low, ss.mu_dot, "right", rhythm=False) - ss.mu_dot
    assert abs(dev0) > 10 * ss.mu_dot
    expected = -kappa * ss.e / ((1 + ss.e) * ss.s_contact * 0.5 * ss.speed) * 0.1 * E_low
    assert dev1 == pytest.approx(expected, rel=1e-9) and abs(dev1) < 0.1 * ss.mu_dot
    E = ss.energy
    assert c1._energy_loop(E, 1.01 * E, ss.mu_dot, "right", rhythm=False) == pytest.approx(
        c0._energy_loop(E, 1.01 * E, ss.mu_dot, "right", rhythm=False), rel=1e-12
    )


def test_deadbeat_plan_is_not_used_for_a_contact_near_the_pivot():
    """A puck launched from the steady point at half the steady speed would meet the other arm at
    0.14 s*, where the deadbeat plan asks for more than 5 x the steady angular speed: below
    ``deadbeat_min_contact_frac`` (0.2) x s* it is not used and the subject plans the steady
    impact (speed mu_dot*); at 0.6 x the speed (contact 0.32 s*) it is used, and with the guard
    at 0 it is used at both."""
    off = dataclasses.replace(ControllerParams.defaults(), deadbeat_min_contact_frac=0.0)
    c1, ss = _ctl(vision=True)
    c0, _ = _ctl(vision=True, params=off)
    assert c1.prm.deadbeat_min_contact_frac == 0.2
    p, v = ss.point("left"), ss.out_velocity("left")
    slow = c0._aim(p, 0.5 * v, "right", ss.tempo_s)
    assert slow is not None and slow[1] > 5 * ss.mu_dot
    assert c1._aim(p, 0.5 * v, "right", ss.tempo_s) is None
    assert c1._aim(p, 0.6 * v, "right", ss.tempo_s) == c0._aim(p, 0.6 * v, "right", ss.tempo_s)
    plan, _, V_d, _, _ = c1._plan_aim(p, 0.5 * v, "right", True, ss.tempo_s)
    assert plan is None and V_d == ss.mu_dot


def _deadbeat_miss(c, ss, p, v):
    """Distance (m) from the opposite steady impact point of a puck sent by the deadbeat plan
    of ``c`` for the incoming (p, v), with the table's own impact law (physics.Wiper), t_des = dt*
    after the impact."""
    from juggle.synthetic.physics import FixedArm, Wiper, arm_frame, arm_point_velocity, newton_impact

    mu, V, tau = c._aim(p, v, "right", ss.tempo_s)
    app = c.app
    ev = Wiper(app).next_event(0.0, p, v, {"left": FixedArm(ss.arm_angle("left")), "right": FixedArm(mu)}, t_max=3.0)
    assert ev.kind == "impact" and ev.side == "right" and ev.t == pytest.approx(tau, abs=5e-3)
    u, n = arm_frame(mu, "right")
    sv = arm_point_velocity(ev.p - app.radius * n, app.pivot("right"), V)  # pushing: mu_dot = V on the right (PUSH)
    vp = newton_impact(ev.v_minus, n, sv, app.restitution, app.tangential_restitution)
    T = ss.tempo_s
    q = ev.p + vp * T - np.array([0.0, 0.5 * app.g_eff * T * T])
    return float(np.linalg.norm(q - ss.point("left")))


def test_deadbeat_plan_with_the_tables_tangential_restitution():
    """With friction at the arm (tangential restitution 0.6), the deadbeat plan that knows it
    turns a perturbed puck back through the opposite steady impact point one tempo later; the
    plan of eq. 5.2's frictionless contact misses it by centimetres; on a frictionless table the
    two plans are the same."""
    fric = Apparatus(tangential_restitution=0.6)
    naive = dataclasses.replace(ControllerParams.defaults(), tangential_restitution_known=False)
    c_k, ss = _ctl(vision=True, app=fric)
    c_n, _ = _ctl(vision=True, app=fric, params=naive)
    assert c_k.e_t == 0.6 and c_n.e_t == 1.0
    p = ss.point("left")
    for turn, scale in ((0.1, 1.0), (-0.1, 1.05)):  # the steady launch turned by ~6 deg, 0-5 % fast
        v = ss.out_velocity("left") @ np.array([[1.0, turn], [-turn, 1.0]]) * scale
        assert _deadbeat_miss(c_k, ss, p, v) < 2e-3  # the plan iterates its contact 4 times
        assert _deadbeat_miss(c_n, ss, p, v) > 0.01
    c_f, _ = _ctl(vision=True)
    c_fn, _ = _ctl(vision=True, params=naive)
    assert c_f._aim(p, v, "right", ss.tempo_s) == c_fn._aim(p, v, "right", ss.tempo_s)
    assert _deadbeat_miss(c_f, ss, p, v) < 2e-3


def test_error_dependent_gain_parameters_are_checked():
    d = {f.name: getattr(ControllerParams.defaults(), f.name) for f in dataclasses.fields(ControllerParams)}
    with pytest.raises(ValueError, match="energy_gain_error_scale_novision"):
        ControllerParams.from_dict({**d, "energy_gain_error_scale_novision": -0.1})
    with pytest.raises(ValueError, match="energy_gain_error_power"):
        ControllerParams.from_dict({**d, "energy_gain_error_power": 0.0})


def test_lapses_draw_the_configured_kinds_and_ranges():
    prm = dataclasses.replace(
        ControllerParams.defaults(), lapse_probabilities=(1.0, 0.0, 0.0), lapse_mistime_s=(0.2, 0.2)
    )
    c, ss = _ctl(params=prm, lapse_rate_vision=1.0)
    lapse, t_u, V = c._lapse(1.0, 3.0)
    assert lapse == "mistimed" and abs(t_u - 1.0) == pytest.approx(0.2) and V == 3.0
    prm = dataclasses.replace(prm, lapse_probabilities=(0.0, 1.0, 0.0), lapse_weak_factor=(0.25, 0.25))
    c, ss = _ctl(params=prm, lapse_rate_vision=1.0)
    assert c._lapse(1.0, 3.0) == ("weak", 1.0, 0.75)
    c, ss = _ctl(lapse_rate_vision=0.0)
    assert c._lapse(1.0, 3.0) == ("", 1.0, 3.0)


@pytest.mark.parametrize("tempo_ms", [400.0, 1000.0])
def test_with_vision_energy_loop_answers_an_orbit_energy_error_with_the_subjects_gain(tempo_ms):
    """With vision kappa = G / S takes S along the family of period-one orbits: a puck on the steady
    orbit scaled to 1.02 E* (positions x 1.02, velocities x sqrt(1.02), as an energy error comes: a
    puck with more energy meets the arm further up) and one at 0.98 E* get arm speeds 0.04 G mu_dot*
    apart at every tempo. With S of the puck's speed at the steady point
    (``orbit_sensitivity_vision`` false, as eyes closed) the answer is 0.56-0.68 G on this table,
    by tempo."""
    app = Apparatus()
    subj = SubjectParams(**QUIET)
    T = tempo_ms / 1000
    ss = steady_state(app, preferred_distance(subj.r_star_m, T, True, ControllerParams.defaults()), T)
    speed_s = dataclasses.replace(ControllerParams.defaults(), orbit_sensitivity_vision=False)
    answers = {}
    for name, prm in (("orbit", None), ("speed", speed_s)):
        c = Controller(
            app, subj, ss, True, 0.0, np.arange(0.1, 30, T), [(0.0, 30.0)], np.random.default_rng(0), params=prm
        )
        V = []
        for k in (1.02, 0.98):
            p, v = ss.point("left") * k, ss.out_velocity("left") * math.sqrt(k)
            E = c.g * p[1] + 0.5 * float(v @ v)
            V.append(c._energy_loop(E, E, c._aim(p, v, "right", T)[1], "right", rhythm=False))
        answers[name] = (V[0] - V[1]) / ss.mu_dot / 0.04
        assert c.S_kappa == (c.S_orbit if name == "orbit" else c.S_db)
    assert answers["orbit"] == pytest.approx(subj.gain_vision, rel=1e-9)
    assert 0.5 < answers["speed"] / subj.gain_vision < 0.75


def test_eyes_closed_energy_loop_keeps_the_speed_sensitivity():
    """Eyes closed kappa = G / S keeps S of the puck's speed at the steady impact point."""
    c, _ = _ctl(vision=False)
    assert c.S_kappa == c.S_db and c.S_orbit != c.S_db
