"""Write a whole synthetic study on disk (SPEC §1, §3, §9; docs/design.md).

``write_study(path, config, seed)`` draws the subjects from the population,
then for every subject x session: a static table recording, the six blocks
in a randomised order, each as two recordings (with vision: run 2b-1, eyes
closed: run 2b), every recording with its Optotrak file (lab frame, mm), eye
tracker file, metronome events and sidecar, and the ground truth in
``STUDY/truth/``. Head, eyes and the calibration recordings (task-calib, design.md
numbering) come from the gaze helper's ``juggle.synthetic.headeye`` when
``[sensors] headeye = "full"`` (default); ``"simple"`` uses the standing
subject of ``headeye_simple`` and writes no calibration recordings.

Determinism: every session and every recording has its own random stream,
``SeedSequence(seed, spawn_key=...)`` keyed by its indices, so the bytes do
not depend on the number of worker processes. The ground truth is computed
after a recording's last random draw, so ``write_study(..., truth=False)``
(which leaves out the per-recording truth files and ``truth/energy_loop.tsv``,
for callers that only analyse the recordings, such as ``juggle power``) writes
the same recordings, byte for byte. Likewise ``calibrations=False`` leaves out
the task-calib recordings (their streams are their own and the session clock
still advances over them): the other recordings are the same bytes.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from concurrent.futures import ProcessPoolExecutor
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from juggle_analysis.io import (
    EyeData,
    EyeSide,
    MarkerData,
    validate_study_json,
    write_events,
    write_eye,
    write_markers,
    write_participants,
    write_sidecar,
    write_study_json,
)

from . import config as cfgmod
from .controller import ControllerParams, RecordingParams, simulate_recording
from .headeye_simple import draw_eye_params, simulate_headeye_simple, table_to_ground
from .physics import Apparatus
from .sensors import lab_transform, optotrak
from .subject import SubjectParams, draw_population
from .truth import cycles_table, energy_loop_cycles, energy_loop_truth, impacts_table, sample_puck

JUGGLE_MARKERS = ["head_a", "head_b", "head_c", "arm_left_tip", "arm_right_tip", "puck"]
TABLE_MARKERS = ["table_pivot_left", "table_pivot_right", "table_top"]
GAP_BETWEEN_RECORDINGS_S = 40.0


def _rng(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=tuple(int(k) for k in key)))


def apparatus_from_config(cfg: dict) -> Apparatus:
    return Apparatus.from_dict(
        {**cfg["apparatus"], **{k: v for k, v in cfg["physics"].items() if k != "restitution_sd"}}
    )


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
        "markers": {
            "head": ["head_a", "head_b", "head_c"],
            "arm_left_tip": "arm_left_tip",
            "arm_right_tip": "arm_right_tip",
            "puck": "puck",
            "target": "target",
            "table": TABLE_MARKERS,
        },
        "anthropometry": dict(cfg["headeye"]["anthropometry"]),
        "generator": "synthetic (juggle synth)",
    }


def _fmt_time(dt: datetime) -> str:
    return dt.strftime("%Y-%m-%dT%H:%M:%S")


def _n3d_fields(start: datetime, desc: str) -> dict:
    return {
        "description": desc[:30],
        "collection_time": start.strftime("%H:%M:%S"),
        "collection_date": start.strftime("%m/%d/%y"),
    }


def _write_table_recording(sdir, stem, subj_id, ses, cfg, R, o, start, rng):
    app = cfg["apparatus"]
    rate = float(app["optotrak_rate_hz"])
    n = int(round(cfg["sensors"]["table_recording_s"] * rate))
    pts = np.array([[app["pivot_x_m"][0], 0.0, 0.0], [app["pivot_x_m"][1], 0.0, 0.0], [0.0, 1.0, 0.0]])
    xyz = np.repeat(pts[None], n, axis=0)
    lab = optotrak(xyz, R, o, cfg["sensors"], rate, rng, dropouts=False)
    write_markers(sdir / f"{stem}_optotrak.n3d", MarkerData(TABLE_MARKERS, rate, lab), **_n3d_fields(start, "table"))
    write_sidecar(
        sdir / f"{stem}.json",
        {
            "subject": subj_id,
            "session": ses,
            "task": "table",
            "run": 1,
            "markers": TABLE_MARKERS,
            "optotrak_rate_hz": rate,
            "start_time": _fmt_time(start),
        },
    )


def _write_gaze_truth(path, t, gaze):
    """truth/<stem>_gaze.tsv: time_s, eye, gx, gy, gz (unit line of sight in
    G), ex, ey, ez (eye centre, table frame, m); values rounded to 1e-7
    (pyarrow's C++ CSV writer: fast, deterministic)."""
    cols = {"time_s": [], "gx": [], "gy": [], "gz": [], "ex": [], "ey": [], "ez": []}
    for s in gaze:
        g, e = gaze[s]
        cols["time_s"].append(t)
        for k, arr in zip(
            ("gx", "gy", "gz", "ex", "ey", "ez"), (g[:, 0], g[:, 1], g[:, 2], e[:, 0], e[:, 1], e[:, 2]), strict=True
        ):
            cols[k].append(np.round(arr, 7))
    data = {k: np.concatenate(v) for k, v in cols.items()}
    # the eye's name per row, taken from a two-string array (a numpy string column converts slowly)
    eye = pc.take(pa.array(list(gaze)), pa.array(np.repeat(np.arange(len(gaze), dtype=np.int32), t.size)))
    table = pa.table({"time_s": data.pop("time_s"), "eye": eye, **data})
    with open(path, "wb") as fh:
        fh.write(("\t".join(table.column_names) + "\n").encode())
        pacsv.write_csv(table, fh, pacsv.WriteOptions(include_header=False, delimiter="\t", quoting_style="none"))


def _gaze_metrics(t, tk, gaze_dirs_t, eye_centre_t, puck_xyz, saccade_dps=50.0):
    """True gaze columns of SPEC §4.7 per impact k (flight k-1 -> k), from the
    noise-free line of sight: fraction of the flight's samples with the
    gaze-to-puck angle < 5 deg (NaN under half valid), and the pursuit gain
    in the middle fifth: sum(w_g . w_t) / sum(|w_t|^2), w = u x du/dt of the
    unit gaze and eye -> puck directions (ground-fixed, eye-centred frame),
    saccade samples (|w_g - w_t| > 50 deg/s, dilated by 20 ms) removed."""
    tgt = puck_xyz - eye_centre_t
    tgt = tgt / np.linalg.norm(tgt, axis=1, keepdims=True)
    g = gaze_dirs_t / np.linalg.norm(gaze_dirs_t, axis=1, keepdims=True)
    cosang = np.clip(np.sum(tgt * g, axis=1), -1, 1)
    ang = np.degrees(np.arccos(cosang))
    dt = t[1] - t[0]
    wg = np.cross(g, np.gradient(g, dt, axis=0))
    wt = np.cross(tgt, np.gradient(tgt, dt, axis=0))
    sacc = np.degrees(np.linalg.norm(wg - wt, axis=1)) > saccade_dps
    k_d = int(round(0.02 / dt))
    if k_d > 0:
        sacc = np.convolve(sacc.astype(float), np.ones(2 * k_d + 1), mode="same") > 0
    ok = np.isfinite(wg).all(axis=1) & np.isfinite(wt).all(axis=1) & ~sacc
    dotp = np.where(ok, np.sum(np.nan_to_num(wg) * np.nan_to_num(wt), axis=1), 0.0)
    tt = np.where(ok, np.sum(np.nan_to_num(wt) ** 2, axis=1), 0.0)
    n = tk.size
    err = np.full(n, np.nan)
    gain = np.full(n, np.nan)
    for k in range(1, n):
        a, b = np.searchsorted(t, [tk[k - 1], tk[k]])
        seg = ang[a:b]
        fin = np.isfinite(seg)
        if b > a and fin.sum() >= 0.5 * (b - a):
            err[k] = float(np.mean(seg[fin] < 5.0))
        L = tk[k] - tk[k - 1]
        a2, b2 = np.searchsorted(t, [tk[k - 1] + 0.4 * L, tk[k - 1] + 0.6 * L])
        if b2 > a2 and ok[a2:b2].sum() >= 0.5 * (b2 - a2) and tt[a2:b2].sum() > 0:
            gain[k] = float(dotp[a2:b2].sum() / tt[a2:b2].sum())
    return err, gain


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _write_calib(
    sdir, tdir, stem, subj_id, ses, entry, cfg, eye_par, app, R, o, start, clock_s, seed_key, seed, truth=True
):
    """One gaze calibration / validation recording (App. C.2.3) with the
    gaze helper's simulate_calibration: helmet markers and the fixation
    target in the Optotrak file, pupils in the eye file, true lines of sight."""
    from . import headeye as HE

    rng = _rng(seed, *seed_key)
    rate = float(cfg["apparatus"]["optotrak_rate_hz"])
    sens = cfg["sensors"]
    res, C = HE.simulate_calibration(
        eye_par,
        rng,
        position=entry["position"],
        pattern=entry["pattern"],
        duration_s=entry["duration_s"],
        rate_hz=rate,
        hold_s=entry["hold_s"],
        tilt_deg=app.tilt_deg,
        clock_s=clock_s,
    )
    n = res.time_s.size
    ha, hb, hc = res.markers_with_dropouts()
    xyz = np.stack([ha, hb, hc, np.repeat(np.asarray(C, float)[None], n, axis=0)], axis=1)
    labels = ["head_a", "head_b", "head_c", "target"]
    lab = optotrak(xyz, R, o, sens, rate, rng)
    write_markers(
        sdir / f"{stem}_optotrak.n3d",
        MarkerData(labels, rate, lab),
        **_n3d_fields(start, f"calib {entry['position']}{entry['pattern']}"),
    )
    off = float(rng.uniform(*sens["eye_offset_s"]))
    pl, pr = res.pupil_left_xy.T, res.pupil_right_xy.T
    write_eye(
        sdir / f"{stem}_eye.tsv",
        EyeData(
            time_s=res.time_s + off,
            left=EyeSide(pl[0], pl[1], res.valid_left),
            right=EyeSide(pr[0], pr[1], res.valid_right),
        ),
    )
    write_sidecar(
        sdir / f"{stem}.json",
        {
            "subject": subj_id,
            "session": ses,
            "task": "calib",
            "run": int(entry["run"]),
            "markers": labels,
            "optotrak_rate_hz": rate,
            "eye_rate_hz": float(cfg["apparatus"]["eye_rate_hz"]),
            "eye_offset_s": round(off, 6),
            "start_time": _fmt_time(start),
            "position": entry["position"],
            "pattern": int(entry["pattern"]),
            "target_marker": "target",
            "primary_hold_s": float(entry["hold_s"]),
            "purpose": entry["purpose"],
        },
    )
    if not truth:
        return {"stem": stem}
    _write_gaze_truth(
        tdir / f"{stem}_gaze.tsv",
        res.time_s,
        {
            "left": (res.los_left_g, res.eye_left_table),
            "right": (res.los_right_g, res.eye_right_table),
            "cyclopean": (res.los_cyc_g, 0.5 * (res.eye_left_table + res.eye_right_table)),
        },
    )
    return {"stem": stem}


def _write_juggle(
    sdir,
    tdir,
    stem,
    subj_id,
    ses,
    run,
    block,
    tempo,
    vision,
    cfg,
    subj: SubjectParams,
    eye_par,
    app: Apparatus,
    R,
    o,
    start,
    seed_key,
    seed,
    clock_s=0.0,
    learned=None,
    truth=True,
):
    rng = _rng(seed, *seed_key)
    rate = float(cfg["apparatus"]["optotrak_rate_hz"])
    dur = float(cfg["design"]["block_s"])
    sim = simulate_recording(
        app,
        subj,
        tempo,
        vision,
        dur,
        rng,
        cfg["physics"]["restitution_sd"],
        params=ControllerParams.from_dict(cfg["controller"]),
        recording=RecordingParams.from_dict(cfg["recording"]),
        **(learned or {}),
    )
    n = int(round(dur * rate))
    t = np.arange(n) / rate
    sens = cfg["sensors"]
    # true positions in the table frame
    puck = sample_puck(sim, t)
    puck_xyz = np.column_stack([puck, np.full(n, sens["puck_height_m"])])
    puck_xyz[np.isnan(puck[:, 0])] = np.nan
    tips = []
    for side in ("left", "right"):
        mu = sim.arms[side].angle_array(t)  # the angle alone (t increasing)
        P = app.pivot(side)
        L = app.arm_length_m
        tips.append(np.column_stack([P[0] - L * np.sin(mu), L * np.cos(mu), np.full(n, sens["arm_tip_height_m"])]))
    open_ind = np.zeros(n, bool)
    for a, b in sim.eyes_open:
        i0, i1 = np.searchsorted(t, [a, b])
        open_ind[i0:i1] = True
    anth = dict(cfg["headeye"]["anthropometry"])
    if sens["headeye"] == "full":
        from . import headeye as HE

        res = HE.simulate_headeye(t, puck_xyz, eye_par, rng, open_ind, app.tilt_deg, anth, clock_s=clock_s)
        ha, hb, hc = res.markers_with_dropouts()
        pl, pr = res.pupil_left_xy.T, res.pupil_right_xy.T
        valid_l, valid_r = res.valid_left, res.valid_right
        gaze_truth = {
            "left": (res.los_left_g, res.eye_left_table),
            "right": (res.los_right_g, res.eye_right_table),
            "cyclopean": (res.los_cyc_g, 0.5 * (res.eye_left_table + res.eye_right_table)),
        }
    else:
        he = simulate_headeye_simple(
            t,
            open_ind,
            eye_par,
            app,
            rng,
            sway_mm=subj.head_sway_mm,
            anthropometry=anth,
            params=cfg["headeye_simple"],
        )
        ha, hb, hc = (he["head_markers"][k] for k in ("head_a", "head_b", "head_c"))
        pl, pr = he["pupils"]["left"], he["pupils"]["right"]
        valid_l = valid_r = open_ind
        gaze_truth = dict(he["gaze"])
        gaze_truth["cyclopean"] = (
            _unit(gaze_truth["left"][0] + gaze_truth["right"][0]),
            0.5 * (gaze_truth["left"][1] + gaze_truth["right"][1]),
        )
    xyz = np.stack([ha, hb, hc, tips[0], tips[1], puck_xyz], axis=1)
    lab = optotrak(xyz, R, o, sens, rate, rng)
    write_markers(
        sdir / f"{stem}_optotrak.n3d",
        MarkerData(JUGGLE_MARKERS, rate, lab),
        **_n3d_fields(start, f"juggle {int(tempo)} ms"),
    )
    off = float(rng.uniform(*sens["eye_offset_s"]))
    eye = EyeData(time_s=t + off, left=EyeSide(pl[0], pl[1], valid_l), right=EyeSide(pr[0], pr[1], valid_r))
    write_eye(sdir / f"{stem}_eye.tsv", eye)
    write_events(sdir / f"{stem}_events.tsv", pd.DataFrame({"onset_s": sim.beeps, "type": "beep"}))
    write_sidecar(
        sdir / f"{stem}.json",
        {
            "subject": subj_id,
            "session": ses,
            "task": "juggle",
            "run": run,
            "markers": JUGGLE_MARKERS,
            "optotrak_rate_hz": rate,
            "eye_rate_hz": float(cfg["apparatus"]["eye_rate_hz"]),
            "eye_offset_s": round(off, 6),
            "start_time": _fmt_time(start),
            "tempo_ms": float(tempo),
            "vision": bool(vision),
            "block": block,
        },
    )
    learned_next = {
        "base_scale0": sim.extra["base_scale"],
        "timing_bias0": sim.extra["timing_bias"],
        "table0": list(sim.extra["table"]),
    }
    if not truth:  # every random draw is above: the recording's files are the same with or without its truth
        return {"stem": stem, "learned": learned_next}
    # ground truth (no random draw below)
    M = table_to_ground(app.tilt_deg)
    cyc_dir_t = gaze_truth["cyclopean"][0] @ M
    cyc_centre = gaze_truth["cyclopean"][1]
    tk = np.array([i["t"] for i in sim.impacts])
    meta = {"subject": subj_id, "session": ses, "run": run, "tempo_ms": float(tempo), "vision": vision}

    def gaze(tk_):
        err, gain = _gaze_metrics(t, tk_, cyc_dir_t, cyc_centre, puck_xyz)
        if not vision:
            err[:] = np.nan
            gain[:] = np.nan
        return err, gain

    cyc = cycles_table(sim, meta, gaze=gaze if tk.size else None, eyes_valid=(t, valid_l | valid_r), rules=cfg["truth"])
    imp = impacts_table(sim)
    imp.to_csv(tdir / f"{stem}_impacts.tsv", sep="\t", index=False, float_format="%.9g", lineterminator="\n")
    cyc.to_csv(tdir / f"{stem}_cycles.tsv", sep="\t", index=False, float_format="%.9g", lineterminator="\n")
    _write_gaze_truth(tdir / f"{stem}_gaze.tsv", t, gaze_truth)
    return {
        "stem": stem,
        "impacts": len(sim.impacts),
        "drops": sum(e["kind"] == "lost" for e in sim.events),
        "mode": sim.mode,
        "weight": sim.weight,
        "learned": learned_next,
        ENERGY_LOOP_KEY: energy_loop_cycles(sim, cyc),
    }


def _session_job(args):
    root, cfg, seed, i, j, subj_dict, eye_par, truth, calibrations = args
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
    t0_clock = t_clock
    d = cfg["design"]
    calib = []
    if cfg["sensors"]["headeye"] == "full" and int(d["calibrations_per_session"]) > 0:
        from . import headeye as HE

        calib = HE.calibration_schedule(
            int(d["calibrations_per_session"]),
            bool(d["validation_protocol"]),
            hold_s=float(cfg["sensors"]["calib_hold_s"]),
            duration_s=float(cfg["sensors"]["calib_duration_s"]),
        )
        n_blocks = len(order)
        for c in calib:  # the schedule is written for 6 blocks
            c["after_block"] = int(round(c["after_block"] * n_blocks / 6))
    out = []

    def do_calib(after):
        nonlocal t_clock
        for k, c in enumerate(calib):
            if c["after_block"] != after:
                continue
            stem = f"{pre}_task-calib_acq-{c['position']}_pattern-{c['pattern']}_run-{c['run']:02d}"
            clock = (t_clock - t0_clock).total_seconds()
            if calibrations:
                out.append(
                    _write_calib(
                        sdir,
                        tdir,
                        stem,
                        subj_id,
                        ses,
                        c,
                        cfg,
                        eye_par,
                        app,
                        R,
                        o,
                        t_clock,
                        clock,
                        (5, i, j, k),
                        seed,
                        truth=truth,
                    )
                )
            t_clock += timedelta(seconds=c["duration_s"] + 20.0)

    do_calib(0)
    # the subject's estimates of the table (e, g_eff): at the session's start, those the
    # familiarisation before it leaves (controller.familiarised_table)
    table = None
    for b, tempo in enumerate(order, start=1):
        # the steady speed learned with vision carries over to the eyes-closed half, the table's
        # estimates from block to block
        learned = None if table is None else {"table0": table}
        for half, vision in ((0, True), (1, False)):
            run = 2 * b - 1 + half
            stem = f"{pre}_task-juggle_run-{run:02d}"
            clock = (t_clock - t0_clock).total_seconds()
            out.append(
                _write_juggle(
                    sdir,
                    tdir,
                    stem,
                    subj_id,
                    ses,
                    run,
                    b,
                    tempo,
                    vision,
                    cfg,
                    subj,
                    eye_par,
                    app,
                    R,
                    o,
                    t_clock,
                    (2, i, j, run),
                    seed,
                    clock,
                    learned=learned,
                    truth=truth,
                )
            )
            learned = out[-1]["learned"]
            table = learned["table0"]
            t_clock += timedelta(seconds=float(d["block_s"]) + GAP_BETWEEN_RECORDINGS_S)
        do_calib(b)
    return {
        "subject": subj_id,
        "session": ses,
        "block_order_ms": order,
        "lab_R": R.tolist(),
        "lab_origin_m": o.tolist(),
        "recordings": out,
    }


ENERGY_LOOP_KEY = "_energy_loop_cycles"  # per-recording counterfactual rows, gathered by write_study


def _write_energy_loop_truth(path: Path, per_cycle: list) -> None:
    """truth/energy_loop.tsv (SPEC §11): the counterfactual per subject x tempo x vision and pooled."""
    parts = [p for p in per_cycle if len(p)]
    cols = ["subject", "tempo_ms", "vision", "energy", "arm_velocity", "dv_de"]
    df = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(columns=cols)
    energy_loop_truth(df).to_csv(path, sep="\t", index=False, float_format="%.9g", lineterminator="\n")


#: what a synthetic study consists of (removed before a ``force`` rewrite of a synthetic study)
STUDY_ENTRIES = ("study.json", "participants.tsv", "truth")


class SynthConfigError(ValueError):
    """The generator's configuration is refused (checked before anything is written)."""


class FolderNotEmptyError(ValueError):
    """The target folder of ``write_study`` holds files and ``force`` was not given (or cannot help)."""


def prepare_folder(root: Path, force: bool) -> None:
    """Make ``root`` ready for a new study: create it, or refuse a non-empty one unless ``force``.

    With ``force``, an earlier *synthetic* study there (it has ``truth/generator.json``)
    is removed first (its ``sub-*`` folders, ``study.json``, ``participants.tsv`` and
    ``truth/``), so no stale subject is left; a folder holding a study that is not
    synthetic is never overwritten; other files are left alone.

    Raises
    ------
    FolderNotEmptyError
        ``root`` is a file, or is not empty and ``force`` is false, or holds a non-synthetic study.
    """
    if root.exists() and not root.is_dir():
        raise FolderNotEmptyError(f"{root} exists and is not a folder")
    entries = sorted(p.name for p in root.iterdir()) if root.is_dir() else []
    if entries and not force:
        raise FolderNotEmptyError(
            f"{root} is not empty ({', '.join(entries[:5])}{', …' if len(entries) > 5 else ''}): "
            "choose a new folder, or pass --force to replace a synthetic study there"
        )
    if entries:
        is_study = (root / "study.json").exists() or any(n.startswith("sub-") for n in entries)
        if is_study and not (root / "truth" / "generator.json").is_file():
            raise FolderNotEmptyError(f"{root} holds a study that is not synthetic: refusing to write over it")
        for name in entries:
            p = root / name
            if name in STUDY_ENTRIES or (name.startswith("sub-") and p.is_dir()):
                if p.is_dir() and not p.is_symlink():
                    shutil.rmtree(p)
                else:
                    p.unlink()
    root.mkdir(parents=True, exist_ok=True)


def write_study(
    path,
    config: dict,
    seed: int,
    jobs: int | None = None,
    force: bool = False,
    truth: bool = True,
    calibrations: bool = True,
) -> None:
    """Write a synthetic study at ``path`` (see module doc). ``config`` is a
    (partial) configuration dict merged over the defaults; ``jobs`` worker
    processes (default: all CPUs). A non-empty ``path`` is refused unless
    ``force`` (see :func:`prepare_folder`); the configuration is checked
    before anything is written. ``truth=False`` leaves out the per-recording
    ground truth (``truth/<stem>_*.tsv``) and ``truth/energy_loop.tsv``; the
    recordings are the same bytes (``truth/subjects.json`` and
    ``truth/generator.json`` are written either way). ``calibrations=False``
    leaves out the task-calib (calibration and validation) recordings; the
    others are the same bytes."""
    try:
        cfg = cfgmod.merge(cfgmod.load_defaults(), config or {})
        cfgmod.validate(cfg)
    except ValueError as exc:
        raise SynthConfigError(str(exc)) from exc
    root = Path(path)
    d = cfg["design"]
    n_sub, n_ses = int(d["subjects"]), int(d["sessions"])
    # everything that can be refused is checked before the first byte is written
    try:
        meta = study_json(cfg, f"synthetic study (seed {int(seed)})")
        validate_study_json(meta, None)
        subjects = draw_population(cfg["population"], n_sub, _rng(seed, 0))
        if cfg["sensors"]["headeye"] == "full":
            from . import headeye as HE

            eyes = [HE.draw_headeye_subject(_rng(seed, 4, i), cfg["headeye"]) for i in range(n_sub)]
        elif cfg["sensors"]["headeye"] == "simple":
            eyes = [draw_eye_params(_rng(seed, 4, i), cfg["headeye_simple"]) for i in range(n_sub)]
        else:
            raise ValueError(f"sensors.headeye must be 'full' or 'simple', got {cfg['sensors']['headeye']!r}")
    except (ValueError, KeyError, TypeError) as exc:
        raise SynthConfigError(f"configuration: {exc}") from exc
    prepare_folder(root, force)
    (root / "truth").mkdir(exist_ok=True)
    write_study_json(root / "study.json", meta)
    write_participants(
        root / "participants.tsv",
        pd.DataFrame(
            {
                "participant_id": [f"sub-{i + 1:02d}" for i in range(n_sub)],
                "sex": [s.sex for s in subjects],
                "age": [s.age for s in subjects],
                "handedness": [s.handedness for s in subjects],
            }
        ),
    )
    app = apparatus_from_config(cfg)
    truth_subj = {}
    from .controller import ControllerParams, preferred_distance, reference_apparatus, steady_state, task_r_star

    ref = reference_apparatus()
    prm = ControllerParams.from_dict(cfg["controller"])

    for i, (s, e) in enumerate(zip(subjects, eyes, strict=True)):
        steady = {}
        for tempo in sorted(set(float(b) for b in d["blocks_ms"])):
            # the with-vision orbit of the tempo (the impact distance eyes closed: r_star_novision_factor x)
            r_t = preferred_distance(task_r_star(s.r_star_m, app, ref), tempo / 1000, True, prm)
            ss = steady_state(app, r_t, tempo / 1000)
            steady[str(int(tempo))] = {
                "theta_deg": math.degrees(ss.theta_c),
                "arm_angle_deg": math.degrees(ss.mu),
                "r_m": ss.r_c,
                "arm_speed_dps": math.degrees(ss.mu_dot),
                "energy_m2s2": ss.energy,
                "sustained_weight_vision": s.sustained_weight(tempo, True),
                "sustained_weight_novision": s.sustained_weight(tempo, False),
            }
        entry = {"params": s.to_dict(), "steady_state": steady}
        if cfg["sensors"]["headeye"] == "full":
            entry["eyes"] = e["eyes"]
            entry["headeye"] = {k: v for k, v in e.items() if k != "eyes"}
        else:
            entry["eyes"] = {"left": e["left"], "right": e["right"]}
            entry["headeye"] = {k: e[k] for k in ("helmet_offsets_m", "head_home_m")}
        truth_subj[f"sub-{i + 1:02d}"] = entry
    (root / "truth" / "subjects.json").write_text(json.dumps(truth_subj, indent=1, sort_keys=True) + "\n")
    args = [
        (str(root), cfg, int(seed), i, j, subjects[i].to_dict(), eyes[i], bool(truth), bool(calibrations))
        for i in range(n_sub)
        for j in range(n_ses)
    ]
    jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs > 1 and len(args) > 1:
        with ProcessPoolExecutor(max_workers=min(jobs, len(args))) as ex:
            results = list(ex.map(_session_job, args))
    else:
        results = [_session_job(a) for a in args]
    per_cycle = [r.pop(ENERGY_LOOP_KEY) for res in results for r in res["recordings"] if ENERGY_LOOP_KEY in r]
    if truth:
        _write_energy_loop_truth(root / "truth" / "energy_loop.tsv", per_cycle)
    calib = (
        "written (synthetic.headeye.simulate_calibration)"
        if cfg["sensors"]["headeye"] == "full"
        else "skipped: sensors.headeye = 'simple'"
    )
    (root / "truth" / "generator.json").write_text(
        json.dumps(
            {"seed": int(seed), "config": cfg, "calibration_recordings": calib, "sessions": results},
            indent=1,
            sort_keys=True,
        )
        + "\n"
    )
