"""``juggle validate STUDY DERIV``: compare the derivatives with ``STUDY/truth/`` (synthetic studies).

Every check is one row of :data:`TOLERANCES` (metric, comparison, tolerance,
source issue). The table printed and written to ``DERIV/validation.csv`` has
the columns ``metric, unit, tolerance, observed, n, pass, source, note``.

Matching (a documented choice): per juggling recording, a detected impact and
a true impact are paired when each is the other's nearest neighbour in time
and they are less than ``MATCH_WINDOW_S`` apart. The "truth steady-state
impacts" are the rows of ``truth/<stem>_cycles.tsv`` with ``steady_state``.

* recall = matched steady-state truth impacts / all steady-state truth impacts;
* precision = detections matched to a steady-state truth impact / (those +
  unmatched detections lying inside a steady-state stretch, i.e. between two
  successive steady-state truth impacts);
* timing, arm attribution and the per-impact / per-cycle errors are over the
  matched steady-state impacts (per-cycle metrics over those the pipeline
  also selected); errors are absolute, or relative to |truth| where the
  tolerance is a percentage; the statistic is the 95th percentile (p95) unless
  the metric name says otherwise;
* selection: the reference is the truth's ``selected`` column when present
  (``steady_state`` plus the eyes-closed rule of blocks without vision, i.e.
  what §8.2.2 should keep), else ``steady_state``. kept = reference cycles the
  pipeline selected (an undetected one counts as not kept); non-steady =
  selected cycles outside the reference (or matching no true impact).
"""

from __future__ import annotations

import json
import operator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

MATCH_WINDOW_S = 0.020  # pairing window for detected ↔ true impacts (s); ≪ the shortest flight (0.4 s)


@dataclass(frozen=True)
class Tol:
    metric: str
    op: str  # "<=" or ">="
    tolerance: float
    unit: str
    source: str
    note: str = ""


_RECORDING = "per-recording analysis (docs/outputs.md, validation.csv)"
_GAZE = "gaze (docs/outputs.md, validation.csv)"

#: The tolerances, in one place, with their source.
TOLERANCES: list[Tol] = [
    Tol("impacts.recall", ">=", 99.0, "%", _RECORDING, "steady-state truth impacts detected"),
    Tol("impacts.precision", ">=", 99.0, "%", _RECORDING, "detections in steady-state stretches that are true impacts"),
    Tol("impacts.timing_median_ms", "<=", 1.0, "ms", _RECORDING, "median |t_detected − t_true|"),
    Tol("impacts.timing_p99_ms", "<=", 3.0, "ms", _RECORDING, "99th percentile |t_detected − t_true|"),
    Tol("impacts.arm_attribution", ">=", 100.0, "%", _RECORDING, "matched impacts attributed to the right arm"),
    Tol("impact.theta_p95_deg", "<=", 0.3, "°", _RECORDING, "|θ| at impact"),
    Tol("impact.r_p95_mm", "<=", 5.0, "mm", _RECORDING, "radial distance at impact"),
    Tol("impact.flight_time_p95_ms", "<=", 2.0, "ms", _RECORDING, "flight time t_k − t_{k−1}"),
    Tol("impact.arm_speed_p95_pct", "<=", 3.0, "%", _RECORDING, "arm speed at impact, relative"),
    Tol("cycle.energy_p95_pct", "<=", 1.0, "%", _RECORDING, "mid-flight energy, relative"),
    Tol("cycle.sync_index_p95", "<=", 0.05, "", _RECORDING, "synchronisation index, absolute"),
    Tol("cycle.activity_p95_pp", "<=", 5.0, "pp", _RECORDING, "activity period, percentage points"),
    Tol("cycle.sq_velocity_p95_pct", "<=", 5.0, "%", _RECORDING, "mean squared arm velocity, relative"),
    Tol("selection.kept_steady_pct", ">=", 95.0, "%", _RECORDING, "steady-state truth cycles selected"),
    Tol("selection.selected_nonsteady_pct", "<=", 1.0, "%", _RECORDING, "selected cycles not steady-state in truth"),
    Tol(
        "calibration.A_gain_max_rel_pct",
        "<=",
        3.0,
        "%",
        _GAZE,
        "max over subject × session × calibration × eye of ‖G_fit − G_true‖_F / ‖G_true‖_F, G = the 2×2 gain "
        "block of A (C.17); the offsets a13, a23 absorb the planted eye-centre displacement, so they are "
        "judged by the mapping check below",
    ),
    Tol(
        "calibration.mapping_max_deg",
        "<=",
        0.5,
        "°",
        _GAZE,
        "max angle between the fitted and true pupil → eye-in-head directions over ±30°",
    ),
    Tol(
        "gaze_validation.dalpha_mean_max_deg",
        "<=",
        1.0,
        "°",
        _GAZE,
        "max over validation recordings × eye of the mean Δ|α| (C.21)",
    ),
    Tol(
        "gaze_validation.dtheta_mean_abs_max_deg",
        "<=",
        0.5,
        "°",
        _GAZE,
        "max over validation recordings × eye of |mean Δθ|",
    ),
]

_DECOMP = "energy-loop decomposition (docs/energy-loop-decomposition.md)"
#: per-subject passive slopes within this of the counterfactual truth (Δv% per ΔE%)
PASSIVE_SUBJECT_TOL = 0.15
TOLERANCES += [
    Tol(
        "energy_loop.passive_subject_within_pct",
        ">=",
        80.0,
        "%",
        _DECOMP,
        f"subject × tempo × vision cells whose passive slope is within ±{PASSIVE_SUBJECT_TOL:g} of "
        "truth/energy_loop.tsv",
    ),
    Tol(
        "energy_loop.passive_pooled_max_abs",
        "<=",
        0.1,
        "",
        _DECOMP,
        "max over tempo × vision of |pooled passive slope − truth|",
    ),
    Tol(
        "energy_loop.total_pooled_max_abs",
        "<=",
        0.1,
        "",
        _DECOMP,
        "max over tempo × vision of |pooled total slope − truth (noise-free cycles)|",
    ),
]

_OPS = {"<=": operator.le, ">=": operator.ge}

# cycle columns: (metric, derived/truth column, kind, scale)
_PER_IMPACT = [
    ("impact.theta_p95_deg", "theta_impact_deg", "abs", 1.0),
    ("impact.r_p95_mm", "r_impact_m", "abs", 1000.0),
    ("impact.flight_time_p95_ms", "flight_time_s", "abs", 1000.0),
    ("impact.arm_speed_p95_pct", "arm_velocity_impact_dps", "rel", 100.0),
]
_PER_CYCLE = [
    ("cycle.energy_p95_pct", "energy_midflight_m2s2", "rel", 100.0),
    ("cycle.sync_index_p95", "sync_index", "abs", 1.0),
    ("cycle.activity_p95_pp", "activity_period_pct", "abs", 1.0),
    ("cycle.sq_velocity_p95_pct", "arm_sq_velocity_dps2", "rel", 100.0),
]


def match_times(detected: np.ndarray, truth: np.ndarray, window: float = MATCH_WINDOW_S) -> list[tuple[int, int]]:
    """Mutual-nearest-neighbour pairs (i_detected, j_truth) closer than ``window`` (s)."""
    detected = np.asarray(detected, float)
    truth = np.asarray(truth, float)
    if detected.size == 0 or truth.size == 0:
        return []
    od, ot = np.argsort(detected, kind="stable"), np.argsort(truth, kind="stable")
    d, t = detected[od], truth[ot]

    def nearest(a, b):
        k = np.clip(np.searchsorted(b, a), 1, len(b) - 1) if len(b) > 1 else np.zeros(len(a), int)
        if len(b) > 1:
            left = k - 1
            k = np.where(np.abs(a - b[left]) <= np.abs(a - b[k]), left, k)
        return k

    nd = nearest(d, t)  # for each detection, nearest truth
    nt = nearest(t, d)
    pairs = []
    for i, j in enumerate(nd):
        if nt[j] == i and abs(d[i] - t[j]) < window:
            pairs.append((int(od[i]), int(ot[j])))
    return pairs


def _stem(subject, session, run) -> str:
    return f"sub-{subject}_ses-{session}_task-juggle_run-{int(run):02d}"


def _p(x, q):
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    return (float(np.percentile(x, q)), int(x.size)) if x.size else (float("nan"), 0)


def _read_truth_cycles(truth: Path, stem: str) -> pd.DataFrame | None:
    p = truth / f"{stem}_cycles.tsv"
    if not p.is_file():
        return None
    df = pd.read_csv(p, sep="\t")
    if df["steady_state"].dtype != bool:
        df["steady_state"] = df["steady_state"].astype(str).str.lower().isin(["true", "1"])
    return df


def compare_impacts_and_cycles(study: Path, deriv: Path) -> tuple[dict, dict]:
    """Observed values (metric → (value, n)) for the impact, cycle and selection checks."""
    truth = Path(study) / "truth"
    cyc = pd.read_parquet(Path(deriv) / "cycles.parquet")
    cyc["subject"] = cyc["subject"].astype(str)
    cyc["session"] = cyc["session"].astype(str)
    stems = sorted(p.name[: -len("_cycles.tsv")] for p in truth.glob("*task-juggle*_cycles.tsv"))
    if not stems:
        raise FileNotFoundError(f"{truth}: no truth/<stem>_cycles.tsv files (is this a synthetic study?)")
    dt, arm_ok, ss_total, ss_matched, fp = [], [], 0, 0, 0
    errs: dict[str, list] = {m: [] for m, *_ in _PER_IMPACT + _PER_CYCLE}
    kept, sel_total, sel_nonsteady, ref_total = 0, 0, 0, 0
    missing_recordings = []
    groups = {(_stem(s, se, r)): g for (s, se, r), g in cyc.groupby(["subject", "session", "run"], sort=True)}
    for stem in stems:
        tc = _read_truth_cycles(truth, stem)
        g = groups.get(stem)
        steady = tc["steady_state"].to_numpy(bool)
        ref = tc["selected"].to_numpy(bool) if "selected" in tc else steady
        ss_total += int(steady.sum())
        ref_total += int(ref.sum())
        if g is None:
            missing_recordings.append(stem)
            continue
        g = g.sort_values("impact_time_s").reset_index(drop=True)
        t_true = tc["impact_time_s"].to_numpy(float)
        t_det = g["impact_time_s"].to_numpy(float)
        pairs = match_times(t_det, t_true)
        det_to_true = dict(pairs)
        # steady stretches: between successive steady-state truth impacts
        order = np.argsort(t_true)
        ts, ss = t_true[order], steady[order]
        stretches = [(ts[i], ts[i + 1]) for i in range(len(ts) - 1) if ss[i] and ss[i + 1]]
        pi = np.array([i for i, _ in pairs], dtype=int)
        pj = np.array([j for _, j in pairs], dtype=int)
        sel_det = g["selected"].to_numpy(bool)
        m_ss = steady[pj] if pj.size else np.zeros(0, bool)
        i_ss, j_ss = pi[m_ss], pj[m_ss]
        ss_matched += int(m_ss.sum())
        dt.extend((np.abs(t_det[i_ss] - t_true[j_ss]) * 1000.0).tolist())
        arm_ok.extend((g["arm"].astype(str).to_numpy()[i_ss] == tc["arm"].astype(str).to_numpy()[j_ss]).tolist())

        def err(col, kind, scale, ii, jj, g=g, tc=tc):
            a = g[col].to_numpy(float)[ii]
            b = tc[col].to_numpy(float)[jj]
            if kind == "abs":
                return (np.abs(a - b) * scale).tolist()
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where(b != 0, np.abs(a - b) / np.abs(b) * scale, np.nan).tolist()

        for m, col, kind, scale in _PER_IMPACT:
            errs[m].extend(err(col, kind, scale, i_ss, j_ss))
        m_cyc = sel_det[i_ss]
        for m, col, kind, scale in _PER_CYCLE:
            errs[m].extend(err(col, kind, scale, i_ss[m_cyc], j_ss[m_cyc]))
        kept += int((ref[pj] & sel_det[pi]).sum()) if pj.size else 0
        unmatched = np.setdiff1d(np.arange(len(t_det)), pi)
        if stretches and unmatched.size:
            lo = np.array([x for x, _ in stretches])
            hi = np.array([y for _, y in stretches])
            td = t_det[unmatched][:, None]
            fp += int(((td > lo) & (td < hi)).any(axis=1).sum())
        sel = g["selected"].to_numpy(bool)
        sel_total += int(sel.sum())
        for i in np.flatnonzero(sel):
            j = det_to_true.get(int(i))
            if j is None or not ref[j]:
                sel_nonsteady += 1
    obs: dict[str, tuple] = {}
    obs["impacts.recall"] = (100.0 * ss_matched / ss_total if ss_total else float("nan"), ss_total)
    obs["impacts.precision"] = (
        100.0 * ss_matched / (ss_matched + fp) if ss_matched + fp else float("nan"),
        ss_matched + fp,
    )
    dt_arr = np.asarray(dt)
    obs["impacts.timing_median_ms"] = (float(np.median(dt_arr)) if dt_arr.size else float("nan"), dt_arr.size)
    obs["impacts.timing_p99_ms"] = _p(dt_arr, 99)
    obs["impacts.arm_attribution"] = (100.0 * float(np.mean(arm_ok)) if arm_ok else float("nan"), len(arm_ok))
    for m in errs:
        obs[m] = _p(errs[m], 95)
    obs["selection.kept_steady_pct"] = (100.0 * kept / ref_total if ref_total else float("nan"), ref_total)
    obs["selection.selected_nonsteady_pct"] = (
        100.0 * sel_nonsteady / sel_total if sel_total else float("nan"),
        sel_total,
    )
    notes = {}
    if missing_recordings:
        notes["impacts.recall"] = (
            f"{len(missing_recordings)} recording(s) with no derived cycles: {missing_recordings[:3]}"
        )
    return obs, notes


def _mapping_error_deg(a_fit, a_true, half_range_deg=30.0) -> float:
    """Max angle (°) between the true and fitted pupil → eye-in-head directions over a ±range grid."""
    from juggle_analysis import gaze as gz

    g = np.deg2rad(np.linspace(-half_range_deg, half_range_deg, 13))
    th, ph = np.meshgrid(g, g)
    p = np.stack([np.cos(th) * np.cos(ph), np.sin(th) * np.cos(ph), -np.sin(ph)], -1).reshape(-1, 3)
    xy = gz.pupil_from_direction(p, a_true)
    return float(np.rad2deg(gz.angle_between(gz.eye_in_head_direction(xy, a_fit), p)).max())


def compare_calibration(study: Path, deriv: Path) -> tuple[dict, dict]:
    """Calibration gains A (C.17) against ``truth/subjects.json``; Table C.2 errors of the validation rows."""
    subj = json.loads((Path(study) / "truth" / "subjects.json").read_text())
    obs, notes = {}, {}
    cal_path = Path(deriv) / "calibration.csv"
    metrics = ("calibration.A_gain_max_rel_pct", "calibration.mapping_max_deg")
    if not cal_path.is_file():
        for m in metrics:
            obs[m], notes[m] = (float("nan"), 0), "DERIV/calibration.csv missing (no calibration fitted)"
    else:
        cal = pd.read_csv(cal_path, dtype={"subject": str, "session": str})
        rel, mapping = [], []
        for _, row in cal.iterrows():
            a_true = np.asarray(subj[f"sub-{row['subject']}"]["eyes"][row["eye"]]["A"], float)[:2]
            a_fit = np.array([[row["a11"], row["a12"], row["a13"]], [row["a21"], row["a22"], row["a23"]]], float)
            g_fit, g_true = a_fit[:, :2], a_true[:, :2]
            rel.append(100.0 * np.linalg.norm(g_fit - g_true) / np.linalg.norm(g_true))
            mapping.append(_mapping_error_deg(a_fit, a_true))
        obs[metrics[0]] = (float(np.max(rel)) if rel else float("nan"), len(rel))
        obs[metrics[1]] = (float(np.max(mapping)) if mapping else float("nan"), len(mapping))
    val_path = Path(deriv) / "gaze_validation.csv"
    vm = ("gaze_validation.dalpha_mean_max_deg", "gaze_validation.dtheta_mean_abs_max_deg")
    if not val_path.is_file():
        for m in vm:
            obs[m], notes[m] = (float("nan"), 0), "DERIV/gaze_validation.csv missing"
    else:
        val = pd.read_csv(val_path)
        if "check" in val:
            val = val[val["check"] != "end"]
        da = np.concatenate([val[f"{e}_dalpha_mean_deg"].to_numpy(float) for e in ("left", "right")])
        dt = np.concatenate([np.abs(val[f"{e}_dtheta_mean_deg"].to_numpy(float)) for e in ("left", "right")])
        obs[vm[0]] = (float(np.nanmax(da)) if np.isfinite(da).any() else float("nan"), int(np.isfinite(da).sum()))
        obs[vm[1]] = (float(np.nanmax(dt)) if np.isfinite(dt).any() else float("nan"), int(np.isfinite(dt).sum()))
    return obs, notes


def compare_energy_loop(study: Path, deriv: Path) -> tuple[dict, dict]:
    """The decomposition against truth/energy_loop.tsv (the generator's counterfactual)."""
    names = [t.metric for t in TOLERANCES if t.source == _DECOMP]
    tpath, dpath = study / "truth" / "energy_loop.tsv", deriv / "stats" / "energy_loop_decomposition.csv"
    for path in (tpath, dpath):
        if not path.is_file():
            return {}, {m: f"{path.name} missing" for m in names}
    read = {"dtype": {"subject": str}, "keep_default_na": False, "na_values": [""]}
    truth = pd.read_csv(tpath, sep="\t", **read)
    dec = pd.read_csv(dpath, **read)
    key = ["subject", "tempo_ms", "vision"]
    for df in (truth, dec):
        df["subject"] = df["subject"].fillna("").astype(str)
        df["tempo_ms"] = df["tempo_ms"].astype(int)
        df["vision"] = df["vision"].astype(str)
    m = dec.merge(truth, on=key, suffixes=("", "_true"))
    subj = m[m["subject"] != ""]
    pool = m[m["subject"] == ""]
    ok = (subj["passive_slope"] - subj["passive_slope_true"]).abs() <= PASSIVE_SUBJECT_TOL
    obs = {}
    if len(subj):
        obs[names[0]] = (100.0 * float(ok.mean()), len(subj))
    if len(pool):
        obs[names[1]] = (float((pool["passive_slope"] - pool["passive_slope_true"]).abs().max()), len(pool))
        obs[names[2]] = (float((pool["total_slope"] - pool["total_slope_true"]).abs().max()), len(pool))
    return obs, {}


def validate_derivatives(study: str | Path, deriv: str | Path, out_csv: str | Path | None = None) -> pd.DataFrame:
    """Run every check; write ``validation.csv`` (atomically) and return the table."""
    from .cache import atomic_write_text

    study, deriv = Path(study), Path(deriv)
    if not (study / "truth").is_dir():
        raise FileNotFoundError(f"{study}: no truth/ folder — validation needs a synthetic study")
    if not (deriv / "recordings.csv").is_file():
        raise FileNotFoundError(f"{deriv}: no recordings.csv — run `juggle run` first")
    if (deriv / "cycles.parquet").is_file():
        obs, notes = compare_impacts_and_cycles(study, deriv)
    else:  # every impact/cycle check fails with the reason
        obs, notes = (
            {},
            {
                t.metric: "DERIV/cycles.parquet missing (no juggling recording analysed)"
                for t in TOLERANCES
                if t.source == _RECORDING
            },
        )
    for compare in (compare_calibration, compare_energy_loop):
        o2, n2 = compare(study, deriv)
        obs.update(o2)
        notes.update(n2)
    rows = []
    for t in TOLERANCES:
        val, n = obs.get(t.metric, (float("nan"), 0))
        ok = bool(np.isfinite(val) and _OPS[t.op](val, t.tolerance))
        note = notes.get(t.metric, t.note) if n else (notes.get(t.metric) or "no data to compare")
        rows.append(
            {
                "metric": t.metric,
                "unit": t.unit,
                "tolerance": f"{t.op} {t.tolerance:g}",
                "observed": val,
                "n": n,
                "pass": ok,
                "source": t.source,
                "note": note,
            }
        )
    table = pd.DataFrame(rows)
    out = Path(out_csv) if out_csv else deriv / "validation.csv"
    atomic_write_text(out, table.to_csv(index=False))
    return table


def format_table(table: pd.DataFrame) -> str:
    """A fixed-width terminal table: metric, tolerance, observed, n, PASS/FAIL."""
    w = max(len(m) for m in table["metric"]) + 2
    lines = [f"{'metric':{w}s}{'tolerance':>14s}{'observed':>12s}{'n':>8s}  result", "-" * (w + 42)]
    for _, r in table.iterrows():
        tol = f"{r['tolerance']} {r['unit']}".strip()
        obs = "n/a" if not np.isfinite(r["observed"]) else f"{r['observed']:.4g}"
        lines.append(f"{r['metric']:{w}s}{tol:>14s}{obs:>12s}{int(r['n']):>8d}  {'pass' if r['pass'] else 'FAIL'}")
    return "\n".join(lines)
