"""Chapter 8 numbers of the default synthetic population on several seeds, beside the thesis's.

For each seed a study with the thesis design (9 subjects, 400/600/800/800/1000/1000-ms blocks of
120-s halves; ``--sessions`` sessions, 1 by default) is written with ``juggle.synthetic``, and the
Chapter 8 tables are computed on its ground truth (``truth/*_cycles.tsv``, selected cycles, with
``juggle.synthetic.summary``): Table 8.1, Table 8.2, Table 8.3 (mid-flight energy mean, SD and
the F-ratio of the variances without / with vision) and the Fig. 8.5 energy-loop slopes and r,
with the slope's split into the lever arm and the arm's speed at the contact (docs/model-measurements.md
section 12) and the energy's return map beside what the thesis's slope and r imply on it (section 13).
Each seed's report ends with the share of the possible impacts kept as selected cycles and the
numbers outside the tolerances of docs/model.md section 7, and with several seeds a last table
gives each number outside on any seed across the seeds (mean, SD, range, seeds outside); before
the seeds, the energy of the orbit that Table 8.1's flight time and angle imply on the configured
table, beside Table 8.3.
The truth's tables are the pipeline's to about 0.01 (docs/design.md); this script does not run
the analysis pipeline. Long: several minutes per seed on two cores.

Usage: python benchmarks/bench_chapter8_seeds.py [--seeds 101,202,303] [--sessions 1] [--out DIR] [--config TOML]
"""

import argparse
import math
import tempfile
import time
import tomllib
from pathlib import Path

import pandas as pd
from juggle.synthetic.config import load_defaults, merge
from juggle.synthetic.controller import steady_state_at_angle
from juggle.synthetic.study import apparatus_from_config, write_study
from juggle.synthetic.summary import (
    by_condition,
    energy_loop,
    energy_loop_kinematics,
    energy_return_map,
    load_truth_cycles,
    table_8_1,
    table_8_2,
)

TEMPI = [400, 600, 800, 1000]
# thesis Tables 8.1-8.3 and Fig. 8.5 (with, without vision)
THESIS = {
    "flight_time_ms": {400: (412, 406), 600: (600, 599), 800: (806, 805), 1000: (997, 977)},
    "theta_impact_deg": {400: (21.6, 22.1), 600: (31.9, 32.2), 800: (42.5, 42.3), 1000: (51.5, 49.9)},
    "table_8_2": {"synchronised": (9, 6, 2, 2), "intermediate": (0, 2, 2, 1), "decoupled": (0, 1, 5, 6)},
    "energy_mean": {400: (2.01, 1.97), 600: (1.9, 1.85), 800: (1.92, 1.89), 1000: (1.93, 1.94)},
    "energy_sd": {400: (0.40, 0.56), 600: (0.37, 0.50), 800: (0.38, 0.49), 1000: (0.38, 0.47)},
    "f_ratio": {400: 1.67, 600: 1.86, 800: 1.66, 1000: 1.56},
    "slope": {"with": "-1.00 ... -1.15", "without": "-0.49 ... -0.59"},
    "slope_mid": {"with": -1.075, "without": -0.54},
    "r_mid": {"with": -0.66, "without": -0.47},
    "r": {"with": "about -0.66", "without": "about -0.47"},
    "kept": 31997 / 74880,
}


def chapter8(cyc: pd.DataFrame) -> dict:
    """The Chapter 8 numbers of one study's truth cycles (see module doc)."""
    t1 = table_8_1(cyc).set_index(["tempo_ms", "vision"])
    bc = by_condition(cyc).set_index(["tempo_ms", "vision"])
    el = energy_loop(cyc).set_index(["tempo_ms", "vision"])
    kin = energy_loop_kinematics(cyc).set_index(["tempo_ms", "vision"])
    rmap = energy_return_map(cyc).set_index(["tempo_ms", "vision"])
    out = {"t81": t1, "t82": table_8_2(cyc), "bc": bc, "el": el, "kin": kin, "map": rmap}
    out["f_ratio"] = {t: (bc.loc[(t, "without"), "energy_sd"] / bc.loc[(t, "with"), "energy_sd"]) ** 2 for t in TEMPI}
    return out


def _pair(d, t, col):
    return f"{d.loc[(t, 'with'), col]:.2f}/{d.loc[(t, 'without'), col]:.2f}"


def _thesis(key, t):
    a, b = THESIS[key][t]
    return f"[{a}/{b}]"


# the tolerances around the thesis (docs/model.md, "Chapter 8 on untuned seeds")
TOL = {"dt_frac": 0.04, "theta_deg": 1.5, "t82_subjects": 2, "mean_frac": 0.10, "sd_frac": 0.25}
RANGES = {
    "f_ratio": (1.3, 2.4),
    "slope_with": (-1.25, -0.90),
    "slope_without": (-0.70, -0.40),
    "slope_ratio": (1.5, 2.5),
    "r_with": (-0.78, -0.55),
    "r_without": (-0.60, -0.35),
}


def checked(res: dict) -> list[tuple[str, float, float, float]]:
    """Every Chapter 8 number of ``res`` the tolerances check: (name, value, low, high), the
    value inside [low, high] when it is within ``TOL`` / ``RANGES`` of the thesis."""
    out = []
    t1, bc, el = res["t81"], res["bc"], res["el"]
    for t in TEMPI:
        for i, vis in enumerate(("with", "without")):
            dt0, th0 = THESIS["flight_time_ms"][t][i], THESIS["theta_impact_deg"][t][i]
            e0, sd0 = THESIS["energy_mean"][t][i], THESIS["energy_sd"][t][i]
            out.append((f"dt {t} {vis}", t1.loc[(t, vis), "flight_time_ms"], *_rel(dt0, TOL["dt_frac"])))
            out.append(
                (
                    f"theta {t} {vis}",
                    t1.loc[(t, vis), "theta_impact_deg"],
                    th0 - TOL["theta_deg"],
                    th0 + TOL["theta_deg"],
                )
            )
            out.append((f"E mean {t} {vis}", bc.loc[(t, vis), "energy_midflight_m2s2"], *_rel(e0, TOL["mean_frac"])))
            out.append((f"E SD {t} {vis}", bc.loc[(t, vis), "energy_sd"], *_rel(sd0, TOL["sd_frac"])))
            out.append((f"slope {t} {vis}", el.loc[(t, vis), "slope"], *RANGES[f"slope_{vis}"]))
            out.append((f"r {t} {vis}", el.loc[(t, vis), "r"], *RANGES[f"r_{vis}"]))
        out.append((f"F {t}", res["f_ratio"][t], *RANGES["f_ratio"]))
        ratio = el.loc[(t, "with"), "slope"] / el.loc[(t, "without"), "slope"]
        out.append((f"slope ratio {t}", ratio, *RANGES["slope_ratio"]))
    t82 = res["t82"].reindex(index=list(THESIS["table_8_2"]), columns=TEMPI, fill_value=0)
    for beh, row in t82.iterrows():
        for t, v, th in zip(TEMPI, row, THESIS["table_8_2"][beh], strict=True):
            out.append((f"Table 8.2 {beh} {t}", float(v), th - TOL["t82_subjects"], th + TOL["t82_subjects"]))
    return out


def _rel(x0: float, frac: float) -> tuple[float, float]:
    return x0 * (1 - frac), x0 * (1 + frac)


def misses(res: dict) -> list[str]:
    """The Chapter 8 numbers of ``res`` outside the tolerances ``TOL`` / ``RANGES``."""
    return [name for name, v, lo, hi in checked(res) if not lo <= v <= hi]


def report_across(rows: dict[int, list]) -> None:
    """Each checked number across the seeds: its mean, SD and range, the tolerance, and on how many
    seeds it is outside -- a number outside on most seeds is the model's, one outside on a few the
    seeds' spread at a tolerance's edge. Only the numbers outside on at least one seed."""
    seeds = sorted(rows)
    names = [r[0] for r in rows[seeds[0]]]
    table = []
    for k, name in enumerate(names):
        vals = pd.Series([rows[s][k][1] for s in seeds], dtype=float)
        lo, hi = rows[seeds[0]][k][2], rows[seeds[0]][k][3]
        out = int(((vals < lo) | (vals > hi)).sum())
        if out:
            table.append(
                (
                    name,
                    out,
                    vals.mean(),
                    vals.std(ddof=1) if len(vals) > 1 else float("nan"),
                    vals.min(),
                    vals.max(),
                    lo,
                    hi,
                )
            )
    print(f"== across the {len(seeds)} seeds: the numbers outside the tolerances on any seed")
    print(f"  {'number':34s} {'seeds out':>9s} {'mean':>8s} {'SD':>7s} {'min':>8s} {'max':>8s}  tolerance")
    for name, out, m, sd, mn, mx, lo, hi in sorted(table, key=lambda x: (-x[1], x[0])):
        print(f"  {name:34s} {out:9d} {m:8.3f} {sd:7.3f} {mn:8.3f} {mx:8.3f}  [{lo:.3f}, {hi:.3f}]")
    total = sum(x[1] for x in table)
    print(f"  {total} of {len(names) * len(seeds)} outside ({len(names)} numbers x {len(seeds)} seeds)")


def implied_energy(app, flight_ms: float, theta_deg: float) -> float:
    """Mid-flight energy (m²/s²) of the period-one orbit with this flight time and impact angle on
    ``app`` (thesis eqs. 6.11-6.12 with the table's pivots and puck radius)."""
    return steady_state_at_angle(app, math.radians(theta_deg), flight_ms / 1000.0).energy


def report_implied(app) -> None:
    """What Table 8.1 implies for Table 8.3: the energy of the orbit with the thesis's mean flight
    time and impact angle, beside the thesis's mean energy."""
    print("== Table 8.1 -> orbit energy on this table (thesis eqs. 6.11-6.12) [Table 8.3 mean], with/without")
    for t in TEMPI:
        e = [implied_energy(app, THESIS["flight_time_ms"][t][i], THESIS["theta_impact_deg"][t][i]) for i in (0, 1)]
        print(f"  {t:4d} ms  E {e[0]:.2f}/{e[1]:.2f} {_thesis('energy_mean', t)}")


def kept_share(cyc: pd.DataFrame, design: dict) -> dict:
    """Selected cycles / the impacts the design's beeps allow (block_s / tempo per recording), per
    vision and overall; the thesis kept 31,997 of 9 x 4 x 2 x 1040 = 74,880 (§8.2.2)."""
    per_session = sum(design["block_s"] / (t / 1000.0) for t in design["blocks_ms"])
    per_vision = design["subjects"] * design["sessions"] * per_session
    sel = cyc[cyc["selected"].astype(bool)]
    out = {v: float((sel["vision"] == v).sum()) / per_vision for v in ("with", "without")}
    out["overall"] = len(sel) / (2 * per_vision)
    return out


def _both(th: dict, key: str) -> str:
    return "/".join(f"{th[v][key]:.2f}" if v in th else "nan" for v in ("with", "without"))


def thesis_map(m: pd.Series, vision: str) -> dict:
    """What the thesis's Fig. 8.5 slope g and r mean on the model's energy return map ``m``
    (a row of ``energy_return_map``): ``lam`` = a + b g + c rho with the model's radius slope rho;
    ``lam_max``, the largest lam that r allows for a loop whose arm-speed scatter off the line,
    SD(ΔV%) sqrt(1 - r²), all reaches the next energy through b: var(ΔE)(1 - lam²) >= b² g²
    var(ΔE) (1 - r²) / r²; ``rho_max``, the radius slope at which lam = lam_max (docs/model-measurements.md
    section 13)."""
    g, r = THESIS["slope_mid"][vision], THESIS["r_mid"][vision]
    a, b, c = m["a"], m["b"], m["c"]
    lam_max = math.sqrt(max(0.0, 1.0 - b * b * g * g * (1 - r * r) / (r * r)))
    return {"lam": a + b * g + c * m["radius_slope"], "lam_max": lam_max, "rho_max": (lam_max - a - b * g) / c}


def report(seed: int, res: dict) -> None:
    print(f"== seed {seed}: model with/without [thesis with/without]")
    for t in TEMPI:
        print(
            f"  {t:4d} ms  dt {_pair(res['t81'], t, 'flight_time_ms')} {_thesis('flight_time_ms', t)}"
            f"  theta {_pair(res['t81'], t, 'theta_impact_deg')} {_thesis('theta_impact_deg', t)}"
            f"  E {_pair(res['bc'], t, 'energy_midflight_m2s2')} {_thesis('energy_mean', t)}"
            f"  SD {_pair(res['bc'], t, 'energy_sd')} {_thesis('energy_sd', t)}"
            f"  F {res['f_ratio'][t]:.2f} [{THESIS['f_ratio'][t]}]"
            f"  slope {_pair(res['el'], t, 'slope')}  r {_pair(res['el'], t, 'r')}"
        )
    print("  Fig. 8.5's slope = local - radius slope (docs/model-measurements.md section 12), with/without:")
    for t in TEMPI:
        print(
            f"  {t:4d} ms  radius {_pair(res['kin'], t, 'radius_slope')} (r {_pair(res['kin'], t, 'r_radius')})"
            f"  local {_pair(res['kin'], t, 'local_slope')}  energy lag-1 r {_pair(res['kin'], t, 'energy_lag1_r')}"
        )
    print(
        "  energy return map dE(k+1) = a dE(k) + b dV(k) + c dR(k)"
        " (docs/model-measurements.md section 13), with/without:"
        " lam = a + b slope + c radius slope; at the thesis's mid slope (-1.075/-0.54) lam would be"
        " a + b g + c rho, its r allows at most lam_max, which the radius slope meets at rho_max"
    )
    mp = res["map"]
    for t in TEMPI:
        th = {v: thesis_map(mp.loc[(t, v)], v) for v in ("with", "without") if (t, v) in mp.index}
        print(
            f"  {t:4d} ms  a {_pair(mp, t, 'a')}  b {_pair(mp, t, 'b')}  c {_pair(mp, t, 'c')}"
            f"  lam {_pair(mp, t, 'lam')}  slope at lam 1 {_pair(mp, t, 'slope_at_unit_lam')}"
            f"  | thesis's slope: lam {_both(th, 'lam')}  lam_max {_both(th, 'lam_max')}"
            f"  rho_max {_both(th, 'rho_max')}"
        )
    print(
        f"  Fig. 8.5 thesis: slope with {THESIS['slope']['with']}, without {THESIS['slope']['without']};"
        f" r with {THESIS['r']['with']}, without {THESIS['r']['without']}"
    )
    t82 = res["t82"].reindex(columns=TEMPI, fill_value=0)
    for beh, row in t82.iterrows():
        model = "/".join(str(int(v)) for v in row)
        thesis = "/".join(map(str, THESIS["table_8_2"][beh]))
        print(f"  Table 8.2 {beh:13s} {model} [{thesis}]")
    k = res["kept"]
    print(
        f"  selected / possible impacts: with {k['with']:.3f}, without {k['without']:.3f}, overall {k['overall']:.3f}"
        f" [thesis overall {THESIS['kept']:.3f}]"
    )
    m = misses(res)
    print(f"  outside the tolerances ({len(m)}): {', '.join(m) if m else 'none'}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="101,202,303")
    ap.add_argument("--sessions", type=int, default=1)
    ap.add_argument("--subjects", type=int, default=9)
    ap.add_argument("--block-s", type=float, default=120.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None, help="keep the studies here (default: a temporary folder)")
    ap.add_argument("--config", default=None, help="generator TOML merged over the defaults (e.g. a candidate)")
    args = ap.parse_args()
    design = {"subjects": args.subjects, "sessions": args.sessions, "block_s": args.block_s}
    config = {"design": design, "sensors": {"headeye": "simple"}}  # the gaze does not enter these tables
    if args.config:
        with open(args.config, "rb") as fh:
            config = merge(tomllib.load(fh), config)
    cfg = merge(load_defaults(), config)
    report_implied(apparatus_from_config(cfg))
    across = {}
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.out or tmp)
        for seed in (int(s) for s in args.seeds.split(",")):
            t0 = time.perf_counter()
            study = root / f"seed-{seed}"
            write_study(study, config, seed=seed, jobs=args.jobs)
            cyc = load_truth_cycles(study)
            res = chapter8(cyc)
            res["kept"] = kept_share(cyc, {**cfg["design"], **design})
            report(seed, res)
            print(f"  ({time.perf_counter() - t0:.0f} s)")
            across[seed] = checked(res)
    if len(across) > 1:
        report_across(across)


if __name__ == "__main__":
    main()
