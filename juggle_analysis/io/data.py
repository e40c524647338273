"""In-memory containers for marker and eye-tracker recordings."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class MarkerData:
    """3-D marker positions of one recording.

    Attributes
    ----------
    labels : list of str
        Marker labels, in file order (unique).
    rate_hz : float
        Sampling rate (Hz).
    xyz : ndarray, shape (frames, markers, 3), float64
        Positions in metres (files store millimetres); NaN where missing.
    """

    labels: list[str]
    rate_hz: float
    xyz: np.ndarray

    def __post_init__(self):
        self.labels = [str(s) for s in self.labels]
        self.xyz = np.asarray(self.xyz, dtype=np.float64)
        self.rate_hz = float(self.rate_hz)
        if self.xyz.ndim != 3 or self.xyz.shape[2] != 3:
            raise ValueError(f"xyz must be frames x markers x 3, got shape {self.xyz.shape}")
        if self.xyz.shape[1] != len(self.labels):
            raise ValueError(f"{len(self.labels)} labels for {self.xyz.shape[1]} markers")
        if len(set(self.labels)) != len(self.labels):
            dup = sorted({s for s in self.labels if self.labels.count(s) > 1})
            raise ValueError(f"duplicate marker labels {dup}")
        if not (self.rate_hz > 0 and np.isfinite(self.rate_hz)):
            raise ValueError(f"rate_hz must be positive, got {self.rate_hz}")

    @property
    def n_frames(self) -> int:
        return self.xyz.shape[0]

    @property
    def time_s(self) -> np.ndarray:
        """Sample times (s) from the first frame, ``frame / rate_hz``."""
        return np.arange(self.n_frames) / self.rate_hz

    def index(self, label: str) -> int:
        try:
            return self.labels.index(label)
        except ValueError:
            raise KeyError(f"no marker {label!r}; markers are {self.labels}") from None

    def __getitem__(self, label: str) -> np.ndarray:
        """Positions of one marker, shape (frames, 3), metres."""
        return self.xyz[:, self.index(label), :]

    def __contains__(self, label: object) -> bool:
        return label in self.labels


@dataclass
class EyeSide:
    """One eye's pupil centre in camera pixels (NaN where ``valid`` is False)."""

    x: np.ndarray
    y: np.ndarray
    valid: np.ndarray


@dataclass
class EyeData:
    """Eye-tracker recording (SPEC §3 ``*_eye.tsv``).

    ``time_s`` is on the eye-tracker clock; the sidecar's ``eye_offset_s``
    (eye clock minus Optotrak clock) converts it.
    """

    time_s: np.ndarray
    left: EyeSide
    right: EyeSide
    frame: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self):
        self.time_s = np.asarray(self.time_s, dtype=np.float64)
        n = self.time_s.shape[0]
        if self.frame is None:
            self.frame = np.arange(n, dtype=np.int64)
        self.frame = np.asarray(self.frame, dtype=np.int64)
        for side in (self.left, self.right):
            side.x = np.asarray(side.x, dtype=np.float64)
            side.y = np.asarray(side.y, dtype=np.float64)
            side.valid = np.asarray(side.valid, dtype=bool)
            if not (side.x.shape == side.y.shape == side.valid.shape == (n,)):
                raise ValueError("eye arrays must all have one value per frame")
            # invalid samples carry no position
            side.x[~side.valid] = np.nan
            side.y[~side.valid] = np.nan

    @property
    def n_frames(self) -> int:
        return self.time_s.shape[0]

    def eye(self, name: str) -> EyeSide:
        if name not in ("left", "right"):
            raise KeyError(f"eye must be 'left' or 'right', got {name!r}")
        return getattr(self, name)
