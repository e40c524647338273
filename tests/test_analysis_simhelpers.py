"""An independent puck-between-two-arms simulation for the analysis tests.

Exact event-driven physics: analytic parabolas under g_eff, contact when the
puck centre is one radius from an arm line, Newton's impact law in the arm's
normal direction with the arm's contact-point velocity, tangential velocity
kept. The "subject" picks each impact's arm angle (near the period-one value)
and the arm speed at impact so that the next flight lasts the target time; the
arm trajectories are C3 degree-7 Hermite curves through those impact states
(intermittent: strokes from rest; sustained: both arms rock together).
Markers are sampled at ``fs`` with Gaussian noise. Truth is exact.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import brentq

from juggle_analysis.frames import Apparatus


def _septic_matrix():
    M = np.zeros((8, 8))
    for d in range(4):  # derivatives at s = 0
        M[d, d] = np.prod(np.arange(1, d + 1)) if d else 1.0
    for d in range(4):  # derivatives at s = 1
        for i in range(d, 8):
            M[4 + d, i] = np.prod(np.arange(i - d + 1, i + 1)) if d else 1.0
    return np.linalg.inv(M)


_MINV = _septic_matrix()


def hermite7(kt, kp, kv, ka, kj, t):
    """Piecewise degree-7 (C3) Hermite through knots (time, position, velocity, acceleration, jerk).

    Returns position, velocity and acceleration at t (exact derivatives of the polynomial)."""
    kt, kp, kv, ka, kj = map(lambda x: np.asarray(x, dtype=float), (kt, kp, kv, ka, kj))
    t = np.asarray(t, dtype=float)
    i = np.clip(np.searchsorted(kt, t, side="right") - 1, 0, kt.size - 2)
    h = kt[i + 1] - kt[i]
    b = np.stack(
        [kp[i], kv[i] * h, ka[i] * h**2, kj[i] * h**3, kp[i + 1], kv[i + 1] * h, ka[i + 1] * h**2, kj[i + 1] * h**3], -1
    )
    c = b @ _MINV.T
    s = (t - kt[i]) / h
    p = np.zeros_like(s)
    dp = np.zeros_like(s)
    ddp = np.zeros_like(s)
    for k in range(7, -1, -1):  # Horner, with the derivatives carried along
        ddp = ddp * s + 2 * dp
        dp = dp * s + p
        p = p * s + c[:, k]
    return p, dp / h, ddp / h**2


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


def simulate(
    app: Apparatus,
    tempo_s=0.6,
    n_impacts=40,
    mode="intermittent",
    r_star=0.58,
    seed=0,
    fs=200.0,
    noise_m=1e-4,
    e_sd=0.02,
    angle_sd_deg=0.5,
    tempo_sd=0.02,
    accel_dps2=-400.0,
    lead_s=0.25,
    tail_s=0.3,
    bad_gravity_at=None,
):
    """Simulate one block. Returns dict(t, puck (N,3), tips {'left','right'} (N,3), truth impacts, truth cycles,
    arm functions). ``bad_gravity_at``: flight index flown with half gravity (abnormal flight)."""
    rng = np.random.default_rng(seed)
    g = app.g_eff
    R = app.puck_radius_m
    piv = {"left": app.pivot_left_xy, "right": app.pivot_right_xy}
    sgn = {"left": 1.0, "right": -1.0}
    th, _ = period_one(app, tempo_s, r_star)
    X, Y = r_star * np.sin(th), r_star * np.cos(th)
    vx, vy = 2 * X / tempo_s, 0.5 * g * tempo_s
    ey = np.array([0.0, 1.0])
    events = []
    # the flight before the first (left) impact: the period-one path, exactly
    P0 = np.array([X, Y])
    v0 = np.array([-vx, vy])
    flights = [(lead_s - tempo_s, P0, v0, g)]
    arm = "left"
    T_prev = tempo_s

    def target(side):
        rr = r_star * (1 + 0.01 * angle_sd_deg * rng.standard_normal())
        tt = th + np.deg2rad(angle_sd_deg) * rng.standard_normal()
        x = -rr * np.sin(tt) if side == "left" else rr * np.sin(tt)
        return np.array([x, rr * np.cos(tt)])

    for k in range(n_impacts + 1):
        other = "right" if arm == "left" else "left"
        T_next = tempo_s * (1 + tempo_sd * rng.standard_normal())
        P_next = target(other)
        g_next = g * (0.5 if bad_gravity_at == k else 1.0)
        tf, Pf, vf, gf = flights[-1]

        def geom(tau):
            P = Pf + vf * tau - 0.5 * gf * tau**2 * ey
            vin = vf - gf * tau * ey
            vout = (P_next - P + 0.5 * g_next * T_next**2 * ey) / T_next
            dv = vout - vin
            n_in = dv / np.linalg.norm(dv)
            return (P - piv[arm]) @ n_in - R, P, vin, vout, n_in

        grid = np.linspace(0.4 * T_prev, 1.6 * T_prev, 121)
        vals = np.array([geom(x)[0] for x in grid])
        ch = np.flatnonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)
        if ch.size == 0:
            raise RuntimeError(f"impact {k}: no contact found")
        c0 = ch[np.argmin(np.abs(grid[ch] - T_prev))]
        tau = brentq(lambda x: geom(x)[0], grid[c0], grid[c0 + 1], xtol=1e-14)
        _, P, v_in, v_out, n_in = geom(tau)
        t = tf + tau
        if k == n_impacts:
            break
        mu = np.arctan2(sgn[arm] * n_in[1], sgn[arm] * n_in[0])
        e = app.restitution + e_sd * rng.standard_normal()
        vn_in = v_in @ n_in
        vn_out = v_out @ n_in
        w_n = (vn_out + e * vn_in) / (1 + e)
        c = P - R * n_in
        s_along = np.linalg.norm(c - piv[arm])
        dmu = -sgn[arm] * w_n / s_along
        speed = -sgn[arm] * dmu  # towards the puck
        rate = 0.0 if mode == "intermittent" else np.deg2rad(accel_dps2)
        ddmu = -sgn[arm] * rate
        events.append(
            dict(
                time_s=t,
                kind="arm",
                arm=arm,
                P=P.copy(),
                v_in=v_in.copy(),
                v_out=v_out.copy(),
                mu=mu,
                dmu=dmu,
                ddmu=ddmu,
                e=e,
                speed=speed,
                rate=rate,
            )
        )
        flights.append((t, P.copy(), v_out.copy(), g_next))
        arm, T_prev = other, T_next
    mu_nom = {
        "left": float(np.median([ev_["mu"] for ev_ in events if ev_["arm"] == "left"])),
        "right": float(np.median([ev_["mu"] for ev_ in events if ev_["arm"] == "right"])),
    }
    t_end = events[-1]["time_s"] + tail_s
    ev = pd.DataFrame(events)

    # arm trajectories
    arms = {}
    arm_ev = ev[ev.kind == "arm"]
    if mode == "sustained":
        # both arms rock together: μ_side(t) = c_side + f(t); f knots at every impact
        kt = arm_ev.time_s.to_numpy()
        base = {"left": mu_nom["left"], "right": mu_nom["right"]}
        fp = np.array([m - base[a] for m, a in zip(arm_ev.mu, arm_ev.arm, strict=True)])
        kv, ka = arm_ev.dmu.to_numpy(), arm_ev.ddmu.to_numpy()
        # extend at both ends with a half-period oscillation
        kt = np.concatenate([[kt[0] - 2 * tempo_s, kt[0] - tempo_s], kt, [kt[-1] + tempo_s, kt[-1] + 2 * tempo_s]])
        fp = np.concatenate([[fp[1], fp[0]], fp, [fp[-2], fp[-1]]])
        kv = np.concatenate([[kv[1], kv[0]], kv, [kv[-2], kv[-1]]])
        ka = np.concatenate([[ka[1], ka[0]], ka, [ka[-2], ka[-1]]])
        kj = -((np.pi / tempo_s) ** 2) * kv  # jerk of the local sinusoid: smooth (C3) rocking
        for side in ("left", "right"):
            arms[side] = lambda tt, side=side: tuple(
                np.asarray(x) + (base[side] if i == 0 else 0.0) for i, x in enumerate(hermite7(kt, fp, kv, ka, kj, tt))
            )
    else:
        for side in ("left", "right"):
            a = arm_ev[arm_ev.arm == side]
            rest = mu_nom[side] + sgn[side] * np.deg2rad(6.0)  # open position, away from the puck
            kt, kp, kv, ka, kj = [-10.0], [rest], [0.0], [0.0], [0.0]
            stroke = 0.32 * 2 * tempo_s
            for tk, mk, dk, ak in zip(a.time_s, a.mu, a.dmu, a.ddmu, strict=True):
                kt += [tk - stroke, tk, tk + stroke]
                kp += [rest, mk, rest]
                kv += [0.0, dk, 0.0]
                ka += [0.0, ak, 0.0]
                kj += [0.0, -((np.pi / stroke) ** 2) * dk, 0.0]  # velocity peak at impact
            kt.append(t_end + 10)
            kp.append(rest)
            kv.append(0.0)
            ka.append(0.0)
            kj.append(0.0)
            arms[side] = lambda tt, kt=kt, kp=kp, kv=kv, ka=ka, kj=kj: hermite7(kt, kp, kv, ka, kj, tt)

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
        tip = np.stack(
            [piv[side][0] - app.arm_length_m * np.sin(m), app.arm_length_m * np.cos(m), np.full_like(m, 0.02)], -1
        )
        tips[side] = tip
    puck_n = puck + noise_m * rng.standard_normal(puck.shape)
    tips_n = {s: v + noise_m * rng.standard_normal(v.shape) for s, v in tips.items()}

    # truth tables
    th_ev = np.arctan2(-np.stack(ev.P)[:, 0], np.stack(ev.P)[:, 1])
    r_ev = np.hypot(np.stack(ev.P)[:, 0], np.stack(ev.P)[:, 1])
    truth = pd.DataFrame(
        {
            "time_s": ev.time_s,
            "kind": ev.kind,
            "arm": ev.arm,
            "theta_deg": np.rad2deg(th_ev),
            "r_m": r_ev,
            "arm_velocity_dps": np.rad2deg(ev.speed),
            "arm_acceleration_dps2": np.rad2deg(ev.rate),
            "restitution": ev.e,
        }
    )
    tt = truth.time_s.to_numpy()
    fine = np.arange(0.0, t_end, 2e-4)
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
    return dict(
        t=ts,
        puck=puck_n,
        tips=tips_n,
        puck_clean=puck,
        truth=truth,
        cycles=cycles,
        arms=arms,
        mu_nom=mu_nom,
        theta_star=th,
    )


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


class FakeRecording:
    """Minimal stand-in for ``juggle_analysis.io.Recording``."""

    def __init__(self, markers, eye, sidecar):
        self._m, self._e, self.sidecar = markers, eye, sidecar
        self.stem = f"sub-{sidecar['subject']}_ses-{sidecar['session']}_task-juggle_run-{sidecar['run']:02d}"

    def load_markers(self):
        return self._m

    def load_eye(self):
        return self._e

    def load_events(self):
        return None


def random_lab_transform(seed=0):
    """A rigid table→lab transform (rotation from scipy, ~3 m away) and its TableTransform (lab→table)."""
    from scipy.spatial.transform import Rotation

    from juggle_analysis.frames import TableTransform

    rot = Rotation.from_euler("xyz", [100, -20, 35], degrees=True) if seed == 0 else Rotation.random(random_state=seed)
    Rm = rot.as_matrix()  # table → lab: p_lab = Rm p_table + o
    o = np.array([0.4, -0.3, 2.8])
    return Rm, o, TableTransform(Rm.T, o)


def make_recording(sim, app, tempo_ms, vision=True, seed=0, eye=True, eye_closed_open_frac=0.05, run=1):
    """Lab-frame MarkerData (+ EyeData) of a simulation, and the matching SessionContext."""
    from juggle_analysis.io.data import EyeData, EyeSide, MarkerData
    from juggle_analysis.recording import SessionContext

    Rm, o, tr = random_lab_transform(seed)
    n = sim["t"].size
    rng = np.random.default_rng(seed + 100)
    head = np.array([[0.0, -0.45, 0.55], [0.07, -0.42, 0.6], [-0.07, -0.42, 0.6]])
    cols = {"puck": sim["puck"], "arm_left_tip": sim["tips"]["left"], "arm_right_tip": sim["tips"]["right"]}
    for lab, p in zip(["head_a", "head_b", "head_c"], head, strict=True):
        cols[lab] = p + 0.01 * np.sin(2 * np.pi * 0.5 * sim["t"])[:, None] + 1e-4 * rng.standard_normal((n, 3))
    labels = list(cols)
    xyz_t = np.stack([cols[k] for k in labels], 1)
    xyz_lab = xyz_t @ Rm.T + o
    md = MarkerData(labels, 200.0, xyz_lab)
    ed = None
    if eye:
        if vision:
            valid = np.ones(n, bool)
        else:
            valid = rng.random(n) < eye_closed_open_frac
        ed = EyeData(
            sim["t"] + 0.0,
            EyeSide(np.where(valid, 300.0, np.nan), np.where(valid, 200.0, np.nan), valid),
            EyeSide(np.where(valid, 310.0, np.nan), np.where(valid, 205.0, np.nan), valid.copy()),
        )
    sidecar = {
        "subject": "01",
        "session": "1",
        "task": "juggle",
        "run": run,
        "tempo_ms": tempo_ms,
        "vision": vision,
        "optotrak_rate_hz": 200.0,
        "eye_rate_hz": 200.0,
        "eye_offset_s": 0.0,
    }
    ctx = SessionContext(transform=tr, apparatus=app)
    return FakeRecording(md, ed, sidecar), ctx


def match_events(detected_t, truth_t):
    """Index of the nearest detected time for each truth time, and the distances (s)."""
    detected_t = np.asarray(detected_t)
    j = np.clip(np.searchsorted(detected_t, truth_t), 1, max(detected_t.size - 1, 1))
    jm = j - 1
    choose = np.abs(detected_t[jm] - truth_t) <= np.abs(detected_t[np.minimum(j, detected_t.size - 1)] - truth_t)
    idx = np.where(choose, jm, np.minimum(j, detected_t.size - 1))
    return idx, np.abs(detected_t[idx] - truth_t)
