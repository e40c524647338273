"""Per-recording analysis of one 120-s juggling block (10 markers + eye data, 200 Hz), gaze excluded.

The block is a synthetic one (``juggle.synthetic.study.write_study``: 400-ms tempo, marker drop-outs,
blinks), extended to 10 markers with four static markers (the table markers and a target).
Prints, interleaved in the same run (median of the repeats):
* the analysis: ``analyze_recording(recording, context, gaze=False)``, files read included;
* the floor: reading the block's files (markers + eye tracker) plus one ``sosfiltfilt`` pass
  (4th-order Butterworth, 10 Hz) over all its channels;
and their ratio (targets: analysis ≤ 100 ms, ratio ≤ 3).
"""

import json
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy import signal

from juggle_analysis.io import MarkerData, read_eye, read_markers, scan_study, write_markers
from juggle_analysis.recording import SessionContext, analyze_recording


def make_block(root: Path):
    from juggle.synthetic.study import write_study

    write_study(
        root,
        {
            "design": {
                "subjects": 1,
                "sessions": 1,
                "blocks_ms": [400],
                "block_s": 120.0,
                "validation_protocol": False,
                "calibrations_per_session": 0,
            }
        },
        3,
        jobs=1,
    )
    st = scan_study(root)
    rec = st.find(task="juggle")[0]
    md = rec.load_markers()
    table = st.find(task="table")[0].load_markers()
    rng = np.random.default_rng(0)
    extra = {lab: np.nanmedian(table[lab], 0) for lab in table.labels}
    extra["target"] = extra["table_top"] + np.array([0.0, 0.3, 0.4])
    xyz = np.concatenate(
        [md.xyz] + [(p + 1e-4 * rng.standard_normal((md.n_frames, 3)))[:, None, :] for p in extra.values()], 1
    )
    labels = md.labels + list(extra)
    write_markers(rec.paths["optotrak"], MarkerData(labels, md.rate_hz, xyz))
    side = json.loads(rec.paths["sidecar"].read_text())
    side["markers"] = labels
    rec.paths["sidecar"].write_text(json.dumps(side, indent=2))
    return root


def main(repeats: int = 15):
    with tempfile.TemporaryDirectory() as tmp:
        root = make_block(Path(tmp) / "study")
        st = scan_study(root)
        rec = st.find(task="juggle")[0]
        ctx = SessionContext.from_table_recording(st.find(task="table")[0].load_markers(), st.meta)
        md = rec.load_markers()
        print(f"block: {md.n_frames} frames x {len(md.labels)} markers at {md.rate_hz:g} Hz + eye data ({rec.stem})")
        sos = signal.butter(4, 10.0, fs=md.rate_hz, output="sos")
        t_an, t_fl, c_an, c_fl = [], [], [], []
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            imp, cyc = analyze_recording(rec, ctx, gaze=False)
            t_an.append(time.perf_counter() - t0)
            c_an.append(time.process_time() - c0)
            t0, c0 = time.perf_counter(), time.process_time()
            m = read_markers(rec.paths["optotrak"], rec.sidecar["markers"])
            e = read_eye(rec.paths["eye"])
            X = np.concatenate(
                [m.xyz.reshape(m.n_frames, -1), np.stack([e.left.x, e.left.y, e.right.x, e.right.y], 1)], 1
            )
            signal.sosfiltfilt(sos, np.nan_to_num(X), axis=0)
            t_fl.append(time.perf_counter() - t0)
            c_fl.append(time.process_time() - c0)
        a, f = np.median(t_an), np.median(t_fl)
        ca, cf = np.median(c_an), np.median(c_fl)
        print(f"impacts detected: {len(imp)}, cycles: {len(cyc)}, selected: {int(cyc['selected'].sum())}")
        print(f"analysis (gaze excluded): {1000 * a:.1f} ms wall, {1000 * ca:.1f} ms CPU  (target <= 100 ms)")
        print(
            f"floor (read files + one sosfiltfilt pass over {X.shape[1]} channels): {1000 * f:.1f} ms wall, "
            f"{1000 * cf:.1f} ms CPU"
        )
        print(f"ratio analysis / floor: {a / f:.2f} wall, {ca / cf:.2f} CPU  (target <= 3)")


if __name__ == "__main__":
    main()
