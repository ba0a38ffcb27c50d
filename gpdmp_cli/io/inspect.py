"""What a gpdmp HDF5 file holds (``gpdmp inspect``): its kind, root attributes (long texts
counted, not printed), the replay's metrics, and every group and dataset with its shape."""

from __future__ import annotations

import json
from pathlib import Path

import h5py

from gpdmp_cli.io.h5util import open_gpdmp_h5
from gpdmp_cli.io.replay_file import set_problems

_SKIP_ATTRS = {"config", "metrics", "run_outputs"}


def describe(path: Path) -> list[str]:
    """Lines describing a gpdmp HDF5 file: root attributes, then every group and dataset."""
    lines: list[str] = []
    with open_gpdmp_h5(path) as f:
        lines.append(f"{path}: {f.attrs['format']} (schema {f.attrs['schema_version']})")
        for key, val in f.attrs.items():
            if key in ("format", "schema_version"):
                continue
            if key in _SKIP_ATTRS:
                text = val.decode() if isinstance(val, bytes) else str(val)
                lines.append(f"  @{key}: {len(text.splitlines())} lines")
                continue
            lines.append(f"  @{key}: {val}")
        if "run_outputs" in f.attrs:
            problems = set_problems(path)
            listed = json.loads(f.attrs["run_outputs"])
            lines.append(
                f"  run outputs: MIXED SET: {'; '.join(problems)}"
                if problems
                else f"  run outputs: {len(listed)} other file(s), all of this run"
            )
        if "metrics" in f.attrs:
            m = json.loads(f.attrs["metrics"])
            lines.append(f"  metrics: formation_error_max={m.get('formation_error_max')}")
            for name, am in m.get("agents", {}).items():
                lines.append(
                    "    "
                    + name
                    + ": "
                    + ", ".join(f"{k}={v:.4g}" for k, v in am.items() if v is not None)
                )

        if "agents" in f:
            for name, ag in f["agents"].items():
                for k in sorted(ag.get("diagnostics", {}), key=int):
                    a = ag[f"diagnostics/{k}"].attrs
                    lines.append(f"  diagnostic {name}: {a['code']}: {a['message']}; {a['fix']}")

        def visit(name: str, obj: object) -> None:
            depth = name.count("/")
            if isinstance(obj, h5py.Dataset):
                lines.append(f"  {'  ' * depth}{name.split('/')[-1]}  {obj.dtype} {obj.shape}")
            elif isinstance(obj, h5py.Group):
                attrs = {k: v for k, v in obj.attrs.items() if k != "notes"}
                extra = "  " + ", ".join(f"{k}={v}" for k, v in attrs.items()) if attrs else ""
                lines.append(f"  {'  ' * depth}{name.split('/')[-1]}/{extra}")

        f.visititems(visit)
    return lines
