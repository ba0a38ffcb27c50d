"""The bundled scenarios (configs/ and data/ of the repository, or their copy in the wheel)
and the cache that ``gpdmp replay`` without a model file uses (``prepare_bundled``)."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

from gpdmp_cli import __version__
from gpdmp_cli.config import load_config
from gpdmp_cli.errors import ConfigError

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
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "gpdmp"


def scenario_key(config_path: Path) -> str:
    """A hash of the config text, every recording it names and the gpdmp version."""
    cfg = load_config(config_path)
    h = hashlib.sha256(__version__.encode())
    h.update(cfg.text.encode())
    for agent in cfg.agents:
        for rec in agent.recording:
            files = sorted(p for p in rec.rglob("*") if p.is_file()) if rec.is_dir() else [rec]
            for path in files:  # a ROS 2 bag is a folder
                h.update(path.name.encode())
                h.update(path.read_bytes())
    return h.hexdigest()[:16]


def prepare_bundled(echo: Callable[[str], None]) -> Path:
    """Record and train the default bundled scenario into the cache (if needed); model path."""
    from gpdmp_cli.pipeline.record import record_files
    from gpdmp_cli.pipeline.train import train_files

    cfg_path = bundled_config(DEFAULT_SCENARIO)
    folder = cache_dir() / f"{DEFAULT_SCENARIO}-{scenario_key(cfg_path)}"
    model = folder / "model.h5"
    if model.is_file():
        echo(f"bundled scenario {DEFAULT_SCENARIO}: using the cached model {model}")
        return model
    folder.mkdir(parents=True, exist_ok=True)
    echo(f"bundled scenario {DEFAULT_SCENARIO} ({cfg_path}): recording and training into {folder}")
    cfg = load_config(cfg_path)
    record_files(cfg, folder / "demos.h5", echo)
    train_files(folder / "demos.h5", cfg, model, echo)
    return model
