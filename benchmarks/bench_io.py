"""Write and read a 120-s, 10-marker, 200-Hz .n3d; compare the read with a bare numpy.fromfile.

Prints the median read time of `read_markers` and of `numpy.fromfile` of the
same bytes (interleaved, same run), and their ratio (target ≤ 2×).
"""

import tempfile
import time
from pathlib import Path

import numpy as np

from juggle_analysis.io import MarkerData, read_markers, write_markers


def main(repeats: int = 50):
    rng = np.random.default_rng(0)
    frames, n = 120 * 200, 10
    xyz = rng.normal(0, 1, (frames, n, 3))
    xyz[rng.random((frames, n)) < 0.02] = np.nan
    data = MarkerData([f"m{i}" for i in range(n)], 200.0, xyz)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "block.n3d"
        t0 = time.perf_counter()
        write_markers(path, data)
        t_write = time.perf_counter() - t0
        labels = data.labels
        ours, bare, conv = [], [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            read_markers(path, labels=labels)
            ours.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            np.fromfile(path, dtype="<f4", offset=256)
            bare.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            np.fromfile(path, dtype="<f4", offset=256).astype(np.float64)
            conv.append(time.perf_counter() - t0)
    ours_med, bare_med = np.median(ours), np.median(bare)
    print(f"n3d 120 s x 10 markers x 200 Hz ({path.name}, {frames} frames)")
    print(f"write: {t_write * 1e3:.2f} ms")
    print(f"read_markers: median {ours_med * 1e3:.2f} ms over {repeats} reads")
    print(f"numpy.fromfile: median {bare_med * 1e3:.2f} ms")
    conv_med = np.median(conv)
    print(
        f"numpy.fromfile + astype(float64): median {conv_med * 1e3:.2f} ms "
        f"(the float64 contract of MarkerData alone: {conv_med / bare_med:.2f}x fromfile)"
    )
    print(f"ratio read_markers / fromfile: {ours_med / bare_med:.2f} (target <= 2)")
    print(f"ratio read_markers / (fromfile + astype): {ours_med / conv_med:.2f}")


if __name__ == "__main__":
    main()
