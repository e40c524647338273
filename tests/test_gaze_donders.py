"""Donders' surface (seed 004, eq. 8) recovered from a synthetic session's head orientations."""

import numpy as np
import pytest
from juggle.synthetic import headeye as he

from juggle_analysis import gaze as gz

ANTH = {"eye_back_m": 0.09, "eye_lateral_m": 0.01}
TILT, RATE = 12.5, 200.0


def measured_quaternions(p, rng):
    """Head orientations of one session as the analysis measures them (markers + 0.1 mm noise,
    offset correction from the primary hold): calibration patterns 1 and 2 at A and a
    30-s juggling block.  Pattern 3 (deliberate torsion, off the surface) is not used."""

    def noisy(res):
        return [m + rng.normal(0, 1e-4, m.shape) for m in res.markers_with_dropouts()]

    res1, _ = he.simulate_calibration(p, rng, "A", 1, 20.0, RATE, 3.0, TILT, ANTH)
    a, b, c = noisy(res1)
    M = tuple(x @ gz.table_to_ground_matrix(TILT).T for x in (a, b, c))
    hold = gz.hold_matrix(*(x[:600] for x in M))
    q = []
    sets = [(a, b, c)]
    res2, _ = he.simulate_calibration(p, rng, "A", 2, 20.0, RATE, 0.0, TILT, ANTH)
    sets.append(noisy(res2))
    t, puck, _ = he.period_one_puck(0.8, 30.0, RATE)
    res3 = he.simulate_headeye(t, puck, p, rng, True, TILT, ANTH)
    sets.append(noisy(res3))
    for a, b, c in sets:
        G = gz.table_to_ground_matrix(TILT)
        th, ph, ps = gz.head_fick_angles(a @ G.T, b @ G.T, c @ G.T, hold=hold)
        q.append(gz.donders_quaternions(th, ph, ps))
    q = np.vstack(q)
    return q[3 * int(RATE) :]  # drop the primary hold (a single orientation)


@pytest.mark.parametrize("seed", [0, 3])
def test_planted_donders_coefficients_recovered(seed):
    p = he.draw_headeye_subject(np.random.default_rng(seed))
    rng = np.random.default_rng(500 + seed)
    q = measured_quaternions(p, rng)
    coeffs, rms = gz.fit_donders(q)
    planted = np.array([p["donders"][k] for k in gz.COEFF_NAMES])
    got = np.array([coeffs[k] for k in gz.COEFF_NAMES])

    # Tolerance derived from the noise.  The scatter about the surface is the planted
    # torsional noise (OU, SD σψ, correlation time τ): in scaled coordinates
    # q̄3 ≈ tan(ψ/2) its SD is σ = σψ/2 (rad); Optotrak noise (0.1 mm on a 15-cm
    # helmet, ≈0.04°) is an order of magnitude smaller.  Least-squares standard errors
    # are σ·sqrt(diag((XᵀX)⁻¹)) for independent residuals; the residuals are correlated
    # over ≈2τ/dt samples, which inflates the variance by at most that factor.  We accept
    # 4 standard errors.
    ok = np.isfinite(q).all(axis=1)
    qb = q[ok, 1:] / q[ok, :1]
    X = np.column_stack([np.ones(len(qb)), qb[:, 0], qb[:, 1], qb[:, 0] ** 2, qb[:, 1] ** 2, qb[:, 0] * qb[:, 1]])
    sigma = np.deg2rad(p["donders"]["torsion_sd_deg"]) / 2
    inflation = 2 * p["donders"]["torsion_tau_s"] * RATE
    se = sigma * np.sqrt(np.diag(np.linalg.inv(X.T @ X)) * inflation)
    tol = 4 * se
    assert np.all(np.abs(got - planted) < tol), (got - planted, tol)
    # the tolerance is informative: it separates this surface from Fick's (2h12 = −1, rest 0)
    fick = np.array([0, 0, 0, 0, 0, -1.0])
    assert np.any(np.abs(planted - fick) > tol)
    # RMS distance from the surface ≈ the planted torsional scatter
    assert 0.6 * sigma < rms < 1.5 * sigma


def test_fit_donders_rejects_bad_input():
    with pytest.raises(ValueError):
        gz.fit_donders(np.zeros((10, 3)))
    with pytest.raises(ValueError):
        gz.fit_donders(np.full((10, 4), np.nan))


def test_fit_donders_by_group():
    import pandas as pd

    c = dict(zip(gz.COEFF_NAMES, he.DONDERS_TABLE1[3], strict=True))
    rng = np.random.default_rng(1)
    th, ph = rng.uniform(-0.5, 0.5, 400), rng.uniform(-0.4, 0.4, 400)
    ps = gz.donders_torsion(th, ph, c)
    df = pd.DataFrame(
        {
            "subject": "01",
            "session": np.repeat(["1", "2"], 200),
            "head_theta_deg": np.rad2deg(th),
            "head_phi_deg": np.rad2deg(ph),
            "head_psi_deg": np.rad2deg(ps),
        }
    )
    out = gz.fit_donders_by_group(df)
    assert list(out["session"]) == ["1", "2"] and (out["n"] == 200).all()
    np.testing.assert_allclose(out[list(gz.COEFF_NAMES)].to_numpy(), np.tile(he.DONDERS_TABLE1[3], (2, 1)), atol=1e-8)
    assert (out["rms"] < 1e-10).all()
