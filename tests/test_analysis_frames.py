"""Frames (SPEC §2): lab → table transform, polar angles, arm angles, ground frame."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from juggle_analysis.frames import (
    Apparatus,
    arm_angle,
    ground_frame,
    polar,
    table_transform_from_markers,
    table_transform_from_points,
)
from juggle_analysis.io.data import MarkerData

NDI = Path("/work/shared/data/ndi-first-principles-export.tsv")


def test_transform_recovers_known_rigid_motion():
    rot = Rotation.from_euler("zyx", [37, -12, 101], degrees=True)
    o = np.array([0.3, -1.2, 2.9])
    # table-frame marker positions (pivots at x = ±0.05, top on the mid-line up the slope)
    pl, pr, top = np.array([-0.05, 0, 0.01]), np.array([0.05, 0, 0.01]), np.array([0.0, 0.9, 0.01])

    def lab(p):
        return rot.apply(p) + o

    rng = np.random.default_rng(0)

    def frames(p):
        return lab(p) + 1e-4 * rng.standard_normal((50, 3))

    md = MarkerData(
        ["table_pivot_left", "table_pivot_right", "table_top"],
        200.0,
        np.stack([frames(pl), frames(pr), frames(top)], 1),
    )
    tr = table_transform_from_markers(md)
    # rotation rows = table axes in lab coordinates = columns of the true table->lab rotation
    assert np.allclose(tr.rotation, rot.as_matrix().T, atol=5e-4)
    q = np.array([[0.2, 0.5, 0.0], [-0.4, 0.1, 0.03]])
    back = tr.apply(lab(q))
    assert np.allclose(back - back[0] + q[0], q, atol=1e-3)
    assert np.allclose(tr.apply(lab(np.array([0.0, 0.0, 0.01]))), [0, 0, 0], atol=1e-3)
    assert np.isclose(np.linalg.det(tr.rotation), 1.0)


def test_asymmetric_pivots_and_spacing_check():
    pl, pr, top = np.array([-0.03, 0, 0]), np.array([0.06, 0, 0]), np.array([0.0, 1.0, 0])
    tr = table_transform_from_points(pl, pr, top, pivot_x_m=[-0.03, 0.06])
    assert np.allclose(tr.apply(np.stack([pl, pr, top])), np.stack([pl, pr, top]), atol=1e-12)
    assert np.allclose(table_transform_from_points(pl, pr, top).apply(pl), [-0.045, 0, 0])
    with pytest.raises(ValueError, match="apart"):
        table_transform_from_points(pl, pr, top, pivot_x_m=[-0.05, 0.05])


def test_transform_errors():
    with pytest.raises(ValueError, match="coincide"):
        table_transform_from_points([0, 0, 0], [0, 0, 0], [0, 1, 0])
    with pytest.raises(ValueError, match="never visible"):
        table_transform_from_points(np.full((5, 3), np.nan), [1, 0, 0], [0, 1, 0])
    md = MarkerData(["a", "b"], 100.0, np.zeros((3, 2, 3)))
    with pytest.raises(ValueError, match="table recording lacks"):
        table_transform_from_markers(md)


def test_polar_and_arm_angle_conventions():
    # left of the mid-line (x < 0) is a positive angle; straight up is 0
    th, r = polar(np.array([[-1.0, 1.0], [1.0, 1.0], [0.0, 2.0]]))
    assert np.allclose(np.rad2deg(th), [45, -45, 0])
    assert np.allclose(r, [np.sqrt(2), np.sqrt(2), 2])
    mu = arm_angle(np.array([[-0.05 - np.sin(0.3), np.cos(0.3), 0.02]]), [-0.05, 0.0])
    assert np.allclose(mu, 0.3)


def test_ground_frame_against_rotation():
    tau = 12.5
    G = ground_frame(tau)
    assert np.allclose(G @ G.T, np.eye(3)) and np.isclose(np.linalg.det(G), 1)
    # a level frame W (x right, y forward, z up); the table is W rotated by +tau about x, so that
    # table +y rises (scipy rotation); the vertical expressed in table coordinates is R^T e_z
    R = Rotation.from_rotvec(np.deg2rad(tau) * np.array([1.0, 0, 0])).as_matrix()
    assert (R @ [0, 1.0, 0])[2] > 0
    up_table = R.T @ np.array([0, 0, 1.0])
    assert np.allclose(G[0], R.T @ np.array([0, 1.0, 0]))  # G1 = horizontal forward
    assert np.allclose(G[2], up_table)
    # in-plane gravity component is g sin(tau) down the slope
    g_table = -9.81 * G[2]
    assert np.isclose(g_table[1], -9.81 * np.sin(np.deg2rad(tau)))
    assert np.allclose(G[1], [-1, 0, 0])  # G2 to the subject's left = −x


def test_apparatus_from_dict():
    a = Apparatus.from_dict({"tilt_deg": 10.0, "pivot_x_m": [-0.07, 0.06], "unknown": 1})
    assert a.g_eff == pytest.approx(9.81 * np.sin(np.deg2rad(10)))
    assert np.allclose(a.pivot_left_xy, [-0.07, 0]) and a.puck_radius_m == 0.036
    assert Apparatus().g_eff == pytest.approx(2.1233, abs=1e-4)


def read_ndi_export(path):
    """The real NDI First Principles export, read with pandas (independent of juggle_analysis.io)."""
    df = pd.read_csv(path, sep="\t", skiprows=4, index_col=False)
    df = df.loc[:, ~df.columns.str.startswith("Unnamed")]
    names = [c[:-2] for c in df.columns[1::3]]
    xyz = df.iloc[:, 1:].to_numpy(float).reshape(len(df), len(names), 3) / 1000.0
    return MarkerData(names, 50.0, xyz)


@pytest.mark.skipif(not NDI.exists(), reason="shared NDI export not present")
def test_real_ndi_export_frames_and_filtering():
    from juggle_analysis.io import read_markers
    from juggle_analysis.recording import (
        AnalysisConfig,
        FilterConfig,
        NoPuckError,
        SessionContext,
        analyze_prepared,
        prepare_recording,
    )

    md = read_markers(NDI)
    ind = read_ndi_export(NDI)  # an independent pandas parse agrees with the io reader
    assert md.labels == ind.labels and np.allclose(md.xyz, ind.xyz, equal_nan=True)
    assert md.xyz.shape == (500, 12, 3) and md.rate_hz == 50.0
    assert np.allclose(md["Beam2"][6], [0.349382965088, -0.561469482422, -2.551994140625])
    tr = table_transform_from_points(md["Beam1"], md["Beam2"], md["Column1"])
    ctx = SessionContext(transform=tr, apparatus=Apparatus(optotrak_rate_hz=50.0))
    cfg = AnalysisConfig(filter=FilterConfig(other_cutoff_hz=10.0))
    prep = prepare_recording(md, None, {"subject": "x", "session": "1", "run": 1, "tempo_ms": 600}, ctx, cfg)
    for lab in md.labels:
        raw = tr.apply(md[lab])
        f = prep.markers[lab]
        assert np.array_equal(np.isnan(f), np.isnan(raw))
        ok = np.isfinite(raw[:, 0])
        assert np.all(np.abs(f[ok] - raw[ok]) < 0.01)  # static-ish markers: filtering moves little
    # the pivot markers land on the table axes
    assert np.allclose(np.nanmedian(prep.markers["Beam1"], 0)[1:], 0, atol=2e-3)
    with pytest.raises(NoPuckError, match="no puck marker"):
        analyze_prepared(prep, ctx, cfg)
    # the default 48 Hz head cut-off is not below the 25 Hz Nyquist: a clear error, not a silent skip
    with pytest.raises(ValueError, match="Nyquist"):
        prepare_recording(md, None, {}, ctx, AnalysisConfig(filter=FilterConfig(other_cutoff_hz=48.0)))
