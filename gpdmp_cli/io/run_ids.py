"""Which run wrote an output: run ids, file digests and the check of a run's set of outputs.

Every output of one gpdmp run carries the run's id (``io.atomic.OutputRun.run_id``): HDF5 as
the root attribute ``run_id``, JSON as the key "run_id", an .rrd as its recording id, a ROS 2
bag folder as the custom data ``gpdmp.run_id`` of its metadata.yaml. Files that cannot carry
one (CSV) are named by their SHA-256. replay.h5 lists its co-outputs (``run_outputs``), and
``mixed_set`` says what is wrong with such a list: the only trace that a SIGKILL between two
renames can leave (``io.atomic``).
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import h5py

from gpdmp_cli.io.atomic import BAG_METADATA


def run_id_of(path: str | Path, suffix: str | None = None) -> str | None:
    """The run id an output carries (HDF5: root attribute, JSON: key "run_id", .rrd: its
    recording id, a ROS 2 bag folder: custom data ``gpdmp.run_id`` of its metadata), its kind
    from ``suffix`` (default: the path's); None if it has none or cannot be read."""
    p = Path(path)
    kind = suffix or p.suffix
    try:
        if p.is_dir():
            text = (p / BAG_METADATA).read_text(encoding="utf-8")
            found = re.search(r"^\s*gpdmp\.run_id:\s*'?([0-9a-f]+)'?\s*$", text, re.MULTILINE)
            return found.group(1) if found else None
        if kind in (".h5", ".hdf5"):
            with h5py.File(p, "r") as f:
                v = f.attrs.get("run_id")
                return v.decode() if isinstance(v, bytes) else (str(v) if v is not None else None)
        if kind == ".json":
            v = json.loads(p.read_text(encoding="utf-8")).get("run_id")
            return str(v) if v is not None else None
        if kind == ".rrd":
            from rerun.chunk import RrdReader

            ids = {r.recording_id for r in RrdReader(str(p)).recordings()}
            return ids.pop() if len(ids) == 1 else None
    except (OSError, ValueError, AttributeError, RuntimeError, json.JSONDecodeError):
        return None
    return None


def file_sha256(path: str | Path) -> str:
    """ "sha256:<hex>" of a file's bytes (for outputs that cannot carry a run id: CSV)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return "sha256:" + h.hexdigest()


def mixed_set(manifest: Sequence[Mapping[str, str]], run_id: str, base: Path) -> list[str]:
    """What is wrong with a run's set of outputs: ``manifest`` lists each co-output as
    {"path" (relative to ``base``), and "run_id" or "sha256" or both (the digest checked first:
    an .rrd's id needs Rerun imported)}; each problem one phrase."""
    problems = []
    for entry in manifest:
        p = base / entry["path"]
        if not p.exists():
            problems.append(f"{p} is missing")
        elif "sha256" in entry and file_sha256(p) == entry["sha256"]:
            continue
        elif "run_id" not in entry:
            problems.append(f"{p} is not the file this run wrote")
        elif run_id_of(p) != run_id:
            problems.append(f"{p} comes from another run ({run_id_of(p) or 'no run id'})")
    return problems


def _text(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def set_problems(path: str | Path) -> list[str]:
    """What is wrong with the set of files the run that wrote replay ``path`` published (one
    phrase each; empty: consistent, or a file written before run ids). Here beside
    ``mixed_set`` rather than in ``io.replay_file`` so that ``gpdmp inspect`` reads it without
    importing the model and replay code (numba, scipy)."""
    try:
        with h5py.File(path, "r") as f:
            run_id = f.attrs.get("run_id")
            listed = f.attrs.get("run_outputs")
            if run_id is None or listed is None:
                return []
            manifest = json.loads(_text(listed))
    except (OSError, ValueError):
        return []
    return mixed_set(manifest, _text(run_id), Path(path).resolve().parent)
