"""Checking a setting against the names the core defines for it (schemes, methods, kinds)."""

from __future__ import annotations

from collections.abc import Sequence

from gpdmp_cli.errors import GpdmpError


def check_choice(value: object, allowed: Sequence[str], what: str, error: type[GpdmpError]) -> None:
    """Raise ``error`` ("unknown <what> <value>; use one of [...]") unless value is in allowed."""
    if value not in allowed:
        raise error(f"unknown {what} {value!r}; use one of {list(allowed)}")
