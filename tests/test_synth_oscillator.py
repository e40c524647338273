"""Eyes-closed CPG re-plans (synthetic.trajectories.SineChain "oscillator"
blend, eq. 7.8 done continuously): derivatives, end states, the phase path,
and the bimanual coupling of the re-aims."""

import math

import numpy as np
import pytest
from juggle.synthetic.controller import Controller, ControllerParams, steady_state
from juggle.synthetic.physics import Apparatus
from juggle.synthetic.subject import SubjectParams
from juggle.synthetic.trajectories import SineChain

W = math.pi / 0.4  # 400-ms tempo: omega = pi / dt*
RAMP = ControllerParams.defaults().oscillator_ramp_frac
T_BLEND, WIDTH = 1.0, 0.3


def _chain(blend, dphase_deg, a1=0.12, dc=0.0):
    """Two sinusoid plans, the second phase-shifted by dphase (deg), blended over [1.0, 1.3] s."""
    sc = SineChain(0.3, RAMP)
    sc.add_plan(0.0, 0.01, 0.3, 0.08, W, 0.2, 0.2, blend="position")
    r1 = 0.2 - math.radians(dphase_deg) / W  # psi_1 - psi_0 = dphase
    sc.add_plan(T_BLEND, WIDTH, 0.3 + dc, a1, W, r1, 0.2, blend=blend)
    return sc


@pytest.mark.parametrize("dphase", [-80.0, -20.0, 35.0])
def test_oscillator_blend_derivatives_and_end_states(dphase):
    sc = _chain("oscillator", dphase, dc=0.02)
    t = np.linspace(0.5, 2.0, 150001)
    m, v, a = sc.eval_array(t)
    np.testing.assert_allclose(np.gradient(m, t)[2:-2], v[2:-2], atol=2e-5)
    np.testing.assert_allclose(np.gradient(v, t)[2:-2], a[2:-2], atol=2e-3)
    scal = np.array([sc.eval(x) for x in t[::1013]])
    np.testing.assert_allclose(scal, np.column_stack([m, v, a])[::1013], atol=1e-12)
    # before the blend: the old plan; after it: exactly the new one
    c0, a0, w0, r0, p0 = sc.P[1]
    c1, a1, w1, r1, p1 = sc.P[2]
    for tt, (c, amp, r, p) in ((0.9, (c0, a0, r0, p0)), (1.35, (c1, a1, r1, p1))):
        x = W * (tt - r) + p
        assert sc.eval(tt) == pytest.approx(
            (c + amp * math.sin(x), amp * W * math.cos(x), -amp * W * W * math.sin(x)), abs=1e-12
        )


def test_oscillator_phase_takes_the_shorter_way_round():
    # a request of +300 deg is a delay of 60 deg: psi moves by -60 deg
    sc = _chain("oscillator", 300.0)
    q = sc._osc_params(2)
    assert math.degrees(q[6]) == pytest.approx(-60.0)
    # mid-blend the arm is at c(1/2) + a(1/2) sin(w t + psi0 - 30 deg) (independent evaluation)
    c0, a0, w0, r0, f0 = sc.P[1]
    c1, a1, _, _, _ = sc.P[2]
    tm = T_BLEND + WIDTH / 2
    x = w0 * (tm - r0) + f0 - math.radians(30.0)
    assert sc.eval(tm)[0] == pytest.approx(0.5 * (c0 + c1) + 0.5 * (a0 + a1) * math.sin(x), abs=1e-12)


def test_plans_fall_back_to_position_blend_when_the_oscillator_is_undefined():
    sc = SineChain(0.0, RAMP)
    sc.add_plan(0.0, 0.01, 0.0, 0.1, W, 0.0, 0.0)
    sc.add_plan(1.0, 0.3, 0.0, 0.1, 1.1 * W, 0.0, 0.0, blend="oscillator")  # another frequency
    sc.add_plan(2.0, 0.3, 0.0, -0.1, 1.1 * W, 0.0, 0.0, blend="oscillator")  # amplitude changes sign
    assert sc.K == ["position", "position", "position", "position"]
    with pytest.raises(ValueError):
        sc.add_plan(3.0, 0.3, 0.0, 0.1, W, 0.0, 0.0, blend="spline")


@pytest.mark.parametrize("vision", [True, False])
def test_controller_blends_by_vision(vision):
    app = Apparatus()
    subj = SubjectParams(switch_tempo_ms=5000.0)
    ss = steady_state(app, subj.r_star_m, 0.4)
    c = Controller(
        app, subj, ss, vision, 1.0, np.arange(0.1, 10, 0.4), [(0.0, 10.0)] if vision else [], np.random.default_rng(0)
    )
    p, v = ss.point("left"), ss.out_velocity("left")
    c.plan(0.0, p, v, "right", "left")
    kinds = c.sine["right"].K[1:] + c.sine["left"].K[1:]
    assert kinds == (["position"] * 2 if vision else ["oscillator"] * 2)


@pytest.mark.parametrize("vision,coupling", [(True, 0.0), (False, 1.0), (False, 0.4)])
def test_other_arm_centre_follows_the_re_aim_by_the_coupling(vision, coupling):
    """Bimanual coupling of the sustained re-aims: the other arm's sinusoid
    centre shifts by coupling x (mu_imp - mu*) in the same angular direction
    (parallel, wiper-like motion), so both arms' centres move together."""
    app = Apparatus()
    kw = {"aim_coupling": coupling} if vision else {"aim_coupling_novision": coupling}
    subj = SubjectParams(switch_tempo_ms=5000.0, aim_noise_deg=1.5, aim_gain=0.5, aim_gain_novision=0.5, **kw)
    ss = steady_state(app, subj.r_star_m, 0.4)
    c = Controller(
        app, subj, ss, vision, 1.0, np.arange(0.1, 10, 0.4), [(0.0, 10.0)] if vision else [], np.random.default_rng(3)
    )
    p, v = ss.point("left"), ss.out_velocity("left") * 1.08
    info = c.plan(0.0, p, v, "right", "left")
    d_aim = info["mu_plan"] - ss.arm_angle("right")
    assert abs(d_aim) > math.radians(0.2)  # a real re-aim to follow
    c_side, a_side = c.sine["right"].P[-1][:2]
    c_other, a_other = c.sine["left"].P[-1][:2]
    phi = c.phi
    # side: centre such that the arm is at mu_imp at the impact phase
    assert c_side + a_side * math.sin(phi) == pytest.approx(info["mu_plan"], abs=1e-12)
    assert a_other == pytest.approx(-a_side)  # same speed, mirrored push
    expected = ss.arm_angle("left") + a_side * math.sin(phi) + coupling * d_aim
    assert c_other == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("coupling", [1.0, 0.0])
def test_learned_aperture_opens_both_arms_and_is_not_coupled_as_a_parallel_shift(coupling):
    """Eyes closed, the aperture learned from the heard flight times
    (Controller.aim_bias, + = wider) is symmetric: the coming impact's arm is
    aimed wider by it, the other arm's centre is set wider by it too (its own
    angle sign), and only the rest of the re-aim is passed on as the
    parallel coupled shift. (Passing the whole aim on made the other arm's
    centre close by the bias each half-cycle and open again at its own
    re-plan.)"""
    app = Apparatus()
    subj = SubjectParams(
        switch_tempo_ms=5000.0, aim_noise_deg=1.5, aim_gain_novision=0.5, aim_coupling_novision=coupling
    )
    ss = steady_state(app, subj.r_star_m, 0.4)
    bias = 0.02
    out = {}
    for b in (0.0, bias):
        c = Controller(app, subj, ss, False, 1.0, np.arange(0.1, 10, 0.4), [], np.random.default_rng(3))
        c.aim_bias = b
        p, v = ss.point("left"), ss.out_velocity("left") * 1.08
        info = c.plan(0.0, p, v, "right", "left")
        out[b] = (info["mu_plan"], c.sine["left"].P[-1][0], c.sine["left"].P[-1][1], c.phi)
    mu0, c_other0, a_other0, phi = out[0.0]
    mu1, c_other1, a_other1, _ = out[bias]
    # the right arm (negative angle) opens by the bias: its angle at impact is more negative
    assert mu1 - mu0 == pytest.approx(-bias, abs=1e-9)
    d_aim = mu1 - ss.arm_angle("right")  # the whole re-aim, bias included
    # the left arm's centre: wider by the bias (+), plus the parallel part of the re-aim only
    expected = ss.arm_angle("left") + bias - a_other1 * math.sin(phi) + coupling * (d_aim + bias)
    assert c_other1 == pytest.approx(expected, abs=1e-12)
    # and with the same plan otherwise, the bias moves the left centre by +bias whatever the coupling
    assert c_other1 - c_other0 == pytest.approx(bias - (a_other1 - a_other0) * math.sin(phi), abs=1e-9)


@pytest.mark.parametrize("r", [0.1, 0.2, 0.4])
def test_phase_ramp_is_c2_with_an_even_rate(r):
    from juggle.synthetic.trajectories import _phase_ramp

    s = np.linspace(0.0, 1.0, 200001)
    u, g, dg = _phase_ramp(s, r)
    assert u[0] == 0.0 and u[-1] == pytest.approx(1.0, abs=1e-12)
    assert g[0] == 0.0 and g[-1] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(np.gradient(u, s)[1:-1], g[1:-1], atol=1e-7)
    np.testing.assert_allclose(np.gradient(g, s)[1:-1], dg[1:-1], atol=2e-3 / r)
    # constant rate 1 / (1 - r) between the ramps (the quintic peaks at 1.875)
    mid = (s > r) & (s < 1 - r)
    np.testing.assert_allclose(g[mid], 1.0 / (1.0 - r), rtol=1e-12)
    assert g.max() == pytest.approx(1.0 / (1.0 - r))
    # scalar and array evaluations agree
    for x in (0.03, 0.5, 0.97):
        assert _phase_ramp(x, r) == pytest.approx(tuple(a[int(round(x * 200000))] for a in (u, g, dg)), abs=1e-9)


@pytest.mark.parametrize("tempo_ms,vision", [(400.0, True), (650.0, False), (1000.0, True), (1000.0, False)])
def test_angle_paths_are_the_eval_angle_bit_for_bit(tempo_ms, vision):
    """The contact search's angle-only paths give the very values of ``eval_array``
    and ``eval`` on arms a simulation built (strokes, sinusoids, both blends, mixtures)."""
    from juggle.synthetic.controller import simulate_recording

    sim = simulate_recording(Apparatus(), SubjectParams(), tempo_ms, vision, 12.0, np.random.default_rng(5))
    t = np.linspace(-0.5, 12.5, 13001)
    kinds = set()
    for arm in sim.arms.values():
        kinds.add(type(arm).__name__)
        for part in (arm, getattr(arm, "stroke", None), getattr(arm, "sine", None)):
            if part is None:
                continue
            for a, b in ((0, t.size), (3000, 3400), (6000, 6001)):
                ref = part.eval_array(t[a:b])[0]
                got = part.angle_array(t[a:b])
                assert got.shape == ref.shape
                assert np.array_equal(got, ref), type(part).__name__
            ts = t[::7]
            scalar = np.array([part.angle(float(x)) for x in ts])
            assert np.array_equal(scalar, np.array([part.eval(float(x))[0] for x in ts])), type(part).__name__
    assert kinds == {"MixedArm"}
    chains = [arm.sine for arm in sim.arms.values()]
    assert any(len(c.T) > 3 for c in chains)
    assert any("oscillator" in c.K for c in chains) or any("position" in c.K[1:] for c in chains)


def test_oscillator_blend_acceleration_stays_within_the_analysis_band():
    """A 400-ms re-plan blended over 240 ms (the window between the re-plan delay and the same
    margin before the next impact) with a 35° phase change, a 10 % larger amplitude and a 0.02-rad
    centre shift: its acceleration, low-passed as the analysis low-passes the arm angle (4th-order
    Butterworth forward-backward at 15 Hz, `FilterConfig.arm_impact_cutoff_hz`), differs from the
    true one by at most a fifth of the blend's largest acceleration change at the default ramp
    share (0.13 measured: 64 °/s²), so that an impact near the blend has an acceleration a
    marker-based analysis can measure. With the rate ramps over the first and last 20 % of the
    blend instead of 35 % the difference is 0.36 of it (272 °/s²)."""
    from scipy.signal import butter, sosfiltfilt

    def low_pass_loss(r):
        sc = SineChain(0.3, r)
        sc.add_plan(0.0, 0.01, 0.3, 0.08, W, 0.2, 0.2, blend="position")
        sc.add_plan(1.0, 0.24, 0.32, 0.088, W, 0.2 - math.radians(35.0) / W, 0.2, blend="oscillator")
        t = np.arange(0.0, 2.5, 1 / 200.0)
        mu, _, acc = sc.eval_array(t)
        acc_f = np.gradient(np.gradient(sosfiltfilt(butter(4, 15.0, fs=200.0, output="sos"), mu), t), t)
        steady = -0.08 * W * W * np.sin(W * (t - 0.2) + 0.2)  # the plan the blend leaves
        blend = (t > 0.9) & (t < 1.4)
        return float(np.max(np.abs(acc_f - acc)[blend]) / np.max(np.abs(acc - steady)[blend]))

    assert RAMP == 0.35
    assert low_pass_loss(RAMP) < 0.2
    assert low_pass_loss(0.2) > 0.3


def test_sine_chain_rejects_a_ramp_share_outside_its_range():
    for bad in (0.0, 0.6):
        with pytest.raises(ValueError, match="ramp share"):
            SineChain(0.0, bad)
