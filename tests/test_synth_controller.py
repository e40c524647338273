"""The juggling subject: steady state, modes, energy loop, lapses (in memory, short blocks)."""

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
from juggle.synthetic.config import load_defaults
from juggle.synthetic.controller import ControllerParams, RecordingParams, simulate_recording, steady_state
from juggle.synthetic.physics import Apparatus, FixedArm, Wiper
from juggle.synthetic.subject import SubjectParams, draw_population
from juggle.synthetic.trajectories import MixedArm, SineChain, StrokeChain
from juggle.synthetic.truth import cycles_table
from scipy import stats

#: one impact distance at every tempo: the orbit a test builds from r_star_m is then the subject's
ONE = dataclasses.replace(
    ControllerParams.defaults(),
    r_star_tempo_exponent=0.0,
    r_star_tempo_exponent_novision=0.0,
    r_star_novision_factor=1.0,
)

META = dict(subject="01", session="1", run=1)


def _cycles(app, subj, tempo, vision, dur, seed, **kw):
    sim = simulate_recording(app, subj, tempo, vision, dur, np.random.default_rng(seed), **kw)
    return sim, cycles_table(sim, dict(META, tempo_ms=tempo, vision=vision))


@pytest.mark.parametrize("tempo", [0.4, 0.6, 0.8, 1.0])
def test_steady_state_is_a_period_one_orbit(tempo):
    app = Apparatus(restitution=1.0)
    ss = steady_state(app, 0.58, tempo)
    sim = Wiper(app)
    arms = {"left": FixedArm(ss.mu), "right": FixedArm(-ss.mu)}
    p, v = ss.point("left"), ss.out_velocity("left")
    ev = sim.next_event(0.0, p, v, arms, 5.0)
    assert ev.kind == "impact" and ev.side == "right"
    assert ev.t == pytest.approx(tempo, abs=1e-9)
    np.testing.assert_allclose(ev.p, ss.point("right"), atol=1e-9)
    assert math.hypot(*ev.p) == pytest.approx(0.58, abs=1e-9)
    # incoming velocity normal to the arm (V_r = 0, §6.3.1)
    n = np.array([-math.cos(-ss.mu), -math.sin(-ss.mu)])
    assert abs(ev.v_minus @ np.array([-n[1], n[0]])) < 1e-9
    # SPEC §1 sanity figure (point puck from the origin): within 1 deg with the real geometry
    expect = {0.4: 21.6, 0.6: 31.9, 0.8: 41.5, 1.0: 50.0}[tempo]
    assert math.degrees(ss.theta_c) == pytest.approx(expect, abs=1.0)


def test_steady_state_follows_tilt_and_restitution():
    base = steady_state(Apparatus(), 0.58, 0.6)
    steep = steady_state(Apparatus(tilt_deg=25.0), 0.58, 0.6)
    # stronger in-plane gravity: the same flight time needs a wider wedge,
    # sin(theta) tan(theta) = g_eff dt^2 / (4 r) (SPEC §1, point puck from the origin)
    from scipy.optimize import brentq

    for app, ss in ((Apparatus(), base), (Apparatus(tilt_deg=25.0), steep)):
        th = brentq(lambda x: math.sin(x) * math.tan(x) - app.g_eff * 0.36 / (4 * 0.58), 0.01, 1.5)
        assert ss.theta_c == pytest.approx(th, abs=math.radians(1.0))
    assert steep.theta_c > base.theta_c + math.radians(5)
    for e in (0.3, 0.48, 0.7):
        ss = steady_state(Apparatus(restitution=e), 0.58, 0.6)
        assert ss.arm_speed == pytest.approx((1 - e) / (1 + e) * ss.speed, rel=1e-12)  # eq. 6.9
        assert ss.theta_c == pytest.approx(base.theta_c, abs=1e-12)  # geometry does not depend on e


def _quiet(**kw):
    base = dict(lapse_rate_vision=0.0, lapse_rate_novision=0.0)
    base.update(kw)
    return SubjectParams(**base)


@pytest.mark.parametrize("tilt,e", [(20.0, 0.48), (12.5, 0.65)])
def test_simulated_subject_follows_non_default_apparatus(tilt, e):
    # the subject starts from the reference table's e and g_eff and learns this table's (time
    # constants of seconds): after 20 s it juggles the table's steady state
    app = Apparatus(tilt_deg=tilt, restitution=e)
    ss = steady_state(app, 0.58, 0.8)
    sim, c = _cycles(app, _quiet(switch_tempo_ms=10.0), 800, True, 60.0, 3, restitution_sd=0.02)
    assert sim.extra["table"] == pytest.approx((e, app.g_eff), rel=1e-3)
    s = c[c.steady_state & (c.impact_time_s > 20.0)]
    assert len(s) > 20
    assert s.theta_impact_deg.mean() == pytest.approx(math.degrees(ss.theta_c), abs=1.5)
    assert s.flight_time_s.mean() == pytest.approx(0.8, rel=0.03)
    assert s.arm_velocity_impact_dps.mean() == pytest.approx(math.degrees(ss.mu_dot), rel=0.15)


def test_sustained_and_intermittent_modes():
    app = Apparatus()
    _, cs = _cycles(app, _quiet(switch_tempo_ms=5000.0), 600, True, 40.0, 1)
    _, ci = _cycles(app, _quiet(switch_tempo_ms=10.0), 600, True, 40.0, 1)
    s, i = cs[cs.steady_state], ci[ci.steady_state]
    assert len(s) > 30 and len(i) > 30
    assert (cs["mode"] == "sustained").all() and (ci["mode"] == "intermittent").all()
    assert s.sync_index.mean() >= 0.8
    assert s.arm_acceleration_impact_dps2.mean() < -20
    assert i.sync_index.mean() <= 0.3
    assert abs(i.arm_acceleration_impact_dps2.mean()) < 15
    assert i.activity_period_pct.mean() < s.activity_period_pct.mean() - 10
    assert i.arm_sq_velocity_dps2.mean() < 0.7 * s.arm_sq_velocity_dps2.mean()


def test_rest_between_strokes_at_slow_tempo():
    _, c = _cycles(Apparatus(), _quiet(switch_tempo_ms=10.0), 1000, True, 30.0, 2)
    s = c[c.steady_state]
    assert s.activity_period_pct.mean() < 70
    assert s.sync_index.abs().mean() < 0.2


def _slope(c):
    s = c[c.steady_state]
    dE = s.energy_midflight_m2s2 / s.energy_midflight_m2s2.mean() - 1
    dv = s.arm_velocity_impact_dps / s.arm_velocity_impact_dps.mean() - 1
    return stats.linregress(dE, dv).slope


def _typical_subject(**kw):
    """The population's central subject (defaults.toml: mean / median / value of each parameter)."""
    pop = load_defaults()["population"]
    par = {}
    for name, spec in pop.items():
        if not isinstance(spec, dict):
            continue
        d = spec["dist"]
        par[name] = (
            spec["value"]
            if d == "const"
            else spec["mean"]
            if d == "normal"
            else spec.get("offset", 0.0) + spec["median"]
            if d == "lognormal"
            else 0.5 * (spec["low"] + spec["high"])
        )
    par.update(kw)
    return SubjectParams(**par)


def test_energy_loop_negative_and_steeper_with_vision():
    app = Apparatus()
    # the population's central subject, made sustained at 800 ms in both conditions
    subj = _typical_subject(switch_tempo_ms=900.0)
    cv = pd.concat([_cycles(app, subj, 800, True, 60.0, k)[1] for k in range(2)])
    cn = pd.concat([_cycles(app, subj, 800, False, 60.0, k)[1] for k in range(2)])
    sv, sn = _slope(cv), _slope(cn)
    assert sv < 0 and sn < 0
    assert sv < sn - 0.15


def test_lapses_drops_and_relaunches():
    subj = SubjectParams(lapse_rate_vision=0.15)
    sim, c = _cycles(Apparatus(), subj, 600, True, 60.0, 4)
    kinds = [e["kind"] for e in sim.events]
    assert kinds.count("lost") >= 1
    assert kinds.count("launch") == kinds.count("lost") + (0 if kinds[-1] == "lost" else 1)
    assert any(i.get("lapse") for i in sim.impacts)
    assert (~c.steady_state).sum() > 5 and c.steady_state.sum() > 10
    # the puck is hidden (held) between a drop and the relaunch
    hidden = [s for s in sim.segments if s.p0 is None]
    assert len(hidden) >= kinds.count("lost")


def test_eyes_closed_blocks_have_peeks():
    subj = SubjectParams(peek_rate_hz=0.3)
    sim, c = _cycles(Apparatus(), subj, 600, False, 60.0, 5)
    assert len(sim.eyes_open) > 3
    f = c.eyes_closed_frac.dropna()
    assert (f > 0.8).mean() > 0.5 and (f < 0.8).sum() >= 1


def test_population_stratified_and_switching_tempo():
    pop = load_defaults()["population"]
    subs = draw_population(pop, 9, np.random.default_rng(0))
    sw = np.array([s.switch_tempo_ms for s in subs])
    assert len(set(sw)) == 9 and sw.min() > 450
    for s in subs:
        for t in (400, 600, 800, 1000):
            assert s.sustained_weight(t, False) >= s.sustained_weight(t, True)  # slower switch without vision
        assert s.sustained_weight(400, True) > s.sustained_weight(1000, True)
    with pytest.raises(ValueError):
        draw_population({"nonsense": {"dist": "const", "value": 1}}, 2, np.random.default_rng(0))


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"dist": "normal", "mean": 0.5, "sd": 0.0}, "sd must be > 0"),
        ({"dist": "normal", "mean": 0.5}, "needs 'sd'"),
        ({"dist": "normal", "mean": float("nan"), "sd": 0.1}, "mean must be a finite number"),
        ({"dist": "lognormal", "median": 70.0, "sigma": -0.5}, "sigma must be >= 0"),
        ({"dist": "uniform", "low": 0.6, "high": 0.4}, "high"),
        ({"dist": "normal", "mean": 0.5, "sd": 0.1, "min": 0.9, "max": 0.1}, "max"),
        ({"dist": "gamma", "shape": 2.0}, "unknown dist"),
        ({"dist": "const", "value": "0.5"}, "value must be a finite number"),
        (0.5, "expected a table"),
    ],
)
def test_a_population_distribution_that_cannot_be_drawn_is_refused(spec, message):
    # a clear error naming the parameter, never NaN parameters
    pop = {**load_defaults()["population"], "metronome_gain": spec}
    with pytest.raises(ValueError, match=f"population.metronome_gain: .*{message}"):
        draw_population(pop, 3, np.random.default_rng(0))


def test_synth_refuses_an_undrawable_population_before_writing(tmp_path):
    from juggle.synthetic.study import SynthConfigError, write_study

    cfg = {"population": {"metronome_gain": {"dist": "normal", "mean": 0.5, "sd": 0.0}}}
    with pytest.raises(SynthConfigError, match="metronome_gain"):
        write_study(tmp_path / "study", cfg, seed=1)
    assert not (tmp_path / "study").exists()


def test_trajectory_derivatives_are_consistent():
    sc = SineChain(0.1, ControllerParams.defaults().oscillator_ramp_frac)
    sc.add_plan(1.0, 0.5, 0.2, 0.1, 3.0, 1.2, 0.3)
    sc.add_plan(2.0, 0.3, 0.25, 0.12, 3.1, 2.4, 0.3)
    ch = StrokeChain(0.3)
    ch.add_step(0.5, 0.3, -0.1)
    ch.add_step(0.7, 0.4, 0.12)
    t = np.linspace(0, 4, 40001)
    for obj in (sc, ch, MixedArm(ch, sc, 0.4)):
        m, v, a = obj.eval_array(t)
        np.testing.assert_allclose(np.gradient(m, t)[2:-2], v[2:-2], atol=1e-5)
        # C2: acceleration continuous (the jerk jumps at blend ends: finite-difference error ~1e-2)
        np.testing.assert_allclose(np.gradient(v, t)[2:-2], a[2:-2], atol=1e-2)
        scal = np.array([obj.eval(x) for x in t[::997]])
        np.testing.assert_allclose(scal[:, 0], m[::997], atol=1e-12)
    # strokes start and end at rest: the displacement is the sum of the steps
    assert ch.eval(10.0) == (pytest.approx(0.32), 0.0, 0.0)


@pytest.mark.parametrize("tempo", [0.4, 1.0])
def test_eyes_closed_timing_loop_answers_a_short_flight_with_a_faster_arm_and_a_wider_aperture(tempo):
    # the impact-timing loop integrates the heard flight times into the arm's steady speed in
    # the direction of a stroke's immediate effect: a short flight -> a faster arm (more energy,
    # a longer next flight), a long flight -> a slower one; by gain * |S_t| * (T - flight); and
    # into the aim: a short flight -> wider arms (a steeper launch)
    from juggle.synthetic.controller import Controller

    app = Apparatus()
    subj = SubjectParams(timing_adapt_gain=0.05, aperture_adapt_gain=0.01)
    ss = steady_state(app, subj.r_star_m, tempo)
    for flight, sign in ((0.9 * tempo, 1.0), (1.1 * tempo, -1.0)):
        ctl = Controller(
            app, subj, ss, False, 1.0, np.arange(0.0, 10.0, tempo), [], np.random.default_rng(1), params=ONE
        )
        assert ctl.S_t < 0  # the steady orbits: a longer period needs a slower arm
        ctl.plan(1.0, ss.point("right"), ss.out_velocity("right"), "left", "right")
        assert ctl.timing_bias == 0.0
        ctl.plan(1.0 + flight, ss.point("left"), ss.out_velocity("left"), "right", "left")
        expected = subj.timing_adapt_gain * abs(ctl.S_t) * (tempo - flight)
        assert np.sign(ctl.timing_bias) == sign
        assert ctl.timing_bias == pytest.approx(expected, rel=1e-12)
        # and the aperture: a short flight opens the arms (|mu| larger), a long one closes them
        assert ctl.aim_bias == pytest.approx(subj.aperture_adapt_gain * (tempo - flight) / tempo, rel=1e-12)
        rng_state, bias = ctl.rng.bit_generator.state, ctl.aim_bias
        plans = []
        for b in (bias, 0.0):  # the next plan, same noise, with and without the learned aperture
            ctl.rng.bit_generator.state = rng_state
            ctl.aim_bias, ctl.last_t = b, None
            plans.append(ctl.plan(5.0, ss.point("right"), ss.out_velocity("right"), "left", "right")["mu_plan"])
        with_bias, without = plans
        assert abs(with_bias) - abs(without) == pytest.approx(bias, rel=1e-9)
        assert np.sign(abs(with_bias) - abs(without)) == sign


def test_recording_parameters_come_from_the_recording_table():
    """[recording] drives the events around the planner; a wrong table is refused."""
    cfg = load_defaults()["recording"]
    rp = RecordingParams.from_dict(cfg)
    assert rp == RecordingParams.defaults()
    subj = draw_population(load_defaults()["population"], 1, np.random.default_rng(3))[0]
    late = RecordingParams.from_dict(dict(cfg, first_launch_s=[4.0, 4.0], first_beep_min_s=1.0))
    for params, launch_s, beep_lo in (
        (rp, tuple(cfg["first_launch_s"]), cfg["first_beep_min_s"]),
        (late, (4.0, 4.0), 1.0),
    ):
        sim = simulate_recording(Apparatus(), subj, 600.0, True, 8.0, np.random.default_rng(5), recording=params)
        first = next(e["t"] for e in sim.events if e["kind"] == "launch")
        assert launch_s[0] <= first <= launch_s[1]
        assert beep_lo <= sim.beeps[0] <= beep_lo + 0.6
    with pytest.raises(ValueError, match=r"\[recording\].*first_launch_s"):
        RecordingParams.from_dict({k: v for k, v in cfg.items() if k != "first_launch_s"})


def _short_flight_runs(sim, frac):
    """Lengths of the runs of consecutive impacts each within ``frac`` x dt* of the previous one."""
    t = np.array([i["t"] for i in sim.impacts])
    runs, cur = [], 0
    for short in np.diff(t) < frac * sim.tempo_ms / 1000.0:
        cur = cur + 1 if short else 0
        if cur:
            runs.append(cur)
    return runs


def test_a_puck_rattling_low_in_the_wedge_is_picked_up():
    # narrow pivots (the puck cannot fall between them) and a subject with lapses: the puck sinks
    # to the apex and rattles between the arms
    app = Apparatus(pivot_x_m=(-0.03, 0.03))
    subj = SubjectParams(lapse_rate_vision=0.1)
    rp = RecordingParams.defaults()
    off = dataclasses.replace(rp, dead_impacts=0)
    sim_off = simulate_recording(app, subj, 400, True, 20.0, np.random.default_rng(3), recording=off)
    assert max(_short_flight_runs(sim_off, rp.dead_flight_frac)) > rp.dead_impacts
    assert not any(e.get("reason") == "dead" for e in sim_off.events)
    sim, c = _cycles(app, subj, 400, True, 20.0, 3)
    assert max(_short_flight_runs(sim, rp.dead_flight_frac)) == rp.dead_impacts
    kinds = [(e["kind"], e.get("reason")) for e in sim.events]
    dead = [k for k, e in enumerate(kinds) if e == ("lost", "dead")]
    assert dead
    for k in dead:
        # the rattle ends the run: the puck is held, then relaunched
        assert kinds[k - 1][0] == "impact" and (k + 1 == len(kinds) or kinds[k + 1][0] == "launch")
    # the truth calls the last rattling impact a drop
    t_last = [sim.events[k - 1]["t"] for k in dead]
    assert (c.set_index("impact_time_s").loc[t_last, "exclusion_reason"] == "drop").all()


def test_eyes_closed_block_with_the_eyes_open_until_the_juggling_is_steady():
    # the thesis's protocol read literally: the eyes close during steady-state cycles, and open
    # again to pick up and relaunch a lost puck (recording.eyes_open_until_steady_impacts)
    app, subj = Apparatus(), SubjectParams(peek_rate_hz=0.0, lapse_rate_novision=0.1)
    rp = dataclasses.replace(RecordingParams.defaults(), eyes_open_until_steady_impacts=4)
    sim = simulate_recording(app, subj, 800, False, 60.0, np.random.default_rng(2), recording=rp)
    T = 0.8
    ev = sim.events
    lost = [e["t"] for e in sim.events if e["kind"] == "lost"]
    assert lost and sim.eyes_open[0][0] == 0.0
    for a, b in sim.eyes_open:
        # each open phase starts at the recording start or at a loss ...
        assert a == 0.0 or a in lost
        if b < sim.duration_s:
            # ... and ends at the impact that completes 4 successive seen flights from the other
            # arm within 20 % of dt*
            k = next(i for i, e in enumerate(ev) if e["kind"] == "impact" and e["t"] == b)
            for j in range(k - 3, k + 1):
                assert ev[j]["kind"] == "impact" and ev[j - 1]["kind"] in ("impact", "launch")
                assert ev[j]["side"] != ev[j - 1]["side"]
                assert abs(ev[j]["t"] - ev[j - 1]["t"] - T) < 0.2 * T
    assert sim.duration_s - sum(b - a for a, b in sim.eyes_open) > 10.0  # it does juggle blind
    c = cycles_table(sim, dict(META, tempo_ms=800, vision=False))
    # the flights seen in the open phases are never selected; the blind steady ones are
    assert c.loc[c.eyes_closed_frac <= 0.8, "selected"].sum() == 0
    assert c.loc[c.eyes_closed_frac > 0.8, "selected"].sum() > 0
    # off (the default): the eyes are closed throughout but for the peeks (none here)
    off = simulate_recording(app, subj, 800, False, 60.0, np.random.default_rng(2))
    assert off.eyes_open == []


def test_eyes_open_phases_and_peeks_form_one_sorted_set_of_intervals():
    # with peeks as well, the recording's eyes-open intervals are sorted, disjoint and cover every
    # open phase and every peek (what the truth's eyes_closed_frac and the eye tracker read)
    subj = SubjectParams(peek_rate_hz=0.5, lapse_rate_novision=0.1)
    rp = dataclasses.replace(RecordingParams.defaults(), eyes_open_until_steady_impacts=4)
    sim = simulate_recording(Apparatus(), subj, 600, False, 60.0, np.random.default_rng(5), recording=rp)
    iv = np.array(sim.eyes_open)
    assert len(iv) > 2
    assert (iv[:, 1] > iv[:, 0]).all() and (iv[1:, 0] > iv[:-1, 1]).all()
    peeks = simulate_recording(Apparatus(), subj, 600, False, 60.0, np.random.default_rng(5)).eyes_open
    assert peeks  # drawn before the juggling starts: the same peeks in both recordings
    for a, b in peeks:
        assert any(x <= a and b <= y for x, y in sim.eyes_open)


@pytest.mark.parametrize("tempo", [400.0, 500.0, 600.0, 1000.0])
def test_the_flights_are_aimed_at_the_tempo_drawn_towards_the_preferred_period(tempo):
    # the metronome loop's desired flight is T_aim - k_m phi: T_aim = dt* (T_pref / dt*)^b at tempi
    # faster than the preferred period, the tempo itself at slower ones and with b = 0
    from juggle.synthetic.controller import Controller

    app, subj = Apparatus(), SubjectParams()
    T = tempo / 1000.0
    ss = steady_state(app, subj.r_star_m, T)
    for b in (0.0, 0.12):
        prm = dataclasses.replace(ControllerParams.defaults(), tempo_bias_exponent=b)
        ctl = Controller(app, subj, ss, True, 1.0, np.arange(0.0, 10.0, T), [], np.random.default_rng(1), params=prm)
        expected = T * (prm.preferred_period_s / T) ** b if T < prm.preferred_period_s else T
        assert ctl.T_aim == pytest.approx(expected, rel=1e-12)
        for phi in (0.0, 0.03, -0.05):
            ctl._phase_error = lambda t, phi=phi: phi
            t_des = ctl._metronome_target(1.0, ss.point("right"), ss.out_velocity("right"), "left")
            assert t_des == pytest.approx(expected - subj.metronome_gain * phi, rel=1e-12)
    if T < ControllerParams.defaults().preferred_period_s:
        assert ctl.T_aim > T
    else:
        assert ctl.T_aim == T


def test_a_pull_towards_the_preferred_period_lengthens_the_fast_tempos_flights():
    # with vision at 400 ms the subject is only loosely phase-locked to the beeps; aiming the
    # flights longer than the tempo makes the runs of fast flights that gain a beat rarer, and the
    # mean selected flight longer
    means = {}
    for b in (0.0, 0.3):
        prm = dataclasses.replace(ControllerParams.defaults(), tempo_bias_exponent=b)
        for seed in (1, 2):
            _, cyc = _cycles(Apparatus(), SubjectParams(), 400.0, True, 40.0, seed, params=prm)
            sel = cyc[cyc["exclusion_reason"] == ""]
            assert len(sel) > 50
            means[b, seed] = sel["flight_time_s"].mean()
    for seed in (1, 2):
        assert means[0.3, seed] > means[0.0, seed] + 0.005, means
