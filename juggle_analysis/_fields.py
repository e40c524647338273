"""Configuration fields: a dataclass field with its documentation, unit and admissible values."""

from __future__ import annotations

import typing
from dataclasses import MISSING, field
from typing import Any


def key(
    default: Any = MISSING,
    doc: str = "",
    unit: str = "",
    *,
    factory: typing.Callable | None = None,
    min: float | None = None,
    max: float | None = None,
    min_exclusive: bool = False,
    choices: tuple | None = None,
    item_choices: tuple | None = None,
    none_as_zero: bool = False,
):
    """A configuration field: its default, documentation, unit and admissible values.

    Parameters
    ----------
    default : object
        The value (immutable); use ``factory`` for lists and tables.
    doc : str
        What the key does, with the thesis reference where it has one.
    unit : str
        Unit of the value ("Hz", "s", "°/s", "m", "" when dimensionless).
    factory : callable, optional
        Builds a mutable default (``list``, ``dict``).
    min, max : float, optional
        Bounds of a number (``min_exclusive``: ``> min`` rather than ``≥ min``).
    choices, item_choices : tuple, optional
        Admissible values of a string, or of the elements of a list.
    none_as_zero : bool
        ``None`` (not filtered) is written ``0`` in TOML.

    Returns
    -------
    dataclasses.Field

    Examples
    --------
    >>> from dataclasses import dataclass, fields
    >>> @dataclass(frozen=True)
    ... class C:
    ...     rate_hz: float = key(100.0, "sampling rate", "Hz", min=0, min_exclusive=True)
    >>> fields(C)[0].metadata["unit"]
    'Hz'
    """
    meta = {
        "doc": doc,
        "unit": unit,
        "min": min,
        "max": max,
        "min_exclusive": min_exclusive,
        "choices": choices,
        "item_choices": item_choices,
        "none_as_zero": none_as_zero,
    }
    if factory is not None:
        return field(default_factory=factory, metadata=meta)
    return field(default=default, metadata=meta)
