"""Reading config files: TOML text -> the dataclasses of ``config.sections`` and
``config.team`` (unknown keys are an error naming the key; paths are relative to the file),
and the replay-time tables that ``gpdmp replay --config`` reads."""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from gpdmp_cli.config import sections
from gpdmp_cli.config.sections import HYPER_NAMES, _bounds, _hyper_tuple, as_float, where
from gpdmp_cli.config.team import AgentConfig, Config, LinkConfig
from gpdmp_cli.errors import ConfigError


def _take(section: str, table: Any, cls: type, convert: Mapping[str, Any] | None = None) -> Any:
    """Build dataclass ``cls`` from a TOML table, rejecting unknown keys."""
    if not isinstance(table, dict):
        raise ConfigError(f"{where(section)} must be a table, got {type(table).__name__}")
    allowed = {f.name for f in fields(cls)}
    for key in table:
        if key not in allowed:
            raise ConfigError(
                f"unknown key {key!r} in {where(section).rstrip(':')}; known keys: "
                f"{sorted(allowed)}"
            )
    kwargs = dict(table)
    for key, fn in (convert or {}).items():
        if key in kwargs:
            kwargs[key] = fn(kwargs[key])
    try:
        return cls(**kwargs)
    except TypeError as exc:  # e.g. a string where a number is expected
        raise ConfigError(f"{where(section)} {exc}") from None


def _number(section: str, key: str) -> Any:
    def conv(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"{where(section)} {key} must be a number, got {v!r}")
        return as_float(v)

    return conv


def _numbers(section: str, key: str) -> Any:
    def conv(v: Any) -> tuple[float, ...]:
        if not isinstance(v, list) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in v
        ):
            raise ConfigError(f"{where(section)} {key} must be a list of numbers, got {v!r}")
        if not all(math.isfinite(as_float(x)) for x in v):
            raise ConfigError(f"{where(section)} {key} must be a list of finite numbers, got {v!r}")
        return tuple(float(x) for x in v)

    return conv


def _strings(section: str, key: str) -> Any:
    def conv(v: Any) -> tuple[str, ...]:
        if not isinstance(v, list) or not v or not all(isinstance(x, str) and x for x in v):
            raise ConfigError(f"{where(section)} {key} must be a list of names, got {v!r}")
        return tuple(v)

    return conv


def _datasets(v: Any) -> tuple[tuple[str, str], ...]:
    if not isinstance(v, dict) or not all(isinstance(p, str) and p for p in v.values()):
        raise ConfigError(f"[[agent]] datasets must be a table of dataset paths, got {v!r}")
    return tuple(sorted(v.items()))


def _optimize(value: Any) -> frozenset[str]:
    if value is True:
        return frozenset(HYPER_NAMES)
    if value is False:
        return frozenset()
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return frozenset(value)
    raise ConfigError(f"[gp] optimize must be true, false or a list of names, got {value!r}")


def _num(section: str, *keys: str) -> dict[str, Any]:
    return {k: _number(section, k) for k in keys}


def _parse_toml(text: str, where: str, top: set[str], ignore: frozenset[str] = frozenset()) -> Any:
    """TOML text -> dict; unknown top-level keys (not in ``top`` or ``ignore``) are an error."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: not valid TOML: {exc}") from None
    for key in raw:
        if key not in top | ignore:
            raise ConfigError(
                f"{where}: unknown key or section {key!r}; known: {sorted(top | ignore)}"
            )
    return raw


def _tables(
    raw: dict[str, Any], key: str, where: str, plural: str, needs: str, hint: str
) -> Iterator[dict[str, Any]]:
    """The [[key]] tables of raw (none if absent), one at a time, each checked to be a table
    with the key ``needs`` (a message says "has no <hint>"); ConfigError when [key] is not an
    array of tables (a message says "<plural> are given as [[key]] tables")."""
    items = raw.get(key, [])
    if not isinstance(items, list):
        raise ConfigError(
            f"{where}: {plural} are given as [[{key}]] tables (an array), not [{key}]"
        )
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ConfigError(f"[[{key}]] number {i + 1} must be a table, got {item!r}")
        if needs not in item:
            raise ConfigError(f"[[{key}]] number {i + 1} has no {hint}")
        yield item


def _cooperation(raw: dict[str, Any]) -> sections.CooperationConfig:
    return _take(
        "cooperation",
        raw.get("cooperation", {}),
        sections.CooperationConfig,
        _num("cooperation", "kappa_max", "eta", "eta_max", "handover_rate", "certainty_floor"),
    )


def _replay(raw: dict[str, Any]) -> sections.ReplayConfig:
    return _take(
        "replay",
        raw.get("replay", {}),
        sections.ReplayConfig,
        _num("replay", "dt", "duration", "display_rate", "signal_rate"),
    )


def _ik(raw: dict[str, Any]) -> sections.IkConfig:
    return _take(
        "ik", raw.get("ik", {}), sections.IkConfig, _num("ik", "tolerance", "min_distance")
    )


def _scene(raw: dict[str, Any]) -> sections.SceneConfig:
    """[scene] and its [[scene.obstacle]] tables."""
    table = raw.get("scene", {})
    if not isinstance(table, dict):
        raise ConfigError(f"[scene] must be a table, got {type(table).__name__}")
    items = table.get("obstacle", [])
    if not isinstance(items, list) or not all(isinstance(o, dict) for o in items):
        raise ConfigError("[scene] obstacles are given as [[scene.obstacle]] tables")
    obstacles = tuple(
        _take("[[scene.obstacle]]", o, sections.ObstacleConfig, _num("scene.obstacle", "radius"))
        for o in items
    )
    return _take("scene", {**table, "obstacle": obstacles}, sections.SceneConfig,
                 _num("scene", "floor", "object_radius"))  # fmt: skip


def _between(v: Any) -> tuple[str, str]:
    if not (isinstance(v, list) and len(v) == 2 and all(isinstance(s, str) for s in v)):
        raise ConfigError(f"[[link]] between must be two agent names, got {v!r}")
    return (v[0], v[1])


def _link(table: dict[str, Any]) -> LinkConfig:
    """One [[link]] table (it has a between) -> LinkConfig."""
    label = f"[[link]] {table['between']!r}:"
    convert = {
        "between": _between,
        "offset": _numbers(label, "offset"),
        "rotation": _numbers(label, "rotation"),
    }
    return _take(label, table, LinkConfig, convert | _num(label, "distance", "weight"))


def _links(raw: dict[str, Any], where: str) -> tuple[LinkConfig, ...]:
    return tuple(
        _link(t) for t in _tables(raw, "link", where, "links", "between", "between = [a, b]")
    )


def _recordings(base_dir: Path) -> Any:
    def conv(v: Any) -> tuple[Path, ...]:
        items = v if isinstance(v, list) else [v]
        if not items or not all(isinstance(p, str) and p for p in items):
            raise ConfigError(f"[[agent]] recording must be a path or a list of paths, got {v!r}")
        return tuple((base_dir / p).resolve() for p in items)

    return conv


def _agent(table: dict[str, Any], base_dir: Path) -> AgentConfig:
    """One [[agent]] table (it has a name) -> AgentConfig; recordings relative to base_dir."""
    label = f"[[agent]] {table['name']}:"
    convert = {
        "recording": _recordings(base_dir),
        "base": _numbers(label, "base"),
        "tool": _numbers(label, "tool"),
        "q_init": _numbers(label, "q_init"),
        "joints": _strings(label, "joints"),
        "datasets": _datasets,
    }
    return _take(label, table, AgentConfig, convert)


def config_from_text(text: str, base_dir: Path, path: Path | None = None) -> Config:
    """Parse TOML ``text``; relative recording paths are resolved against ``base_dir``."""
    where = str(path) if path else "config"
    top = {"dmp", "gp", "lwr", "cooperation", "record", "replay", "ik", "scene", "agent", "link"}
    raw = _parse_toml(text, where, top)
    dmp = _take(
        "dmp",
        raw.get("dmp", {}),
        sections.DmpConfig,
        _num("dmp", "alpha", "beta", "gamma", "tau", "s0"),
    )
    gp = _take(
        "gp",
        raw.get("gp", {}),
        sections.GpConfig,
        {
            **{k: (lambda v, k=k: _hyper_tuple(k, v)) for k in HYPER_NAMES},
            **{f"{k}_bounds": (lambda v, k=k: _bounds(f"{k}_bounds", v)) for k in HYPER_NAMES},
            "optimize": _optimize,
        },
    )
    lwr = _take("lwr", raw.get("lwr", {}), sections.LwrConfig)
    record = _take(
        "record",
        raw.get("record", {}),
        sections.RecordConfig,
        _num(
            "record", "force_threshold", "hysteresis", "min_segment", "rate", "smooth_window",
            "savgol_window", "idle_speed",
        ),
    )  # fmt: skip
    agents = tuple(
        _agent(t, base_dir) for t in _tables(raw, "agent", where, "agents", "name", "name")
    )
    return Config(
        agents=agents,
        links=_links(raw, where),
        dmp=dmp,
        gp=gp,
        lwr=lwr,
        cooperation=_cooperation(raw),
        record=record,
        replay=_replay(raw),
        ik=_ik(raw),
        scene=_scene(raw),
        path=path,
        text=text,
    )


@dataclass(frozen=True)
class ReplaySettingsFile:
    """The replay-time tables of a config file, for ``gpdmp replay --config``: each holds only
    the keys the file sets (validated like a full config). links: per [[link]] its between
    and the keys it sets."""

    cooperation: dict[str, Any]
    replay: dict[str, Any]
    ik: dict[str, Any]
    links: tuple[dict[str, Any], ...]
    path: Path | None = None
    scene: sections.SceneConfig | None = None


def _present(obj: Any, table: Any) -> dict[str, Any]:
    """The fields of dataclass ``obj`` whose keys the TOML table sets."""
    return {k: getattr(obj, k) for k in (table or {})}


def replay_settings_from_text(text: str, path: Path | None = None) -> ReplaySettingsFile:
    """Read [cooperation], [replay], [ik], [scene] (replaces the model's whole) and [[link]]
    of a config (other tables are ignored, [[agent]] is not required)."""
    where = str(path) if path else "config"
    top = {"cooperation", "replay", "ik", "scene", "link"}
    raw = _parse_toml(text, where, top, frozenset({"dmp", "gp", "lwr", "record", "agent"}))
    links = _links(raw, where)
    return ReplaySettingsFile(
        cooperation=_present(_cooperation(raw), raw.get("cooperation")),
        replay=_present(_replay(raw), raw.get("replay")),
        ik=_present(_ik(raw), raw.get("ik")),
        links=tuple(
            {"between": lk.between, **_present(lk, table)}
            for lk, table in zip(links, raw.get("link", []), strict=True)
        ),
        path=path,
        scene=_scene(raw) if "scene" in raw else None,
    )


def _read(path: str | Path, what: str) -> tuple[Path, str]:
    """The file and its text (UTF-8, a byte-order mark allowed); ConfigError naming it."""
    p = Path(path)
    if p.is_dir():
        raise ConfigError(f"{what} {p} is a folder, not a file; give the path of a .toml file")
    if not p.is_file():
        raise ConfigError(f"{what} {p} does not exist")
    try:
        return p, p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read {what} {p}: {exc}") from None


def _named(p: Path, exc: ConfigError) -> ConfigError:
    """The error with the file's name in front (once)."""
    msg = str(exc)
    return ConfigError(msg if msg.startswith(str(p.resolve())) else f"{p}: {msg}")


def load_replay_settings(path: str | Path) -> ReplaySettingsFile:
    """``replay_settings_from_text`` of a file; ConfigError with the file name on a problem."""
    p, text = _read(path, "--config: file")
    try:
        return replay_settings_from_text(text, p.resolve())
    except ConfigError as exc:
        raise _named(p, exc) from None


def load_config(path: str | Path) -> Config:
    """Read and validate a config file. Raises ConfigError with the file name on any problem."""
    p, text = _read(path, "config file")
    try:
        return config_from_text(text, p.resolve().parent, p.resolve())
    except ConfigError as exc:
        raise _named(p, exc) from None
