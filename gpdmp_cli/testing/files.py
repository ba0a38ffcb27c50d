"""Text files as a simulated logger writes them: CSV tables, deterministic gzip, and writing
by replacement (a reader never sees a half-written file or bag).

A CSV is one header line of column names and one line per table row, fields formatted with
``%`` formats (``%.17g`` round-trips a float64; ``%.4f`` and the like fix the decimals), ``\\n``
line ends. A name ending in ``.gz`` is gzip-compressed at level 9 with mtime 0 and no file name
in the header: the same text gives the same bytes on every run.
"""

from __future__ import annotations

import gzip
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

FULL = "%.17g"  # the format that round-trips every float64


def joint_csv_columns(nq: int, force: bool = False) -> list[str]:
    """``t, q1 ... q<nq>, tau_ext1 ... tau_ext<nq>``, or with ``force`` ``..., fx, fy, fz``."""
    q = [f"q{j}" for j in range(1, nq + 1)]
    rest = ["fx", "fy", "fz"] if force else [f"tau_ext{j}" for j in range(1, nq + 1)]
    return ["t", *q, *rest]


def csv_text(columns: Sequence[str], table: np.ndarray, formats: Sequence[str]) -> str:
    """The CSV of table (T, C) with the C column names and one ``%`` format per column."""
    if table.ndim != 2 or not table.shape[1] == len(columns) == len(formats):
        raise ValueError(
            f"table must be (T, {len(columns)}) with {len(columns)} formats, got "
            f"{table.shape} and {len(formats)}"
        )
    line = ",".join(formats)
    rows = "\n".join(line % tuple(r) for r in table.tolist())
    return ",".join(columns) + "\n" + rows + "\n"


def gzip_bytes(text: str) -> bytes:
    """text (ASCII) gzip-compressed: level 9, mtime 0, no file name (deterministic bytes)."""
    return gzip.compress(text.encode("ascii"), compresslevel=9, mtime=0)


@contextmanager
def replacing(path: Path) -> Iterator[Path]:
    """Yield a fresh path to write a file or folder at; on success it replaces ``path`` (an
    existing file or folder there is removed), on an error nothing changes. The staging path
    has the same name, in a temporary folder beside ``path``."""
    path = Path(path)
    with tempfile.TemporaryDirectory(dir=path.parent, prefix=f".{path.name}-") as tmp:
        staged = Path(tmp) / path.name
        yield staged
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        staged.replace(path)


def write_text(path: str | Path, text: str) -> Path:
    """Write text (ASCII) to path by replacement; gzip (:func:`gzip_bytes`) if the name ends
    in ``.gz``."""
    path = Path(path)
    data = gzip_bytes(text) if path.name.endswith(".gz") else text.encode("ascii")
    with replacing(path) as staged:
        staged.write_bytes(data)
    return path
