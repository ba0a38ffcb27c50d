"""A model file read for replaying: ``read_checked_model`` (for ``gpdmp replay``, ``gpdmp
plot`` and the online team alike)."""

from __future__ import annotations

from pathlib import Path

from gpdmp_cli.config.stored import check_stored_settings
from gpdmp_cli.core.team.model import TeamModel
from gpdmp_cli.errors import ConfigError, ModelFileError
from gpdmp_cli.io.model import REMEDY, read_model


def read_checked_model(path: str | Path) -> TeamModel:
    """``io.model.read_model``, then the settings the model stores (agent names, [ik],
    [replay], [cooperation]) checked by the config's own rules (``config.stored``);
    ModelFileError if one fails."""
    team = read_model(path)
    try:
        check_stored_settings(team)
    except ConfigError as exc:
        raise ModelFileError(
            f"{path} is corrupt or was edited: it stores a setting that no config may hold: "
            f"{exc}; {REMEDY}"
        ) from None
    return team
