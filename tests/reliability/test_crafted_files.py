"""Issue 24, items 2, 5, 6, 10: crafted model, demos and recording files. A file that points
outside itself (external raw storage, an external or soft link, a virtual dataset), declares
more values than any gpdmp file holds, or stores settings no config may hold (agent names,
[ik]) is refused in one line before any of its data is read; nothing outside the inputs is
read and nothing hangs (a FIFO as external storage)."""

from __future__ import annotations

import json
import os
import shutil
import signal
from collections.abc import Callable, Iterator
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner, Result

from gpdmp_cli.cli.app import app
from gpdmp_cli.errors import ModelFileError, RecordingError
from gpdmp_cli.io.hdf5.files import store_digest

Edit = Callable[[h5py.File, Path], None]


def run(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture(autouse=True)
def no_hang() -> Iterator[None]:
    """A read that blocks (a FIFO) fails the test after 20 s instead of hanging the suite."""

    def timeout(signum: int, frame: object) -> None:
        raise TimeoutError("the command hung")

    old = signal.signal(signal.SIGALRM, timeout)
    signal.alarm(20)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _one_line(res: Result, match: str) -> None:
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and match in lines[0], res.stderr


def _replace(f: h5py.File, where: str, make: Callable[[h5py.Group, str], None]) -> None:
    group, _, name = where.rpartition("/")
    del f[where]
    make(f[group], name)


def _other(folder: Path) -> Path:
    other = folder / "other.h5"
    with h5py.File(other, "w") as o:
        o["x"] = np.zeros(3)
    return other


def _external_raw(f: h5py.File, d: Path) -> None:
    passwd = [("/etc/passwd", 0, 3)]
    _replace(f, "agents/arm/goal", lambda g, n: g.create_dataset(n, (3,), "u1", external=passwd))


def _external_fifo(f: h5py.File, d: Path) -> None:
    os.mkfifo(d / "fifo")
    fifo = [(str(d / "fifo"), 0, 24)]
    _replace(f, "agents/arm/goal", lambda g, n: g.create_dataset(n, (3,), "f8", external=fifo))


def _external_link(f: h5py.File, d: Path) -> None:
    other = _other(d)
    _replace(f, "agents/arm/goal", lambda g, n: g.__setitem__(n, h5py.ExternalLink(other, "/x")))


def _virtual(f: h5py.File, d: Path) -> None:
    layout = h5py.VirtualLayout(shape=(3,), dtype="f8")
    layout[:] = h5py.VirtualSource(str(_other(d)), "x", shape=(3,))
    _replace(f, "agents/arm/goal", lambda g, n: g.create_virtual_dataset(n, layout))


def _soft_link(f: h5py.File, d: Path) -> None:
    f["agents/arm/goal_kept"] = f["agents/arm/goal"][()]
    _replace(f, "agents/arm/goal",
             lambda g, n: g.__setitem__(n, h5py.SoftLink("/agents/arm/goal_kept")))  # fmt: skip


def _huge_predictor(f: h5py.File, d: Path) -> None:  # 2^33 x 3 float64: 192 GiB
    _replace(f, "agents/arm/predictor/mean",
             lambda g, n: g.create_dataset(n, (2**33, 3), "f8", chunks=(4096, 3),
                                           compression="gzip"))  # fmt: skip


def _huge_extra(f: h5py.File, d: Path) -> None:  # 2^31 values: 16 GiB for the digest
    f.create_dataset("junk", (2**31,), "f8", chunks=(1 << 16,), compression="gzip")


def _unwritten(f: h5py.File, d: Path) -> None:  # within the cap, but stored in no byte
    f.create_dataset("junk", (10**8,), "f8", chunks=(1 << 16,), compression="gzip")


CRAFTED: dict[str, tuple[Edit, str]] = {
    "external raw storage on /etc/passwd": (_external_raw, "stores its data in external files"),
    "external raw storage on a FIFO": (_external_fifo, "stores its data in external files"),
    "external link": (_external_link, "/agents/arm/goal is an external link"),
    "virtual dataset": (_virtual, "is a virtual dataset"),
    "soft link": (_soft_link, "/agents/arm/goal is a soft link"),
    "predictor of 2^33 x 3": (_huge_predictor, "declares 25769803776 values, more than"),
    "dataset of 2^31 values": (_huge_extra, "/junk declares 2147483648 values, more than"),
    "unwritten 10^8 values": (_unwritten, "declares 100000000 values (800000000 bytes) but"),
}


def _crafted(src: Path, dst: Path, edit: Edit) -> Path:
    shutil.copy(src, dst)
    with h5py.File(dst, "r+") as f:
        edit(f, dst.parent)
        if edit.__name__ == "_settings":  # a plausible edit: its digest recomputed
            store_digest(f)
    return dst


@pytest.mark.parametrize("case", list(CRAFTED))
def test_a_crafted_model_is_refused_before_reading(
    case: str, robot_model: Path, tmp_path: Path
) -> None:
    edit, match = CRAFTED[case]
    model = _crafted(robot_model, tmp_path / "model.h5", edit)
    res = run("replay", model, "--dt", "0.01", "--rerun", "none", "-o", tmp_path / "r.h5")
    _one_line(res, match)
    assert not (tmp_path / "r.h5").exists()


def test_a_crafted_demos_file_is_refused(robot_model: Path, tmp_path: Path) -> None:
    demos = robot_model.parent / "demos.h5"
    for name, (edit, match) in {
        "link": (_link_demo_t, "/agents/arm/demo_0/t is an external link"),
        "raw": (_raw_demo_t, "/agents/arm/demo_0/t stores its data in external files"),
    }.items():
        crafted = _crafted(demos, tmp_path / f"demos_{name}.h5", edit)
        _one_line(run("train", crafted, "-o", tmp_path / "m.h5"), match)
    assert not (tmp_path / "m.h5").exists()


def _link_demo_t(f: h5py.File, d: Path) -> None:
    other = _other(d)
    _replace(
        f, "agents/arm/demo_0/t", lambda g, n: g.__setitem__(n, h5py.ExternalLink(other, "/x"))
    )


def _raw_demo_t(f: h5py.File, d: Path) -> None:
    passwd = [("/etc/passwd", 0, 3)]
    _replace(
        f, "agents/arm/demo_0/t", lambda g, n: g.create_dataset(n, (3,), "u1", external=passwd)
    )


def test_a_crafted_hdf5_recording_is_refused(tmp_path: Path) -> None:
    from gpdmp_cli.config import AgentConfig
    from gpdmp_cli.io.hdf5_source import read_hdf5

    rec = tmp_path / "rec.h5"
    with h5py.File(rec, "w") as f:
        f["t"] = np.arange(10.0)
        f.create_dataset("x", (10,), "u1", external=[("/etc/passwd", 0, 10)])
    with pytest.raises(RecordingError, match="dataset /x stores its data in external files"):
        read_hdf5(rec, AgentConfig("a", format="hdf5"), None)
    with h5py.File(rec, "w") as f:
        f["t"] = h5py.ExternalLink(str(_other(tmp_path)), "/x")
        f["x"] = np.arange(10.0)
    with pytest.raises(RecordingError, match="/t is an external link"):
        read_hdf5(rec, AgentConfig("a", format="hdf5"), None)


def _stored(edit: Callable[[h5py.File], None]) -> Edit:
    def apply(f: h5py.File, d: Path) -> None:
        edit(f)

    apply.__name__ = "_settings"
    return apply


def _renamed(name: str) -> Callable[[h5py.File], None]:
    def edit(f: h5py.File) -> None:
        f["agents"].create_group("x").create_group("..") if "/" in name else None
        f.move("agents/arm", f"agents/{name}")
        f.attrs["agent_order"] = json.dumps([name])

    return edit


SETTINGS = {
    "name with /../": (_renamed("x/../arm"), "[[agent]] name 'x/../arm' may not contain ['/']"),
    "name with a newline": (_renamed("a\nb"), "[[agent]] name 'a\\nb' may not contain ['\\n']"),
    "duplicate names": (lambda f: f.attrs.__setitem__("agent_order", json.dumps(["arm", "arm"])),
                        "[[agent]] names must be unique; repeated: ['arm']"),
    "[ik] orientation": (lambda f: f["ik"].attrs.__setitem__("orientation", "sideways"),
                         '[ik] orientation must be "taught", "hold" or "free", got \'sideways\''),
    "[ik] max_iterations": (lambda f: f["ik"].attrs.__setitem__("max_iterations", 1e12),
                            "[ik] max_iterations must be a whole number in 1..10000"),
}  # fmt: skip


@pytest.mark.parametrize("case", list(SETTINGS))
def test_settings_a_config_may_not_hold_are_refused_in_a_model(
    case: str, robot_model: Path, tmp_path: Path
) -> None:
    """The digest recomputed after the edit (anyone can): the config's own rules refuse it."""
    edit, match = SETTINGS[case]
    model = _crafted(robot_model, tmp_path / "model.h5", _stored(edit))
    res = run("replay", model, "--dt", "0.01", "--rerun", "none", "-o", tmp_path / "r.h5",
              "--export", tmp_path / "j.csv")  # fmt: skip
    _one_line(res, "stores a setting that no config may hold: " + match)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.h5"]


def test_the_same_rule_refuses_the_name_in_a_config(tmp_path: Path) -> None:
    """Control: the rule the model's names meet is the config's."""
    from gpdmp_cli.config import config_from_text
    from gpdmp_cli.errors import ConfigError

    with pytest.raises(ConfigError, match=r"may not contain \['/'\]"):
        config_from_text('[[agent]]\nname = "x/../arm"\nrecording = "a.csv"\n', tmp_path)


def test_the_guard_reads_no_data(robot_model: Path, tmp_path: Path) -> None:
    """The FIFO's writer never comes: had the guard read it, this would block (no_hang)."""
    model = _crafted(robot_model, tmp_path / "model.h5", _external_fifo)
    from gpdmp_cli.io.model import read_model

    with pytest.raises(ModelFileError, match="external files"):
        read_model(model)
