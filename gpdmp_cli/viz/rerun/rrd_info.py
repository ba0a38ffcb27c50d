"""What a Rerun recording (.rrd) written by gpdmp holds, for ``gpdmp inspect``: its size, the
entities by kind, the span of its time line, and how to open it. Reads the file with Rerun's
own reader (``rerun.chunk.RrdReader``); nothing is written."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gpdmp_cli.errors import ModelFileError
from gpdmp_cli.viz.rerun.sinks import viewer_executable

#: The entity roots of gpdmp's scene (``viz.rerun.stream``), in the order they are listed.
ROOTS = ("arms and agents", "object", "signals", "other")


def _kind(entity: str, agents: set[str]) -> str:
    top = entity.strip("/").split("/")[0]
    if top in agents:
        return "arms and agents"
    if top in ("object", "signals"):
        return top
    return "other"


def describe_rrd(path: Path) -> list[str]:
    """Lines describing the .rrd at ``path``; a ModelFileError (one line) if it is not one."""
    from rerun.chunk import RrdReader

    if not path.is_file():
        raise ModelFileError(f"{path}: no such file")
    try:
        chunks = list(RrdReader(str(path)).stream().to_chunks())
    except Exception as exc:  # Rerun's reader raises its own kinds; any is "not readable"
        raise ModelFileError(
            f"{path} is not a Rerun recording (.rrd) this rerun-sdk can read, or it is "
            f"truncated ({type(exc).__name__}); write it again with gpdmp replay"
        ) from None
    # "/" and "/__properties" are Rerun's own (the recording's properties)
    entities = sorted({c.entity_path for c in chunks} - {"/"})
    entities = [e for e in entities if not e.startswith("/__")]
    seconds = []
    for c in chunks:
        if c.is_static:
            continue
        batch = c.to_record_batch()
        if "time" in batch.schema.names:
            seconds.append(batch["time"].to_numpy() / np.timedelta64(1, "s"))
    tops = {e.strip("/").split("/")[0] for e in entities}
    agents = {t for t in tops if t not in ("object", "signals", "__properties")}
    agents = {a for a in agents if any(e.startswith(f"/{a}/") for e in entities)}
    by_kind: dict[str, list[str]] = {k: [] for k in ROOTS}
    for e in entities:
        by_kind[_kind(e, agents)].append(e)
    lines = [
        f"{path}: Rerun recording, {path.stat().st_size / 1e6:.2f} MB, {len(chunks)} chunks, "
        f"{len(entities)} entities"
    ]
    if agents:
        lines.append(f"  agents: {', '.join(sorted(agents))}")
    for kind in ROOTS:
        if by_kind[kind]:
            shown = ", ".join(by_kind[kind][:6]) + (" ..." if len(by_kind[kind]) > 6 else "")
            lines.append(f"  {kind}: {len(by_kind[kind])} ({shown})")
    if seconds:
        t = np.concatenate(seconds)
        lines.append(f"  time line 'time': {float(t.min()):.4g} .. {float(t.max()):.4g} s")
    viewer = viewer_executable()
    how = f"{viewer} {path}" if viewer else "install rerun-sdk, then: rerun " + str(path)
    lines.append(f"  open it: gpdmp view {path}   (runs: {how})")
    return lines
