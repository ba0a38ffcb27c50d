"""A command imports only what it needs (issue 23): `gpdmp --help` and `gpdmp inspect FILE.h5`
start without the numerics (scipy, the numba kernels), the robot code (pinocchio), the viewer
(rerun) and the plots (matplotlib); `gpdmp replay --rerun none` without rerun and without the
training code. Each is run in
a fresh interpreter, as the console script runs it, and the heavy top-level packages then in
``sys.modules`` are read back. How long the start takes is measured, not asserted here."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

#: The packages a command that does not compute, draw or stream has no use for (h5py is
#: checked separately: inspect needs it, --help does not).
HEAVY = ["scipy", "numba", "pinocchio", "rerun", "matplotlib"]
_PROBE = (
    "import json, sys\n"
    "sys.argv = ['gpdmp', *sys.argv[1:]]\n"
    "import gpdmp_cli.cli.app as script\n"
    "script._exit = sys.exit  # return, to read sys.modules (the script skips the teardown)\n"
    "from gpdmp_cli.cli.app import main\n"
    "try:\n"
    "    main()\n"
    "except SystemExit:\n"
    "    pass\n"
    "print(json.dumps(sorted(sys.modules)))\n"
)
#: What a replay of a trained model has no use for: the training code (the GP fit, the reduced-
#: rank machinery, scipy's filters and special functions). numba itself imports scipy.linalg
#: (for its BLAS), so that one is not on the list.
TRAINING = ["gpdmp_cli.core.dmp.train", "gpdmp_cli.core.gp.gp", "gpdmp_cli.core.gp.hilbert",
            "gpdmp_cli.core.gp.predictor", "scipy.ndimage", "scipy.special"]  # fmt: skip


def _modules_of(*args: str | Path, cwd: Path | None = None) -> set[str]:
    """The modules imported once ``gpdmp ARGS`` has run in a fresh interpreter."""
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, *map(str, args)],
        check=True, capture_output=True, text=True, timeout=300, cwd=cwd,
    )  # fmt: skip
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def _imported_by(*args: str | Path, cwd: Path | None = None) -> set[str]:
    """The top-level packages imported once ``gpdmp ARGS`` has run in a fresh interpreter."""
    return {m.split(".")[0] for m in _modules_of(*args, cwd=cwd)}


@pytest.fixture(scope="module")
def sim2(
    tmp_path_factory: pytest.TempPathFactory, plot_scenario: Callable[..., dict[str, Path]]
) -> dict[str, Path]:
    return plot_scenario(tmp_path_factory.getbasetemp(), "sim2", ("constant", "dynamic"))


def test_help_imports_no_numerics_robot_viewer_or_hdf5() -> None:
    assert _imported_by("--help") & {*HEAVY, "h5py"} == set()


def test_inspect_of_an_hdf5_file_imports_no_numerics_robot_or_viewer(
    sim2: dict[str, Path],
) -> None:
    for name in ("model", "constant"):
        imported = _imported_by("inspect", sim2[name])
        assert imported & set(HEAVY) == set(), name
        assert "h5py" in imported  # control: the probe sees what the command does import


def test_replay_without_rerun_imports_neither_rerun_nor_the_training_code(
    sim2: dict[str, Path], tmp_path: Path
) -> None:
    args = ("replay", sim2["model"], "--rerun", "none", "--dt", "0.01", "-o", tmp_path / "r.h5")
    modules = _modules_of(*args, cwd=tmp_path)
    assert (tmp_path / "r.h5").is_file()  # the replay ran
    assert "rerun" not in {m.split(".")[0] for m in modules}
    assert "pinocchio" not in {m.split(".")[0] for m in modules}  # a team without arms
    assert modules.isdisjoint(TRAINING), sorted(modules.intersection(TRAINING))
    assert {"numba", "gpdmp_cli.core.gp.phase_table"} <= modules  # control: it did compute
