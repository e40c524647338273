"""How much arm-speed scatter the synthetic subject's loop tolerates, beside the thesis's.

The thesis's subjects juggle steadily with a large arm-speed scatter: with Fig. 8.5's slope
(ΔV% on ΔE%) and r, and Table 8.3's energy SD, the arm speed at impact varies by
SD(ΔV%) = |slope| · SD(ΔE%) / |r| and by SD(ΔV%) · sqrt(1 - r²) around the energy loop's line
(the part the puck's energy does not explain). This script prints that implied scatter, then
runs the population with its execution noise on the arm speed (``motor_noise``,
``motor_noise_novision``: mean and SD of the population scaled by a factor) and prints, per
factor:

* on the default table at the thesis's tempi (true selected cycles, normalised as the analysis
  does): SD(ΔE%), SD(ΔV%), the Fig. 8.5 slope and r, the scatter around the line, and the
  steady share, per vision;
* on the five apparatus corners of ``bench_apparatus_sweep.py`` (tempi 400-1100 ms): the mean
  steady share per vision and the blocks that miss the targets (5 % of the tempo; 50 % steady
  with vision, 25 % eyes closed).

Table 8.3's SDs pool the nine subjects (between-subject offsets included), so the implied
scatter is an upper bound for the within-subject scatter of Fig. 8.5.

Usage: python benchmarks/bench_motor_noise.py [--factors 0,0.5,1,1.5,2] [--subjects 3]
[--block-s 45] [--seed 1] [--loop-subjects 6] [--loop-block-s 60] [--jobs 2] [--config TOML]
"""

import argparse
import math
import time
import tomllib
from multiprocessing import Pool

import numpy as np
import pandas as pd
from bench_chapter8_seeds import THESIS
from juggle.synthetic.config import load_defaults, merge
from juggle.synthetic.sweep import CORNERS, block_outcomes, missed, simulate_blocks

from juggle_analysis.stats.energy import energy_loop_points

#: Fig. 8.5 (thesis §8.3.3): middle of the slope range and the typical r (with, without vision)
THESIS_LOOP = {"with": (-1.075, -0.66), "without": (-0.54, -0.47)}
LOOP_TEMPI = [400, 600, 800, 1000]


def thesis_scatter() -> pd.DataFrame:
    """The arm-speed scatter that Table 8.3's energy SD and Fig. 8.5's slope and r imply (%)."""
    rows = []
    for tempo in LOOP_TEMPI:
        for k, vision in enumerate(("with", "without")):
            sd_e = 100.0 * THESIS["energy_sd"][tempo][k] / THESIS["energy_mean"][tempo][k]
            slope, r = THESIS_LOOP[vision]
            sd_v = abs(slope) * sd_e / abs(r)
            rows.append(
                {
                    "tempo_ms": tempo,
                    "vision": vision,
                    "sd_dE_pct": sd_e,
                    "sd_dV_pct": sd_v,
                    "sd_dV_off_line_pct": sd_v * math.sqrt(1 - r * r),
                }
            )
    return pd.DataFrame(rows)


def scaled_noise(factor: float, base: dict) -> dict:
    """``[population]`` overrides: the motor-noise distributions of ``base`` with mean and SD x factor."""
    out = {}
    for key in ("motor_noise", "motor_noise_novision"):
        d = dict(base["population"][key])
        if factor == 0.0:
            out[key] = {"dist": "const", "value": 0.0}
            continue
        d["mean"] = d["mean"] * factor
        d["sd"] = d["sd"] * factor
        d["min"] = min(d.get("min", 0.0), d["mean"])
        out[key] = d
    return {"population": out}


def loop_numbers(overrides: dict, n_subjects: int, block_s: float, seed: int) -> pd.DataFrame:
    """Per vision, pooled over the thesis's tempi on the default table: SD(ΔE%), SD(ΔV%), slope,
    r, the scatter off the line and the steady share."""
    cycles, steady = [], []
    for meta, _, _, cyc in simulate_blocks({}, LOOP_TEMPI, n_subjects, block_s, seed, overrides):
        cycles.append(cyc)
        steady.append(
            {"vision": "with" if meta["vision"] else "without", "share": float(cyc["steady_state"].astype(bool).mean())}
        )
    pts = energy_loop_points(pd.concat(cycles, ignore_index=True))
    sh = pd.DataFrame(steady).groupby("vision")["share"].mean()
    rows = []
    for vision, g in pts.groupby("vision"):
        x, y = g["d_energy_pct"].to_numpy(), g["d_velocity_pct"].to_numpy()
        r = float(np.corrcoef(x, y)[0, 1])
        rows.append(
            {
                "vision": str(vision),
                "sd_dE_pct": float(np.std(x, ddof=1)),
                "sd_dV_pct": float(np.std(y, ddof=1)),
                "slope": float(np.polyfit(x, y, 1)[0]),
                "r": r,
                "sd_dV_off_line_pct": float(np.std(y, ddof=1)) * math.sqrt(1 - r * r),
                "steady_share": float(sh[str(vision)]),
                "n": len(g),
            }
        )
    return pd.DataFrame(rows)


def corner_numbers(overrides: dict, n_subjects: int, block_s: float, seed: int) -> pd.DataFrame:
    """Per corner x vision: mean steady share and blocks missing the targets."""
    rows = []
    for name, app in CORNERS.items():
        df = block_outcomes(app, [400, 650, 900, 1100], n_subjects, block_s, seed, overrides)
        miss = missed(df)
        for vision, g in df.assign(miss=miss).groupby("vision"):
            rows.append(
                {
                    "corner": name,
                    "vision": vision,
                    "steady_share": g["steady_share"].mean(),
                    "misses": int(g["miss"].sum()),
                    "blocks": len(g),
                }
            )
    return pd.DataFrame(rows)


def _job(args):
    factor, base_over, a = args
    over = merge(base_over, scaled_noise(factor, merge(load_defaults(), base_over)))
    t0 = time.perf_counter()
    loop = loop_numbers(over, a["loop_subjects"], a["loop_block_s"], a["seed"]).assign(factor=factor)
    corners = corner_numbers(over, a["subjects"], a["block_s"], a["seed"]).assign(factor=factor)
    return loop, corners, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--factors", default="0,0.5,1,1.5,2", help="motor-noise factors (x the population's)")
    ap.add_argument("--subjects", type=int, default=3)
    ap.add_argument("--block-s", type=float, default=45.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--loop-subjects", type=int, default=6)
    ap.add_argument("--loop-block-s", type=float, default=60.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--config", default=None, help="generator TOML merged over the defaults (e.g. a candidate)")
    args = ap.parse_args()
    base = {}
    if args.config:
        with open(args.config, "rb") as fh:
            base = tomllib.load(fh)
    pd.set_option("display.width", 200)
    print("== implied by the thesis (Table 8.3 energy SD / mean; Fig. 8.5 slope -1.075 / -0.54, r -0.66 / -0.47)")
    th = thesis_scatter()
    print(th.round(1).to_string(index=False))
    factors = [float(f) for f in args.factors.split(",")]
    d = merge(load_defaults(), base)["population"]
    print(
        f"== model: motor noise (relative SD of the arm speed at impact) = factor x population "
        f"(with vision {d['motor_noise']['mean']}, eyes closed {d['motor_noise_novision']['mean']})"
    )
    a = vars(args)
    t0 = time.perf_counter()
    with Pool(max(args.jobs, 1)) as pool:
        res = pool.map(_job, [(f, base, a) for f in factors])
    loop = pd.concat([r[0] for r in res], ignore_index=True)
    corners = pd.concat([r[1] for r in res], ignore_index=True)
    print(
        f"-- default table, tempi {LOOP_TEMPI} ms pooled, {args.loop_subjects} subjects x {args.loop_block_s:g}-s "
        f"blocks, seed {args.seed}: true selected cycles"
    )
    print(loop.set_index(["factor", "vision"]).round(3).to_string())
    print(f"-- apparatus corners, {args.subjects} subjects x {args.block_s:g}-s blocks, seed {args.seed}")
    piv = corners.pivot_table(index="factor", columns="vision", values=["steady_share", "misses"], aggfunc="sum")
    piv[("steady_share", "with")] /= len(CORNERS)
    piv[("steady_share", "without")] /= len(CORNERS)
    piv[("blocks", "")] = corners.groupby("factor")["blocks"].sum()
    print(piv.round(3).to_string())
    print(f"({time.perf_counter() - t0:.0f} s, {args.jobs} jobs)")


if __name__ == "__main__":
    main()
