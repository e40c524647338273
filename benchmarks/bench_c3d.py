"""C3D reading: ezc3d and py-c3d on one 120-s, 10-marker, 200-Hz Intel file, and the parameter-only header.

The evidence behind juggle_analysis.io.c3d's split: ezc3d reads the points of
Intel and DEC files, py-c3d (frame by frame in Python) those of SGI/MIPS files,
which ezc3d refuses, and the header of every file. Prints the median of a few
reads of each path.
"""

import tempfile
import time
from pathlib import Path

import numpy as np

from juggle_analysis.io import MarkerData, read_markers_header, write_markers
from juggle_analysis.io import c3d as C3D


def _median(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(repeats: int = 3):
    rng = np.random.default_rng(0)
    frames, n = 120 * 200, 10
    xyz = rng.normal(0, 1, (frames, n, 3))
    xyz[rng.random((frames, n)) < 0.02] = np.nan
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "block.c3d"
        write_markers(path, MarkerData([f"m{i}" for i in range(n)], 200.0, xyz))
        t_ez = _median(lambda: C3D._ezc3d_read(path), repeats)
        t_py = _median(lambda: C3D._py_c3d_points(path, C3D._py_c3d_reader(path)), repeats)
        t_head = _median(lambda: C3D.read_c3d_header(path), repeats * 3)
        t_guarded = _median(lambda: read_markers_header(path), repeats * 3)
    print(f"C3D 120 s x {n} markers x 200 Hz ({frames} frames), median of {repeats}")
    print(f"ezc3d points (Intel, DEC):       {t_ez:.3f} s")
    print(f"py-c3d points (every processor): {t_py:.3f} s ({t_py / t_ez:.1f}x ezc3d)")
    print(f"py-c3d header only:              {t_head * 1e3:.1f} ms")
    print(f"read_markers_header (guarded):   {t_guarded * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
