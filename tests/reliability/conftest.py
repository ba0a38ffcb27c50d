"""Fixtures shared by the reliability tests of issue 24."""

from __future__ import annotations

from pathlib import Path

import pytest
from robot_scene import write_scene


@pytest.fixture(scope="session")
def robot_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """model.h5 of one KUKA LWR 4 arm (``robot_scene``), in a folder of its own; do not write
    beside it (copy it into the test's folder)."""
    return write_scene(tmp_path_factory.mktemp("robot_scene"))
