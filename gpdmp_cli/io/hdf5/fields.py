"""Dataclass fields <-> HDF5 attributes, written and read by one field list, so that a
writer and its reader cannot disagree on which attributes a group holds.

Scalars (numbers, strings, bools) are stored as attributes of their own; ``None`` is stored as
an absent attribute; collections (tuples, lists, dicts, nested dataclasses such as Hyper) as
one JSON attribute ``<name>.json``.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Mapping
from typing import Any

import h5py
import numpy as np


def _plain(value: Any) -> Any:
    """A JSON-able copy of a field value."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def put_fields(group: h5py.Group, obj: Any, names: Iterable[str]) -> None:
    """Store the fields ``names`` of dataclass ``obj`` as attributes of ``group``."""
    for name in names:
        value = getattr(obj, name)
        if value is None:
            continue
        if isinstance(value, str | bool | int | float | np.generic):
            group.attrs[name] = value
        else:
            group.attrs[f"{name}.json"] = json.dumps(_plain(value))


def get_fields(group: h5py.Group, names: Iterable[str]) -> dict[str, Any]:
    """The attributes of ``group`` stored by ``put_fields`` for ``names`` (absent ones left
    out, so that the dataclass's defaults apply); JSON lists come back as tuples."""
    out: dict[str, Any] = {}
    for name in names:
        if name in group.attrs:
            v = group.attrs[name]
            out[name] = (
                v.decode()
                if isinstance(v, bytes)
                else (v.item() if isinstance(v, np.generic) else v)
            )
        elif f"{name}.json" in group.attrs:
            out[name] = _tuples(json.loads(group.attrs[f"{name}.json"]))
    return out


def _tuples(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_tuples(v) for v in value)
    if isinstance(value, dict):
        return {k: _tuples(v) for k, v in value.items()}
    return value
