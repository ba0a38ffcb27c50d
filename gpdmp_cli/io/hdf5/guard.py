"""What an HDF5 file given to gpdmp may declare, checked before any of its data is read.

HDF5 lets a file point outside itself and declare more than it holds; a crafted model, demos
or recording file could make gpdmp read another file (a system file as a dataset's raw bytes,
another HDF5 file through a link) or hang on a FIFO, or allocate far more memory than the
machine has. gpdmp writes none of these, so :func:`check_contained` refuses them all:

- links other than hard links: external links (``h5py.ExternalLink``) and soft links
  (gpdmp writes neither; a soft link can lead to an external one);
- virtual datasets (``Dataset.is_virtual``: their data lives in other files) and datasets
  with external raw storage (``Dataset.external``: a list of files, a FIFO among them);
- a dataset or attribute that declares more than ``MAX_VALUES`` values (the largest array a
  gpdmp file holds: the derivative stds (T, 3, 3) of a demonstration of ``MAX_SAMPLES``),
  or more bytes than it stores times ``MAX_EXPANSION`` (deflate's bound; an uncompressed
  dataset stores what it declares: an unwritten one would read as a fill value of any size);
- groups nested deeper than ``MAX_DEPTH`` or more than ``MAX_OBJECTS`` objects (a cycle of
  hard links would be walked for ever).

Each refusal is one ``error`` (the caller's exception class: ModelFileError, RecordingError)
naming the file and the HDF5 path.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

#: Samples of one demonstration or recording: 20 M (5.5 h at 1 kHz).
MAX_SAMPLES = 20_000_000
#: The largest array a gpdmp file holds: a demonstration's deriv_std (T, n <= 3, 3).
MAX_VALUES = 9 * MAX_SAMPLES
#: Deflate (gzip) expands at most ~1032:1; no filter gpdmp writes expands more.
MAX_EXPANSION = 1032
#: Bytes that any dataset may declare beyond its storage (headers of a tiny dataset).
SLACK_BYTES = 4096
#: gpdmp's deepest path is /agents/<name>/gp/fits/dim_<d> (depth 5).
MAX_DEPTH = 16
MAX_OBJECTS = 1_000_000


def _declared(shape: tuple[int, ...] | None) -> int:
    return int(np.prod(shape, dtype=object)) if shape else (0 if shape is None else 1)


def _check_size(p: Path, where: str, values: int, error: type[Exception], remedy: str) -> None:
    if values > MAX_VALUES:
        raise error(
            f"{p}: {where} declares {values} values, more than the {MAX_VALUES} any gpdmp file "
            f"holds; the file is damaged or crafted: {remedy}"
        )


def _check_dataset(p: Path, d: h5py.Dataset, error: type[Exception], remedy: str) -> None:
    where = f"dataset {d.name}"
    if d.is_virtual:
        raise error(f"{p}: {where} is a virtual dataset (its data lies in other files), which "
                    f"gpdmp does not read; {remedy}")  # fmt: skip
    if d.external:
        raise error(f"{p}: {where} stores its data in external files, which gpdmp does not "
                    f"read; {remedy}")  # fmt: skip
    values = _declared(d.shape)
    _check_size(p, where, values, error, remedy)
    declared = values * d.dtype.itemsize
    stored = d.id.get_storage_size()
    if declared > MAX_EXPANSION * stored + SLACK_BYTES:
        raise error(
            f"{p}: {where} declares {values} values ({declared} bytes) but stores {stored} "
            f"bytes; the file is damaged or crafted: {remedy}"
        )


def _check_attrs(p: Path, obj: h5py.HLObject, error: type[Exception], remedy: str) -> None:
    for key in obj.attrs:
        aid = obj.attrs.get_id(key)
        _check_size(p, f"attribute {key!r} of {obj.name}", _declared(aid.shape), error, remedy)


def check_contained(f: h5py.File, path: str | Path, error: type[Exception], remedy: str) -> None:
    """Refuse (``error``) a file that points outside itself or declares more than gpdmp
    reads (the module text); reads no data, only the file's structure."""
    p = Path(path)
    count = 0

    def walk(g: h5py.Group, depth: int) -> None:
        nonlocal count
        if depth > MAX_DEPTH:
            raise error(f"{p}: {g.name} is nested {depth} groups deep (a cycle?); {remedy}")
        _check_attrs(p, g, error, remedy)
        for name in g:
            count += 1
            if count > MAX_OBJECTS:
                raise error(f"{p} holds more than {MAX_OBJECTS} objects; {remedy}")
            link = g.get(name, getlink=True)
            where = f"{g.name.rstrip('/')}/{name}"
            if isinstance(link, h5py.ExternalLink):
                raise error(f"{p}: {where} is an external link (to {link.filename}), which "
                            f"gpdmp does not follow; {remedy}")  # fmt: skip
            if not isinstance(link, h5py.HardLink):
                raise error(f"{p}: {where} is a soft link, which gpdmp does not follow; "
                            f"{remedy}")  # fmt: skip
            obj = g[name]
            if isinstance(obj, h5py.Group):
                walk(obj, depth + 1)
            elif isinstance(obj, h5py.Dataset):
                _check_dataset(p, obj, error, remedy)
                _check_attrs(p, obj, error, remedy)

    walk(f, 0)
