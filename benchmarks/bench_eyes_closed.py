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

Usage: python benchmarks/bench_eyes_closed.py [--subjects 3] [--tempi 400,650,900,1100]
[--block-s 45] [--seed 1] [--config TOML] [--slopes [--slope-subjects 6] [--slope-block-s 60]]
"""

import argparse
import time
import tomllib

import pandas as pd
from juggle.synthetic.sweep import impact_timing, simulate_blocks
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
    args = ap.parse_args()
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
