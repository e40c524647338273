"""Tempo keeping and steady share of the synthetic population on apparatus corners.

For each corner of the apparatus range (tilt 8-16 deg, e 0.35-0.65, pivots +-3-7 cm, arms
0.8-1.2 m, Optotrak 100-500 Hz) and tempi 400-1100 ms, each subject juggles a with-vision then an
eyes-closed 45-s block; the table gives per tempo x vision the worst block's |mean steady flight
time / tempo - 1| and the smallest and mean share of steady-state impacts (truth cycles), and
counts the blocks that miss the targets (5 %; 50 % with vision, 25 % eyes closed). Eyes closed it
also gives the mean steady share of the blind flights (those with the eyes closed over 80 % of the
flight, the thesis's criterion) and the mean share of the block with the eyes open, and counts the
eyes-closed blocks whose blind flights are under a quarter steady ("blind" in the seeds' table).

The run ends with the missed blocks per corner, vision and tempo, summed over the seeds, and the
losses of the puck per block by vision and tempo over every corner and seed, by reason (a contact
below the pivot or a fall out of the wedge, a contact past the arm's end, a stall, the pickup of a
puck rattling low in the wedge), with the share of the losses that follow a flight shorter than
0.6 dt* (the energy run down).

``--config benchmarks/candidates/noise_free.toml`` measures the planner without any noise inside
a block (its deterministic stability on each table); ``--misses`` lists the blocks that miss.
``--seeds 1,2,3,4,5`` runs the sweep for each seed (population and simulation) in turn and ends with
the misses per seed and their sum: the blocks are chaotic, so a comparison of two configurations
needs several seeds (docs/model-measurements.md section 6).

Usage: python benchmarks/bench_apparatus_sweep.py [--subjects 3] [--tempi 400,650,900,1100]
[--seed 1 | --seeds 1,2,...] [--config TOML] [--misses]
"""

import argparse
import time
import tomllib

import pandas as pd
from juggle.synthetic.sweep import CORNERS, LOSS_REASONS, SHORT_FLIGHT_FRAC, block_outcomes, missed


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--subjects", type=int, default=3)
    ap.add_argument("--tempi", default="400,650,900,1100")
    ap.add_argument("--block-s", type=float, default=45.0)
    ap.add_argument("--seed", type=int, default=1, help="population and simulation seed")
    ap.add_argument("--seeds", default=None, help="comma-separated seeds, each swept in turn (overrides --seed)")
    ap.add_argument("--config", default=None, help="generator TOML merged over the defaults (e.g. a candidate)")
    ap.add_argument("--misses", action="store_true", help="list every block that misses a target")
    args = ap.parse_args()
    overrides = None
    if args.config:
        with open(args.config, "rb") as fh:
            overrides = tomllib.load(fh)
    tempi = [float(x) for x in args.tempi.split(",")]
    pd.set_option("display.width", 200)
    seeds = [int(x) for x in args.seeds.split(",")] if args.seeds else [args.seed]
    per_seed = []
    for seed in seeds:
        if len(seeds) > 1:
            print(f"### seed {seed}")
        per_seed.append(sweep(tempi, args.subjects, args.block_s, seed, overrides, args.misses))
    if len(seeds) > 1:
        cols = ["seed", "missed", "with vision", "eyes closed", "blind"]
        rows = [
            [s, m["with"] + m["without"], m["with"], m["without"], m["blind"]]
            for s, m in zip(seeds, per_seed, strict=True)
        ]
        rows.append(["sum", *(sum(r[i] for r in rows) for i in (1, 2, 3, 4))])
        n = per_seed[0]["n"]
        n_all = n["with"] + n["without"]
        print(f"SEEDS (blocks missed of {n_all} per seed; with vision / eyes closed of {n['with']} each)")
        print(pd.DataFrame(rows, columns=cols).to_string(index=False))
    # where the misses are: blocks missed per corner, tempo and vision, summed over the seeds
    cells = pd.Series({k: sum(m["cells"].get(k, 0) for m in per_seed) for k in per_seed[0]["cells"]})
    cells.index = cells.index.set_names(["corner", "tempo_ms", "vision"])
    table = cells.unstack(["vision", "tempo_ms"]).sort_index(axis=1).reindex(list(CORNERS))
    print(f"MISSED BLOCKS by corner, vision and tempo (of {args.subjects * len(seeds)} each, summed over the seeds)")
    print(table.to_string())
    print_losses(pd.concat([m["blocks"] for m in per_seed], ignore_index=True))


def print_losses(blocks):
    """The losses of the puck per block by vision and tempo, every corner and seed together."""
    cols = [f"losses_{r}" for r in LOSS_REASONS]
    g = blocks.groupby(["vision", "tempo_ms"])
    table = g[["losses", *cols]].mean().rename(columns=lambda c: c.removeprefix("losses_"))
    short = g["losses_after_short_flight"].sum() / g["losses"].sum().where(lambda n: n > 0)
    table[f"after flight < {SHORT_FLIGHT_FRAC:g} dt*"] = short
    print(f"LOSSES of the puck per block by vision and tempo ({len(blocks)} blocks; all corners and seeds)")
    print(table.round(2).to_string())


def sweep(tempi, n_subjects, block_s, seed, overrides, misses):
    """One seed's sweep over the corners; prints the tables and returns the misses by vision,
    under ``cells`` by corner x tempo x vision, and under ``blocks`` every block's outcomes."""
    total = {"with": [0, 0], "without": [0, 0]}
    cells = {}
    blind = 0
    blocks = []
    for name, app in CORNERS.items():
        t0 = time.perf_counter()
        df = block_outcomes(app, tempi, n_subjects=n_subjects, block_s=block_s, seed=seed, overrides=overrides)
        blocks.append(df.assign(corner=name))
        df["abs_err"] = df["flight_err"].abs()
        miss = missed(df)
        g = df.groupby(["tempo_ms", "vision"]).agg(
            worst_flight_err=("abs_err", "max"),
            min_steady=("steady_share", "min"),
            mean_steady=("steady_share", "mean"),
            mean_blind_steady=("blind_steady_share", "mean"),
            mean_eyes_open=("eyes_open_frac", "mean"),
        )
        print(f"== {name} {app}  ({time.perf_counter() - t0:.0f} s): {int(miss.sum())}/{len(df)} blocks miss")
        print(g.round(3).to_string())
        if misses and miss.any():
            cols = ["subject", "tempo_ms", "vision", "flight_err", "steady_share", "n_impacts"]
            print("  missed blocks:\n" + df.loc[miss, cols].round(3).to_string(index=False))
        for (tempo, vis), m in miss.groupby([df["tempo_ms"], df["vision"]]):
            cells[(name, tempo, vis)] = int(m.sum())
        blind += int((df.loc[df["vision"] == "without", "blind_steady_share"].fillna(0.0) < 0.25).sum())
        for v in total:
            total[v][0] += int(miss[df["vision"] == v].sum())
            total[v][1] += int((df["vision"] == v).sum())
    n_miss = sum(m for m, _ in total.values())
    n_all = sum(n for _, n in total.values())
    print(
        f"TOTAL {n_miss} of {n_all} blocks miss "
        f"(with vision {total['with'][0]}/{total['with'][1]}, "
        f"eyes closed {total['without'][0]}/{total['without'][1]}); "
        f"eyes closed, blind flights under a quarter steady: {blind}"
    )
    return {
        "with": total["with"][0],
        "without": total["without"][0],
        "blind": blind,
        "n": {v: total[v][1] for v in total},
        "cells": cells,
        "blocks": pd.concat(blocks, ignore_index=True),
    }


if __name__ == "__main__":
    main()
