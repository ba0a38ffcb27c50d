"""Issue 12, item 5 and 6: a corrupt or edited model never replays silently.

A Sim 2 model (two 1-D agents, trained in ~3 s) is edited with h5py the way the issue found
it replayed: NaN in 10 rows of a predictor's mean, goal = inf, signal_std = -1, a predictor
dataset of the wrong shape, a link of an agent to itself, and a changed value that passes
every check but the content digest. Each is refused with "<file> is corrupt or was edited:
<what, where>" by ``read_model`` and, through the CLI, by ``gpdmp replay`` and ``gpdmp plot
forcing`` (one line, exit 1, no traceback, no output file). A model without a digest (as
written before gpdmp stored them) is read with a warning; the demos file is checked alike.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner, Result

from gpdmp_cli.cli.app import app
from gpdmp_cli.errors import GpdmpWarning, ModelFileError
from gpdmp_cli.io.demos import read_demos
from gpdmp_cli.io.hdf5.files import DIGEST_ATTR, content_digest
from gpdmp_cli.io.model import read_model

REPO = Path(__file__).resolve().parents[2]
runner = CliRunner()


def run(*args: str | Path) -> Result:
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def sim2(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("integrity")
    res = run("record", REPO / "configs" / "sim2.toml", "-o", d / "demos.h5")
    assert res.exit_code == 0, res.output
    res = run("train", d / "demos.h5", "-o", d / "model.h5")
    assert res.exit_code == 0, res.output
    return {"demos": d / "demos.h5", "model": d / "model.h5"}


def _set(f: h5py.File, name: str, value: np.ndarray) -> None:
    del f[name]
    f[name] = value


def _nan_rows(f: h5py.File) -> None:
    mean = f["agents/agent1/predictor/mean"][()]
    mean[200:210] = np.nan
    f["agents/agent1/predictor/mean"][...] = mean


def _goal_inf(f: h5py.File) -> None:
    f["agents/agent2/goal"][...] = np.inf


def _signal_std(f: h5py.File) -> None:
    f["agents/agent1/gp/signal_std"][...] = -1.0


def _table_signal_std(f: h5py.File) -> None:
    f["agents/agent1/predictor/signal_std"][...] = -1.0


def _noise_std(f: h5py.File) -> None:
    f["agents/agent2/predictor/noise_std"][...] = 0.0


def _wrong_shape(f: h5py.File) -> None:
    _set(f, "agents/agent1/predictor/dstd", f["agents/agent1/predictor/dstd"][:-7])


def _wrong_rank(f: h5py.File) -> None:
    _set(f, "agents/agent2/start", f["agents/agent2/start"][()].reshape(1, 1))


def _self_link(f: h5py.File) -> None:
    f["team/links"][...] = [[1, 1]]


def _y_rows(f: h5py.File) -> None:
    _set(f, "agents/agent2/gp/Y", f["agents/agent2/gp/Y"][:-1])


def _value(f: h5py.File) -> None:  # plausible: passes every check but the digest
    mean = f["agents/agent1/predictor/mean"][()]
    mean[200] += 1e-3
    f["agents/agent1/predictor/mean"][...] = mean


EDITS: list[tuple[Callable[[h5py.File], None], str]] = [
    (_nan_rows, r"/agents/agent1/predictor/mean has NaN in 10 of \d+ rows \(expected finite"),
    (_goal_inf, r"/agents/agent2/goal = \[inf\] \(expected finite numbers\)"),
    (_signal_std, r"/agents/agent1/gp/signal_std = \[-1\] \(expected numbers > 0\)"),
    (_table_signal_std, r"/agents/agent1/predictor/signal_std = \[-1\] \(expected numbers > 0"),
    (_noise_std, r"/agents/agent2/predictor/noise_std = \[0\] \(expected numbers > 0\)"),
    (
        _wrong_shape,
        r"/agents/agent1/predictor/dstd has shape \(\d+, 1\), expected \(\d+, 1\) "
        r"like /agents/agent1/predictor/mean",
    ),
    (_wrong_rank, r"/agents/agent2/start has shape \(1, 1\), expected \(1,\)"),
    (_self_link, r"/team/links row 0 = \[1, 1\] \(expected two different agent indices in 0\.\.1"),
    (_y_rows, r"/agents/agent2/gp/Y has shape \(\d+, 1\), expected \(\d+, 1\)"),
    (
        _value,
        r"its content digest does not match \(stored sha256:[0-9a-f]{12}\.\.\., contents "
        r"sha256:[0-9a-f]{12}\.\.\.\)",
    ),
]
IDS = [edit.__name__.strip("_") for edit, _ in EDITS]


def _edited(src: Path, dst: Path, edit: Callable[[h5py.File], None], digest: bool = True) -> Path:
    shutil.copyfile(src, dst)
    with h5py.File(dst, "r+") as f:
        edit(f)
        if not digest:
            del f.attrs[DIGEST_ATTR]
    return dst


@pytest.mark.parametrize(("edit", "match"), EDITS, ids=IDS)
def test_an_edited_model_is_refused_by_name(
    sim2: dict[str, Path], tmp_path: Path, edit: Callable[[h5py.File], None], match: str
) -> None:
    bad = _edited(sim2["model"], tmp_path / "edited.h5", edit)
    with pytest.raises(ModelFileError, match=f"is corrupt or was edited: {match}") as info:
        read_model(bad)
    message = str(info.value)
    assert message.startswith(f"{bad} is corrupt or was edited: ") and "\n" not in message
    assert message.endswith("re-create it with gpdmp train")


@pytest.mark.parametrize(("edit", "match"), EDITS[:-1], ids=IDS[:-1])
def test_the_checks_do_not_need_the_digest(
    sim2: dict[str, Path], tmp_path: Path, edit: Callable[[h5py.File], None], match: str
) -> None:
    """A file of before the digest (none stored) is still checked value by value."""
    bad = _edited(sim2["model"], tmp_path / "edited.h5", edit, digest=False)
    with pytest.raises(ModelFileError, match=f"is corrupt or was edited: {match}"):
        read_model(bad)


def test_a_model_without_digest_is_read_with_a_warning(
    sim2: dict[str, Path], tmp_path: Path
) -> None:
    old = _edited(sim2["model"], tmp_path / "old.h5", lambda f: None, digest=False)
    with pytest.warns(GpdmpWarning, match=r"old\.h5 has no content digest \(written before gpdmp "
                      r"checked them\); it is read without that check"):  # fmt: skip
        team = read_model(old)
    ref = read_model(sim2["model"])
    for a, b in zip(team.agents, ref.agents, strict=True):
        np.testing.assert_array_equal(a.table.mean, b.table.mean)  # read as it is: no change
        np.testing.assert_array_equal(a.goal, b.goal)


def test_the_digest_covers_contents_not_layout(sim2: dict[str, Path], tmp_path: Path) -> None:
    with h5py.File(sim2["model"], "r") as f:
        stored, found = f.attrs[DIGEST_ATTR], content_digest(f)
    assert stored == found and found.startswith("sha256:") and len(found) == 7 + 64
    # the same values stored chunked and compressed: the same digest
    same = tmp_path / "same.h5"
    shutil.copyfile(sim2["model"], same)
    with h5py.File(same, "r+") as f:
        mean = f["agents/agent1/predictor/mean"][()]
        del f["agents/agent1/predictor/mean"]
        f.create_dataset("agents/agent1/predictor/mean", data=mean, compression="gzip")
        assert content_digest(f) == stored
        f.attrs["created"] = "2000-01-01T00:00:00+00:00"  # an attribute is covered too
        assert content_digest(f) != stored
    with pytest.raises(ModelFileError, match="content digest does not match"):
        read_model(same)


@pytest.mark.parametrize(("edit", "match"), [EDITS[0], EDITS[1], EDITS[4], EDITS[-1]],
                         ids=[IDS[0], IDS[1], IDS[4], IDS[-1]])  # fmt: skip
def test_replay_and_plot_refuse_an_edited_model_in_one_line(
    sim2: dict[str, Path], tmp_path: Path, edit: Callable[[h5py.File], None], match: str
) -> None:
    bad = _edited(sim2["model"], tmp_path / "EDITED.h5", edit)
    for args, out in (
        (("replay", bad, "--no-robots", "-o", tmp_path / "out.h5"), tmp_path / "out.h5"),
        (("plot", "forcing", bad, "-o", tmp_path / "f.png"), tmp_path / "f.png"),
    ):
        res = run(*args)
        assert res.exit_code == 1, res.output
        assert "Traceback" not in res.output and isinstance(res.exception, SystemExit)
        errors = [line for line in res.stderr.splitlines() if line.startswith("error: ")]
        assert len(errors) == 1 and res.stderr.strip().splitlines()[-1] == errors[0]
        assert "EDITED.h5 is corrupt or was edited: " in errors[0], errors[0]
        assert not out.exists()
        assert sorted(p.name for p in tmp_path.iterdir()) == ["EDITED.h5"]  # no temp file


def test_a_truncated_model_is_one_line(sim2: dict[str, Path], tmp_path: Path) -> None:
    cut = tmp_path / "cut.h5"
    data = sim2["model"].read_bytes()
    for size in (len(data) // 2, len(data) - 100):
        cut.write_bytes(data[:size])
        res = run("replay", cut, "--no-robots", "-o", tmp_path / "out.h5")
        assert res.exit_code == 1 and "Traceback" not in res.output, res.output
        assert res.stderr.strip().splitlines()[-1].startswith(f"error: {cut}")
        assert not (tmp_path / "out.h5").exists()


def test_an_edited_demos_file_is_refused_and_an_old_one_warns(
    sim2: dict[str, Path], tmp_path: Path
) -> None:
    def nudge(f: h5py.File) -> None:
        x = f["agents/agent1/demo_0/x"][()]
        x[5] += 1.0
        f["agents/agent1/demo_0/x"][...] = x

    bad = _edited(sim2["demos"], tmp_path / "demos.h5", nudge)
    with pytest.raises(ModelFileError, match=r"demos\.h5 is corrupt or was edited: its content "
                       r"digest does not match .*re-create it with gpdmp record"):  # fmt: skip
        read_demos(bad)
    res = run("train", bad, "-o", tmp_path / "m.h5")
    assert res.exit_code == 1 and "corrupt or was edited" in res.stderr.splitlines()[-1]
    assert not (tmp_path / "m.h5").exists()
    old = _edited(sim2["demos"], tmp_path / "old.h5", lambda f: None, digest=False)
    with pytest.warns(GpdmpWarning, match=r"old\.h5 has no content digest"):
        assert read_demos(old).agent_names == ("agent1", "agent2")
