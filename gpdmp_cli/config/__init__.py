"""Configuration: TOML files into frozen, self-validating dataclasses.

Every key has a default except ``[[agent]]``. Unknown keys are an error that names the key.
Paths are relative to the config file. Precedence: CLI option > config file > defaults.
See ``configs/example.toml`` for every key with its unit. Modules: ``sections`` (the section
tables), ``team`` (agents, links, the whole Config), ``parse`` (files and TOML text).
"""

from gpdmp_cli.config.parse import (
    ReplaySettingsFile,
    config_from_text,
    load_config,
    load_replay_settings,
    replay_settings_from_text,
)
from gpdmp_cli.config.sections import (
    CERTAINTY_FLOOR,
    FORMATIONS,
    HANDOVER_RATE,
    HYPER_NAMES,
    RECORDING_FORMATS,
    RERUN_MODES,
    SCHEMES,
    CooperationConfig,
    DmpConfig,
    GpConfig,
    IkConfig,
    LwrConfig,
    RecordConfig,
    ReplayConfig,
)
from gpdmp_cli.config.team import AgentConfig, Config, LinkConfig

__all__ = [
    "CERTAINTY_FLOOR",
    "FORMATIONS",
    "HANDOVER_RATE",
    "HYPER_NAMES",
    "RECORDING_FORMATS",
    "RERUN_MODES",
    "SCHEMES",
    "AgentConfig",
    "Config",
    "CooperationConfig",
    "DmpConfig",
    "GpConfig",
    "IkConfig",
    "LinkConfig",
    "LwrConfig",
    "RecordConfig",
    "ReplayConfig",
    "ReplaySettingsFile",
    "config_from_text",
    "load_config",
    "load_replay_settings",
    "replay_settings_from_text",
]
