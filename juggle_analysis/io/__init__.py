"""Readers and writers of the lab's recording formats (SPEC §3).

Public API: :func:`read_markers`, :func:`write_markers`, :func:`read_eye`,
:func:`write_eye`, :func:`read_events`, :func:`write_events`,
:func:`read_sidecar`, :func:`write_sidecar`, :func:`read_study_json`,
:func:`write_study_json`, :func:`read_participants`, :func:`write_participants`,
:func:`scan_study`, the containers :class:`MarkerData`, :class:`EyeData`,
:class:`EyeSide`, :class:`Study`, :class:`Recording`, and the error type
:class:`RecordingFormatError`. In memory, positions are metres; on disk, mm.
``scan_study`` also reads a BIDS dataset (motion + eye-tracking physio); ``io.bids`` writes one
(:func:`juggle_analysis.io.bids.export_bids`, user docs ``docs/bids.md``).
"""

from .data import EyeData, EyeSide, MarkerData
from .errors import RecordingFormatError
from .eye import read_events, read_eye, write_events, write_eye
from .markers import read_markers, read_markers_header, sidecar_path_for, write_markers
from .sidecar import (
    read_participants,
    read_sidecar,
    read_study_json,
    validate_sidecar,
    validate_study_json,
    write_participants,
    write_sidecar,
    write_study_json,
)
from .study import Recording, Study, scan_study

__all__ = [
    "EyeData",
    "EyeSide",
    "MarkerData",
    "RecordingFormatError",
    "Recording",
    "Study",
    "read_eye",
    "read_events",
    "read_markers",
    "read_markers_header",
    "read_participants",
    "read_sidecar",
    "read_study_json",
    "scan_study",
    "sidecar_path_for",
    "validate_sidecar",
    "validate_study_json",
    "write_eye",
    "write_events",
    "write_markers",
    "write_participants",
    "write_sidecar",
    "write_study_json",
]
