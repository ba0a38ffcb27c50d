"""The bundled scenarios (configs/ and data/ of the repository, or their copy in the wheel)
and the cache that ``gpdmp replay`` without a model file uses (``prepare_bundled``).

The cache: ``$XDG_CACHE_HOME/gpdmp`` (default ``~/.cache/gpdmp``), one folder per scenario and
``scenario_key`` holding its demos.h5 and model.h5. Its rules:

- one builder at a time: the folder's ``.lock`` is held (``fcntl.flock``, released by the
  kernel when the process ends, however it ends) while the model is checked or built; a
  second first run waits for it, says so, and then uses the model the first one built;
- self-healing: a cached model that does not read back (truncated, corrupt, edited: any
  ModelFileError of ``io.model.read_model``) is removed and built again, with a note;
- an ``XDG_CACHE_HOME`` (or cache folder) that is not a folder is one error naming it and
  the fix.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path

from gpdmp_cli._version import __version__
from gpdmp_cli.config import load_config
from gpdmp_cli.errors import ConfigError, ModelFileError

Echo = Callable[[str], None]
#: Builds the scenario of a config (path) into a cache folder (path): demos.h5, model.h5.
Build = Callable[[Path, Path, Echo], None]
#: Part of every cache key: raised when what the cache holds changes meaning (2: model files
#: with a content digest, so that a model cached before is rebuilt rather than warned about).
CACHE_LAYOUT = 2
LOCK_NAME = ".lock"

#: The scenario `gpdmp replay` runs when no model file is given.
DEFAULT_SCENARIO = "exp2"


def bundled_root() -> Path:
    """The folder holding configs/ and data/ (wheel copy first, then the source checkout)."""
    package = Path(__file__).resolve().parents[1]  # gpdmp_cli/
    for root in (package / "bundled", package.parent):
        if (root / "configs").is_dir() and (root / "data").is_dir():
            return root
    raise ConfigError("the bundled configs/ and data/ folders are missing from this installation")


def bundled_config(name: str = DEFAULT_SCENARIO) -> Path:
    path = bundled_root() / "configs" / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(f"no bundled scenario {name!r} (looked for {path})")
    return path


def cache_dir() -> Path:
    """``$XDG_CACHE_HOME/gpdmp`` (``~/.cache/gpdmp`` without it) — not created here."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gpdmp"


def scenario_key(config_path: Path) -> str:
    """A hash of the config text, every recording it names, the gpdmp version and the cache
    layout."""
    cfg = load_config(config_path)
    h = hashlib.sha256(__version__.encode())
    h.update(f"cache layout {CACHE_LAYOUT}".encode())
    h.update(cfg.text.encode())
    for agent in cfg.agents:
        for rec in agent.recording:
            files = sorted(p for p in rec.rglob("*") if p.is_file()) if rec.is_dir() else [rec]
            for path in files:  # a ROS 2 bag is a folder
                h.update(path.name.encode())
                h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _make_folder(folder: Path) -> None:
    """Create the cache folder; a ConfigError naming the part that is not a folder (or the
    OS error) and the fix."""
    env = os.environ.get("XDG_CACHE_HOME")
    for part in (folder, *folder.parents):
        if part.exists() and not part.is_dir():
            what = f"XDG_CACHE_HOME={env}" if env and Path(env) == part else f"{part}"
            raise ConfigError(
                f"the gpdmp cache cannot be made: {what} is a file, not a folder; point "
                "XDG_CACHE_HOME at a folder (or unset it for ~/.cache), or give a model file"
            )
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"cannot create the gpdmp cache folder {folder}: {exc.strerror}; point "
            "XDG_CACHE_HOME at a writable folder, or give a model file"
        ) from None


@contextlib.contextmanager
def _locked(folder: Path, echo: Echo) -> Iterator[None]:
    """Hold the folder's lock; if another process holds it, say so and wait for it."""
    try:
        fd = os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError as exc:
        raise ConfigError(
            f"cannot open the cache lock {folder / LOCK_NAME}: {exc.strerror}; point "
            "XDG_CACHE_HOME at a writable folder, or give a model file"
        ) from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            echo(f"bundled scenario {DEFAULT_SCENARIO}: another gpdmp is preparing {folder}; "
                 "waiting for it ...")  # fmt: skip
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def _cached(model: Path, echo: Echo) -> bool:
    """True if ``model`` is a cached model that reads back; a damaged one is removed."""
    from gpdmp_cli.io.model import read_model

    if not model.is_file():
        return False
    try:
        read_model(model)
    except ModelFileError as exc:
        echo(f"note: the cached model is damaged and is built again ({exc})")
        model.unlink(missing_ok=True)
        return False
    return True


def record_and_train(cfg_path: Path, folder: Path, echo: Echo) -> None:
    """The default build: ``gpdmp record`` then ``gpdmp train`` of the config into folder."""
    from gpdmp_cli.pipeline.record import record_files
    from gpdmp_cli.pipeline.train import train_files

    cfg = load_config(cfg_path)
    record_files(cfg, folder / "demos.h5", echo)
    train_files(folder / "demos.h5", cfg, folder / "model.h5", echo)


def prepare_bundled(echo: Echo, build: Build = record_and_train) -> Path:
    """Record and train the default bundled scenario into the cache (if needed: the rules of
    the module docstring); the model's path. build: how (tests pass a fast one)."""
    cfg_path = bundled_config(DEFAULT_SCENARIO)
    folder = cache_dir() / f"{DEFAULT_SCENARIO}-{scenario_key(cfg_path)}"
    model = folder / "model.h5"
    _make_folder(folder)
    with _locked(folder, echo):
        if _cached(model, echo):
            echo(f"bundled scenario {DEFAULT_SCENARIO}: using the cached model {model}")
            return model
        echo(f"bundled scenario {DEFAULT_SCENARIO} ({cfg_path}): recording and training into "
             f"{folder}")  # fmt: skip
        build(cfg_path, folder, echo)
        if not model.is_file():
            raise ModelFileError(f"building the bundled scenario wrote no {model}")
    return model
