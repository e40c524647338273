"""The gaze package's calibration.csv / gaze_validation.csv rows feed the stats tables C.1 and C.2."""

import numpy as np
import pandas as pd
from juggle.synthetic import headeye as he
from test_gaze_calibration import _validation_rows

from juggle_analysis import gaze as gz
from juggle_analysis import stats


def test_gaze_rows_build_tables_c1_and_c2():
    p = he.draw_headeye_subject(np.random.default_rng(9))
    cal, rows = _validation_rows(p, np.random.default_rng(90), noise=True)
    end = rows.query("position == 'A' and pattern == 1").assign(check="end")
    wide = pd.concat([rows.assign(check="validation"), end], ignore_index=True)
    t2 = stats.table_c_2(wide)
    assert len(t2) == 13 and t2.index[-1] == ("A", "P1 (end)")
    ref = gz.table_c2(wide)
    for eye in ("left", "right"):
        for q in ("Δθ", "Δ|α|"):
            # two independent poolings of the same per-recording rows (gaze pools samples, stats pools groups)
            np.testing.assert_allclose(
                t2[(f"{q}_{eye}", "mean")].to_numpy(float), ref[(f"{q}_{eye}", "mean")].to_numpy(float), atol=0.011
            )
    calib = pd.concat([gz.calibration_rows(cal, subject="01", session="1", run=r) for r in (1, 2, 3)])
    t1 = stats.table_c_1(calib)
    assert t1.shape == (2, 12)  # (θ, ϕ) × (3 calibrations × 2 eyes × mean/SD)
    left = cal.eyes["left"]
    assert t1.iloc[0, 0] == left.resid_mean_theta_deg
