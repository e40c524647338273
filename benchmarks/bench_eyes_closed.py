"""Where the eyes-closed juggling of the synthetic population goes wrong, on the ground truth.

Two measurements for a generator configuration (the defaults, or a candidate given with
``--config``), both on the true cycles of short blocks (no files written):

* **Impact timing** (default table, tempi 400-1100 ms): per tempo x vision, the mean time of
  each impact against the one the subject planned at the previous impact (``t_pred``; a
  negative value is an impact that comes early), the mean flight error, the steady share and
  each subject's sustained-mode weight w.
* **Energy loop** (``--slopes``; default table, the thesis's tempi): the pooled Fig. 8.5 slope and
  r per tempo x vision of the true selected cycles (ΔV% on ΔE%, normalised as the analysis does)
  and the with/without slope ratio, beside the thesis's ranges.
* **Gain the noiseless loop needs** (``--kappa-scan GAINS``; default table, the sweep's subjects,
  every in-block noise off with ``benchmarks/candidates/noise_free.toml``): per tempo and subject,
  for each eyes-closed energy-loop gain G of the list, the fraction kappa = G / S of the deadbeat
  correction it applies and in how many of two 45-s eyes-closed blocks the subject holds the
  orbit (>= 80 % of the impacts steady-state, steady flights within 5 % of the tempo);
  ``--aim-gain`` sets the eyes-closed aim gain as well.
* **Gain against execution noise, with the noise** (``--frontier GAINS:NOISES``, ``--jobs``): for
  each pair of the population's mean eyes-closed gain ``gain_novision`` and mean eyes-closed
  execution noise ``motor_noise_novision`` (their spreads and bounds as in the defaults, on top of
  ``--config``), the eyes-closed blocks of the apparatus sweep that miss its targets
  (``synthetic.sweep``, every corner, ``--subjects`` subjects, ``--tempi``, the seeds of
  ``--sweep-seeds``), beside the eyes-closed Fig. 8.5 slopes and r at 400-1000 ms on the default
  table (as ``--slopes``) and the eyes-closed share of selected true cycles there: which pairs
  juggle steadily eyes closed, and what the thesis's figure would then show.

Usage: python benchmarks/bench_eyes_closed.py [--subjects 3] [--tempi 400,650,900,1100]
[--block-s 45] [--seed 1] [--config TOML] [--slopes [--slope-subjects 6] [--slope-block-s 60]]
[--kappa-scan=-0.6,-1.0,-1.6 [--aim-gain 0.4]]
[--frontier=-0.7,-1.0,-2.0:0.10,0.20 [--sweep-seeds 1,2] [--jobs 2]]
"""

import argparse
import concurrent.futures
import copy
import dataclasses
import math
import time
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
from juggle.synthetic.config import load_defaults, merge
from juggle.synthetic.controller import (
    Controller,
    ControllerParams,
    RecordingParams,
    reference_apparatus,
    simulate_recording,
    steady_state,
    task_r_star,
)
from juggle.synthetic.study import _rng, apparatus_from_config
from juggle.synthetic.subject import draw_population
from juggle.synthetic.sweep import CORNERS, block_outcomes, impact_timing, missed, simulate_blocks
from juggle.synthetic.truth import cycles_table
from scipy import stats as sps

from juggle_analysis.stats.energy import energy_loop_points

#: Fig. 8.5 slope ranges of the thesis's subjects (with vision, without)
THESIS_SLOPES = {"with": (-1.25, -0.90), "without": (-0.70, -0.40)}


def timing_table(overrides, tempi, n_subjects, block_s, seed) -> pd.DataFrame:
    rows = []
    for meta, subj, sim, cyc in simulate_blocks({}, tempi, n_subjects, block_s, seed, overrides):
        st = cyc["steady_state"].astype(bool)
        rows.append(
            {
                "tempo_ms": meta["tempo_ms"],
                "vision": "with" if meta["vision"] else "without",
                "subject": meta["subject"],
                "w": subj.sustained_weight(meta["tempo_ms"], meta["vision"]),
                "steady_share": float(st.mean()) if len(cyc) else float("nan"),
                **impact_timing(sim, meta["tempo_ms"]),
            }
        )
    return pd.DataFrame(rows)


def slope_table(overrides, n_subjects, block_s, seed) -> pd.DataFrame:
    cycles = pd.concat(
        [c for _, _, _, c in simulate_blocks({}, [400, 600, 800, 1000], n_subjects, block_s, seed, overrides)],
        ignore_index=True,
    )
    return slopes_of(cycles)


def slopes_of(cycles: pd.DataFrame) -> pd.DataFrame:
    """Fig. 8.5's pooled slope and r per tempo x vision of true cycles, and the slope ratio."""
    pts = energy_loop_points(cycles)
    rows = []
    for (tempo, vision), g in pts.groupby(["tempo_ms", "vision"]):
        fit = sps.linregress(g["d_energy_pct"], g["d_velocity_pct"])
        rows.append(
            {
                "tempo_ms": tempo,
                "vision": str(vision),  # the cycle table's "with" / "without"
                "slope": fit.slope,
                "r": fit.rvalue,
                "n": len(g),
            }
        )
    out = pd.DataFrame(rows).pivot(index="tempo_ms", columns="vision")
    out[("ratio", "with/without")] = out[("slope", "with")] / out[("slope", "without")]
    return out


def kappa_scan(tempi, gains, n_subjects, seed, aim_gain=None, reps=2, block_s=45.0) -> pd.DataFrame:
    """Noiseless eyes-closed blocks on the default table at each gain (see the module doc)."""
    with open(Path(__file__).resolve().parent / "candidates" / "noise_free.toml", "rb") as fh:
        cfg = merge(load_defaults(), tomllib.load(fh))
    app = apparatus_from_config(cfg)
    params = ControllerParams.from_dict(cfg["controller"])
    recording = RecordingParams.from_dict(cfg["recording"])
    rows = []
    for i, subj0 in enumerate(draw_population(cfg["population"], n_subjects, _rng(seed, 0))):
        for tempo in tempi:
            T = tempo / 1000.0
            ss = steady_state(app, task_r_star(subj0.r_star_m, app, reference_apparatus()), T)
            S = Controller(app, subj0, ss, False, 0.0, np.array([]), [], np.random.default_rng(0), params=params).S_db
            for G in gains:
                subj = dataclasses.replace(subj0, gain_novision=G)
                if aim_gain is not None:
                    subj = dataclasses.replace(subj, aim_gain_novision=aim_gain)
                held = 0
                for r in range(reps):
                    sim = simulate_recording(
                        app, subj, tempo, False, block_s, np.random.default_rng(500 + r), 0.0,
                        params=params, recording=recording, table0=(app.restitution, app.g_eff),
                    )  # fmt: skip
                    meta = {"subject": f"{i + 1:02d}", "session": "1", "run": 1, "tempo_ms": tempo, "vision": False}
                    cyc = cycles_table(sim, meta, rules=cfg["truth"])
                    st = cyc[cyc["steady_state"].astype(bool)]
                    err = abs(st["flight_time_s"].mean() / T - 1.0) if len(st) else math.inf
                    held += int(len(st) >= 0.8 * max(len(cyc), 1) and err <= 0.05)
                rows.append(
                    {
                        "tempo_ms": tempo,
                        "subject": f"{i + 1:02d}",
                        "theta_deg": round(math.degrees(ss.theta_c), 1),
                        "w": round(subj0.sustained_weight(tempo, False), 2),
                        "gain": G,
                        "kappa": min(max(G / S, 0.0), 1.0),
                        "held": f"{held}/{reps}",
                    }
                )
    return pd.DataFrame(rows)


def frontier_cell(base, gain, noise, tempi, n_subjects, seeds, slope_args) -> dict:
    """One pair (mean eyes-closed gain, mean eyes-closed execution noise) of ``--frontier``."""
    pop = load_defaults()["population"]
    over = copy.deepcopy(base) if base else {}
    table = over.setdefault("population", {})
    for key, mean in (("gain_novision", gain), ("motor_noise_novision", noise)):
        table[key] = {**pop[key], **table.get(key, {}), "mean": mean}
    n_miss = n_blocks = 0
    for seed in seeds:
        for app in CORNERS.values():
            df = block_outcomes(app, tempi, n_subjects=n_subjects, seed=seed, overrides=over)
            closed = df["vision"] == "without"
            n_miss += int(missed(df)[closed].sum())
            n_blocks += int(closed.sum())
    n_sub, block_s, seed = slope_args
    cycles = pd.concat(
        [c for _, _, _, c in simulate_blocks({}, [400, 600, 800, 1000], n_sub, block_s, seed, over)],
        ignore_index=True,
    )
    sl = slopes_of(cycles)
    without = cycles["vision"].astype(str) == "without"
    return {
        "gain": gain,
        "noise": noise,
        "closed_missed": f"{n_miss}/{n_blocks}",
        "slope_without": f"{sl[('slope', 'without')].min():.2f} … {sl[('slope', 'without')].max():.2f}",
        "r_without": f"{sl[('r', 'without')].min():.2f} … {sl[('r', 'without')].max():.2f}",
        "selected_without": round(float(cycles.loc[without, "selected"].astype(bool).mean()), 3),
    }


def frontier(spec, base, tempi, n_subjects, seeds, slope_args, jobs) -> pd.DataFrame:
    """``--frontier GAINS:NOISES`` (see the module doc), the pairs run on ``jobs`` processes."""
    g_txt, n_txt = spec.split(":")
    pairs = [(float(g), float(n)) for g in g_txt.split(",") for n in n_txt.split(",")]
    with concurrent.futures.ProcessPoolExecutor(max_workers=max(jobs, 1)) as ex:
        futs = [ex.submit(frontier_cell, base, g, n, tempi, n_subjects, seeds, slope_args) for g, n in pairs]
        return pd.DataFrame([f.result() for f in futs])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subjects", type=int, default=3)
    ap.add_argument("--tempi", default="400,650,900,1100")
    ap.add_argument("--block-s", type=float, default=45.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--config", default=None, help="generator TOML merged over the defaults (e.g. a candidate)")
    ap.add_argument("--slopes", action="store_true", help="also the energy-loop slopes at the thesis's tempi")
    ap.add_argument("--slope-subjects", type=int, default=6)
    ap.add_argument("--slope-block-s", type=float, default=60.0)
    ap.add_argument("--slope-seed", type=int, default=5)
    ap.add_argument("--kappa-scan", default=None, help="comma-separated eyes-closed gains G (noiseless blocks)")
    ap.add_argument("--aim-gain", type=float, default=None, help="with --kappa-scan: the eyes-closed aim gain")
    ap.add_argument("--frontier", default=None, help="GAINS:NOISES, comma-separated eyes-closed means (with noise)")
    ap.add_argument("--sweep-seeds", default="1,2", help="with --frontier: the sweep's seeds")
    ap.add_argument("--jobs", type=int, default=1, help="with --frontier: processes")
    args = ap.parse_args()
    if args.frontier:
        base = None
        if args.config:
            with open(args.config, "rb") as fh:
                base = tomllib.load(fh)
        t0 = time.perf_counter()
        seeds = [int(x) for x in args.sweep_seeds.split(",")]
        tempi = [float(x) for x in args.tempi.split(",")]
        slope_args = (args.slope_subjects, args.slope_block_s, args.slope_seed)
        fr = frontier(args.frontier, base, tempi, args.subjects, seeds, slope_args, args.jobs)
        print(
            f"== eyes-closed gain x execution noise: sweep seeds {args.sweep_seeds}, {args.subjects} subjects, "
            f"tempi {args.tempi} (eyes-closed blocks missed); Fig. 8.5 eyes-closed slopes and r at 400-1000 ms, "
            f"default table, {args.slope_subjects} subjects, {args.slope_block_s:g}-s blocks, seed {args.slope_seed} "
            f"({time.perf_counter() - t0:.0f} s); thesis: slopes {THESIS_SLOPES['without']}, r -0.60 ... -0.35"
        )
        pd.set_option("display.width", 200)
        print(fr.to_string(index=False))
        return
    if args.kappa_scan:
        t0 = time.perf_counter()
        gains = [float(x) for x in args.kappa_scan.split(",")]
        tempi = [float(x) for x in args.tempi.split(",")]
        ks = kappa_scan(tempi, gains, args.subjects, args.seed, args.aim_gain)
        print(
            f"== noiseless eyes-closed blocks, default table, seed {args.seed}, aim gain "
            f"{'the subjects' if args.aim_gain is None else args.aim_gain} ({time.perf_counter() - t0:.0f} s); "
            "kappa:held = the fraction of the deadbeat correction and the blocks (of 2) that hold the orbit"
        )
        ks["cell"] = ks["kappa"].map("{:.2f}".format) + ":" + ks["held"]
        wide = ks.pivot_table(
            index=["tempo_ms", "subject", "theta_deg", "w"], columns="gain", values="cell", aggfunc="first"
        )
        print(wide.sort_index(axis=1, ascending=False).round(2).to_string())
        return
    overrides = None
    if args.config:
        with open(args.config, "rb") as fh:
            overrides = tomllib.load(fh)
    pd.set_option("display.width", 200)
    t0 = time.perf_counter()
    tempi = [float(x) for x in args.tempi.split(",")]
    df = timing_table(overrides, tempi, args.subjects, args.block_s, args.seed)
    print(
        f"== impact timing, default table, {args.subjects} subjects, {args.block_s:g}-s blocks, seed {args.seed} "
        f"({time.perf_counter() - t0:.0f} s); hit_minus_plan < 0: the impact comes before the planned time"
    )
    print(df.round(3).to_string(index=False))
    g = df.groupby(["tempo_ms", "vision"])[["hit_minus_plan_ms", "flight_err", "steady_share"]].mean()
    print(g.round(3).to_string())
    if not args.slopes:
        return
    t0 = time.perf_counter()
    sl = slope_table(overrides, args.slope_subjects, args.slope_block_s, args.slope_seed)
    print(
        f"== energy loop on the true cycles, {args.slope_subjects} subjects, {args.slope_block_s:g}-s blocks, "
        f"seed {args.slope_seed} ({time.perf_counter() - t0:.0f} s); thesis slopes: with "
        f"{THESIS_SLOPES['with']}, without {THESIS_SLOPES['without']}, ratio 1.5-2.5"
    )
    print(sl.round(2).to_string())


if __name__ == "__main__":
    main()
