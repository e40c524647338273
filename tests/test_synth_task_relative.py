"""The subject on any table: task-relative controller parameters and the learning of the table's
e and g_eff (docs/model.md, sections 2a and 2b)."""

import math

import numpy as np
import pytest
from juggle.synthetic.config import load_defaults
from juggle.synthetic.controller import (
    Controller,
    ControllerParams,
    familiarised_table,
    orbit_restitution,
    preferred_distance,
    reference_apparatus,
    simulate_recording,
    steady_state,
    task_r_star,
)
from juggle.synthetic.physics import Apparatus
from juggle.synthetic.subject import SubjectParams

PRM = ControllerParams.defaults()


class _UnitNoise:
    """A stand-in generator: every standard normal draw is +1, no lapse is ever drawn."""

    def standard_normal(self, *a):
        return 1.0

    def uniform(self, *a):
        return 0.999


def _quiet(**kw):
    return SubjectParams(**{"lapse_rate_vision": 0.0, "lapse_rate_novision": 0.0, **kw})


def _gamma_stat(e, g, mu, s):
    # thesis eq. 4.20 in the arm's angular coordinate: gravity along the normal g sin(mu), at s
    return (1 + e * e) / (1 + e) ** 2 * g * math.sin(mu) / s


def test_reference_table_is_the_packaged_apparatus():
    app = load_defaults()["apparatus"]
    ref = reference_apparatus()
    for key in ("tilt_deg", "restitution", "arm_length_m", "puck_diameter_m"):
        assert getattr(ref, key) == app[key]
    assert ref.pivot_x_m == tuple(app["pivot_x_m"])


@pytest.mark.parametrize("tempo", [0.4, 0.6, 0.8, 1.0])
def test_on_the_reference_table_every_factor_is_one(tempo):
    """On the reference table the task-relative parameters are their stated values: the aperture
    factor is exactly 1 and the sustained impact acceleration is omega mu_dot* tan(phase), capped at
    accel_factor_max gamma_stat (the stated model)."""
    app = Apparatus()
    subj = _quiet(impact_phase_deg=10.0)
    assert task_r_star(subj.r_star_m, app, reference_apparatus()) == subj.r_star_m
    ss = steady_state(app, preferred_distance(subj.r_star_m, tempo, True, PRM), tempo)
    c = Controller(app, subj, ss, True, 1.0, np.array([]), [], np.random.default_rng(0))
    assert c.k_aperture == 1.0
    mudd = c.amp_star * c.omega**2 * math.sin(c.phi)
    stated = c.omega * ss.mu_dot * math.tan(math.radians(10.0))
    g_stat = _gamma_stat(ss.e, ss.g, ss.mu, ss.s_contact)
    assert mudd == pytest.approx(min(stated, PRM.accel_factor_max * g_stat), rel=1e-12)


TABLES = {
    "steep_lively": Apparatus(tilt_deg=16.0, restitution=0.65),
    "flat_dead_wide": Apparatus(tilt_deg=8.0, restitution=0.35, pivot_x_m=(-0.07, 0.07)),
    "short_arms": Apparatus(arm_length_m=0.8, pivot_x_m=(-0.03, 0.03)),
}


@pytest.mark.parametrize("name", sorted(TABLES))
def test_parameters_scale_with_the_task_elsewhere(name):
    """Elsewhere (a subject that knows the table): r* scales with the arm length; the aim noise with
    the aperture theta*(table)/theta*(reference) at the tempo; the sustained impact acceleration
    keeps its fraction of gamma_stat (eq. 4.20 with the table's e), inside the stable range
    (0, 2) gamma_stat of eq. 3.19."""
    app, ref, tempo = TABLES[name], Apparatus(), 0.6
    subj = _quiet(impact_phase_deg=10.0, aim_gain=0.0, aim_noise_deg=0.4)
    r_ref = preferred_distance(subj.r_star_m, tempo, True, PRM)  # the distance at this tempo, with vision
    ss = steady_state(app, r_ref * app.arm_length_m / ref.arm_length_m, tempo)
    ss_ref = steady_state(ref, r_ref, tempo)
    c = Controller(app, subj, ss, True, 1.0, np.arange(0.0, 5.0, tempo), [(0.0, 5.0)], _UnitNoise())
    k = ss.theta_c / ss_ref.theta_c
    assert c.k_aperture == pytest.approx(k, rel=1e-12)
    assert abs(k - 1) > 0.05 or name == "short_arms"  # the tables differ in the aperture needed ...
    # aim: no correction (aim_gain 0), the +1 SD aiming error, in the table's aperture units
    info = c.plan(1.0, ss.point("left"), ss.out_velocity("left"), "right", "left")
    assert info["mu_plan"] - ss.arm_angle("right") == pytest.approx(math.radians(0.4) * k, rel=1e-9)
    # impact acceleration: the reference table's fraction of gamma_stat
    frac_ref = (
        c.omega
        * ss_ref.mu_dot
        * math.tan(math.radians(10.0))
        / _gamma_stat(ss_ref.e, ss_ref.g, ss_ref.mu, ss_ref.s_contact)
    )
    mudd = c.amp_star * c.omega**2 * math.sin(c.phi)
    frac = mudd / _gamma_stat(app.restitution, app.g_eff, ss.mu, ss.s_contact)
    assert frac == pytest.approx(frac_ref, rel=1e-12)
    assert 0 < frac < 2  # eq. 3.19
    assert c.amp_star * c.omega * math.cos(c.phi) == pytest.approx(ss.mu_dot, rel=1e-12)


def test_short_arms_move_the_impacts_along_the_arm():
    app = TABLES["short_arms"]
    assert task_r_star(0.56, app, Apparatus()) == pytest.approx(0.56 * 0.8, rel=1e-15)


def _by_tempo(alpha=0.12, alpha_nv=0.07, factor=1.05):
    d = load_defaults()["controller"]
    d.update(r_star_tempo_exponent=alpha, r_star_tempo_exponent_novision=alpha_nv, r_star_novision_factor=factor)
    return ControllerParams.from_dict(d)


@pytest.mark.parametrize("tempo", [0.4, 0.65, 1.0, 1.1])
def test_the_impact_distance_is_the_same_at_every_tempo_without_the_exponents(tempo):
    one = _by_tempo(0.0, 0.0, 1.0)
    for vision in (True, False):
        assert preferred_distance(0.56, tempo, vision, one) == 0.56


def test_the_default_impact_distance_falls_with_the_tempo_s_period():
    assert (PRM.r_star_tempo_exponent, PRM.r_star_tempo_exponent_novision, PRM.r_star_novision_factor) == (
        0.12,
        0.07,
        1.05,
    )
    assert preferred_distance(0.56, 0.4, True, PRM) == pytest.approx(0.56 * 2.5**0.12, rel=1e-12)


def test_the_impact_distance_by_tempo_and_vision():
    prm = _by_tempo()
    # the stated distance is the one at the 1-s tempo with vision
    assert preferred_distance(0.56, 1.0, True, prm) == pytest.approx(0.56, rel=1e-15)
    assert preferred_distance(0.56, 0.4, True, prm) == pytest.approx(0.56 * 2.5**0.12, rel=1e-12)
    assert preferred_distance(0.56, 0.4, False, prm) == pytest.approx(1.05 * 0.56 * 2.5**0.07, rel=1e-12)
    # faster tempi further up the arms
    r = [preferred_distance(0.56, t, True, prm) for t in (0.4, 0.6, 0.8, 1.0, 1.1)]
    assert all(a > b for a, b in zip(r[:-1], r[1:], strict=True))


@pytest.mark.parametrize(
    "key, value",
    [("r_star_tempo_exponent", -0.1), ("r_star_tempo_exponent_novision", -0.1), ("r_star_novision_factor", 0.0)],
)
def test_bad_impact_distance_parameters_are_refused(key, value):
    d = load_defaults()["controller"]
    d[key] = value
    with pytest.raises(ValueError, match=key):
        ControllerParams.from_dict(d)


@pytest.mark.parametrize("vision", [True, False])
def test_a_recording_juggles_the_orbit_of_its_tempo_and_vision(vision):
    """The recording's planned orbit is at the distance of its tempo and vision condition (on the
    1.2-m arms: r_star_m scaled to the arm first), and on the reference table the task-relative
    factors stay exactly 1 with the distance moved."""
    prm = _by_tempo()
    subj = _quiet()
    app = Apparatus(arm_length_m=1.2)
    rng = np.random.default_rng(3)
    sim = simulate_recording(app, subj, 400.0, vision, 2.0, rng, params=prm)
    want = preferred_distance(subj.r_star_m * 1.2, 0.4, vision, prm)
    assert sim.steady.r_c == pytest.approx(want, rel=1e-12)
    assert want > subj.r_star_m * 1.2 * 1.1  # 12 % (with vision) / 11 % (eyes closed) further up
    ref = Apparatus()
    ss = steady_state(ref, preferred_distance(subj.r_star_m, 0.4, vision, prm), 0.4)
    c = Controller(ref, subj, ss, vision, 1.0, np.array([]), [], np.random.default_rng(0), params=prm)
    assert c.k_aperture == 1.0


def _seen_flight_clock(sim):
    """Seconds of seen flight before each impact, from the event list: every flight from an impact,
    launch or frame contact to an impact counts (the eyes are always open here); a drop stops the
    clock until the relaunch."""
    t_prev, clock, out = None, 0.0, []
    for ev in sim.events:
        if ev["kind"] == "lost":
            t_prev = None
            continue
        if ev["kind"] == "impact" and t_prev is not None:
            clock += ev["t"] - t_prev
        if ev["kind"] == "impact":
            out.append(clock)
        t_prev = ev["t"]
    return np.array(out)


def _familiarised(seconds):
    d = load_defaults()["controller"]
    d["familiarisation_s"] = seconds
    return ControllerParams.from_dict(d)


def _learning(fam_s, duration_s):
    """A subject with the reference table's prior on a livelier, steeper table with a constant e,
    after fam_s seconds of familiarisation: the recording, and its estimates at each impact against
    the analytic first-order solution x + (x0 - x) exp(-t/tau), t in seconds of seen flight
    (familiarisation included)."""
    app, ref = Apparatus(tilt_deg=14.0, restitution=0.56), Apparatus()
    subj = _quiet(blink_rate_hz=0.0, switch_tempo_ms=5000.0)
    rng = np.random.default_rng(5)
    sim = simulate_recording(app, subj, 600.0, True, duration_s, rng, restitution_sd=0.0, params=_familiarised(fam_s))
    t = _seen_flight_clock(sim) + fam_s
    e_hat = np.array([i["table_e"] for i in sim.impacts])
    g_hat = np.array([i["table_g"] for i in sim.impacts])
    e_want = app.restitution + (ref.restitution - app.restitution) * np.exp(-t / PRM.table_learn_tau_e_s)
    g_want = app.g_eff + (ref.g_eff - app.g_eff) * np.exp(-t / PRM.table_learn_tau_g_s)
    return app, ref, sim, t, (e_hat, e_want), (g_hat, g_want)


def test_learnt_table_follows_the_first_order_solution():
    """From the prior (no familiarisation) the estimates are the first-order solution, and after
    30 s of juggling they are the table's."""
    app, ref, sim, t, (e_hat, e_want), (g_hat, g_want) = _learning(0.0, 40.0)
    np.testing.assert_allclose(e_hat, e_want, rtol=1e-12)
    np.testing.assert_allclose(g_hat, g_want, rtol=1e-12)
    assert t[-1] > 3 * PRM.table_learn_tau_e_s
    assert abs(e_hat[-1] - app.restitution) < 0.05 * abs(ref.restitution - app.restitution)
    assert sim.extra["table"] == (e_hat[-1], g_hat[-1])


@pytest.mark.parametrize("fam_s", [5.0, 20.0])
def test_a_session_starts_after_the_familiarisation(fam_s):
    """Juggling before the session is learning as in a block: the estimates continue the same
    first-order solution, fam_s seconds further on."""
    _, _, _, _, (e_hat, e_want), (g_hat, g_want) = _learning(fam_s, 20.0)
    np.testing.assert_allclose(e_hat, e_want, rtol=1e-12)
    np.testing.assert_allclose(g_hat, g_want, rtol=1e-12)
    # and not the prior's solution
    assert abs(e_hat[0] - _learning(0.0, 20.0)[4][0][0]) > 1e-4


def test_by_default_a_session_starts_on_the_learnt_table():
    # the thesis's 15 minutes of practice (§8.2.1): the estimates start at the table's own values
    assert PRM.familiarisation_s == 900.0
    app = Apparatus(tilt_deg=8.0, restitution=0.35, pivot_x_m=(-0.07, 0.07))
    e, g = familiarised_table(app, reference_apparatus(), PRM)
    assert (e, g) == pytest.approx((0.35, app.g_eff), rel=1e-12)
    assert familiarised_table(app, reference_apparatus(), _familiarised(0.0)) == pytest.approx(
        (0.48, Apparatus().g_eff), rel=1e-12
    )
    with pytest.raises(ValueError, match="familiarisation_s"):
        _familiarised(-1.0)


def test_eyes_closed_flights_teach_nothing():
    app = Apparatus(restitution=0.6)
    subj = _quiet(peek_rate_hz=0.0, switch_tempo_ms=5000.0)
    sim = simulate_recording(app, subj, 600.0, False, 20.0, np.random.default_rng(2), table0=(0.5, app.g_eff))
    assert len(sim.impacts) > 10
    assert {i["table_e"] for i in sim.impacts} == {0.5}


def test_nothing_is_learnt_on_the_reference_table():
    """The prior is the reference table's: with the per-impact spread of e (the perturbation, not
    learnt) the estimates stay exactly the table's mean."""
    app = Apparatus()
    sim = simulate_recording(app, _quiet(), 600.0, True, 20.0, np.random.default_rng(1), restitution_sd=0.04)
    assert len({round(i["e"], 6) for i in sim.impacts}) > 10  # e does vary from impact to impact
    assert {(i["table_e"], i["table_g"]) for i in sim.impacts} == {(app.restitution, app.g_eff)}


def _speed_dependent_table():
    # a table whose restitution falls with the impact speed (e ~ u^-1/4 about 1.7 m/s)
    return Apparatus(tilt_deg=16.0, restitution=0.35, arm_length_m=1.2, restitution_speed_exponent=0.25)


def test_orbit_restitution_is_the_e_at_the_orbit_s_approach_speed():
    app = _speed_dependent_table()
    ss = steady_state(app, 0.7, 1.0)
    e = orbit_restitution(app, ss.speed)
    # the approach speed relative to the arm: the puck's |v*| plus the arm's (1 - e)/(1 + e) |v*|
    u = ss.speed + (1 - e) / (1 + e) * ss.speed
    assert e == pytest.approx(app.restitution_at(app.restitution, u), abs=1e-12)
    assert u > app.restitution_reference_speed_m_s and e < app.restitution - 0.01  # faster, deader
    # with the speed-independent restitution of the thesis's model, the table's own e
    assert orbit_restitution(Apparatus(restitution=0.35), ss.speed) == 0.35


@pytest.mark.parametrize("experienced", [True, False])
def test_the_subject_learns_the_restitution_it_experiences(experienced):
    """With a speed-dependent restitution the estimate of e follows, first order, the table's mean e
    at each impact's approach speed (without it: the table's e at the reference speed), and a
    familiarised session starts at the e of its orbit's impacts."""
    app = _speed_dependent_table()
    d = load_defaults()["controller"]
    d["learn_experienced_restitution"] = experienced
    prm = ControllerParams.from_dict(d)
    subj = _quiet(blink_rate_hz=0.0, switch_tempo_ms=5000.0, motor_noise=0.0, energy_noise_vision=0.0)
    sim = simulate_recording(app, subj, 900.0, True, 30.0, np.random.default_rng(3), restitution_sd=0.0, params=prm)
    e_hat = np.array([i["table_e"] for i in sim.impacts])
    e_imp = np.array([i["e"] for i in sim.impacts])  # restitution_sd 0: each impact's e is the mean e at its speed
    ss0 = steady_state(app, preferred_distance(task_r_star(_quiet().r_star_m, app, Apparatus()), 0.9, True, prm), 0.9)
    if experienced:
        assert sim.steady.e == pytest.approx(orbit_restitution(app, ss0.speed), abs=1e-12)  # the start
        # the last estimates are the mean e of the impacts the subject made, not the table's 0.35
        assert e_hat[-1] == pytest.approx(float(np.mean(e_imp[-20:])), abs=0.01)
        assert e_hat[-1] < app.restitution - 0.01
    else:
        assert sim.steady.e == pytest.approx(app.restitution, rel=1e-12)
        np.testing.assert_allclose(e_hat, app.restitution, rtol=1e-12)
