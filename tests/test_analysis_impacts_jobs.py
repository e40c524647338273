"""Each job of ``detect_impacts`` on a constructed case: candidates, gaps, merge, refinement,
attribution, labels (the end-to-end detection is tested in test_analysis_impacts)."""

import dataclasses

import numpy as np
import pytest

from juggle_analysis.frames import Apparatus, arm_direction, arm_normal
from juggle_analysis.impacts import (
    ArmKinematics,
    ImpactConfig,
    _cut_windows,
    _Flights,
    _flights,
    attribute_impacts,
    impact_labels,
    kink_candidates,
    merge_spurious_cuts,
    refine_impact_times,
    tracking_gaps,
)

FS = 200.0
APP = Apparatus()
G = APP.g_eff
CFG = ImpactConfig()


def two_flights(t_star, n=200):
    """Noise-free puck: a parabola under g_eff whose velocity jumps at t_star (an impact)."""
    t = np.arange(n) / FS
    p0, v0, v1 = np.array([-0.2, 0.5]), np.array([0.8, 1.0]), np.array([0.9, 1.6])
    pk = p0 + v0 * t_star + np.array([0.0, -0.5 * G * t_star**2])
    vk = v0 - np.array([0.0, G * t_star])
    before = p0 + np.outer(t, v0) + np.outer(-0.5 * G * t**2, [0.0, 1.0])
    tau = t - t_star
    after = pk + np.outer(tau, vk + (v1 - v0)) + np.outer(-0.5 * G * tau**2, [0.0, 1.0])
    return t, np.where((t < t_star)[:, None], before, after)


def test_config_fields_carry_unit_and_doc_and_the_defaults():
    for f in dataclasses.fields(ImpactConfig):
        assert f.metadata["doc"] and isinstance(f.metadata["unit"], str), f.name  # "" = dimensionless
    assert (CFG.search_half_width_samples, CFG.prominence_windows, CFG.intersection_grid_points) == (1.5, 4, 161)
    assert (CFG.max_merge_passes, CFG.max_refine_passes) == (12, 4)


def test_kink_candidates_find_the_velocity_jump_and_nothing_on_one_parabola():
    t, xy = two_flights(0.4025)  # between samples 80 and 81
    ok = np.ones(t.size, bool)
    cuts = kink_candidates(t, xy, ok, G, 1e-5, CFG)
    assert cuts.tolist() == [80]
    t1, one = two_flights(10.0)  # the jump after the end: a single parabola
    assert kink_candidates(t1, one, ok, G, 1e-5, CFG).size == 0


def test_kink_candidates_ignore_a_jump_below_min_dv():
    t, xy = two_flights(0.4025)
    small = dataclasses.replace(CFG, min_dv_m_s=5.0)  # the jump is ~0.6 m/s
    assert kink_candidates(t, xy, np.ones(t.size, bool), G, 1e-5, small).size == 0


def test_tracking_gaps_split_lost_runs_from_interior_gaps():
    ok = np.ones(400, bool)
    ok[0:5] = False  # at the start: not interior
    ok[50] = False  # one sample: left to the kink detector
    ok[100:103] = False  # interior gap of 3 samples
    ok[200:300] = False  # 0.5 s > lost_gap_s 0.4: puck lost
    lost, gaps, lost_n = tracking_gaps(ok, 1 / FS, CFG)
    assert lost_n == 80
    assert lost == [(200, 300)]
    assert gaps.tolist() == [[100, 103]]


def test_cut_windows_replace_a_kink_next_to_a_gap_by_the_gap():
    cuts = _cut_windows(np.array([40, 98, 150]), np.array([[100, 103]]), 8, 1.5)
    assert cuts.cut.tolist() == [40, 99, 150]  # 98 is within the window of the gap: the gap's cut (99) wins
    assert cuts.ext.tolist() == [1.5, 8.0, 1.5]
    assert cuts.hi.tolist() == [41, 103, 151]


def test_merge_drops_a_cut_inside_one_parabola_and_keeps_a_real_impact():
    t, xy = two_flights(0.4025)
    ok = np.ones(t.size, bool)
    sigma = 1e-4
    cuts = _cut_windows(np.array([40, 80]), np.zeros((0, 2), int), 8, 1.5)  # 40: no impact there
    kept, flights = merge_spurious_cuts(t, xy, ok, cuts, [], G, sigma, CFG)
    assert kept.cut.tolist() == [80]
    assert flights is not None and flights.nfl == 2


def test_refinement_finds_the_sub_sample_time_from_a_cut_one_sample_off():
    t_star = 0.40321
    t, xy = two_flights(t_star)
    ok = np.ones(t.size, bool)
    cuts = _cut_windows(np.array([79]), np.zeros((0, 2), int), 8, 1.5)  # true cut: 80
    cuts, flights, timing = refine_impact_times(t, xy, ok, cuts, [], None, G, 1e-5, CFG, 1 / FS)
    assert cuts.cut.tolist() == [80]
    assert not timing.coarse[0]
    assert timing.tstar[0] == pytest.approx(t_star, abs=1e-9)
    assert not timing.bad_acc.any()


def test_refinement_with_one_pass_does_not_move_the_cut():
    t, xy = two_flights(0.40321)
    cuts = _cut_windows(np.array([79]), np.zeros((0, 2), int), 8, 1.5)
    one = dataclasses.replace(CFG, max_refine_passes=1)
    cuts, _, _ = refine_impact_times(t, xy, np.ones(t.size, bool), cuts, [], None, G, 1e-5, one, 1 / FS)
    assert cuts.cut.tolist() == [79]


def static_arms(n, mu_l, mu_r):
    z = np.zeros(n)
    return ArmKinematics(np.full(n, mu_l), np.full(n, mu_r), z, z, z, z)


def test_attribution_picks_the_touching_arm_and_newtons_restitution():
    t = np.arange(100) / FS
    mu_l, mu_r, R = 0.3, -0.3, APP.puck_radius_m
    at_left = APP.pivot_left_xy + 0.5 * arm_direction(mu_l) + R * arm_normal(mu_l)
    far = np.array([0.0, 0.3])  # mid-wedge, far from both arms
    pos = np.stack([at_left, far])
    n = arm_normal(mu_l)
    u = arm_direction(mu_l)
    v_b = np.stack([-1.0 * n + 0.2 * u, -n])  # normal speed 1 into the left arm
    v_a = np.stack([0.5 * n + 0.2 * u, n])  # leaves at half the normal speed: e = 0.5
    att = attribute_impacts(t, np.array([0.1, 0.2]), pos, v_b, v_a, static_arms(100, mu_l, mu_r), APP, 80, CFG)
    assert att["arm"].tolist() == ["left", ""]
    assert att["is_arm"].tolist() == [True, False]
    assert att["contact_gap_m"][0] == pytest.approx(0.0, abs=1e-12)
    assert att["restitution"][0] == pytest.approx(0.5)
    assert np.isnan(att["restitution"][1])
    assert not att["unattributed"].any()


def test_attribution_without_arm_angles_is_unattributed():
    t = np.arange(100) / FS
    arms = static_arms(100, np.nan, np.nan)
    att = attribute_impacts(
        t, np.array([0.1]), np.array([[0.0, 0.3]]), np.zeros((1, 2)), np.zeros((1, 2)), arms, APP, 80, CFG
    )
    assert att["unattributed"].tolist() == [True]
    assert att["arm"].tolist() == [""]


def test_labels_same_arm_bad_acceleration_short_flight_frame_contact_drop():
    fid = np.repeat(np.arange(4), 10)
    fl = _Flights(fid, 4, np.array([0, 1, 2]), np.array([1, 2, 3]), {})
    att = {
        "is_arm": np.array([True, True, False]),
        "arm": np.array(["left", "left", ""]),
        "unattributed": np.array([False, False, False]),
    }
    coarse = np.array([False, False, True])
    bad_acc = np.array([False, True, False, False])
    bad_fit = np.array([False, False, False, False])
    outside = np.array([False, False, False, True])  # the last flight leaves the wedge for good
    labels = impact_labels(fl, [], fid.size, att, coarse, bad_acc, bad_fit, outside)
    assert labels == ["", "same_arm;bad_acceleration", "frame_contact;short_flight;drop"]


def test_labels_relaunch_after_a_lost_puck_and_drop_before_it():
    # flight 0, lost run (samples 10-19, untracked), flight 1, flight 2
    fid = np.concatenate([np.zeros(10, int), -np.ones(10, int), np.ones(10, int), np.full(10, 2)])
    lost = [(10, 20)]
    fl = _Flights(fid, 3, np.array([-1, 1]), np.array([0, 2]), {})
    att = {"is_arm": np.array([True, False]), "arm": np.array(["left", ""]), "unattributed": np.array([False, True])}
    no = np.zeros(3, bool)
    labels = impact_labels(fl, lost, fid.size, att, np.zeros(2, bool), no, no, no)
    assert labels == ["drop", "unattributed;relaunch"]


def test_flights_cut_at_lost_runs_and_cuts():
    t, xy = two_flights(0.4025)
    ok = np.ones(t.size, bool)
    ok[150:190] = False
    xy[~ok] = np.nan
    fl = _flights(t, xy, ok, np.array([80]), [(150, 190)], G, 1e-5)
    assert fl.nfl == 3 and fl.fb.tolist() == [0] and fl.fa.tolist() == [1]
    assert (fl.fid[150:190] == -1).all() and fl.fid[190] == 2
