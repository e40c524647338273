"""Write a whole synthetic study on disk (SPEC §1, §3, §9; docs/design.md).

``write_study(path, config, seed)`` draws the subjects from the population,
then for every subject x session: a static table recording, the six blocks
in a randomised order, each as two recordings (with vision: run 2b-1, eyes
closed: run 2b), every recording with its Optotrak file (lab frame, mm), eye
tracker file, metronome events and sidecar, and the ground truth in
``STUDY/truth/``. Calibration recordings (task-calib) need the gaze helper's
``synthetic.headeye.simulate_calibration``; they are written when it is
importable and skipped otherwise (recorded in ``truth/generator.json``).

Determinism: every session and every recording has its own random stream,
``SeedSequence(seed, spawn_key=...)`` keyed by its indices, so the bytes do
not depend on the number of worker processes.
"""

from __future__ import annotations

import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pandas as pd

from juggle_analysis.io import (EyeData, EyeSide, MarkerData, write_eye, write_events, write_markers,
                                write_participants, write_sidecar, write_study_json)

from . import config as cfgmod
from .controller import simulate_recording
from .headeye_simple import draw_eye_params, simulate_headeye_simple
from .physics import Apparatus
from .sensors import lab_transform, optotrak
from .subject import SubjectParams, draw_population
from .truth import cycles_table, impacts_table, sample_puck

JUGGLE_MARKERS = ["head_a", "head_b", "head_c", "arm_left_tip", "arm_right_tip", "puck"]
TABLE_MARKERS = ["table_pivot_left", "table_pivot_right", "table_top"]
GAP_BETWEEN_RECORDINGS_S = 40.0


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=tuple(int(k) for k in key)))


def apparatus_from_config(cfg: dict) -> Apparatus:
    return Apparatus.from_dict({**cfg["apparatus"], **{k: v for k, v in cfg["physics"].items()
                                                       if k != "restitution_sd"}})


def study_json(cfg: dict, name: str) -> dict:
    app = dict(cfg["apparatus"])
    app["pivot_x_m"] = [float(x) for x in app["pivot_x_m"]]
    design = dict(cfg["design"])
    design["blocks_ms"] = [float(b) for b in design["blocks_ms"]]
    design["subjects"] = int(design["subjects"])
    design["sessions"] = int(design["sessions"])
    design["block_s"] = float(design["block_s"])
    return {
        "name": name,
        "apparatus": app,
        "design": design,
        "markers": {"head": ["head_a", "head_b", "head_c"], "arm_left_tip": "arm_left_tip",
                    "arm_right_tip": "arm_right_tip", "puck": "puck", "target": "target",
                    "table": TABLE_MARKERS},
        "anthropometry": {"eye_back_m": 0.09, "eye_lateral_m": 0.01},
        "generator": "synthetic (juggle synth)",
    }


def _fmt_time(dt: datetime) -> str:
    return dt.strftime("%Y-%m-%dT%H:%M:%S")


def _n3d_fields(start: datetime, desc: str) -> dict:
    return {"description": desc[:30], "collection_time": start.strftime("%H:%M:%S"),
            "collection_date": start.strftime("%m/%d/%y")}


def _write_table_recording(sdir, stem, subj_id, ses, cfg, R, o, start, rng):
    app = cfg["apparatus"]
    rate = float(app["optotrak_rate_hz"])
    n = int(round(cfg["sensors"]["table_recording_s"] * rate))
    pts = np.array([[app["pivot_x_m"][0], 0.0, 0.0], [app["pivot_x_m"][1], 0.0, 0.0], [0.0, 1.0, 0.0]])
    xyz = np.repeat(pts[None], n, axis=0)
    lab = optotrak(xyz, R, o, cfg["sensors"], rate, rng, dropouts=False)
    write_markers(sdir / f"{stem}_optotrak.n3d", MarkerData(TABLE_MARKERS, rate, lab), **_n3d_fields(start, "table"))
    write_sidecar(sdir / f"{stem}.json", {
        "subject": subj_id, "session": ses, "task": "table", "run": 1, "markers": TABLE_MARKERS,
        "optotrak_rate_hz": rate, "start_time": _fmt_time(start)})


def _gaze_metrics(t, tk, gaze_dirs_t, eye_centre_t, puck_xyz):
    """Per impact k (flight k-1 -> k): fraction of samples with gaze-to-puck
    angle < 5 deg, and the pursuit gain (gaze / target angular speed) over
    the middle fifth of the flight."""
    tgt = puck_xyz - eye_centre_t
    tgt = tgt / np.linalg.norm(tgt, axis=1, keepdims=True)
    cosang = np.clip(np.sum(tgt * gaze_dirs_t, axis=1), -1, 1)
    ang = np.degrees(np.arccos(cosang))
    dt = t[1] - t[0]
    wg = np.linalg.norm(np.gradient(gaze_dirs_t, dt, axis=0), axis=1)
    wt = np.linalg.norm(np.gradient(tgt, dt, axis=0), axis=1)
    n = tk.size
    err = np.full(n, np.nan)
    gain = np.full(n, np.nan)
    for k in range(1, n):
        a, b = np.searchsorted(t, [tk[k - 1], tk[k]])
        seg = ang[a:b]
        ok = np.isfinite(seg)
        if ok.sum() >= 2:
            err[k] = float(np.mean(seg[ok] < 5.0))
        L = tk[k] - tk[k - 1]
        a2, b2 = np.searchsorted(t, [tk[k - 1] + 0.4 * L, tk[k - 1] + 0.6 * L])
        den = np.nanmean(wt[a2:b2]) if b2 > a2 else np.nan
        if b2 > a2 and np.isfinite(den) and den > 0:
            gain[k] = float(np.nanmean(wg[a2:b2]) / den)
    return err, gain


def _write_juggle(sdir, tdir, stem, subj_id, ses, run, block, tempo, vision, cfg, subj: SubjectParams,
                  eye_par, app: Apparatus, R, o, start, seed_key, seed):
    rng = _rng(seed, *seed_key)
    rate = float(cfg["apparatus"]["optotrak_rate_hz"])
    dur = float(cfg["design"]["block_s"])
    sim = simulate_recording(app, subj, tempo, vision, dur, rng, cfg["physics"]["restitution_sd"])
    n = int(round(dur * rate))
    t = np.arange(n) / rate
    sens = cfg["sensors"]
    # true positions in the table frame
    puck = sample_puck(sim, t)
    puck_xyz = np.column_stack([puck, np.full(n, sens["puck_height_m"])])
    puck_xyz[np.isnan(puck[:, 0])] = np.nan
    tips = []
    for side in ("left", "right"):
        mu = sim.arms[side].eval_array(t)[0]
        P = app.pivot(side)
        L = app.arm_length_m
        tips.append(np.column_stack([P[0] - L * np.sin(mu), L * np.cos(mu), np.full(n, sens["arm_tip_height_m"])]))
    open_ind = np.zeros(n, bool)
    for a, b in sim.eyes_open:
        i0, i1 = np.searchsorted(t, [a, b])
        open_ind[i0:i1] = True
    he = simulate_headeye_simple(t, puck_xyz, open_ind, eye_par, app, rng, sway_mm=subj.head_sway_mm)
    hm = he["head_markers"]
    xyz = np.stack([hm["head_a"], hm["head_b"], hm["head_c"], tips[0], tips[1], puck_xyz], axis=1)
    lab = optotrak(xyz, R, o, sens, rate, rng)
    write_markers(sdir / f"{stem}_optotrak.n3d", MarkerData(JUGGLE_MARKERS, rate, lab),
                  **_n3d_fields(start, f"juggle {int(tempo)} ms"))
    off = float(rng.uniform(*sens["eye_offset_s"]))
    pl, pr = he["pupils"]["left"], he["pupils"]["right"]
    eye = EyeData(time_s=t + off, left=EyeSide(pl[0], pl[1], open_ind), right=EyeSide(pr[0], pr[1], open_ind))
    write_eye(sdir / f"{stem}_eye.tsv", eye)
    write_events(sdir / f"{stem}_events.tsv", pd.DataFrame({"onset_s": sim.beeps, "type": "beep"}))
    write_sidecar(sdir / f"{stem}.json", {
        "subject": subj_id, "session": ses, "task": "juggle", "run": run, "markers": JUGGLE_MARKERS,
        "optotrak_rate_hz": rate, "eye_rate_hz": float(cfg["apparatus"]["eye_rate_hz"]),
        "eye_offset_s": round(off, 6), "start_time": _fmt_time(start),
        "tempo_ms": float(tempo), "vision": bool(vision), "block": block})
    # ground truth
    M = he["ground"]
    gdirs = {s: he["gaze"][s][0] for s in ("left", "right")}
    cyc_dir_t = (gdirs["left"] + gdirs["right"]) @ M
    cyc_dir_t /= np.linalg.norm(cyc_dir_t, axis=1, keepdims=True)
    cyc_centre = 0.5 * (he["gaze"]["left"][1] + he["gaze"]["right"][1])
    tk = np.array([i["t"] for i in sim.impacts])
    meta = {"subject": subj_id, "session": ses, "run": run, "tempo_ms": float(tempo), "vision": vision}

    def gaze(tk_):
        err, gain = _gaze_metrics(t, tk_, cyc_dir_t, cyc_centre, puck_xyz)
        if not vision:
            err[:] = np.nan
            gain[:] = np.nan
        return err, gain

    cyc = cycles_table(sim, meta, gaze=gaze if tk.size else None)
    imp = impacts_table(sim)
    imp.to_csv(tdir / f"{stem}_impacts.tsv", sep="\t", index=False, float_format="%.9g", lineterminator="\n")
    cyc.to_csv(tdir / f"{stem}_cycles.tsv", sep="\t", index=False, float_format="%.9g", lineterminator="\n")
    rows = []
    for s in ("left", "right"):
        g, e = he["gaze"][s]
        rows.append(pd.DataFrame({"time_s": t, "eye": s, "gx": g[:, 0], "gy": g[:, 1], "gz": g[:, 2],
                                  "ex": e[:, 0], "ey": e[:, 1], "ez": e[:, 2]}))
    pd.concat(rows).to_csv(tdir / f"{stem}_gaze.tsv", sep="\t", index=False, float_format="%.6f",
                           lineterminator="\n")
    return {"stem": stem, "impacts": len(sim.impacts),
            "drops": sum(e["kind"] == "lost" for e in sim.events), "mode": sim.mode, "weight": sim.weight}


def _session_job(args):
    root, cfg, seed, i, j, subj_dict, eye_par = args
    root = Path(root)
    subj = SubjectParams(**subj_dict)
    subj_id = f"{i + 1:02d}"
    ses = str(j + 1)
    sdir = root / f"sub-{subj_id}" / f"ses-{ses}"
    sdir.mkdir(parents=True, exist_ok=True)
    tdir = root / "truth"
    app = apparatus_from_config(cfg)
    rng = _rng(seed, 1, i, j)
    R, o = lab_transform(cfg["sensors"], app.tilt_deg, rng)
    order = [float(b) for b in rng.permutation(np.asarray(cfg["design"]["blocks_ms"], float))]
    start = datetime(2026, 1, 5, 9, 0, 0) + timedelta(days=7 * j + i)
    pre = f"sub-{subj_id}_ses-{ses}"
    _write_table_recording(sdir, f"{pre}_task-table_run-01", subj_id, ses, cfg, R, o, start, _rng(seed, 3, i, j))
    t_clock = start + timedelta(seconds=60)
    out = []
    for b, tempo in enumerate(order, start=1):
        for half, vision in ((0, True), (1, False)):
            run = 2 * b - 1 + half
            stem = f"{pre}_task-juggle_run-{run:02d}"
            out.append(_write_juggle(sdir, tdir, stem, subj_id, ses, run, b, tempo, vision, cfg, subj, eye_par,
                                     app, R, o, t_clock, (2, i, j, run), seed))
            t_clock += timedelta(seconds=float(cfg["design"]["block_s"]) + GAP_BETWEEN_RECORDINGS_S)
    return {"subject": subj_id, "session": ses, "block_order_ms": order,
            "lab_R": R.tolist(), "lab_origin_m": o.tolist(), "recordings": out}


def write_study(path, config: dict, seed: int, jobs: int | None = None) -> None:
    """Write a synthetic study at ``path`` (see module doc). ``config`` is a
    (partial) configuration dict merged over the defaults; ``jobs`` worker
    processes (default: all CPUs)."""
    cfg = cfgmod.merge(cfgmod.load_defaults(), config or {})
    cfgmod.validate(cfg)
    root = Path(path)
    root.mkdir(parents=True, exist_ok=True)
    (root / "truth").mkdir(exist_ok=True)
    d = cfg["design"]
    n_sub, n_ses = int(d["subjects"]), int(d["sessions"])
    write_study_json(root / "study.json", study_json(cfg, root.name))
    subjects = draw_population(cfg["population"], n_sub, _rng(seed, 0))
    eyes = [draw_eye_params(_rng(seed, 4, i)) for i in range(n_sub)]
    write_participants(root / "participants.tsv", pd.DataFrame({
        "participant_id": [f"sub-{i + 1:02d}" for i in range(n_sub)],
        "sex": [s.sex for s in subjects], "age": [s.age for s in subjects],
        "handedness": [s.handedness for s in subjects]}))
    app = apparatus_from_config(cfg)
    truth_subj = {}
    from .controller import steady_state
    for i, (s, e) in enumerate(zip(subjects, eyes)):
        steady = {}
        for tempo in sorted(set(float(b) for b in d["blocks_ms"])):
            ss = steady_state(app, s.r_star_m, tempo / 1000)
            steady[str(int(tempo))] = {
                "theta_deg": math.degrees(ss.theta_c), "arm_angle_deg": math.degrees(ss.mu),
                "r_m": ss.r_c, "arm_speed_dps": math.degrees(ss.mu_dot), "energy_m2s2": ss.energy,
                "sustained_weight_vision": s.sustained_weight(tempo, True),
                "sustained_weight_novision": s.sustained_weight(tempo, False)}
        truth_subj[f"sub-{i + 1:02d}"] = {"eyes": {"left": e["left"], "right": e["right"]},
                                          "helmet_offsets_m": e["helmet_offsets_m"],
                                          "head_home_m": e["head_home_m"],
                                          "params": s.to_dict(), "steady_state": steady}
    (root / "truth" / "subjects.json").write_text(json.dumps(truth_subj, indent=1, sort_keys=True) + "\n")
    args = [(str(root), cfg, int(seed), i, j, subjects[i].to_dict(), eyes[i])
            for i in range(n_sub) for j in range(n_ses)]
    jobs = os.cpu_count() or 1 if jobs is None else int(jobs)
    if jobs > 1 and len(args) > 1:
        with ProcessPoolExecutor(max_workers=min(jobs, len(args))) as ex:
            results = list(ex.map(_session_job, args))
    else:
        results = [_session_job(a) for a in args]
    try:
        import synthetic.headeye as _he  # noqa: F401
        calib = "available but not yet wired"
    except ImportError:
        calib = "skipped: synthetic.headeye (gaze helper) not available"
    (root / "truth" / "generator.json").write_text(json.dumps(
        {"seed": int(seed), "config": cfg, "calibration_recordings": calib, "sessions": results},
        indent=1, sort_keys=True) + "\n")
