"""Impact detection against exact simulated ground truth (independent simulator in
test_analysis_simhelpers), and the abnormal-event labels on hand-built scenarios."""

import numpy as np
import pytest
from test_analysis_simhelpers import match_events, simulate

from juggle_analysis.frames import Apparatus, arm_angle
from juggle_analysis.impacts import ArmKinematics, ImpactConfig, detect_impacts, noise_sigma
from juggle_analysis.signals import central_difference, lowpass_zero_phase, second_difference

FS = 200.0


def kinematics(tips, app, cutoff=10.0):
    k = {}
    for side, piv in (("left", app.pivot_left_xy), ("right", app.pivot_right_xy)):
        mu = arm_angle(lowpass_zero_phase(tips[side], FS, cutoff), piv)
        k[side] = (mu, central_difference(mu, 1 / FS), second_difference(mu, 1 / FS))
    return ArmKinematics(k["left"][0], k["right"][0], k["left"][1], k["right"][1], k["left"][2], k["right"][2])


CASES = [
    # (apparatus, tempo_s, mode, seed)
    (Apparatus(), 0.4, "sustained", 1),
    (Apparatus(), 1.0, "intermittent", 2),
    (Apparatus(tilt_deg=8.0, restitution=0.6, pivot_x_m=(-0.09, 0.09)), 0.6, "sustained", 3),
    (Apparatus(tilt_deg=16.0, restitution=0.4, pivot_x_m=(-0.03, 0.03), puck_diameter_m=0.06), 0.8, "intermittent", 4),
    (Apparatus(tilt_deg=12.5, pivot_x_m=(-0.05, 0.07)), 0.5, "sustained", 5),
]


@pytest.fixture(scope="module")
def pooled():
    """Detected vs true impacts pooled over the cases (several seeds, non-default apparatus)."""
    rows = []
    for app, tempo, mode, seed in CASES:
        sim = simulate(app, tempo_s=tempo, n_impacts=50, mode=mode, seed=seed)
        res = detect_impacts(sim["t"], sim["puck"][:, :2], kinematics(sim["tips"], app), app)
        ev = res.events
        tr = sim["truth"]
        idx, dist = match_events(ev["time_s"].to_numpy(), tr["time_s"].to_numpy())
        m = ev.iloc[idx].reset_index(drop=True)
        rows.append(
            dict(
                n_det=len(ev),
                n_true=len(tr),
                dist=dist,
                m=m,
                tr=tr,
                mode=mode,
                matched=np.unique(idx[dist < 0.01]).size,
            )
        )
    return rows


def test_precision_recall(pooled):
    n_true = sum(r["n_true"] for r in pooled)
    n_det = sum(r["n_det"] for r in pooled)
    hits = sum(int(np.sum(r["dist"] < 0.01)) for r in pooled)
    uniq = sum(r["matched"] for r in pooled)
    assert hits / n_true >= 0.99
    assert uniq / n_det >= 0.99


def test_timing_subsample(pooled):
    d = np.concatenate([r["dist"] for r in pooled]) * 1000
    assert np.median(d) <= 1.0 * 0.1  # well under the 1 ms tolerance on clean simulated data
    assert np.percentile(d, 99) <= 3.0 * 0.1


def test_attribution_and_geometry(pooled):
    for r in pooled:
        m, tr = r["m"], r["tr"]
        assert (m["arm"].to_numpy() == tr["arm"].to_numpy()).all()
        assert (m["kind"] == "arm").all()
        assert np.percentile(np.abs(m["theta_deg"] - tr["theta_deg"]), 95) <= 0.3
        assert np.percentile(np.abs(m["r_m"] - tr["r_m"]), 95) <= 0.005
        ft_err = np.abs(np.diff(m["time_s"].to_numpy()) - np.diff(tr["time_s"].to_numpy()))
        assert np.percentile(ft_err, 95) <= 0.002
        rel = np.abs(m["arm_velocity_dps"] / tr["arm_velocity_dps"] - 1)
        assert np.percentile(rel, 95) <= 0.03
        assert np.percentile(np.abs(m["restitution"] - tr["restitution"]), 95) <= 0.05
        assert (m["abnormal"] == "").all()


def test_sustained_acceleration(pooled):
    for r in pooled:
        if r["mode"] != "sustained":
            continue
        est = r["m"]["arm_acceleration_dps2"].to_numpy()
        true = r["tr"]["arm_acceleration_dps2"].to_numpy()
        assert np.mean(np.sign(est) == np.sign(true)) >= 0.95
        assert abs(est.mean() / true.mean() - 1) <= 0.15


# ---------------------------------------------------------------- abnormal events on a static wedge


def static_wedge(app, P0, v0, mu_l, mu_r, n_events, wall_x=None, e_wall=0.8):
    """Exact bounces of the puck in a static wedge (+ optional vertical wall at x = wall_x)."""
    g, R = app.g_eff, app.puck_radius_m
    lines = [
        ("left", app.pivot_left_xy, np.array([np.cos(mu_l), np.sin(mu_l)]), app.restitution),
        ("right", app.pivot_right_xy, -np.array([np.cos(mu_r), np.sin(mu_r)]), app.restitution),
    ]
    if wall_x is not None:
        lines.append(("wall", np.array([wall_x, 0.0]), np.array([-1.0, 0.0]), e_wall))
    ey = np.array([0.0, 1.0])
    P, v, t = np.asarray(P0, float), np.asarray(v0, float), 0.0
    flights, events = [(0.0, P, v)], []
    for _ in range(n_events):
        best = None
        for name, q, n, e in lines:
            c0, c1, c2 = (P - q) @ n - R, v @ n, -0.5 * g * n[1]
            roots = np.real([x for x in np.roots([c2, c1, c0]) if np.isreal(x) and np.real(x) > 1e-6])
            if roots.size and (best is None or roots.min() < best[0]):
                best = (roots.min(), name, n, e)
        tau, name, n, e = best
        P = P + v * tau - 0.5 * g * tau**2 * ey
        v = v - g * tau * ey
        v = v - (1 + e) * (v @ n) * n
        t += tau
        events.append((t, name))
        flights.append((t, P, v))
    return flights, events


def sample(flights, g, t_end, noise=1e-4, seed=0):
    t = np.arange(0, t_end, 1 / FS)
    ft = np.array([f[0] for f in flights])
    i = np.clip(np.searchsorted(ft, t, side="right") - 1, 0, len(flights) - 1)
    tau = t - ft[i]
    P = np.stack([f[1] for f in flights])[i]
    v = np.stack([f[2] for f in flights])[i]
    xy = P + v * tau[:, None]
    xy[:, 1] -= 0.5 * g * tau**2
    return t, xy + noise * np.random.default_rng(seed).standard_normal(xy.shape)


def static_kin(t, mu_l, mu_r):
    z = np.zeros_like(t)
    return ArmKinematics(z + mu_l, z + mu_r, z, z, z, z)


def test_same_arm_and_frame_contact():
    app = Apparatus()
    mu_l, mu_r = np.deg2rad(35), np.deg2rad(-35)
    flights, events = static_wedge(app, [-0.2, 0.7], [0.9, 0.3], mu_l, mu_r, 5, wall_x=0.25)
    names = [n for _, n in events]
    assert "wall" in names and any(a == b for a, b in zip(names[:-1], names[1:], strict=True) if a != "wall")
    t, xy = sample(flights, app.g_eff, events[-1][0] + 0.2)
    res = detect_impacts(t, xy, static_kin(t, mu_l, mu_r), app)
    ev = res.events
    idx, d = match_events(ev["time_s"].to_numpy(), np.array([e[0] for e in events]))
    assert np.all(d < 0.002) and len(ev) == len(events)
    prev = ""
    for (_te, name), j in zip(events, idx, strict=True):
        row = ev.iloc[j]
        if name == "wall":
            assert row["kind"] == "frame" and "frame_contact" in row["abnormal"]
            prev = ""
        else:
            assert row["arm"] == name
            assert ("same_arm" in row["abnormal"]) == (prev == name)
            prev = name


def test_bad_acceleration_flight():
    app = Apparatus()
    sim = simulate(app, tempo_s=0.6, n_impacts=20, mode="sustained", seed=7, bad_gravity_at=9)
    res = detect_impacts(sim["t"], sim["puck"][:, :2], kinematics(sim["tips"], app), app)
    ev = res.events
    tr = sim["truth"]
    idx, d = match_events(ev["time_s"].to_numpy(), tr["time_s"].to_numpy())
    labels = ev["abnormal"].to_numpy()[idx]
    flagged = np.flatnonzero(["bad_acceleration" in s for s in labels])
    assert list(flagged) == [10]  # the flight after impact 9 ends at impact 10


def test_drop_and_relaunch():
    """The puck is lost for 0.8 s after impact 12; then a hand throw (non-arm kink) follows."""
    app = Apparatus()
    sim = simulate(app, tempo_s=0.6, n_impacts=30, mode="sustained", seed=8)
    t, xy = sim["t"], sim["puck"][:, :2].copy()
    tr = sim["truth"]
    t12 = tr["time_s"][12]
    lost = (t > t12 + 0.1) & (t < t12 + 0.9)
    xy[lost] = np.nan
    # hand: after the gap the puck is held still, then thrown upwards into the wedge
    held = (t >= t12 + 0.9) & (t < t12 + 1.2)
    xy[held] = [0.0, 0.25]
    thr = (t >= t12 + 1.2) & (t < t12 + 1.45)
    tau = t[thr] - (t12 + 1.2)
    xy[thr, 0] = 0.0 + 0.1 * tau
    xy[thr, 1] = 0.25 + 1.5 * tau - 0.5 * app.g_eff * tau**2
    xy[thr] += 1e-4 * np.random.default_rng(0).standard_normal(xy[thr].shape)
    gap_after = (t >= t12 + 1.45) & (t < tr["time_s"][15] - 0.2)
    xy[gap_after] = np.nan
    res = detect_impacts(t, xy, kinematics(sim["tips"], app), app)
    ev = res.events
    i12 = int(np.argmin(np.abs(ev["time_s"] - t12)))
    assert "drop" in ev["abnormal"][i12]
    throw = ev[(ev["time_s"] > t12 + 1.15) & (ev["time_s"] < t12 + 1.25)]
    assert len(throw) == 1
    assert throw["kind"].iloc[0] == "frame" and "relaunch" in throw["abnormal"].iloc[0]
    assert abs(throw["time_s"].iloc[0] - (t12 + 1.2)) < 0.002


def test_noise_sigma_estimate():
    rng = np.random.default_rng(1)
    t = np.arange(0, 5, 1 / FS)
    xy = np.stack([0.3 * t, 0.5 * t - 1.06 * t**2], -1) + 2e-4 * rng.standard_normal((t.size, 2))
    assert noise_sigma(xy) == pytest.approx(2e-4, rel=0.1)


def test_too_little_puck_raises():
    app = Apparatus()
    t = np.arange(0, 1, 1 / FS)
    xy = np.full((t.size, 2), np.nan)
    with pytest.raises(ValueError, match="puck"):
        detect_impacts(t, xy, static_kin(t, 0.5, -0.5), app, ImpactConfig())


def test_merged_fit_by_shifted_moments_equals_direct_fit():
    from juggle_analysis.impacts import _fit_flights, _merged_free_rms

    rng = np.random.default_rng(5)
    t = np.arange(0, 2, 1 / FS) + 37.0  # late in a block; positions on the table (metres)
    u = t - 37.0
    xy = np.stack([0.2 + 0.5 * u - 0.1 * u**2, 0.3 - 0.3 * u + 0.7 * u**2], -1) + 1e-4 * rng.standard_normal(
        (t.size, 2)
    )
    fid = np.where(t < 37.7, 0, 1)
    fits = _fit_flights(t, xy, fid, 2, 2.1, 1e-4)
    rms, n = _merged_free_rms(fits, np.array([0]), np.array([1]))
    res = 0.0
    for c in range(2):
        coef = np.polyfit(t - t.mean(), xy[:, c], 2)
        res += np.sum((np.polyval(coef, t - t.mean()) - xy[:, c]) ** 2)
    assert n[0] == t.size
    assert rms[0] == pytest.approx(np.sqrt(res / (2 * t.size - 6)), rel=1e-6)


def test_held_puck_gives_no_events():
    """A puck held still on the slope (acceleration 0, not -g_eff) is one abnormal segment, not
    a train of kinks."""
    app = Apparatus()
    t = np.arange(0, 3, 1 / FS)
    xy = np.array([0.0, 0.3]) + 1e-4 * np.random.default_rng(2).standard_normal((t.size, 2))
    res = detect_impacts(t, xy, static_kin(t, 0.6, -0.6), app)
    assert len(res.events) == 0
    assert res.flights["acc_dev_m_s2"].iloc[0] == pytest.approx(app.g_eff, rel=0.05)


def _wedge_with_tips(app, P0, v0, mu_l, mu_r, n_events, wall_x=None, e_wall=0.8):
    """Exact bounces in a static wedge whose arms end at their tips
    (app.arm_length_m): a puck can leave past a tip, and bounce back off an
    optional vertical frame wall at x = wall_x. Ends early when the puck has
    no further contact (it falls out)."""
    g, R, L = app.g_eff, app.puck_radius_m, app.arm_length_m
    ey = np.array([0.0, 1.0])
    lines = []
    for name, q, mu, sgn in (("left", app.pivot_left_xy, mu_l, 1.0), ("right", app.pivot_right_xy, mu_r, -1.0)):
        lines.append(
            (
                name,
                np.asarray(q, float),
                sgn * np.array([np.cos(mu), np.sin(mu)]),
                np.array([-np.sin(mu), np.cos(mu)]),
                app.restitution,
            )
        )
    if wall_x is not None:
        lines.append(("wall", np.array([wall_x, 0.0]), np.array([-1.0, 0.0]), None, e_wall))
    P, v, t = np.asarray(P0, float), np.asarray(v0, float), 0.0
    flights, events = [(0.0, P, v)], []
    for _ in range(n_events):
        best = None
        for name, q, nrm, along, e in lines:
            for x in np.roots([-0.5 * g * nrm[1], v @ nrm, (P - q) @ nrm - R]):
                if not np.isreal(x) or np.real(x) <= 1e-6:
                    continue
                x = float(np.real(x))
                Pc = P + v * x - 0.5 * g * x * x * ey
                if along is not None and not 0.0 <= (Pc - q) @ along <= L:
                    continue  # past the tip: no contact with this arm
                if best is None or x < best[0]:
                    best = (x, name, nrm, e)
        if best is None:
            break
        tau, name, nrm, e = best
        P = P + v * tau - 0.5 * g * tau**2 * ey
        v = v - g * tau * ey
        v = v - (1 + e) * (v @ nrm) * nrm
        t += tau
        events.append((t, name))
        flights.append((t, P, v))
    return flights, events


@pytest.mark.parametrize("wall", [True, False])
def test_flight_past_the_tips_is_a_drop_only_if_it_does_not_come_back(wall):
    """Short arms (0.5 m): a left impact sends the puck over the right arm's tip.
    With a frame wall beyond it the puck bounces back into play (frame contact,
    then normal arm impacts): the left impact is not a drop. Without the wall
    the puck falls away: it is."""
    app = Apparatus(arm_length_m=0.5)
    mu_l, mu_r = np.deg2rad(35), np.deg2rad(-35)
    e, g = app.restitution, app.g_eff
    n = np.array([np.cos(mu_l), np.sin(mu_l)])
    # built backwards from the left impact: contact 0.4 m along the arm, leaving at (1.0, 1.4) m/s
    Q = np.asarray(app.pivot_left_xy) + 0.4 * np.array([-np.sin(mu_l), np.cos(mu_l)]) + app.puck_radius_m * n
    vp = np.array([1.0, 1.4])
    vm = vp - (vp @ n) * n - (vp @ n) / e * n  # eq. 5.2 reversed (static arm)
    tb = 0.12
    P0 = Q - vm * tb - 0.5 * g * tb**2 * np.array([0.0, 1.0])
    v0 = vm + g * tb * np.array([0.0, 1.0])
    flights, events = _wedge_with_tips(app, P0, v0, mu_l, mu_r, 5, wall_x=0.5 if wall else None)
    names = [nm for _, nm in events]
    assert names[0] == "left" and abs(events[0][0] - tb) < 1e-9
    if wall:
        assert names == ["left", "wall", "left", "right", "left"]
    else:
        assert names == ["left"]
    t, xy = sample(flights, g, events[-1][0] + (0.15 if wall else 0.8))
    ev = detect_impacts(t, xy, static_kin(t, mu_l, mu_r), app).events
    first = ev.iloc[int(np.argmin(np.abs(ev["time_s"] - tb)))]
    assert abs(first["time_s"] - tb) < 0.002 and first["arm"] == "left"
    assert ("drop" in first["abnormal"]) == (not wall)
    if wall:
        idx, d = match_events(ev["time_s"].to_numpy(), np.array([x for x, _ in events]))
        assert np.all(d < 0.002) and len(ev) == len(events)
        assert list(ev["kind"].to_numpy()[idx]) == ["arm", "frame", "arm", "arm", "arm"]
        assert not any("drop" in a for a in ev["abnormal"])
