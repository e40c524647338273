"""A tiny, independent C3D encoder and decoder for the tests (not used by the library).

It follows the C3D User Guide (c3d.org): a 512-byte header block, the
parameter section from the block the header names (its 4th byte is the
processor type: 84 Intel, 85 DEC, 86 SGI/MIPS), then the frames: per point
X, Y, Z and a residual word (int16 scaled by ``POINT:SCALE``, or float32 when
the scale is negative), then the analog samples of the frame. Intel and DEC are
little-endian, SGI/MIPS big-endian; DEC floats are VAX F-floats (the IEEE bit
pattern of 4·x with its two 16-bit words swapped).

The encoder writes the files the reader must accept (every processor type,
integer and float storage, ``LABELS`` longer than ``USED``, ``LABELS2``,
space-padded units, negative residuals, analog channels); the decoder reads the
data points of a file without either C3D library, to give the tests values that
no library under test produced.
"""

from __future__ import annotations

import struct

import numpy as np

PROCESSORS = {"intel": 84, "dec": 85, "mips": 86}


def _ieee_to_dec(x: float) -> bytes:
    if x == 0:
        return b"\0\0\0\0"
    (u,) = struct.unpack("<I", struct.pack("<f", np.float32(x) * np.float32(4.0)))
    return struct.pack("<HH", u >> 16, u & 0xFFFF)


def _dec_to_ieee(b: bytes) -> float:
    hi, lo = struct.unpack("<HH", b)
    if hi == 0 and lo == 0:
        return 0.0
    (f,) = struct.unpack("<f", struct.pack("<I", (hi << 16) | lo))
    return f / 4.0


class _Enc:
    def __init__(self, processor: str):
        self.proc = processor
        self.e = ">" if processor == "mips" else "<"

    def i16(self, v: int) -> bytes:
        return struct.pack(self.e + "h", int(v))

    def f32(self, v: float) -> bytes:
        return _ieee_to_dec(v) if self.proc == "dec" else struct.pack(self.e + "f", v)


def _param(enc: _Enc, group: int, name: str, kind: int, dims: list[int], data: bytes) -> bytes:
    nm = name.encode()
    body = struct.pack("b", kind) + struct.pack("B", len(dims)) + bytes(dims) + data + b"\0"  # empty description
    return struct.pack("bb", len(nm), group) + nm + enc.i16(2 + len(body)) + body


def _group(enc: _Enc, gid: int, name: str) -> bytes:
    nm = name.encode()
    return struct.pack("bb", len(nm), -gid) + nm + enc.i16(3) + b"\0"


def _strings(values: list[str], width: int | None = None) -> tuple[list[int], bytes]:
    width = width or max([len(v) for v in values] + [1])
    return [width, len(values)], b"".join(v.ljust(width).encode()[:width] for v in values)


def encode_c3d(
    points: np.ndarray,
    labels: list[str],
    *,
    processor: str = "intel",
    scale: float = -1.0,
    rate_hz: float = 100.0,
    units: str = "mm  ",
    residual: np.ndarray | None = None,
    labels_per_param: int = 255,
    analog_channels: int = 0,
    analog_per_frame: int = 2,
) -> bytes:
    """Bytes of a C3D file holding ``points`` (frames × used × 3, in ``units``).

    ``labels`` may be longer than the number of points (``POINT:USED`` is the
    number of points); they are split over ``LABELS``, ``LABELS2``… in chunks of
    ``labels_per_param``. ``scale`` > 0 stores int16 (value / scale), < 0
    float32. ``residual`` (frames × used) is written as given; a negative one
    marks the point invalid (its coordinates are written as 0).
    """
    enc = _Enc(processor)
    points = np.asarray(points, float)
    n, used, _ = points.shape
    residual = np.ones((n, used)) if residual is None else np.asarray(residual, float)
    is_float = scale < 0
    n_analog = analog_channels * analog_per_frame

    chunks = [labels[i : i + labels_per_param] for i in range(0, len(labels), labels_per_param)] or [[]]
    params = [_group(enc, 1, "POINT")]
    params.append(_param(enc, 1, "USED", 2, [], enc.i16(used)))
    params.append(_param(enc, 1, "SCALE", 4, [], enc.f32(scale)))
    params.append(_param(enc, 1, "RATE", 4, [], enc.f32(rate_hz)))
    params.append(_param(enc, 1, "FRAMES", 2, [], enc.i16(n)))
    data_start_index = len(params)
    params.append(b"")  # DATA_START, filled in below
    dims, raw = _strings([units], len(units))
    params.append(_param(enc, 1, "UNITS", -1, dims[:1], raw))
    for k, chunk in enumerate(chunks):
        dims, raw = _strings(chunk)
        params.append(_param(enc, 1, "LABELS" if k == 0 else f"LABELS{k + 1}", -1, dims, raw))
    params.append(_group(enc, 2, "ANALOG"))
    params.append(_param(enc, 2, "USED", 2, [], enc.i16(analog_channels)))
    params.append(_param(enc, 2, "RATE", 4, [], enc.f32(rate_hz * analog_per_frame if analog_channels else 0.0)))
    params.append(_param(enc, 2, "GEN_SCALE", 4, [], enc.f32(1.0)))
    if analog_channels:
        params.append(
            _param(enc, 2, "SCALE", 4, [analog_channels], b"".join(enc.f32(1.0) for _ in range(analog_channels)))
        )
        params.append(
            _param(enc, 2, "OFFSET", 2, [analog_channels], b"".join(enc.i16(0) for _ in range(analog_channels)))
        )
        dims, raw = _strings([f"A{i}" for i in range(analog_channels)])
        params.append(_param(enc, 2, "LABELS", -1, dims, raw))

    def section(data_start: int) -> bytes:
        params[data_start_index] = _param(enc, 1, "DATA_START", 2, [], enc.i16(data_start))
        body = b"".join(params)
        # the last parameter's offset word is 0: nothing follows it
        return body

    body = section(3)
    n_blocks = (4 + len(body) + 511) // 512
    body = section(2 + n_blocks)
    param_section = bytes([1, 0x50, n_blocks, PROCESSORS[processor]]) + body
    param_section += b"\0" * (512 * n_blocks - len(param_section))

    header = bytearray(512)
    header[0], header[1] = 2, 0x50
    hdr = (
        enc.i16(used)
        + enc.i16(n_analog)
        + enc.i16(1)
        + enc.i16(n)
        + enc.i16(0)
        + enc.f32(scale)
        + enc.i16(2 + n_blocks)
        + enc.i16(analog_per_frame if analog_channels else 0)
        + enc.f32(rate_hz)
    )
    header[2 : 2 + len(hdr)] = hdr

    frames = bytearray()
    mag = abs(scale)
    for i in range(n):
        for j in range(used):
            bad = residual[i, j] < 0
            word = -1 if bad else int(round(residual[i, j] / mag)) & 0xFF
            xyz = (0.0, 0.0, 0.0) if bad else points[i, j]
            if is_float:
                frames += b"".join(enc.f32(v) for v in xyz) + enc.f32(float(word))
            else:
                frames += b"".join(enc.i16(int(round(v / mag))) for v in xyz) + enc.i16(word)
        for k in range(n_analog):
            frames += enc.f32(1000.0 + k) if is_float else enc.i16(1000 + k)
    frames += b"\0" * (-len(frames) % 512)
    return bytes(header) + param_section + bytes(frames)


def decode_points(data: bytes) -> dict:
    """Points of a C3D file from its header and data section alone (no parameter parsing).

    Returns ``{"processor", "used", "first", "last", "scale", "rate", "xyz"}``
    with ``xyz`` frames × used × 3 in the file's unit (NaN where the residual
    word is negative). Uses the header's point count, scale, rate and data
    block, which the C3D standard keeps equal to POINT:USED, POINT:SCALE,
    POINT:RATE and POINT:DATA_START.
    """
    param_block = data[0]
    proc = {v: k for k, v in PROCESSORS.items()}[data[(param_block - 1) * 512 + 3]]
    e = ">" if proc == "mips" else "<"

    def f32(b: bytes) -> float:
        return _dec_to_ieee(b) if proc == "dec" else struct.unpack(e + "f", b)[0]

    used, n_analog, first, last, _gap = struct.unpack(e + "5H", data[2:12])
    scale = f32(data[12:16])
    (data_block,) = struct.unpack(e + "H", data[16:18])
    rate = f32(data[20:24])
    n = last - first + 1
    word = 4 if scale < 0 else 2
    frame_bytes = (4 * used + n_analog) * word
    xyz = np.full((n, used, 3), np.nan)
    base = (data_block - 1) * 512
    for i in range(n):
        off = base + i * frame_bytes
        for j in range(used):
            chunk = data[off + 4 * word * j : off + 4 * word * (j + 1)]
            if scale < 0:
                vals = [f32(chunk[k : k + 4]) for k in range(0, 16, 4)]
                if vals[3] < 0:
                    continue
                xyz[i, j] = vals[:3]
            else:
                vals = struct.unpack(e + "4h", chunk)
                if vals[3] < 0:
                    continue
                xyz[i, j] = np.array(vals[:3], float) * abs(scale)
    return {"processor": proc, "used": used, "first": first, "last": last, "scale": scale, "rate": rate, "xyz": xyz}
