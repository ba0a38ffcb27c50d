"""Which existing folder a ROS 2 bag output (``replay --export BAG``) may replace: only one that
holds nothing but a bag gpdmp wrote, recognised by its content, never by its name alone.

A folder is such a bag when
  1. its ``metadata.yaml`` (at most ``MAX_METADATA_BYTES``) parses as rosbag2 metadata: a
     mapping ``rosbag2_bagfile_information`` whose ``relative_file_paths`` lists plain file
     names (no folder part) and whose ``custom_data`` has ``gpdmp.run_id`` (``ros2_export``
     writes it);
  2. the folder holds exactly ``metadata.yaml`` and those storage files, each a regular file
     (no symlink, no subfolder, nothing else).

Anything else in it (the user's notes, a model, a subfolder) means it is not only a previous
export, and replacing it would destroy that: the output is refused (``io.atomic``).
"""

from __future__ import annotations

import os
import stat
from pathlib import Path
from typing import Any

#: The file a ROS 2 bag folder holds (rosbag2's name).
BAG_METADATA = "metadata.yaml"
#: A gpdmp bag's metadata.yaml is ~1 kB per topic; anything larger is not one of ours.
MAX_METADATA_BYTES = 1 << 20


def _metadata(folder: Path) -> tuple[dict[str, Any] | None, str]:
    """(the rosbag2_bagfile_information mapping, "") or (None, why not)."""
    meta = folder / BAG_METADATA
    try:
        st = os.lstat(meta)
    except OSError:
        return None, f"no {BAG_METADATA}"
    if not stat.S_ISREG(st.st_mode):
        return None, f"{BAG_METADATA} is not a regular file"
    if st.st_size > MAX_METADATA_BYTES:
        return None, f"{BAG_METADATA} is {st.st_size} bytes, more than a bag's metadata"
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError

    try:
        doc = YAML(typ="safe", pure=True).load(meta.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, YAMLError, ValueError):
        return None, f"{BAG_METADATA} is not rosbag2 metadata"
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        return None, f"{BAG_METADATA} is not rosbag2 metadata"
    return info, ""


def previous_bag_problem(folder: str | Path) -> str | None:
    """None if ``folder`` holds nothing but a ROS 2 bag that gpdmp wrote (the module text);
    otherwise why not, as a phrase ("it also holds notes.txt, sub")."""
    folder = Path(folder)
    info, why = _metadata(folder)
    if info is None:
        return why
    files = info.get("relative_file_paths")
    if (
        not isinstance(files, list)
        or not files
        or not all(
            isinstance(f, str) and f and f == os.path.basename(f) and f not in (".", "..")
            for f in files
        )
    ):
        return f"{BAG_METADATA} names no storage files of its own folder"
    custom = info.get("custom_data")
    if not isinstance(custom, dict) or "gpdmp.run_id" not in custom:
        return "it is not a bag that gpdmp wrote (no gpdmp.run_id in its metadata)"
    expected = {BAG_METADATA, *files}
    present = set(os.listdir(folder))
    extra = sorted(present - expected)
    if extra:
        shown = ", ".join(extra[:5]) + (f" and {len(extra) - 5} more" if len(extra) > 5 else "")
        return f"it also holds {shown}"
    missing = sorted(expected - present)
    if missing:
        return f"its storage file {missing[0]} is missing"
    for name in files:
        if not stat.S_ISREG(os.lstat(folder / name).st_mode):
            return f"{name} is not a regular file"
    return None
