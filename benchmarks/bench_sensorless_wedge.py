"""Open-loop (sensorless) stability of the wedge's period-one orbit on the apparatus corners.

Both arms follow the orbit's sinusoid with no feedback (``juggle.synthetic.sensorless``, thesis
§6.5): the deceleration at impact is k * gamma_stat (eq. 4.20). Per corner and tempo, for the
population's median impact distance (``population.r_star_m``, scaled with the arm length):

* the aperture theta* of the orbit;
* the model's sustained-mode k with vision and eyes closed (``Controller.accel_factor`` of a
  subject with the population's mean impact phase and eyes-closed ratio);
* the open-loop k that recover a 1 % faster and a 1 % slower puck (over 60 impacts the largest
  flight-time error of the last 10 flights at most half that of the first 10,
  ``OpenLoopRun.holds``), over the grid ``--factors``;
* at the k of that range that recovers the largest one, the largest speed perturbation recovered
  (of ``--perturbations``, both signs);
* at the same k, with the table's per-impact restitution spread (``physics.restitution_sd``), how
  many of ``--runs`` runs keep the puck for ``--block-s`` seconds, and the median number of
  impacts before it is lost.

Usage: python benchmarks/bench_sensorless_wedge.py [--tempi 400,650,800,900,1000,1100]
[--corners default,...] [--factors 0.25,...] [--perturbations 0.005,...] [--runs 5] [--block-s 45]
"""

import argparse
import math
import time

import numpy as np
from juggle.synthetic.config import load_defaults, merge
from juggle.synthetic.controller import (
    Controller,
    ControllerParams,
    reference_apparatus,
    steady_state,
    task_r_star,
)
from juggle.synthetic.sensorless import holds_perturbation, open_loop_run
from juggle.synthetic.study import apparatus_from_config
from juggle.synthetic.subject import SubjectParams
from juggle.synthetic.sweep import CORNERS


def _mean(spec):
    """Central value of a ``[population]`` distribution spec."""
    if spec.get("dist") == "const":
        return float(spec["value"])
    if spec.get("dist") == "normal":
        return float(spec["mean"])
    raise ValueError(f"no central value for {spec}")


def model_factor(app, ss, cfg, vision: bool) -> float:
    """The sustained-mode k of a subject with the population's mean impact phase and eyes-closed
    acceleration ratio on this table (``Controller.accel_factor``)."""
    pop = cfg["population"]
    subj = SubjectParams(
        r_star_m=_mean(pop["r_star_m"]),
        impact_phase_deg=_mean(pop["impact_phase_deg"]),
        accel_ratio_novision=_mean(pop["accel_ratio_novision"]),
    )
    params = ControllerParams.from_dict(cfg["controller"])
    ctl = Controller(app, subj, ss, vision, 1.0, np.array([]), [], np.random.default_rng(0), params=params)
    return ctl.accel_factor


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tempi", default="400,650,800,900,1000,1100")
    ap.add_argument("--corners", default=",".join(CORNERS))
    ap.add_argument("--factors", default="0.25,0.5,0.75,1,1.25,1.5,1.75,2,2.25,2.5,2.75,3,3.5,4")
    ap.add_argument("--perturbations", default="0.005,0.01,0.02,0.04,0.08,0.16")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--block-s", type=float, default=45.0)
    a = ap.parse_args()
    tempi = [float(x) for x in a.tempi.split(",")]
    factors = [float(x) for x in a.factors.split(",")]
    perts = [float(x) for x in a.perturbations.split(",")]
    base = load_defaults()
    ref = reference_apparatus()
    r_ref = _mean(base["population"]["r_star_m"])
    print(
        "open-loop sinusoidal actuation, no feedback (thesis §6.5); k = deceleration at impact / gamma_stat (eq. 4.20)"
    )
    rsd0 = base["physics"]["restitution_sd"]
    print(f"r* = {r_ref} m on 1-m arms (scaled with the arm length); restitution SD {rsd0}")
    for corner in a.corners.split(","):
        t0 = time.perf_counter()
        cfg = merge(base, {"apparatus": CORNERS[corner]})
        app = apparatus_from_config(cfg)
        rsd = float(cfg["physics"]["restitution_sd"])
        print(f"\n== {corner} {CORNERS[corner]} (e {app.restitution}, tilt {app.tilt_deg} deg)")
        print(
            f"{'tempo':>6} {'theta*':>7} {'k model with/without':>21} {'open-loop k held (1 %)':>24}"
            f" {'best k':>7} {'largest held':>13} {'restitution spread: runs kept / median impacts':>48}"
        )
        for T in tempi:
            ss = steady_state(app, task_r_star(r_ref, app, ref), T / 1000)
            kw, kn = model_factor(app, ss, cfg, True), model_factor(app, ss, cfg, False)
            held = [k for k in factors if holds_perturbation(app, ss, k, 0.01)]
            rng_txt = f"{min(held):.2f}-{max(held):.2f} ({len(held)}/{len(factors)})" if held else "none"
            if held:
                best, best_p = None, 0.0
                for k in held:
                    ok = [p for p in perts if holds_perturbation(app, ss, k, p)]
                    # the largest perturbation of an unbroken run from the smallest
                    big = 0.0
                    for p in perts:
                        if p not in ok:
                            break
                        big = p
                    if best is None or big > best_p:
                        best, best_p = k, big
                n_imp = int(math.ceil(a.block_s / (T / 1000)))
                runs = [
                    open_loop_run(app, ss, best, 1.0, n_imp, rsd, np.random.default_rng(100 + i)) for i in range(a.runs)
                ]
                kept = sum(r.end == "" for r in runs)
                med = int(np.median([len(r.flight_times_s) for r in runs]))
                tail = f"{best:7.2f} {100 * best_p:12.1f}% {kept:>30d} / {a.runs} ; {med} of {n_imp}"
            else:
                tail = f"{'-':>7} {'-':>13} {'-':>48}"
            print(f"{T:6.0f} {math.degrees(ss.theta_c):6.1f}° {kw:10.2f} / {kn:<8.2f} {rng_txt:>24} {tail}")
        print(f"   ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
