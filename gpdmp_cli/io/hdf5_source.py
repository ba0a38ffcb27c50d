"""HDF5 recordings with named datasets (``format = "hdf5"``).

The agent's ``datasets`` table maps roles to dataset paths in the file::

    datasets = { t = "/log/time", q = "/log/q_measured", tau_ext = "/log/tau_ext" }

- ``t`` (T,) time [s];
- ``q`` (T, nq) joint angles [rad] in the robot's joint order (needs ``robot``), or ``x``
  (T, n) Cartesian tool positions [m], n in 1..3 (or (T,) for n = 1);
- optionally ``tau_ext`` (T, nq) external joint torques [N m] (with ``q``), or ``force``
  (T, k) external tool force [N], k in 1..3, world frame;
- optionally ``quat`` (T, 4) (with ``x``): the tool's orientation in the world frame, unit
  quaternions with the columns (w, x, y, z), any sign (normalised on reading, made
  sign-continuous: ``core.demos.quaternion``). With ``q`` the orientation comes from the
  forward kinematics (a ``quat`` role beside ``q`` is refused, a root ``/quat`` ignored).

A role left out of ``datasets`` is looked up as the dataset of the same name at the file's
root (``/t``, ``/q`` or ``/x``, ``/tau_ext`` or ``/force``, ``/quat``), so a file written with those
names needs no table. Repeated and out-of-order stamps are repaired.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gpdmp_cli.core.demos.quaternion import MIN_NORM, normalised, sign_continuous
from gpdmp_cli.errors import RecordingError
from gpdmp_cli.io.raw import (
    RawRecording,
    from_joint_angles,
    repaired_stream,
    require_robot,
    tool_quaternions,
)

if TYPE_CHECKING:  # annotations only
    from gpdmp_cli.io.raw import SourceSettings
    from gpdmp_cli.robot.models import RobotModel


def _dataset(f: Any, p: Path, role: str, where: str) -> np.ndarray:
    import h5py

    item = f.get(where)
    if not isinstance(item, h5py.Dataset):
        what = "a group, not a dataset" if isinstance(item, h5py.Group) else "missing"
        names: list[str] = []
        f.visit(lambda n: names.append(n) if isinstance(f[n], h5py.Dataset) else None)
        raise RecordingError(
            f"{p}: the {role} dataset {where!r} is {what}; the file's datasets are "
            f'{names[:12]}; set datasets = {{ {role} = "..." }} in the [[agent]] table'
        )
    if item.dtype.kind not in "fiu":
        raise RecordingError(f"{p}: dataset {where!r} ({role}) holds {item.dtype}, not numbers")
    a = np.asarray(item[()], dtype=np.float64)
    if not np.all(np.isfinite(a)):
        raise RecordingError(
            f"{p}: dataset {where!r} ({role}) has NaN or infinite values; remove or fill the "
            "missing samples"
        )
    return a


def _matrix(a: np.ndarray, p: Path, role: str, T: int, widths: range | int) -> np.ndarray:
    """(T,) or (T, w) -> (T, w), checking w."""
    if a.ndim == 1:
        a = a[:, None]
    ok = range(widths, widths + 1) if isinstance(widths, int) else widths
    if a.ndim != 2 or a.shape[0] != T or a.shape[1] not in ok:
        want = f"({T}, {widths})" if isinstance(widths, int) else f"({T}, {ok.start}..{ok[-1]})"
        hint = " (transposed?)" if a.ndim == 2 and a.shape[1] == T else ""
        raise RecordingError(f"{p}: dataset {role} has shape {a.shape}, expected {want}{hint}")
    return np.ascontiguousarray(a)


def _roles(f: Any, p: Path, roles: dict[str, str]) -> tuple[str, str]:
    """(position role "q" or "x", force role "tau_ext", "force" or "") of the file."""
    import h5py

    def present(role: str) -> bool:
        return role in roles or isinstance(f.get(role), h5py.Dataset)

    for a, b in (("q", "x"), ("tau_ext", "force")):
        if a in roles and b in roles:
            raise RecordingError(f"{p}: datasets gives both {a} and {b}; give one of them")
    if "q" in roles or "x" in roles:
        pos = "q" if "q" in roles else "x"
    elif present("q") and present("x"):
        raise RecordingError(
            f'{p}: the file has both /q and /x; say which with datasets = {{ q = "/q" }} or '
            f'{{ x = "/x" }} in the [[agent]] table'
        )
    elif present("q") or present("x"):
        pos = "q" if present("q") else "x"
    else:
        raise RecordingError(
            f'{p}: no positions: set datasets = {{ t = "...", q = "..." }} (joint angles) or '
            f'{{ t = "...", x = "..." }} (Cartesian) in the [[agent]] table'
        )
    if "tau_ext" in roles and pos == "x":
        raise RecordingError(f"{p}: tau_ext (external joint torques) needs joint angles q too")
    if "tau_ext" in roles or "force" in roles:
        frc = "tau_ext" if "tau_ext" in roles else "force"
    elif pos == "q" and present("tau_ext"):
        frc = "tau_ext"
    else:
        frc = "force" if present("force") else ""
    return pos, frc


def _quat_dataset(f: Any, p: Path, roles: dict[str, str], pos_role: str) -> np.ndarray | None:
    """The quat dataset (T, 4) as stored, or None: none configured nor at the root, or
    joint angles (whose forward kinematics give the orientation)."""
    import h5py

    if pos_role == "q":
        if "quat" in roles:
            raise RecordingError(
                f"{p}: datasets gives quat beside joint angles q; the orientation comes from the "
                "forward kinematics of q: remove quat from datasets (or give x instead of q)"
            )
        return None
    if "quat" not in roles and not isinstance(f.get("quat"), h5py.Dataset):
        return None
    return _dataset(f, p, "quat", roles.get("quat", "quat"))


def _unit_quaternions(quat: np.ndarray, p: Path, where: str) -> np.ndarray:
    """(T, 4) finite quaternions as stored -> unit; a zero one names its row."""
    norm = np.linalg.norm(quat, axis=1)
    if np.any(norm < MIN_NORM):
        k = int(np.flatnonzero(norm < MIN_NORM)[0])
        raise RecordingError(
            f"{p}: dataset {where!r} (quat), row {k} (0-based): a zero quaternion (norm "
            f"{norm[k]:.3g} < {MIN_NORM:g}); give a unit quaternion (w, x, y, z) in every row"
        )
    return normalised(quat, f"{p}: dataset {where!r}")


def read_hdf5(
    path: str | Path, agent: SourceSettings, robot: RobotModel | None, *, detected: bool = False
) -> RawRecording:
    """Read one HDF5 recording (the module docstring) -> :class:`RawRecording`: t (T,) [s],
    x (T, n) (tool positions [m, world] from q, or the file's x), force (T, k) [N] or None.
    A file that points outside itself (links, external or virtual data) or declares more than
    a recording holds is refused before any data is read (``io.hdf5.guard``)."""
    import h5py

    from gpdmp_cli.io.hdf5.guard import check_contained

    p = Path(path)
    if not p.is_file():
        raise RecordingError(f"recording file {p} does not exist")
    roles = dict(agent.datasets)
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        raise RecordingError(f"{p}: not an HDF5 file, or damaged: {exc}") from None
    try:
        with f:
            check_contained(f, p, RecordingError, "give a recording whose data lies in the file")
            pos_role, force_role = _roles(f, p, roles)
            t = _dataset(f, p, "t", roles.get("t", "t")).reshape(-1)
            pos = _dataset(f, p, pos_role, roles.get(pos_role, pos_role))
            extra = None
            if force_role:
                extra = _dataset(f, p, force_role, roles.get(force_role, force_role))
            quat = _quat_dataset(f, p, roles, pos_role)
    except RecordingError:
        raise
    except (OSError, KeyError, ValueError, TypeError, RuntimeError) as exc:
        raise RecordingError(f"{p}: cannot read the HDF5 datasets: {exc}") from None
    joints = pos_role == "q"
    T = t.shape[0]
    if T < 2:
        raise RecordingError(f"{p}: {T} sample(s) in t; a recording needs at least 2")
    keep, stream = repaired_stream(t, "samples", str(p))
    t = t[keep]
    force: np.ndarray | None = None
    source = ""
    q = None
    if quat is not None:
        where = roles.get("quat", "quat")
        quat = sign_continuous(_unit_quaternions(_matrix(quat, p, "quat", T, 4), p, where)[keep])
    if joints:
        rob = require_robot(robot, p, "hdf5")
        q = _matrix(pos, p, "q", T, rob.nq)[keep]
        tau = None
        if force_role == "tau_ext" and extra is not None:
            tau = _matrix(extra, p, "tau_ext", T, rob.nq)[keep]
            source = f"external joint torques tau_ext through the Jacobian of {rob.name}"
        x, force = from_joint_angles(rob, q, p, [f"q[:, {j}]" for j in range(rob.nq)], tau)
        quat = tool_quaternions(rob, q)
    else:
        x = _matrix(pos, p, "x", T, range(1, 4))[keep]
    if force_role == "force" and extra is not None:
        force = _matrix(extra, p, "force", T, range(1, 4))[keep]
        source = "dataset force"
    return RawRecording(
        t=t,
        x=x,
        force=force,
        path=p,
        format="hdf5",
        streams=(stream,),
        detected=detected,
        force_source=source,
        q=q,
        quat=quat,
    )
