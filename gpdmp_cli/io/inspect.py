"""What a gpdmp HDF5 file holds (``gpdmp inspect``): its kind, root attributes (long texts
counted, not printed), the replay's metrics, how far the smoother moved each demonstration's
positions, which agents carry an orientation, and every group and dataset with its shape."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import h5py
import numpy as np

from gpdmp_cli.io.hdf5.files import open_gpdmp_h5
from gpdmp_cli.io.run_ids import set_problems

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
                    + ", ".join(
                        f"{k}={v:.4g}" if isinstance(v, int | float) else f"{k}={v}"
                        for k, v in am.items()
                        if v is not None
                    )
                )

        if "agents" in f:
            for name, ag in f["agents"].items():
                for k in sorted(ag.get("diagnostics", {}), key=int):
                    a = ag[f"diagnostics/{k}"].attrs
                    lines.append(f"  diagnostic {name}: {a['code']}: {a['message']}; {a['fix']}")

        lines.extend(smoothing_lines(f))
        lines.extend(orientation_lines(f))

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


def _robot_agents(f: h5py.File) -> set[str]:
    """The agents with a robot (positions in metres): a model's /agents/<name>/robot groups,
    else the [[agent]] tables of the config text a demos file carries."""
    agents = f.get("agents")
    names = (
        {n for n, g in agents.items() if "robot" in g} if isinstance(agents, h5py.Group) else set()
    )
    text = f.attrs.get("config", "")
    try:
        cfg = tomllib.loads(text.decode() if isinstance(text, bytes) else str(text))
    except tomllib.TOMLDecodeError:
        return names  # the unit is a label: an unreadable config is no reason to fail
    tables = cfg.get("agent", [])
    return names | {str(a["name"]) for a in tables if isinstance(a, dict) and a.get("robot")}


def smoothing_lines(f: h5py.File) -> list[str]:
    """How far the smoother moved the positions that train from those recorded, per agent and
    demonstration: RMS and max over samples of |x - x_recorded| (the Euclidean norm over the
    n dimensions) [m for robot agents, else the recording's unit]. Demonstrations are
    /agents/<name>/demo_<k> (demos.h5) or /agents/<name>/demos/demo_<k> (model.h5); [] for
    other files."""
    agents = f.get("agents")
    if not isinstance(agents, h5py.Group):
        return []
    robots = _robot_agents(f)
    rows: list[str] = []
    missing = 0
    for name, ag in agents.items():
        holder = ag.get("demos", ag)
        if not isinstance(holder, h5py.Group):
            continue
        keys = sorted((k for k in holder if k.startswith("demo_")), key=lambda k: int(k[5:]))
        unit = "m" if name in robots else "unit"
        for k in keys:
            g = holder[k]
            if "x" not in g or "x_recorded" not in g:
                missing += 1
                continue
            dist = np.linalg.norm(np.asarray(g["x"][()]) - np.asarray(g["x_recorded"][()]), axis=1)
            rms, worst = float(np.sqrt(np.mean(dist**2))), float(np.max(dist))
            rows.append(f"    {name} {k}: RMS {rms:.3g} {unit}, max {worst:.3g} {unit}")
    out = (
        ["  smoothing |x - x_recorded| (trained minus recorded positions):", *rows] if rows else []
    )
    if missing:
        out.append(
            f"  smoothing: {missing} demonstration(s) without x_recorded (written before gpdmp "
            "kept the recorded positions; re-create the file with gpdmp record to see it)"
        )
    return out


def orientation_lines(f: h5py.File) -> list[str]:
    """One line: which agents' demonstrations carry the tool's orientation (a ``quat``
    dataset in every demonstration), which are position-only; [] for files without
    demonstrations. Demonstrations are found as in :func:`smoothing_lines`."""
    agents = f.get("agents")
    if not isinstance(agents, h5py.Group):
        return []
    counts: dict[str, tuple[int, int]] = {}
    for name, ag in agents.items():
        holder = ag.get("demos", ag)
        if not isinstance(holder, h5py.Group):
            continue
        keys = [k for k in holder if k.startswith("demo_")]
        if keys:
            counts[name] = (sum("quat" in holder[k] for k in keys), len(keys))
    if not counts:
        return _replay_orientation_line(agents)
    parts = []
    for name, (with_quat, n) in counts.items():
        if "orientation" in agents[name]:  # a model that learnt it
            parts.append(f"{name} learnt (3 rotation coordinates)")
        elif with_quat == n:
            parts.append(f"{name} yes")
        elif with_quat == 0:
            parts.append(f"{name} no (position only)")
        else:
            parts.append(f"{name} in {with_quat} of {n} demonstrations")
    return [f"  orientation (quat, w x y z): {', '.join(parts)}"]


def _replay_orientation_line(agents: h5py.Group) -> list[str]:
    """A replay file's line: which agents were reproduced with an orientation (``quat``) and,
    with a robot, reached one (``quat_tool``, FK of q); [] for a file without replayed agents."""
    parts = []
    for name, ag in agents.items():
        if not isinstance(ag, h5py.Group) or "x" not in ag:
            continue
        if "quat" not in ag:
            parts.append(f"{name} no (position only)")
        else:
            parts.append(f"{name} reproduced" + (" and reached (quat_tool)" if "quat_tool" in ag
                                                 else ""))  # fmt: skip
    return [f"  orientation (quat, w x y z): {', '.join(parts)}"] if parts else []
