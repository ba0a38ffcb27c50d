"""Issue 24, item 1: a folder output (``replay --export BAG``) replaces an existing folder only
if it holds nothing but a ROS 2 bag that gpdmp wrote (``io.bag_folder``), never a folder that
holds an input or is (or holds) the current folder; everything else is one line, exit 1, and
the folder keeps every byte."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner, Result

from gpdmp_cli.cli.app import app
from gpdmp_cli.errors import OutputError
from gpdmp_cli.io.atomic import Output, check_outputs
from gpdmp_cli.io.bag_folder import previous_bag_problem

REPLAY = ("--dt", "0.01", "--rerun", "none")


def run(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def _tree(folder: Path) -> dict[str, bytes | None]:
    """Every path under ``folder`` with its bytes (None: a folder)."""
    out: dict[str, bytes | None] = {}
    for root, dirs, files in os.walk(folder):
        for d in dirs:
            out[os.path.relpath(os.path.join(root, d), folder)] = None
        for f in files:
            p = os.path.join(root, f)
            out[os.path.relpath(p, folder)] = Path(p).read_bytes()
    return out


def _one_line(res: Result, match: str) -> None:
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    lines = res.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ") and match in lines[-1], res.stderr
    assert sum(ln.startswith("error: ") for ln in lines) == 1


@pytest.fixture
def proj(robot_model: Path, tmp_path: Path) -> Path:
    """proj/model.h5 and proj/bag, a bag exported there by a first replay."""
    (tmp_path / "proj").mkdir()
    shutil.copy(robot_model, tmp_path / "proj" / "model.h5")
    res = run("replay", tmp_path / "proj" / "model.h5", *REPLAY, "-o", tmp_path / "proj" / "r.h5",
              "--export", tmp_path / "proj" / "bag")  # fmt: skip
    assert res.exit_code == 0, res.output
    assert previous_bag_problem(tmp_path / "proj" / "bag") is None
    return tmp_path / "proj"


def test_a_previous_bag_is_replaced(proj: Path) -> None:
    before = (proj / "bag" / "bag.mcap").stat().st_ino
    res = run("replay", proj / "model.h5", *REPLAY, "-o", proj / "r.h5", "--export", proj / "bag")
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in (proj / "bag").iterdir()) == ["bag.mcap", "metadata.yaml"]
    assert (proj / "bag" / "bag.mcap").stat().st_ino != before


def test_a_bag_folder_holding_the_input_model_and_user_files_is_kept(proj: Path) -> None:
    """The issue's reproduction: the user's model.h5, notes.txt and sub/ in the bag folder, the
    model replayed from there onto it: refused, every file kept."""
    bag = proj / "bag"
    shutil.copy(proj / "model.h5", bag / "model.h5")
    (bag / "notes.txt").write_text("keep me")
    (bag / "sub").mkdir()
    (bag / "sub" / "x.txt").write_text("me too")
    before = _tree(bag)
    _one_line(
        run("replay", bag / "model.h5", *REPLAY, "-o", proj / "r.h5", "--export", bag),
        "holds the input model",
    )
    assert _tree(bag) == before
    # the model elsewhere: the user's files alone still keep the folder
    _one_line(
        run("replay", proj / "model.h5", *REPLAY, "-o", proj / "r.h5", "--export", bag),
        "it also holds model.h5, notes.txt, sub",
    )
    assert _tree(bag) == before


def test_export_onto_the_current_folder_is_refused(
    proj: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag = proj / "bag"
    before = _tree(bag)
    monkeypatch.chdir(bag)  # a folder holding nothing but a gpdmp bag: still the user's cwd
    _one_line(
        run("replay", proj / "model.h5", *REPLAY, "-o", proj / "r.h5", "--export", "."),
        "--export . is (or holds) the current folder",
    )
    assert _tree(bag) == before
    monkeypatch.chdir(proj)  # the cwd inside the output folder: the parent of cwd
    (bag / "deep").mkdir()
    monkeypatch.chdir(bag / "deep")
    _one_line(
        run("replay", proj / "model.h5", *REPLAY, "-o", proj / "r.h5", "--export", ".."),
        "is (or holds) the current folder",
    )


def test_a_folder_holding_an_input_is_refused_even_if_it_looks_like_a_bag(proj: Path) -> None:
    """An input inside the folder is named, before the folder's contents are judged."""
    with pytest.raises(OutputError, match="holds the input model"):
        check_outputs([Output("--export", proj / "bag", folder=True)],
                      {"input model": proj / "bag" / "bag.mcap"})  # fmt: skip


@pytest.mark.parametrize(
    ("edit", "why"),
    [
        (lambda b: (b / "metadata.yaml").write_text("just: text\n"), "not rosbag2 metadata"),
        (lambda b: (b / "metadata.yaml").write_text("[unclosed\n"), "not rosbag2 metadata"),
        (lambda b: (b / "bag.mcap").unlink(), "storage file bag.mcap is missing"),
        (lambda b: (b / ".hidden").write_text("x"), "it also holds .hidden"),
        (lambda b: (b / "metadata.yaml").write_text(
            (b / "metadata.yaml").read_text().replace("gpdmp.run_id", "other.key")),
         "not a bag that gpdmp wrote"),
        (lambda b: (b / "metadata.yaml").write_text(
            (b / "metadata.yaml").read_text().replace("- bag.mcap", "- ../model.h5")),
         "names no storage files of its own folder"),
    ],
)  # fmt: skip
def test_what_is_not_a_previous_gpdmp_bag(proj: Path, edit, why: str) -> None:  # type: ignore[no-untyped-def]
    edit(proj / "bag")
    problem = previous_bag_problem(proj / "bag")
    assert problem is not None and why in problem, problem
    with pytest.raises(OutputError, match="exists and is not a ROS 2 bag folder"):
        check_outputs([Output("--export", proj / "bag", folder=True)])
