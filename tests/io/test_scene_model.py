"""The [scene] and [ik] min_distance of a model file: written with the team, read back as
written; a file without them (written before) reads as no scene and the default margin."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import pytest

from gpdmp_cli.core.team.model import MIN_DISTANCE, Obstacle, Scene
from gpdmp_cli.io.model import read_model, write_model


def test_scene_and_min_distance_round_trip(
    tmp_path_factory: pytest.TempPathFactory, plot_scenario: Callable[..., dict[str, Path]]
) -> None:
    files = plot_scenario(tmp_path_factory.getbasetemp(), "sim2", ("constant", "dynamic"))
    team = read_model(files["model"])
    assert team.scene == Scene() and team.ik.min_distance == MIN_DISTANCE
    scene = Scene(
        floor=-0.01,
        obstacles=(
            Obstacle("sphere", (0.0, 0.1, 0.2), (0.0, 0.1, 0.2), 0.05),
            Obstacle("capsule", (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), 0.02),
            Obstacle("box", (0.5, 0.0, 0.3), (0.5, 0.0, 0.3), 0.0, (0.1, 0.2, 0.3), (0.1, 0, 1)),
        ),
        object_radius=0.03,
    )
    team = dataclasses.replace(
        team, scene=scene, ik=dataclasses.replace(team.ik, min_distance=0.05, avoid=False)
    )
    out = tmp_path_factory.mktemp("scene") / "model.h5"
    write_model(out, team)
    back = read_model(out)
    assert back.scene == scene and back.ik.min_distance == 0.05 and back.ik.avoid is False
