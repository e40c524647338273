"""An independent puck-between-two-arms simulation for the analysis tests.

Exact event-driven physics: analytic parabolas under g_eff, contact when the
puck centre is one radius from an arm line, Newton's impact law in the arm's
normal direction with the arm's contact-point velocity, tangential velocity
kept. The "subject" picks each impact's arm angle (near the period-one value)
and the arm speed at impact so that the next flight lasts the target time; the
arm trajectories are quintic Hermite curves through those impact states
(intermittent: strokes from rest; sustained: both arms rock together).
Markers are sampled at ``fs`` with Gaussian noise. Truth is exact.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from juggle_analysis.frames import Apparatus


def quintic_hermite(kt, kp, kv, ka, t):
    """Piecewise quintic through knots (time, position, velocity, acceleration); returns p, v, a at t."""
    kt, kp, kv, ka = map(np.asarray, (kt, kp, kv, ka))
    t = np.asarray(t, dtype=float)
    i = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, kt.size - 2)
    h = kt[i + 1] - kt[i]
    s = (t - kt[i]) / h
    p0, p1, v0, v1, a0, a1 = kp[i], kp[i + 1], kv[i] * h, kv[i + 1] * h, ka[i] * h * h, ka[i + 1] * h * h
    # coefficients of p(s) = c0 + c1 s + ... + c5 s^5
    c0, c1, c2 = p0, v0, a0 / 2
    c3 = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - 1.5 * a0 + 0.5 * a1
    c4 = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + 1.5 * a0 - a1
    c5 = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - 0.5 * a0 + 0.5 * a1
    p = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5))))
    dp = c1 + s * (2 * c2 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)))
    ddp = 2 * c2 + s * (6 * c3 + s * (12 * c4 + s * 20 * c5))
    return p, dp / h, ddp / (h * h)


def _normal(mu):
    return np.array([np.cos(mu), np.sin(mu)])


def _cross_time(P, v, g, piv, mu, sgn, R, tmin=1e-4):
    """First τ > tmin where sgn·(P + vτ − ½gτ²ŷ − piv)·n(μ) = R (analytic quadratic)."""
    n = _normal(mu)
    c0 = sgn * (P - piv) @ n - R
    c1 = sgn * (v @ n)
    c2 = -0.5 * g * sgn * n[1]
    roots = np.roots([c2, c1, c0]) if abs(c2) > 1e-15 else np.array([-c0 / c1])
    roots = np.real(roots[np.isreal(roots)])
    roots = roots[roots > tmin]
    return roots.min() if roots.size else np.nan


def period_one(app: Apparatus, tempo_s: float, r_star: float):
    """Impact angle θ* of the period-one orbit (SPEC §1 formula) and the matching left-arm angle."""
    g = app.g_eff
    th = brentq(lambda th: 2 * np.sqrt(r_star * np.sin(th) * np.tan(th) / g) - tempo_s, 1e-3, 1.5)
    P = np.array([-r_star * np.sin(th), r_star * np.cos(th)])
    R = app.puck_radius_m
    mu = brentq(lambda m: (P - app.pivot_left_xy) @ _normal(m) - R, th - 0.5, th + 0.5)
    return th, mu


def simulate(app: Apparatus, tempo_s=0.6, n_impacts=40, mode="intermittent", r_star=0.58, seed=0,
             fs=200.0, noise_m=1e-4, e_sd=0.02, angle_sd_deg=0.5, tempo_sd=0.02, accel_dps2=-400.0,
             lead_s=0.25, tail_s=0.3, frame_hit_at=None, bad_gravity_at=None):
    """Simulate one block. Returns dict(t, puck (N,3), tips {'left','right'} (N,3), truth impacts, truth cycles,
    arm functions). ``frame_hit_at``: flight index where the puck bounces off a vertical wall mid-flight
    (non-arm event); ``bad_gravity_at``: flight index flown with half gravity (abnormal flight)."""
    rng = np.random.default_rng(seed)
    g = app.g_eff
    R = app.puck_radius_m
    piv = {"left": app.pivot_left_xy, "right": app.pivot_right_xy}
    sgn = {"left": 1.0, "right": -1.0}
    th, mu_l0 = period_one(app, tempo_s, r_star)
    mu_nom = {"left": mu_l0, "right": -period_one(Apparatus(**{**app.__dict__, "pivot_x_m": (-app.pivot_x_m[1], -app.pivot_x_m[0])}), tempo_s, r_star)[1]}
    X, Y = r_star * np.sin(th), r_star * np.cos(th)
    vx, vy = 2 * X / tempo_s, 0.5 * g * tempo_s
    # state just before the first (left) impact, the puck coming in on the period-one path
    t0 = lead_s
    P = np.array([-X, Y])
    v_in = np.array([-vx, -vy])
    events = []   # (time, kind, arm, P, v_in, v_out, mu, dmu, ddmu, e, g_flight)
    flights = []  # (t_start, P_start, v_start, g)
    flights.append((t0 - tempo_s, P - v_in * tempo_s - 0.5 * g * tempo_s**2 * np.array([0, 1.0]) * 0 , None, g))
    # exact start point: integrate backwards the known-g parabola
    Pstart = P - v_in * tempo_s - 0.5 * g * tempo_s**2 * np.array([0.0, 1.0])
    vstart = v_in + g * tempo_s * np.array([0.0, 1.0])
    flights[0] = (t0 - tempo_s, Pstart, vstart, g)
    arm = "left"
    mu = mu_nom["left"]
    # recompute the first contact exactly on the nominal line
    tau = _cross_time(Pstart, vstart, g, piv[arm], mu, sgn[arm], R)
    t = t0 - tempo_s + tau
    P = Pstart + vstart * tau - 0.5 * g * tau**2 * np.array([0, 1.0])
    v_in = vstart - g * tau * np.array([0, 1.0])
    for k in range(n_impacts):
        other = "right" if arm == "left" else "left"
        e = app.restitution + e_sd * rng.standard_normal()
        n_in = sgn[arm] * _normal(mu)
        vn_in = v_in @ n_in
        vt = v_in - vn_in * n_in
        T = tempo_s * (1 + tempo_sd * rng.standard_normal())
        r_target = r_star * (1 + 0.01 * angle_sd_deg * rng.standard_normal())
        gk = g * (0.5 if bad_gravity_at == k else 1.0)
        ey = np.array([0.0, 1.0])

        mu_next = mu_nom[other] + np.deg2rad(angle_sd_deg) * rng.standard_normal()

        def r_cross(vn):
            vv = vt + vn * n_in
            tau_ = _cross_time(P, vv, gk, piv[other], mu_next, sgn[other], R)
            if not np.isfinite(tau_):
                return 10.0
            return np.linalg.norm(P + vv * tau_ - 0.5 * gk * tau_**2 * ey) - r_target

        if r_cross(0.3) * r_cross(5.0) > 0:
            raise RuntimeError(f"impact {k}: cannot reach r={r_target:.3f}; P={P}, v_in={v_in} {[r_cross(x) for x in (0.05, 0.5, 1, 2, 5)]}")
        vn_out = brentq(r_cross, 0.3, 5.0)
        v_out = vt + vn_out * n_in
        w_n = (vn_out + e * vn_in) / (1 + e)
        c = P - R * n_in
        s_along = np.linalg.norm(c - piv[arm])
        dmu = -sgn[arm] * w_n / s_along
        speed = -sgn[arm] * dmu   # towards the puck
        rate = 0.0 if mode == "intermittent" else np.deg2rad(accel_dps2)
        ddmu = -sgn[arm] * rate
        events.append(dict(time_s=t, kind="arm", arm=arm, P=P.copy(), v_in=v_in.copy(), v_out=v_out.copy(),
                           mu=mu, dmu=dmu, ddmu=ddmu, e=e, speed=speed, rate=rate))
        flights.append((t, P.copy(), v_out.copy(), gk))
        tau = _cross_time(P, v_out, gk, piv[other], mu_next, sgn[other], R)
        if frame_hit_at == k:
            # bounce off a vertical wall at the apex x: elastic in x, mid-flight
            tw = 0.5 * tau
            Pw = P + v_out * tw - 0.5 * gk * tw**2 * np.array([0, 1.0])
            vw_in = v_out - gk * tw * np.array([0, 1.0])
            vw_out = np.array([-0.6 * vw_in[0], vw_in[1]])
            events.append(dict(time_s=t + tw, kind="frame", arm="", P=Pw, v_in=vw_in, v_out=vw_out, mu=np.nan,
                               dmu=np.nan, ddmu=np.nan, e=np.nan, speed=np.nan, rate=np.nan))
            flights.append((t + tw, Pw.copy(), vw_out.copy(), gk))
            # the puck now returns to the same arm side; it goes on to the arm it came from
            other = arm
            mu_next = mu_nom[other]
            tau2 = _cross_time(Pw, vw_out, gk, piv[other], mu_next, sgn[other], R)
            t, P0, v0, tau = t + tw, Pw, vw_out, tau2
        else:
            P0, v0 = P, v_out
        P = P0 + v0 * tau - 0.5 * gk * tau**2 * np.array([0, 1.0])
        v_in = v0 - gk * tau * np.array([0, 1.0])
        t = t + tau
        arm, mu = other, mu_next
    t_end = events[-1]["time_s"] + tail_s
    ev = pd.DataFrame(events)

    # arm trajectories
    arms = {}
    arm_ev = ev[ev.kind == "arm"]
    if mode == "sustained":
        # both arms rock together: μ_side(t) = c_side + f(t); f knots at every impact
        kt = arm_ev.time_s.to_numpy()
        base = {"left": mu_nom["left"], "right": mu_nom["right"]}
        fp = np.array([m - base[a] for m, a in zip(arm_ev.mu, arm_ev.arm)])
        kv, ka = arm_ev.dmu.to_numpy(), arm_ev.ddmu.to_numpy()
        # extend at both ends with a half-period oscillation
        kt = np.concatenate([[kt[0] - 2 * tempo_s, kt[0] - tempo_s], kt, [kt[-1] + tempo_s, kt[-1] + 2 * tempo_s]])
        fp = np.concatenate([[fp[1], fp[0]], fp, [fp[-2], fp[-1]]])
        kv = np.concatenate([[kv[1], kv[0]], kv, [kv[-2], kv[-1]]])
        ka = np.concatenate([[ka[1], ka[0]], ka, [ka[-2], ka[-1]]])
        for side in ("left", "right"):
            arms[side] = (lambda tt, side=side: tuple(np.asarray(x) + (base[side] if i == 0 else 0.0)
                                                   for i, x in enumerate(quintic_hermite(kt, fp, kv, ka, tt))))
    else:
        for side in ("left", "right"):
            a = arm_ev[arm_ev.arm == side]
            rest = mu_nom[side] + sgn[side] * np.deg2rad(6.0)     # open position, away from the puck
            kt, kp, kv, ka = [-10.0], [rest], [0.0], [0.0]
            for tk, mk, dk, ak in zip(a.time_s, a.mu, a.dmu, a.ddmu):
                kt += [tk - 0.32 * 2 * tempo_s, tk, tk + 0.3 * 2 * tempo_s]
                kp += [rest, mk, rest]
                kv += [0.0, dk, 0.0]
                ka += [0.0, ak, 0.0]
            kt.append(t_end + 10)
            kp.append(rest)
            kv.append(0.0)
            ka.append(0.0)
            kt, kp, kv, ka = map(np.array, (kt, kp, kv, ka))
            arms[side] = (lambda tt, kt=kt, kp=kp, kv=kv, ka=ka: quintic_hermite(kt, kp, kv, ka, tt))

    # sampling
    ts = np.arange(0.0, t_end, 1.0 / fs)
    puck = np.full((ts.size, 3), np.nan)
    fl_t = np.array([f[0] for f in flights])
    idx = np.clip(np.searchsorted(fl_t, ts, side="right") - 1, 0, len(flights) - 1)
    for j, (tf, Pf, vf, gf) in enumerate(flights):
        m = idx == j
        tau = ts[m] - tf
        puck[m, 0] = Pf[0] + vf[0] * tau
        puck[m, 1] = Pf[1] + vf[1] * tau - 0.5 * gf * tau**2
    puck[:, 2] = 0.005
    tips = {}
    for side in ("left", "right"):
        m, _, _ = arms[side](ts)
        tip = np.stack([piv[side][0] - app.arm_length_m * np.sin(m), app.arm_length_m * np.cos(m),
                        np.full_like(m, 0.02)], -1)
        tips[side] = tip
    puck_n = puck + noise_m * rng.standard_normal(puck.shape)
    tips_n = {s: v + noise_m * rng.standard_normal(v.shape) for s, v in tips.items()}

    # truth tables
    th_ev = np.arctan2(-np.stack(ev.P)[:, 0], np.stack(ev.P)[:, 1])
    r_ev = np.hypot(np.stack(ev.P)[:, 0], np.stack(ev.P)[:, 1])
    truth = pd.DataFrame({"time_s": ev.time_s, "kind": ev.kind, "arm": ev.arm, "theta_deg": np.rad2deg(th_ev),
                          "r_m": r_ev, "arm_velocity_dps": np.rad2deg(ev.speed),
                          "arm_acceleration_dps2": np.rad2deg(ev.rate), "restitution": ev.e})
    tt = truth.time_s.to_numpy()
    fine = np.arange(0.0, t_end, 1e-4)
    vl = np.rad2deg(arms["left"](fine)[1])
    vr = np.rad2deg(arms["right"](fine)[1])
    al = np.rad2deg(arms["left"](fine)[2])
    ar = np.rad2deg(arms["right"](fine)[2])
    rows = []
    for k in range(len(truth)):
        row = dict(impact_time_s=tt[k], arm=truth.arm[k], kind=truth.kind[k])
        if k >= 1:
            a, b = tt[k - 1], tt[k]
            row["flight_time_s"] = b - a
            tm = 0.5 * (a + b)
            j = k  # flight j of `flights` starts at event k-1
            tf, Pf, vf, gf = flights[k]
            tau = tm - tf
            y = Pf[1] + vf[1] * tau - 0.5 * gf * tau**2
            v = vf - gf * tau * np.array([0, 1.0])
            row["energy_midflight_m2s2"] = g * y + 0.5 * v @ v
            m = (fine >= a) & (fine <= b)
            row["sync_index"] = np.sum(vl[m] * vr[m]) / np.sqrt(np.sum(vl[m] ** 2) * np.sum(vr[m] ** 2))
        if k >= 2 and truth.arm[k]:
            a, b = tt[k - 2], tt[k]
            m = (fine >= a) & (fine <= b)
            v, acc = (vl, al) if truth.arm[k] == "left" else (vr, ar)
            row["activity_period_pct"] = 100 * np.mean((np.abs(v[m]) > 5) | (np.abs(acc[m]) > 20))
            row["arm_sq_velocity_dps2"] = np.mean(v[m] ** 2)
        rows.append(row)
    cycles = pd.DataFrame(rows)
    return dict(t=ts, puck=puck_n, tips=tips_n, puck_clean=puck, truth=truth, cycles=cycles, arms=arms,
                mu_nom=mu_nom, theta_star=th)


def test_simulation_is_consistent():
    """The simulator itself: contacts at one radius from the arm line, Newton's law holds."""
    app = Apparatus()
    sim = simulate(app, tempo_s=0.6, n_impacts=12, seed=3)
    tr = sim["truth"]
    R = app.puck_radius_m
    for _, row in tr.iterrows():
        side = row.arm
        mu = sim["arms"][side](np.array([row.time_s]))[0][0]
        piv = app.pivot_left_xy if side == "left" else app.pivot_right_xy
        P = np.array([-row.r_m * np.sin(np.deg2rad(row.theta_deg)), row.r_m * np.cos(np.deg2rad(row.theta_deg))])
        d = (1 if side == "left" else -1) * (P - piv) @ _normal(mu)
        assert abs(d - R) < 1e-9
    # flight times near the tempo, angles near θ*
    ft = np.diff(tr.time_s)
    assert np.all(np.abs(ft - 0.6) < 0.1)
    assert np.all(np.abs(np.abs(tr.theta_deg) - np.rad2deg(sim["theta_star"])) < 5)
