"""Benchmark of the gaze stage: compute_gaze on a 120-s block (24,000 frames, both eyes) and
fit_calibration on one 20-s calibration recording.  Prints figures; asserts nothing.

Targets: compute_gaze ≤ 50 ms per 120-s block; calibration fit ≤ 200 ms per recording.
Run: PYTHONPATH=. python benchmarks/bench_gaze.py
"""

import time

import numpy as np
from juggle.synthetic import headeye as he

from juggle_analysis import gaze as gz

ANTH = {"eye_back_m": 0.09, "eye_lateral_m": 0.01}
TILT, RATE = 12.5, 200.0


def best_of(fn, repeat=7):
    """(best wall time, median wall time, best CPU time of this process) in seconds.

    The CPU time is reported too because wall times on a shared machine include
    other processes' load."""
    ts, cs = [], []
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
        cs.append(time.process_time() - c0)
    return min(ts), float(np.median(ts)), min(cs)


def main():
    rng = np.random.default_rng(0)
    p = he.draw_headeye_subject(np.random.default_rng(1))
    res, tgt = he.simulate_calibration(p, rng, "A", 1, 20.0, RATE, 3.0, TILT, ANTH)
    a, b, c = (m + rng.normal(0, 1e-4, m.shape) for m in res.markers_with_dropouts())
    args = (a, b, c, tgt, res.pupil_left_xy, res.pupil_right_xy, res.valid_left, res.valid_right, RATE, TILT, 3.0, ANTH)
    cal = gz.fit_calibration(*args)  # warm-up (imports)
    best, med, cpu = best_of(lambda: gz.fit_calibration(*args))
    print(
        f"fit_calibration, 20-s recording ({len(a)} frames, both eyes): best {best * 1e3:.1f} ms, "
        f"median {med * 1e3:.1f} ms, CPU {cpu * 1e3:.1f} ms  (target <= 200 ms)"
    )

    t, puck, imps = he.period_one_puck(0.8, 120.0, RATE)
    jr = he.simulate_headeye(t, puck, p, rng, True, TILT, ANTH)
    a, b, c = (m + rng.normal(0, 1e-4, m.shape) for m in jr.markers_with_dropouts())
    gargs = (a, b, c, jr.pupil_left_xy, jr.pupil_right_xy, jr.valid_left, jr.valid_right, cal, TILT, ANTH)
    g = gz.compute_gaze(*gargs)
    best, med, cpu = best_of(lambda: gz.compute_gaze(*gargs), repeat=15)
    print(
        f"compute_gaze, 120-s block ({len(t)} frames, both eyes): best {best * 1e3:.1f} ms, "
        f"median {med * 1e3:.1f} ms, CPU {cpu * 1e3:.1f} ms  (target <= 50 ms)"
    )
    best, med, cpu = best_of(lambda: gz.flight_gaze_metrics(t, g, puck, imps), repeat=5)
    print(
        f"flight_gaze_metrics, 120-s block ({len(imps) - 1} flights): best {best * 1e3:.1f} ms, "
        f"median {med * 1e3:.1f} ms, CPU {cpu * 1e3:.1f} ms"
    )


if __name__ == "__main__":
    main()
