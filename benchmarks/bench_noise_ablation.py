"""Where the apparatus sweep's misses come from: each noise, and each eyes-closed setting, in turn.

The sweep of ``bench_apparatus_sweep.py`` (five apparatus corners, tempi 400-1100 ms, a
with-vision then an eyes-closed 45-s block per subject and tempo) is run for the defaults and for
one variant at a time, on several seeds, and the blocks that miss the targets (5 % of the tempo;
50 % steady-state with vision, 25 % eyes closed) are counted per seed and vision:

* ``--mode off`` (default): one noise inside a block switched off -- the table's per-impact
  restitution spread, the ready-position noise, and per vision condition the energy-estimate,
  timing and arm-speed (motor) noises and the lapses; the aiming noise (one parameter for both).
* ``--mode as-vision``: one eyes-closed parameter of the population set to its with-vision value
  (the energy-loop gain, the four noises and the lapses, the aim gain, the steady speed's time
  constant, the bimanual coupling; ``accel_ratio_novision`` 1 and no eyes-closed speed-correction
  limit), and all of them together.
* ``--mode all-but-one``: every one of those at its with-vision value except one, which keeps its
  eyes-closed default (the with-vision candidate, then each default restored).

The with-vision values are read from the configuration in use (the packaged defaults, or
``--config`` merged over them), so the variants follow it. The blocks are chaotic: compare the
sums over seeds, not one seed's counts (docs/model-measurements.md section 6).

Usage: python benchmarks/bench_noise_ablation.py [--mode off|as-vision|all-but-one]
[--seeds 1,2,3] [--subjects 3] [--block-s 45] [--jobs 2] [--config TOML]
"""

import argparse
import time
import tomllib
from multiprocessing import Pool

import pandas as pd
from juggle.synthetic.config import load_defaults, merge
from juggle.synthetic.sweep import CORNERS, block_outcomes, missed

TEMPI = [400.0, 650.0, 900.0, 1100.0]
#: noises inside a block: (label, config table, key); population keys become a constant 0
NOISES = [
    ("restitution spread", "physics", "restitution_sd"),
    ("ready-position noise", "controller", "ready_noise_deg"),
    ("aiming noise", "population", "aim_noise_deg"),
    ("energy-estimate noise, with vision", "population", "energy_noise_vision"),
    ("energy-estimate noise, eyes closed", "population", "energy_noise_novision"),
    ("timing noise, with vision", "population", "timing_noise_vision_s"),
    ("timing noise, eyes closed", "population", "timing_noise_novision_s"),
    ("motor noise, with vision", "population", "motor_noise"),
    ("motor noise, eyes closed", "population", "motor_noise_novision"),
    ("lapses, with vision", "population", "lapse_rate_vision"),
    ("lapses, eyes closed", "population", "lapse_rate_novision"),
]
#: eyes-closed population parameter -> its with-vision counterpart (a key), or a fixed value for
#: the settings that have none: the with-vision impact phase (ratio 1) and no speed-correction
#: limit (a correction of 1000 x the steady speed; the arm-speed range bounds it first)
AS_VISION = {
    "gain_novision": "gain_vision",
    "energy_noise_novision": "energy_noise_vision",
    "timing_noise_novision_s": "timing_noise_vision_s",
    "motor_noise_novision": "motor_noise",
    "lapse_rate_novision": "lapse_rate_vision",
    "aim_gain_novision": "aim_gain",
    "steady_learn_tau_novision_s": "steady_learn_tau_s",
    "aim_coupling_novision": "aim_coupling",
    "accel_ratio_novision": {"dist": "const", "value": 1.0},
    "speed_correction_limit_novision": {"dist": "const", "value": 1000.0},
}


def _as_vision(cfg: dict, names) -> dict:
    pop = cfg["population"]
    return {"population": {n: AS_VISION[n] if isinstance(AS_VISION[n], dict) else pop[AS_VISION[n]] for n in names}}


def variants(mode: str, cfg: dict) -> list[tuple[str, dict]]:
    """(label, overrides) of each variant of ``mode`` for the configuration ``cfg``, defaults first."""
    out = [("defaults", {})]
    if mode == "off":
        for label, table, k in NOISES:
            value = {"dist": "const", "value": 0.0} if table == "population" else 0.0
            out.append((f"no {label}", {table: {k: value}}))
    elif mode == "as-vision":
        out += [(f"{n} as with vision", _as_vision(cfg, [n])) for n in AS_VISION]
        out.append(("all eyes-closed settings as with vision", _as_vision(cfg, list(AS_VISION))))
    elif mode == "all-but-one":
        out.append(("all eyes-closed settings as with vision", _as_vision(cfg, list(AS_VISION))))
        for n in AS_VISION:
            out.append((f"all as with vision but {n}", _as_vision(cfg, [m for m in AS_VISION if m != n])))
    else:
        raise ValueError(f"unknown mode {mode!r} (off, as-vision, all-but-one)")
    return out


def _job(args):
    label, over, seed, n_subjects, block_s = args
    counts = {"with": 0, "without": 0}
    for app in CORNERS.values():
        df = block_outcomes(app, TEMPI, n_subjects, block_s, seed, over)
        miss = missed(df)
        for v in counts:
            counts[v] += int(miss[df["vision"] == v].sum())
    return label, seed, counts


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", default="off", choices=["off", "as-vision", "all-but-one"])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--subjects", type=int, default=3)
    ap.add_argument("--block-s", type=float, default=45.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--config", default=None, help="generator TOML merged over the defaults (e.g. a candidate)")
    args = ap.parse_args()
    base = {}
    if args.config:
        with open(args.config, "rb") as fh:
            base = tomllib.load(fh)
    cfg = merge(load_defaults(), base)
    seeds = [int(s) for s in args.seeds.split(",")]
    vs = variants(args.mode, cfg)
    tasks = [(label, merge(base, over), s, args.subjects, args.block_s) for label, over in vs for s in seeds]
    t0 = time.perf_counter()
    with Pool(args.jobs) as pool:
        results = pool.map(_job, tasks, chunksize=1)
    per = {(label, seed): c for label, seed, c in results}
    n_blocks = args.subjects * len(TEMPI) * len(CORNERS)
    rows = []
    for label, _ in vs:
        row = {"variant": label}
        for v, name in (("with", "with vision"), ("without", "eyes closed")):
            row[name] = " ".join(str(per[(label, s)][v]) for s in seeds)
            row[f"{name} sum"] = sum(per[(label, s)][v] for s in seeds)
        row["total"] = row["with vision sum"] + row["eyes closed sum"]
        rows.append(row)
    pd.set_option("display.width", 200)
    pd.set_option("display.max_colwidth", 60)
    print(
        f"== sweep misses per seed ({', '.join(map(str, seeds))}; {n_blocks} blocks per vision and seed), "
        f"mode {args.mode}{', config ' + args.config if args.config else ''}"
    )
    print(pd.DataFrame(rows).to_string(index=False))
    print(f"({time.perf_counter() - t0:.0f} s, {args.jobs} jobs)")


if __name__ == "__main__":
    main()
