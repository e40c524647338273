"""Eyes-closed CPG re-plans (synthetic.trajectories.SineChain "oscillator"
blend, eq. 7.8 done continuously): derivatives, end states, the bounded phase
rate, and the near stop the position blend makes that the oscillator does not."""

import math

import numpy as np
import pytest

from synthetic.controller import Controller, steady_state
from synthetic.physics import Apparatus
from synthetic.subject import SubjectParams
from synthetic.trajectories import SineChain

W = math.pi / 0.4           # 400-ms tempo: omega = pi / dt*
T_BLEND, WIDTH = 1.0, 0.3


def _chain(blend, dphase_deg, a1=0.12, dc=0.0, rate_limit=None):
    """Two sinusoid plans, the second phase-shifted by dphase (deg), blended over [1.0, 1.3] s."""
    sc = SineChain(0.3)
    sc.add_plan(0.0, 0.01, 0.3, 0.08, W, 0.2, 0.2, blend="position")
    r1 = 0.2 - math.radians(dphase_deg) / W        # psi_1 - psi_0 = dphase
    sc.add_plan(T_BLEND, WIDTH, 0.3 + dc, a1, W, r1, 0.2, blend=blend, rate_limit=rate_limit)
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
        assert sc.eval(tt) == pytest.approx((c + amp * math.sin(x), amp * W * math.cos(x),
                                             -amp * W * W * math.sin(x)), abs=1e-12)


def test_oscillator_phase_moves_at_most_at_the_rate_limit_and_keeps_the_bounded_plan():
    lim = 0.5
    sc = _chain("oscillator", -80.0, rate_limit=lim)
    psi = lambda P: P[4] - P[2] * P[3]
    dpsi = (psi(sc.P[2]) - psi(sc.P[1]) + math.pi) % (2 * math.pi) - math.pi
    # bounded to lim * omega * W / 1.875 (the quintic's peak rate), with the sign of the request
    assert dpsi == pytest.approx(-lim * W * WIDTH / 1.875, rel=1e-12)
    # instantaneous frequency d(phase)/dt from the analytic signal of the blend: never below (1 - lim) omega
    t = np.linspace(T_BLEND, T_BLEND + WIDTH, 3001)
    s = (t - T_BLEND) / WIDTH
    sd = 30 * s ** 2 * (1 - s) ** 2 / WIDTH
    assert (W + sd * dpsi).min() == pytest.approx((1 - lim) * W, rel=1e-3)
    # within the bound the request is kept
    sc2 = _chain("oscillator", -10.0, rate_limit=lim)
    assert psi(sc2.P[2]) == pytest.approx(psi(_chain("oscillator", -10.0).P[2]))


def test_position_blend_stalls_where_the_oscillator_blend_does_not():
    """A late re-plan (phase -60 deg, amplitude x1.5): superimposing the two
    sinusoids brings the arm to a near stop (|v| < 5 deg/s and |a| < 20 deg/s^2,
    the activity criterion, SPEC §4.7); modulating the oscillator keeps it moving."""
    t = np.linspace(T_BLEND, T_BLEND + WIDTH, 30001)

    def rest_ms(sc):
        m, v, a = sc.eval_array(t)
        still = (np.abs(np.degrees(v)) < 5) & (np.abs(np.degrees(a)) < 20)
        return still.sum() * (t[1] - t[0]) * 1000

    found = False
    for dph in (-40.0, -50.0, -60.0, -70.0):
        p, o = rest_ms(_chain("position", dph, a1=0.12)), rest_ms(_chain("oscillator", dph, a1=0.12, rate_limit=0.5))
        assert o == 0.0
        found |= p > 0
    assert found


def test_plans_fall_back_to_position_blend_when_the_oscillator_is_undefined():
    sc = SineChain(0.0)
    sc.add_plan(0.0, 0.01, 0.0, 0.1, W, 0.0, 0.0)
    sc.add_plan(1.0, 0.3, 0.0, 0.1, 1.1 * W, 0.0, 0.0, blend="oscillator")   # another frequency
    sc.add_plan(2.0, 0.3, 0.0, -0.1, 1.1 * W, 0.0, 0.0, blend="oscillator")  # amplitude changes sign
    assert sc.K == ["position", "position", "position", "position"]
    with pytest.raises(ValueError):
        sc.add_plan(3.0, 0.3, 0.0, 0.1, W, 0.0, 0.0, blend="spline")


@pytest.mark.parametrize("vision", [True, False])
def test_controller_blends_by_vision(vision):
    app = Apparatus()
    subj = SubjectParams(switch_tempo_ms=5000.0, phase_rate_limit_novision=0.4)
    ss = steady_state(app, subj.r_star_m, 0.4)
    c = Controller(app, subj, ss, vision, 1.0, np.arange(0.1, 10, 0.4), [(0.0, 10.0)] if vision else [],
                   np.random.default_rng(0))
    p, v = ss.point("left"), ss.out_velocity("left")
    c.plan(0.0, p, v, "right", "left")
    kinds = c.sine["right"].K[1:] + c.sine["left"].K[1:]
    assert kinds == (["position"] * 2 if vision else ["oscillator"] * 2)
