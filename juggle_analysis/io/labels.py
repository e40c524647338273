"""Label maps: a lab's marker labels renamed to the study's (SPEC §10 ``[markers]``).

A marker file keeps the labels its system wrote; the map is applied when the
file is read. A map is a ``{lab label: study label}`` dict with two extras:

* a key ``"LABEL#k"`` names the k-th occurrence (from 1, in file order) of a
  label that appears more than once, so duplicated labels can be told apart;
  it wins over a plain ``"LABEL"`` key;
* an empty value ``""`` drops the marker (markers of other experiments,
  unlabelled trajectories).

Labels the map does not name keep their own name.
"""

from __future__ import annotations

import os

from .errors import RecordingFormatError
from .safe import duplicates


def check_label_map(label_map, path: str | os.PathLike | None = None) -> dict[str, str]:
    """Return ``label_map`` as a plain ``{str: str}`` dict, or raise if it is not one."""
    if label_map is None:
        return {}
    if not isinstance(label_map, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in label_map.items()
    ):
        raise RecordingFormatError(path, f"a label map must map label strings to label strings, got {label_map!r}")
    return dict(label_map)


def map_labels(labels: list[str], label_map: dict[str, str] | None) -> tuple[list[int], list[str]]:
    """Apply a label map to a file's labels.

    Parameters
    ----------
    labels : list of str
        The labels in file order (duplicates allowed).
    label_map : dict or None
        ``{lab label or "LABEL#k": study label or ""}``.

    Returns
    -------
    kept : list of int
        Indices (into ``labels``) of the markers kept, in file order.
    names : list of str
        Their labels after the map, one per kept index.
    """
    label_map = label_map or {}
    seen: dict[str, int] = {}
    kept, names = [], []
    for i, lab in enumerate(labels):
        seen[lab] = seen.get(lab, 0) + 1
        key = f"{lab}#{seen[lab]}"
        new = label_map[key] if key in label_map else label_map.get(lab, lab)
        if new != "":
            kept.append(i)
            names.append(new)
    return kept, names


def duplicate_message(file_labels: list[str], kept: list[int], mapped: list[str]) -> str:
    """The error text for labels that are duplicated after the map: which file labels gave each."""
    parts = []
    for d in duplicates(mapped):
        src = [file_labels[i] for i, m in zip(kept, mapped, strict=True) if m == d]
        if len(set(src)) == 1:
            parts.append(f'{d!r} ({len(src)} markers; a map can name them "{src[0]}#1", "{src[0]}#2"…)')
        else:
            parts.append(f"{d!r} (from {src})")
    return f"duplicate marker labels {'; '.join(parts)} among the file's labels {file_labels}"
