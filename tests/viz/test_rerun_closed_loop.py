"""The closed loop in the Rerun scene (issue 21, item 4): a closed-loop replay of Sim 2 (lagging
arms, agent2 held for [2, 3) s, agent1's goal moved at 5 s; 8 s at 100 Hz) saved as .rrd and
read back has each agent's measured path and point, its commanded-vs-measured distance, the
hold's lane and the new goal's marker; the open-loop replay of the same team has none of them
and the plots of before."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader

from gpdmp_cli.config import load_config
from gpdmp_cli.core.team.replay import replay
from gpdmp_cli.pipeline.closed_loop import GoalChange, Hold, Plant, closed_loop
from gpdmp_cli.pipeline.record import ingest
from gpdmp_cli.pipeline.train import train_team
from gpdmp_cli.viz.rerun.blueprint import TITLES
from gpdmp_cli.viz.rerun.replay_scene import stream_to_rerun

REPO = Path(__file__).resolve().parents[2]
DURATION, DT = 8.0, 0.01  # [s]: short and coarse, so that the test stays fast
HOLD = Hold("agent2", 2.0, 3.0)
GOAL = GoalChange("agent1", 5.0, (310.0,))
CLOSED_LOOP_ENTITIES = {
    *(f"/{a}/{e}" for a in ("agent1", "agent2") for e in ("measured_path", "measured_marker")),
    "/signals/measured_error/agent1",
    "/signals/measured_error/agent2",
    "/signals/hold/agent2",
    "/agent1/goal_changes",
}

Chunks = dict[str, list[tuple[bool, Any]]]


def _save(path: Path, team: Any, result: Any) -> Chunks:
    stream_to_rerun(team, result, [None, None], mode="save", path=path, url=None,
                    display_rate=50.0)  # fmt: skip
    chunks: Chunks = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        chunks[chunk.entity_path].append((chunk.is_static, chunk.to_record_batch()))
    return chunks


def _column(chunks: Chunks, entity: str, name: str) -> list[Any]:
    return [v for _, rb in chunks[entity] if name in rb.schema.names for v in rb[name].to_pylist()]


def _titles(path: Path) -> set[str]:
    reader = RrdReader(path)
    (blueprint,) = reader.blueprints()
    names = set()
    for chunk in reader.stream(store=blueprint).to_chunks():
        rb = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            names |= {n[0] for n in rb["ViewBlueprint:display_name"].to_pylist() if n}
    return names


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    d = tmp_path_factory.mktemp("closed-loop-rrd")
    cfg = load_config(REPO / "configs" / "sim2.toml")
    team = train_team(cfg, {a: [i.demo for i in items] for a, items in ingest(cfg).items()})
    closed = closed_loop(team, plant=Plant("lag", 0.05), holds=(HOLD,), goal_changes=(GOAL,),
                            duration=DURATION, dt=DT)  # fmt: skip
    opened = replay(team, duration=DURATION, dt=DT)
    return {
        "closed": (d / "closed.rrd", _save(d / "closed.rrd", team, closed), closed),
        "open": (d / "open.rrd", _save(d / "open.rrd", team, opened), opened),
    }


def test_a_closed_loop_replay_shows_the_measured_paths_holds_and_goals(
    saved: dict[str, Any],
) -> None:
    path, chunks, result = saved["closed"]
    assert CLOSED_LOOP_ENTITIES <= set(chunks), sorted(CLOSED_LOOP_ENTITIES - set(chunks))
    assert "/signals/hold/agent1" not in chunks  # only a held agent has a lane
    assert "/agent2/goal_changes" not in chunks  # nor a goal marker without a goal change
    (strips,) = _column(chunks, "/agent2/measured_path", "LineStrips3D:strips")
    strip = np.array(strips[0])  # (K, 3) the measured positions at the display rate
    # the last measured sample; rerun stores positions as float32 (6e-8 relative)
    assert_allclose(strip[-1, 0], result.measured[-1, 1, 0], rtol=1e-6)
    assert _column(chunks, "/signals/hold/agent2", "StateChange:state") == [
        ["free"],
        ["held"],
        ["free"],
    ]
    times = [t.total_seconds() for t in _column(chunks, "/signals/hold/agent2", "time")]
    assert_allclose(times, [0.0, HOLD.start, HOLD.end], atol=1e-9)  # steps on the 10 ms grid
    (goal_time,) = _column(chunks, "/agent1/goal_changes", "time")
    assert goal_time.total_seconds() == pytest.approx(GOAL.t)
    (goal_points,) = _column(chunks, "/agent1/goal_changes", "Points3D:positions")
    assert_allclose(goal_points, [[310.0, 0.0, 0.0]])  # a 1-D agent drawn on the x axis
    errors = np.array(_column(chunks, "/signals/measured_error/agent2", "Scalars:scalars"))
    # the min/max binning keeps the largest sample: the metric's max, in the position unit
    expected = result.metrics["closed_loop"]["agents"]["agent2"]["measured_error_max"]
    assert errors.max() == pytest.approx(expected, rel=1e-12)
    titles = _titles(path)
    assert {TITLES["measured_error"].format(unit="units"), TITLES["events_holds"]} <= titles


def test_an_open_loop_replay_has_none_of_them(saved: dict[str, Any]) -> None:
    path, chunks, _ = saved["open"]
    assert not CLOSED_LOOP_ENTITIES & set(chunks)
    assert not [e for e in chunks if "measured" in e or "hold" in e or "goal_changes" in e]
    titles = _titles(path)
    assert TITLES["events"] in titles
    assert not {TITLES["measured_error"].format(unit="units"), TITLES["events_holds"]} & titles
