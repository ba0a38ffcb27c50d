"""The demonstration file ``demos.h5``: what ``gpdmp record`` writes and ``gpdmp train`` reads.

Layout (HDF5; T samples, n position dimensions, m force components)::

    /                         attrs:
        format                  "gpdmp-demos"
        schema_version          "1.0" (readers check the major version)
        config                  the TOML text of the config file
        config_dir              that file's folder; relative paths in ``config`` start there
        gpdmp_version           the gpdmp that wrote the file
        created                 ISO 8601 time, UTC
        agent_order             agent names, in the config's order
        record_rate             [Hz] resampling rate used, NaN if not resampled
        record_smooth_window    [s] moving-average width used
        record_force_threshold  [N] force threshold used (record_* include CLI overrides)
    /agents/<name>/           attrs: n_dims (n, the same for every agent), n_demos
        demo_<k>/             k = 0, 1, ... in the order of the agent's recordings; attrs:
                                source (the recording's path), rate [Hz] (mean rate of t),
                                n_samples (T), n_training (number of True in mask)
            t       (T,)   float64  time [s], from 0, strictly increasing
            x       (T, n) float64  position [m or the recording's unit], resampled, smoothed
                                    (what trains)
            x_recorded (T, n) float64  the same samples' positions as recorded [unit]: after
                                    the forward kinematics of a joint-space log and the
                                    resampling, before any smoothing (absent in files written
                                    before gpdmp kept them: read as None)
            xd      (T, n) float64  velocity [unit/s]
            xdd     (T, n) float64  acceleration [unit/s^2]
            mask    (T,)   bool     True for training samples (force norm above threshold)
            force   (T, m) float64  external force [N], resampled; absent without force columns
            noise_std, smoothing_residual, time_scale  (n,) float64  the recording's fitted
                    noise std [unit], RMS of smoothed minus recorded positions [unit] and the
                    smoother's time scale [s] (absent when not computed)
            deriv_std (T, n, 3) float64  posterior std of x, xd, xdd of derivative "auto"
            quat    (T, 4) float64  the tool's orientation that trains: unit quaternions
                                    (w, x, y, z) of the tool frame in the world frame,
                                    sign-continuous, resampled with x (for now unsmoothed);
                                    absent for a recording without orientation (read: None)
            quat_recorded (T, 4) float64  the orientation as recorded (forward kinematics of a
                                    joint-space log, or the file's normalised quaternions),
                                    sign-continuous and resampled, before any smoothing
    digest (root attr)        "sha256:<hex>" of everything else (``io.hdf5.files.content_digest``),
                              checked on read; absent in files written before it (read with a
                              warning)
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

import h5py
import numpy as np

from gpdmp_cli._version import __version__
from gpdmp_cli.core.demos.demo import Demonstration
from gpdmp_cli.core.demos.preprocess import mean_rate
from gpdmp_cli.errors import GpdmpError, ModelFileError
from gpdmp_cli.io.atomic import atomic_h5
from gpdmp_cli.io.hdf5.files import check_digest, open_gpdmp_h5, store_digest

FORMAT = "gpdmp-demos"
#: How to replace a damaged demos file (the end of its error messages).
REMEDY = "re-create it with gpdmp record"
_DEMO = re.compile(r"demo_(\d+)")


@dataclass(frozen=True, eq=False)
class DemoFile:
    """The contents of a demos.h5 file.

    demos: agent name -> its demonstrations, in the file's agent order and recording order.
    config_text: the TOML text of the config used by ``gpdmp record``.
    config_dir: the folder of that config file ("" if unknown).
    attrs: every root attribute, as Python values.
    """

    demos: dict[str, list[Demonstration]]
    config_text: str
    config_dir: str
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def agent_names(self) -> tuple[str, ...]:
        return tuple(self.demos)


class _RecordSettings(Protocol):
    @property
    def rate(self) -> float | None: ...
    @property
    def smooth_window(self) -> float: ...
    @property
    def force_threshold(self) -> float: ...


class DemosProvenance(Protocol):
    """What a demos file records of the config it was made with (a ``config.Config`` has it):
    the TOML text, the file's path (None: not from a file) and the [record] settings."""

    @property
    def text(self) -> str: ...
    @property
    def path(self) -> Path | None: ...
    @property
    def record(self) -> _RecordSettings: ...


def write_demos(
    path: str | Path, demos: Mapping[str, Sequence[Demonstration]], config: DemosProvenance
) -> None:
    """Write ``demos`` (agent name -> demonstrations, in agent order) to ``path`` atomically.

    An existing file is replaced only once the new one is complete. ``config`` provides the
    provenance attributes (its ``text``, ``path`` and ``record`` settings). Raises ValueError
    for an agent without demonstrations or with position dimensions that differ between
    demonstrations or agents (``gpdmp record`` reports those to the user before).
    """
    dims = {name: {d.n_dims for d in ds} for name, ds in demos.items()}
    for name, ds in demos.items():
        if not ds:
            raise ValueError(f"agent {name!r} has no demonstrations")
        if len(dims[name]) != 1:
            raise ValueError(f"agent {name!r}: demonstrations with different dims {dims[name]}")
    if not demos:
        raise ValueError("no agents to write")
    if len(set().union(*dims.values())) != 1:
        raise ValueError(f"agents with different position dims: {dims}")
    rate = config.record.rate
    with atomic_h5(path, FORMAT) as f:
        f.attrs["config"] = config.text
        f.attrs["config_dir"] = str(config.path.parent) if config.path is not None else ""
        f.attrs["gpdmp_version"] = __version__
        f.attrs["created"] = datetime.now(UTC).isoformat(timespec="seconds")
        f.attrs["agent_order"] = np.array(list(demos), dtype=h5py.string_dtype())
        f.attrs["record_rate"] = math.nan if rate is None else float(rate)
        f.attrs["record_smooth_window"] = float(config.record.smooth_window)
        f.attrs["record_force_threshold"] = float(config.record.force_threshold)
        agents = f.create_group("agents")
        for name, ds in demos.items():
            g = agents.create_group(name)
            g.attrs["n_dims"] = ds[0].n_dims
            g.attrs["n_demos"] = len(ds)
            for k, d in enumerate(ds):
                h = g.create_group(f"demo_{k}")
                h.create_dataset("t", data=np.asarray(d.t, dtype=np.float64))
                for key in ("x", "xd", "xdd"):
                    h.create_dataset(key, data=np.asarray(getattr(d, key), dtype=np.float64))
                h.create_dataset("mask", data=np.asarray(d.mask, dtype=np.bool_))
                if d.force is not None:
                    h.create_dataset("force", data=np.asarray(d.force, dtype=np.float64))
                put_quality(h, d)
                h.attrs["source"] = d.source
                h.attrs["rate"] = mean_rate(d.t)
                h.attrs["n_samples"] = int(d.t.shape[0])
                h.attrs["n_training"] = int(np.count_nonzero(d.mask))
        store_digest(f)  # last: it covers everything written above


#: What a demonstration says of its recording (optional datasets): its quality, and the
#: positions as recorded beside the smoothed ones that train.
QUALITY = ("noise_std", "smoothing_residual", "time_scale", "deriv_std", "x_recorded")
#: The tool's orientation (optional datasets): what trains and what was recorded.
ORIENTATION = ("quat", "quat_recorded")
#: Every optional dataset of a demonstration (model.h5 stores them too).
OPTIONAL = (*QUALITY, *ORIENTATION)


def put_quality(h: h5py.Group, d: Demonstration) -> None:
    """Store the demonstration's OPTIONAL fields (quality, orientation) that it has."""
    for key in OPTIONAL:
        value = getattr(d, key)
        if value is not None:
            h.create_dataset(key, data=np.asarray(value, dtype=np.float64))


def get_quality(g: h5py.Group) -> dict[str, np.ndarray]:
    """The OPTIONAL fields stored in ``g`` (absent ones left out)."""
    return {k: np.asarray(g[k][()], dtype=np.float64) for k in OPTIONAL if k in g}


def _py(value: Any) -> Any:
    """An HDF5 attribute value as a plain Python value."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return [_py(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _read_demo(p: Path, g: Any, where: str) -> Demonstration:
    if not isinstance(g, h5py.Group):
        raise ModelFileError(f"{p}: {where} is not a group; re-create the file with gpdmp record")

    def array(key: str) -> np.ndarray:
        item = g.get(key)
        if not isinstance(item, h5py.Dataset):
            raise ModelFileError(
                f"{p}: {where} has no dataset {key!r}; re-create it with gpdmp record"
            )
        return np.asarray(item[()])

    force = array("force") if "force" in g else None
    mask = array("mask")
    try:
        return Demonstration(
            t=array("t").astype(np.float64),
            x=array("x").astype(np.float64),
            xd=array("xd").astype(np.float64),
            xdd=array("xdd").astype(np.float64),
            mask=mask.astype(np.bool_) if mask.dtype.kind in "bui" else mask,
            force=None if force is None else force.astype(np.float64),
            source=str(_py(g.attrs.get("source", where))),
            **get_quality(g),
        )
    except GpdmpError as exc:
        if isinstance(exc, ModelFileError):
            raise
        raise ModelFileError(f"{p}: {where} is damaged: {exc}") from None


def read_demos(path: str | Path) -> DemoFile:
    """Read a demos.h5 file written by :func:`write_demos`.

    Raises ModelFileError if the file is missing, not a gpdmp-demos file, of another major
    schema version, lacks a group or dataset of the layout, or its content digest does not
    match; warns (GpdmpWarning) if it has none (written before gpdmp stored them).
    """
    p = Path(path)
    with open_gpdmp_h5(p, FORMAT) as f:
        try:
            attrs = {k: _py(v) for k, v in f.attrs.items()}
            order = attrs.get("agent_order")
            if isinstance(order, str):
                order = [order]
            if not isinstance(order, list) or not order:
                raise ModelFileError(
                    f"{p} has no agent_order attribute; it is damaged: re-create it with "
                    "gpdmp record"
                )
            agents = f.get("agents")
            if not isinstance(agents, h5py.Group):
                raise ModelFileError(f"{p} has no /agents group; re-create it with gpdmp record")
            demos: dict[str, list[Demonstration]] = {}
            for name in order:
                g = agents.get(str(name))
                if not isinstance(g, h5py.Group):
                    raise ModelFileError(
                        f"{p} has no group /agents/{name}; re-create it with gpdmp record"
                    )
                keys = sorted(
                    (int(m.group(1)), k) for k in g if (m := _DEMO.fullmatch(k)) is not None
                )
                if not keys:
                    raise ModelFileError(f"{p}: /agents/{name} holds no demo_<k> group")
                n_demos = g.attrs.get("n_demos")
                if n_demos is not None and int(n_demos) != len(keys):
                    raise ModelFileError(
                        f"{p}: /agents/{name} says n_demos = {int(n_demos)} but holds {len(keys)}"
                    )
                demos[str(name)] = [_read_demo(p, g[k], f"/agents/{name}/{k}") for _, k in keys]
            check_digest(f, p, REMEDY)
        except ModelFileError:
            raise
        except (KeyError, OSError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{p} cannot be read as a demos file: {exc}") from None
    return DemoFile(
        demos=demos,
        config_text=str(attrs.get("config", "")),
        config_dir=str(attrs.get("config_dir", "")),
        attrs=attrs,
    )
