"""The output discipline (``io.atomic``) through the CLI, case by case of issue 12: special
files, symlinks, collisions, read-only outputs and ``--force``, checks before the computation,
run ids, OS errors as one line, and every kind of file fed to every command without a
traceback. Special files are a FIFO and a folder, so no test needs root."""

from __future__ import annotations

import errno
import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
from typer.testing import CliRunner, Result

from gpdmp_cli.cli.app import app
from gpdmp_cli.io.atomic import Output, OutputRun, remove_stale_temps
from gpdmp_cli.io.replay_file import set_problems
from gpdmp_cli.io.run_ids import run_id_of

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
REPLAY = ("--dt", "0.01", "--duration", "20")


def run(*args: str | Path) -> Result:
    return CliRunner().invoke(app, [str(a) for a in args])


def one_line_error(res: Result, match: str) -> str:
    assert res.exit_code == 1, res.output
    assert "Traceback" not in res.output
    errors = [ln for ln in res.stderr.strip().splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and res.stderr.strip().splitlines()[-1] == errors[0], res.stderr
    assert match in errors[0], errors[0]
    return errors[0]


@pytest.fixture(scope="module")
def sim(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("outputs")
    assert run("record", REPO / "configs" / "sim2.toml", "-o", d / "demos.h5").exit_code == 0
    assert run("train", d / "demos.h5", "-o", d / "model.h5").exit_code == 0
    return d


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


def test_collisions_are_refused_and_nothing_changes(sim: Path) -> None:
    before = _listing(sim)
    m, d = sim / "model.h5", sim / "demos.h5"
    cases = [
        (("replay", m, *REPLAY, "-o", sim / "out.rrd", "--rerun", "save"),
         "--output and the .rrd (--rerun save) are the same file"),
        (("replay", m, *REPLAY, "-o", sim / "r.h5", "--metrics", sim / "r.h5"),
         "--output and --metrics are the same file"),
        (("replay", m, *REPLAY, "-o", sim / "r.h5", "--rrd", sim / "r.h5", "--rerun", "save"),
         "--output and --rrd are the same file"),
        (("replay", m, *REPLAY, "-o", m), "is the input model"),
        (("train", d, "-o", d), "is the demonstration file"),
        (("record", REPO / "configs" / "sim2.toml", "-o", REPO / "data" / "sim2_agent1.csv"),
         "is the recording"),
    ]  # fmt: skip
    for args, match in cases:
        one_line_error(run(*args), match)
    assert _listing(sim) == before


def test_a_hard_link_to_the_input_is_the_input(sim: Path) -> None:
    link = sim / "hard.h5"
    os.link(sim / "model.h5", link)
    try:
        one_line_error(run("replay", sim / "model.h5", *REPLAY, "-o", link), "is the input model")
    finally:
        link.unlink()


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_special_files_are_never_replaced(sim: Path, tmp_path: Path, kind: str) -> None:
    target = tmp_path / "out.h5"
    os.mkfifo(target) if kind == "fifo" else target.mkdir()
    for args in (("record", REPO / "configs" / "sim2.toml", "-o", target),
                 ("train", sim / "demos.h5", "-o", target),
                 ("replay", sim / "model.h5", *REPLAY, "-o", target),
                 ("replay", sim / "model.h5", *REPLAY, "-o", tmp_path / "r.h5",
                  "--metrics", target)):  # fmt: skip
        one_line_error(run(*args), "is a " + ("FIFO" if kind == "fifo" else "folder"))
    mode = os.lstat(target).st_mode
    assert stat.S_ISFIFO(mode) if kind == "fifo" else stat.S_ISDIR(mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.h5"]


def test_a_symlink_is_written_through(sim: Path, tmp_path: Path) -> None:
    """Documented: the link stays, its target gets the new file (atomically)."""
    real = tmp_path / "real.h5"
    real.write_bytes(b"old")
    link = tmp_path / "link.h5"
    link.symlink_to(real)
    res = run("train", sim / "demos.h5", "-o", link)
    assert res.exit_code == 0, res.output
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert run_id_of(real) is not None and real.read_bytes() != b"old"


def test_read_only_needs_force_and_keeps_its_mode(sim: Path, tmp_path: Path) -> None:
    out = tmp_path / "m.h5"
    out.write_bytes(b"keep me")
    out.chmod(0o444)
    one_line_error(run("train", sim / "demos.h5", "-o", out), "is read-only (mode 0444)")
    assert out.read_bytes() == b"keep me"
    res = run("train", sim / "demos.h5", "-o", out, "--force")
    assert res.exit_code == 0, res.output
    assert stat.S_IMODE(out.stat().st_mode) == 0o444 and run_id_of(out)
    for args in (("replay", sim / "model.h5", *REPLAY, "-o", out),
                 ("record", REPO / "configs" / "sim2.toml", "-o", out)):  # fmt: skip
        one_line_error(run(*args), "is read-only")
        assert run(*args, "--force").exit_code == 0
        assert stat.S_IMODE(out.stat().st_mode) == 0o444
    png = tmp_path / "k.png"
    png.write_bytes(b"old figure")
    png.chmod(0o444)
    one_line_error(run("plot", "kappa", "-o", png), "is read-only")
    assert png.read_bytes() == b"old figure"
    assert run("plot", "kappa", "-o", png, "--force").exit_code == 0
    assert png.read_bytes()[:4] == b"\x89PNG" and stat.S_IMODE(png.stat().st_mode) == 0o444


def test_everything_is_checked_before_the_computation(sim: Path, tmp_path: Path) -> None:
    old = tmp_path / "old.h5"
    old.write_bytes(b"old replay")
    js = tmp_path / "old.json"
    res = run("replay", sim / "model.h5", *REPLAY, "--rerun", "connect", "--url", "notaurl",
              "-o", old, "--metrics", js)  # fmt: skip
    one_line_error(res, "invalid Rerun URL 'notaurl'")
    assert "simulated" not in res.output  # refused before the simulation
    assert old.read_bytes() == b"old replay" and not js.exists()
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    one_line_error(run("replay", sim / "model.h5", *REPLAY, "-o", old, "--metrics",
                       a_file / "m.json"), "a_file is not a folder")  # fmt: skip
    one_line_error(run("train", sim / "demos.h5", "-o", tmp_path / "no" / "m.h5"),
                   "folder")  # fmt: skip
    assert old.read_bytes() == b"old replay"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_refused_before_computing(sim: Path, tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        res = run("replay", sim / "model.h5", *REPLAY, "-o", tmp_path / "r.h5", "--metrics",
                  ro / "m.json")  # fmt: skip
        one_line_error(res, "no permission to write in folder")
        assert not (tmp_path / "r.h5").exists()
    finally:
        ro.chmod(0o755)


def test_one_run_id_across_the_outputs_and_rrd_verifies(sim: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.h5"
    res = run("replay", sim / "model.h5", *REPLAY, "-o", out, "--metrics", tmp_path / "r.json",
              "--rerun", "save")  # fmt: skip
    assert res.exit_code == 0, res.output
    ids = {p.name: run_id_of(p) for p in (out, tmp_path / "r.json", tmp_path / "r.rrd")}
    assert len(set(ids.values())) == 1 and None not in ids.values(), ids
    assert json.loads((tmp_path / "r.json").read_text())["run_id"] == ids["r.h5"]
    assert set_problems(out) == []
    rerun = Path(sys.executable).with_name("rerun")
    verify = subprocess.run([str(rerun), "rrd", "verify", str(tmp_path / "r.rrd")],
                            capture_output=True, text=True, env={**os.environ, "CI": "true"},
                            timeout=120)  # fmt: skip
    assert verify.returncode == 0, verify.stderr
    inspect = run("inspect", out)
    assert "run outputs: 2 other file(s), all of this run" in inspect.output


def test_checking_a_set_with_an_rrd_needs_no_rerun(sim: Path, tmp_path: Path) -> None:
    """replay.h5 lists its .rrd with the file's SHA-256 beside the run id: the next run's check
    of the old set (and inspect's) hashes it instead of importing Rerun to read its id (0.55 s
    of a warm `gpdmp replay --rerun none`); another run's .rrd is still 'another run'."""
    out = tmp_path / "r.h5"
    for extra in ((), ("--force",)):
        res = run("replay", sim / "model.h5", *REPLAY, "-o", out, "--rerun", "save", *extra)
        assert res.exit_code == 0, res.output
        if not extra:
            shutil.copy(tmp_path / "r.rrd", tmp_path / "first.rrd")
    with h5py.File(out, "r") as f:
        listed = json.loads(f.attrs["run_outputs"])
    (entry,) = [e for e in listed if e["path"] == "r.rrd"]
    assert entry["run_id"] == run_id_of(tmp_path / "r.rrd")
    assert entry["sha256"].startswith("sha256:")
    code = ("import sys; from gpdmp_cli.io.replay_file import set_problems; "
            f"print(set_problems({str(out)!r})); print('rerun' in sys.modules)")  # fmt: skip
    probe = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           check=True, timeout=120).stdout.split("\n")  # fmt: skip
    assert probe[:2] == ["[]", "False"], probe
    (tmp_path / "first.rrd").replace(tmp_path / "r.rrd")  # the rrd of the first run
    problems = set_problems(out)
    assert len(problems) == 1 and "comes from another run" in problems[0], problems


def test_stale_temps_of_dead_writers_are_removed(tmp_path: Path) -> None:
    target = tmp_path / "m.h5"
    child = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                           capture_output=True, text=True, check=True)  # fmt: skip
    dead = int(child.stdout)  # a process that has exited
    stale = tmp_path / f".m.h5.{dead}.abcd1234.tmp"
    stale.write_bytes(b"x" * 100)
    live = tmp_path / f".m.h5.{os.getppid()}.abcd1234.tmp"  # a running process's
    live.write_bytes(b"y")
    foreign = tmp_path / ".m.h5.notapid.tmp"
    foreign.write_bytes(b"z")
    assert remove_stale_temps(target) == [stale]
    assert live.exists() and foreign.exists() and not stale.exists()
    # a bag folder set aside by a writer that died before moving the new one in comes back
    bag = tmp_path / "bag"
    aside = tmp_path / f".bag.{dead}.abcd1234.old.tmp"
    aside.mkdir()
    (aside / "metadata.yaml").write_text("old")
    half = tmp_path / f".bag.{dead}.efgh5678.tmp"
    half.mkdir()
    assert sorted(remove_stale_temps(bag)) == sorted([aside, half])
    assert (bag / "metadata.yaml").read_text() == "old" and not half.exists()


def test_os_errors_are_one_line(sim: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A full disk while the model is written: one line naming the path and the fix, the old
    file unchanged, no temp file left."""
    import gpdmp_cli.io.model as model_io

    out = tmp_path / "m.h5"
    out.write_bytes(b"old model")

    def full(*_a: object, **_k: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device", str(out))

    monkeypatch.setattr(model_io, "_write_team", full)
    one_line_error(run("train", sim / "demos.h5", "-o", out),
                   "No space left on device")  # fmt: skip
    assert out.read_bytes() == b"old model" and [p.name for p in tmp_path.iterdir()] == ["m.h5"]


def test_sigterm_is_interrupted_and_cleans_up(sim: Path, tmp_path: Path) -> None:
    out = tmp_path / "r.h5"
    code = (
        "import os, signal, sys\n"
        "import gpdmp_cli.io.replay_file as rf\n"
        "orig = rf.write_replay\n"
        "def slow(*a, **k):\n"
        "    orig(*a, **k)\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "rf.write_replay = slow\n"
        "import gpdmp_cli.pipeline.replay as pr\n"
        "pr.write_replay = slow\n"
        "from gpdmp_cli.cli.app import main\n"
        f"sys.argv = ['gpdmp', 'replay', {str(sim / 'model.h5')!r}, '--dt', '0.01',"
        f" '--duration', '20', '-o', {str(out)!r}]\n"
        "main()\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 143, p.stderr
    assert p.stderr.strip().splitlines()[-1] == "interrupted (SIGTERM)"
    assert "Traceback" not in p.stderr and list(tmp_path.iterdir()) == []


def test_output_run_refuses_writing_a_target_twice(tmp_path: Path) -> None:
    from gpdmp_cli.errors import OutputError

    with OutputRun([Output("-o", tmp_path / "a.txt")]) as run_:
        run_.temp_for(tmp_path / "a.txt")
        with pytest.raises(OutputError, match="written twice"):
            run_.temp_for(tmp_path / "a.txt")


def _kinds(sim: Path, folder: Path) -> dict[str, Path]:
    """One file of every kind a user might hand gpdmp (the right ones and the wrong ones)."""
    r = folder / "r.h5"
    res = run("replay", sim / "model.h5", *REPLAY, "-o", r, "--metrics", folder / "r.json",
              "--rerun", "save")  # fmt: skip
    assert res.exit_code == 0, res.output
    (folder / "random.bin").write_bytes(os.urandom(4096))
    (folder / "empty.h5").write_bytes(b"")
    (folder / "text.toml").write_text("[[agent]]\nname = 1\n")
    (folder / "a_folder").mkdir()
    import h5py

    with h5py.File(folder / "foreign.h5", "w") as f:
        f["x"] = [1.0]
    trunc = folder / "truncated.h5"
    trunc.write_bytes((sim / "model.h5").read_bytes()[:5000])
    return {
        "demos": sim / "demos.h5", "model": sim / "model.h5", "replay": r,
        "metrics": folder / "r.json", "rrd": folder / "r.rrd",
        "csv": REPO / "data" / "sim2_agent1.csv", "config": REPO / "configs" / "sim2.toml",
        "bad config": folder / "text.toml", "random": folder / "random.bin",
        "empty": folder / "empty.h5", "folder": folder / "a_folder",
        "foreign h5": folder / "foreign.h5", "truncated": trunc,
        "missing": folder / "missing.h5",
    }  # fmt: skip


def test_every_file_kind_to_every_command(sim: Path, tmp_path: Path) -> None:
    kinds = _kinds(sim, tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    commands = {
        "record": lambda f: ("record", f, "-o", out / "d.h5"),
        "train": lambda f: ("train", f, "-o", out / "m.h5"),
        "replay": lambda f: ("replay", f, *REPLAY, "-o", out / "r.h5", "--rerun", "none"),
        "inspect": lambda f: ("inspect", f),
        "plot forcing": lambda f: ("plot", "forcing", f, "-o", out / "f.png"),
        "plot paths": lambda f: ("plot", "paths", f, "-o", out / "p.png"),
        "replay --config": lambda f: ("replay", sim / "model.h5", *REPLAY, "--config", f, "-o",
                                      out / "r.h5", "--rerun", "none"),
    }  # fmt: skip
    outcomes = {}
    for cname, make in commands.items():
        for kname, path in kinds.items():
            res = run(*make(path))
            where = f"{cname} <- {kname}: {res.output[-300:]}"
            assert "Traceback" not in res.output, where
            assert res.exception is None or isinstance(res.exception, SystemExit), where
            assert res.exit_code in (0, 1, 2), where
            if res.exit_code == 1:
                one_line_error(res, "")
            outcomes[(cname, kname)] = res.exit_code
            for p in out.iterdir():  # successes may write; failures never do
                if res.exit_code != 0:
                    assert not p.name.startswith("."), where  # no temp file left
                p.unlink()
    assert outcomes[("train", "demos")] == 0 and outcomes[("replay", "model")] == 0
    assert outcomes[("record", "config")] == 0
    assert outcomes[("inspect", "rrd")] == 0  # gpdmp inspect describes a .rrd (viz.rerun.rrd_info)


def test_demos_without_their_config_name_the_fix(sim: Path, tmp_path: Path) -> None:
    """A demos file without its config attribute (and without a digest, as files of other
    tools or of older versions) used to say "the config has no [[agent]]"."""
    import shutil

    import h5py

    demos = tmp_path / "bare.h5"
    shutil.copyfile(sim / "demos.h5", demos)
    with h5py.File(demos, "a") as f:
        del f.attrs["config"], f.attrs["digest"]
    line = one_line_error(run("train", demos, "-o", tmp_path / "m.h5"), "does not hold the config")
    assert "--config CONFIG.toml" in line and not (tmp_path / "m.h5").exists()
    res = run("train", demos, "--config", REPO / "configs" / "sim2.toml", "-o", tmp_path / "m.h5")
    assert res.exit_code == 0, res.output


def test_an_incomplete_rrd_publishes_nothing(
    sim: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Rerun's writer does not report a full disk: the .rrd is read back for its run id, and a
    file without it (here: as if truncated) stops the run before anything is published."""
    import gpdmp_cli.pipeline.replay as replay_pipeline

    monkeypatch.setattr(replay_pipeline, "run_id_of", lambda *_a, **_k: None)
    out = tmp_path / "r.h5"
    args = ("replay", sim / "model.h5", *REPLAY, "-o", out, "--rerun", "save")
    one_line_error(run(*args, "--metrics", tmp_path / "m.json"), "could not be written completely")
    assert list(tmp_path.iterdir()) == []
