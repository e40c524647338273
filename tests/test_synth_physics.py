"""Physics of the synthetic generator against analytic results (thesis §3.2, §5.2, §6.3)."""

import math

import numpy as np
import pytest
from juggle.synthetic.bouncing_ball import BouncingBall, period_one, stability_bounds
from juggle.synthetic.physics import (
    Apparatus,
    FixedArm,
    FunctionArm,
    Wiper,
    arm_frame,
    friction_impact,
    newton_impact,
    period_one_state,
)


def _apex_of_centre_wedge(app, theta):
    """Intersection of the two lines followed by the puck centre (offset by the
    radius from each arm): the apex of the equivalent point-mass wedge."""
    u, n = arm_frame(theta, "left")
    # left offset line: P_L + s u + rho n ; x = 0 on the symmetry axis
    s = -(app.pivot("left")[0] + app.radius * n[0]) / u[0]
    return app.pivot("left") + s * u + app.radius * n


@pytest.mark.parametrize("theta_deg,r", [(21.6, 0.58), (35.0, 0.5), (50.0, 0.58), (60.0, 0.4)])
@pytest.mark.parametrize("geometry", ["point", "default"])
def test_period_one_fixed_arms_elastic(theta_deg, r, geometry):
    if geometry == "point":
        app = Apparatus(restitution=1.0, puck_diameter_m=1e-9, pivot_x_m=(0.0, 0.0))
    else:
        app = Apparatus(restitution=1.0)
    th = math.radians(theta_deg)
    sim = Wiper(app)
    arms = {"left": FixedArm(th), "right": FixedArm(-th)}
    p0, v0, _ = period_one_state(app, th, r)
    # radial distance of the puck centre from the apex of its own wedge
    apex = _apex_of_centre_wedge(app, th)
    r_eff = float(np.linalg.norm(p0 - apex))
    dt_analytic = 2 * math.sqrt(r_eff * math.sin(th) * math.tan(th) / app.g_eff)
    ev1 = sim.next_event(0.0, p0, v0, arms, t_max=5.0)
    assert ev1.kind == "impact" and ev1.side == "right"
    assert ev1.t == pytest.approx(dt_analytic, abs=1e-9)
    np.testing.assert_allclose(ev1.p, [-p0[0], p0[1]], atol=1e-9)
    ev2 = sim.next_event(ev1.t, ev1.p, ev1.v_plus, arms, t_max=ev1.t + 5.0)
    assert ev2.kind == "impact" and ev2.side == "left"
    assert ev2.t == pytest.approx(2 * dt_analytic, abs=1e-9)
    np.testing.assert_allclose(ev2.p, p0, atol=1e-9)
    np.testing.assert_allclose(ev2.v_plus, v0, atol=1e-8)


@pytest.mark.parametrize("e_t", [1.0, 0.6])
def test_impact_with_moving_arm_obeys_newton_law(e_t):
    app = Apparatus(restitution=0.48, tangential_restitution=e_t)
    sim = Wiper(app)
    w0, mu0, acc = -0.8, math.radians(30.0), 3.0  # rad/s, rad, rad/s^2: left arm pushing
    arm = FunctionArm(lambda t: (mu0 + w0 * t + 0.5 * acc * t * t, w0 + acc * t, acc + 0 * t))
    arms = {"left": arm, "right": FixedArm(-1.2)}
    p0 = np.array([0.05, 0.55])
    v0 = np.array([-1.0, 0.3])
    ev = sim.next_event(0.0, p0, v0, arms, t_max=2.0, e_draw=lambda: 0.55)
    assert ev.kind == "impact" and ev.side == "left"
    tc = ev.t
    # contact time: the puck edge touches the arm line (gap zero to < 1 µs of motion)
    mu = mu0 + w0 * tc + 0.5 * acc * tc**2
    u, n = arm_frame(mu, "left")
    assert abs((ev.p - app.pivot("left")) @ n - app.radius) < 1e-12
    # the gap was positive before: it is the first contact
    ts = np.linspace(0, tc - 1e-6, 2000)
    gaps = sim.gap_array("left", arm, ts, 0.0, p0, v0)
    assert np.all(gaps > 0)
    # eq. 5.2, written independently: arm velocity at the contact point
    c = ev.p - app.radius * n
    d = c - app.pivot("left")
    s_vel = (w0 + acc * tc) * np.array([-d[1], d[0]])
    vn_m, vn_p = ev.v_minus @ n, ev.v_plus @ n
    sn = s_vel @ n
    assert vn_p - sn == pytest.approx(-0.55 * (vn_m - sn), rel=1e-12)
    # tangential: kept relative to the arm (eq. 5.2), or scaled by the tangential restitution
    t_dir = np.array([-n[1], n[0]])
    st = s_vel @ t_dir
    assert abs(st) < 1e-12  # a rotation about the pivot moves the arm's points along the normal
    assert ev.v_plus @ t_dir - st == pytest.approx(e_t * (ev.v_minus @ t_dir - st), abs=1e-12)
    assert abs(ev.v_minus @ t_dir) > 0.05  # an oblique impact: the tangential check could fail
    assert ev.restitution == 0.55
    assert ev.mu_dot == pytest.approx(w0 + acc * tc)


def test_tangential_restitution_scales_the_relative_tangential_velocity_and_dissipates():
    rng = np.random.default_rng(3)
    for _ in range(50):
        a = rng.uniform(0, 2 * math.pi)
        n = np.array([math.cos(a), math.sin(a)])
        v = rng.normal(size=2)
        s = rng.normal(size=2)
        e, e_t = rng.uniform(0.2, 0.9), rng.uniform(0.3, 1.0)
        vp = newton_impact(v, n, s, e, e_t)
        t = np.array([-n[1], n[0]])
        assert (vp - s) @ n == pytest.approx(-e * ((v - s) @ n), abs=1e-12)
        assert (vp - s) @ t == pytest.approx(e_t * ((v - s) @ t), abs=1e-12)
        # kinetic energy relative to the surface never grows
        assert np.sum((vp - s) ** 2) <= np.sum((v - s) ** 2) + 1e-12
        np.testing.assert_allclose(newton_impact(v, n, s, e, 1.0), newton_impact(v, n, s, e), atol=0)


def test_friction_impact_of_a_spinning_disc():
    """Rigid-body impact of a disc with Coulomb friction, against its own laws."""
    n = np.array([0.0, 1.0])  # a floor under the disc; t = z x n = (-1, 0)
    t = np.array([-n[1], n[0]])
    R, k = 0.036, 0.5
    # frictionless: eq. 5.2, the spin untouched
    vp, om = friction_impact([0.7, -2.0], 5.0, n, np.zeros(2), 0.48, 0.0, R, k)
    np.testing.assert_allclose(vp, newton_impact([0.7, -2.0], n, np.zeros(2), 0.48), atol=1e-15)
    assert om == 5.0
    # a spinless uniform disc that rolls off keeps 2/3 of its tangential velocity, and its contact
    # point leaves at rest
    vp, om = friction_impact([0.3, -2.0], 0.0, n, np.zeros(2), 0.48, 1.0, R, k)
    assert vp @ t == pytest.approx(2 / 3 * (np.array([0.3, -2.0]) @ t), rel=1e-12)
    assert vp @ n == pytest.approx(0.48 * 2.0, rel=1e-12)
    assert vp @ t - R * om == pytest.approx(0.0, abs=1e-12)
    # a fast slip slides: the tangential impulse is mu J_n
    mu_f = 0.1
    vp, om = friction_impact([3.0, -1.0], 0.0, n, np.zeros(2), 0.5, mu_f, R, k)
    j_n, j_t = (vp - [3.0, -1.0]) @ n, (vp - [3.0, -1.0]) @ t
    assert j_n == pytest.approx(1.5) and abs(j_t) == pytest.approx(mu_f * j_n)
    assert vp @ t - R * om != pytest.approx(0.0, abs=1e-3)  # still slipping
    # the spin alone makes a slip: a backspinning disc dropped straight down is thrown sideways
    vp, om = friction_impact([0.0, -1.0], 30.0, n, np.zeros(2), 0.5, 1.0, R, k)
    assert vp @ t == pytest.approx(R * 30.0 / 3, rel=1e-12) and om == pytest.approx(30.0 / 3, rel=1e-12)
    # the kinetic energy (translation + rotation) relative to a moving surface never grows,
    # and the spin is that of the angular momentum about the contact point (conserved there)
    rng = np.random.default_rng(5)
    for _ in range(200):
        a = rng.uniform(0, 2 * math.pi)
        n = np.array([math.cos(a), math.sin(a)])
        t = np.array([-n[1], n[0]])
        s = rng.normal() * n  # a point of an arm turning about its pivot moves along n
        v = s + rng.normal(size=2) - 2.5 * n  # approaching the surface
        om = rng.normal() * 40
        e, mu_f = rng.uniform(0.2, 0.9), rng.uniform(0.0, 1.0)
        vp, omp = friction_impact(v, om, n, s, e, mu_f, R, k)
        ke0 = np.sum((v - s) ** 2) + k * (R * om) ** 2
        ke1 = np.sum((vp - s) ** 2) + k * (R * omp) ** 2
        assert ke1 <= ke0 + 1e-12
        # the impulse acts at the contact point: the angular momentum about it, k R^2 omega + R v.t
        # (per unit mass, z-component), is kept
        assert k * R * R * omp + R * (vp @ t) == pytest.approx(k * R * R * om + R * (v @ t), abs=1e-12)


def test_a_spinning_puck_on_the_table_keeps_its_spin_between_impacts():
    """With arm friction the event physics carries the spin: the orbit stays a fixed point (its
    impacts are along the normal, no slip), and a sideways error leaves spin that the next
    impact uses."""
    app = Apparatus(restitution=1.0, arm_friction=0.5)
    th = math.radians(35.0)
    sim = Wiper(app)
    arms = {"left": FixedArm(th), "right": FixedArm(-th)}
    p0, v0, _ = period_one_state(app, th, 0.5)
    ev = sim.next_event(0.0, p0, v0, arms, t_max=5.0)
    assert ev.kind == "impact" and ev.omega_plus == pytest.approx(0.0, abs=1e-9)
    ev = sim.next_event(0.0, p0, v0 * 1.02 + np.array([0.02, 0.0]), arms, t_max=5.0)
    assert ev.kind == "impact" and abs(ev.omega_plus) > 0.05
    ev2 = sim.next_event(ev.t, ev.p, ev.v_plus, arms, t_max=ev.t + 5.0, omega0=ev.omega_plus)
    ev2_ns = sim.next_event(ev.t, ev.p, ev.v_plus, arms, t_max=ev.t + 5.0, omega0=0.0)
    assert ev2.t == ev2_ns.t  # the spin does not change the flight
    assert not np.allclose(ev2.v_plus, ev2_ns.v_plus, atol=1e-6)  # but the impact
    with pytest.raises(ValueError, match="two models of one friction"):
        Apparatus.from_dict({"arm_friction": 0.3, "tangential_restitution": 0.7})


def test_the_generator_defaults_cover_the_apparatus_and_differ_only_in_the_speed_exponent():
    import dataclasses

    from juggle.synthetic.config import load_defaults
    from juggle.synthetic.study import apparatus_from_config

    cfg = load_defaults()
    keys = {**cfg["apparatus"], **cfg["physics"]}
    fields = {f.name for f in dataclasses.fields(Apparatus)}
    assert fields <= set(keys)
    gen, thesis = apparatus_from_config(cfg), Apparatus()
    differ = {f for f in fields if getattr(gen, f) != getattr(thesis, f)}
    assert differ == {"restitution_speed_exponent"} and gen.restitution_speed_exponent == 0.25


def test_restitution_falls_with_the_approach_speed():
    """e(u) = e (u / u_ref)^-beta (beta 0: e at every speed), at most 1; an arm impact uses the
    normal approach speed relative to the arm."""
    app = Apparatus(restitution=0.48, restitution_speed_exponent=0.25, restitution_reference_speed_m_s=1.7)
    assert app.restitution_at(0.48, 1.7) == pytest.approx(0.48)
    assert app.restitution_at(0.48, 3.4) == pytest.approx(0.48 * 2**-0.25)
    assert app.restitution_at(0.48, 1.7 / 16) == pytest.approx(0.96)
    assert app.restitution_at(0.9, 0.01) == 1.0
    assert Apparatus().restitution_at(0.48, 0.2) == 0.48
    with pytest.raises(ValueError, match="restitution_speed_exponent"):
        Apparatus.from_dict({"restitution_speed_exponent": 1.0})
    # a puck dropped on a fixed arm: the impact's e is that of its approach speed
    sim = Wiper(app)
    th = math.radians(40.0)
    arms = {"left": FixedArm(th), "right": FixedArm(-th)}
    u, n = arm_frame(th, "left")
    for speed in (0.8, 2.5):
        p0 = app.pivot("left") + 0.5 * u + (app.radius + 0.001) * n
        ev = sim.next_event(0.0, p0, -speed * n, arms, t_max=1.0)
        assert ev.kind == "impact" and ev.side == "left"
        u_n = -float(ev.v_minus @ n)
        assert ev.restitution == pytest.approx(0.48 * (u_n / 1.7) ** -0.25, rel=1e-12)
        assert ev.v_plus @ n == pytest.approx(ev.restitution * u_n, rel=1e-12)


def test_newton_impact_kernel_1d_matches_eq_3_3():
    vp = newton_impact(np.array([-2.0]), np.array([1.0]), np.array([0.5]), 0.48)
    assert vp[0] == pytest.approx(0.5 - 0.48 * (-2.0 - 0.5))


def test_puck_lost_past_tip_and_frame_contact():
    app = Apparatus()
    sim = Wiper(app)
    arms = {"left": FixedArm(math.radians(40)), "right": FixedArm(math.radians(-40))}
    # shot steeply upwards: meets the top wall of the frame
    ev = sim.next_event(0.0, [0.0, 0.3], [0.0, 3.0], arms, t_max=5.0)
    assert ev.kind == "frame" and ev.v_plus[1] < 0
    # falls straight down between the pivots
    ev = sim.next_event(0.0, [0.0, 0.3], [0.0, 0.0], arms, t_max=5.0)
    assert ev.kind == "lost" and ev.reason == "fell_out"
    # aimed above the left arm's tip
    ev = sim.next_event(0.0, [0.0, 0.9], [-2.0, 0.5], arms, t_max=5.0)
    assert ev.kind == "lost" and ev.reason == "past_tip"


def _spectral_radius_of_map(bb, phi, s, v, eps=1e-7):
    """Jacobian of the simulated Poincaré map at the fixed point (state: phase
    of impact, post-impact velocity), by central differences."""
    w = bb.w

    def F(x):
        t0 = x[0] / w
        b0 = bb.A * math.sin(w * t0)
        t1, s1, v1 = bb.step(t0, b0, x[1])
        return np.array([w * t1 - 2 * math.pi, v1])

    x0 = np.array([phi, v])
    np.testing.assert_allclose(F(x0), x0, atol=1e-8)  # it is a fixed point of the simulation
    J = np.zeros((2, 2))
    for j in range(2):
        dx = np.zeros(2)
        dx[j] = eps
        J[:, j] = (F(x0 + dx) - F(x0 - dx)) / (2 * eps)
    return max(abs(np.linalg.eigvals(J)))


@pytest.mark.parametrize("e", [0.48, 0.7])
def test_bouncing_ball_period_one_stability_bounds(e):
    g, w = 9.81, 2 * math.pi * 2.0
    lo, hi = stability_bounds(e, g)
    for factor in (1.02, 1.2, 1.5):  # inside, above the lower bound
        A = factor * lo / w**2
        if A * w * w >= hi:
            continue
        bb = BouncingBall(A, w, e, g)
        phi, s, v = period_one(A, w, e, g)
        assert _spectral_radius_of_map(bb, phi, s, v) < 1
    for factor in (0.98, 0.9, 0.8):  # inside, below the upper bound
        A = factor * hi / w**2
        bb = BouncingBall(A, w, e, g)
        phi, s, v = period_one(A, w, e, g)
        assert _spectral_radius_of_map(bb, phi, s, v) < 1
    for factor in (1.02, 1.1, 1.3):  # above the upper bound: unstable
        A = factor * hi / w**2
        bb = BouncingBall(A, w, e, g)
        phi, s, v = period_one(A, w, e, g)
        assert _spectral_radius_of_map(bb, phi, s, v) > 1
    for factor in (0.98, 0.9, 0.7):  # below the lower bound: no period-one orbit
        A = factor * lo / w**2
        with pytest.raises(ValueError):
            period_one(A, w, e, g)
        bb = BouncingBall(A, w, e, g)
        # launched with the period-one velocity at the best phase (racket at full speed),
        # the bounce does not keep the racket period
        out = bb.simulate(0.0, 0.0, math.pi * g / w, 60)
        dts = np.diff(np.r_[0.0, out[:, 0]]) if len(out) else np.array([0.0])
        assert len(out) < 60 or np.max(np.abs(dts[-20:] - 2 * math.pi / w)) > 1e-3


def test_bouncing_ball_converges_inside_bounds():
    g, w, e = 9.81, 2 * math.pi * 2.0, 0.48
    lo, hi = stability_bounds(e, g)
    A = 0.5 * (lo + hi) / w**2
    bb = BouncingBall(A, w, e, g)
    phi, s, v = period_one(A, w, e, g)
    out = bb.simulate(phi / w, s, v * 1.03, 150)
    assert len(out) == 150
    assert abs(out[-1, 2] - v) < 1e-6
    assert np.allclose(np.diff(out[-10:, 0]), 2 * math.pi / w, atol=1e-7)


@pytest.mark.parametrize("first", [0.05, 0.3, 0.9, 3.0])
def test_scanning_a_first_part_does_not_change_the_event(first):
    """Scanning first up to before the contact (the rest is then scanned), just past it, or
    past the first chunk finds the event of the default scan, bit for bit."""
    app = Apparatus()
    th = math.radians(40.0)
    arms = {
        "left": FixedArm(th),
        "right": FunctionArm(lambda t: (-th + 0.05 * np.sin(3 * t), 0.15 * np.cos(3 * t), -0.45 * np.sin(3 * t))),
    }
    p0, v0, T = period_one_state(app, th, 0.5)
    sim = Wiper(app)
    ref = sim.next_event(0.0, p0, v0 * 1.02, arms, t_max=3.0)
    got = sim.next_event(0.0, p0, v0 * 1.02, arms, t_max=3.0, scan_first_s=first)
    assert ref.kind == got.kind == "impact" and ref.side == got.side == "right"
    assert 0.3 < ref.t < 0.9
    assert got.t == ref.t  # the same bracket, so the same root
    np.testing.assert_array_equal(got.v_plus, ref.v_plus)


def test_period_one_orbits_scale_with_the_impact_radius():
    """The wedge's period-one orbits at one aperture form a family: lengths x lam, times x sqrt(lam),
    the mid-flight energy x lam (exact with the pivots at the origin and a point puck). On the
    default table (pivots +-5 cm, puck radius 3.6 cm) the energy still grows as fast as the radius
    near the thesis's orbits (d ln E / d ln r 0.9-1.1): a flight with more energy ends higher up the
    arm (docs/model-measurements.md section 12)."""
    from juggle.synthetic.controller import steady_state, steady_state_at_angle

    ideal = Apparatus(pivot_x_m=(0.0, 0.0), puck_diameter_m=1e-9)
    a = steady_state(ideal, 0.5, 0.8)
    lam = 1.3
    b = steady_state(ideal, 0.5 * lam, 0.8 * math.sqrt(lam))
    assert b.theta_c == pytest.approx(a.theta_c, abs=1e-9)
    assert b.mu == pytest.approx(a.mu, abs=1e-9)
    assert b.energy / a.energy == pytest.approx(lam, rel=1e-9)
    app = Apparatus()
    for tempo_s, theta_deg in ((0.4, 22.0), (0.6, 32.0), (0.8, 42.0), (1.0, 50.0)):
        o = steady_state_at_angle(app, math.radians(theta_deg), tempo_s)
        o2 = steady_state_at_angle(app, math.radians(theta_deg), tempo_s * math.sqrt(1.05))
        ratio = math.log(o2.energy / o.energy) / math.log(o2.r_c / o.r_c)
        assert 0.9 < ratio < 1.1, (tempo_s, ratio)


@pytest.mark.parametrize("tempo_s", [0.4, 0.6, 0.8, 1.0])
def test_at_one_tempo_too_the_orbits_energy_follows_the_impact_radius(tempo_s):
    """Along the other family, the period-one orbits of one flight time (the aperture varying), the
    radius also grows about as fast as the mid-flight energy on the default table (d ln r / d ln E
    0.95-1.1 at 0.5-0.62 m): whichever way a flight's energy varies, its impact moves up the arm in
    proportion (docs/model-measurements.md section 12)."""
    from juggle.synthetic.controller import steady_state

    app = Apparatus()
    for r in (0.5, 0.56, 0.62):
        a, b = steady_state(app, r, tempo_s), steady_state(app, r * 1.01, tempo_s)
        assert b.theta_c < a.theta_c  # the same tempo further up the arm: a narrower aperture
        slope = math.log(1.01) / math.log(b.energy / a.energy)
        assert 0.95 < slope < 1.1, (tempo_s, r, slope)
